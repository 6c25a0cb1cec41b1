"""Where the neo-Hookean balloon has no taut equilibrium: fold, limit pressure, wrinkling.

On the l0-parametrised branch (model/neo_hookean.py) the clamped states at fixed
Phi^2 form a curve P(l0; Phi^2) that rises from 0 (tension-free pole) to a maximum, the
limit pressure P_lim(Phi^2), and falls beyond it (unstable). At fixed P the same curve,
read as Phi^2(l0; P), peaks at the snap-through fold Phi^2_c(P): the fold curve and the
limit-pressure curve are one curve in the (P, Phi^2) plane. Both are found explicitly,
by a coarse scan and a bounded scalar maximisation on l0, never by waiting for a solver
to fail. Wrinkling: the hoop tension at the clamp, w2(l1(a), 1), drops to zero at low
pressure with voltage on; below it the taut solution is not physical, and the answer
for a wrinkled input is the taut state on the wrinkling boundary at the same pressure
(the largest voltage with a taut clamp), flagged "wrinkled" (the table does the same).

Every solve runs under a budget of ODE evaluations (model/budget.py): a stiff corner
of the input space ends in status "not_converged" with what was reached, never a hang.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize_scalar

import dea_bench.model.budget as budget
import dea_bench.model.neo_hookean as nh
from dea_bench.model.groups import group_scales, water_group
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import (
    BEYOND_LIMIT_PRESSURE,
    BEYOND_SNAP_THROUGH,
    NOT_CONVERGED,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
)

MAX_PHI2 = 3.0 / 4.0 ** (4.0 / 3.0)  # 0.4725: above it no equibiaxial taut pole exists
# Near MAX_PHI2 the branch is nearly tension-free, P_lim ~ (MAX_PHI2 - Phi^2)^(5/4) -> 0 and
# the integration slows without bound. Above PHI2_CAP (0.1 % below) no state is resolved:
# such inputs are reported beyond the fold, conservatively (P_lim(PHI2_CAP) = 3.5e-4).
PHI2_CAP = MAX_PHI2 * (1.0 - 1e-3)
UPPER_L0 = 5.0  # the scan's upper end at Phi^2 = 0 (P(l0) peaks near l0 = 2.3)
SCAN_POINTS = 14
L0_XATOL = 1e-7  # the peak value is quadratic in this error: P_lim to ~1e-13
FOLD_STEPS = 8  # Newton steps on the fold from the table's (`_fold_by_newton`)
FOLD_XTOL = 1e-13  # on Phi^2_c, as the bracketed root's
SLOPE_STEP = 1e-6  # of Phi^2, for dP/dPhi^2 at the peak: its error ~1e-6 of the slope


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


def _cached(function: Any) -> Any:
    """Cache a function of (value, rtol, water) on floats, however the call is spelt.

    (lru_cache alone keys f(x) and f(x, rtol) apart, so the same limit point was solved
    twice by callers that spelt the call differently.)
    """
    cached = functools.lru_cache(maxsize=4096)(function)

    @functools.wraps(function)
    def call(value: float, rtol: float = nh.RTOL, water: float = 0.0) -> Any:
        return cached(float(value), float(rtol), float(water))

    call.cache_clear = cached.cache_clear  # type: ignore[attr-defined]
    return call


@_cached
def limit_point(phi2: float, rtol: float = nh.RTOL, water: float = 0.0) -> LimitPoint | None:
    """Return the limit point of the branch at Phi^2 (max of P over l0), or None.

    Started from the nearest peak found so far (within _NEAR_PHI2: a fold's search closes
    in on its Phi^2), two parabolas find it in seven branch states (`_peak_near`). Else a
    coarse scan over the taut l0 range finds the peak's neighbourhood and a bounded Brent
    maximisation refines it; with a water column (group `water`) the peak moves only a
    little from the dry one (second order in the column), so the start is the dry peak and
    the fallback a window around it. None when no taut state exists at this Phi^2.
    """
    return _limit_point(phi2, rtol, water)


def _limit_point(phi2: float, rtol: float, water: float, start: float | None = None) -> LimitPoint | None:
    """`limit_point`, its parabolas started from `start` (an l0 near the peak) when given."""
    if not (0.0 <= phi2 <= PHI2_CAP):
        return None
    low = nh.tension_free_stretch(phi2)
    high = _upper_l0(phi2)

    def pressure_at(l0: float) -> float:
        return nh.branch_pressure(l0, phi2, water=water, rtol=rtol)

    def negative(l0: float) -> float:
        p = pressure_at(l0)
        return -p if math.isfinite(p) else 0.0  # NaN guard: no state is never the peak

    guess = start if start is not None else _nearest_peak(phi2, rtol, water)
    if guess is None and not water:
        guess = _table_peak(phi2)
    if guess is None and water:  # the dry peak (from the table's start), then the column's from it
        dry = limit_point(phi2, rtol)
        if dry is None:
            return None
        guess = dry.l0
    l0 = None if guess is None else _peak_near(negative, guess, low, high)
    if l0 is None:
        l0 = _searched_peak(negative, phi2, rtol, water, low, high)
    if l0 is None:
        return None
    state = nh.integrate_branch(l0, phi2, water=water, rtol=rtol)
    if state is None:
        return None
    peaks = _PEAKS.setdefault((rtol, water), [])
    if len(peaks) > 256:
        peaks.clear()
    peaks.append((phi2, l0))
    return LimitPoint(l0=l0, phi2=phi2, pressure=state.pressure, apex=state.apex, hoop_clamp=state.hoop_clamp)


# The peaks found so far per (rtol, water): (Phi^2, l0). A fold's search asks for P_lim at
# a run of Phi^2 that close in on the fold; the last peak is the next one's start.
_PEAKS: dict[tuple[float, float], list[tuple[float, float]]] = {}
# A peak is a start within this of Phi^2: its l0 moves by about -1 per unit Phi^2 (0.3-0.45),
# so 0.02 is ~5 % of the gap l0 - low, which the first parabola (2 % wide) walks in two shifts.
_NEAR_PHI2 = 0.02


def _nearest_peak(phi2: float, rtol: float, water: float) -> float | None:
    """Return the l0 of the peak found nearest `phi2` (within _NEAR_PHI2), or None."""
    peaks = _PEAKS.get((rtol, water), [])
    if not peaks:
        return None
    near_phi2, l0 = min(peaks, key=lambda peak: abs(peak[0] - phi2))
    return l0 if abs(near_phi2 - phi2) <= _NEAR_PHI2 else None


def _peak_near(negative: Any, guess: float, low: float, high: float) -> float | None:
    """Return the minimiser of `negative` (l0) near `guess` by two parabolas, or None where
    the points leave (low, high), a value is missing or the parabola is not a minimum.

    The column's peak lies a few per cent of the gap l0 - low from the dry one. A parabola
    through points 2 % of the gap apart puts the vertex within ~1e-4 of the gap (the cubic
    term), a second one 0.1 % apart within ~1e-6: P_lim then to ~1e-12, while the second
    difference (~1e-6 P) stays far above the integration's noise. Seven branch evaluations
    where a bounded search to L0_XATOL takes ~32 (it chases the noise on the flat top).
    """
    x, gap = guess, guess - low
    for width, shifts in ((0.02 * gap, 4), (1e-3 * gap, 1)):
        for _ in range(shifts + 1):
            points = (x - width, x, x + width)
            if not (low < points[0] and points[2] < high):
                return None
            below, centre, above = (float(negative(point)) for point in points)
            curvature = below + above - 2.0 * centre
            if not (below < 0.0 and centre < 0.0 and above < 0.0 and curvature > 0.0):
                return None
            vertex = x - 0.5 * width * (above - below) / curvature
            if abs(vertex - x) <= width:  # bracketed: the parabola is to be trusted
                break
            x = x + math.copysign(2.0 * width, vertex - x)  # walk downhill and fit again
        else:
            return None
        x = vertex
    return x


def _searched_peak(negative: Any, phi2: float, rtol: float, water: float, low: float, high: float) -> float | None:
    """The peak's l0 the long way, or None: with a column a bounded search in a window about
    the dry peak (None where the dry branch has none), else, or where the peak is not in
    that window, a scan of the whole taut range."""
    if water:
        dry = limit_point(phi2, rtol)
        if dry is None:
            return None
        left, right = dry.l0 - 0.2 * (dry.l0 - low), min(dry.l0 + 0.5 * (dry.l0 - low), high)
        found = minimize_scalar(negative, bounds=(left, right), method="bounded", options={"xatol": L0_XATOL})
        edge = 0.01 * (right - left)
        if left + edge < found.x < right - edge:
            return float(found.x)
    found = _scan_peak(negative, low, high)
    return None if found is None else float(found.x)


def _scan_peak(negative: Any, low: float, high: float) -> Any:
    """Return the bounded minimiser of `negative` over (low, high) after a coarse scan."""
    grid = low + (high - low) * (0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, SCAN_POINTS)))[1:-1]
    values = np.array([-negative(float(l0)) for l0 in grid])
    values[values == 0.0] = np.nan
    if not np.isfinite(values).any():
        return None
    best = int(np.nanargmax(values))
    left = grid[best - 1] if best > 0 else low + 1e-9 * (high - low)
    right = grid[best + 1] if best + 1 < grid.size else grid[best] + 0.5 * (high - grid[best])
    return minimize_scalar(negative, bounds=(left, right), method="bounded", options={"xatol": L0_XATOL})


@functools.lru_cache(maxsize=64)
def unloaded_limit(water: float = 0.0) -> LimitPoint:
    """Return the limit point at V = 0: P_lim(0), the largest pressure with a state."""
    point = limit_point(0.0, nh.RTOL, water)
    assert point is not None  # at Phi^2 = 0 the branch always exists
    return point


def limit_pressure_group(phi2: float, rtol: float = nh.RTOL, water: float = 0.0) -> float:
    """Return P_lim(Phi^2), 0 where no taut state exists at any pressure."""
    point = limit_point(float(phi2), rtol, water)
    return 0.0 if point is None else point.pressure


def fold_group(pressure: float, rtol: float = nh.RTOL, water: float = 0.0) -> float:
    """Return the snap-through fold Phi^2_c(P), NaN at or above P_lim(0)."""
    point = fold_point(pressure, rtol, water)
    if point is None:
        return MAX_PHI2 if pressure == 0.0 else math.nan
    return point.phi2


@_cached
def fold_point(pressure: float, rtol: float = nh.RTOL, water: float = 0.0) -> LimitPoint | None:
    """Return the fold state at P: Phi^2_c(P) and its stretch; None at or above P_lim(0).

    First Newton's method from the fast table's fold (`_fold_by_newton`); where it gives
    up, solves P_lim(Phi^2) = P on [0, PHI2_CAP] (the cap itself below P_lim(PHI2_CAP)):
    P_lim falls monotonically with Phi^2, and each evaluation is an explicit
    maximisation along the branch. With a water column the bracket starts at the dry
    fold (the column raises P_lim, so the fold lies above it) and steps up.
    """
    point = _fold_by_newton(pressure, rtol, water) if pressure > 0.0 else None
    if point is not None:
        return point
    top = unloaded_limit(water).pressure
    if not (0.0 < pressure < top):
        return None

    def residual(f: float) -> float:
        return limit_pressure_group(f, rtol, water) - pressure

    # P_lim ~ (MAX_PHI2 - Phi^2)^(5/4) near the top: step the upper bracket in only as far
    # as needed, since the branch there is slow to integrate (with a column, at the cap:
    # seconds per state, so the cap is tried only where the steps found no fold below it;
    # P_lim falls with Phi^2, so a fold below the cap means P_lim(cap) < P).
    lo, hi = 0.0, MAX_PHI2 * (1.0 - 1e-2)
    if water:
        dry = fold_point(pressure, rtol) if pressure < unloaded_limit().pressure else None
        lo = 0.0 if dry is None else dry.phi2
        step = 0.02 * (hi - lo)
        while lo + step < hi and residual(lo + step) > 0.0:
            lo, step = lo + step, 2.0 * step
        hi = min(lo + step, hi)
    if residual(hi) >= 0.0:
        # Below P_lim(PHI2_CAP) the fold lies within 0.1 % of MAX_PHI2: report the cap, a
        # conservative (lower) fold, rather than integrate nearly tension-free branches.
        if limit_pressure_group(PHI2_CAP, rtol, water) >= pressure:
            return limit_point(PHI2_CAP, rtol, water)
        hi = PHI2_CAP
    phi2 = brentq(residual, lo, hi, xtol=1e-13)
    return limit_point(phi2, rtol, water)


def _fold_by_newton(pressure: float, rtol: float, water: float) -> LimitPoint | None:
    """The fold at P by Newton's method on P_lim(Phi^2) = P from the fast table's fold, or None.

    The slope is the branch's dP/dPhi^2 at the peak's l0 (the envelope theorem: dP/dl0 = 0
    there): one branch state per step besides the peak's seven, and each peak started from
    the last. None, for the bracketed search instead, without the table, where a step leaves
    the bracket its residuals have set, a peak is missing or the steps do not settle. (Where
    P_lim(Phi^2) = P is met, P is below P_lim(0): P_lim falls with Phi^2.)
    """
    start = _table_fold(pressure, water)
    if start is None:
        return None
    phi2, l0 = start
    point = _limit_point(phi2, rtol, water, l0)
    low, high = 0.0, PHI2_CAP
    for _ in range(FOLD_STEPS):
        if point is None:
            return None
        residual = point.pressure - pressure
        low, high = (phi2, high) if residual > 0.0 else (low, phi2)
        below = nh.branch_pressure(point.l0, phi2 - SLOPE_STEP, water=water, rtol=rtol)
        slope = (point.pressure - below) / SLOPE_STEP
        if not slope < 0.0:
            return None
        step = -residual / slope
        if abs(step) <= FOLD_XTOL:
            return point
        phi2 += step
        if not low < phi2 < high:
            return None
        point = limit_point(phi2, rtol, water)
    return None


def _table() -> Any:
    """The fast table (model/lookup.py) for the searches' starts, or None (while it is being built)."""
    from dea_bench.model.lookup import load_table

    try:
        return load_table()
    except OSError:
        return None


def _table_fold(pressure: float, water: float) -> tuple[float, float | None] | None:
    """(Phi^2, l0) to start the fold at P from: the fast table's fold (with the column, its
    fold) and the dry peak's l0 there (`_table_peak`; None with the column), or None (no
    table, or no fold in it below the top 1 %, where the branch is slow to integrate and the
    bracketed search caps it)."""
    table = _table()
    if table is None:
        return None
    if water:
        from dea_bench.model.water import water_fold

        phi2 = water_fold(table, pressure, water)
        dry = table.limit.scalar(phi2) if 0.0 < phi2 < table.phi2_cap else math.nan
    else:
        dry = pressure
        phi2 = table.evaluate_scalar(pressure, 0.0)[3] if 0.0 < pressure < table.p_top else math.nan
    if not (0.0 < phi2 < MAX_PHI2 * (1.0 - 1e-2) and 0.0 < dry < table.p_top):
        return None
    # (With the column its first peak starts from the dry one, itself from the table's start.)
    return phi2, None if water else _table_peak(phi2)


def _table_peak(phi2: float) -> float | None:
    """The l0 of the dry peak at Phi^2 by the fast table, to start the parabolas from (None
    without the table).

    Up to the crossover (P_lim >= P*) the table's fold state at P_lim(Phi^2). Above it the
    table holds taut states up to the wrinkling boundary only; there the peak's height above
    the tension-free stretch goes nearly as sqrt(MAX_PHI2 - Phi^2) (its ratio to it is
    1.05 at Phi^2 = 0.2, 0.90-0.92 at 0.4-0.46), so the ratio at the crossover's fold state
    carries it on: within ~15 % of the gap l0 - low, which the parabolas walk (or refuse,
    and the scan takes over).
    """
    table = _table()
    if table is None or not 0.0 <= phi2 < table.phi2_cap:
        return None
    limit = min(table.limit.scalar(phi2), table.p_top * (1.0 - 1e-12))
    if not 0.0 < limit:
        return None
    if limit >= table.p_star:
        return float(table.evaluate_scalar(limit, phi2)[1])
    fold = table.evaluate_scalar(table.p_star, 0.0)[3]
    stretch = table.evaluate_scalar(table.p_star, fold)[1]
    ratio = (stretch - nh.tension_free_stretch(fold)) / math.sqrt(MAX_PHI2 - fold)
    return nh.tension_free_stretch(phi2) + ratio * math.sqrt(MAX_PHI2 - phi2)


def snap_through_voltage(membrane: Membrane, pressure_pa: Any, *, water_column: bool = False) -> Any:
    """Return the snap-through voltage V_c(p), V (NaN where p >= p_lim(0): no state at all).

    Vectorised over `pressure_pa` by a loop: each element is a full fold computation
    (seconds with the water column: `p` is then the clamp-plane pressure).
    """
    scale_p, scale_phi2 = group_scales(membrane)
    water = _water_group(membrane, water_column)
    pressures = np.asarray(pressure_pa, dtype=np.float64)
    folds = np.array([fold_group(float(p) * scale_p, nh.RTOL, water) for p in pressures.ravel()])
    out = np.sqrt(folds / scale_phi2)  # NaN stays NaN above p_lim(0)
    return float(out[0]) if pressures.ndim == 0 else out.reshape(pressures.shape)


def limit_pressure(membrane: Membrane, voltage_v: Any, *, water_column: bool = False) -> Any:
    """Return the limit pressure p_lim(V), Pa (0 where no taut state exists at any p).

    With the water column it is the clamp-plane pressure at the limit point.
    """
    scale_p, scale_phi2 = group_scales(membrane)
    water = _water_group(membrane, water_column)
    voltages = np.asarray(voltage_v, dtype=np.float64)
    out = np.array(
        [limit_pressure_group(float(v) ** 2 * scale_phi2, nh.RTOL, water) / scale_p for v in voltages.ravel()]
    )
    return float(out[0]) if voltages.ndim == 0 else out.reshape(voltages.shape)


def clear_caches() -> None:
    """Forget every limit point, fold, boundary and peak found so far (a fresh solve, timed)."""
    for cached in (limit_point, fold_point, taut_boundary, unloaded_stretch, unloaded_limit):
        cached.cache_clear()
    _PEAKS.clear()


def _water_group(membrane: Membrane, water_column: bool) -> float:
    return water_group(membrane) if water_column else 0.0


@functools.lru_cache(maxsize=1)
def crossover() -> LimitPoint:
    """Return the fold state whose clamp hoop tension is zero: (P*, Phi^2*).

    Below P* the stable branch wrinkles before it folds; above Phi^2* the whole stable
    branch at that Phi^2 is wrinkled.
    """

    def hoop(phi2: float) -> float:
        point = limit_point(phi2)
        assert point is not None  # 0.05 <= Phi^2 <= 0.4 < PHI2_CAP
        return point.hoop_clamp

    point = limit_point(brentq(hoop, 0.05, 0.4, xtol=1e-12))
    assert point is not None
    return point


def _hoop(l0: float, phi2: float, rtol: float, water: float = 0.0) -> tuple[float, nh.BranchState | None]:
    """Return the clamp hoop tension at (l0, Phi^2), -1 where no taut state exists."""
    state = nh.integrate_branch(l0, phi2, water=water, rtol=rtol)
    return (-1.0 if state is None else state.hoop_clamp), state


def wrinkle_state(
    phi2: float, upper_l0: float | None = None, rtol: float = nh.RTOL, water: float = 0.0
) -> nh.BranchState | None:
    """Return the state at Phi^2 > 0 with zero hoop tension at the clamp, or None.

    The hoop tension rises with l0 and is negative next to the tension-free pole, so
    step towards that pole (gap / 4) until it is <= 0 and, without `upper_l0` (an l0
    known to have positive hoop tension, e.g. the limit point's), step away from it
    (gap x 2) until it is > 0; then bracket the zero. The steps stop at gaps comparable
    with the pole's own strain, before the nearly slack states that are stiff to
    integrate. None when no l0 below `tension_free` + 4 gives a taut clamp, or (without
    `upper_l0`) when the zero lies beyond the limit point (P falls with l0 there: the
    whole stable branch is wrinkled).
    """
    base = nh.tension_free_stretch(phi2)
    top = _upper_l0(phi2)
    guess = _table_boundary(phi2) if upper_l0 is not None else None
    # With an upper bracket: secant steps from the table's boundary state, within (base, upper_l0).
    if guess is not None and upper_l0 is not None:
        found = _root_near(
            lambda x: _hoop(x, phi2, rtol, water)[0],
            guess,
            1e-3 * (guess - base),
            base,
            upper_l0,
            nh.stretch_xtol(base),
        )
        if found is not None:
            return nh.integrate_branch(found, phi2, water=water, rtol=rtol)
    # at small Phi^2 the zero sits at l0 - base ~ 0.23 Phi^2 (the small-strain limit):
    # start one step above it rather than step down from far away
    gap = min(0.25 * (4.0 ** (1.0 / 6.0) - base), phi2)
    high = upper_l0
    low = math.nan
    for _ in range(60):
        hoop, _state = _hoop(base + gap, phi2, rtol, water)
        if hoop <= 0.0:
            low = base + gap
            break
        high = base + gap if high is None else min(high, base + gap)
        gap *= 0.25
    if not math.isfinite(low):
        return None
    grow = gap
    while high is None:
        grow *= 2.0
        if base + grow >= top:
            return None
        hoop, _state = _hoop(base + grow, phi2, rtol, water)
        if hoop > 0.0:
            high = base + grow
        else:
            low = base + grow
    l0 = brentq(lambda x: _hoop(x, phi2, rtol, water)[0], low, high, xtol=nh.stretch_xtol(low), maxiter=200)
    state = nh.integrate_branch(l0, phi2, water=water, rtol=rtol)
    if state is not None and upper_l0 is None:
        beyond = nh.integrate_branch(l0 + 1e-6 * (l0 - base), phi2, water=water, rtol=rtol)
        if beyond is None or not beyond.pressure > state.pressure:  # past the limit point
            return None
    return state


def _root_near(function: Any, guess: float, width: float, low: float, high: float, xtol: float) -> float | None:
    """The root of the rising `function` in (low, high) by secant steps from `guess` and
    `guess + width`, finished by a bracketed root on the bracket they found; None where a
    step leaves (low, high) or no bracket is found (the caller's own search instead).

    From a start ~1e-3 of the gap off (the fast table's state), four or five branch states
    where the bracketed root over the whole range takes a dozen.
    """
    x0, x1 = guess, guess + width
    if not (low < x0 < high and low < x1 < high):
        return None
    f0, f1 = float(function(x0)), float(function(x1))
    below, above = -math.inf, math.inf  # the largest x seen with f < 0, the smallest with f > 0
    for _ in range(ROOT_STEPS):
        for x, f in ((x0, f0), (x1, f1)):
            if f == 0.0:
                return x
            if f < 0.0:
                below = max(below, x)
            else:
                above = min(above, x)
        if f1 == f0 or not (math.isfinite(f0) and math.isfinite(f1)):
            break
        x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
        if abs(x2 - x1) <= xtol:
            return x2
        if not low < x2 < high:
            return None
        x0, f0, x1, f1 = x1, f1, x2, float(function(x2))
    if not (math.isfinite(below) and math.isfinite(above) and below < above):
        return None
    return float(brentq(function, below, above, xtol=xtol, maxiter=200))


def _table_boundary(phi2: float) -> float | None:
    """The l0 of the dry wrinkling boundary at Phi^2 by the fast table (with a column, its
    boundary's l0 is the dry one's at the effective pressure, ~1e-3 off): a start, or None
    (no table, or no boundary at this Phi^2 below the crossover)."""
    table = _table()
    if table is None or not phi2 > 0.0:
        return None
    top = table.p_star * (1.0 - 1e-12)
    if not phi2 < table.wrinkle_scalar(top):
        return None
    pressure = brentq(lambda p: table.wrinkle_scalar(p) - phi2, 1e-12 * top, top, xtol=1e-15, rtol=1e-13)
    return float(table.evaluate_scalar(pressure, phi2)[1])


@_cached
def taut_boundary(phi2: float, rtol: float = nh.RTOL, water: float = 0.0) -> nh.BranchState | None:
    """Return the wrinkling state on the stable branch at Phi^2 > 0 (cached), or None.

    None when the whole stable branch is wrinkled (no taut state at any pressure).
    """
    point = limit_point(phi2, rtol, water)
    if point is None or point.hoop_clamp <= 0.0:
        return None
    return wrinkle_state(phi2, point.l0, rtol, water)


def wrinkle_pressure_group(phi2: float, rtol: float = nh.RTOL, water: float = 0.0) -> float:
    """Return the smallest P with positive hoop tension at the clamp at this Phi^2.

    0 at Phi^2 = 0; NaN when the whole stable branch is wrinkled (hoop <= 0 up to the
    limit point).
    """
    if phi2 <= 0.0:
        return 0.0
    state = taut_boundary(phi2, rtol, water)
    return math.nan if state is None else state.pressure


BOUNDARY_RTOL = 1e-9  # on Phi^2_wr^(3/2) at fixed P: the ODE tolerance makes P_wr noisy below it
WRINKLE_STEPS = 8  # Newton steps on the boundary from the table's (`_wrinkle_by_newton`)
ROOT_STEPS = 8  # secant steps from a table's start (`_root_near`), then the bracket they found


def wrinkle_boundary(
    pressure: float,
    phi2_max: float,
    rtol: float = nh.RTOL,
    known: nh.BranchState | None = None,
    water: float = 0.0,
) -> nh.BranchState | None:
    """Return the taut state at P on the wrinkling boundary, Phi^2_wr(P) <= phi2_max.

    First Newton's method in (l0, Phi^2) from the fast table's boundary
    (`_wrinkle_by_newton`); where it gives up: for 0 < P < P* the boundary Phi^2_wr(P) is
    the root of P_wr(Phi^2) = P, P_wr rising from 0; it is solved in s = Phi^2^(3/2), in
    which P_wr is nearly linear at small P (Phi^2_wr ~ P^(2/3)); a secant guess from the top
    end tightens the bracket first.
    The caller makes sure P <= P_wr(phi2_max) (or that the whole branch at phi2_max is
    wrinkled, P_wr = NaN, which counts as above). `known`: the boundary state at
    phi2_max if the caller has it (saves one search).
    """
    found = _wrinkle_by_newton(pressure, phi2_max, rtol, water)
    if found is not None:
        return found
    top = phi2_max
    s_top = top**1.5
    nearest: list[Any] = [math.inf, None]  # |P_wr - P| and the state, closest so far
    seen: dict[float, float] = {}

    def residual(s: float) -> float:
        if s not in seen:
            seen[s] = _boundary_residual(s)
        return seen[s]

    def _boundary_residual(s: float) -> float:
        if s <= 0.0:
            return -pressure  # no wrinkling without voltage
        if s == s_top and known is not None:
            state: nh.BranchState | None = known
        else:
            state = wrinkle_state(s ** (2.0 / 3.0), rtol=rtol, water=water)
        if state is None:
            return 10.0 * pressure  # the whole stable branch wrinkled: P_wr counts as above
        if abs(state.pressure - pressure) < nearest[0]:
            nearest[:] = [abs(state.pressure - pressure), state]
        return state.pressure - pressure

    low, high = 0.0, s_top
    f_high = residual(s_top)
    if 0.0 < f_high < 10.0 * pressure:
        guess = s_top * pressure / (f_high + pressure)  # P_wr ~ s: the secant through 0
        for _ in range(4):  # walk the guess down until it brackets from below
            if residual(guess) < 0.0:
                low = guess
                break
            high, guess = guess, guess * 0.7
    # s ~ P: a relative tolerance only, at the ODE's own noise in P_wr (~1e-9)
    brentq(residual, low, high, xtol=1e-300, rtol=BOUNDARY_RTOL, maxiter=200)
    return nearest[1]


def _wrinkle_by_newton(pressure: float, phi2_max: float, rtol: float, water: float) -> nh.BranchState | None:
    """The wrinkling boundary's state at P by Newton's method in (l0, Phi^2) on P(l0, Phi^2) = P
    and a zero hoop tension at the clamp, from the fast table's boundary; or None (no table
    or no boundary in it, a step that leaves the taut range or 0 < Phi^2 <= phi2_max, a state
    past the limit point, steps that do not settle), for the nested bracketed search.

    Three branch states a step (forward differences 1e-7 of the gap and of Phi^2: the
    slopes to ~1e-4, well within what Newton's steps need), where the nested search takes a
    dozen per trial Phi^2. Settled when a step moves Phi^2 by less than BOUNDARY_RTOL of it
    and l0 by less than BOUNDARY_RTOL of its gap: the state is the bracketed search's to
    its own tolerance.
    """
    start = _table_wrinkle(pressure, water)
    if start is None:
        return None
    phi2, l0 = start
    for _ in range(WRINKLE_STEPS):
        base = nh.tension_free_stretch(phi2) if 0.0 < phi2 <= phi2_max else math.nan
        if not l0 > base:  # (NaN: Phi^2 left its range)
            return None
        d_l0, d_phi2 = 1e-7 * (l0 - base), 1e-7 * phi2
        states = [
            nh.integrate_branch(x, f, water=water, rtol=rtol)
            for x, f in ((l0, phi2), (l0 + d_l0, phi2), (l0, phi2 - d_phi2))
        ]
        if any(state is None for state in states):
            return None
        state, along, across = states
        assert state is not None and along is not None and across is not None
        jacobian = np.array(
            [
                [(along.pressure - state.pressure) / d_l0, (state.pressure - across.pressure) / d_phi2],
                [(along.hoop_clamp - state.hoop_clamp) / d_l0, (state.hoop_clamp - across.hoop_clamp) / d_phi2],
            ]
        )
        if not jacobian[0, 0] > 0.0 or np.linalg.det(jacobian) == 0.0:  # past the limit point (or singular)
            return None
        step_l0, step_phi2 = np.linalg.solve(jacobian, [state.pressure - pressure, state.hoop_clamp])
        if abs(step_phi2) <= BOUNDARY_RTOL * phi2 and abs(step_l0) <= BOUNDARY_RTOL * (l0 - base):
            return state
        l0, phi2 = l0 - float(step_l0), phi2 - float(step_phi2)
    return None


def _table_wrinkle(pressure: float, water: float) -> tuple[float, float] | None:
    """(Phi^2, l0) of the wrinkling boundary at P by the fast table (with the column: the dry
    table's at the effective pressure, `water.effective_pressure`, a short fixed point), or
    None (no table, or P not below the crossover P*, where the boundary is)."""
    table = _table()
    if table is None or not 0.0 < pressure < table.p_star:
        return None
    p_eff = pressure
    phi2 = table.wrinkle_scalar(p_eff)
    if water:
        from dea_bench.model.water import effective_pressure

        for _ in range(4):
            p_eff = effective_pressure(table, pressure, phi2, water)[0]
            phi2 = table.wrinkle_scalar(p_eff)
    if not 0.0 < phi2 < PHI2_CAP:
        return None
    return phi2, float(table.evaluate_scalar(p_eff, phi2)[1])


@_cached
def unloaded_stretch(pressure: float, rtol: float = nh.RTOL, water: float = 0.0) -> float:
    """Return the pole stretch at V = 0 for 0 < P < P_lim(0): the lower bracket at any V.

    P(l0; Phi^2) falls with Phi^2 at fixed l0, so at this l0 every Phi^2 > 0 gives a
    pressure below P: the stable root at (P, Phi^2) lies above it.
    """
    return nh.solve_pole_stretch(pressure, 0.0, unloaded_limit(water).l0, water=water, rtol=rtol)


# Below this P the pole strain l0 - 1 (~(P/27)^(2/3), 5e-11 at 1e-14) is resolved by a
# float l0 to worse than 1e-5 relative: the full solve reports "not_converged" there.
MIN_PRESSURE_GROUP = 1e-14


@dataclass(frozen=True)
class Equilibrium:
    """The answer at (P, Phi^2): status, the taut state (None if there is none), bounds.

    fold: the fold state at this P (None at or above P_lim(0)); the snap-through group
    Phi^2_c(P) is fold.phi2. limit: the limit point at this Phi^2 (P_lim(Phi^2)). For a
    wrinkled input `state` is the boundary state: same P, Phi^2_wr(P) < Phi^2, zero hoop
    tension at the clamp. For "not_converged", `note` says what was reached.
    """

    status: str
    state: nh.BranchState | None
    fold: LimitPoint | None
    limit: LimitPoint | None
    note: str = ""


@dataclass
class _Progress:
    """What a solve has reached so far, reported when its budget runs out."""

    stage: str = "the limit point at this voltage"
    fold: LimitPoint | None = None
    limit: LimitPoint | None = None
    low: float = math.nan
    high: float = math.nan

    def bracket(self, residual: Any) -> Any:
        """Wrap a residual of l0 so that the tightest sign-change bracket is recorded."""

        def tracked(l0: float) -> float:
            value = residual(l0)
            if value < 0.0 and not (l0 <= self.low):
                self.low = l0
            elif value > 0.0 and not (l0 >= self.high):
                self.high = l0
            return value

        return tracked

    def describe(self, exc: Exception) -> str:
        reached = f"stopped while solving for {self.stage}"
        if math.isfinite(self.low) and math.isfinite(self.high):
            reached += f"; pole stretch bracketed in [{self.low:.12g}, {self.high:.12g}]"
        return f"not converged: {exc}; {reached}"


def equilibrium(
    pressure: float,
    phi2: float,
    *,
    rtol: float = nh.RTOL,
    start_fraction: float = nh.START_FRACTION,
    dense: bool = False,
    quadrature: bool = False,
    max_evaluations: int | None = None,
    water: float = 0.0,
    prestretch: float = 1.0,
) -> Equilibrium:
    """Solve the clamped neo-Hookean balloon at (P, Phi^2) with its status.

    Beyond the fold (Phi^2 >= Phi^2_c(P)) or the limit pressure (P >= P_lim(0)) no state
    exists and none is returned. Below the wrinkling boundary (P <= P_wr(Phi^2)) the
    boundary state is returned, status "wrinkled". Otherwise the stable root is
    bracketed between the wrinkling stretch (or the V = 0 stretch) at this P and the
    fold stretch, where P(l0) - P changes sign exactly once. The whole solve runs under
    `max_evaluations` ODE evaluations (default budget.DEFAULT_EVALUATIONS); when they
    run out the status is "not_converged" and `note` says what was reached.

    With a water column (`water` = G = rho g a^2/(mu H), P the clamp-plane pressure) the
    status comes from the limit point at this Phi^2 alone, and `fold` is None: the fold
    at P with water costs a search of its own (`fold_point(P, water=G)`). Each water
    state costs several integrations, so its budget is WATER_BUDGET_FACTOR times larger.

    With a clamp pre-stretch lambda_p (model/neo_hookean.py, `integrate_branch`) the
    taut state and the limit point at this Phi^2 are solved; a state whose clamp loses
    its hoop tension is "outside_validity" (the wrinkling boundary is not solved with a
    pre-stretch), and `fold` is None.
    """
    progress = _Progress()
    if 0.0 < pressure < MIN_PRESSURE_GROUP:
        return Equilibrium(NOT_CONVERGED, None, None, None, _UNRESOLVED)
    evaluations = max_evaluations or budget.DEFAULT_EVALUATIONS * (WATER_BUDGET_FACTOR if water else 1)
    try:
        with budget.limit(evaluations):
            if prestretch != 1.0:
                return _solve_prestretched(pressure, phi2, water, prestretch, progress, rtol, dense, quadrature)
            if water:
                return _solve_water(pressure, phi2, water, progress, rtol, start_fraction, dense, quadrature)
            return _solve(pressure, phi2, progress, rtol, start_fraction, dense, quadrature)
    except budget.BudgetExceeded as exc:
        return Equilibrium(NOT_CONVERGED, None, progress.fold, progress.limit, progress.describe(exc))


def _solve(
    pressure: float,
    phi2: float,
    progress: _Progress,
    rtol: float,
    start_fraction: float,
    dense: bool,
    quadrature: bool,
) -> Equilibrium:
    limit = limit_point(phi2, rtol) if phi2 > 0.0 else unloaded_limit()
    progress.limit = limit
    if pressure == 0.0:
        return Equilibrium(OK if phi2 == 0.0 else WRINKLED, None, None, limit)
    progress.stage = "the snap-through fold at this pressure"
    fold = fold_point(pressure, rtol)
    progress.fold = fold
    if fold is None:
        return Equilibrium(BEYOND_LIMIT_PRESSURE, None, None, limit)
    if phi2 >= fold.phi2:
        return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
    progress.stage = "the pole stretch"
    if phi2 == 0.0:
        l0 = unloaded_stretch(pressure, rtol)
        if not math.isfinite(l0):
            return Equilibrium(NOT_CONVERGED, None, fold, limit, _UNRESOLVED)
        state = nh.integrate_branch(
            l0, 0.0, rtol=rtol, start_fraction=start_fraction, dense=dense, quadrature=quadrature
        )
        return _finish(pressure, state, fold, limit)
    progress.stage = "the wrinkling boundary"
    boundary = taut_boundary(phi2, rtol)
    if boundary is None or pressure <= boundary.pressure:
        edge = wrinkle_boundary(pressure, phi2, rtol, known=boundary)
        if edge is None:  # cannot happen on a bracketed boundary; refuse rather than guess
            return Equilibrium(NOT_CONVERGED, None, fold, limit, "not converged: no wrinkling boundary found")
        state = nh.integrate_branch(
            edge.l0, edge.phi2, rtol=rtol, start_fraction=start_fraction, dense=dense, quadrature=quadrature
        )
        return _finish(pressure, state, fold, limit, WRINKLED)
    progress.stage = "the pole stretch"

    def residual(stretch: float) -> float:
        p = nh.branch_pressure(stretch, phi2, rtol=rtol, start_fraction=start_fraction)
        return p - pressure if math.isfinite(p) else -pressure  # NaN guard: no state is below

    tracked = progress.bracket(residual)
    top = tracked(fold.l0)
    if not top > 0.0:  # within round-off of the fold: no bracket, so no state claimed
        return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
    low = boundary.l0
    l0 = brentq(tracked, low, fold.l0, xtol=nh.stretch_xtol(low), maxiter=200)
    state = nh.integrate_branch(l0, phi2, rtol=rtol, start_fraction=start_fraction, dense=dense, quadrature=quadrature)
    return _finish(pressure, state, fold, limit)


WATER_BUDGET_FACTOR = 10


@functools.lru_cache(maxsize=256)
def prestretched_limit(phi2: float, rtol: float, water: float, prestretch: float) -> LimitPoint | None:
    """Return the limit point at Phi^2 of the branch with a pre-stretched clamp, or None."""
    low = max(nh.tension_free_stretch(phi2), prestretch)
    high = _upper_l0(phi2)
    if not low < high:
        return None

    def negative(l0: float) -> float:
        p = nh.branch_pressure(l0, phi2, water=water, rtol=rtol, prestretch=prestretch)
        return -p if math.isfinite(p) else 0.0

    found = _scan_peak(negative, low, high)
    if found is None:
        return None
    state = nh.integrate_branch(float(found.x), phi2, water=water, rtol=rtol, prestretch=prestretch)
    if state is None:
        return None
    return LimitPoint(float(found.x), phi2, state.pressure, state.apex, state.hoop_clamp)


def _solve_prestretched(
    pressure: float,
    phi2: float,
    water: float,
    prestretch: float,
    progress: _Progress,
    rtol: float,
    dense: bool,
    quadrature: bool,
) -> Equilibrium:
    """The pre-stretched solve: the limit point at Phi^2, then the bracketed root."""
    limit = prestretched_limit(phi2, rtol, water, prestretch)
    progress.limit = limit
    if pressure == 0.0:  # flat at lambda_p: taut while the voltage leaves it tension
        taut = phi2 == 0.0 or nh.pole_tension(prestretch, phi2) > 0.0
        return Equilibrium(OK if taut else WRINKLED, None, None, limit)
    if limit is None or pressure >= limit.pressure:
        return Equilibrium(BEYOND_LIMIT_PRESSURE if phi2 == 0.0 else BEYOND_SNAP_THROUGH, None, None, limit)
    progress.stage = "the pole stretch"
    options = {"water": water, "rtol": rtol, "prestretch": prestretch}
    l0 = nh.solve_pole_stretch(pressure, phi2, limit.l0, **options)
    if not math.isfinite(l0):
        return Equilibrium(NOT_CONVERGED, None, None, limit, _UNRESOLVED)
    state = nh.integrate_branch(l0, phi2, dense=dense, quadrature=quadrature, **options)
    if state is not None and state.hoop_clamp <= 0.0:
        note = "hoop tension lost at the clamp: the wrinkling boundary is not solved with a pre-stretch"
        return Equilibrium(OUTSIDE_VALIDITY, state, None, limit, note)
    return _finish(pressure, state, None, limit)


def _solve_water(
    pressure: float,
    phi2: float,
    water: float,
    progress: _Progress,
    rtol: float,
    start_fraction: float,
    dense: bool,
    quadrature: bool,
) -> Equilibrium:
    """The water-column solve: statuses from the limit point at Phi^2, then the root."""
    limit = limit_point(phi2, rtol, water)
    progress.limit = limit
    if pressure == 0.0:
        return Equilibrium(OK if phi2 == 0.0 else WRINKLED, None, None, limit)
    if limit is None or pressure >= limit.pressure:
        above_zero = phi2 == 0.0 or pressure >= unloaded_limit(water).pressure
        return Equilibrium(BEYOND_LIMIT_PRESSURE if above_zero else BEYOND_SNAP_THROUGH, None, None, limit)

    def integrate(l0: float, f: float) -> nh.BranchState | None:
        return nh.integrate_branch(
            l0, f, water=water, rtol=rtol, start_fraction=start_fraction, dense=dense, quadrature=quadrature
        )

    progress.stage = "the pole stretch"
    if phi2 == 0.0:
        l0 = unloaded_stretch(pressure, rtol, water)
        if not math.isfinite(l0):
            return Equilibrium(NOT_CONVERGED, None, None, limit, _UNRESOLVED)
        return _finish(pressure, integrate(l0, 0.0), None, limit)
    progress.stage = "the wrinkling boundary"
    boundary = taut_boundary(phi2, rtol, water)
    if boundary is None or pressure <= boundary.pressure:
        edge = wrinkle_boundary(pressure, phi2, rtol, known=boundary, water=water)
        if edge is None:
            return Equilibrium(NOT_CONVERGED, None, None, limit, "not converged: no wrinkling boundary found")
        return _finish(pressure, integrate(edge.l0, edge.phi2), None, limit, WRINKLED)
    progress.stage = "the pole stretch"

    def residual(stretch: float) -> float:
        p = nh.branch_pressure(stretch, phi2, water=water, rtol=rtol, start_fraction=start_fraction)
        return p - pressure if math.isfinite(p) else -pressure

    low = boundary.l0
    tracked = progress.bracket(residual)
    guess = _table_water_l0(pressure, phi2, water)
    near = None
    if guess is not None:  # secant steps from the fast path's state, within the bracket
        near = _root_near(tracked, guess, 1e-3 * (guess - low), low, limit.l0, nh.stretch_xtol(low))
    l0 = near if near is not None else brentq(tracked, low, limit.l0, xtol=nh.stretch_xtol(low), maxiter=200)
    return _finish(pressure, integrate(l0, phi2), None, limit)


def _table_water_l0(pressure: float, phi2: float, water: float) -> float | None:
    """The fast path's pole stretch with the column at (P, Phi^2) (the dry table's at the
    effective pressure, ~1e-3 off the column's own): a start, or None (no table)."""
    table = _table()
    if table is None:
        return None
    from dea_bench.model.water import evaluate_water_scalar

    l0 = evaluate_water_scalar(table, pressure, phi2, water, with_fold=False)[1]
    return l0 if math.isfinite(l0) and l0 > 1.0 else None


_UNRESOLVED = (
    "not converged: the pole strain at this pressure is below the float resolution of the solve "
    f"(P = p a/(mu H) < {MIN_PRESSURE_GROUP:g}; the small-strain limit, model hencky, is exact there)"
)
PRESSURE_CHECK = 1e-5  # relative: a solved state must reproduce the pressure asked for


def _finish(
    pressure: float,
    state: nh.BranchState | None,
    fold: LimitPoint | None,
    limit: LimitPoint | None,
    status: str | None = None,
) -> Equilibrium:
    if state is None:  # cannot happen on a bracketed root; refuse rather than guess
        return Equilibrium(BEYOND_SNAP_THROUGH, None, fold, limit)
    if not (abs(state.pressure / pressure - 1.0) <= PRESSURE_CHECK):  # floats gave out (P ~ 1e-20)
        return Equilibrium(NOT_CONVERGED, None, fold, limit, _UNRESOLVED)
    if status is None:
        status = WRINKLED if state.hoop_clamp <= 0.0 else OK
    return Equilibrium(status, state, fold, limit)
