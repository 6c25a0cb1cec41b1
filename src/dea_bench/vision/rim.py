"""The rim line (the clamp plane, so the camera tilt) from the dome's foot and the pipe's cut top.

The black dome stands on the pipe: under it, going down, the grease ends at the rim and
the pipe (or the backdrop seen through the water) begins. So the rim is the dome's lower
edge, measured per column over the middle of the footprint and fitted by a straight line
(hundreds of columns: the tilt to ~1e-4 rad). The cut top of the pipe often shows as a
thin bright or dark line centred on the rim plane; where it does, the dome's visible
lower edge is half the line's width off the rim, so the line itself is measured beside
the dome (on the pipe's wall, where it shows against the backdrop above and the wall
below) and its centre is taken as the rim. A bright line also shows under the dome, as
a ridge between the grease and the pipe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf

from dea_bench.vision.edges import column_edges, to_gray


@dataclass(frozen=True)
class RimLine:
    """The rim: y = y0_px + slope * (x - x0_px) in image coordinates (px, y down).

    y0_std_px and slope_std are the fit's standard errors; count is the number of rim
    points used. tilt_rad = atan(slope): positive when the rim descends to the right.
    """

    x0_px: float
    y0_px: float
    slope: float
    y0_std_px: float
    slope_std: float
    count: int

    @property
    def tilt_rad(self) -> float:
        """Angle of the rim line in the image, rad (y grows with x for tilt > 0)."""
        return math.atan(self.slope)

    def row_at(self, x_px: np.ndarray | float) -> np.ndarray | float:
        """Return the rim's row (px) at column `x_px` (px)."""
        return self.y0_px + self.slope * (np.asarray(x_px) - self.x0_px)

    def std_at(self, x_px: float) -> float:
        """Return the standard error (px) of the rim's row at column `x_px`."""
        return math.hypot(self.y0_std_px, self.slope_std * (x_px - self.x0_px))

    def to_rim(self, x_px: np.ndarray, y_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (u, v) px: distance along the rim from x0 and height above the rim line."""
        c, s = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        dx, dy = np.asarray(x_px) - self.x0_px, np.asarray(y_px) - self.y0_px
        return dx * c + dy * s, dx * s - dy * c

    def from_rim_many(self, u_px: np.ndarray, v_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the image points (x, y) px of arrays of rim coordinates (u, v) px."""
        c, s = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        return self.x0_px + u_px * c + v_px * s, self.y0_px + u_px * s - v_px * c

    def from_rim(self, u_px: float, v_px: float) -> tuple[float, float]:
        """Return the image point (x, y) px of rim coordinates (u, v) px."""
        c, s = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        return self.x0_px + u_px * c + v_px * s, self.y0_px + u_px * s - v_px * c

    def shifted(self, dx_px: float = 0.0, dy_px: float = 0.0) -> RimLine:
        """Return the same line in coordinates shifted by (dx, dy) px (a region of interest's offset)."""
        return RimLine(self.x0_px + dx_px, self.y0_px + dy_px, self.slope, self.y0_std_px, self.slope_std, self.count)

    def lowered(self, offset_px: float, offset_std_px: float = 0.0) -> RimLine:
        """Return the parallel line offset_px lower in the image (y + offset), its error added."""
        y0_std = math.hypot(self.y0_std_px, offset_std_px)
        return RimLine(self.x0_px, self.y0_px + offset_px, self.slope, y0_std, self.slope_std, self.count)


def line_from_hint(row_px: float, tilt_rad: float, x_px: float) -> RimLine:
    """Return the rim line through (x_px, row_px) at tilt_rad, known exactly (a bench-file hint)."""
    return RimLine(x_px, row_px, math.tan(tilt_rad), 0.0, 0.0, 0)


def fit_line(x_px: np.ndarray, y_px: np.ndarray) -> RimLine | None:
    """Least-squares line through edge points, stray points (a glint, a speck) rejected; None if < 8."""
    keep = np.ones(x_px.size, dtype=bool)
    for _ in range(3):
        if np.count_nonzero(keep) < 8:
            return None
        line = _line_with_errors(x_px[keep], y_px[keep])
        residual = y_px - line.row_at(x_px)
        spread = 1.4826 * float(np.median(np.abs(residual[keep])))
        new = np.abs(residual) <= max(3.0 * spread, 0.3)
        if np.array_equal(new, keep):
            break
        keep = new
    return _line_with_errors(x_px[keep], y_px[keep]) if np.count_nonzero(keep) >= 8 else None


def _line_with_errors(x_px: np.ndarray, y_px: np.ndarray) -> RimLine:
    """Least-squares line about the points' mean column, with standard errors."""
    x0 = float(np.mean(x_px))
    dx = x_px - x0
    sxx = float(np.dot(dx, dx))
    slope = float(np.dot(dx, y_px - y_px.mean()) / sxx) if sxx > 0 else 0.0
    y0 = float(y_px.mean())
    residual = y_px - (y0 + slope * dx)
    dof = max(x_px.size - 2, 1)
    sigma = math.sqrt(float(np.dot(residual, residual)) / dof)
    slope_std = sigma / math.sqrt(sxx) if sxx > 0 else math.inf
    return RimLine(x0, y0, slope, sigma / math.sqrt(x_px.size), slope_std, int(x_px.size))


# ---- the dome's foot and the cut line --------------------------------------------------


@dataclass(frozen=True)
class Foot:
    """The dome's lower edge (where the grease meets the pipe), and the columns and rows a
    following frame can re-measure to see that nothing moved."""

    line: RimLine
    check_x_px: np.ndarray
    check_y_px: np.ndarray


def find_foot(
    image: np.ndarray, columns_px: np.ndarray, guess_px: np.ndarray, half_px: int, contrast: float
) -> Foot | None:
    """Return the dome's lower edge under its middle columns, or None when it is not seen.

    columns_px / guess_px: the dome's middle columns (int) and the coarse row of its base
    there; half_px: the search band's half height; contrast: the dome's step (grey levels).
    """
    x, y, strength, whole = _foot_edge(image, columns_px, guess_px, half_px)
    usable = whole & (strength > 0.25 * contrast)
    line = fit_line(x[usable], y[usable])
    if line is None:
        return None
    check = x[usable][:: max(1, int(np.count_nonzero(usable) // 64))] - 0.5
    return Foot(line, check.astype(np.int64), np.asarray(line.row_at(check + 0.5), dtype=np.float64))


def rim_from_foot(
    image: np.ndarray, foot: RimLine, feet_x_px: tuple[float, float], length_px: float, reach_px: int
) -> tuple[RimLine, str]:
    """Return (the rim, how it was found) from the dome's lower edge and the pipe's cut top.

    feet_x_px: where the dome meets the rim (left, right); the cut line is looked for on
    the pipe's wall over length_px beyond each (the wall is at least that wide), within
    reach_px of the foot line; then under the dome, as a bright ridge. Without a line,
    the foot is the rim.
    """
    width_px = image.shape[1]
    max_width = reach_px / 2.0
    left, right = feet_x_px
    # Under the dome a bright line shows between the grease and the pipe, over hundreds of
    # columns; the foot is then its top edge, its centre half a width below.
    middle = np.arange(int(left + 0.2 * (right - left)), int(right - 0.2 * (right - left)))
    under = _fit_profile(*_profile(image, foot, middle[:: max(1, middle.size // 32)], reach_px))
    ridge = under.bright and under.level - under.below > 0.15 * abs(under.below - under.above)
    if ridge and under.is_line(max_width) and abs(under.centre_px - 0.5 * under.width_px) <= 1.0:
        # A cut face seen edge-on is centred on the clamp plane; a bright chamfer or bevel on the
        # wall's edge hangs below it, its top at the clamp: which, the frame does not tell. The
        # centre is taken, the rest of the way to the top (half the width) goes into the error.
        ambiguity = 0.5 * under.width_px / math.sqrt(3.0)
        return foot.lowered(under.centre_px, math.hypot(0.2, ambiguity)), "bright line"
    # Beside the dome, on the pipe's wall, a line of either shade shows against the
    # backdrop above and the wall below.
    beside = []
    for start, direction in ((left - 3.0, -1.0), (right + 3.0, 1.0)):
        cols = np.rint(start + direction * np.linspace(0.0, length_px, min(int(length_px), 24))).astype(np.int64)
        cols = cols[(cols >= 1) & (cols < width_px - 1)]
        if cols.size >= 4:
            beside.append(_fit_profile(*_profile(image, foot, cols, reach_px)))
    lines = [fit for fit in beside if fit.is_line(max_width)]
    if len(lines) == 2 and abs(lines[0].centre_px - lines[1].centre_px) > 1.0:
        lines = []  # the two sides disagree: not one straight cut line
    if lines:
        offset = float(np.mean([fit.centre_px for fit in lines]))
        spread = float(np.std([fit.centre_px for fit in lines])) if len(lines) > 1 else 0.3
        return foot.lowered(offset, spread), "cut line"
    return foot, "foot"


def _foot_edge(
    image: np.ndarray, columns_px: np.ndarray, guess_px: np.ndarray, half_px: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per column, the strongest rise going down near the base: the grease ends, the pipe begins."""
    x = np.asarray(columns_px, dtype=np.int64)
    y, strength, whole = column_edges(image, x, np.asarray(guess_px, dtype=np.float64), half_px, darker_below=False)
    return x + 0.5, y, strength, whole


def _profile(image: np.ndarray, line: RimLine, columns: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (offset px, grey level), both (columns, rows): the pixels of `columns` (int)
    within `reach` px of `line`, each at its centre's offset from the line (down > 0).

    No interpolation: a pixel is a sample at its own centre, so a thin line is not pulled
    towards the pixel grid.
    """
    height = image.shape[0]
    row_line = np.asarray(line.row_at(columns + 0.5), dtype=np.float64)
    first = np.floor(row_line).astype(np.int64) - reach
    rows = first[:, None] + np.arange(2 * reach + 1)[None, :]
    rows = np.clip(rows, 0, height - 1)
    r0, r1 = int(rows.min()), int(rows.max()) + 1
    c0, c1 = int(columns.min()), int(columns.max()) + 1
    strip = to_gray(image[r0:r1, c0:c1]).astype(np.float64)
    values = strip[rows - r0, (columns - c0)[:, None]]
    return rows + 0.5 - row_line[:, None], values


@dataclass(frozen=True)
class ProfileFit:
    """The best thin band (a line: centre, width, level between `above` and `below`) in a
    profile across the rim, and how clearly it stands out of the best step: f_ratio (the
    band's F statistic against the step), bump (the one-signed area it leaves on the
    step, grey x px) and clutter (the step's residual away from it, grey)."""

    centre_px: float
    width_px: float
    sigma_px: float
    level: float
    above: float
    below: float
    f_ratio: float
    bump: float
    clutter: float
    lobe_px: int

    @property
    def bright(self) -> bool:
        return self.level > max(self.above, self.below)

    @property
    def dark(self) -> bool:
        return self.level < min(self.above, self.below)

    def is_line(self, max_width_px: float) -> bool:
        """True for a clear thin line placed as a cut line is: centred on the rim, the foot
        at its edge (a bright line below the foot, a dark one above it)."""
        # A line thinner than the blur comes out thinner still, its blur wider: take both.
        placed = abs(self.centre_px) <= 0.5 * max(self.width_px, 2.5 * self.sigma_px) + 1.0
        if self.bright:
            placed = placed and self.centre_px >= -0.5
        elif self.dark:
            placed = placed and self.centre_px <= 0.5
        else:
            return False
        clear = self.bump > max(8.0, 5.0 * self.clutter * math.sqrt(self.lobe_px))
        # Its own shade: clearly unlike both sides (else it is the backdrop or the wall).
        own = min(abs(self.level - self.above), abs(self.level - self.below))
        distinct = own >= max(8.0, 0.1 * abs(self.below - self.above))
        return self.f_ratio > 30.0 and clear and distinct and placed and self.width_px <= max_width_px


_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _edge(s: np.ndarray, centre: float, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A blurred step at `centre`: its value Phi(z), its density phi(z) / sigma, and z."""
    z = (s - centre) / sigma
    return 0.5 * (1.0 + erf(z / _SQRT2)), np.exp(-0.5 * z * z) * (_INV_SQRT_2PI / sigma), z


def _fit_profile(s: np.ndarray, p: np.ndarray) -> ProfileFit:
    """Fit, to the pixels across the rim (s, p: columns x rows), the best blurred thin band
    of one common contrast between each column's own levels above and below, and the best
    blurred step; return the band and how clearly it stands out of the step.

    Each column's levels (the median of its outer quarters) are held: the wall seen below
    the rim changes from column to column, the line does not. The Jacobians are analytic.
    """
    reach = float(np.max(np.abs(s)))
    outer = np.abs(s) > reach / 2.0
    above = np.nanmedian(np.where(outer & (s < 0), p, np.nan), axis=1)[:, None]
    below = np.nanmedian(np.where(outer & (s > 0), p, np.nan), axis=1)[:, None]
    middle = 0.5 * (above + below)

    def band_parts(q: np.ndarray) -> tuple[np.ndarray, ...]:
        centre, width, sigma, contrast = q
        level = middle + contrast
        e1, d1, z1 = _edge(s, centre - 0.5 * width, sigma)
        e2, d2, z2 = _edge(s, centre + 0.5 * width, sigma)
        return level, e1, d1, z1, e2, d2, z2

    def band_residual(q: np.ndarray) -> np.ndarray:
        level, e1, _, _, e2, _, _ = band_parts(q)
        return (above + (level - above) * e1 + (below - level) * e2 - p).ravel()

    def band_jacobian(q: np.ndarray) -> np.ndarray:
        level, e1, d1, z1, e2, d2, z2 = band_parts(q)
        up, down = level - above, below - level
        columns = (
            -(up * d1 + down * d2),  # centre
            0.5 * (up * d1 - down * d2),  # width
            -(up * d1 * z1 + down * d2 * z2),  # sigma
            e1 - e2 + np.zeros_like(s),  # contrast
        )
        return np.stack([c.ravel() for c in columns], axis=1)

    def step_residual(q: np.ndarray) -> np.ndarray:
        return (above + (below - above) * _edge(s, q[0], q[1])[0] - p).ravel()

    def step_jacobian(q: np.ndarray) -> np.ndarray:
        _, density, z = _edge(s, q[0], q[1])
        jump = below - above
        return np.stack([(-jump * density).ravel(), (-jump * density * z).ravel()], axis=1)

    step = least_squares(
        step_residual, [0.0, 1.0], jac=step_jacobian, bounds=([-reach / 2.0, 0.3], [reach / 2.0, reach / 3.0])
    )
    # The step's residual: a line leaves a one-signed bump on it (a step of another shape
    # leaves lobes of both signs); texture and the wall's shading leave clutter around.
    residual = -step.fun.reshape(p.shape).mean(axis=0)
    peak = int(np.argmax(np.abs(residual)))
    sign = np.sign(residual[peak])
    lo, hi = peak, peak
    while lo > 0 and np.sign(residual[lo - 1]) == sign:
        lo -= 1
    while hi < residual.size - 1 and np.sign(residual[hi + 1]) == sign:
        hi += 1
    bump = float(np.abs(residual[lo : hi + 1]).sum())
    rows = np.arange(residual.size)
    clutter = residual[np.abs(rows - peak) > max(6, hi - lo + 3)]
    clutter_rms = float(np.sqrt(np.mean(clutter**2))) if clutter.size else 0.0
    a, b = float(np.mean(above)), float(np.mean(below))
    if bump <= 8.0:  # nothing like a line: skip the band fit
        return ProfileFit(
            float(step.x[0]), 0.0, float(step.x[1]), 0.5 * (a + b), a, b, 0.0, bump, clutter_rms, hi - lo + 1
        )
    # Start the band on the bump, with its sign.
    centre0 = float(np.clip(np.median(s[:, peak]), -reach / 2.0, reach / 2.0))
    contrast0 = float(np.mean(p[:, peak] - middle[:, 0]))
    bounds_band = ([-reach / 2.0, 0.0, 0.3, -5000.0], [reach / 2.0, reach / 2.0, reach / 3.0, 5000.0])  # fmt: skip
    band = None
    for width0 in (1.0, 3.0):
        # A thin line's width and contrast trade off along a flat valley the solver would
        # walk for long; its centre is settled early: a few dozen steps are enough.
        trial = least_squares(
            band_residual,
            [centre0, width0, float(step.x[1]), contrast0],
            jac=band_jacobian,
            bounds=bounds_band,
            x_scale="jac",
            max_nfev=30,
        )
        if band is None or trial.cost < band.cost:
            band = trial
    assert band is not None
    rss_band, rss_step = float(band.fun @ band.fun), float(step.fun @ step.fun)
    noise = math.sqrt(rss_band / max(band.fun.size - 4, 1)) + 0.2
    centre, width, sigma, contrast = band.x
    f_ratio = (rss_step - rss_band) / 2.0 / (noise**2)  # the band's F statistic against the step
    level = 0.5 * (a + b) + float(contrast)
    return ProfileFit(
        float(centre), float(width), float(sigma), level, a, b, float(f_ratio), bump, clutter_rms, hi - lo + 1
    )
