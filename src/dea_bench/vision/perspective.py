"""The camera's elevation from the dome's foot, the clamp plane's line, and the apex seen from it.

A camera at elevation e above the clamp plane (below: e < 0) sees the clamp circle (radius
R px) as an ellipse: semi-axes R along the rim and R |sin e| across it. Its major axis, the
line through the ellipse's two ends, is the clamp plane's trace at the pipe's axis; the
dome's two feet (the ends of its footprint) lie on it. What the dome's lower edge shows:

- from above (e > 0), the clamp ellipse's near half: the foot bows below the major axis by
  R sin e sqrt(1 - (x - xc)^2 / R^2) (R sin e at the apex column);
- from below (e < 0), the dome's foot is hidden behind the pipe's near wall, whose top edge
  (the outer circle, radius R_out, concentric) bows above the same axis by R_out |sin e|.

So the lower edge, measured per column under most of the footprint, is fitted by
    y = y0 + s (x - xc) + c sqrt(1 - ((x - xc) / A)^2)
(linear in y0, s, c for a given A; A = the footprint's half width for c > 0, scanned up to
1.5 times it for c < 0). The clamp line is y = y0 + s (x - xc) and sin e = c / A.

The apex: the silhouette's top above the clamp line at the axis is not the apex. In the
vertical plane through the axis and the camera, the dome's meridian z = h(y) seen at e is
s(y) = y sin e + h(y) cos e (image height above the clamp centre, orthographic), whose
maximum, near the top where h = a - k y^2 / 2 (k the curvature at the apex), is at
y* = tan e / k:
    s_top = a cos e + sin^2 e / (2 k cos e),  so  a = s_top / cos e - tan^2 e / (2 k).
The image's silhouette near its top has the same curvature k (to first order in e), which
the apex fit measures. A finite camera distance D adds terms of order (R / D) sin e: the
feet are the tangent points of the rays, R^2 / D nearer than the axis (the clamp line at the
axis seen R (R / D) sin e low), and the apex is a sin e nearer: these go into the
uncertainty unless [camera] distance_m is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dea_bench.vision.edges import column_edges
from dea_bench.vision.rim import RimLine

_SPAN = 0.9  # the lower edge is measured over this share of the footprint
_COLUMNS = 160
_MIN_BOW_PX = 0.5  # a lower edge bowing less than this is straight: a level camera
ELLIPSE_RMS_PX = 1.0  # a lower edge further than this from its ellipse (rms, px) has features mixed in
# The foot's ellipse's model errors, px, measured on the generator's frames of known elevation
# (the elevation, chamfer, cut-face and roll rows of `dea-bench benchmark vision`, |e| 0.3-6.4
# deg; three outliers with a bow 1.5-8 px off left out): the bow's rms error 0.23 px from above
# (30 frames) and 0.66 px from below (8 frames, where the lower edge is seen through the bore's
# water: all too deep, mean -0.56 px, which no model here takes off); and the apex's rms error
# with the scale and the camera's distance given, which is the clamp line's: 0.43 px from
# above, 0.82 px from below (all too high, mean +0.79 px).
BOW_FLOOR_PX = 0.23
BOW_FLOOR_BELOW_PX = 0.66
CLAMP_FLOOR_PX = 0.43
CLAMP_FLOOR_BELOW_PX = 0.82
# A lower edge that is not one ellipse (a chamfer's band or the grease's underside through the
# bore mixed into it) leaves residuals well above an edge's own noise (0.02-0.08 px rms on the
# rows' clean frames), and the clamp line carried out to the feet is then off by about 8-10
# times that rms (the three frames of those rows at rms 0.17-0.28 px: 1.35, 1.57 and 2.75 px):
# the clamp line's floor grows by MISFIT_GAIN x rms (in quadrature).
MISFIT_GAIN = 8.0
_DEFAULT_DISTANCE_RANGE_M = (0.12, 0.6)  # a bench camera's distance to the pipe when not given


@dataclass(frozen=True)
class Elevation:
    """The camera's elevation from the foot's ellipse, and the clamp line it gives."""

    elevation_rad: float
    elevation_std_rad: float
    clamp: RimLine
    bow_px: float  # c: how far the lower edge bows from the clamp line at the axis (px, + down)
    half_axis_px: float  # A
    residual_px: float
    points: int
    centre_px: float = 0.0  # xc
    clamp_floor_px: float = 0.0  # the model floor in the clamp line's row std (CLAMP_FLOOR_PX, the misfit)

    def lower_edge(self, x_px: np.ndarray) -> np.ndarray:
        """The fitted lower edge's row at columns x_px (nan beyond its ends)."""
        t = (np.asarray(x_px, dtype=np.float64) - self.centre_px) / self.half_axis_px
        bow = np.sqrt(np.where(np.abs(t) < 1.0, 1.0 - t * t, np.nan))
        return np.asarray(self.clamp.row_at(x_px), dtype=np.float64) + self.bow_px * bow


def _fit_at(x: np.ndarray, y: np.ndarray, centre_x: float, half: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(ssr, coefficients y0, s, c, unscaled covariance) of the ellipse foot with A = half, or None."""
    t = (x - centre_x) / half
    if np.any(np.abs(t) >= 1.0):
        return None
    design = np.stack([np.ones_like(x), x - centre_x, np.sqrt(1.0 - t * t)], axis=1)
    try:
        inverse = np.linalg.inv(design.T @ design)
    except np.linalg.LinAlgError:
        return None
    coef = inverse @ (design.T @ y)
    residual = y - design @ coef
    return float(residual @ residual), coef, inverse


def fit_ellipse_foot(
    x: np.ndarray, y: np.ndarray, centre_x: float, half_px: float, outer_half_px: float | None = None
) -> tuple[float, float, float, np.ndarray, float, float] | None:
    """Fit y = y0 + s (x - xc) + c sqrt(1 - ((x - xc) / A)^2); return (y0, s, c, covariance, A, rms).

    From above (c > 0) A is the footprint's half, half_px. From below (c < 0) the lower edge is
    the pipe's near wall, A its outer radius: outer_half_px when measured (`outer_half_width`),
    else the best of 1 to 1.5 half_px. Over the dome's footprint the wall's ellipse is nearly a
    parabola, so A and y0 trade off (y0 moves by ~0.4 px per 1 % of A with the fit hardly
    worse): without A measured, the covariance's y0 variance gets the spread of y0 over that
    range (uniform), which is what the frame does not tell.
    """
    first = _fit_at(x, y, centre_x, half_px)
    best = None if first is None else (first[0], first[1], first[2], half_px)
    spread = 0.0
    if best is not None and best[1][2] <= 0:  # from below: the pipe's outer radius
        if outer_half_px is not None:
            fixed = _fit_at(x, y, centre_x, outer_half_px)
            best = None if fixed is None else (fixed[0], fixed[1], fixed[2], outer_half_px)
        else:
            tried = []
            for factor in np.linspace(1.0, 1.5, 26):
                fit = _fit_at(x, y, centre_x, half_px * float(factor))
                if fit is not None and fit[1][2] <= 0:
                    tried.append((fit[0], fit[1], fit[2], half_px * float(factor)))
            if tried:
                best = min(tried, key=lambda item: item[0])
                starts = [float(item[1][0]) for item in tried]
                spread = (max(starts) - min(starts)) / math.sqrt(12.0)
    if best is None:
        return None
    ssr, coef, inverse, half = best
    dof = max(x.size - 3, 1)
    sigma2 = ssr / dof
    covariance = inverse * sigma2
    covariance[0, 0] += spread**2
    return float(coef[0]), float(coef[1]), float(coef[2]), covariance, half, math.sqrt(sigma2)


def outer_half_width(
    gray: np.ndarray, centre_x: float, row_px: float, slope: float, half_px: float
) -> tuple[float, float, float] | None:
    """The pipe's outer silhouette's half width (px), its standard error, and the pipe's axis
    (the column midway between its two walls, at row_px), measured beside the dome just below
    the clamp line; None when it does not show on both sides alike.

    Seen from below, the pipe's near wall hides the dome's foot; its top edge is the pipe's
    outer circle seen as an ellipse whose ends are where the pipe's outer silhouette (vertical
    in the image, perpendicular to the rim) meets the clamp line. So the silhouette's half width
    under the clamp line is that ellipse's A. row_px: a row at or below the clamp line at the
    axis, slope: the rim's; the rows from there to 40 px lower (at most 0.15 half_px) are
    averaged along the silhouette, and each side's strongest step between 0.9 and 1.7 half_px
    out is located to a fraction of a pixel. The half width is half the walls' distance (the
    dome's footprint centre may be a few px off the axis seen from below); their midpoint must
    lie within 4 % of it of centre_x.
    """
    width = gray.shape[1]
    room = min(centre_x - 3.0, width - 4.0 - centre_x)
    left = outer_step(gray, centre_x, row_px, slope, half_px, -1.0, room)
    right = outer_step(gray, centre_x, row_px, slope, half_px, 1.0, room) if left is not None else None
    if left is None or right is None:  # (distances out from centre_x along the rim)
        return None
    half = 0.5 * (left + right)
    shift = 0.5 * (right - left)  # the axis, along the rim from centre_x
    if abs(shift) > 0.04 * half:
        return None
    return half, 0.25, centre_x + shift / math.hypot(1.0, slope)


def outer_step(
    gray: np.ndarray, centre_x: float, row_px: float, slope: float, half_px: float, side: float, room_px: float
) -> float | None:
    """One side's pipe outer silhouette (see `outer_half_width`): its distance out from centre_x
    along the rim (px; side -1: left, +1: right), or None when no clear step shows there.
    room_px: how far out (px, along the row) the search may go before the frame's edge."""
    height, width = gray.shape
    rows = np.arange(0.0, float(np.clip(0.15 * half_px, 10.0, 40.0)))
    room = room_px * math.hypot(1.0, slope) - abs(slope) * rows[-1]
    out = np.arange(0.9 * half_px, min(1.7 * half_px, room), 0.5)  # as far out as the frame goes
    if out.size < 12:
        return None
    # Along the rim u = side * out, below it by rows (perpendicular to the rim).
    norm = math.hypot(1.0, slope)
    cos_t, sin_t = 1.0 / norm, slope / norm
    u = side * out[None, :]
    v = rows[:, None]
    x = centre_x + u * cos_t - v * sin_t
    y = row_px + u * sin_t + v * cos_t
    inside = (x >= 1) & (x < width - 2) & (y >= 1) & (y < height - 2)
    if not np.all(inside):
        return None
    x0, y0 = np.floor(x - 0.5).astype(np.int64), np.floor(y - 0.5).astype(np.int64)
    fx, fy = (x - 0.5) - x0, (y - 0.5) - y0
    value = (
        gray[y0, x0] * (1 - fx) * (1 - fy)
        + gray[y0, x0 + 1] * fx * (1 - fy)
        + gray[y0 + 1, x0] * (1 - fx) * fy
        + gray[y0 + 1, x0 + 1] * fx * fy
    )  # only the pixels sampled are read (a whole frame to float costs ~10 ms at 1280x960)
    profile = value.mean(axis=0)
    step = np.abs(np.diff(profile))
    peak = int(np.argmax(step))
    if not (2 <= peak < step.size - 2) or step[peak] < 4.0 * float(np.median(step)) + 2.0:
        return None
    window = step[peak - 2 : peak + 3]
    where = float(np.sum(window * np.arange(peak - 2, peak + 3)) / np.sum(window)) + 0.5
    return float(out[0] + 0.5 * where)


def estimate(
    gray: np.ndarray,
    foot: RimLine,
    feet_x: tuple[float, float],
    half_band_px: int,
    contrast: float,
    hidden_x: tuple[float, float] | None = None,
) -> Elevation | None:
    """The elevation from the dome's lower edge under _SPAN of its footprint, or None (level, or not seen).

    foot: the straight line fitted to the lower edge under the middle of the dome (the
    search starts there); feet_x: the footprint's ends found with it; hidden_x: columns (px,
    from, to) where something in front hides the lower edge, left out.
    """
    left, right = feet_x
    centre, half = 0.5 * (left + right), 0.5 * (right - left)
    if not half > 10.0:
        return None
    x_all = np.linspace(centre - _SPAN * half, centre + _SPAN * half, _COLUMNS)
    columns = np.unique(np.clip(np.rint(x_all - 0.5).astype(np.int64), 0, gray.shape[1] - 1))
    x_c = columns + 0.5
    bow = 0.0
    guess_half = half
    fit = None
    # Follow the bow outwards: the middle first (where the straight line is close), then wider.
    for span in (0.6, 0.8, _SPAN):
        use = np.abs(x_c - centre) <= span * half
        if hidden_x is not None:
            use &= (x_c < hidden_x[0]) | (x_c > hidden_x[1])
        t = np.clip((x_c[use] - centre) / guess_half, -0.999, 0.999)
        guess = np.asarray(foot.row_at(x_c[use]), dtype=np.float64) + bow * (np.sqrt(1.0 - t * t) - 0.9)
        # The first rise going down: from below, the pipe's near wall ends the dome, and the
        # grease's underside seen through the bore is a second dark band under it.
        y, strength, whole = column_edges(
            gray, columns[use], guess, half_band_px, darker_below=False, threshold=0.4 * contrast
        )
        ok = whole & (strength > 0.25 * contrast) & (np.abs(y - guess) < half_band_px - 1)
        if np.count_nonzero(ok) < 20:
            return None
        xs, ys = x_c[use][ok], y[ok]
        keep = np.ones(xs.size, dtype=bool)
        for _ in range(3):
            fit = fit_ellipse_foot(xs[keep], ys[keep], centre, half)
            if fit is None:
                return None
            y0, s, c, cov, a_half, rms = fit
            t_all = np.clip((xs - centre) / a_half, -0.999, 0.999)
            residual = ys - (y0 + s * (xs - centre) + c * np.sqrt(1.0 - t_all * t_all))
            new = np.abs(residual) <= max(3.0 * 1.4826 * float(np.median(np.abs(residual[keep]))), 0.3)
            if np.array_equal(new, keep) or np.count_nonzero(new) < 20:
                break
            keep = new
        bow, guess_half = c, a_half
    if fit is None:
        return None
    y0, s, c, cov, a_half, rms = fit
    if c < 0:  # from below: the pipe's outer radius, measured beside the dome, settles A (and y0)
        # The clamp line lies at most where A = 1.5 half puts it: the silhouette is measured below.
        deepest = _fit_at(xs[keep], ys[keep], centre, 1.5 * half)
        start = max(y0, float(deepest[1][0]) if deepest is not None else y0) + 3.0
        outer = outer_half_width(gray, centre, start, s, half)
        if outer is not None and half < outer[0] <= 1.6 * half:
            # The wall's ellipse is centred on the pipe's axis, found between the walls.
            axis = outer[2]
            fixed = fit_ellipse_foot(xs[keep], ys[keep], axis, half, outer[0])
            wider = fit_ellipse_foot(xs[keep], ys[keep], axis, half, outer[0] + 1.0)
            if fixed is not None and fixed[2] < 0 and wider is not None:
                y0, s, c, cov, a_half, rms = fixed
                centre = axis
                cov = cov.copy()
                cov[0, 0] += ((wider[0] - y0) * outer[1]) ** 2  # A's own error, through dy0/dA
    c_std = math.sqrt(max(float(cov[2, 2]), 0.0))
    # A straight lower edge is a level camera, but only a clean one: an edge this far from any
    # ellipse hides its bow in the scatter, and the straight foot through it could be px off
    # the clamp (the caller reports it as not one ellipse).
    if not (abs(c) > max(_MIN_BOW_PX, 3.0 * c_std)) and rms <= ELLIPSE_RMS_PX:
        return None
    # The fit's statistics say the bow to 0.01-0.05 px and the clamp line's row to ~0.1 px,
    # but the lower edge is no exact ellipse (the perspective, the blur, from below the water's
    # refraction): each carries its model floor too (measured, see the constants).
    below = c < 0
    c_std = math.hypot(c_std, BOW_FLOOR_BELOW_PX if below else BOW_FLOOR_PX)
    clamp_floor = math.hypot(CLAMP_FLOOR_BELOW_PX if below else CLAMP_FLOOR_PX, MISFIT_GAIN * rms)
    sin_e = max(-0.5, min(0.5, c / a_half))
    elevation = math.asin(sin_e)
    elevation_std = c_std / (a_half * math.cos(elevation))
    clamp = RimLine(
        centre,
        y0,
        s,
        math.hypot(math.sqrt(max(float(cov[0, 0]), 0.0)), clamp_floor),
        math.sqrt(max(float(cov[1, 1]), 0.0)),
        int(np.count_nonzero(keep)),
    )
    return Elevation(elevation, elevation_std, clamp, c, a_half, rms, int(np.count_nonzero(keep)), centre, clamp_floor)


def apex_from_silhouette(top_px: float, curvature_per_px: float, elevation_rad: float) -> float:
    """The apex's height above the clamp plane (px) from the silhouette's top above the clamp
    line at the axis (px), the top's curvature (1/px) and the elevation (see the module)."""
    if not curvature_per_px > 0:
        return top_px / math.cos(elevation_rad)
    return top_px / math.cos(elevation_rad) - math.tan(elevation_rad) ** 2 / (2.0 * curvature_per_px)


def perspective_offset_px(
    ellipse_half_px: float, radius_px: float, apex_px: float, elevation_rad: float, distance_over_radius: float
) -> float:
    """How much too high the apex looks above the fitted ellipse's major axis (px) for a camera
    at distance_over_radius clamp radii: an ellipse of a circle of radius A (the clamp's, or the
    pipe's outer edge from below) is centred A (A / D) sin e below the circle's centre, and the
    apex, a sin e nearer than the axis, is seen a (a / D) sin e high."""
    per_px = 1.0 / (distance_over_radius * radius_px)  # 1 / D in px
    return (ellipse_half_px**2 + apex_px**2) * per_px * math.sin(elevation_rad)


def distance_range_over_radius(pipe_radius_m: float, distance_m: float | None) -> tuple[float, float]:
    """The camera's distance in pipe radii: the given one, else the range a bench camera is at."""
    if distance_m is not None:
        return distance_m / pipe_radius_m, distance_m / pipe_radius_m
    low, high = _DEFAULT_DISTANCE_RANGE_M
    return low / pipe_radius_m, high / pipe_radius_m
