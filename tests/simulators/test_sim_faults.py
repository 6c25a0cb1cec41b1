"""Every fault kind of the simulated bench, from its trigger to what a client sees."""

from __future__ import annotations

import math
import socket
from types import SimpleNamespace

import numpy as np
import pytest
import pyvisa
import serial

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError
from dea_bench.core.fileio import load_model
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.config import FaultSpec, SimulationConfig
from dea_bench.simulators.faults import GARBLE_JUNK, garble
from sim_helpers import open_port

SMALL_CAMERA = SimpleNamespace(width=320, height=240)


def start(faults: list[dict], serial_mode: str = "socket", **sim_fields) -> SimulatedBench:
    sim = SimulationConfig(faults=[FaultSpec(**f) for f in faults], camera={"metres_per_pixel": 2e-4}, **sim_fields)
    return start_simulated_bench(
        SimpleNamespace(simulation=sim, camera=SMALL_CAMERA), VirtualClock(), serial_mode=serial_mode
    )


def pressurise(sim: SimulatedBench, steps: int = 600_000) -> None:
    plant = sim.plant
    plant.stage_home()
    plant.clock.sleep(plant.settings.sim.stage_travel_steps / plant.stage_speed_steps_per_s)
    plant.stage_move_abs(steps)
    plant.clock.sleep(steps / plant.stage_speed_steps_per_s + 1.0)


def open_visa(address: str, timeout_ms: int = 2000):
    rm = pyvisa.ResourceManager("@py")
    return rm.open_resource(address, read_termination="\n", write_termination="\n", timeout=timeout_ms)


def test_breakdown_at_voltage_spikes_collapses_and_ruptures() -> None:
    with start([{"kind": "breakdown", "at_voltage": "1.5kV"}]) as sim:
        plant = sim.plant
        pressurise(sim)
        plant.set_generator(4.0, True, math.inf)  # 2 kV asked for
        plant.clock.sleep(1500.0 / plant.settings.slew_rate_v_per_s + 0.01)
        limit_a = plant.settings.current_limit_a
        assert plant.hv_current_a > limit_a  # the discharge spike, over the limit
        assert sim.meter.read_input_v(sim.meter.wiring.current_channel) > sim.meter.wiring.volts_per_ua * limit_a / 1e-6
        assert plant.hv_output_v <= limit_a * 1e3  # collapsed into the burnt-through short
        plant.clock.sleep(2.0)
        assert plant.membrane_state == "ruptured" and plant.pressure_pa == 0.0
        assert plant.hv_output_v < 0.01 * 1500.0
        assert [spec.kind for _, spec in plant.faults.fired] == ["breakdown"]


def test_leak_after_s_lowers_the_pressure_at_its_rate() -> None:
    rate = 5.0
    with start([{"kind": "leak", "after_s": 2000.0, "leak_rate_pa_per_s": rate}]) as sim:
        plant = sim.plant
        pressurise(sim)
        before = plant.pressure_pa
        plant.clock.sleep(2000.0 - plant.time_s)
        assert plant.pressure_pa == pytest.approx(before)
        plant.clock.sleep(10.0)
        assert plant.pressure_pa == pytest.approx(before - rate * 10.0)
        plant.clock.sleep(before / rate)
        assert plant.pressure_pa == 0.0


def test_rupture_blows_out_then_no_dome() -> None:
    with start([{"kind": "rupture", "after_commands": 1, "instrument": "camera"}], apex_noise_m=0.0) as sim:
        pressurise(sim)
        plant, camera = sim.plant, sim.camera
        apex_m = plant.apex_m
        first = camera.grab()  # command 1: normal
        camera.grab()  # command 2: the fault fires, the membrane blows out
        assert plant.membrane_state == "snapped" and plant.apex_m > 2 * apex_m
        plant.clock.sleep(1.0)
        gone = camera.grab()
        assert plant.profile() is None and plant.apex_m == 0.0
        # The dome (dark) region above the rim has disappeared from the image.
        assert (gone.image < 100).sum() < (first.image < 100).sum()
        assert gone.index == first.index + 2


def test_timeout_after_commands_stops_answering() -> None:
    with start([{"kind": "timeout", "after_commands": 2, "instrument": "function_generator"}]) as sim:
        afg = open_visa(sim.addresses["function_generator"], timeout_ms=300)
        try:
            assert afg.query("*IDN?").startswith("TEKTRONIX")
            assert afg.query("*OPC?") == "1"
            with pytest.raises(pyvisa.errors.VisaIOError) as info:
                afg.query("*IDN?")
            assert info.value.error_code == pyvisa.constants.StatusCode.error_timeout
        finally:
            afg.close()


def test_timeout_after_s_hangs_the_meter_from_then_on() -> None:
    with start([{"kind": "timeout", "after_s": 5.0, "instrument": "meter"}]) as sim:
        meter = open_visa(sim.addresses["meter"], timeout_ms=300)
        try:
            assert meter.query("*IDN?").startswith("DEA-BENCH")
            sim.plant.clock.sleep(5.0)
            with pytest.raises(pyvisa.errors.VisaIOError):
                meter.query("*IDN?")
        finally:
            meter.close()


def test_garbled_replies_are_corrupted_then_recover() -> None:
    with start([{"kind": "garbled", "after_commands": 1, "instrument": "meter", "garbled_replies": 2}]) as sim:
        meter = open_visa(sim.addresses["meter"])
        try:
            good = meter.query("MEAS:VOLT:DC? (@101)")
            bad = [meter.query("MEAS:VOLT:DC? (@101)") for _ in range(2)]
            assert all(b.endswith(GARBLE_JUNK) for b in bad)
            for text in bad:
                with pytest.raises(ValueError):
                    float(text)
            float(meter.query("MEAS:VOLT:DC? (@101)"))  # clean again
            float(good)
        finally:
            meter.close()


def test_garble_keeps_printable_text() -> None:
    assert garble("+1.00000000E+00").isprintable()
    assert garble("@01 0 OK IDLE -- 0") != "@01 0 OK IDLE -- 0"


def test_camera_loss() -> None:
    with start([{"kind": "camera_loss", "after_commands": 2, "instrument": "camera"}]) as sim:
        sim.camera.grab()
        sim.camera.grab()
        with pytest.raises(InstrumentError, match="no frame"):
            sim.camera.grab()


@pytest.mark.parametrize("serial_mode", ["socket", "pty"])
def test_serial_disconnect_drops_the_line(serial_mode: str) -> None:
    faults = [{"kind": "serial_disconnect", "after_commands": 1, "instrument": "pressure_head"}]
    with start(faults, serial_mode=serial_mode) as sim:
        with open_port(sim.addresses["pressure_head"], 115200) as port:
            port.write(b"/1 get pos\n")
            assert port.read_until(b"\r\n").startswith(b"@01 0 OK")
            port.write(b"/1 get pos\n")
            with pytest.raises(serial.SerialException):
                data = port.read_until(b"\r\n")
                if not data:  # a pty that was hung up reads nothing: the next write fails
                    port.write(b"/1 get pos\n")
                    port.read(1)
        if serial_mode == "socket":  # a new session is refused (closed at once)
            host, port_number = sim.addresses["pressure_head"].removeprefix("socket://").split(":")
            with socket.create_connection((host, int(port_number)), timeout=1.0) as sock:
                assert sock.recv(10) == b""


def test_serial_disconnect_after_s_on_the_transducer() -> None:
    with start([{"kind": "serial_disconnect", "after_s": 1.0, "instrument": "transducer"}]) as sim:
        with open_port(sim.addresses["transducer"], 19200) as port:
            port.write(b"A\r")
            assert port.read_until(b"\r").startswith(b"A ")
            sim.plant.clock.sleep(1.0)
            port.write(b"A\r")
            with pytest.raises(serial.SerialException):
                port.read_until(b"\r")


@pytest.mark.parametrize(
    "fault, message",
    [
        ({"kind": "leak", "leak_rate_pa_per_s": 1.0}, "exactly one trigger"),
        ({"kind": "rupture", "after_s": 1.0, "at_voltage": "1kV"}, "exactly one trigger"),
        ({"kind": "timeout", "after_commands": 3}, "needs an instrument"),
        ({"kind": "garbled", "after_s": 1.0, "instrument": "camera"}, "not allowed"),
        ({"kind": "serial_disconnect", "after_s": 1.0, "instrument": "meter"}, "not allowed"),
        ({"kind": "leak", "after_s": 1.0}, "needs leak_rate_pa_per_s"),
        ({"kind": "breakdown", "at_voltage": "-1kV"}, "at_voltage"),
        ({"kind": "melt", "after_s": 1.0}, "melt"),
        ({"kind": "rupture", "after_s": 1.0, "when": "now"}, "when"),
    ],
)
def test_fault_table_errors_name_the_field_and_value(fault: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_model("bench.toml", SimulationConfig, data={"faults": [fault]})
    text = str(info.value)
    assert text.startswith("bench.toml: faults.0") and message in text


def test_fault_units_are_parsed() -> None:
    spec = FaultSpec(kind="breakdown", at_voltage="2.5kV", spike_current_a="5mA")
    assert (spec.at_voltage, spec.spike_current_a, spec.trigger) == (2500.0, 0.005, "at_voltage")
    assert np.isclose(FaultSpec(kind="timeout", after_s="2min", instrument="meter").after_s, 120.0)


def test_an_instrument_fault_can_trigger_at_a_voltage() -> None:
    with start([{"kind": "garbled", "at_voltage": "1kV", "instrument": "transducer"}]) as sim:
        plant = sim.plant
        assert sim.transducer.handle_line("A") is not None
        gate = plant.gate("transducer")
        assert gate.filter_reply("A +0.0000 kPa") == "A +0.0000 kPa"
        plant.set_generator(4.0, True, math.inf)
        plant.clock.sleep(1000.0 / plant.settings.slew_rate_v_per_s + 0.01)
        assert gate.filter_reply("A +0.0000 kPa") == garble("A +0.0000 kPa")
        assert gate.filter_reply("A +0.0000 kPa") == "A +0.0000 kPa"  # one reply only


def test_after_zero_commands_acts_on_the_first_and_spike_is_configurable() -> None:
    spike_a = 0.02
    faults = [{"kind": "breakdown", "after_commands": 0, "instrument": "meter", "spike_current_a": spike_a}]
    with start(faults) as sim:
        meter = open_visa(sim.addresses["meter"])
        try:
            volts = float(meter.query(f"MEAS:VOLT:DC? (@{sim.meter.wiring.current_channel})"))
        finally:
            meter.close()
        noise_v = 6 * sim.plant.settings.sim.monitor_noise_v
        assert volts == pytest.approx(sim.meter.wiring.volts_per_ua * spike_a / 1e-6, abs=noise_v)
