"""`dea-bench measure IMAGE [IMAGE ...] --pipe-radius 16mm`: the apex deflection from side-view frames."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dea_bench.commands.about import about, measure_epilog
from dea_bench.commands.paths import existing_file
from dea_bench.core.errors import UsageError
from dea_bench.core.lens import LENS_FIELDS
from dea_bench.core.ranges import RADIUS_RANGE_M
from dea_bench.core.units import name_carries_unit, parse_quantity
from dea_bench.vision import ProfileMeasurement, ViewHints, calibrate_reference, measure_frame
from dea_bench.vision.overlay import save_overlay

_MIN_SIDE_PX = 32
# A 5184 x 3888 still (the paper's camera) is 20 Mpx; twice that is no camera frame.
MAX_IMAGE_PIXELS = 40_000_000
MAX_PROFILE_POINTS = 10_000
# 0.1 um to 10 mm a pixel: a microscope to a wide shot of the whole bench.
METRES_PER_PIXEL_RANGE = (1e-7, 1e-2)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")

EPILOG = """\
Several images are measured as a series (each from the previous one), like a run's frames.
--overlay OUT: with one image OUT is the PNG to write; with several, a folder (made if
missing) that gets IMAGE-overlay.png for each. --bench FILE takes the hints of its [camera]
section (roi_px, rim_row_px, tilt_rad, metres_per_pixel, elevation_rad, distance_m, gamma)
and its lens (fx_px ... k3, from `dea-bench calibrate-camera`): the frames are then corrected
for the lens first, and every pixel position (--roi, --rim-row, the overlay, the printed rows
and columns) is the corrected frame's. The options given here win.

exit codes:
  0   a result was written for every image, a quality flag included (a frame where
      nothing can be measured is a result: "dark", "no_rim", "clipped", ... with its reason)
  2   a file is missing, empty, not an image or smaller than 32x32 px, or a value is wrong
      (one line on stderr, nothing on stdout)
  130 Ctrl-C; 141 the reader of stdout went away (| head)
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "measure",
        help="measure the dome's apex (and profile) in side-view images",
        **{**about("measure"), "epilog": measure_epilog(EPILOG)},
    )
    parser.add_argument(
        "images",
        nargs="+",
        type=existing_file("image", IMAGE_SUFFIXES),
        metavar="IMAGE",
        help="side-view frames (PNG, JPEG, ...)",
    )
    parser.add_argument("--pipe-radius", required=True, help="the pipe's inner (clamped) radius, e.g. 16mm")
    parser.add_argument(
        "--metres-per-pixel", help="known scale, m per pixel: 5e-05 or 50um (default: from the dome's footprint)"
    )
    parser.add_argument(
        "--reference",
        type=existing_file("reference frame", IMAGE_SUFFIXES),
        help="a frame of the same view without the dome (zero pressure): the dome is the change",
    )
    parser.add_argument("--roi", metavar="X0,Y0,X1,Y1", help="the region (px) the dome stays in")
    parser.add_argument("--rim-row", type=float, metavar="PX", help="the rim's row at the frame's middle column, px")
    parser.add_argument("--tilt", type=float, metavar="RAD", help="the rim's tilt, rad (with --rim-row)")
    parser.add_argument("--bench", type=Path, metavar="FILE", help="a bench file whose [camera] hints to use")
    parser.add_argument("--profile", type=int, default=0, metavar="N", help="also report delta(r) on N radii")
    parser.add_argument("--overlay", type=Path, metavar="OUT", help="draw what was found on the frame (PNG)")
    parser.add_argument("--json", action="store_true", help="print JSON (a list for several images)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    pipe_radius_m = _positive(args.pipe_radius, "--pipe-radius", "m", RADIUS_RANGE_M)
    if not (0 <= args.profile <= MAX_PROFILE_POINTS):
        raise UsageError(f"--profile {args.profile}: must be 0 to {MAX_PROFILE_POINTS} radii")
    hints = _hints(args)
    reference = None
    if args.reference is not None:
        reference = calibrate_reference(read_image(args.reference))
        if reference is None:
            raise UsageError(f"--reference {args.reference}: the frame is blank (no contrast)")
    images = [read_image(path) for path in args.images]  # every file is checked before any output
    overlays = _overlay_paths(args.overlay, args.images)
    results: list[ProfileMeasurement] = []
    previous = None
    for path, image in zip(args.images, images):
        try:
            m = measure_frame(
                image,
                pipe_radius_m=pipe_radius_m,
                reference=reference,
                profile_points=args.profile,
                hints=hints,
                previous=previous,
            )
        except ValueError as exc:  # a hint that does not fit this frame
            raise UsageError(f"{path}: {exc}") from None
        results.append(m)
        previous = m if m.track is not None else previous
    for image, m, out in zip(images, results, overlays):
        try:
            save_overlay(out, image, m)
        except OSError as exc:
            raise UsageError(f"--overlay {out}: {exc}") from None
    if args.json:
        payload = [_json(path, m) for path, m in zip(args.images, results)]
        print(json.dumps(payload[0] if len(payload) == 1 else payload, indent=2))
    else:
        for path, m in zip(args.images, results):
            print(_line(path, m))
    return 0


def _hints(args: argparse.Namespace) -> ViewHints:
    """The view's hints: the bench file's [camera], overridden by the options given."""
    base: Any = None
    if args.bench is not None:
        from dea_bench.bench.config import load_bench

        base = load_bench(args.bench).camera
    roi = getattr(base, "roi_px", None)
    if args.roi is not None:
        try:
            roi = tuple(int(v) for v in args.roi.split(","))
        except ValueError:
            raise UsageError(f"--roi {args.roi!r}: four whole numbers X0,Y0,X1,Y1 (px)") from None
        if len(roi) != 4:
            raise UsageError(f"--roi {args.roi!r}: four whole numbers X0,Y0,X1,Y1 (px)")
    metres_per_pixel = getattr(base, "metres_per_pixel", None)
    if args.metres_per_pixel is not None:
        metres_per_pixel = _positive(args.metres_per_pixel, "--metres-per-pixel", "m", METRES_PER_PIXEL_RANGE)
    rim_row = args.rim_row if args.rim_row is not None else getattr(base, "rim_row_px", None)
    tilt = args.tilt if args.tilt is not None else getattr(base, "tilt_rad", None)
    if tilt is not None and rim_row is None:
        raise UsageError("--tilt: needs --rim-row (the tilt is a hint only with the rim's row)")
    if tilt is None and args.rim_row is not None:
        tilt = 0.0
    from dea_bench.vision.hints import resolve_hints

    lens_size = None
    if base is not None and base.width is not None and base.height is not None:
        lens_size = (base.width, base.height)

    try:
        return resolve_hints(
            None,
            roi_px=roi,
            rim_row_px=rim_row,
            tilt_rad=tilt,
            metres_per_pixel=metres_per_pixel,
            elevation_rad=getattr(base, "elevation_rad", None),
            distance_m=getattr(base, "distance_m", None),
            gamma=getattr(base, "gamma", None),
            **{name: getattr(base, name, None) for name in LENS_FIELDS},
            lens_size_px=lens_size,
        )
    except ValueError as exc:
        raise UsageError(f"hint {exc}") from None


def _overlay_paths(out: Path | None, images: list[Path]) -> list[Path]:
    """Where each image's overlay goes (none without --overlay)."""
    if out is None:
        return []
    if len(images) == 1 and not out.is_dir():
        if out.parent and not out.parent.is_dir():
            raise UsageError(f"--overlay {out}: the folder {out.parent} does not exist")
        return [out]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--overlay {out}: not a folder one can write to ({exc.strerror})") from None
    return [out / f"{path.stem}-overlay.png" for path in images]


def _positive(text: str, option: str, unit: str, bounds: tuple[float, float]) -> float:
    try:
        # The flag --metres-per-pixel names its unit, so a bare number is read in it.
        value = parse_quantity(text, unit, option, bare=name_carries_unit(option, unit))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (bounds[0] <= value <= bounds[1]):
        raise UsageError(f"{option} = {text}: must be between {bounds[0]:g} and {bounds[1]:g} {unit}")
    return value


def read_image(path: Path) -> np.ndarray:
    """Read an image (8-bit gray or BGR), or raise UsageError naming the file."""
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise UsageError(f"{path}: the file is empty")
    try:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. a header that claims 40000 x 40000 px
        reason = "larger than any camera frame" if "MAX_IMAGE_PIXELS" in str(exc) else "cannot be decoded"
        raise UsageError(f"{path}: not a readable image ({reason})") from None
    if image is None:
        raise UsageError(f"{path}: not a readable image")
    if image.shape[0] * image.shape[1] > MAX_IMAGE_PIXELS:
        raise UsageError(f"{path}: {image.shape[1]}x{image.shape[0]} px is larger than any camera frame")
    if image.dtype != np.uint8:  # 16-bit PNG or TIFF: to 8 bits
        image = cv2.convertScaleAbs(image, alpha=255.0 / max(float(image.max()), 1.0))
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.shape[0] < _MIN_SIDE_PX or image.shape[1] < _MIN_SIDE_PX:
        raise UsageError(f"{path}: {image.shape[1]}x{image.shape[0]} px is too small to measure (at least 32x32)")
    return image


def _json(path: Path, measurement: ProfileMeasurement) -> dict:
    return {"image": str(path), **measurement.to_json()}


def _line(path: Path, m: ProfileMeasurement) -> str:
    if m.apex_deflection_m is None:
        pixels = f", apex {m.apex_px:.2f} px" if m.apex_px is not None else ""
        return f"{path}: {m.quality}{pixels} ({m.detail})"
    scale = f"{m.metres_per_pixel * 1e6:.3f} um/px ({m.scale_source})" if m.metres_per_pixel else "no scale"
    text = (
        f"{path}: apex {m.apex_deflection_m * 1e3:.4f} mm +- {(m.apex_uncertainty_m or 0.0) * 1e3:.4f} mm"
        f" ({m.apex_px:.2f} px), {scale}, tilt {m.tilt_rad or 0.0:+.4f} rad, rim: {m.rim_source}, {m.quality}"
    )
    if m.radius_m is not None and m.deflection_m is not None:
        pairs = ", ".join(f"{r * 1e3:.2f}:{d * 1e3:.3f}" for r, d in zip(m.radius_m, m.deflection_m))
        text += f"\n  r_mm:delta_mm {pairs}"
    return text
