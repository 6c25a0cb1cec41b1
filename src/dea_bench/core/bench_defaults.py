"""What a bench file may leave out, defined once: its defaults and the simulators' alike.

The bench file's sections (`dea_bench.bench.config`) and the simulated plant and camera
(`dea_bench.simulators`) read these, so a dry run with a section left out simulates the
instrument the real bench would be configured as.
"""

from __future__ import annotations

# Matsusada HOPP-5P(A): 500 V out per volt in, slewing at about 10 kV/s into the membrane.
AMPLIFIER_GAIN_V_PER_V = 500.0
AMPLIFIER_SLEW_RATE_V_PER_S = 1.0e4
# Zaber stage: the travel of one microstep, m (0.1984375 um, the microstep of Zaber's X-LSM
# and X-LSQ linear stages).
STAGE_METRES_PER_STEP = 1.984375e-7
# The camera's frame when the bench file gives none (the simulated camera renders at it).
CAMERA_WIDTH_PX = 1280
CAMERA_HEIGHT_PX = 960
