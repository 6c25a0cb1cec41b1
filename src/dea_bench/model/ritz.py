"""The paper's Ritz model of the balloon (model "paper") and its voltage extension
(model "ritz-maxwell"), closed form and vectorised.

Energy (shape and constants in `ritz_shape`; y = d0 / a, linear elasticity, von Karman
strains e_r = u' + w'^2/2, e_t = u/r):

    U(d0) = pi [alpha E t^3 d0^2/a^2 + beta E t d0^4/a^2 - gamma a^2 p d0] + U_V

Maxwell term (ideal dielectric): the voltage lowers the in-plane tension of both
directions by eps V^2 / t, i.e. at linear level it adds -(eps V^2/t) (e_r + e_t) per
unit area. Since e_r + e_t = (r u)'/r + w'^2/2 and u(0) = u(a) = 0, the u part
integrates to [r u]_0^a = 0, leaving

    U_V = -(eps V^2/t) 2 pi int_0^a (w'^2/2) r dr = -pi J (eps V^2/t) d0^2,

which also leaves the optimal in-plane field (c0, c1) unchanged. dU/dd0 = 0 divided by
4 pi beta E t a is the depressed cubic

    y^3 + P y - Q = 0,  P = (alpha (t/a)^2 - J s_t) / (2 beta),  Q = gamma/(4 beta) p a/(E t),

with s_t = eps V^2/(E t^2) (Eq. 1). At V = 0 this is Eq. 21 (2 alpha = 0.882,
4 beta = 1.61); dropping the bending term (t -> 0) gives Eq. 22, y = (gamma/4beta)^(1/3)
(p a/E t)^(1/3). The linear coefficient P turns negative above the small voltage where
J s_t = alpha (t/a)^2 (the flat plate's electrostatic buckling, tens of volts): then for
p > 0 the physical root is still the only positive one (the roots sum to zero and
multiply to Q > 0, so the other two are negative), and for p = 0 it is y = sqrt(-P),
continuous with y = 0 below that voltage (the upward branch is taken; downward is
symmetric). The root is taken in closed form (trigonometric / hyperbolic forms).

Pole kinematics: at r = 0, w' = 0 and u' = u/r = a c0 = kappa0 y^2, so the stretches are
exactly lambda1 = lambda2 = 1 + kappa0 y^2 for this displacement field; the pole
thickness strain is 1 - 1/lambda^2 (incompressible) and the true field V lambda^2 / t.

The paper's own voltage term, Eqs. 24-28, is not evaluated: as printed it adds lengths
to pure numbers (1 - r^2 cos^2 phi; r2 + 1.5) and newtons to m^2/N, and it treats the
Maxwell stress as a transverse load, which it is not. Model "paper" therefore answers
only for the pressure; with a voltage > 0 it says so (status "outside_validity").

Wrinkling: at the clamp u = 0, so e_t = 0 and e_r = c_r y^2 (c_r = clamp_strain), and the
total hoop tension is N_t(a) = E t (nu/(1 - nu^2) c_r y^2 - s_t): the Maxwell term takes
it below zero at low pressure (at p = 0 any voltage does: the flat or buckled membrane is
compressed, not taut). Status "wrinkled" there, and, as in every model, the values are
those of the taut state on the wrinkling boundary at the same pressure: with
s_t = C y^2 (C = nu c_r/(1 - nu^2)) the cubic becomes
y^3 (1 - J C/(2 beta)) + alpha (t/a)^2/(2 beta) y - Q = 0 (J C/(2 beta) = 0.36 at nu = 1/2).

Validity flags (engineering thresholds, documented, not fitted to any figure):
- MAX_POLE_STRAIN = 0.20 in-plane pole strain: there the equibiaxial neo-Hookean Cauchy
  stress mu (lambda^2 - lambda^-4) is 20 % below Hooke's 6 mu (lambda - 1) (checked in
  the tests), so the linear law is no longer a fair description.
- MIN_APEX_TO_THICKNESS = 2: below d0 = 2 t bending is comparable with stretching (the
  two terms of Eq. 21 are equal at d0 = 0.74 t); the clamp's bending boundary layer and
  the clamped-plate shape are not in this model, and Eq. 22 drops bending altogether:
  status "bending_dominated" (the membrane models use their own, stricter bound, see
  model/validity.py). The unloaded flat state (p = 0, d0 = 0) is exact and stays "ok".
- The linear models have no snap-through: they return finite values where no
  equilibrium exists, so they must never be the safety reference on their own.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import (
    BENDING_DOMINATED,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
    WRINKLED_WARNING,
    Prediction,
    pole_fields,
)
from dea_bench.model.ritz_shape import RitzCoefficients, deflection_shape, radial_shape, ritz_coefficients
from dea_bench.model.validity import MAX_POLE_STRAIN

MIN_APEX_TO_THICKNESS = 2.0

# Loads whose dimensionless groups p a/(E t) or eps V^2/(E t^2) exceed this are refused:
# physically absurd (typical values are 0.3 and 0.03), and beyond it y^3 could overflow.
MAX_LOAD_GROUP = 1e30

# Beyond this ratio Q^2 / (4|P|^3/27) the |P| y term is a 1e-12 perturbation of y^3 = Q:
# use the two-term series instead of forms that would divide by |P|^(3/2) -> 0.
_SERIES_RATIO = 1e24

Load = float | np.ndarray  # one load point as Python floats (fast path) or arrays


def largest_cubic_root(linear: np.ndarray, constant: np.ndarray) -> np.ndarray:
    """Return the largest real root y of y^3 + linear*y - constant = 0 (constant >= 0).

    Elementwise over arrays of equal shape; no warnings for any finite input. For
    constant = 0 the answer is sqrt(max(-linear, 0)) (the flat or buckled state).
    """
    linear = np.asarray(linear, dtype=np.float64)
    constant = np.asarray(constant, dtype=np.float64)
    root = np.zeros(np.broadcast(linear, constant).shape)
    linear, constant = np.broadcast_arrays(linear, constant)
    unloaded = constant == 0.0
    root[unloaded] = np.sqrt(np.maximum(-linear[unloaded], 0.0))
    loaded = ~unloaded
    abs_linear = np.abs(linear)
    series = loaded & (4.0 / 27.0 * abs_linear**3 * _SERIES_RATIO <= constant**2)
    if series.any():
        s = np.cbrt(constant[series])
        root[series] = s - linear[series] / (3.0 * s)
    trig = loaded & ~series
    if trig.any():
        m = np.sqrt(abs_linear[trig] / 3.0)
        x = constant[trig] / (2.0 * m**3)
        positive = linear[trig] > 0.0
        one_real = ~positive & (x > 1.0)
        three_real = ~positive & ~one_real
        y = np.empty_like(m)
        y[positive] = 2.0 * m[positive] * np.sinh(np.arcsinh(x[positive]) / 3.0)
        y[one_real] = 2.0 * m[one_real] * np.cosh(np.arccosh(x[one_real]) / 3.0)
        y[three_real] = 2.0 * m[three_real] * np.cos(np.arccos(x[three_real]) / 3.0)
        root[trig] = y
    return root


def largest_cubic_root_scalar(linear: float, constant: float) -> float:
    """Scalar twin of `largest_cubic_root` with the math module (microseconds)."""
    if constant == 0.0:
        return math.sqrt(max(-linear, 0.0))
    if 4.0 / 27.0 * abs(linear) ** 3 * _SERIES_RATIO <= constant**2:
        s = constant ** (1.0 / 3.0)
        return s - linear / (3.0 * s)
    m = math.sqrt(abs(linear) / 3.0)
    x = constant / (2.0 * m**3)
    if linear > 0.0:
        return 2.0 * m * math.sinh(math.asinh(x) / 3.0)
    if x > 1.0:
        return 2.0 * m * math.cosh(math.acosh(x) / 3.0)
    return 2.0 * m * math.cos(math.acos(x) / 3.0)


def cubic_coefficients(
    membrane: Membrane, pressure_pa: Load, voltage_v: Load, *, bending: bool = True
) -> tuple[Load, Load]:
    """Return (P, Q) of the dimensionless cubic y^3 + P y - Q = 0, y = d0 / a."""
    c = ritz_coefficients(membrane.poisson_ratio)
    a, t, e = membrane.radius_m, membrane.thickness_m, membrane.youngs_modulus_pa
    uniaxial_strain = membrane.permittivity_f_per_m * voltage_v * voltage_v / (e * t * t)  # Eq. 1
    bending_term = c.alpha * (t / a) ** 2 if bending else 0.0
    linear = (bending_term - c.maxwell_j * uniaxial_strain) / (2.0 * c.beta)
    constant = c.gamma / (4.0 * c.beta) * a / (e * t) * pressure_pa
    return linear, constant


def ritz_energy_j(membrane: Membrane, apex_deflection_m: float, pressure_pa: float, voltage_v: float) -> float:
    """Return U(d0) - W, J: the Ritz energy with the Maxwell term (for checks and plots)."""
    c = ritz_coefficients(membrane.poisson_ratio)
    a, t, e = membrane.radius_m, membrane.thickness_m, membrane.youngs_modulus_pa
    d0 = apex_deflection_m
    bending = c.alpha * e * t**3 / a**2 * d0**2
    stretching = c.beta * e * t / a**2 * d0**4
    maxwell = -c.maxwell_j * membrane.permittivity_f_per_m * voltage_v**2 / t * d0**2
    load = -c.gamma * a**2 * pressure_pa * d0
    return math.pi * (bending + stretching + maxwell + load)


def apex_ritz_maxwell_m(membrane: Membrane, pressure_pa: Load, voltage_v: Load) -> Load:
    """Return the apex deflection d0, m, of the Ritz energy with Maxwell softening."""
    linear, constant = cubic_coefficients(membrane, pressure_pa, voltage_v)
    if isinstance(linear, float) and isinstance(constant, float):
        return largest_cubic_root_scalar(linear, constant) * membrane.radius_m
    linear, constant = np.broadcast_arrays(np.asarray(linear, dtype=np.float64), constant)
    return largest_cubic_root(linear, constant) * membrane.radius_m


def apex_eq22_m(membrane: Membrane, pressure_pa: Load) -> Load:
    """Return Eq. 22, d0 = 0.657 a (p a / E t)^(1/3), m, with the derived coefficient.

    >>> worked = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    >>> round(apex_eq22_m(worked, 1370.0) * 1e3, 3)  # mm; the paper prints 7.71
    6.823
    """
    c = ritz_coefficients(membrane.poisson_ratio)
    a = membrane.radius_m
    load = a / (membrane.youngs_modulus_pa * membrane.thickness_m) * pressure_pa
    return c.eq22 * a * (math.cbrt(load) if isinstance(load, float) else np.cbrt(load))


def predict_ritz_maxwell(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
) -> Prediction:
    """Predict with the Ritz energy plus Maxwell softening (Eq. 21 at V = 0), SI units.

    `tolerance` is accepted for the common signature and not used (closed form).
    """
    pressure, voltage = _as_loads(membrane, pressure_pa, voltage_v)
    apex_m = apex_ritz_maxwell_m(membrane, pressure, voltage)
    wrinkled = _wrinkled(membrane, pressure, voltage, apex_m)
    if _any(wrinkled):
        boundary_m = _wrinkle_boundary_apex_m(membrane, pressure)
        apex_m = boundary_m if isinstance(wrinkled, bool) else np.where(wrinkled, boundary_m, apex_m)
    flags = [(wrinkled, WRINKLED_WARNING, WRINKLED)]
    return _prediction("ritz-maxwell", membrane, pressure, voltage, apex_m, profile_points, flags)


def clamp_hoop_tension_n_per_m(membrane: Membrane, apex_m: Load, voltage_v: Load) -> Load:
    """Return the total hoop tension at the clamp, N/m: E t (C y^2 - s_t) (<= 0: wrinkled)."""
    c = ritz_coefficients(membrane.poisson_ratio)
    nu, e, t = membrane.poisson_ratio, membrane.youngs_modulus_pa, membrane.thickness_m
    y = apex_m / membrane.radius_m
    uniaxial_strain = membrane.permittivity_f_per_m * voltage_v * voltage_v / (e * t * t)
    return e * t * (nu / (1.0 - nu * nu) * c.clamp_strain * y * y - uniaxial_strain)


def _wrinkled(membrane: Membrane, pressure_pa: Load, voltage_v: Load, apex_m: Load) -> Any:
    """Return where the clamp hoop tension is <= 0 (only a voltage can take it there)."""
    hoop = clamp_hoop_tension_n_per_m(membrane, apex_m, voltage_v)
    if isinstance(hoop, float):
        return hoop <= 0.0 and voltage_v > 0.0
    return (hoop <= 0.0) & (voltage_v > 0.0)  # at V = 0 it is >= 0 (0 only by underflow)


def _wrinkle_boundary_apex_m(membrane: Membrane, pressure_pa: Load) -> Load:
    """Return d0 (m) of the taut state with zero clamp hoop tension at this pressure."""
    c = ritz_coefficients(membrane.poisson_ratio)
    nu = membrane.poisson_ratio
    hoop_c = nu / (1.0 - nu * nu) * c.clamp_strain
    softened = 1.0 - c.maxwell_j * hoop_c / (2.0 * c.beta)  # > 0 (0.64 at nu = 1/2)
    linear, constant = cubic_coefficients(membrane, pressure_pa, 0.0)
    linear, constant = linear / softened, constant / softened
    if isinstance(linear, float) and isinstance(constant, float):
        return largest_cubic_root_scalar(linear, constant) * membrane.radius_m
    constant = np.asarray(constant, dtype=np.float64)
    return largest_cubic_root(np.full(constant.shape, linear), constant) * membrane.radius_m


def predict_paper(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
) -> Prediction:
    """Predict with the paper's Eq. 22; Eq. 21 (bending kept) in extra, SI units.

    The voltage only enters the fields: the paper's voltage term is not evaluable, so
    any element with V > 0 gets status "outside_validity" and a warning.
    """
    pressure, voltage = _as_loads(membrane, pressure_pa, voltage_v)
    apex_m = apex_eq22_m(membrane, pressure)
    eq21_m = apex_ritz_maxwell_m(membrane, pressure, 0.0 * voltage)
    flags = [(voltage > 0.0, PAPER_VOLTAGE_WARNING, OUTSIDE_VALIDITY)]
    return _prediction(
        "paper",
        membrane,
        pressure,
        voltage,
        apex_m,
        profile_points,
        flags,
        extra={"apex_deflection_eq21_m": eq21_m},
    )


PAPER_VOLTAGE_WARNING = (
    "the paper's voltage term (Eqs. 24-28) is not evaluable as printed: this is the "
    "pressure-only Eq. 22 deflection; use model ritz-maxwell for the voltage"
)


def _as_loads(membrane: Membrane, pressure_pa: np.ndarray, voltage_v: np.ndarray) -> tuple[Load, Load]:
    """Return Python floats for one load point (the microsecond path), else arrays.

    Raises ModelInputError for a load beyond MAX_LOAD_GROUP (checked before squaring).
    """
    pressure_array = np.asarray(pressure_pa, dtype=np.float64)
    voltage_array = np.asarray(voltage_v, dtype=np.float64)
    scalar = pressure_array.size == 1 and voltage_array.size == 1
    pressure: Load = float(pressure_array.flat[0]) if scalar else pressure_array
    voltage: Load = float(voltage_array.flat[0]) if scalar else voltage_array
    a, t, e = membrane.radius_m, membrane.thickness_m, membrane.youngs_modulus_pa
    for name, values, limit in (
        ("pressure_pa", pressure, MAX_LOAD_GROUP * e * t / a),
        ("voltage_v", voltage, math.sqrt(MAX_LOAD_GROUP * e / membrane.permittivity_f_per_m) * t),
    ):
        largest = values if scalar else float(np.max(values))
        if not (largest <= limit):
            raise ModelInputError(
                f"{name} = {largest!r} is beyond any physical range for this membrane (limit {limit:.3g})"
            )
    if scalar:
        return pressure, voltage
    pressure, voltage = np.broadcast_arrays(pressure, voltage)
    return pressure, voltage


def _prediction(
    name: str,
    membrane: Membrane,
    pressure_pa: Load,
    voltage_v: Load,
    apex_m: Load,
    profile_points: int,
    flags: list[tuple[Any, str, str]],
    extra: dict[str, Any] | None = None,
) -> Prediction:
    """Assemble a Prediction; `flags` (where, warning, status) in rising priority."""
    c = ritz_coefficients(membrane.poisson_ratio)
    a, t = membrane.radius_m, membrane.thickness_m
    pole_strain = c.kappa0 * (apex_m / a) * (apex_m / a)
    stretch = 1.0 + pole_strain
    area_stretch = stretch * stretch
    flags = _validity_flags(t, pressure_pa, apex_m, pole_strain) + flags
    if isinstance(apex_m, float):
        raised = [(text, kind) for flag, text, kind in flags if flag]
        warnings = [text for text, _ in raised]
        status: Any = raised[-1][1] if raised else OK
    else:
        status, warnings = _array_status(apex_m.shape, flags)
    radius_m = deflection_m = None
    if profile_points:
        radius_m, deflection_m = _profile(c, a, float(np.ravel(apex_m)[0]), profile_points)
    return Prediction(
        model=name,
        apex_deflection_m=apex_m,
        **pole_fields(voltage_v, t, area_stretch),
        status=status,
        pole_stretch=stretch,
        radius_m=radius_m,
        deflection_m=deflection_m,
        warnings=tuple(warnings),
        extra=dict(extra or {}),
    )


def _validity_flags(
    thickness_m: float, pressure_pa: Load, apex_m: Load, pole_strain: Load
) -> list[tuple[Any, str, str]]:
    """Return [(where, warning)] for the strain and bending limits (bools or bool arrays)."""
    limit_m = MIN_APEX_TO_THICKNESS * thickness_m
    if isinstance(apex_m, float):  # the scalar path, without numpy
        too_strained: Any = not (pole_strain <= MAX_POLE_STRAIN)  # NaN counts as strained
        bending: Any = apex_m < limit_m and not (pressure_pa == 0.0 and apex_m == 0.0)
        largest_strain, smallest_apex_m = pole_strain, apex_m
    else:
        too_strained = ~(pole_strain <= MAX_POLE_STRAIN)
        bending = (apex_m < limit_m) & ~((pressure_pa == 0.0) & (apex_m == 0.0))
        if not (too_strained.any() or bending.any()):
            return []
        largest_strain = float(np.max(pole_strain))
        smallest_apex_m = float(np.min(apex_m[bending])) if bending.any() else 0.0
    flags = []
    if _any(too_strained):
        flags.append(
            (
                too_strained,
                (
                    f"pole strain up to {largest_strain:.3g} exceeds the linear model's "
                    f"small-strain range ({MAX_POLE_STRAIN:g}); use a large-strain model"
                ),
                OUTSIDE_VALIDITY,
            )
        )
    if _any(bending):
        flags.append(
            (
                bending,
                (
                    f"apex deflection down to {smallest_apex_m / thickness_m:.3g} t is below "
                    f"{MIN_APEX_TO_THICKNESS:g} t: bending is comparable with stretching (equal at "
                    "0.74 t), and the clamped-plate boundary layer this model leaves out matters"
                ),
                BENDING_DOMINATED,
            )
        )
    return flags


def _any(where: Any) -> bool:
    return where if isinstance(where, bool) else bool(np.any(where))


def _array_status(shape: tuple[int, ...], flags: list[tuple[Any, str, str]]) -> tuple[np.ndarray, list[str]]:
    status = np.full(shape, OK, dtype="<U24")
    warnings = []
    for where, text, kind in flags:
        mask = np.broadcast_to(where, shape)
        if not mask.any():
            continue
        status[mask] = kind
        warnings.append(f"{text} ({int(np.count_nonzero(mask))} of {mask.size} points)")
    return status, warnings


def _profile(c: RitzCoefficients, radius_m: float, apex_m: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the deformed profile (r + u(r), w(r)) at undeformed r = linspace(0, a)."""
    rho = np.linspace(0.0, 1.0, points)
    radial_m = radius_m * rho + apex_m**2 / radius_m * radial_shape(rho, c)
    return radial_m, apex_m * deflection_shape(rho, c.poisson_ratio)
