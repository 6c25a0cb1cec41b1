"""What the bench already knows about its view, for a frame that cannot decide alone.

A bench file may give, under `[camera]`, a region of interest, the rim's row and tilt,
the scale, the camera's elevation, distance and tone curve, and its lens
(`dea_bench.bench.config.CameraConfig`); `measure_frame` takes them as keyword arguments or
as any object with these attributes (a CameraConfig, a `ViewHints`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from dea_bench.core.lens import COEFFICIENTS, LENS_FIELDS, Lens, check_lens_values, lens_from


@dataclass(frozen=True)
class ViewHints:
    """Known facts about the view (px of the full frame; None = not known).

    roi_px: (x0, y0, x1, y1), the region the dome stays in (x1, y1 exclusive);
    rim_row_px: the rim's row at the frame's middle column; tilt_rad: the rim's angle
    (y grows with x for tilt > 0); metres_per_pixel: the scale, m/px; elevation_rad: the
    camera's elevation above the clamp plane (below: negative), checked against the foot's
    bow; distance_m: the camera's distance from the pipe's axis (the perspective's size);
    gamma: the camera's tone curve (grey = linear^(1/gamma); 1 for a linear camera, ~2.2 sRGB).
    The lens (`dea_bench.core.lens`, OpenCV's model): fx_px, fy_px, cx_px, cy_px (px) and
    k1, k2, p1, p2, k3; lens_size_px: the (width, height) it was calibrated at (a CameraConfig's
    width and height). With a lens, the frame is corrected first (`dea_bench.vision.lens`)
    and every pixel position above is the corrected frame's.
    metres_per_pixel_tolerance: the given scale's relative +- tolerance (its uncertainty).
    """

    roi_px: tuple[int, int, int, int] | None = None
    rim_row_px: float | None = None
    tilt_rad: float | None = None
    metres_per_pixel: float | None = None
    elevation_rad: float | None = None
    distance_m: float | None = None
    gamma: float | None = None
    metres_per_pixel_tolerance: float | None = None
    fx_px: float | None = None
    fy_px: float | None = None
    cx_px: float | None = None
    cy_px: float | None = None
    k1: float | None = None
    k2: float | None = None
    p1: float | None = None
    p2: float | None = None
    k3: float | None = None
    lens_size_px: tuple[int, int] | None = None

    @property
    def distorts(self) -> bool:
        """True when a lens distortion coefficient other than 0 is given."""
        return any(getattr(self, name) not in (None, 0.0) for name in COEFFICIENTS)


_VIEW_FIELDS = (
    "roi_px",
    "rim_row_px",
    "tilt_rad",
    "metres_per_pixel",
    "elevation_rad",
    "distance_m",
    "gamma",
    "metres_per_pixel_tolerance",
)


def resolve_hints(hints: Any = None, **given: Any) -> ViewHints:
    """Merge `hints` (any object with ViewHints' attributes, or None) and keyword values
    (which win where not None); raise ValueError naming the first bad value."""
    values = {}
    for name in (*_VIEW_FIELDS, *LENS_FIELDS, "lens_size_px"):
        value = given.get(name)
        if value is None and hints is not None:
            value = getattr(hints, name, None)
        values[name] = value
    has_lens = any(values[name] is not None for name in LENS_FIELDS)
    if values["lens_size_px"] is None and hints is not None and has_lens:  # a camera without a lens needs no size
        width, height = getattr(hints, "width", None), getattr(hints, "height", None)  # a CameraConfig's
        if width is not None and height is not None:
            values["lens_size_px"] = (int(width), int(height))
    for name, message in check_lens_values({name: values[name] for name in LENS_FIELDS}):
        raise ValueError(f"{name} {values[name]!r}: {message}")
    roi = values["roi_px"]
    if roi is not None:
        if len(roi) != 4 or not all(isinstance(v, (int,)) or float(v).is_integer() for v in roi):
            raise ValueError(f"roi_px {roi!r} must be four whole pixel numbers x0, y0, x1, y1")
        roi = tuple(int(v) for v in roi)
        if not (roi[2] - roi[0] >= 32 and roi[3] - roi[1] >= 32 and roi[0] >= 0 and roi[1] >= 0):
            raise ValueError(f"roi_px {roi!r}: needs x0, y0 >= 0 and at least 32 px between x0, x1 and y0, y1")
    for name in _VIEW_FIELDS[1:]:
        value = values[name]
        if value is not None and not math.isfinite(float(value)):
            raise ValueError(f"{name} {value!r} must be finite")
    if values["metres_per_pixel"] is not None and not values["metres_per_pixel"] > 0:
        raise ValueError(f"metres_per_pixel {values['metres_per_pixel']!r} must be positive")
    if values["tilt_rad"] is not None and not abs(values["tilt_rad"]) <= 0.5:
        raise ValueError(f"tilt_rad {values['tilt_rad']!r} must lie within +-0.5 rad")
    if values["elevation_rad"] is not None and not abs(values["elevation_rad"]) <= 0.5:
        raise ValueError(f"elevation_rad {values['elevation_rad']!r} must lie within +-0.5 rad")
    if values["gamma"] is not None and not 0.5 <= values["gamma"] <= 3.0:
        raise ValueError(f"gamma {values['gamma']!r} must lie within 0.5..3")
    if values["distance_m"] is not None and not values["distance_m"] > 0:
        raise ValueError(f"distance_m {values['distance_m']!r} must be positive")
    tolerance = values["metres_per_pixel_tolerance"]
    if tolerance is not None and not 0.0 <= tolerance < 1.0:
        raise ValueError(f"metres_per_pixel_tolerance {tolerance!r} must lie within 0..1 (relative)")
    if values["tilt_rad"] is not None and values["rim_row_px"] is None:
        raise ValueError("tilt_rad is a hint only together with rim_row_px")
    size = values["lens_size_px"]
    if size is not None and not (len(size) == 2 and all(int(v) >= 32 for v in size)):
        raise ValueError(f"lens_size_px {size!r} must be the frame's (width, height), at least 32 px each")
    lens_values: dict[str, float | None] = {name: _number(values[name]) for name in LENS_FIELDS}
    return ViewHints(
        **lens_values,
        lens_size_px=None if size is None else (int(size[0]), int(size[1])),
        roi_px=roi,
        rim_row_px=None if values["rim_row_px"] is None else float(values["rim_row_px"]),
        tilt_rad=None if values["tilt_rad"] is None else float(values["tilt_rad"]),
        metres_per_pixel=None if values["metres_per_pixel"] is None else float(values["metres_per_pixel"]),
        elevation_rad=None if values["elevation_rad"] is None else float(values["elevation_rad"]),
        distance_m=None if values["distance_m"] is None else float(values["distance_m"]),
        gamma=None if values["gamma"] is None else float(values["gamma"]),
        metres_per_pixel_tolerance=None if tolerance is None else float(tolerance),
    )


def _number(value: Any) -> float | None:
    return None if value is None else float(value)


def fit_roi(roi_px: tuple[int, int, int, int] | None, shape: tuple[int, ...]) -> tuple[int, int, int, int] | None:
    """Return the region of interest cut to a frame of `shape`; ValueError when too little is left."""
    if roi_px is None:
        return None
    x0, y0, x1, y1 = roi_px
    cut = (x0, y0, min(x1, shape[1]), min(y1, shape[0]))
    if not (cut[2] - cut[0] >= 32 and cut[3] - cut[1] >= 32):
        raise ValueError(f"roi_px {roi_px!r} leaves less than 32x32 px of the {shape[1]}x{shape[0]} frame")
    return cut


def lens_of(view: ViewHints, width_px: int, height_px: int) -> Lens | None:
    """The lens to correct width x height frames with (None: no distortion given); ValueError
    naming the field for a lens no camera has, or one calibrated at another frame size."""
    if not view.distorts:
        return None
    if view.lens_size_px is not None and view.lens_size_px != (width_px, height_px):
        size = view.lens_size_px
        raise ValueError(
            f"the lens (k1 ...) was calibrated on {size[0]}x{size[1]} frames, this frame is {width_px}x{height_px}:"
            " calibrate the camera at this size (`dea-bench calibrate-camera`)"
        )
    return _lens(tuple(getattr(view, name) for name in LENS_FIELDS), width_px, height_px)


@functools.lru_cache(maxsize=8)
def _lens(values: tuple[float | None, ...], width_px: int, height_px: int) -> Lens | None:
    return lens_from(SimpleNamespace(**dict(zip(LENS_FIELDS, values))), width_px, height_px)
