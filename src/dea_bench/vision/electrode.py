"""Measure the dark electrode rectangle of a uniaxial DEA strip: width and height, sub-pixel.

The camera looks at the strip face on; the carbon-grease electrode is a dark rectangle on
the lighter strip and background. Coordinates are continuous image coordinates: pixel
(row j, col i) covers [i, i+1) x [j, j+1), as in `dea_bench.simulators.scene`.

Method: a coarse mask (Otsu, repeated after dividing out a fitted quadratic illumination,
so gradient lighting does not merge a dark corner with the electrode); the largest dark
component of a half-size image gives the rough rectangle; then each side is located to
sub-pixel in an edge profile (the mean of the rows, or columns, across the middle 70 % of
the rectangle, which averages the noise down): a least-squares fit, in a window around
the edge, of a Gaussian-blurred step averaged over square pixels, on a linear level (the
lighting). Each side gets a 1-sigma error from the fit. The rectangle is assumed
axis-aligned (a tilt of theta lengthens a side by a fraction ~theta^2/2).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit
from scipy.special import erf

log = logging.getLogger(__name__)

QUALITIES = ("ok", "no_electrode", "clipped", "weak_edge")

# A side whose position is known worse than this is not a measurement of a ~1e-3 strain.
MAX_EDGE_UNCERTAINTY_PX = 0.1
# The dark step must be this fraction of the local light level: a shadow is not an electrode.
MIN_RELATIVE_CONTRAST = 0.15
MIN_AREA_FRACTION = 0.002
MODEL_FLOOR_PX = 0.01


@dataclass(frozen=True)
class ElectrodeMeasurement:
    """The electrode rectangle in px: sides, sizes, their 1-sigma uncertainties, and a quality.

    `width_px` is the horizontal size (x, columns), `height_px` the vertical size (y, rows).
    For a quality other than "ok" the sizes are the coarse ones (or NaN without an electrode).
    """

    width_px: float
    height_px: float
    width_uncertainty_px: float
    height_uncertainty_px: float
    left_px: float
    right_px: float
    top_px: float
    bottom_px: float
    contrast: float
    quality: str
    detail: str = ""

    @property
    def ok(self) -> bool:
        """True when the quality is "ok"."""
        return self.quality == "ok"


def _no_electrode(detail: str) -> ElectrodeMeasurement:
    nan = float("nan")
    return ElectrodeMeasurement(nan, nan, nan, nan, nan, nan, nan, nan, 0.0, "no_electrode", detail)


def _to_gray(image: np.ndarray) -> np.ndarray:
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[2] == 3:
        array = cv2.cvtColor(array.astype(np.uint8), cv2.COLOR_BGR2GRAY)
    elif array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim != 2 or min(array.shape) < 16:
        raise ValueError(f"expected a 2-D gray or BGR image of at least 16x16 px, got shape {array.shape}")
    return array.astype(np.float64)


def _otsu_dark(image: np.ndarray) -> np.ndarray:
    """Return the mask of the darker Otsu class of a float image (rescaled to 8 bits)."""
    low, high = float(np.min(image)), float(np.max(image))
    if not (high - low > 1e-9):
        return np.zeros(image.shape, dtype=bool)
    scaled = ((image - low) * (255.0 / (high - low))).astype(np.uint8)
    threshold, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return scaled <= threshold


def _illumination(image: np.ndarray, dark: np.ndarray) -> np.ndarray:
    """Fit a quadratic surface to the light pixels (a subsample) and return it over the image."""
    h, w = image.shape
    light = ~cv2.dilate(dark.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    rows, cols = np.nonzero(light[::4, ::4])
    if rows.size < 12:
        return np.full(image.shape, float(np.mean(image)))
    y, x = rows * 4 / h - 0.5, cols * 4 / w - 0.5
    values = image[::4, ::4][rows, cols]
    basis = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)
    coef, *_ = np.linalg.lstsq(basis, values, rcond=None)
    yy, xx = np.mgrid[0:h, 0:w]
    xx, yy = xx / w - 0.5, yy / h - 0.5
    surface = coef[0] + coef[1] * xx + coef[2] * yy + coef[3] * xx * xx + coef[4] * xx * yy + coef[5] * yy * yy
    return np.maximum(surface, 1e-3 * max(float(np.max(values)), 1.0))


def _edge_model(x: np.ndarray, level: float, slope: float, step: float, edge: float, sigma: float) -> np.ndarray:
    """A Gaussian-blurred step on a sloping level, averaged over pixels [x, x + 1).

    level + slope (x + 1/2 - edge) + step * (mean of Phi((u - edge)/sigma) over the pixel),
    using the antiderivative of Phi, sigma (G(b) - G(a)) with G(u) = u Phi(u) + phi(u): exact
    for a blurred step sampled by square pixels, down to a sharp edge (small sigma).
    """
    sigma = abs(sigma) + 1e-3  # a sharp edge is a limit, not a division by zero
    a = (x - edge) / sigma
    b = (x + 1.0 - edge) / sigma
    return level + slope * (x + 0.5 - edge) + step * sigma * (_antiderivative_phi(b) - _antiderivative_phi(a))


def _edge_jacobian(x: np.ndarray, level: float, slope: float, step: float, edge: float, sigma: float) -> np.ndarray:
    """The model's derivatives in (level, slope, step, edge, sigma), in closed form.

    With G' = Phi and G(u) - u Phi(u) = phi(u): d/d edge = -slope - step (Phi(b) - Phi(a)),
    d/d sigma = step sign(sigma) (phi(b) - phi(a)). Levenberg-Marquardt then spends one
    model and one Jacobian per iteration, not the six models of a difference Jacobian.
    """
    scale = abs(sigma) + 1e-3
    a = (x - edge) / scale
    b = (x + 1.0 - edge) / scale
    cdf_a, cdf_b = _cdf(a), _cdf(b)
    pdf_a, pdf_b = _pdf(a), _pdf(b)
    columns = (
        np.ones_like(x),
        x + 0.5 - edge,
        scale * (b * cdf_b + pdf_b - a * cdf_a - pdf_a),
        -slope - step * (cdf_b - cdf_a),
        step * float(np.sign(sigma)) * (pdf_b - pdf_a),
    )
    return np.stack(columns, axis=1)


def _cdf(u: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + erf(u / np.sqrt(2.0)))


def _pdf(u: np.ndarray) -> np.ndarray:
    return np.exp(-0.5 * u * u) / np.sqrt(2.0 * np.pi)


def _antiderivative_phi(u: np.ndarray) -> np.ndarray:
    return u * _cdf(u) + _pdf(u)


def _fit_edge(profile: np.ndarray, coarse: float, half_window: int) -> tuple[float, float, float]:
    """Return (edge position px, step height, 1-sigma error px) of the edge of `profile` near `coarse`.

    Least squares of a pixel-averaged blurred step on a linear level (the lighting) to the
    profile in a window centred on the edge. The error comes from the fit's covariance
    scaled by its residuals (the camera noise is white).
    """
    position = coarse
    fit = None
    for _ in range(2):  # re-centre the window once on the first fit
        lo = max(0, int(round(position)) - half_window)
        hi = min(profile.size, int(round(position)) + half_window)
        if hi - lo < 8:
            return position, 0.0, float("inf")
        x = np.arange(lo, hi, dtype=float)  # each pixel's left boundary
        y = profile[lo:hi]
        fit = _fit_window(x, y, position)
        if fit is None:
            log.debug("edge fit near %.1f px failed", coarse)
            return position, 0.0, float("inf")
        position = float(fit[0][3])
    assert fit is not None
    params, fit_error = fit
    # Floor: the renderer-to-model mismatch measured on noise-free frames (8-bit steps,
    # a discrete blur kernel) is ~0.01 px; the covariance alone would claim less.
    return position, float(params[2]), float(np.hypot(fit_error, MODEL_FLOOR_PX))


def _fit_window(x: np.ndarray, y: np.ndarray, position: float) -> tuple[np.ndarray, float] | None:
    """Fit the edge model to one window; return (parameters, edge error px) or None."""
    quarter = max(2, x.size // 4)
    level, step = float(np.mean(y[:quarter])), float(np.mean(y[-quarter:]) - np.mean(y[:quarter]))
    # A blurred start first; a sharp one if that fails (the blur width is flat in sigma
    # near a perfectly sharp edge, which can stall the first try).
    for sigma_start in (1.5, 0.4):
        try:
            # Levenberg-Marquardt (MINPACK): ~10x faster than the bounded solver; the
            # model uses |sigma|, and an edge fitted outside the window is refused.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OptimizeWarning)
                params, cov = curve_fit(
                    _edge_model,
                    x,
                    y,
                    p0=[level, 0.0, step, position, sigma_start],
                    jac=_edge_jacobian,
                    method="lm",
                    maxfev=400,
                    absolute_sigma=True,
                )
        except (RuntimeError, ValueError):
            continue
        if not (x[0] + 1.0 <= params[3] <= x[-1]):
            continue
        # Unscaled covariance times the residual variance (zero for a noise-free exact fit).
        residual_var = float(np.sum((y - _edge_model(x, *params)) ** 2)) / max(1, x.size - 5)
        if np.isfinite(cov[3, 3]):
            return params, float(np.sqrt(cov[3, 3] * residual_var))
        if residual_var <= 1e-6 * float(params[2]) ** 2:  # singular only for an exact sharp edge
            return params, 0.0
    return None


def measure_electrode(
    image: np.ndarray,
    *,
    min_area_fraction: float = MIN_AREA_FRACTION,
    min_relative_contrast: float = MIN_RELATIVE_CONTRAST,
    max_edge_uncertainty_px: float = MAX_EDGE_UNCERTAINTY_PX,
) -> ElectrodeMeasurement:
    """Measure the dark electrode rectangle in `image` (uint8 gray or BGR); sizes in px.

    Quality: "ok"; "no_electrode" (no dark region of at least `min_area_fraction` of the
    frame, or one with less than `min_relative_contrast`); "clipped" (the rectangle
    touches the frame border, so a side is not seen); "weak_edge" (a side is known worse
    than `max_edge_uncertainty_px`, from the noise and the edge step).
    """
    gray = _to_gray(image)
    h, w = gray.shape
    # The coarse rectangle comes from a half-size image: 4x fewer pixels, and +-2 px is
    # all the edge fits need to start from.
    small = cv2.resize(gray, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    smooth = cv2.GaussianBlur(small, (0, 0), sigmaX=1.0)
    dark = _otsu_dark(smooth)
    flat = smooth / _illumination(smooth, dark)
    dark = _otsu_dark(flat)

    count, labels, stats, _ = cv2.connectedComponentsWithStats(dark.astype(np.uint8), connectivity=8)
    if count < 2:
        return _no_electrode("no dark region")
    label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x0, y0, bw, bh, area = (int(v) for v in stats[label, :5])
    if area * 4 < min_area_fraction * h * w or min(bw, bh) < 4:
        return _no_electrode(f"largest dark region is {2 * bw} x {2 * bh} px")
    region = (labels == label).astype(np.uint8)
    ring = cv2.dilate(region, np.ones((9, 9), np.uint8)).astype(bool)
    ring &= ~cv2.dilate(region, np.ones((3, 3), np.uint8)).astype(bool)
    light = float(np.median(flat[ring])) if np.any(ring) else float(np.median(flat[~dark]))
    contrast = (light - float(np.median(flat[region.astype(bool)]))) / max(light, 1e-9)
    if not (contrast >= min_relative_contrast):
        return _no_electrode(f"dark region contrast {contrast:.3f} < {min_relative_contrast}")

    sw, sh = small.shape[1], small.shape[0]
    coarse = (2.0 * x0, 2.0 * (x0 + bw), 2.0 * y0, 2.0 * (y0 + bh))
    if x0 == 0 or y0 == 0 or x0 + bw >= sw or y0 + bh >= sh:
        return ElectrodeMeasurement(
            coarse[1] - coarse[0],
            coarse[3] - coarse[2],
            float("nan"),
            float("nan"),
            *coarse,
            contrast,
            "clipped",
            "the electrode touches the frame border",
        )
    return _fit_rectangle(gray, coarse, contrast, max_edge_uncertainty_px)


def _fit_rectangle(
    gray: np.ndarray, coarse: tuple[float, float, float, float], contrast: float, max_edge_uncertainty_px: float
) -> ElectrodeMeasurement:
    """Fit each side of the coarse rectangle (left, right, top, bottom, px) on the full image."""
    width0, height0 = coarse[1] - coarse[0], coarse[3] - coarse[2]
    # Profiles across the middle 70 %: away from the corners, where the other sides' blur is.
    rows = slice(int(coarse[2] + 0.15 * height0), int(coarse[3] - 0.15 * height0))
    cols = slice(int(coarse[0] + 0.15 * width0), int(coarse[1] - 0.15 * width0))
    profile_x = gray[rows, :].mean(axis=0)
    profile_y = gray[:, cols].mean(axis=1)
    half_window = int(max(6, min(15, width0 // 4, height0 // 4)))

    left, step_l, sig_l = _fit_edge(profile_x, coarse[0], half_window)
    right, step_r, sig_r = _fit_edge(profile_x, coarse[1], half_window)
    top, step_t, sig_t = _fit_edge(profile_y, coarse[2], half_window)
    bottom, step_b, sig_b = _fit_edge(profile_y, coarse[3], half_window)
    worst = max(sig_l, sig_r, sig_t, sig_b)
    quality, detail = "ok", ""
    # A left/top edge falls into the dark electrode, a right/bottom one rises out of it.
    if not (step_l < 0 and step_t < 0 and step_r > 0 and step_b > 0):
        quality, detail = "weak_edge", "an edge step has the wrong sign (not a dark rectangle)"
    elif not (worst <= max_edge_uncertainty_px):
        quality, detail = "weak_edge", f"an edge is uncertain by {worst:.3g} px > {max_edge_uncertainty_px} px"
    return ElectrodeMeasurement(
        right - left,
        bottom - top,
        float(np.hypot(sig_l, sig_r)),
        float(np.hypot(sig_t, sig_b)),
        left,
        right,
        top,
        bottom,
        contrast,
        quality,
        detail,
    )


def measure_electrode_frames(images: Sequence[np.ndarray]) -> ElectrodeMeasurement:
    """Measure several frames of one state; return the median of the "ok" ones.

    The uncertainty is the larger of the single-frame estimate / sqrt(n) and the spread
    of the frames / sqrt(n). With no "ok" frame the first frame's failure is returned.
    """
    if not images:
        raise ValueError("measure_electrode_frames needs at least one frame")
    measurements = [measure_electrode(image) for image in images]
    good = [m for m in measurements if m.ok]
    if not good:
        return measurements[0]
    n = len(good)

    def combine(values: list[float], sigmas: list[float]) -> tuple[float, float]:
        spread = float(np.std(values, ddof=1)) if n > 1 else 0.0
        return float(np.median(values)), max(float(np.median(sigmas)), spread) / np.sqrt(n)

    width, width_sigma = combine([m.width_px for m in good], [m.width_uncertainty_px for m in good])
    height, height_sigma = combine([m.height_px for m in good], [m.height_uncertainty_px for m in good])
    median = {
        name: float(np.median([getattr(m, name) for m in good]))
        for name in ("left_px", "right_px", "top_px", "bottom_px", "contrast")
    }
    detail = f"{n} of {len(measurements)} frames ok"
    return ElectrodeMeasurement(
        width,
        height,
        width_sigma,
        height_sigma,
        median["left_px"],
        median["right_px"],
        median["top_px"],
        median["bottom_px"],
        median["contrast"],
        "ok",
        detail,
    )
