"""Something crossing the dome (issue 26): a cable behind its top, a finger or tweezers in front of
a flank, a specular streak cutting into a flank. The columns it crosses are left out and the apex,
the footprint and the rim measured from the rest (vision/occlusion.py); where too little is left,
the frame stays flagged. Scored against the scene generator's exact truth, in metres."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import make_stage, random_view, real_camera_view
from dea_bench.vision import measure_frame
from dea_bench.vision.occlusion import clean_outline, fit_symmetric, gap_middle
from dea_bench.vision.walls import wall_span


def _frame(seed: int, **changes):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", camera_distance_m=0.25, **changes)
    image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


def _error_px(m, truth) -> float:
    return (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel


OCCLUDED = {
    "a cable behind the top": {"cable": True},
    "a fingertip on a flank": {"occluder": "finger"},
    "tweezers on a flank": {"occluder": "tweezers"},
    "a specular streak on a flank": {"streak": 180.0},
}


@pytest.mark.parametrize("name", sorted(OCCLUDED))
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_the_apex_is_measured_past_what_crosses_the_dome(name: str, seed: int) -> None:
    view, image, truth = _frame(seed, **OCCLUDED[name])
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert abs(_error_px(m, truth)) < 2.0, (_error_px(m, truth), m.detail)
    assert abs(m.metres_per_pixel / truth.metres_per_pixel - 1.0) < 0.01
    if OCCLUDED[name].get("cable"):  # the top's own columns are crossed: no track, each frame afresh
        assert m.track is None


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_a_cable_is_named_with_where_it_crosses(seed: int) -> None:
    view, image, truth = _frame(seed, cable=True)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert "a cable?" in m.detail and "crosses the dome's top at row" in m.detail, m.detail
    row = float(m.detail.split("at row ")[1].split(" ")[0])
    assert abs(row - truth.apex_y_px) < 0.1 * truth.pipe_radius_px + 2.0  # the cable passes behind the top


# Tweezers whose tines reach the frame's top (seed 3) or side (seed 7): at the first dark
# threshold they join the dome and run into the border; the dome alone does not.
@pytest.mark.parametrize("seed", [3, 7])
def test_tweezers_reaching_in_from_the_border_are_not_the_dome(seed: int) -> None:
    view, image, truth = _frame(seed, occluder="tweezers")
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert "crosses the dome's outline" in m.detail, m.detail
    assert abs(_error_px(m, truth)) < 2.0, (_error_px(m, truth), m.detail)


@pytest.mark.parametrize("changes", [{"rim_row": 0.12}, {"span": 1.05}])
def test_a_dome_the_border_cuts_stays_clipped_with_tweezers_reaching_in(changes: dict) -> None:
    view, image, _ = _frame(3, occluder="tweezers", **changes)
    assert measure_frame(image, pipe_radius_m=view.pipe_radius_m).quality == "clipped"


def test_a_finger_over_a_foot_leaves_the_rim_to_the_seen_side() -> None:
    # A fingertip over the left flank down to the foot: its lower edge is no part of the dome's
    # (which bowed as no ellipse, no_rim): the feet past it, the lower edge beside it.
    rng = np.random.default_rng(18)
    view = real_camera_view(rng, (1280, 960), {"occluder": "finger"})
    image, truth = make_stage(view, rng).frame(rng)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert "left foot mirrored" in m.detail, m.detail
    assert abs(_error_px(m, truth)) < 2.0, (_error_px(m, truth), m.detail)
    assert abs(m.metres_per_pixel / truth.metres_per_pixel - 1.0) < 0.01


def _hide_top(image: np.ndarray, truth, share: float, grey: float = 45.0) -> np.ndarray:
    """The frame with a dark band over the dome's top: from above the apex down `share` of its height."""
    out = image.astype(np.float64).copy()
    top = int(math.floor(truth.apex_y_px - 6.0))
    bottom = int(math.ceil(truth.apex_y_px + share * truth.apex_px))
    out[top:bottom] = grey
    return np.clip(out, 0, 255).astype(image.dtype)


@pytest.mark.parametrize("seed", [11, 12])
def test_a_top_hidden_over_a_wide_span_stays_flagged(seed: int) -> None:
    view, image, truth = _frame(seed)
    m = measure_frame(_hide_top(image, truth, 0.45), pipe_radius_m=view.pipe_radius_m)
    assert m.quality != "ok" and m.apex_deflection_m is None, (m.quality, m.detail)


@pytest.mark.parametrize("share", [0.05, 0.1, 0.2, 0.3, 0.45])
def test_a_hidden_top_is_never_ok_with_a_wrong_apex(share: float) -> None:
    for seed in (11, 12, 13):
        view, image, truth = _frame(seed)
        m = measure_frame(_hide_top(image, truth, share), pipe_radius_m=view.pipe_radius_m)
        if m.quality == "ok":
            assert abs(_error_px(m, truth)) < max(2.0, 0.01 * truth.apex_px), (share, seed, m.detail)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_a_dome_nothing_crosses_has_nothing_left_out(seed: int) -> None:
    view, image, truth = _frame(seed)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert "crosses" not in m.detail, m.detail


# A blurred, tone-compressed flank's column edges scatter by a px or two: a lone column off its
# continuation, or off by less than the edge's own stray, is no crossing (these frames, 4 px of
# defocus under a 2.2 tone curve, had a flank's lower part left out and its foot mirrored).
@pytest.mark.parametrize("seed", [12, 13, 15, 18])
def test_a_blurred_dome_nothing_crosses_has_nothing_left_out(seed: int) -> None:
    view, image, truth = _frame(seed, gamma=2.2, defocus_px=4.0)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert "crosses" not in m.detail, m.detail
    assert abs(_error_px(m, truth)) < 2.0, (_error_px(m, truth), m.detail)


def _cap(u: np.ndarray, axis: float, sphere: float, apex: float) -> np.ndarray:
    return np.sqrt(sphere**2 - (u - axis) ** 2) - (sphere - apex)


def test_the_symmetric_curve_finds_a_caps_apex_and_axis_from_its_flanks_alone() -> None:
    rng = np.random.default_rng(0)
    axis, apex, radius = 7.3, 120.0, 300.0
    sphere = (radius**2 + apex**2) / (2 * apex)
    u = np.arange(-radius + 5, radius - 5, 1.0)
    v = _cap(u, axis, sphere, apex) + rng.normal(0.0, 0.1, u.size)
    seen = np.abs(u - axis) > 60.0  # the top hidden over 120 columns
    fit = fit_symmetric(u[seen & (v > 40)], v[seen & (v > 40)], gap_middle(u[seen], v[seen]), 250.0)
    assert fit is not None
    assert abs(fit.axis_u_px - axis) < 0.2
    assert abs(fit.apex_px - apex) < 0.3


def test_a_run_off_the_curve_on_one_flank_is_left_out_and_the_rest_kept() -> None:
    rng = np.random.default_rng(1)
    axis, apex, radius = -4.0, 140.0, 320.0
    sphere = (radius**2 + apex**2) / (2 * apex)
    u = np.arange(-radius + 5, radius - 5, 1.0)
    v = _cap(u, axis, sphere, apex) + rng.normal(0.0, 0.1, u.size)
    crossed = (u > 120.0) & (u < 160.0)
    v[crossed] -= 4.0  # something in front of the right flank: the edge found lower
    cleaned = clean_outline(u, v, 0.0, float(v.max()))
    assert cleaned is not None and len(cleaned.runs) == 1
    first, last, _ = cleaned.runs[0]
    assert first <= 121.0 and last >= 159.0 and last - first < 60.0
    assert np.all(~cleaned.kept[crossed]) and np.count_nonzero(~cleaned.kept) < 60
    assert abs(cleaned.outline.apex_px - apex) < 0.2


def _finger_series(seed: int, occluder: str = "finger"):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", camera_distance_m=0.25, occluder=occluder)
    return view, make_stage(view, rng), rng


@pytest.mark.parametrize(("occluder", "seed"), [("finger", 11), ("finger", 12), ("tweezers", 13)])
def test_a_series_with_something_over_a_flank_is_tracked_past_it(occluder: str, seed: int) -> None:
    """The crossed columns are left out of the track's searches: the next frames are tracked,
    as accurate as measured afresh, and each says what crosses. Where the finger hides a wall
    under the clamp (seed 12), that wall cannot be re-measured to see that the view did not
    zoom: those frames are measured afresh, and only for that reason."""
    view, stage, rng = _finger_series(seed, occluder)
    first_image, _ = stage.frame(rng)
    previous = measure_frame(first_image, pipe_radius_m=view.pipe_radius_m)
    assert previous.quality == "ok" and "crosses the dome's outline" in previous.detail, previous.detail
    assert previous.track is not None
    for rise in (1.005, 1.01):
        image, truth = stage.frame(rng, rise * view.apex_m)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
        fresh = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
        walls = previous.track.walls
        assert m.tracked or (walls is not None and wall_span(image, walls) is None), m.detail
        assert m.quality == "ok" and "crosses the dome's outline" in m.detail, m.detail
        assert abs(_error_px(m, truth)) < 2.0
        assert abs(m.apex_deflection_m - fresh.apex_deflection_m) / truth.metres_per_pixel < 0.3
        previous = m if m.track is not None else previous


@pytest.mark.parametrize("seed", [11, 12])
def test_a_finger_moving_onto_the_top_of_a_tracked_series_is_never_ok_with_a_wrong_apex(seed: int) -> None:
    view, stage, rng = _finger_series(seed)
    first_image, _ = stage.frame(rng)
    previous = measure_frame(first_image, pipe_radius_m=view.pipe_radius_m)
    assert previous.track is not None
    stage._draw[3], stage._draw[4] = -2.2, 2.4  # the fingertip over the top, beside the axis
    image, truth = stage.frame(rng, 1.005 * view.apex_m)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
    assert not m.tracked
    if m.quality == "ok":
        assert abs(_error_px(m, truth)) < 2.0, (_error_px(m, truth), m.detail)
