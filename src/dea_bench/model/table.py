"""Generate the neo-Hookean table shipped as dea_bench/data/neo_hookean_table.npz.

`python -m dea_bench.model.table [--out PATH]` rebuilds it (about 5 minutes, one core;
`--water-only` recomputes only the water-column correction of model/water_table.py).

The answer depends only on P = p a/(mu H) and Phi^2 = eps V^2/(mu H^2). The valid
(taut, stable) domain is split at P*, where the wrinkling boundary meets the fold:
- region A, P* <= P < P_lim(0): limited by the fold Phi^2_c(P). Coordinates
  xA = sqrt((P_lim0 - P)/(P_lim0 - P*)) and q = sqrt(1 - Phi^2/Phi^2_c(P)); near the
  fold d0 ~ d_c - c sqrt(Phi^2_c - Phi^2) = d_c - c' q, and near P_lim(0) the same
  square root appears in P, so both coordinates make the map smooth.
- region B, 0 <= P <= P*: limited by wrinkling, Phi^2 <= Phi^2_wr(P). Coordinates
  xB = 1 - sqrt(1 - (P/P*)^(1/3)) and s = (q - q_wr)/(1 - q_wr), q as in region A and
  q_wr its value on the wrinkling boundary. As P -> 0, s -> 1 - Phi^2/Phi^2_wr (the
  small-strain scaling d0/a ~ P^(1/3) is divided out, and the row xB = 0 is the exact
  small-strain limit, Hencky at nu = 1/2); towards P*, where the wrinkling boundary
  meets the fold, s -> q, which again removes the fold's square root.
Stored per node: f = (d0/a) P^(-1/3) and g = (l0 - 1) P^(-2/3); per row the fold
Phi^2_c and (region B) Phi^2_wr / P^(2/3).
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

import dea_bench.model.neo_hookean as nh
import dea_bench.model.stability as stability
from dea_bench.model.hencky import voltage_table
from dea_bench.model.table_coords import lobatto, region_b_pressure
from dea_bench.model.water_table import build_water, build_water_limit

log = logging.getLogger(__name__)

DEFAULT_PATH = Path(__file__).resolve().parent.parent / "data" / "neo_hookean_table.npz"
ROWS_A, NODES_A = 22, 21
ROWS_B, NODES_B = 18, 17
THIRD = 1.0 / 3.0


def state_at(pressure: float, phi2: float, low_l0: float, fold_l0: float) -> nh.BranchState:
    """Return the stable state at (P, Phi^2 < Phi^2_c(P)) bracketed in [low_l0, fold_l0]."""
    if phi2 == 0.0:
        return nh.taut_state(low_l0, 0.0)

    def residual(l0: float) -> float:
        p = nh.branch_pressure(l0, phi2)
        return p - pressure if math.isfinite(p) else -pressure

    l0 = brentq(residual, low_l0, fold_l0, xtol=nh.ROOT_XTOL, maxiter=200)
    return nh.taut_state(l0, phi2)


def hencky_wrinkle_group() -> float:
    """Return Hencky's voltage group m at which the clamp hoop tension vanishes (nu = 1/2)."""
    return voltage_table(0.5).m_wrinkle


def build() -> dict[str, np.ndarray]:
    """Compute every array of the table (see the module docstring)."""
    start = time.perf_counter()
    top = stability.unloaded_limit()
    star = stability.crossover()
    log.info("P_lim(0) = %.9g, P* = %.9g at Phi^2* = %.9g", top.pressure, star.pressure, star.phi2)
    a = _region_a(top, star, start)
    b = _region_b(star, start)
    curve_phi2, curve_p = _fold_curve(top.pressure, star.pressure, a, b)
    water = {**build_water(top.pressure, star.pressure, start), **build_water_limit(start)}
    return {
        **water,
        "p_top": np.array(top.pressure),
        "p_star": np.array(star.pressure),
        "phi2_star": np.array(star.phi2),
        "phi2_cap": np.array(stability.PHI2_CAP),
        "xa": a["xa"],
        "qa": a["qa"],
        "fa": a["fa"],
        "ga": a["ga"],
        "fold_a": a["fold_a"],
        "xb": b["xb"],
        "wb": b["wb"],
        "fb": b["fb"],
        "gb": b["gb"],
        "fold_b": b["fold_b"],
        "wrinkle_b": b["wrinkle_b"],
        "xa_fold": a["xa_fold"],
        "fold_a_fine": a["fold_a_fine"],
        "xb_fold": b["xb_fold"],
        "fold_b_fine": b["fold_b_fine"],
        "curve_phi2": curve_phi2,
        "curve_p": curve_p,
        "build_seconds": np.array(time.perf_counter() - start),
    }


def _region_a(top: stability.LimitPoint, star: stability.LimitPoint, start: float) -> dict[str, np.ndarray]:
    """Region A: rows from P_lim(0) (xA = 0) down to P* (xA = 1).

    The fold curve is sampled on twice as fine a Lobatto grid (which contains the rows):
    near the fold the apex moves like the square root of the distance to it, so the
    fold must be sharper.
    """
    p_top, p_star = top.pressure, star.pressure
    xa_fold = lobatto(2 * ROWS_A - 1)
    fold_a_fine = np.zeros(xa_fold.size)
    for i, x in enumerate(xa_fold[1:-1], start=1):
        fold_a_fine[i] = stability.fold_point(p_top - (p_top - p_star) * x * x).phi2
    fold_a_fine[-1] = star.phi2
    xa, qa = lobatto(ROWS_A), lobatto(NODES_A)
    fa, ga = np.empty((ROWS_A, NODES_A)), np.empty((ROWS_A, NODES_A))
    fold_a = np.empty(ROWS_A)
    for i, x in enumerate(xa):
        pressure = p_top - (p_top - p_star) * x * x
        if i == 0:  # the V = 0 limit point itself: every q gives Phi^2 = 0
            fold_a[i] = 0.0
            fa[i] = top.apex / p_top**THIRD
            ga[i] = (top.l0 - 1.0) / p_top ** (2 * THIRD)
            continue
        fold = star if i == ROWS_A - 1 else stability.fold_point(pressure)
        pressure = fold.pressure
        fold_a[i] = fold.phi2
        low = stability.unloaded_stretch(pressure)
        for j, q in enumerate(qa):
            if j == 0:
                apex, l0 = fold.apex, fold.l0
            else:
                state = state_at(pressure, fold.phi2 * (1.0 - q * q), low, fold.l0)
                if state.hoop_clamp <= 0.0 and i < ROWS_A - 1:
                    raise RuntimeError(f"region A node wrinkled at P = {pressure}, q = {q}")
                apex, l0 = state.apex, state.l0
            fa[i, j] = apex / pressure**THIRD
            ga[i, j] = (l0 - 1.0) / pressure ** (2 * THIRD)
        log.info("row A %d/%d P = %.6g done (%.0f s)", i + 1, ROWS_A, pressure, time.perf_counter() - start)
    return {"xa": xa, "qa": qa, "fa": fa, "ga": ga, "fold_a": fold_a, "xa_fold": xa_fold, "fold_a_fine": fold_a_fine}


def _region_b(star: stability.LimitPoint, start: float) -> dict[str, np.ndarray]:
    """Region B: rows from P = 0 (xB = 0, the Hencky limit) up to P* (xB = 1)."""
    p_star = star.pressure
    xb_fold = lobatto(2 * ROWS_B - 1)
    fold_b_fine = np.full(xb_fold.size, stability.PHI2_CAP)
    for i, x in enumerate(xb_fold[1:-1], start=1):
        fold_b_fine[i] = stability.fold_point(region_b_pressure(x, p_star)).phi2
    fold_b_fine[-1] = star.phi2
    xb, wb = lobatto(ROWS_B), lobatto(NODES_B)
    fb, gb = np.empty((ROWS_B, NODES_B)), np.empty((ROWS_B, NODES_B))
    fold_b, wrinkle_b = np.empty(ROWS_B), np.empty(ROWS_B)
    m_wr = hencky_wrinkle_group()
    table = voltage_table(0.5)
    for i, x in enumerate(xb):
        if i == 0:
            m = (1.0 - wb) * m_wr  # s -> 1 - Phi^2/Phi^2_wr as P -> 0
            s0, k, _s1, _hoop = table.evaluate(m)
            fb[i] = k * 3.0**-THIRD
            gb[i] = 0.5 * (s0 + m) * 3.0 ** (-2 * THIRD)
            wrinkle_b[i] = m_wr * 3.0**THIRD
            fold_b[i] = stability.PHI2_CAP
            continue
        pressure = region_b_pressure(x, p_star)
        fold = star if i == ROWS_B - 1 else stability.fold_point(pressure)
        pressure = fold.pressure if i == ROWS_B - 1 else pressure
        fold_b[i] = fold.phi2
        low = stability.unloaded_stretch(pressure)
        if i == ROWS_B - 1:
            phi2_wr = star.phi2
        else:

            def hoop(phi2: float, pressure: float = pressure, low: float = low, pole: float = fold.l0) -> float:
                return state_at(pressure, phi2, low, pole).hoop_clamp

            phi2_wr = brentq(hoop, 0.0, fold.phi2 * (1.0 - 1e-9), xtol=1e-14)
        wrinkle_b[i] = phi2_wr / pressure ** (2 * THIRD)
        q_wr = math.sqrt(max(1.0 - phi2_wr / fold.phi2, 0.0))
        for j, w in enumerate(wb):
            q = q_wr + w * (1.0 - q_wr)
            if j == 0 and i == ROWS_B - 1:
                apex, l0 = star.apex, star.l0
            else:
                phi2 = phi2_wr if j == 0 else fold.phi2 * (1.0 - q * q)
                state = state_at(pressure, phi2, low, fold.l0)
                apex, l0 = state.apex, state.l0
            fb[i, j] = apex / pressure**THIRD
            gb[i, j] = (l0 - 1.0) / pressure ** (2 * THIRD)
        log.info("row B %d/%d P = %.6g done (%.0f s)", i + 1, ROWS_B, pressure, time.perf_counter() - start)
    return {
        "xb": xb,
        "wb": wb,
        "fb": fb,
        "gb": gb,
        "fold_b": fold_b,
        "wrinkle_b": wrinkle_b,
        "xb_fold": xb_fold,
        "fold_b_fine": fold_b_fine,
    }


def _fold_curve(
    p_top: float, p_star: float, a: dict[str, np.ndarray], b: dict[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Return the fold curve as (Phi^2, P) pairs for P_lim(Phi^2), sorted by Phi^2."""
    xa_fold, fold_a_fine, xb_fold, fold_b_fine = a["xa_fold"], a["fold_a_fine"], b["xb_fold"], b["fold_b_fine"]
    p_a = p_top - (p_top - p_star) * xa_fold * xa_fold
    p_b = region_b_pressure(xb_fold, p_star)
    # rows below P_lim(PHI2_CAP) all carry the cap; keep the cap once, at its own P_lim
    below = fold_b_fine[1:-1] < stability.PHI2_CAP
    curve_phi2 = np.concatenate([fold_a_fine, fold_b_fine[1:-1][below], [stability.PHI2_CAP]])
    curve_p = np.concatenate([p_a, p_b[1:-1][below], [stability.limit_pressure_group(stability.PHI2_CAP)]])
    order = np.argsort(curve_phi2)
    return curve_phi2[order], curve_p[order]


def main(argv: list[str] | None = None) -> int:
    """Rebuild the table and write it (default: the packaged data file)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_PATH)
    parser.add_argument("--water-only", action="store_true", help="keep the dry arrays, rebuild the water ones")
    parser.add_argument("--water-limit-only", action="store_true", help="rebuild only the water limit pressure")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.water_only or args.water_limit_only:
        start = time.perf_counter()
        with np.load(args.out) as data:
            arrays = {k: data[k] for k in data.files}
        if args.water_only:
            arrays.update(build_water(float(arrays["p_top"]), float(arrays["p_star"]), start))
        arrays.update(build_water_limit(start))
        arrays["build_seconds"] = np.array(time.perf_counter() - start)
    else:
        arrays = build()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    log.info("wrote %s in %.0f s", args.out, float(arrays["build_seconds"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
