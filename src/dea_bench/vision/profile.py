"""From edge points in rim coordinates to the apex, the dome's footprint, the scale, and delta(r).

u is the distance along the rim (px), v the height above it (px). The scale reference is
the pipe's inner edge, radius a = pipe_radius_m: the dome leaves the rim there, so its
footprint is 2a wide. (The bore seen through a water-filled acrylic wall is magnified by
the water's index, or fills the whole pipe: it is no scale.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

_TOP_FRACTION = 0.15  # the apex fit uses the top 15 % of the dome's height...
_TOP_MIN_PX = 6.0  # ...but at least 6 px of it
_FOOT_LOW_PX = 4.0  # the foot fit starts this high: below, blur rounds the kink at the clamp
_FOOT_FRACTION = 0.35  # and ends at this fraction of the apex height
FOOTPRINT_SYSTEMATIC_PX = 0.4  # floor on the footprint width's standard error
_MIN_FIT_POINTS = 6
_MAX_TOP_RMS_PX = 2.0  # edge scatter about the fitted top; real edges stay well under 1 px


@dataclass(frozen=True)
class ApexFit:
    """The dome's top: height above the rim (px) at u (px), with the fit's standard error (px).

    The fitted polynomial is v = sum(coef[k] t^k), t = (u - centre_px) / half_px.
    """

    height_px: float
    u_px: float
    height_std_px: float
    residual_rms_px: float
    points: int
    coef: tuple[float, ...] = ()
    centre_px: float = 0.0
    half_px: float = 1.0
    # The part of height_std_px from the camera's elevation and unknown distance (detect.seen_from).
    view_std_px: float = 0.0

    def predict(self, u_px: np.ndarray) -> np.ndarray:
        """Return the fitted top's height (px) at u_px."""
        return np.polynomial.polynomial.polyval((np.asarray(u_px) - self.centre_px) / self.half_px, self.coef)


@dataclass(frozen=True)
class Footprint:
    """Where the dome leaves the rim on either side (u, px), and the width's standard error (px)."""

    left_u_px: float
    right_u_px: float
    width_std_px: float

    @property
    def width_px(self) -> float:
        return self.right_u_px - self.left_u_px

    @property
    def centre_u_px(self) -> float:
        return 0.5 * (self.left_u_px + self.right_u_px)


def fit_apex(u_px: np.ndarray, v_px: np.ndarray) -> ApexFit | None:
    """Fit a quartic (a parabola when few points) to the top of the dome; None if it has no maximum.

    Over the top 15 % the quartic follows a spherical cap or the paper's profile to
    ~0.02 px on noise-free rendered frames (over 30 % the paper profile's flanks left
    up to 0.3 px), so the apex error is set by the edge noise, not by the model.
    """
    top_px = _robust_max(v_px)
    cut = top_px - max(_TOP_FRACTION * top_px, _TOP_MIN_PX)
    near = v_px >= cut
    u, v = u_px[near], v_px[near]
    if u.size < _MIN_FIT_POINTS:
        return None
    fit = _fit_top(u, v)
    if fit is None:
        return None
    # One pass of outlier rejection: a stray column (clutter, a glint) must not bend the top.
    residual = v - fit.predict(u)
    spread = max(1.4826 * float(np.median(np.abs(residual))), 0.05)
    inliers = np.abs(residual) <= 4.0 * spread
    if np.count_nonzero(inliers) < u.size and np.count_nonzero(inliers) >= _MIN_FIT_POINTS:
        fit = _fit_top(u[inliers], v[inliers]) or fit
    # A real top is smooth and close to the highest data; anything else is not an apex.
    if not (
        fit.residual_rms_px <= _MAX_TOP_RMS_PX and abs(fit.height_px - top_px) <= max(1.0, 4.0 * fit.residual_rms_px)
    ):
        return None
    return ApexFit(
        fit.height_px,
        fit.u_px,
        fit.height_std_px,
        fit.residual_rms_px,
        fit.points,
        fit.coef,
        fit.centre_px,
        fit.half_px,
    )


def _robust_max(v_px: np.ndarray) -> float:
    """The dome's height: the largest value of a 5-point running median (no lone outlier wins)."""
    if v_px.size < 5:
        return float(np.max(v_px))
    windows = np.lib.stride_tricks.sliding_window_view(v_px, 5)
    return float(np.max(np.partition(windows, 2, axis=1)[:, 2]))


class _TopFit(NamedTuple):
    height_px: float
    u_px: float
    height_std_px: float
    residual_rms_px: float
    points: int
    coef: tuple[float, ...]
    centre_px: float
    half_px: float

    def predict(self, u_px: np.ndarray) -> np.ndarray:
        return np.polynomial.polynomial.polyval((u_px - self.centre_px) / self.half_px, self.coef)


def _fit_top(u: np.ndarray, v: np.ndarray) -> _TopFit | None:
    """Least-squares polynomial in normalised u; return its maximum, its error and a predictor."""
    centre = float(u.mean())
    half = max(float(np.ptp(u)) / 2.0, 1e-9)
    t = (u - centre) / half
    degree = 4 if u.size >= 15 else 2
    design = np.vander(t, degree + 1, increasing=True)
    # Normal equations: t is in [-1, 1], so they are well conditioned, and far quicker
    # than an SVD for a few hundred points (this runs on every tracked frame).
    try:
        inverse = np.linalg.inv(design.T @ design)
    except np.linalg.LinAlgError:
        return None
    coef = inverse @ (design.T @ v)
    residual = v - design @ coef
    dof = max(u.size - degree - 1, 1)
    sigma = math.sqrt(float(residual @ residual) / dof)
    found = _maximum(coef.tolist(), float(t[int(np.argmax(design @ coef))]))
    if found is None:  # a minimum, a flat top or a maximum outside the data is not an apex
        return None
    t_apex, value = found
    basis = t_apex ** np.arange(degree + 1)
    std = sigma * math.sqrt(max(float(basis @ inverse @ basis), 0.0))

    return _TopFit(
        value,
        centre + t_apex * half,
        std,
        sigma,
        int(u.size),
        tuple(coef.tolist()),
        centre,
        half,
    )


def _maximum(coef: list[float], t0: float) -> tuple[float, float] | None:
    """The maximum of the polynomial sum(coef[k] t^k) near t0, in [-1, 1]: (t, value), or None.

    Newton's method on the derivative from the highest fitted point, in plain floats (this
    runs on every tracked frame); the curvature there must be negative.
    """
    slope_coef = [k * c for k, c in enumerate(coef)][1:]
    curve_coef = [k * c for k, c in enumerate(slope_coef)][1:]
    t = t0
    for _ in range(30):
        curvature = _horner(curve_coef, t)
        if not curvature < 0:
            return None
        change = _horner(slope_coef, t) / curvature
        t -= change
        if not -1.0 <= t <= 1.0:
            return None
        if abs(change) < 1e-12:
            break
    return t, _horner(coef, t)


def _horner(coef: list[float], t: float) -> float:
    value = 0.0
    for c in reversed(coef):
        value = value * t + c
    return value


def grease_end_px(u_px: np.ndarray, v_px: np.ndarray) -> float:
    """Return the height (px) where one flank's column edge ends: ~0 when the grease reaches the clamp.

    Points within 2.5 px of the rim are left out: beyond the foot the search may find the
    pipe's cut line or top there, which is not the dome. An end on a steep flank (over
    1.5 px per column) is where columns stop seeing the edge, not where the grease stops:
    0 then (the flank's rows carry on).
    """
    raised = v_px > 2.5
    if np.count_nonzero(raised) < 8:
        return 0.0
    u, v = u_px[raised], v_px[raised]
    lowest = np.argsort(v)[:8]
    if np.ptp(u[lowest]) <= 0 or abs(float(np.polyfit(u[lowest], v[lowest], 1)[0])) > 1.5:
        return 0.0
    return float(np.sort(v)[2])


def foot_band_px(apex: ApexFit) -> tuple[float, float] | None:
    """Return the heights (px) between which the flanks are fitted, or None for a low dome."""
    high = max(_FOOT_FRACTION * apex.height_px, _FOOT_LOW_PX + 6.0)
    if not (apex.height_px > high):
        return None
    return _FOOT_LOW_PX, high


def flank_slope(u_px: np.ndarray, v_px: np.ndarray, apex: ApexFit, left: bool) -> float:
    """Return |dv/du| of one flank over the foot band (inf when columns see too little of it; 0 for a low dome)."""
    band = foot_band_px(apex)
    if band is None:
        return 0.0
    side = (u_px < apex.u_px) if left else (u_px > apex.u_px)
    chosen = side & (v_px >= band[0]) & (v_px <= band[1])
    if np.count_nonzero(chosen) < 3 or np.ptp(u_px[chosen]) <= 0:
        return math.inf  # columns do not see that flank: it is (near) vertical
    return abs(float(np.polyfit(u_px[chosen], v_px[chosen], 1)[0]))


def fit_footprint(
    u_px: np.ndarray,
    v_px: np.ndarray,
    apex: ApexFit,
    flanks: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    blur_px: float = 0.0,
) -> Footprint | None:
    """Extrapolate each flank of the dome down to the rim; None when a flank is too short.

    Near the clamp the flank is smooth in v, so u(v) is fitted with a parabola over
    v = 4 px .. 35 % of the apex height and evaluated at v = 0. flanks: ("left" /
    "right") -> (u, v) points to use for that flank instead (the row-wise edges of a
    steep flank). Where the grease stops short of the clamp (a clear margin), the edge
    ends above the rim with a vertical cut: the fit starts 2 px above the edge's end.
    blur_px: the edges' 10-90 % width: a blur wider than the 4 px the kink at the clamp is
    rounded over pulls the flank's lowest edges in towards the dome (a defocus disk of radius
    r spreads the kink over r, some 0.7 of that width): the fit starts above 1.25 widths.
    """
    left_foot = fit_foot(u_px, v_px, apex, True, flanks, blur_px)
    right_foot = fit_foot(u_px, v_px, apex, False, flanks, blur_px)
    if left_foot is None or right_foot is None:
        return None
    (left, left_std), (right, right_std) = left_foot, right_foot
    if not (right > left):
        return None
    # The fits' own errors miss the shared biases (blur at the kink, the u(v) model): a
    # floor measured on rendered frames (footprint errors of 0.3 px typical, 0.7 px p95).
    return Footprint(left, right, math.hypot(left_std, right_std, FOOTPRINT_SYSTEMATIC_PX))


def fit_foot(
    u_px: np.ndarray,
    v_px: np.ndarray,
    apex: ApexFit,
    left: bool,
    flanks: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    blur_px: float = 0.0,
) -> tuple[float, float] | None:
    """One flank of `fit_footprint` extrapolated to the rim: (u px, its standard error), or None."""
    band_px = foot_band_px(apex)
    if band_px is None:
        return None
    name, side = ("left", u_px < apex.u_px) if left else ("right", u_px > apex.u_px)
    end = grease_end_px(u_px[side], v_px[side])
    low, high = max(band_px[0], end + 2.0, 1.25 * blur_px), band_px[1]
    if not (high - low >= 6.0):
        return None
    u, v = (flanks or {}).get(name, (u_px[side], v_px[side]))
    chosen = (v >= low) & (v <= high)
    return _extrapolate_to_rim(v[chosen], u[chosen])


def _extrapolate_to_rim(v: np.ndarray, u: np.ndarray) -> tuple[float, float] | None:
    """Fit u(v) and return (u at v = 0, its standard error)."""
    if v.size < _MIN_FIT_POINTS:
        return None
    degree = 2 if v.size >= 12 else 1
    scale = max(float(v.max()), 1e-9)
    design = np.vander(v / scale, degree + 1, increasing=True)
    coef, _, rank, _ = np.linalg.lstsq(design, u, rcond=None)
    if rank < degree + 1:
        return None
    residual = u - design @ coef
    sigma = math.sqrt(float(residual @ residual) / max(v.size - degree - 1, 1))
    covariance = np.linalg.inv(design.T @ design) * sigma**2
    return float(coef[0]), math.sqrt(max(float(covariance[0, 0]), 0.0))


def symmetric_profile(
    u_px: np.ndarray, v_px: np.ndarray, axis_u_px: float, radius_px: float, points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Return (r, delta) px on `points` radii from 0 to radius_px: the mean of both flanks."""
    r = np.linspace(0.0, radius_px, points)
    order = np.argsort(u_px)
    u, v = u_px[order], v_px[order]
    left = np.interp(axis_u_px - r, u, v, left=0.0, right=0.0)
    right = np.interp(axis_u_px + r, u, v, left=0.0, right=0.0)
    delta = np.maximum(0.5 * (left + right), 0.0)
    delta[-1] = 0.0  # clamped at r = a
    return r, delta
