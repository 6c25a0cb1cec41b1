"""The water column inside the dome: the pressure falls with height above the clamp plane.

The balloon is filled with water from a reservoir whose head sets the pressure p at the
clamp plane (Eq. 3); inside the dome the pressure at height z is p - rho g z (80 Pa less
at an 8 mm apex, 6 % of 1.37 kPa). In the groups of model/groups.py this adds one,

    G = rho g a^2 / (mu H)   (0.094 for a = 16 mm, H = 100 um, E = 0.8 MPa; groups.water_group),

and the pressure at height z is (P - G z/a) mu H / a. The full solve (full.py,
stability.py) integrates it exactly; the fast path (fast.py) maps it on the dry table
through an effective pressure (see `effective_pressure`).
"""

from __future__ import annotations

import math
from typing import Any

# At the top, not on first use: a simulated plant loads the model once, before its
# instruments answer (simulators/plant.py), and this is the column's one heavy import.
from scipy.optimize import brentq

from dea_bench.model.result import BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, OUTSIDE_VALIDITY

# The fast path: an effective pressure on the dry table.
#
# A water column lowers the pressure over the dome by G z/a; its effect on the apex is that
# of a uniform drop kappa G d0/a, with kappa (0.74-0.88) a weighted mean height of the dome
# over its apex. kappa depends on the state and, weakly, on the column itself: it is
# tabulated as kappa0 + kappa1 beta, beta = G (d0/a) / P the relative drop at the apex,
# fitted to the full solve at beta = 0.02 and 0.2 on a coarse grid (model/water_table.py).
# The fast answer is the dry table at P_eff = P - kappa G d0/a, d0 solved self-consistently.

BETA_MAX = 0.3  # the fast path's range in beta: beyond it, status outside_validity
# Next to the column's own limit pressure the effective-pressure map fails: the dry table
# folds at P_eff = P_lim, the wet branch at P_lim,water, and in between the map has no fold
# (its apex is 2-9 % low at 0.99 P_lim,water). The error grows with the column: measured
# against the full solve (docs/model-large.md), it stays within ERROR_BOUND (0.1 %) up to
# P = (1 - LIMIT_MARGIN_PER_BETA beta) P_lim,water; beyond it the status is outside_validity.
LIMIT_MARGIN_PER_BETA = 1.0
_SECANT_STEPS = 12  # then the bracketed root (never needed on the table's domain so far)
_ROOT_RTOL = 1e-13  # on P_eff, relative to P (as the bracketed root's)


def effective_pressure(table: Any, pressure: float, phi2: float, water: float) -> tuple[float, float]:
    """Return (P_eff, beta): the dry-table pressure that gives the water column's apex.

    Solves P_eff = P - kappa(beta) G d(P_eff) with d the dry apex / a: secant steps from
    a fixed-point step, then a bracketed root on [P - G d_max, P] where they leave it or
    do not settle.
    """
    top = table.p_top * (1.0 - 1e-12)

    def apex(p_eff: float) -> float:
        return table.evaluate_scalar(min(max(p_eff, 0.0), top), phi2)[0]

    k0, k1 = table.kappa_scalar(pressure, phi2)  # at the clamp-plane state: one look-up per solve

    def kappa(d: float) -> float:
        return k0 + k1 * water * d / pressure

    def residual(p: float) -> tuple[float, float]:
        """r(p) = p - g(p), g(p) = P - kappa G d(p) the fixed-point map; and d(p)."""
        d = apex(p)
        return p - pressure + kappa(d) * water * d, d

    high = min(pressure, top)
    d0 = apex(high)
    low = max(pressure - water * d0, 0.0)
    r0 = high - pressure + kappa(d0) * water * d0  # residual(high), from its one look-up
    if r0 <= 0.0:  # even at the dry limit the column is not enough: beyond
        return high, water * d0 / pressure
    # Secant steps on r from P and one fixed-point step g(P), one table look-up each: ~4
    # where the map contracts strongly (kappa G d' small), ~6 next to the fold where d is
    # steep and plain fixed-point steps would take dozens; the bracketed root where a
    # step leaves [low, high] or they do not settle.
    x0, x1 = high, high - r0
    for _ in range(_SECANT_STEPS):
        if not (low <= x1 <= high):
            break
        r1, d1 = residual(x1)
        if abs(x1 - x0) <= _ROOT_RTOL * pressure or r1 == 0.0:
            return x1, water * d1 / pressure
        if r1 == r0:
            break
        x0, x1, r0 = x1, x1 - r1 * (x1 - x0) / (r1 - r0), r1
    p_eff = brentq(lambda p: residual(p)[0], low, high, xtol=1e-15, rtol=_ROOT_RTOL)
    return p_eff, water * apex(p_eff) / pressure


def water_limit(table: Any, phi2: float, water: float) -> float:
    """Return the limit pressure (clamp plane) at Phi^2 with the column (0 with no taut state).

    P_lim,water = P_lim + kappa_lim G d_lim / a, d_lim the dry limit-point apex and
    kappa_lim(Phi^2, beta) fitted to the full solve's limit points (model/water_table.py).
    """
    if not phi2 <= table.phi2_cap:
        return 0.0
    p_lim = table.limit.scalar(phi2)
    k0, k1, apex = table.kappa_lim(phi2)
    estimate = p_lim + k0 * water * apex
    for _ in range(3):  # beta belongs to the clamp-plane pressure: a short fixed point
        estimate = p_lim + (k0 + k1 * water * apex / estimate) * water * apex
    return estimate


def limit_drop(table: Any, phi2: float, water: float, limit: float) -> float:
    """Return beta at the column's limit point, G d_lim/(a P_lim,water) (0 with no taut state).

    kappa_lim is fitted at beta = 0.02 and 0.2: beyond BETA_MAX the limit pressure is
    extrapolated (measured 0.1-4 % high at 0.44-0.91, Phi^2 = 0.4-0.44; docs/model-large.md).
    """
    if not (limit > 0.0 and phi2 <= table.phi2_cap):
        return 0.0
    return water * table.kappa_lim(phi2)[2] / limit


def limit_note(drop: float) -> str:
    """Return the warning for a limit pressure with the column beyond the kappa fit's range."""
    return (
        f"the limit pressure with the water column is extrapolated here: the column's drop at the limit "
        f"point reaches {drop:.0%} of p, beyond the fit's range ({BETA_MAX:.0%}); measured up to a few "
        "percent high there: use model neo-hookean-full for it"
    )


def water_fold(table: Any, pressure: float, water: float) -> float:
    """Return the fold Phi^2_c at clamp-plane P with the column (NaN above the limit).

    The fold curve and the limit-pressure curve are one: Phi^2_c(P) solves
    P_lim,water(Phi^2) = P, which falls monotonically with Phi^2 (bracketed root).
    """
    if not water_limit(table, 0.0, water) > pressure:
        return math.nan
    if water_limit(table, table.phi2_cap, water) >= pressure:
        return table.phi2_cap
    return brentq(lambda f: water_limit(table, f, water) - pressure, 0.0, table.phi2_cap, xtol=1e-13)


def evaluate_water_scalar(
    table: Any, pressure: float, phi2: float, water: float, with_fold: bool = True
) -> tuple[float, float, str, float, float, float]:
    """Return apex/a, l0, status, Phi^2_c, P_lim and beta with the column (as Table.evaluate_scalar).

    Statuses beyond the fold or the limit pressure come from the column's own limit
    curve; where the fast path is not within its bound (`water_status`) the status is
    outside_validity, the apex the map's (flagged, not claimed). Without `with_fold` the
    fold (V_c) is not searched for (NaN unless beyond the limit at 0 V).
    """
    limit = water_limit(table, phi2, water)
    fold = water_fold(table, pressure, water) if with_fold else math.nan
    if pressure == 0.0:
        apex, l0, status, _, _ = table.evaluate_scalar(0.0, phi2)
        return apex, l0, status, fold, limit, 0.0
    p_eff, beta = effective_pressure(table, pressure, phi2, water)
    apex, l0, status, _, _ = table.evaluate_scalar(p_eff, phi2)
    return apex, l0, water_status(table, pressure, phi2, water, limit, beta, status), fold, limit, beta


def beyond_status(table: Any, pressure: float, phi2: float, water: float, limit: float) -> str | None:
    """Return the status of a clamp-plane P at or past the column's limit `limit` (`water_limit`
    at Phi^2): beyond the limit pressure, or beyond the fold at a voltage; None within it."""
    if pressure < limit:
        return None
    above = phi2 == 0.0 or not water_limit(table, 0.0, water) > pressure
    return BEYOND_LIMIT_PRESSURE if above else BEYOND_SNAP_THROUGH


def water_status(
    table: Any, pressure: float, phi2: float, water: float, limit: float, beta: float, dry_status: str
) -> str:
    """Return the fast path's status with the column at clamp-plane P (limit: `water_limit`).

    Beyond the column's limit: `beyond_status`. Within it, outside_validity where the map
    is not within its bound: where the dry table at P_eff is past its own fold (the band
    the column holds but the dry map cannot reach: the full solve finds these states
    wrinkled or taut, never the dry fold's), where the drop beta exceeds BETA_MAX, and
    next to the limit (P > (1 - LIMIT_MARGIN_PER_BETA beta) P_lim,water). Else the dry
    table's status at P_eff (ok, wrinkled).
    """
    beyond = beyond_status(table, pressure, phi2, water, limit)
    if beyond is not None:
        return beyond
    if dry_status in (BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH):
        return OUTSIDE_VALIDITY
    if dry_status == OK and (beta > BETA_MAX or pressure > (1.0 - LIMIT_MARGIN_PER_BETA * beta) * limit):
        return OUTSIDE_VALIDITY
    return dry_status


def outside_note(pressure: float, limit: float, beta: float) -> str:
    """Return why a state with the column is outside the fast path's validity (`water_status`)."""
    if beta > BETA_MAX:
        return (
            f"the water column's pressure drop over the dome reaches {beta:.0%} of p, beyond the "
            f"fast path's range ({BETA_MAX:.0%}): use model neo-hookean-full"
        )
    return (
        f"p is {pressure / limit:.1%} of the limit pressure with the water column (drop {beta:.1%} of p), "
        f"above the {1.0 - LIMIT_MARGIN_PER_BETA * beta:.1%} where the fast path stays within its bound "
        "next to the column's fold: use model neo-hookean-full"
    )
