"""Where a membrane model stops holding: an apex too small against the thickness.

The membrane models (hencky, neo-hookean, neo-hookean-full) carry no bending stiffness.
How much it would change the apex comes from the Ritz energy, which has both terms
(model/ritz.py, Eq. 21): y^3 + (alpha/2beta)(t/a)^2 y = Q with y = d0/a, so to first order
bending lowers d0 by the fraction

    alpha / (6 beta) * (t / d0)^2      (0.183 (t/d0)^2 at nu = 1/2),

and bending equals stretching at d0 = 0.74 t. A membrane model's answer is flagged
"bending_dominated" where this estimate exceeds BENDING_TOLERANCE (1 %: d0 < 4.3 t at
nu = 1/2). Without pressure the membrane is flat (d0 = 0), exactly: that stays as it is.

The linear (small-strain) models, ritz-maxwell and hencky, hold Hooke's law: beyond an
in-plane pole strain of MAX_POLE_STRAIN (0.20) the equibiaxial neo-Hookean stress is 20 %
below Hooke's, so their answer is "outside_validity" there (`flag_strain`; ritz.py has its
own flags, with the same limit).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from dea_bench.model.result import BENDING_DOMINATED, OK, OUTSIDE_VALIDITY, counted

BENDING_TOLERANCE = 0.01  # relative change of d0 that bending may make in a membrane model
# In-plane pole strain beyond which a linear elastic model is not a fair description: the
# equibiaxial neo-Hookean Cauchy stress mu (l^2 - l^-4) is 20 % below Hooke's 6 mu (l - 1)
# there (tests/model/test_model_ritz.py checks it).
MAX_POLE_STRAIN = 0.20


@functools.lru_cache(maxsize=16)
def bending_coefficient(poisson_ratio: float) -> float:
    """Return alpha/(6 beta): the bending correction is this times (t/d0)^2."""
    from dea_bench.model.ritz_shape import ritz_coefficients

    c = ritz_coefficients(poisson_ratio)
    return c.alpha / (6.0 * c.beta)


def min_membrane_apex_m(thickness_m: float, poisson_ratio: float = 0.5) -> float:
    """Return the smallest apex deflection (m) at which a membrane model is within tolerance."""
    return thickness_m * math.sqrt(bending_coefficient(poisson_ratio) / BENDING_TOLERANCE)


def bending_warning(smallest_apex_m: float, thickness_m: float, poisson_ratio: float) -> str:
    """Return the warning for the smallest flagged apex: the bound and why."""
    ratio = smallest_apex_m / thickness_m
    bound = min_membrane_apex_m(thickness_m, poisson_ratio) / thickness_m
    coefficient = bending_coefficient(poisson_ratio)
    change = coefficient / ratio**2 if ratio > 0.0 else math.inf
    estimate = f"would lower d0 by about {change:.1%}" if change < 1.0 else "dominates"
    return (
        f"apex deflection down to {ratio:.3g} t is below {bound:.2f} t, where the bending stiffness "
        f"this membrane model leaves out {estimate} (Ritz estimate {coefficient:.3f} (t/d0)^2, "
        f"limit {BENDING_TOLERANCE:.0%}; bending equals stretching at d0 = 0.74 t): bending_dominated"
    )


def flag_bending(
    status: Any, apex_m: Any, pressure_pa: Any, voltage_v: Any, thickness_m: float, poisson_ratio: float
) -> tuple[Any, list[str]]:
    """Return (status, warnings) with "ok" elements below the membrane bound re-flagged.

    Scalars (str and floats) or arrays alike; other statuses are kept.
    """
    bound_m = min_membrane_apex_m(thickness_m, poisson_ratio)
    if isinstance(status, str):
        if status == OK and apex_m < bound_m and pressure_pa != 0.0:
            return BENDING_DOMINATED, [bending_warning(apex_m, thickness_m, poisson_ratio)]
        return status, []
    apex = np.asarray(apex_m, dtype=np.float64)
    flat = np.asarray(pressure_pa) == 0.0  # no pressure: flat, which a membrane model has exactly
    mask = (status == OK) & (apex < bound_m) & ~np.broadcast_to(flat, apex.shape)
    if not mask.any():
        return status, []
    status = np.where(mask, BENDING_DOMINATED, status).astype("<U24")
    text = bending_warning(float(np.min(apex[mask])), thickness_m, poisson_ratio)
    return status, [counted(text, int(mask.sum()), mask.size)]


def flag_strain(status: np.ndarray, pole_strain: Any, model: str) -> tuple[np.ndarray, list[str]]:
    """Return (status, warnings) with "ok" elements strained beyond MAX_POLE_STRAIN re-flagged
    "outside_validity" (a NaN strain counts as strained: no number is claimed there)."""
    strain = np.broadcast_to(np.asarray(pole_strain, dtype=np.float64), status.shape)
    mask = (status == OK) & ~(strain <= MAX_POLE_STRAIN)
    if not mask.any():
        return status, []
    status = np.where(mask, OUTSIDE_VALIDITY, status).astype("<U24")
    largest = float(np.max(np.where(np.isnan(strain[mask]), np.inf, strain[mask])))
    text = (
        f"pole strain up to {largest:.3g} exceeds the {model} model's small-strain range "
        f"({MAX_POLE_STRAIN:g}, where the neo-Hookean stress is 20 % below Hooke's): "
        "outside_validity, use a large-strain model"
    )
    return status, [counted(text, int(mask.sum()), mask.size)]
