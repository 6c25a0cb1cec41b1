"""The bench: its file's schema, the instruments it names, and the open bench a run drives."""
