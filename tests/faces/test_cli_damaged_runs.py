"""Damaged run folders through `dea-bench report` and `dea-bench runs` (issue 27), for each of
the three kinds (balloon, uniaxial, cyclic: `report` draws each its own way).

`report` refuses a folder it cannot draw from with exit 2 and one line naming the file and
what is wrong; a folder with some of its record left (a torn last row, a torn event line,
zeros a crash left at the end of steps.csv) is drawn from what is left, each damage said
first on a `record:` line. `runs` lists what it can and says one line on stderr per damaged
folder, and exits 0 (its module's convention).
"""

from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from dea_bench import cli
from sim_helpers import quick_protocol

pytestmark = pytest.mark.e2e  # whole dry runs, then the command line (conftest.py: MARKERS)

ROOT = Path(__file__).resolve().parents[2]
DAMAGED = "the run's record is damaged"
KINDS = ("balloon", "uniaxial", "cyclic")

UNIAXIAL = """
kind = "uniaxial"
name = "damaged-uniaxial"
frames_per_step = 1
[[samples]]
thickness = "100um"
[voltage]
steps = ["0kV", "1.5kV", "3kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
"""


def _cyclic() -> str:
    text = (ROOT / "protocols" / "cyclic-1hz-square.toml").read_text(encoding="utf-8")
    assert "cycles = 20" in text and "frames_per_cycle = 8" in text
    return text.replace("cycles = 20", "cycles = 2").replace("frames_per_cycle = 8", "frames_per_cycle = 4")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: Any) -> dict[str, Path]:
    """One finished dry run of each kind (a few seconds each)."""
    folder = tmp_path_factory.mktemp("recorded")
    texts = {"balloon": quick_protocol("damaged-balloon", '"0kV", "1kV"'), "uniaxial": UNIAXIAL, "cyclic": _cyclic()}
    runs = {}
    for kind, text in texts.items():
        protocol = folder / f"{kind}.toml"
        protocol.write_text(text, encoding="utf-8")
        runs[kind] = folder / kind
        assert cli.main(["run", str(protocol), "--out", str(runs[kind])]) == 0
    return runs


def _edit_run_json(change: Callable[[dict[str, Any]], Any]) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        info = json.loads((run / "run.json").read_text(encoding="utf-8"))
        change(info)
        (run / "run.json").write_text(json.dumps(info), encoding="utf-8")

    return damage


def _replace(name: str, content: bytes | None) -> Callable[[Path], None]:
    """`name` replaced by `content`, or by a folder (None)."""

    def damage(run: Path) -> None:
        (run / name).unlink()
        if content is None:
            (run / name).mkdir()
        else:
            (run / name).write_bytes(content)

    return damage


def _nul_in_header(run: Path) -> None:
    data = (run / "steps.csv").read_bytes()
    (run / "steps.csv").write_bytes(data[:20] + b"\x00" * 30 + data[20:])


# damage, the file the line names, and what it says is wrong there
REFUSED: dict[str, tuple[Callable[[Path], None], str, str]] = {
    "run.json not JSON": (_replace("run.json", b"{garbage"), "run.json", "unreadable (Expecting property name"),
    "run.json empty": (_replace("run.json", b""), "run.json", "unreadable (Expecting value"),
    "run.json a list": (_replace("run.json", b"[]"), "run.json", "not a JSON object"),
    "run.json a string": (_replace("run.json", b'"x"'), "run.json", "not a JSON object"),
    "run.json nested 100,000 deep": (
        _replace("run.json", b"[" * 100_000 + b"]" * 100_000),
        "run.json",
        "unreadable (nested too deep to read)",
    ),
    "run.json a folder": (_replace("run.json", None), "run.json", "is a folder, not a file"),
    "status = 5": (_edit_run_json(lambda i: i.update(status=5)), "run.json", "status = 5: not text"),
    'steps_planned = "many"': (
        _edit_run_json(lambda i: i.update(steps_planned="many")),
        "run.json",
        'steps_planned = "many": not a whole number',
    ),
    "specimen a list": (
        _edit_run_json(lambda i: i.update(specimen=[1])),
        "run.json",
        "specimen = [1]: not a JSON object",
    ),
    "protocol text a number": (
        _edit_run_json(lambda i: i["protocol"].update(content=3)),
        "run.json",
        "protocol.content = 3: not text",
    ),
    "steps.csv a folder": (_replace("steps.csv", None), "steps.csv", "is a folder, not a file"),
    "steps.csv NUL bytes in its header": (
        _nul_in_header,
        "steps.csv",
        "its first line is no header (a NUL byte in it)",
    ),
    "steps.csv binary": (
        _replace("steps.csv", bytes(range(1, 256)) * 8),
        "steps.csv",
        "its first line is no header (no column 'step')",
    ),
    "events.jsonl a folder": (_replace("events.jsonl", None), "events.jsonl", "is a folder, not a file"),
    "monitor.csv a folder": (_replace("monitor.csv", None), "monitor.csv", "is a folder, not a file"),
}


def _damaged(tmp_path: Path, recorded: dict[str, Path], kind: str, damage: Callable[[Path], None]) -> Path:
    run = tmp_path / "runs" / f"{kind}-run"
    shutil.copytree(recorded[kind], run)
    damage(run)
    return run


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case", list(REFUSED))
def test_report_refuses_a_folder_it_cannot_draw_from_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path], kind: str, case: str
) -> None:
    damage, name, why = REFUSED[case]
    run = _damaged(tmp_path, recorded, kind, damage)
    code, out, err = _cli(capsys, "report", str(run))
    assert code == 2 and out == "", (out, err)
    (line,) = err.strip().splitlines()
    assert line.startswith(f"dea-bench report: error: {run / name}: {why}") and line.endswith(DAMAGED), line
    assert len(line) < 300 + len(str(run)), line


@pytest.mark.parametrize("kind", KINDS)
def test_report_of_a_folder_without_run_json_says_it_is_no_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path], kind: str
) -> None:
    run = _damaged(tmp_path, recorded, kind, lambda run: (run / "run.json").unlink())
    code, out, err = _cli(capsys, "report", str(run))
    assert (code, out) == (2, "")
    assert err.strip() == f"dea-bench report: error: RUN_DIR {str(run)!r} has no run.json: not a run folder"


def _torn_row(run: Path) -> None:
    text = (run / "steps.csv").read_text(encoding="utf-8")
    (run / "steps.csv").write_text(text[: len(text) - 30], encoding="utf-8")  # the last row cut short


def _torn_event(run: Path) -> None:
    text = (run / "events.jsonl").read_text(encoding="utf-8")
    (run / "events.jsonl").write_text(text[: len(text) - 20], encoding="utf-8")


def _zeros_at_the_end(run: Path) -> None:  # a crash after the file grew, before its data was written
    with open(run / "steps.csv", "ab") as handle:
        handle.write(b"\x00" * 700)


def _header_only(run: Path) -> None:
    lines = (run / "steps.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (run / "steps.csv").write_text(lines[0], encoding="utf-8")


def _monitor_row_with_zeros(run: Path) -> None:
    lines = (run / "monitor.csv").read_bytes().splitlines(keepends=True)
    lines[2] = lines[2][:5] + b"\x00" * 20 + lines[2][5:]
    (run / "monitor.csv").write_bytes(b"".join(lines))


DRAWN: dict[str, tuple[Callable[[Path], None], str]] = {
    "torn last row": (_torn_row, "steps.csv: 1 damaged row(s) left out (line "),
    "torn event line": (_torn_event, "events.jsonl: 1 unreadable line(s) left out (line "),
    "zeros at the end of steps.csv": (_zeros_at_the_end, "steps.csv: 1 damaged row(s) left out (line "),
    "steps.csv with its header only": (_header_only, "steps.csv holds 0 whole rows, run.json says "),
    "a monitor.csv row with zeros": (_monitor_row_with_zeros, "monitor.csv: 1 damaged row(s) left out (line 3)"),
}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case", list(DRAWN))
def test_report_draws_what_is_left_and_says_what_is_damaged_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path], kind: str, case: str
) -> None:
    damage, said = DRAWN[case]
    run = _damaged(tmp_path, recorded, kind, damage)
    code, out, err = _cli(capsys, "report", str(run))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("record: ") and any(line.startswith(f"record: {said}") for line in lines), out
    assert (run / "summary.txt").is_file()


def test_runs_lists_what_it_can_and_says_one_line_per_damaged_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path]
) -> None:
    folder = tmp_path / "runs"
    for kind, run in recorded.items():
        shutil.copytree(run, folder / f"{kind}-whole")
    refused = ["status = 5", "run.json not JSON", "run.json a folder", "steps.csv a folder", "run.json a list"]
    for number, case in enumerate(refused):
        shutil.copytree(recorded[KINDS[number % 3]], folder / f"refused-{number}")
        REFUSED[case][0](folder / f"refused-{number}")
    shutil.copytree(recorded["balloon"], folder / "lost-run-json")
    (folder / "lost-run-json" / "run.json").unlink()
    shutil.copytree(recorded["cyclic"], folder / "torn")
    _torn_row(folder / "torn")
    (folder / "notes").mkdir()  # no run's folder: passed by without a word
    (folder / "notes" / "todo.txt").write_text("calibrate the camera\n")

    code, out, err = _cli(capsys, "runs", str(folder))
    assert code == 0
    listed = [line.split()[0] for line in out.splitlines()[1:]]
    assert sorted(listed) == ["balloon-whole", "cyclic-whole", "torn", "uniaxial-whole"]
    lines = err.strip().splitlines()
    assert len(lines) == len(refused) + 2, err  # one per damaged folder, none for notes/
    for number, case in enumerate(refused):
        _, name, why = REFUSED[case]
        expected = f"dea-bench runs: not listed: {folder / f'refused-{number}' / name}: {why}"
        assert sum(line.startswith(expected) for line in lines) == 1, (expected, err)
    assert (
        f"dea-bench runs: not listed: {folder / 'lost-run-json' / 'run.json'}: missing, where the folder holds "
        f"steps.csv, events.jsonl, monitor.csv: {DAMAGED}"
    ) in lines
    torn = [line for line in lines if line.startswith(f"dea-bench runs: {folder / 'torn'}: steps.csv: 1 damaged row")]
    assert len(torn) == 1 and torn[0].endswith("(listed from what is left)"), err

    code, out, err_json = _cli(capsys, "runs", str(folder), "--json")
    assert code == 0 and err_json == err  # stdout is one JSON object a line, the damage on stderr
    objects = [json.loads(line) for line in out.splitlines()]
    assert sorted(Path(o["folder"]).name for o in objects) == sorted(listed)
    assert [o["damage"] for o in objects if Path(o["folder"]).name == "torn"][0][0].startswith("steps.csv: 1 damaged")


@pytest.mark.parametrize("case", ["status = 5", "run.json a folder"])
def test_runs_of_one_damaged_run_folder_says_it_and_exits_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path], case: str
) -> None:
    damage, name, why = REFUSED[case]
    run = _damaged(tmp_path, recorded, "balloon", damage)
    code, out, err = _cli(capsys, "runs", str(run))
    assert (code, out.strip()) == (0, f"no runs in {run}")
    (line,) = err.strip().splitlines()
    assert line.startswith(f"dea-bench runs: not listed: {run / name}: {why}"), line


def test_a_run_folder_whose_run_json_was_lost_is_said_by_runs_given_the_folder_itself(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path]
) -> None:
    run = _damaged(tmp_path, recorded, "uniaxial", lambda run: (run / "run.json").unlink())
    code, out, err = _cli(capsys, "runs", str(run))
    assert (code, out.strip()) == (0, f"no runs in {run}")
    assert err.strip().startswith(f"dea-bench runs: not listed: {run / 'run.json'}: missing, where the folder holds")


def test_a_uniaxial_row_whose_step_is_no_number_is_one_line_not_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path]
) -> None:
    def step_is_text(run: Path) -> None:
        with open(run / "steps.csv", encoding="utf-8", newline="") as handle:
            rows = list(csv.reader(handle))
        rows[1][rows[0].index("step")] = "x"  # a whole row, its step cell "x"
        with open(run / "steps.csv", "w", encoding="utf-8", newline="") as handle:
            csv.writer(handle).writerows(rows)

    run = _damaged(tmp_path, recorded, "uniaxial", step_is_text)
    code, out, err = _cli(capsys, "report", str(run))
    assert (code, out) == (2, "")
    (line,) = err.strip().splitlines()
    assert line.startswith(f"dea-bench report: error: {run}: the record cannot be reported: ValueError: "), line
    assert line.endswith("(run.json or steps.csv holds what the report cannot read; -vv shows where)")


def test_lifetime_of_a_run_json_nested_too_deep_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], recorded: dict[str, Path]
) -> None:
    run = _damaged(tmp_path, recorded, "cyclic", REFUSED["run.json nested 100,000 deep"][0])
    code, out, err = _cli(capsys, "lifetime", str(run))
    assert (code, out) == (2, "")
    (line,) = err.strip().splitlines()
    assert f"{run / 'run.json'}: not readable JSON (nested too deep to read)" in line, line
