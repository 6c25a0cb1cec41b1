"""Vision: the apex, scale, tilt and profile recovered from frames whose truth is known."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from dea_bench.simulators.scene import render_side_view, truth_apex_px, truth_profile_px
from dea_bench.vision import NO_DOME_PX, calibrate_reference, measure_frame, measure_frames

WIDTH_PX = 1280


def cap(radius_m: float, apex_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A spherical cap: the shape of a pressurised, uniformly stretched membrane."""
    r = np.linspace(0.0, radius_m, 400)
    sphere = (radius_m**2 + apex_m**2) / (2 * apex_m)
    return r, np.sqrt(sphere**2 - r**2) - (sphere - apex_m)


def paper(radius_m: float, apex_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's corrected profile d0 (1 - rho^2)(1 - rho^2 / 3.667)."""
    r = np.linspace(0.0, radius_m, 400)
    rho2 = (r / radius_m) ** 2
    return r, apex_m * (1 - rho2) * (1 - rho2 / 3.667)


def scene(span: float = 0.5, radius_m: float = 12e-3, apex_m: float = 8e-3, shape=cap, seed: int = 0, **render):
    """Render a dome spanning `span` of the frame width; return (image, mpp, r, delta)."""
    mpp = 2 * radius_m / (span * WIDTH_PX)
    r, d = shape(radius_m, apex_m)
    rng = np.random.default_rng(seed)
    image = render_side_view(r, d, pipe_radius_m=radius_m, metres_per_pixel=mpp, rng=rng, **render)
    return image, mpp, r, d


CASES = {
    "plain": dict(),
    "narrow dome 20 %": dict(span=0.2, radius_m=16e-3, apex_m=5e-3),
    "wide dome 90 %": dict(span=0.9, radius_m=9e-3, apex_m=4e-3),
    "tilted +0.03": dict(tilt_rad=0.03, rim_row_px=650.3),
    "tilted -0.05": dict(tilt_rad=-0.05, centre_col_px=600.7),
    "paper profile": dict(shape=paper, apex_m=10e-3, span=0.6),
    "noise 8": dict(noise_std=8.0),
    "blur 2": dict(blur_px=2.0),
    "gradient lighting": dict(lighting="gradient"),
    "vignette": dict(lighting="vignette"),
    "jpeg 60": dict(jpeg_quality=60),
    "texture and clutter": dict(background="texture", clutter=6),
    "pipe lighter than the background": dict(wall_level=235.0, bore_level=215.0, background=150.0, tilt_rad=0.02),
}


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_apex_scale_and_tilt_recovered(case: dict) -> None:
    case = dict(case)
    image, mpp, r, d = scene(**case)
    radius_m = case.get("radius_m", 12e-3)
    m = measure_frame(image, pipe_radius_m=radius_m)
    assert m.quality == "ok", m.detail
    assert m.apex_px == pytest.approx(truth_apex_px(d, mpp), abs=0.3)
    assert m.metres_per_pixel == pytest.approx(mpp, rel=5e-3)
    assert m.scale_source == "pipe"
    assert m.apex_deflection_m == pytest.approx(float(d.max()), rel=6e-3)
    assert m.tilt_rad == pytest.approx(case.get("tilt_rad", 0.0), abs=1e-3)
    # The stated uncertainty is of the size of the error, not wildly optimistic.
    assert 0.0 < m.apex_uncertainty_m < 0.01 * float(d.max())


def test_bgr_input_measures_like_gray() -> None:
    image, mpp, _, d = scene()
    gray = measure_frame(image, pipe_radius_m=12e-3)
    bgr = measure_frame(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), pipe_radius_m=12e-3)
    assert bgr.apex_px == pytest.approx(gray.apex_px, abs=1e-6)


def _foreign_frame(
    rim_row: float = 380.25,
    centre: float = 322.4,
    half_axes=(170.0, 150.0),
    depth: float = 40.0,
    pipe_level: int = 70,
    texture_range=(150, 230),
):
    """A frame drawn with cv2 primitives (not the renderer): textured background, a dark
    rectangle pipe, and an elliptical-cap dome, drawn 8x larger and area-averaged down.

    The ellipse's centre is `depth` px below the rim, so the dome is a cap of height
    B - depth and footprint 2 A sqrt(1 - depth^2 / B^2). cv2 puts integer coordinates at
    pixel centres, so the drawn centre sits half a big pixel lower than its index.
    """
    k = 8
    width, height = 640, 480
    rng = np.random.default_rng(3)
    texture = cv2.resize(
        rng.uniform(*texture_range, (12, 16)).astype(np.float32), (width * k, height * k), interpolation=cv2.INTER_CUBIC
    )
    big = np.clip(texture, 0, 255).astype(np.uint8)
    big_axes = (int(round(half_axes[0] * k)), int(round(half_axes[1] * k)))
    centre_big = (int(round(centre * k)), int(round((rim_row + depth) * k)))
    dome = np.zeros_like(big)
    cv2.ellipse(dome, centre_big, big_axes, 0, 0, 360, 255, -1)
    dome[int(round(rim_row * k)) :, :] = 0  # only the cap above the rim
    big[dome > 0] = 25
    pipe_half = int(round(half_axes[0] * 1.3 * k))
    rim_big = int(round(rim_row * k))
    cv2.rectangle(big, (centre_big[0] - pipe_half, rim_big), (centre_big[0] + pipe_half, height * k), pipe_level, -1)
    image = cv2.resize(big, (width, height), interpolation=cv2.INTER_AREA)
    noise = rng.normal(0, 2.0, image.shape)
    image = np.clip(image + noise, 0, 255).astype(np.uint8)
    depth_drawn = (centre_big[1] + 0.5) / k - rim_big / k
    apex_px = big_axes[1] / k - depth_drawn
    footprint_px = 2 * big_axes[0] / k * math.sqrt(1 - (depth_drawn * k / big_axes[1]) ** 2)
    return image, apex_px, footprint_px


@pytest.mark.parametrize(
    "pipe_level, texture_range", [(70, (150, 230)), (250, (110, 190))], ids=["dark pipe", "light pipe"]
)
def test_a_frame_not_from_the_renderer_is_measured(pipe_level: int, texture_range) -> None:
    image, apex_px, footprint_px = _foreign_frame(pipe_level=pipe_level, texture_range=texture_range)
    radius_m = 15e-3
    m = measure_frame(image, pipe_radius_m=radius_m)
    assert m.quality == "ok", m.detail
    assert m.apex_px == pytest.approx(apex_px, abs=0.2)
    assert m.footprint_px == pytest.approx(footprint_px, abs=1.5)  # 0.5 %: each foot extrapolated to the rim
    assert m.metres_per_pixel == pytest.approx(2 * radius_m / footprint_px, rel=5e-3)


def test_flat_membrane_is_no_dome_with_zero_apex() -> None:
    image, mpp, _, _ = scene(apex_m=1e-9)
    m = measure_frame(image, pipe_radius_m=12e-3, metres_per_pixel=mpp)
    assert m.quality == "no_dome"
    assert m.apex_deflection_m == 0.0
    assert m.apex_px < NO_DOME_PX
    assert m.apex_uncertainty_m == pytest.approx(NO_DOME_PX * mpp)


@pytest.mark.parametrize("highlight", [90.0, 0.0], ids=["with highlight", "no highlight"])
def test_dome_cut_by_the_top_of_the_frame_is_clipped(highlight: float) -> None:
    image, *_ = scene(rim_row_px=200.0, highlight=highlight)  # the 8 mm dome is ~213 px high
    m = measure_frame(image, pipe_radius_m=12e-3)
    assert m.quality == "clipped"
    assert m.apex_deflection_m is None


def test_dome_wider_than_the_frame_is_clipped() -> None:
    image, *_ = scene(span=1.15)
    m = measure_frame(image, pipe_radius_m=12e-3)
    assert m.quality == "clipped"
    assert m.apex_deflection_m is None


@pytest.mark.parametrize(
    "image, quality",
    [
        (np.zeros((960, 1280), np.uint8), "dark"),
        (np.full((960, 1280), 255, np.uint8), "no_rim"),
        (np.random.default_rng(2).integers(0, 256, (960, 1280)).astype(np.uint8), "no_rim"),
        (np.clip(128 + 25 * np.random.default_rng(3).standard_normal((960, 1280)), 0, 255).astype(np.uint8), "no_rim"),
    ],
    ids=["black", "white", "uniform noise", "gaussian noise"],
)
def test_frames_without_an_object_report_their_flag(image: np.ndarray, quality: str) -> None:
    m = measure_frame(image, pipe_radius_m=12e-3)
    assert m.quality == quality and m.detail
    assert m.apex_deflection_m is None and m.apex_uncertainty_m is None
    json.dumps(m.to_json(), allow_nan=False)


def test_a_zero_pressure_reference_frame_is_accepted_as_frame_or_reference() -> None:
    flat, mpp, _, _ = scene(apex_m=1e-9, tilt_rad=0.02, seed=1)
    dome, _, _, d = scene(tilt_rad=0.02, seed=2)
    reference = calibrate_reference(flat)
    assert reference is not None and reference.gray.shape == flat.shape
    for ref in (reference, flat):
        m = measure_frame(dome, pipe_radius_m=12e-3, reference=ref)
        assert m.quality == "ok" and m.scale_source == "pipe"
        assert m.tilt_rad == pytest.approx(0.02, abs=5e-4)
        assert m.apex_deflection_m == pytest.approx(float(d.max()), rel=3e-3)


def test_a_reference_of_another_size_is_bad_reference() -> None:
    dome, *_ = scene()
    m = measure_frame(dome, pipe_radius_m=12e-3, reference=dome[:-10])
    assert m.quality == "bad_reference" and "size" in m.detail


def test_reference_without_a_pipe_is_bad_reference() -> None:
    dome, *_ = scene()
    m = measure_frame(dome, pipe_radius_m=12e-3, reference=np.zeros_like(dome))
    assert m.quality == "bad_reference"


def test_given_scale_is_used_as_is() -> None:
    image, mpp, _, d = scene()
    m = measure_frame(image, pipe_radius_m=12e-3, metres_per_pixel=1.01 * mpp)
    assert m.scale_source == "given" and m.metres_per_pixel == 1.01 * mpp
    assert m.apex_deflection_m == pytest.approx(1.01 * float(d.max()), rel=3e-3)


@pytest.mark.parametrize("shape", [cap, paper])
def test_profile_recovered_away_from_the_clamp(shape) -> None:
    image, mpp, r, d = scene(shape=shape, apex_m=9e-3, tilt_rad=0.01)
    m = measure_frame(image, pipe_radius_m=12e-3, profile_points=41)
    assert m.radius_m is not None and m.deflection_m is not None
    assert m.radius_m[0] == 0.0 and m.radius_m[-1] == pytest.approx(12e-3, rel=1e-2)
    inner = m.radius_m < 0.9 * 12e-3
    # In pixels, so that the shape is tested apart from the scale (tested above).
    measured_px = m.deflection_m[inner] / m.metres_per_pixel
    truth_px = truth_profile_px(r, d, mpp, m.radius_m[inner] / m.metres_per_pixel)
    assert np.max(np.abs(measured_px - truth_px)) < 0.3


def test_measure_frames_takes_the_median_and_rejects_outliers() -> None:
    frames = [scene(seed=s)[0] for s in range(5)]
    _, mpp, _, d = scene()
    frames[1] = scene(apex_m=6e-3, seed=9)[0]  # a glitch: another state
    frames[3] = np.zeros_like(frames[0])  # a dropped frame
    m = measure_frames(frames, pipe_radius_m=12e-3)
    assert m.quality == "ok"
    assert m.frames == 5 and m.rejected == 2
    assert m.apex_deflection_m == pytest.approx(float(d.max()), rel=3e-3)
    single = measure_frame(frames[0], pipe_radius_m=12e-3)
    # Only the fit's term averages over the frames of one state: the floor and the scale are
    # in each of them alike, so several frames are about as uncertain as one, not sqrt(n) less.
    assert m.budget is not None and single.budget is not None
    assert m.budget.floor_m == pytest.approx(single.budget.floor_m, rel=0.01)
    assert m.budget.scale_m == pytest.approx(single.budget.scale_m, rel=0.05)
    assert m.apex_uncertainty_m == pytest.approx(m.budget.total_m)
    assert 0.9 * single.apex_uncertainty_m <= m.apex_uncertainty_m <= 1.05 * single.apex_uncertainty_m


def test_measure_frames_of_only_bad_frames_reports_their_flag() -> None:
    m = measure_frames([np.zeros((480, 640), np.uint8)] * 3, pipe_radius_m=12e-3)
    assert m.quality == "dark" and m.rejected == 3 and m.apex_deflection_m is None


@pytest.mark.parametrize(
    "bad", [dict(pipe_radius_m=0.0), dict(pipe_radius_m=math.nan), dict(pipe_radius_m=1e-2, metres_per_pixel=-1.0)]
)
def test_bad_arguments_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        measure_frame(np.zeros((480, 640), np.uint8), **bad)


def test_random_scenes_at_the_default_noise_are_within_target() -> None:
    from dea_bench.benchmarks.vision import random_scene

    rng = np.random.default_rng(77)
    errors, z_scores = [], []
    for _ in range(12):
        kwargs, truth_px = random_scene(rng, (1280, 960))
        m = measure_frame(render_side_view(**kwargs, rng=rng), pipe_radius_m=kwargs["pipe_radius_m"])
        assert m.quality == "ok", m.detail
        errors.append(abs(m.apex_px - truth_px))
        z_scores.append(errors[-1] / m.apex_uncertainty_px)
    assert np.median(errors) <= 0.3 and np.max(errors) <= 1.0
    assert np.median(z_scores) < 2.0  # the stated uncertainty is not wildly optimistic


def test_low_dome_is_measured_in_px_and_needs_a_given_scale() -> None:
    """A dome ~7 px high: too low to extrapolate its footprint to the rim. (The bore seen
    through a water-filled wall is no scale: the water magnifies it.)"""
    image, mpp, _, d = scene(apex_m=0.25e-3)
    alone = measure_frame(image, pipe_radius_m=12e-3)
    assert alone.quality == "bad_scale" and alone.apex_deflection_m is None and "metres_per_pixel" in alone.detail
    assert alone.apex_px == pytest.approx(truth_apex_px(d, mpp), abs=0.3)
    given = measure_frame(image, pipe_radius_m=12e-3, metres_per_pixel=mpp)
    assert given.quality == "ok" and given.apex_deflection_m == pytest.approx(float(d.max()), abs=0.3 * mpp)


@pytest.mark.parametrize("size", [5, 11, 21])
def test_the_running_median_is_scipys_median_filter_with_nearest_ends(size: int) -> None:
    from scipy.ndimage import median_filter

    from dea_bench.vision.detect import running_median

    values = np.random.default_rng(size).normal(size=200) * 10.0
    for n in (size, size + 1, 200):
        assert np.array_equal(running_median(values[:n], size), median_filter(values[:n], size=size, mode="nearest"))


@pytest.mark.parametrize(
    "pipe_radius_m, scale, quality",
    [
        (12e-3, 1.0, "ok"),  # the pipe and the scale agree
        (12e-3, 1.01, "ok"),  # 1 % off: within what the footprint can tell
        (9e-3, 1.0, "scale_mismatch"),  # the wrong pipe: the footprint says 25 % smaller
        (12e-3, 1.2, "scale_mismatch"),  # a wrong metres_per_pixel
    ],
)
def test_a_given_scale_that_the_footprint_contradicts_is_not_ok(pipe_radius_m, scale, quality) -> None:
    image, mpp, _, _ = scene()
    m = measure_frame(image, pipe_radius_m=pipe_radius_m, metres_per_pixel=scale * mpp)
    assert m.quality == quality, m.detail
    if quality != "ok":
        assert "m/px" in m.detail and "pipe" in m.detail
