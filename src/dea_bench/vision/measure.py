"""Measure the dome's apex deflection and profile from side-view frames.

`measure_frame` measures one frame: from scratch (detect.py), or, given the previous
frame of a series (`previous=`), from its track (track.py: the rim and the scale carry
over; only the top edge is searched, near where it was). `measure_frames` measures
several frames of one state (tracking from frame to frame) and takes the median after
rejecting outliers. What the bench knows can help a frame that cannot decide alone: a
reference frame of the same view without the dome (the dome is then the only change),
and hints (a region of interest, the rim's row and tilt, the scale; see hints.py).
Quality flags: see dea_bench.vision.result; an unmeasurable frame is a flag with a
reason, never an exception.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dea_bench.core.lens import Lens
from dea_bench.vision import edges, lens_estimate, track
from dea_bench.vision.detect import Setting, detect
from dea_bench.vision.hints import ViewHints, fit_roi, lens_of, resolve_hints
from dea_bench.vision.lens import correction
from dea_bench.vision.result import NO_DOME_PX, QUALITIES, ApexBudget, Geometry, ProfileMeasurement, Track
from dea_bench.vision.rim import line_from_hint

log = logging.getLogger(__name__)

# The median of n normal samples scatters sqrt(pi / 2) = 1.2533 times their mean's standard error.
_MEDIAN_EFFICIENCY = math.sqrt(math.pi / 2.0)

__all__ = [
    "NO_DOME_PX",
    "ApexBudget",
    "QUALITIES",
    "Geometry",
    "ProfileMeasurement",
    "Reference",
    "Track",
    "calibrate_reference",
    "combine",
    "measure_frame",
    "measure_frames",
]


@dataclass(frozen=True)
class Reference:
    """A frame of the same view without the dome (zero pressure, or before filling), gray."""

    gray: np.ndarray
    _corrected: dict[Lens, np.ndarray] = field(default_factory=dict, compare=False, repr=False)

    def corrected(self, lens: Lens | None) -> np.ndarray:
        """The reference corrected for `lens` (made once per lens), or as it is without one."""
        if lens is None:
            return self.gray
        if lens not in self._corrected:
            self._corrected[lens] = correction(lens, self.gray.shape[1], self.gray.shape[0]).frame(self.gray)
        return self._corrected[lens]


def calibrate_reference(image: np.ndarray, *, pipe_radius_m: float | None = None) -> Reference | None:
    """Return the reference of a frame without the dome, or None when it shows nothing (blank).

    pipe_radius_m is accepted for the callers of the earlier signature; the reference
    gives the static view, not the scale (the footprint does).
    """
    gray = edges.to_gray(image)
    if gray.size == 0 or float(np.percentile(gray, 99)) - float(np.percentile(gray, 1)) < 10.0:
        return None
    return Reference(gray)


def measure_frame(
    image: np.ndarray,
    *,
    pipe_radius_m: float,
    metres_per_pixel: float | None = None,
    reference: np.ndarray | Reference | None = None,
    profile_points: int = 0,
    roi_px: tuple[int, int, int, int] | None = None,
    rim_row_px: float | None = None,
    tilt_rad: float | None = None,
    hints: Any = None,
    previous: ProfileMeasurement | None = None,
    pipe_radius_tolerance: float = 0.0,
) -> ProfileMeasurement:
    """Measure the apex deflection (m) and, with profile_points > 0, delta(r) of one frame.

    image: grayscale or BGR. pipe_radius_m: the pipe's inner radius = the membrane's
    clamped radius, m. metres_per_pixel: a known scale (else from the dome's footprint).
    reference: a frame of the same view without the dome (or its `calibrate_reference`).
    roi_px (x0, y0, x1, y1), rim_row_px (the rim's row at the frame's middle column),
    tilt_rad: what the bench knows of its view; `hints` gives any of these (and
    metres_per_pixel, the camera's elevation, distance, tone curve and lens) as attributes,
    e.g. the bench file's CameraConfig; keyword values win. With a lens the frame is
    corrected first (vision/lens.py): every pixel position taken and reported is the
    corrected frame's. previous: the previous frame's measurement of the same series
    (tracking). pipe_radius_tolerance: the pipe radius's stated relative +- tolerance (0: exact),
    which the scale from the footprint carries (the budget's scale_m; a given scale's tolerance
    is the hints' metres_per_pixel_tolerance). Raises ValueError for a bad argument, never for
    an unmeasurable frame.
    """
    setting, region_image = _setting(
        image,
        pipe_radius_m,
        metres_per_pixel,
        reference,
        profile_points,
        roi_px,
        rim_row_px,
        tilt_rad,
        hints,
        pipe_radius_tolerance,
    )
    if isinstance(setting, ProfileMeasurement):
        return setting
    last = previous.track if previous is not None else None
    if track.usable(last, setting):
        assert last is not None
        tracked_image = region_image
        if setting.lens is not None:  # only the boxes the track reads are corrected
            tracked_image = _corrected_region(image, setting, last)
        measured = track.measure_tracked(tracked_image, last, setting)
        if measured is not None:
            return measured
    if setting.lens is not None:
        region_image = _corrected_region(image, setting)
    same_view = last is not None and last.image_shape == setting.image_shape and last.roi_px == setting.roi_px
    if same_view:
        assert last is not None
        setting = replace(setting, known_rim=last.rim)
    result = detect(region_image, setting)
    if result.quality == "distorted" and setting.lens is None:  # the lens from the pipe's walls
        result = lens_estimate.measure_with_estimate(image, result, setting)
    if same_view and result.track is not None:
        # Measured afresh (the top moved out of the band): the next frame is predicted from
        # the last two, so that a steady sweep is tracked from the frame after this one.
        assert last is not None
        step = result.track.apex_px - last.apex_px
        if abs(step) <= track.MAX_STEP_PX:
            result = replace(result, track=replace(result.track, apex_step_px=step))
    return result


def _setting(
    image: np.ndarray,
    pipe_radius_m: float,
    metres_per_pixel: float | None,
    reference: np.ndarray | Reference | None,
    profile_points: int,
    roi_px: tuple[int, int, int, int] | None,
    rim_row_px: float | None,
    tilt_rad: float | None,
    hints: Any,
    pipe_radius_tolerance: float = 0.0,
) -> tuple[Setting | ProfileMeasurement, np.ndarray]:
    """Validate the arguments; return the measurement's setting and the region to search."""
    if not (pipe_radius_m > 0 and math.isfinite(pipe_radius_m)):
        raise ValueError(f"pipe_radius_m {pipe_radius_m!r} must be positive")
    if not 0.0 <= pipe_radius_tolerance < 1.0:
        raise ValueError(f"pipe_radius_tolerance {pipe_radius_tolerance!r} must lie within 0..1 (relative)")
    if not (isinstance(profile_points, (int, np.integer)) and profile_points >= 0):
        raise ValueError(f"profile_points {profile_points!r} must be 0 or a positive number of radii")
    view: ViewHints = resolve_hints(
        hints, roi_px=roi_px, rim_row_px=rim_row_px, tilt_rad=tilt_rad, metres_per_pixel=metres_per_pixel
    )
    array = np.asarray(image)
    if array.ndim not in (2, 3) or array.shape[0] == 0 or array.shape[1] == 0:
        raise ValueError(f"image of shape {array.shape} is neither grayscale nor BGR")
    lens = lens_of(view, array.shape[1], array.shape[0])
    roi = fit_roi(view.roi_px, array.shape)
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, array.shape[1], array.shape[0])
    region = array[y0:y1, x0:x1]
    reference_region = None
    if reference is not None:
        ref = reference if isinstance(reference, Reference) else calibrate_reference(reference)
        if ref is None or ref.gray.shape != array.shape[:2]:
            why = (
                "shows nothing"
                if ref is None
                else f"is {ref.gray.shape[1]}x{ref.gray.shape[0]} px, not the frame's size"
            )
            return ProfileMeasurement("bad_reference", detail=f"the reference frame {why}"), region
        reference_region = ref.corrected(lens)[y0:y1, x0:x1]
    rim_hint = None
    if view.rim_row_px is not None:
        rim_hint = line_from_hint(view.rim_row_px - y0, view.tilt_rad or 0.0, array.shape[1] / 2.0 - x0)
    setting = Setting(
        pipe_radius_m=pipe_radius_m,
        metres_per_pixel=view.metres_per_pixel,
        profile_points=int(profile_points),
        offset_px=(x0, y0),
        frame_width_px=array.shape[1],
        image_shape=tuple(array.shape),
        roi_px=roi,
        rim_hint=rim_hint,
        reference=reference_region,
        camera_distance_m=view.distance_m,
        elevation_hint_rad=view.elevation_rad,
        gamma=view.gamma,
        pipe_radius_tolerance=float(pipe_radius_tolerance),
        metres_per_pixel_tolerance=float(view.metres_per_pixel_tolerance or 0.0),
        lens=lens,
    )
    return setting, region


def _corrected_region(image: np.ndarray, setting: Setting, last: Track | None = None) -> np.ndarray:
    """The searched region of the frame corrected for the setting's lens: whole, or (given the
    track it is measured from) only the boxes the track reads (track.read_boxes)."""
    assert setting.lens is not None
    array = np.asarray(image)
    height, width = array.shape[:2]
    fix = correction(setting.lens, width, height)
    x0, y0 = setting.offset_px
    if setting.roi_px is not None:
        x1, y1 = setting.roi_px[2], setting.roi_px[3]
    else:
        x1, y1 = width, height
    if last is None:
        return fix.frame(edges.to_gray(array))[y0:y1, x0:x1]
    boxes = [(r0 + y0, r1 + y0, c0 + x0, c1 + x0) for r0, r1, c0, c1 in track.read_boxes(last, (y1 - y0, x1 - x0))]
    return fix.boxes(array, boxes)[y0:y1, x0:x1]


def measure_frames(
    images: Sequence[np.ndarray],
    *,
    pipe_radius_m: float,
    metres_per_pixel: float | None = None,
    reference: np.ndarray | Reference | None = None,
    profile_points: int = 0,
    roi_px: tuple[int, int, int, int] | None = None,
    rim_row_px: float | None = None,
    tilt_rad: float | None = None,
    hints: Any = None,
    previous: ProfileMeasurement | None = None,
    pipe_radius_tolerance: float = 0.0,
) -> ProfileMeasurement:
    """Measure several frames of one state (each tracked from the last) and return the
    median, outliers rejected (see `combine`). Arguments as `measure_frame`."""
    if len(images) == 0:
        raise ValueError("measure_frames needs at least one image")
    if reference is not None and not isinstance(reference, Reference):
        reference = calibrate_reference(reference)
        if reference is None:
            return ProfileMeasurement("bad_reference", frames=len(images), detail="the reference frame shows nothing")
    singles = []
    for image in images:
        single = measure_frame(
            image,
            pipe_radius_m=pipe_radius_m,
            metres_per_pixel=metres_per_pixel,
            reference=reference,
            profile_points=profile_points,
            roi_px=roi_px,
            rim_row_px=rim_row_px,
            tilt_rad=tilt_rad,
            hints=hints,
            previous=previous,
            pipe_radius_tolerance=pipe_radius_tolerance,
        )
        singles.append(single)
        if single.track is not None:
            previous = single
    return combine(singles)


def combine(singles: Sequence[ProfileMeasurement]) -> ProfileMeasurement:
    """Return the robust median of single-frame measurements.

    Frames whose apex is more than 4 robust sigmas (and more than 3 combined frame
    uncertainties) from the median are dropped. The budget (`ApexBudget`): only the fit's
    term averages over the frames of one state, to the larger of the kept frames'
    scatter's standard error (of the median) and their median fit term / sqrt(n); the
    floor, the rim's, the view's and the scale's terms are the same in each frame (the
    same pixels, the same rim and scale carried from frame to frame), their median is kept
    whole. The uncertainty is the budget's total.
    """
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
    centre = kept[int(np.argsort(values)[n // 2])]
    budgets = [m.budget for m in kept]
    if all(b is not None for b in budgets):
        terms = np.array([[b.fit_m, b.floor_m, b.rim_m, b.view_m, b.scale_m] for b in budgets if b is not None])
        typical = np.median(terms, axis=0)
        fit_m = max(scatter * _MEDIAN_EFFICIENCY, float(typical[0]) / math.sqrt(n))
        budget: ApexBudget | None = ApexBudget(fit_m, *(float(t) for t in typical[1:]))
        uncertainty = budget.total_m if budget is not None else 0.0
    else:  # frames without a budget (another measurer's): their uncertainty as a whole
        budget = None
        uncertainty = max(scatter * _MEDIAN_EFFICIENCY, float(np.median(sigma[keep])) / math.sqrt(n))
    fields: dict[str, Any] = {
        "apex_deflection_m": float(np.median(values)),
        "apex_uncertainty_m": uncertainty,
        "budget": budget,
        "frames": len(singles),
        "rejected": len(singles) - n,
    }
    pixels = [m.apex_px for m in kept if m.apex_px is not None]
    if pixels:
        fields["apex_px"] = float(np.median(pixels))
    profiles = [m.deflection_m for m in kept if m.deflection_m is not None]
    if len(profiles) == len(kept) and centre.deflection_m is not None:
        fields["deflection_m"] = np.median(np.stack(profiles), axis=0)
    quality = "ok" if any(m.quality == "ok" for m in kept) else centre.quality
    return replace(centre, quality=quality, **fields)
