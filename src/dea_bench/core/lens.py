"""A camera's lens: OpenCV's pinhole model with radial and tangential distortion.

The bench file's `[camera]` may give the lens (fx_px, fy_px, cx_px, cy_px, k1, k2, p1, p2,
k3, as `dea-bench calibrate-camera` prints them); the vision corrects its frames with it
and the simulated camera draws it. Both read this one model, OpenCV's:

    x = (u - cx) / fx,  y = (v - cy) / fy,  r^2 = x^2 + y^2
    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u_d = fx x_d + cx,  v_d = fy y_d + cy

(u, v): a pixel of the ideal (corrected) frame, (u_d, v_d) where the lens puts it in the
camera's frame. Pixel coordinates here are OpenCV's: the centre of pixel (row j, col i) is
(i, j) (the vision's continuous coordinates, in which that pixel covers [i, i + 1), are
these + 0.5). fx_px, fy_px: the focal length in px; cx_px, cy_px: the principal point, px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The coefficients' names, in OpenCV's order (distCoeffs = k1, k2, p1, p2, k3).
COEFFICIENTS = ("k1", "k2", "p1", "p2", "k3")
# Every lens field of a [camera] section.
LENS_FIELDS = ("fx_px", "fy_px", "cx_px", "cy_px", *COEFFICIENTS)
# No camera lens has larger coefficients (a fisheye needs another model): a typo is refused.
MAX_RADIAL = 50.0
MAX_TANGENTIAL = 1.0


@dataclass(frozen=True)
class Lens:
    """OpenCV's camera matrix and distortion coefficients (px; the coefficients dimensionless)."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    @property
    def identity(self) -> bool:
        """True when the lens does not distort (every coefficient 0)."""
        return all(getattr(self, name) == 0.0 for name in COEFFICIENTS)

    def camera_matrix(self) -> np.ndarray:
        """OpenCV's 3x3 camera matrix K (px)."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def coefficients(self) -> np.ndarray:
        """OpenCV's distortion coefficients (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3], dtype=np.float64)

    def distort(self, u_px: np.ndarray, v_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the lens puts ideal pixels (u, v) in the camera's frame (px, OpenCV's coordinates)."""
        x = (np.asarray(u_px, dtype=np.float64) - self.cx_px) / self.fx_px
        y = (np.asarray(v_px, dtype=np.float64) - self.cy_px) / self.fy_px
        xd, yd = self._distort_normalised(x, y)
        return xd * self.fx_px + self.cx_px, yd * self.fy_px + self.cy_px

    def undistort(self, u_px: np.ndarray, v_px: np.ndarray, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """The ideal pixels that the lens puts at (u_d, v_d) of the camera's frame (px): Newton's
        method on the model (exact to ~1e-9 px where the lens does not fold: `fold_problem`)."""
        xd = (np.asarray(u_px, dtype=np.float64) - self.cx_px) / self.fx_px
        yd = (np.asarray(v_px, dtype=np.float64) - self.cy_px) / self.fy_px
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            fx, fy = self._distort_normalised(x, y)
            ex, ey = fx - xd, fy - yd
            a, b, c, d = self._jacobian(x, y)
            det = a * d - b * c
            det = np.where(np.abs(det) > 1e-12, det, 1e-12)
            dx, dy = (d * ex - b * ey) / det, (a * ey - c * ex) / det
            x, y = x - dx, y - dy
            if float(np.max(np.abs(dx), initial=0.0)) < 1e-13 and float(np.max(np.abs(dy), initial=0.0)) < 1e-13:
                break
        return x * self.fx_px + self.cx_px, y * self.fy_px + self.cy_px

    def _distort_normalised(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def _jacobian(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """d(x_d, y_d) / d(x, y) of the normalised model: (dxd/dx, dxd/dy, dyd/dx, dyd/dy)."""
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        slope = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)  # d radial / d r^2
        a = radial + 2.0 * x * x * slope + 2.0 * self.p1 * y + 6.0 * self.p2 * x
        b = 2.0 * x * y * slope + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        c = 2.0 * x * y * slope + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        d = radial + 2.0 * y * y * slope + 6.0 * self.p1 * y + 2.0 * self.p2 * x
        return a, b, c, d

    def corner_radius(self, width_px: int, height_px: int) -> float:
        """The largest normalised radius of the frame's corners (from the principal point)."""
        corners_u = np.array([-0.5, width_px - 0.5])
        corners_v = np.array([-0.5, height_px - 0.5])
        x = (corners_u - self.cx_px) / self.fx_px
        y = (corners_v - self.cy_px) / self.fy_px
        return float(math.sqrt(float(np.max(x * x)) + float(np.max(y * y))))

    def fold_problem(self, width_px: int, height_px: int) -> str:
        """Why this lens cannot be a camera's over a width x height frame, or "".

        The radial distortion r (1 + k1 r^2 + k2 r^4 + k3 r^6) must grow with r out to the
        frame's corners, both ways (the corrected frame's corners and the pixels the camera
        shows there): where it stops growing the model folds over, and two places of the scene
        would land on one pixel. Coefficients fitted on a few frames, or typed wrongly, do that.
        """
        corner = self.corner_radius(width_px, height_px)
        r = np.linspace(0.0, 3.0 * corner, 3001)
        r2 = r * r
        value = r * (1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3)))
        slope = 1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + 7.0 * self.k3 * r2))
        folded = np.flatnonzero(slope <= 0.05)
        fold = float(r[folded[0]]) if folded.size else math.inf
        reach = float(value[folded[0]]) if folded.size else math.inf
        if fold <= corner or reach <= corner:
            return (
                f"the lens model folds over within the {width_px}x{height_px} frame (its radial distortion stops"
                f" growing at {min(fold, reach) / corner:.0%} of the corners' radius): check k1, k2, k3 and fx_px"
            )
        return ""


class LensError(ValueError):
    """A lens no camera has: `field` names the first value at fault, `reason` says why."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        super().__init__(f"{field} = {value!r}: {reason}")
        self.field = field
        self.value = value
        self.reason = reason


def lens_from(values: object, width_px: int, height_px: int) -> Lens | None:
    """The lens of an object with LENS_FIELDS attributes (None where not given) for a frame of
    width x height px, or None when it gives no distortion coefficient (or only zeros).

    fy_px defaults to fx_px, the principal point to the frame's centre ((w - 1) / 2, (h - 1) / 2).
    Raises LensError (a ValueError) naming the field: coefficients without fx_px, a principal
    point outside the frame, a lens that folds over within it (`Lens.fold_problem`).
    """
    given = {name: getattr(values, name, None) for name in LENS_FIELDS}
    if all(given[name] in (None, 0.0) for name in COEFFICIENTS):
        return None
    if given["fx_px"] is None:
        first = next(name for name in COEFFICIENTS if given[name] not in (None, 0.0))
        raise LensError(
            first,
            given[first],
            "the distortion coefficients are in units of the focal length; give fx_px (and fy_px, cx_px, cy_px) as"
            " `dea-bench calibrate-camera` prints them",
        )
    fx = float(given["fx_px"])
    fy = float(given["fy_px"]) if given["fy_px"] is not None else fx
    cx = float(given["cx_px"]) if given["cx_px"] is not None else (width_px - 1) / 2.0
    cy = float(given["cy_px"]) if given["cy_px"] is not None else (height_px - 1) / 2.0
    for name, value, size in (("cx_px", cx, width_px), ("cy_px", cy, height_px)):
        if not (-0.5 <= value <= size - 0.5):
            raise LensError(name, value, f"the principal point must lie within the {width_px}x{height_px} frame")
    lens = Lens(fx, fy, cx, cy, *(float(given[name] or 0.0) for name in COEFFICIENTS))
    problem = lens.fold_problem(width_px, height_px)
    if problem:
        raise LensError("k1", lens.k1, problem)
    return lens


def check_lens_values(values: dict[str, float | None]) -> list[tuple[str, str]]:
    """(field, message) for each lens value that no camera has (the frame's size not needed)."""
    problems = []
    for name in ("fx_px", "fy_px"):
        value = values.get(name)
        if value is not None and not (math.isfinite(value) and 1.0 <= value <= 1e6):
            problems.append((name, "the focal length must lie within 1 to 1e6 px"))
    for name in ("cx_px", "cy_px"):
        value = values.get(name)
        if value is not None and not math.isfinite(value):
            problems.append((name, "must be finite"))
    for name in COEFFICIENTS:
        value = values.get(name)
        bound = MAX_TANGENTIAL if name in ("p1", "p2") else MAX_RADIAL
        if value is not None and not (math.isfinite(value) and abs(value) <= bound):
            problems.append((name, f"must lie within +-{bound:g} (no camera lens distorts more)"))
    return problems
