"""The run's own machinery under the guard: the record, the live display, the head's correction rules."""
