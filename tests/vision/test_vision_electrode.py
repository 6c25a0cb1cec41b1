"""The electrode measurement against frames rendered from a known rectangle; and a balloon whose
electrode stops short of the clamp, against the scene generator's exact truth."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import Pinhole, View, make_stage, random_view
from dea_bench.simulators.uniaxial import render_strip
from dea_bench.vision import ViewHints, electrode, measure_frame
from dea_bench.vision.electrode import measure_electrode, measure_electrode_frames

SIZE_PX = (400, 340)


def _truth(rng: np.random.Generator) -> tuple[float, float, float, float]:
    left, top = 90.0 + rng.uniform(0, 1), 70.0 + rng.uniform(0, 1)
    return left, top, left + 210.0 + rng.uniform(-3, 3), top + 180.0 + rng.uniform(-3, 3)


@pytest.mark.parametrize(
    ("lighting", "blur_px", "noise_std"),
    [("uniform", 0.0, 0.0), ("uniform", 1.0, 2.0), ("gradient", 2.5, 6.0), ("gradient", 0.4, 12.0)],
)
def test_widths_are_sub_pixel_and_within_their_uncertainty(lighting: str, blur_px: float, noise_std: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(3):
        left, top, right, bottom = _truth(rng)
        image = render_strip(
            (left, top, right, bottom),
            (left - 40, right + 40),
            size_px=SIZE_PX,
            lighting=lighting,
            blur_px=blur_px,
            noise_std=noise_std,
            rng=rng,
        )
        m = measure_electrode(image)
        assert m.quality == "ok", m.detail
        assert abs(m.width_px - (right - left)) < 0.1
        assert abs(m.height_px - (bottom - top)) < 0.1
        # The claimed 1-sigma error is honest: the true error is within 4 sigma.
        assert abs(m.width_px - (right - left)) < 4 * m.width_uncertainty_px
        assert abs(m.height_px - (bottom - top)) < 4 * m.height_uncertainty_px
        assert abs(m.left_px - left) < 0.1 and abs(m.bottom_px - bottom) < 0.1


def test_a_small_change_in_width_is_resolved() -> None:
    # A 0.3 px growth (a ~0.3 % strain at 100 px) must come out as 0.3 px, not as 0 or 1.
    rng = np.random.default_rng(3)
    left, top, right, bottom = 100.2, 80.6, 300.2, 260.6
    before = render_strip((left, top, right, bottom), (60, 340), size_px=SIZE_PX, rng=rng)
    after = render_strip((left - 0.15, top - 0.15, right + 0.15, bottom + 0.15), (60, 340), size_px=SIZE_PX, rng=rng)
    grow = measure_electrode(after).width_px - measure_electrode(before).width_px
    assert grow == pytest.approx(0.3, abs=0.03)


def test_bgr_frame_gives_the_same_widths() -> None:
    rng = np.random.default_rng(5)
    gray = render_strip((100.4, 80.3, 310.8, 250.1), (50, 350), size_px=SIZE_PX, rng=rng)
    bgr = np.repeat(gray[:, :, np.newaxis], 3, axis=2)
    assert measure_electrode(bgr).width_px == pytest.approx(measure_electrode(gray).width_px, abs=1e-9)


def test_empty_strip_is_no_electrode() -> None:
    rng = np.random.default_rng(1)
    image = render_strip((0, 0, 0, 0), (100, 300), size_px=SIZE_PX, rng=rng, electrode_level=205.0)
    m = measure_electrode(image)
    assert m.quality == "no_electrode"
    assert np.isnan(m.width_px)


def test_electrode_off_the_frame_is_clipped() -> None:
    rng = np.random.default_rng(2)
    image = render_strip((150.0, -20.0, 330.0, 200.0), (100, 380), size_px=SIZE_PX, rng=rng)
    assert measure_electrode(image).quality == "clipped"


def test_faint_noisy_edge_is_weak() -> None:
    rng = np.random.default_rng(4)
    # Contrast still above the detection floor, but noise far above what sub-pixel needs.
    image = render_strip(
        (100.0, 80.0, 300.0, 260.0),
        (60, 340),
        size_px=SIZE_PX,
        rng=rng,
        electrode_level=150.0,
        noise_std=60.0,
        blur_px=3.0,
    )
    m = measure_electrode(image)
    assert m.quality in ("weak_edge", "no_electrode")
    assert m.quality != "ok"


def test_frames_median_and_uncertainty_shrink() -> None:
    rng = np.random.default_rng(8)
    truth = (100.3, 80.7, 301.1, 250.2)
    images = [render_strip(truth, (60, 340), size_px=SIZE_PX, rng=rng, noise_std=8.0) for _ in range(4)]
    single = measure_electrode(images[0])
    combined = measure_electrode_frames(images)
    assert combined.quality == "ok"
    assert combined.width_uncertainty_px < single.width_uncertainty_px
    assert abs(combined.width_px - (truth[2] - truth[0])) < 4 * combined.width_uncertainty_px + 0.02
    with pytest.raises(ValueError):
        measure_electrode_frames([])


@pytest.mark.parametrize("sigma", [1.2, -0.7, 0.05])
def test_the_edge_models_jacobian_is_its_derivative(sigma: float) -> None:
    """The closed-form Jacobian the edge fit is given equals central differences of the model."""
    x = np.arange(0.0, 24.0)
    params = [100.0, 0.7, -60.0, 11.3, sigma]
    analytic = electrode._edge_jacobian(x, *params)
    for k in range(5):
        h = 1e-6 * max(1.0, abs(params[k]))
        up, down = list(params), list(params)
        up[k] += h
        down[k] -= h
        numeric = (electrode._edge_model(x, *up) - electrode._edge_model(x, *down)) / (2.0 * h)
        assert np.allclose(analytic[:, k], numeric, rtol=1e-6, atol=1e-5), k


# ---- a balloon's electrode short of the clamp (issue 26) --------------------------------------
# The grease to 70-92 % of the radius, the rest a clear membrane: the rim is the clamp, where the
# clear outline meets the pipe, and the footprint is the clamp's (vision/clamp.py).


def _dome(seed: int, **changes):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", **changes)
    image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


def _error_px(m, truth) -> float:
    return (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel


@pytest.mark.parametrize(
    ("electrode", "shape", "apex_share", "seed"),
    [
        (0.7, "cap", 0.6, 1),
        (0.76, "plate", 0.35, 2),
        (0.84, "cap", 0.45, 3),
        (0.92, "plate", 0.55, 4),
        (0.8, "cap", 0.4, 5),
    ],
)
def test_a_short_electrode_is_measured_on_the_clamp_its_clear_outline_meets(
    electrode: float, shape: str, apex_share: float, seed: int
) -> None:
    radius_m = 12e-3
    view, image, truth = _dome(
        seed, electrode=electrode, shape=shape, pipe_radius_m=radius_m, apex_m=apex_share * radius_m
    )
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and m.rim_source == "clear_margin", m.detail
    assert abs(_error_px(m, truth)) < 2.0
    # The clamp line and the footprint are the clamp's, not the grease ring's.
    assert abs(m.rim_row_px - truth.rim_row_px) < 1.0
    assert abs(m.footprint_px - truth.footprint_px) < 0.01 * truth.footprint_px
    # Its uncertainty says so: the error within 3 of its standard uncertainties.
    assert abs(m.apex_deflection_m - truth.apex_m) < 3.0 * m.apex_uncertainty_m


@pytest.mark.parametrize("elevation_deg", [-4.0, -1.0, 0.0, 1.0, 3.0, 6.0])
@pytest.mark.parametrize("seed", [11, 12])
def test_a_short_electrode_at_any_elevation_is_right_or_flagged(elevation_deg: float, seed: int) -> None:
    # Out of the clamp plane the pipe's top beside the foot is its cut face's far edge (from above)
    # or its near wall's top (from below), not the clamp line: such a frame is flagged, never wrong.
    view, image, truth = _dome(seed, electrode=0.8, elevation_deg=elevation_deg)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    if m.apex_deflection_m is not None:
        assert abs(_error_px(m, truth)) < max(2.0, 0.01 * truth.apex_px), (m.quality, m.detail)
    if elevation_deg == 0.0:
        assert m.quality == "ok", m.detail
    else:
        assert m.quality != "ok" or m.rim_source != "clear_margin" or abs(_error_px(m, truth)) < 2.0


def test_a_short_electrode_whose_outline_is_hidden_near_the_pipe_is_flagged() -> None:
    view, image, truth = _dome(21, electrode=0.8)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and m.rim_source == "clear_margin", m.detail
    # Hide the outline's last 14 px above the pipe on the left (something in front, the backdrop
    # as it is beside it): the outline no longer reaches the pipe's top there.
    feet_x, feet_y = Pinhole(view).project(np.array([[-view.pipe_radius_m, 0.0, 0.0]]))
    foot_x, rim_y = int(feet_x[0]), int(round(float(feet_y[0])))
    hidden = image.copy()
    patch = hidden[rim_y - 50 : rim_y - 36, foot_x - 70 : foot_x - 30]
    hidden[rim_y - 16 : rim_y - 2, foot_x - 10 : foot_x + 30] = patch
    flagged = measure_frame(hidden, pipe_radius_m=view.pipe_radius_m)
    assert flagged.quality != "ok" and flagged.apex_deflection_m is None, (flagged.quality, flagged.detail)
    assert "stops short of the clamp" in flagged.detail


def test_a_short_electrode_is_measured_where_its_outline_fades_into_the_pipe() -> None:
    # A small dome (the pipe 30 % of the width) with the grease to 72 %: the clear outline's last
    # dips, where it meets the pipe's darkening top, jump down into that edge or come back after
    # the line was lost. The outline's end is where the line itself ends, not there.
    view = View(
        width_px=1280,
        height_px=960,
        wall_m=2.942734252254816e-3,
        span=0.3027375325380625,
        apex_m=5.952697569514735e-3,
        shape="plate",
        rim_row=0.6151349564678223,
        centre_col=0.46583415893083674,
        tilt_rad=-5.482813447992788e-4,
        cut_line_px=1.4997874404969997,
        backdrop_grey=205.14322852016352,
        exposure=0.9249270044109743,
        dome_grey=24.615189774166634,
        noise_std=1.9309611530072464,
        blur_px=0.9971583763142273,
        camera="pinhole",
        camera_distance_m=0.35702379411142027,
        electrode=0.7168723623264966,
    )
    rng = np.random.default_rng(2)
    image, truth = make_stage(view, rng).frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and m.rim_source == "clear_margin", m.detail
    assert abs(_error_px(m, truth)) < 2.0
    assert abs(m.rim_row_px - truth.rim_row_px) < 1.0


# The 'real camera, all together' row's second frame (benchmarks/vision.py): the grease to 75 % of
# the radius, seen 4.8 deg from below through a distorting, defocused lens. The grease's flanks end
# 20-30 px above its ring's lower edge, so no footprint is extrapolated and the clear outline is not
# looked for: with the scale given, that ring was taken as the rim (the apex 55 px low, "ok").
_SHORT_AND_UNSEEN = View(
    width_px=1280,
    height_px=960,
    pipe_radius_m=0.016,
    wall_m=0.002430390203514019,
    span=0.47211871385844606,
    apex_m=0.008389524837169237,
    rim_row=0.6597763112236982,
    centre_col=0.4857885735762826,
    tilt_rad=0.007961808308712492,
    cut_line_px=2.2203685071224784,
    backdrop_grey=189.83438419880912,
    exposure=0.9041289916347478,
    dome_grey=29.5860722572998,
    noise_std=2.4394209868464696,
    blur_px=0.9632842177284122,
    jpeg_quality=85,
    camera="pinhole",
    elevation_deg=-4.754472889502756,
    camera_distance_m=0.1777052182971946,
    k1=-0.06911816686948656,
    gamma=2.2,
    defocus_px=2.9342978618908777,
    electrode=0.7544270910008959,
    chamfer=0.018283071207190738,
    streak=108.69624873882857,
)


@pytest.mark.parametrize("scale_given", [False, True])
def test_a_short_electrode_without_a_footprint_is_flagged_scale_given_or_not(scale_given: bool) -> None:
    rng = np.random.default_rng(1)
    image, truth = make_stage(_SHORT_AND_UNSEEN, rng).frame(rng)
    hints = ViewHints(metres_per_pixel=truth.metres_per_pixel) if scale_given else None
    m = measure_frame(image, pipe_radius_m=_SHORT_AND_UNSEEN.pipe_radius_m, hints=hints)
    assert m.quality != "ok" and m.apex_deflection_m is None, (m.quality, m.detail)
    if scale_given:  # (without a scale the frame has no apex in metres: bad_scale)
        assert m.quality == "no_rim" and "stop short of the clamp" in m.detail, m.detail


def _short_series(seed: int, electrode: float, shape: str):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", electrode=electrode, shape=shape, pipe_radius_m=12e-3)
    return view, make_stage(view, rng), rng


@pytest.mark.parametrize(("electrode", "shape", "seed"), [(0.7, "cap", 1), (0.92, "plate", 4)])
def test_a_short_electrodes_sweep_is_tracked_on_the_pipes_top(electrode: float, shape: str, seed: int) -> None:
    """The grease's lower edge rises with the dome (it is on the membrane): a track checks the
    pipe's top beside the feet instead, which stays put, and the sweep is tracked."""
    view, stage, rng = _short_series(seed, electrode, shape)
    image, _ = stage.frame(rng)
    previous = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert previous.rim_source == "clear_margin" and previous.track is not None, previous.detail
    assert previous.track.check_darker_below
    for k in range(1, 4):
        image, truth = stage.frame(rng, (1.0 + 0.01 * k) * view.apex_m)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
        assert m.tracked and m.quality == "ok" and m.rim_source == "clear_margin", m.detail
        assert abs(_error_px(m, truth)) < 1.0
        previous = m


def test_a_short_electrodes_track_ends_when_the_camera_moves() -> None:
    """The whole frame moved by two rows up or down (a knocked camera): the pipe's top beside
    the feet moved with it, the track is not used and the frame is measured afresh."""
    view, stage, rng = _short_series(1, 0.7, "cap")
    image, _ = stage.frame(rng)
    previous = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert previous.track is not None
    image, truth = stage.frame(rng, 1.01 * view.apex_m)
    assert measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous).tracked  # unmoved: tracked
    for shift_rows in (-2, 2):
        moved = np.roll(image, shift_rows, axis=0)
        assert not measure_frame(moved, pipe_radius_m=view.pipe_radius_m, previous=previous).tracked
