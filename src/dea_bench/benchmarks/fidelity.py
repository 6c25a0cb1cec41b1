"""`dea-bench benchmark fidelity`: how close each model comes to the paper's measurements.

The paper (Koike & Hayakawa 2021, docs/model-paper.md) reports two measured apex
deflections of one specimen: a = 16 mm, t = 100 um, E = 0.80 MPa (nominal), p = 1.37 kPa:
7.84 mm at 0 kV and 8.99 mm at 3 kV. For every model: the error with the nominal inputs,
with the water column (large-strain models), calibrated on the 0 kV point (the modulus
fitted, thickness held, then 3 kV predicted), and, for comparison, with the thickness
fitted instead. Speed side by side: seconds per prediction (and per calibration).

Also: the dry run of protocols/paper-fig7-voltage-sweep.toml on benches/simulated.toml
(a specimen 5 % stiffer and 3 % thinner than the protocol, water-filled), with the live
calibration on its first step: max |error| of the nominal and of the calibrated
prediction over the sweep (target: calibrated within 0.5 % at every step); the water
column's fast path against its full solve over a spread of states (its 0.1 % target);
and the start-up time of `dea-bench predict` (a fresh interpreter).
"""

from __future__ import annotations

import contextlib
import json
import math
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq

from dea_bench.model import Membrane, calibrate_modulus, predict
from dea_bench.protocols.balloon.row import COLUMNS

RADIUS_M, THICKNESS_M, MODULUS_PA, PRESSURE_PA = 0.016, 100e-6, 0.80e6, 1370.0
MEASURED_M = {0.0: 7.84e-3, 3000.0: 8.99e-3}  # the paper's Fig. 5a/6a text
CALIBRATED_TARGET = 0.02  # calibrated prediction at 3 kV within 2 % of the measurement
DRY_RUN_TARGET = 0.005  # on the simulated departing specimen: calibrated within 0.5 % at every step
# In dea_bench/data, copies of benches/simulated.toml and the protocol (tests keep them
# equal), so an installed copy runs the benchmark from any folder.
DRY_RUN_BENCH_FILE = "simulated-bench.toml"
FIT_TARGET_S = 1e-3  # one calibration fit, with or without the water column
WATER_TARGET = 1e-3  # the fast path's bound against the full solve, with the column too
MODELS = ("paper", "ritz-maxwell", "hencky", "neo-hookean", "neo-hookean-full")
WATER_MODELS = ("neo-hookean", "neo-hookean-full")
PREDICT_ARGS = ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa"]


def _membrane() -> Membrane:
    return Membrane(radius_m=RADIUS_M, thickness_m=THICKNESS_M, youngs_modulus_pa=MODULUS_PA)


def _timed(function: Any, repeats: int) -> tuple[Any, float]:
    """Return (the result, median seconds per call)."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return result, statistics.median(times)


def _row(model: str, variant: str, apex: dict[float, float], seconds: float, note: str = "") -> dict[str, Any]:
    errors = {v: apex[v] / MEASURED_M[v] - 1.0 if math.isfinite(apex[v]) else math.nan for v in MEASURED_M}
    return {
        "model": model,
        "variant": variant,
        "apex_0kv_m": apex[0.0],
        "error_0kv": errors[0.0],
        "apex_3kv_m": apex[3000.0],
        "error_3kv": errors[3000.0],
        "seconds": seconds,
        "note": note,
    }


def paper_rows() -> list[dict[str, Any]]:
    """Return one row per model and variant at the paper's two measured points."""
    membrane = _membrane()
    rows = []
    for model in MODELS:
        for water in (False, True) if model in WATER_MODELS else (False,):
            repeats = 1 if model == "neo-hookean-full" else 50
            apex = {}
            seconds = 0.0
            for voltage in MEASURED_M:
                result, spent = _timed(
                    lambda v=voltage, w=water, m=model: predict(membrane, PRESSURE_PA, v, model=m, water_column=w),
                    repeats,
                )
                apex[voltage] = float(result.apex_deflection_m)
                seconds = max(seconds, spent)
            note = "no voltage term (Eq. 22)" if model == "paper" else ""
            rows.append(_row(model, "nominal, water column" if water else "nominal", apex, seconds, note))
    for water in (False, True):
        fit, seconds = _timed(
            lambda w=water: calibrate_modulus(membrane, PRESSURE_PA, 0.0, MEASURED_M[0.0], water_column=w), 50
        )
        apex = {v: float(fit.predict(PRESSURE_PA, v).apex_deflection_m) for v in MEASURED_M}
        variant = "calibrated at 0 kV" + (", water column" if water else "")
        note = f"E = {fit.modulus_pa / 1e6:.4f} MPa (s/eval: the fit)"
        rows.append(_row("neo-hookean", variant, apex, seconds, note))
    thickness_m = _fit_thickness(membrane)
    fitted = replace(membrane, thickness_m=thickness_m)
    apex = {v: float(predict(fitted, PRESSURE_PA, v).apex_deflection_m) for v in MEASURED_M}
    rows.append(_row("neo-hookean", "thickness fitted at 0 kV", apex, math.nan, f"t = {thickness_m * 1e6:.2f} um"))
    return rows


def _fit_thickness(membrane: Membrane) -> float:
    """Return the thickness that gives the measured 0 kV apex (the modulus held): a comparison."""

    def residual(thickness_m: float) -> float:
        return predict(replace(membrane, thickness_m=thickness_m), PRESSURE_PA, 0.0).apex_deflection_m - MEASURED_M[0.0]

    return brentq(residual, 0.5 * THICKNESS_M, 1.5 * THICKNESS_M, xtol=1e-13)


def fit_seconds() -> dict[str, float]:
    """Return the median seconds of one calibration fit at each measured point, dry and wet."""
    membrane = Membrane(RADIUS_M, THICKNESS_M, MODULUS_PA)
    out = {}
    for voltage_v, apex_m in MEASURED_M.items():
        for water in (False, True):
            name = f"{voltage_v / 1e3:g} kV" + (", water column" if water else "")
            out[name] = _timed(
                lambda v=voltage_v, d=apex_m, w=water: calibrate_modulus(membrane, PRESSURE_PA, v, d, water_column=w),
                50,
            )[1]
    return out


def water_fast_path() -> dict[str, Any]:
    """Return the fast path's error against the full solve with the column, over a spread of states."""
    from dea_bench.model import stability
    from dea_bench.model.lookup import load_table
    from dea_bench.model.water import evaluate_water_scalar

    rng = np.random.default_rng(2026)
    table = load_table()
    errors, fast_s, full_s = [], [], []
    states = [(0.822, 0.0, 0.094), (0.822, 0.0813, 0.094), (0.822, 0.17, 0.094)]
    while len(states) < 12:
        pressure, water = float(rng.uniform(0.05, 1.8)), float(rng.uniform(0.01, 0.3))
        fold = stability.fold_group(pressure)
        if math.isfinite(fold):
            states.append((pressure, float(rng.uniform(0.0, 0.9) * fold), water))
    for pressure, phi2, water in states:
        (apex, _, status, _, _, _), seconds = _timed(
            lambda p=pressure, f=phi2, g=water: evaluate_water_scalar(table, p, f, g), 20
        )
        fast_s.append(seconds)
        start = time.perf_counter()
        eq = stability.equilibrium(pressure, phi2, water=water)
        full_s.append(time.perf_counter() - start)
        if eq.status == "ok" and status == "ok" and eq.state is not None:
            errors.append(abs(apex / eq.state.apex - 1.0))
    return {
        "states": len(errors),
        "max_error": max(errors),
        "median_error": statistics.median(errors),
        "fast_seconds": statistics.median(fast_s),
        "full_seconds": statistics.median(full_s),
    }


def dry_run() -> dict[str, Any]:
    """Run the Fig. 7 sweep on benches/simulated.toml; return the nominal and calibrated errors."""
    import tempfile

    from dea_bench.benchmarks.runner import packaged_protocol

    with packaged_protocol() as protocol, packaged_bench() as bench_path, tempfile.TemporaryDirectory() as folder:
        return _dry_run(protocol, bench_path, Path(folder))


@contextlib.contextmanager
def packaged_bench() -> Iterator[Path]:
    """Yield the path of the shipped copy of benches/simulated.toml."""
    from dea_bench.benchmarks.runner import packaged_file

    with packaged_file(DRY_RUN_BENCH_FILE) as path:
        yield path


def _dry_run(protocol: Any, bench_path: Path, folder: Path) -> dict[str, Any]:
    import io
    import logging
    import threading

    from dea_bench.bench.config import load_bench
    from dea_bench.bench.open import open_bench
    from dea_bench.core.clock import VirtualClock
    from dea_bench.protocols.balloon.loop import run_protocol
    from dea_bench.run.live import PlainLive
    from dea_bench.run.record import Recorder, read_run, read_steps

    config = load_bench(bench_path)
    clock = VirtualClock()
    run_dir = folder / "run"
    recorder = Recorder(
        run_dir,
        protocol_path=protocol.path,
        protocol_text=protocol.text,
        bench_path=bench_path,
        bench_text=bench_path.read_text(),
        columns=COLUMNS,
    )
    start = time.perf_counter()
    quiet = logging.getLogger("dea_bench")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # the run's own warnings (a stage homing) are not the figures
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), live=PlainLive(io.StringIO()))
    finally:
        bench.close()
        quiet.setLevel(level)
    wall_s = time.perf_counter() - start
    rows = read_steps(run_dir)
    fits = read_run(run_dir).get("specimen_fit") or []
    nominal, calibrated = [], []
    for row in rows:
        measured_m = float(row["apex_measured_m"])
        nominal.append(measured_m / float(row["apex_predicted_m"]) - 1.0)
        if row["apex_calibrated_m"] and int(row["step"]) > 0:  # the fitted step itself is exact by construction
            calibrated.append(measured_m / float(row["apex_calibrated_m"]) - 1.0)
    worst = max(calibrated, key=abs) if calibrated else math.nan
    return {
        "status": result.status,
        "steps": len(rows),
        "max_nominal_error": max(nominal, key=abs),
        "max_calibrated_error": worst,
        "fitted_modulus_pa": fits[0]["modulus_pa"] if fits else None,
        "wall_s": wall_s,
    }


def startup_seconds() -> dict[str, float]:
    """Return the wall time of `dea-bench predict` in a fresh interpreter (median of 3)."""
    variants = {
        "predict": PREDICT_ARGS,
        "predict --water-column": [*PREDICT_ARGS, "--water-column"],
        "predict --calibrate 0kV=7.84mm --voltage 3kV": [
            *PREDICT_ARGS,
            "--calibrate",
            "0kV=7.84mm",
            "--voltage",
            "3kV",
        ],
    }
    out = {}
    subprocess.run([sys.executable, "-m", "dea_bench", *PREDICT_ARGS], check=True, capture_output=True)  # warm caches
    for name, argv in variants.items():
        times = []
        for _ in range(3):
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "dea_bench", *argv], check=True, capture_output=True)
            times.append(time.perf_counter() - start)
        out[name] = statistics.median(times)
    return out


def main(json_output: bool, out_dir: Path) -> int:
    """Run the benchmark and print its figures (or JSON)."""
    rows = paper_rows()
    run = dry_run()
    water = water_fast_path()
    startup = startup_seconds()
    fits = fit_seconds()
    calibrated = next(r for r in rows if r["variant"] == "calibrated at 0 kV")
    targets = {
        "calibrated_error_3kv": calibrated["error_3kv"],
        "calibrated_target_met": abs(calibrated["error_3kv"]) <= CALIBRATED_TARGET,
        "water_fast_max_error": water["max_error"],
        "water_fast_target_met": water["max_error"] <= WATER_TARGET,
        "dry_run_calibrated_error": run["max_calibrated_error"],
        "dry_run_target_met": run["status"] == "completed" and abs(run["max_calibrated_error"]) <= DRY_RUN_TARGET,
        "fit_max_seconds": max(fits.values()),
        "fit_target_met": max(fits.values()) < FIT_TARGET_S,
    }
    if json_output:
        print(
            json.dumps(
                {
                    "rows": rows,
                    "dry_run": run,
                    "water_fast_path": water,
                    "fit_seconds": fits,
                    "startup_seconds": startup,
                    "targets": targets,
                }
            )
        )
        return 0
    print(
        "Paper's measured points: a = 16 mm, t = 100 um, E = 0.80 MPa, p = 1.37 kPa; 7.84 mm at 0 kV, 8.99 mm at 3 kV"
    )
    header = f"{'model':<17}{'variant':<34}{'0 kV mm':>9}{'error':>9}{'3 kV mm':>9}{'error':>9}{'s/eval':>11}  note"
    print(header)
    for r in rows:
        print(
            f"{r['model']:<17}{r['variant']:<34}{r['apex_0kv_m'] * 1e3:>9.3f}{r['error_0kv']:>+9.2%}"
            f"{r['apex_3kv_m'] * 1e3:>9.3f}{r['error_3kv']:>+9.2%}{_seconds(r['seconds']):>11}  {r['note']}"
        )
    print(
        f"water column, fast vs full over {water['states']} taut states: max {water['max_error']:.2e}, "
        f"median {water['median_error']:.2e} (target <= {WATER_TARGET:g}: "
        f"{'met' if targets['water_fast_target_met'] else 'NOT met'}); "
        f"{water['fast_seconds']:.2e} s/eval fast, {water['full_seconds']:.2f} s/eval full"
    )
    print(
        f"calibrated at 0 kV, predicted at 3 kV: {calibrated['error_3kv']:+.2%} "
        f"(target within {CALIBRATED_TARGET:.0%}: {'met' if targets['calibrated_target_met'] else 'NOT met'})"
    )
    print(
        f"dry run, Fig. 7 sweep on benches/simulated.toml ({run['steps']} steps, {run['status']}, "
        f"{run['wall_s']:.1f} s wall): max |error| nominal {run['max_nominal_error']:+.2%}, calibrated on step 0 "
        f"{run['max_calibrated_error']:+.2%} (target within {DRY_RUN_TARGET:.1%}: "
        f"{'met' if targets['dry_run_target_met'] else 'NOT met'}); fitted E = {run['fitted_modulus_pa'] / 1e6:.4f} MPa"
    )
    print(
        "calibration fit on one measured apex: "
        + ", ".join(f"{name} {seconds:.2e} s" for name, seconds in fits.items())
        + f" (target < {FIT_TARGET_S * 1e3:g} ms: {'met' if targets['fit_target_met'] else 'NOT met'})"
    )
    for name, seconds in startup.items():
        print(f"start-up, dea-bench {name}: {seconds:.2f} s")
    return 0


def _seconds(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.2e}"
