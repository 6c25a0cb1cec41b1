"""The paper's uniaxial test (Eqs. 1-2), the water head (Eq. 3), and E from a fit.

Eq. 1: s_t = eps_r eps0 V^2 / (E t^2), the thickness strain of a Hookean capacitor.
Eq. 2: with the volume v = l1 l2 t conserved, t_off = v/(l1_off l2_off) and
t_on = v/(l1_on l2_on), so s_t = (t_off - t_on)/t_off = 1 - l1_off l2_off/(l1_on l2_on)
(v cancels: only the four electrode widths are needed).
Eq. 3: p = rho g (h1 - h2).

Young's modulus: s_t is linear in x = V^2/t^2 through the origin with slope
eps_r eps0 / E. The least-squares slope through the origin is sum(x s)/sum(x^2), its
standard error sqrt(s2 / sum(x^2)) with s2 = sum(residual^2)/(n - 1); E = eps_r eps0 /
slope and, to first order, SE(E) = E SE(slope)/slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, VACUUM_PERMITTIVITY_F_PER_M, WATER_DENSITY_KG_M3
from dea_bench.core.errors import ModelInputError


@dataclass(frozen=True)
class ModulusFit:
    """E from a uniaxial test: slope of s_t against V^2/t^2 through the origin."""

    youngs_modulus_pa: float
    standard_error_pa: float
    slope_m2_per_v2: float
    n_points: int
    residual_std: float  # standard deviation of the strain residuals (dimensionless)

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-ready dict (NaN as None)."""
        out: dict[str, Any] = {}
        for key, value in self.__dict__.items():
            out[key] = None if isinstance(value, float) and not math.isfinite(value) else value
        return out


def uniaxial_thickness_strain(
    voltage_v: Any, thickness_m: Any, youngs_modulus_pa: float, permittivity_rel: float = 2.72
) -> Any:
    """Return Eq. 1, s_t = eps_r eps0 V^2 / (E t^2) (dimensionless), for V in V, t in m.

    >>> round(uniaxial_thickness_strain(3000.0, 100e-6, 0.8e6), 4)
    0.0271
    """
    voltage = np.asarray(voltage_v, dtype=np.float64)
    thickness = np.asarray(thickness_m, dtype=np.float64)
    strain = permittivity_rel * VACUUM_PERMITTIVITY_F_PER_M * voltage**2 / (youngs_modulus_pa * thickness**2)
    return float(strain) if strain.ndim == 0 else strain


def thickness_strain_from_widths(l1_off_m: Any, l2_off_m: Any, l1_on_m: Any, l2_on_m: Any) -> Any:
    """Return Eq. 2, s_t = 1 - (l1_off l2_off)/(l1_on l2_on), from electrode widths in m."""
    widths = [np.asarray(w, dtype=np.float64) for w in (l1_off_m, l2_off_m, l1_on_m, l2_on_m)]
    for name, w in zip(("l1_off_m", "l2_off_m", "l1_on_m", "l2_on_m"), widths):
        if not np.all((w > 0.0) & (w < np.inf)):
            raise ModelInputError(f"{name} must be positive and finite, got {w!r}")
    l1_off, l2_off, l1_on, l2_on = widths
    strain = 1.0 - (l1_off * l2_off) / (l1_on * l2_on)
    return float(strain) if strain.ndim == 0 else strain


def hydrostatic_pressure_pa(
    h1_m: Any,
    h2_m: Any,
    density_kg_per_m3: float = WATER_DENSITY_KG_M3,
    gravity_m_per_s2: float = STANDARD_GRAVITY_M_S2,
) -> Any:
    """Return Eq. 3, p = rho g (h1 - h2), Pa, for reservoir level h1 and pipe level h2 in m."""
    head = np.asarray(h1_m, dtype=np.float64) - np.asarray(h2_m, dtype=np.float64)
    pressure = density_kg_per_m3 * gravity_m_per_s2 * head
    return float(pressure) if pressure.ndim == 0 else pressure


def head_for_pressure_m(
    pressure_pa: float,
    density_kg_per_m3: float = WATER_DENSITY_KG_M3,
    gravity_m_per_s2: float = STANDARD_GRAVITY_M_S2,
) -> float:
    """Return the head h1 - h2, m, that gives `pressure_pa` (Eq. 3 inverted)."""
    return float(pressure_pa) / (density_kg_per_m3 * gravity_m_per_s2)


def fit_youngs_modulus(
    voltage_v: Any, thickness_m: Any, thickness_strain: Any, permittivity_rel: float = 2.72
) -> ModulusFit:
    """Fit E, Pa, from uniaxial points (V in V, t in m, s_t), slope through the origin.

    Raises ModelInputError for fewer than two points with V > 0, mismatched lengths,
    non-finite values, a non-positive thickness or a slope <= 0.
    """
    columns = {}
    for name, values in (
        ("voltage_v", voltage_v),
        ("thickness_m", thickness_m),
        ("thickness_strain", thickness_strain),
    ):
        array = np.atleast_1d(np.asarray(values, dtype=np.float64))
        if array.ndim != 1:
            raise ModelInputError(f"{name} must be one-dimensional, got shape {array.shape}")
        bad = ~np.isfinite(array)
        if bad.any():
            index = int(np.argmax(bad))
            raise ModelInputError(f"{name}[{index}] = {array[index]!r} is not finite")
        columns[name] = array
    lengths = {name: len(a) for name, a in columns.items()}
    if len(set(lengths.values())) != 1:
        raise ModelInputError(f"voltage, thickness and strain differ in length: {lengths}")
    voltage, thickness, strain = columns["voltage_v"], columns["thickness_m"], columns["thickness_strain"]
    if not np.all(thickness > 0.0):
        index = int(np.argmax(~(thickness > 0.0)))
        raise ModelInputError(f"thickness_m[{index}] = {thickness[index]!r} must be > 0")
    x = (voltage / thickness) ** 2
    n = len(x)
    if np.count_nonzero(x) < 2:
        raise ModelInputError(f"need at least two points with voltage > 0, got {np.count_nonzero(x)}")
    sxx = float(np.dot(x, x))
    slope = float(np.dot(x, strain)) / sxx
    if not slope > 0.0:
        raise ModelInputError(f"the fitted slope {slope!r} m^2/V^2 is not positive: strain does not grow with V^2/t^2")
    residuals = strain - slope * x
    residual_var = float(np.dot(residuals, residuals)) / (n - 1)
    slope_se = math.sqrt(residual_var / sxx)
    modulus = permittivity_rel * VACUUM_PERMITTIVITY_F_PER_M / slope
    return ModulusFit(
        youngs_modulus_pa=modulus,
        standard_error_pa=modulus * slope_se / slope,
        slope_m2_per_v2=slope,
        n_points=n,
        residual_std=math.sqrt(residual_var),
    )
