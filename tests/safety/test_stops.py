"""Stops (issue 27): a second Ctrl-C during the HV-off keeps the first stop's record and
reason; a SIGTERM at any moment, just after the run folder is claimed included, leaves a
run.json that says the run did not finish, exits with the documented code, and does not
block a new run in another folder. The signals are real (`signal.raise_signal`) in the
main thread, as a terminal or `kill` sends them."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

import dea_bench as db
from dea_bench import cli, session
from dea_bench.bench import open as bench_open
from dea_bench.run.record import read_events, read_run
from sim_helpers import SMALL_BENCH, quick_protocol

PROTOCOL = quick_protocol("stops", '"0.5kV", "1kV", "1.5kV"')

BENCH = SMALL_BENCH


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "b.toml").write_text(BENCH)
    return tmp_path / "p.toml", tmp_path / "b.toml"


def signal_during_hv_off(monkeypatch: pytest.MonkeyPatch, signum: int) -> list[int]:
    """Send `signum` at the start of every HV removal (before the HV is off)."""
    real = bench_open.remove_hv
    sent: list[int] = []

    def remove_hv(*args: Any, **kwargs: Any) -> Any:
        sent.append(signum)
        signal.raise_signal(signum)
        return real(*args, **kwargs)

    monkeypatch.setattr(bench_open, "remove_hv", remove_hv)
    return sent


@pytest.mark.parametrize("second", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_second_stop_during_the_hv_off_keeps_the_first_ctrl_cs_record(
    tmp_path: Path, files: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch, second: int
) -> None:
    def first_ctrl_c(row: dict[str, Any]) -> None:
        if row["step"] == 1:
            signal_during_hv_off(monkeypatch, second)
            signal.raise_signal(signal.SIGINT)

    outcome = db.run_protocol(*files, out=tmp_path / "run", on_step=first_ctrl_c)
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.result.reason, outcome.exit_code) == ("aborted", "interrupted", 3), info["detail"]
    assert (info["status"], info["reason"]) == ("aborted", "interrupted")
    assert "Ctrl-C" in info["detail"]
    assert info["hv_off"]["verified"] is True
    ends = [e for e in read_events(outcome.run_dir) if e["kind"] == "run_end"]
    assert [e["reason"] for e in ends] == ["interrupted"]


def test_a_sigterm_just_after_the_folder_is_claimed_leaves_a_run_json_that_says_so(
    tmp_path: Path, files: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = session.check_free_space

    def sigterm_after_claim(run_dir: Path, needed: int) -> None:
        assert json.loads((run_dir / "run.json").read_text())["status"] == "claimed"
        signal.raise_signal(signal.SIGTERM)
        real(run_dir, needed)

    monkeypatch.setattr(session, "check_free_space", sigterm_after_claim)
    protocol, bench = files
    code = cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "first")])
    assert code == 143
    assert "SIGTERM" in capsys.readouterr().err
    info = read_run(tmp_path / "first")
    assert (info["status"], info["reason"], info["steps_recorded"]) == ("aborted", "sigterm", 0)
    assert "before the run started" in info["detail"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler was undone

    monkeypatch.setattr(session, "check_free_space", real)
    code = cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "second")])
    assert code == 0  # a new run in another folder is not blocked
    assert read_run(tmp_path / "second")["status"] == "completed"


def test_a_sigterm_while_the_bench_opens_leaves_no_claimed_folder(
    tmp_path: Path, files: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from dea_bench.protocols.balloon import kind as balloon_kind

    real = balloon_kind.open_bench if hasattr(balloon_kind, "open_bench") else None
    if real is None:
        pytest.skip("the balloon kind opens its bench elsewhere")

    def sigterm_open(*args: Any, **kwargs: Any) -> Any:
        signal.raise_signal(signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(balloon_kind, "open_bench", sigterm_open)
    protocol, bench = files
    assert cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "run")]) == 143
    info = read_run(tmp_path / "run")
    assert (info["status"], info["reason"]) == ("aborted", "sigterm")


def test_a_sigterm_mid_run_is_an_aborted_run_with_hv_off(tmp_path: Path, files: tuple[Path, Path]) -> None:
    def sigterm(row: dict[str, Any]) -> None:
        if row["step"] == 1:
            signal.raise_signal(signal.SIGTERM)

    outcome = db.run_protocol(*files, out=tmp_path / "run", on_step=sigterm)
    info = read_run(outcome.run_dir)
    assert (info["status"], info["reason"], outcome.exit_code) == ("aborted", "sigterm", 3)
    assert info["hv_off"]["verified"] is True
