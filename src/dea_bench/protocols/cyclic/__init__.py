"""The cyclic kind: waves and DC holds on an inflated membrane, cycles and time at voltage counted."""
