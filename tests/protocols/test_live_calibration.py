"""Live calibration in the run: the fit, the calibrated predictions, the band, and the margin stop."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from test_runner_endings import Run

from dea_bench.bench.config import load_bench
from dea_bench.model import Membrane, calibrate_modulus, predict
from dea_bench.protocols.balloon.calibration import (
    BAND_SIGMAS,
    MARGIN_REASON,
    OUTSIDE_BAND,
    ROW_COLUMNS,
    CaseCalibration,
    Tolerances,
    outside_band,
    water_column_for,
)
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.preflight import ModelApi, check_steps
from dea_bench.run.record import read_events, read_steps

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


# 45 % softer than the protocol says: the pre-flight passes 0 .. 1.5 kV at both pressures
# (nominal V_c >= 4.85 kV, p_lim far above them); after the 0 kV fit of case 0 the
# calibrated limit pressure at 1.5 kV falls within the 10 % margin of 1.37 kPa, so that
# step is never applied; at 1.0 kPa (case 1) every margin of the calibrated model holds.
SOFT = "modulus_factor = 0.55"
KEEP_GOING = "[tolerances]\nabort_rel = 1.0\n"  # the nominal model is far off the soft truth
TWO_CASES = '[[cases]]\nlabel = "high"\npressure = "1.37kPa"\n[[cases]]\nlabel = "low"\npressure = "1.0kPa"\n'


def _hv_log(run: Run) -> list[tuple[float, float]]:
    """Every (bench time, true HV output) the clock passes through above 1.1 kV."""
    above: list[tuple[float, float]] = []
    run.clock.add_listener(
        lambda t_from, t_to: above.append((t_to, run.plant.hv_output_v)) if run.plant.hv_output_v > 1100.0 else None
    )
    return above


def test_a_soft_simulated_specimen_ends_the_case_with_hv_off_and_the_run_goes_on(tmp_path: Path) -> None:
    run = Run(tmp_path, ModelApi.default(), simulation=SOFT, protocol_extra=KEEP_GOING + TWO_CASES)
    above = _hv_log(run)
    result = run.go()
    assert result.exit_code == 3  # not everything planned ran: a safety check cut a case
    info = run.assert_record("aborted", MARGIN_REASON)
    rows = read_steps(run.run_dir)
    assert [(r["case"], float(r["voltage_set_v"])) for r in rows] == [
        ("0", 0.0),
        ("0", 500.0),
        ("0", 1000.0),
        ("1", 0.0),
        ("1", 500.0),
        ("1", 1000.0),
        ("1", 1500.0),
    ]
    assert info["steps_completed"] == 7 and info["steps_skipped"] == [
        {"step": 3, "case": 0, "voltage_v": 1500.0, "reason": MARGIN_REASON}
    ]
    assert "7 of 8 steps measured" in info["detail"] and "case 0 ended before step 3" in info["detail"]
    events = read_events(run.run_dir)
    kinds = [e["kind"] for e in events]
    assert "abort" not in kinds  # the run was not stopped: one case was ended
    ended = next(e for e in events if e["kind"] == "case_ended")
    assert (ended["reason"], ended["case"], ended["step"], ended["voltage_v"]) == (MARGIN_REASON, 0, 3, 1500.0)
    assert ended["skipped_steps"] == [3] and ended["level"] == "warning"
    assert "step 3 not applied" in ended["detail"] and "limit-pressure margin" in ended["detail"]
    assert ended["margins"] == ["limit_pressure_margin"] and ended["limit_pressure_margin"] == 0.10
    fits = info["specimen_fit"]
    assert [(f["case"], f["step"]) for f in fits] == [(0, 0), (1, 4)]  # the next case calibrates afresh
    soft = Membrane(0.016, 100e-6, fits[0]["modulus_pa"])
    assert ended["snap_through_voltage_v"] == pytest.approx(predict(soft, 1370.0).snap_through_voltage_v, rel=1e-9)
    assert ended["limit_pressure_pa"] == pytest.approx(predict(soft, 1370.0, 1500.0).limit_pressure_pa, rel=1e-6)
    assert 0.9 * ended["limit_pressure_pa"] < 1370.0  # the margin it names is really broken
    # HV off, verified, before the case-ended record; then the next case starts from off.
    off = kinds.index("hv_off")
    assert events[off]["at"] == "case_end" and events[off]["verified"] and off < kinds.index("case_ended")
    case_1 = next(e for e in events if e["kind"] == "case_start" and e["case"] == 1)
    assert above and all(t > case_1["time_s"] for t, _ in above)  # 1.5 kV only in case 1
    assert events[off]["time_s"] <= case_1["time_s"]


def test_when_the_last_case_ends_early_its_steps_are_skipped_and_the_run_ends(tmp_path: Path) -> None:
    run = Run(tmp_path, ModelApi.default(), simulation=SOFT, protocol_extra=KEEP_GOING)
    above = _hv_log(run)
    assert run.go().exit_code == 3
    info = run.assert_record("aborted", MARGIN_REASON)
    (fit,) = info["specimen_fit"]
    assert fit["step"] == 0 and fit["water_column"] and fit["modulus_pa"] == pytest.approx(0.55 * 0.8e6, rel=0.02)
    rows = read_steps(run.run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 500.0, 1000.0] and not above
    measured_m = float(rows[0]["apex_measured_m"])
    assert float(rows[0]["apex_calibrated_m"]) == pytest.approx(measured_m, rel=1e-6)  # the fitted step
    for row in rows[1:]:  # the soft truth follows the calibrated model, not the nominal one
        calibrated_error = float(row["apex_measured_m"]) / float(row["apex_calibrated_m"]) - 1.0
        assert abs(calibrated_error) < abs(float(row["error_rel"])) / 10.0
    assert [s["step"] for s in info["steps_skipped"]] == [3]
    events = read_events(run.run_dir)
    assert any(e["kind"] == "specimen_calibrated" for e in events)
    assert any(e["kind"] == "case_ended" for e in events) and not any(e["kind"] == "abort" for e in events)


def test_a_case_end_whose_hv_off_is_not_verified_stops_the_run(tmp_path: Path) -> None:
    from dea_bench.safety.hv_off import HvOffResult, PathCheck

    run = Run(tmp_path, ModelApi.default(), simulation=SOFT, protocol_extra=KEEP_GOING + TWO_CASES)
    real_remove_hv = run.bench.remove_hv
    calls = []

    def first_unverified() -> HvOffResult:
        real = real_remove_hv()  # the HV really goes off; the check says it did not
        calls.append(real)
        if len(calls) > 1:
            return real
        failed = PathCheck("generator", False, "output reads off", "voltage monitor still 900 V after 2 s")
        run.bench.last_hv_off = HvOffResult(False, None, (failed,))
        return run.bench.last_hv_off

    run.bench.remove_hv = first_unverified
    assert run.go().exit_code == 3
    info = run.assert_record("aborted", MARGIN_REASON)
    assert "not verified" in info["detail"]
    events = read_events(run.run_dir)
    assert not any(e["kind"] == "case_start" and e["case"] == 1 for e in events)  # no next case
    assert [e["kind"] for e in events if e["kind"].startswith("hv_off")][0] == "hv_off_unverified"
    assert len(calls) >= 2  # the abort's own HV off tried again, and the shutdown verified it


# ---- the band is what the deviation warning means ------------------------------------------
@pytest.mark.parametrize(
    ("measured_mm", "sigma_mm", "low_mm", "high_mm", "side"),
    [
        (7.50, 0.005, 7.40, 7.60, None),  # inside
        (7.39, 0.004, 7.40, 7.60, "below"),  # 10 um below, more than 2 x 4 um
        (7.395, 0.004, 7.40, 7.60, None),  # 5 um below: within 2 sigma of the edge
        (7.395, None, 7.40, 7.60, "below"),  # no uncertainty: the band as it is
        (7.62, 0.005, 7.40, 7.60, "above"),
        (9.00, 0.005, 7.40, None, None),  # no taut state at the soft corner: no upper bound
        (7.00, 0.005, None, None, None),  # no band at all
    ],
)
def test_outside_band_widens_the_band_by_two_sigma(measured_mm, sigma_mm, low_mm, high_mm, side) -> None:
    def m(value: float | None) -> float | None:
        return None if value is None else value * 1e-3

    why = outside_band(m(measured_mm), m(sigma_mm), m(low_mm), m(high_mm))
    if side is None:
        assert why is None
    else:
        assert why is not None and f"mm {side} the prediction band {low_mm:.3f} .. {high_mm:.3f} mm" in why


# The simulated specimen of benches/simulated.toml: 5 % stiffer and 3 % thinner than stated,
# so the apex is ~1 % below the nominal prediction (~75 um at 7.4 mm; the vision's sigma is a
# few um), well inside the default warn tolerance (10 % and 0.3 mm).
DEPARTING = "modulus_factor = 1.05\nthickness_factor = 0.97"


def test_a_point_outside_a_narrow_band_warns_though_within_the_warn_tolerance(tmp_path: Path) -> None:
    run = Run(
        tmp_path,
        ModelApi.default(),
        simulation=DEPARTING,
        specimen_extra='thickness_tolerance = "0.2%"\nmodulus_tolerance = "0.2%"\n',
    )
    assert run.go().exit_code == 0
    rows = read_steps(run.run_dir)
    for row in rows:
        low, high = float(row["apex_predicted_low_m"]), float(row["apex_predicted_high_m"])
        assert low < float(row["apex_predicted_m"]) < high
        measured, sigma = float(row["apex_measured_m"]), float(row["apex_uncertainty_m"])
        assert measured < low - BAND_SIGMAS * sigma and abs(float(row["error_rel"])) < 0.10  # the premise
        assert row["step_status"] == f"warn:{OUTSIDE_BAND}"
    warnings = [e for e in read_events(run.run_dir) if e["kind"] == "step_warning"]
    assert len(warnings) == len(rows) and "below the prediction band" in warnings[0]["detail"]


def test_inside_a_wide_band_is_ok_though_beyond_the_warn_tolerance(tmp_path: Path) -> None:
    tight = '[tolerances]\nwarn_rel = "0.1%"\nwarn_abs = "1um"\n'
    run = Run(
        tmp_path,
        ModelApi.default(),
        simulation=DEPARTING,
        specimen_extra='thickness_tolerance = "10%"\nmodulus_tolerance = "10%"\n',
        protocol_extra=tight,
    )
    assert run.go().exit_code == 0
    rows = read_steps(run.run_dir)
    for row in rows:
        assert abs(float(row["error_rel"])) > 0.001 and abs(float(row["error_m"])) > 1e-6  # the premise
        assert float(row["apex_predicted_low_m"]) < float(row["apex_measured_m"]) < float(row["apex_predicted_high_m"])
        assert row["step_status"] == "ok"
    # Without a band the same departure is the tolerance's deviation warning, as before.
    (tmp_path / "plain").mkdir()
    plain = Run(tmp_path / "plain", ModelApi.default(), simulation=DEPARTING, protocol_extra=tight)
    assert plain.go().exit_code == 0
    assert {r["step_status"] for r in read_steps(plain.run_dir)} == {"warn:deviation"}


def test_the_band_is_about_the_protocols_own_model(tmp_path: Path) -> None:
    protocol = _protocol(tmp_path, 'model = "paper"', 'thickness_tolerance = "5%"\nmodulus_tolerance = "10%"')
    case, steps = _case(protocol, load_bench(None))
    low, high = case.band_m(steps[0])
    paper = predict(NOMINAL, 1370.0, 0.0, model="paper").apex_deflection_m  # no water column in Eq. 22
    assert low < paper < high < predict(NOMINAL, 1370.0, 0.0).apex_deflection_m


# ---- which rows are fit points (the report marks them) -------------------------------------
@pytest.mark.parametrize(("mode", "fit_steps"), [("first-step", {0, 4}), ("running", set(range(8)))])
def test_fit_rows_are_the_steps_the_fits_used(tmp_path: Path, mode: str, fit_steps: set[int]) -> None:
    from dea_bench.protocols.balloon.rundata import load_run

    run = Run(tmp_path, ModelApi.default(), header=f'calibrate = "{mode}"\n', protocol_extra=TWO_CASES)
    assert run.go().exit_code == 0
    data = load_run(run.run_dir)
    fits = data.info["specimen_fit"]
    assert {f["step"] for f in fits} == fit_steps and {f["mode"] for f in fits} == {mode}
    steps = [int(r["step"]) for r in data.rows]
    assert [s for s, fit in zip(steps, data.fit_rows(), strict=True) if fit] == sorted(fit_steps)
    # A failed fit names its step but fitted nothing: not a fit point.
    data.info["specimen_fit"] = [{"case": 0, "step": 0, "error": "no modulus gives 99 mm"}]
    assert not data.fit_rows().any()
