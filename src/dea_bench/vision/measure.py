"""Measure the dome's apex deflection and profile from side-view frames.

`measure_frame` runs: upper edge per column (edges.py) -> rim line and tilt (rim.py) ->
apex fit, footprint and scale (profile.py). `measure_frames` takes the median over
several frames after rejecting outliers.

Quality flags (only "ok" and "no_dome" carry an apex in metres; never a NaN):
- "ok": the apex, its uncertainty and the scale are measured.
- "no_dome": the membrane is flat (apex below NO_DOME_PX above the rim):
  apex_deflection_m = 0.0; apex_px is the measured height.
- "clipped": the dome touches the frame's edge; its top or its footprint is cut.
- "no_rim": no object edge stands out of the noise, or the rim is not seen on both
  sides of the dome (black, empty or pure-noise frames).
- "weak_edge": an edge is found, but the dome's top cannot be fitted reliably.
- "bad_scale": the apex is measured in px, but no scale: neither the footprint nor the
  bore could be measured and no metres_per_pixel or reference was given.
- "bad_reference": the reference frame gave no rim or no bore width.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dea_bench.vision import edges as edge_finder
from dea_bench.vision.profile import (
    ApexFit,
    bore_width,
    fit_apex,
    fit_footprint,
    flank_slope,
    foot_band_px,
    symmetric_profile,
)
from dea_bench.vision.rim import RimLine, fit_rim

log = logging.getLogger(__name__)

NO_DOME_PX = 2.0  # below this apex height (px) the membrane counts as flat
_TOP_MARGIN_PX = 6.0  # an edge this close to the top of the frame may be cut by it
_SIDE_MARGIN_PX = 3.0  # an edge this close to a side of the frame runs off it
_MIN_EDGE_POINTS = 6  # fewer valid edge columns than twice this cannot make a measurement
_STEEP_SLOPE = 1.0  # flanks steeper than this (dv/du) are measured along rows
_SYSTEMATIC_PX = 0.08  # floor on the apex uncertainty: pixel-phase and lighting biases
QUALITIES = ("ok", "no_dome", "clipped", "no_rim", "weak_edge", "bad_scale", "bad_reference")


@dataclass(frozen=True)
class ProfileMeasurement:
    """One measurement of the dome (SI; px where the name says so).

    apex_deflection_m / apex_uncertainty_m: delta(0) and its standard uncertainty, m
    (None unless quality is "ok" or "no_dome"). apex_px: apex height above the rim, px.
    metres_per_pixel: the scale used (None if unknown); scale_source: "pipe" (the
    footprint = 2 pipe_radius_m), "bore" (the bore's width below the rim, when the
    footprint is too small to extrapolate), "given", "reference". tilt_rad: rim angle in
    the image (y grows with x for tilt > 0). rim_row_px: the rim's row at the frame's
    middle column; apex_col_px: the apex's column; footprint_px: the dome's base width
    (px). radius_m, deflection_m: the profile delta(r), when asked for. frames /
    rejected: counts for `measure_frames`. detail: why the quality is not "ok", or a
    warning (a footprint that disagrees with a given scale).
    """

    quality: str
    apex_deflection_m: float | None = None
    apex_uncertainty_m: float | None = None
    apex_px: float | None = None
    apex_uncertainty_px: float | None = None
    metres_per_pixel: float | None = None
    scale_source: str | None = None
    tilt_rad: float | None = None
    rim_row_px: float | None = None
    apex_col_px: float | None = None
    footprint_px: float | None = None
    radius_m: np.ndarray | None = None
    deflection_m: np.ndarray | None = None
    frames: int = 1
    rejected: int = 0
    detail: str = ""

    @property
    def ok(self) -> bool:
        """True when the apex in metres is a measurement ("ok" or "no_dome")."""
        return self.quality in ("ok", "no_dome")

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
            "tilt_rad",
            "rim_row_px",
            "apex_col_px",
            "footprint_px",
            "frames",
            "rejected",
            "detail",
        ):
            out[key] = _plain(getattr(self, key))
        if self.radius_m is not None and self.deflection_m is not None:
            out["radius_m"] = [float(x) for x in self.radius_m]
            out["deflection_m"] = [float(x) for x in self.deflection_m]
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


@dataclass(frozen=True)
class Reference:
    """What a zero-pressure frame gives: the rim line and the scale (m/px) from the bore."""

    rim: RimLine
    metres_per_pixel: float
    metres_per_pixel_std: float


def calibrate_reference(image: np.ndarray, *, pipe_radius_m: float) -> Reference | None:
    """Return the rim line and scale of a zero-pressure frame, or None if either is not found.

    The scale is the bore's width below the rim (2 pipe_radius_m), so the frame must show
    the pipe's inner edges (a transparent pipe; the renderer draws them).
    """
    gray = edge_finder.to_gray(image)
    points = edge_finder.find_upper_edge(gray)
    if points is None:
        return None
    x, y = points.x_px[points.valid], points.y_px[points.valid]
    rim = fit_rim(x, y)
    if rim is None:
        return None
    bore = bore_width(gray, rim, float(x.min()), float(x.max()))
    if bore is None:
        return None
    width_px, width_std_px = bore
    mpp = 2.0 * pipe_radius_m / width_px
    return Reference(rim, mpp, mpp * width_std_px / width_px)


def measure_frame(
    image: np.ndarray,
    *,
    pipe_radius_m: float,
    metres_per_pixel: float | None = None,
    reference: np.ndarray | Reference | None = None,
    profile_points: int = 0,
) -> ProfileMeasurement:
    """Measure the apex deflection (m) and, with profile_points > 0, delta(r) of one frame.

    image: grayscale or BGR. pipe_radius_m: the pipe's inner radius = the membrane's
    clamped radius, m. metres_per_pixel: a known scale (else from the reference, else from
    the dome's footprint). reference: a zero-pressure frame (or its `calibrate_reference`),
    which supplies the rim line and the scale.
    """
    if not (pipe_radius_m > 0 and math.isfinite(pipe_radius_m)):
        raise ValueError(f"pipe_radius_m {pipe_radius_m!r} must be positive")
    if metres_per_pixel is not None and not (metres_per_pixel > 0 and math.isfinite(metres_per_pixel)):
        raise ValueError(f"metres_per_pixel {metres_per_pixel!r} must be positive")
    if reference is not None and not isinstance(reference, Reference):
        reference = calibrate_reference(reference, pipe_radius_m=pipe_radius_m)
        if reference is None:
            return ProfileMeasurement("bad_reference", detail="reference frame: no rim or no bore edges")
    gray = edge_finder.to_gray(image)
    points = edge_finder.find_upper_edge(gray)
    if points is None:
        return _clip_or(gray, None, "no_rim", "no edge stands out of the noise")
    x, y = points.x_px[points.valid], points.y_px[points.valid]
    rim = reference.rim if reference is not None else fit_rim(x, y)
    if rim is None:
        return _clip_or(gray, points, "no_rim", "the rim is not seen on both sides of the dome")
    u, v = rim.to_rim(x, y)
    base = ProfileMeasurement(
        "ok", tilt_rad=rim.tilt_rad, rim_row_px=float(rim.row_at(gray.shape[1] / 2.0)), scale_source=None
    )
    clipped = _clipped(gray, points, v)
    if clipped:
        return replace(base, quality="clipped", detail=clipped)
    if x.size < 2 * _MIN_EDGE_POINTS:
        return replace(base, quality="weak_edge", detail=f"only {x.size} columns with a trustworthy edge")
    if _robust_height(v) < NO_DOME_PX:
        return _flat(base, v, pipe_radius_m, metres_per_pixel, reference, _BoreLookup(gray, rim, x))
    apex = fit_apex(u, v)
    if apex is None:
        return replace(base, quality="weak_edge", detail="the top of the dome has no clear maximum")
    bore = _BoreLookup(gray, rim, x)
    return _with_scale(base, apex, u, v, rim, pipe_radius_m, metres_per_pixel, reference, bore, profile_points)


def _with_scale(
    base: ProfileMeasurement,
    apex: ApexFit,
    u: np.ndarray,
    v: np.ndarray,
    rim: RimLine,
    pipe_radius_m: float,
    metres_per_pixel: float | None,
    reference: Reference | None,
    bore: _BoreLookup,
    profile_points: int,
) -> ProfileMeasurement:
    """Attach the scale, the apex in metres, its uncertainty and the profile."""
    apex_x, _ = rim.from_rim(apex.u_px, 0.0)
    apex_std_px = math.sqrt(apex.height_std_px**2 + rim.std_at(apex_x) ** 2 + _SYSTEMATIC_PX**2)
    footprint = fit_footprint(u, v, apex, _steep_flanks(bore.gray, rim, u, v, apex))
    measured = replace(
        base,
        apex_px=apex.height_px,
        apex_uncertainty_px=apex_std_px,
        apex_col_px=float(apex_x),
        footprint_px=footprint.width_px if footprint is not None else None,
    )
    if metres_per_pixel is not None:
        mpp, mpp_std, source = metres_per_pixel, 0.0, "given"
    elif reference is not None:
        mpp, mpp_std, source = reference.metres_per_pixel, reference.metres_per_pixel_std, "reference"
    elif footprint is not None:
        mpp = 2.0 * pipe_radius_m / footprint.width_px
        mpp_std, source = mpp * footprint.width_std_px / footprint.width_px, "pipe"
    elif bore.scale(pipe_radius_m) is not None:
        mpp, mpp_std = bore.scale(pipe_radius_m)
        source = "bore"
    else:
        detail = "neither the dome's footprint nor the bore could be measured"
        return replace(measured, quality="bad_scale", detail=detail)
    apex_m = apex.height_px * mpp
    std_m = math.hypot(apex_std_px * mpp, apex.height_px * mpp_std)
    result = replace(
        measured, apex_deflection_m=apex_m, apex_uncertainty_m=std_m, metres_per_pixel=mpp, scale_source=source
    )
    if footprint is not None and source != "pipe":
        implied = 2.0 * pipe_radius_m / footprint.width_px
        if not (0.9 <= implied / mpp <= 1.1):  # a wrong pipe radius or scale: say so, keep the flag
            result = replace(result, detail=f"footprint implies {implied:.4g} m/px, {implied / mpp - 1:+.1%} off")
    if profile_points > 0:
        axis = footprint.centre_u_px if footprint is not None else apex.u_px
        r_px, delta_px = symmetric_profile(u, v, axis, pipe_radius_m / mpp, profile_points)
        result = replace(result, radius_m=r_px * mpp, deflection_m=delta_px * mpp)
    return result


def _flat(
    base: ProfileMeasurement,
    v: np.ndarray,
    pipe_radius_m: float,
    metres_per_pixel: float | None,
    reference: Reference | None,
    bore: _BoreLookup,
) -> ProfileMeasurement:
    """A flat membrane: apex 0 m, uncertain by the detection limit when the scale is known."""
    mpp, source = metres_per_pixel, "given"
    if mpp is None and reference is not None:
        mpp, source = reference.metres_per_pixel, "reference"
    if mpp is None and bore.scale(pipe_radius_m) is not None:
        mpp, source = bore.scale(pipe_radius_m)[0], "bore"
    height = max(_robust_height(v), 0.0)
    return replace(
        base,
        quality="no_dome",
        apex_deflection_m=0.0,
        apex_uncertainty_m=NO_DOME_PX * mpp if mpp is not None else None,
        apex_px=height,
        apex_uncertainty_px=NO_DOME_PX,
        metres_per_pixel=mpp,
        scale_source=source if mpp is not None else None,
        detail=f"no dome: the edge rises at most {height:.2f} px above the rim",
    )


def _steep_flanks(
    gray: np.ndarray, rim: RimLine, u: np.ndarray, v: np.ndarray, apex: ApexFit
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Return row-wise edge points (u, v) for each flank steeper than _STEEP_SLOPE.

    Columns cross a steep flank over many rows and their centroid window cuts it; rows
    cross it within a pixel or two, so the foot is extrapolated from rows there.
    """
    band = foot_band_px(apex)
    flanks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if band is None:
        return flanks
    for name, left in (("left", True), ("right", False)):
        if not (flank_slope(u, v, apex, left) > _STEEP_SLOPE):
            continue
        side = (u < apex.u_px) if left else (u > apex.u_px)
        near = side & (v >= 1.0) & (v <= band[1] + 10.0)
        if np.count_nonzero(near) < 2:
            continue
        x_col, y_col = rim.from_rim_many(u[near], v[near])
        order = np.argsort(y_col)
        top_row = int(math.floor(float(y_col.min())))
        bottom_row = int(math.ceil(float(y_col.max())))
        rows = np.arange(top_row, bottom_row + 1)
        x_guess = np.interp(rows + 0.5, y_col[order], x_col[order])
        x_edge, valid = edge_finder.find_row_edges(gray, rows, x_guess, dark_on_right=left)
        if np.count_nonzero(valid) >= 6:
            flanks[name] = rim.to_rim(x_edge[valid], rows[valid] + 0.5)
    return flanks


class _BoreLookup:
    """The scale from the bore's width below the rim, measured only when first asked for."""

    def __init__(self, gray: np.ndarray, rim: RimLine, x: np.ndarray) -> None:
        self.gray, self._rim, self._x = gray, rim, x
        self._done = False
        self._width: tuple[float, float] | None = None

    def scale(self, pipe_radius_m: float) -> tuple[float, float] | None:
        """Return (m/px, its standard error) from the bore, or None when no bore is seen."""
        if not self._done:
            self._done = True
            if self._x.size:
                self._width = bore_width(self.gray, self._rim, float(self._x.min()), float(self._x.max()))
        if self._width is None:
            return None
        width_px, width_std_px = self._width
        mpp = 2.0 * pipe_radius_m / width_px
        return mpp, mpp * width_std_px / width_px


def _robust_height(v: np.ndarray) -> float:
    """The highest point of the edge above the rim, ignoring lone outliers (px)."""
    if v.size < 5:
        return float(np.max(v)) if v.size else 0.0
    return float(np.sort(v)[-3])


def _clipped(gray: np.ndarray, points: edge_finder.EdgePoints, v: np.ndarray) -> str:
    """Return why the dome is cut by the frame's border, or "" when it is not."""
    width_px = gray.shape[1]
    if _touches_top(points):
        return "the dome reaches the top of the frame"
    x = points.x_px[points.valid]
    if x.size == 0:
        return ""
    at_left, at_right = x.min() < _SIDE_MARGIN_PX, x.max() > width_px - _SIDE_MARGIN_PX
    if (at_left and v[0] > NO_DOME_PX) or (at_right and v[-1] > NO_DOME_PX):
        return "the dome reaches the side of the frame"
    return ""


def _touches_top(points: edge_finder.EdgePoints | None) -> bool:
    """True when the edge runs into the frame's top rows (its centroid window is cut there).

    A dome cut by the top of the frame always has flanks that run into the top rows,
    whatever is found (a highlight, nothing) in the columns where its top is missing.
    """
    return points is not None and bool(np.any(points.strong & (points.y_px < _TOP_MARGIN_PX)))


def _clip_or(gray: np.ndarray, points: edge_finder.EdgePoints | None, quality: str, detail: str) -> ProfileMeasurement:
    """Return "clipped" when the frame's border cuts the object, else `quality`."""
    reason = "the dome reaches the top of the frame" if _touches_top(points) else ""
    if not reason and points is not None and np.any(points.valid):
        x = points.x_px[points.valid]
        if x.min() < _SIDE_MARGIN_PX or x.max() > gray.shape[1] - _SIDE_MARGIN_PX:
            reason = "the object runs off the side of the frame"
    if reason:
        return ProfileMeasurement("clipped", detail=reason)
    return ProfileMeasurement(quality, detail=detail)


def measure_frames(
    images: Sequence[np.ndarray],
    *,
    pipe_radius_m: float,
    metres_per_pixel: float | None = None,
    reference: np.ndarray | Reference | None = None,
    profile_points: int = 0,
) -> ProfileMeasurement:
    """Measure several frames of one state and return the median, outliers rejected.

    Frames whose apex is more than 4 robust sigmas (and more than 3 combined frame
    uncertainties) from the median are dropped. The uncertainty is the larger of the
    scatter's standard error and the median single-frame uncertainty / sqrt(n).
    """
    if len(images) == 0:
        raise ValueError("measure_frames needs at least one image")
    if reference is not None and not isinstance(reference, Reference):
        reference = calibrate_reference(reference, pipe_radius_m=pipe_radius_m)
        if reference is None:
            detail = "reference frame: no rim or no bore edges"
            return ProfileMeasurement("bad_reference", frames=len(images), detail=detail)
    singles = [
        measure_frame(
            image,
            pipe_radius_m=pipe_radius_m,
            metres_per_pixel=metres_per_pixel,
            reference=reference,
            profile_points=profile_points,
        )
        for image in images
    ]
    return combine(singles)


def combine(singles: Sequence[ProfileMeasurement]) -> ProfileMeasurement:
    """Return the robust median of single-frame measurements (see `measure_frames`)."""
    good = [m for m in singles if m.ok and m.apex_deflection_m is not None]
    if not good:
        qualities = [m.quality for m in singles]
        worst = max(set(qualities), key=qualities.count)
        first = next(m for m in singles if m.quality == worst)
        return replace(first, frames=len(singles), rejected=len(singles))
    apex = np.array([m.apex_deflection_m for m in good])
    sigma = np.array([m.apex_uncertainty_m or 0.0 for m in good])
    median = float(np.median(apex))
    spread = 1.4826 * float(np.median(np.abs(apex - median)))
    limit = max(4.0 * spread, 3.0 * float(np.median(sigma)) * math.sqrt(2.0))
    keep = np.abs(apex - median) <= limit
    kept = [m for m, k in zip(good, keep) if k]
    values = apex[keep]
    n = len(kept)
    scatter = float(np.std(values, ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    uncertainty = max(scatter * 1.2533, float(np.median(sigma[keep])) / math.sqrt(n))  # 1.2533: median's efficiency
    centre = kept[int(np.argsort(values)[n // 2])]
    fields: dict[str, Any] = {
        "apex_deflection_m": float(np.median(values)),
        "apex_uncertainty_m": uncertainty,
        "frames": len(singles),
        "rejected": len(singles) - n,
    }
    pixels = [m.apex_px for m in kept if m.apex_px is not None]
    if pixels:
        fields["apex_px"] = float(np.median(pixels))
    if all(m.deflection_m is not None for m in kept) and centre.deflection_m is not None:
        fields["deflection_m"] = np.median(np.stack([m.deflection_m for m in kept]), axis=0)
    quality = "ok" if any(m.quality == "ok" for m in kept) else centre.quality
    return replace(centre, quality=quality, **fields)
