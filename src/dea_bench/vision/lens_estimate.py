"""The lens's radial distortion k1 estimated from the frame itself: the pipe's walls.

The pipe's two walls below the clamp (its outer silhouette, tangents of a cylinder) are
straight lines in 3-D, and perspective keeps them straight: in the frame they bend only
through the lens. With the one-parameter radial model about the frame's centre (the
principal point taken there, as docs/vision.md says), OpenCV's

    p_d = c + (p - c) (1 + k1 |p - c|^2 / f^2),   f = the frame's half diagonal (px)

(scenegen's lens; `radial_lens` gives it as a `Lens`), k1 is the value for which the walls'
edge points (walls.py `wall_bend`), corrected, lie on two straight lines. Each line has its
own offset and slope (the walls need not be parallel in the frame: perspective converges
them), k1 is shared: a Gauss-Newton fit of five parameters, k1's standard error from the
residuals (inflated for their correlation along the wall: a row's edge shares its blur,
JPEG block and texture with the next rows) and a floor for what bows a wall without a lens
(light falloff and vignetting across the rows pull the edge by a smooth amount:
`FLOOR_BOW_PX` of sagitta, through the wall's own sensitivity d(sagitta)/dk1). Each wall
alone gives k1 too: the two must agree (a wall bent by a tube against it, or a shadow,
bends alone), else k1 is not pinned and the frame stays `distorted`.

Where the pipe stands off-centre with one wall beyond the frame's edge (walls.py
`one_wall_bend`), that wall alone gives k1 (its offset, slope and k1: three parameters, the
same floor); nothing checks it against another wall, so the dome's own symmetry is the
second witness: a lens off-centre stretches one flank more than the other (the footprint
lopsided is what asked the wall), and corrected for the right lens the footprint's centre is
back on the apex (ONE_WALL_LOPSIDED_PX), else the frame stays flagged.

A wall near the frame's centre column hardly bends (its sagitta grows with its distance
from the centre): there k1 is poorly pinned, and its standard error says so.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dea_bench.core.lens import Lens
from dea_bench.vision import edges
from dea_bench.vision.detect import Setting, detect, uncertain
from dea_bench.vision.lens import correction
from dea_bench.vision.result import Geometry, ProfileMeasurement
from dea_bench.vision.walls import one_wall_bend, wall_bend

# A wall's bow that no lens makes (light falloff, vignetting across its rows), px of sagitta:
# the smallest bow walls.py takes for a lens's (MIN_BOW_PX = 0.5) is 3 of these.
FLOOR_BOW_PX = 0.15
# The walls' own k1 must agree within this many standard errors of their difference.
_AGREE_SIGMAS = 3.0
_MIN_POINTS = 60
_MAX_K1 = 0.5  # beyond this the one-parameter model is no camera's (a fisheye needs another)
_ITERATIONS = 4
_STEP = 1e-4  # k1's step for the numerical derivative of the correction
_SENSITIVITY_STEP = 1e-3  # ...and of the apex's
# The pipe's walls reach up to the clamp line (the outer circle's ellipse ends on its major
# axis, seen from above or below): walls.py searches them from ~5 px under the rim found, and
# finds both from its first rows (a chamfer or a blurred corner hides one wall's first few).
# Both beginning more than this far under those rows: the rim found is above the pipe's top.
WALL_TOP_PX = 4.0
# One wall alone (the other beyond the frame's edge) cannot be checked against the other: the
# dome's symmetry is the second witness. Corrected for the lens, its footprint's centre lies on
# the apex to the fits' errors (the feet's ~0.3-0.7 px each, the apex's column a few tenths):
# 2 px is some 3 of their standard errors; a lens 0.1 off at the frame's edge moves it ~15 px.
ONE_WALL_LOPSIDED_PX = 2.0
_WALL_START_PX = 5.0  # where walls.py starts under the rim at the dome's axis (3 px + 2 rows)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LensEstimate:
    """k1 from the walls, its standard error, each wall's own k1 and standard error (left,
    right), the points used and their rms about the corrected straight lines (px)."""

    k1: float
    k1_std: float
    walls_k1: tuple[float, float]
    walls_k1_std: tuple[float, float]
    points: int
    residual_px: float
    width_px: int
    height_px: int
    below_rim_px: float = 0.0  # how far under the first rows searched both walls' edges begin
    k2_alone: float = 0.0  # the k2-only model (r^4) the same walls give: the model's alternative
    walls: int = 2  # 1: the other wall beyond the frame's edge (walls.one_wall_bend)

    @property
    def agree(self) -> bool:
        """True when the two walls' own k1 agree (both bent by one radial lens); with one wall,
        True (measure_with_estimate asks the corrected dome's symmetry instead)."""
        if self.walls == 1:
            return True
        difference = abs(self.walls_k1[0] - self.walls_k1[1])
        return difference <= _AGREE_SIGMAS * math.hypot(*self.walls_k1_std)

    @property
    def pinned(self) -> bool:
        """True when k1 is measured: the walls agree and k1 is a camera's."""
        return self.agree and abs(self.k1) <= _MAX_K1 and math.isfinite(self.k1_std)

    @property
    def lens(self) -> Lens:
        """The estimated lens (OpenCV's model, k1 only, about the frame's centre)."""
        return radial_lens(self.k1, self.width_px, self.height_px)


def radial_lens(k1: float, width_px: int, height_px: int) -> Lens:
    """The one-parameter radial lens about the centre of a width x height frame, normalised by
    its half diagonal (OpenCV's pixel coordinates: the centre is ((w - 1) / 2, (h - 1) / 2))."""
    half_diagonal = math.hypot(width_px / 2.0, height_px / 2.0)
    return Lens(half_diagonal, half_diagonal, width_px / 2.0 - 0.5, height_px / 2.0 - 0.5, k1=float(k1))


def _undistort(
    x: np.ndarray, y: np.ndarray, k1: float, centre: tuple[float, float], norm: float, power: int = 2
) -> tuple:
    """The corrected points of distorted (x, y) (px, about `centre`) for k1: Newton on
    r_u (1 + k1 r_u^power) = r_d, in units of `norm` (power 4: the k2-only model)."""
    dx, dy = (x - centre[0]) / norm, (y - centre[1]) / norm
    rd = np.hypot(dx, dy)
    ru = rd.copy()
    for _ in range(8):
        ru -= (ru * (1.0 + k1 * ru**power) - rd) / (1.0 + (power + 1) * k1 * ru**power)
    scale = np.divide(ru, rd, out=np.ones_like(rd), where=rd > 0)
    return centre[0] + dx * scale * norm, centre[1] + dy * scale * norm


def _fit(
    walls: Sequence[tuple[np.ndarray, np.ndarray]], centre: tuple[float, float], norm: float, power: int = 2
) -> tuple[float, float, float, int] | None:
    """k1, its standard error, the residuals' rms (px) and the point count of one joint fit."""
    k1 = 0.0
    n_walls = len(walls)
    for _ in range(_ITERATIONS):
        rows, rhs, residuals, columns = [], [], [], []
        for index, (x, y) in enumerate(walls):
            xu, yu = _undistort(x, y, k1, centre, norm, power)
            xp, yp = _undistort(x, y, k1 + _STEP, centre, norm, power)
            xm, ym = _undistort(x, y, k1 - _STEP, centre, norm, power)
            jx, jy = (xp - xm) / (2 * _STEP), (yp - ym) / (2 * _STEP)
            t = yu - float(np.mean(yu))
            slope, offset = np.polyfit(t, xu, 1)
            # x_u - (a + b t) = 0; its change with k1 (t moves with y_u: b dy_u/dk1).
            design = np.zeros((x.size, 2 * n_walls + 1))
            design[:, 2 * index] = 1.0
            design[:, 2 * index + 1] = t
            design[:, -1] = -(jx - slope * jy)
            rows.append(design)
            rhs.append(xu - (offset + slope * t))
            residuals.append(xu - (offset + slope * t))
            columns.append(jx - slope * jy)
        a = np.vstack(rows)
        b = np.concatenate(rhs)
        solution, *_ = np.linalg.lstsq(a, b, rcond=None)
        k1 += float(solution[-1])
        if abs(float(solution[-1])) < 1e-7:
            break
    residual = np.concatenate(residuals)
    dof = residual.size - (2 * n_walls + 1)
    if dof < _MIN_POINTS // 2:
        return None
    variance = float(np.sum(residual**2)) / dof
    try:
        cov = np.linalg.inv(a.T @ a) * variance
    except np.linalg.LinAlgError:
        return None
    inflation = max(_correlation_inflation(r) for r in _split(residual, [w[0].size for w in walls]))
    std = math.sqrt(max(float(cov[-1, -1]), 0.0)) * inflation
    # The floor: a bow of FLOOR_BOW_PX on the most sensitive wall, in k1.
    sensitivity = max(_sagitta(c) for c in columns)
    floor = FLOOR_BOW_PX / sensitivity if sensitivity > 0 else math.inf
    return k1, math.hypot(std, floor), math.sqrt(variance), residual.size


def _split(values: np.ndarray, sizes: list[int]) -> list[np.ndarray]:
    return list(np.split(values, np.cumsum(sizes)[:-1]))


def _sagitta(change: np.ndarray) -> float:
    """The sagitta (px per unit k1) of a wall's correction along its rows: how far its middle
    moves against the chord through its ends."""
    if change.size < 3:
        return 0.0
    t = np.linspace(-0.5, 0.5, change.size)
    coef = np.polyfit(t, change, 2)
    return abs(float(coef[0])) / 4.0


def _correlation_inflation(residual: np.ndarray, lags: int = 12) -> float:
    """sqrt(1 + 2 sum rho_k): how much correlated residuals widen a fitted value's error."""
    r = residual - float(np.mean(residual))
    power = float(np.dot(r, r))
    if power <= 0 or r.size <= 2 * lags:
        return 1.0
    rho = [float(np.dot(r[:-k], r[k:])) / power for k in range(1, lags + 1)]
    return math.sqrt(max(1.0, 1.0 + 2.0 * sum(max(value, 0.0) for value in rho)))


def estimate_k1(walls: Sequence[tuple[np.ndarray, np.ndarray]], width_px: int, height_px: int) -> LensEstimate | None:
    """k1 of the lens from the two walls' edge points (x, y in the frame's continuous pixels,
    in which pixel (row j, col i) covers [i, i + 1) x [j, j + 1)), or from one wall's (the
    other beyond the frame's edge); None with fewer than _MIN_POINTS on either wall."""
    if len(walls) not in (1, 2) or any(np.asarray(x).size < _MIN_POINTS for x, _ in walls):
        return None
    # OpenCV's coordinates (a pixel's centre is its index) about the frame's centre.
    points = [(np.asarray(x, dtype=np.float64) - 0.5, np.asarray(y, dtype=np.float64) - 0.5) for x, y in walls]
    centre = (width_px / 2.0 - 0.5, height_px / 2.0 - 0.5)
    norm = math.hypot(width_px / 2.0, height_px / 2.0)
    joint = _fit(points, centre, norm)
    if len(points) == 1:
        quartic = _fit(points, centre, norm, power=4)
        if joint is None or quartic is None:
            return None
        k1, std, rms, count = joint
        return LensEstimate(
            k1, std, (k1, k1), (std, std), count, rms, width_px, height_px, k2_alone=quartic[0], walls=1
        )
    left = _fit(points[:1], centre, norm)
    right = _fit(points[1:], centre, norm)
    quartic = _fit(points, centre, norm, power=4)
    if joint is None or left is None or right is None or quartic is None:
        return None
    return LensEstimate(
        joint[0],
        joint[1],
        (left[0], right[0]),
        (left[1], right[1]),
        joint[3],
        joint[2],
        width_px,
        height_px,
        k2_alone=quartic[0],
    )


def estimate_from_walls(gray: np.ndarray, geometry: Geometry, width_px: int, height_px: int) -> LensEstimate | None:
    """k1 from the pipe's walls beside a measured dome (`geometry`: its rim and feet, in the
    searched region `gray` of a width x height frame); None where the walls do not show."""
    if geometry.feet_u_px is None:
        return None
    left_u, right_u = geometry.feet_u_px
    centre_x, _ = geometry.rim.from_rim(0.5 * (left_u + right_u), 0.0)
    x0, y0 = geometry.offset_px
    half, frame_centre_x = 0.5 * (right_u - left_u), width_px / 2.0 - x0
    bend = wall_bend(gray, geometry.rim, float(centre_x), half, frame_centre_x)
    if bend is None:  # the other wall beyond the frame's edge?
        bend = one_wall_bend(gray, geometry.rim, float(centre_x), half, frame_centre_x)
    if bend is None or not bend.points_px:
        return None
    estimate = estimate_k1([(x + x0, y + y0) for x, y in bend.points_px], width_px, height_px)
    if estimate is None:
        return None
    below = min(float(np.min(y)) for _, y in bend.points_px) - bend.start_row_px
    return replace(estimate, below_rim_px=below)


def _lopsided_px(geometry: Geometry) -> float:
    """The footprint's centre against the apex, along the rim (px; nan without feet)."""
    if geometry.feet_u_px is None:
        return math.nan
    return 0.5 * (geometry.feet_u_px[0] + geometry.feet_u_px[1]) - geometry.apex.u_px


def _log_ratio(xu: np.ndarray, yu: np.ndarray) -> float:
    """ln(the apex's height above the line through the feet / the feet's distance) of the
    points (apex, left foot, right foot)."""
    chord = np.array([xu[2] - xu[1], yu[2] - yu[1]])
    width = float(np.hypot(*chord))
    height = abs(float(chord[0] * (yu[0] - yu[1]) - chord[1] * (xu[0] - xu[1]))) / max(width, 1e-9)
    return math.log(max(height, 1e-9) / max(width, 1e-9))


def _key_points(geometry: Geometry, lens: Lens) -> tuple[np.ndarray, np.ndarray] | None:
    """The apex and the feet of a measurement on the frame corrected for `lens`, where the
    camera showed them (OpenCV's coordinates)."""
    feet = geometry.feet_x()
    if feet is None or geometry.feet_u_px is None:
        return None
    y0 = geometry.offset_px[1]
    feet_y = [float(geometry.rim.from_rim(u, 0.0)[1]) + y0 for u in geometry.feet_u_px]
    apex_x, apex_y = geometry.apex_point()
    xs = np.array([apex_x, feet[0], feet[1]]) - 0.5
    ys = np.array([apex_y, feet_y[0], feet_y[1]]) - 0.5
    return lens.distort(xs, ys)


def model_share(geometry: Geometry, lens: Lens, k2_alone: float) -> float:
    """How much the apex (relative) differs when the walls' bend is taken as the k2-only lens
    instead of the k1-only one: both straighten the walls, they differ on the dome."""
    points = _key_points(geometry, lens)
    if points is None:
        return 0.0
    centre = (lens.cx_px, lens.cy_px)
    one = _log_ratio(*_undistort(points[0], points[1], lens.k1, centre, lens.fx_px))
    other = _log_ratio(*_undistort(points[0], points[1], k2_alone, centre, lens.fx_px, power=4))
    return abs(math.expm1(other - one))


def apex_sensitivity(geometry: Geometry, lens: Lens) -> float:
    """d ln(apex) / d k1 of a measurement made on the frame corrected for `lens` (per unit k1):
    the apex is its height above the line through the feet, against the feet's distance (the
    scale), and each of those points moves with k1 as the lens's correction moves it. (To first
    order the maximum of a curve moved by a smooth field moves as its top point does.)"""
    points = _key_points(geometry, lens)
    if points is None:
        return 0.0
    centre = (lens.cx_px, lens.cy_px)
    ratios = [
        _log_ratio(*_undistort(points[0], points[1], k1, centre, lens.fx_px))
        for k1 in (lens.k1 - _SENSITIVITY_STEP, lens.k1 + _SENSITIVITY_STEP)
    ]
    return (ratios[1] - ratios[0]) / (2.0 * _SENSITIVITY_STEP)


def measure_with_estimate(image: np.ndarray, result: ProfileMeasurement, setting: Setting) -> ProfileMeasurement:
    """A frame found `distorted` without a lens given, measured again on the frame corrected
    for the lens its walls give (when they pin k1), k1's error carried into the apex's (the
    budget's view term); else `result`, its detail saying why the walls do not pin k1.

    image: the whole frame (gray or BGR); result: its measurement without a lens; setting: the
    measurement's (its lens None)."""
    if result.geometry is None or setting.lens is not None:
        return result
    array = np.asarray(image)
    height_px, width_px = array.shape[:2]
    gray = edges.to_gray(array)
    x0, y0 = setting.offset_px
    x1, y1 = (setting.roi_px[2], setting.roi_px[3]) if setting.roi_px is not None else (width_px, height_px)
    estimate = estimate_from_walls(gray[y0:y1, x0:x1], result.geometry, width_px, height_px)
    if estimate is None or not estimate.pinned:
        why = "; the walls do not pin the lens's k1" + (
            f" (left {estimate.walls_k1[0]:+.3f} +- {estimate.walls_k1_std[0]:.3f}, right"
            f" {estimate.walls_k1[1]:+.3f} +- {estimate.walls_k1_std[1]:.3f}: they disagree)"
            if estimate is not None
            else ""
        )
        return replace(result, detail=result.detail + why)
    if estimate.below_rim_px > WALL_TOP_PX:
        why = (
            f"the pipe's walls begin {estimate.below_rim_px + _WALL_START_PX:.0f} px below the rim found: that is"
            " not the clamp (the grease stopping short of it?); give rim_row_px and metres_per_pixel"
        )
        return replace(result, quality="no_rim", apex_deflection_m=None, apex_uncertainty_m=None, detail=why)
    lens = estimate.lens
    corrected_setting = replace(setting, lens=lens)
    region = correction(lens, width_px, height_px).frame(gray)[y0:y1, x0:x1]
    again = detect(region, corrected_setting)
    walls = "the pipe's walls" if estimate.walls == 2 else "the pipe's one wall in the frame"
    said = f"the lens estimated from {walls}, k1 = {estimate.k1:+.4f} +- {estimate.k1_std:.4f}"
    log.debug("%s: %s", said, again.quality)
    if again.quality == "distorted":
        return replace(again, detail=f"{again.detail} ({said}; the walls still bend corrected for it)")
    if again.apex_px is None or again.geometry is None:
        return again.noted(f"measured with {said}")
    lopsided = _lopsided_px(again.geometry)
    if estimate.walls == 1 and not abs(lopsided) <= ONE_WALL_LOPSIDED_PX:
        why = (
            f"{result.detail} ({said}; corrected for it the footprint's centre is"
            f" still {lopsided:+.1f} px from the apex: that wall does not pin the lens)"
        )
        return replace(result, detail=why)
    # k1's error, and the model's: the k2-only lens straightens the same walls; half the
    # apex's difference between the two is what the walls cannot tell (a real lens has both).
    lens_share = math.hypot(
        abs(apex_sensitivity(again.geometry, lens)) * estimate.k1_std,
        0.5 * model_share(again.geometry, lens, estimate.k2_alone),
    )
    lens_px = lens_share * abs(again.apex_px)
    fields: dict[str, Any] = {
        "apex_uncertainty_px": math.hypot(again.apex_uncertainty_px or 0.0, lens_px),
        "detail": "; ".join(p for p in (again.detail, f"measured with {said} ({lens_px:.2f} px in the apex)") if p),
    }
    if again.budget is not None and again.apex_deflection_m is not None:
        lens_m = lens_share * abs(again.apex_deflection_m)
        budget = replace(again.budget, view_m=math.hypot(again.budget.view_m, lens_m))
        fields.update(budget=budget, apex_uncertainty_m=budget.total_m)
    measured = replace(again, **fields)
    if measured.quality != "ok" or measured.metres_per_pixel is None or measured.budget is None:
        return measured
    mpp = measured.metres_per_pixel
    b = measured.budget
    parts = {  # the budget's terms, px (as detect's)
        f"{said} (give the [camera] lens: dea-bench calibrate-camera)": lens_px,
        "the perspective at this elevation, the camera's distance unknown (give [camera] distance_m)": math.sqrt(
            max(b.view_m**2 - lens_m**2, 0.0)
        )
        / mpp,
        "the footprint's extrapolation to the rim, the scale (give metres_per_pixel)": b.scale_m / mpp,
        "the rim line (give rim_row_px)": b.rim_m / mpp,
        "the top's fit (noise, blur, something on the outline)": math.hypot(b.fit_m, b.floor_m) / mpp,
    }
    return uncertain(measured, parts)
