"""The report of a recorded run: PNG plots and a short text summary.

- apex_vs_voltage.png: measured (with its uncertainty) and predicted apex deflection
  against voltage, one colour per case (as the paper's Fig. 7).
- profiles.png: measured profiles (from the saved frames, through the vision code) and
  predicted profiles (the model) at chosen steps (as the paper's Figs. 5c and 6c).
- error_vs_voltage.png: measured minus predicted apex against voltage.
- summary.txt: how the run ended, the max and mean error, where the model stopped
  being valid (the first step whose prediction was not "ok" or whose error went beyond
  the warn tolerance).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.record import read_run, read_steps

log = logging.getLogger(__name__)

PROFILE_POINTS = 60


@dataclass(frozen=True)
class Report:
    """What `make_report` wrote: the summary text and the plot files."""

    summary: str
    plots: list[Path]


def _num(row: dict[str, str], name: str) -> float:
    """Return a steps.csv cell as float, NaN when empty."""
    text = row.get(name, "")
    return float(text) if text not in ("", None) else math.nan


def _column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    return np.array([_num(r, name) for r in rows], dtype=float)


def summarize(info: dict[str, Any], rows: list[dict[str, str]]) -> str:
    """Return the text summary of a run from run.json and steps.csv."""
    lines = [
        f"run {info.get('protocol_name', '?')}: {info.get('status')} ({info.get('reason')})"
        + (f": {info['detail']}" if info.get("detail") else ""),
        f"steps measured: {len(rows)} of {info.get('steps_planned', '?')}; model {info.get('model', '?')}",
    ]
    error_mm = _column(rows, "error_mm")
    error_rel = _column(rows, "error_rel")
    compared = np.isfinite(error_mm)
    if compared.any():
        i_max = int(np.nanargmax(np.abs(error_mm)))
        lines.append(
            f"apex error over {int(compared.sum())} compared steps: max |error| {abs(error_mm[i_max]):.3f} mm "
            f"({abs(error_rel[i_max]):.1%}) at step {rows[i_max]['step']}, "
            f"{_num(rows[i_max], 'voltage_set_v') / 1e3:g} kV; "
            f"mean |error| {np.nanmean(np.abs(error_mm)):.3f} mm ({np.nanmean(np.abs(error_rel)):.1%}); "
            f"mean error {np.nanmean(error_mm):+.3f} mm"
        )
    else:
        lines.append("no step was compared (no valid prediction with a good measurement)")
    invalid = [
        r
        for r in rows
        if r.get("prediction_status") not in ("ok", "") or r.get("step_status", "").endswith("deviation")
    ]
    if invalid:
        first = invalid[0]
        why = (
            f"prediction {first['prediction_status']!r}"
            if first.get("prediction_status") not in ("ok", "")
            else f"error beyond tolerance ({first['step_status']})"
        )
        lines.append(
            f"the model stopped being valid at step {first['step']} "
            f"(V = {_num(first, 'voltage_set_v') / 1e3:g} kV, p = {_num(first, 'pressure_set_pa') / 1e3:g} kPa): {why}"
        )
    else:
        lines.append("the model stayed valid at every measured step (prediction ok, error within the warn tolerance)")
    poor = [r for r in rows if r.get("vision_quality") not in ("ok", "")]
    if poor:
        lines.append(f"steps with a poor measurement: {', '.join(r['step'] + ':' + r['vision_quality'] for r in poor)}")
    return "\n".join(lines)


def choose_profile_steps(rows: list[dict[str, str]], count: int) -> list[dict[str, str]]:
    """Return up to `count` rows to draw profiles for: one per case if there are several
    cases, else spread over the voltage range (first, last and between)."""
    with_frames = [r for r in rows if r.get("frame")]
    if not with_frames:
        return []
    cases = sorted({r["case"] for r in with_frames}, key=int)
    if len(cases) > 1:
        chosen = [next(r for r in reversed(with_frames) if r["case"] == c) for c in cases]
        return chosen[:count]
    index = np.unique(np.round(np.linspace(0, len(with_frames) - 1, count)).astype(int))
    return [with_frames[i] for i in index]


def _measured_profile(run_dir: Path, row: dict[str, str]) -> tuple[np.ndarray, np.ndarray] | None:
    import cv2

    from dea_bench.vision import measure_frame

    path = run_dir / row["frame"]
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        log.warning("frame %s is missing or unreadable", path)
        return None
    measured = measure_frame(image, pipe_radius_m=_num(row, "radius_m"), profile_points=PROFILE_POINTS)
    if measured.quality != "ok" or measured.radius_m is None or measured.deflection_m is None:
        return None
    return np.asarray(measured.radius_m), np.asarray(measured.deflection_m)


def _predicted_profile(info: dict[str, Any], row: dict[str, str]) -> tuple[np.ndarray, np.ndarray] | None:
    from dea_bench.model import Membrane, predict

    specimen = info.get("specimen") or {}
    try:
        membrane = Membrane(
            radius_m=_num(row, "radius_m"),
            thickness_m=float(specimen["thickness_m"]),
            youngs_modulus_pa=float(specimen["youngs_modulus_pa"]),
            poisson_ratio=float(specimen.get("poisson_ratio", 0.5)),
            permittivity_rel=float(specimen.get("permittivity_rel", 2.72)),
        )
        prediction = predict(
            membrane,
            _num(row, "pressure_set_pa"),
            _num(row, "voltage_set_v"),
            model=row.get("model") or info.get("model"),
            profile_points=PROFILE_POINTS,
        )
    except Exception as exc:  # a report must still be drawn without the model
        log.warning("no predicted profile for step %s: %s", row["step"], exc)
        return None
    if prediction.status != "ok" or prediction.radius_m is None:
        return None
    return np.asarray(prediction.radius_m), np.asarray(prediction.deflection_m)


def make_report(run_dir: Path, profile_steps: int = 3) -> Report:
    """Write the plots and summary.txt into `run_dir`; return what was written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    info = read_run(run_dir)
    rows = read_steps(run_dir)
    summary = summarize(info, rows)
    (run_dir / "summary.txt").write_text(summary + "\n", encoding="utf-8")
    title = f"{info.get('protocol_name', run_dir.name)} ({info.get('status')})"
    cases = sorted({r["case"] for r in rows}, key=int)
    plots = [
        _plot_apex(plt, run_dir, info, rows, cases, title),
        _plot_error(plt, run_dir, rows, cases, title),
    ]
    chosen = choose_profile_steps(rows, profile_steps)
    if chosen:
        plots.append(_plot_profiles(plt, run_dir, info, chosen, title))
    return Report(summary=summary, plots=plots)


def _plot_apex(
    plt: Any, run_dir: Path, info: dict[str, Any], rows: list[dict[str, str]], cases: list[str], title: str
) -> Path:
    """Measured (with error bars) and predicted apex against voltage, one colour per case."""
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for k, case in enumerate(cases):
        part = [r for r in rows if r["case"] == case]
        kv = _column(part, "voltage_set_v") / 1e3
        label = _case_label(part[0])
        ax.errorbar(
            kv,
            _column(part, "apex_measured_mm"),
            yerr=_column(part, "apex_uncertainty_mm"),
            fmt="o",
            ms=4,
            color=colours(k),
            label=f"measured, {label}",
        )
        ax.plot(kv, _column(part, "apex_predicted_mm"), "-", color=colours(k), label=f"predicted ({info.get('model')})")
    ax.set(xlabel="voltage (kV)", ylabel="apex deflection (mm)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, run_dir / "apex_vs_voltage.png")


def _plot_error(plt: Any, run_dir: Path, rows: list[dict[str, str]], cases: list[str], title: str) -> Path:
    """Measured - predicted apex against voltage, one colour per case."""
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for k, case in enumerate(cases):
        part = [r for r in rows if r["case"] == case]
        ax.plot(
            _column(part, "voltage_set_v") / 1e3,
            _column(part, "error_mm"),
            "o-",
            ms=4,
            color=colours(k),
            label=_case_label(part[0]),
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(xlabel="voltage (kV)", ylabel="measured - predicted apex (mm)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, run_dir / "error_vs_voltage.png")


def _plot_profiles(plt: Any, run_dir: Path, info: dict[str, Any], chosen: list[dict[str, str]], title: str) -> Path:
    """Measured and predicted profiles of the chosen steps, both sides of the axis."""
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for k, row in enumerate(chosen):
        label = f"step {row['step']}: {_case_label(row)}, {_num(row, 'voltage_set_v') / 1e3:g} kV"
        measured = _measured_profile(run_dir, row)
        if measured is not None:
            r_mm, d_mm = np.abs(measured[0]) * 1e3, measured[1] * 1e3  # axisymmetric: draw both sides
            ax.plot(
                np.concatenate([-r_mm, r_mm]),
                np.concatenate([d_mm, d_mm]),
                ".",
                ms=3,
                color=colours(k),
                label=f"measured, {label}",
            )
        predicted = _predicted_profile(info, row)
        if predicted is not None:
            r_mm, d_mm = predicted[0] * 1e3, predicted[1] * 1e3
            ax.plot(
                np.concatenate([-r_mm[::-1], r_mm]),
                np.concatenate([d_mm[::-1], d_mm]),
                "-",
                color=colours(k),
                lw=1,
                label="predicted",
            )
    ax.set(xlabel="r (mm)", ylabel="deflection (mm)", title=f"profiles: {title}")
    ax.set_ylim(bottom=-0.2)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    return _save(fig, run_dir / "profiles.png")


def _case_label(row: dict[str, str]) -> str:
    return f"a = {_num(row, 'radius_m') * 1e3:g} mm, p = {_num(row, 'pressure_set_pa') / 1e3:g} kPa"


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
