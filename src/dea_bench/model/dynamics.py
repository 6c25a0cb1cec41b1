"""What a wave sees of the balloon beyond the quasi-static model: the water column's own
resonance, and the membrane's capacitance that the wave charges.

**Resonance.** The water in the feed line moves as one slug of length L and the pipe's
cross-section A = pi a^2 (mass rho A L); the dome is its spring: a volume change dV
changes the pressure by dV / (dV/dp), so the stiffness is A^2 / (dV/dp) and

    f0 = 1/(2 pi) sqrt(A / (rho L dV/dp)).

dV/dp comes from the quasi-static model: the apex at p (1 +- 2 %), each dome taken as a
spherical cap, V = pi w (3 a^2 + w^2) / 6. L is at least the head's height h = p / (rho g)
(the shortest water path from the reservoir's surface to the membrane); a longer line
lowers f0 as 1 / sqrt(L). Viscous damping in the line is left out (it widens the peak, it
does not move it much). For the paper's balloon (a = 16 mm, 100 um, 0.8 MPa, 1.37 kPa)
this gives ~10 Hz: inside the frequencies DEA tests ask for.

**Capacitance.** An incompressible membrane stretched by the area ratio lambda_A is
thinner by the same ratio, so C = eps A0 lambda_A^2 / t0, with the cap's area
pi (a^2 + w^2) over the flat pi a^2 as lambda_A (the dome's mean stretch: the pole's is
higher, its rim's lower).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.model.membrane import Membrane

# Relative pressure step of the dV/dp difference.
PRESSURE_STEP = 0.02


def cap_volume_m3(radius_m: float, apex_m: Any) -> Any:
    """Volume of a spherical cap of base radius `radius_m` and height `apex_m`, m^3."""
    w = np.asarray(apex_m, dtype=float)
    return math.pi * w * (3.0 * radius_m**2 + w**2) / 6.0


def column_resonance_hz(
    membrane: Membrane,
    pressure_pa: float,
    voltage_v: float = 0.0,
    *,
    column_length_m: float | None = None,
    density_kg_m3: float = WATER_DENSITY_KG_M3,
    model: str = "neo-hookean",
) -> float | None:
    """The water column's resonance under the dome, Hz (None where the model has no state).

    `column_length_m`: the moving water's length (None: the head's height p / (rho g))."""
    from dea_bench.model import predict

    a = membrane.radius_m
    pressures = np.array([1.0 - PRESSURE_STEP, 1.0 + PRESSURE_STEP]) * pressure_pa
    apexes = []
    for p in pressures:
        result = predict(membrane, float(p), voltage_v, model=model)
        if str(np.asarray(result.status).reshape(-1)[0]) != "ok":
            return None
        apexes.append(float(np.asarray(result.apex_deflection_m).reshape(-1)[0]))
    dv_dp = float(cap_volume_m3(a, apexes[1]) - cap_volume_m3(a, apexes[0])) / float(pressures[1] - pressures[0])
    if not (dv_dp > 0.0):
        return None
    length_m = column_length_m if column_length_m is not None else pressure_pa / (density_kg_m3 * STANDARD_GRAVITY_M_S2)
    area_m2 = math.pi * a * a
    return math.sqrt(area_m2 / (density_kg_m3 * length_m * dv_dp)) / (2.0 * math.pi)


def membrane_capacitance_f(membrane: Membrane, apex_m: float) -> float:
    """The inflated membrane's capacitance at apex deflection `apex_m` (m), F."""
    a = membrane.radius_m
    area_stretch = (a * a + apex_m * apex_m) / (a * a)
    return membrane.permittivity_f_per_m * math.pi * a * a * area_stretch**2 / membrane.thickness_m
