"""`dea-bench lifetime`: the table and the Weibull fit across run folders, what it reads from
each (run.json's status and reason, time_at_voltage_s, bench time, cycles), and its refusals."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from dea_bench.analysis.weibull import fit_weibull
from dea_bench.cli import main
from dea_bench.protocols.lifetime import lifetime_table, read_lifetime
from lifetime_study import FIELD_V_PER_M, LAW, TEST_END_S, study

ROOT = Path(__file__).resolve().parents[2]
START_S = 30.0  # the bench time at which each run started


def write_run(
    folder: Path,
    *,
    status: str,
    reason: str,
    rows: list[dict[str, float]],
    sample: str = "",
    **info: object,
) -> Path:
    folder.mkdir(parents=True)
    document = {"status": status, "reason": reason, "protocol_name": "lifetime-test", "metadata": {"sample": sample}}
    document.update(info)
    (folder / "run.json").write_text(json.dumps(document), encoding="utf-8")
    columns = sorted({key for row in rows for key in row}) or ["time_s"]
    with (folder / "steps.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return folder


def simulated_study(root: Path, seed: int = 1) -> tuple[list[float], list[bool]]:
    """Ten run folders of specimens drawn from the simulator's law: a breakdown ends its run
    (bench_time_end_s); a survivor's run completes at the test's end (its last step row)."""
    durations, failed = study(seed)
    for k, (t_s, broke) in enumerate(zip(durations, failed, strict=True)):
        rows = [{"time_s": START_S + step_s} for step_s in range(0, int(t_s), 100)]
        if broke:
            write_run(
                root / f"run-{k:02d}",
                status="aborted",
                reason="breakdown",
                rows=rows,
                sample=f"S{k:02d}",
                bench_time_start_s=START_S,
                bench_time_end_s=START_S + float(t_s),
            )
        else:
            rows.append({"time_s": START_S + float(t_s)})
            write_run(
                root / f"run-{k:02d}",
                status="completed",
                reason="completed",
                rows=rows,
                sample=f"S{k:02d}",
                bench_time_start_s=START_S,
                bench_time_end_s=START_S + float(t_s) + 5.0,
            )
    return list(durations), list(failed)


def test_ten_simulated_specimens_table_fit_and_plot(tmp_path: Path, capsys) -> None:
    durations, failed = simulated_study(tmp_path / "runs")
    plot = tmp_path / "weibull.png"
    assert main(["lifetime", str(tmp_path / "runs"), "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert out.count("failed: breakdown") == 8 and out.count("censored: completed") == 2
    assert "shape (beta)   1.94  [0.752, 3.12] (95%)" in out
    assert plot.read_bytes()[:4] == b"\x89PNG"
    assert main(["lifetime", str(tmp_path / "runs"), "--plot", str(plot), "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    fit = document["fit"]
    expected = fit_weibull(durations, failed)
    assert fit["shape"] == pytest.approx(expected.shape) and fit["scale"] == pytest.approx(expected.scale)
    assert fit["shape_ci"][0] <= LAW.shape <= fit["shape_ci"][1]
    assert fit["scale_ci"][0] <= LAW.scale_at(FIELD_V_PER_M) <= fit["scale_ci"][1]
    assert [s["specimen"] for s in document["specimens"]] == [f"S{k:02d}" for k in range(10)]
    assert all(s["time_source"] == "bench time" for s in document["specimens"])
    censored = [s["time_s"] for s in document["specimens"] if not s["failed"]]
    assert censored == pytest.approx([TEST_END_S, TEST_END_S])


def test_time_at_voltage_and_cycles_are_read_where_the_kind_writes_them(tmp_path: Path) -> None:
    rows = [
        {"time_s": 100.0, "time_at_voltage_s": 40.0, "cycles": 40},
        {"time_s": 200.0, "time_at_voltage_s": 90.0, "cycles": 90},
    ]
    from_csv = read_lifetime(write_run(tmp_path / "a", status="aborted", reason="breakdown", rows=rows))
    assert (from_csv.failed, from_csv.time_s, from_csv.time_source, from_csv.cycles) == (
        True,
        90.0,
        "steps.csv time_at_voltage_s",
        90.0,
    )
    from_json = read_lifetime(
        write_run(
            tmp_path / "b", status="aborted", reason="stop_requested", rows=rows, time_at_voltage_s=95.5, cycles=96
        )
    )
    assert (from_json.failed, from_json.time_s, from_json.time_source, from_json.cycles) == (
        False,
        95.5,
        "run.json time_at_voltage_s",
        96.0,
    )
    assert from_json.specimen == "b" and from_json.ended == "censored: aborted (stop_requested)"


def test_cycles_to_failure(tmp_path: Path, capsys) -> None:
    for k, (cycles, broke) in enumerate([(1200, True), (3400, True), (5100, True), (8000, False)]):
        write_run(
            tmp_path / f"r{k}",
            status="aborted" if broke else "completed",
            reason="breakdown" if broke else "completed",
            rows=[{"time_s": cycles / 10.0, "cycles": cycles}],
        )
    assert main(["lifetime", str(tmp_path), "--by", "cycles", "--plot", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert "Weibull fit of cycles to breakdown" in out and "scale (eta)" in out and " cycles  [" in out


def test_refusals_exit_2(tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["lifetime", str(empty)]) == 2
    assert "no run.json" in capsys.readouterr().err
    write_run(tmp_path / "killed", status="running", reason="", rows=[{"time_s": 5.0}])
    assert main(["lifetime", str(tmp_path / "killed")]) == 2
    assert "did not finish" in capsys.readouterr().err
    one = write_run(tmp_path / "one", status="aborted", reason="breakdown", rows=[{"time_s": 5.0}])
    two = write_run(tmp_path / "two", status="completed", reason="completed", rows=[{"time_s": 9.0}])
    assert main(["lifetime", str(one), str(two), "--plot", str(tmp_path / "p.png")]) == 2
    captured = capsys.readouterr()
    assert "failed: breakdown" in captured.out and "at least 2 failures" in captured.err
    assert main(["lifetime", str(one), "--by", "cycles"]) == 2
    assert "no cycles recorded" in capsys.readouterr().err


def test_real_simulated_runs_a_breakdown_and_a_completed_sweep(tmp_path: Path) -> None:
    """Two dry runs of the shipped sweep on the simulated bench, one with a breakdown at 1.2 kV."""
    bench = (ROOT / "benches" / "simulated.toml").read_text(encoding="utf-8")
    faulty = tmp_path / "breakdown.toml"
    faulty.write_text(bench + '\n[[simulation.faults]]\nkind = "breakdown"\nat_voltage = "1.2kV"\n', encoding="utf-8")
    protocol = str(ROOT / "protocols" / "default-sweep.toml")
    assert (
        main(
            [
                "run",
                protocol,
                "--bench",
                str(ROOT / "benches" / "simulated.toml"),
                "--out",
                str(tmp_path / "runs" / "ok"),
            ]
        )
        == 0
    )
    assert main(["run", protocol, "--bench", str(faulty), "--out", str(tmp_path / "runs" / "broke")]) == 3
    rows, problems = lifetime_table([tmp_path / "runs"])
    assert problems == []
    by_name = {row.run_dir.name: row for row in rows}
    broke, ok = by_name["broke"], by_name["ok"]
    assert broke.failed and not ok.failed
    info = json.loads((tmp_path / "runs" / "broke" / "run.json").read_text(encoding="utf-8"))
    assert broke.time_s == pytest.approx(info["bench_time_end_s"] - info["bench_time_start_s"])
    assert broke.time_source == ok.time_source == "bench time"
    assert ok.time_s > broke.time_s
