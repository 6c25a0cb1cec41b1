"""The Foppl/Hencky large-deflection membrane (linear elastic), with the Maxwell term.

Axisymmetric Foppl membrane under pressure p: radial/hoop elastic tensions N_r, N_t
(force per length), deflection w(r). The ideal-dielectric voltage lowers both tensions by
the same constant s_M = eps V^2 / t (the Maxwell stress times t). Because s_M is
constant it drops out of in-plane equilibrium, d(r N_r)/dr = N_t, and out of the
compatibility equation, r^2 N_r'' + 3 r N_r' = -(E t / 2) w'^2; it only enters the
vertical balance, w' = -p r / (2 (N_r - s_M)), and the clamp condition u(a) = 0, i.e.
N_t(a) = nu N_r(a). With S = (N_r - s_M)/(E t Q^(2/3)), Q = p a/(E t), rho = r/a:
S'' + 3 S'/rho = -1/(8 S^2), and S(rho) = S0 f(rho/L) with L^2 = 8 S0^3, where f is
one universal function, f'' + 3 f'/x = -1/f^2, f(0) = 1 (Hencky 1915). The clamp
at x1 = 1/L gives the voltage group m = eps V^2/(E t^2 Q^(2/3)) in closed form:
m(x1) = -S0 (x1 f'(x1)/(1 - nu) + f(x1)), and d0 = K a Q^(1/3) with
K(x1) = G(x1) / (2 S0 x1^2), G(x) = int_0^x x'/f dx'. At V = 0 this is Hencky's
d0 = K a (p a/E t)^(1/3) (K = 0.6524 at nu = 0.3). So f is solved once, and each
Poisson ratio gets a spline of x1 against m: a prediction is a few spline evaluations.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import make_interp_spline
from scipy.optimize import brentq

from dea_bench.model.membrane import Membrane
from dea_bench.model.ode_events import terminal_event
from dea_bench.model.result import (
    BEYOND_LIMIT_PRESSURE,
    BEYOND_SNAP_THROUGH,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
    WRINKLED_WARNING,
    Prediction,
    counted,
)
from dea_bench.model.validity import flag_bending, flag_strain

_X_START = 1e-3  # series start of the universal function
_GRID_POINTS = 4000


@dataclass(frozen=True)
class Universal:
    """Dense output of f, f' and G on [0, x_end), where f -> 0 (the tension vanishes)."""

    solution: Any
    x_end: float

    def __call__(self, x: Any) -> tuple[Any, Any, Any]:
        """Return f(x), f'(x), G(x) (series inside the start point)."""
        x = np.asarray(x, dtype=np.float64)
        y = self.solution.sol(np.maximum(x, _X_START))
        small = x < _X_START
        x2 = x * x
        f = np.where(small, 1.0 - x2 / 8.0 - x2 * x2 / 96.0, y[0])
        fp = np.where(small, -x / 4.0 - x2 * x / 24.0, y[1])
        g = np.where(small, 0.5 * x2 + x2 * x2 / 32.0, y[2])
        return f, fp, g


@functools.lru_cache(maxsize=1)
def universal() -> Universal:
    """Solve f'' + 3 f'/x = -1/f^2, f(0) = 1, once, up to where f reaches 1e-3."""
    x0 = _X_START

    def rhs(x: float, y: np.ndarray) -> list[float]:
        return [y[1], -1.0 / (y[0] * y[0]) - 3.0 * y[1] / x, x / y[0]]

    def slack_condition(x: float, y: np.ndarray) -> float:
        return y[0] - 1e-3

    slack = terminal_event(slack_condition)
    y0 = [1.0 - x0**2 / 8.0 - x0**4 / 96.0, -x0 / 4.0 - x0**3 / 24.0, 0.5 * x0**2 + x0**4 / 32.0]
    sol = solve_ivp(rhs, (x0, 10.0), y0, method="DOP853", rtol=1e-12, atol=1e-14, events=slack, dense_output=True)
    return Universal(solution=sol, x_end=float(sol.t_events[0][0]))


def _clamp_groups(x1: Any, nu: float) -> tuple[Any, Any, Any, Any]:
    """Return S0, m, K and S(1) at clamp parameter x1, for Poisson ratio nu."""
    f, fp, g = universal()(x1)
    s0 = (8.0 * x1 * x1) ** (-1.0 / 3.0)
    m = -s0 * (x1 * fp / (1.0 - nu) + f)
    k = g / (2.0 * s0 * x1 * x1)
    return s0, m, k, s0 * f


def unloaded_clamp_parameter(nu: float) -> float:
    """Return x1 at V = 0: x1 f'(x1) + (1 - nu) f(x1) = 0."""
    u = universal()

    def residual(x: float) -> float:
        f, fp, _ = u(x)
        return float(x * fp + (1.0 - nu) * f)

    return brentq(residual, 0.1, u.x_end * 0.999, xtol=1e-14)


def hencky_coefficient(nu: float) -> float:
    """Return Hencky's K in d0 = K a (p a / E t)^(1/3) at V = 0 (0.6524 at nu = 0.3)."""
    return float(_clamp_groups(unloaded_clamp_parameter(nu), nu)[2])


@dataclass(frozen=True)
class VoltageTable:
    """Splines of the clamp solution against the voltage group m >= 0, one Poisson ratio."""

    nu: float
    m_max: float
    x1: Any  # spline m -> x1 (for profiles)
    values: Any  # spline m -> (S0, K, S(1))
    m_wrinkle: float = np.inf  # m where the clamp hoop tension vanishes (wrinkled above)

    def evaluate(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return S0, K, S(1) and the total hoop tension at the clamp for voltage groups m."""
        m = np.asarray(m, dtype=np.float64)
        values = self.values(np.minimum(m, self.m_max))
        s0, k, s1 = values[..., 0], values[..., 1], values[..., 2]
        hoop = self.nu * s1 - (1.0 - self.nu) * m
        return s0, k, s1, hoop


@functools.lru_cache(maxsize=8)
def voltage_table(nu: float) -> VoltageTable:
    """Tabulate the clamp solution for m from 0 (V = 0) to where the clamp goes slack."""
    u = universal()
    start = unloaded_clamp_parameter(nu)
    # cluster towards x_end, where m grows without bound as the clamp tension vanishes
    s = np.linspace(0.0, 1.0, _GRID_POINTS)
    x1 = start + (u.x_end * 0.9999 - start) * (1.0 - (1.0 - s) ** 2)
    s0, m, k, s1 = _clamp_groups(x1, nu)
    m[0] = 0.0
    if not np.all(np.diff(m) > 0):
        raise RuntimeError("the Hencky voltage group is not monotone in the clamp parameter")
    values = make_interp_spline(m, np.stack([s0, k, s1], axis=-1), k=3)
    table = VoltageTable(nu=nu, m_max=float(m[-1]), x1=make_interp_spline(m, x1, k=3), values=values)
    hoop_top = float(table.evaluate(np.array([table.m_max]))[3][0])
    if hoop_top >= 0.0:
        return table
    m_wrinkle = brentq(lambda g: float(table.evaluate(np.array([g]))[3][0]), 0.0, table.m_max, xtol=1e-14)
    return VoltageTable(nu=nu, m_max=table.m_max, x1=table.x1, values=values, m_wrinkle=m_wrinkle)


def apex_hencky_m(
    membrane: Membrane,
    pressure_pa: Any,
    voltage_v: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return d0 (m), the pole elastic strain, the clamp hoop tension (N/m) and m group.

    The hoop tension is the input's (<= 0 where wrinkled); d0 and the strain are those
    of the taut state on the wrinkling boundary at this pressure where it is wrinkled
    (m clipped to m_wrinkle), the meaning every model gives a wrinkled input.
    """
    e_t = membrane.youngs_modulus_pa * membrane.thickness_m
    q = np.asarray(pressure_pa, dtype=np.float64) * membrane.radius_m / e_t
    maxwell = (
        membrane.permittivity_f_per_m
        * np.square(np.asarray(voltage_v, dtype=np.float64))
        / (membrane.thickness_m * e_t)
    )
    q, maxwell = np.broadcast_arrays(q, maxwell)
    q13 = np.cbrt(q)
    loaded = q > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):  # q = 0 handled below
        m = np.where(loaded, maxwell / np.where(loaded, q13 * q13, 1.0), np.inf)
    table = voltage_table(membrane.poisson_ratio)
    _, _, _, hoop = table.evaluate(np.where(loaded, m, 0.0))
    taut_m = np.minimum(np.where(loaded, m, 0.0), table.m_wrinkle)
    s0, k, _s1, _ = table.evaluate(taut_m)
    nu = membrane.poisson_ratio
    apex = k * membrane.radius_m * q13
    pole_strain = (1.0 - nu) * q13 * q13 * (s0 + taut_m)
    hoop_n = np.where(loaded, hoop * e_t * q13 * q13, -maxwell * e_t)
    return apex, pole_strain, hoop_n, m


def predict_hencky(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
) -> Prediction:
    """Predict with the exact Hencky membrane plus the Maxwell tension term, SI units.

    Linear elastic (small strains, any rotation): it has no snap-through, so it must not
    be the safety reference. Status "wrinkled" where the clamp hoop tension is <= 0; every
    value there is the boundary state's (its hoop tension in `extra` is 0). Status
    "outside_validity" where its pole strain exceeds the small-strain range
    (validity.MAX_POLE_STRAIN) or where the large-strain (neo-Hookean) balloon has no
    equilibrium at all, beyond its fold or limit pressure (`_without_large_strain_state`).
    """
    voltage = np.asarray(voltage_v, dtype=np.float64)
    apex, pole_strain, hoop_n, m = apex_hencky_m(membrane, pressure_pa, voltage)
    voltage = np.broadcast_to(voltage, apex.shape)
    nu = membrane.poisson_ratio
    thickness_strain = 2.0 * nu / (1.0 - nu) * pole_strain  # plane stress, linear
    status = np.where(hoop_n > 0.0, OK, WRINKLED).astype("<U24")
    unloaded = (np.asarray(pressure_pa) == 0.0) & (voltage == 0.0)
    status[np.broadcast_to(unloaded, status.shape)] = OK
    warnings = []
    wrinkled = status == WRINKLED
    hoop_n = np.where(wrinkled, 0.0, hoop_n)
    if wrinkled.any():
        warnings.append(counted(WRINKLED_WARNING, int(wrinkled.sum()), status.size))
    # Hooke's law stops holding at large strain, and where the real (large-strain) balloon
    # has no equilibrium a finite small-strain answer would be a wrong "ok": both refused.
    status, strained = flag_strain(status, pole_strain, "hencky")
    warnings += strained
    status, gone = _without_large_strain_state(membrane, pressure_pa, voltage, status)
    warnings += gone
    status, bending = flag_bending(status, apex, pressure_pa, voltage, membrane.thickness_m, nu)
    warnings += bending
    radius_m = deflection_m = None
    if profile_points:
        table = voltage_table(nu)
        first_p, first_m = float(np.ravel(pressure_pa)[0]), min(float(np.ravel(m)[0]), table.m_wrinkle)
        radius_m, deflection_m = _profile(membrane, first_p, first_m, profile_points)
    return Prediction(
        model="hencky",
        apex_deflection_m=apex,
        pole_thickness_strain=thickness_strain,
        field_nominal_v_per_m=voltage / membrane.thickness_m,
        field_true_v_per_m=voltage / (membrane.thickness_m * (1.0 - thickness_strain)),
        status=status,
        pole_stretch=1.0 + pole_strain,
        radius_m=radius_m,
        deflection_m=deflection_m,
        warnings=tuple(warnings),
        extra={"hoop_tension_clamp_n_per_m": hoop_n},
    )


def _without_large_strain_state(
    membrane: Membrane, pressure_pa: Any, voltage_v: np.ndarray, status: np.ndarray
) -> tuple[np.ndarray, list[str]]:
    """Return (status, warnings) with "ok" elements where the neo-Hookean balloon has no
    equilibrium (beyond its fold or limit pressure, from the table: microseconds) re-flagged
    "outside_validity"."""
    from dea_bench.model.groups import groups
    from dea_bench.model.lookup import load_table  # the table's statuses: no solve, no cycle

    pressure, phi2 = (np.ravel(np.broadcast_to(g, status.shape)) for g in groups(membrane, pressure_pa, voltage_v))
    large = load_table().evaluate(pressure.astype(np.float64), phi2.astype(np.float64))[2].reshape(status.shape)
    mask = (status == OK) & ((large == BEYOND_SNAP_THROUGH) | (large == BEYOND_LIMIT_PRESSURE))
    if not mask.any():
        return status, []
    text = (
        "no large-strain equilibrium at this load (the neo-Hookean balloon is beyond its snap-through "
        "fold or limit pressure there): the small-strain answer describes no state, outside_validity"
    )
    return np.where(mask, OUTSIDE_VALIDITY, status).astype("<U24"), [counted(text, int(mask.sum()), mask.size)]


def _profile(membrane: Membrane, pressure_pa: float, m: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the deformed (r + u, w) at undeformed r = linspace(0, a), m."""
    a = membrane.radius_m
    rho = np.linspace(0.0, 1.0, points)
    e_t = membrane.youngs_modulus_pa * membrane.thickness_m
    q = pressure_pa * a / e_t
    if q == 0.0:
        return rho * a, np.zeros(points)
    table = voltage_table(membrane.poisson_ratio)
    x1 = float(table.x1(min(m, table.m_max)))
    s0 = (8.0 * x1 * x1) ** (-1.0 / 3.0)
    f, fp, g = universal()(rho * x1)
    _, _, g1 = universal()(x1)
    q13 = q ** (1.0 / 3.0)
    deflection = a * q13 * (g1 - g) / (2.0 * s0 * x1 * x1)
    nu = membrane.poisson_ratio
    radial = s0 * f + m  # elastic radial tension / (E t Q^(2/3))
    hoop = s0 * (f + rho * x1 * fp) + m
    strain_hoop = q13 * q13 * (hoop - nu * radial)
    return a * rho * (1.0 + strain_hoop), deflection
