"""A study whose cases have one step each (Fig. 5c, 5d) fits the modulus once and tests it on
the other cases (calibrate = "first-case"), and a report of a run with no HV draws no
monitor trace; both on the shipped simulated bench (virtual clock)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.run.record import read_run, read_steps
from dea_bench.session import RunOutcome, execute_run, make_report

pytestmark = pytest.mark.e2e  # whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benches" / "simulated.toml"


@pytest.fixture(scope="module")
def fig5d(tmp_path_factory: pytest.TempPathFactory) -> RunOutcome:
    outcome = execute_run(ROOT / "protocols" / "paper-fig5d-pressure.toml", BENCH, tmp_path_factory.mktemp("r") / "run")
    assert isinstance(outcome, RunOutcome) and outcome.status == "completed", outcome
    return outcome


def test_one_fit_for_the_study_and_every_other_case_tests_it(fig5d: RunOutcome) -> None:
    info, rows = read_run(fig5d.run_dir), read_steps(fig5d.run_dir)
    fits = info["specimen_fit"]
    assert len(fits) == 1 and fits[0]["case"] == 0 and fits[0]["mode"] == "first-case"
    assert len({r["case"] for r in rows}) > 2
    fitted = float(fits[0]["modulus_pa"])
    for row in rows:  # every case is predicted with the one fitted modulus
        assert float(row["calibrated_modulus_pa"]) == pytest.approx(fitted)
    tested = [r for r in rows if r["case"] != "0"]
    # the tests are real: the calibrated error is not zero by construction there
    errors = [abs(float(r["apex_measured_m"]) - float(r["apex_calibrated_m"])) for r in tested]
    assert max(errors) > 0.0 and all(e < 50e-6 for e in errors)


def test_the_report_says_which_step_was_fitted_and_draws_no_monitor_without_hv(fig5d: RunOutcome) -> None:
    report = make_report(fig5d.run_dir)
    assert "1 fit step left out" in report.summary
    assert "no HV applied" in report.summary
    assert not (fig5d.run_dir / "monitor.png").exists()


def test_a_per_case_fit_of_one_step_cases_is_noted_at_check(tmp_path: Path) -> None:
    text = (ROOT / "protocols" / "paper-fig5c-radius.toml").read_text(encoding="utf-8")
    path = tmp_path / "fig5c-per-case.toml"
    path.write_text(text.replace('calibrate = "first-case"', 'calibrate = "first-step"'), encoding="utf-8")
    assert any("no case tests the calibration" in note for note in load_protocol(path).notes())
    assert not load_protocol(ROOT / "protocols" / "paper-fig5c-radius.toml").notes()
