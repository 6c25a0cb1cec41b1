"""Find the dome in a frame, coarsely: the dark object that stands on a straight base.

Works on a copy shrunk by a power of two (300-600 px wide), so it costs little at any
resolution:

1. light: a quadratic fit over the frame to the grey level of its brighter pixels (side
   light, vignetting, a diffuser's falloff); the frame divided by it is ~1 on any
   backdrop, whatever its texture, and 0.1-0.3 on the black grease.
2. dark mask: that ratio below `DARK_RATIO`, holes filled (the specular highlight).
   With a reference frame (the same view without the dome) the mask is instead where
   the frame got darker than the reference: the dome is the only change.
3. the dome: the connected dark region with a straight base (the rim) and a cap on it,
   wider than high; the largest such cap wins. Thin dark lines (a cut pipe top, tubing
   edges) and tall dark things (tubes, a box) are not caps.

The result (`Region`) is in full-resolution pixels and is only a guide (+- one coarse
pixel) for the sub-pixel stages that follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

DARK_RATIO = 0.45  # grease / backdrop is 0.1-0.3 (black grease, lit backdrop); shadows stay above
CHANGE_RATIO = 0.6  # with a reference: frame / reference below this is the dome
_MIN_WIDTH_FRACTION = 0.04  # a dome narrower than this share of the frame is not looked for
_MIN_ASPECT = 1.3  # footprint / height: a cap on a pipe (h <= 0.75 a) is at least 2.7
_MIN_SMALL_WIDTH_PX = 300


@dataclass(frozen=True)
class Region:
    """Where the dome is, coarsely (full-resolution px; `factor`: the coarse pixel size).

    columns_px: the dome's column centres; top_px: the top edge's row there (+- factor);
    rim_px: the dark region's base there; apex_col_px, apex_row_px: its highest point.
    touches_*: the dark region runs into that border of the frame. backdrop_grey /
    dome_grey: typical levels beside and on the dome.
    """

    factor: int
    columns_px: np.ndarray
    top_px: np.ndarray
    rim_px: np.ndarray
    apex_col_px: float
    apex_row_px: float
    touches_top: bool
    touches_left: bool
    touches_right: bool
    backdrop_grey: float
    dome_grey: float

    @property
    def height_px(self) -> float:
        """The dome's coarse height above its base, px."""
        return float(np.max(self.rim_px - self.top_px))

    @property
    def first_px(self) -> float:
        return float(self.columns_px[0])

    @property
    def last_px(self) -> float:
        return float(self.columns_px[-1])


@dataclass(frozen=True)
class Flat:
    """A long straight horizontal feature (a flat membrane or a bare pipe top), coarsely.

    row_px at column x: y0_px + slope * (x - x0_px); first_px / last_px: its extent.
    """

    x0_px: float
    y0_px: float
    slope: float
    first_px: float
    last_px: float


def coarse_factor(width_px: int) -> int:
    """The power of two that shrinks `width_px` to 300-600 px (1 for small frames)."""
    factor = 1
    while width_px // (2 * factor) >= _MIN_SMALL_WIDTH_PX:
        factor *= 2
    return factor


def shrink(gray: np.ndarray, factor: int) -> np.ndarray:
    """Return `gray` area-averaged by `factor` (a power of two), float32."""
    small = gray
    while small.shape[1] > gray.shape[1] // factor:  # 2x halvings: cv2's fast path
        small = cv2.resize(small, (small.shape[1] // 2, small.shape[0] // 2), interpolation=cv2.INTER_AREA)
    return small.astype(np.float32)


def light_field(small: np.ndarray) -> np.ndarray:
    """Fit the light on the backdrop: a quadratic in x, y through the brighter pixels.

    Pixels below the 40th percentile are left out (the dome, the pipe's dark edges,
    tubing), then pixels more than 15 % below the fit, once more.
    """
    height, width = small.shape
    step = max(1, int(math.sqrt(height * width / 6000.0)))
    y, x = np.mgrid[0:height:step, 0:width:step]
    values = small[0:height:step, 0:width:step].ravel().astype(np.float64)
    xn, yn = (x.ravel() + 0.5) / width - 0.5, (y.ravel() + 0.5) / height - 0.5
    design = np.stack([np.ones_like(xn), xn, yn, xn * xn, xn * yn, yn * yn], axis=1)
    keep = values >= np.percentile(values, 40)
    coef = np.zeros(6)
    for _ in range(2):
        if np.count_nonzero(keep) < 12:
            break
        coef = np.linalg.lstsq(design[keep], values[keep], rcond=None)[0]
        keep = values >= 0.85 * (design @ coef)
    xs = (np.arange(width, dtype=np.float32) + 0.5) / width - 0.5
    ys = (np.arange(height, dtype=np.float32) + 0.5) / height - 0.5
    c = coef.astype(np.float32)
    field = c[0] + c[1] * xs[None, :] + c[2] * ys[:, None] + c[3] * (xs * xs)[None, :]
    field = field + c[4] * ys[:, None] * xs[None, :] + c[5] * (ys * ys)[:, None]
    return np.maximum(field, 1.0)


def dark_ratio(
    small: np.ndarray, reference_small: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """Return (frame / backdrop, the backdrop's light, the ratios to try as the dome's threshold).

    Without a reference the backdrop is the fitted light field; with one, the reference
    scaled to the frame's exposure (the median ratio over the reference's brighter part).
    Several thresholds, because the dome may stand on a dark pipe: the darkest that still
    shows a cap separates them.
    """
    if reference_small is not None:
        bright = reference_small > np.percentile(reference_small, 30)
        gain = float(np.median(small[bright] / np.maximum(reference_small[bright], 1.0))) if np.any(bright) else 1.0
        light = np.maximum(reference_small * np.float32(gain), 1.0)
        return small / light, light, (CHANGE_RATIO, 0.4)
    light = light_field(small)
    return small / light, light, (DARK_RATIO, 0.3, 0.2)


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill the holes of a mask (a highlight inside the dome): what the border cannot reach."""
    outside = np.pad(~mask, 1, constant_values=True).astype(np.uint8)
    cv2.floodFill(outside, None, (0, 0), 2)
    return mask | (outside[1:-1, 1:-1] == 1)


def find_dome(
    small: np.ndarray, ratio: np.ndarray, light: np.ndarray, factor: int, thresholds: tuple[float, ...]
) -> Region | None:
    """Return the dome's coarse region (full-resolution px), or None when no dark cap is found.

    For each threshold on `ratio` (frame / backdrop), the connected dark regions are
    looked at; the cap with the largest area above its base wins.
    """
    min_width = max(6, int(_MIN_WIDTH_FRACTION * small.shape[1]))
    best: tuple[float, tuple] | None = None
    for threshold in thresholds:
        mask = _fill_holes(ratio < threshold)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        for label in range(1, count):
            x, y, w, h, _area = (int(v) for v in stats[label])
            if w < min_width or y + h >= small.shape[0]:  # a dome stands on a pipe, never on the frame's bottom
                continue
            cap = _cap(labels[y : y + h, x : x + w] == label, min_width)
            if cap is None:
                continue
            score = float(np.sum(cap[2] - cap[1]))
            if best is None or score > best[0] * 1.05:  # a lower threshold must do clearly better
                best = (score, (cap, x, y))
    if best is None:
        return None
    (columns, top, rim), x, y = best[1]
    return _region(small, light, factor, columns + x, top + y, rim + y)


def _cap(component: np.ndarray, min_width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Return (columns, top rows, base rows) of the cap in one dark component, or None.

    Per column the first dark run from the top; the base is a line through the run ends of
    the middle half of the columns (the dome's foot on the rim; the outer columns may be
    the pipe's dark edges, which run on down). The cap is the widest run of columns that
    rise at least one coarse pixel above the base.
    """
    rows, cols = component.shape
    has = component.any(axis=0)
    top = np.argmax(component, axis=0)
    row_index = np.arange(rows)[:, None]
    after = ~component & (row_index >= top[None, :])
    end = np.where(after.any(axis=0), np.argmax(after, axis=0), rows)
    index = np.flatnonzero(has)
    if index.size < min_width:
        return None
    middle = index[index.size // 4 : max(index.size // 4 + 2, 3 * index.size // 4)]
    # The base is where most middle columns' runs end; a highlight's hole ends a few early.
    near = np.abs(end[middle] - np.median(end[middle])) <= 3.0
    if np.count_nonzero(near) >= 3:
        slope, offset = np.polyfit(middle[near], end[middle][near].astype(np.float64), 1)
    else:
        slope, offset = 0.0, float(np.median(end[middle]))
    if abs(slope) > 0.1:  # the camera is level to a few degrees; a slanted base is no rim
        return None
    base = offset + slope * np.arange(cols)
    raised = has & (top < base - 1.0)
    run = _widest_run(raised, gap=2)
    if run is None:
        return None
    first, last = run
    columns = np.arange(first, last + 1)
    height = base[columns] - top[columns]
    width = columns.size
    if width < min_width or not (width >= _MIN_ASPECT * float(np.max(height))):
        return None
    tops = np.where(raised[columns], top[columns], base[columns]).astype(np.float64)
    return columns, tops, base[columns]


def _widest_run(flags: np.ndarray, gap: int) -> tuple[int, int] | None:
    """Return (first, last) index of the widest run of True, merging gaps of up to `gap`."""
    index = np.flatnonzero(flags)
    if index.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(index) > gap + 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [index.size - 1]))
    best = int(np.argmax(index[ends] - index[starts]))
    return int(index[starts[best]]), int(index[ends[best]])


def _region(
    small: np.ndarray, light: np.ndarray, factor: int, columns: np.ndarray, top: np.ndarray, rim: np.ndarray
) -> Region:
    """Scale a coarse cap to full-resolution px and attach its borders and levels."""
    height, width = small.shape
    f = float(factor)
    apex = int(np.argmin(top))
    inside = [(int(r), int(c)) for c, t, b in zip(columns, top, rim) for r in (int((t + b) / 2),) if t + 1 < b]
    dome_grey = float(np.median([small[r, c] for r, c in inside])) if inside else float(small.min())
    apex_row, apex_col = int(top[apex]), int(columns[apex])
    above = max(apex_row - 2, 0)
    backdrop_grey = float(light[above, apex_col])
    edge_height = rim - top
    return Region(
        factor=factor,
        columns_px=(columns + 0.5) * f,
        top_px=top * f,
        rim_px=rim * f,
        apex_col_px=(apex_col + 0.5) * f,
        apex_row_px=apex_row * f,
        touches_top=bool(np.min(top) <= 0),
        touches_left=bool(columns[0] <= 0 and edge_height[0] > 1.0),
        touches_right=bool(columns[-1] >= width - 1 and edge_height[-1] > 1.0),
        backdrop_grey=backdrop_grey,
        dome_grey=dome_grey,
    )


def find_flat(gray: np.ndarray, noise: float) -> Flat | None:
    """Return the longest straight, near-horizontal strong edge or thin line (a flat
    membrane, a bare pipe top), or None.

    Near full resolution (a flat membrane is 1-6 px thick): per column the row of the
    strongest vertical step or thin dark or bright line; then the line of slope within
    +-0.06 that most of them lie on; its widest run of columns must span 8 % of the frame.
    """
    factor = max(1, coarse_factor(gray.shape[1]) // 4)
    image = shrink(gray, factor)
    height, width = image.shape
    if height < 8:
        return None
    step = np.abs(image[2:] - image[:-2])  # sits at row r + 1
    line = np.abs(2.0 * image[2:-2] - image[:-4] - image[4:])  # a line 1-3 px thick at r + 2
    strength_map = step[1:-1].copy()
    np.maximum(strength_map, line, out=strength_map)
    row = np.argmax(strength_map, axis=0).astype(np.float64) + 2.0
    strength = strength_map.max(axis=0)
    strong = strength > max(12.0 * noise / factor, 25.0)
    if np.count_nonzero(strong) < 0.08 * width:
        return None
    cols = np.arange(width, dtype=np.float64)
    best: tuple[int, float, float] | None = None
    for slope in np.linspace(-0.06, 0.06, 25):
        level = row - slope * (cols - width / 2.0)
        histogram = np.bincount(np.clip(np.rint(level[strong]).astype(np.int64), 0, None))
        mode = int(np.argmax(histogram))
        run = _widest_run(strong & (np.abs(level - mode) <= 1.5), gap=3)
        if run is not None and (best is None or run[1] - run[0] > best[0]):
            best = (run[1] - run[0], float(slope), float(mode))
    if best is None or best[0] < 0.08 * width:
        return None
    _, best_slope, peak = best
    run = _widest_run(strong & (np.abs(row - best_slope * (cols - width / 2.0) - peak) <= 1.5), gap=3)
    assert run is not None
    f = float(factor)
    # Row r of the shrunk image spans full-resolution rows r f .. (r + 1) f.
    return Flat(width / 2.0 * f, (peak + 0.5) * f, best_slope, run[0] * f, (run[1] + 1) * f)
