"""A pre-flight that takes long says so first and shows each step solved on stderr (issue 27).

The full solve ("neo-hookean-full") takes about a minute for the default sweep. Here a fake
of it answers with the table at once while a fake wall clock moves on 20 s for the first
state at a pressure and 6 s for each, and the model's element hook is called as the real
solve calls it; one slow test checks that the real solve calls it too. What stdout prints
and every verdict are the same with the progress shown or not.
"""

from __future__ import annotations

import io
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dea_bench import cli
from dea_bench.model import progress as model_progress
from dea_bench.model import registry
from dea_bench.protocols import preflight
from dea_bench.run import live
from dea_bench.session import check_protocol

ROOT = Path(__file__).resolve().parents[2]
SWEEP = ROOT / "protocols" / "default-sweep.toml"
CYCLIC = ROOT / "protocols" / "cyclic-1hz-square.toml"
FIRST_S, EACH_S = 20.0, 6.0  # the fake solve's wall time: its fold search at a pressure, each state


class FakeTime:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> FakeTime:
    """The progress display's wall clock, moved on only by the fake solve."""
    clock = FakeTime()
    monkeypatch.setattr(live, "monotonic", clock)
    return clock


@pytest.fixture
def slow_full(monkeypatch: pytest.MonkeyPatch, wall: FakeTime) -> list[int]:
    """ "neo-hookean-full" replaced by the table's answer, spending fake wall time per state and
    calling the model's element hook as the real solve does; returns the sizes of its calls."""
    fast = registry.model_function("neo-hookean")
    calls: list[int] = []

    def fake(membrane: Any, pressure_pa: Any, voltage_v: Any, **options: Any) -> Any:
        n = np.broadcast(pressure_pa, voltage_v).size
        calls.append(n)
        for i in range(n):
            wall.now_s += (FIRST_S if i == 0 else 0.0) + EACH_S
            model_progress.element_done(i + 1, n)
        return replace(fast(membrane, pressure_pa, voltage_v, **options), model="neo-hookean-full")

    monkeypatch.setitem(registry._loaded, "neo-hookean-full", fake)
    return calls


def _protocol(tmp_path: Path, source: Path = SWEEP, extra: str = "") -> Path:
    text = source.read_text(encoding="utf-8")
    assert 'model = "neo-hookean"\n' in text
    path = tmp_path / "full.toml"
    path.write_text(text.replace('model = "neo-hookean"\n', f'model = "neo-hookean-full"\n{extra}'), encoding="utf-8")
    return path


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


class Heard:
    """A CheckProgress that keeps what it heard."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def begin(self, what: str, total: int, expected_s: float) -> None:
        self.calls.append(("begin", what, total, expected_s))

    def advance(self, done: int, label: str, share: float) -> None:
        self.calls.append(("advance", done, label, share))

    def end(self) -> None:
        self.calls.append(("end",))


def test_a_slow_check_says_so_first_then_each_step_on_stderr_and_stdout_is_unchanged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, slow_full: list[int]
) -> None:
    protocol = _protocol(tmp_path)
    code, out, err = _cli(capsys, "check", str(protocol))
    assert slow_full == [9]  # one call for the case, as without progress: the same statuses and warnings
    lines = err.splitlines()
    assert lines[0] == (
        "pre-flight: model neo-hookean-full solves each of the 9 steps in full with the water column: "
        "about 10 s; each step is shown as it is solved"  # the cost class: 1 s + 9 x 1 s
    )
    voltages = ["0", "0.5", "1", "1.5", "2", "1.5", "1", "0.5", "0"]
    assert len(lines) == 11
    for k, line in enumerate(lines[1:10], start=1):
        elapsed_s = FIRST_S + k * EACH_S
        share = (1.0 + 1.0 * k) / 10.0  # the estimate's part done: the fold with the first step
        left = live.duration_text(elapsed_s * (1 - share) / share)
        assert line == (
            f"pre-flight: {k}/9 solved (step {k - 1}: case 0, V = {voltages[k - 1]} kV), "
            f"{live.duration_text(elapsed_s)} so far, about {left} to go"
        )
    assert lines[1].endswith("26 s so far, about 1 min 44 s to go") and lines[9].endswith("about 0 s to go")
    assert lines[10] == "pre-flight: 9 of 9 steps solved in 1 min 14 s"

    monkeypatch.setattr(preflight, "SLOW_CHECK_S", math.inf)  # the same check, no progress
    quiet = _cli(capsys, "check", str(protocol))
    assert quiet == (code, out, "")
    assert "pre-flight:" not in out and "pre-flight ok" in out


def test_a_fast_check_says_nothing_more(capsys: pytest.CaptureFixture[str], wall: FakeTime) -> None:
    code, out, err = _cli(capsys, "check", str(SWEEP))
    assert (code, err) == (0, "") and "pre-flight ok" in out


def test_a_full_solve_expected_within_a_few_seconds_says_nothing(tmp_path: Path, slow_full: list[int]) -> None:
    protocol = _protocol(tmp_path, extra="water_column = false\n")
    text = protocol.read_text(encoding="utf-8")
    start = text.index("[voltage]")
    steps = ", ".join(f'"{0.2 * k:.1f}kV"' for k in range(12))
    protocol.write_text(text[:start] + f'[voltage]\nsteps = [{steps}]\nramp_rate = "1kV/s"\n', encoding="utf-8")
    heard = Heard()
    check_protocol(protocol, progress=heard)  # 12 x 0.3 s: slow
    assert [c[0] for c in heard.calls] == ["begin", *["advance"] * 12, "end"]
    assert heard.calls[0][1:3] == ("model neo-hookean-full solves each of the 12 steps in full", 12)
    assert heard.calls[-2][3] == pytest.approx(1.0)
    protocol = _protocol(tmp_path, extra="water_column = false\n")  # 9 x 0.3 s: not slow
    heard = Heard()
    assert not check_protocol(protocol, progress=heard).problems
    assert heard.calls == []


def test_the_cyclic_kind_shows_its_slow_pre_flight_too(
    tmp_path: Path, slow_full: list[int], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(preflight, "SLOW_CHECK_S", 1.0)  # its one state with the column: 2 s
    heard = Heard()
    quiet = check_protocol(_protocol(tmp_path, CYCLIC))
    result = check_protocol(_protocol(tmp_path, CYCLIC), progress=heard)
    assert [c[0] for c in heard.calls] == ["begin", "advance", "end"]  # its one step, at the wave's peak
    assert heard.calls[1][2] == "step 0: case 0, V = 2 kV"
    assert (result.problems, result.notes) == (quiet.problems, quiet.notes)


def test_a_progress_display_that_fails_leaves_the_check_as_it_was(tmp_path: Path, slow_full: list[int]) -> None:
    class GoneTerminal(Heard):
        def advance(self, done: int, label: str, share: float) -> None:
            raise BrokenPipeError(32, "Broken pipe")

    protocol = _protocol(tmp_path)
    gone = GoneTerminal()
    result = check_protocol(protocol, progress=gone)
    quiet = check_protocol(protocol)
    assert [c[0] for c in gone.calls] == ["begin"]  # left out after its first failure, never raised
    assert result.problems == quiet.problems and [c.status for c in result.checks] == [c.status for c in quiet.checks]


def test_on_a_terminal_the_progress_is_a_bar_between_two_lines(wall: FakeTime) -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    shown = live.make_check_progress(stream)
    assert isinstance(shown, live.RichCheckProgress)
    shown.begin("model neo-hookean-full solves each of the 2 steps in full", 2, 30.0)
    for done in (1, 2):
        wall.now_s += 15.0
        shown.advance(done, f"step {done - 1}", done / 2)
    shown.end()
    text = stream.getvalue()
    assert "pre-flight: model neo-hookean-full solves each of the 2 steps in full: about 30 s" in text
    assert "pre-flight: 2 of 2 steps solved in 30 s" in text
    assert isinstance(live.make_check_progress(io.StringIO()), live.PlainCheckProgress)


@pytest.mark.e2e
def test_a_run_says_its_pre_flight_is_slow_on_stderr_and_then_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slow_full: list[int]
) -> None:
    code, out, err = _cli(capsys, "run", str(_protocol(tmp_path)), "--out", str(tmp_path / "run"))
    assert code == 0, err
    lines = err.splitlines()
    assert lines[0].startswith("pre-flight: model neo-hookean-full solves each of the 9 steps in full")
    assert "pre-flight: 9 of 9 steps solved in 1 min 14 s" in lines
    assert "pre-flight" not in out and "run completed" in out


def test_the_cost_class_says_which_models_are_slow() -> None:
    for name in ("paper", "ritz-maxwell", "hencky", "neo-hookean", "auto", None):
        assert registry.expected_seconds(name, 1000, water_column=True) == 0.0
    assert registry.expected_seconds("neo-hookean-full", 9, water_column=True) == pytest.approx(10.0)
    assert registry.element_seconds("neo-hookean-full", 3, water_column=True) == pytest.approx([2.0, 1.0, 1.0])
    assert registry.element_seconds("neo-hookean-full", 2) == pytest.approx([0.3, 0.3])
    assert live.duration_text(0.4) == "0 s" and live.duration_text(59.4) == "59 s"
    assert live.duration_text(60.0) == "1 min" and live.duration_text(125.2) == "2 min 5 s"


@pytest.mark.slow
def test_the_real_full_solve_calls_the_hook_once_a_step(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, wall: FakeTime
) -> None:
    text = _protocol(tmp_path, extra="water_column = false\n").read_text(encoding="utf-8")
    protocol = tmp_path / "p.toml"
    protocol.write_text(
        text[: text.index("[voltage]")] + '[voltage]\nsteps = ["0kV", "1kV", "2kV"]\nramp_rate = "1kV/s"\n'
    )
    monkeypatch.setattr(preflight, "SLOW_CHECK_S", 0.0)  # 3 x 0.6 s: shown all the same
    heard = Heard()
    check_protocol(protocol, progress=heard)
    assert [c[:3] for c in heard.calls[1:4]] == [
        ("advance", 1, "step 0: case 0, V = 0 kV"),
        ("advance", 2, "step 1: case 0, V = 1 kV"),
        ("advance", 3, "step 2: case 0, V = 2 kV"),
    ]
    assert heard.calls[0][:3] == ("begin", "model neo-hookean-full solves each of the 3 steps in full", 3)
    assert heard.calls[-1] == ("end",)


def test_the_python_api_shows_a_slow_pre_flight_on_stderr_as_the_cli_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slow_full: list[int]
) -> None:
    """`db.check_protocol` takes the CLI's path and its progress: the same stderr lines, the
    same verdicts; `progress=False` is silent and a CheckProgress of the caller's hears it."""
    import dea_bench as db

    protocol = _protocol(tmp_path)
    _, _, cli_err = _cli(capsys, "check", str(protocol))
    checks, problems = db.check_protocol(protocol)
    api_err = capsys.readouterr().err
    assert api_err == cli_err and api_err.startswith("pre-flight: model neo-hookean-full solves each of the 9 steps")
    assert db.check_protocol(protocol, progress=False) == (checks, problems)
    assert capsys.readouterr().err == ""
    heard = Heard()
    db.check_protocol(protocol, progress=heard)
    assert [c[0] for c in heard.calls] == ["begin", *["advance"] * 9, "end"]
    assert capsys.readouterr().err == ""


@pytest.mark.e2e
def test_the_python_apis_run_shows_its_slow_pre_flight_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slow_full: list[int]
) -> None:
    import dea_bench as db

    outcome = db.run_protocol(_protocol(tmp_path), out=tmp_path / "run")
    err = capsys.readouterr().err
    assert outcome.exit_code == 0
    assert err.splitlines()[0].startswith("pre-flight: model neo-hookean-full solves each of the 9 steps in full")
    assert "pre-flight: 9 of 9 steps solved in 1 min 14 s" in err.splitlines()


@pytest.mark.e2e
def test_the_report_of_a_full_solve_run_draws_with_the_table_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slow_full: list[int]
) -> None:
    """80 curve points and the profiles in full would take minutes: the report draws them with
    the table of the same physics, calls the full solve for none of them, and says so."""
    code, _, err = _cli(capsys, "run", str(_protocol(tmp_path)), "--out", str(tmp_path / "run"))
    assert code == 0, err
    solved = list(slow_full)
    code, out, err = _cli(capsys, "report", str(tmp_path / "run"))
    assert code == 0, err
    assert slow_full == solved  # no full solve for the drawing
    assert "drawn with neo-hookean (the table of the same physics): neo-hookean-full would take minutes" in out
    quick = tmp_path / "quick"
    assert _cli(capsys, "run", str(SWEEP), "--out", str(quick))[0] == 0
    assert "drawn with" not in _cli(capsys, "report", str(quick), "--profiles", "0")[1]
