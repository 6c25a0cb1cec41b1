"""The pipe's straight walls tell a distorting lens (vision/walls.py): bent walls are "distorted"."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import make_stage, random_view
from dea_bench.vision import ViewHints, measure_frame
from dea_bench.vision.detect import detect
from dea_bench.vision.measure import _setting
from dea_bench.vision.result import ProfileMeasurement
from dea_bench.vision.rim import RimLine
from dea_bench.vision.walls import wall_bend


def _pipe(bow_px: float, right_bow_px: float | None = None) -> np.ndarray:
    """A frame of a dark pipe below row 600 whose walls 300 px either side of column 640 bow out."""
    right_bow_px = bow_px if right_bow_px is None else right_bow_px
    yy, xx = np.mgrid[0:960, 0:1280].astype(np.float64) + 0.5
    t = (yy - 600.0) / 360.0
    shape = 4.0 * t * (1.0 - t)
    left, right = 640.0 - 300.0 - bow_px * shape, 640.0 + 300.0 + right_bow_px * shape
    image = np.where((xx > left) & (xx < right) & (yy > 600.0), 95.0, 190.0)
    image = cv2.GaussianBlur(image, (0, 0), 1.0) + np.random.default_rng(0).normal(0.0, 1.5, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("bow_px", [2.0, -1.0, 0.0])
def test_a_walls_bow_is_measured(bow_px: float) -> None:
    rim = RimLine(640.0, 600.0, 0.0, 0.01, 0.0, 100)
    bend = wall_bend(_pipe(bow_px), rim, 640.0, 270.0, 640.0)
    assert bend is not None
    # The rows start a few px under the rim: the bow over them is a little less than the drawn one.
    assert bend.bow_px == pytest.approx(bow_px, abs=0.15 + 0.3 * abs(bow_px))
    assert bend.distorted == (abs(bow_px) >= 1.0)


def test_walls_that_bow_opposite_ways_are_not_a_lens() -> None:
    bend = wall_bend(_pipe(1.5, -1.5), RimLine(640.0, 600.0, 0.0, 0.01, 0.0, 100), 640.0, 270.0, 640.0)
    assert bend is not None and not bend.distorted


@pytest.mark.parametrize("k1", [-0.08, 0.09])
def test_a_distorting_lens_is_distorted_until_the_lens_is_given(k1: float) -> None:
    rng = np.random.default_rng(202)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=k1, centre_col=0.55)
    image, truth = make_stage(view, rng).frame(rng)
    # The frame as it is (no lens given, none estimated): its walls bend.
    setting, region = _setting(image, view.pipe_radius_m, None, None, 0, None, None, None, None)
    assert not isinstance(setting, ProfileMeasurement)
    raw = detect(region, setting)
    assert raw.quality == "distorted" and "calibrate-camera" in raw.detail, raw.detail
    # measure_frame then measures it again for the lens the walls give (lens_estimate.py).
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality != "ok" or "estimated from the pipe's walls" in m.detail, m.detail
    if m.apex_deflection_m is not None:
        assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel < 2.0
    lens = ViewHints(fx_px=math.hypot(640.0, 480.0), cx_px=639.5, cy_px=479.5, k1=k1)
    corrected = measure_frame(image, pipe_radius_m=view.pipe_radius_m, hints=lens)
    assert corrected.quality == "ok", corrected.detail
    assert abs(corrected.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel < 1.0


def test_a_lens_without_distortion_keeps_the_walls_straight() -> None:
    for seed in range(3):
        rng = np.random.default_rng(210 + seed)
        view = random_view(rng, (1280, 960), camera="pinhole", centre_col=0.4 + 0.1 * seed)
        image, _ = make_stage(view, rng).frame(rng)
        assert measure_frame(image, pipe_radius_m=view.pipe_radius_m).quality == "ok"
