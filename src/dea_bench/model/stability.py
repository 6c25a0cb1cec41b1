"""Where the neo-Hookean balloon has no taut equilibrium: fold, limit pressure, wrinkling.

On the l0-parametrised branch (model/neo_hookean.py) the clamped states at fixed
Phi^2 form a curve P(l0; Phi^2) that rises from 0 (tension-free pole) to a maximum, the
limit pressure P_lim(Phi^2), and falls beyond it (unstable). At fixed P the same curve,
read as Phi^2(l0; P), peaks at the snap-through fold Phi^2_c(P): the fold curve and the
limit-pressure curve are one curve in the (P, Phi^2) plane. Both are found explicitly,
by a coarse scan and a bounded scalar maximisation on l0, never by waiting for a solver
to fail. Wrinkling: the hoop tension at the clamp, w2(l1(a), 1), drops to zero at low
pressure with voltage on; below it the taut solution is not physical.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from dea_bench.model import neo_hookean as nh
from dea_bench.model.membrane import Membrane

MAX_PHI2 = 3.0 / 4.0 ** (4.0 / 3.0)  # 0.4725: above it no equibiaxial taut pole exists
# Near MAX_PHI2 the branch is nearly tension-free, P_lim ~ (MAX_PHI2 - Phi^2)^(5/4) -> 0 and
# the integration slows without bound. Above PHI2_CAP (0.1 % below) no state is resolved:
# such inputs are reported beyond the fold, conservatively (P_lim(PHI2_CAP) = 3.5e-4).
PHI2_CAP = MAX_PHI2 * (1.0 - 1e-3)
UPPER_L0 = 5.0  # the scan's upper end at Phi^2 = 0 (P(l0) peaks near l0 = 2.3)
SCAN_POINTS = 14
L0_XATOL = 1e-7  # the peak value is quadratic in this error: P_lim to ~1e-13


@dataclass(frozen=True)
class LimitPoint:
    """The peak of P(l0) at fixed Phi^2: stretch l0, pressure P, apex d0/a, hoop at clamp."""

    l0: float
    phi2: float
    pressure: float
    apex: float
    hoop_clamp: float


def _upper_l0(phi2: float) -> float:
    """Return the largest l0 with positive pole tension (capped at UPPER_L0)."""
    if phi2 <= 0.0:
        return UPPER_L0
    peak = 4.0 ** (1.0 / 6.0)
    top = UPPER_L0
    if nh.pole_tension(top, phi2) > 0.0:
        return top
    return brentq(lambda stretch: nh.pole_tension(stretch, phi2), peak, top, xtol=1e-14)


@functools.lru_cache(maxsize=4096)
def limit_point(phi2: float, rtol: float = nh.RTOL) -> LimitPoint | None:
    """Return the limit point of the branch at Phi^2 (max of P over l0), or None.

    A coarse scan over the taut l0 range finds the peak's neighbourhood, then a bounded
    Brent maximisation refines it. None when no taut state exists at this Phi^2.
    """
    if not (0.0 <= phi2 <= PHI2_CAP):
        return None
    low = nh.tension_free_stretch(phi2)
    high = _upper_l0(phi2)
    grid = low + (high - low) * (0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, SCAN_POINTS)))[1:-1]
    values = np.array([nh.branch_pressure(float(l0), phi2, rtol=rtol) for l0 in grid])
    if not np.isfinite(values).any():
        return None
    best = int(np.nanargmax(values))
    left = grid[best - 1] if best > 0 else low + 1e-9 * (high - low)
    right = grid[best + 1] if best + 1 < grid.size else grid[best] + 0.5 * (high - grid[best])

    def negative(l0: float) -> float:
        p = nh.branch_pressure(l0, phi2, rtol=rtol)
        return -p if math.isfinite(p) else 0.0  # NaN guard: no state is never the peak

    found = minimize_scalar(negative, bounds=(left, right), method="bounded", options={"xatol": L0_XATOL})
    l0 = float(found.x)
    state = nh.integrate_branch(l0, phi2, rtol=rtol)
    if state is None:
        return None
    return LimitPoint(l0=l0, phi2=phi2, pressure=state.pressure, apex=state.apex, hoop_clamp=state.hoop_clamp)


@functools.lru_cache(maxsize=1)
def unloaded_limit() -> LimitPoint:
    """Return the limit point at V = 0: P_lim(0), the largest pressure with a state."""
    point = limit_point(0.0)
    assert point is not None  # at Phi^2 = 0 the branch always exists
    return point


def limit_pressure_group(phi2: float, rtol: float = nh.RTOL) -> float:
    """Return P_lim(Phi^2), 0 where no taut state exists at any pressure."""
    point = limit_point(float(phi2), rtol)
    return 0.0 if point is None else point.pressure


def fold_group(pressure: float, rtol: float = nh.RTOL) -> float:
    """Return the snap-through fold Phi^2_c(P), NaN at or above P_lim(0)."""
    point = fold_point(pressure, rtol)
    if point is None:
        return MAX_PHI2 if pressure == 0.0 else math.nan
    return point.phi2


@functools.lru_cache(maxsize=4096)
def fold_point(pressure: float, rtol: float = nh.RTOL) -> LimitPoint | None:
    """Return the fold state at P: Phi^2_c(P) and its stretch; None at or above P_lim(0).

    Solves P_lim(Phi^2) = P on [0, PHI2_CAP] (the cap itself below P_lim(PHI2_CAP)):
    P_lim falls monotonically with Phi^2, and each evaluation is an explicit
    maximisation along the branch.
    """
    top = unloaded_limit().pressure
    if not (0.0 < pressure < top):
        return None
    # Below P_lim(PHI2_CAP) the fold lies within 0.1 % of MAX_PHI2: report the cap, a
    # conservative (lower) fold, rather than integrate nearly tension-free branches.
    if limit_pressure_group(PHI2_CAP, rtol) >= pressure:
        return limit_point(PHI2_CAP, rtol)
    # P_lim ~ (MAX_PHI2 - Phi^2)^(5/4) near the top: step the upper bracket in only as far
    # as needed, since the branch there is slow to integrate.
    hi = MAX_PHI2 * (1.0 - 1e-2)
    if limit_pressure_group(hi, rtol) >= pressure:
        hi = PHI2_CAP
    phi2 = brentq(lambda f: limit_pressure_group(f, rtol) - pressure, 0.0, hi, xtol=1e-13)
    return limit_point(phi2, rtol)


def snap_through_voltage(membrane: Membrane, pressure_pa: Any) -> Any:
    """Return the snap-through voltage V_c(p), V (NaN where p >= p_lim(0): no state at all).

    Vectorised over `pressure_pa` by a loop: each element is a full fold computation.
    """
    scale_p, scale_phi2 = nh.group_scales(membrane)
    pressures = np.asarray(pressure_pa, dtype=np.float64)
    folds = np.array([fold_group(float(p) * scale_p) for p in pressures.ravel()])
    out = np.sqrt(folds / scale_phi2)  # NaN stays NaN above p_lim(0)
    return float(out[0]) if pressures.ndim == 0 else out.reshape(pressures.shape)


def limit_pressure(membrane: Membrane, voltage_v: Any) -> Any:
    """Return the limit pressure p_lim(V), Pa (0 where no taut state exists at any p)."""
    scale_p, scale_phi2 = nh.group_scales(membrane)
    voltages = np.asarray(voltage_v, dtype=np.float64)
    out = np.array([limit_pressure_group(float(v) ** 2 * scale_phi2) / scale_p for v in voltages.ravel()])
    return float(out[0]) if voltages.ndim == 0 else out.reshape(voltages.shape)


def wrinkle_pressure_group(phi2: float, rtol: float = nh.RTOL) -> float:
    """Return the smallest P with positive hoop tension at the clamp at this Phi^2.

    0 at Phi^2 = 0; NaN when the whole stable branch is wrinkled (hoop <= 0 up to the
    limit point). The hoop tension rises with l0 on the lower branch, so bracket the
    zero between the tension-free stretch and the limit point.
    """
    if phi2 <= 0.0:
        return 0.0
    point = limit_point(phi2, rtol)
    if point is None or point.hoop_clamp <= 0.0:
        return math.nan

    def hoop(l0: float) -> float:
        state = nh.integrate_branch(l0, phi2, rtol=rtol)
        return -1.0 if state is None else state.hoop_clamp

    # step down in pressure until the clamp is wrinkled: states next to the tension-free
    # pole are slow to integrate, so go no closer than needed
    for fraction in (1e-2, 1e-4, 1e-6):
        low = nh.lower_stretch(fraction * point.pressure, phi2, rtol=rtol)
        if hoop(low) <= 0.0:
            break
    else:
        return 0.0
    l0 = brentq(hoop, low, point.l0, xtol=1e-13)
    return nh.branch_pressure(l0, phi2, rtol=rtol)


@functools.lru_cache(maxsize=4096)
def unloaded_stretch(pressure: float, rtol: float = nh.RTOL) -> float:
    """Return the pole stretch at V = 0 for 0 < P < P_lim(0): the lower bracket at any V.

    P(l0; Phi^2) falls with Phi^2 at fixed l0, so at this l0 every Phi^2 > 0 gives a
    pressure below P: the stable root at (P, Phi^2) lies above it.
    """
    return nh.solve_pole_stretch(pressure, 0.0, unloaded_limit().l0, rtol=rtol)


@dataclass(frozen=True)
class Equilibrium:
    """The answer at (P, Phi^2): status, the taut state (None if there is none), bounds.

    fold: the fold state at this P (None at or above P_lim(0)); the snap-through group
    Phi^2_c(P) is fold.phi2. limit: the limit point at this Phi^2 (P_lim(Phi^2)).
    """

    status: str
    state: nh.BranchState | None
    fold: LimitPoint | None
    limit: LimitPoint | None


def equilibrium(
    pressure: float,
    phi2: float,
    *,
    rtol: float = nh.RTOL,
    start_fraction: float = nh.START_FRACTION,
    dense: bool = False,
    quadrature: bool = False,
) -> Equilibrium:
    """Solve the clamped neo-Hookean balloon at (P, Phi^2) with its status.

    Beyond the fold (Phi^2 >= Phi^2_c(P)) or the limit pressure (P >= P_lim(0)) no state
    exists and none is returned. Otherwise the stable root is bracketed between the V = 0
    stretch at this P and the fold stretch, where P(l0) - P changes sign exactly once.
    """
    from dea_bench.model.result import BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED

    limit = limit_point(phi2, rtol) if phi2 > 0.0 else unloaded_limit()
    if pressure == 0.0:
        return Equilibrium(OK if phi2 == 0.0 else WRINKLED, None, None, limit)
    fold = fold_point(pressure, rtol)
    if fold is None:
        return Equilibrium(BEYOND_LIMIT_PRESSURE, None, None, limit)
    if phi2 >= fold.phi2:
        return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
    low = unloaded_stretch(pressure, rtol)
    l0 = low
    if phi2 > 0.0:

        def residual(stretch: float) -> float:
            p = nh.branch_pressure(stretch, phi2, rtol=rtol, start_fraction=start_fraction)
            return p - pressure if math.isfinite(p) else -pressure  # NaN guard: no state is below

        top = residual(fold.l0)
        if not top > 0.0:  # within round-off of the fold: no bracket, so no state claimed
            return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
        l0 = brentq(residual, low, fold.l0, xtol=nh.ROOT_XTOL, maxiter=200)
    state = nh.integrate_branch(l0, phi2, rtol=rtol, start_fraction=start_fraction, dense=dense, quadrature=quadrature)
    if state is None:  # cannot happen on a bracketed root; refuse rather than guess
        return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
    return Equilibrium(WRINKLED if state.hoop_clamp <= 0.0 else OK, state, fold, limit)
