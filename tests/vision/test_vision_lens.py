"""The camera's lens (issue 26): the simulated camera draws it, the vision takes it out of the
frame before measuring (`dea_bench.vision.lens`), tracked frames correct only what they read."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import make_stage, random_view
from dea_bench.core.lens import LENS_FIELDS, Lens
from dea_bench.vision import ViewHints, measure_frame
from dea_bench.vision import track as track_module
from dea_bench.vision.edges import to_gray
from dea_bench.vision.lens import corrected
from dea_bench.vision.lens_estimate import estimate_from_walls, estimate_k1, radial_lens
from dea_bench.vision.overlay import draw_overlay
from dea_bench.vision.result import ProfileMeasurement
from dea_bench.vision.walls import one_wall_bend

RADIUS_M = 16e-3
# A webcam-like lens on the simulated camera's 1280 x 960 frames: barrel, a little decentred.
LENS = {"fx_px": 1100.0, "cx_px": 645.0, "cy_px": 470.0, "k1": -0.22, "k2": 0.08, "p1": 0.0015, "p2": -0.001}


def _simulated_frame(config: dict) -> tuple[np.ndarray, float, object]:
    """One frame of the simulated bench of `config` at 1.37 kPa, its true apex (m) and [camera]."""
    from dea_bench.bench.config import BenchConfig
    from dea_bench.bench.open import open_bench
    from dea_bench.core.clock import VirtualClock
    from dea_bench.model import Membrane

    bench_config = BenchConfig.model_validate(config)
    assert bench_config.problems() == []
    clock = VirtualClock()
    bench = open_bench(bench_config, clock, Membrane(radius_m=RADIUS_M, thickness_m=100e-6, youngs_modulus_pa=0.8e6))
    try:
        bench.pressure_head.set_pressure_pa(1370.0, clock)
        image = bench.camera.grab().image
        assert bench.plant is not None
        return image, bench.plant.apex_m, bench_config.camera
    finally:
        bench.make_safe()
        bench.close()


def test_a_distorting_lens_uncorrected_is_off_and_corrected_is_within_the_uncertainty() -> None:
    # The simulated camera draws the lens of [simulation.camera]; the vision does not know it.
    image, apex_m, camera = _simulated_frame({"simulation": {"apex_noise_m": 0.0, "camera": LENS}})
    wrong = _raw(image, RADIUS_M)
    # The pipe's walls bend: never "ok" as the frame shows it; the apex it gives is measurably off.
    assert wrong.quality == "distorted" and "calibrate-camera" in wrong.detail and wrong.apex_deflection_m is None
    assert wrong.apex_px is not None and wrong.metres_per_pixel is not None and wrong.apex_uncertainty_px is not None
    off_m = wrong.apex_px * wrong.metres_per_pixel - apex_m
    assert abs(off_m) > 1.0 * 50e-6 and abs(off_m) > 4.0 * wrong.apex_uncertainty_px * wrong.metres_per_pixel
    # Measured, the walls give a one-parameter lens (this one has k2, p1, p2 and another centre
    # too): within 2 px, and the model's limit is in the uncertainty.
    estimated = measure_frame(image, pipe_radius_m=RADIUS_M, hints=camera)
    assert estimated.quality == "ok" and "estimated from the pipe's walls" in estimated.detail
    assert estimated.apex_deflection_m is not None and estimated.apex_uncertainty_m is not None
    assert estimated.metres_per_pixel is not None
    off_px = (estimated.apex_deflection_m - apex_m) / estimated.metres_per_pixel
    assert abs(off_px) <= 2.0 and abs(estimated.apex_deflection_m - apex_m) <= 3.0 * estimated.apex_uncertainty_m
    # The bench's [camera] gives the lens: the simulated camera draws it, the vision takes it out.
    camera_lens = {"width": 1280, "height": 960, **LENS}
    image, apex_m, camera = _simulated_frame({"camera": camera_lens, "simulation": {"apex_noise_m": 0.0}})
    right = measure_frame(image, pipe_radius_m=RADIUS_M, hints=camera)
    assert right.quality == "ok", right.detail
    assert right.apex_deflection_m is not None and right.apex_uncertainty_m is not None
    assert abs(right.apex_deflection_m - apex_m) <= 2.0 * right.apex_uncertainty_m
    assert right.geometry is not None and right.geometry.lens is not None


def _pinhole(seed: int, k1: float, centre_col: float) -> tuple:
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=k1, centre_col=centre_col)
    stage = make_stage(view, rng)
    # scenegen's lens: r -> r (1 + k1 (r / half diagonal)^2) about the frame's centre.
    hints = ViewHints(fx_px=math.hypot(640.0, 480.0), cx_px=639.5, cy_px=479.5, k1=k1)
    return view, stage, rng, hints


@pytest.mark.parametrize("seed, k1, centre_col", [(1, 0.09, 0.35), (2, -0.09, 0.65), (3, 0.06, 0.6)])
def test_the_real_cameras_distortion_given_is_taken_out(seed: int, k1: float, centre_col: float) -> None:
    view, stage, rng, hints = _pinhole(seed, k1, centre_col)
    image, truth = stage.frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints)
    assert m.quality == "ok", m.detail
    assert m.apex_deflection_m is not None and m.apex_uncertainty_m is not None
    error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
    assert abs(error_px) <= 3.0 * m.apex_uncertainty_m / truth.metres_per_pixel + 0.3


def test_a_tracked_frame_corrects_only_what_it_reads_and_measures_as_the_whole_corrected_frame() -> None:
    view, stage, rng, hints = _pinhole(5, -0.08, 0.4)
    frames = [stage.frame(rng, view.apex_m * (1.0 + 0.004 * i))[0] for i in range(3)]
    first = measure_frame(frames[0], pipe_radius_m=view.pipe_radius_m, hints=hints)
    assert first.quality == "ok" and first.track is not None and first.track.lens is not None
    second = measure_frame(frames[1], pipe_radius_m=view.pipe_radius_m, hints=hints, previous=first)
    assert second.tracked and second.quality == "ok"
    lens = first.track.lens
    from dea_bench.vision.measure import _setting

    setting, _ = _setting(frames[1], view.pipe_radius_m, None, None, 0, None, None, None, hints)
    whole = track_module.measure_tracked(corrected(frames[1], lens), first.track, setting)
    assert whole is not None and whole.apex_px == second.apex_px
    # Without the lens the same frames measure otherwise (the correction is in effect).
    plain = _raw(frames[0], view.pipe_radius_m)  # (as the frame shows it: no lens estimated either)
    assert plain.apex_px is not None and first.apex_px is not None and abs(plain.apex_px - first.apex_px) > 0.2
    # A track is used only with the lens it was made with (its positions are that frame's).
    assert not track_module.usable(first.track, replace(setting, lens=None))


def test_the_overlay_of_a_corrected_measurement_is_drawn_on_the_corrected_frame() -> None:
    view, stage, rng, hints = _pinhole(1, 0.09, 0.35)
    image, _ = stage.frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints)
    assert m.geometry is not None and m.geometry.lens is not None
    plain = replace(m, geometry=replace(m.geometry, lens=None))
    assert np.array_equal(draw_overlay(image, m), draw_overlay(corrected(image, m.geometry.lens), plain))


def test_the_simulated_camera_draws_its_own_lens_else_the_benchs() -> None:
    from dea_bench.bench.config import BenchConfig
    from dea_bench.simulators.bench import true_lens

    own = {"fx_px": 900.0, "k1": -0.1}
    config = BenchConfig.model_validate(
        {"camera": {"width": 1280, "height": 960, **LENS}, "simulation": {"camera": own}}
    )
    assert config.simulation is not None
    assert true_lens(config.simulation.camera, config.camera, (1280, 960)) == Lens(900.0, 900.0, 639.5, 479.5, k1=-0.1)
    bench_lens = true_lens(BenchConfig.model_validate({"simulation": {}}).camera, config.camera, (1280, 960))
    assert bench_lens is not None and bench_lens.k1 == LENS["k1"] and bench_lens.cx_px == LENS["cx_px"]
    assert true_lens(config.simulation.camera.model_copy(update={"k1": None}), None, (1280, 960)) is None


def test_a_lens_for_another_frame_size_or_without_its_focal_length_is_a_bad_argument() -> None:
    view, stage, rng, hints = _pinhole(1, 0.09, 0.35)
    image, _ = stage.frame(rng)
    with pytest.raises(ValueError, match="calibrated on 640x480 frames"):
        measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=replace(hints, lens_size_px=(640, 480)))
    with pytest.raises(ValueError, match="give fx_px"):
        measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=replace(hints, fx_px=None))
    assert set(LENS_FIELDS) <= set(ViewHints.__dataclass_fields__)


# ---- the lens estimated from the frame itself: the pipe's walls (vision/lens_estimate.py) ----


def _raw(image: np.ndarray, radius_m: float):  # type: ignore[no-untyped-def]
    """The frame measured as it is (no lens, none estimated): detect on the whole frame."""
    from dea_bench.vision.detect import detect
    from dea_bench.vision.measure import _setting

    setting, region = _setting(image, radius_m, None, None, 0, None, None, None, None)
    assert not isinstance(setting, ProfileMeasurement)
    return detect(region, setting)


def test_k1_from_straight_lines_bent_by_a_known_radial_lens_is_recovered() -> None:
    # Two straight, converging walls in the ideal frame, put through scenegen's lens (OpenCV's
    # k1 with the half diagonal as focal length): the fit finds k1 within its error.
    rows = np.arange(600.0, 900.0)
    for k1 in (-0.09, 0.05):
        lens = radial_lens(k1, 1280, 960)
        walls = []
        for x_top, slope in ((180.0, -0.01), (1010.0, 0.012)):
            xd, yd = lens.distort(x_top + slope * (rows - 600.0) - 0.5, rows - 0.5)
            noise = np.random.default_rng(1).normal(0.0, 0.05, rows.size)
            walls.append((xd + 0.5 + noise, yd + 0.5))
        estimate = estimate_k1(walls, 1280, 960)
        assert estimate is not None and estimate.pinned
        assert abs(estimate.k1 - k1) <= 2.0 * estimate.k1_std and estimate.k1_std < 0.02
        assert estimate.residual_px < 0.1


def test_walls_that_bend_unlike_one_radial_lens_do_not_pin_k1() -> None:
    # One wall bowed outwards, the other inwards (a tube pressing on it, a shadow): the walls'
    # own k1 disagree, and the frame keeps its flag.
    rows = np.arange(600.0, 900.0)
    t = (rows - 750.0) / 300.0
    walls = [(200.0 - 3.0 * (0.25 - t**2), rows + 0.5), (1000.0 - 3.0 * (0.25 - t**2), rows + 0.5)]
    estimate = estimate_k1(walls, 1280, 960)
    assert estimate is not None and not estimate.agree and not estimate.pinned


@pytest.mark.parametrize("seed, k1, centre_col", [(11, 0.08, 0.62), (12, -0.09, 0.4), (13, -0.06, 0.58)])
def test_a_lens_not_given_is_estimated_from_the_walls_and_the_apex_ok(seed: int, k1: float, centre_col: float) -> None:
    view, stage, rng, _ = _pinhole(seed, k1, centre_col)
    image, truth = stage.frame(rng)
    raw = _raw(image, view.pipe_radius_m)
    assert raw.quality == "distorted" and raw.geometry is not None  # the walls bend: as before
    estimate = estimate_from_walls(to_gray(image), raw.geometry, 1280, 960)
    assert estimate is not None and estimate.pinned
    assert abs(estimate.k1 - k1) <= 2.0 * estimate.k1_std and estimate.k1_std < 0.03
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert "estimated from the pipe's walls" in m.detail
    assert m.geometry is not None and m.geometry.lens is not None and m.geometry.lens.k1 == estimate.k1
    assert m.apex_deflection_m is not None and m.apex_uncertainty_m is not None
    error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
    sigma_px = m.apex_uncertainty_m / truth.metres_per_pixel
    assert abs(error_px) <= 2.0 and abs(error_px) <= 3.0 * sigma_px + 0.3
    # k1's error is in the apex's: more than the frame corrected for the true lens carries.
    given = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=_pinhole(seed, k1, centre_col)[3])
    assert given.apex_uncertainty_m is not None and m.apex_uncertainty_m > given.apex_uncertainty_m


def test_a_frame_whose_walls_do_not_show_is_measured_as_before() -> None:
    # The pipe spans most of the frame: its walls are beyond the frame's sides, no lens is seen
    # nor estimated (ok as without this, or flagged as then).
    rng = np.random.default_rng(21)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=0.05, span=0.85, centre_col=0.5)
    image, _ = make_stage(view, rng).frame(rng)
    raw = _raw(image, view.pipe_radius_m)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert raw.geometry is None or estimate_from_walls(to_gray(image), raw.geometry, 1280, 960) is None
    assert m.quality == raw.quality and m.apex_px == raw.apex_px
    assert m.geometry is None or m.geometry.lens is None


def test_walls_that_begin_well_below_the_rim_found_say_it_is_not_the_clamp() -> None:
    # The grease stops at 94 % of the radius, seen from 1.1 degrees above: its lower edge is
    # taken for the rim, 18 px above the pipe's top, where the walls begin. Corrected for the
    # lens the walls give, that apex is 11 px off: it must not be "ok".
    rng = np.random.default_rng(31)
    view = random_view(
        rng, (1280, 960), camera="pinhole", k1=-0.095, elevation_deg=1.15, electrode=0.94, span=0.52, centre_col=0.5
    )
    image, truth = make_stage(view, rng).frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    if m.apex_deflection_m is not None:
        assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel <= max(2.0, 0.01 * truth.apex_px)
    raw = _raw(image, view.pipe_radius_m)
    if raw.quality == "distorted":
        assert m.quality != "ok" or "walls" not in m.detail


# ---- one wall in the frame (the other beyond its edge) ------------------------------------


def test_k1_from_one_straight_wall_bent_by_a_known_radial_lens_is_recovered() -> None:
    rows = np.arange(600.0, 900.0)
    for k1 in (-0.09, 0.08):
        lens = radial_lens(k1, 1280, 960)
        xd, yd = lens.distort(180.0 - 0.01 * (rows - 600.0) - 0.5, rows - 0.5)
        noise = np.random.default_rng(2).normal(0.0, 0.05, rows.size)
        estimate = estimate_k1([(xd + 0.5 + noise, yd + 0.5)], 1280, 960)
        assert estimate is not None and estimate.walls == 1 and estimate.pinned
        assert abs(estimate.k1 - k1) <= 2.0 * estimate.k1_std


def test_one_wall_is_not_asked_alone_where_both_show() -> None:
    view, stage, rng, _ = _pinhole(12, -0.09, 0.4)
    image, _ = stage.frame(rng)
    raw = _raw(image, view.pipe_radius_m)
    assert raw.geometry is not None and raw.geometry.feet_u_px is not None
    left, right = raw.geometry.feet_u_px
    centre_x, _ = raw.geometry.rim.from_rim(0.5 * (left + right), 0.0)
    gray = to_gray(image)
    assert one_wall_bend(gray, raw.geometry.rim, float(centre_x), 0.5 * (right - left), 640.0) is None


@pytest.mark.parametrize("seed, k1, centre_col", [(53, 0.1, 0.32), (55, 0.095, 0.66)])
def test_a_lopsided_dome_whose_one_wall_in_the_frame_bends_is_measured_for_that_walls_lens(
    seed: int, k1: float, centre_col: float
) -> None:
    # The pipe off-centre, one wall beyond the frame's edge: the lens stretches the dome's outer
    # flank, the footprint is lopsided, and the one wall bends. Without the lens: distorted, not
    # occluded; measured again for the lens that wall gives, the dome is symmetric and ok.
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=k1, centre_col=centre_col, span=0.58)
    image, truth = make_stage(view, rng).frame(rng)
    assert min(truth.pipe_edges_x_px) < 0 or max(truth.pipe_edges_x_px) > 1280  # one wall out
    raw = _raw(image, view.pipe_radius_m)
    assert raw.quality == "distorted" and "the only one in the frame" in raw.detail, raw.detail
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and "one wall in the frame" in m.detail, m.detail
    assert m.apex_deflection_m is not None and m.apex_uncertainty_m is not None
    error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
    assert abs(error_px) <= 2.0 and abs(error_px) <= 3.0 * m.apex_uncertainty_m / truth.metres_per_pixel + 0.3
