"""`dea-bench report` of a cyclic run: apex against time with the prediction, amplitude and
mean per cycle, the hysteresis loop, the monitor trace; the summary text.

Every plot is drawn from the run folder alone (run.json, steps.csv, monitor.csv). The
prediction drawn is the quasi-static one the run compared against (the model's static
apex at the output expected at each frame's time); the plots say so.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.core.errors import RecordLost
from dea_bench.protocols.common import Report
from dea_bench.run.record import read_csv_rows, read_run, read_steps

FIGSIZE = (9.0, 5.0)


def _column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    """A steps.csv column as floats, NaN where empty or not a number (for plotting only)."""
    return np.array([_number(r.get(name)) for r in rows], dtype=float)


def _number(cell: str | None) -> float:
    try:
        return float(cell) if cell is not None and cell != "" else math.nan
    except ValueError:  # a damaged cell (a NUL byte, a torn number): no point
        return math.nan


def _monitor(run_dir: Path) -> dict[str, np.ndarray] | None:
    """monitor.csv's columns as floats (None without one, or without rows); RecordLost when it
    is a folder or cannot be read."""
    rows = read_csv_rows(run_dir, "monitor.csv")
    if not rows:
        return None
    return {name: _column(rows, name) for name in rows[0] if name is not None}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _ended(info: dict[str, Any], ax: Any) -> None:
    """Mark where a run that did not complete ended (its reason in the legend)."""
    if info.get("status") != "completed" and info.get("bench_time_end_s") is not None:
        ax.axvline(float(info["bench_time_end_s"]), color="crimson", ls=":", label=f"ended: {info.get('reason')}")


def plot_apex(plt: Any, rows: list[dict[str, str]], info: dict[str, Any], path: Path) -> Path:
    """Measured apex (points) and the quasi-static prediction (line) against bench time."""
    t, measured, predicted = (
        _column(rows, "time_s"),
        _column(rows, "apex_measured_m"),
        _column(rows, "apex_predicted_m"),
    )
    fig, (top, bottom) = plt.subplots(2, 1, figsize=FIGSIZE, sharex=True, height_ratios=[3, 1])
    top.plot(t, predicted * 1e3, "-", color="0.4", lw=1, label="predicted (quasi-static)")
    top.plot(t, measured * 1e3, ".", ms=3, color="tab:blue", label="measured")
    top.set_ylabel("apex deflection (mm)")
    top.set_title(f"{info.get('protocol_name', '')}: apex against time")
    _ended(info, top)
    top.legend(loc="best", fontsize=8)
    bottom.plot(t, _column(rows, "voltage_set_v") / 1e3, "-", color="tab:orange", lw=1)
    bottom.set_ylabel("expected (kV)")
    bottom.set_xlabel("bench time (s)")
    return _save(fig, path)


def plot_cycles(plt: Any, rows: list[dict[str, str]], info: dict[str, Any], path: Path) -> Path | None:
    """Amplitude (high minus low apex) and mean apex of each measured cycle against time."""
    closing = [r for r in rows if r.get("measured_cycle") not in (None, "")]
    if not closing:
        return None
    t = _column(closing, "time_s")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=FIGSIZE, sharex=True)
    top.plot(t, _column(closing, "cycle_amplitude_m") * 1e6, "o", ms=3, label="measured")
    top.plot(
        t, _column(closing, "cycle_amplitude_predicted_m") * 1e6, "-", color="0.4", label="predicted (quasi-static)"
    )
    top.set_ylabel("amplitude per cycle (um)")
    top.set_title(f"{info.get('protocol_name', '')}: each measured cycle")
    top.legend(fontsize=8)
    bottom.plot(t, _column(closing, "cycle_mean_m") * 1e3, "o", ms=3, label="measured mean")
    bottom.plot(t, _column(closing, "cycle_mean_predicted_m") * 1e3, "-", color="0.4", label="predicted mean")
    bottom.set_ylabel("mean apex (mm)")
    bottom.set_xlabel("bench time (s)")
    bottom.legend(fontsize=8)
    return _save(fig, path)


def plot_hysteresis(plt: Any, rows: list[dict[str, str]], info: dict[str, Any], path: Path) -> Path | None:
    """Apex against the expected output for each wave step (the loop; quasi-static: a line)."""
    waves = [r for r in rows if r.get("waveform") not in ("dc", "", None)]
    if not waves:
        return None
    fig, ax = plt.subplots(figsize=FIGSIZE)
    for step in sorted({n for n in (_number(r.get("step")) for r in waves) if math.isfinite(n)}):
        mine = [r for r in waves if _number(r.get("step")) == step]
        v, w = _column(mine, "voltage_set_v") / 1e3, _column(mine, "apex_measured_m") * 1e3
        ax.plot(v, w, ".", ms=3, label=f"step {step:g} measured")
        order = np.argsort(v)
        ax.plot(v[order], _column(mine, "apex_predicted_m")[order] * 1e3, "-", color="0.4", lw=1)
    ax.plot([], [], "-", color="0.4", label="predicted (quasi-static)")
    ax.set_xlabel("expected output (kV)")
    ax.set_ylabel("apex deflection (mm)")
    ax.set_title(f"{info.get('protocol_name', '')}: apex against voltage (hysteresis loop)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_monitor(plt: Any, trace: dict[str, np.ndarray] | None, info: dict[str, Any], path: Path) -> Path | None:
    """The watchdog's trace at its rate: voltage monitor against the setpoint, and the current."""
    if trace is None or not len(trace.get("time_s", ())):
        return None
    fig, (top, bottom) = plt.subplots(2, 1, figsize=FIGSIZE, sharex=True)
    t = trace["time_s"]
    top.plot(t, trace["voltage_monitor_v"] / 1e3, "-", lw=0.8, label="voltage monitor")
    top.plot(t, trace["voltage_set_v"] / 1e3, "-", lw=0.8, color="0.5", label="setpoint (a wave: its peak)")
    top.set_ylabel("HV (kV)")
    top.set_title(f"{info.get('protocol_name', '')}: the watchdog's trace")
    _ended(info, top)
    top.legend(fontsize=8)
    bottom.plot(t, trace["current_a"] * 1e6, "-", lw=0.8, color="tab:red")
    limit_a = (info.get("limits") or {}).get("current_limit_a")
    peak_a = float(np.nanmax(np.abs(trace["current_a"]))) if np.isfinite(trace["current_a"]).any() else 0.0
    if limit_a and float(limit_a) <= 5.0 * peak_a:
        bottom.axhline(float(limit_a) * 1e6, color="crimson", ls="--", lw=0.8, label="current limit")
        bottom.legend(fontsize=8)
    elif limit_a:  # a limit far above the trace would flatten it: said, not drawn
        bottom.set_title(f"current limit {float(limit_a) * 1e6:.4g} uA (off the scale)", fontsize=8)
    bottom.set_ylabel("current (uA)")
    bottom.set_xlabel("bench time (s)")
    return _save(fig, path)


def _fmt(value: Any, scale: float, unit: str, digits: int = 3) -> str:
    return "-" if value is None else f"{float(value) * scale:.{digits}g} {unit}"


def summary_text(info: dict[str, Any]) -> str:
    """The run in lines: how it ended, its counts, and each step's summary."""
    lines = [
        f"cyclic run {info.get('protocol_name')}: {info.get('status')} ({info.get('reason')})",
        f"  {info.get('cycles', 0)} cycles, {float(info.get('time_at_voltage_s') or 0.0):.1f} s at voltage "
        f"(within {float(info.get('peak_band', 0.05)):.0%} of each step's peak)",
        f"  prediction: {info.get('prediction', 'quasi-static')}",
    ]
    for s in info.get("step_summaries") or []:
        if not isinstance(s, dict):  # a damaged entry: no line
            continue
        if s.get("waveform") == "dc":
            lines.append(
                f"  step {s.get('step')} {s.get('label')}: apex {_fmt(s.get('apex_first_m'), 1e3, 'mm', 4)} -> "
                f"{_fmt(s.get('apex_last_m'), 1e3, 'mm', 4)} (creep {_fmt(s.get('creep_m'), 1e6, 'um')}, "
                f"{_fmt(s.get('creep_m_per_decade'), 1e6, 'um/decade')}), predicted "
                f"{_fmt(s.get('apex_predicted_m'), 1e3, 'mm', 4)}"
            )
        else:
            lines.append(
                f"  step {s.get('step')} {s.get('label')}: {s.get('cycles_measured')} cycles measured, amplitude "
                f"{_fmt(s.get('amplitude_m'), 1e6, 'um')} (sd {_fmt(s.get('amplitude_sd_m'), 1e6, 'um')}; "
                f"predicted {_fmt(s.get('amplitude_predicted_m'), 1e6, 'um')}), mean drift "
                f"{_fmt(s.get('drift_m_per_s'), 1e9, 'nm/s')}, "
                f"loop area {_fmt(s.get('hysteresis_area_m_v'), 1e3, 'mm V')} "
                f"({_fmt(s.get('hysteresis_excess_m_v'), 1e3, 'mm V')} +- "
                f"{_fmt(s.get('hysteresis_excess_sigma_m_v'), 1e3, 'mm V')} over the quasi-static loop)"
            )
    if info.get("evidence_frames"):
        lines.append(f"  evidence kept: {len(info['evidence_frames'])} last frames, and monitor.csv")
    return "\n".join(lines)


def make_report(run_dir: Path, profile_steps: int = 3, reference: Path | str | None = None) -> Report:
    """Draw a cyclic run's plots into its folder; return the summary and the plot files."""
    run_dir = Path(run_dir)
    info = read_run(run_dir)
    rows = read_steps(run_dir)
    plt = _pyplot()
    plots = [plot_apex(plt, rows, info, run_dir / "apex_time.png")]
    for drawn in (
        plot_cycles(plt, rows, info, run_dir / "cycles.png"),
        plot_hysteresis(plt, rows, info, run_dir / "hysteresis.png"),
        plot_monitor(plt, _monitor(run_dir), info, run_dir / "monitor.png"),
    ):
        if drawn is not None:
            plots.append(drawn)
    text = summary_text(info)
    (run_dir / "summary.txt").write_text(text + "\n", encoding="utf-8")
    return Report(text, plots)


def is_cyclic_run(run_dir: Path) -> bool:
    """True when the run folder's run.json says its kind is cyclic (False when it cannot be read)."""
    try:
        return read_run(Path(run_dir)).get("kind") == "cyclic"
    except RecordLost:
        return False
