"""`dea-bench benchmark models`: speed against error of every balloon model.

The reference is the full neo-Hookean shooting solve at its tight default tolerance
(rtol 1e-10). The grid holds the paper's cases (a = 9, 12, 16 mm; p = 1.17, 1.27,
1.37 kPa; V = 0 to 3 kV; t = 100 um, E = 0.8 MPa, eps_r = 2.72) and, for each (a, p),
states approaching the snap-through fold, V = V_c (1 - 10^-k), k = 2, 3, 4. Errors are
relative on the apex deflection, over the points where the reference has a state.
Times: one scalar call through `dea_bench.model.predict` (median of repeats), and one
vectorised call over 10^5 inputs divided by 10^5 (the full solve loops, so it is timed
on a few inputs with fresh pressures, none cached). Start-up: `dea-bench predict` on the
default model in a fresh interpreter, against `python -c "import numpy"` (the floor of
any answer computed with numpy), medians of interleaved runs. Last, the full solve with
the water column from cold caches: V_c and one 3 kV state, CPU s and ODE right-hand-side
evaluations (the deterministic count, model/budget.py), and the fast path's error there.
"""

from __future__ import annotations

import json
import logging
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.model import Membrane, budget, predict, stability
from dea_bench.model.stability import snap_through_voltage

log = logging.getLogger(__name__)

RADII_M = (0.009, 0.012, 0.016)
PRESSURES_PA = (1170.0, 1270.0, 1370.0)
VOLTAGES_V = (0.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0)
FOLD_APPROACH = (1e-2, 1e-3, 1e-4)
# above the paper's pressures, where the fold (not wrinkling) bounds the taut states
FOLD_PRESSURES_PA = (1600.0, 2000.0, 2500.0)
THICKNESS_M, MODULUS_PA = 100e-6, 0.8e6
MODELS = ("paper", "ritz-maxwell", "hencky", "neo-hookean", "auto", "neo-hookean-full")
AUTO_TOLERANCE = 0.01
VECTOR_SIZE = 100_000
PLOT_NAME = "models_speed_vs_error.png"
PREDICT_ARGV = ("predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa")
STARTUP_TARGET_S = 0.5
STARTUP_RUNS = 7


def _membrane(radius_m: float) -> Membrane:
    return Membrane(radius_m=radius_m, thickness_m=THICKNESS_M, youngs_modulus_pa=MODULUS_PA)


def _call(name: str, membrane: Membrane, pressure: Any, voltage: Any) -> Any:
    tolerance = AUTO_TOLERANCE if name == "auto" else None
    return predict(membrane, pressure, voltage, model=name, tolerance=tolerance)


def reference_grid() -> list[dict[str, Any]]:
    """Return the grid points with the full solve's apex (NaN where no state)."""
    points = []
    cases: list[tuple[float, float, tuple[float, ...]]] = [(a, p, VOLTAGES_V) for a in RADII_M for p in PRESSURES_PA]
    cases += [(0.016, p, (0.0,)) for p in FOLD_PRESSURES_PA]
    for radius_m, pressure, base_volts in cases:
        membrane = _membrane(radius_m)
        v_c = float(snap_through_voltage(membrane, pressure))
        volts = [*base_volts, *(v_c * (1.0 - k) for k in FOLD_APPROACH)]
        full = predict(membrane, np.full(len(volts), pressure), np.array(volts), model="neo-hookean-full")
        for v, apex, status in zip(volts, full.apex_deflection_m, full.status):
            points.append(
                {
                    "radius_m": radius_m,
                    "pressure_pa": pressure,
                    "voltage_v": v,
                    "apex_m": float(apex),
                    "status": str(status),
                    "v_c": v_c,
                }
            )
    return points


def errors(name: str, points: list[dict[str, Any]]) -> np.ndarray:
    """Return relative apex errors of `name` against the reference where its state is ok.

    A model that reports no deflection there (NaN) counts as an infinite error.
    """
    out = []
    for radius_m in RADII_M:
        chosen = [p for p in points if p["radius_m"] == radius_m and p["status"] == "ok"]
        if not chosen:
            continue
        r = _call(
            name,
            _membrane(radius_m),
            np.array([p["pressure_pa"] for p in chosen]),
            np.array([p["voltage_v"] for p in chosen]),
        )
        ref = np.array([p["apex_m"] for p in chosen])
        out.extend(np.abs(np.asarray(r.apex_deflection_m) / ref - 1.0))
    return np.nan_to_num(np.array(out), nan=np.inf)


def time_scalar(name: str) -> float:
    """Return seconds per scalar call (median of repeats; the full solve on fresh inputs)."""
    membrane = _membrane(0.016)
    if name == "neo-hookean-full":
        samples = []
        for k in range(3):  # a fresh pressure each time: nothing cached
            start = time.perf_counter()
            _call(name, membrane, 1300.0 + 7.31 * k + 0.123, 2000.0)
            samples.append(time.perf_counter() - start)
        return statistics.median(samples)
    _call(name, membrane, 1370.0, 2000.0)  # load tables and modules first
    repeats, samples = 200, []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            _call(name, membrane, 1370.0, 2000.0)
        samples.append((time.perf_counter() - start) / repeats)
    return min(samples)


def time_vectorised(name: str) -> float:
    """Return seconds per element of one call over VECTOR_SIZE inputs (full: 3 inputs)."""
    membrane = _membrane(0.016)
    rng = np.random.default_rng(1)
    if name == "neo-hookean-full":
        pressures, volts = 1200.0 + rng.uniform(0.0, 100.0, 3), rng.uniform(0.0, 3000.0, 3)
    else:
        pressures, volts = rng.uniform(1100.0, 1400.0, VECTOR_SIZE), rng.uniform(0.0, 3000.0, VECTOR_SIZE)
    if name != "neo-hookean-full":  # a warm-up would fill the full solve's fold cache
        _call(name, membrane, pressures[:10], volts[:10])
    best = np.inf
    for _ in range(1 if name == "neo-hookean-full" else 3):
        start = time.perf_counter()
        _call(name, membrane, pressures, volts)
        best = min(best, time.perf_counter() - start)
    return best / pressures.size


def run() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Measure every model; return (rows for the report, the reference grid)."""
    points = reference_grid()
    rows = []
    for name in MODELS:
        err = errors(name, points)
        rows.append(
            {
                "model": name if name != "auto" else f"auto ({AUTO_TOLERANCE:.0%})",
                "seconds_per_eval": time_scalar(name),
                "seconds_per_eval_vectorised": time_vectorised(name),
                "max_rel_error": float(np.max(err)),
                "median_rel_error": float(np.median(err)),
            }
        )
    return rows, points


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(9.0, 5.0))
    floor = 1e-10  # the reference itself has zero error: show it on the log axis's floor
    for index, row in enumerate(rows):
        color = f"C{index}"
        error = max(row["max_rel_error"], floor)
        label = (
            row["model"]
            if row["max_rel_error"] > 0
            else f"{row['model']}\n(the reference: error 0,\ndrawn at {floor:g})"
        )
        ax.scatter(row["seconds_per_eval"], error, marker="o", color=color, label=label)
        ax.scatter(row["seconds_per_eval_vectorised"], error, marker="s", facecolors="none", edgecolors=color)
    kinds = [
        Line2D([], [], marker="o", ls="", color="0.3", label="scalar call"),
        Line2D([], [], marker="s", ls="", mfc="none", color="0.3", label="vectorised over 1e5"),
    ]
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + kinds, fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("seconds per evaluation")
    ax.set_ylabel("max relative apex error vs full neo-Hookean")
    ax.set_title("dea-bench models: speed against error")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _targets(rows: list[dict[str, Any]]) -> list[str]:
    by = {r["model"]: r for r in rows}
    fast, full, paper = by["neo-hookean"], by["neo-hookean-full"], by["paper"]
    speedup = full["seconds_per_eval"] / fast["seconds_per_eval"]
    cost = fast["seconds_per_eval_vectorised"] / paper["seconds_per_eval_vectorised"]
    return [
        f"fast neo-Hookean max error {fast['max_rel_error']:.2e} (target <= 1e-3): "
        f"{'met' if fast['max_rel_error'] <= 1e-3 else 'MISSED'}",
        f"fast vs full, scalar: {speedup:,.0f}x faster (target >= 1000x): {'met' if speedup >= 1000 else 'MISSED'}",
        f"fast vs paper closed form, vectorised: {cost:.1f}x the cost (target <= 10x): "
        f"{'met' if cost <= 10 else 'MISSED'}",
    ]


def _cases_table(points: list[dict[str, Any]]) -> list[list[str]]:
    """The README's paper cases: each model's apex (mm) and the snap-through voltage."""
    cases = [(0.009, 1370.0), (0.012, 1370.0), (0.016, 1370.0), (0.016, 1170.0), (0.016, 1270.0)]
    out = []
    for radius_m, pressure in cases:
        membrane = _membrane(radius_m)
        for volts in (0.0, 3000.0):
            cells = [f"{radius_m * 1e3:g}", f"{pressure / 1e3:.2f}", f"{volts / 1e3:g}"]
            for name in ("paper", "ritz-maxwell", "hencky", "neo-hookean", "neo-hookean-full"):
                r = _call(name, membrane, pressure, volts)
                mark = "" if r.status == "ok" else f" ({r.status})"
                cells.append(f"{r.apex_deflection_m * 1e3:.2f}{mark}")
            v_c = float(snap_through_voltage(membrane, pressure))
            cells.append(f"{v_c / 1e3:.2f}")
            out.append(cells)
    return out


# The full solve with the water column, from cold caches: the paper's pipes at 1.37 kPa, and
# a thin membrane at a low head, wrinkled at 3 kV (the hard case).
WATER_CASES = ((0.009, 100e-6, 1370.0), (0.012, 100e-6, 1370.0), (0.016, 100e-6, 1370.0), (0.016, 50e-6, 405.0))
WATER_VOLTAGE_V = 3000.0


def water_rows() -> list[dict[str, Any]]:
    """Per WATER_CASES: V_c with the column (CPU s, ODE right-hand-side evaluations) from cold
    caches, then one state at WATER_VOLTAGE_V (the same), and the fast path's apex against it."""
    rows = []
    for radius_m, thickness_m, pressure_pa in WATER_CASES:
        membrane = Membrane(radius_m=radius_m, thickness_m=thickness_m, youngs_modulus_pa=MODULUS_PA)
        stability.clear_caches()
        with budget.limit(10**12) as fold_cost:
            start = time.process_time()
            v_c = float(snap_through_voltage(membrane, pressure_pa, water_column=True))
            fold_s = time.process_time() - start
        with budget.limit(10**12) as state_cost:
            start = time.process_time()
            full = predict(membrane, pressure_pa, WATER_VOLTAGE_V, model="neo-hookean-full", water_column=True)
            state_s = time.process_time() - start
        fast = predict(membrane, pressure_pa, WATER_VOLTAGE_V, model="neo-hookean", water_column=True)
        rows.append(
            {
                "radius_m": radius_m,
                "thickness_m": thickness_m,
                "pressure_pa": pressure_pa,
                "snap_through_voltage_v": v_c,
                "snap_through_cpu_s": fold_s,
                "snap_through_rhs_evaluations": fold_cost.used,
                "state_status": str(full.status),
                "state_cpu_s": state_s,
                "state_rhs_evaluations": state_cost.used,
                "fast_status": str(fast.status),
                "fast_rel_error": float(fast.apex_deflection_m / full.apex_deflection_m - 1.0),
            }
        )
    return rows


def _water_table(rows: list[dict[str, Any]]) -> list[list[str]]:
    return [
        [
            f"{r['radius_m'] * 1e3:g}",
            f"{r['thickness_m'] * 1e6:g}",
            f"{r['pressure_pa']:g}",
            f"{r['snap_through_voltage_v'] / 1e3:.4f}",
            f"{r['snap_through_cpu_s']:.2f}",
            f"{r['snap_through_rhs_evaluations']:,}",
            r["state_status"],
            f"{r['state_cpu_s']:.2f}",
            f"{r['state_rhs_evaluations']:,}",
            f"{r['fast_rel_error']:+.2e} ({r['fast_status']})",
        ]
        for r in rows
    ]


def startup_seconds(runs: int = STARTUP_RUNS) -> tuple[float, float]:
    """Return the median wall times, s, of `dea-bench predict` and of `python -c "import numpy"`."""
    predict_argv = [sys.executable, "-m", "dea_bench", *PREDICT_ARGV, "--voltage", "3kV"]
    numpy_argv = [sys.executable, "-c", "import numpy"]
    subprocess.run(predict_argv, check=True, capture_output=True)  # warm the file cache
    predict_s: list[float] = []
    numpy_s: list[float] = []
    for _ in range(runs):  # interleaved, so a burst of load on the machine hits both
        for argv, times in ((predict_argv, predict_s), (numpy_argv, numpy_s)):
            start = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True)
            times.append(time.perf_counter() - start)
    return statistics.median(predict_s), statistics.median(numpy_s)


def main(json_output: bool, out_dir: Path) -> int:
    """Run the benchmark; print a table (or JSON) and save the speed/error plot."""
    rows, points = run()
    out_dir.mkdir(parents=True, exist_ok=True)
    _plot(rows, out_dir / PLOT_NAME)
    if json_output:
        print(json.dumps(rows, indent=2))
        return 0
    header = ["model", "s/eval (scalar)", "s/eval (vectorised)", "max rel error", "median rel error"]
    body = [
        [
            r["model"],
            f"{r['seconds_per_eval']:.3g}",
            f"{r['seconds_per_eval_vectorised']:.3g}",
            f"{r['max_rel_error']:.3g}",
            f"{r['median_rel_error']:.3g}",
        ]
        for r in rows
    ]
    n_ref = sum(p["status"] == "ok" for p in points)
    near = sum(p["status"] == "ok" and p["voltage_v"] > 0.98 * p["v_c"] for p in points)
    _print_table(
        f"Balloon models against the full neo-Hookean solve ({n_ref} taut states, {near} within 2 % of V_c)",
        header,
        body,
    )
    for line in _targets(rows):
        print(line)
    cases_header = [
        "a mm",
        "p kPa",
        "V kV",
        "paper",
        "ritz-maxwell",
        "hencky",
        "neo-hookean",
        "neo-hookean-full",
        "V_c kV",
    ]
    _print_table("Paper cases: apex deflection (mm)", cases_header, _cases_table(points))
    water_header = [
        "a mm",
        "t um",
        "p Pa",
        "V_c kV",
        "V_c CPU s",
        "V_c ODE evals",
        f"{WATER_VOLTAGE_V / 1e3:g} kV state",
        "CPU s",
        "ODE evals",
        "fast path's apex error",
    ]
    _print_table(
        "neo-hookean-full with the water column, cold caches (V_c, then one state)",
        water_header,
        _water_table(water_rows()),
    )
    predict_s, numpy_s = startup_seconds()
    verdict = "met" if predict_s < STARTUP_TARGET_S else "NOT met"
    print(
        f"start-up, dea-bench predict (neo-hookean, 1.37 kPa, 3 kV): {predict_s:.3f} s wall, "
        f"{predict_s / numpy_s:.2f}x python -c 'import numpy' ({numpy_s:.3f} s); "
        f"target < {STARTUP_TARGET_S:g} s: {verdict}"
    )
    print(f"plot: {out_dir / PLOT_NAME}")
    return 0


def _print_table(title: str, header: list[str], body: list[list[str]]) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # plain text when rich is missing
        print(title)
        widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
        for row in [header, *body]:
            print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)))
        return
    table = Table(title=title)
    for column in header:
        table.add_column(column)
    for row in body:
        table.add_row(*row)
    Console(width=140).print(table)
