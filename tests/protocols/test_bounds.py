"""Bounds (issue 27): a duration a run waits on is refused beyond what a run can use, and a
slow watchdog rate inside the documented range gives no false breakdown."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import dea_bench as db
from dea_bench.run.record import read_run
from sim_helpers import SMALL_BENCH, quick_protocol

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"

PROTOCOL = quick_protocol("slow-watchdog", '"0.5kV", "1kV", "1.5kV", "2kV"')

BENCH = "\nwatchdog_rate_hz = {rate}" + SMALL_BENCH


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "dea_bench.cli", *args],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )


@pytest.mark.parametrize("value", ['"1h"', '"1e6s"', '"1.5s"'])
def test_a_simulated_camera_slower_than_a_frame_a_second_is_refused_with_file_field_and_value(
    tmp_path: Path, value: str
) -> None:
    bench = tmp_path / "slow-camera.toml"
    bench.write_text(f"[simulation]\n[simulation.camera]\nframe_interval_s = {value}\n")
    done = cli("check", str(ROOT / "protocols" / "default-sweep.toml"), "--bench", str(bench))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert str(bench) in lines[0] and "simulation.camera.frame_interval_s" in lines[0]
    assert value.strip('"') in lines[0] and "0 to 1 s" in lines[0]


def test_a_one_second_grab_is_still_accepted(tmp_path: Path) -> None:
    config = db.load_bench  # the loader, not a run: a bound, not a ban
    bench = tmp_path / "b.toml"
    bench.write_text('[simulation]\n[simulation.camera]\nframe_interval_s = "1s"\n')
    assert config(bench).simulation.camera.frame_interval_s == 1.0


@pytest.mark.parametrize("rate", [1, 2])
def test_a_watchdog_at_1_or_2_hz_gives_no_false_breakdown(tmp_path: Path, rate: int) -> None:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "b.toml").write_text(BENCH.format(rate=rate))
    outcome = db.run_protocol(tmp_path / "p.toml", tmp_path / "b.toml", out=tmp_path / "run")
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.exit_code) == ("completed", 0), info["detail"]
    assert info["watchdog"]["rate_hz"] == rate and info["watchdog"]["trip"] is None
