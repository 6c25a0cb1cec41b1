"""An electrode short of the clamp: the clear membrane's outline beyond the grease's feet.

Where the carbon grease stops short of the clamp (at a share f of the radius), the dark
region ends at a ring's trace above the pipe, and that trace looks like a dome's foot: its
flanks extrapolate to a footprint of 2 f R, so the scale, the rim and the apex are all off
(by tens of px) while the outline is a smooth, symmetric dome. What gives it away is the
membrane beyond the grease: see-through, but its outline grazes the line of sight and shows
as a thin dark line that goes on from each foot of the grease, continuing the flank (the
same smooth surface: the same slope at the foot), down to the real clamp, where it meets the
pipe and levels off.

So from each foot the line is followed outwards column by column: each column's darkest
thin dip (darker than the levels on both sides of it by 4 standard errors of the pixel noise
and 4 of the spread of the dips around it, JPEG's blocks and texture, and by 3 % of the
level: a clear membrane's outline darkens the backdrop by tens of %, its blurred trace by
several) near where the last points found it would go, as wide as the blur lets a thin line
be (the top edge's 10-90 % width + 2 px, more on a steep outline), starting at the foot with
the flank's slope. The part that goes down is kept, if it is one smooth curve (its slope from
point to point changing by 1 px/px rms or less, more for a blurred line). Beyond a dome that
stands on the clamp there is no such line: the pipe's top, a cut line or a chamfer band are
level, the near half of the pipe's outer edge (seen from above) rises towards its end, and
texture makes no line that goes down steadily from the foot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from dea_bench.vision.edges import to_gray
from dea_bench.vision.profile import Footprint
from dea_bench.vision.rim import RimLine

_NOISE_SIGMAS = 4.0  # a dip this many standard errors of the (3-row averaged) pixel noise deep
_MIN_DIP_SHARE = 0.03  # and at least this share of the level beside it
_LINE_PX = 2.0  # a grazing outline's own width (px), before the blur
_MISSES = 3  # columns in a row without the line, and it is lost
_MIN_POINTS = 6
_MIN_DEPTH_PX = 4.0  # a line that goes down less than this is no outline to the clamp
_LEVEL_COLUMNS = 5  # a line that stops going down over this many columns has met the pipe


@dataclass(frozen=True)
class Outline:
    """The clear membrane's outline followed from one foot: distances from the foot along the
    rim (px) and depths below the rim found (px, down > 0)."""

    distance_px: np.ndarray
    depth_px: np.ndarray

    @property
    def depth_reached_px(self) -> float:
        return float(np.max(self.depth_px))


def clear_margin(
    gray: np.ndarray,
    rim: RimLine,
    footprint: Footprint,
    slopes: tuple[float, float],
    noise_grey: float,
    edge_width_px: float,
) -> float | None:
    """How far (px) a clear membrane's outline goes on below the rim found beyond both feet, or
    None when not beyond both (see the module). slopes: |dv/du| of the left and right flank at
    the foot (inf: vertical); noise_grey: the pixel noise; edge_width_px: the top edge's 10-90 %
    width (the blur)."""
    outlines = clear_outlines(gray, rim, footprint, slopes, noise_grey, edge_width_px)
    return None if outlines is None else min(o.depth_reached_px for o in outlines)


def clear_outlines(
    gray: np.ndarray,
    rim: RimLine,
    footprint: Footprint,
    slopes: tuple[float, float],
    noise_grey: float,
    edge_width_px: float,
) -> tuple[Outline, Outline] | None:
    """The clear membrane's outlines from the left and the right foot (as `clear_margin`), or None
    when not beyond both."""
    found = []
    for end, side, slope in ((footprint.left_u_px, -1.0, slopes[0]), (footprint.right_u_px, 1.0, slopes[1])):
        outline = follow_outline(gray, rim, end, side, footprint.width_px, slope, noise_grey, edge_width_px)
        if outline is None:
            return None
        found.append(outline)
    return found[0], found[1]


def follow_outline(
    gray: np.ndarray,
    rim: RimLine,
    end_u_px: float,
    side: float,
    width_px: float,
    slope: float,
    noise_grey: float,
    edge_width_px: float,
) -> Outline | None:
    """The outline going down from the foot at end_u_px (side -1: left, +1: right), or None."""
    half = 0.5 * width_px
    start = max(2.0, math.ceil(0.5 * edge_width_px))
    distance = np.arange(start, max(0.5 * half, 12.0), 1.0)
    u = end_u_px + side * distance
    x, y_rim = rim.from_rim_many(u, np.zeros_like(u))
    columns = np.rint(x - 0.5).astype(np.int64)
    height = gray.shape[0]
    reach = int(0.5 * half) + 4
    top = np.floor(y_rim).astype(np.int64) - 2
    keep = (columns >= 0) & (columns < gray.shape[1]) & (top >= 0) & (top + reach < height)
    if np.count_nonzero(keep) < _MIN_POINTS:
        return None
    columns, top, distance = columns[keep], top[keep], distance[keep]
    rows = top[:, None] + np.arange(reach)[None, :]
    profile = to_gray(gray)[rows, columns[:, None]].astype(np.float64)
    profile = (profile[:, :-2] + profile[:, 1:-1] + profile[:, 2:]) / 3.0
    window = max(6, int(math.ceil(1.5 * edge_width_px)))
    level = np.minimum(_running_max(profile, window, -1), _running_max(profile, window, 1))
    dip = level - profile
    # The clutter of dips that are no line (JPEG's blocks, texture): their spread beside the line.
    clutter = 1.4826 * float(np.median(np.abs(dip - np.median(dip))))
    floor = max(_NOISE_SIGMAS * noise_grey / math.sqrt(3.0), _NOISE_SIGMAS * clutter)
    threshold = np.maximum(floor, _MIN_DIP_SHARE * level)
    deep = dip > threshold
    offset = np.asarray(rim.row_at(columns + 0.5), dtype=np.float64) - (top + 1.5)  # the rim in profile rows
    steep = slope if math.isfinite(slope) else 4.0
    line_px = _LINE_PX + edge_width_px
    points_d: list[float] = []
    points_depth: list[float] = []
    misses = 0
    for k in range(distance.size):
        if points_d:  # on along the line's last few points (the flank's slope from the first)
            rate = float(np.polyfit(points_d[-5:], points_depth[-5:], 1)[0]) if len(points_d) >= 2 else steep
            guess = points_depth[-1] + rate * (distance[k] - points_d[-1])
            band = 2.0 + abs(rate) * (misses + 1)
        else:  # from the foot, with the flank's slope; the grease's blurred corner above it
            rate = steep
            guess = 0.5 * rate * distance[k]
            band = 0.5 * rate * distance[k] + 3.0
        low = int(math.floor(offset[k] + guess - band))
        high = int(math.ceil(offset[k] + guess + band)) + 1
        low, high = max(low, 1), min(high, dip.shape[1] - 1)
        best = None
        if high > low:
            candidates = np.flatnonzero(deep[k, low:high]) + low
            if candidates.size:
                best = int(candidates[np.argmax(dip[k, candidates])])
        widest = line_px * math.sqrt(1.0 + rate * rate) + 2.0
        run = _run(deep[k], best) if best is not None else None
        centre = None
        if run is not None and run[1] - run[0] <= widest:
            weights = dip[k, run[0] : run[1]] - threshold[k, run[0] : run[1]]
            centre = float(np.sum(weights * np.arange(run[0], run[1])) / max(float(np.sum(weights)), 1e-9))
            # A run whose centre lies outside the band looked in is the line merging into some
            # darker band beyond it (the pipe's cut face, seen from above), not the line.
            if not low <= centre <= high:
                centre = None
        if centre is not None:
            points_d.append(float(distance[k]))
            points_depth.append(centre - offset[k])
            misses = 0
            if len(points_d) > _LEVEL_COLUMNS and points_depth[-1] - points_depth[-1 - _LEVEL_COLUMNS] < 0.5:
                break  # it levelled off: the pipe's top
        else:
            misses += 1
            if misses > _MISSES and points_d or misses > _MISSES + 3:
                break
    if len(points_d) < _MIN_POINTS:
        return None
    d, depth = np.array(points_d), np.array(points_depth)
    # Up to its first jump: a step down by more than twice the step the last points foretell
    # (+ 2 px, some 6 times a blurred line's jitter), or up by more than 2 px. Beyond it the dips
    # found are where the line crosses or merges with something else (the pipe's cut face seen
    # from above), not the line's own course.
    jumps = [k for k in range(3, d.size) if _jump(d[: k + 1], depth[: k + 1])]
    if jumps:
        d, depth = d[: jumps[0]], depth[: jumps[0]]
        if d.size < _MIN_POINTS:
            return None
    deepest = int(np.argmax(depth))
    d, depth = d[: deepest + 1], depth[: deepest + 1]
    if d.size < _MIN_POINTS or float(depth[-1] - depth[0]) < _MIN_DEPTH_PX:
        return None
    # It goes down steadily from the foot: the first point near the rim (the outline steepens
    # towards the grease's edge: up to twice the flank's slope, and the blur), never back up (beyond
    # the jitter of a blurred line's centre: the running median of 5 points is held to it).
    smooth = _running_median(depth, 5)
    back = float(np.min(smooth - np.maximum.accumulate(smooth)))
    if depth[0] > 2.0 * steep * d[0] + 3.0 + edge_width_px or back < -max(1.5, 0.3 * line_px):
        return None
    # One smooth curve (the membrane's silhouette), not a chain of separate dips (JPEG's blocks
    # make staircases): its slope from point to point changes by no more than a blurred line's
    # centre wanders (~0.3 px a point: 0.7 px/px rms, more for a wide line); where it levels
    # off on the pipe, the level end is left out.
    level = np.flatnonzero(depth < depth[-1] - 0.5)
    last = int(level[-1]) + 2 if level.size else depth.size
    dd, dp = d[:last], depth[:last]
    slopes = np.diff(dp) / np.diff(dd)
    wobble = float(np.sqrt(np.mean(np.diff(slopes) ** 2))) if slopes.size > 1 else 0.0
    if wobble > max(1.0, 0.3 * line_px):
        return None
    return Outline(d, depth)


def _jump(d: np.ndarray, depth: np.ndarray) -> bool:
    """True when the last step (px) is a jump from the steps before it (see follow_outline)."""
    step = float(depth[-1] - depth[-2])
    before = np.diff(depth[-7:-1]) / np.diff(d[-7:-1])
    foretold = float(np.median(before)) * float(d[-1] - d[-2])
    return step > 2.0 * max(foretold, 0.0) + 2.0 or step < -2.0


def _running_median(values: np.ndarray, size: int) -> np.ndarray:
    padded = np.pad(values, size // 2, mode="edge")
    return np.asarray(np.median(sliding_window_view(padded, size), axis=1))


def _running_max(values: np.ndarray, size: int, direction: int) -> np.ndarray:
    """Per row, the maximum over the `size` columns before (direction -1) or after (+1) each."""
    padded = np.pad(values, ((0, 0), (size, size)), mode="edge")
    windows = sliding_window_view(padded, size, axis=1)  # windows[:, k] covers padded[k : k + size]
    start = 0 if direction < 0 else size + 1
    return np.asarray(windows[:, start : start + values.shape[1]].max(axis=2))


def _run(mask: np.ndarray, at: int) -> tuple[int, int]:
    """The run of True in mask through index `at`: (first, last + 1)."""
    lo, hi = at, at
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    while hi < mask.size - 1 and mask[hi + 1]:
        hi += 1
    return lo, hi + 1
