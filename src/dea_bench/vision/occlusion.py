"""The dome's outline where something crosses it: what is hidden is left out, the rest measures.

A dome is a solid of revolution: its outline (in rim coordinates, u along the rim, v above it,
px) is one smooth curve, symmetric about the axis u0. Over its gentle upper part it is, to a
few hundredths of a px, a polynomial in w = ((u - u0) / H)^2 (`SymmetricOutline`, fitted with
u0 by Gauss-Newton). Something crossing it (a tool or a finger in front of a flank, a glossy
streak cutting into it, a cable behind the top) puts a run of columns off that curve: those
columns are left out (`clean_outline`), the apex is fitted from the rest, and a flank whose
foot is hidden is the other one mirrored about the axis (`mirrored_foot`). What was left out
costs in the uncertainty: fewer points, and the extrapolation's spread over the curve's degree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dea_bench.vision import locate
from dea_bench.vision.profile import FOOTPRINT_SYSTEMATIC_PX, ApexFit, Footprint, fit_foot, fit_footprint, foot_band_px
from dea_bench.vision.rim import RimLine

# The symmetric fit is made over the outline above this share of the dome's height, where it is
# gentle (|dv/du| <= _GENTLE_SLOPE): a cap's steep lower flanks are no polynomial in w.
_BAND_SHARE = 0.35
_GENTLE_SLOPE = 1.5
# A point is off the curve beyond this many robust sigmas, and this many px at least (a real
# outline's noise, JPEG and backdrop texture stay within ~0.3 px).
_OFF_SIGMAS = 4.0
OFF_MIN_PX = 0.7
# A run of off points is widened by this many columns on each side: the blurred corner where
# the occluder meets the outline pulls the neighbouring edges too.
_WIDEN_COLUMNS = 4
# Something crossing the outline puts at least this many columns off it (a lone column is noise).
_MIN_RUN_POINTS = 3
# Fewer kept points than this (or less than this share of the band's) is no outline to fit.
_MIN_POINTS = 24
# Below the band a flank ends where it leaves its own continuation by this much (px), and at
# least by what a real outline strays by (limit_px: a wider blur spreads a column's edge over a
# shallower step, and noise moves it further).
_BREAK_PX = 1.5
# The continuation is a quadratic through this many columns before (px ~ columns): long enough
# to average the columns' 0.3 px scatter, short enough that a cap's flank bends little over it.
_FOLLOW_COLUMNS = 20
# The flanks are not followed below this height (px): blur rounds the kink at the clamp there.
_FOOT_LOW_PX = 4.0
# A crossing hides part of the outline; where it would leave out most of the band, what is
# "off" is rather the curve's misfit (or no dome's outline): no cleaning.
_MIN_KEPT_SHARE = 0.5


Run = tuple[float, float, float]  # a run of columns left out: first and last u, lowest v (px)


@dataclass(frozen=True)
class SymmetricOutline:
    """v = sum(coef[k] w^k), w = ((u - axis_u_px) / half_px)^2: the outline's upper part (px).

    apex_px = coef[0] at the axis; apex_std_px and axis_std_px: the fit's standard errors (from
    its residuals, sigma_px); model_std_px: the apex's spread over the curve's degree (what an
    extrapolation over a hidden top is not sure of; ~0 where the top is seen).
    """

    axis_u_px: float
    axis_std_px: float
    coef: tuple[float, ...]
    half_px: float
    sigma_px: float
    apex_std_px: float
    points: int
    model_std_px: float = 0.0

    @property
    def apex_px(self) -> float:
        return float(self.coef[0])

    def predict(self, u_px: np.ndarray) -> np.ndarray:
        w = ((np.asarray(u_px, dtype=np.float64) - self.axis_u_px) / self.half_px) ** 2
        return np.polynomial.polynomial.polyval(w, self.coef)


@dataclass(frozen=True)
class Cleaned:
    """The outline with what crosses it left out: `kept` per input point; `runs` each run of
    columns left out (first and last u, its lowest v; px); `outline` the symmetric fit to what
    is kept."""

    kept: np.ndarray
    runs: tuple[Run, ...]
    outline: SymmetricOutline
    band: np.ndarray  # the points the outline was fitted on (kept, in its gentle upper part)


def fit_symmetric(
    u: np.ndarray, v: np.ndarray, axis_u_px: float, half_px: float, degree: int = 3
) -> SymmetricOutline | None:
    """Least squares of v = P(((u - u0) / half_px)^2) (P of `degree`), u0 by Gauss-Newton from
    axis_u_px; None when it does not converge or has too few points."""
    if u.size < max(_MIN_POINTS, 3 * (degree + 2)):
        return None
    u0 = float(axis_u_px)
    coef = np.zeros(degree + 1)
    inverse: np.ndarray = np.eye(degree + 2)
    for _ in range(12):
        s = (u - u0) / half_px
        w = s * s
        design = np.vander(w, degree + 1, increasing=True)
        coef = np.linalg.lstsq(design, v, rcond=None)[0]
        slope_w = np.polynomial.polynomial.polyval(w, np.polynomial.polynomial.polyder(coef))
        d_u0 = slope_w * (-2.0 * s / half_px)
        jacobian = np.column_stack((d_u0, design))
        residual = v - design @ coef
        try:
            inverse = np.linalg.inv(jacobian.T @ jacobian)
        except np.linalg.LinAlgError:
            return None
        step = inverse @ (jacobian.T @ residual)
        u0 += float(step[0])
        if not abs(u0 - axis_u_px) <= 0.5 * half_px:
            return None
        if abs(float(step[0])) < 1e-4:
            break
    s = (u - u0) / half_px
    design = np.vander(s * s, degree + 1, increasing=True)
    coef = np.linalg.lstsq(design, v, rcond=None)[0]
    residual = v - design @ coef
    dof = max(u.size - degree - 2, 1)
    sigma = math.sqrt(float(residual @ residual) / dof)
    covariance = inverse * sigma**2
    return SymmetricOutline(
        axis_u_px=u0,
        axis_std_px=math.sqrt(max(float(covariance[0, 0]), 0.0)),
        coef=tuple(float(c) for c in coef),
        half_px=half_px,
        sigma_px=sigma,
        apex_std_px=math.sqrt(max(float(covariance[1, 1]), 0.0)),
        points=int(u.size),
    )


def _band(u: np.ndarray, v: np.ndarray, height_px: float, usable: np.ndarray) -> np.ndarray:
    """The points of the outline's gentle upper part (by a quartic in u over it)."""
    band = usable & (v >= _BAND_SHARE * height_px)
    if np.count_nonzero(band) < _MIN_POINTS:
        return band
    uu, vv = u[band], v[band]
    half = max(float(np.ptp(uu)) / 2.0, 1e-9)
    centre = float(uu.mean())
    coef = np.polynomial.polynomial.polyfit((uu - centre) / half, vv, 4)
    slope = np.polynomial.polynomial.polyval((u - centre) / half, np.polynomial.polynomial.polyder(coef)) / half
    return band & (np.abs(slope) <= _GENTLE_SLOPE)


def _runs(u: np.ndarray, v: np.ndarray, off: np.ndarray) -> tuple[np.ndarray, tuple[Run, ...]]:
    """The off points widened by _WIDEN_COLUMNS columns along u (sorted), and their runs."""
    order = np.argsort(u)
    flags = off[order]
    if not flags.any():
        return off, ()
    kernel = np.ones(2 * _WIDEN_COLUMNS + 1)
    wide = np.convolve(flags.astype(np.float64), kernel, mode="same") > 0
    widened = np.zeros_like(off)
    widened[order] = wide
    index = np.flatnonzero(wide)
    breaks = np.flatnonzero(np.diff(index) > 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [index.size - 1]))
    us, vs = u[order], v[order]
    runs = []
    for a, b in zip(starts, ends):
        first, last = index[a], index[b] + 1
        # A stray column is no crossing; where the outline ends in the run (before its foot:
        # something hides the rest), its last columns curling off are.
        at_end = first == 0 or last == flags.size
        if np.count_nonzero(flags[first:last]) < _MIN_RUN_POINTS and not at_end:
            widened[order[first:last]] = False
            continue
        runs.append((float(us[first]), float(us[last - 1]), float(np.min(vs[first:last]))))
    return widened, tuple(runs)


def clean_outline(
    u: np.ndarray,
    v: np.ndarray,
    axis_u_px: float,
    height_px: float,
    limit_px: float = OFF_MIN_PX,
    low_px: float = _FOOT_LOW_PX,
) -> Cleaned | None:
    """Leave out the columns something crosses: off the outline's symmetric curve.

    The curve is fitted on the top (above 70 % of the height) first, then over the gentle band
    above 35 %, each time on the points within _OFF_SIGMAS robust sigmas (and limit_px: the
    edge's blur and the dome's size widen what a real outline strays by) of the last fit. A
    flank below the band is kept down to where it first leaves its own smooth continuation
    (`flank_breaks`, above low_px). Runs that come in mirrored pairs (the same |u - axis| on
    both flanks) are the curve's own misfit, not something crossing: kept. None when too little
    of the outline fits one curve.
    """
    band = _band(u, v, height_px, np.ones(u.size, dtype=bool))
    if np.count_nonzero(band) < _MIN_POINTS:
        return None
    half = max(float(np.ptp(u[band])) / 2.0, 1e-9)
    # The top first (where the flanks are least likely crossed), when both sides show there.
    kept = band & (v >= 0.7 * height_px)
    sides = min(np.count_nonzero(kept & (u < axis_u_px)), np.count_nonzero(kept & (u > axis_u_px)))
    if np.count_nonzero(kept) < _MIN_POINTS or sides < 12:
        kept = band.copy()
    fit = None
    for round_number in range(6):
        fit = fit_symmetric(u[kept], v[kept], axis_u_px if fit is None else fit.axis_u_px, half)
        if fit is None:
            return None
        residual = v - fit.predict(u)
        spread = 1.4826 * float(np.median(np.abs(residual[kept])))
        tolerance = max(_OFF_SIGMAS * spread, limit_px)
        grown = band & (np.abs(residual) <= tolerance)
        if round_number > 0 and np.array_equal(grown, kept):
            break
        kept = grown
    assert fit is not None
    if np.count_nonzero(kept) < max(_MIN_POINTS, _MIN_KEPT_SHARE * np.count_nonzero(band)):
        return None
    off = (band & ~kept) | flank_breaks(u, v, fit, band, height_px, low_px, max(_BREAK_PX, limit_px))
    _, runs = _runs(u, v, off)
    runs = _one_sided(runs, fit.axis_u_px)
    kept_all = outside_runs(u, runs)
    fit = fit_symmetric(u[kept_all & band], v[kept_all & band], fit.axis_u_px, half) or fit
    return Cleaned(kept_all, runs, fit, kept_all & band)


def outside_runs(u_px: np.ndarray, runs: tuple[Run, ...], margin_px: float = 0.0) -> np.ndarray:
    """True for each u (along the rim, px) more than margin_px outside every run."""
    clear = np.ones(np.shape(u_px), dtype=bool)
    for first, last, _ in runs:
        clear &= (u_px < first - margin_px) | (u_px > last + margin_px)
    return clear


def _one_sided(runs: tuple[Run, ...], axis_u_px: float) -> tuple[Run, ...]:
    """The runs without a mirrored partner: a run on the other flank covering half of its
    mirror image (of the shorter's length) makes both the curve's misfit."""
    mirrored: set[int] = set()
    for i, (a0, a1, _) in enumerate(runs):
        m0, m1 = 2.0 * axis_u_px - a1, 2.0 * axis_u_px - a0
        for j, (b0, b1, _) in enumerate(runs):
            if (a1 - axis_u_px) * (b1 - axis_u_px) >= 0:
                continue  # the same flank
            overlap = min(m1, b1) - max(m0, b0)
            if overlap > 0.5 * min(a1 - a0, b1 - b0):
                mirrored.update((i, j))
    return tuple(run for k, run in enumerate(runs) if k not in mirrored)


def flank_breaks(
    u: np.ndarray,
    v: np.ndarray,
    outline: SymmetricOutline,
    band: np.ndarray,
    height_px: float,
    low_px: float = _FOOT_LOW_PX,
    break_px: float = _BREAK_PX,
) -> np.ndarray:
    """Per point below the band, True from where its flank leaves a smooth continuation on down.

    Each flank below the band, followed from the band down (outwards in u), is fitted by a
    quadratic u -> v on the _FOLLOW_COLUMNS points before each; a point off its prediction by more than
    break_px (and half the local slope: a steep flank's column edges scatter along it; with
    break_px over _BREAK_PX, a blurred edge, the next point too, off that same prediction) ends
    the flank: it and every point further out below the band are marked. Points below low_px
    are not looked at (blur rounds the kink at the clamp; the foot's fit starts above).
    """
    marked = np.zeros(u.size, dtype=bool)
    window = _FOLLOW_COLUMNS
    for side in (-1.0, 1.0):
        inner = np.flatnonzero(side * (u - outline.axis_u_px) > 0)
        order = inner[np.argsort(side * u[inner])]  # from the axis outwards
        if order.size <= window:
            continue
        below = ~band[order] & (v[order] < _BAND_SHARE * height_px + 2.0)
        # Each point against a quadratic through the `window` points before it (batched).
        runs = np.lib.stride_tricks.sliding_window_view(order, window + 1)
        du = u[runs[:, :window]] - u[runs[:, window:]]
        design = np.stack((np.ones_like(du), du, du * du), axis=2)
        normal = np.einsum("nki,nkj->nij", design, design)
        rhs = np.einsum("nki,nk->ni", design, v[runs[:, :window]])
        try:
            coef = np.linalg.solve(normal, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            continue
        at = order[window:]
        check = below[window:] & (v[at] >= low_px)
        tolerance = break_px + 0.5 * np.abs(coef[:, 1])
        off = np.abs(v[at] - coef[:, 0]) > tolerance
        if break_px > _BREAK_PX:
            # A blurred flank's column edges scatter by a px or two, neighbours together over the
            # blur: a lone column off is noise; something crossing puts the next column off the
            # same continuation too. (A sharp edge's columns are sure to a few tenths of a px:
            # one column off is where the crossing, or the foot's curl, begins.)
            step = u[at[1:]] - u[at[:-1]]
            following = coef[:-1, 0] + coef[:-1, 1] * step + coef[:-1, 2] * step * step
            off[:-1] &= np.abs(v[at[1:]] - following) > tolerance[:-1]
            off[-1] = False
        bad = np.flatnonzero(check & off)
        if bad.size:
            start = window + int(bad[0])
            marked[order[start:][below[start:]]] = True
    return marked


def mirrored_foot(axis_u_px: float, axis_std_px: float, foot_u_px: float, foot_std_px: float) -> tuple[float, float]:
    """The hidden foot (u, px) as the seen one mirrored about the axis, and its standard error."""
    return 2.0 * axis_u_px - foot_u_px, math.hypot(foot_std_px, 2.0 * axis_std_px)


# The axis of a real outline is off its formal error by what makes the flanks unlike (the lit
# side's brighter grease, the light's falloff across the dome): a floor on it (px).
_AXIS_FLOOR_PX = 0.3


def footprint_around(
    cleaned: Cleaned,
    u: np.ndarray,
    v: np.ndarray,
    apex: ApexFit,
    flanks: dict[str, tuple[np.ndarray, np.ndarray]] | None,
    blur_px: float,
) -> tuple[Footprint | None, str]:
    """The footprint from the kept outline (u, v: the kept points), a hidden flank's foot the
    other one mirrored about the axis; with which was mirrored ("left", "right" or "").

    A flank is hidden when a run left out reaches below the foot band's top (+ 10 px) on its
    side, or its foot cannot be fitted. Both hidden: the two feet fitted as they are (on the
    kept points), or None.
    """
    band = foot_band_px(apex)
    if band is None:
        return None, ""
    axis = cleaned.outline.axis_u_px
    axis_std = math.hypot(cleaned.outline.axis_std_px, _AXIS_FLOOR_PX)
    feet: list[tuple[float, float] | None] = []
    hidden: list[bool] = []
    for left in (True, False):
        runs = [run for run in cleaned.runs if (run[1] < axis if left else run[0] > axis)]
        # (10 px over the band's top: the rows' flank points a steep flank's foot is fitted on reach
        # that high, detect._steep_flanks; a crossing there moves the foot too.)
        low_runs = any(run[2] < band[1] + 10.0 for run in runs)
        foot = None if low_runs else fit_foot(u, v, apex, left, flanks, blur_px)
        feet.append(foot)
        hidden.append(foot is None)
    if all(hidden):  # both flanks: nothing to mirror, the feet as they are (the lopsided test guards)
        return fit_footprint(u, v, apex, flanks, blur_px), ""
    if not any(hidden):
        (left_u, left_std), (right_u, right_std) = feet  # type: ignore[misc]
        return Footprint(left_u, right_u, math.hypot(left_std, right_std, FOOTPRINT_SYSTEMATIC_PX)), ""
    seen_left = not hidden[0]
    seen = feet[0] if seen_left else feet[1]
    assert seen is not None
    other, other_std = mirrored_foot(axis, axis_std, *seen)
    left_u, right_u = (seen[0], other) if seen_left else (other, seen[0])
    if not right_u > left_u:
        return None, ""
    # width = 2 |foot - axis|: twice the seen foot's and the axis' errors.
    width_std = 2.0 * math.hypot(seen[1], axis_std)
    return Footprint(left_u, right_u, math.hypot(width_std, FOOTPRINT_SYSTEMATIC_PX)), (
        "right" if seen_left else "left"
    )


def feet_past(
    u: np.ndarray, v: np.ndarray, apex: ApexFit, limit_px: float, low_px: float, blur_px: float = 0.0
) -> tuple[Footprint, tuple[float, float] | None] | None:
    """The footprint with what crosses the outline left out (`clean_outline`), a hidden flank's
    foot the other one mirrored (`footprint_around`), and the hidden flank's columns (u px, an
    open-ended span from the crossing's inner end outwards: what crosses the flank there may
    hide the dome's lower edge too); None when nothing is left out (the footprint is then
    `fit_footprint`'s) or too little is left."""
    cleaned = clean_outline(u, v, apex.u_px, apex.height_px, limit_px, low_px)
    if cleaned is None or not cleaned.runs:
        return None
    keep = cleaned.kept
    footprint, mirrored = footprint_around(cleaned, u[keep], v[keep], apex, None, blur_px)
    if footprint is None:
        return None
    axis = cleaned.outline.axis_u_px
    if mirrored == "left":
        inner = max(run[1] for run in cleaned.runs if run[1] < axis)
        return footprint, (-math.inf, inner)
    if mirrored == "right":
        inner = min(run[0] for run in cleaned.runs if run[0] > axis)
        return footprint, (inner, math.inf)
    return footprint, None


def where(cleaned: Cleaned, rim: RimLine, offset_px: tuple[int, int]) -> str:
    """Say where the outline was crossed: the frame's columns of each run left out."""
    spans = []
    for first, last, _ in cleaned.runs:
        x0, _ = rim.from_rim(first, 0.0)
        x1, _ = rim.from_rim(last, 0.0)
        spans.append(f"{x0 + offset_px[0]:.0f}-{x1 + offset_px[0]:.0f}")
    return f"something crosses the dome's outline at columns {', '.join(spans)} px"


# ---- a cable behind the top: a thin, straight dark band across the backdrop ----------------

# A cable is a dark run (on the coarse dark mask) at most this share of the frame's height
# thick, the first from the frame's top in its column, on one straight line over this share
# of the frame's width; its band is the runs' thickness and one coarse px of blur either side.
_CABLE_THICK_SHARE = 0.05
_CABLE_SPAN_SHARE = 0.25
_CABLE_SLOPE = 0.2
_CABLE_LINE_PX = 1.5  # coarse px: the runs' centres on the line


@dataclass(frozen=True)
class Cable:
    """A dark band crossing the view (full-resolution px): centre row y0_px + slope (x - x0_px),
    half_px its half thickness (its edges' blur included)."""

    x0_px: float
    y0_px: float
    slope: float
    half_px: float

    def centre_at(self, x_px: np.ndarray | float) -> np.ndarray:
        return self.y0_px + self.slope * (np.asarray(x_px, dtype=np.float64) - self.x0_px)

    def erased(self, ratio: np.ndarray, factor: int) -> np.ndarray:
        """The coarse frame / backdrop ratio with the band set to the backdrop's (1)."""
        height, width = ratio.shape
        x = (np.arange(width) + 0.5) * factor
        centre = self.centre_at(x) / factor
        rows = (np.arange(height) + 0.5)[:, None]
        out = ratio.copy()
        out[np.abs(rows - centre[None, :]) <= self.half_px / factor + 1.0] = 1.0
        return out

    def where(self, offset_px: tuple[int, int]) -> str:
        """Say where the band crosses (the frame's px)."""
        return (
            f"a dark band {2.0 * self.half_px:.0f} px thick (a cable?) crosses the dome's top at row"
            f" {self.y0_px + offset_px[1]:.0f} (column {self.x0_px + offset_px[0]:.0f}, slope {self.slope:+.3f})"
        )

    def hides(self, x_px: np.ndarray, y_px: np.ndarray, margin_px: float) -> np.ndarray:
        """True for the points (full-resolution px) within the band or margin_px below it: the
        outline there is the cable's edge, or pulled by it."""
        offset = np.asarray(y_px, dtype=np.float64) - self.centre_at(x_px)
        return offset <= self.half_px + margin_px


def find_cable(ratio: np.ndarray, factor: int, threshold: float) -> Cable | None:
    """The thin straight dark band on the coarse ratio (frame / backdrop), or None.

    Per column the first dark run from the top (ratio below `threshold`); runs thinner than
    _CABLE_THICK_SHARE of the height are the cable's candidates; the line (slope within
    +-_CABLE_SLOPE) that most of their centres lie on must hold such runs over
    _CABLE_SPAN_SHARE of the width (a pipe's cut line or a flat membrane spans the pipe only).
    """
    height, width = ratio.shape
    dark = ratio < threshold
    has = dark.any(axis=0)
    top = np.argmax(dark, axis=0)
    below = ~dark & (np.arange(height)[:, None] >= top[None, :])
    end = np.where(below.any(axis=0), np.argmax(below, axis=0), height)
    thick = end - top
    thin = has & (thick <= max(2.0, _CABLE_THICK_SHARE * height)) & (end < height) & (top > 0)
    if np.count_nonzero(thin) < _CABLE_SPAN_SHARE * width:
        return None
    cols = np.arange(width, dtype=np.float64)
    centre = 0.5 * (top + end)
    best: tuple[int, float, float] | None = None
    for slope in np.linspace(-_CABLE_SLOPE, _CABLE_SLOPE, 41):
        level = centre - slope * (cols - width / 2.0)
        histogram = np.bincount(np.clip(np.rint(level[thin]).astype(np.int64), 0, None))
        mode = int(np.argmax(histogram))
        count = int(np.count_nonzero(thin & (np.abs(level - mode) <= _CABLE_LINE_PX)))
        if best is None or count > best[0]:
            best = (count, float(slope), float(mode))
    assert best is not None
    most, line_slope, line_level = best
    on = thin & (np.abs(centre - line_slope * (cols - width / 2.0) - line_level) <= _CABLE_LINE_PX)
    if most < _CABLE_SPAN_SHARE * width:
        return None
    # Refined on its columns: a least-squares line through the runs' centres.
    fitted_slope, offset = np.polyfit(cols[on], centre[on], 1)
    f = float(factor)
    half = 0.5 * float(np.median(thick[on])) * f + f  # + a coarse px of blur either side
    x0 = width / 2.0 * f
    # Row r of the coarse mask spans full-resolution rows r f .. (r + 1) f; a run's centre
    # (top + end) / 2 in coarse rows is that many full-resolution rows x f.
    return Cable(x0, (offset + fitted_slope * width / 2.0) * f, float(fitted_slope), half)


def cable_on_top(cable: Cable, top_rows_px: np.ndarray, columns_px: np.ndarray, factor: int) -> bool:
    """True when the band lies on the located cap's top: the cap's highest rows are within a
    few coarse px under the band (the band took the top away), not far below or in its middle."""
    apex = int(np.argmin(top_rows_px))
    gap = float(top_rows_px[apex]) - float(cable.centre_at(float(columns_px[apex])) + cable.half_px)
    # (The band as erased reaches a coarse px past half_px, so the cut cap's top starts about a
    # coarse px under it; two coarse px either side for the mask's rounding of both edges.)
    return -factor <= gap <= 3.0 * factor


def apex_from_outline(u: np.ndarray, v: np.ndarray, cleaned: Cleaned) -> ApexFit | None:
    """The apex where the top itself is hidden: the symmetric curve's value on the axis.

    Its standard error is the fit's (fewer points, extrapolated over the hidden top) and the
    spread of that value over the curve's degree (2 to 4 in w: what the extrapolation is not
    sure of). Both flanks must be seen above half the height (12 points each). Returned as the
    equivalent polynomial in t = (u - axis) / half (even powers) for the apex's curvature.
    """
    outline = cleaned.outline
    band = cleaned.band
    uu, vv = u[band], v[band]
    high = vv >= 0.5 * outline.apex_px
    for side in (uu < outline.axis_u_px, uu > outline.axis_u_px):
        if np.count_nonzero(side & high) < 12:
            return None
    values = []
    for degree in (2, 4):
        other = fit_symmetric(uu, vv, outline.axis_u_px, outline.half_px, degree)
        if other is None:
            return None
        values.append(other.apex_px)
    model = max(abs(value - outline.apex_px) for value in values)
    coef = [0.0] * (2 * len(outline.coef) - 1)
    for k, c in enumerate(outline.coef):
        coef[2 * k] = c
    std = math.hypot(outline.apex_std_px, model)
    return ApexFit(
        outline.apex_px,
        outline.axis_u_px,
        std,
        outline.sigma_px,
        outline.points,
        tuple(coef),
        outline.axis_u_px,
        outline.half_px,
    )


def gap_middle(u: np.ndarray, v: np.ndarray) -> float:
    """The axis where a band hid the top: the median midpoint of the two flanks at the heights
    both show (each flank's u interpolated at 20 heights), either side of the widest gap in u
    among the outline's upper half (its middle when the flanks share no heights)."""
    high = np.sort(u[v >= 0.5 * float(np.max(v))])
    if high.size < 2:
        return float(np.median(u))
    widest = int(np.argmax(np.diff(high)))
    middle = 0.5 * float(high[widest] + high[widest + 1])
    left, right = u < middle, u > middle
    if np.count_nonzero(left) < 8 or np.count_nonzero(right) < 8:
        return middle
    low = max(0.5 * float(np.max(v)), float(np.min(v[left])), float(np.min(v[right])))
    top = min(float(np.max(v[left])), float(np.max(v[right])))
    if not top > low:
        return middle
    heights = np.linspace(low, top, 20)  # (the median over 20 heights: a crossing at a few is outvoted)
    sides = []
    for side in (left, right):
        order = np.argsort(v[side])
        sides.append(np.interp(heights, v[side][order], u[side][order]))
    return float(np.median(0.5 * (sides[0] + sides[1])))


# ---- a tool reaching in from the frame's border onto the dome --------------------------------

# The darker region must stay this many coarse px clear of the frame's borders: a dome whose
# edge only blurs away from the border at a darker threshold is clipped, not crossed.
_CLEAR_OF_BORDER = 3


def clear_of_what_reaches_in(
    region: locate.Region,
    small: np.ndarray,
    ratio: np.ndarray,
    light: np.ndarray,
    factor: int,
    thresholds: tuple[float, ...],
) -> locate.Region:
    """A dark region that runs into the frame's top or sides, looked at again at the darker
    thresholds alone (coarse frame `small`, its `ratio` to the backdrop `light`, as
    `locate.find_dome`).

    Tweezers or a tool reaching onto a flank from above or the side are darker than the
    backdrop but lighter than the grease (the darkest thing in the frame): at the first
    threshold they join the dome and the two run into the border; at a darker one the dome
    stands alone, clear of it. A dome that is itself cut by the border stays cut at every
    threshold: then (or when no darker cap is found) `region` is returned as it was.
    """
    if len(thresholds) < 2:
        return region
    darker = locate.find_dome(small, ratio, light, factor, thresholds[1:])
    if darker is None or darker.touches_top or darker.touches_left or darker.touches_right:
        return region
    margin = _CLEAR_OF_BORDER * factor
    width = small.shape[1] * factor
    clear = darker.apex_row_px >= margin and darker.first_px >= margin and darker.last_px <= width - margin
    return darker if clear else region
