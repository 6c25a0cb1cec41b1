"""The run record: atomic run.json, synced rows and events, and a SIGKILL that keeps them."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.run.record import Recorder, default_run_dir, read_events, read_run, read_steps


def make(tmp_path: Path) -> Recorder:
    return Recorder(
        tmp_path / "run",
        protocol_path=tmp_path / "p.toml",
        protocol_text="name = 'p'\n",
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )


def test_run_json_goes_running_then_final(tmp_path: Path) -> None:
    recorder = make(tmp_path)
    recorder.start(protocol_name="p", calibration={"amplifier": {"gain_v_per_v": 500.0}})
    info = read_run(recorder.run_dir)
    assert info["status"] == "running" and info["end_time"] is None
    assert info["protocol"]["content"] == "name = 'p'\n"
    assert info["bench"]["path"] == "built-in simulated bench"
    assert {"python", "numpy", "scipy", "opencv-python-headless", "pyvisa", "pyserial", "dea-bench"} <= set(
        info["software"]
    )
    recorder.finish("aborted", "leak", detail="pressure fell")
    info = read_run(recorder.run_dir)
    assert (info["status"], info["reason"], info["detail"]) == ("aborted", "leak", "pressure fell")
    assert info["end_time"] >= info["start_time"]
    assert not list(recorder.run_dir.glob("*.tmp"))


def test_steps_csv_has_unit_columns_and_empty_cells_for_missing_values(tmp_path: Path) -> None:
    recorder = make(tmp_path)
    recorder.start()
    recorder.step(
        {
            "time_s": 1.5,
            "step": 0,
            "voltage_set_v": 1000.0,
            "apex_measured_m": 7.25e-3,
            "current_a": None,
            "error_rel": float("nan"),
            "model": "neo-hookean",
            "step_status": "ok",
        }
    )
    recorder.step({"time_s": 2.5, "step": 1, "voltage_set_v": 1100.0, "apex_measured_m": 7.5e-3})
    with pytest.raises(KeyError, match="voltage_kv"):
        recorder.step({"voltage_kv": 1.0})
    recorder.finish("completed", "completed")
    with open(recorder.run_dir / "steps.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == COLUMNS
    assert rows[0]["current_a"] == "" and rows[0]["error_rel"] == ""
    assert rows == read_steps(recorder.run_dir)
    # numpy reads it as it is: named columns, missing numbers as NaN
    table = np.genfromtxt(recorder.run_dir / "steps.csv", delimiter=",", names=True, dtype=float, encoding="utf-8")
    assert list(table["voltage_set_v"]) == [1000.0, 1100.0]
    assert list(table["apex_measured_m"]) == [7.25e-3, 7.5e-3]
    assert np.isnan(table["current_a"]).all()
    assert read_run(recorder.run_dir)["steps_recorded"] == 2


def test_events_carry_bench_time_and_tracebacks(tmp_path: Path) -> None:
    recorder = make(tmp_path)
    recorder.start()
    recorder.event("abort", 12.5, level="error", reason="breakdown")
    try:
        raise ValueError("boom")
    except ValueError as exc:
        recorder.exception("exception", 13.0, exc)
    events = read_events(recorder.run_dir)
    assert events[0]["time_s"] == 12.5 and events[0]["reason"] == "breakdown"
    assert events[1]["error"] == "ValueError" and "raise ValueError" in events[1]["traceback"]


def test_frames_are_png(tmp_path: Path) -> None:
    import cv2

    recorder = make(tmp_path)
    image = (np.arange(64 * 48) % 256).astype(np.uint8).reshape(48, 64)
    path = recorder.save_frame(image, "step-0000")
    assert path.parent.name == "frames"
    assert recorder.flush_frames() == []  # written off the run's thread: wait for it
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), image)


def test_a_frame_that_cannot_be_written_is_named_in_run_json(tmp_path: Path) -> None:
    recorder = make(tmp_path)
    recorder.start()
    recorder.save_frame(np.zeros((0, 0), np.uint8), "empty")  # OpenCV refuses an empty image
    recorder.finish("completed", "completed")
    assert "empty.png" in read_run(tmp_path / "run")["frame_failures"][0]


def test_default_run_dir_is_unique(tmp_path: Path) -> None:
    first = default_run_dir(tmp_path, "fig7")
    first.mkdir()
    second = default_run_dir(tmp_path, "fig7")
    assert first.name.endswith("-fig7") and second != first and "fig7" in second.name


WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from dea_bench.protocols.balloon.row import COLUMNS
    from dea_bench.run.record import Recorder
    recorder = Recorder(
        Path(sys.argv[1]), protocol_path=None, protocol_text="", bench_path=None, bench_text=None, columns=COLUMNS
    )
    recorder.start(protocol_name="killed")
    for i in range(1000):
        recorder.step({"time_s": float(i), "step": i, "voltage_set_v": 100.0 * i, "step_status": "ok"})
        recorder.event("step_done", float(i), step=i)
        print(i, flush=True)  # only after the row is synced
        if i == 4:
            sys.stdin.readline()  # wait here, mid-run, until killed
    recorder.finish("completed", "completed")
    """
)


def test_sigkill_mid_run_keeps_every_completed_step_and_says_running(tmp_path: Path) -> None:
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(run_dir)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        reported = [int(proc.stdout.readline()) for _ in range(5)]  # type: ignore[union-attr]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert reported == [0, 1, 2, 3, 4]
    assert [int(r["step"]) for r in read_steps(run_dir)] == reported
    assert [e["step"] for e in read_events(run_dir)] == reported
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "running" and info["end_time"] is None


@pytest.mark.slow
def test_sigkill_of_a_real_dry_run_keeps_the_steps_it_showed(tmp_path: Path) -> None:
    """The same through `dea-bench run`: a step's live line is printed after its row is synced."""
    repo = Path(__file__).resolve().parents[2]
    run_dir = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dea_bench", "run", str(repo / "protocols/default-sweep.toml"), "--out", str(run_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=tmp_path,
    )
    shown = []
    try:
        for line in proc.stdout:  # type: ignore[union-attr]
            match = re.match(r"\s*(\d+)\s+\d+\s.*\[\d+/\d+,", line)  # a step's live line
            if match:
                shown.append(int(match.group(1)))
                if len(shown) == 2:
                    os.kill(proc.pid, signal.SIGKILL)
                    break
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL and shown == [0, 1]
    recorded = [int(r["step"]) for r in read_steps(run_dir)]
    assert recorded[: len(shown)] == shown  # every step it showed is on disk (a later one may be too)
    assert read_run(run_dir)["status"] == "running"
