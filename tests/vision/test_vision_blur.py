"""The edge's bias from defocus and the camera's tone curve (issue 26, vision/blur.py)."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import make_stage, random_view
from dea_bench.vision import ViewHints, measure_frame
from dea_bench.vision.blur import edge_profile


def _frame(seed: int, **changes):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", **changes)
    image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


@pytest.mark.parametrize("gamma, defocus_px", [(1.0, 5.0), (2.2, 3.0), (2.2, 5.0)])
def test_a_wide_blurred_tone_mapped_edge_is_found_in_linear_light(gamma: float, defocus_px: float) -> None:
    view, image, truth = _frame(4, gamma=gamma, defocus_px=defocus_px)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "ok", m.detail
    assert abs(m.apex_px - truth.apex_px) <= 0.8
    assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel <= 0.8


def test_the_tone_curve_is_read_off_a_wide_edge() -> None:
    view, image, truth = _frame(4, gamma=2.2, defocus_px=5.0)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    x, y = m.geometry.frame_points()
    top = y <= float(np.min(y)) + 3.0
    bias, gamma, width = edge_profile(image, x[top], y[top], darker_below=True)
    assert gamma > 1.5 and width > 4.0  # (on edges already corrected: the tone curve is still seen)
    # A sharp linear edge: no tone curve seen, next to no bias.
    view, image, truth = _frame(4)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    x, y = m.geometry.frame_points()
    top = y <= float(np.min(y)) + 3.0
    bias, gamma, width = edge_profile(image, x[top], y[top], darker_below=True, gamma=1.0)
    assert abs(bias) < 0.1


def test_a_stated_gamma_corrects_a_sharp_edge() -> None:
    view, image, truth = _frame(5, gamma=2.2)
    plain = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    stated = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=ViewHints(gamma=2.2))
    assert stated.quality == "ok"
    # Not yet the 0.3 px on a sharp edge (2-3 samples across it): the error halves.
    assert abs(stated.apex_px - truth.apex_px) < 0.6 * abs(plain.apex_px - truth.apex_px)


@pytest.mark.parametrize("gamma, defocus_px", [(2.2, 3.0), (2.2, 5.0)])
def test_a_tracked_series_takes_the_first_frames_edge_bias_off_its_own_edges(gamma: float, defocus_px: float) -> None:
    """A tracked frame finds its top edge with the plain step centroid, which a tone-mapped
    defocus pulls into the dark (by 2.3 px at 5 px): the first frame's bias is taken off."""
    rng = np.random.default_rng(4)
    view = random_view(rng, (1280, 960), camera="pinhole", gamma=gamma, defocus_px=defocus_px)
    stage = make_stage(view, rng)
    image, truth = stage.frame(rng)
    previous = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert previous.quality == "ok" and previous.track is not None
    assert abs(previous.track.top_bias_px) > 0.5  # a bias to take off: the test sees the case
    tracked = 0
    for rise in (1.005, 1.01, 1.015, 1.02):
        image, truth = stage.frame(rng, rise * view.apex_m)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
        assert m.quality == "ok", m.detail
        if m.tracked:  # (a defocused wall's span can scatter past the zoom check: then measured afresh)
            tracked += 1
            assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel <= 0.8
        previous = m if m.track is not None else previous
    assert tracked >= 3
