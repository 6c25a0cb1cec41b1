"""The physical constants of the bench, each defined here once and imported everywhere else.

`tests/core/test_constants.py` fails if another module of the package writes one of these
values as a literal, so a second, drifting copy cannot creep back.
"""

from __future__ import annotations

# Water in the reservoir, pipe and balloon at 20 C (kg/m^3): the default of the bench
# file's [pressure_head] water_density_kg_m3, of the simulated plant and of the models'
# water column.
WATER_DENSITY_KG_M3 = 998.2

# The conventional density of water in the gauge units mmH2O, cmH2O, inH2O (water at 4 C),
# kg/m^3: with standard gravity 1 mmH2O = 9.80665 Pa.
CONVENTIONAL_WATER_DENSITY_KG_M3 = 1000.0

# Standard gravity, m/s^2 (exact by definition, 3rd CGPM 1901).
STANDARD_GRAVITY_M_S2 = 9.80665

# Vacuum permittivity eps0, F/m (CODATA 2018).
VACUUM_PERMITTIVITY_F_PER_M = 8.8541878128e-12
