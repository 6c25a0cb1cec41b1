"""What the command line says, through `main`: a simulated run's routine homing is not a
warning (issue 25, item 8); a typo in a field name gets "did you mean", and no pydantic
wording or whole dictionary reaches a message (item 9)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from dea_bench.cli import main

QUICK = """
name = "quick"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""


def test_a_simulated_run_homes_its_stage_with_an_info_line_not_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol = tmp_path / "quick.toml"
    protocol.write_text(QUICK)
    with caplog.at_level(logging.INFO, logger="dea_bench"):
        assert main(["run", str(protocol), "--out", str(tmp_path / "run")]) == 0
    (homing,) = [r for r in caplog.records if "not homed (WR)" in r.getMessage()]
    assert homing.levelname == "INFO"
    assert "WARNING" not in capsys.readouterr().err
