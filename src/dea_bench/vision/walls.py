"""The pipe's straight walls: a lens that bends straight lines is seen in the frame itself.

Perspective keeps straight lines straight, and the pipe's outer silhouette below the clamp
(its two walls, the tangents of a cylinder) is straight in 3-D: in a frame from a lens
without distortion (or corrected for the bench's lens), each wall is a straight line. A
lens's radial distortion bends it, by k1 x L^2 / (4 r^2) over L rows at x from the principal
point (r the normalisation radius): a wall 400 px off the centre over 300 rows bows ~0.7 px
at k1 = 0.05, where the same lens moves the apex (against the footprint's scale) by a few px.
So each wall is followed down from the clamp line (its edge per row, to a fraction of a pixel),
fitted by a parabola, and its bow (sagitta) compared with the fit's own error. A radial lens
bends both walls the same way about the frame's centre (barrel: away from it; pincushion:
towards it): both walls bowing so, by more than 3 standard errors, the larger by more than
0.5 px and 5 of its standard errors, say the lens distorts (a wall bowing alone, or the two
opposite ways, is something else: a tube against it, light falling off). With the pipe
off-centre one wall may be beyond the frame's edge: the one in it is then asked alone
(`one_wall_bend`), only for a footprint already lopsided (what a lens off-centre does to the
dome: lens_estimate.py then asks the corrected dome's symmetry as the second witness).

The walls also say whether the view moved: they stand still whatever the dome does, so a
tracked frame re-measures them on a few rows under the clamp (`wall_marks`, `wall_span`): a
camera knocked or refocused about the rim, which leaves the dome's foot where it was, moves
them apart or together, and the frame is then measured from scratch (track.py), its footprint
(the scale) with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from dea_bench.vision.edges import find_row_edges, to_gray
from dea_bench.vision.perspective import outer_half_width, outer_step
from dea_bench.vision.rim import RimLine

MIN_BOW_PX = 0.5  # a bow below this is no lens's worth noting (edge jitter, light falloff)
_SIGMAS = 5.0
_MIN_ROWS = 60
SEARCH_PX = 6  # each row's edge within this of where the rows above put it (px)
_BLOCK = 80


@dataclass(frozen=True)
class Bend:
    """The walls' bows (px, sagitta over their rows; > 0 away from the frame's centre column)
    and standard errors, the larger first; points_px: each wall's edge points kept (x, y in
    the searched region's continuous pixels; left wall first), for lens_estimate.py."""

    bow_px: float
    bow_std_px: float
    rows_px: int
    other_bow_px: float
    other_bow_std_px: float
    points_px: tuple[tuple[np.ndarray, np.ndarray], ...] = field(default=(), compare=False, repr=False)
    start_row_px: float = math.nan  # the first row searched (its centre), px

    @property
    def distorted(self) -> bool:
        """True when both walls bend as a radial lens bends them (see the module); with one wall
        seen (`one_wall_bend`), when it bends by as much."""
        if len(self.points_px) == 1:
            return abs(self.bow_px) > max(MIN_BOW_PX, _SIGMAS * self.bow_std_px)
        alike = self.bow_px * self.other_bow_px > 0 and abs(self.other_bow_px) > 3.0 * self.other_bow_std_px
        return alike and abs(self.bow_px) > max(MIN_BOW_PX, _SIGMAS * self.bow_std_px)


def _follow(
    gray: np.ndarray, rows: np.ndarray, guess: np.ndarray, dark_on_right: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The wall's edge per row, followed down in blocks of _BLOCK rows, each searched around the
    line through the last found edges (a bending wall drifts off the straight guess)."""
    x_edge = np.zeros(rows.size)
    ok = np.zeros(rows.size, dtype=bool)
    correction = np.zeros(2)  # (slope, offset) of the found edges against the straight guess
    for start in range(0, rows.size, _BLOCK):
        block = slice(start, min(start + _BLOCK, rows.size))
        expected = guess[block] + np.polyval(correction, rows[block])
        found, good = find_row_edges(gray, rows[block], expected, dark_on_right=dark_on_right, half_px=SEARCH_PX)
        good &= np.abs(found - expected) < SEARCH_PX - 1
        x_edge[block], ok[block] = found, good
        seen = np.flatnonzero(ok[: block.stop])[-2 * _BLOCK :]
        if seen.size >= 8:
            correction = np.polyfit(rows[seen], x_edge[seen] - guess[seen], 1)
    return x_edge, ok


def wall_bend(gray: np.ndarray, rim: RimLine, centre_x: float, half_px: float, frame_centre_x: float) -> Bend | None:
    """How the pipe's walls bow below the rim (None: they do not show on both sides well enough).

    rim: the clamp line; centre_x, half_px: the dome's footprint (its axis and half width);
    frame_centre_x: the frame's centre column (where a lens's distortion centres, near enough)."""
    start = float(rim.row_at(centre_x)) + 3.0
    outer = outer_half_width(gray, centre_x, start, rim.slope, half_px)
    if outer is None:
        return None
    centre_x = outer[2]  # the pipe's axis, between its walls
    rows = _wall_rows(gray, start, half_px)
    if rows is None:
        return None
    bows = []
    points = []
    for side in (-1.0, 1.0):
        # The straight wall: perpendicular to the rim, outer[0] from the axis at the clamp line.
        x0 = centre_x + side * outer[0] / math.sqrt(1.0 + rim.slope**2)
        wall = _wall(gray, rim, rows, x0, side, frame_centre_x)
        if wall is None:
            return None
        bows.append(wall[:3])
        points.append(wall[3])
    first, second = sorted(bows, key=lambda item: abs(item[0]), reverse=True)
    return Bend(first[0], first[1], first[2], second[0], second[1], (points[0], points[1]), float(rows[0]) + 0.5)


def one_wall_bend(
    gray: np.ndarray, rim: RimLine, centre_x: float, half_px: float, frame_centre_x: float
) -> Bend | None:
    """The bow of the one wall the frame shows, where the other may lie beyond the frame's edge
    (as `wall_bend`; None when both could show, or the one does not). The other wall's bow is
    reported as 0 +- inf: `Bend.distorted` then asks the one wall alone for 5 standard errors and
    MIN_BOW_PX (lens_estimate.py asks the dome's symmetry, corrected, for the second witness)."""
    start = float(rim.row_at(centre_x)) + 3.0
    width = gray.shape[1]
    rooms = {-1.0: centre_x - 3.0, 1.0: width - 4.0 - centre_x}
    # The outer wall lies 1.1-1.35 radii out (1.5-3 mm walls on 9-16 mm pipes) and the search
    # goes to 1.7 half widths: a side with less room than that may hide its wall beyond the edge.
    short = [side for side, room in rooms.items() if room < 1.7 * half_px]
    if len(short) != 1:
        return None
    if outer_step(gray, centre_x, start, rim.slope, half_px, short[0], rooms[short[0]]) is not None:
        return None  # a step on that side too: both walls may show (wall_bend did not take them)
    side = -short[0]
    found = outer_step(gray, centre_x, start, rim.slope, half_px, side, rooms[side])
    rows = _wall_rows(gray, start, half_px)
    if found is None or rows is None:
        return None
    x0 = centre_x + side * found / math.sqrt(1.0 + rim.slope**2)
    wall = _wall(gray, rim, rows, x0, side, frame_centre_x)
    if wall is None:
        return None
    bow, bow_std, count, points = wall
    return Bend(bow, bow_std, count, 0.0, math.inf, (points,), float(rows[0]) + 0.5)


def _wall_rows(gray: np.ndarray, start: float, half_px: float) -> np.ndarray | None:
    """The rows a wall is followed on: from 2 px under `start` down 4 half widths (or the frame)."""
    rows = np.arange(int(math.ceil(start)) + 2, min(gray.shape[0] - 2, int(start + 4.0 * half_px)))
    return rows if rows.size >= _MIN_ROWS else None


def _wall(
    gray: np.ndarray, rim: RimLine, rows: np.ndarray, x0: float, side: float, frame_centre_x: float
) -> tuple[float, float, int, tuple[np.ndarray, np.ndarray]] | None:
    """One wall (side -1: left, +1: right; x0: its column at the clamp line) followed down `rows`:
    its bow and standard error (px, > 0 away from the frame's centre), the rows kept, its points."""
    guess = x0 - rim.slope * (rows + 0.5 - float(rim.row_at(x0)))
    # The wall darker or lighter than what is beside it: the step's sign from a few rows.
    middle = rows[rows.size // 4 : rows.size // 4 + 20]
    columns = np.rint(guess[rows.size // 4 : rows.size // 4 + 20]).astype(np.int64)
    inner = gray[middle, np.clip(columns - int(side) * 4, 0, gray.shape[1] - 1)].astype(np.float64)
    beyond = gray[middle, np.clip(columns + int(side) * 4, 0, gray.shape[1] - 1)].astype(np.float64)
    dark_inside = float(np.mean(inner)) < float(np.mean(beyond))
    dark_on_right = dark_inside if side < 0 else not dark_inside
    x_edge, ok = _follow(gray, rows, guess, dark_on_right)
    if np.count_nonzero(ok) < _MIN_ROWS:
        return None
    y, x = rows[ok] + 0.5, x_edge[ok]
    keep = np.ones(y.size, dtype=bool)
    for _ in range(3):  # a few rows caught by something else are left out
        t = (y - y[keep].mean()) / max(float(np.ptp(y[keep])), 1.0)
        coef, cov = np.polyfit(t[keep], x[keep], 2, cov=True)
        residual = x - np.polyval(coef, t)
        spread = 1.4826 * float(np.median(np.abs(residual[keep])))
        new = np.abs(residual) <= max(3.0 * spread, 0.3)
        if np.array_equal(new, keep) or np.count_nonzero(new) < _MIN_ROWS:
            break
        keep = new
    # x = c2 t^2 + c1 t + c0 over t in [-1/2, 1/2]: its middle is c2 / 4 inside the chord.
    away = 1.0 if x0 >= frame_centre_x else -1.0
    bow = -away * float(coef[0]) / 4.0  # > 0: the middle lies away from the frame's centre
    bow_std = math.sqrt(max(float(cov[0, 0]), 0.0)) / 4.0
    return bow, bow_std, int(np.count_nonzero(keep)), (x[keep], y[keep])


_MARK_ROWS = 8  # rows of each wall a tracked frame re-measures (two 17-px row searches each)


@dataclass(frozen=True)
class WallMarks:
    """Where the pipe's two walls were found just under the clamp line (the searched region's
    pixels): the rows, each wall's expected column per row (left, right), which side of each
    edge is dark, and the walls' distance along those rows (px)."""

    rows_px: np.ndarray
    guess_px: tuple[np.ndarray, np.ndarray]
    dark_on_right: tuple[bool, bool]
    span_px: float


def wall_marks(gray: np.ndarray, rim: RimLine, centre_x: float, half_px: float) -> WallMarks | None:
    """The walls' marks for tracking (None: they do not show on both sides). rim: the clamp
    line; centre_x, half_px: the dome's footprint (its axis and half width), px."""
    start = float(rim.row_at(centre_x)) + 3.0
    outer = outer_half_width(gray, centre_x, start, rim.slope, half_px)
    if outer is None:
        return None
    rows = np.arange(int(math.ceil(start)) + 2, int(math.ceil(start)) + 2 + _MARK_ROWS)
    if rows[-1] >= gray.shape[0] - 2:
        return None
    guesses, darks = [], []
    for side in (-1.0, 1.0):  # as wall_bend finds each wall
        x0 = outer[2] + side * outer[0] / math.sqrt(1.0 + rim.slope**2)
        guess = x0 - rim.slope * (rows + 0.5 - float(rim.row_at(x0)))
        columns = np.rint(guess).astype(np.int64)
        inner = gray[rows, np.clip(columns - int(side) * 4, 0, gray.shape[1] - 1)].astype(np.float64)
        beyond = gray[rows, np.clip(columns + int(side) * 4, 0, gray.shape[1] - 1)].astype(np.float64)
        dark_inside = float(np.mean(inner)) < float(np.mean(beyond))
        guesses.append(guess)
        darks.append(dark_inside if side < 0 else not dark_inside)
    marks = WallMarks(rows, (guesses[0], guesses[1]), (darks[0], darks[1]), math.nan)
    span = wall_span(gray, marks)
    return None if span is None else replace(marks, span_px=span)


def wall_span(image: np.ndarray, marks: WallMarks) -> float | None:
    """The walls' distance (px) along the marks' rows in `image` (gray or BGR: only the strips
    searched are converted): the guesses' distance plus each wall's median offset from its
    guess; None when either wall is not found within SEARCH_PX on most rows (moved that far,
    or hidden)."""
    rows = marks.rows_px
    r0, r1 = int(rows.min()), int(rows.max()) + 1
    if r0 < 0 or r1 > image.shape[0]:
        return None
    offsets = []
    for guess, dark in zip(marks.guess_px, marks.dark_on_right, strict=True):
        c0 = max(0, int(np.rint(guess).min()) - SEARCH_PX - 2)
        c1 = min(image.shape[1], int(np.rint(guess).max()) + SEARCH_PX + 3)
        if c1 - c0 < 2 * SEARCH_PX + 1:
            return None
        strip = image[r0:r1, c0:c1]
        if strip.ndim != 2:
            strip = to_gray(strip)
        found, ok = find_row_edges(strip, rows - r0, guess - c0, dark_on_right=dark, half_px=SEARCH_PX)
        ok &= np.abs(found + c0 - guess) < SEARCH_PX - 1
        if np.count_nonzero(ok) <= rows.size // 2:
            return None
        offsets.append(float(np.median(found[ok] + c0 - guess[ok])))
    return float(np.mean(marks.guess_px[1] - marks.guess_px[0])) + offsets[1] - offsets[0]
