"""Cyclic runs on the built-in simulated bench (virtual clock): a wave and a hold measured and
counted, the record and the report, a breakdown mid-wave, a generator reset mid-test, and
the shipped protocols' pre-flight."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dea_bench import session
from dea_bench.bench.config import simulated_bench_config
from dea_bench.core.errors import ConfigError
from dea_bench.protocols.cyclic.protocol import load_cyclic
from dea_bench.protocols.lifetime import lifetime_table
from dea_bench.run.record import read_events, read_run, read_steps
from dea_bench.simulators.config import FaultSpec

pytestmark = pytest.mark.e2e  # whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).parents[3]
HEAD = """kind = "cyclic"
name = "{name}"
pressure = "1.37kPa"
{top}
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.80MPa"
"""
SQUARE = """
[[steps]]
waveform = "square"
high = "2kV"
frequency = "1Hz"
cycles = 3
frames_per_cycle = 4
"""
HOLD = """
[[steps]]
waveform = "dc"
level = "2kV"
duration = "6s"
frame_interval = "2s"
"""


def write(tmp_path: Path, name: str, steps: str, top: str = "") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(HEAD.format(name=name, top=top) + steps, encoding="utf-8")
    return path


def bench(*faults: FaultSpec, lifetime: dict | None = None):
    base = simulated_bench_config()
    assert base.simulation is not None
    update: dict = {"faults": list(faults)}
    if lifetime is not None:
        update["lifetime"] = base.simulation.__class__.model_validate({"lifetime": lifetime}).lifetime
    return base.model_copy(update={"simulation": base.simulation.model_copy(update=update)})


def run(path: Path, out: Path, config=None):
    outcome = session.execute_run(path, config or bench(), out)
    assert not isinstance(outcome, session.Refused), outcome
    return outcome


def test_a_square_and_a_hold_are_measured_counted_and_reported(tmp_path):
    outcome = run(write(tmp_path, "square-hold", SQUARE + HOLD), tmp_path / "run")
    assert outcome.status == "completed", outcome.result
    info, rows = read_run(outcome.run_dir), read_steps(outcome.run_dir)
    assert info["kind"] == "cyclic" and info["cycles"] == 3
    square = [r for r in rows if r["waveform"] == "square"]
    assert len(square) == 12
    assert sorted({round(float(r["phase"]), 9) for r in square}) == [0.125, 0.375, 0.625, 0.875]
    # every cycle's amplitude is measured, and within 10 % of the quasi-static prediction
    closing = [r for r in square if r["cycle_amplitude_m"]]
    assert len(closing) == 3
    for r in closing:
        assert float(r["cycle_amplitude_m"]) == pytest.approx(float(r["cycle_amplitude_predicted_m"]), rel=0.1)
    hold = [r for r in rows if r["waveform"] == "dc"]
    assert len(hold) == 4 and all(float(r["voltage_set_v"]) == 2000.0 for r in hold)
    # time at voltage: 3 cycles of a slewed square (0.32 s each within 5 % of 2 kV) and the 6 s hold
    assert info["time_at_voltage_s"] == pytest.approx(3 * 0.32 + 6.0, abs=0.01)
    assert float(rows[-1]["time_at_voltage_s"]) <= info["time_at_voltage_s"]
    summaries = info["step_summaries"]
    assert summaries[0]["cycles_measured"] == 3 and summaries[0]["amplitude_m"] > 0
    # the simulated membrane is quasi-static: its loop is the prediction's at the same phases,
    # within the area's uncertainty (few phases of noisy apexes: the area is mostly noise)
    s = summaries[0]
    assert s["hysteresis_excess_sigma_m_v"] > 0
    assert abs(s["hysteresis_excess_m_v"]) < 3.0 * s["hysteresis_excess_sigma_m_v"]
    assert summaries[1]["waveform"] == "dc" and summaries[1]["creep_m"] is not None
    kinds = [e["kind"] for e in read_events(outcome.run_dir)]
    assert kinds.index("wave_programmed") < kinds.index("wave_started") < kinds.index("wave_ended")
    from dea_bench.protocols.balloon.rundata import summarize_run

    assert summarize_run(outcome.run_dir).steps_recorded == 2  # `runs` counts steps, not frames
    report = session.make_report(outcome.run_dir)
    names = sorted(p.name for p in report.plots)
    assert names == ["apex_time.png", "cycles.png", "hysteresis.png", "monitor.png"]
    assert "3 cycles" in report.summary


@pytest.mark.parametrize("cycle_phase", [0.05, 0.3, 0.55])  # rising edge, top, falling edge
def test_a_breakdown_mid_wave_aborts_with_hv_off_and_keeps_the_evidence(tmp_path, cycle_phase):
    path = write(tmp_path, "square", SQUARE)
    first = run(path, tmp_path / "clean")
    start_s = next(e for e in read_events(first.run_dir) if e["kind"] == "wave_started")["start_s"]
    fault_s = start_s + 1.0 + cycle_phase  # in the second cycle
    outcome = run(path, tmp_path / "broken", bench(FaultSpec(kind="breakdown", after_s=fault_s)))
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.reason) == ("aborted", "breakdown")
    assert info["hv_off"]["verified"] and info["safe"]
    assert info["cycles"] == 1  # the second cycle never completed
    assert 0.32 <= info["time_at_voltage_s"] <= 0.32 + 0.5
    evidence = info["evidence_frames"]
    assert evidence and all((outcome.run_dir / name).exists() for name in evidence)
    trip = next(e for e in read_events(outcome.run_dir) if e["kind"] == "abort")
    assert trip["trip_time_s"] - fault_s <= 0.005 + 1e-9  # within one watchdog period
    table, problems = lifetime_table([outcome.run_dir])
    assert not problems and table[0].failed and table[0].cycles == 1


def test_a_generator_reset_mid_wave_is_named_and_never_reenergized(tmp_path):
    path = write(tmp_path, "square", SQUARE)
    outcome = run(path, tmp_path / "reset", bench(FaultSpec(kind="reset", after_s=32.0)))
    assert (outcome.status, outcome.reason) == ("aborted", "instrument_reset")
    info = read_run(outcome.run_dir)
    assert info["hv_off"]["verified"]
    kinds = [e["kind"] for e in read_events(outcome.run_dir)]
    assert "hv_enabled" not in kinds[kinds.index("abort") :]  # nothing switched it on again
    table, _ = lifetime_table([outcome.run_dir])
    assert not table[0].failed  # a reset is no breakdown: the specimen is censored


def test_the_shipped_cyclic_protocols_pass_the_pre_flight():
    for name in ("cyclic-1hz-square", "creep-hold", "lifetime-square"):
        check = session.check_protocol(ROOT / "protocols" / f"{name}.toml")
        assert not check.problems, (name, check.problems)
        assert any("water column resonance" in n or "a frame every" in n for n in check.notes)


def test_a_wave_at_the_water_columns_resonance_is_refused(tmp_path):
    steps = SQUARE.replace('high = "2kV"', 'high = "200V"').replace('"1Hz"', '"10Hz"')
    check = session.check_protocol(write(tmp_path, "resonant", steps))
    assert any("resonance f0 = " in p for p in check.problems), check.problems


def test_a_square_too_fast_for_the_amplifier_is_refused(tmp_path):
    check = session.check_protocol(write(tmp_path, "fast", SQUARE.replace('"1Hz"', '"4Hz"')))
    assert any("the square's edge takes 200.0 ms" in p for p in check.problems), check.problems


@pytest.mark.parametrize(
    "steps, expected",
    [
        (SQUARE.replace("square", "sawtooth"), "steps.0.waveform"),
        (SQUARE.replace('frequency = "1Hz"\n', ""), "needs high"),
        (SQUARE.replace("cycles = 3", 'cycles = 3\nduration = "3s"'), "exactly one of cycles"),
        (SQUARE.replace("cycles = 3", "cycles = 2000000"), "steps.0.cycles"),
        (SQUARE.replace('high = "2kV"', 'high = "2kV"\nlow = "2.5kV"'), "must be above low"),
        (SQUARE.replace('"1Hz"', '"1kV"'), "steps.0.frequency"),
        (HOLD.replace('duration = "6s"\n', ""), "needs level"),
    ],
)
def test_bad_steps_are_refused_naming_the_file_and_field(tmp_path, steps, expected):
    path = write(tmp_path, "bad", steps)
    with pytest.raises(ConfigError) as caught:
        load_cyclic(path)
    text = str(caught.value)
    assert "bad.toml" in text and expected in text, text


def test_the_run_record_says_how_phases_were_sampled(tmp_path):
    outcome = run(write(tmp_path, "square", SQUARE), tmp_path / "run")
    planned = next(e for e in read_events(outcome.run_dir) if e["kind"] == "frames_planned")
    assert planned["sampling"].startswith("timed grabs: 4 phases")
    assert json.loads((outcome.run_dir / "run.json").read_text())["prediction"].startswith("quasi-static")


def test_a_pause_turns_hv_off_waits_and_resumes_the_cycles_left(tmp_path):
    from dea_bench.core.clock import VirtualClock

    clock, pause = VirtualClock(), __import__("threading").Event()
    marks: dict = {}

    def operator(t_s: float) -> None:  # pauses in the wave's second cycle, resumes 20 s later
        start_s = marks.setdefault("start_s", None)
        if start_s is None or "resumed" in marks:
            return
        if "paused" not in marks and t_s >= start_s + 1.3:
            marks["paused"] = t_s
            pause.set()
        elif "paused" in marks and t_s >= marks["paused"] + 20.0:
            marks["resumed"] = t_s
            pause.clear()

    def on_step(row: dict) -> None:
        marks["start_s"] = marks.get("start_s") or float(row["time_s"]) - 0.125

    clock.every(0.01, operator)
    outcome = session.execute_run(
        write(tmp_path, "square", SQUARE), bench(), tmp_path / "run", clock=clock, pause_event=pause, on_step=on_step
    )
    assert outcome.status == "completed", outcome.result
    info, events = read_run(outcome.run_dir), read_events(outcome.run_dir)
    kinds = [e["kind"] for e in events]
    paused = kinds.index("paused")
    assert kinds[paused - 1] == "hv_off" and events[paused - 1]["verified"]  # HV off and verified first
    assert kinds.index("resumed") > paused and kinds.count("wave_started") == 2
    assert info["cycles"] == 3  # 1 done before the pause, 2 in the burst after it
    assert info["time_at_voltage_s"] < 3 * 0.32 + 0.5  # the 20 s pause is not at voltage
    assert len(info["pauses"]) == 1 and info["pauses"][0]["resumed_s"] - info["pauses"][0]["paused_s"] >= 19.9
