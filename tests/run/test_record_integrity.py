"""Records that verify themselves (issue 27): each steps.csv row is checked against the file
on disk at every step and the whole file at the end; a record truncated, replaced or
overwritten mid-run, or a write that fails (a full disk) in the step loop or in the
watchdog's monitor log, fails the run with `record_lost`, HV off, never exit 0."""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path
from typing import Any

import pytest

import dea_bench as db
from dea_bench.run import record
from dea_bench.run.record import check_record, read_events, read_run, read_steps
from dea_bench.safety import watchdog
from dea_bench.safety.signature import SignatureLimits
from sim_helpers import SMALL_BENCH, quick_protocol

LIMITS = SignatureLimits(
    current_limit_a=800e-6, monitor_collapse=0.5, monitor_check_above_v=200.0, monitor_over=0.2, slew_rate_v_per_s=1e4
)

PROTOCOL = quick_protocol("record-integrity", '"0.5kV", "1kV", "1.5kV", "2kV"')

BENCH = SMALL_BENCH


def files(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "bench.toml").write_text(BENCH)
    return tmp_path / "p.toml", tmp_path / "bench.toml"


def run(tmp_path: Path, on_step: Any = None) -> Any:
    protocol, bench = files(tmp_path)
    return db.run_protocol(protocol, bench, out=tmp_path / "run", on_step=on_step)


def assert_lost_with_hv_off(outcome: Any, words: str) -> dict[str, Any]:
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.result.reason, outcome.exit_code) == ("failed", "record_lost", 1), info["detail"]
    assert (info["status"], info["reason"]) == ("failed", "record_lost")
    assert words in info["detail"] or any(words in d for d in info.get("record_damage", [])), info
    assert info["hv_off"]["verified"] is True
    assert max(float(r["voltage_set_v"]) for r in read_steps(outcome.run_dir)) < 2000.0  # stopped early
    return info


def test_a_steps_csv_truncated_mid_run_is_record_lost_with_hv_off_and_restored(tmp_path: Path) -> None:
    def truncate(row: dict[str, Any]) -> None:
        if row["step"] == 1:
            os.truncate(tmp_path / "run" / "steps.csv", 0)  # what `truncate -s 0 RUN/steps.csv` does

    outcome = run(tmp_path, truncate)
    info = assert_lost_with_hv_off(outcome, "truncated")
    rows = read_steps(outcome.run_dir)
    assert len(rows) == info["steps_recorded"] >= 2  # rewritten from memory: header and every row
    assert b"\0" not in (outcome.run_dir / "steps.csv").read_bytes()
    assert any("truncated" in p for p in check_record(outcome.run_dir))


def test_a_steps_csv_overwritten_in_place_is_record_lost(tmp_path: Path) -> None:
    def overwrite(row: dict[str, Any]) -> None:
        if row["step"] == 1:
            with open(tmp_path / "run" / "steps.csv", "r+b") as handle:  # same size, other bytes
                handle.seek(-10, os.SEEK_END)
                handle.write(b"X" * 9)

    outcome = run(tmp_path, overwrite)
    assert_lost_with_hv_off(outcome, "overwritten in place")


def test_a_header_overwritten_in_place_is_found_at_the_end(tmp_path: Path) -> None:
    """Not the last row: each step's check misses it, the end's whole-file check does not."""

    def overwrite(row: dict[str, Any]) -> None:
        if row["step"] == 3:
            with open(tmp_path / "run" / "steps.csv", "r+b") as handle:
                handle.write(b"XXXXXX")

    outcome = run(tmp_path, overwrite)
    info = read_run(outcome.run_dir)
    assert (info["status"], info["reason"], outcome.exit_code) == ("failed", "record_lost", 1)
    assert info["hv_off"]["verified"] is True
    assert (outcome.run_dir / "steps.csv").read_bytes().startswith(b"time_s,")  # restored


def enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_in_the_steps_writer_is_record_lost_with_hv_off(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_sync = record.Recorder._sync
    count = {"steps": 0}

    def sync(handle: Any) -> None:
        if str(getattr(handle, "name", "")).endswith("steps.csv"):
            count["steps"] += 1
            if count["steps"] > 3:  # the header and two rows, then the disk is full
                raise enospc()
        real_sync(handle)

    monkeypatch.setattr(record.Recorder, "_sync", staticmethod(sync))
    outcome = run(tmp_path)
    info = assert_lost_with_hv_off(outcome, "No space left on device")
    assert info["status"] != "running"
    assert any(e["kind"] == "record_lost" for e in read_events(outcome.run_dir))


def test_a_full_disk_in_the_monitor_log_trips_the_watchdog_and_fails_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = watchdog.MonitorLog._sync

    def sync(self: watchdog.MonitorLog, wait: bool) -> None:
        if self.rows > 400:  # two seconds of samples at 200 Hz, with HV on
            raise enospc()
        real(self, wait)

    monkeypatch.setattr(watchdog.MonitorLog, "_sync", sync)
    outcome = run(tmp_path)
    info = assert_lost_with_hv_off(outcome, "monitor.csv: write failed (No space left on device)")
    assert info["watchdog"]["trip"]["reason"] == "record_lost"
    assert info["watchdog"]["trip"]["output_off"] is True


def test_a_monitor_log_write_that_fails_never_raises_into_the_watchdog(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = watchdog.MonitorLog(tmp_path / "monitor.csv")

    def fail(*args: Any) -> None:
        raise enospc()

    monkeypatch.setattr(os, "fsync", fail)
    log.add(watchdog.Sample(0.0, 0.0, 0.0, 0.0))
    log.sync(wait=True)  # would raise into the sampler's thread before
    log.close()
    assert log.failure == "monitor.csv: write failed (No space left on device)"


def test_a_failed_monitor_csv_write_trips_the_watchdog_thread_which_stays_alive(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a real clock the watchdog samples in a thread: a full disk under monitor.csv is a
    trip with reason record_lost (HV off on its own sessions), not a dead thread."""

    class Clock:  # no `every`: the watchdog samples in its thread
        t = 0.0

        def now(self) -> float:
            return self.t

        def sleep(self, seconds: float) -> None:
            self.t += max(seconds, 0.0)

    class Sessions:
        timeout_s = 0.2

        def __init__(self) -> None:
            self.tripped = threading.Event()

        def read(self) -> tuple[float, float]:
            return 0.0, 1e-8

        def trip(self) -> str:
            self.tripped.set()
            return "output reads off (test)"

        def describe(self) -> dict[str, Any]:
            return {}

        def close(self) -> None:
            pass

    log = watchdog.MonitorLog(tmp_path / "monitor.csv")
    real = watchdog.MonitorLog._sync

    def sync(self: watchdog.MonitorLog, wait: bool) -> None:
        if self.rows > 1:
            raise enospc()
        real(self, wait)

    monkeypatch.setattr(watchdog.MonitorLog, "_sync", sync)
    clock, sessions = Clock(), Sessions()
    dog = watchdog.Watchdog(sessions, clock, LIMITS, monitor_log=log)
    try:
        dog.start(0.0)
        clock.sleep(2.0)  # the thread is behind its grid: it samples at once, and its block is due
        assert sessions.tripped.wait(5.0)
        trip = dog.check()
        assert trip is not None and trip.reason == "record_lost" and trip.output_off
        assert "monitor.csv: write failed (No space left on device)" in trip.detail
        assert dog._thread is not None and dog._thread.is_alive()  # not a silent death
    finally:
        dog.stop()
        log.close()


def test_a_frame_the_writer_thread_cannot_write_fails_the_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import cv2

    monkeypatch.setattr(cv2, "imwrite", lambda *args, **kwargs: False)  # a full disk, as OpenCV reports it
    outcome = run(tmp_path)
    info = read_run(outcome.run_dir)
    assert (info["status"], info["reason"], outcome.exit_code) == ("failed", "record_lost", 1), info["detail"]
    assert "frames: could not write step-000" in info["detail"]
    assert info["hv_off"]["verified"] is True
