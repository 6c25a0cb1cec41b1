"""The dimensionless groups of the neo-Hookean balloon: P, Phi^2 and the water column's G.

P = p a/(mu H), Phi^2 = eps V^2/(mu H^2) and G = rho g a^2/(mu H), with mu = E/3 (the
model is incompressible). Both the table path (fast.py) and the full solve (full.py)
work in these groups; this module is the one place that converts SI inputs into them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.model.membrane import Membrane


def shear_modulus_pa(membrane: Membrane) -> float:
    """Return the neo-Hookean mu = E/3, Pa: the model is incompressible whatever nu says.

    E is what a uniaxial test measures (Eq. 1-2), and an incompressible solid has
    E = 3 mu; `membrane.poisson_ratio` only enters the linear models (see `poisson_warning`).
    """
    return membrane.youngs_modulus_pa / 3.0


def poisson_warning(membrane: Membrane) -> str | None:
    """Return the warning for a membrane whose poisson_ratio is not 1/2, else None."""
    if membrane.poisson_ratio == 0.5:
        return None
    return (
        f"the neo-Hookean model is incompressible: it uses nu = 0.5 (mu = E/3 = "
        f"{shear_modulus_pa(membrane) / 1e6:.4g} MPa), not poisson_ratio = {membrane.poisson_ratio:g}, "
        "which only the linear models (paper, ritz-maxwell, hencky) use"
    )


def group_scales(membrane: Membrane) -> tuple[float, float]:
    """Return (P per Pa, Phi^2 per V^2) for this membrane (mu = E/3)."""
    mu_h = shear_modulus_pa(membrane) * membrane.thickness_m
    return membrane.radius_m / mu_h, membrane.permittivity_f_per_m / (mu_h * membrane.thickness_m)


def groups(membrane: Membrane, pressure_pa: Any, voltage_v: Any) -> tuple[Any, Any]:
    """Return the dimensionless P = p a/(mu H) and Phi^2 = eps V^2/(mu H^2)."""
    scale_p, scale_phi2 = group_scales(membrane)
    pressure = np.asarray(pressure_pa, dtype=np.float64) * scale_p
    phi2 = np.square(np.asarray(voltage_v, dtype=np.float64)) * scale_phi2
    return pressure, phi2


def water_group(
    membrane: Membrane, density_kg_m3: float = WATER_DENSITY_KG_M3, gravity_m_s2: float = STANDARD_GRAVITY_M_S2
) -> float:
    """Return G = rho g a^2 / (mu H) with mu = E/3 (dimensionless; model/water.py)."""
    return density_kg_m3 * gravity_m_s2 * membrane.radius_m**2 / (shear_modulus_pa(membrane) * membrane.thickness_m)
