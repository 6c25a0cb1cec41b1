"""The camera's lens taken out of a frame before it is measured (`dea_bench.core.lens`).

With the bench's lens given (`[camera]` fx_px, ..., k1, k2, p1, p2, k3), the vision measures
the corrected frame, the one `cv2.undistort` gives (the same size and camera matrix): every
pixel position it takes (roi_px, rim_row_px) and reports (rim_row_px, apex_col_px, the
overlay) is the corrected frame's.

Why the frame and not the edge points (`cv2.undistortPoints`): the measurement is not a
fit to one set of points found once. Each stage searches the image where the last fit says
(the foot's ellipse from the straight foot, the cut line beside the feet, steep flanks along
rows, the clear membrane below the feet, the tracked top around the last one), so correcting
points would put two coordinate systems through every search. Correcting pixels keeps one,
and costs little when done as `cv2.remap` through maps made once per lens and frame size
(`cv2.undistort` makes them anew on every call: twice the time): a from-scratch frame pays
one remap of the whole frame (~2-5 ms at 1280x960 on one core, against its 25-60 ms), and a
tracked frame only the few boxes it reads (the top's band and the foot's check columns:
~0.1 ms, so tracking keeps its ~1 ms a frame). The remap is bilinear, which keeps an edge's
centroid where it was (the centroid of a linearly interpolated step moves with the shift,
exactly). Pixels the corrected frame needs from beyond the camera's frame repeat its border
(no dark band for the dome search to find).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

from dea_bench.core.lens import Lens


class Correction:
    """The remap maps of one lens for frames of one size (OpenCV's fixed-point maps)."""

    def __init__(self, lens: Lens, width_px: int, height_px: int) -> None:
        self.lens = lens
        self.size_px = (int(width_px), int(height_px))
        matrix = lens.camera_matrix()
        self.map_xy, self.map_fraction = cv2.initUndistortRectifyMap(
            matrix, lens.coefficients(), None, matrix, self.size_px, cv2.CV_16SC2
        )

    def frame(self, image: np.ndarray) -> np.ndarray:
        """The whole corrected frame (gray or BGR, as `image`)."""
        return np.asarray(
            cv2.remap(image, self.map_xy, self.map_fraction, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        )

    def boxes(self, image: np.ndarray, boxes: Sequence[tuple[int, int, int, int]]) -> np.ndarray:
        """A frame of `image`'s shape whose boxes (row0, row1, col0, col1; ends exclusive) are
        corrected; the rest is not filled (only for a caller that reads nothing else)."""
        out = np.empty_like(image)
        for r0, r1, c0, c1 in boxes:
            if r1 <= r0 or c1 <= c0:
                continue
            out[r0:r1, c0:c1] = cv2.remap(
                image,
                self.map_xy[r0:r1, c0:c1],
                self.map_fraction[r0:r1, c0:c1],
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
        return out


@functools.lru_cache(maxsize=4)
def correction(lens: Lens, width_px: int, height_px: int) -> Correction:
    """The maps of `lens` for width x height frames, made once (~10 ms at 1280x960)."""
    return Correction(lens, width_px, height_px)


def corrected(image: np.ndarray, lens: Lens | None) -> np.ndarray:
    """`image` as the vision measured it: corrected for `lens` (unchanged without one)."""
    if lens is None:
        return image
    array = np.asarray(image)
    return correction(lens, array.shape[1], array.shape[0]).frame(array)
