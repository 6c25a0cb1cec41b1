"""The bench-agnostic core: errors, units, clocks, files, constants, ranges, ramps, interrupts.

Nothing here knows an instrument, a protocol or the model; everything else may import it.
"""
