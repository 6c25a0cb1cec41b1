"""`dea-bench check`, `run` and `report` end to end, on the built-in simulated bench."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dea_bench.cli import main
from dea_bench.run.record import read_run, read_steps

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)


REPO = Path(__file__).resolve().parents[2]

# Short and coarse, so a run costs about a second of wall time.
QUICK = """
name = "quick"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = {steps}
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""

SMALL_BENCH = """
[amplifier]
max_output_v = "{max_v}"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[transducer]
[camera]
width = 640
height = 480
[simulation]
[simulation.camera]
metres_per_pixel = "100um"
{faults}
"""


def quick(tmp_path: Path, steps: str = '["0kV", "1kV"]') -> Path:
    path = tmp_path / "quick.toml"
    path.write_text(QUICK.format(steps=steps))
    return path


def bench(tmp_path: Path, max_v: str = "3kV", faults: str = "") -> Path:
    path = tmp_path / "bench.toml"
    path.write_text(SMALL_BENCH.format(max_v=max_v, faults=faults))
    return path


def test_check_prints_every_step_with_its_prediction(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(REPO / "protocols/default-sweep.toml")]) == 0
    out = capsys.readouterr().out
    table = [line for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert len(table) == 9  # 0-2 kV and back in 0.5 kV steps
    assert "pre-flight ok" in out and "REFUSED" not in out
    apex_mm = [float(line.split()[5]) for line in table]
    assert apex_mm[0] == apex_mm[-1] and apex_mm[4] == max(apex_mm)  # up and down again


def test_check_lists_every_problem_and_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    protocol = quick(tmp_path, '["0kV", "1.5kV", "2kV"]')
    assert main(["check", str(protocol), "--bench", str(bench(tmp_path, max_v="1kV"))]) == 2
    err = capsys.readouterr().err
    assert "2 problem(s)" in err and "step 1" in err and "step 2" in err and "max output 1 kV" in err


def test_check_names_file_field_and_value_of_a_bad_protocol(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        QUICK.format(steps='["0kV"]')
        .replace('"0.8MPa"', '"0.8 furlongs"')
        .replace("frames_per_step = 1", "frames_per_step = -1")
    )
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: specimen.modulus = '0.8 furlongs'" in err and "frames_per_step = -1" in err


def test_run_completes_and_report_plots_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "run"
    assert main(["run", str(quick(tmp_path)), "--bench", str(bench(tmp_path)), "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert "run completed" in out and f"record: {out_dir}" in out
    assert len([line for line in out.splitlines() if line.strip().startswith(("0 ", "1 "))]) == 2
    info = read_run(out_dir)
    assert info["status"] == "completed" and info["bench"]["content"].startswith("\n[amplifier]")
    assert len(read_steps(out_dir)) == 2
    assert main(["run", str(quick(tmp_path)), "--out", str(out_dir)]) == 2  # a record is never overwritten
    assert "already holds a run" in capsys.readouterr().err
    assert main(["report", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert "max |error|" in out
    assert {"apex_vs_voltage.png", "error_vs_voltage.png", "profiles.png", "summary.txt"} <= {
        p.name for p in out_dir.iterdir()
    }


def test_a_refused_run_energizes_nothing_and_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "run"
    code = main(
        [
            "run",
            str(quick(tmp_path, '["0kV", "2kV"]')),
            "--bench",
            str(bench(tmp_path, max_v="1kV")),
            "--out",
            str(out_dir),
        ]
    )
    assert code == 2
    assert "REFUSED by the pre-flight, nothing energized" in capsys.readouterr().err
    assert not out_dir.exists()


def test_an_aborted_run_exits_3_with_the_reason(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "run"
    faults = '[[simulation.faults]]\nkind = "breakdown"\nat_voltage = "0.8kV"\n'
    code = main(["run", str(quick(tmp_path)), "--bench", str(bench(tmp_path, faults=faults)), "--out", str(out_dir)])
    assert code == 3
    assert "aborted: breakdown: current" in capsys.readouterr().err
    assert read_run(out_dir)["reason"] == "breakdown"


def test_report_of_a_folder_that_is_not_a_run_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_sigterm_to_a_running_command_aborts_it_safely(tmp_path: Path) -> None:
    out_dir = tmp_path / "run"
    # Long enough (a dry run takes well under a second a step) that the signal lands mid-run.
    sweep = [f"{0.1 * (i if i <= 20 else 40 - i):.1f}kV" for i in range(41)]
    protocol = quick(tmp_path, "[" + ", ".join(f'"{v}"' for v in sweep) + "]")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dea_bench",
            "run",
            str(protocol),
            "--bench",
            str(bench(tmp_path)),
            "--out",
            str(out_dir),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for the first measured step
            steps = out_dir / "steps.csv"
            if steps.exists() and len(steps.read_text().splitlines()) >= 2:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err
    info = json.loads((out_dir / "run.json").read_text())
    assert (info["status"], info["reason"], info["safe"]) == ("aborted", "sigterm", True)
    assert "aborted: sigterm" in err
    assert 1 <= len(read_steps(out_dir)) < len(sweep)


def test_a_real_bench_always_runs_on_real_time(tmp_path: Path) -> None:
    from dea_bench.bench.config import BenchConfig, load_bench
    from dea_bench.core.clock import RealClock, VirtualClock
    from dea_bench.session import choose_clock

    simulated = load_bench(None)
    assert isinstance(choose_clock(simulated, realtime=False), VirtualClock)
    assert isinstance(choose_clock(simulated, realtime=True), RealClock)
    real = BenchConfig(function_generator={"address": "TCPIP0::192.0.2.1::INSTR"}, pressure_head={"mode": "manual"})
    assert real.simulation is None
    assert isinstance(choose_clock(real, realtime=False), RealClock)


def test_live_lines_plain_when_piped_and_rich_on_a_terminal() -> None:
    import io

    from dea_bench.run.live import PlainLive, RichLive, make_live

    row = {
        "step": 3,
        "case": 0,
        "voltage_set_v": 1500.0,
        "voltage_monitor_v": 1498.0,
        "current_a": 2e-7,
        "pressure_set_pa": 1370.0,
        "pressure_measured_pa": 1368.0,
        "apex_predicted_m": 7.808e-3,
        "apex_measured_m": 7.81e-3,
        "error_m": 0.002e-3,
        "apex_calibrated_m": 7.815e-3,
        "step_status": "ok",
    }
    assert type(make_live(io.StringIO())) is PlainLive

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    for stream in (io.StringIO(), Tty()):
        live = make_live(stream)
        live.start(4, 20.0, 0.0, [5.0, 10.0, 15.0, 18.0])
        live.step(row, 12.0)
        live.event("step_warning", {"detail": "error beyond the warn tolerance"}, 12.0)
        live.stop("aborted", "leak", "pressure fell")
        text = stream.getvalue()
        assert "1.50kV" in text and "1.368kPa" in text and "7.808mm" in text and "+0.002mm" in text
        assert "7.815mm" in text and "-0.005mm" in text  # the calibrated prediction and the error against it
        if isinstance(live, PlainLive) and not isinstance(live, RichLive):  # rich wraps at the terminal's width
            header = next(line for line in text.splitlines() if line.startswith("step"))
            assert header.split()[8:] == ["pred", "cal", "meas", "error", "cal", "err", "status"]
            line = next(line for line in text.splitlines() if "7.808mm" in line)
            assert line.index("7.815mm") < line.index("7.810mm") < line.index("+0.002mm") < line.index("-0.005mm")
        assert "!! step_warning: error beyond the warn tolerance" in text and "run aborted: leak" in text
    assert isinstance(make_live(Tty()), RichLive)
    assert PlainLive(io.StringIO()).time_left_s(0.0) == 0.0
    live = PlainLive(io.StringIO())
    live.start(4, 20.0, 0.0, [5.0, 10.0, 15.0, 18.0])
    live.step(row, 6.0)
    assert live.time_left_s(6.0) == 15.0  # planned: 20 s in all, the first step ends at 5 s


def test_a_zero_error_shows_without_a_minus_sign() -> None:
    from dea_bench.run.live import format_step

    row = {"step": 0, "case": 0, "apex_measured_m": 7.376e-3, "apex_calibrated_m": 7.376e-3 + 1e-12, "error_m": -4e-7}
    line = format_step(row)
    assert "+0.000mm" in line and "-0.000" not in line  # the fit step's own calibrated error, and -0.4 um
    assert "-0.001mm" in format_step({**row, "error_m": -1e-6})  # a real negative error keeps its sign


@pytest.mark.parametrize("bench_file", [None, "simulated.toml"])
def test_the_duration_estimate_is_within_ten_percent_of_the_dry_run(tmp_path: Path, bench_file: str | None) -> None:
    """check's and the live line's plan counts the stage's moves, the head's settling, the ramps,
    the dwells and the frames: within 10 % of the bench time the dry run then takes."""
    root = Path(__file__).parents[2]
    argv = ["run", str(root / "protocols" / "default-sweep.toml"), "--out", str(tmp_path / "run")]
    if bench_file is not None:
        argv += ["--bench", str(root / "benches" / bench_file)]
    assert main(argv) == 0
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    took_s = info["bench_time_end_s"] - info["bench_time_start_s"]
    assert info["estimated_duration_s"] == pytest.approx(took_s, rel=0.10)
