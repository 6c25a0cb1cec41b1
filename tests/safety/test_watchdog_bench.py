"""The watchdog on the simulated bench (drivers -> pyvisa -> simulators), through `run_protocol`.

A breakdown is placed in each phase of a step (the ramp, the dwell, the camera's frames)
from the timeline of the same run without the fault (the virtual clock makes both runs
identical up to the fault), and the fault-to-output-off latency is read from the plant's
own log: the time the fault fired and the time the generator's output went off.
"""

from __future__ import annotations

import csv
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from dea_bench import cli
from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.model import Membrane
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.simulators.config import SimulationConfig
from dea_bench.simulators.plant import Plant, PlantSettings

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

PROTOCOL = """
name = "watchdog"
pressure = "1.37kPa"
frames_per_step = 2
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0.5kV", "1kV", "1.5kV"]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""
RAMP_S, DWELL_S, FRAMES, FRAME_S = 0.5, 1.0, 2, 0.1  # step 0.5 -> 1 kV at 1 kV/s; frame interval below

BENCH = """
{amplifier}
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
timeout_s = "0.2s"
[transducer]
[camera]
width = 640
height = 480
[simulation]
seed = 7
[simulation.camera]
metres_per_pixel = "100um"
frame_interval_s = "0.1s"
{faults}
"""
PERIOD_S = 1 / 200  # the default watchdog rate


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


def run(tmp_path: Path, api: ModelApi, faults: str = "", amplifier: str = "") -> tuple[Any, Plant, Path]:
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "bench.toml").write_text(BENCH.format(faults=faults, amplifier=amplifier))
    protocol = load_protocol(tmp_path / "p.toml")
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    run_dir = tmp_path / "run"
    recorder = Recorder(
        run_dir,
        protocol_path=tmp_path / "p.toml",
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), api=api)
        clock.sleep(0.5)  # the output discharges; the plant's log shows what happened
    finally:
        bench.close()
    return result, bench.plant, run_dir


@pytest.fixture(scope="module")
def completed(tmp_path_factory: pytest.TempPathFactory, api: ModelApi) -> tuple[Any, Plant, Path]:
    return run(tmp_path_factory.mktemp("completed"), api)


def generator_off_after(plant: Plant, t_s: float) -> float:
    return min(t for t, text in plant.events if text == "generator output off" and t >= t_s)


def test_a_completed_run_keeps_every_watchdog_sample_in_monitor_csv(completed: tuple[Any, Plant, Path]) -> None:
    result, _, run_dir = completed
    assert result.status == "completed"
    with open(run_dir / "monitor.csv", newline="") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == ["time_s", "voltage_set_v", "voltage_monitor_v", "current_a"]
        rows = [{k: float(v) for k, v in row.items()} for row in reader]
    times = [r["time_s"] for r in rows]
    gaps = [b - a for a, b in zip(times, times[1:])]
    # On the virtual clock a sample every period, exactly, while HV can be on.
    assert max(gaps) == pytest.approx(PERIOD_S, abs=1e-9) and min(gaps) == pytest.approx(PERIOD_S, abs=1e-9)
    setpoints = {r["voltage_set_v"] for r in rows}
    assert setpoints <= {0.0, 250.0, 500.0, 750.0, 1000.0, 1250.0, 1500.0} and 1500.0 in setpoints
    # Where the setpoint has held for 50 ms (the amplifier slews 250 V in 25 ms), the monitor reads it.
    held = [
        r
        for r in rows
        if all(
            abs(o["voltage_set_v"] - r["voltage_set_v"]) < 1e-9
            for o in rows
            if r["time_s"] - 0.05 <= o["time_s"] <= r["time_s"]
        )
    ]
    assert len(held) > 100
    assert all(abs(r["voltage_monitor_v"] - r["voltage_set_v"]) < 5.0 for r in held)
    assert all(abs(r["current_a"]) < 1e-6 for r in held)
    info = read_run(run_dir)["watchdog"]
    assert info["samples"] == len(rows) and info["achieved_rate_hz"] == pytest.approx(200.0)
    assert info["trip"] is None and info["missed"] == 0


def test_the_timeline_is_ramp_dwell_frames(completed: tuple[Any, Plant, Path]) -> None:
    rows = read_steps(completed[2])
    t0, t1 = float(rows[0]["time_s"]), float(rows[1]["time_s"])
    assert t1 - t0 == pytest.approx(RAMP_S + DWELL_S + FRAMES * FRAME_S, abs=1e-9)


@pytest.mark.parametrize(
    "phase, offset_s",
    [
        ("ramp", 0.2371),  # from the end of step 0, half-way up to 1 kV
        ("dwell", RAMP_S + 0.5371),
        ("measurement", RAMP_S + DWELL_S + FRAME_S + 0.0371),  # during the second frame's grab
    ],
    ids=["ramp", "dwell", "measurement"],
)
def test_a_breakdown_in_each_phase_is_switched_off_within_one_watchdog_period(
    tmp_path: Path, api: ModelApi, completed: tuple[Any, Plant, Path], phase: str, offset_s: float
) -> None:
    t0 = float(read_steps(completed[2])[0]["time_s"])
    fault_after_s = t0 + offset_s
    faults = f'[[simulation.faults]]\nkind = "breakdown"\nafter_s = "{fault_after_s!r}s"\n'
    result, plant, run_dir = run(tmp_path, api, faults)
    assert (result.status, result.reason) == ("aborted", "breakdown")
    ((fired_s, _),) = plant.faults.fired
    assert fired_s == pytest.approx(fault_after_s, abs=1e-9)
    latency_s = generator_off_after(plant, fired_s) - fired_s
    assert 0.0 <= latency_s <= PERIOD_S + 1e-9, (phase, latency_s)
    abort = next(e for e in read_events(run_dir) if e["kind"] == "abort")
    assert abort["reason"] == "breakdown" and abort["source"] == "watchdog" and abort["watchdog_output_off"]
    assert abort["trip_time_s"] == pytest.approx(fired_s + latency_s, abs=1e-9)
    assert [float(r["voltage_set_v"]) for r in read_steps(run_dir)] == [500.0]  # step 1 never recorded
    trace = list(csv.DictReader(open(run_dir / "monitor.csv", newline="")))
    at_trip = [r for r in trace if float(r["time_s"]) == pytest.approx(abort["trip_time_s"], abs=1e-9)]
    assert at_trip and float(at_trip[0]["current_a"]) > 800e-6  # the breakdown's current is on record
    assert float(trace[-1]["voltage_monitor_v"]) < 30.0  # and the HV falling to zero after it


def test_a_meter_that_stops_answering_is_a_lost_watchdog_that_switched_hv_off(tmp_path: Path, api: ModelApi) -> None:
    faults = '[[simulation.faults]]\nkind = "timeout"\ninstrument = "meter"\nat_voltage = "0.9kV"\n'
    result, plant, run_dir = run(tmp_path, api, faults)
    abort = next(e for e in read_events(run_dir) if e["kind"] == "abort")
    assert abort["reason"] == "watchdog_lost" and "timed out" in abort["detail"]
    assert abort["watchdog_output_off"]  # its own generator session switched the output off
    ((fired_s, _),) = plant.faults.fired
    assert generator_off_after(plant, fired_s) - fired_s <= PERIOD_S + 1e-9
    # Nothing can read the monitor now, so the record cannot say HV off: it says so.
    assert (result.reason, read_run(run_dir)["hv_off"]["verified"]) == ("hv_off_unverified", False)
    assert not plant.hv_output_enabled and plant.hv_output_v < 1.0


def test_the_amplifiers_own_over_current_trip_removes_hv_without_software() -> None:
    membrane = Membrane(0.016, 100e-6, 0.8e6)
    for mode, expect_off in (("trip", True), ("limit", False)):
        clock = VirtualClock()
        # The [simulation] override, as a bench file's amplifier_overcurrent sets it.
        config = SimpleNamespace(simulation=SimulationConfig(amplifier_overcurrent=mode))
        plant = Plant(PlantSettings.from_bench(config, membrane), clock)
        assert plant.settings.overcurrent == mode
        plant.set_generator(2.0, True, float("inf"))  # 1 kV at gain 500
        clock.sleep(0.5)
        assert plant.hv_output_v == pytest.approx(1000.0)
        plant.breakdown()
        clock.sleep(0.01)  # no software acts: the generator still drives the amplifier
        assert plant.hv_output_enabled
        assert plant.amplifier_tripped is expect_off
        limited_v = plant.settings.current_limit_a * 1e3  # the burnt-through membrane, 1 kOhm
        assert plant.hv_output_v == pytest.approx(0.0 if expect_off else limited_v)


def test_an_over_current_trip_is_reset_by_switching_the_output_off() -> None:
    membrane = Membrane(0.016, 100e-6, 0.8e6)
    clock = VirtualClock()
    plant = Plant(PlantSettings(membrane=membrane, overcurrent="trip"), clock)
    plant.set_generator(2.0, True, float("inf"))
    clock.sleep(0.5)
    plant.breakdown()
    clock.sleep(0.01)
    assert plant.amplifier_tripped and plant.hv_output_v == 0.0
    plant.set_generator(2.0, True, float("inf"))  # the level again, output still on: still tripped
    clock.sleep(0.01)
    assert plant.amplifier_tripped
    plant.set_generator(0.0, False, float("inf"))
    assert not plant.amplifier_tripped
    assert any("over-current trip at" in text for _, text in plant.events)


def test_an_over_current_trip_on_the_bench_is_a_breakdown_for_the_run(tmp_path: Path, api: ModelApi) -> None:
    faults = '[[simulation.faults]]\nkind = "breakdown"\nat_voltage = "0.9kV"\n'
    result, plant, run_dir = run(tmp_path, api, faults, amplifier='[amplifier]\novercurrent = "trip"')
    assert (result.status, result.reason) == ("aborted", "breakdown")
    assert any("over-current trip at" in text for _, text in plant.events)
    ((fired_s, _),) = plant.faults.fired
    assert generator_off_after(plant, fired_s) - fired_s <= PERIOD_S + 1e-9
    abort = next(e for e in read_events(run_dir) if e["kind"] == "abort")
    assert abort["source"] == "watchdog"


# ---- check and run refuse what the watchdog cannot do ---------------------------------------------
NO_CURRENT_MONITOR = """
{allow}
[amplifier.voltage_monitor]
[meter]
[simulation]
"""


@pytest.mark.parametrize("command", ["check", "run"])
def test_a_bench_without_a_current_monitor_is_refused_unless_allowed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    protocol = Path(__file__).parents[2] / "protocols" / "default-sweep.toml"
    bench = tmp_path / "bench.toml"
    bench.write_text(NO_CURRENT_MONITOR.format(allow=""))
    args = [command, str(protocol), "--bench", str(bench)] + (
        ["--out", str(tmp_path / "run")] if command == "run" else []
    )
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert "the watchdog cannot detect a breakdown" in err and "allow_no_current_monitor = true" in err
    assert not (tmp_path / "run").exists()  # nothing opened, nothing energized
    if command == "check":
        bench.write_text(NO_CURRENT_MONITOR.format(allow="allow_no_current_monitor = true"))
        assert cli.main(args) == 0
        assert "allowed by allow_no_current_monitor = true" in capsys.readouterr().out


REALTIME = """
watchdog_rate_hz = 10000
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[simulation]
realtime = true
"""


def test_a_watchdog_rate_the_meter_cannot_sustain_is_refused_with_the_measured_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 10 kHz is a round trip of 100 us through pyvisa to a Python simulator: out of reach.
    protocol = Path(__file__).parents[2] / "protocols" / "default-sweep.toml"
    bench = tmp_path / "bench.toml"
    bench.write_text(REALTIME)
    assert cli.main(["check", str(protocol), "--bench", str(bench)]) == 2
    err = capsys.readouterr().err
    assert "watchdog_rate_hz = 10000 Hz: the watchdog's meter session sustains only" in err
    measured_hz = float(err.split("sustains only ")[1].split(" Hz")[0])
    assert 0 < measured_hz < 10000
    # run refuses it too, after opening the bench and before anything is energized
    assert cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "run")]) == 2
    assert "sustains only" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_rate_check_measures_the_sessions_it_is_given(monkeypatch: pytest.MonkeyPatch) -> None:
    from dea_bench.safety import watchdog_check

    wall = {"t": 0.0}
    monkeypatch.setattr(watchdog_check.time, "perf_counter", lambda: wall["t"])

    class Slow:
        timeout_s = 1.0

        def read(self) -> tuple[float, float]:
            wall["t"] += 0.004  # 4 ms a sample: 250 Hz
            return 0.0, 0.0

        def close(self) -> None:
            pass

    measurement = watchdog_check.measure_rate(Slow(), samples=10)  # type: ignore[arg-type]
    assert measurement.achievable_hz == pytest.approx(250.0)
    assert watchdog_check.rate_problems(200.0, measurement) == []
    (problem,) = watchdog_check.rate_problems(300.0, measurement)
    assert "sustains only 250 Hz" in problem


def test_a_remount_between_cases_gives_the_watchdog_the_reopened_bench(tmp_path: Path) -> None:
    # A simulated bench is reopened for another pipe: the watchdog's sessions on the old
    # bench are closed first (the bench's own sessions stay open), new ones opened at the
    # next enable.
    protocol = tmp_path / "two-pipes.toml"
    protocol.write_text(
        PROTOCOL.replace('steps = ["0.5kV", "1kV", "1.5kV"]', 'steps = ["0.5kV"]')
        + '[[cases]]\nradius = "12mm"\n[[cases]]\nradius = "16mm"\n'
    )
    bench = tmp_path / "bench.toml"
    bench.write_text(BENCH.format(faults="", amplifier=""))
    assert cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "run")]) == 0
    info = read_run(tmp_path / "run")
    assert info["status"] == "completed" and info["hv_off"]["verified"]
    assert info["watchdog"]["runs"] == 2 and info["watchdog"]["trip"] is None
    kinds = [e["kind"] for e in read_events(tmp_path / "run")]
    assert kinds.count("hv_enabled") == 2 and "change_specimen" in kinds


def test_a_bench_without_monitors_runs_without_a_watchdog_and_says_so(tmp_path: Path) -> None:
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.replace('steps = ["0.5kV", "1kV", "1.5kV"]', 'steps = ["0.5kV"]'))
    bench = tmp_path / "bench.toml"
    body = BENCH.format(faults="", amplifier="").replace(
        "[amplifier.voltage_monitor]\n[amplifier.current_monitor]\n", ""
    )
    bench.write_text("allow_no_current_monitor = true\n" + body.replace('[meter]\ntimeout_s = "0.2s"\n', ""))
    assert cli.main(["run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "run")]) == 0
    absent = [e for e in read_events(tmp_path / "run") if e["kind"] == "watchdog_absent"]
    assert len(absent) == 1 and "no meter or monitor" in absent[0]["detail"]
    assert "absent" in read_run(tmp_path / "run")["watchdog"]
    assert not (tmp_path / "run" / "monitor.csv").exists()


def test_while_the_watchdog_samples_the_step_loops_polls_take_its_sample_not_a_scan(
    tmp_path: Path, api: ModelApi, monkeypatch: pytest.MonkeyPatch
) -> None:
    # one scan of the meter per 5 ms is the watchdog's; a poll must not add its own
    from dea_bench.drivers.hv_amplifier import HVAmplifier
    from dea_bench.safety.guard import BenchGuard

    polls, scans = [], []
    poll, scan = BenchGuard.poll, HVAmplifier.measured_monitors
    monkeypatch.setattr(BenchGuard, "poll", lambda self, **kw: polls.append(1) or poll(self, **kw))
    monkeypatch.setattr(HVAmplifier, "measured_monitors", lambda self: scans.append(1) or scan(self))
    result, _, run_dir = run(tmp_path, api)
    assert result.status == "completed"
    assert len(polls) >= 10  # ramps and dwells poll as before ...
    assert len(scans) <= 2  # ... but scan only before the watchdog's first sample (and at the HV-off check)
    rows = read_steps(run_dir)
    assert all(float(r["voltage_monitor_v"]) > 0.0 for r in rows)  # the readings are still recorded


def test_the_polls_read_the_pressure_once_per_poll_interval_and_afresh_for_a_steps_record(
    tmp_path: Path, api: ModelApi, monkeypatch: pytest.MonkeyPatch
) -> None:

    # A ramp polls before each increment (here every 0.25 s), a dwell every poll_interval
    # (0.5 s): the pressure moves slowly and is read at most once per poll_interval, except
    # for the step's own record, read (twice) when its frames are measured.
    from dea_bench.drivers.pressure_head import PressureTransducer
    from dea_bench.safety.guard import BenchGuard

    polls: list[bool] = []
    reads: list[tuple[float, bool]] = []  # (bench time, in a fresh poll) of each read in a poll
    poll, read = BenchGuard.poll, PressureTransducer.read_pressure_pa

    def counted_poll(self: BenchGuard, fresh_pressure: bool = False) -> Any:
        polls.append(fresh_pressure)
        try:
            return poll(self, fresh_pressure=fresh_pressure)
        finally:
            polls.pop()

    def counted_read(self: PressureTransducer) -> float:
        if polls:
            reads.append((guard_clock[0].now(), polls[-1]))
        return read(self)

    guard_clock: list[Any] = []
    start = BenchGuard.__init__

    def init(self: BenchGuard, *args: Any, **kwargs: Any) -> None:
        start(self, *args, **kwargs)
        guard_clock.append(self.clock)

    monkeypatch.setattr(BenchGuard, "__init__", init)
    monkeypatch.setattr(BenchGuard, "poll", counted_poll)
    monkeypatch.setattr(PressureTransducer, "read_pressure_pa", counted_read)
    result, _, run_dir = run(tmp_path, api)
    assert result.status == "completed"
    plain = [t for t, fresh in reads if not fresh]
    assert len(plain) >= 4 and min(b - a for a, b in zip(plain, plain[1:])) >= 0.5 * (1 - 1e-9)
    # Two fresh reads a step, back to back: the record's, and a second whose difference from it
    # is the transducer's own noise (the apex's uncertainty budget, docs/runs.md).
    fresh_times = [t for t, fresh in reads if fresh]
    assert len(fresh_times) == 2 * len(read_steps(run_dir)) == 6
    assert fresh_times[0::2] == fresh_times[1::2]
