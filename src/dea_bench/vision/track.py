"""Measure a frame of a series from the previous frame's track: only where the top edge was.

Within a run the camera, the pipe and so the rim and the scale stay put; the dome's top
moves by a pixel or two between frames. So a tracked frame re-measures the dome's foot
at a few columns (to see that the view did not move), finds the top edge in a band
around where it was, and fits the apex: a few dozen numpy calls, whatever the
resolution. Anything unexpected (the foot or the pipe's walls moved, the edge left the band, the top is
near the frame's border, the fit fails) returns None, and the frame is measured from
scratch instead (detect.py), which also decides its quality flag.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from dea_bench.vision import blur, edges
from dea_bench.vision.detect import SYSTEMATIC_PX, Setting, apex_budget, seen_from
from dea_bench.vision.profile import fit_apex
from dea_bench.vision.result import NO_DOME_PX, Geometry, ProfileMeasurement, Track, uncertainty_limit_px
from dea_bench.vision.walls import SEARCH_PX as WALL_SEARCH_PX
from dea_bench.vision.walls import wall_span

_MAX_FOOT_SHIFT_PX = 0.5  # the foot moved more than this: the camera moved, start again
# The pipe's walls moved apart or together by more than this: the view zoomed (a camera knocked
# or refocused about the rim, which leaves the foot in place), start again. The walls' distance
# repeats to ~0.1 px from frame to frame (a median of 8 row edges each); 0.5 px of some 770 px
# is a 0.07 % scale, about the scale's own standard uncertainty (docs/runs.md).
_MAX_WALL_CHANGE_PX = 0.5
_FOOT_HALF_PX = 8  # the foot is re-measured within this of where it was
_MIN_VALID_SHARE = 0.7  # of the top columns that must show the edge
MAX_STEP_PX = 30.0  # a larger change between frames is a new state: measured from scratch
NO_SCALE = "no scale: the series started without one"
_TOP_STEP_CHANGE = (0.75, 1.33)  # the top's edge step against the first frame's (auto exposure: +-10 %)


def usable(track: Track | None, setting: Setting) -> bool:
    """True when `track` belongs to a frame like this one (same size, same region)."""
    return (
        track is not None
        and track.image_shape == setting.image_shape
        and track.roi_px == setting.roi_px
        and setting.profile_points == 0
        and (setting.metres_per_pixel is None or track.scale_source == "given")
        and (setting.rim_hint is None or track.rim_method == "given")
        and track.lens == setting.lens
    )


def measure_tracked(image: np.ndarray, track: Track, setting: Setting) -> ProfileMeasurement | None:
    """Measure from the track; None when the frame must be measured from scratch."""
    if not _foot_in_place(image, track) or not _walls_in_place(image, track):
        return None
    x = track.top_x_px
    contrast = track.contrast
    # Expect the top to move on as it did (a sweep), and widen the band by that much.
    step = float(np.clip(track.apex_step_px, -MAX_STEP_PX, MAX_STEP_PX))
    guess = track.top_y_px - step * math.cos(track.rim.tilt_rad)
    half = track.half_px + int(math.ceil(abs(step)))
    y, strength, whole = edges.column_edges(image, x, guess, half, darker_below=True, threshold=0.4 * contrast)
    # The top moves as a whole between frames: a column far from the others' move is a glint.
    moved = y - guess
    valid = whole & (strength > 0.3 * contrast)
    if np.count_nonzero(valid) < _MIN_VALID_SHARE * x.size:
        return None
    valid &= np.abs(moved - float(np.median(moved[valid]))) < 3.0
    if np.count_nonzero(valid) < _MIN_VALID_SHARE * x.size or float(np.min(y[valid])) < 2.0:
        return None
    rim = track.rim
    xv, found = x[valid], y[valid]
    yv = blur.shift_along_normal(xv + 0.5, found, track.top_bias_px)  # as the first frame's edges were
    u, v = rim.to_rim(xv + 0.5, yv)
    apex = fit_apex(u, v)
    if apex is None or apex.height_px < 3.0 * NO_DOME_PX:
        return None
    band = v >= apex.height_px - max(0.15 * apex.height_px, 6.0)
    if min(np.count_nonzero(band & (u < apex.u_px)), np.count_nonzero(band & (u > apex.u_px))) < 3:
        return None
    ratio = float(np.median(strength[valid][band])) / max(track.top_step, 1e-9)
    if not _TOP_STEP_CHANGE[0] <= ratio <= _TOP_STEP_CHANGE[1]:  # something came in front of the top
        return None
    raw = apex
    apex, view_px = seen_from(apex, track.elevation, track.footprint_px, setting)  # a camera above or below the rim
    apex_x, _ = rim.from_rim(apex.u_px, apex.height_px)
    rim_px = rim.std_at(apex_x)
    apex_std_px = math.sqrt(apex.height_std_px**2 + rim_px**2 + view_px**2 + SYSTEMATIC_PX**2)
    dx, dy = setting.offset_px
    mpp = track.metres_per_pixel
    budget = (
        apex_budget(apex.height_px, apex.height_std_px, rim_px, view_px, mpp, track.metres_per_pixel_std)
        if mpp is not None
        else None
    )
    if budget is not None and mpp is not None and budget.total_m / mpp > uncertainty_limit_px(apex.height_px):
        return None  # measured afresh: that frame's flag says why
    return ProfileMeasurement(
        "ok" if mpp is not None else "bad_scale",
        apex_deflection_m=apex.height_px * mpp if mpp is not None else None,
        apex_uncertainty_m=budget.total_m if budget is not None else None,
        budget=budget,
        apex_px=apex.height_px,
        apex_uncertainty_px=apex_std_px,
        metres_per_pixel=mpp,
        scale_source=track.scale_source,
        rim_source=track.rim_method,
        tilt_rad=rim.tilt_rad,
        rim_row_px=float(rim.row_at(setting.frame_width_px / 2.0 - dx)) + dy,
        apex_col_px=float(apex_x) + dx,
        footprint_px=track.footprint_px,
        footprint_std_px=track.footprint_std_px,
        elevation_rad=track.elevation.elevation_rad if track.elevation is not None else None,
        elevation_std_rad=track.elevation.elevation_std_rad if track.elevation is not None else None,
        tracked=True,
        detail=track.note if mpp is not None else "; ".join(p for p in (track.note, NO_SCALE) if p),
        geometry=Geometry(rim, xv + 0.5, yv, raw, track.feet_u_px, setting.offset_px, setting.roi_px, setting.lens),
        track=replace(
            track,
            top_y_px=np.interp(x, xv, found),  # where the next frame's edges are searched, as found
            apex_px=raw.height_px,
            apex_step_px=raw.height_px - track.apex_px,
        ),
    )


def read_boxes(track: Track, shape: tuple[int, ...]) -> list[tuple[int, int, int, int]]:
    """The boxes (row0, row1, col0, col1; ends exclusive) of a region of `shape` that
    `measure_tracked` reads: the foot's check columns and the top's band (as column_edges
    takes them, 2 px wider). A frame corrected for its lens needs only these corrected."""
    height, width = shape[0], shape[1]
    step = float(np.clip(track.apex_step_px, -MAX_STEP_PX, MAX_STEP_PX))
    guess = track.top_y_px - step * math.cos(track.rim.tilt_rad)
    searches = [(track.top_x_px, guess, track.half_px + int(math.ceil(abs(step))))]
    if track.check_x_px.size:
        searches.append((track.check_x_px, track.check_y_px, _FOOT_HALF_PX))
    boxes = []
    for x, guess, half in searches:
        if x.size == 0:
            continue
        span = 2 * half + 1
        rows = np.rint(guess).astype(np.int64)
        r0 = max(0, min(int(rows.min()) - half, height - span) - 2)
        r1 = min(height, int(rows.max()) + half + 3)
        c0 = max(0, int(x.min()) - edges.SMOOTH_COLUMNS - 2)
        c1 = min(width, int(x.max()) + edges.SMOOTH_COLUMNS + 3)
        boxes.append((r0, r1, c0, c1))
    if track.walls is not None:  # each wall's rows, searched along them (edges.find_row_edges)
        rows = track.walls.rows_px
        for guess in track.walls.guess_px:
            c0 = max(0, int(np.rint(guess).min()) - WALL_SEARCH_PX - 3)
            c1 = min(width, int(np.rint(guess).max()) + WALL_SEARCH_PX + 4)
            boxes.append((max(0, int(rows.min())), min(height, int(rows.max()) + 1), c0, c1))
    return boxes


def _foot_in_place(image: np.ndarray, track: Track) -> bool:
    """Re-measure the dome's foot (or the pipe's top beside a clear margin's feet) at the track's
    check columns: True when it did not move."""
    if track.check_x_px.size == 0:
        return True
    y, strength, whole = edges.column_edges(
        image, track.check_x_px, track.check_y_px, _FOOT_HALF_PX, darker_below=track.check_darker_below
    )
    # (The pipe's top under a clear margin steps less than the grease: half its own first step.)
    least = 0.25 * track.contrast if track.check_step is None else 0.5 * track.check_step
    good = whole & (strength > least)
    if np.count_nonzero(good) < 0.6 * track.check_x_px.size:
        return False
    return abs(float(np.median(y[good] - track.check_y_px[good]))) <= _MAX_FOOT_SHIFT_PX


def _walls_in_place(image: np.ndarray, track: Track) -> bool:
    """Re-measure the pipe's walls under the clamp: True when their distance did not change
    (or the track has none to check)."""
    if track.walls is None:
        return True
    span = wall_span(image, track.walls)
    return span is not None and abs(span - track.walls.span_px) <= _MAX_WALL_CHANGE_PX
