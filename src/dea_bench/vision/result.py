"""What a measurement returns: `ProfileMeasurement`, with the geometry an overlay draws and
the state the next frame of a series starts from (`Track`).

Quality flags (only "ok" and "no_dome" carry an apex in metres; never a NaN):
- "ok": the apex, its uncertainty and the scale are measured.
- "no_dome": the membrane is flat (its top rises less than NO_DOME_PX above its ends):
  apex_deflection_m = 0.0.
- "clipped": the dome runs into the frame's (or the region of interest's) border.
- "no_rim": no dome and no pipe rim in the frame (an empty view), or the dome's foot on
  the rim is not seen.
- "weak_edge": a dome is found but its top is not seen well enough to fit (hidden, or
  cut by something in front of it).
- "occluded": something crosses the dome's outline (a cable behind its top, a tool or a
  finger in front of it): the outline has a kink, or a dark line stands above the rim where
  a flat membrane would lie on it; `detail` says where.
- "dark": the frame is too dark to see anything (lens cap, light off, exposure).
- "bad_scale": the apex in px, but no scale: the footprint could not be extrapolated
  (a very low dome) and no metres_per_pixel was given.
- "bad_reference": the reference frame is unusable (blank, or not the frame's size).
- "scale_mismatch": a given metres_per_pixel and the one the footprint implies with the
  pipe radius disagree beyond both tolerances: one of them is wrong; `detail` gives both.
- "bad_hint": the bench's rim (rim_row_px, tilt_rad) does not match the frame (the camera
  moved since it was written): the frame's own rim is elsewhere; `detail` says where.
- "uncertain": the apex is measured (apex_px, apex_uncertainty_px) but its standard
  uncertainty is above UNCERTAIN_SHARE of the accuracy it is held to (`uncertainty_limit_px`):
  `detail` names the largest part and the hint that takes it away.
- "distorted": the pipe's straight walls bend in the frame: the lens distorts (and the
  apex with it); give the [camera] lens (`dea-bench calibrate-camera`). apex_px and the
  scale are kept, for the record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dea_bench.core.lens import Lens
from dea_bench.vision.perspective import Elevation
from dea_bench.vision.profile import ApexFit
from dea_bench.vision.rim import RimLine
from dea_bench.vision.walls import WallMarks

NO_DOME_PX = 2.0  # a top that rises less than this above its own ends is a flat membrane
# The accuracy a measurement is held to (issue 26): its apex within 2 px or 1 % of the truth.
ACCURACY_PX, ACCURACY_SHARE = 2.0, 0.01
# A standard uncertainty above this share of that accuracy leaves even a right answer beyond it
# one time in five or more (|error| > 1.33 sigma): such an apex is "uncertain", not "ok".
UNCERTAIN_SHARE = 0.75
QUALITIES = (
    "ok",
    "no_dome",
    "clipped",
    "no_rim",
    "weak_edge",
    "occluded",
    "dark",
    "bad_scale",
    "bad_reference",
    "scale_mismatch",
    "bad_hint",
    "uncertain",
    "distorted",
)


def uncertainty_limit_px(apex_px: float) -> float:
    """The largest standard uncertainty (px) an "ok" apex of apex_px (px) may have."""
    return UNCERTAIN_SHARE * max(ACCURACY_PX, ACCURACY_SHARE * abs(apex_px))


@dataclass(frozen=True)
class Geometry:
    """Where the measurement found things, in the searched region's pixels, and the region's
    offset in the frame (for an overlay; the curves are made only when asked for).

    rim: the rim line; edge_x_px / edge_y_px: the dome's top edge points used; apex: the
    fitted top (rim coordinates); feet_u_px: where the footprint meets the rim (along the
    rim, left and right), when measured; offset_px: the region's (x, y) in the frame;
    roi_px: the region searched, when not the whole frame; lens: the lens the frame was
    corrected for (every position here is the corrected frame's), or None.
    """

    rim: RimLine
    edge_x_px: np.ndarray
    edge_y_px: np.ndarray
    apex: ApexFit
    feet_u_px: tuple[float, float] | None
    offset_px: tuple[int, int]
    roi_px: tuple[int, int, int, int] | None
    lens: Lens | None = None

    @property
    def frame_rim(self) -> RimLine:
        """The rim line in the frame's pixels."""
        return self.rim.shifted(*self.offset_px)

    def frame_points(self) -> tuple[np.ndarray, np.ndarray]:
        """The top edge points used, in the frame's pixels."""
        return self.edge_x_px + self.offset_px[0], self.edge_y_px + self.offset_px[1]

    def fitted_top(self, points: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """The fitted top over the band it was fitted on, in the frame's pixels."""
        u, v = self.rim.to_rim(self.edge_x_px, self.edge_y_px)
        band = v >= self.apex.height_px - max(0.15 * self.apex.height_px, 6.0)
        if not np.any(band):
            return np.zeros(0), np.zeros(0)
        fit_u = np.linspace(float(u[band].min()), float(u[band].max()), points)
        x, y = self.rim.from_rim_many(fit_u, self.apex.predict(fit_u))
        return x + self.offset_px[0], y + self.offset_px[1]

    def apex_point(self) -> tuple[float, float]:
        """The apex, in the frame's pixels."""
        x, y = self.rim.from_rim(self.apex.u_px, self.apex.height_px)
        return x + self.offset_px[0], y + self.offset_px[1]

    def feet_x(self) -> tuple[float, float] | None:
        """The footprint's ends on the rim (columns of the frame), when measured."""
        if self.feet_u_px is None:
            return None
        return tuple(self.rim.from_rim(u, 0.0)[0] + self.offset_px[0] for u in self.feet_u_px)  # type: ignore[return-value]


@dataclass(frozen=True)
class Track:
    """What the next frame of a series starts from (coordinates of the searched region).

    The camera and the pipe do not move within a run: the rim and the scale carry over,
    and the top edge is searched only near where it was (columns top_x_px, rows
    top_y_px), moved on by the last frame's change of the apex (apex_px, apex_step_px:
    a sweep goes on the way it went). top_step: the edge's step at the top (grey levels):
    much less or more later means something came in front of it. check_x_px / check_y_px:
    the dome's foot, and walls the pipe's walls, re-measured to see that the view did not
    move (nor zoom about the rim, which leaves the foot where it was). image_shape, roi_px
    and lens must match for the track to be used. note: what the first frame said of
    something crossing a flank (left out of both searches), repeated on each tracked frame.
    top_bias_px: the top edge's bias from blur and the tone curve (vision/blur.py), measured
    on the first frame and taken off each tracked frame's edges as it was off its own.
    check_step: set when the check is the pipe's top beside a clear margin's feet (an edge
    darkening going down), its step on the first frame (grey); None: the check is the
    grease's foot against the pipe (a rise), of which a quarter of `contrast` is asked.
    """

    image_shape: tuple[int, ...]
    roi_px: tuple[int, int, int, int] | None
    rim: RimLine
    rim_method: str
    check_x_px: np.ndarray
    check_y_px: np.ndarray
    top_x_px: np.ndarray
    top_y_px: np.ndarray
    half_px: int
    apex_px: float
    apex_step_px: float
    top_step: float
    contrast: float
    metres_per_pixel: float | None
    metres_per_pixel_std: float
    scale_source: str | None
    footprint_px: float | None
    feet_u_px: tuple[float, float] | None
    elevation: Elevation | None = None  # the camera's elevation: the apex is corrected for it
    lens: Lens | None = None  # the lens the frames are corrected for
    footprint_std_px: float | None = None  # the footprint's standard error, px
    walls: WallMarks | None = None  # the pipe's walls under the clamp: they move only if the view does
    note: str = ""
    top_bias_px: float = 0.0
    check_step: float | None = None

    @property
    def check_darker_below(self) -> bool:
        """True when the check's edge darkens going down (the pipe's top under a clear margin)."""
        return self.check_step is not None


@dataclass(frozen=True)
class ApexBudget:
    """The apex's standard uncertainty by source, m (docs/vision.md, "The apex's uncertainty").

    fit_m: the top edge's fit (its residuals' statistical error; independent from frame to
    frame, so it averages over a state's frames); floor_m: the edge locator's floor, what
    a frame of the same state repeats (pixel phase, the blur's and the tone curve's pull,
    compression, the backdrop's texture under the edge); rim_m: the rim line's error at
    the apex's column (its row and its tilt); view_m: the camera's elevation and distance
    (the apex seen from above or below the clamp plane; 0 for a level camera); scale_m:
    the apex times the scale's relative error (the footprint's extrapolation and the pipe
    radius's tolerance, or a given metres-per-pixel's tolerance). Only fit_m averages over
    the frames of one state: the rest is the same in each of them.
    """

    fit_m: float
    floor_m: float
    rim_m: float
    view_m: float
    scale_m: float

    @property
    def total_m(self) -> float:
        """The terms in quadrature, m."""
        return math.sqrt(self.fit_m**2 + self.floor_m**2 + self.rim_m**2 + self.view_m**2 + self.scale_m**2)

    def to_json(self) -> dict[str, float]:
        """The terms by name (m), and their total."""
        return {
            "fit_m": self.fit_m,
            "floor_m": self.floor_m,
            "rim_m": self.rim_m,
            "view_m": self.view_m,
            "scale_m": self.scale_m,
            "total_m": self.total_m,
        }


@dataclass(frozen=True)
class ProfileMeasurement:
    """One measurement of the dome (SI; px where the name says so).

    apex_deflection_m / apex_uncertainty_m: delta(0) and its standard uncertainty, m
    (None unless quality is "ok" or "no_dome"). apex_px: apex height above the rim, px.
    metres_per_pixel: the scale used (None if unknown); scale_source: "pipe" (the
    footprint = 2 pipe_radius_m) or "given". rim_source: how the rim was found ("foot":
    the dome's lower edge; "cut line": the pipe's cut top beside the dome; "bright line":
    that line under the dome; "feet": the clamp ellipse's major axis, the line through the
    footprint's ends, when the foot bows (a camera above or below the clamp plane);
    "clear_margin": the pipe's top where an electrode short of the clamp's clear outline meets
    it, the footprint the outline's ends (clamp.py); "given":
    a hint; "flat": a flat membrane or pipe top). elevation_rad / elevation_std_rad: the
    camera's elevation above the clamp plane (negative: below) from the foot's bow, when seen
    (None: level, or given).
    tilt_rad: rim angle in the image (y grows with x for tilt > 0). rim_row_px: the rim's
    row at the frame's middle column; apex_col_px: the apex's column; footprint_px: the
    dome's base width (px), footprint_std_px its standard error (each foot's extrapolation
    and the 0.4 px floor; a tracked frame carries both from the frame it was tracked from).
    radius_m, deflection_m: the profile delta(r), when asked for.
    frames / rejected: counts for `measure_frames`. tracked: measured from the previous
    frame's track. detail: why the quality is not "ok", or a warning. budget: the apex's
    uncertainty by source (`ApexBudget`, m; apex_uncertainty_m is its total), when the
    apex is in metres.
    """

    quality: str
    apex_deflection_m: float | None = None
    apex_uncertainty_m: float | None = None
    apex_px: float | None = None
    apex_uncertainty_px: float | None = None
    metres_per_pixel: float | None = None
    scale_source: str | None = None
    rim_source: str | None = None
    tilt_rad: float | None = None
    rim_row_px: float | None = None
    apex_col_px: float | None = None
    footprint_px: float | None = None
    footprint_std_px: float | None = None
    elevation_rad: float | None = None
    elevation_std_rad: float | None = None
    radius_m: np.ndarray | None = None
    deflection_m: np.ndarray | None = None
    frames: int = 1
    rejected: int = 0
    tracked: bool = False
    detail: str = ""
    budget: ApexBudget | None = None
    geometry: Geometry | None = field(default=None, compare=False, repr=False)
    track: Track | None = field(default=None, compare=False, repr=False)

    @property
    def ok(self) -> bool:
        """True when the apex in metres is a measurement ("ok" or "no_dome")."""
        return self.quality in ("ok", "no_dome")

    def noted(self, note: str, **changes: Any) -> ProfileMeasurement:
        """This measurement with `note` added to its detail ("; " between the two), and `changes`."""
        return replace(self, detail="; ".join(p for p in (self.detail, note) if p), **changes)

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-ready dict (arrays as lists; None stays None)."""
        out: dict[str, Any] = {}
        for key in (
            "quality",
            "apex_deflection_m",
            "apex_uncertainty_m",
            "apex_px",
            "apex_uncertainty_px",
            "metres_per_pixel",
            "scale_source",
            "rim_source",
            "tilt_rad",
            "rim_row_px",
            "apex_col_px",
            "footprint_px",
            "footprint_std_px",
            "elevation_rad",
            "elevation_std_rad",
            "frames",
            "rejected",
            "tracked",
            "detail",
        ):
            out[key] = _plain(getattr(self, key))
        out["budget"] = self.budget.to_json() if self.budget is not None else None
        if self.radius_m is not None and self.deflection_m is not None:
            out["radius_m"] = [float(x) for x in self.radius_m]
            out["deflection_m"] = [float(x) for x in self.deflection_m]
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
