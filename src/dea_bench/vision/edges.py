"""Sub-pixel edges: in a band of rows around a guess, per column (or of columns, per row).

For an anti-aliased or blurred step the centroid of the intensity derivative is exactly
the edge (the derivative of the coverage integrates to the step and is centred on it),
so no model of the blur is needed. A sloping background (lighting, texture) adds a
constant to every derivative and pulls the centroid towards the window's middle: the
slope seen at both ends of the band is taken off first.

Coordinates are continuous: pixel row j spans [j, j + 1), so a step between rows j and
j + 1 sits at y = j + 1.
"""

from __future__ import annotations

import cv2
import numpy as np

WINDOW_HALF_PX = 4  # centroid window around the chosen step, px
SMOOTH_COLUMNS = 5  # columns averaged before the per-column centroid...
MAX_SMOOTH_SLOPE = 0.4  # ...where the edge is flatter than this (rows per column)
_OFFSETS = np.arange(-WINDOW_HALF_PX, WINDOW_HALF_PX + 1)
_NEAR = np.arange(-2, 3)


def to_gray(image: np.ndarray) -> np.ndarray:
    """Return `image` as a 2-D uint8 (or float) grayscale array; BGR and BGRA are converted."""
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 3 and array.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if array.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        array = cv2.cvtColor(np.ascontiguousarray(array), code)
    if array.ndim != 2:
        raise ValueError(f"image of shape {array.shape} is neither grayscale nor BGR")
    if array.dtype != np.uint8:
        array = np.clip(np.nan_to_num(array.astype(np.float32)), 0.0, 255.0)
    return np.ascontiguousarray(array)


def noise_std(gray: np.ndarray) -> float:
    """Estimate the pixel noise (grey levels) from row-to-row differences of sampled rows."""
    rows = gray[:: max(1, gray.shape[0] // 32)].astype(np.int16)
    diffs = np.abs(np.diff(rows, axis=1))[:, ::3].ravel()  # ~13k samples: enough, and fast
    # Most differences are in flat areas; the median ignores the few edges.
    return float(np.median(diffs)) * 1.4826 / np.sqrt(2.0)


def column_edges(
    image: np.ndarray,
    x_px: np.ndarray,
    y_guess_px: np.ndarray,
    half_px: int,
    *,
    darker_below: bool,
    threshold: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return per column x_px (int) the edge row (px), its step (grey levels) and whether it is whole.

    The band is y_guess_px +- half_px. darker_below: find a fall going down (the dome's
    top), else a rise (the dome's foot on the rim). threshold: take the first step going
    down that reaches it (the first darkening under the backdrop, not a highlight's lower
    side), else the strongest. Where the edge is flat, 5 neighbouring columns are
    averaged first (sqrt 5 less noise; the bias, curvature x 2 px^2, is < 0.01 px at a
    dome's top). `image` may be BGR: only the strip the band needs is converted.
    """
    height, width = image.shape[:2]
    span = 2 * half_px + 1
    if x_px.size == 0 or height < span:
        empty = np.zeros(0)
        return empty, empty, np.zeros(0, dtype=bool)
    # ufuncs rather than np.clip: this runs twice on every tracked frame (call overhead).
    top = np.minimum(np.maximum(np.rint(y_guess_px).astype(np.int64) - half_px, 0), height - span)
    r0, r1 = int(top.min()), int(top.max()) + span
    c0, c1 = max(int(x_px.min()) - SMOOTH_COLUMNS, 0), min(int(x_px.max()) + SMOOTH_COLUMNS + 1, width)
    strip = image[r0:r1, c0:c1]
    if strip.ndim != 2 or strip.dtype != np.uint8:
        strip = to_gray(strip)
    smooth = cv2.boxFilter(strip, cv2.CV_32F, (SMOOTH_COLUMNS, 1), borderType=cv2.BORDER_REPLICATE)
    rows = top[:, None] - r0 + np.arange(span)[None, :]
    cols = (x_px - c0)[:, None]
    band = smooth[rows, cols]
    slope = np.abs(np.diff(y_guess_px)) if y_guess_px.size > 1 else np.zeros(0)
    steep = np.zeros(y_guess_px.size, dtype=bool)
    steep[1:] |= slope > MAX_SMOOTH_SLOPE
    steep[:-1] |= slope > MAX_SMOOTH_SLOPE
    if steep.any():  # on a steep flank the average would smear the step over the window
        band[steep] = strip[rows[steep], cols[steep]]
    step = band[:, :-1] - band[:, 1:]  # step[k] sits at y = top + k + 1
    if not darker_below:
        step = -step
    position, strength, whole = step_centroid(step, threshold)
    return top + position + 1.0, strength, whole


def step_centroid(step: np.ndarray, threshold: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return per line of `step` (n, m) the centroid index of its chosen positive step, the
    step height (sum of the window) and whether the window fitted in the line.

    threshold None: the strongest step; else the first where three neighbours sum to it.
    """
    n, m = step.shape
    lines = np.arange(n)[:, None]
    peak = np.argmax(step, axis=1)
    if threshold is not None and m >= 3:
        local = step[:, :-2] + step[:, 1:-1] + step[:, 2:]
        reached = local >= threshold
        first = np.argmax(reached, axis=1) + 1
        near = np.minimum(np.maximum(first[:, None] + _NEAR[None, :], 0), m - 1)
        refined = near[lines[:, 0], np.argmax(step[lines, near], axis=1)]
        peak = np.where(reached.any(axis=1), refined, peak)
    window = np.minimum(np.maximum(peak[:, None] + _OFFSETS[None, :], 0), m - 1)
    # Take off the background slope seen at both ends of the line, only where both ends
    # agree on its sign (else one end is another edge).
    first_end, last_end = _median3(step[:, :3]), _median3(step[:, -3:])
    agree = first_end * last_end > 0
    baseline = np.where(agree, np.sign(first_end) * np.minimum(np.abs(first_end), np.abs(last_end)), 0.0)
    weights = np.maximum(step[lines, window] - baseline[:, None], 0.0)
    strength = weights.sum(axis=1)
    position = (weights * window).sum(axis=1) / np.where(strength > 0, strength, 1.0)
    whole = (peak >= WINDOW_HALF_PX) & (peak < m - WINDOW_HALF_PX)
    return position, strength, whole


def _median3(values: np.ndarray) -> np.ndarray:
    """Median of the 3 columns of `values` (n, 3), without a sort."""
    return values.sum(axis=1) - values.max(axis=1) - values.min(axis=1)


def find_row_edges(
    gray: np.ndarray, rows: np.ndarray, x_guess: np.ndarray, dark_on_right: bool, half_px: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Return (edge column px, valid) in each image row of `rows`, near `x_guess` (px).

    For the dome's steep flanks, where a column crosses the edge over many rows but a row
    crosses it within a pixel or two. dark_on_right: the left flank (background, then
    dome, going right); False for the right flank.
    """
    height, width = gray.shape
    span = 2 * half_px + 1
    left = np.clip(np.rint(x_guess).astype(np.int64) - half_px, 0, width - span)
    cols = left[:, None] + np.arange(span)[None, :]
    band = gray[np.clip(rows, 0, height - 1)[:, None], cols].astype(np.float32)
    step = band[:, :-1] - band[:, 1:]  # > 0 where it gets darker going right; at x = left + k + 1
    position, strength, whole = step_centroid(step if dark_on_right else -step)
    inside = (rows >= 0) & (rows < height)
    typical = float(np.median(strength)) if strength.size else 0.0
    valid = whole & inside & (strength > 0.5 * typical)
    return left + position + 1.0, valid
