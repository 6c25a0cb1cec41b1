"""Numbers over recorded runs that no single kind owns: reference data to overlay."""
