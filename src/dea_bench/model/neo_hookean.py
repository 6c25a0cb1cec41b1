"""The branch ODE of the incompressible neo-Hookean ideal-dielectric balloon membrane.

Free energy per unit reference volume (Suo's ideal dielectric at fixed voltage),
W(l1, l2) = mu/2 (l1^2 + l2^2 + l1^-2 l2^-2 - 3) - (eps V^2 / 2 H^2) (l1 l2)^2,
mu = E/3. On the undeformed disk (meridian arc length R, clamp at R = a):
r' = l1 cos psi, z' = -l1 sin psi, l2 = r/R, (R W_1)' = W_2 cos psi,
W_1 psi' + W_2 sin psi / R = p l1 l2 / H; pole l1 = l2 = l0, psi = 0; clamp r(a) = a.

In the groups P = p a/(mu H), Phi^2 = eps V^2/(mu H^2) and R/a, the solution is a map
of (P, Phi^2). The equations are invariant under R -> c R, P -> P / c, so one integration
from the pole with P = 1 out to the first R* where l2 = 1 gives the clamped solution of
pressure P = R* for that pole stretch: the branch P(l0; Phi^2) costs one ODE solve and
no root finding. A prediction at given (P, Phi^2) brackets l0 on the stable branch
between the tension-free pole stretch and the limit point (model/stability.py), where
the residual P(l0) - P changes sign once; the fold itself is found by maximisation,
never by waiting for a solver to fail.

This module is the bottom of the full solve: the searches (stability.py) stand on it,
the predictor (full.py) on both; it imports neither.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import dea_bench.model.budget as budget
from dea_bench.model import dop853
from dea_bench.model.ode_events import TerminalEvent, terminal_event

log = logging.getLogger(__name__)

RTOL = 1e-10  # default relative tolerance of the ODE (the reference must be tight)
ATOL = 1e-13
START_FRACTION = 1e-4  # series start radius as a fraction of the pole length scale
R_MAX = 20.0  # the P = 1 integration never needs more (R* = P < 2 on the branch)
ROOT_XTOL = 1e-13  # tolerance on l0 in the branch root finding, absolute ...
ROOT_RTOL = 1e-12  # ... and relative to the strain l0 - 1, whichever is tighter (tiny P)
WATER_RTOL = 1e-13  # relative, on the pole pressure that puts the clamp at R = a (water column)


def _derivs(l1: Any, l2: Any, phi2: float) -> tuple[Any, Any, Any, Any]:
    """Return w1, w2, dw1/dl1, dw1/dl2 of w = W/mu (dimensionless nominal tensions)."""
    inv = 1.0 / (l1 * l2)
    inv2 = inv * inv
    w1 = l1 - inv2 / l1 - phi2 * l1 * l2 * l2
    w2 = l2 - inv2 / l2 - phi2 * l1 * l1 * l2
    w11 = 1.0 + 3.0 * inv2 / (l1 * l1) - phi2 * l2 * l2
    w12 = 2.0 * inv2 * inv - 2.0 * phi2 * l1 * l2
    return w1, w2, w11, w12


def _strain_derivs(e1: float, e2: float, phi2: float) -> tuple[float, float, float, float, float]:
    """Return w1, w2, dw1/dl1, dw1/dl2 and (w2 - w1)/(e2 - e1) at strains e = l - 1.

    The elastic tensions l1 - l1^-3 l2^-2 = l1^-3 l2^-2 (l1^4 l2^2 - 1) are formed with
    expm1/log1p, so they keep their relative precision at strains of 1e-10 (tiny P),
    where l1 - l1^-3 l2^-2 would cancel to a few digits.
    """
    l1, l2 = 1.0 + e1, 1.0 + e2
    log1, log2 = math.log1p(e1), math.log1p(e2)
    inv = 1.0 / (l1 * l2)
    inv2 = inv * inv
    w1 = inv2 / l1 * math.expm1(4.0 * log1 + 2.0 * log2) - phi2 * l1 * l2 * l2
    w2 = inv2 / l2 * math.expm1(2.0 * log1 + 4.0 * log2) - phi2 * l1 * l1 * l2
    w11 = 1.0 + 3.0 * inv2 / (l1 * l1) - phi2 * l2 * l2
    w12 = 2.0 * inv2 * inv - 2.0 * phi2 * l1 * l2
    slope = 1.0 + inv2 * inv + phi2 * l1 * l2  # w2 - w1 = (e2 - e1) * slope, exactly
    return w1, w2, w11, w12, slope


def energy_density(l1: Any, l2: Any, phi2: float) -> Any:
    """Return W/mu: elastic minus electric free energy per reference volume (fixed V)."""
    j2 = (l1 * l2) ** 2
    return 0.5 * (l1 * l1 + l2 * l2 + 1.0 / j2 - 3.0) - 0.5 * phi2 * j2


def pole_tension(l0: Any, phi2: Any) -> Any:
    """Return the equibiaxial nominal tension w1(l0, l0) at the pole (units of mu H)."""
    return l0 - l0**-5 - phi2 * l0**3


def _pole_tension_strain(e0: float, phi2: float) -> float:
    """Return w1(l0, l0) from the strain e0 = l0 - 1 without cancellation."""
    l0 = 1.0 + e0
    return l0**-5 * math.expm1(6.0 * math.log1p(e0)) - phi2 * l0**3


def tension_free_stretch(phi2: float) -> float:
    """Return the smallest l0 >= 1 with zero pole tension (1 at Phi^2 = 0), or NaN.

    w1(l, l) = 0 means Phi^2 = (1 - l^-6)/l^2, which peaks at l = 4^(1/6) with value
    3/4^(4/3) = 0.4725: above it no equibiaxial taut state exists.
    """
    if phi2 <= 0.0:
        return 1.0
    peak = 4.0 ** (1.0 / 6.0)
    if phi2 >= (1.0 - peak**-6) / peak**2:
        return math.nan
    return brentq(lambda stretch: (1.0 - stretch**-6) / stretch**2 - phi2, 1.0, peak, xtol=1e-15)


@dataclass(frozen=True)
class BranchState:
    """One clamped equilibrium on the l0-parametrised branch, dimensionless.

    pressure: P = p a/(mu H) at the clamp plane; apex: d0/a; clamp_stretch: l1 at the clamp; hoop_clamp and
    meridian_clamp: nominal tensions w2, w1 at the clamp (units mu H); pole_tension: w1 at
    the pole; energy: free energy / (mu H a^2); volume: dome volume / a^3 (both only with
    quadrature=True); solution: dense output in sigma = R/frame of the P = 1 frame (with
    dense=True), state [l1 - 1, l2 - 1, psi, z/frame].
    """

    l0: float
    phi2: float
    pressure: float
    apex: float
    clamp_stretch: float
    hoop_clamp: float
    meridian_clamp: float
    pole_tension: float
    energy: float = math.nan
    volume: float = math.nan
    solution: Any = None
    frame: float = 1.0  # the dense solution's abscissa is sigma = R / frame (P = 1 frame R)
    pole_pressure: float = math.nan  # P at the pole (= pressure without a water column)
    water: float = 0.0  # the water group G = rho g a^2/(mu H) the state was solved with
    prestretch: float = 1.0  # lambda_p of the clamp (the stress-free disk has radius a/lambda_p)

    @property
    def scale(self) -> float:
        """R* of the P = 1 frame, equal to P."""
        return self.pressure


def series_start(l0: float, phi2: float, radius: float) -> np.ndarray:
    """Return [l1, l2, psi, z] at small R from the pole series (P = 1 frame).

    psi = k R, l1 = l0 + alpha R^2, l2 = l0 + beta R^2 with k = l0^2 / (2 s), s = w1(l0, l0);
    from r' = l1 cos psi: 3 beta = alpha - l0 k^2/2; from (R w1)' = w2 cos psi with the
    symmetric Hessian (A = w11, B = w12 at the pole): (3A - B) alpha + (3B - A) beta =
    -s k^2/2, so alpha = 3/(8A) ((3B - A) l0 k^2/6 - s k^2/2).
    """
    e1, e2, psi, z = _series_strains(l0 - 1.0, phi2, radius)
    return np.array([1.0 + e1, 1.0 + e2, psi, z])


def _series_coefficients(e0: float, phi2: float) -> tuple[float, float, float]:
    """Return k, alpha, beta of the pole series (see `series_start`)."""
    l0 = 1.0 + e0
    s = _pole_tension_strain(e0, phi2)
    _, _, a11, a12, _ = _strain_derivs(e0, e0, phi2)
    k = l0 * l0 / (2.0 * s)
    alpha = 3.0 / (8.0 * a11) * ((3.0 * a12 - a11) * l0 * k * k / 6.0 - 0.5 * s * k * k)
    beta = (alpha - 0.5 * l0 * k * k) / 3.0
    return k, alpha, beta


def _series_strains(e0: float, phi2: float, radius: float) -> np.ndarray:
    """Return the ODE state [e1, e2, psi, z] (e = l - 1) at small R from the pole series."""
    k, alpha, beta = _series_coefficients(e0, phi2)
    r2 = radius * radius
    return np.array([e0 + alpha * r2, e0 + beta * r2, k * radius, -0.5 * (1.0 + e0) * k * r2])


def _frame(l0: float, phi2: float, clamp_stretch: float = 1.0) -> float:
    """Return the pole length scale, capped at 1: 1/k, or where l2 would reach the clamp's.

    At tiny P the clamp radius of the P = 1 frame is ~P (1e-14 at P = 1e-14), below the
    absolute tolerance of the event location: the integration runs in sigma = R / frame
    (the same equations with the pressure scaled by `frame`), where it is of order 1.
    """
    k, _alpha, beta = _series_coefficients(l0 - 1.0, phi2)
    scale = 1.0 / k
    if beta < 0.0 and l0 > clamp_stretch:
        scale = min(scale, math.sqrt((l0 - clamp_stretch) / -beta))
    return min(scale, 1.0)


def _start_radius(l0: float, phi2: float, start_fraction: float) -> float:
    """Return the series start radius in the P = 1 frame: a fraction of the pole scale."""
    return start_fraction * _frame(l0, phi2)


class _Diverged(Exception):
    """The integration left the real numbers (a trial l0 with no state)."""


def _rhs_factory(
    phi2: float,
    quadrature: bool,
    frame: float,
    count: list[int],
    allowed: int | None,
    limiting: int,
    water_frame: float = 0.0,
):
    """Return the right-hand side in sigma = R/frame of the state [e1, e2, psi, z/frame].

    Written in strains e = l - 1 so that the small differences (l1 cos psi - l2, w2 - w1)
    are formed without cancellation: 1 - cos psi = 2 sin^2(psi/2). In sigma the equations
    are those of the P = 1 frame with the pressure scaled by `frame`. With a water
    column the pressure grows with the depth below the pole, 1 + water_frame * depth (P = 1
    frame units).
    """

    def rhs(radius: float, y: np.ndarray) -> list[float]:
        if allowed is not None and count[0] >= allowed:  # a stiff start must not run for ever
            raise budget.BudgetExceeded(limiting)
        count[0] += 1
        e1, e2, psi = y[0], y[1], y[2]
        # A trial far off the branch (an l0, or a pole pressure whose column crushes the
        # meridian: l <= 0) has no state; it is not an error.
        if not (math.isfinite(psi) and e1 > -1.0 and e2 > -1.0):
            raise _Diverged
        l1, l2 = 1.0 + e1, 1.0 + e2
        w1, w2, w11, w12, slope = _strain_derivs(e1, e2, phi2)
        sin_psi = math.sin(psi)
        versine = 2.0 * math.sin(0.5 * psi) ** 2  # 1 - cos psi
        hoop_gap = (e1 - e2) - l1 * versine  # l1 cos psi - l2
        e2_dot = hoop_gap / radius
        e1_dot = ((e2 - e1) * slope - w2 * versine - w12 * hoop_gap) / (radius * w11)
        load = 1.0 - water_frame * frame * y[3] if water_frame else 1.0  # depth = -z
        psi_dot = (frame * l1 * l2 * load - w2 * sin_psi / radius) / w1
        out = [e1_dot, e2_dot, psi_dot, -l1 * sin_psi]
        if quadrature:
            r = radius * l2
            out.append(2.0 * math.pi * energy_density(l1, l2, phi2) * radius)
            out.append(math.pi * r * r * l1 * sin_psi)
        return out

    return rhs


def _events(phi2: float, clamp_strain: float = 0.0) -> list[TerminalEvent]:
    def clamp(radius: float, y: np.ndarray) -> float:
        return y[1] - clamp_strain  # l2 back to the clamp's stretch (1, or the pre-stretch)

    def meridian_slack(radius: float, y: np.ndarray) -> float:
        return _strain_derivs(y[0], y[1], phi2)[0]

    def turned_over(radius: float, y: np.ndarray) -> float:
        return math.pi - y[2]

    return [terminal_event(event, direction=-1.0) for event in (clamp, meridian_slack, turned_over)]


def integrate_branch(
    l0: float,
    phi2: float,
    *,
    water: float = 0.0,
    rtol: float = RTOL,
    start_fraction: float = START_FRACTION,
    dense: bool = False,
    quadrature: bool = False,
    prestretch: float = 1.0,
) -> BranchState | None:
    """Integrate from the pole at stretch l0 (P = 1 frame, rescaled) to the clamp l2 = 1.

    Returns the clamped state (its P is the clamp radius R*, or with a water column the
    clamp-plane pressure), or None when no taut state with this pole stretch exists
    (pole tension <= 0, the meridian tension vanishes, the meridian turns over, or l2
    never returns to 1). `water` is the group G = rho g a^2/(mu H) (model/water.py): the
    pressure falls by G z/a with the height z above the clamp plane. Every right-hand-side
    evaluation is charged to the active solve budget (model/budget.py), which raises
    BudgetExceeded from inside the integration when it runs out.

    `prestretch` lambda_p: the membrane was stretched equibiaxially by lambda_p before it
    was clamped, so its stress-free disk has radius A = a / lambda_p and the clamp holds
    l2 = lambda_p at R = A (stretches stay relative to the stress-free state, H is its
    thickness). The branch is integrated in units of A and returned in units of a
    (P_a = lambda_p P_A, d0/a = (d0/A)/lambda_p, G_A = G/lambda_p^2).
    """
    if prestretch != 1.0:
        state = _integrate_prestretched(l0, phi2, water, rtol, start_fraction, dense, quadrature, prestretch)
        return state
    if water:
        return _integrate_water(l0, phi2, water, rtol, start_fraction, dense, quadrature, pole_rtol=_pole_rtol(rtol))
    return _integrate_frame(l0, phi2, 0.0, rtol, start_fraction, dense, quadrature)


def _pole_rtol(rtol: float) -> float:
    """The water column's root on the pole pressure, as much tighter than the ODE's `rtol` as
    WATER_RTOL is than RTOL (a root far below the integration's own error buys nothing)."""
    return WATER_RTOL * rtol / RTOL


def _integrate_prestretched(
    l0: float,
    phi2: float,
    water: float,
    rtol: float,
    start_fraction: float,
    dense: bool,
    quadrature: bool,
    prestretch: float,
) -> BranchState | None:
    """Integrate with a pre-stretched clamp in units of A = a/lambda_p, return units of a."""
    if water:
        state = _integrate_water(
            l0,
            phi2,
            water / prestretch**2,
            rtol,
            start_fraction,
            dense,
            quadrature,
            prestretch=prestretch,
            pole_rtol=_pole_rtol(rtol),
        )
    else:
        state = _integrate_frame(l0, phi2, 0.0, rtol, start_fraction, dense, quadrature, prestretch=prestretch)
    if state is None:
        return None
    return replace(
        state,
        pressure=state.pressure * prestretch,
        apex=state.apex / prestretch,
        pole_pressure=state.pole_pressure * prestretch,
        energy=state.energy / prestretch**2,
        volume=state.volume / prestretch**3,
        water=water,
        prestretch=prestretch,
    )


def _integrate_water(
    l0: float,
    phi2: float,
    water: float,
    rtol: float,
    start_fraction: float,
    dense: bool,
    quadrature: bool,
    prestretch: float = 1.0,
    pole_rtol: float = WATER_RTOL,
) -> BranchState | None:
    """Integrate with the water column: find the pole pressure whose clamp lands at R = a.

    With pole pressure P_pole and G = water, the P = 1 frame carries the depth group
    G / P_pole^2 and its clamp radius R* must equal P_pole (the frame's scale); R*/P_pole
    falls as P_pole rises, and at the dry state's P (G = 0) it is below 1 (the water
    only adds pressure below the pole): a bracket on P_pole. Secant steps from a warm
    start first, the bracket and Brent's method where they do not converge; `pole_rtol`
    is the relative accuracy of P_pole. The clamp-plane pressure is P_pole + G d0/a.
    """
    dry = _integrate_frame(l0, phi2, 0.0, rtol, start_fraction, False, False, prestretch=prestretch)
    if dry is None:
        return None

    def at(pole: float, dense: bool = False, quadrature: bool = False) -> BranchState | None:
        return _integrate_frame(
            l0, phi2, water / (pole * pole), rtol, start_fraction, dense, quadrature, prestretch=prestretch
        )

    last: dict[float, BranchState | None] = {}  # the last trial's state, by its pole pressure

    def residual(pole: float) -> float:
        state = at(pole)
        last.clear()
        last[pole] = state
        return 1.0 if state is None else state.pressure / pole - 1.0  # no clamp: R* beyond reach

    # start at the ratio pole/dry of the previous solve at these groups (a warm start:
    # neighbouring l0 of one search have nearly the same ratio), else from the dry state:
    # the column adds G times the depth below the pole, whose weight over the dome is
    # about a quarter of the apex (0.25-0.26 over a = 9-16 mm, 0.8-1.4 kPa, 0-2.5 kV),
    # so the pole pressure is near P_dry / (1 + G d0 / 4 P_dry).
    key = (phi2, water)
    ratio = _WATER_RATIO.get(key, 1.0 / (1.0 + 0.26 * water * dry.apex / dry.pressure))
    found = _water_secant(residual, ratio * dry.pressure, pole_rtol, _WATER_SLOPE.get(key))
    pole = None if found is None else found[0]
    if found is not None and math.isfinite(found[1]):
        _WATER_SLOPE[key] = found[1]
    if pole is None:
        pole = _water_bracketed(residual, ratio, dry.pressure, pole_rtol)
    if pole is None:
        return None
    # The secant's root is its last trial (the state is in hand); a dense or quadrature state
    # is integrated again with those.
    state = last[pole] if pole in last and not (dense or quadrature) else at(pole, dense, quadrature)
    if state is None:
        return None
    if len(_WATER_RATIO) > 1024:
        _WATER_RATIO.clear()
        _WATER_SLOPE.clear()
    _WATER_RATIO[key] = pole / dry.pressure
    return replace(state, pressure=pole + water * state.apex, pole_pressure=pole, water=water, frame=state.frame)


def _water_secant(
    residual: Callable[[float], float], start: float, rtol: float, slope: float | None = None
) -> tuple[float, float] | None:
    """The pole pressure by secant steps from `start` (a warm or dry-apex guess, within ~1e-3),
    and the residual's slope in ln P_pole there; or None when a step leaves the branch or it
    has not converged in a few steps (the bracketed search then decides). Superlinear: ~4
    integrations where the bracket and Brent's method take ~8; with `slope` (the last solve's
    at these groups: it changes little along a search) the first step is Newton's, one
    integration fewer. Returns the last trial, whose step to the next was below rtol (the
    root to rtol, and its state already integrated)."""
    x0 = start
    r0 = residual(x0)
    if r0 == 1.0:  # no clamped state at the guess
        return None
    if r0 == 0.0:
        return x0, math.nan
    x1 = x0 * (1.0 - r0 / slope) if slope is not None and slope != 0.0 else start * (1.0 - 1e-4)
    if not (x1 > 0.0) or x1 == x0:
        x1 = start * (1.0 - 1e-4)
    for _ in range(8):
        r1 = residual(x1)
        if r1 == 1.0 or r1 == r0:
            return None
        log_slope = (r1 - r0) / math.log(x1 / x0)
        x0, x1, r0 = x1, x1 - r1 * (x1 - x0) / (r1 - r0), r1
        if not (x1 > 0.0):
            return None
        if abs(x1 - x0) <= rtol * x1:
            return x0, log_slope
    return None


def _water_bracketed(
    residual: Callable[[float], float], ratio: float, dry_pressure: float, rtol: float
) -> float | None:
    """The pole pressure by a bracket around `ratio` x the dry pressure and Brent's method."""
    high, low = min(dry_pressure, ratio * dry_pressure * (1.0 + 1e-3)), ratio * dry_pressure * (1.0 - 1e-3)
    if not residual(high) < 0.0:
        high = dry_pressure
        if not residual(high) < 0.0:  # even the dry pressure puts no clamp at R = a: no state (a large column)
            return None
    # Widen geometrically (0.1 %, 0.2 %, 0.4 % ... below the guess, then halving): a guess
    # 30 % off (a fold's search steps Phi^2 past the warm starts) costs nine integrations,
    # not the thirty of fixed 1 % steps.
    width = 1e-3
    for _ in range(60):
        if residual(low) > 0.0:
            break
        width *= 2.0
        high, low = low, (ratio * dry_pressure * (1.0 - width) if width < 0.5 else low * 0.5)
    else:
        return None
    return float(brentq(residual, low, high, xtol=1e-300, rtol=rtol, maxiter=200))


_WATER_RATIO: dict[tuple[float, float], float] = {}  # last pole/dry pressure ratio per (Phi^2, G)
_WATER_SLOPE: dict[tuple[float, float], float] = {}  # last d(R*/P_pole)/d ln P_pole per (Phi^2, G)


def water_state_at_pole(
    l0: float,
    phi2: float,
    water: float,
    pole: float,
    dl0_dpole: float,
    *,
    rtol: float,
    mismatch: float,
    max_steps: int = 4,
) -> BranchState | None:
    """The water-column state of pole pressure `pole`: the pole stretch near `l0` whose clamp
    lands at R = a, with its dense solution; None when the steps do not settle.

    The other way round from `integrate_branch(water=...)`, which fixes l0 and searches the
    pole pressure. Here the frame's depth group G / pole^2 is fixed, so each trial l0 is one
    integration whose clamp radius R* must equal `pole`: a Newton step from `l0` on the
    slope `dl0_dpole` (dl0/dP of the dry branch, a table look-up: the column changes it by
    a few per cent), then secant steps. Accepted at |R*/pole - 1| <= `mismatch`: the state
    then has the pole pressure and the water group G to that relative accuracy. For a
    caller that knows the state's pole pressure well (P - G d0/a from a fast apex) and
    needs its shape (a camera): two integrations, where the l0 -> pole search takes five.
    """
    frame_water = water / (pole * pole)
    first = _integrate_frame(l0, phi2, frame_water, rtol, START_FRACTION, False, False)
    if first is None:
        return None
    trials = [(l0, first.pressure)]
    l0_next = l0 + (pole - first.pressure) * dl0_dpole
    for _ in range(max_steps):
        state = _integrate_frame(l0_next, phi2, frame_water, rtol, START_FRACTION, True, False)
        if state is None:
            return None
        if abs(state.pressure / pole - 1.0) <= mismatch:
            return replace(state, pressure=state.pressure + water * state.apex, water=water)
        (l0_a, r_a), (l0_b, r_b) = trials[-1], (l0_next, state.pressure)
        trials.append((l0_b, r_b))
        if r_b == r_a:
            return None
        l0_next = l0_b + (pole - r_b) * (l0_b - l0_a) / (r_b - r_a)
    return None


def _integrate_frame(
    l0: float,
    phi2: float,
    water_frame: float,
    rtol: float,
    start_fraction: float,
    dense: bool,
    quadrature: bool,
    prestretch: float = 1.0,
) -> BranchState | None:
    """Integrate one branch state in the P = 1 frame (with a frame depth group), or None.

    With `prestretch` the clamp is where l2 = lambda_p, and the state is in units of the
    stress-free radius A (converted by `integrate_branch`).
    """
    if not (l0 > 1.0 and _pole_tension_strain(l0 - 1.0, phi2) > 0.0):
        return None
    frame = _frame(l0, phi2, prestretch)
    e0 = l0 - 1.0
    y0 = _series_strains(e0, phi2, start_fraction * frame)
    y0[3] /= frame  # z in units of the frame
    small = min(1.0, 100.0 * e0)  # absolute tolerances follow the strain at tiny P
    atol = ATOL * np.array([small, small, math.sqrt(small), small])
    if quadrature:
        s = energy_density(l0, l0, phi2)
        y0 = np.concatenate([y0, [math.pi * s * start_fraction**2, 0.0]])
        atol = np.concatenate([atol, [ATOL, ATOL]])
    active = budget.active()
    count = [0]
    allowed = None if active is None else active.remaining()
    limiting = 0 if active is None else active.limiting().limit
    rhs = _rhs_factory(phi2, quadrature, frame, count, allowed, limiting, water_frame)
    span = (start_fraction, R_MAX / frame)
    events = _events(phi2, prestretch - 1.0)
    sol = None
    try:
        with np.errstate(all="ignore"):  # a diverging trial l0 is caught by the events
            if dense:  # a profile: the dense solution over the whole meridian
                sol = solve_ivp(rhs, span, y0, method="DOP853", rtol=rtol, atol=atol, events=events, dense_output=True)
                if sol.status != 1 or len(sol.t_events[0]) == 0:
                    return None
                end, sigma = list(sol.y_events[0][0]), float(sol.t_events[0][0])
            else:  # a search's state: the same method in floats, 3-4x faster (model/dop853.py)
                outcome = dop853.integrate(
                    rhs, span[0], y0.tolist(), span[1], rtol=rtol, atol=atol.tolist(), events=events
                )
                if outcome.status != 1 or outcome.event != 0:
                    return None
                end, sigma = outcome.y, outcome.t
    except (_Diverged, ZeroDivisionError, OverflowError):
        # In floats, a trial off the branch can divide by a vanishing tension or overflow
        # where numpy scalars gave inf: no state either way.
        return None
    finally:
        if active is not None:
            active.charge(count[0])
    # sigma is the clamp in the frame's abscissa: R* = P = frame * sigma
    l1_end = 1.0 + float(end[0])
    w1c, w2c, _, _, _ = _strain_derivs(float(end[0]), prestretch - 1.0, phi2)
    energy = volume = math.nan
    if quadrature:  # both integrands are scale-free in sigma: energy ~ R^2, volume ~ R^3
        energy = float(end[4]) / sigma**2
        volume = float(end[5]) / sigma**3
    return BranchState(
        l0=l0,
        phi2=phi2,
        pressure=frame * sigma,
        apex=-float(end[3]) / sigma,
        clamp_stretch=l1_end,
        hoop_clamp=float(w2c),
        meridian_clamp=float(w1c),
        pole_tension=_pole_tension_strain(e0, phi2),
        energy=energy,
        volume=volume,
        solution=sol,
        frame=frame,
        pole_pressure=frame * sigma,
    )


def taut_state(l0: float, phi2: float, *, water: float = 0.0) -> BranchState:
    """Return `integrate_branch(l0, phi2, water=water)`, raising where the branch has no state.

    For the table builders, whose pole stretches are bracketed on the branch already: a
    missing state there is a bug to stop at, not a status to pass on.
    """
    state = integrate_branch(l0, phi2, water=water)
    if state is None:
        raise ArithmeticError(f"no clamped state on the branch at l0 = {l0!r}, Phi^2 = {phi2!r}, G = {water!r}")
    return state


def branch_pressure(
    l0: float,
    phi2: float,
    *,
    water: float = 0.0,
    rtol: float = RTOL,
    start_fraction: float = START_FRACTION,
    prestretch: float = 1.0,
) -> float:
    """Return P(l0; Phi^2) on the branch, or NaN where no taut state has this l0."""
    state = integrate_branch(l0, phi2, water=water, rtol=rtol, start_fraction=start_fraction, prestretch=prestretch)
    return math.nan if state is None else state.pressure


def stretch_xtol(l0: float) -> float:
    """Return the root tolerance on l0 near `l0`: ROOT_XTOL, or ROOT_RTOL (l0 - 1) if tighter.

    At tiny P the strain l0 - 1 is ~P^(2/3) (1e-10 at P = 1e-15): an absolute tolerance
    would leave it unresolved. Floats limit it to ~1e-16 / (l0 - 1) relative in any case.
    """
    return max(min(ROOT_XTOL, ROOT_RTOL * (l0 - 1.0)), 1e-300)


def lower_stretch_bracket(
    pressure: float, phi2: float, *, water: float = 0.0, rtol: float = RTOL, prestretch: float = 1.0
) -> tuple[float, float]:
    """Return (low, high): l0 on the branch with P(low) < pressure, and the step before it.

    P -> 0 as l0 approaches the tension-free stretch, so step towards it geometrically
    (gap / 4 each time). `high` is the previous step if it had a state with P >= pressure
    (NaN otherwise, or when the first step is already below). `low` is NaN when even
    l0 - 1 at the float resolution gives no state below `pressure`.
    """
    base = max(tension_free_stretch(phi2), prestretch)  # a pre-stretched pole starts at lambda_p
    gap = 0.25 * (4.0 ** (1.0 / 6.0) - base) if phi2 > 0 and base < 4.0 ** (1.0 / 6.0) else 0.05
    previous = math.nan
    for _ in range(60):
        l0 = base + gap
        if l0 <= base:  # below the float resolution of the stretch
            break
        p = branch_pressure(l0, phi2, water=water, rtol=rtol, prestretch=prestretch)
        if p < pressure:  # NaN (no state this close to slack) fails it and steps on
            return l0, previous
        previous = l0 if math.isfinite(p) else math.nan
        gap *= 0.25
    return math.nan, previous


def lower_stretch(pressure: float, phi2: float, *, water: float = 0.0, rtol: float = RTOL) -> float:
    """Return an l0 on the branch whose P is below `pressure` (the lower bracket end)."""
    return lower_stretch_bracket(pressure, phi2, water=water, rtol=rtol)[0]


def solve_pole_stretch(
    pressure: float,
    phi2: float,
    upper_l0: float,
    *,
    water: float = 0.0,
    rtol: float = RTOL,
    start_fraction: float = START_FRACTION,
    prestretch: float = 1.0,
) -> float:
    """Return l0 on the stable branch with P(l0; Phi^2) = pressure (0 < P < P_lim).

    `upper_l0` is the limit-point stretch, where P(l0) - pressure > 0; the lower end
    comes from `lower_stretch_bracket`, whose previous step tightens the upper end. The
    residual is guarded: NaN (no state) counts as below. NaN when P is too small for the
    float resolution of l0.
    """
    lower, previous = lower_stretch_bracket(pressure, phi2, water=water, rtol=rtol, prestretch=prestretch)
    if not math.isfinite(lower):
        return math.nan

    def residual(l0: float) -> float:
        p = branch_pressure(l0, phi2, water=water, rtol=rtol, start_fraction=start_fraction, prestretch=prestretch)
        return p - pressure if math.isfinite(p) else -pressure

    upper = previous if previous < upper_l0 else upper_l0  # NaN < x is False
    return brentq(residual, lower, upper, xtol=stretch_xtol(lower), maxiter=200)


@dataclass(frozen=True)
class Profile:
    """A deformed meridian in units of a: rho = R/a, r/a, z/a (z = 0 at the clamp)."""

    rho: np.ndarray
    radius: np.ndarray
    deflection: np.ndarray
    l1: np.ndarray
    l2: np.ndarray


def profile(state: BranchState, points: int) -> Profile:
    """Return the profile of a state integrated with dense=True at `points` R/a values."""
    sigma = state.pole_pressure / state.prestretch / state.frame  # the clamp in the solution's abscissa
    rho = np.linspace(0.0, 1.0, points)
    sol = state.solution
    inner = rho * sigma < sol.t[0]  # inside the series start the pole values hold
    y = sol.sol(np.clip(rho * sigma, sol.t[0], sol.t_events[0][0]))
    l1, l2, z = 1.0 + y[0], 1.0 + y[1], y[3]
    l1 = np.where(inner, state.l0, l1)
    l2 = np.where(inner, state.l0, l2)
    z = np.where(inner, 0.0, z)
    radius = rho * l2 / state.prestretch  # r / a (rho is R / A)
    deflection = (z - z[-1]) / sigma / state.prestretch
    return Profile(rho=rho, radius=radius, deflection=deflection, l1=l1, l2=l2)
