"""`dea-bench benchmark uncertainty`: are the apex's error bars the size of its errors?

The Fig. 7 sweep (protocols/paper-fig7-voltage-sweep.toml, 31 steps) is dry-run on
benches/simulated.toml (both shipped with the package) under four conditions of the
simulated bench's `[simulation]` section: as it is ("default": sensor noise 2 grey
levels, blur 0.8 px, 5 um of the dome's own scatter from state to state, 1 Pa of
transducer noise), with more camera noise, with more blur, and with a head that jitters.
Each condition runs with several seeds: the scale and the rim are one draw per run, common
to all its steps, so one run alone says little about them.

Per condition: chi2/dof of the measured apex against the simulator's truth (the true
specimen's apex at the step's set pressure and voltage, `dea_bench.simulators.plant.
true_state`) with the recorded total uncertainty (`apex_uncertainty_m`), over every
measured step of every seed; the same with the error bars as they were before the budget
(issue 24: the frames' terms all over sqrt(frames), as if each frame's floor, rim and
scale were its own, and no pressure or repeat term); the median uncertainty and each
term's median; the rms error; and the wall time per run (speed and error side by side).
Target: 0.5 <= chi2/dof <= 2 on every condition.
"""

from __future__ import annotations

import io
import json
import logging
import math
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.protocols.balloon.row import BUDGET_COLUMNS, COLUMNS

CHI2_RANGE = (0.5, 2.0)
SEEDS = (1, 2, 3, 4)


@dataclass(frozen=True)
class Condition:
    """One condition: what it changes in the bench file's `[simulation]` (and its `camera`)."""

    name: str
    simulation: dict[str, Any] = field(default_factory=dict)
    camera: dict[str, Any] = field(default_factory=dict)


CONDITIONS = (
    Condition("default"),
    Condition("camera noise 8", camera={"noise_std": 8.0}),
    Condition("blur 2.5 px", camera={"blur_px": 2.5}),
    Condition("head jitter 2 Pa", simulation={"head_jitter_pa": 2.0}),
)


def bench_config(condition: Condition, seed: int, base: Any = None) -> Any:
    """The simulated bench (benches/simulated.toml, or `base`) with the condition and the seed."""
    from dea_bench.bench.config import BenchConfig, load_bench
    from dea_bench.benchmarks.fidelity import packaged_bench

    if base is None:
        with packaged_bench() as path:
            base = load_bench(path)
    data = base.model_dump(mode="python", exclude_unset=True)
    simulation = data.setdefault("simulation", {})
    simulation.update(condition.simulation, seed=seed)
    simulation.setdefault("camera", {}).update(condition.camera)
    return BenchConfig.model_validate(data)


def dry_run(protocol: Any, config: Any, folder: Path) -> dict[str, Any]:
    """Run `protocol` on the simulated bench `config` (virtual clock) into `folder`; return the
    recorded rows of the measured steps with their truth (`truth_m`) and the wall time."""
    from dea_bench.bench.open import open_bench
    from dea_bench.core.clock import VirtualClock
    from dea_bench.protocols.balloon.loop import run_protocol
    from dea_bench.run.live import PlainLive
    from dea_bench.run.record import Recorder, read_steps
    from dea_bench.simulators.plant import true_state

    clock = VirtualClock()
    recorder = Recorder(
        folder,
        protocol_path=protocol.path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text="",
        columns=COLUMNS,
    )
    quiet = logging.getLogger("dea_bench")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # the run's own warnings (a stage homing) are not the figures
    start = time.perf_counter()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), live=PlainLive(io.StringIO()))
        assert bench.plant is not None
        settings = bench.plant.settings
    finally:
        bench.close()
        quiet.setLevel(level)
    wall_s = time.perf_counter() - start
    rows = []
    for row in read_steps(folder):
        if row.get("vision_quality") != "ok" or not row.get("apex_measured_m"):
            continue
        truth = true_state(
            settings.membrane,
            float(row["pressure_set_pa"]),
            float(row["voltage_set_v"]),
            water_column=settings.water_column,
        )
        rows.append({**row, "truth_m": truth.apex_m})
    return {"status": result.status, "rows": rows, "wall_s": wall_s}


def figures(rows: list[dict[str, Any]], frames: int = 5) -> dict[str, Any]:
    """chi2/dof with the total and with the error bars as before the budget (`frames` a step),
    the rms error, the mean error, the medians."""
    measured = np.array([float(r["apex_measured_m"]) for r in rows])
    truth = np.array([float(r["truth_m"]) for r in rows])
    error = measured - truth
    sigma = np.array([float(r["apex_uncertainty_m"]) for r in rows])

    def column(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r.get(name) not in (None, "") else math.nan for r in rows])

    fit = column("apex_sigma_fit_m")
    shared_m2 = sum(column(f"apex_sigma_{name}_m") ** 2 for name in ("floor", "rim", "view", "scale"))
    before = np.sqrt(fit**2 + shared_m2 / frames)  # every frame's term over sqrt(frames)
    terms = {}
    for name in BUDGET_COLUMNS:
        values = column(name)
        terms[name] = float(np.median(values[np.isfinite(values)])) if np.isfinite(values).any() else None
    return {
        "steps": len(rows),
        "chi2_dof": float(np.mean((error / sigma) ** 2)),
        "chi2_dof_before": float(np.mean((error / before) ** 2)) if np.all(before > 0) else math.nan,
        "median_sigma_m": float(np.median(sigma)),
        "rms_error_m": float(np.sqrt(np.mean(error**2))),
        "mean_error_m": float(np.mean(error)),
        "median_terms_m": terms,
    }


def run_condition(condition: Condition, seeds: tuple[int, ...], protocol: Any, folder: Path) -> dict[str, Any]:
    """Every seed's dry run of one condition, and the condition's figures over all of them."""
    rows: list[dict[str, Any]] = []
    walls: list[float] = []
    statuses: list[str] = []
    for seed in seeds:
        run = dry_run(protocol, bench_config(condition, seed), folder / f"{_slug(condition.name)}-seed{seed}")
        rows += run["rows"]
        walls.append(run["wall_s"])
        statuses.append(run["status"])
    out: dict[str, Any] = {"condition": condition.name, "seeds": list(seeds), "statuses": statuses}
    out["wall_s_per_run"] = walls
    out.update(figures(rows, protocol.steps()[0].frames))
    low, high = CHI2_RANGE
    out["target_met"] = bool(low <= out["chi2_dof"] <= high) and all(s == "completed" for s in statuses)
    return out


def run(seeds: tuple[int, ...] = SEEDS, conditions: tuple[Condition, ...] = CONDITIONS) -> list[dict[str, Any]]:
    """Every condition's figures (the runs in a temporary folder)."""
    from dea_bench.benchmarks.runner import packaged_protocol

    with packaged_protocol() as protocol, tempfile.TemporaryDirectory() as folder:
        return [run_condition(c, seeds, protocol, Path(folder)) for c in conditions]


def main(json_output: bool, out_dir: Path) -> int:
    """Run the benchmark and print its figures (or JSON)."""
    results = run()
    if json_output:
        print(json.dumps({"conditions": results, "chi2_range": list(CHI2_RANGE)}))
        return 0
    for line in table(results):
        print(line)
    return 0


def table(results: list[dict[str, Any]]) -> list[str]:
    """The printed figures: one line per condition, then each condition's median terms."""
    low, high = CHI2_RANGE
    lines = [
        f"Fig. 7 sweep on benches/simulated.toml, seeds {', '.join(str(s) for s in results[0]['seeds'])}:"
        " measured apex against the simulator's truth",
        f"{'condition':<18}{'steps':>6}{'chi2/dof':>10}{'before':>8}{'median sigma':>14}{'rms error':>11}"
        f"{'mean error':>12}{'s/run':>8}  target {low:g}..{high:g}",
    ]
    for r in results:
        lines.append(
            f"{r['condition']:<18}{r['steps']:>6}{r['chi2_dof']:>10.2f}{r['chi2_dof_before']:>8.1f}"
            f"{r['median_sigma_m'] * 1e6:>11.2f} um{r['rms_error_m'] * 1e6:>8.2f} um{r['mean_error_m'] * 1e6:>+9.2f} um"
            f"{float(np.mean(r['wall_s_per_run'])):>8.1f}  {'met' if r['target_met'] else 'NOT met'}"
        )
    lines.append(
        "chi2/dof: with the recorded total; before: with the error bars as they were (the frames' terms over"
        " sqrt(frames), no pressure or repeat term)"
    )
    names = [c.removeprefix("apex_sigma_").removesuffix("_m") for c in BUDGET_COLUMNS]
    lines.append("median terms, um: " + "".join(f"{n:>9}" for n in names))
    for r in results:
        values = [r["median_terms_m"][c] for c in BUDGET_COLUMNS]
        shown = "".join(f"{v * 1e6:>9.2f}" if v is not None else f"{'-':>9}" for v in values)
        lines.append(f"  {r['condition']:<16}" + shown)
    return lines


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in name)
