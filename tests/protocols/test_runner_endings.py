"""Every way a run can end, on the real simulated bench (drivers -> pyvisa/pyserial -> simulators).

Each test asserts that at the end the simulated generator drives nothing (output off,
level 0, so the amplifier's input is 0 V), that the true HV output is 0 V once the
amplifier has slewed down, and that the record is complete and says why the run ended.
"""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import pytest

from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.model import Membrane
from dea_bench.protocols.balloon.loop import install_sigterm_handler, run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.simulators.plant import true_state
from dea_bench.vision import measure_frames

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

PROTOCOL = """
name = "endings"
model = "neo-hookean"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "0.5kV", "1kV", "1.5kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""

# A small frame (640 x 480 at 100 um/px still holds the 32 mm pipe) keeps the tests fast;
# the meter's short timeout keeps the timeout test's three tries short in wall time.
BENCH = """
description = "endings test bench"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
timeout_s = 0.2
[transducer]
[camera]
width = 640
height = 480
[simulation]
seed = 3
{simulation}
[simulation.camera]
metres_per_pixel = "100um"
{faults}
"""


def fault(kind: str, extra: str = "") -> str:
    return f'[[simulation.faults]]\nkind = "{kind}"\nat_voltage = "0.9kV"\n{extra}\n'


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


class Run:
    """One run on a freshly opened simulated bench, with its record folder."""

    def __init__(
        self,
        tmp_path: Path,
        api: ModelApi,
        *,
        faults: str = "",
        simulation: str = "",
        protocol_extra: str = "",
        specimen_extra: str = "",
        header: str = "",
    ) -> None:
        protocol = header + PROTOCOL.replace('modulus = "0.8MPa"\n', f'modulus = "0.8MPa"\n{specimen_extra}', 1)
        (tmp_path / "p.toml").write_text(protocol + protocol_extra)
        (tmp_path / "bench.toml").write_text(BENCH.format(simulation=simulation, faults=faults))
        self.protocol = load_protocol(tmp_path / "p.toml")
        self.clock = VirtualClock()
        self.bench = open_bench(
            load_bench(tmp_path / "bench.toml"), self.clock, self.protocol.membrane(self.protocol.cases()[0].radius_m)
        )
        self.plant = self.bench.plant
        self.api = api
        self.run_dir = tmp_path / "run"
        self.recorder = Recorder(
            self.run_dir,
            protocol_path=tmp_path / "p.toml",
            protocol_text=self.protocol.text,
            bench_path=tmp_path / "bench.toml",
            bench_text=BENCH,
            columns=COLUMNS,
        )
        self.stop = threading.Event()

    def go(self, measure: Any = None) -> Any:
        try:
            self.result = run_protocol(
                self.protocol, self.bench, self.recorder, self.clock, self.stop, api=self.api, measure=measure
            )
        finally:
            self.assert_hv_off()
            self.bench.close()
        return self.result

    def when_hv_above(self, volts: float, action: Any) -> None:
        """Call `action()` once, the first time the true HV output exceeds `volts`."""
        fired = []

        def listener(t_from: float, t_to: float) -> None:
            if not fired and self.plant.hv_output_v > volts:
                fired.append(t_to)
                action()

        self.clock.add_listener(listener)

    def assert_hv_off(self) -> None:
        assert not self.plant.hv_output_enabled
        assert self.plant.amplifier_input_v == 0.0
        self.clock.sleep(1.0)  # the amplifier slews its output down (1e4 V/s): well within 1 s
        assert self.plant.hv_output_v == pytest.approx(0.0, abs=1e-6)

    def assert_record(self, status: str, reason: str) -> dict[str, Any]:
        info = read_run(self.run_dir)
        assert (info["status"], info["reason"]) == (status, reason), info.get("detail")
        assert (self.result.status, self.result.reason) == (status, reason)
        assert info["end_time"] and info["detail"]
        rows = read_steps(self.run_dir)
        assert len(rows) == info["steps_recorded"] >= info["steps_completed"] == self.result.steps_completed
        events = read_events(self.run_dir)
        assert events[-1]["kind"] in ("run_end", "make_safe_failed")
        assert any(e["kind"] == "run_end" and e["reason"] == reason for e in events) or reason == "make_safe_failed"
        assert info["bench"]["path"].endswith("bench.toml")
        assert info["calibration"]["amplifier"]["gain_v_per_v"] > 0
        if status != "completed":
            assert (self.run_dir / "frames" / "abort.png").exists()
        return info


def test_completed(tmp_path: Path, api: ModelApi) -> None:
    run = Run(tmp_path, api)
    result = run.go()
    assert result.exit_code == 0
    info = run.assert_record("completed", "completed")
    rows = read_steps(run.run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 500.0, 1000.0, 1500.0]
    membrane = run.protocol.membrane(0.016)
    for row in rows:
        assert row["vision_quality"] == "ok"
        assert abs(float(row["voltage_monitor_v"]) - float(row["voltage_set_v"])) < 5.0
        assert abs(float(row["pressure_measured_pa"]) - 1370.0) < 20.0
        # The measured apex is the simulated membrane's truth, whatever model that is (water-filled).
        pressure_pa, voltage_v = float(row["pressure_measured_pa"]), float(row["voltage_set_v"])
        truth_mm = true_state(membrane, pressure_pa, voltage_v, water_column=True).apex_m * 1e3
        assert float(row["apex_measured_m"]) * 1e3 == pytest.approx(truth_mm, abs=0.05)
        expected_rel = truth_mm / (float(row["apex_predicted_m"]) * 1e3) - 1.0
        assert float(row["error_rel"]) == pytest.approx(expected_rel, abs=0.01)
    assert info["calibration"]["metres_per_pixel"] == pytest.approx(100e-6, rel=0.02)


@pytest.mark.parametrize(
    "faults, reason",
    [
        (fault("breakdown"), "breakdown"),
        (fault("rupture"), "rupture"),
        (fault("leak", "leak_rate_pa_per_s = 400.0"), "leak"),
        (fault("camera_loss"), "camera_loss"),
    ],
)
def test_a_fault_aborts(tmp_path: Path, api: ModelApi, faults: str, reason: str) -> None:
    run = Run(tmp_path, api, faults=faults)
    assert run.go().exit_code == 3
    run.assert_record("aborted", reason)
    assert [t for t, spec in run.plant.faults.fired]  # the fault did fire
    rows = read_steps(run.run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 500.0]  # the steps before it are kept


def test_deviation_aborts(tmp_path: Path, api: ModelApi) -> None:
    # The true membrane is 40 % softer than the protocol's; abort at half the error that makes.
    specimen = Membrane(0.016, 100e-6, 0.8e6)
    soft = Membrane(0.016, 100e-6, 0.6 * 0.8e6)
    truth_m = true_state(soft, 1370.0, 0.0, water_column=True).apex_m  # the bench's pipe is water-filled
    predicted_m = float(api.predict(specimen, 1370.0, 0.0, model="neo-hookean", water_column=True).apex_deflection_m)
    error_rel = truth_m / predicted_m - 1.0
    assert error_rel > 0.05  # the softer membrane does deflect more
    run = Run(
        tmp_path,
        api,
        simulation="modulus_factor = 0.6",
        protocol_extra=f'[tolerances]\nabort_rel = {error_rel / 2}\nabort_abs = "0.1mm"\n',
    )
    assert run.go().exit_code == 3
    run.assert_record("aborted", "deviation")
    (row,) = read_steps(run.run_dir)
    assert row["step_status"] == "abort:deviation"
    assert float(row["error_rel"]) == pytest.approx(error_rel, abs=0.01)


@pytest.mark.parametrize("sig, reason", [(signal.SIGINT, "interrupted"), (signal.SIGTERM, "sigterm")])
def test_a_signal_aborts(tmp_path: Path, api: ModelApi, sig: int, reason: str) -> None:
    run = Run(tmp_path, api)
    undo = install_sigterm_handler(run.stop)
    try:
        run.when_hv_above(900.0, lambda: os.kill(os.getpid(), sig))
        assert run.go().exit_code == 3
    finally:
        undo()
    run.assert_record("aborted", reason)


def test_an_exception_inside_a_step_fails_with_its_traceback(tmp_path: Path, api: ModelApi) -> None:
    calls = []

    def measure(images: list, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("injected: vision crashed")
        return measure_frames(images, **kwargs)

    run = Run(tmp_path, api)
    assert run.go(measure).exit_code == 1
    run.assert_record("failed", "exception")
    (event,) = [e for e in read_events(run.run_dir) if e["kind"] == "exception"]
    assert "injected: vision crashed" in event["traceback"]


def test_a_make_safe_that_raises_does_not_stop_the_others(tmp_path: Path, api: ModelApi) -> None:
    run = Run(tmp_path, api)
    calls = []

    def broken_make_safe() -> None:
        calls.append("generator")
        raise OSError("injected: generator make_safe failed")

    def counted_stage_stop(original: Any = run.bench.pressure_head.make_safe) -> None:
        calls.append("pressure head")
        original()

    run.bench.generator.make_safe = broken_make_safe  # type: ignore[method-assign]
    run.bench.pressure_head.make_safe = counted_stage_stop  # type: ignore[method-assign]
    result = run.go()
    assert (result.safe, result.exit_code) == (False, 1)
    assert calls == ["generator", "pressure head"]  # the stage was still stopped after the failure
    info = run.assert_record("failed", "make_safe_failed")
    assert "injected" in info["make_safe_failures"][0] and "completed" in info["detail"]
