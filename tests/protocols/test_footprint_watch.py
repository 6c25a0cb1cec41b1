"""The dome's footprint watched across a run's frames: the scale (2 x the pipe radius across
the footprint) rests on it when only the radius is known.

The simulated camera is bumped mid-run (`camera_bump`: zoomed about the rim, which leaves the
dome's foot where it was, or shifted down); on the built-in bench's physics the true apex is
the model's, so each step's error against the prediction is the measurement's own.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from dea_bench.cli import main
from dea_bench.simulators.config import FaultSpec
from dea_bench.vision import measure_frame
from dea_bench.vision.tracking import FOOTPRINT_SIGMAS, TrackingVision
from sim_helpers import SMALL_BENCH, quick_protocol

STEPS = '"0kV", "0.5kV", "1kV", "1.5kV", "2kV"'
# The camera's fourth grab on: the run's frame at 0 kV, then steps 0 and 1, before the bump.
BUMP = """
[[simulation.faults]]
kind = "camera_bump"
after_commands = 3
instrument = "camera"
{what}
"""


def _dry_run(tmp_path: Path, what: str, capsys: Any) -> tuple[list[dict[str, str]], list[dict[str, Any]], str]:
    (tmp_path / "p.toml").write_text(quick_protocol("bumped", STEPS), encoding="utf-8")
    (tmp_path / "bench.toml").write_text(SMALL_BENCH + BUMP.format(what=what), encoding="utf-8")
    run_dir = tmp_path / "run"
    assert main(["run", str(tmp_path / "p.toml"), "--bench", str(tmp_path / "bench.toml"), "--out", str(run_dir)]) == 0
    capsys.readouterr()
    assert main(["report", str(run_dir), "--profiles", "0"]) == 0
    out = capsys.readouterr().out
    with open(run_dir / "steps.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    return rows, events, out


def _errors_in_sigmas(rows: list[dict[str, str]]) -> np.ndarray:
    return np.array([float(r["error_m"]) / float(r["apex_uncertainty_m"]) for r in rows])


@pytest.mark.e2e
def test_a_zoomed_camera_is_warned_naming_both_footprints_and_measured_on_its_new_scale(
    tmp_path: Path, capsys: Any
) -> None:
    rows, events, out = _dry_run(tmp_path, "camera_zoom = 1.02", capsys)
    changes = [e for e in events if e["kind"] == "footprint_changed"]
    assert [e["step"] for e in changes] == [2] and changes[0]["level"] == "warning"
    change = changes[0]
    assert change["footprint_px"] / change["footprint_before_px"] == pytest.approx(1.02, rel=2e-3)
    assert change["sigmas"] > FOOTPRINT_SIGMAS
    assert change["metres_per_pixel_before"] / change["metres_per_pixel"] == pytest.approx(1.02, rel=2e-3)
    assert (
        f"{change['footprint_px']:.1f} ± " in change["detail"]
        and f"{change['footprint_before_px']:.1f} ± " in change["detail"]
    )
    # Each apex on its own frames' scale: a 2 % zoom carried on the old scale would be +150 um, ~10 sigma.
    assert np.all(np.abs(_errors_in_sigmas(rows)) < 4.0), _errors_in_sigmas(rows)
    line = next(line for line in out.splitlines() if line.startswith("scale: "))
    assert f"changed once (step 2: {change['footprint_before_px']:.1f} -> {change['footprint_px']:.1f} px" in line


@pytest.mark.e2e
def test_a_shifted_camera_keeps_its_scale_and_is_not_warned(tmp_path: Path, capsys: Any) -> None:
    rows, events, out = _dry_run(tmp_path, "camera_shift_px = 3.0", capsys)
    assert not [e for e in events if e["kind"] == "footprint_changed"]
    assert np.all(np.abs(_errors_in_sigmas(rows)) < 4.0)
    assert not any(line.startswith("scale: ") for line in out.splitlines())


def _dome_frame() -> tuple[np.ndarray, Any]:
    """A rendered frame of the paper's dome (1.37 kPa) and its measurement from scratch."""
    from dea_bench.model import Membrane, predict
    from dea_bench.simulators.scene import render_side_view

    membrane = Membrane(0.016, 100e-6, 0.8e6)
    result = predict(membrane, 1370.0, 0.0, profile_points=60)
    image = render_side_view(
        result.radius_m,
        result.deflection_m,
        pipe_radius_m=0.016,
        metres_per_pixel=50e-6,
        size_px=(1280, 960),
        rng=np.random.default_rng(3),
    )
    first = measure_frame(image, pipe_radius_m=0.016)
    assert first.quality == "ok" and first.track is not None and first.track.walls is not None
    return image, first


def test_a_zoom_about_the_rim_gives_up_the_track_by_the_walls() -> None:
    image, first = _dome_frame()
    same = measure_frame(image, pipe_radius_m=0.016, previous=first)
    assert same.tracked and same.footprint_px == first.footprint_px  # a tracked frame carries the footprint
    rim_x = 640.0
    rim_y = float(first.track.rim.row_at(rim_x))  # about the rim's centre: the foot stays where it was
    zoomed = cv2.warpAffine(image, cv2.getRotationMatrix2D((rim_x, rim_y), 0.0, 1.01), image.shape[1::-1])
    again = measure_frame(zoomed, pipe_radius_m=0.016, previous=first)
    assert not again.tracked  # the walls moved apart: measured from scratch, footprint and all
    assert again.footprint_px / first.footprint_px == pytest.approx(1.01, rel=1e-3)
    assert again.apex_deflection_m == pytest.approx(first.apex_deflection_m, rel=2e-3)  # on its own scale


def test_the_watch_warns_beyond_four_sigma_and_keeps_its_footprint_within() -> None:
    vision = TrackingVision(None)
    image, first = _dome_frame()
    std = first.footprint_std_px
    assert std is not None and 0.3 < std < 1.0
    sigma = float(np.hypot(std, std))

    def seen(width_px: float) -> Any:
        return vision._compare((width_px, std), 0.016)

    base = float(first.footprint_px)
    assert seen(base) is None  # the first: the reference
    assert seen(base + 3.9 * sigma) is None  # within: no change, the reference stays
    assert seen(base - 3.9 * sigma) is None
    change = seen(base + 4.1 * sigma)
    assert change is not None and change.sigmas == pytest.approx(4.1)
    assert seen(base + 4.1 * sigma) is None  # the new footprint is the one compared from then on


def test_a_camera_bump_needs_what_it_does() -> None:
    assert FaultSpec(kind="camera_bump", after_s=1.0, camera_zoom=1.02).target == "camera"
    with pytest.raises(ValidationError, match="camera_zoom"):
        FaultSpec(kind="camera_bump", after_s=1.0)
    with pytest.raises(ValidationError, match="only to kind 'camera_bump'"):
        FaultSpec(kind="camera_loss", after_s=1.0, camera_shift_px=2.0)
