"""What the bench already knows about its view, for a frame that cannot decide alone.

A bench file may give, under `[camera]`, a region of interest, the rim's row and tilt,
and the scale (`dea_bench.bench.config.CameraConfig`); `measure_frame` takes them as keyword
arguments or as any object with these attributes (a CameraConfig, a `ViewHints`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ViewHints:
    """Known facts about the view (px of the full frame; None = not known).

    roi_px: (x0, y0, x1, y1), the region the dome stays in (x1, y1 exclusive);
    rim_row_px: the rim's row at the frame's middle column; tilt_rad: the rim's angle
    (y grows with x for tilt > 0); metres_per_pixel: the scale, m/px; elevation_rad: the
    camera's elevation above the clamp plane (below: negative), checked against the foot's
    bow; distance_m: the camera's distance from the pipe's axis (the perspective's size);
    gamma: the camera's tone curve (grey = linear^(1/gamma); 1 for a linear camera, ~2.2 sRGB);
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


_NAMES = (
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
    for name in _NAMES:
        value = given.get(name)
        if value is None and hints is not None:
            value = getattr(hints, name, None)
        values[name] = value
    roi = values["roi_px"]
    if roi is not None:
        if len(roi) != 4 or not all(isinstance(v, (int,)) or float(v).is_integer() for v in roi):
            raise ValueError(f"roi_px {roi!r} must be four whole pixel numbers x0, y0, x1, y1")
        roi = tuple(int(v) for v in roi)
        if not (roi[2] - roi[0] >= 32 and roi[3] - roi[1] >= 32 and roi[0] >= 0 and roi[1] >= 0):
            raise ValueError(f"roi_px {roi!r}: needs x0, y0 >= 0 and at least 32 px between x0, x1 and y0, y1")
    for name in _NAMES[1:]:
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
    return ViewHints(
        roi_px=roi,
        rim_row_px=None if values["rim_row_px"] is None else float(values["rim_row_px"]),
        tilt_rad=None if values["tilt_rad"] is None else float(values["tilt_rad"]),
        metres_per_pixel=None if values["metres_per_pixel"] is None else float(values["metres_per_pixel"]),
        elevation_rad=None if values["elevation_rad"] is None else float(values["elevation_rad"]),
        distance_m=None if values["distance_m"] is None else float(values["distance_m"]),
        gamma=None if values["gamma"] is None else float(values["gamma"]),
        metres_per_pixel_tolerance=None if tolerance is None else float(tolerance),
    )


def fit_roi(roi_px: tuple[int, int, int, int] | None, shape: tuple[int, ...]) -> tuple[int, int, int, int] | None:
    """Return the region of interest cut to a frame of `shape`; ValueError when too little is left."""
    if roi_px is None:
        return None
    x0, y0, x1, y1 = roi_px
    cut = (x0, y0, min(x1, shape[1]), min(y1, shape[0]))
    if not (cut[2] - cut[0] >= 32 and cut[3] - cut[1] >= 32):
        raise ValueError(f"roi_px {roi_px!r} leaves less than 32x32 px of the {shape[1]}x{shape[0]} frame")
    return cut
