"""Build the water-column correction of the fast path: kappa0, kappa1 on a coarse grid.

Part of the table build (`python -m dea_bench.model.table`). At each node (P, Phi^2) of
regions A and B (same coordinates as the dry table, see table.py) the full solve with a
water column G gives the apex d_w; the dry branch at the same Phi^2 gives the pressure
P_eff with the same apex; kappa = (P - P_eff) / (G d_w). Two columns, beta = G d/P of
BETAS, give kappa = kappa0 + kappa1 beta (model/water.py uses it).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from scipy.optimize import brentq

import dea_bench.model.neo_hookean as nh
import dea_bench.model.stability as stability
from dea_bench.model.table_coords import lobatto, region_b_pressure

log = logging.getLogger(__name__)

ROWS, NODES = 7, 6
BETAS = (0.02, 0.2)
FIRST_ROW_B = 0.03  # region B's first row: xB = 0 is P = 0, where kappa is the limit of this


def _taut_state(pressure: float, phi2: float, water: float, high_l0: float) -> nh.BranchState:
    """Return the taut state at (P, Phi^2) on the branch below `high_l0`, hoop sign ignored."""

    def residual(l0: float) -> float:
        p = nh.branch_pressure(l0, phi2, water=water)
        return p - pressure if math.isfinite(p) else -pressure

    base = nh.tension_free_stretch(phi2)
    low = high_l0
    for _ in range(80):
        low = base + 0.7 * (low - base)
        if residual(low) < 0.0:
            break
    if residual(high_l0) <= 0.0:  # at the node's own state (G = 0): it is the root
        return nh.taut_state(high_l0, phi2, water=water)
    l0 = brentq(residual, low, high_l0, xtol=nh.stretch_xtol(low), maxiter=200)
    return nh.taut_state(l0, phi2, water=water)


def _dry_pressure_for_apex(apex: float, phi2: float, high_l0: float) -> float:
    """Return the dry P whose stable state at Phi^2 has this apex (apex rises with l0)."""

    def residual(l0: float) -> float:
        state = nh.integrate_branch(l0, phi2)
        return -apex if state is None else state.apex - apex

    base = nh.tension_free_stretch(phi2)
    low = high_l0
    for _ in range(80):
        low = base + 0.7 * (low - base)
        if residual(low) < 0.0:
            break
    l0 = brentq(residual, low, high_l0, xtol=nh.stretch_xtol(low), maxiter=200)
    return nh.taut_state(l0, phi2).pressure


def node_kappa(pressure: float, phi2: float, dry: nh.BranchState) -> tuple[float, float]:
    """Return (kappa0, kappa1) at one node from two water columns (BETAS)."""
    kappas, betas = [], []
    for beta in BETAS:
        water = beta * pressure / dry.apex
        wet = _taut_state(pressure, phi2, water, dry.l0)
        p_eff = _dry_pressure_for_apex(wet.apex, phi2, dry.l0)
        kappas.append((pressure - p_eff) / (water * wet.apex))
        betas.append(water * wet.apex / pressure)
    slope = (kappas[1] - kappas[0]) / (betas[1] - betas[0])
    return kappas[0] - slope * betas[0], slope


def _dry_state(pressure: float, phi2: float, fold: stability.LimitPoint) -> nh.BranchState:
    if phi2 >= fold.phi2 * (1.0 - 1e-12):
        return nh.taut_state(fold.l0, fold.phi2)
    return _taut_state(pressure, phi2, 0.0, fold.l0)


def build_water(p_top: float, p_star: float, start: float) -> dict[str, np.ndarray]:
    """Return the kappa grids of regions A and B (arrays for the table file)."""
    xa, qa = lobatto(ROWS), lobatto(NODES)
    kappa_a = np.empty((ROWS, NODES, 2))
    for i, x in enumerate(xa):
        pressure = p_top - (p_top - p_star) * x * x
        fold = stability.unloaded_limit() if i == 0 else stability.fold_point(pressure)
        if fold is None:
            raise RuntimeError(f"no fold at water-table row P = {pressure}")
        pressure = fold.pressure
        for j, q in enumerate(qa):
            phi2 = fold.phi2 * (1.0 - q * q)
            kappa_a[i, j] = node_kappa(pressure, phi2, _dry_state(pressure, phi2, fold))
        log.info("water row A %d/%d done (%.0f s)", i + 1, ROWS, time.perf_counter() - start)
    xb, sb = lobatto(ROWS), lobatto(NODES)
    xb[0] = FIRST_ROW_B
    kappa_b = np.empty((ROWS, NODES, 2))
    for i, x in enumerate(xb):
        pressure = region_b_pressure(x, p_star)
        fold = stability.crossover() if i == ROWS - 1 else stability.fold_point(pressure)
        pressure = fold.pressure if i == ROWS - 1 else pressure
        edge = fold if i == ROWS - 1 else stability.wrinkle_boundary(pressure, fold.phi2 * (1.0 - 1e-9))
        if edge is None:
            raise RuntimeError(f"no wrinkling boundary at water-table row P = {pressure}")
        q_wr = math.sqrt(max(1.0 - edge.phi2 / fold.phi2, 0.0))
        for j, s in enumerate(sb):
            q = q_wr + s * (1.0 - q_wr)
            phi2 = fold.phi2 * (1.0 - q * q)
            kappa_b[i, j] = node_kappa(pressure, phi2, _dry_state(pressure, phi2, fold))
        log.info("water row B %d/%d done (%.0f s)", i + 1, ROWS, time.perf_counter() - start)
    return {"kxa": xa, "kqa": qa, "kappa_a": kappa_a, "kxb": xb, "ksb": sb, "kappa_b": kappa_b}


LIMIT_NODES = 16


def build_water_limit(start: float) -> dict[str, np.ndarray]:
    """Return kappa_lim0, kappa_lim1 against Phi^2: the limit pressure with a column.

    P_lim,water(Phi^2) = P_lim(Phi^2) + kappa_lim G d_lim / a, d_lim the dry limit apex,
    kappa_lim = kappa_lim0 + kappa_lim1 beta, from the full solve's limit point with two
    columns (BETAS) at each node; d_lim itself is stored too (above Phi^2* the limit
    state is wrinkled, and the dry table holds only the taut boundary there).
    """
    nodes = lobatto(LIMIT_NODES) * stability.PHI2_CAP * 0.98
    values = np.empty((LIMIT_NODES, 3))
    for i, phi2 in enumerate(nodes):
        dry = stability.limit_point(float(phi2))
        kappas, betas = [], []
        for beta in BETAS:
            water = beta * dry.pressure / dry.apex
            wet = stability.limit_point(float(phi2), nh.RTOL, water)
            kappas.append((wet.pressure - dry.pressure) / (water * dry.apex))
            betas.append(water * dry.apex / wet.pressure)
        slope = (kappas[1] - kappas[0]) / (betas[1] - betas[0])
        values[i] = (kappas[0] - slope * betas[0], slope, dry.apex)
        log.info("water limit node %d/%d done (%.0f s)", i + 1, LIMIT_NODES, time.perf_counter() - start)
    return {"klim_phi2": nodes, "kappa_lim": values}
