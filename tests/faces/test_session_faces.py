"""The command line and the Python API take one path (`dea_bench.session`): the same refusals.

Each refusal a run can meet before anything is energized (the pre-flight, a bare number
where a unit belongs, too little free disk, the watchdog's measured rate on a real clock)
is driven through `dea-bench run`, `dea-bench check` where it applies, `db.run_protocol`
and `db.check_protocol`; both faces must give the same verdict and leave no run folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import dea_bench as db
from dea_bench import cli
from dea_bench.core.clock import RealClock
from dea_bench.core.errors import ConfigError, UsageError

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

PROTOCOL = """
name = "faces"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = [{steps}]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""
BENCH = """
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[interlock]
[transducer]
[camera]
width = 320
height = 240
[simulation]
seed = 2
[simulation.camera]
metres_per_pixel = "200um"
"""


def cli_run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    try:
        code = cli.main(list(argv))
    except SystemExit as exc:
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


def files(tmp_path: Path, steps: str = '"0kV", "0.5kV"') -> tuple[Path, Path]:
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.replace("{steps}", steps), encoding="utf-8")
    bench = tmp_path / "bench.toml"
    bench.write_text(BENCH, encoding="utf-8")
    return protocol, bench


def api_refusal(call: Any) -> str:
    with pytest.raises((ConfigError, UsageError)) as caught:
        call()
    return str(caught.value)


def test_a_preflight_refusal_is_the_same_through_both_faces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    protocol, bench = files(tmp_path, '"0kV", "6kV"')  # above the bench's 3 kV and past V_c
    code, err = cli_run(capsys, "run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "cli"))
    assert code == 2 and "REFUSED" in err
    _, problems = db.check_protocol(protocol, bench)
    assert problems and all(problem in err for problem in problems)
    with pytest.raises(db.PreflightRefused) as caught:
        db.run_protocol(protocol, bench, out=tmp_path / "api")
    assert caught.value.problems == problems
    code, err = cli_run(capsys, "check", str(protocol), "--bench", str(bench))
    assert code == 2 and all(problem in err for problem in problems)
    assert not (tmp_path / "cli").exists() and not (tmp_path / "api").exists()


def test_a_bare_number_is_refused_the_same_through_both_faces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol, bench = files(tmp_path, '"0kV", 500')
    code, err = cli_run(capsys, "run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "cli"))
    assert code == 2 and "bare number" in err
    message = api_refusal(lambda: db.run_protocol(protocol, bench, out=tmp_path / "api"))
    assert message.strip() in err
    assert api_refusal(lambda: db.check_protocol(protocol, bench)) == message
    assert not (tmp_path / "cli").exists() and not (tmp_path / "api").exists()


def test_too_little_free_disk_is_refused_the_same_through_both_faces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    class Usage:
        free = 100_000  # 0.1 MB: less than two frames

    monkeypatch.setattr("dea_bench.run.record.shutil.disk_usage", lambda path: Usage())
    protocol, bench = files(tmp_path)
    code, err = cli_run(capsys, "run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "cli"))
    assert code == 2 and "are free there" in err
    message = api_refusal(lambda: db.run_protocol(protocol, bench, out=tmp_path / "api"))
    assert "are free there" in message and message.split(":", 1)[1] in err
    assert not (tmp_path / "cli").exists() and not (tmp_path / "api").exists()


def test_the_watchdogs_measured_rate_refuses_the_same_through_both_faces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a real clock the open bench's watchdog rate is measured before HV: a slow one refuses."""
    measured: list[str] = []

    def slow(rate_hz: float, measurement: Any) -> list[str]:
        measured.append("measured")
        return [f"watchdog: {rate_hz:g} Hz cannot be sustained on this bench (test)"]

    monkeypatch.setattr("dea_bench.session.rate_problems", slow)
    protocol, bench = files(tmp_path)
    code, err = cli_run(
        capsys, "run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "cli"), "--realtime"
    )
    assert code == 2 and "cannot be sustained on this bench (test)" in err
    with pytest.raises(db.PreflightRefused) as caught:
        db.run_protocol(protocol, bench, out=tmp_path / "api", clock=RealClock())
    assert caught.value.problems[0] in err
    assert measured == ["measured", "measured"]  # each face measured it on its open bench
    assert not (tmp_path / "cli").exists() and not (tmp_path / "api").exists()


TINY_STUDY = """
kind = "uniaxial"
name = "tiny"
frames_per_step = 1
[[samples]]
thickness = "100um"
[voltage]
steps = ["0kV", "1.5kV", "3kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
"""


def test_the_api_runs_a_uniaxial_study_as_the_command_line_does(tmp_path: Path) -> None:
    """One path for every kind: the Python API is no longer balloon-only."""
    study = tmp_path / "tiny.toml"
    study.write_text(TINY_STUDY, encoding="utf-8")
    checks, problems = db.check_protocol(study)
    assert checks == [] and problems == []
    outcome = db.run_protocol(study, out=tmp_path / "study")
    assert outcome.status == "completed" and outcome.kind == "uniaxial"
    assert outcome.fit is not None and outcome.fit.youngs_modulus_pa > 0
    assert (tmp_path / "study" / "material.toml").is_file()
    assert outcome.report().plots  # the kind's own report (Fig. 2)
