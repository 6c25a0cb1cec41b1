"""`dea-bench calibrate-camera IMAGES... --board COLSxROWS --square SIZE`: the lens, from checkerboards.

Each image shows a flat checkerboard (COLS x ROWS inner corners, squares of SIZE) held at
another angle and place; OpenCV finds its corners (`cv2.findChessboardCorners`, refined by
`cv2.cornerSubPix` in a window of a third of a square; the sector-based detector where that
finds none) and fits the camera matrix and the distortion coefficients k1, k2, p1, p2, k3 to all of them
(`cv2.calibrateCamera`). Printed: the `[camera]` lines to paste into the bench file (the
frame size the lens is for, fx_px, fy_px, cx_px, cy_px, the coefficients), with the fit's
reprojection error. The vision then corrects every frame for the lens (docs/vision.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re

import cv2
import numpy as np

from dea_bench.commands.about import about
from dea_bench.commands.measure import IMAGE_SUFFIXES, read_image
from dea_bench.commands.paths import existing_file
from dea_bench.core.errors import DeaBenchError, UsageError
from dea_bench.core.lens import COEFFICIENTS, Lens
from dea_bench.core.units import parse_quantity

log = logging.getLogger(__name__)

MIN_VIEWS = 3  # fewer views of the board leave the focal length and the coefficients undetermined
MAX_CORNERS = 100  # per side of a board
SQUARE_RANGE_M = (1e-4, 1.0)
# A fit that misses its own corners by more than this is no lens: a board found wrongly, or
# a camera that moved its focus between views.
POOR_RMS_PX = 1.0
_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


class CalibrationFailed(DeaBenchError):
    """The views do not give a lens (exit 1)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate-camera", help="fit the camera's lens distortion to checkerboard frames", **about("calibrate-camera")
    )
    parser.add_argument(
        "images",
        nargs="+",
        type=existing_file("image", IMAGE_SUFFIXES),
        metavar="IMAGE",
        help="frames of a flat checkerboard, at the camera's measuring size, in different poses",
    )
    parser.add_argument(
        "--board", required=True, metavar="COLSxROWS", help="the board's inner corners (not squares), e.g. 9x6"
    )
    parser.add_argument("--square", required=True, metavar="SIZE", help="the side of one square, e.g. 5mm")
    parser.add_argument(
        "--fix-k3", action="store_true", help="fit k1, k2, p1, p2 only (k3 = 0): the usual lens, fewer views"
    )
    parser.add_argument("--json", action="store_true", help="print JSON (SI, px) instead of the [camera] lines")
    parser.set_defaults(handler=_run)


def parse_board(text: str) -> tuple[int, int]:
    """COLSxROWS inner corners, each 2 to MAX_CORNERS (UsageError otherwise)."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX*]\s*(\d+)\s*", text)
    if match is None:
        raise UsageError(f"--board {text!r}: the inner corners as COLSxROWS, e.g. 9x6")
    cols, rows = int(match.group(1)), int(match.group(2))
    if not (2 <= cols <= MAX_CORNERS and 2 <= rows <= MAX_CORNERS):
        raise UsageError(f"--board {text}: each side must have 2 to {MAX_CORNERS} inner corners")
    return cols, rows


def _run(args: argparse.Namespace) -> int:
    pattern = parse_board(args.board)
    try:
        square_m = parse_quantity(args.square, "m", "--square")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (SQUARE_RANGE_M[0] <= square_m <= SQUARE_RANGE_M[1]):
        raise UsageError(f"--square {args.square}: must be between 0.1 mm and 1 m")
    images = [(path, read_image(path)) for path in args.images]  # every file checked before any work
    size = images[0][1].shape[1], images[0][1].shape[0]
    for path, image in images[1:]:
        if (image.shape[1], image.shape[0]) != size:
            raise UsageError(
                f"{path}: {image.shape[1]}x{image.shape[0]} px, the first image is {size[0]}x{size[1]}: a lens is"
                " calibrated at one frame size (the camera's measuring size)"
            )
    result = calibrate([image for _, image in images], pattern, square_m, fix_k3=args.fix_k3)
    missing = [str(path) for (path, _), found in zip(images, result.found) if not found]
    for name in missing:
        log.warning("%s: the %dx%d board was not found; the image is left out", name, *pattern)
    if args.json:
        print(json.dumps(result.to_json(size, [str(p) for p, _ in images]), indent=2))
    else:
        print(result.camera_lines(size, pattern, square_m, [str(p) for p, _ in images]))
    return 0


class Calibration:
    """The fitted lens, the reprojection error (px, rms over every corner and per view), which views had the board."""

    def __init__(
        self, lens: Lens, rms_px: float, per_view_rms_px: list[float], found: list[bool], distances_m: list[float]
    ) -> None:
        self.lens = lens
        self.rms_px = rms_px
        self.per_view_rms_px = per_view_rms_px
        self.found = found
        self.distances_m = distances_m

    def camera_lines(self, size: tuple[int, int], pattern: tuple[int, int], square_m: float, names: list[str]) -> str:
        """The `[camera]` lines to paste (with comments on the fit: TOML too)."""
        used = [name for name, found in zip(names, self.found) if found]
        worst = int(np.argmax(self.per_view_rms_px))
        lens = self.lens
        lines = [
            f"# dea-bench calibrate-camera: the {pattern[0]}x{pattern[1]} board ({square_m * 1e3:g} mm squares) in"
            f" {len(used)} of {len(names)} images, {min(self.distances_m):.3g}-{max(self.distances_m):.3g} m away",
            f"# reprojection error: rms {self.rms_px:.3f} px (worst image {self.per_view_rms_px[worst]:.3f} px:"
            f" {used[worst]})",
            "# paste into the bench file's [camera] section (replacing any of these lines it has):",
            "[camera]",
            f"width = {size[0]}",
            f"height = {size[1]}",
            f"fx_px = {lens.fx_px:.3f}",
            f"fy_px = {lens.fy_px:.3f}",
            f"cx_px = {lens.cx_px:.3f}",
            f"cy_px = {lens.cy_px:.3f}",
        ]
        lines += [f"{name} = {getattr(lens, name):.6g}" for name in COEFFICIENTS]
        return "\n".join(lines)

    def to_json(self, size: tuple[int, int], names: list[str]) -> dict:
        """The fit as JSON (px; the coefficients dimensionless)."""
        camera: dict[str, float | int] = {"width": size[0], "height": size[1]}
        for name in ("fx_px", "fy_px", "cx_px", "cy_px", *COEFFICIENTS):
            camera[name] = float(getattr(self.lens, name))
        return {
            "camera": camera,
            "rms_px": self.rms_px,
            "images": [{"image": name, "board_found": found} for name, found in zip(names, self.found)],
            "per_view_rms_px": self.per_view_rms_px,
            "board_distance_m": self.distances_m,
        }


def find_corners(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """The board's inner corners in `image` (px, OpenCV's coordinates; shape (n, 1, 2)), or None."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    ok, points = cv2.findChessboardCorners(gray, pattern, flags=_FIND_FLAGS)
    if ok:
        grid = points.reshape(pattern[1], pattern[0], 2)
        spacing = float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)))
        half = int(np.clip(spacing / 3.0, 2, 11))  # within a square: the corner's own edges only
        points = cv2.cornerSubPix(gray, points, (half, half), (-1, -1), _SUBPIX)
    else:
        ok, points = cv2.findChessboardCornersSB(gray, pattern, flags=0)
    if not ok:
        return None
    return np.asarray(points, dtype=np.float32).reshape(-1, 1, 2)


def calibrate(
    images: list[np.ndarray], pattern: tuple[int, int], square_m: float, *, fix_k3: bool = False
) -> Calibration:
    """Fit the lens to the board's corners in `images` (gray or BGR, one size); CalibrationFailed
    when the board is in fewer than MIN_VIEWS of them, the fit misses its corners, or the lens
    it gives folds over within the frame."""
    cols, rows = pattern
    board = np.zeros((cols * rows, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    found, corners = [], []
    for image in images:
        points = find_corners(image, pattern)
        found.append(points is not None)
        if points is not None:
            corners.append(points)
    if len(corners) < MIN_VIEWS:
        raise CalibrationFailed(
            f"the {cols}x{rows} board (inner corners) was found in {len(corners)} of {len(images)} images: need at"
            f" least {MIN_VIEWS} views (check --board: the inner corners, not the squares)"
        )
    height, width = images[0].shape[:2]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, matrix, coefficients, rvecs, tvecs = cv2.calibrateCamera(
        [board] * len(corners), corners, (width, height), None, None, flags=flags
    )
    k = [float(v) for v in np.ravel(coefficients)[:5]]
    lens = Lens(float(matrix[0, 0]), float(matrix[1, 1]), float(matrix[0, 2]), float(matrix[1, 2]), *k)
    per_view = []
    for points, rvec, tvec in zip(corners, rvecs, tvecs):
        projected, _ = cv2.projectPoints(board, rvec, tvec, matrix, coefficients)
        per_view.append(float(np.sqrt(np.mean(np.sum((projected - points) ** 2, axis=2)))))
    distances = [float(np.linalg.norm(t)) for t in tvecs]
    if not (math.isfinite(rms) and rms <= POOR_RMS_PX):
        raise CalibrationFailed(
            f"the fit misses the board's corners by {rms:.2f} px rms (more than {POOR_RMS_PX:g} px): a board found"
            " wrongly, a camera that refocused between views, or frames blurred by motion"
        )
    problem = lens.fold_problem(width, height)
    if problem:
        raise CalibrationFailed(
            f"{problem}: the views do not cover the frame's corners well enough; add views with the board near"
            " the corners, or --fix-k3"
        )
    return Calibration(lens, float(rms), per_view, found, distances)
