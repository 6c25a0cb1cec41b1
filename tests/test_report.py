"""The report: plots from a recorded run, and a summary whose numbers come from its rows."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.record import Recorder
from dea_bench.report import choose_profile_steps, make_report, summarize
from dea_bench.simulators.scene import render_side_view

RADIUS_M = 16e-3
MPP = 40e-6


def recorded_run(tmp_path: Path, errors_mm: list[float], statuses: list[str] | None = None) -> Path:
    recorder = Recorder(tmp_path / "run", protocol_path=None, protocol_text="", bench_path=None, bench_text=None)
    recorder.start(
        protocol_name="synthetic",
        model="ritz-maxwell",
        steps_planned=len(errors_mm),
        specimen={"thickness_m": 100e-6, "youngs_modulus_pa": 0.8e6, "poisson_ratio": 0.5, "permittivity_rel": 2.72},
    )
    rho = np.linspace(0.0, 1.0, 80)
    for i, error_mm in enumerate(errors_mm):
        predicted_mm = 6.8 + 0.05 * i
        measured_mm = predicted_mm + error_mm
        image = render_side_view(
            rho * RADIUS_M,
            measured_mm * 1e-3 * (1 - rho**2),
            pipe_radius_m=RADIUS_M,
            metres_per_pixel=MPP,
            size_px=(1280, 960),
            rng=np.random.default_rng(i),
        )
        recorder.save_frame(image, f"step-{i:04d}")
        recorder.step(
            {
                "time_s": float(i),
                "step": i,
                "case": 0,
                "voltage_set_v": 500.0 * i,
                "pressure_set_pa": 1370.0,
                "radius_m": RADIUS_M,
                "apex_predicted_mm": predicted_mm,
                "apex_measured_mm": measured_mm,
                "apex_uncertainty_mm": 0.005,
                "error_mm": error_mm,
                "error_rel": error_mm / predicted_mm,
                "model": "ritz-maxwell",
                "prediction_status": "ok",
                "vision_quality": "ok",
                "step_status": (statuses or ["ok"] * len(errors_mm))[i],
                "frame": f"frames/step-{i:04d}.png",
            }
        )
    recorder.finish("completed", "completed")
    return recorder.run_dir


def test_report_writes_plots_and_a_summary_from_the_rows(tmp_path: Path) -> None:
    errors = [0.01, -0.03, 0.02, 0.2, -0.05]
    run_dir = recorded_run(tmp_path, errors, ["ok", "ok", "ok", "warn:deviation", "ok"])
    report = make_report(run_dir)
    names = sorted(p.name for p in report.plots)
    assert names == ["apex_vs_voltage.png", "error_vs_voltage.png", "profiles.png"]
    for path in report.plots:
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > 200 and image.std() > 5  # drawn, not blank
    summary = (run_dir / "summary.txt").read_text()
    assert summary.strip() == report.summary
    assert f"max |error| {max(map(abs, errors)):.3f} mm" in summary
    assert f"mean |error| {np.mean(np.abs(errors)):.3f} mm" in summary
    assert "stopped being valid at step 3" in summary and "V = 1.5 kV" in summary


def test_summary_when_the_model_stays_valid_or_nothing_was_compared() -> None:
    info = {"protocol_name": "x", "status": "aborted", "reason": "leak", "detail": "pressure fell", "steps_planned": 3}
    rows = [
        {
            "step": "0",
            "case": "0",
            "voltage_set_v": "0.0",
            "pressure_set_pa": "1370.0",
            "error_mm": "",
            "error_rel": "",
            "prediction_status": "ok",
            "step_status": "warn:vision_no_rim",
            "vision_quality": "no_rim",
        }
    ]
    text = summarize(info, rows)
    assert "aborted (leak): pressure fell" in text and "1 of 3" in text
    assert "no step was compared" in text and "0:no_rim" in text
    rows[0]["prediction_status"] = "beyond_snap_through"
    assert "prediction 'beyond_snap_through'" in summarize(info, rows)


def test_profile_steps_one_per_case_or_spread_over_the_sweep() -> None:
    sweep = [{"step": str(i), "case": "0", "frame": f"f{i}"} for i in range(31)]
    assert [r["step"] for r in choose_profile_steps(sweep, 3)] == ["0", "15", "30"]
    cases = [{"step": str(i), "case": str(i // 2), "frame": f"f{i}"} for i in range(6)]
    assert [r["step"] for r in choose_profile_steps(cases, 3)] == ["1", "3", "5"]


def test_the_measured_profile_comes_from_the_saved_frame(tmp_path: Path) -> None:
    from dea_bench.report import _measured_profile

    run_dir = recorded_run(tmp_path, [0.0])
    row = {"frame": "frames/step-0000.png", "radius_m": str(RADIUS_M)}
    radius_m, deflection_m = _measured_profile(run_dir, row)  # type: ignore[misc]
    truth_m = 6.8e-3 * (1 - (np.abs(radius_m) / RADIUS_M) ** 2)
    assert np.max(np.abs(deflection_m - truth_m)) < 3 * MPP  # a few pixels at most
    assert np.max(deflection_m) == pytest.approx(6.8e-3, abs=MPP)
