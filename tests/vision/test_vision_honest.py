"""Never `ok` when wrong (issue 26): an electrode short of the clamp is measured on the clamp where
its clear outline meets the pipe (seen level) or flagged, and a rim hint the frame contradicts is
flagged; the same views with the electrode to the clamp, or the right hint, are not."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import make_stage, random_view
from dea_bench.vision import ViewHints, measure_frame


def _frame(seed: int, **changes):
    rng = np.random.default_rng(seed)
    view = random_view(rng, (1280, 960), camera="pinhole", **changes)
    image, truth = make_stage(view, rng).frame(rng)
    return view, image, truth


# The clear membrane's outline beyond the grease: long and curving (a cap's grease to 72 %), short
# and ending on the pipe's top (to 93 %, from above), faint and wide (a 4 px defocus, sRGB).
SHORT_ELECTRODES = {
    "to 72 %, curving": {"electrode": 0.72, "shape": "cap"},
    "to 93 %, from above, onto the pipe's top": {"electrode": 0.93, "elevation_deg": 4.0, "chamfer": 0.02},
    "to 90 %, defocused 4 px, tone curve": {"electrode": 0.9, "defocus_px": 4.0, "gamma": 2.2, "elevation_deg": 3.5},
    "to 85 %, from below": {"electrode": 0.85, "elevation_deg": -3.0},
}


# Seen level, the clear outline's end on the pipe's top is the clamp (vision/clamp.py): measured.
# Out of the clamp plane the pipe's top beside the foot is not the clamp line: flagged.
MEASURED_SHORT = {"to 72 %, curving"}


@pytest.mark.parametrize("name", sorted(SHORT_ELECTRODES))
@pytest.mark.parametrize("seed", [1, 2])
def test_an_electrode_short_of_the_clamp_is_measured_on_the_clamp_or_flagged(name: str, seed: int) -> None:
    view, image, truth = _frame(seed, **SHORT_ELECTRODES[name])
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    if name in MEASURED_SHORT:
        assert m.quality == "ok" and m.rim_source == "clear_margin", m.detail
    if m.quality == "ok":  # it must then be right, and measured on the clamp
        error_px = (m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel
        assert abs(error_px) < 2.0 and m.rim_source == "clear_margin", (error_px, m.rim_source)
    else:
        assert m.apex_deflection_m is None


@pytest.mark.parametrize("name", sorted(SHORT_ELECTRODES))
@pytest.mark.parametrize("seed", [1, 2])
def test_the_same_view_with_the_electrode_to_the_clamp_has_no_clear_margin(name: str, seed: int) -> None:
    view, image, _ = _frame(seed, **{**SHORT_ELECTRODES[name], "electrode": 1.0})
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert "stops short of the clamp" not in m.detail and m.quality != "no_rim", m.detail


def _hints(truth, row_off_px: float = 0.0, tilt_off_rad: float = 0.0) -> dict:
    # The camera's distance too: out of the clamp plane, the perspective's shift of the clamp
    # line is what a hint may differ by from the frame's own, unknown without it.
    hints = ViewHints(
        rim_row_px=truth.rim_row_px + row_off_px,
        tilt_rad=truth.tilt_rad + tilt_off_rad,
        metres_per_pixel=truth.metres_per_pixel,
        distance_m=truth.view["camera_distance_m"],
    )
    return {"hints": hints}


@pytest.mark.parametrize("elevation_deg", [0.0, 4.0, -3.0])
def test_a_rim_hint_the_frame_contradicts_is_bad_hint(elevation_deg: float) -> None:
    view, image, truth = _frame(7, elevation_deg=elevation_deg)
    right = measure_frame(image, pipe_radius_m=view.pipe_radius_m, **_hints(truth))
    assert right.quality == "ok" and right.rim_source == "given", right.detail
    assert abs(right.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel < 2.0
    for row_off, tilt_off in ((6.0, 0.0), (-6.0, 0.0), (40.0, 0.0), (0.0, 0.02)):
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, **_hints(truth, row_off, tilt_off))
        assert m.quality == "bad_hint", (row_off, tilt_off, m.quality, m.detail)
        assert m.apex_deflection_m is None and "has the camera moved?" in m.detail


def test_a_rim_hint_is_what_measures_an_electrode_short_of_the_clamp_and_a_stale_one_is_refused() -> None:
    view, image, truth = _frame(3, electrode=0.8)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, **_hints(truth))
    assert m.quality == "ok", m.detail
    assert abs(m.apex_deflection_m - truth.apex_m) / truth.metres_per_pixel < 1.0
    # The clear membrane's outline reaches the hint's row: one 6 px above it, or 30 px below, does not.
    for row_off in (-6.0, 30.0):
        stale = measure_frame(image, pipe_radius_m=view.pipe_radius_m, **_hints(truth, row_off))
        assert stale.quality == "bad_hint", (row_off, stale.detail)


def test_a_tracked_series_with_a_stale_hint_is_flagged_from_its_first_frame() -> None:
    rng = np.random.default_rng(4)
    view = random_view(rng, (1280, 960), camera="pinhole")
    stage = make_stage(view, rng)
    first, truth = stage.frame(rng)
    hints = _hints(truth, 8.0)
    m = measure_frame(first, pipe_radius_m=view.pipe_radius_m, **hints)
    assert m.quality == "bad_hint" and m.track is None
    second, _ = stage.frame(rng, view.apex_m * 1.004)
    assert measure_frame(second, pipe_radius_m=view.pipe_radius_m, previous=m, **hints).quality == "bad_hint"
