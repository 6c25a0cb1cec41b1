"""Live calibration in the run: the fit, the calibrated predictions, the band, and the margin stop."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from dea_bench.bench import load_bench
from dea_bench.live_calibration import MARGIN_REASON, ROW_COLUMNS, CaseCalibration, Tolerances, water_column_for
from dea_bench.model import Membrane, calibrate_modulus, predict
from dea_bench.preflight import ModelApi, check_steps
from dea_bench.protocol import load_protocol
from dea_bench.record import read_events, read_run, read_steps
from test_runner_endings import Run

NOMINAL = Membrane(0.016, 100e-6, 0.8e6)


def _protocol(tmp_path: Path, extra: str = "", specimen_extra: str = "") -> object:
    path = tmp_path / "cal.toml"
    path.write_text(
        f'name = "cal"\npressure = "1.37kPa"\n{extra}\n[specimen]\nradius = "16mm"\nthickness = "100um"\n'
        f'modulus = "0.8MPa"\n{specimen_extra}\n[voltage]\nsteps = ["0kV", "1kV", "2kV"]\n'
    )
    return load_protocol(path)


def _case(protocol: object, bench_config: object = None) -> tuple[CaseCalibration, list]:
    steps = protocol.steps()
    return CaseCalibration.start(protocol, bench_config, steps[0]), steps


def _apex(modulus_pa: float, voltage_v: float) -> float:
    return predict(
        replace(NOMINAL, youngs_modulus_pa=modulus_pa), 1370.0, voltage_v, water_column=True
    ).apex_deflection_m


def test_first_step_fits_once_and_predicts_the_later_steps(tmp_path: Path) -> None:
    case, steps = _case(_protocol(tmp_path))
    assert case.water_column  # no bench: the default medium, water
    record = case.observe(steps[0], _apex(0.9e6, 0.0), 0.01e-3)
    assert record["modulus_pa"] == pytest.approx(0.9e6, rel=1e-7) and record["modulus_sigma_pa"] > 0
    assert case.observe(steps[1], _apex(0.5e6, 1000.0), None) is None  # first-step: no refit
    row = case.row_fields(steps[2])
    assert set(row) == set(ROW_COLUMNS)
    assert row["apex_calibrated_m"] == pytest.approx(_apex(0.9e6, 2000.0), rel=1e-9)
    assert row["apex_predicted_low_m"] is None  # no tolerances stated: no band


def test_running_refits_by_least_squares_over_the_measured_steps(tmp_path: Path) -> None:
    case, steps = _case(_protocol(tmp_path, 'calibrate = "running"'))
    for step in steps:
        assert case.observe(step, _apex(0.7e6, step.voltage_v), 0.01e-3) is not None
    assert len(case.fits) == 3 and case.fits[-1]["points"] == 3
    assert case.fit.modulus_pa == pytest.approx(0.7e6, rel=1e-4)


def test_none_never_fits(tmp_path: Path) -> None:
    case, steps = _case(_protocol(tmp_path, 'calibrate = "none"'))
    assert case.observe(steps[0], 7.8e-3, None) is None
    assert all(value is None for value in case.row_fields(steps[1]).values())


def test_the_band_comes_from_the_stated_tolerances_and_the_material(tmp_path: Path) -> None:
    protocol = _protocol(tmp_path, specimen_extra='thickness_tolerance = "5%"\nmodulus_tolerance = "10%"')
    bench = load_bench(None)
    tolerances = Tolerances.of(protocol, bench)
    assert (tolerances.thickness, tolerances.modulus) == (0.05, 0.10)
    assert 0.0 < tolerances.pressure_pa < 0.01  # one stage step of head: ~2e-3 Pa
    case, steps = _case(protocol, bench)
    row = case.row_fields(steps[1])
    nominal = predict(NOMINAL, 1370.0, 1000.0, water_column=True).apex_deflection_m
    assert row["apex_predicted_low_m"] < nominal < row["apex_predicted_high_m"]


def test_the_water_column_follows_the_protocol_then_the_bench(tmp_path: Path) -> None:
    bench = load_bench(None)
    assert water_column_for(_protocol(tmp_path), bench)
    assert not water_column_for(_protocol(tmp_path, "water_column = false"), bench)
    air = bench.model_copy(update={"pressure_head": bench.pressure_head.model_copy(update={"medium": "air"})})
    assert not water_column_for(_protocol(tmp_path), air)
    checks = check_steps(_protocol(tmp_path), bench)  # the nominal prediction includes it
    assert checks[0].apex_predicted_m == pytest.approx(
        predict(NOMINAL, 1370.0, 0.0, water_column=True).apex_deflection_m
    )


def test_a_calibration_that_moves_a_step_inside_a_margin_is_caught_before_the_step(tmp_path: Path) -> None:
    case, steps = _case(_protocol(tmp_path))
    assert case.before_step(steps[1], steps[1:]) is None  # no fit yet: the pre-flight's word stands
    case.observe(steps[0], _apex(0.44e6, 0.0), None)  # 45 % softer: V_c(1.37 kPa) falls to ~2 kV
    assert case.before_step(steps[1], steps[1:]) is None  # 1 kV is still outside every margin
    problem = case.before_step(steps[2], steps[1:])
    assert problem is not None and "after the live calibration" in problem and "step 2" in problem
    assert "snap-through margin" in problem
    data = case.margin_data(steps[2])
    assert 1000.0 / 0.85 < data["snap_through_voltage_v"] < 2000.0 / 0.85 and data["snap_through_margin"] == 0.15
    fit = calibrate_modulus(NOMINAL, 1370.0, 0.0, _apex(0.44e6, 0.0), water_column=True)
    assert data["calibrated_modulus_pa"] == pytest.approx(fit.modulus_pa)


def test_a_soft_simulated_specimen_ends_the_run_with_hv_off_before_the_step(tmp_path: Path) -> None:
    # 45 % softer than the protocol says: the pre-flight passes 0 .. 1.5 kV (nominal
    # V_c = 4.85 kV, p_lim far above 1.37 kPa); after the 0 kV fit the calibrated limit
    # pressure at 1.5 kV falls within the 10 % margin, so that step is never applied.
    run = Run(
        tmp_path,
        ModelApi.default(),
        simulation="modulus_factor = 0.55",
        protocol_extra="[tolerances]\nabort_rel = 1.0\n",  # the nominal model is far off: keep going
    )
    reached = []
    run.when_hv_above(1100.0, lambda: reached.append(True))
    assert run.go().exit_code == 3
    run.assert_record("aborted", MARGIN_REASON)
    info = read_run(run.run_dir)
    (fit,) = info["specimen_fit"]
    assert fit["step"] == 0 and fit["water_column"] and fit["modulus_pa"] == pytest.approx(0.55 * 0.8e6, rel=0.02)
    rows = read_steps(run.run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 500.0, 1000.0] and not reached
    measured_m = float(rows[0]["apex_measured_m"])
    assert float(rows[0]["apex_calibrated_m"]) == pytest.approx(measured_m, rel=1e-6)  # the fitted step
    for row in rows[1:]:  # the soft truth follows the calibrated model, not the nominal one
        calibrated_error = float(row["apex_measured_m"]) / float(row["apex_calibrated_m"]) - 1.0
        assert abs(calibrated_error) < abs(float(row["error_rel"])) / 10.0
    events = read_events(run.run_dir)
    abort = next(e for e in events if e["kind"] == "abort")
    assert abort["reason"] == MARGIN_REASON and abort["step"] == 3 and abort["voltage_v"] == 1500.0
    assert "step 3 not applied" in abort["detail"] and "limit-pressure margin" in abort["detail"]
    soft = Membrane(0.016, 100e-6, fit["modulus_pa"])
    assert abort["snap_through_voltage_v"] == pytest.approx(predict(soft, 1370.0).snap_through_voltage_v, rel=1e-9)
    assert any(e["kind"] == "specimen_calibrated" for e in events)
