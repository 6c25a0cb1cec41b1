"""The edge's bias from blur and the camera's tone curve, measured on the frame itself.

The top edge and the foot are located by the centroid of the intensity step (edges.py),
exact for a blurred step in linear light. A camera's tone curve (grey = linear^(1/gamma),
gamma ~2.2 for sRGB) makes the step's derivative lopsided, heavier on the dark side, and a
wide defocus disk spills past the centroid's window: both pull the edge into the dark.
For any symmetric blur (Gaussian, defocus disk) of a straight step, the step in linear light
is antisymmetric about its half level, so:

1. the edge's mean profile across it (the columns near the apex, aligned on the edges
   found, sampled at 1/4 px) is linearised with the gamma that makes it most antisymmetric
   (1 to 2.6; a linear camera gives 1);
2. the true edge is where the linearised profile crosses half way between its two levels;
3. its offset from the edges found is the bias, taken off every edge point (along the edge's
   normal).
"""

from __future__ import annotations

import math

import numpy as np

_REACH_PX = 14  # the profile is sampled this far either side of the edge
_STEP = 0.25
_GAMMAS = np.linspace(1.0, 2.6, 33)
_MIN_COLUMNS = 12


def edge_bias(
    gray: np.ndarray, x_px: np.ndarray, y_px: np.ndarray, *, darker_below: bool, gamma: float | None = None
) -> tuple[float, float]:
    """(bias px, gamma): see `edge_profile`."""
    bias, used, _ = edge_profile(gray, x_px, y_px, darker_below=darker_below, gamma=gamma)
    return bias, used


def edge_profile(
    gray: np.ndarray, x_px: np.ndarray, y_px: np.ndarray, *, darker_below: bool, gamma: float | None = None
) -> tuple[float, float, float]:
    """Return (where the true edge is from the edges found at (x, y), px along +y, and the gamma
    used, and the linearised edge's 10-90 % width, px) on near-horizontal stretches; (0, 1, 0)
    when it cannot be measured. gamma: use this one (else the one that makes the profile most
    antisymmetric)."""
    height = gray.shape[0]
    keep = (y_px > _REACH_PX + 1) & (y_px < height - _REACH_PX - 2)
    x, y = np.floor(x_px[keep]).astype(np.int64), y_px[keep]
    if x.size < _MIN_COLUMNS:
        return 0.0, 1.0, 0.0
    offsets = np.arange(-_REACH_PX, _REACH_PX + _STEP / 2, _STEP)
    rows = np.arange(-_REACH_PX - 1, _REACH_PX + 2)
    base = np.floor(y).astype(np.int64)
    samples = gray[np.clip(base[:, None] + rows[None, :], 0, height - 1), x[:, None]].astype(np.float64)
    # Pixel j's centre is at j + 0.5: resample each column at y + offset.
    where = (y[:, None] + offsets[None, :]) - (base[:, None] + rows[0]) - 0.5
    index = np.clip(where, 0.0, rows.size - 1.001)
    low = np.floor(index).astype(np.int64)
    frac = index - low
    line = np.arange(x.size)[:, None]
    profile = samples[line, low] * (1.0 - frac) + samples[line, low + 1] * frac
    mean = np.median(profile, axis=0)
    if not darker_below:
        mean = mean[::-1]  # bright above, dark below, always
        flip = -1.0
    else:
        flip = 1.0
    best = None
    linear_asymmetry = None
    for gamma_try in _GAMMAS if gamma is None else np.array([gamma]):
        linear = (np.maximum(mean, 0.0) / 255.0) ** gamma_try
        bright = float(np.median(linear[:8]))
        dark = float(np.median(linear[-8:]))
        if not bright - dark > 1e-6:
            return 0.0, 1.0, 0.0
        level = (linear - dark) / (bright - dark)
        crossing = _crossing(offsets, level)
        if crossing is None:
            continue
        # Antisymmetry about the crossing: level(c + t) + level(c - t) = 1.
        t = np.arange(_STEP, 6.0, _STEP)
        plus = np.interp(crossing + t, offsets, level)
        minus = np.interp(crossing - t, offsets, level)
        asymmetry = float(np.mean((plus + minus - 1.0) ** 2))
        if gamma_try == 1.0:
            linear_asymmetry = asymmetry
        if best is None or asymmetry < best[0]:
            high, low = _crossing(offsets, level, 0.9), _crossing(offsets, level, 0.1)
            width = (low - high) if high is not None and low is not None else 0.0
            best = (asymmetry, crossing, float(gamma_try), width)
    if best is None:
        return 0.0, 1.0, 0.0
    asymmetry, crossing, used, width = best
    if gamma is None and linear_asymmetry is not None and used > 1.0:
        # A tone curve must explain the lopsidedness well, from inside the range: else the
        # profile is lopsided for another reason (light, a neighbour) and nothing is taken off.
        if used >= _GAMMAS[-1] or asymmetry > 0.5 * linear_asymmetry:
            return 0.0, 1.0, width
    return flip * crossing, used, width


def _crossing(offsets: np.ndarray, level: np.ndarray, value: float = 0.5) -> float | None:
    """Where a falling profile (1 above, 0 below) crosses `value` nearest the middle, by linear interpolation."""
    below = np.flatnonzero((level[:-1] >= value) & (level[1:] < value))
    if below.size == 0:
        return None
    k = int(below[np.argmin(np.abs(offsets[below]))])
    a, b = level[k], level[k + 1]
    return float(offsets[k] + (a - value) / (a - b) * (offsets[k + 1] - offsets[k]))


def shift_along_normal(x_px: np.ndarray, y_px: np.ndarray, bias_px: float) -> np.ndarray:
    """The column edges' rows moved by bias_px along the edge's normal (a column crosses a
    sloped edge 1 / cos(slope) times as far)."""
    if bias_px == 0.0 or y_px.size < 3:
        return y_px
    order = np.argsort(x_px)
    slope = np.empty_like(y_px)
    slope[order] = np.gradient(y_px[order], x_px[order] + 1e-9 * np.arange(order.size))
    return y_px + bias_px * np.sqrt(1.0 + np.minimum(slope * slope, 100.0))


def apex_band(x_px: np.ndarray, y_px: np.ndarray, share: float = 0.3) -> np.ndarray:
    """The top edge points near the apex (the highest `share` of the columns' span), where the edge is flat."""
    if y_px.size == 0:
        return np.zeros(0, dtype=bool)
    top = float(np.min(y_px))
    span = float(np.max(y_px)) - top
    return y_px <= top + max(share * span * 0.2, 3.0) if math.isfinite(span) else np.zeros(y_px.size, dtype=bool)
