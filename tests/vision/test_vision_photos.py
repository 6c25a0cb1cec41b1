"""Vision on photographs of the real bench, drawn by the independent generator (scenegen).

Every phenomenon of the real bench alone and all of them together, at 1280x960, 1920x1080
and (a few) 3840x2160: the apex within 2 px on every frame and 0.5 px in the median, the
scale from the pipe within 1 %, and a quality flag only where a person would agree.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.benchmarks.scenegen import COMBINED, PHENOMENA, Stage, View, random_view
from dea_bench.vision import measure_frame, measure_frames

SIZES = {"1280x960": (1280, 960), "1920x1080": (1920, 1080)}
FRAMES = {"1280x960": 3, "1920x1080": 2}
CASES = {**PHENOMENA, "combined": COMBINED}


def _errors(size: tuple[int, int], changes: dict, frames: int, seed: int) -> list[float]:
    """Measure `frames` random views; assert each is ok; return the apex errors (px)."""
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(frames):
        view = random_view(rng, size, **changes)
        image, truth = Stage(view, rng).frame(rng)
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
        assert m.quality == truth.expected_quality == "ok", f"{m.quality}: {m.detail}"
        assert m.metres_per_pixel == pytest.approx(truth.metres_per_pixel, rel=0.01)
        assert m.tilt_rad == pytest.approx(truth.tilt_rad, abs=2e-3)
        assert m.rim_row_px == pytest.approx(truth.rim_row_px, abs=1.0)
        errors.append(m.apex_px - truth.apex_px)
    return errors


@pytest.mark.parametrize("size_name", SIZES)
@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_each_phenomenon_alone_and_combined(case: str, size_name: str) -> None:
    errors = np.abs(_errors(SIZES[size_name], CASES[case], FRAMES[size_name], seed=zlib.crc32(case.encode()) % 1000))
    assert np.max(errors) <= 2.0 and np.median(errors) <= 0.5, errors


@pytest.mark.slow
@pytest.mark.parametrize("case", ["transparent pipe", "bright cut line", "dark cut line", "texture +-12", "combined"])
def test_4k_frames(case: str) -> None:
    errors = np.abs(_errors((3840, 2160), CASES[case], 1, seed=7))
    assert np.max(errors) <= 2.0


def test_a_run_tracks_the_dome_from_frame_to_frame() -> None:
    """A series of one view, the dome rising step by step: each frame measured from the last."""
    rng = np.random.default_rng(11)
    view = random_view(rng, (1280, 960), **COMBINED)
    stage = Stage(view, rng)
    previous, errors = None, []
    for apex_m in np.linspace(0.9, 1.1, 8) * view.apex_m:
        image, truth = stage.frame(rng, apex_m, exposure=float(rng.uniform(0.9, 1.1)))
        m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, previous=previous)
        assert m.quality == "ok", m.detail
        errors.append(abs(m.apex_px - truth.apex_px))
        previous = m
    assert max(errors) <= 2.0 and np.median(errors) <= 0.5
    several = measure_frames([stage.frame(rng)[0] for _ in range(3)], pipe_radius_m=view.pipe_radius_m)
    assert several.quality == "ok" and several.apex_deflection_m == pytest.approx(view.apex_m, rel=0.01)


# ---- flags only where a person would agree ---------------------------------------------


def _measure(view: View, seed: int = 0):
    rng = np.random.default_rng(seed)
    image, truth = Stage(view, rng).frame(rng)
    return measure_frame(image, pipe_radius_m=view.pipe_radius_m), truth


@pytest.mark.parametrize(
    "changes, expected",
    [
        ({"rim_row": 0.1, "span": 0.6}, "clipped"),  # the top of the dome is above the frame
        ({"span": 0.95, "centre_col": 0.3}, "clipped"),  # its foot is beyond the left side
        ({"dome": False}, "no_dome"),  # the membrane lies flat
        ({"exposure": 0.03}, "dark"),
    ],
    ids=["clipped top", "clipped side", "flat membrane", "dark"],
)
def test_flags_where_a_person_sees_them(changes: dict, expected: str) -> None:
    rng = np.random.default_rng(5)
    view = random_view(rng, (1280, 960), **{**COMBINED, **changes})
    m, truth = _measure(view)
    assert truth.expected_quality == expected
    assert m.quality == expected, m.detail
    assert m.detail  # the reason, in words
    if expected != "no_dome":
        assert m.apex_deflection_m is None


@pytest.mark.parametrize("level", [110, 245], ids=["grey card", "white card"])
def test_a_top_hidden_behind_a_card_is_flagged(level: int) -> None:
    rng = np.random.default_rng(6)
    view = random_view(rng, (1280, 960), backdrop="texture")
    image, truth = Stage(view, rng).frame(rng)
    x, y = int(truth.apex_x_px), int(truth.apex_y_px)
    image[max(y - 80, 0) : y + 30, x - 200 : x + 200] = level  # held in front of the top
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "weak_edge" and m.apex_deflection_m is None and m.detail


@pytest.mark.parametrize("backdrop", ["plain", "texture", "paper"])
def test_a_backdrop_alone_is_no_rim(backdrop: str) -> None:
    rng = np.random.default_rng(3)
    view = random_view(rng, (1280, 960), backdrop=backdrop, texture_grey=12.0, objects=True)
    stage = Stage(view, rng)
    image = np.clip(stage.backdrop + rng.normal(0, 2, stage.backdrop.shape), 0, 255).astype(np.uint8)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    assert m.quality == "no_rim" and m.apex_deflection_m is None and m.detail


# ---- what the bench knows, where one frame cannot decide --------------------------------


def test_a_reference_frame_makes_the_dome_the_only_change() -> None:
    rng = np.random.default_rng(21)
    view = random_view(rng, (1280, 960), **COMBINED)
    stage = Stage(view, rng)
    reference, _ = stage.frame(rng, dome=False, exposure=1.05)
    image, truth = stage.frame(rng, exposure=0.95)
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, reference=reference)
    assert m.quality == "ok", m.detail
    assert m.apex_px == pytest.approx(truth.apex_px, abs=1.0)


def test_hints_give_the_rim_and_the_scale() -> None:
    """A dome so wide that the pipe's shoulders leave the frame, a dark cut line: the rim
    cannot be told from the dome's foot in one frame, but the bench file knows it."""
    rng = np.random.default_rng(8)
    view = random_view(rng, (1280, 960), span=0.8, wall_m=4e-3, cut_line="dark", cut_line_px=3.0)
    image, truth = Stage(view, rng).frame(rng)
    hints = {"rim_row_px": truth.rim_row_px, "tilt_rad": truth.tilt_rad, "metres_per_pixel": truth.metres_per_pixel}
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, **hints)
    assert m.quality == "ok" and m.scale_source == "given"
    assert m.apex_px == pytest.approx(truth.apex_px, abs=0.5)
    assert m.rim_row_px == pytest.approx(truth.rim_row_px, abs=1e-6)


def test_a_region_of_interest_excludes_a_dark_object_beside_the_pipe() -> None:
    rng = np.random.default_rng(9)
    view = random_view(rng, (1280, 960), span=0.3, centre_col=0.62)
    image, truth = Stage(view, rng).frame(rng)
    image[100:900, 40:330] = 25  # a black box beside the bench, larger than the dome
    x0 = int(truth.pipe_edges_x_px[0]) - 60
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m, roi_px=(x0, 0, 1280, 960))
    assert m.quality == "ok", m.detail
    assert m.apex_px == pytest.approx(truth.apex_px, abs=1.0)


# ---- the committed hard frames (JPEG, as the camera saves them) --------------------------

DATA = Path(__file__).parents[1] / "data" / "vision"
TRUTH = json.loads((DATA / "vision-frames.json").read_text())


@pytest.mark.parametrize("name", sorted(TRUTH))
def test_committed_hard_frames(name: str) -> None:
    truth = TRUTH[name]
    image = cv2.imread(str(DATA / name), cv2.IMREAD_UNCHANGED)
    m = measure_frame(image, pipe_radius_m=truth["view"]["pipe_radius_m"])
    assert m.quality == truth["expected_quality"], m.detail
    if m.quality == "ok":
        assert m.apex_px == pytest.approx(truth["apex_px"], abs=2.0)
        assert m.metres_per_pixel == pytest.approx(truth["metres_per_pixel"], rel=0.01)


def test_committed_hard_frames_median_error() -> None:
    errors = []
    for name, truth in TRUTH.items():
        if truth["expected_quality"] == "ok":
            image = cv2.imread(str(DATA / name), cv2.IMREAD_UNCHANGED)
            m = measure_frame(image, pipe_radius_m=truth["view"]["pipe_radius_m"])
            errors.append(abs(m.apex_px - truth["apex_px"]) if m.apex_px is not None else np.inf)
    assert np.median(errors) <= 0.5, errors
