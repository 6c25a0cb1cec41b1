"""The report of a recorded run: PNG plots by what the run swept, and a short text summary.

- apex_vs_<swept>.png: measured apex (+-1 sigma) and the prediction against the swept
  variable: voltage (the paper's Fig. 7, way up and way down marked), pipe radius
  (Fig. 5c) or pressure (Fig. 5d); reference points from a CSV overlaid on request.
  With a live calibration the calibrated prediction is a dashed line beside the nominal
  one and the fit steps are ringed; with stated tolerances the band is shaded.
- error_vs_<swept>.png: measured minus predicted apex, where the uncertainty is visible
  (and measured minus calibrated, the band about the nominal prediction).
- profiles.png: measured profiles (from the saved frames, through the vision code) and
  predicted profiles at chosen steps (Figs. 5c and 6c); a reference profile on request.
- monitor.png: the HV setpoint, voltage monitor and current against bench time (from
  monitor.csv when the run folder has one, else the readings of each step), zoomed
  around an abort.
- summary.txt: how the run ended (a killed run: "did not finish"), the max and mean
  error of the nominal and of the calibrated prediction (fit steps left out), the fitted
  moduli, the steps outside the band, where the model stopped being valid.

An abort is marked on every plot where it happened.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.analysis.reference import ReferenceData, read_reference
from dea_bench.protocols.balloon.report_calibration import (
    band_label,
    calibrated_curve,
    calibrated_error_m,
    fit_note,
    has_band,
    has_calibration,
    summary_lines,
)
from dea_bench.protocols.balloon.report_plots import (
    CalibrationView,
    Curve,
    plot_apex,
    plot_error,
    plot_monitor,
    plot_profiles,
)
from dea_bench.protocols.balloon.report_scale import footprint_lines
from dea_bench.protocols.balloon.rundata import RunData, load_run
from dea_bench.protocols.common import Report

log = logging.getLogger(__name__)

PROFILE_POINTS = 60
CURVE_POINTS = 80
# A model whose curve would take longer than this (the full solve: about 5 min for 80
# points with the water column) is drawn with the table of the same physics, and the
# summary says so: a report is a minute's tool, not a second solve of the run.
SLOW_DRAWING_S = 10.0
DRAWING_MODEL = "neo-hookean"


def drawing_model(model: str | None, water_column: bool) -> str | None:
    """Return the model the report draws `model`'s curve and profiles with (see SLOW_DRAWING_S)."""
    from dea_bench.model.registry import expected_seconds

    return DRAWING_MODEL if expected_seconds(model, CURVE_POINTS, water_column=water_column) > SLOW_DRAWING_S else model


def make_report(run_dir: Path | str, profile_steps: int = 3, reference: Path | str | None = None) -> Report:
    """Write the plots and summary.txt into `run_dir`; return what was written.

    `reference`: a CSV of reference points (`dea_bench.analysis.reference`) to overlay.
    """
    data = load_run(run_dir)
    ref = read_reference(reference) if reference is not None else None
    summary = summarize(data)
    if ref is not None:
        summary += "\n" + reference_note(data, ref)
    hv_applied = hv_was_applied(data)
    if not hv_applied:  # a trace of noise on a kV axis tells nothing: said, not drawn
        summary += "\nno HV applied (every setpoint 0 V): no monitor plot"
    (data.run_dir / "summary.txt").write_text(summary + "\n", encoding="utf-8")
    plots: list[Path] = []
    frames = SavedFrames(data.run_dir)  # a frame the profiles and an overlay both show is measured once
    if data.rows:
        swept = data.axis.name
        curves = [prediction_curve(data, k) for k in range(len(data.series))]
        view = calibration_view(data)
        plots.append(plot_apex(data, curves, ref, data.run_dir / f"apex_vs_{swept}.png", view))
        plots.append(plot_error(data, data.run_dir / f"error_vs_{swept}.png", view))
        chosen = choose_profile_steps(data, profile_steps)
        if chosen:
            plots.append(
                plot_profiles(
                    data,
                    chosen,
                    frames.profile,
                    lambda row: predicted_profile(data.info, row),
                    ref,
                    data.run_dir / "profiles.png",
                )
            )
    if hv_applied and (data.monitor is not None or np.isfinite(data.columns["voltage_monitor_v"]).any()):
        plots.append(plot_monitor(data, data.run_dir / "monitor.png"))
    plots.extend(_overlays(data, frames))
    return Report(summary=summary, plots=plots)


def calibration_view(data: RunData) -> CalibrationView | None:
    """Return what the plots draw of the run's live calibration and band (None: neither)."""
    calibrated, band = has_calibration(data), has_band(data)
    if not (calibrated or band):
        return None
    return CalibrationView(
        curves=[calibrated_curve(data, k) if calibrated else None for k in range(len(data.series))],
        fit_note=fit_note(data),
        band_label=band_label(data) if band else None,
        calibrated_error_m=calibrated_error_m(data),
    )


def hv_was_applied(data: RunData) -> bool:
    """True when any step, or the watchdog's trace, had a setpoint above 0 V."""
    setpoints = [data.columns["voltage_set_v"]]
    if data.monitor is not None and "voltage_set_v" in data.monitor:
        setpoints.append(data.monitor["voltage_set_v"])
    return any(bool(np.any(np.nan_to_num(s) > 0.0)) for s in setpoints)


def _overlays(data: RunData, frames: SavedFrames) -> list[Path]:
    """What the vision found on the first step's frame and on the last's (overlay_first/last.png);
    for a sweep that comes back (up-down: its last state is its first) the highest voltage's
    instead of the last (overlay_peak.png). Each is labelled with its step, voltage and time."""
    with_frames = [row for row in data.rows if row.get("frame")]
    if not with_frames:
        return []
    first, last = with_frames[0], with_frames[-1]
    chosen = [("first", first), ("last", last)]
    if len(with_frames) > 2 and _voltage(last) == _voltage(first):
        chosen[1] = ("peak", max(with_frames, key=_voltage))
    written = []
    for name, row in chosen:
        path = frames.overlay(row, data.run_dir / f"overlay_{name}.png")
        if path is not None:
            written.append(path)
    return written


def _voltage(row: dict[str, str]) -> float:
    value = row.get("voltage_set_v")
    return float(value) if value not in (None, "") else 0.0


def overlay_label(row: dict[str, str]) -> str:
    """What an overlay says of its frame: the step, the voltage set and the bench time."""
    time_s = row.get("time_s")
    when = f", t = {float(time_s):.1f} s" if time_s not in (None, "") else ""
    return f"step {row.get('step', '?')}, {_voltage(row) / 1e3:.2f} kV set{when}"


class SavedFrames:
    """The run's saved frames, each read and measured once (~0.1 s a frame): the profile plot
    (`profile`) and the overlays (`overlay`) of the same step share one measurement.

    As `measured_profile` and `vision.overlay.overlay_file` do each: the overlay measures the
    frame as stored (BGRA made BGR), the profile its grayscale reading; for an 8-bit grayscale
    frame (the simulated camera's) the two are the same image, measured once with its profile.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self._images: dict[tuple[str, str], np.ndarray | None] = {}  # (frame, "stored" or "gray")
        self._measured: dict[tuple[str, str, float], Any] = {}

    def _image(self, frame: str, kind: str) -> tuple[np.ndarray | None, str]:
        """Return the frame as stored or in grayscale, and which of the two it is."""
        import cv2

        if (frame, "stored") not in self._images:
            image = cv2.imread(str(self.run_dir / frame), cv2.IMREAD_UNCHANGED)
            if image is not None and image.ndim == 3 and image.shape[2] == 4:
                image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
            self._images[frame, "stored"] = image
        stored = self._images[frame, "stored"]
        if kind == "stored" or (stored is not None and stored.ndim == 2 and stored.dtype == np.uint8):
            return stored, "stored"  # an 8-bit grayscale frame: what IMREAD_GRAYSCALE reads of it
        if (frame, "gray") not in self._images:
            self._images[frame, "gray"] = cv2.imread(str(self.run_dir / frame), cv2.IMREAD_GRAYSCALE)
        return self._images[frame, "gray"], "gray"

    def _measure(self, row: dict[str, str], kind: str) -> tuple[np.ndarray | None, Any]:
        """Return the frame (as `_image`) and its measurement with the profile (None: unreadable)."""
        from dea_bench.vision import measure_frame

        image, kind = self._image(row["frame"], kind)
        if image is None or image.ndim not in (2, 3):
            return None, None
        key = (row["frame"], kind, float(row["radius_m"]))
        if key not in self._measured:
            self._measured[key] = measure_frame(image, pipe_radius_m=key[2], profile_points=PROFILE_POINTS)
        return image, self._measured[key]

    def profile(self, row: dict[str, str]) -> tuple[np.ndarray, np.ndarray] | None:
        """Return the profile measured from the step's saved frame (r, deflection in m), or None."""
        image, measured = self._measure(row, "gray")
        if image is None:
            log.warning("frame %s is missing or unreadable", self.run_dir / row["frame"])
            return None
        if measured.quality != "ok" or measured.radius_m is None or measured.deflection_m is None:
            return None
        return np.asarray(measured.radius_m), np.asarray(measured.deflection_m)

    def overlay(self, row: dict[str, str], out_path: Path) -> Path | None:
        """Write what the vision found on the step's frame to `out_path`; None when it cannot be read."""
        from dea_bench.vision.overlay import save_overlay

        image, measured = self._measure(row, "stored")
        if image is None:
            return None
        return save_overlay(out_path, _labelled(image, overlay_label(row)), measured)


def summarize(data: RunData) -> str:
    """Return the text summary of a run."""
    info, rows, c = data.info, data.rows, data.columns
    run_id = info.get("run_id")
    bench = "simulated bench" if data.simulated else "real bench"
    lines = [
        f"run {info.get('protocol_name', data.run_dir.name)}"
        + (f" (id {run_id}, {bench})" if run_id else f" ({bench})")
        + f": {data.status_line()}",
        f"steps measured: {len(rows)} of {info.get('steps_planned', '?')}; model {info.get('model', '?')}; "
        f"swept: {_swept_text(data)}",
    ]
    drawn = drawing_model(info.get("model"), bool(info.get("water_column")))
    if drawn != info.get("model"):
        lines.append(
            f"the predicted curve and profiles are drawn with {drawn} (the table of the same physics): "
            f"{info.get('model')} would take minutes; the steps' own predictions are the run's"
        )
    error_m, error_rel = c["error_m"], c["error_rel"]
    compared = np.isfinite(error_m)
    if compared.any():
        i_max = int(np.nanargmax(np.abs(error_m)))
        rel = np.abs(error_rel[compared])
        lines.append(
            f"nominal apex error over {int(compared.sum())} compared steps: "
            f"max |error| {abs(error_m[i_max]) * 1e3:.3f} mm "
            f"({_percent(abs(error_rel[i_max]))}) at step {rows[i_max]['step']}, {data.axis.show(data.x[i_max])}; "
            f"mean |error| {np.nanmean(np.abs(error_m)) * 1e3:.3f} mm "
            f"({_percent(float(np.mean(rel)) if np.isfinite(rel).all() else math.nan)}); "
            f"mean error {np.nanmean(error_m) * 1e3:+.3f} mm"
        )
    else:
        lines.append("no step was compared (no valid prediction with a good measurement)")
    lines += summary_lines(data)
    lines += footprint_lines(data)
    lines.append(_validity_line(data))
    poor = [r for r in rows if r.get("vision_quality", "") not in ("ok", "")]
    if poor:
        lines.append(f"steps with a poor measurement: {', '.join(r['step'] + ':' + r['vision_quality'] for r in poor)}")
    abort = data.abort()
    if abort is not None and data.finished:
        lines.append(f"stopped {abort.where}" + (f" (bench time {abort.time_s:.2f} s)" if abort.time_s else ""))
    return "\n".join(lines)


def _percent(fraction: float) -> str:
    return f"{fraction:.1%}" if math.isfinite(fraction) else "relative n/a"


def _swept_text(data: RunData) -> str:
    if not data.rows:
        return "nothing recorded"
    x = data.x[np.isfinite(data.x)]
    axis = data.axis
    span = f"{axis.show(float(np.min(x)))} to {axis.show(float(np.max(x)))}" if x.size else "?"
    downs = " (way up and way down)" if "down" in set(data.branch) else ""
    groups = "; ".join(series.label for series in data.series[:4]) + ("; ..." if len(data.series) > 4 else "")
    return f"{axis.name} {span}{downs} at {groups}"


def _validity_line(data: RunData) -> str:
    rows, c = data.rows, data.columns
    invalid = [
        i
        for i, r in enumerate(rows)
        if r.get("prediction_status", "") not in ("ok", "")
        or r.get("step_status", "").endswith(("deviation", "outside_band"))
    ]
    if not invalid:
        within = "inside the band" if has_band(data) else "within the warn tolerance"
        return f"the model stayed valid at every measured step (prediction ok, error {within})"
    i = invalid[0]
    first = rows[i]
    why = (
        f"prediction {first.get('prediction_status')!r}"
        if first.get("prediction_status", "") not in ("ok", "")
        else f"measured apex outside the band ({first.get('step_status')})"
        if first.get("step_status", "").endswith("outside_band")
        else f"error beyond tolerance ({first.get('step_status')})"
    )
    return (
        f"the model stopped being valid at step {first['step']} "
        f"(V = {c['voltage_set_v'][i] / 1e3:g} kV, p = {c['pressure_set_pa'][i] / 1e3:g} kPa): {why}"
    )


def reference_note(data: RunData, ref: ReferenceData) -> str:
    """Say which plot the reference points are on (or why none)."""
    if ref.kind == "profile":
        return f"reference: {len(ref.x_si)} profile points from {ref.path} on profiles.png"
    if ref.axis != data.axis.name:
        return (
            f"reference: {ref.path} has apex points against {ref.axis}, but this run swept {data.axis.name}: not drawn"
        )
    return f"reference: {len(ref.x_si)} apex points from {ref.path} on apex_vs_{data.axis.name}.png"


def choose_profile_steps(data: RunData, count: int) -> list[int]:
    """Return up to `count` row indices to draw profiles for.

    Several series of a voltage sweep: each series' highest voltage. Otherwise one row
    per distinct value of the swept variable (its first occurrence, so the way up),
    spread over the range when there are more than `count`.
    """
    with_frames = [i for i, r in enumerate(data.rows) if r.get("frame")]
    if not with_frames:
        return []
    if data.axis.name == "voltage" and len(data.series) > 1:
        chosen = []
        for series in data.series:
            rows = [i for i in series.rows if i in with_frames]
            if rows:
                chosen.append(max(rows, key=lambda i: data.x[i]))
        return chosen[:count]
    first_of: dict[float, int] = {}
    for i in with_frames:
        first_of.setdefault(float(f"{data.x[i]:.9g}"), i)
    ordered = [first_of[x] for x in sorted(first_of)]
    pick = np.unique(np.round(np.linspace(0, len(ordered) - 1, min(count, len(ordered)))).astype(int))
    return [ordered[k] for k in pick]


def _membrane(info: dict[str, Any], radius_m: float) -> Any:
    from dea_bench.model import Membrane

    specimen = info.get("specimen") or {}
    return Membrane(
        radius_m=radius_m,
        thickness_m=float(specimen["thickness_m"]),
        youngs_modulus_pa=float(specimen["youngs_modulus_pa"]),
        poisson_ratio=float(specimen.get("poisson_ratio", 0.5)),
        permittivity_rel=float(specimen.get("permittivity_rel", 2.72)),
    )


def prediction_curve(data: RunData, k: int) -> Curve | None:
    """Return the model's apex over the swept range for series `k` (None without the model).

    The same model and specimen as the run, so the curve passes through the recorded
    predictions; points where the model gives no valid state are left out.
    """
    from dea_bench.model import predict

    series = data.series[k]
    axis = data.axis
    x = data.x[series.rows]
    x = x[np.isfinite(x)]
    if x.size == 0 or axis.name == "step":
        return None
    low, high = float(np.min(x)), float(np.max(x))
    if axis.name == "voltage":
        grid = np.linspace(low, high, CURVE_POINTS)
    else:  # a radius or pressure sweep has a few points: draw the curve a little beyond them
        pad = 0.08 * (high - low) if high > low else 0.1 * high
        grid = np.linspace(max(low - pad, 0.25 * low), high + pad, CURVE_POINTS)
    water = _water(data.info)  # the run's predictions carried the water column
    model = drawing_model(data.rows[series.rows[0]].get("model") or data.info.get("model"), bool(water))
    try:
        if axis.name == "radius":
            results = [
                predict(_membrane(data.info, float(a)), series.pressure_pa, series.voltage_v, model=model, **water)
                for a in grid
            ]
            apex = np.array([r.apex_deflection_m if r.status == "ok" else math.nan for r in results], dtype=float)
        else:
            membrane = _membrane(data.info, series.radius_m)
            if axis.name == "pressure":
                result = predict(membrane, grid, series.voltage_v, model=model, **water)
            else:
                result = predict(membrane, series.pressure_pa, grid, model=model, **water)
            ok = np.asarray(result.status) == "ok"
            apex = np.where(ok, np.asarray(result.apex_deflection_m, dtype=float), math.nan)
    except Exception as exc:  # a report must still be drawn without the model
        log.warning("no predicted curve for %s: %s", series.label, exc)
        return None
    keep = np.isfinite(apex)
    return Curve(grid[keep], apex[keep]) if keep.any() else None


def _water(info: dict[str, Any]) -> dict[str, bool]:
    """Return the predict option of a run whose predictions carried the water column (run.json)."""
    return {"water_column": True} if info.get("water_column") else {}


def measured_profile(run_dir: Path, row: dict[str, str]) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the profile measured from the step's saved frame (r, deflection in m), or None."""
    return SavedFrames(run_dir).profile(row)


def predicted_profile(info: dict[str, Any], row: dict[str, str]) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the model's profile for the step (r, deflection in m), or None."""
    from dea_bench.model import predict

    try:
        prediction = predict(
            _membrane(info, float(row["radius_m"])),
            float(row["pressure_set_pa"]),
            float(row["voltage_set_v"]),
            model=drawing_model(row.get("model") or info.get("model"), bool(_water(info))),
            profile_points=PROFILE_POINTS,
            **_water(info),
        )
    except Exception as exc:  # a report must still be drawn without the model
        log.warning("no predicted profile for step %s: %s", row.get("step"), exc)
        return None
    if prediction.status != "ok" or prediction.radius_m is None:
        return None
    return np.asarray(prediction.radius_m), np.asarray(prediction.deflection_m)


def _labelled(image: np.ndarray, text: str) -> np.ndarray:
    """A BGR copy of `image` with `text` in its bottom-left corner (the overlay's own text is at the top)."""
    import cv2

    array = np.asarray(image)
    canvas = cv2.cvtColor(array.astype(np.uint8), cv2.COLOR_GRAY2BGR) if array.ndim == 2 else array[:, :, :3].copy()
    height, width = canvas.shape[:2]
    size = max(0.6, max(width, height) / 1600.0)
    thick = max(1, round(1.5 * size))
    (text_w, text_h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, size, thick)
    y = height - 10
    cv2.rectangle(canvas, (6, y - text_h - 8), (14 + text_w, y + base), (40, 40, 40), -1)
    cv2.putText(canvas, text, (10, y - 4), cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), thick, cv2.LINE_AA)
    return canvas
