"""`dea-bench benchmark` behaves like a tool (issue 25, item 7): files in --out or a new
temporary folder (never the current one), JSON only on stdout with --json, the expected
duration on stderr at the start, and exit 0 for measured figures, a target missed or not.

The benchmarks themselves take minutes: a stand-in module with their `main` shows what
the command does around them; the vision module's own verdict is checked on its rows."""

from __future__ import annotations

import json
import sys
import tempfile
import types
from pathlib import Path

import pytest

from dea_bench.cli import main
from dea_bench.commands.benchmark import BENCHMARKS, EXPECTED_S, split_json

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)


def _stand_in(monkeypatch: pytest.MonkeyPatch, name: str) -> list[Path]:
    """Put a module in place of dea_bench.benchmarks.<name> that writes a plot and prints like the real ones."""
    folders: list[Path] = []

    def fake_main(json_output: bool, out_dir: Path) -> int:
        folders.append(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "plot.png").write_bytes(b"png")
        print("a note before the figures")
        print(json.dumps({"figure": 1.5}, indent=2) if json_output else "figure 1.5 s")
        print("target missed: figure > 1 s")
        return 0

    module = types.ModuleType(f"dea_bench.benchmarks.{name}")
    module.main = fake_main  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, f"dea_bench.benchmarks.{name}", module)
    return folders


@pytest.mark.parametrize("name", BENCHMARKS)
def test_json_only_on_stdout_duration_first_on_stderr_and_never_the_current_folder(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    folders = _stand_in(monkeypatch, name)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the temporary folder, inside the test's
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    assert main(["benchmark", name, "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"figure": 1.5}  # the whole of stdout is the document
    err = captured.err.splitlines()
    assert err[0].startswith(f"dea-bench benchmark {name}: expect about ") and "on 2 cores" in err[0]
    assert "a note before the figures" in err and "target missed: figure > 1 s" in err
    assert list(here.iterdir()) == []  # nothing lands in the current folder
    (folder,) = folders  # a new temporary folder, named at the start
    assert folder.is_absolute() and here not in folder.parents and f"into {folder}" in err[0]
    assert (folder / "plot.png").is_file()
    assert EXPECTED_S[name] > 0


def test_a_temporary_folder_left_empty_is_removed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    module = types.ModuleType("dea_bench.benchmarks.runner")
    module.main = lambda json_output, out_dir: print("{}") or 0  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "dea_bench.benchmarks.runner", module)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["benchmark", "runner", "--json"]) == 0
    assert capsys.readouterr().out.strip() == "{}" and list(tmp_path.iterdir()) == []


def test_out_is_the_named_folder_and_the_table_stays_on_stdout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    folders = _stand_in(monkeypatch, "models")
    assert main(["benchmark", "models", "--out", str(tmp_path / "plots")]) == 0
    captured = capsys.readouterr()
    assert folders == [tmp_path / "plots"] and (tmp_path / "plots" / "plot.png").is_file()
    assert "figure 1.5 s" in captured.out and "expect about 5 min" in captured.err


def test_a_missed_vision_target_is_reported_and_exits_0_like_every_benchmark(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:

    from dea_bench.benchmarks import vision

    monkeypatch.setattr(vision, "run", lambda: [{"row": 1}])
    monkeypatch.setattr(vision, "misses", lambda rows: ["1280x960 combined: 120 fps < 500"])
    assert main(["benchmark", "vision", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == [{"row": 1}]
    assert "target missed: 1280x960 combined: 120 fps < 500" in captured.err


def test_split_json_keeps_the_document_as_printed() -> None:
    document, others = split_json('note\n{"a": NaN,\n "b": [1, 2]}\nafter\n')
    assert document == '{"a": NaN,\n "b": [1, 2]}' and others == ["note", "after"]


def test_help_says_what_the_exit_codes_mean(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    out = capsys.readouterr().out
    assert "exit codes:" in out and "0  the figures were measured" in out and "temporary folder" in out
