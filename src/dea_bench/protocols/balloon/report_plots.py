"""The report's figures, one function each; `dea_bench.protocols.balloon.report` decides what to draw.

Conventions every figure keeps, so a reader learns them once: one colour per series
(a case, or a fixed radius/pressure), measured points as markers (filled on the way up,
open on the way down) with +-1 sigma error bars, predictions as lines (the nominal
specimen solid, the live-calibrated one dashed, the band of the stated tolerances
shaded, a step a fit used ringed), reference points as black crosses, an abort as a red
dashed line with its reason, the legend outside the axes on the right, and a subtitle
naming the run (id, bench, status).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dea_bench.analysis.reference import ReferenceData
from dea_bench.protocols.balloon.row import BUDGET_COLUMNS
from dea_bench.protocols.balloon.rundata import AXES, RunData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGSIZE = (8.0, 4.6)
DPI = 120
# The canvas beyond a figure's size (`new_figure`), for what `save` crops to: the labels
# and titles round the axes, and on the right the legend outside them.
ROOM_IN = 0.6
LEGEND_ROOM_IN = 6.0
PAD_IN = 0.15  # blank margin around what a figure draws
# zlib level 1, not PIL's 6: the same pixels, a tenth larger, written in half the time
PNG_OPTIONS = {"compress_level": 1}
FONT = 10
LEGEND_FONT = 9
ABORT_COLOUR = "tab:red"
MARKERS = {"up": ("o", "filled"), "down": ("s", "none")}
BAND_ALPHA = 0.18
FIT_RING_MS = 11
FIT_RING_COLOUR = "0.1"
BAND_CLIP = 4.0  # the error plot's axes follow the errors when the band reaches this far beyond them
ProfileFn = Callable[[dict[str, str]], tuple[np.ndarray, np.ndarray] | None]


@dataclass(frozen=True)
class Curve:
    """A predicted apex curve for one series: x on the sweep axis (SI) and apex (m)."""

    x_si: np.ndarray
    apex_m: np.ndarray


@dataclass(frozen=True)
class CalibrationView:
    """What the plots draw of a live calibration and a band (`dea_bench.protocols.balloon.report_calibration`)."""

    curves: list[Curve | None]  # per series: the calibrated model's curve, or None: join the rows
    fit_note: str  # how the modulus was fitted, e.g. "fitted at step 0"
    band_label: str | None  # the band's legend text; None: the run has no band
    calibrated_error_m: np.ndarray  # measured - calibrated per row (NaN at fit steps)


def colours(n: int) -> list[Any]:
    """Return `n` distinguishable colours (tab10)."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return [cmap(k % 10) for k in range(n)]


def new_figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = FIGSIZE) -> tuple[Figure, Any]:
    """Return (figure, axes) at the report's size, resolution and font.

    A plain `Figure`, not pyplot's (whose import and figure registry a report does not
    need; `save` draws it on an Agg canvas). Its canvas is `size` with ROOM_IN more on
    every side and LEGEND_ROOM_IN more on the right, where the labels and the legend
    outside the axes reach (`save` crops to what is drawn); the axes keep the inches they
    have in a figure of `size`.
    """
    import matplotlib
    from matplotlib.figure import Figure

    matplotlib.rcParams.update({"font.size": FONT})
    width, height = size
    canvas_w, canvas_h = width + 2.0 * ROOM_IN + LEGEND_ROOM_IN, height + 2.0 * ROOM_IN
    fig = Figure(figsize=(canvas_w, canvas_h), dpi=DPI)
    rc = matplotlib.rcParams  # the default margins, as fractions of `size`
    place = {
        "left": (ROOM_IN + rc["figure.subplot.left"] * width) / canvas_w,
        "right": (ROOM_IN + rc["figure.subplot.right"] * width) / canvas_w,
        "bottom": (ROOM_IN + rc["figure.subplot.bottom"] * height) / canvas_h,
        "top": (ROOM_IN + rc["figure.subplot.top"] * height) / canvas_h,
    }
    return fig, fig.subplots(rows, cols, squeeze=False, gridspec_kw=place)


def subtitle(data: RunData) -> str:
    """Return the line under each title: run id, bench, status."""
    run_id = str(data.info.get("run_id") or "")
    bench = "simulated bench" if data.simulated else "real bench"
    parts = [f"run {run_id[:8]}" if run_id else data.run_dir.name, bench, data.short_status()]
    text = " | ".join(parts)
    return text if len(text) <= 100 else text[:97] + "..."


def titled(ax: Any, title: str, data: RunData) -> None:
    """Set a bold title with the run's subtitle in small type under it."""
    ax.set_title(f"{title}\n", fontsize=FONT + 1, fontweight="bold", loc="left")
    ax.text(0.0, 1.02, subtitle(data), transform=ax.transAxes, fontsize=FONT - 2, color="0.35", va="bottom")


def legend_outside(ax: Any, handles: list[Any] | None = None, title: str | None = None) -> None:
    """Put the legend to the right of the axes, outside the data (`title` above its entries)."""
    kwargs: dict[str, Any] = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "fontsize": LEGEND_FONT}
    if handles is not None:
        kwargs["handles"] = handles
    legend = ax.legend(frameon=False, borderaxespad=0.0, title=title, title_fontsize=LEGEND_FONT, **kwargs)
    legend._legend_box.align = "left"  # the title flush with the entries


def mark_abort(ax: Any, data: RunData) -> list[Any]:
    """Draw the abort where it happened (a red dashed line), and the planned steps it did
    not reach (a grey band); return their legend handles."""
    abort = data.abort()
    if abort is None or abort.x is None:
        return []
    scale = data.axis.scale
    stopped = "stopped" if abort.reason == "did not finish" else "aborted"
    handles = [
        ax.axvline(
            abort.x * scale, color=ABORT_COLOUR, ls="--", lw=1.4, label=f"{stopped}: {abort.reason} {abort.where}"
        )
    ]
    planned = data.planned_x()
    low, high = ax.get_xlim()
    if planned is not None and planned.size and np.max(planned) * scale > abort.x * scale:
        end = float(np.max(planned)) * scale
        handles.append(
            ax.axvspan(abort.x * scale, end, color="0.85", alpha=0.6, lw=0, zorder=0, label="planned, not run")
        )
        high = max(high, end)
    high = max(high, abort.x * scale)
    data_low = float(np.nanmin(data.x)) * scale if np.isfinite(data.x).any() else low
    margin = 0.03 * (high - min(low, data_low))
    ax.set_xlim(min(low, data_low - margin), high + margin)
    return handles


def save(fig: Figure, path: Path) -> Path:
    """Write the figure (`new_figure`'s) as a PNG cropped to what is drawn, PAD_IN around it.

    One draw: savefig's bbox_inches="tight" draws a figure twice (once to find what it
    covers, once to write it), a third of a report's time. Here the canvas has room for the
    outside legend, is drawn once and cropped; a figure that still reaches past its canvas
    (a legend wider than LEGEND_ROOM_IN) is written the tight way, never cut off.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    drawn = fig.get_tightbbox(canvas.get_renderer()).padded(PAD_IN)  # inches, from the bottom left
    width, height = fig.get_size_inches()
    if drawn.x0 < 0.0 or drawn.y0 < 0.0 or drawn.x1 > width or drawn.y1 > height:
        fig.savefig(path, dpi=DPI, bbox_inches="tight", pad_inches=PAD_IN, pil_kwargs=PNG_OPTIONS)
        return path
    # The pixels savefig's tight crop would write: from the bottom left corner, as it places
    # them (within half a pixel), its size truncated to whole pixels, as its canvas's is.
    bottom, left = round((height - drawn.y0) * DPI), round(drawn.x0 * DPI)
    rows = slice(bottom - int(drawn.height * DPI), bottom)
    columns = slice(left, left + int(drawn.width * DPI))
    pixels = np.asarray(canvas.buffer_rgba())  # rows from the top
    imsave(path, pixels[rows, columns], format="png", dpi=DPI, pil_kwargs=PNG_OPTIONS)
    return path


def _style_handles(data: RunData, colour: Any, model: str, has_curve: bool) -> list[Any]:
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=colour, marker="o", ls="none", label="measured" + _branch_word(data, "up")),
    ]
    if "down" in set(data.branch):
        handles.append(
            Line2D([], [], color=colour, marker="s", mfc="none", ls="none", mew=1.4, label="measured, way down")
        )
    if has_curve:
        handles.append(Line2D([], [], color=colour, ls="-", lw=1.6, label=f"predicted ({model})"))
    return handles


def _reach(arrays: list[np.ndarray]) -> float:
    """Return the largest finite value of `arrays` (0 when none)."""
    values = np.concatenate(arrays) if arrays else np.zeros(0)
    values = values[np.isfinite(values)]
    return float(np.max(values)) if values.size else 0.0


def _calibration_handles(data: RunData, view: CalibrationView, colour: Any, error_plot: bool) -> list[Any]:
    """Legend entries of the calibrated prediction, the band and the fit steps."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = []
    if np.isfinite(data.columns["apex_calibrated_m"]).any():
        if error_plot and np.isfinite(view.calibrated_error_m).any():
            handles.append(
                Line2D([], [], color=colour, marker="x", ls="none", mew=1.4, label="measured - calibrated prediction")
            )
        elif error_plot:  # refitted at every step: each calibrated prediction contains its own point
            handles.append(_note("no measured - calibrated shown:\nevery step was a fit step"))
        else:
            handles.append(
                Line2D([], [], color=colour, ls="--", lw=1.4, label=f"predicted, calibrated E\n({view.fit_note})")
            )
    if view.band_label is not None:
        about = "\nas an error about the nominal prediction" if error_plot else ""
        handles.append(Patch(facecolor=colour, alpha=BAND_ALPHA, lw=0, label=view.band_label + about))
    if data.fit_rows().any():
        text = "fit step: E fitted to it,\nnot a test of the calibrated E"
        handles.append(
            Line2D([], [], marker="o", ms=FIT_RING_MS, mfc="none", mec=FIT_RING_COLOUR, mew=1.1, ls="none", label=text)
        )
    return handles


def _ordered(data: RunData, index: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return the series' x and `columns` at the rows where all are finite, sorted by x."""
    pick = index[np.all([np.isfinite(col[index]) for col in (data.x, *columns)], axis=0)]
    pick = pick[np.argsort(data.x[pick], kind="stable")]
    return (data.x[pick], *(col[pick] for col in columns))


def _band(ax: Any, data: RunData, index: np.ndarray, colour: Any, scale: float, about: np.ndarray | None) -> None:
    """Shade the series' band (about `about` when given: the error plot's zero is the prediction)."""
    c = data.columns
    zero = about if about is not None else np.zeros(len(data.rows))
    x, low, high, centre = _ordered(data, index, c["apex_predicted_low_m"], c["apex_predicted_high_m"], zero)
    if x.size:
        ax.fill_between(
            x * data.axis.scale, (low - centre) * scale, (high - centre) * scale, color=colour, alpha=BAND_ALPHA, lw=0
        )


def _fit_rings(ax: Any, data: RunData, index: np.ndarray, y: np.ndarray) -> None:
    """Ring the points of the series whose step a fit used."""
    pick = index[data.fit_rows()[index] & np.isfinite(y[index])]
    if pick.size:
        ax.plot(
            data.x[pick] * data.axis.scale,
            y[pick],
            "o",
            ms=FIT_RING_MS,
            mfc="none",
            mec=FIT_RING_COLOUR,
            mew=1.1,
            zorder=5,
        )


def _branch_word(data: RunData, branch: str) -> str:
    return ", way up" if "down" in set(data.branch) and branch == "up" else ""


def _uncertainty_note(data: RunData, span_m: float) -> str:
    """Say what the error bars are, and that they hide behind the markers when they do."""
    unc = data.columns["apex_uncertainty_m"]
    unc = unc[np.isfinite(unc)]
    if unc.size == 0:
        return "no uncertainty recorded"
    median = float(np.median(unc))
    text = f"error bars ±1σ (median {_length_text(median)}{_largest_terms(data)})"
    if span_m > 0 and median < 0.025 * span_m:  # a bar this short hardly shows past a marker
        text += ",\nhidden by the markers: see the error plot"
    return text


def _largest_terms(data: RunData, count: int = 2) -> str:
    """ ", most from: scale 4.8, floor 4.0 µm": the budget's largest terms by their medians
    (protocols/balloon/uncertainty.py), or "" for a run recorded without them."""
    medians = []
    for column in BUDGET_COLUMNS:
        values = data.columns.get(column)
        if values is None or not np.isfinite(values).any():
            continue
        medians.append((float(np.nanmedian(values)), column.removeprefix("apex_sigma_").removesuffix("_m")))
    largest = [(value, name) for value, name in sorted(medians, reverse=True)[:count] if value > 0.0]
    if not largest:
        return ""
    unit, scale = ("µm", 1e6) if largest[0][0] < 1e-4 else ("mm", 1e3)
    return ", most from: " + ", ".join(f"{name} {value * scale:.1f}" for value, name in largest) + f" {unit}"


def _length_text(value_m: float) -> str:
    return f"{value_m * 1e6:.1f} µm" if abs(value_m) < 1e-4 else f"{value_m * 1e3:.3f} mm"


def _measured(ax: Any, data: RunData, x_scale: float, y: np.ndarray, yerr: np.ndarray, index: np.ndarray, colour):
    """Draw measured points of one series, up branch filled, down branch open."""
    x = data.x * x_scale
    for branch, (marker, fill) in MARKERS.items():
        pick = index[(data.branch[index] == branch) & np.isfinite(y[index])]
        if pick.size == 0:
            continue
        err = np.where(np.isfinite(yerr[pick]), yerr[pick], 0.0)
        ax.errorbar(
            x[pick],
            y[pick],
            yerr=err,
            fmt=marker,
            ms=5 if branch == "up" else 7,
            mfc=colour if fill == "filled" else "none",
            mec=colour,
            mew=1.2,
            color=colour,
            ecolor=colour,
            elinewidth=1.0,
            capsize=2.5,
            zorder=3 if branch == "up" else 4,
        )


def plot_apex(
    data: RunData,
    curves: list[Curve | None],
    reference: ReferenceData | None,
    path: Path,
    calibration: CalibrationView | None = None,
) -> Path:
    """Apex deflection against the swept variable: measured (+-1 sigma), predicted (nominal;
    calibrated, dashed; the band, shaded; fit steps ringed), reference, abort."""
    from matplotlib.lines import Line2D

    axis = data.axis
    fig, axes = new_figure()
    ax = axes[0][0]
    model = str(data.info.get("model") or "model")
    y_all = data.columns["apex_measured_m"]
    span = float(np.nanmax(y_all) - np.nanmin(y_all)) if np.isfinite(y_all).any() else 0.0
    cols = colours(len(data.series))
    handles: list[Any] = []
    for k, (series, colour, curve) in enumerate(zip(data.series, cols, curves, strict=True)):
        _measured(ax, data, axis.scale, y_all * 1e3, data.columns["apex_uncertainty_m"] * 1e3, series.rows, colour)
        if calibration is not None:
            _calibrated(ax, data, calibration, k, colour)
            _fit_rings(ax, data, series.rows, y_all * 1e3)
        if curve is not None:
            ax.plot(curve.x_si * axis.scale, curve.apex_m * 1e3, "-", color=colour, lw=1.6, zorder=2)
        else:  # without the model: the recorded predictions, joined
            order = series.rows[np.argsort(data.x[series.rows], kind="stable")]
            ax.plot(
                data.x[order] * axis.scale,
                data.columns["apex_predicted_m"][order] * 1e3,
                "-",
                color=colour,
                lw=1.6,
                zorder=2,
            )
        if len(data.series) > 1:
            handles.append(Line2D([], [], color=colour, marker="o", lw=1.6, label=series.label))
    style_colour = cols[0] if len(data.series) == 1 else "0.2"
    handles = _style_handles(data, style_colour, model, True) + handles
    if calibration is not None:  # beside the nominal line, before the series' colours
        style = len(_style_handles(data, style_colour, model, True))
        handles[style:style] = _calibration_handles(data, calibration, style_colour, error_plot=False)
    handles.append(Line2D([], [], ls="none", label=_uncertainty_note(data, span)))
    if reference is not None and reference.kind == "apex" and reference.axis == axis.name:
        handles += _reference_points(ax, reference, axis.scale)
    handles += mark_abort(ax, data)
    ax.set(xlabel=axis.label, ylabel="apex deflection (mm)")
    ax.grid(alpha=0.3)
    titled(ax, f"Apex deflection against {axis.name}: measured and predicted", data)
    legend_outside(ax, handles, title=data.series[0].label if len(data.series) == 1 else None)
    return save(fig, path)


def _calibrated(ax: Any, data: RunData, view: CalibrationView, k: int, colour: Any) -> None:
    """Draw series `k`'s band (shaded) and calibrated prediction (dashed: the model's curve
    with the fitted modulus, or the recorded values joined where it is not one curve)."""
    series = data.series[k]
    if view.band_label is not None:
        _band(ax, data, series.rows, colour, 1e3, None)
    curve = view.curves[k]
    if curve is not None:
        x, apex = curve.x_si, curve.apex_m
    else:
        x, apex = _ordered(data, series.rows, data.columns["apex_calibrated_m"])
    if x.size:
        ax.plot(x * data.axis.scale, apex * 1e3, "--", color=colour, lw=1.4, zorder=2)


def _reference_points(ax: Any, reference: ReferenceData, x_scale: float) -> list[Any]:
    handles = []
    markers = ("X", "P", "D", "*")
    for k, (label, index) in enumerate(reference.groups()):
        yerr = None if reference.yerr_m is None else reference.yerr_m[index] * 1e3
        handle = ax.errorbar(
            reference.x_si[index] * x_scale,
            reference.y_m[index] * 1e3,
            yerr=yerr,
            fmt=markers[k % len(markers)],
            ms=8,
            color="black",
            mfc="none" if k else "black",
            capsize=3,
            zorder=5,
            label=f"reference: {label}",
        )
        handles.append(handle)
    return handles


def plot_error(data: RunData, path: Path, calibration: CalibrationView | None = None) -> Path:
    """Measured minus predicted apex against the swept variable, with +-1 sigma error bars;
    with a live calibration also measured minus calibrated (fit steps left out), with a
    band its shaded span about the nominal prediction."""
    from matplotlib.lines import Line2D

    axis = data.axis
    c = data.columns
    error = c["error_m"]
    unc = c["apex_uncertainty_m"]
    reach = _reach([np.abs(error) + np.nan_to_num(unc)])
    band_reach = 0.0
    if calibration is not None:
        reach = max(reach, _reach([np.abs(calibration.calibrated_error_m)]))
        if calibration.band_label is not None:
            ends = [c[f"apex_predicted_{end}_m"] for end in ("low", "high")]
            band_reach = _reach([np.abs(end - c["apex_predicted_m"]) for end in ends])
    # A band far wider than the errors would flatten them to a line: the axes follow the
    # errors and the band fills them (its reach is in the legend).
    clip_band = band_reach > BAND_CLIP * reach > 0.0
    scale, unit = (1e6, "µm") if max(reach, 0.0 if clip_band else band_reach) < 0.5e-3 else (1e3, "mm")
    fig, axes = new_figure()
    ax = axes[0][0]
    cols = colours(len(data.series))
    handles: list[Any] = []
    for series, colour in zip(data.series, cols, strict=True):
        _measured(ax, data, axis.scale, error * scale, unc * scale, series.rows, colour)
        if calibration is not None:
            if calibration.band_label is not None:
                _band(ax, data, series.rows, colour, scale, c["apex_predicted_m"])
            cal = calibration.calibrated_error_m * scale
            pick = series.rows[np.isfinite(cal[series.rows])]
            ax.plot(data.x[pick] * axis.scale, cal[pick], "x", ms=6, mew=1.4, color=colour, zorder=4)
            _fit_rings(ax, data, series.rows, error * scale)
        if len(data.series) > 1:
            handles.append(Line2D([], [], color=colour, marker="o", ls="none", label=series.label))
    style_colour = cols[0] if len(data.series) == 1 else "0.2"
    style = _style_handles(data, style_colour, "", False)
    if calibration is not None and np.isfinite(c["apex_calibrated_m"]).any():
        for handle in style:  # the markers are the error against the nominal prediction
            handle.set_label(handle.get_label().replace("measured", "measured - nominal prediction", 1))
    handles = style + handles
    if calibration is not None:
        extra = _calibration_handles(data, calibration, style_colour, error_plot=True)
        if clip_band:
            for handle in extra:
                if handle.get_label().startswith("band"):
                    handle.set_label(f"{handle.get_label()},\nreaching ±{band_reach * scale:.0f} {unit}: past the axes")
            ax.set_ylim(-1.25 * reach * scale, 1.25 * reach * scale)
        handles[len(style) : len(style)] = extra
    handles.append(Line2D([], [], ls="none", label="error bars ±1σ of the measurement"))
    ax.axhline(0.0, color="k", lw=0.8)
    handles += mark_abort(ax, data)
    if not np.isfinite(error).any():
        ax.text(0.5, 0.5, "no step was compared", transform=ax.transAxes, ha="center", color="0.4")
    ax.set(xlabel=axis.label, ylabel=f"measured - predicted apex ({unit})")
    ax.grid(alpha=0.3)
    against = " and calibrated" if calibration is not None and np.isfinite(c["apex_calibrated_m"]).any() else ""
    titled(ax, f"Apex error against {axis.name}: measured minus nominal{against} prediction", data)
    legend_outside(ax, handles, title=data.series[0].label if len(data.series) == 1 else None)
    return save(fig, path)


def plot_profiles(
    data: RunData,
    chosen: list[int],
    measured: ProfileFn,
    predicted: ProfileFn,
    reference: ReferenceData | None,
    path: Path,
) -> Path:
    """Measured (from the saved frames) and predicted profiles of the chosen rows, both sides."""
    from matplotlib.lines import Line2D

    fig, axes = new_figure()
    ax = axes[0][0]
    cols = colours(len(chosen))
    handles: list[Any] = []
    model = str(data.info.get("model") or "model")
    for i, colour in zip(chosen, cols, strict=True):
        row = data.rows[i]
        got = measured(row)
        if got is not None:
            r_mm, d_mm = np.abs(got[0]) * 1e3, got[1] * 1e3  # axisymmetric: draw both sides
            ax.plot(np.concatenate([-r_mm, r_mm]), np.concatenate([d_mm, d_mm]), ".", ms=3.5, color=colour)
        want = predicted(row)
        if want is not None:
            r_mm, d_mm = want[0] * 1e3, want[1] * 1e3
            ax.plot(np.concatenate([-r_mm[::-1], r_mm]), np.concatenate([d_mm[::-1], d_mm]), "-", color=colour, lw=1.3)
        handles.append(Line2D([], [], color=colour, marker=".", ms=8, lw=1.3, label=profile_label(data, i)))
    handles += [
        Line2D([], [], color="0.2", marker=".", ms=8, ls="none", label="measured (from the step's frame)"),
        Line2D([], [], color="0.2", lw=1.3, label=f"predicted ({model})"),
    ]
    if reference is not None and reference.kind == "profile":
        for k, (label, index) in enumerate(reference.groups()):
            r_mm, d_mm = reference.x_si[index] * 1e3, reference.y_m[index] * 1e3
            handles.append(
                ax.plot(r_mm, d_mm, "xP"[k % 2], ms=6, color="black", ls="none", label=f"reference: {label}")[0]
            )
    ax.set(xlabel="r (mm)", ylabel="deflection (mm)")
    ax.set_ylim(bottom=min(-0.2, ax.get_ylim()[0]))
    ax.grid(alpha=0.3)
    titled(ax, "Profiles: measured and predicted", data)
    legend_outside(ax, handles)
    return save(fig, path)


def profile_label(data: RunData, i: int) -> str:
    """Return the legend text of row `i`'s profile: its step and what distinguishes it."""
    c = data.columns
    step = data.rows[i].get("step", str(i))
    parts = []
    if data.axis.name in ("voltage", "step") and len(data.series) > 1:
        parts.append(
            f"a = {AXES['radius'].show(c['radius_m'][i])}, p = {AXES['pressure'].show(c['pressure_set_pa'][i])}"
        )
    if data.axis.name == "radius":
        parts.append(f"a = {AXES['radius'].show(c['radius_m'][i])}")
    if data.axis.name == "pressure":
        parts.append(f"p = {AXES['pressure'].show(c['pressure_set_pa'][i])}")
    parts.append(f"V = {AXES['voltage'].show(c['voltage_set_v'][i])}")
    if data.branch[i] == "down":
        parts.append("way down")
    return f"step {step}: " + ", ".join(parts)


def plot_monitor(data: RunData, path: Path, window_s: float = 1.0) -> Path:
    """The HV setpoint, voltage monitor and current against bench time; zoomed on the last
    `window_s` before an abort (the watchdog samples at 200 Hz: a second shows the fault).

    From monitor.csv when the run folder has one, else from each step's readings.
    """
    trace = data.monitor
    source = "monitor.csv" if trace is not None else "each step's readings\n(no monitor.csv in the run folder)"
    if trace is None:
        c = data.columns
        trace = {k: c[k] for k in ("time_s", "voltage_set_v", "voltage_monitor_v", "current_a", "current_max_a")}
    abort = data.abort()
    t_abort = abort.time_s if abort is not None else None
    zoom = t_abort is not None and data.monitor is not None
    fig, axes = new_figure(2, 2 if zoom else 1, size=(11.0 if zoom else 8.0, 5.6))
    panels: list[tuple[Any, Any, tuple[float, float] | None]] = [(axes[0][0], axes[1][0], None)]
    if zoom:
        assert t_abort is not None
        panels.append((axes[0][1], axes[1][1], (t_abort - window_s, t_abort + 0.25 * window_s)))
    handles: list[Any] = []
    for top, bottom, limits in panels:
        handles = _monitor_panel(top, bottom, trace, limits, data.monitor is not None)
        if t_abort is not None:
            for ax in (top, bottom):
                ax.axvline(t_abort, color=ABORT_COLOUR, ls="--", lw=1.4)
        if limits is not None:
            bottom.set_xlabel(f"bench time (s), around the abort at {t_abort:.2f} s")
    if t_abort is not None and abort is not None:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color=ABORT_COLOUR, ls="--", label=f"aborted: {abort.reason}"))
    handles.append(_note(f"from {source}"))
    titled(axes[0][0], "HV setpoint, voltage monitor and current against bench time", data)
    legend_outside(axes[0][-1], handles)
    return save(fig, path)


def _note(text: str) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], ls="none", label=text)


def _monitor_panel(top: Any, bottom: Any, trace: dict[str, np.ndarray], limits: Any, continuous: bool) -> list[Any]:
    t = trace["time_s"]
    pick = np.ones(t.shape, dtype=bool) if limits is None else (t >= limits[0]) & (t <= limits[1])
    style = "-" if continuous else "o-"
    handles = []
    if "voltage_set_v" in trace:
        handles.append(
            # A trace logs the setpoint in force from its sample on; a step's row is written at
            # the end of the step, so its setpoint held before it.
            top.step(
                t[pick],
                trace["voltage_set_v"][pick] / 1e3,
                where="post" if continuous else "pre",
                color="0.3",
                lw=1.2,
                label="setpoint",
            )[0]
        )
    if "voltage_monitor_v" in trace:
        handles.append(
            top.plot(
                t[pick],
                trace["voltage_monitor_v"][pick] / 1e3,
                style,
                ms=3,
                color="tab:blue",
                lw=1.0,
                label="voltage monitor",
            )[0]
        )
    top.set(ylabel="voltage (kV)")
    top.grid(alpha=0.3)
    if "current_a" in trace:
        current_ua = trace["current_a"][pick] * 1e6
        label = "current" if continuous else "current at the step's frames"
        handles.append(bottom.plot(t[pick], current_ua, style, ms=3, color="tab:orange", lw=1.0, label=label)[0])
        peak = trace.get("current_max_a")
        if not continuous and peak is not None and np.isfinite(peak[pick]).any():
            handles.append(
                bottom.plot(
                    t[pick],
                    peak[pick] * 1e6,
                    "v",
                    ms=4,
                    color="tab:purple",
                    mfc="none",
                    label="highest in the step (ramp included)",
                )[0]
            )
            current_ua = np.concatenate([current_ua, peak[pick] * 1e6])
        finite = np.abs(current_ua[np.isfinite(current_ua)])
        # A breakdown spike is thousands of times the charging current: a log scale above
        # 1 uA keeps both readable.
        if finite.size and np.max(finite) > 100 * max(float(np.median(finite)), 1e-3):
            bottom.set_yscale("symlog", linthresh=1.0)
    bottom.set(xlabel="bench time (s)", ylabel="current (µA)")
    bottom.grid(alpha=0.3)
    if limits is not None and math.isfinite(limits[0]):
        for ax in (top, bottom):
            ax.set_xlim(limits)
    return handles
