"""The independent scene generator (dea_bench.benchmarks.scenegen): its truth is what it draws."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import (
    N_WATER,
    REAL_CAMERA,
    CameraStage,
    Pinhole,
    Stage,
    View,
    dome_height,
    make_stage,
    pipe_optics,
    random_view,
    real_camera_view,
    shoot,
)

PLAIN = View(noise_std=0.0, blur_px=0.0, pipe="opaque", backdrop_grey=200.0, shape="plate")


@pytest.mark.parametrize("tilt_rad, cut_line", [(0.0, "none"), (0.03, "dark"), (-0.02, "bright")])
def test_dome_coverage_is_the_area_under_the_profile(tilt_rad: float, cut_line: str) -> None:
    """Each column's darkening, summed, is the integral of the dome's height over the column."""
    view = View(**{**PLAIN.__dict__, "tilt_rad": tilt_rad, "cut_line": cut_line})
    stage = Stage(view, np.random.default_rng(0))
    apex_px = 150.3
    image, _ = stage.scene(apex_px)
    u_dense = np.linspace(-stage.inner_px, stage.inner_px, 200_001)
    x_curve, y_curve = stage._to_image(u_dense, dome_height("plate", stage.inner_px, apex_px, np.abs(u_dense)))
    rows = np.arange(image.shape[0])
    for column in range(380, 900, 37):
        x = column + (np.arange(2000) + 0.5) / 2000  # a fine midpoint rule over the column
        top = np.interp(x, x_curve, y_curve)
        last = int(np.floor(np.min(stage.rim_y(x)) - stage.line_half_px))  # rows wholly above the line
        area = float(np.mean(np.clip(last - top, 0.0, None)))
        u = (column + 0.5 - stage.cx) * stage.cos_t + (rows + 0.5 - stage.cy) * stage.sin_t
        v = (column + 0.5 - stage.cx) * stage.sin_t - (rows + 0.5 - stage.cy) * stage.cos_t
        grease = stage._grease(u, v, apex_px)
        cover = (200.0 - image[:, column]) / (200.0 - grease)
        assert float(cover[:last].sum()) == pytest.approx(area, abs=1e-3)


def test_truth_places_the_apex_and_the_rim() -> None:
    view = View(tilt_rad=0.02, centre_col=0.47, rim_row=0.66, noise_std=0.0, blur_px=0.0)
    image, truth = shoot(view)
    assert truth.apex_px == pytest.approx(view.apex_m / view.metres_per_pixel)
    assert truth.rim_row_px == pytest.approx(0.66 * 960 + (640 - 0.47 * 1280) * np.tan(0.02))
    # Just above the apex: backdrop; just below: grease.
    x, y = int(truth.apex_x_px), truth.apex_y_px
    assert image[int(y - 2), x] > 150 and image[int(y + 2), x] < 60
    assert truth.expected_quality == "ok" and truth.footprint_px == pytest.approx(2 * truth.pipe_radius_px)


def test_pipe_optics_inverts_and_dims_the_backdrop() -> None:
    u = np.array([0.0, 5.0, 50.0, 95.0])
    seen, transmission = pipe_optics(u, inner_px=80.0, outer_px=100.0, screen_px=600.0)
    assert seen[0] == 0.0
    assert seen[1] < 0 and seen[2] < 0  # a water lens focuses in front of a far backdrop
    assert np.all(transmission < 1.0) and transmission[3] < transmission[0]  # grazing rays reflect
    # Thin walls: the water fills the view up to the outer edge when n_water * inner > outer.
    assert N_WATER * 80.0 > 100.0


@pytest.mark.parametrize(
    "change",
    [
        {"cut_line": "bright"},
        {"cut_line": "dark"},
        {"highlight": 0.04},
        {"margin_m": 0.4e-3},
        {"backdrop": "texture"},
        {"backdrop": "wall"},
        {"backdrop": "paper"},
        {"backdrop": "diffuser"},
        {"objects": True},
        {"side_light": 0.4},
        {"vignetting": 0.3},
        {"jpeg_quality": 80},
        {"pipe": "opaque"},
    ],
    ids=lambda change: next(iter(change)),
)
def test_each_phenomenon_switches_on_alone(change: dict) -> None:
    base = View(noise_std=0.0)
    plain, truth = shoot(base, seed=4)
    changed, changed_truth = shoot(View(**{**base.__dict__, **change}), seed=4)
    assert np.any(plain != changed)
    assert changed_truth.apex_px == truth.apex_px and changed_truth.rim_row_px == truth.rim_row_px


def test_colour_frames_and_reference_frames() -> None:
    stage = Stage(View(color=True, jpeg_quality=90), np.random.default_rng(1))
    image, truth = stage.frame(np.random.default_rng(2))
    assert image.shape == (960, 1280, 3)
    flat, flat_truth = stage.frame(np.random.default_rng(3), dome=False)
    assert flat_truth.expected_quality == "no_dome" and flat_truth.apex_px == 0.0
    x, y = int(truth.apex_x_px), int(truth.apex_y_px + 5)
    assert flat[y, x].mean() > image[y, x].mean() + 80  # the dome is the only change


def test_clipped_and_dark_views_say_so() -> None:
    assert shoot(View(rim_row=0.12))[1].expected_quality == "clipped"
    assert shoot(View(span=1.05))[1].expected_quality == "clipped"
    assert shoot(View(exposure=0.04))[1].expected_quality == "dark"


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="shape"):
        View(shape="egg").check()
    with pytest.raises(ValueError, match="apex_m"):
        View(apex_m=0.0).check()


# ---- the real camera (camera="pinhole") ---------------------------------------------------

CAMERA = View(camera="pinhole", noise_std=0.0, blur_px=0.0, pipe="opaque", shape="cap", width_px=640, height_px=480)


def test_pinhole_projects_and_casts_rays_back_with_distortion() -> None:
    view = View(**{**CAMERA.__dict__, "elevation_deg": 5.0, "tilt_rad": 0.02, "k1": 0.08, "centre_col": 0.35})
    camera = Pinhole(view)
    # The clamp circle's centre lands where asked; a ray through a pixel meets the point it came from.
    x, y = camera.project(np.zeros(3))
    assert (float(x), float(y)) == pytest.approx((0.35 * 640, 0.7 * 480), abs=1e-6)
    points = np.array([[0.01, 0.002, 0.004], [-0.012, -0.003, 0.0], [0.0, 0.0, 0.006]])
    px, py = camera.project(points)
    rays = camera.rays(px, py)
    to_points = points - camera.position
    to_points /= np.linalg.norm(to_points, axis=1, keepdims=True)
    assert np.allclose(rays, to_points, atol=1e-9)
    ux, uy = camera.undistort(*camera.distort(np.array([10.0, 600.0]), np.array([20.0, 400.0])))
    assert np.allclose(ux, [10.0, 600.0]) and np.allclose(uy, [20.0, 400.0])


@pytest.mark.parametrize("elevation_deg", [-8.0, -3.0, 0.0, 4.0, 8.0])
def test_the_silhouettes_top_at_an_elevation_is_the_spheres(elevation_deg: float) -> None:
    """Far away (orthographic), a spherical cap's silhouette top over the clamp centre is
    Rs - (Rs - a) cos e above it, seen at elevation e while its tangent point is on the cap."""
    view = View(**{**CAMERA.__dict__, "elevation_deg": elevation_deg, "camera_distance_m": 500.0, "apex_m": 5e-3})
    stage = CameraStage(view, np.random.default_rng(0))
    _, truth = stage.frame(np.random.default_rng(1))
    x, top, covered = stage._top_curve
    r, a = view.pipe_radius_m / stage.mpp, view.apex_m / stage.mpp
    sphere = (r * r + a * a) / (2 * a)
    e = np.radians(elevation_deg)
    expected = sphere - (sphere - a) * np.cos(e)
    centre_x, centre_y = stage.camera.project(np.zeros(3))
    seen = float(centre_y) - float(np.min(top[covered]))
    assert seen == pytest.approx(expected, abs=0.02)
    assert truth.rim_row_px == pytest.approx(float(centre_y), abs=1e-6)  # the line through the feet
    assert truth.apex_px == pytest.approx(a)


def test_level_only_and_camera_only_settings_are_kept_apart() -> None:
    with pytest.raises(ValueError, match="pinhole"):
        View(elevation_deg=2.0).check()
    with pytest.raises(ValueError, match="occluder"):
        View(camera="pinhole", occluder="hand").check()
    assert isinstance(make_stage(View(), np.random.default_rng(0)), Stage)


@pytest.mark.parametrize("name", list(REAL_CAMERA))
def test_each_real_camera_condition_draws_a_finite_frame(name: str) -> None:
    rng = np.random.default_rng(3)
    view = real_camera_view(rng, (480, 360), REAL_CAMERA[name])
    image, truth = make_stage(view, rng).frame(rng)
    assert image.dtype == np.uint8 and image.shape[:2] == (360, 480)
    assert truth.apex_px == pytest.approx(view.apex_m / view.metres_per_pixel)
    # The dome is there: darker than the backdrop just under the apex's image.
    x, y = int(truth.apex_x_px), int(truth.apex_y_px)
    gray = image if image.ndim == 2 else image.mean(axis=2)
    assert float(gray[y + 3 : y + 8, x - 2 : x + 3].mean()) < 0.6 * view.backdrop_grey * view.exposure


def test_a_tone_curve_keeps_flat_levels_and_moves_the_blurred_edge() -> None:
    """gamma changes nothing where the scene is flat; a blurred step's half-grey moves towards the dark."""
    base = {**CAMERA.__dict__, "defocus_px": 4.0}
    linear = shoot(View(**base), seed=2)[0].astype(float)
    toned = shoot(View(**{**base, "gamma": 2.2}), seed=2)[0].astype(float)
    assert abs(float(linear[20, 20]) - float(toned[20, 20])) <= 1.0
    assert float(toned.mean()) > float(linear.mean())  # the dark dome's blurred edge brightens


def test_the_pipes_walls_go_on_to_the_frames_bottom_through_a_pincushion_lens() -> None:
    """A pincushion lens (and a camera below the clamp plane) spreads the walls lower down beyond
    the clamp plane's corners: the pipe is drawn out to its silhouette there, not cut off."""
    rng = np.random.default_rng(201)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=0.1, pipe="opaque", centre_col=0.5)
    image, _ = make_stage(view, rng).frame(rng)
    camera = Pinhole(view)
    outer_m = view.pipe_radius_m + view.wall_m
    depth = np.linspace(0.0, -0.03, 3000)
    x, y = camera.project(np.stack([np.full_like(depth, outer_m), np.zeros_like(depth), depth], axis=1))
    for row in (800, 940):
        expected = float(np.interp(row + 0.5, y, x))
        profile = image[row, int(expected) - 12 : int(expected) + 12].astype(float)
        edge = int(expected) - 12 + int(np.argmax(np.abs(np.diff(profile)))) + 1
        assert abs(edge - expected) < 1.5, (row, edge, expected)
