"""A camera above or below the clamp plane (issue 26): the elevation from the foot's bow,
the clamp line through the feet, the apex above the clamp plane on the pipe's axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.benchmarks import vision as vision_benchmark
from dea_bench.benchmarks.scenegen import REAL_CAMERA, make_stage, random_view, real_camera_view
from dea_bench.vision import ViewHints, measure_frame
from dea_bench.vision.perspective import apex_from_silhouette


def _frame(elevation_deg: float, seed: int, **changes):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", elevation_deg=elevation_deg, **changes)
    image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


@pytest.mark.parametrize(
    "elevation_deg, pipe",
    [
        (-1.5, "opaque"),
        (-3.0, "opaque"),
        (1.5, "transparent"),
        (4.5, "opaque"),
        (8.0, "transparent"),
    ],
)
def test_the_elevation_and_the_apex_above_the_clamp_plane(elevation_deg: float, pipe: str) -> None:
    view, image, truth = _frame(elevation_deg, seed=11, camera_distance_m=0.3, pipe=pipe, apex_m=6.6e-3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(distance_m=0.3))
    assert m.quality == "ok", m.detail
    assert m.rim_source == "feet" and m.elevation_rad is not None
    assert math.degrees(m.elevation_rad) == pytest.approx(elevation_deg, abs=0.15)
    error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
    assert abs(error_px) <= max(0.6, 0.004 * truth.apex_px)
    assert abs(error_px) <= 3.0 * m.apex_uncertainty_m / truth.metres_per_pixel + 0.3


def test_without_the_distance_the_perspective_is_in_the_uncertainty() -> None:
    for elevation_deg, seed in ((6.0, 3), (3.0, 4)):
        view, image, truth = _frame(elevation_deg, seed=seed, camera_distance_m=0.3)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
        assert m.elevation_rad is not None
        if elevation_deg == 6.0 and m.quality != "ok":  # 1.51 px: just past what an ok apex may be
            assert m.quality == "uncertain" and "distance" in m.detail, m.detail
            continue
        assert m.quality == "ok", m.detail
        error_m = m.apex_deflection_m - truth.apex_m
        assert abs(error_m) <= 3.0 * m.apex_uncertainty_m


def test_a_level_camera_keeps_the_straight_rim() -> None:
    view, image, truth = _frame(0.0, seed=5, camera_distance_m=0.3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and m.elevation_rad is None and m.rim_source != "feet"
    assert abs(m.apex_px - truth.apex_px) < 0.3


def test_a_given_elevation_that_the_frame_contradicts_is_a_warning() -> None:
    view, image, _ = _frame(5.0, seed=6, camera_distance_m=0.3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(elevation_rad=math.radians(-2.0)))
    assert "disagrees" in m.detail and m.elevation_rad is not None and m.elevation_rad > 0


def test_the_silhouettes_top_of_a_sphere_gives_its_apex() -> None:
    """s_top = Rs - (Rs - a) cos e for a spherical cap; the formula inverts it (to e^4)."""
    sphere, apex = 400.0, 150.0
    for e in np.radians([-8.0, -3.0, 2.0, 8.0]):
        top = sphere - (sphere - apex) * math.cos(e)
        assert apex_from_silhouette(top, 1.0 / sphere, float(e)) == pytest.approx(apex, abs=0.05)


# ---- honest flags: something crossing the dome -----------------------------------------------


@pytest.mark.parametrize("seed", [1, 3, 5, 8])
def test_a_cable_behind_the_top_is_never_a_flat_membrane(seed: int) -> None:
    view, image, truth = _frame(0.0, seed=seed, cable=True)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality != "no_dome"
    if m.quality == "ok":
        assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel <= max(2.0, 0.01 * truth.apex_px)
    else:
        assert m.apex_deflection_m is None and m.detail


def test_a_cable_across_the_top_is_measured_past_and_said_where() -> None:
    view, image, truth = _frame(0.0, seed=8, cable=True)  # the cable over the dome's top (occlusion.py)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok" and "a cable?" in m.detail and "at row" in m.detail, m.detail
    assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel <= max(2.0, 0.01 * truth.apex_px)


@pytest.mark.parametrize("occluder", ["finger", "tweezers"])
def test_a_finger_or_tweezers_on_a_flank_gives_no_wrong_apex(occluder: str) -> None:
    for seed in range(4):
        view, image, truth = _frame(0.0, seed=seed, occluder=occluder)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
        if m.apex_deflection_m is not None:
            error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
            assert abs(error_px) <= max(2.0, 0.01 * truth.apex_px), (seed, m.quality, m.detail)


@pytest.mark.parametrize("electrode", [0.72, 0.8, 0.9])
def test_an_electrode_short_of_the_clamp_is_not_taken_for_the_dome(electrode: float) -> None:
    """The grease's lower edge is no rim: the clear membrane's outline goes on below it."""
    view, image, truth = _frame(0.0, seed=21, electrode=electrode, apex_m=6e-3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    if m.apex_deflection_m is not None:
        error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
        assert abs(error_px) <= max(2.0, 0.01 * truth.apex_px), (m.quality, m.detail)
    else:
        assert m.quality == "no_rim" and "short of the clamp" in m.detail


def test_a_steady_sweep_of_10_px_a_frame_is_tracked() -> None:
    """The next apex is predicted from the last two: tracking engages from the third frame."""
    from dea_bench.benchmarks.scenegen import Stage

    rng = np.random.default_rng(3)
    view = random_view(rng, (1280, 960))
    stage = Stage(view, rng)
    start_px = view.apex_m / view.metres_per_pixel - 40.0
    previous = None
    tracked = []
    for k in range(8):
        image, truth = stage.frame(rng, (start_px + 10.0 * k) * view.metres_per_pixel)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
        assert m.quality == "ok" and abs(m.apex_px - truth.apex_px) < 0.1
        previous = m if m.track is not None else previous
        tracked.append(m.tracked)
    assert all(tracked[2:])


def test_from_below_the_pipes_outer_radius_settles_the_clamp_line() -> None:
    """Over the footprint the near wall's ellipse is nearly a parabola: its A (the pipe's outer
    radius) and the clamp line trade off; the walls beside the dome give A, and with it the line."""
    from dea_bench.vision.perspective import fit_ellipse_foot, outer_half_width

    rng = np.random.default_rng(103)
    view = random_view(rng, (1280, 960), camera="pinhole", elevation_deg=-4.0, camera_distance_m=0.3, pipe="opaque")
    image, truth = make_stage(view, rng).frame(rng)
    gray = image if image.ndim == 2 else image.mean(axis=2)
    centre = truth.apex_x_px
    outer = outer_half_width(gray, centre, truth.rim_row_px + 3.0, math.tan(truth.tilt_rad), truth.pipe_radius_px)
    assert outer is not None
    assert outer[0] == pytest.approx(truth.pipe_outer_radius_px, rel=0.01)
    # Without A the fit's line is uncertain by what A's range moves it: far more than with A.
    x = np.linspace(centre - 0.9 * truth.pipe_radius_px, centre + 0.9 * truth.pipe_radius_px, 120)
    t = (x - centre) / truth.pipe_outer_radius_px
    y = truth.rim_row_px - 12.0 * np.sqrt(1.0 - t * t)  # the wall's top, bowing up
    scanned = fit_ellipse_foot(x, y, centre, truth.pipe_radius_px)
    given = fit_ellipse_foot(x, y, centre, truth.pipe_radius_px, truth.pipe_outer_radius_px)
    assert scanned is not None and given is not None
    assert given[0] == pytest.approx(truth.rim_row_px, abs=1e-6)
    assert math.sqrt(scanned[3][0, 0]) > 2.0 and math.sqrt(given[3][0, 0]) < 0.1


def test_an_apex_too_uncertain_for_ok_says_which_hint_would_settle_it() -> None:
    rng = np.random.default_rng(301)
    view = random_view(rng, (1280, 960), camera="pinhole", elevation_deg=-6.0, camera_distance_m=0.35)
    image, truth = make_stage(view, rng).frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "uncertain" and m.apex_deflection_m is None and "give" in m.detail
    assert m.apex_px is not None and m.apex_uncertainty_px is not None
    hints = ViewHints(metres_per_pixel=truth.metres_per_pixel, distance_m=0.35)
    given = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=hints)
    assert given.quality == "ok", given.detail
    assert abs(given.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel < 2.0


def _error_px(m, truth) -> float:
    return (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel


@pytest.mark.parametrize("elevation_deg, seed", [(-2.5, 11), (-2.5, 12), (-2.5, 13), (-4.8, 13)])
def test_from_below_the_clamp_lines_model_error_is_in_the_apex_budget(elevation_deg: float, seed: int) -> None:
    """From below, the foot is seen through the bore's water and the clamp line through it
    comes out ~0.8 px high (perspective.CLAMP_FLOOR_BELOW_PX): with the scale and the camera's
    distance given, the apex's error is within its stated uncertainty (the fit's statistics
    alone said 0.1 px), and with the scale alone, a frame that would be 2.6 px off is no ok."""
    view, image, truth = _frame(elevation_deg, seed, camera_distance_m=0.39)
    known = ViewHints(metres_per_pixel=truth.metres_per_pixel, distance_m=0.39)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=known)
    assert m.quality == "ok" and m.elevation_rad is not None and m.elevation_rad < 0, m.detail
    assert abs(_error_px(m, truth)) <= 1.5 * m.apex_uncertainty_px
    scale_only = measure_frame(
        image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(metres_per_pixel=truth.metres_per_pixel)
    )
    if scale_only.quality == "ok":
        assert abs(_error_px(scale_only, truth)) <= max(2.0, 0.01 * truth.apex_px)
    if elevation_deg < -4.0:
        assert scale_only.quality == "uncertain" and "distance" in scale_only.detail, scale_only.detail


def _chamfer_row_frame(index: int):
    """Frame `index` of `dea-bench benchmark vision`'s chamfer row (elevation +-3 deg, a bright chamfer)."""
    names = list(REAL_CAMERA)
    name = next(n for n in names if "chamfer" in n)
    rng = np.random.default_rng(vision_benchmark._SEED + 100 + names.index(name))
    for _ in range(index + 1):
        view = real_camera_view(rng, (1280, 960), REAL_CAMERA[name])
        image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


def test_a_lower_edge_that_is_not_one_ellipse_widens_the_clamp_line() -> None:
    """From just below the clamp plane (-0.53 deg) with a bright chamfer, the lower edge mixes
    the grease's underside seen through the bore with the chamfer's band: the ellipse fits
    it with residuals of 0.28 px rms (clean frames 0.02-0.08 px) and puts the clamp line
    2.4 px high. With the scale given the apex would be ok 2.75 px off; the misfit's term
    (perspective.MISFIT_GAIN) makes it uncertain."""
    view, image, truth = _chamfer_row_frame(8)
    assert view.elevation_deg == pytest.approx(-0.529, abs=1e-3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(metres_per_pixel=truth.metres_per_pixel))
    error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel if m.apex_deflection_m else 0.0
    assert m.quality != "ok" or abs(error_px) <= 2.0, (m.quality, error_px)
    assert m.quality == "uncertain" and "rim line" in m.detail, m.detail


def test_a_scattered_lower_edge_is_not_taken_for_a_level_one() -> None:
    """At -0.86 deg the chamfer's band and the underside leave the lower edge 3.4 px rms from
    any ellipse, so its 2 px bow is within the fit's scatter. That is no evidence of a level
    camera: the straight foot through it put the apex 3.8 px off, ok with the scale given.
    It is now no_rim, the lower edge not one ellipse."""
    view, image, truth = _chamfer_row_frame(5)
    assert view.elevation_deg == pytest.approx(-0.859, abs=1e-3)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(metres_per_pixel=truth.metres_per_pixel))
    assert m.quality == "no_rim" and "not one ellipse" in m.detail, (m.quality, m.detail)
