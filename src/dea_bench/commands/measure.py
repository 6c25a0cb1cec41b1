"""`dea-bench measure IMAGE [IMAGE ...] --pipe-radius 16mm`: the apex deflection from side-view frames."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from dea_bench.commands.paths import existing_file
from dea_bench.errors import UsageError
from dea_bench.units import name_carries_unit, parse_quantity
from dea_bench.vision import ProfileMeasurement, calibrate_reference, measure_frame

_IMAGES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("measure", help="measure the dome's apex (and profile) in side-view images")
    parser.add_argument(
        "images",
        nargs="+",
        type=existing_file("image", _IMAGES),
        metavar="IMAGE",
        help="side-view frames (PNG, JPEG, ...)",
    )
    parser.add_argument("--pipe-radius", required=True, help="the pipe's inner (clamped) radius, e.g. 16mm")
    parser.add_argument(
        "--metres-per-pixel", help="known scale, m per pixel: 5e-05 or 50um (default: from the pipe in the frame)"
    )
    parser.add_argument(
        "--reference", type=existing_file("reference frame", _IMAGES), help="a zero-pressure frame: rim line and scale"
    )
    parser.add_argument("--profile", type=int, default=0, metavar="N", help="also report delta(r) on N radii")
    parser.add_argument("--json", action="store_true", help="print JSON (a list for several images)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    pipe_radius_m = _positive(args.pipe_radius, "--pipe-radius", "m")
    metres_per_pixel = None
    if args.metres_per_pixel is not None:
        metres_per_pixel = _positive(args.metres_per_pixel, "--metres-per-pixel", "m")
    if not (args.profile >= 0):
        raise UsageError(f"--profile {args.profile}: must be 0 or a positive number of radii")
    reference = None
    if args.reference is not None:
        reference = calibrate_reference(_read(args.reference), pipe_radius_m=pipe_radius_m)
        if reference is None:
            raise UsageError(f"--reference {args.reference}: no rim or no bore edges found in it")
    images = [_read(path) for path in args.images]  # every file is checked before any output
    results = [
        measure_frame(
            image,
            pipe_radius_m=pipe_radius_m,
            metres_per_pixel=metres_per_pixel,
            reference=reference,
            profile_points=args.profile,
        )
        for image in images
    ]
    if args.json:
        payload = [_json(path, m) for path, m in zip(args.images, results)]
        print(json.dumps(payload[0] if len(payload) == 1 else payload, indent=2))
    else:
        for path, m in zip(args.images, results):
            print(_line(path, m))
    return 0 if all(m.ok for m in results) else 1


def _positive(text: str, option: str, unit: str) -> float:
    try:
        # The flag --metres-per-pixel names its unit, so a bare number is read in it.
        value = parse_quantity(text, unit, option, bare=name_carries_unit(option, unit))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (value > 0):
        raise UsageError(f"{option} = {text}: must be positive")
    return value


def _read(path: Path) -> np.ndarray:
    """Read an image as grayscale, or raise UsageError naming the file."""
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise UsageError(f"{path}: not a readable image")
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
        f" ({m.apex_px:.2f} px), {scale}, tilt {m.tilt_rad or 0.0:+.4f} rad, {m.quality}"
    )
    if m.radius_m is not None and m.deflection_m is not None:
        pairs = ", ".join(f"{r * 1e3:.2f}:{d * 1e3:.3f}" for r, d in zip(m.radius_m, m.deflection_m))
        text += f"\n  r_mm:delta_mm {pairs}"
    return text
