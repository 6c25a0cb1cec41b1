"""The electrode measurement against frames rendered from a known rectangle."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.simulators.uniaxial import render_strip
from dea_bench.vision import electrode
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
