"""The report of a live-calibrated run: the calibrated prediction beside the nominal one,
the band, the fit steps marked, and error statistics that leave the fit steps out.

One dry run on the simulated bench (a specimen 5 % stiffer and 3 % thinner than stated,
so the nominal prediction is off and the calibrated one is not) feeds the tests; what the
report computes is checked against the recorded rows, not against its own code.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from test_runner_endings import Run

from dea_bench.protocols.balloon.report import calibration_view, make_report, summarize
from dea_bench.protocols.balloon.report_calibration import (
    band_label,
    calibrated_curve,
    calibrated_error_m,
    summary_lines,
)
from dea_bench.protocols.balloon.rundata import load_run
from dea_bench.protocols.preflight import ModelApi

DEPARTING = "modulus_factor = 1.05\nthickness_factor = 0.97"
# Narrow enough that the departing specimen lies outside the band at some steps.
TOLERANCES = 'thickness_tolerance = "0.2%"\nmodulus_tolerance = "0.3%"\n'


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp_path = tmp_path_factory.mktemp("calibrated")
    run = Run(tmp_path, ModelApi.default(), simulation=DEPARTING, specimen_extra=TOLERANCES)
    assert run.go().exit_code == 0
    return run.run_dir


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "steps.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def _number(text: str) -> float:
    return float(text) if text else math.nan


def test_the_calibrated_error_leaves_the_fit_step_out(run_dir: Path) -> None:
    rows = _rows(run_dir)
    fits = json.loads((run_dir / "run.json").read_text())["specimen_fit"]
    assert [f["step"] for f in fits] == [0]
    error = calibrated_error_m(load_run(run_dir))
    assert math.isnan(error[0])  # the fit step: its calibrated apex is its own measurement
    for row, value in zip(rows[1:], error[1:], strict=True):
        assert value == pytest.approx(_number(row["apex_measured_m"]) - _number(row["apex_calibrated_m"]), abs=1e-12)


def test_the_summary_gives_nominal_and_calibrated_statistics(run_dir: Path) -> None:
    rows = _rows(run_dir)
    measured = np.array([_number(r["apex_measured_m"]) for r in rows])
    nominal = measured - np.array([_number(r["apex_predicted_m"]) for r in rows])
    calibrated = (measured - np.array([_number(r["apex_calibrated_m"]) for r in rows]))[1:]  # step 0 is the fit
    assert np.max(np.abs(calibrated)) < np.min(np.abs(nominal)) / 2  # the premise: calibration helps here
    summary = summarize(load_run(run_dir))
    nominal_line = next(line for line in summary.splitlines() if line.startswith("nominal apex error"))
    assert f"over {len(rows)} compared steps" in nominal_line
    assert f"max |error| {np.max(np.abs(nominal)) * 1e3:.3f} mm" in nominal_line
    line = next(line for line in summary.splitlines() if line.startswith("calibrated apex error"))
    assert f"over {len(rows) - 1} steps (1 fit step left out)" in line
    assert f"max |error| {np.max(np.abs(calibrated)) * 1e3:.3f} mm" in line
    assert f"mean |error| {np.mean(np.abs(calibrated)) * 1e3:.3f} mm" in line
    assert f"mean error {np.mean(calibrated) * 1e3:+.3f} mm" in line
    i_max = 1 + int(np.argmax(np.abs(calibrated)))
    assert f"at step {rows[i_max]['step']}, {float(rows[i_max]['voltage_set_v']) / 1e3:g} kV" in line
    fit = json.loads((run_dir / "run.json").read_text())["specimen_fit"][0]
    assert f"case 0: E = {fit['modulus_pa'] / 1e6:.4g} MPa" in summary and "step 0)" in summary


def test_the_summary_counts_the_steps_outside_the_band(run_dir: Path) -> None:
    rows = _rows(run_dir)
    outside = [r["step"] for r in rows if r["step_status"] == "warn:outside_band"]
    inside = [
        r
        for r in rows
        if _number(r["apex_predicted_low_m"]) <= _number(r["apex_measured_m"]) <= _number(r["apex_predicted_high_m"])
    ]
    assert outside  # the premise: the narrow band is missed
    (line,) = [line for line in summary_lines(load_run(run_dir)) if line.startswith("band")]
    assert line.startswith("band from the stated tolerances (t ±0.2 %, E ±0.3 %)")
    assert f"{len(inside)} of {len(rows)} measured steps inside the band" in line
    assert f"{len(outside)} outside it by more than 2 sigma" in line and line.endswith(", ".join(outside))
    validity = summarize(load_run(run_dir)).splitlines()
    assert any(f"stopped being valid at step {outside[0]}" in v and "outside the band" in v for v in validity)


def test_the_calibrated_curve_passes_through_the_recorded_predictions(run_dir: Path) -> None:
    data = load_run(run_dir)
    curve = calibrated_curve(data, 0)
    assert curve is not None
    for row in _rows(run_dir):
        volts = float(row["voltage_set_v"])
        assert np.interp(volts, curve.x_si, curve.apex_m) == pytest.approx(_number(row["apex_calibrated_m"]), rel=1e-4)
    # Refitted on every step, the calibrated values are not one curve: the report joins them.
    data.info["specimen_fit"] = data.info["specimen_fit"] * 2
    assert calibrated_curve(data, 0) is None


def test_the_report_draws_the_calibration_and_the_band(run_dir: Path) -> None:
    data = load_run(run_dir)
    view = calibration_view(data)
    assert view is not None and view.band_label == band_label(data) and view.fit_note == "fitted at step 0"
    assert data.fit_rows().tolist() == [True] + [False] * (len(data.rows) - 1)
    report = make_report(run_dir, profile_steps=0)
    names = {p.name for p in report.plots}
    assert {"apex_vs_voltage.png", "error_vs_voltage.png"} <= names
    assert "calibrated apex error" in (run_dir / "summary.txt").read_text()


def test_a_run_without_calibration_or_band_reports_as_before(tmp_path: Path) -> None:
    run = Run(tmp_path, ModelApi.default(), header='calibrate = "none"\n')
    assert run.go().exit_code == 0
    data = load_run(run.run_dir)
    assert calibration_view(data) is None and summary_lines(data) == []
    summary = summarize(data)
    assert "calibrated" not in summary and "band" not in summary
    assert re.search(r"nominal apex error over \d+ compared steps", summary)
    assert "error within the warn tolerance" in summary
