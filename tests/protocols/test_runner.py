"""The runner against in-test fakes: a fake plant behind fake instruments, a fake model.

The fakes implement the interfaces of docs/INTERFACES.md (amplifier, pressure head,
transducer, camera, Bench.make_safe; predict and the stability limits) and obey one
fake plant, so every safety path can be driven deterministically and fast.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError, InstrumentTimeout
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.safety.hv_off import HvOffResult, remove_hv

# ---- a fake model: apex grows with p^(1/3) and with V^2; snap-through at FAKE_VC_V ----
FAKE_VC_V = 5000.0
FAKE_PLIM_PA = 5000.0


def fake_apex_m(radius_m: float, pressure_pa: Any, voltage_v: Any) -> Any:
    return (
        radius_m * 0.5 * (np.asarray(pressure_pa) / 1370.0) ** (1 / 3) * (1 + 0.02 * (np.asarray(voltage_v) / 1e3) ** 2)
    )


def fake_predict(membrane: Any, pressure_pa: Any, voltage_v: Any = 0.0, *, model: str | None = None, **_: Any) -> Any:
    p, v = np.broadcast_arrays(np.asarray(pressure_pa, float), np.asarray(voltage_v, float))
    status = np.where(v < FAKE_VC_V, "ok", "beyond_snap_through")
    return SimpleNamespace(
        model=model or "fake",
        apex_deflection_m=fake_apex_m(membrane.radius_m, p, v),
        status=status,
        field_true_v_per_m=v / membrane.thickness_m * 1.2,
        pole_thickness_strain=np.full(v.shape, 0.2),
        snap_through_voltage_v=None,
        limit_pressure_pa=None,
    )


FAKE_API = ModelApi(fake_predict, lambda m, p: FAKE_VC_V, lambda m, v: FAKE_PLIM_PA)


# ---- a fake plant and instruments ----------------------------------------------------
@dataclass
class Plant:
    clock: VirtualClock
    radius_m: float = 0.016
    hv_v: float = 0.0  # true output
    enabled: bool = False
    pressure_pa: float = 0.0
    apex_factor: float = 1.0
    breakdown_at_v: float | None = None
    collapse_at_v: float | None = None
    rupture_at_v: float | None = None
    leak_after_s: float | None = None
    ruptured: bool = False
    broken: bool = False

    def output_v(self) -> float:
        return self.hv_v if self.enabled else 0.0

    def apex_m(self) -> float | None:
        if self.ruptured:
            return None
        return float(fake_apex_m(self.radius_m, self.pressure(), self.output_v())) * self.apex_factor

    def pressure(self) -> float:
        if self.leak_after_s is not None and self.clock.now() > self.leak_after_s:
            return self.pressure_pa - 50.0 * (self.clock.now() - self.leak_after_s)
        return self.pressure_pa


class Amplifier:
    off_path = "generator"

    def output_reads_off(self) -> bool:
        return not self.generator.output_enabled()

    def __init__(self, plant: Plant, log: list) -> None:
        self.plant, self.log = plant, log
        self.setpoint_v = 0.0
        self.timeouts_left = 0  # the next n monitor reads time out
        self.raise_on_set: BaseException | None = None

    @property
    def enabled(self) -> bool:
        return self.plant.enabled

    def set_voltage_v(self, v: float) -> None:
        assert 0.0 <= v <= 3000.0
        if self.raise_on_set is not None and v > 500.0:
            raise self.raise_on_set
        self.log.append(("set", self.plant.clock.now(), v))
        self.setpoint_v = v
        self.plant.hv_v = v
        for name in ("breakdown_at_v", "collapse_at_v", "rupture_at_v"):
            threshold = getattr(self.plant, name)
            if threshold is not None and v >= threshold:
                if name == "rupture_at_v":
                    self.plant.ruptured = True
                else:
                    self.plant.broken = name

    def enable(self) -> None:
        self.log.append(("enable", self.plant.clock.now(), None))
        self.plant.enabled = True

    def disable(self) -> None:
        self.plant.enabled = False

    def measured_voltage_v(self) -> float:
        self._maybe_timeout()
        return 20.0 if self.plant.broken == "collapse_at_v" else self.plant.output_v()

    def measured_current_a(self) -> float:
        self._maybe_timeout()
        return 1e-3 if self.plant.broken == "breakdown_at_v" else 1e-8

    def measured_monitors(self) -> tuple[float, float]:
        return self.measured_voltage_v(), self.measured_current_a()

    def _maybe_timeout(self) -> None:
        if self.timeouts_left:
            self.timeouts_left -= 1
            raise InstrumentTimeout("meter did not answer 'MEASure:VOLTage:DC? (@102)'")

    def make_safe(self) -> None:
        self.log.append(("make_safe", self.plant.clock.now(), None))
        self.plant.enabled = False
        self.plant.hv_v = 0.0
        self.setpoint_v = 0.0


class PressureHead:
    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.safe_calls = 0
        self.sets: list[tuple[float, bool, float]] = []

    def set_pressure_pa(self, p: float, clock: VirtualClock) -> None:
        self.sets.append((p, self.plant.enabled, self.plant.hv_v))
        clock.sleep(1.0)
        self.plant.pressure_pa = p

    def check(self) -> None:
        pass

    def make_safe(self) -> None:
        self.safe_calls += 1


class Transducer:
    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def read_pressure_pa(self) -> float:
        return self.plant.pressure()


class Camera:
    """Frames carry the plant's apex; `measure` below reads it back from the frame."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.grabs = 0
        self.lost_after: int | None = None
        self.truth: dict[int, float | None] = {}
        self.safe_calls = 0

    def grab(self) -> Any:
        self.grabs += 1
        if self.lost_after is not None and self.grabs > self.lost_after:
            raise InstrumentError("camera: no frame (device lost)")
        image = np.zeros((8, 8), np.uint8)
        self.truth[id(image)] = self.plant.apex_m()
        return SimpleNamespace(image=image, timestamp_s=self.plant.clock.now(), index=self.grabs)

    def measure(self, images: list[np.ndarray], *, pipe_radius_m: float) -> Any:
        apexes = [self.truth[id(im)] for im in images]
        if any(a is None for a in apexes):
            return SimpleNamespace(
                apex_deflection_m=None, apex_uncertainty_m=None, quality="no_dome", metres_per_pixel=None
            )
        return SimpleNamespace(
            apex_deflection_m=float(np.median(apexes)), apex_uncertainty_m=5e-6, quality="ok", metres_per_pixel=5e-5
        )

    def make_safe(self) -> None:
        self.safe_calls += 1


class FakeBench:
    def __init__(self, clock: VirtualClock, *, transducer: bool = True) -> None:
        self.plant = Plant(clock)
        self.log: list = []
        self.amplifier = Amplifier(self.plant, self.log)
        self.generator = SimpleNamespace(make_safe=lambda: None, output_enabled=lambda: self.plant.enabled)
        self.amplifier.generator = self.generator
        self.last_hv_off: HvOffResult | None = None
        self.pressure_head = PressureHead(self.plant)
        self.transducer = Transducer(self.plant) if transducer else None
        self.camera = Camera(self.plant)
        self.config = SimpleNamespace(
            amplifier=SimpleNamespace(max_output_v=3000.0, slew_rate_v_per_s=2000.0, current_limit_a=None)
        )
        self.fail_make_safe: set[str] = set()

    def remove_hv(self) -> HvOffResult:
        self.last_hv_off = remove_hv(self.amplifier, None, self.plant.clock, threshold_v=30.0, timeout_s=2.0)
        return self.last_hv_off

    def make_safe(self) -> list[Exception]:
        failures = []
        self.remove_hv()
        for name in ("amplifier", "generator", "pressure_head", "camera"):
            try:
                if name in self.fail_make_safe:
                    raise InstrumentError(f"{name}: make_safe failed (injected)")
                getattr(self, name).make_safe()
            except Exception as exc:
                failures.append(exc)
        return failures


PROTOCOL = """
name = "fake"
pressure = "1.37kPa"
frames_per_step = 3
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
start = "0kV"
stop = "2kV"
step = "0.5kV"
sweep = "up-down"
dwell = "1s"
ramp_rate = "500V/s"
ramp_step = "100V"
"""


@pytest.fixture
def setup(tmp_path: Path):  # type: ignore[no-untyped-def]
    def make(extra: str = "", *, transducer: bool = True) -> tuple[Any, FakeBench, Recorder, VirtualClock]:
        path = tmp_path / "p.toml"
        path.write_text(PROTOCOL + extra)
        protocol = load_protocol(path)
        clock = VirtualClock()
        bench = FakeBench(clock, transducer=transducer)
        recorder = Recorder(
            tmp_path / "run",
            protocol_path=path,
            protocol_text=protocol.text,
            bench_path=None,
            bench_text=None,
            columns=COLUMNS,
        )
        return protocol, bench, recorder, clock

    return make


def run(
    protocol: Any, bench: FakeBench, recorder: Recorder, clock: VirtualClock, stop: threading.Event | None = None
) -> Any:
    return run_protocol(
        protocol, bench, recorder, clock, stop or threading.Event(), api=FAKE_API, measure=bench.camera.measure
    )


def assert_safe(bench: FakeBench) -> None:
    assert bench.plant.hv_v == 0.0 and not bench.plant.enabled
    assert bench.pressure_head.safe_calls >= 1 and bench.camera.safe_calls >= 1


def test_completed_run_records_every_step_and_ramps_within_limits(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason, result.exit_code, result.safe) == ("completed", "completed", 0, True)
    assert_safe(bench)
    rows = read_steps(recorder.run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [s.voltage_v for s in protocol.steps()]
    assert all(r["step_status"] == "ok" for r in rows)
    for row, step in zip(rows, protocol.steps()):
        predicted_mm = float(fake_apex_m(step.radius_m, step.pressure_pa, step.voltage_v)) * 1e3
        assert float(row["apex_predicted_m"]) * 1e3 == pytest.approx(predicted_mm)
        assert float(row["apex_measured_m"]) * 1e3 == pytest.approx(predicted_mm, rel=1e-3)
        assert (Path(recorder.run_dir) / row["frame"]).exists()
    sets = [(t, v) for kind, t, v in bench.log if kind == "set"]
    previous_t, previous_v = 0.0, 0.0
    for t, v in sets:  # no step larger than ramp_step, no rate above ramp_rate
        assert abs(v - previous_v) <= 100.0 + 1e-9
        if t > previous_t:
            assert abs(v - previous_v) / (t - previous_t) <= 500.0 * (1 + 1e-9)
        previous_t, previous_v = t, v
    # The normal end is a ramp down (the last points descend in ramp steps), then make_safe.
    assert sets[-1][1] == 0.0
    assert bench.log[-1][0] == "make_safe"
    info = read_run(recorder.run_dir)
    assert info["status"] == "completed" and info["safe"] is True and info["steps_completed"] == len(rows)
    assert info["bench"]["path"] == "built-in simulated bench"
    assert info["calibration"]["metres_per_pixel"] == 5e-5
    kinds = [e["kind"] for e in read_events(recorder.run_dir)]
    assert "completed" in kinds and kinds[-1] == "run_end"


def _hv_at_abort(bench: FakeBench) -> float:
    """The setpoint just before the first make_safe: an abort does not ramp down."""
    last_set = 0.0
    for kind, _, value in bench.log:
        if kind == "make_safe":
            return last_set
        if kind == "set":
            last_set = value
    raise AssertionError("make_safe never called")


@pytest.mark.parametrize(
    "fault, reason",
    [
        ("breakdown_at_v", "breakdown"),  # current spike
        ("collapse_at_v", "breakdown"),  # voltage monitor collapses
        ("rupture_at_v", "rupture"),
    ],
)
def test_a_fault_at_1kv_aborts_with_hv_off_at_once(setup, fault: str, reason: str) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    setattr(bench.plant, fault, 1000.0)
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason, result.exit_code) == ("aborted", reason, 3)
    assert_safe(bench)
    assert _hv_at_abort(bench) >= 1000.0  # HV went to zero from the fault, not by a ramp
    info = read_run(recorder.run_dir)
    assert (info["status"], info["reason"]) == ("aborted", reason)
    assert info["detail"]
    assert (Path(recorder.run_dir) / "frames" / "abort.png").exists()
    events = read_events(recorder.run_dir)
    assert any(e["kind"] == "abort" and e["reason"] == reason for e in events)
    assert all(
        float(r["voltage_set_v"]) < 1000.0 or r["step_status"].startswith("abort") for r in read_steps(recorder.run_dir)
    )


def test_leak_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.plant.leak_after_s = 6.0
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason) == ("aborted", "leak")
    assert_safe(bench)
    assert "below the setpoint" in read_run(recorder.run_dir)["detail"]


def test_deviation_warns_then_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup(
        '[tolerances]\nwarn_rel = 0.05\nwarn_abs = "0.1mm"\nabort_rel = 0.5\nabort_abs = "2mm"\n'
    )
    bench.plant.apex_factor = 1.1  # 10 % high: warn, not abort
    result = run(protocol, bench, recorder, clock)
    assert result.status == "completed"
    rows = read_steps(recorder.run_dir)
    assert all(r["step_status"] == "warn:deviation" for r in rows)
    assert float(rows[0]["error_rel"]) == pytest.approx(0.1)
    assert sum(e["kind"] == "step_warning" for e in read_events(recorder.run_dir)) == len(rows)

    protocol, bench, recorder, clock = setup('[tolerances]\nabort_rel = 0.2\nabort_abs = "1mm"\n')
    bench.plant.apex_factor = 1.5
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason) == ("aborted", "deviation")
    rows = read_steps(recorder.run_dir)
    assert len(rows) == 1 and rows[0]["step_status"] == "abort:deviation"  # the step is recorded
    assert_safe(bench)


def test_a_transient_timeout_is_retried_and_a_persistent_one_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.amplifier.timeouts_left = 2  # retries = 2 by default: the third try answers
    assert run(protocol, bench, recorder, clock).status == "completed"
    assert sum(e["kind"] == "instrument_retry" for e in read_events(recorder.run_dir)) == 2

    protocol, bench, recorder, clock = setup()
    bench.amplifier.timeouts_left = 3
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason) == ("aborted", "timeout")
    assert "failed 3 times" in result.detail
    assert_safe(bench)


def test_camera_loss_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.camera.lost_after = 7
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason) == ("aborted", "camera_loss")
    assert len(read_steps(recorder.run_dir)) == 2  # 3 frames per step: steps 0 and 1 done
    assert_safe(bench)


def test_stop_event_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    stop = threading.Event()
    clock.add_listener(lambda t0, t1: stop.set() if t1 > 5.0 else None)
    result = run(protocol, bench, recorder, clock, stop)
    assert (result.status, result.reason) == ("aborted", "stop_requested")
    assert_safe(bench)


def test_keyboard_interrupt_aborts(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.amplifier.raise_on_set = KeyboardInterrupt()
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason, result.exit_code) == ("aborted", "interrupted", 3)
    assert_safe(bench)
    assert read_run(recorder.run_dir)["reason"] == "interrupted"


def test_an_exception_in_a_step_fails_with_its_traceback(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.amplifier.raise_on_set = ZeroDivisionError("injected bug")
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason, result.exit_code) == ("failed", "exception", 1)
    assert_safe(bench)
    events = read_events(recorder.run_dir)
    (error,) = [e for e in events if e["kind"] == "exception"]
    assert (
        error["error"] == "ZeroDivisionError"
        and "Traceback" in error["traceback"]
        and "set_voltage_v" in error["traceback"]
    )


def test_a_make_safe_that_raises_does_not_stop_the_others(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.fail_make_safe = {"generator"}
    result = run(protocol, bench, recorder, clock)
    assert (result.status, result.reason, result.safe, result.exit_code) == ("failed", "make_safe_failed", False, 1)
    assert_safe(bench)  # amplifier, pressure head and camera still made safe
    info = read_run(recorder.run_dir)
    assert info["safe"] is False and "generator" in info["make_safe_failures"][0]
    assert "completed" in info["detail"]  # how the run itself ended is kept


def test_a_refused_preflight_touches_nothing(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup()
    bench.config.amplifier.max_output_v = 1500.0
    with pytest.raises(ConfigError, match="max output 1.5 kV"):
        run(protocol, bench, recorder, clock)
    assert bench.log == [] and bench.plant.pressure_pa == 0.0
    assert not (recorder.run_dir / "run.json").exists()


def test_without_transducer_or_monitors_the_run_relies_on_the_camera(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup(transducer=False)
    bench.amplifier.measured_voltage_v = lambda: None  # type: ignore[method-assign]
    bench.amplifier.measured_current_a = lambda: None  # type: ignore[method-assign]
    result = run(protocol, bench, recorder, clock)
    assert result.status == "completed"
    row = read_steps(recorder.run_dir)[0]
    assert row["voltage_monitor_v"] == "" and row["current_a"] == "" and row["pressure_measured_pa"] == ""


def test_cases_with_another_radius_change_the_pipe_with_hv_off(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup('[[cases]]\nradius = "9mm"\n[[cases]]\nradius = "16mm"\n')
    with pytest.raises(ConfigError, match="2 pipe radii"):
        run(protocol, bench, recorder, clock)  # no way to change the pipe: refused before anything
    assert bench.log == []
    seen = []

    def change(membrane: Any) -> None:
        seen.append((membrane.radius_m, bench.plant.enabled, bench.amplifier.setpoint_v))
        bench.plant.radius_m = membrane.radius_m

    bench.plant.radius_m = 0.009
    result = run_protocol(
        protocol,
        bench,
        recorder,
        clock,
        threading.Event(),
        api=FAKE_API,
        measure=bench.camera.measure,
        change_specimen=change,
    )
    assert result.status == "completed"
    assert seen == [(0.016, False, 0.0)]  # at 0 V with the output off
    rows = read_steps(recorder.run_dir)
    assert [float(r["radius_m"]) for r in rows] == pytest.approx([0.009] * 9 + [0.016] * 9)
    assert all(r["step_status"] == "ok" for r in rows)


def test_each_pressure_is_set_at_0v_with_the_output_off(setup) -> None:  # type: ignore[no-untyped-def]
    protocol, bench, recorder, clock = setup('[[cases]]\npressure = "1.17kPa"\n[[cases]]\npressure = "1.37kPa"\n')
    assert run(protocol, bench, recorder, clock).status == "completed"
    assert bench.pressure_head.sets == [(1170.0, False, 0.0), (1370.0, False, 0.0)]
    rows = read_steps(recorder.run_dir)
    assert [float(r["pressure_set_pa"]) for r in rows] == [1170.0] * 9 + [1370.0] * 9
    assert all(r["step_status"] == "ok" for r in rows)
