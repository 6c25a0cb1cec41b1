"""The clamp under a clear margin: where the clear membrane's outline meets the pipe.

Where the grease stops short of the clamp, its lower edge is a ring above the clamp plane and
its flanks end above the pipe (margin.py finds the clear membrane's outline going on below
them). The clamp is where that outline ends: the membrane's silhouette meets the pipe's top,
which beside the foot is the edge between the backdrop above and the pipe (its wall, darker)
below, level along the rim. So on each side:

- the pipe's top beside the foot: per column, the strongest darkening going down near the
  outline's end, from a few px beyond it outwards (over the wall's share of the radius), must
  be one straight, level line (the clamp line's trace);
- the silhouette's lower part: per column of the outline, its upper edge (the first darkening
  going down, as the grease's top edge), between a few px and some 10 px above that line;
- the foot: where the silhouette's line u(v) meets the pipe's top, both fitted (sub-pixel:
  the outline's own end is fainter and thinner, and no better than a column).

The clamp line is the line through both sides' pipe-top points, the footprint the distance
between the feet along it. Their errors are the fits' (the feet's: the silhouette's line at
the level, and the level's error times the flank's run over rise) with floors for what the
fits do not see (the silhouette's edge located on a thin line, the pipe's top on a blurred
kink). This holds for a camera in the clamp plane: seen from above, the pipe's cut face shows
beside the foot, its far edge above the clamp line and falling outwards, and the outline goes
on into it, below that edge; from below, the pipe's near wall hides the foot. Either is a
reason (a str), and the frame stays flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dea_bench.vision.blur import shift_along_normal
from dea_bench.vision.edges import column_edges, to_gray
from dea_bench.vision.margin import Outline
from dea_bench.vision.profile import Footprint
from dea_bench.vision.rim import RimLine, fit_line

_LEVEL_MIN_PX = 8  # columns of the pipe's top beside each foot, at least
_LEVEL_SHARE = 0.07  # and up to this share of the half footprint (the wall is ~0.1 R or more)...
_LEVEL_MAX_PX = 40  # ...but no more
_LEVEL_RMS_PX = 0.5  # the pipe's top beside the foot is straight to this
_LEVEL_SLOPE = 1.0  # and level with the line through both sides to this (dv/du; ~0.5 deg from above)
_FLANK_RISE_PX = 16.0  # the silhouette's line fitted over this rise above the level
_FLANK_POINTS = 5
_LOST_COLUMNS = 4  # the outline's follower gives up after 3 columns without it (margin.py)
_BELOW_LEVEL_PX = 0.6  # the outline's end may lie this far below the pipe's top (its own jitter)
_MIDDLE_REACH_PX = 8  # the pipe's top under the dome's middle is looked for this far from the clamp line
_MIDDLE_OFF_PX = 1.0  # and must be on it to this (px)
_MIDDLE_STEP_GREY = 2.0  # with a step (grey levels) of at least this, on average
_RIM_FLOOR_PX = 0.25  # the pipe's top located on a blurred kink, each side
_FOOT_FLOOR_PX = 0.5  # the silhouette's edge on a thin, fading line, each foot (along the rim)


@dataclass(frozen=True)
class MarginClamp:
    """The clamp line and the footprint found at the clear outline's ends (rim: the clamp
    line, image px; footprint: along it). level_x_px / level_y_px: the pipe's top beside both
    feet as found (columns' centres, rows before the edge's bias), and level_step its median
    step (grey): a fixed mark a tracked frame re-measures (the grease's own lower edge rises
    with the dome)."""

    rim: RimLine
    footprint: Footprint
    level_rms_px: float
    level_x_px: np.ndarray
    level_y_px: np.ndarray
    level_step: float


def clamp_from_outlines(
    gray: np.ndarray,
    rim: RimLine,
    footprint: Footprint,
    outlines: tuple[Outline, Outline],
    edge_width_px: float,
    noise_grey: float,
    bias_px: float = 0.0,
) -> MarginClamp | str:
    """The clamp line and the footprint at the clear outlines' ends (see the module), or why not.

    rim / footprint: the grease's (the ring's line, the grease's feet along it); outlines: the
    clear membrane's outline followed from the left and the right foot (margin.follow_outline);
    edge_width_px: the top edge's 10-90 % width; noise_grey: the pixel noise; bias_px: the top
    edge's blur and tone-curve bias (blur.py), taken off these edges as off the top's.
    """
    half = 0.5 * footprint.width_px
    sides = []
    for outline, end, side in ((outlines[0], footprint.left_u_px, -1.0), (outlines[1], footprint.right_u_px, 1.0)):
        found = _side(gray, rim, outline, end, side, half, edge_width_px, noise_grey, bias_px)
        if isinstance(found, str):
            return f"{'left' if side < 0 else 'right'}: {found}"
        sides.append(found)
    (lx, ly, *_), (rx, ry, *_) = sides
    clamp = fit_line(np.concatenate((lx, rx)), np.concatenate((ly, ry)))
    if clamp is None:
        return "the pipe's top beside the feet is not one line"
    # Each side's level lies on the line through both (seen from above it falls outwards).
    rms = 0.0
    for x, y, *_ in sides:
        residual = y - np.asarray(clamp.row_at(x), dtype=np.float64)
        rms = max(rms, float(np.sqrt(np.mean(residual**2))))
        own = np.polyfit(x - x.mean(), residual, 1)
        if abs(float(own[0])) > _LEVEL_SLOPE or abs(float(own[1])) > _LEVEL_RMS_PX:
            return (
                f"the pipe's top beside the feet is not one level line (a side off by {own[1]:+.2f} px, sloping"
                f" {own[0]:+.3f}): the camera out of the clamp plane"
            )
    line_std = math.hypot(clamp.y0_std_px, _RIM_FLOOR_PX / math.sqrt(2.0))
    clamp = RimLine(clamp.x0_px, clamp.y0_px, clamp.slope, line_std, clamp.slope_std, clamp.count)
    # The feet: each side's silhouette line (rim coordinates of the grease's rim) meets the clamp line.
    feet, feet_std = [], []
    for _, _, flank_u, flank_v, line_width, _ in sides:
        foot = _meet(clamp, rim, flank_u, flank_v, line_width)
        if foot is None:
            return "the clear outline does not meet the pipe's top"
        feet.append(foot[0])
        feet_std.append(foot[1])
    # Along the clamp line: its u of each foot (x0 of the clamp line as the origin).
    u_left, u_right = (float(clamp.to_rim(np.array(x), np.array(y))[0]) for x, y in feet)
    if not (u_right > u_left):
        return "the feet found cross"
    width_std = math.hypot(*feet_std)
    level_x = np.concatenate((lx, rx))
    level_y = np.concatenate((ly, ry)) - bias_px
    level_step = float(np.median(np.concatenate([side[5] for side in sides])))
    return MarginClamp(clamp, Footprint(u_left, u_right, width_std), rms, level_x, level_y, level_step)


def in_clamp_plane(gray: np.ndarray, clamp: MarginClamp, ring: RimLine, noise_grey: float, dark_grey: float) -> str:
    """Why the camera is not in the clamp plane, or "" when the pipe's top shows on the clamp
    line under the dome's middle too (ring: the grease's lower edge, the line found first;
    dark_grey: a level as dark as the grease, about).

    Seen in the clamp plane the pipe's top is one straight line across the whole view: under the
    dome (seen through the clear membrane between the grease's ring and the clamp, a step of
    either shade: the membrane's view of the backdrop above, the pipe's below) as beside the
    feet. From above, the clamp ellipse's near arc lies R sin e below the clamp line at the axis;
    from below, the near wall's top bows above it: either way the strongest step under the
    middle is not on the line through the pipe's top beside the feet; and from below, through a
    transparent pipe, the grease's underside shows under that line as a band as dark as the grease.
    """
    rim, footprint = clamp.rim, clamp.footprint
    u = footprint.centre_u_px + 0.3 * footprint.width_px * np.linspace(-1.0, 1.0, 121)
    x, y = rim.from_rim_many(u, np.zeros_like(u))
    columns = np.floor(x).astype(np.int64)
    # From the clamp line down, and up to a few px under the grease's lower edge.
    _, ring_v = ring.to_rim(x, y)
    up = int(min(_MIDDLE_REACH_PX, max(float(np.min(-np.asarray(ring_v))) - 3.0, 2.0)))
    reach = _MIDDLE_REACH_PX
    line_rows = np.asarray(rim.row_at(columns + 0.5), dtype=np.float64)
    rows = np.floor(line_rows).astype(np.int64)
    if rows.min() - up < 0 or rows.max() + reach + 1 >= gray.shape[0] or columns.min() < 0:
        return "the pipe's top under the dome is out of the frame"
    if columns.max() >= gray.shape[1]:
        return "the pipe's top under the dome is out of the frame"
    offsets = np.arange(-up, reach + 1)
    profile = to_gray(gray)[rows[:, None] + offsets[None, :], columns[:, None]].astype(np.float64)
    # Aligned on the line (each column's own sub-pixel offset taken off), then averaged.
    shift = line_rows - (rows + 0.5)
    grid = np.arange(-up + 1.0, reach - 0.75, 0.25)
    mean = np.mean([np.interp(grid, offsets - shift[k], profile[k]) for k in range(columns.size)], axis=0)
    gradient = np.gradient(mean, grid)
    # The steepest 2 px, then the centroid of the step's slope around them (a blurred step's ramp
    # is flat on top: its steepest sample wanders along it with the noise).
    smooth = np.convolve(gradient, np.ones(9) / 9.0, mode="same")
    peak = int(np.argmax(np.abs(smooth)))
    sign = 1.0 if smooth[peak] > 0 else -1.0
    near = np.abs(grid - grid[peak]) <= 2.5
    weight = np.maximum(sign * gradient[near], 0.0)
    centre = float(np.sum(weight * grid[near]) / max(float(np.sum(weight)), 1e-9))
    above, below = mean[grid <= centre - 1.5], mean[grid >= centre + 1.5]
    size = abs(float(above.mean() - below.mean())) if above.size and below.size else 0.0
    needed = max(_MIDDLE_STEP_GREY, 5.0 * noise_grey / math.sqrt(columns.size))
    under = float(np.mean(mean[grid >= 2.0]))
    if under <= dark_grey:
        return (
            f"under the clamp line found the dome's middle shows a band as dark as the grease (grey {under:.0f}):"
            " the grease's underside through the pipe, seen from below"
        )
    if size >= needed and abs(centre) <= _MIDDLE_OFF_PX:
        return ""
    return (
        f"under the dome's middle the pipe's top is not on the clamp line found (the strongest step there,"
        f" {size:.1f} grey, is {centre:+.1f} px off it): the camera out of the clamp plane"
    )


def _side(
    gray: np.ndarray,
    rim: RimLine,
    outline: Outline,
    end_u: float,
    side: float,
    half: float,
    edge_width_px: float,
    noise_grey: float,
    bias_px: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray] | str:
    """One side: the pipe's top beside the outline's end (image x, y) and the silhouette's lower
    part (u, v in the grease rim's coordinates), or why not."""
    d, depth = outline.distance_px, outline.depth_px
    # A stray dip at the end (a jump well beyond the line's steps) is not the line's end.
    steps = np.diff(depth)
    typical = float(np.median(np.abs(steps))) if steps.size else 0.0
    while d.size > _FLANK_POINTS and depth[-1] - depth[-2] > max(3.0, 3.0 * typical) * (d[-1] - d[-2]):
        d, depth = d[:-1], depth[:-1]
    # Nor is a point found again after the line was lost for a column or more (the follower's
    # last dips where the line meets the pipe are the pipe's darkening edge as much as the line).
    while d.size > _FLANK_POINTS and d[-1] - d[-2] > 1.5:
        d, depth = d[:-1], depth[:-1]
    width = gray.shape[1]
    search = int(math.ceil(edge_width_px)) + 4
    # The pipe's top: from beyond the outline's end (its kink's blur) outwards.
    length = int(min(max(_LEVEL_SHARE * half, _LEVEL_MIN_PX), _LEVEL_MAX_PX))
    start = float(d[-1]) + 2.0 + edge_width_px
    level_d = start + np.arange(length, dtype=np.float64)
    # The follower loses a steep line a few columns before its end (_LOST_COLUMNS): the pipe's
    # top lies up to that run times the line's slope below the last point found.
    rate = min(abs(float(np.polyfit(d[-5:], depth[-5:], 1)[0])), 4.0)
    gap = 0.5 * rate * _LOST_COLUMNS
    search += int(math.ceil(gap))
    guess = float(depth[-1]) + gap
    x, y = rim.from_rim_many(end_u + side * level_d, -np.full(level_d.size, guess))
    columns = np.floor(x).astype(np.int64)
    inside = (columns >= 0) & (columns < width)
    if np.count_nonzero(inside) < _LEVEL_MIN_PX:
        return "the pipe's top beside the foot is out of the frame"
    columns, y = columns[inside], y[inside]
    row, strength, whole = column_edges(gray, columns, y, search, darker_below=True)
    good = whole & (strength > max(6.0 * noise_grey, 8.0))
    if np.count_nonzero(good) < max(_LEVEL_MIN_PX, int(0.7 * columns.size)):
        return "no pipe top beside the foot (no darkening edge below the outline's end)"
    lx, ly, steps = columns[good] + 0.5, row[good] + bias_px, strength[good]
    line = np.polyfit(lx - lx.mean(), ly, 1)
    residual = ly - np.polyval(line, lx - lx.mean())
    keep = np.abs(residual) <= max(3.0 * 1.4826 * float(np.median(np.abs(residual))), 0.3)
    lx, ly, steps = lx[keep], ly[keep], steps[keep]
    if lx.size < _LEVEL_MIN_PX or float(np.sqrt(np.mean(residual[keep] ** 2))) > _LEVEL_RMS_PX:
        return "the pipe's top beside the foot is not a straight edge"
    # The level in the grease rim's coordinates, at the outline's end.
    _, lv = rim.to_rim(lx, ly)
    level_depth = -float(np.median(lv))
    # Below it on two columns at least: its last dip, where it meets the pipe's darkening edge,
    # is pulled down into that edge.
    below = float(depth[-2]) - level_depth
    if below > _BELOW_LEVEL_PX + 0.5 * edge_width_px:
        return (
            f"the clear outline goes on {below:.1f} px below the pipe's top beside it"
            " (the pipe's cut face seen from above)"
        )
    if level_depth - float(depth[-1]) > 3.0 + 2.0 * edge_width_px + 2.0 * gap:
        return f"the clear outline ends {level_depth - float(depth[-1]):.1f} px above the pipe's top: too faint"
    # The membrane's outline near the pipe: the line's centre (the follower's), per column.
    low = 1.0 + edge_width_px  # above the kink's blur
    chosen = (depth <= level_depth - low) & (depth >= level_depth - low - _FLANK_RISE_PX)
    if np.count_nonzero(chosen) < _FLANK_POINTS:
        return "the clear outline is too short near the pipe"
    fu = end_u + side * d[chosen]
    fx, fy = rim.from_rim_many(fu, -depth[chosen])
    spread = _line_width(gray, np.floor(fx).astype(np.int64), fy, search)
    if spread is None:
        return "the clear outline is too faint near the pipe"
    fy = shift_along_normal(fx, fy, bias_px)
    su, sv = rim.to_rim(fx, fy)
    return lx, ly, np.asarray(su, dtype=np.float64), np.asarray(sv, dtype=np.float64), spread, steps


def _line_width(gray: np.ndarray, columns: np.ndarray, rows: np.ndarray, reach: int) -> float | None:
    """The outline's median full width at half its dip down the columns (px), or None when the
    profiles do not show one dip."""
    height = gray.shape[0]
    first = np.floor(rows).astype(np.int64) - reach
    if first.min() < 0 or first.max() + 2 * reach + 1 >= height or columns.min() < 0 or columns.max() >= gray.shape[1]:
        return None
    take = first[:, None] + np.arange(2 * reach + 1)[None, :]
    profile = to_gray(gray)[take, columns[:, None]].astype(np.float64)
    above = np.median(profile[:, :3], axis=1)
    below = np.median(profile[:, -3:], axis=1)
    lowest = np.argmin(profile, axis=1)
    widths = []
    for k in range(profile.shape[0]):
        p, m = profile[k], int(lowest[k])
        if not (0 < m < p.size - 1):
            continue
        crossings = []
        for level, run in ((0.5 * (above[k] + p[m]), range(m, 0, -1)), (0.5 * (below[k] + p[m]), range(m, p.size - 1))):
            step = -1 if run.step < 0 else 1
            for j in run:
                if p[j + step] >= level:  # between j and j + step
                    crossings.append(j + step * (level - p[j]) / max(p[j + step] - p[j], 1e-9))
                    break
        if len(crossings) == 2:
            widths.append(crossings[1] - crossings[0])
    if len(widths) < _FLANK_POINTS:
        return None
    return float(np.median(widths))


def _meet(
    clamp: RimLine, rim: RimLine, flank_u: np.ndarray, flank_v: np.ndarray, line_width_px: float
) -> tuple[tuple[float, float], float] | None:
    """Where the membrane's silhouette meets the clamp line: the image point and its standard
    error along the rim (px). flank_u, flank_v: the outline's centre near the pipe (in `rim`
    coordinates); line_width_px: its width (full, at half its dip, down the columns).

    The silhouette is the line's upper side, half the line's own width above its centre: which
    lies between 0 (a line thinner than the blur) and half the width seen (a line wider than
    it); the middle is taken, the range (uniform) is in the error."""
    x, y = rim.from_rim_many(flank_u, flank_v)
    # In the clamp line's coordinates: the flank's u(v) line, evaluated at v = 0.
    u, v = clamp.to_rim(x, y)
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    if float(np.ptp(v)) < 2.0:
        return None
    # u(v) near the foot: a parabola (a cap's flank steepens towards the clamp), a line when short.
    design = np.vander(v, 3 if u.size >= 10 else 2, increasing=True)
    coef, *_ = np.linalg.lstsq(design, u, rcond=None)
    residual = u - design @ coef
    sigma = math.sqrt(float(residual @ residual) / max(u.size - 2, 1))
    covariance = np.linalg.inv(design.T @ design) * sigma**2
    # The clamp line's own error moves the foot by its run over rise (du/dv).
    run = abs(float(coef[1]))  # |du/dv| at the foot
    outward = 1.0 if float(coef[1]) < 0 else -1.0  # u grows going down on the right flank (v < 0 below)
    half_width = 0.25 * line_width_px
    offset_std = half_width / math.sqrt(3.0) * run
    std = math.sqrt(float(covariance[0, 0]) + (run * clamp.y0_std_px) ** 2 + offset_std**2 + _FOOT_FLOOR_PX**2)
    foot_u = float(coef[0]) + outward * half_width * run
    fx, fy = clamp.from_rim(foot_u, 0.0)
    return (fx, fy), std
