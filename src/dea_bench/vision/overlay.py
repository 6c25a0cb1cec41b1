"""Draw what the measurement found on the frame, so a person sees at once whether it found the dome.

`draw_overlay` returns a BGR copy of the frame with: the rim line (and how it was found),
the top-edge points used, the fitted top, the apex with its height above the rim, the
footprint's ends on the rim with the scale they give, and a caption (quality, apex,
scale, tilt; the reason when the quality is not "ok"). `save_overlay` writes it as PNG.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from dea_bench.vision.lens import corrected
from dea_bench.vision.result import ProfileMeasurement

_RIM = (255, 200, 0)  # BGR: light blue
_EDGE = (0, 215, 255)  # amber
_FIT = (60, 60, 255)  # red
_APEX = (60, 255, 60)  # green
_SCALE = (255, 120, 255)  # pink
_SHIFT = 4  # cv2 fixed-point bits: sub-pixel positions
_RIM_SOURCES = {
    "foot": "the dome's foot",
    "cut line": "the pipe's cut line beside the dome",
    "bright line": "the bright cut line under the dome",
    "given": "the bench's hint",
    "flat": "a flat membrane or pipe top",
    "tracked": "the previous frames",
}
_ONE = 1 << _SHIFT


def draw_overlay(image: np.ndarray, measurement: ProfileMeasurement) -> np.ndarray:
    """Return a BGR copy of `image` (gray or BGR) with the measurement drawn on it (on the frame
    corrected for the lens, when the measurement was made on that: every position is its)."""
    array = np.asarray(image)
    if measurement.geometry is not None and measurement.geometry.lens is not None:
        array = corrected(array, measurement.geometry.lens)
    if array.ndim == 2:
        canvas = cv2.cvtColor(array.astype(np.uint8), cv2.COLOR_GRAY2BGR)
    else:
        canvas = np.ascontiguousarray(array[:, :, :3]).astype(np.uint8).copy()
    height, width = canvas.shape[:2]
    size = max(0.7, max(width, height) / 1280.0)  # text stays readable on small frames
    thick = max(1, int(round(1.5 * size)))
    geometry = measurement.geometry
    if geometry is not None:
        if geometry.roi_px is not None:
            x0, y0, x1, y1 = geometry.roi_px
            cv2.rectangle(canvas, (x0, y0), (x1 - 1, y1 - 1), (160, 160, 160), thick)
        rim = geometry.frame_rim
        edge_x, edge_y = geometry.frame_points()
        feet = geometry.feet_x()
        left, right = feet if feet is not None else (float(edge_x.min()), float(edge_x.max()))
        reach = 0.15 * (right - left)
        _line(canvas, (left - reach, rim.row_at(left - reach)), (right + reach, rim.row_at(right + reach)), _RIM, thick)
        _text(canvas, "rim", (right + reach + 8.0 * size, float(rim.row_at(right + reach)) + 8.0 * size), _RIM, size)
        step = max(1, edge_x.size // 150)
        for x, y in zip(edge_x[::step], edge_y[::step]):
            cv2.circle(canvas, _point(x, y), max(1, thick) * _ONE, _EDGE, -1, cv2.LINE_AA, _SHIFT)
        points = np.stack(geometry.fitted_top(), axis=1)
        if points.shape[0] >= 2:
            cv2.polylines(
                canvas, [np.rint(points * _ONE).astype(np.int32)], False, _FIT, thick + 1, cv2.LINE_AA, _SHIFT
            )
        _apex(canvas, measurement, size, thick)
        if feet is not None:
            _feet(canvas, measurement, feet, size, thick)
    _caption(canvas, measurement, size)
    return canvas


def save_overlay(path: Path | str, image: np.ndarray, measurement: ProfileMeasurement) -> Path:
    """Write the overlay of `measurement` on `image` as an image file (PNG by its name); return the path."""
    target = Path(path)
    if not cv2.imwrite(str(target), draw_overlay(image, measurement)):
        raise OSError(f"{target}: could not write the overlay")
    return target


def _point(x: float, y: float) -> tuple[int, int]:
    return int(round(x * _ONE)), int(round(y * _ONE))


def _line(canvas: np.ndarray, a: tuple, b: tuple, colour: tuple, thick: int) -> None:
    cv2.line(canvas, _point(*a), _point(*b), colour, thick, cv2.LINE_AA, _SHIFT)


def _apex(canvas: np.ndarray, m: ProfileMeasurement, size: float, thick: int) -> None:
    """The apex: a cross, and the height above the rim drawn perpendicular to it, labelled."""
    g = m.geometry
    assert g is not None
    rim = g.frame_rim
    apex_x, apex_y = g.apex_point()
    u, _ = rim.to_rim(np.array(apex_x), np.array(apex_y))
    foot_x, foot_y = rim.from_rim(float(u), 0.0)
    _line(canvas, (foot_x, foot_y), (apex_x, apex_y), _APEX, thick)
    arm = 12.0 * size
    _line(canvas, (apex_x - arm, apex_y), (apex_x + arm, apex_y), _APEX, thick + 1)
    _line(canvas, (apex_x, apex_y - arm), (apex_x, apex_y + arm), _APEX, thick + 1)
    label = f"apex {m.apex_px:.2f} px" if m.apex_px is not None else "apex"
    if m.apex_deflection_m is not None:
        label = f"apex {m.apex_deflection_m * 1e3:.3f} mm ({m.apex_px:.2f} px)"
    _text(canvas, label, (apex_x + 1.5 * arm, apex_y - 1.5 * arm), _APEX, size)


def _feet(canvas: np.ndarray, m: ProfileMeasurement, feet: tuple[float, float], size: float, thick: int) -> None:
    """The footprint: ticks where the dome meets the rim, a dimension line below, the scale it gives."""
    g = m.geometry
    assert g is not None
    rim = g.frame_rim
    drop = 40.0 * size
    tick = 10.0 * size
    ends = []
    for x in feet:
        y = float(rim.row_at(x))
        _line(canvas, (x, y - tick), (x, y + drop + tick), _SCALE, thick)
        ends.append((x, y + drop))
    _line(canvas, ends[0], ends[1], _SCALE, thick)
    width_px = feet[1] - feet[0]
    text = f"footprint {width_px:.1f} px"
    if m.metres_per_pixel is not None:
        text += (
            f" = {width_px * m.metres_per_pixel * 1e3:.2f} mm: {m.metres_per_pixel * 1e6:.2f} um/px ({m.scale_source})"
        )
    middle_x = 0.5 * (ends[0][0] + ends[1][0])
    _text(canvas, text, (middle_x, ends[0][1] + 28.0 * size), _SCALE, size, centred=True)


def _caption(canvas: np.ndarray, m: ProfileMeasurement, size: float) -> None:
    """The result in words, top left: quality, apex, scale, tilt, the rim's source, or why not."""
    lines = [f"quality: {m.quality}" + (" (tracked)" if m.tracked else "")]
    if m.apex_deflection_m is not None:
        uncertainty = f" +- {m.apex_uncertainty_m * 1e3:.3f}" if m.apex_uncertainty_m is not None else ""
        lines.append(f"apex {m.apex_deflection_m * 1e3:.3f}{uncertainty} mm")
    elif m.apex_px is not None:
        lines.append(f"apex {m.apex_px:.2f} px (no scale)")
    if m.metres_per_pixel is not None:
        lines.append(f"scale {m.metres_per_pixel * 1e6:.2f} um/px ({m.scale_source})")
    if m.tilt_rad is not None:
        source = _RIM_SOURCES.get(m.rim_source or "", m.rim_source)
        lines.append(f"rim (blue) from {source}, tilt {math.degrees(m.tilt_rad):+.2f} deg")
    if m.geometry is not None:
        lines.append("top edge (amber), fitted top (red), apex (green), footprint (pink)")
    if m.detail:
        lines.append(m.detail)
    x, y = 12.0 * size, 12.0 * size
    for line in lines:
        y += 30.0 * size
        _text(canvas, line, (x, y), (255, 255, 255), size)


def _text(
    canvas: np.ndarray, text: str, origin: tuple[float, float], colour: tuple, size: float, centred: bool = False
) -> None:
    """Text on a dark box, kept inside the frame."""
    scale = 0.75 * size
    thickness = max(1, int(round(1.6 * size)))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    x, y = origin
    if centred:
        x -= w / 2.0
    height, width = canvas.shape[:2]
    x = min(max(x, 4.0), width - w - 4.0)
    y = min(max(y, h + 4.0), height - base - 4.0)
    pad = int(round(4 * size))
    top_left = (int(x) - pad, int(y) - h - pad)
    bottom_right = (int(x) + w + pad, int(y) + base + pad)
    box = canvas[max(top_left[1], 0) : bottom_right[1], max(top_left[0], 0) : bottom_right[0]]
    box[:] = (box * 0.35).astype(np.uint8)  # darken behind the text: readable on any backdrop
    cv2.putText(canvas, text, (int(x), int(y)), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv2.LINE_AA)


def overlay_file(
    frame_path: Path | str, out_path: Path | str, *, pipe_radius_m: float, hints: object = None
) -> Path | None:
    """Measure a saved frame and write its overlay to out_path; None when the frame cannot be read.

    For a run's record (the report's first and last steps). pipe_radius_m: the pipe's
    inner radius, m; hints: the bench's view hints (see `measure_frame`).
    """
    from dea_bench.vision.measure import measure_frame

    image = cv2.imread(str(frame_path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim not in (2, 3):
        return None
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return save_overlay(out_path, image, measure_frame(image, pipe_radius_m=pipe_radius_m, hints=hints))
