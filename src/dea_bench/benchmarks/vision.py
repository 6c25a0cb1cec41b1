"""Vision benchmark: measurement speed on one core, and apex error against rendered truth.

Speed: `measure_frame` on pre-rendered frames (dome over half the width) at 1280x960 and
1920x1080, with cv2.setNumThreads(1); frames per second from the thread's CPU time (the
machine is shared, so wall time is printed too). Accuracy: frames rendered by
`dea_bench.simulators.scene` with random dome size (20-90 % of the width), height
(5-12 mm over a 9-16 mm pipe), shape (spherical cap or the paper's corrected profile),
tilt (+-0.03 rad) and sub-pixel placement; the error is measured apex_px minus the
renderer's exact apex height, and the scale error that of the default scale (the
footprint) against the true m/px. Frames whose quality is not "ok" are counted as
failures and left out of the error statistics. The renderer and the measurement share
one geometry (the inner pipe edge as the scale, anti-aliased edges), so these figures
are the method's own floor; tests/test_vision.py also checks frames drawn with cv2
primitives instead (0.0-0.1 px there).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dea_bench.simulators.scene import DEFAULT_BLUR_PX, DEFAULT_NOISE_STD, render_side_view, truth_apex_px
from dea_bench.vision import measure_frame

RESOLUTIONS = ((1280, 960), (1920, 1080))
_SPEED_FRAMES = 16
_SPEED_SECONDS = 1.5  # CPU time spent timing each resolution
_DEFAULT_FRAMES = 60
_CONDITION_FRAMES = 16
_SEED = 20211


@dataclass(frozen=True)
class Condition:
    """One set of rendering settings for the accuracy sweep."""

    name: str
    render: dict[str, Any] = field(default_factory=dict)


CONDITIONS = (
    Condition("noise 0, blur 0", {"noise_std": 0.0, "blur_px": 0.0}),
    Condition("noise 5", {"noise_std": 5.0}),
    Condition("noise 10", {"noise_std": 10.0}),
    Condition("blur 2 px", {"blur_px": 2.0}),
    Condition("gradient lighting", {"lighting": "gradient"}),
    Condition("vignette lighting", {"lighting": "vignette"}),
    Condition("JPEG q75", {"jpeg_quality": 75}),
    Condition("JPEG q50, noise 5", {"jpeg_quality": 50, "noise_std": 5.0}),
    Condition("texture + clutter", {"background": "texture", "clutter": 6}),
    Condition("no highlight, dark bg", {"highlight": 0.0, "background": 120.0}),
)


def random_scene(rng: np.random.Generator, size_px: tuple[int, int]) -> tuple[dict[str, Any], float]:
    """Return render_side_view keyword arguments for a random realistic dome, and its truth (px)."""
    width_px, height_px = size_px
    pipe_radius_m = float(rng.uniform(9e-3, 16e-3))
    apex_m = float(rng.uniform(5e-3, 12e-3))
    span = float(rng.uniform(0.2, 0.9))  # dome width / frame width
    metres_per_pixel = 2.0 * pipe_radius_m / (span * width_px)
    apex_m = min(apex_m, 0.6 * height_px * metres_per_pixel)  # keep the top in the frame
    radius_m, deflection_m = _profile(pipe_radius_m, apex_m, rng.random() < 0.5)
    rim_row_px = float(rng.uniform(0.62, 0.8) * height_px)
    kwargs = {
        "radius_m": radius_m,
        "deflection_m": deflection_m,
        "pipe_radius_m": pipe_radius_m,
        "metres_per_pixel": metres_per_pixel,
        "size_px": size_px,
        "rim_row_px": rim_row_px,
        "centre_col_px": width_px / 2.0 + float(rng.uniform(-0.05, 0.05)) * width_px * (1.0 - span),
        "tilt_rad": float(rng.uniform(-0.03, 0.03)),
    }
    return kwargs, truth_apex_px(deflection_m, metres_per_pixel)


def _profile(pipe_radius_m: float, apex_m: float, spherical: bool) -> tuple[np.ndarray, np.ndarray]:
    """A spherical cap, or the paper's corrected shape d0 (1 - rho^2)(1 - rho^2 / 3.667)."""
    radius_m = np.linspace(0.0, pipe_radius_m, 400)
    if spherical:
        sphere_m = (pipe_radius_m**2 + apex_m**2) / (2.0 * apex_m)
        return radius_m, np.sqrt(sphere_m**2 - radius_m**2) - (sphere_m - apex_m)
    rho2 = (radius_m / pipe_radius_m) ** 2
    shape = (1.0 - rho2) * (1.0 - rho2 / 3.667)
    return radius_m, apex_m * shape


def _errors(size_px: tuple[int, int], count: int, render: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """Render `count` random frames with `render` settings; return the error statistics (px)."""
    errors: list[float] = []
    scale_errors: list[float] = []
    failures = 0
    for _ in range(count):
        kwargs, truth_px = random_scene(rng, size_px)
        image = render_side_view(**kwargs, rng=rng, **render)
        measurement = measure_frame(image, pipe_radius_m=kwargs["pipe_radius_m"])
        if measurement.quality != "ok" or measurement.apex_px is None:
            failures += 1
            continue
        errors.append(measurement.apex_px - truth_px)
        if measurement.metres_per_pixel is not None:
            scale_errors.append(abs(measurement.metres_per_pixel / kwargs["metres_per_pixel"] - 1.0))
    absolute = np.abs(np.array(errors)) if errors else np.array([np.inf])
    scale = np.array(scale_errors) if scale_errors else np.array([np.inf])
    return {
        "frames": count,
        "failed": failures,
        "apex_error_px_median": float(np.median(absolute)),
        "apex_error_px_p95": float(np.percentile(absolute, 95)),
        "apex_bias_px": float(np.mean(errors)) if errors else None,
        "scale_error_rel_median": float(np.median(scale)),
        "scale_error_rel_p95": float(np.percentile(scale, 95)),
    }


def _speed(size_px: tuple[int, int], rng: np.random.Generator) -> tuple[float, float]:
    """Return (frames per second by thread CPU time, by wall time) of measure_frame."""
    frames = []
    for _ in range(_SPEED_FRAMES):
        kwargs, _ = random_scene(rng, size_px)
        frames.append((render_side_view(**kwargs, rng=rng), kwargs["pipe_radius_m"]))
    measure_frame(frames[0][0], pipe_radius_m=frames[0][1])  # warm-up: imports, caches
    count = 0
    cpu_start, wall_start = time.thread_time(), time.perf_counter()
    while time.thread_time() - cpu_start < _SPEED_SECONDS:
        image, radius_m = frames[count % len(frames)]
        measure_frame(image, pipe_radius_m=radius_m)
        count += 1
    cpu_s, wall_s = time.thread_time() - cpu_start, time.perf_counter() - wall_start
    return count / cpu_s, count / wall_s


def run() -> list[dict[str, Any]]:
    """Run the benchmark and return one row per resolution, then one per condition."""
    cv2.setNumThreads(1)
    rng = np.random.default_rng(_SEED)
    rows: list[dict[str, Any]] = []
    default = {"noise_std": DEFAULT_NOISE_STD, "blur_px": DEFAULT_BLUR_PX}
    for size_px in RESOLUTIONS:
        fps_cpu, fps_wall = _speed(size_px, rng)
        stats = _errors(size_px, _DEFAULT_FRAMES, default, rng)
        rows.append(
            {
                "resolution": f"{size_px[0]}x{size_px[1]}",
                "condition": f"default (noise {DEFAULT_NOISE_STD:g}, blur {DEFAULT_BLUR_PX:g} px)",
                "frames_per_second": fps_cpu,
                "frames_per_second_wall": fps_wall,
                **stats,
            }
        )
    for condition in CONDITIONS:
        settings = {**default, **condition.render}
        stats = _errors(RESOLUTIONS[0], _CONDITION_FRAMES, settings, rng)
        rows.append({"resolution": "1280x960", "condition": condition.name, "frames_per_second": None, **stats})
    return rows


def main(json_output: bool, out_dir: Path) -> int:
    """Print the table (or JSON with --json); return 0 when the targets are met, else 1."""
    rows = run()
    if json_output:
        print(json.dumps(rows, indent=2))
    else:
        print(_table(rows))
    first = rows[0]
    met = (
        first["frames_per_second"] >= 200.0
        and first["apex_error_px_median"] <= 0.3
        and first["apex_error_px_p95"] <= 1.0
    )
    return 0 if met else 1


def _table(rows: list[dict[str, Any]]) -> str:
    header = (
        f"{'resolution':<10} {'condition':<28} {'fps cpu':>8} {'fps wall':>8} {'median px':>9} {'p95 px':>7}"
        f" {'bias px':>8} {'scale p95':>9} {'failed':>7}"
    )
    lines = [header, "-" * len(header)]
    for row in rows:
        fps = f"{row['frames_per_second']:8.0f}" if row["frames_per_second"] else f"{'':>8}"
        wall = f"{row['frames_per_second_wall']:8.0f}" if row.get("frames_per_second_wall") else f"{'':>8}"
        bias = f"{row['apex_bias_px']:+8.3f}" if row["apex_bias_px"] is not None else f"{'':>8}"
        lines.append(
            f"{row['resolution']:<10} {row['condition']:<28} {fps} {wall} {row['apex_error_px_median']:9.3f}"
            f" {row['apex_error_px_p95']:7.3f} {bias} {row['scale_error_rel_p95']:9.2%}"
            f" {row['failed']:>3}/{row['frames']:<3}"
        )
    lines.append("apex error: |measured - rendered truth| in px; scale: |m/px from the footprint / true - 1|")
    lines.append("targets: >= 200 fps at 1280x960 on one core; median <= 0.3 px, p95 <= 1 px at the default noise")
    return "\n".join(lines)
