"""Vision benchmark: speed on one core and apex error against exact truth, side by side.

Two sets of frames:

1. Photographs of the real bench (`dea_bench.benchmarks.scenegen`, a generator
   independent of the simulated camera): every phenomenon alone (transparent
   water-filled pipe, the pipe's cut line bright or dark, highlight, clear margin,
   textures, backdrops, tubing, light, vignetting, JPEG, colour, tilt) and all together,
   at 1280x960, 1920x1080 and 3840x2160 (and the combined view at 5184x3888). Each
   condition is a run: series of frames of one view with the dome rising and falling,
   each frame measured from the previous one (tracking), as the runner does.
   frames_per_second is over the tracked frames (thread CPU time, cv2 on one thread);
   first_frame_ms is a series' first frame, measured from scratch.
2. The simulated camera's own frames (`dea_bench.simulators.scene`), single frames from
   scratch, as before: the method's floor on the renderer the dry runs use.

The error is apex_px minus the exact apex height above the rim; the scale error that of
m/px from the footprint against the truth. Frames whose quality is not "ok" count as
failed and are left out of the error statistics.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dea_bench.benchmarks.scenegen import (
    COMBINED,
    PHENOMENA,
    REAL_CAMERA,
    Stage,
    Truth,
    make_stage,
    random_view,
    real_camera_view,
)
from dea_bench.simulators.scene import DEFAULT_BLUR_PX, DEFAULT_NOISE_STD, render_side_view, truth_apex_px
from dea_bench.vision import ProfileMeasurement, ViewHints, measure_frame

_SEED = 20211
# Photographs: (size, series per condition, frames per series)
PHOTO_SIZES = (((1280, 960), 2, 12), ((1920, 1080), 2, 8), ((3840, 2160), 1, 6))
LARGEST = ((5184, 3888), 1, 4)
_SPEED_CPU_S = 0.25  # CPU time spent timing the tracked frames of each condition
# Targets (issue 10): one core, in a run.
FPS_TARGETS = {"1280x960": 500.0, "3840x2160": 60.0}
MEDIAN_TARGET_PX, MAX_TARGET_PX, SCALE_TARGET = 0.5, 2.0, 0.01

# The simulated camera's frames (the renderer of the dry runs).
SIM_RESOLUTIONS = ((1280, 960), (1920, 1080))
_SIM_SPEED_FRAMES = 16
_SIM_SPEED_SECONDS = 1.0
_SIM_DEFAULT_FRAMES = 40
_SIM_CONDITION_FRAMES = 12


@dataclass(frozen=True)
class Condition:
    """One set of rendering settings for the simulated camera's accuracy sweep."""

    name: str
    render: dict[str, Any] = field(default_factory=dict)


SIM_CONDITIONS = (
    Condition("noise 0, blur 0", {"noise_std": 0.0, "blur_px": 0.0}),
    Condition("noise 10", {"noise_std": 10.0}),
    Condition("blur 2 px", {"blur_px": 2.0}),
    Condition("JPEG q50, noise 5", {"jpeg_quality": 50, "noise_std": 5.0}),
    Condition("texture + clutter", {"background": "texture", "clutter": 6}),
)


# ---- photographs of the real bench ------------------------------------------------------


def _series(rng: np.random.Generator, size: tuple[int, int], changes: dict[str, Any], count: int) -> list:
    """One view's frames, the dome rising by 0.5 % a frame and falling back: a voltage sweep
    (the paper's 0-3 kV in 0.1 kV steps raises a 7.6 mm dome by ~0.4 % a step)."""
    view = random_view(rng, size, **changes)
    stage = Stage(view, rng)
    half = (count + 1) // 2
    up = 1.0 + 0.005 * (np.arange(half + 1) - half / 2.0)
    apexes = np.concatenate([up, up[::-1][1:]])[:count] * view.apex_m
    return [(*stage.frame(rng, float(a), exposure=float(rng.uniform(0.93, 1.07))), view) for a in apexes]


def _photo_row(size: tuple[int, int], series_count: int, frames: int, name: str, changes: dict, seed: int) -> dict:
    """Measure `series_count` runs of `frames` frames of one condition; time the tracked frames."""
    rng = np.random.default_rng(seed)
    errors: list[float] = []
    scale_errors: list[float] = []
    first_ms: list[float] = []
    failed = 0
    speed_series = None
    for _ in range(series_count):
        series = _series(rng, size, changes, frames)
        previous: ProfileMeasurement | None = None
        for index, (image, truth, view) in enumerate(series):
            start = time.thread_time()
            m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
            if index == 0:
                first_ms.append(1e3 * (time.thread_time() - start))
            failed += _score(m, truth, errors, scale_errors)
            previous = m if m.track is not None else previous
        speed_series = speed_series or series
    assert speed_series is not None
    fps = _tracked_speed(speed_series)
    return {
        "resolution": f"{size[0]}x{size[1]}",
        "condition": name,
        "frames_per_second": fps,
        "frames_per_second_wall": None,
        "first_frame_ms": float(np.median(first_ms)),
        **_statistics(errors, scale_errors, series_count * frames, failed),
    }


def _score(m: ProfileMeasurement, truth: Truth, errors: list[float], scale_errors: list[float]) -> int:
    """Add one frame's errors; return 1 when it failed (quality not "ok")."""
    if m.quality != "ok" or m.apex_px is None:
        return 1
    errors.append(m.apex_px - truth.apex_px)
    if m.metres_per_pixel is not None:
        scale_errors.append(abs(m.metres_per_pixel / truth.metres_per_pixel - 1.0))
    return 0


def _tracked_speed(series: list) -> float:
    """Frames per second (thread CPU time) of measuring a series frame by frame, back and forth."""
    order = list(range(len(series))) + list(range(len(series) - 2, 0, -1))
    radius_m = series[0][2].pipe_radius_m
    previous = measure_frame(series[0][0], pipe_radius_m=radius_m)
    count, start = 0, time.thread_time()
    while time.thread_time() - start < _SPEED_CPU_S:
        for index in order:
            m = measure_frame(series[index][0], pipe_radius_m=radius_m, previous=previous)
            previous = m if m.track is not None else previous
            count += 1
    return count / (time.thread_time() - start)


def _statistics(errors: list[float], scale_errors: list[float], frames: int, failed: int) -> dict[str, Any]:
    """The error statistics (inf where no frame was measured: a row of flags only)."""
    absolute = np.abs(np.array(errors)) if errors else np.array([np.inf])
    scale = np.array(scale_errors) if scale_errors else np.array([np.inf])
    return {
        "apex_error_px_median": float(np.median(absolute)),
        "apex_error_px_p95": float(np.percentile(absolute, 95)) if errors else math.inf,
        "apex_error_px_max": float(np.max(absolute)),
        "apex_bias_px": float(np.mean(errors)) if errors else None,
        "scale_error_rel_median": float(np.median(scale)),
        "scale_error_rel_p95": float(np.percentile(scale, 95)) if scale_errors else math.inf,
        "frames": frames,
        "failed": failed,
    }


def photo_rows() -> list[dict[str, Any]]:
    """One row per resolution and condition of the photographs (see the module docstring)."""
    conditions = {**PHENOMENA, "combined": COMBINED}
    rows = []
    for size, series_count, frames in PHOTO_SIZES:
        for number, (name, changes) in enumerate(conditions.items()):
            rows.append(_photo_row(size, series_count, frames, name, changes, _SEED + number))
    size, series_count, frames = LARGEST
    rows.append(_photo_row(size, series_count, frames, "combined", COMBINED, _SEED))
    return rows


# ---- the real camera: single frames from scratch, honesty ----------------------------------

CAMERA_SIZES = (((1280, 960), 12),)
# A frame reported with an apex (in metres) off by more than this is dishonest (issue 26).
HONEST_PX, HONEST_REL = 2.0, 0.01
OK_SHARE_TARGET = 0.85
CAMERA_SERIES_FRAMES = 6  # frames of each row's sweep after its first (`_camera_series`)


# Rows of the same frames as a REAL_CAMERA row, measured with what the bench file would say:
# name -> (the row whose frames, the hints). "lens": the true lens, as [camera] fx_px .. k1;
# "scale": the true scale (m/px at the pipe axis' depth), as [camera] metres_per_pixel.
GIVEN = {
    "the distortion row, [camera] lens given": ("distortion |k1| <= 0.1, off-centre", "lens"),
    "all together, [camera] metres_per_pixel given": ("real camera, all together", "scale"),
}


def camera_rows(sizes: tuple = CAMERA_SIZES, names: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """One row per resolution and real-camera condition (scenegen.REAL_CAMERA): single frames
    of fresh random views, each measured from scratch. The error is in metres, as px at the
    pipe axis' depth: (apex_deflection_m - truth) / true m/px. Then the GIVEN rows: a row's
    frames again, measured with the bench file's hints."""
    rows = []
    conditions = list(REAL_CAMERA)
    for size, count in sizes:
        for number, (name, settings) in enumerate(REAL_CAMERA.items()):
            if names is not None and name not in names:
                continue
            rows.append(_camera_row(size, count, name, settings, _SEED + 100 + number))
        for name, (base, given) in GIVEN.items():
            if names is not None and name not in names:
                continue
            number = conditions.index(base)
            rows.append(_camera_row(size, count, name, REAL_CAMERA[base], _SEED + 100 + number, given))
    return rows


def _given_hints(view: Any, truth: Truth, given: str | None) -> ViewHints | None:
    """What the bench file says of `view` (its frame's `truth`): its lens ("lens"; scenegen's
    r (1 + k1 (r / half diagonal)^2) about the frame's centre, in OpenCV's model), its scale
    ("scale": the true m/px at the pipe axis' depth), or nothing (None)."""
    if given is None:
        return None
    if given == "scale":
        return ViewHints(metres_per_pixel=truth.metres_per_pixel)
    if given == "lens":
        half_diagonal = math.hypot(view.width_px / 2.0, view.height_px / 2.0)
        return ViewHints(
            fx_px=half_diagonal, cx_px=view.width_px / 2.0 - 0.5, cy_px=view.height_px / 2.0 - 0.5, k1=view.k1
        )
    raise ValueError(f"no hints {given!r}")


def _camera_row(
    size: tuple[int, int], count: int, name: str, settings: dict[str, Any], seed: int, given: str | None = None
) -> dict:
    rng = np.random.default_rng(seed)
    errors: list[float] = []
    scale_errors: list[float] = []
    cpu_s = 0.0
    ok = flagged = dishonest = 0
    qualities: dict[str, int] = {}
    series_view = None  # the first view measured ok: a series of it is tracked (`_camera_series`)
    for _ in range(count):
        view = real_camera_view(rng, size, settings)
        image, truth = make_stage(view, rng).frame(rng)
        hints = _given_hints(view, truth, given)
        start = time.thread_time()
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints)
        cpu_s += time.thread_time() - start
        qualities[m.quality] = qualities.get(m.quality, 0) + 1
        dishonest += int(_wrong(m, truth))
        if series_view is None and m.quality == "ok":
            series_view = view
        if m.quality == "ok" and m.apex_deflection_m is not None:
            ok += 1
            errors.append(_metres_error_px(m, truth))
            if m.metres_per_pixel is not None:
                scale_errors.append(abs(m.metres_per_pixel / truth.metres_per_pixel - 1.0))
        elif m.quality != "ok":
            flagged += 1
    return {
        "resolution": f"{size[0]}x{size[1]}",
        "condition": f"camera: {name}",
        "frames_per_second": count / max(cpu_s, 1e-9),
        "frames_per_second_wall": None,
        "first_frame_ms": 1e3 * cpu_s / count,
        "ok_share": ok / count,
        "flagged_share": flagged / count,
        "dishonest": dishonest,
        "qualities": qualities,
        "hints": given,
        **_statistics(errors, scale_errors, count, flagged),
        **_camera_series(series_view, seed, given),
    }


def _metres_error_px(m: ProfileMeasurement, truth: Truth) -> float:
    """The apex's error in metres, as px at the pipe axis' depth (the frame has an apex in metres)."""
    assert m.apex_deflection_m is not None
    return (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel


def _wrong(m: ProfileMeasurement, truth: Truth) -> bool:
    """True for a frame reported with an apex in metres off by more than the honest bound."""
    if m.apex_deflection_m is None:
        return False
    return abs(_metres_error_px(m, truth)) > max(HONEST_PX, HONEST_REL * truth.apex_px)


def _camera_series(view: Any, seed: int, given: str | None) -> dict[str, Any]:
    """A sweep of `view` (a row's first view measured ok; None: no series): the dome rising
    0.5 % a frame over CAMERA_SERIES_FRAMES frames after the first, each measured from the one
    before. Returns the share of them tracked, tracked frames per second (thread CPU time)
    and the frames of the series reported with an apex off by more than the honest bound."""
    if view is None:
        return {"tracked_share": None, "tracked_fps": None, "series_wrong": 0}
    rng = np.random.default_rng(seed + 1000)  # its own draws: the row's single frames stay as they are
    stage = make_stage(view, rng)
    image, truth = stage.frame(rng)
    hints = _given_hints(view, truth, given)
    previous = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints)
    tracked, cpu_s, wrong = 0, 0.0, 0
    for k in range(1, CAMERA_SERIES_FRAMES + 1):
        image, truth = stage.frame(rng, (1.0 + 0.005 * k) * view.apex_m)
        start = time.thread_time()
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints, previous=previous)
        elapsed = time.thread_time() - start
        if m.tracked:
            tracked += 1
            cpu_s += elapsed
        wrong += int(_wrong(m, truth))
        previous = m if m.track is not None else previous
    return {
        "tracked_share": tracked / CAMERA_SERIES_FRAMES,
        "tracked_fps": tracked / cpu_s if tracked and cpu_s > 0.0 else None,
        "series_wrong": wrong,
    }


# ---- the simulated camera's frames -------------------------------------------------------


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


def _sim_errors(size_px: tuple[int, int], count: int, render: dict[str, Any], rng: np.random.Generator) -> dict:
    """Render `count` random frames with `render` settings; return the error statistics (px)."""
    errors: list[float] = []
    scale_errors: list[float] = []
    failures = 0
    for _ in range(count):
        kwargs, truth_px = random_scene(rng, size_px)
        image = render_side_view(**kwargs, rng=rng, **render)
        m = measure_frame(image, pipe_radius_m=kwargs["pipe_radius_m"])
        if m.quality != "ok" or m.apex_px is None:
            failures += 1
            continue
        errors.append(m.apex_px - truth_px)
        if m.metres_per_pixel is not None:
            scale_errors.append(abs(m.metres_per_pixel / kwargs["metres_per_pixel"] - 1.0))
    return _statistics(errors, scale_errors, count, failures)


def _sim_speed(size_px: tuple[int, int], rng: np.random.Generator) -> tuple[float, float]:
    """Return (frames per second by thread CPU time, by wall time) of measure_frame from scratch."""
    frames = []
    for _ in range(_SIM_SPEED_FRAMES):
        kwargs, _ = random_scene(rng, size_px)
        frames.append((render_side_view(**kwargs, rng=rng), kwargs["pipe_radius_m"]))
    measure_frame(frames[0][0], pipe_radius_m=frames[0][1])  # warm-up: imports, caches
    count = 0
    cpu_start, wall_start = time.thread_time(), time.perf_counter()
    while time.thread_time() - cpu_start < _SIM_SPEED_SECONDS:
        image, radius_m = frames[count % len(frames)]
        measure_frame(image, pipe_radius_m=radius_m)
        count += 1
    cpu_s, wall_s = time.thread_time() - cpu_start, time.perf_counter() - wall_start
    return count / cpu_s, count / wall_s


def sim_rows() -> list[dict[str, Any]]:
    """The simulated camera's frames: speed from scratch and error per condition."""
    rng = np.random.default_rng(_SEED)
    rows: list[dict[str, Any]] = []
    default = {"noise_std": DEFAULT_NOISE_STD, "blur_px": DEFAULT_BLUR_PX}
    for size_px in SIM_RESOLUTIONS:
        fps_cpu, fps_wall = _sim_speed(size_px, rng)
        stats = _sim_errors(size_px, _SIM_DEFAULT_FRAMES, default, rng)
        rows.append(
            {
                "resolution": f"{size_px[0]}x{size_px[1]}",
                "condition": f"sim camera: default (noise {DEFAULT_NOISE_STD:g}, blur {DEFAULT_BLUR_PX:g} px)",
                "frames_per_second": fps_cpu,
                "frames_per_second_wall": fps_wall,
                "first_frame_ms": 1e3 / fps_cpu,
                **stats,
            }
        )
    for condition in SIM_CONDITIONS:
        stats = _sim_errors(SIM_RESOLUTIONS[0], _SIM_CONDITION_FRAMES, {**default, **condition.render}, rng)
        rows.append(
            {
                "resolution": "1280x960",
                "condition": f"sim camera: {condition.name}",
                "frames_per_second": None,
                "frames_per_second_wall": None,
                "first_frame_ms": None,
                **stats,
            }
        )
    return rows


# ---- the report --------------------------------------------------------------------------


def run() -> list[dict[str, Any]]:
    """Run the benchmark on one core: the photographs' rows, then the simulated camera's."""
    cv2.setNumThreads(1)
    return photo_rows() + camera_rows() + sim_rows()


def misses(rows: list[dict[str, Any]]) -> list[str]:
    """Return the targets a row misses, as 'resolution condition: what' lines."""
    out = []
    camera = [row for row in rows if row["condition"].startswith("camera:")]
    for row in rows:
        where = f"{row['resolution']} {row['condition']}"
        if row in camera:
            if row["dishonest"]:
                out.append(
                    f"{where}: {row['dishonest']} of {row['frames']} frames reported an apex off by > 2 px (1 %)"
                )
            if row["series_wrong"]:
                out.append(f"{where}: {row['series_wrong']} frames of its sweep reported an apex off by > 2 px (1 %)")
            continue
        target = FPS_TARGETS.get(row["resolution"])
        photo = not row["condition"].startswith("sim camera")
        if photo and target is not None and not (row["frames_per_second"] >= target):
            out.append(f"{where}: {row['frames_per_second']:.0f} frames/s < {target:.0f}")
        if row["failed"]:
            out.append(f"{where}: {row['failed']} of {row['frames']} frames failed")
        if not (row["apex_error_px_median"] <= MEDIAN_TARGET_PX and row["apex_error_px_max"] <= MAX_TARGET_PX):
            out.append(
                f"{where}: apex error median {row['apex_error_px_median']:.2f} px, max "
                f"{row['apex_error_px_max']:.2f} px"
            )
        if photo and not (row["scale_error_rel_p95"] <= SCALE_TARGET):
            out.append(f"{where}: scale error p95 {row['scale_error_rel_p95']:.2%}")
    blind = [row for row in camera if row.get("hints") is None]  # the held-out scenes, as the frame shows them
    if blind:
        summary = camera_summary(blind)
        if summary["ok_share"] < OK_SHARE_TARGET:
            out.append(f"real camera: {summary['ok_share']:.0%} of single frames ok < {OK_SHARE_TARGET:.0%}")
        if not (summary["apex_error_px_median"] <= MEDIAN_TARGET_PX):
            out.append(f"real camera: apex error median {summary['apex_error_px_median']:.2f} px")
    return out


def camera_summary(camera: list[dict[str, Any]]) -> dict[str, Any]:
    """Over all real-camera rows: shares of frames ok and flagged, dishonest frames, the median error."""
    frames = sum(row["frames"] for row in camera)
    ok = sum(round(row["ok_share"] * row["frames"]) for row in camera)
    medians = [row["apex_error_px_median"] for row in camera if math.isfinite(row["apex_error_px_median"])]
    return {
        "frames": frames,
        "ok_share": ok / max(frames, 1),
        "flagged_share": sum(round(row["flagged_share"] * row["frames"]) for row in camera) / max(frames, 1),
        "dishonest": sum(row["dishonest"] for row in camera),
        "apex_error_px_median": float(np.median(medians)) if medians else math.inf,
    }


def main(json_output: bool, out_dir: Path) -> int:
    """Print the table (or JSON with --json) and every target missed; return 0 (measured),
    as every benchmark does: a missed target is a figure, reported, not a failure."""
    rows = run()
    if json_output:
        print(json.dumps(rows, indent=2))
    else:
        print(_table(rows))
    missed = misses(rows)
    for line in missed:
        print(f"target missed: {line}")
    return 0


def _share(value: float | None) -> str:
    return f"{value:4.0%}" if value is not None else f"{'-':>4}"


def _number(value: float | None, spec: str, width: int) -> str:
    return f"{value:{spec}}".rjust(width) if value is not None else " " * width


def _table(rows: list[dict[str, Any]]) -> str:
    camera = [row for row in rows if row["condition"].startswith("camera:")]
    others = [row for row in rows if row not in camera]
    header = (
        f"{'resolution':<10} {'condition':<44} {'fps':>6} {'first ms':>8} {'median px':>9} {'p95 px':>7}"
        f" {'max px':>7} {'bias px':>8} {'scale p95':>9} {'failed':>7}"
    )
    lines = [header, "-" * len(header)]
    for row in others:
        lines.append(
            f"{row['resolution']:<10} {row['condition']:<44} {_number(row['frames_per_second'], '.0f', 6)}"
            f" {_number(row['first_frame_ms'], '.1f', 8)} {row['apex_error_px_median']:9.3f}"
            f" {row['apex_error_px_p95']:7.3f} {row['apex_error_px_max']:7.3f}"
            f" {_number(row['apex_bias_px'], '+.3f', 8)} {row['scale_error_rel_p95']:9.2%}"
            f" {row['failed']:>3}/{row['frames']}"
        )
    lines.append(
        "fps: frames per second on one core (thread CPU time) of a run's tracked frames (photographs) or of"
        " single frames from scratch (sim camera); first ms: a series' first frame, from scratch"
    )
    lines.append("apex error: |measured - exact truth| in px; scale: |m/px from the footprint / true - 1|")
    lines.append(
        "targets: >= 500 fps at 1280x960 and >= 60 at 3840x2160 in a run; every condition: median <= 0.5 px,"
        " every frame <= 2 px, scale within 1 %, no failed frame"
    )
    if camera:
        lines += ["", _camera_table(camera)]
    return "\n".join(lines)


def _camera_table(camera: list[dict[str, Any]]) -> str:
    header = (
        f"{'resolution':<10} {'real camera (single frames)':<44} {'fps':>6} {'ms':>6} {'ok':>5} {'flagged':>7}"
        f" {'wrong':>5} {'median px':>9} {'p95 px':>7} {'max px':>7} {'scale p95':>9}"
        f" {'trk fps':>7} {'trk':>4} {'trk wrong':>9}  flags"
    )
    lines = [header, "-" * len(header)]
    for row in camera:
        flags = ", ".join(f"{k} {v}" for k, v in sorted(row["qualities"].items()) if k != "ok")
        lines.append(
            f"{row['resolution']:<10} {row['condition'][len('camera: ') :]:<44} {row['frames_per_second']:6.1f}"
            f" {row['first_frame_ms']:6.1f} {row['ok_share']:5.0%} {row['flagged_share']:7.0%}"
            f" {row['dishonest']:>5} {row['apex_error_px_median']:9.3f} {row['apex_error_px_p95']:7.3f}"
            f" {row['apex_error_px_max']:7.3f} {row['scale_error_rel_p95']:9.2%}"
            f" {_number(row['tracked_fps'], '7.0f', 7)} {_share(row['tracked_share'])}"
            f" {row['series_wrong']:>9}  {flags}"
        )
    blind = [row for row in camera if row.get("hints") is None]
    summary = camera_summary(blind)
    lines.append(
        f"all {summary['frames']} frames: {summary['ok_share']:.0%} ok, {summary['flagged_share']:.0%} flagged"
        f" (honest-flag rate), {summary['dishonest']} wrong (an apex reported off by > 2 px or 1 %),"
        f" median of the rows' median errors {summary['apex_error_px_median']:.3f} px"
    )
    hinted = [row for row in camera if row.get("hints") is not None]
    if hinted:
        told = camera_summary(hinted)
        lines.append(
            f"with the bench file's hints (rows of the same frames, not in the line above): {told['frames']} frames,"
            f" {told['ok_share']:.0%} ok, {told['dishonest']} wrong"
        )
    lines.append(
        "fps, ms: one frame from scratch on one core (thread CPU time); error: (apex_deflection_m - truth) /"
        " true m/px, over the frames reported ok; targets: no wrong frame, >= 85 % ok, median <= 0.5 px;"
        f" trk: a sweep of the row's first ok view, {CAMERA_SERIES_FRAMES} frames rising 0.5 % each, measured"
        " from the one before: tracked frames per second, the share tracked, its frames off by > 2 px or 1 %"
    )
    return "\n".join(lines)
