"""No energizing blind (issue 27): before a case's HV is enabled, with the pressure set, one
frame at 0 kV is grabbed and measured; an unmeasurable scene stops the run there."""

from __future__ import annotations

from pathlib import Path

import pytest

import dea_bench as db
from dea_bench.run.record import read_events, read_run, read_steps
from sim_helpers import quick_protocol

PROTOCOL = quick_protocol("blind", '"0.5kV", "1kV", "1.5kV"')

BENCH = """
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[interlock]
[pressure_head]
[transducer]
[camera]
width = {width}
height = {height}
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
{scene}
"""


def run(tmp_path: Path, width: int, height: int, scene: str = "") -> db.api.RunOutcome:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "b.toml").write_text(BENCH.format(width=width, height=height, scene=scene))
    return db.run_protocol(tmp_path / "p.toml", tmp_path / "b.toml", out=tmp_path / "run")


@pytest.mark.parametrize(
    "width, height, scene",
    [
        pytest.param(1, 1, "", id="1x1-camera"),
        pytest.param(640, 480, "background_grey = 0\nhighlight_grey = 0\nnoise_std = 0\n", id="black-scene"),
    ],
)
def test_an_unmeasurable_scene_at_0kv_stops_the_run_before_hv_is_enabled(
    tmp_path: Path, width: int, height: int, scene: str
) -> None:
    outcome = run(tmp_path, width, height, scene)
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.result.reason, outcome.exit_code) == ("aborted", "vision_blind", 3), info
    assert "frame at 0 kV" in info["detail"] and "HV not enabled" in info["detail"]
    kinds = [e["kind"] for e in read_events(outcome.run_dir)]
    assert "frame_at_0kv" in kinds and "hv_enabled" not in kinds  # never energized
    assert read_steps(outcome.run_dir) == []
    assert info["hv_off"]["verified"] is True


def test_a_measurable_scene_is_looked_at_once_at_0kv_then_energized(tmp_path: Path) -> None:
    outcome = run(tmp_path, 640, 480)
    assert (outcome.status, outcome.exit_code) == ("completed", 0)
    events = read_events(outcome.run_dir)
    kinds = [e["kind"] for e in events]
    looked = [e for e in events if e["kind"] == "frame_at_0kv"]
    assert len(looked) == 1 and looked[0]["vision_quality"] == "ok"
    assert kinds.index("frame_at_0kv") < kinds.index("hv_enabled")
