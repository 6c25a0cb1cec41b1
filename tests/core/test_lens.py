"""The lens model (`dea_bench.core.lens`): OpenCV's, both ways, and the lenses no camera has."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from dea_bench.core.lens import Lens, LensError, lens_from

LENS = Lens(900.0, 905.0, 640.3, 478.2, k1=-0.21, k2=0.08, p1=0.001, p2=-0.0007, k3=-0.01)


def _pixels(count: int = 500) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    return rng.uniform(0, 1280, count), rng.uniform(0, 960, count)


def test_distort_is_opencvs_projection() -> None:
    u, v = _pixels()
    rays = np.stack([(u - LENS.cx_px) / LENS.fx_px, (v - LENS.cy_px) / LENS.fy_px, np.ones_like(u)], 1)
    projected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), LENS.camera_matrix(), LENS.coefficients())
    ud, vd = LENS.distort(u, v)
    assert np.max(np.abs(projected[:, 0, 0] - ud)) < 1e-9
    assert np.max(np.abs(projected[:, 0, 1] - vd)) < 1e-9
    assert np.max(np.hypot(ud - u, vd - v)) > 20.0  # a lens that distorts: the test can fail


def test_undistort_inverts_distort() -> None:
    u, v = _pixels()
    back_u, back_v = LENS.undistort(*LENS.distort(u, v))
    assert np.max(np.abs(back_u - u)) < 1e-7 and np.max(np.abs(back_v - v)) < 1e-7


def test_a_lens_that_folds_over_within_the_frame_is_no_camera_lens() -> None:
    assert LENS.fold_problem(1280, 960) == ""
    folding = Lens(900.0, 900.0, 639.5, 479.5, k1=0.5, k2=-2.0)
    assert "folds over" in folding.fold_problem(1280, 960)
    small = Lens(900.0, 900.0, 99.5, 74.5, k1=0.5, k2=-2.0)
    assert small.fold_problem(200, 150) == ""  # the same fold lies beyond a small frame's corners


def _values(**given: float) -> SimpleNamespace:
    names = ("fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "p1", "p2", "k3")
    return SimpleNamespace(**{name: given.get(name) for name in names})


def test_lens_from_the_fields_defaults_to_the_frames_centre() -> None:
    assert lens_from(_values(), 1280, 960) is None
    assert lens_from(_values(fx_px=900.0, k1=0.0), 1280, 960) is None  # zeros: no distortion
    lens = lens_from(_values(fx_px=900.0, k1=-0.1), 1280, 960)
    assert lens == Lens(900.0, 900.0, 639.5, 479.5, k1=-0.1)


@pytest.mark.parametrize(
    "given, field, says",
    [
        ({"k1": -0.1}, "k1", "give fx_px"),
        ({"fx_px": 900.0, "p2": 0.001, "cx_px": 1400.0}, "cx_px", "principal point"),
        ({"fx_px": 900.0, "k1": 0.5, "k2": -2.0}, "k1", "folds over"),
    ],
)
def test_an_impossible_lens_names_its_field(given: dict, field: str, says: str) -> None:
    with pytest.raises(LensError) as info:
        lens_from(_values(**given), 1280, 960)
    assert info.value.field == field and says in str(info.value)
    assert str(info.value).startswith(f"{field} = ")
