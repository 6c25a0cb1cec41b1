"""Checkerboard frames through a known lens (`dea_bench.core.lens`), for `dea-bench calibrate-camera`'s tests.

A flat board of (cols + 1) x (rows + 1) squares (cols x rows inner corners) with a white
margin, posed in front of a pinhole camera; each pixel of the camera's frame shows the board
where the lens takes the pixel from (`Lens.undistort`, the ray through that ideal pixel met
with the board's plane), 2 x 2 samples a pixel, a little blur and noise. Independent of
OpenCV's own projection: the truth is the Lens.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from dea_bench.core.lens import Lens

_SAMPLES = 2


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    return np.asarray(cv2.Rodrigues(np.array([rx, ry, rz], dtype=np.float64))[0])


class BoardCamera:
    """A camera of `lens` with frames of size_px (w, h): the rays of its pixels' samples, once."""

    def __init__(self, lens: Lens, size_px: tuple[int, int]) -> None:
        self.lens = lens
        self.size_px = size_px
        width, height = size_px
        v, u = np.mgrid[0:height, 0:width].astype(np.float64)
        offsets = (np.arange(_SAMPLES) + 0.5) / _SAMPLES - 0.5
        u_all = (u[None, None] + offsets[None, :, None, None]) + 0.0 * offsets[:, None, None, None]
        v_all = (v[None, None] + 0.0 * offsets[None, :, None, None]) + offsets[:, None, None, None]
        iu, iv = lens.undistort(u_all.ravel(), v_all.ravel())
        self.rays = np.stack([(iu - lens.cx_px) / lens.fx_px, (iv - lens.cy_px) / lens.fy_px, np.ones_like(iu)], 1)

    def render(
        self,
        pattern: tuple[int, int],
        square_m: float,
        rotation: np.ndarray,
        centre_m: np.ndarray,
        rng: np.random.Generator,
        noise_grey: float = 1.5,
    ) -> np.ndarray:
        """One gray frame (uint8) of the board: its centre at `centre_m` (camera coordinates, m),
        its plane turned by `rotation` (3x3)."""
        width, height = self.size_px
        cols, rows = pattern
        normal = rotation[:, 2]
        depth = float(normal @ centre_m) / (self.rays @ normal)
        local = (self.rays * depth[:, None] - centre_m) @ rotation  # board coordinates (m), centred
        bx = local[:, 0] / square_m + (cols + 1) / 2.0
        by = local[:, 1] / square_m + (rows + 1) / 2.0
        inside = (bx >= 0) & (bx < cols + 1) & (by >= 0) & (by < rows + 1)
        black = (np.floor(bx).astype(np.int64) + np.floor(by).astype(np.int64)) % 2 == 0
        value = np.where(depth > 0, np.where(inside & black, 30.0, 225.0), 120.0)
        mean = value.reshape(_SAMPLES * _SAMPLES, height, width).mean(axis=0)
        image = cv2.GaussianBlur(mean, (0, 0), 0.6) + rng.normal(0.0, noise_grey, (height, width))
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def board_views(
    lens: Lens, size_px: tuple[int, int], pattern: tuple[int, int], square_m: float, count: int, seed: int
) -> list[np.ndarray]:
    """`count` frames of the board in varied poses, filling the frame to its corners between them."""
    rng = np.random.default_rng(seed)
    camera = BoardCamera(lens, size_px)
    width, height = size_px
    cols, _ = pattern
    frames = []
    for k in range(count):
        # The board's width fills 45-65 % of the frame's; its centre wanders to the corners.
        span_px = rng.uniform(0.45, 0.65) * width
        distance_m = lens.fx_px * (cols + 1) * square_m / span_px
        angle = 2.0 * math.pi * k / count
        reach = 0.22 if k % 4 else 0.0
        target_u = width / 2.0 + reach * width * math.cos(angle)
        target_v = height / 2.0 + reach * height * math.sin(angle)
        centre = np.array(
            [
                (target_u - lens.cx_px) / lens.fx_px * distance_m,
                (target_v - lens.cy_px) / lens.fy_px * distance_m,
                distance_m,
            ]
        )
        tilt = 0.6 if k % 2 else -0.6
        rotation = _rotation(tilt * rng.uniform(0.5, 1.0), -tilt * rng.uniform(0.3, 1.0), rng.uniform(-0.3, 0.3))
        frames.append(camera.render(pattern, square_m, rotation, centre, rng))
    return frames
