"""The scene renderer: exact anti-aliased geometry, the truth helpers, options, speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from dea_bench.simulators.scene import render_side_view, truth_apex_px, truth_profile_px

RADIUS_M = 12e-3
MPP = 2 * RADIUS_M / 640  # the dome spans half of a 1280 px frame


def cap(apex_m: float, radius_m: float = RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
    r = np.linspace(0.0, radius_m, 300)
    sphere = (radius_m**2 + apex_m**2) / (2 * apex_m)
    return r, np.sqrt(sphere**2 - r**2) - (sphere - apex_m)


def clean(**kwargs):
    r, d = kwargs.pop("profile", cap(8e-3))
    options = dict(pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, noise_std=0.0, blur_px=0.0, highlight=0.0)
    options.update(kwargs)
    return render_side_view(r, d, **options), r, d


def test_frame_is_uint8_grayscale_of_the_requested_size() -> None:
    image, _, _ = clean(size_px=(800, 600))
    assert image.shape == (600, 800) and image.dtype == np.uint8


def test_interfaces_spellings_size_noise_blur_are_accepted() -> None:
    r, d = cap(8e-3)
    a = render_side_view(r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, size=(640, 480), noise=0.0, blur=0.0)
    b = render_side_view(
        r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, size_px=(640, 480), noise_std=0.0, blur_px=0.0
    )
    assert np.array_equal(a, b)


@pytest.mark.parametrize("rim_row_px", [691.0, 691.25, 691.7])
def test_pixel_coverage_at_the_apex_and_rim_is_the_area_fraction(rim_row_px: float) -> None:
    image, _, d = clean(rim_row_px=rim_row_px, background=200.0, dome_level=40.0, wall_level=100.0)
    apex_y = rim_row_px - truth_apex_px(d, MPP)
    row = int(math.floor(apex_y))
    covered = row + 1 - apex_y  # the part of the pixel below the dome's edge
    assert image[row, 640] == pytest.approx(200 - 160 * covered, abs=0.6)
    assert image[row - 1, 640] == 200 and image[row + 1, 640] == 40
    rim = int(math.floor(rim_row_px))
    wall_col = 640 + int(1.1 * RADIUS_M / MPP)  # beside the dome, on the wall's top
    assert image[rim, wall_col] == pytest.approx(200 - 100 * (rim + 1 - rim_row_px), abs=0.6)


def test_truth_helpers_agree_with_the_profile() -> None:
    r, d = cap(6e-3)
    assert truth_apex_px(d, MPP) == pytest.approx(6e-3 / MPP)
    r_px = np.array([0.0, 100.0, 1e4])
    expected = np.interp(r_px * MPP, r, d, right=0.0) / MPP
    assert np.allclose(truth_profile_px(r, d, MPP, r_px), expected)


def test_tilt_rotates_the_rim_about_the_axis() -> None:
    tilt = 0.05
    image, _, _ = clean(tilt_rad=tilt, rim_row_px=700.0)
    offset_px = 1.1 * RADIUS_M / MPP
    for side in (-1, 1):
        col = int(640 + side * offset_px)
        expected = 700.0 + (col + 0.5 - 640) * math.tan(tilt)
        column = image[:, col].astype(float)
        step = np.argmax(column < 150)  # first row below the rim's half-way level
        assert abs(step - expected) < 1.5


def test_noise_blur_jpeg_clutter_and_lighting_change_the_frame_reproducibly() -> None:
    r, d = cap(8e-3)
    kwargs = dict(
        pipe_radius_m=RADIUS_M,
        metres_per_pixel=MPP,
        lighting="gradient",
        background="texture",
        clutter=5,
        jpeg_quality=70,
    )
    a = render_side_view(r, d, rng=np.random.default_rng(4), **kwargs)
    b = render_side_view(r, d, rng=np.random.default_rng(4), **kwargs)
    c = render_side_view(r, d, rng=np.random.default_rng(5), **kwargs)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    noisy = render_side_view(
        r,
        d,
        pipe_radius_m=RADIUS_M,
        metres_per_pixel=MPP,
        noise_std=5.0,
        blur_px=0.0,
        highlight=0.0,
        rng=np.random.default_rng(1),
    )
    flat_patch = noisy[20:120, 20:120].astype(float)
    assert flat_patch.std() == pytest.approx(5.0, rel=0.1)


@pytest.mark.parametrize(
    "bad",
    [dict(metres_per_pixel=0.0), dict(metres_per_pixel=math.nan), dict(pipe_radius_m=-1.0), dict(lighting="disco")],
)
def test_bad_arguments_are_refused(bad: dict) -> None:
    r, d = cap(8e-3)
    options = dict(pipe_radius_m=RADIUS_M, metres_per_pixel=MPP)
    options.update(bad)
    with pytest.raises(ValueError):
        render_side_view(r, d, **options)


def test_rendering_a_frame_is_fast() -> None:
    r, d = cap(8e-3)
    rng = np.random.default_rng(0)
    render_side_view(r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, rng=rng)
    start = time.thread_time()
    for _ in range(5):
        render_side_view(r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, rng=rng)
    per_frame_s = (time.thread_time() - start) / 5
    assert per_frame_s < 0.05  # ~20 ms on this machine; generous for a loaded CI core


# ---- a hard view to rehearse: transparent pipe, cut line, texture, JPEG ------------------


def test_transparent_pipe_shows_the_backdrop_through_it_inverted() -> None:
    from dea_bench.simulators.scene import textured_background

    rng = np.random.default_rng(4)
    backdrop = textured_background((1280, 960), 190.0, 12.0, 8.0, rng)
    opaque, _, _ = clean(background=backdrop)
    clear, _, _ = clean(background=backdrop, pipe="transparent")
    below = slice(800, 950)
    # Opaque: flat walls and bore; transparent: the backdrop's texture, dimmed, shows through.
    assert np.std(opaque[below, 560:720].astype(float)) < 2.0
    assert np.std(clear[below, 560:720].astype(float)) > 3.0
    assert np.mean(clear[below, 560:720]) < np.mean(backdrop[below, 560:720])


@pytest.mark.parametrize("shade", ["bright", "dark"])
def test_cut_line_is_centred_on_the_rim(shade: str) -> None:
    image, _, _ = clean(cut_line=shade, cut_line_px=3.0, rim_row_px=700.0)
    column = image[680:720, 640 + 360].astype(float)  # beside the dome, on the pipe's wall
    rows = np.arange(680, 720) + 0.5
    background, wall = column[0], column[-1]
    level = column.max() if shade == "bright" else column.min()
    # Each pixel's share of line: its grey level between the line's and what is behind it.
    cover = (column - np.where(rows < 700.0, background, wall)) / (level - np.where(rows < 700.0, background, wall))
    assert np.sum(cover) == pytest.approx(3.0, abs=0.05)
    assert np.sum(cover * rows) / np.sum(cover) == pytest.approx(700.0, abs=0.05)


def test_simulated_camera_rehearses_a_hard_view(tmp_path) -> None:
    from dea_bench.bench.config import BenchConfig
    from dea_bench.bench.open import open_bench
    from dea_bench.core.clock import VirtualClock
    from dea_bench.model import Membrane
    from dea_bench.vision import measure_frame

    config = BenchConfig.model_validate(
        {
            "simulation": {
                "camera": {
                    "pipe": "transparent",
                    "cut_line": "bright",
                    "texture_grey": 10.0,
                    "jpeg_quality": 85,
                    "highlight_grey": 150.0,
                }
            }
        }
    )
    clock = VirtualClock()
    membrane = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    bench = open_bench(config, clock, membrane)
    try:
        bench.pressure_head.set_pressure_pa(1370.0, clock)
        first, second = bench.camera.grab().image, bench.camera.grab().image
        m = measure_frame(first, pipe_radius_m=16e-3)
        assert m.quality == "ok", m.detail
        assert m.rim_source == "bright line"
        assert m.apex_deflection_m == pytest.approx(bench.plant.apex_m, abs=3 * 50e-6)
        # The backdrop is the camera's: the same in every frame, only the noise differs.
        assert np.mean(np.abs(first[:100].astype(float) - second[:100].astype(float))) < 4.0
    finally:
        bench.make_safe()
        bench.close()


@pytest.mark.parametrize("bank_std", [1.0, 4.0])  # scaled per frame, or once (one saturating add)
def test_a_noise_bank_gives_each_frame_independent_noise_that_averages_down(bank_std: float) -> None:
    """The camera's noise comes from windows of one field: per frame it must look like fresh
    noise (its sigma), and five frames must average down as independent draws do."""
    from dea_bench.simulators.scene import NoiseBank, expose

    rng = np.random.default_rng(3)
    flat = np.full((240, 320), 120.0, np.float32)
    bank = NoiseBank(flat.shape, np.random.default_rng(4), std=bank_std)
    frames = [expose(flat, noise_std=4.0, jpeg_quality=None, rng=rng, noise=bank).astype(float) for _ in range(5)]
    assert all(float(np.std(f - 120.0)) == pytest.approx(4.0, rel=0.05) for f in frames)
    mean_std = float(np.std(np.mean(frames, axis=0) - 120.0))
    assert mean_std == pytest.approx(4.0 / math.sqrt(5), rel=0.08)  # equal windows would stay at 4.0
    pairs = [abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) for i, a in enumerate(frames) for b in frames[i + 1 :]]
    assert max(pairs) < 0.05


@pytest.mark.parametrize(
    "camera",
    [
        {},
        {"pipe": "transparent", "cut_line": "bright", "texture_grey": 10.0, "lighting": "gradient", "tilt_rad": 0.035},
    ],
)
def test_the_cameras_scene_of_a_new_state_redrawn_in_its_rows_is_the_whole_frames(camera: dict) -> None:
    # A new state re-renders only the rows the old and the new dome touch (and the blur's
    # margin): the result must be the scene drawn whole for that state, at every pixel.
    from dea_bench.bench.config import BenchConfig
    from dea_bench.bench.open import open_bench
    from dea_bench.core.clock import VirtualClock
    from dea_bench.model import Membrane
    from dea_bench.simulators.scene import render_clean

    config = BenchConfig.model_validate({"simulation": {"camera": camera, "apex_noise_m": 0.0}})
    clock = VirtualClock()
    bench = open_bench(config, clock, Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6))
    cam = bench.camera
    try:
        rng = np.random.default_rng(0)
        for pressure_pa in (1370.0, 600.0, 1300.0):  # a dome that shrinks, then grows past the first
            bench.pressure_head.set_pressure_pa(pressure_pa, clock)
            profile = bench.plant.profile()
            ours = cam._clean_scene(profile, rng).copy()
            s = cam.scene
            whole = render_clean(
                *profile,
                pipe_radius_m=cam.pipe_radius_m,
                metres_per_pixel=cam.metres_per_pixel,
                size_px=cam.size_px,
                tilt_rad=s.tilt_rad,
                blur_px=s.blur_px,
                lighting=s.lighting,
                background=cam._backdrop if cam._backdrop is not None else s.background_grey,
                highlight=s.highlight_grey,
                pipe=s.pipe,
                cut_line=s.cut_line,
                cut_line_px=s.cut_line_px,
                rng=rng,
            )
            assert np.max(np.abs(ours - whole)) < 0.01, pressure_pa  # grey levels (float32 rounding)
    finally:
        bench.make_safe()
        bench.close()
