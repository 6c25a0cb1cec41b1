"""What any bench and any balloon specimen can be: the bounds every file field and flag is checked against.

A typo must be refused at once, not hang building a list or divide by zero: these are
wide (a gel to a stiff plastic, a hair to a drainpipe), and the bench file's own limits
(max_output_v, the pressure head's range) are the narrower ones that a run obeys.
"""

from __future__ import annotations

# What any bench can do, so that a typo cannot ask for the impossible (and hang building
# it): at most this many steps in one protocol, and waits of at most a day.
MAX_STEPS = 100_000
MAX_WAIT_S = 86_400.0
# What any balloon specimen can be: a pipe of 0.5 mm to 0.5 m, a film of 1 um to 10 mm,
# a modulus of 1 kPa (a gel) to 1 GPa (a stiff plastic), a head up to 100 kPa (10 m of water).
RADIUS_RANGE_M = (0.5e-3, 0.5)
THICKNESS_RANGE_M = (1e-6, 10e-3)
MODULUS_RANGE_PA = (1e3, 1e9)
MAX_PRESSURE_PA = 100e3
MAX_VOLTAGE_V = 100e3  # the bench's own max_output_v is the real limit, checked in the pre-flight
