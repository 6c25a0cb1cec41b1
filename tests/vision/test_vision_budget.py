"""The apex's uncertainty by source (`ApexBudget`): each term from what it says it is.

The fit's term averages over the frames of one state; the floor, the rim's and the
scale's do not (the same pixels, the same rim and scale in each frame); the scale carries
the pipe radius's tolerance, or a given metres-per-pixel's; the floor covers what a frame
of the same state repeats (the pixel phase) on the simulated camera's frames.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.simulators.scene import render_side_view
from dea_bench.vision import ViewHints, measure_frame, measure_frames
from dea_bench.vision.detect import SYSTEMATIC_PX, UNIFORM_SIGMA

RADIUS_M = 16e-3
MPP = 50e-6


def dome(apex_m: float = 7.5e-3) -> tuple[np.ndarray, np.ndarray]:
    """The paper's corrected profile d0 (1 - rho^2)(1 - rho^2 / 3.667)."""
    r = np.linspace(0.0, RADIUS_M, 400)
    rho2 = (r / RADIUS_M) ** 2
    return r, apex_m * (1 - rho2) * (1 - rho2 / 3.667)


def frame(apex_m: float = 7.5e-3, seed: int = 0, **render) -> np.ndarray:
    r, d = dome(apex_m)
    return render_side_view(
        r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, rng=np.random.default_rng(seed), **render
    )


def test_the_terms_add_up_in_quadrature_to_the_uncertainty() -> None:
    m = measure_frame(frame(), pipe_radius_m=RADIUS_M)
    b = m.budget
    assert m.quality == "ok" and b is not None
    assert m.apex_uncertainty_m == pytest.approx(math.sqrt(b.fit_m**2 + b.floor_m**2 + b.rim_m**2 + b.scale_m**2))
    assert b.floor_m == pytest.approx(SYSTEMATIC_PX * m.metres_per_pixel)
    assert b.view_m == 0.0  # a level camera
    assert m.to_json()["budget"]["total_m"] == pytest.approx(m.apex_uncertainty_m)


def test_camera_noise_grows_the_fit_term_and_leaves_the_floor() -> None:
    quiet = measure_frame(frame(noise_std=1.0), pipe_radius_m=RADIUS_M).budget
    noisy = measure_frame(frame(noise_std=12.0), pipe_radius_m=RADIUS_M).budget
    assert quiet is not None and noisy is not None
    assert noisy.fit_m > 4.0 * quiet.fit_m
    assert noisy.floor_m == pytest.approx(quiet.floor_m, rel=1e-3)


def test_the_pipe_radius_tolerance_is_the_scale_term_and_nothing_else() -> None:
    image = frame()
    exact = measure_frame(image, pipe_radius_m=RADIUS_M)
    stated = measure_frame(image, pipe_radius_m=RADIUS_M, pipe_radius_tolerance=0.01)
    assert exact.budget is not None and stated.budget is not None
    assert stated.apex_deflection_m == exact.apex_deflection_m  # the scale's value is the same
    relative = exact.budget.scale_m / exact.apex_deflection_m
    expected = exact.apex_deflection_m * math.hypot(relative, 0.01 * UNIFORM_SIGMA)
    assert stated.budget.scale_m == pytest.approx(expected, rel=1e-6)
    assert stated.budget.scale_m > 4.0 * exact.budget.scale_m
    for name in ("fit_m", "floor_m", "rim_m", "view_m"):
        assert getattr(stated.budget, name) == getattr(exact.budget, name)


def test_a_given_scale_carries_its_own_tolerance() -> None:
    image = frame()
    given = measure_frame(image, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP)
    toleranced = measure_frame(
        image, pipe_radius_m=RADIUS_M, hints=ViewHints(metres_per_pixel=MPP, metres_per_pixel_tolerance=0.005)
    )
    assert given.budget is not None and toleranced.budget is not None
    assert given.budget.scale_m == 0.0  # a given scale without a tolerance: exact, as stated
    assert toleranced.budget.scale_m == pytest.approx(toleranced.apex_deflection_m * 0.005 * UNIFORM_SIGMA)


def test_hints_refuse_a_tolerance_outside_zero_to_one() -> None:
    with pytest.raises(ValueError, match="metres_per_pixel_tolerance"):
        measure_frame(
            frame(), pipe_radius_m=RADIUS_M, hints=ViewHints(metres_per_pixel=MPP, metres_per_pixel_tolerance=2.0)
        )
    with pytest.raises(ValueError, match="pipe_radius_tolerance"):
        measure_frame(frame(), pipe_radius_m=RADIUS_M, pipe_radius_tolerance=-0.1)


def test_only_the_fit_term_averages_over_a_held_states_frames() -> None:
    """Tracked frames of one state share the first frame's rim and scale: their median has the
    fit's term over about sqrt(n), and the floor, the rim's and the scale's whole."""
    frames = [frame(seed=s) for s in range(8)]
    single = measure_frame(frames[0], pipe_radius_m=RADIUS_M)
    several = measure_frames(frames, pipe_radius_m=RADIUS_M)
    assert single.budget is not None and several.budget is not None
    assert several.budget.floor_m == pytest.approx(single.budget.floor_m, rel=1e-3)
    assert several.budget.scale_m == pytest.approx(single.budget.scale_m, rel=1e-3)
    assert several.budget.rim_m == pytest.approx(single.budget.rim_m, rel=1e-3)
    assert several.budget.fit_m < 0.6 * single.budget.fit_m
    assert several.apex_uncertainty_m > single.budget.floor_m


@pytest.mark.parametrize("blur_px", [0.3, 0.8])
def test_the_floor_covers_what_frames_of_a_held_state_repeat(blur_px: float) -> None:
    """Noise-free frames of domes a fraction of a pixel apart: the error that every frame of
    that state would repeat (the pixel phase, the blur's pull) stays within the floor."""
    errors_px = []
    for shift in np.linspace(0.0, 1.0, 10, endpoint=False):
        apex_m = 7.4e-3 + shift * MPP
        m = measure_frame(frame(apex_m, noise_std=0.0, blur_px=blur_px), pipe_radius_m=RADIUS_M, metres_per_pixel=MPP)
        assert m.quality == "ok", m.detail
        errors_px.append(m.apex_deflection_m / MPP - apex_m / MPP)
    assert float(np.sqrt(np.mean(np.square(errors_px)))) <= SYSTEMATIC_PX
    assert float(np.max(np.abs(errors_px))) <= 2.0 * SYSTEMATIC_PX
