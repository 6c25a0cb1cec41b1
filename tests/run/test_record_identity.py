"""What a run record says about itself: its id, the code and host, the protocol's metadata;
and `dea-bench runs`, which lists a folder of them."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import uuid
from pathlib import Path

import pytest

from dea_bench.cli import main
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.run.live import end_line
from dea_bench.run.provenance import git_commit
from dea_bench.run.record import Recorder, read_run

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).resolve().parents[2]


def _recorder(folder: Path) -> Recorder:
    return Recorder(folder, protocol_path=None, protocol_text="", bench_path=None, bench_text=None, columns=COLUMNS)


def test_every_run_has_its_own_uuid_host_and_software(tmp_path: Path) -> None:
    first, second = _recorder(tmp_path / "a"), _recorder(tmp_path / "b")
    first.start(protocol_name="p")
    info = read_run(first.run_dir)
    assert uuid.UUID(info["run_id"]).version == 4 and info["run_id"] == first.run_id != second.run_id
    assert info["host"]["name"] and info["software"]["dea-bench"]
    assert info["metadata"] == {}


def test_the_git_commit_is_the_checkouts_when_there_is_one(tmp_path: Path) -> None:
    folder = tmp_path / "repo"
    folder.mkdir()
    (folder / "__init__.py").write_text("")
    assert git_commit(folder) is None  # not a checkout
    git = ["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t"]
    try:
        subprocess.run([*git, "init", "-q"], check=True)
        subprocess.run([*git, "add", "__init__.py"], check=True)
        subprocess.run([*git, "commit", "-qm", "x"], check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("git is not available")
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert git_commit(folder) == {"commit": head, "dirty": False, "from": "checkout"}
    (folder / "__init__.py").write_text("x = 1\n")
    assert git_commit(folder) == {"commit": head, "dirty": True, "from": "checkout"}
    untracked = folder / "pkg"
    untracked.mkdir()
    (untracked / "__init__.py").write_text("")
    assert git_commit(untracked) is None  # e.g. an installed copy inside some checkout


def test_the_protocols_metadata_is_validated_and_kept(tmp_path: Path) -> None:
    text = (ROOT / "protocols" / "default-sweep.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(
        text + '\n[metadata]\noperator = "A. Koike"\nsample = "PDMS-100-07"\nbatch = "B7"\ncured = 2026-12-01\n'
    )
    metadata = load_protocol(path).metadata_json()
    assert metadata == {
        "operator": "A. Koike",
        "sample": "PDMS-100-07",
        "notes": "",
        "batch": "B7",
        "cured": "2026-12-01",
    }
    json.dumps(metadata)


@pytest.mark.parametrize(
    ("status", "reason", "detail", "line"),
    [
        ("completed", "completed", "all 9 steps measured", "run completed: all 9 steps measured"),
        ("aborted", "leak", "pressure fell", "run aborted: leak (pressure fell)"),
        ("failed", "exception", "", "run failed: exception"),
    ],
)
def test_the_end_line_never_repeats_the_status(status, reason, detail, line):
    assert end_line(status, reason, detail) == line


def _run_folder(base: Path, name: str, status: str, steps: int, errors_m: list[float]) -> Path:
    recorder = Recorder(
        base / name, protocol_path=None, protocol_text="", bench_path=None, bench_text=None, columns=COLUMNS
    )
    recorder.start(protocol_name=f"proto-{name}", steps_planned=steps)
    for i, error_m in enumerate(errors_m):
        recorder.step({"step": i, "case": 0, "voltage_set_v": 100.0 * i, "error_m": error_m})
    if status != "running":
        recorder.finish(status, "breakdown" if status == "aborted" else status)
    return recorder.run_dir


def test_runs_lists_each_run_with_status_protocol_steps_and_max_error(tmp_path: Path, capsys) -> None:
    _run_folder(tmp_path, "r1", "completed", 3, [0.0, -2e-5, 1e-5])
    _run_folder(tmp_path, "r2", "aborted", 5, [3e-5, -7e-5])
    _run_folder(tmp_path, "r3", "running", 4, [1e-5])
    (tmp_path / "not-a-run").mkdir()
    assert main(["runs", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:3] == ["run", "id", "started"]
    by_name = {line.split()[0]: line for line in lines[1:]}
    assert set(by_name) == {"r1", "r2", "r3"}
    assert re.search(r"completed\s+proto-r1\s+3/3\s+0\.020 mm", by_name["r1"])
    assert re.search(r"aborted: breakdown\s+proto-r2\s+2/5\s+0\.070 mm", by_name["r2"])
    assert "did not finish (killed or crashed)" in by_name["r3"] and "1/4" in by_name["r3"]
    assert main(["runs", str(tmp_path), "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {r["protocol"]: r["max_abs_error_m"] for r in rows}["proto-r2"] == pytest.approx(7e-5)


def test_runs_in_an_empty_or_missing_folder(tmp_path: Path, capsys) -> None:
    assert main(["runs", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == f"no runs in {tmp_path}"
    with pytest.raises(SystemExit) as stop:
        main(["runs", str(tmp_path / "nope")])
    assert stop.value.code == 2


def test_a_run_keeps_metadata_peak_current_and_where_it_aborted(tmp_path: Path) -> None:
    import dea_bench as db
    from dea_bench.protocols.balloon.rundata import load_run

    protocol = tmp_path / "p.toml"
    protocol.write_text(
        'name = "bd"\npressure = "1.37kPa"\nframes_per_step = 1\n'
        '[specimen]\nradius = "16mm"\nthickness = "100um"\nmodulus = "0.8MPa"\n'
        '[voltage]\nsteps = ["0kV", "1kV", "2kV"]\ndwell = "0.5s"\n'
        '[metadata]\noperator = "tester"\nsample = "S-1"\n'
    )
    bench = tmp_path / "b.toml"
    bench.write_text(
        "[amplifier.voltage_monitor]\n[amplifier.current_monitor]\n[meter]\n[transducer]\n[simulation]\n"
        '[[simulation.faults]]\nkind = "breakdown"\nat_voltage = "1.2kV"\n'
    )
    seen: list[dict] = []
    outcome = db.run_protocol(protocol, bench, out=tmp_path / "run", on_step=seen.append)
    assert (outcome.status, outcome.reason, outcome.steps_completed) == ("aborted", "breakdown", 2)
    info = read_run(outcome.run_dir)
    assert info["metadata"] == {"operator": "tester", "sample": "S-1", "notes": ""}
    rows = [json.loads(json.dumps(r)) for r in seen]
    recorded = list(csv.DictReader((outcome.run_dir / "steps.csv").read_text().splitlines()))
    assert [r["step"] for r in rows] == [int(r["step"]) for r in recorded] == [0, 1]
    for row in rows:  # the peak over the step (ramp included) is at least the last reading
        assert row["current_max_a"] >= row["current_a"]
        assert row["apex_measured_m"] == pytest.approx(row["apex_predicted_m"], abs=0.1e-3)
    events = map(json.loads, (outcome.run_dir / "events.jsonl").read_text().splitlines())
    abort = next(e for e in events if e["kind"] == "abort")
    assert 1200.0 <= abort["voltage_set_v"] <= 1300.0  # the ramp's setpoint when the current tripped
    assert load_run(outcome.run_dir).abort().x == abort["voltage_set_v"]


def test_runs_with_no_folder_where_there_is_no_runs_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["runs"]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == f"no runs here (no folder runs/ in {tmp_path})" and captured.err == ""
    (tmp_path / "runs").write_text("")
    assert main(["runs"]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"dea-bench runs: error: 'runs' here ({tmp_path}) is a file, not a folder of runs"
    )
    (tmp_path / "runs").unlink()
    (tmp_path / "runs").mkdir()
    assert main(["runs"]) == 0
    assert capsys.readouterr().out.strip() == "no runs in runs"
