"""The report: plots by what the run swept, and a summary whose numbers come from its rows."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.analysis.reference import read_reference
from dea_bench.cli import main
from dea_bench.core.errors import ConfigError
from dea_bench.model import Membrane, predict
from dea_bench.protocols.balloon.report import choose_profile_steps, make_report, prediction_curve, summarize
from dea_bench.protocols.balloon.report_plots import DPI, PAD_IN, legend_outside, new_figure, save
from dea_bench.protocols.balloon.rundata import load_run
from dea_bench.run.record import Recorder
from dea_bench.simulators.scene import render_side_view

RADIUS_M = 16e-3
MPP = 40e-6
SPECIMEN = {"thickness_m": 100e-6, "youngs_modulus_pa": 0.8e6, "poisson_ratio": 0.5, "permittivity_rel": 2.72}
COLUMNS = (
    "time_s",
    "step",
    "case",
    "voltage_set_v",
    "voltage_monitor_v",
    "current_a",
    "pressure_set_pa",
    "radius_m",
    "apex_predicted_m",
    "apex_measured_m",
    "apex_uncertainty_m",
    "error_m",
    "error_rel",
    "model",
    "prediction_status",
    "vision_quality",
    "step_status",
    "frame",
)


def recorded_run(
    tmp_path: Path,
    errors_mm: list[float],
    statuses: list[str] | None = None,
    *,
    voltages_v: list[float] | None = None,
    radii_m: list[float] | None = None,
    pressures_pa: list[float] | None = None,
    end: tuple[str, str] | None = ("completed", "completed"),
    events: list[dict] | None = None,
    frames: bool = True,
    name: str = "run",
) -> Path:
    n = len(errors_mm)
    voltages_v = voltages_v or [500.0 * i for i in range(n)]
    radii_m = radii_m or [RADIUS_M] * n
    pressures_pa = pressures_pa or [1370.0] * n
    recorder = Recorder(
        tmp_path / name, protocol_path=None, protocol_text="", bench_path=None, bench_text=None, columns=COLUMNS
    )
    recorder.start(protocol_name="synthetic", model="neo-hookean", steps_planned=n + 2, specimen=SPECIMEN)
    rho = np.linspace(0.0, 1.0, 80)
    for i, error_mm in enumerate(errors_mm):
        predicted_mm = 6.8 + 0.05 * i
        measured_mm = predicted_mm + error_mm
        if frames:
            image = render_side_view(
                rho * radii_m[i],
                measured_mm * 1e-3 * (1 - rho**2),
                pipe_radius_m=radii_m[i],
                metres_per_pixel=MPP,
                size_px=(1280, 960),
                rng=np.random.default_rng(i),
            )
            recorder.save_frame(image, f"step-{i:04d}")
        recorder.step(
            {
                "time_s": 2.0 * i,
                "step": i,
                "case": 0 if radii_m.count(radii_m[0]) == n and pressures_pa.count(pressures_pa[0]) == n else i,
                "voltage_set_v": voltages_v[i],
                "voltage_monitor_v": voltages_v[i] + 1.0,
                "current_a": 1e-8,
                "pressure_set_pa": pressures_pa[i],
                "radius_m": radii_m[i],
                "apex_predicted_m": predicted_mm * 1e-3,
                "apex_measured_m": measured_mm * 1e-3,
                "apex_uncertainty_m": 5e-6,
                "error_m": error_mm * 1e-3,
                "error_rel": error_mm / predicted_mm,
                "model": "neo-hookean",
                "prediction_status": "ok",
                "vision_quality": "ok",
                "step_status": (statuses or ["ok"] * n)[i],
                "frame": f"frames/step-{i:04d}.png" if frames else "",
            }
        )
    for event in events or []:
        recorder.event(event.pop("kind"), event.pop("time_s"), **event)
    if end is not None:
        recorder.finish(*end, detail="" if end[0] == "completed" else "synthetic abort")
    return recorder.run_dir


def red_pixels(path: Path) -> int:
    image = cv2.imread(str(path))  # BGR; tab:red is (214, 39, 40) in RGB
    b, g, r = image[..., 0].astype(int), image[..., 1].astype(int), image[..., 2].astype(int)
    return int(np.sum((r > 180) & (g < 90) & (b < 90)))


def test_report_writes_plots_and_a_summary_from_the_rows(tmp_path: Path) -> None:
    errors = [0.01, -0.03, 0.02, 0.2, -0.05]
    run_dir = recorded_run(tmp_path, errors, ["ok", "ok", "ok", "warn:deviation", "ok"])
    report = make_report(run_dir, profile_steps=1)  # a predicted profile is a full solve (~1 s)
    names = sorted(p.name for p in report.plots)
    assert names == [
        "apex_vs_voltage.png",
        "error_vs_voltage.png",
        "monitor.png",
        "overlay_first.png",
        "overlay_last.png",
        "profiles.png",
    ]
    for path in report.plots:
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > 300 and image.std() > 5  # drawn, not blank
    summary = (run_dir / "summary.txt").read_text()
    assert summary.strip() == report.summary
    assert f"max |error| {max(map(abs, errors)):.3f} mm" in summary
    assert f"mean |error| {np.mean(np.abs(errors)):.3f} mm" in summary
    assert "stopped being valid at step 3" in summary and "V = 1.5 kV" in summary
    assert "completed (completed)" not in summary and ": completed" in summary.splitlines()[0]


@pytest.mark.parametrize(
    ("kwargs", "swept"),
    [
        ({"radii_m": [9e-3, 12e-3, 16e-3], "voltages_v": [0.0, 0.0, 0.0]}, "radius"),
        ({"pressures_pa": [1170.0, 1270.0, 1370.0], "voltages_v": [0.0, 0.0, 0.0]}, "pressure"),
        ({"voltages_v": [0.0, 1000.0, 2000.0]}, "voltage"),
    ],
)
def test_the_plots_are_against_what_the_run_swept(tmp_path: Path, kwargs, swept) -> None:
    run_dir = recorded_run(tmp_path, [0.0, 0.01, -0.01], frames=False, **kwargs)
    data = load_run(run_dir)
    assert data.axis.name == swept and len(data.series) == 1
    report = make_report(run_dir)
    assert {p.name for p in report.plots} >= {f"apex_vs_{swept}.png", f"error_vs_{swept}.png"}


def test_the_radius_curve_is_the_model_at_every_radius(tmp_path: Path) -> None:
    radii = [9e-3, 12e-3, 16e-3]
    data = load_run(recorded_run(tmp_path, [0.0] * 3, radii_m=radii, voltages_v=[0.0] * 3, frames=False))
    curve = prediction_curve(data, 0)
    assert curve is not None and curve.x_si.min() < 9e-3 and curve.x_si.max() > 16e-3
    for radius_m in radii:
        membrane = Membrane(radius_m=radius_m, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
        expected = predict(membrane, 1370.0, 0.0).apex_deflection_m
        assert np.interp(radius_m, curve.x_si, curve.apex_m) == pytest.approx(expected, rel=2e-3)


def test_up_and_down_branches_and_profiles_at_distinct_voltages(tmp_path: Path) -> None:
    volts = [0.0, 1000.0, 2000.0, 3000.0, 2000.0, 1000.0, 0.0]
    data = load_run(recorded_run(tmp_path, [0.0] * 7, voltages_v=volts, frames=True))
    assert list(data.branch) == ["up", "up", "up", "up", "down", "down", "down"]
    chosen = choose_profile_steps(data, 3)
    assert sorted(data.x[chosen]) == [0.0, 1000.0, 3000.0] or sorted(data.x[chosen]) == [0.0, 2000.0, 3000.0]
    assert all(data.branch[i] == "up" for i in chosen)


def test_an_abort_is_marked_where_it_happened(tmp_path: Path) -> None:
    abort = {"kind": "abort", "time_s": 9.5, "level": "error", "reason": "breakdown", "voltage_set_v": 2400.0}
    aborted = recorded_run(
        tmp_path, [0.0] * 4, end=("aborted", "breakdown"), events=[abort], name="aborted", frames=False
    )
    mark = load_run(aborted).abort()
    assert mark is not None and mark.reason == "breakdown" and mark.x == 2400.0 and "2.4 kV" in mark.where
    completed = recorded_run(tmp_path, [0.0] * 4, name="completed", frames=False)
    assert load_run(completed).abort() is None
    make_report(aborted)
    make_report(completed)
    for name in ("apex_vs_voltage.png", "error_vs_voltage.png"):
        assert red_pixels(aborted / name) > 50 + red_pixels(completed / name)
    assert "stopped at 2.4 kV" in (aborted / "summary.txt").read_text()


def test_an_abort_without_a_setpoint_is_placed_after_the_last_step(tmp_path: Path) -> None:
    run_dir = recorded_run(tmp_path, [0.0] * 3, end=("aborted", "leak"), frames=False)
    mark = load_run(run_dir).abort()
    assert mark is not None and mark.x == 1000.0 and mark.where == "after step 2 (1 kV)"


def test_a_killed_run_did_not_finish_and_says_its_last_step(tmp_path: Path) -> None:
    run_dir = recorded_run(tmp_path, [0.0] * 3, end=None, frames=False)
    assert json.loads((run_dir / "run.json").read_text())["status"] == "running"
    summary = make_report(run_dir).summary
    first = summary.splitlines()[0]
    assert "did not finish (killed or crashed)" in first and "3 of 5 steps recorded, the last step 2 at" in first
    assert "running ()" not in summary and "V = 1 kV" in first


def _write_monitor(run_dir: Path, abort_s: float) -> None:
    with open(run_dir / "monitor.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time_s", "voltage_set_v", "voltage_monitor_v", "current_a"])
        for t in np.arange(0.0, 8.0, 0.05):
            setpoint = 0.0 if t >= abort_s else 250.0 * t
            writer.writerow([t, setpoint, setpoint, 5e-3 if abs(t - abort_s) < 0.05 else 1e-8])


def test_the_monitor_trace_is_zoomed_around_an_abort(tmp_path: Path) -> None:
    abort = {"kind": "abort", "time_s": 7.0, "level": "error", "reason": "breakdown"}
    run_dir = recorded_run(tmp_path, [0.0] * 4, end=("aborted", "breakdown"), events=[abort], frames=False)
    _write_monitor(run_dir, 7.0)
    data = load_run(run_dir)
    assert data.monitor is not None and data.monitor_setpoint_at(7.0) == pytest.approx(250.0 * 6.95)
    assert data.abort().x == pytest.approx(250.0 * 6.95)  # the setpoint in force when it tripped
    completed = recorded_run(tmp_path, [0.0] * 4, frames=False, name="completed")
    _write_monitor(completed, 99.0)
    widths = [
        cv2.imread(str(next(p for p in make_report(d).plots if p.name == "monitor.png"))).shape[1]
        for d in (run_dir, completed)
    ]
    assert widths[0] > 1.2 * widths[1]  # the whole run beside the zoom on the abort
    assert red_pixels(run_dir / "monitor.png") > 50 + red_pixels(completed / "monitor.png")


def test_old_run_folders_with_apex_columns_in_mm_read_in_metres(tmp_path: Path) -> None:
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    (run_dir / "run.json").write_text(json.dumps({"status": "completed", "reason": "completed", "specimen": SPECIMEN}))
    with open(run_dir / "steps.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["step", "case", "voltage_set_v", "radius_m", "pressure_set_pa", "apex_measured_mm", "error_mm"]
        )
        writer.writerow([0, 0, 0.0, 0.016, 1370.0, 7.5, -0.07])
    data = load_run(run_dir)
    assert data.columns["apex_measured_m"][0] == pytest.approx(7.5e-3)
    assert "max |error| 0.070 mm" in summarize(data)


def test_reference_points_from_a_csv(tmp_path: Path, capsys) -> None:
    path = tmp_path / "paper.csv"
    path.write_text("# a paper\nvoltage_kv,apex_mm,apex_uncertainty_um,label\n0,7.84,20,paper\n3,8.99,20,paper\n")
    ref = read_reference(path)
    assert ref.kind == "apex" and ref.axis == "voltage"
    assert list(ref.x_si) == [0.0, 3000.0] and ref.y_m[1] == pytest.approx(8.99e-3)
    assert ref.yerr_m[0] == pytest.approx(2e-5)
    run_dir = recorded_run(tmp_path, [0.0] * 3, frames=False)
    assert main(["report", str(run_dir), "--reference", str(path)]) == 0
    assert "reference: 2 apex points" in capsys.readouterr().out


def test_a_frame_in_the_profiles_and_an_overlay_is_measured_once(tmp_path: Path, monkeypatch) -> None:
    import dea_bench.vision as vision

    run_dir = recorded_run(tmp_path, [0.0, 0.01, -0.01])
    calls = []
    measure = vision.measure_frame
    monkeypatch.setattr(vision, "measure_frame", lambda image, **kw: calls.append(kw) or measure(image, **kw))
    report = make_report(run_dir, profile_steps=3)
    assert {"profiles.png", "overlay_first.png", "overlay_last.png"} <= {p.name for p in report.plots}
    assert len(calls) == 3  # three frames: the first and the last step's overlays are the profiles' own


def test_report_profiles_0_draws_no_profiles_and_out_of_range_exits_2(tmp_path: Path, capsys) -> None:
    """Issue 25 item 6: `--profiles 0` is the CLI's `profile_steps=0` (docs/python.md)."""
    run_dir = recorded_run(tmp_path, [0.01, -0.02, 0.0])
    assert main(["report", str(run_dir), "--profiles", "0"]) == 0
    out = capsys.readouterr().out
    assert "max |error|" in out and "profiles.png" not in out
    assert not (run_dir / "profiles.png").exists() and (run_dir / "apex_vs_voltage.png").is_file()
    for bad in ("-1", "21"):
        assert main(["report", str(run_dir), "--profiles", bad]) == 2
        assert f"--profiles {bad} must be between 0 and 20" in capsys.readouterr().err


def test_a_reference_profile_and_bad_reference_files(tmp_path: Path) -> None:
    good = tmp_path / "profile.csv"
    good.write_text("r_mm,deflection_mm\n0,7.8\n8,5.9\n16,0\n")
    assert read_reference(good).kind == "profile"
    for text, words in [
        ("voltage_kv,radius_mm,apex_mm\n0,16,7\n", "exactly one of"),
        ("x,y\n1,2\n", "give voltage_kv,apex_mm"),
        ("voltage_kv,apex_mm\n0,abc\n", "line 2: apex_mm = 'abc' is not a number"),
        ("voltage_kv,apex_mm\n", "no points"),
    ]:
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=words):
            read_reference(bad)


def test_the_shipped_reference_reads_as_the_papers_two_points() -> None:
    path = Path(__file__).resolve().parents[2] / "references" / "koike-hayakawa-2021-fig7.csv"
    ref = read_reference(path)
    assert ref.axis == "voltage" and list(ref.y_m * 1e3) == pytest.approx([7.84, 8.99])


def test_the_measured_profile_comes_from_the_saved_frame(tmp_path: Path) -> None:
    from dea_bench.protocols.balloon.report import measured_profile

    run_dir = recorded_run(tmp_path, [0.0])
    row = {"frame": "frames/step-0000.png", "radius_m": str(RADIUS_M)}
    radius_m, deflection_m = measured_profile(run_dir, row)  # type: ignore[misc]
    truth_m = 6.8e-3 * (1 - (np.abs(radius_m) / RADIUS_M) ** 2)
    assert np.max(np.abs(deflection_m - truth_m)) < 3 * MPP  # a few pixels at most
    assert np.max(deflection_m) == pytest.approx(6.8e-3, abs=MPP)


def test_the_planned_steps_come_from_the_protocol_in_the_record(tmp_path: Path) -> None:
    from dea_bench.protocols.balloon.protocol import load_protocol

    path = Path(__file__).resolve().parents[2] / "protocols" / "default-sweep.toml"
    run_dir = recorded_run(tmp_path, [0.0] * 2, end=("aborted", "leak"), frames=False)
    info = json.loads((run_dir / "run.json").read_text())
    info["protocol"] = {"path": str(path), "content": path.read_text()}
    (run_dir / "run.json").write_text(json.dumps(info))
    planned = load_run(run_dir).planned_x()
    assert list(planned) == [s.voltage_v for s in load_protocol(path).steps()]
    assert load_run(recorded_run(tmp_path, [0.0] * 2, frames=False, name="no-text")).planned_x() is None


def test_an_overlay_says_its_step_voltage_and_time() -> None:
    from dea_bench.protocols.balloon.report import overlay_label

    assert (
        overlay_label({"step": "4", "voltage_set_v": "2000.0", "time_s": "39.21"}) == "step 4, 2.00 kV set, t = 39.2 s"
    )


def test_an_up_down_sweep_overlays_its_first_and_its_highest_state(tmp_path: Path) -> None:
    volts = [0.0, 1000.0, 2000.0, 3000.0, 2000.0, 1000.0, 0.0]
    report = make_report(recorded_run(tmp_path, [0.0] * 7, voltages_v=volts, frames=True), profile_steps=0)
    names = {p.name for p in report.plots}
    assert {"overlay_first.png", "overlay_peak.png"} <= names and "overlay_last.png" not in names


REPORT_PROBE = r"""
import json, sys
from dea_bench import cli
code = cli.main(["report", sys.argv[1]])
loaded = sorted(m for m in ("matplotlib.figure", "matplotlib.pyplot") if m in sys.modules)
sys.stderr.write("\nPROBE " + json.dumps({"code": code, "loaded": loaded}) + "\n")
"""


def test_the_report_draws_without_pyplot(tmp_path: Path) -> None:
    """Its figures are plain Figures on an Agg canvas: pyplot's import (~0.1 s) and its global
    figure registry are not a report's. Checked in a fresh interpreter's sys.modules."""
    run_dir = recorded_run(tmp_path, [0.01, -0.02, 0.015])
    done = subprocess.run(
        [sys.executable, "-c", REPORT_PROBE, str(run_dir)], capture_output=True, text=True, timeout=300
    )
    line = next(line for line in done.stderr.splitlines() if line.startswith("PROBE "))
    probe = json.loads(line.removeprefix("PROBE "))
    assert probe["code"] == 0 and (run_dir / "profiles.png").is_file()
    assert probe["loaded"] == ["matplotlib.figure"]  # drawn with matplotlib, not through pyplot


def _blank_border(path: Path, inches: float = 0.1) -> bool:
    """True when the image's outer `inches` are white all round: nothing drawn was cut off."""
    image = cv2.imread(str(path))
    edge = round(inches * DPI)
    border = np.concatenate(
        [image[:edge].ravel(), image[-edge:].ravel(), image[:, :edge].ravel(), image[:, -edge:].ravel()]
    )
    return bool(np.all(border == 255))


@pytest.mark.parametrize("label", ["a short legend", "a legend wider than the canvas's room " * 12])
def test_a_figure_is_saved_whole_and_as_the_tight_savefig_would(tmp_path: Path, label: str) -> None:
    """`save` draws once and crops: the PNG is the size savefig's bbox_inches="tight" gives, with
    its blank margin all round; a legend past the canvas's room is saved the tight way, whole."""
    fig, axes = new_figure()
    axes[0][0].plot([0.0, 1.0], [0.0, 1.0], label=label)
    axes[0][0].set(xlabel="x label", ylabel="y label", title="a title\n")
    legend_outside(axes[0][0])
    tight = tmp_path / "tight.png"
    fig.savefig(tight, dpi=DPI, bbox_inches="tight", pad_inches=PAD_IN)
    saved = save(fig, tmp_path / "saved.png")
    assert cv2.imread(str(saved)).shape == cv2.imread(str(tight)).shape
    assert _blank_border(saved)
