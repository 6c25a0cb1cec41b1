"""The simulated AFG3022C and DAQ through pyvisa (@py, TCPIP SOCKET) and raw sockets."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest
import pyvisa

from dea_bench.clock import VirtualClock
from dea_bench.simulators.afg import ChannelState
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench


@pytest.fixture()
def sim() -> Iterator[SimulatedBench]:
    bench = start_simulated_bench(None, VirtualClock())
    yield bench
    bench.stop()


@pytest.fixture()
def afg(sim: SimulatedBench) -> Iterator[pyvisa.resources.MessageBasedResource]:
    rm = pyvisa.ResourceManager("@py")
    resource = rm.open_resource(
        sim.addresses["function_generator"], read_termination="\n", write_termination="\n", timeout=2000
    )
    yield resource
    resource.close()
    rm.close()


def error(afg: pyvisa.resources.MessageBasedResource) -> int:
    return int(afg.query("SYSTem:ERRor?").split(",")[0])


def test_identity_matches_the_afg3000_format(afg) -> None:
    maker, model, serial, version = afg.query("*IDN?").split(",")
    assert (maker, model) == ("TEKTRONIX", "AFG3022C")
    assert version.startswith("SCPI:99.0 FV:")


def test_driver_commands_and_reply_formats(afg) -> None:
    assert afg.query("OUTPut1:IMPedance?") == "5.0E+1"
    afg.write("OUTPut1:IMPedance INFinity")
    assert float(afg.query("OUTPut1:IMPedance?")) == 9.9e37
    afg.write("SOURce1:FUNCtion:SHAPe DC")
    assert afg.query("SOURce1:FUNCtion:SHAPe?") == "DC"
    afg.write("SOURce1:VOLTage:LIMit:HIGH 6;:SOURce1:VOLTage:LIMit:LOW 0")
    assert float(afg.query("SOURce1:VOLTage:LIMit:HIGH?")) == 6.0
    assert float(afg.query("SOURce1:VOLTage:LIMit:LOW?")) == 0.0
    afg.write("SOURce1:VOLTage:LEVel:IMMediate:OFFSet 5.5")
    assert float(afg.query("SOURce1:VOLTage:LEVel:IMMediate:OFFSet?")) == 5.5
    afg.write("OUTPut1:STATe ON")
    assert afg.query("OUTPut1:STATe?") == "1"
    assert afg.query("SYSTem:ERRor?") == '0,"No error"'


@pytest.mark.parametrize("load, refused_v, accepted_v", [("50", 5.01, 5.0), ("INFinity", 10.01, 10.0)])
def test_offset_range_depends_on_the_load_setting(afg, load: str, refused_v: float, accepted_v: float) -> None:
    afg.write(f"OUTP1:IMP {load}")
    afg.write("SOUR1:VOLT:LIM:HIGH MAX")
    afg.write("SOUR1:VOLT:OFFS 1")
    afg.write(f"SOUR1:VOLT:OFFS {refused_v}")
    assert error(afg) == -222
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == 1.0  # unchanged
    afg.write(f"SOUR1:VOLT:OFFS {-refused_v}")
    assert error(afg) == -222
    afg.write(f"SOUR1:VOLT:OFFS {accepted_v}")
    assert error(afg) == 0
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == accepted_v


def test_offset_outside_the_hardware_limits_is_refused(afg) -> None:
    afg.write("SOURce1:VOLTage:LIMit:HIGH 2")
    afg.write("SOURce1:VOLTage:LIMit:LOW -1")
    afg.write("SOURce1:VOLTage:LEVel:IMMediate:OFFSet 2.5")
    assert error(afg) == -222
    afg.write("SOURce1:VOLTage:LEVel:IMMediate:OFFSet -1.5")
    assert error(afg) == -222
    afg.write("SOURce1:VOLTage:LIMit:LOW 3")  # LOW above HIGH
    assert error(afg) == -222
    assert float(afg.query("SOURce1:VOLTage:LEVel:IMMediate:OFFSet?")) == 0.0


@pytest.mark.parametrize(
    "message, code",
    [
        ("SOUR1:VOLT:OFFS NaN", -224),
        ("SOUR3:VOLT:OFFS 1", -114),
        ("SOUR1:FUNC:SHAP TRIANGLE", -224),
        ("OUTP1:STAT MAYBE", -224),
        ("OUTP1:IMP 0.5", -222),
        ("OUTP1:IMP", -109),
        ("SOUR1:VOLT:AMPLITUDEX 1", -113),
    ],
)
def test_refusals(afg, message: str, code: int) -> None:
    afg.write(message)
    assert error(afg) == code


def test_rst_restores_50_ohm_output_off_level_zero(afg, sim: SimulatedBench) -> None:
    afg.query("OUTP1:IMP INF;:SOUR1:FUNC DC;:SOUR1:VOLT:OFFS 2;:OUTP1 ON;*OPC?")
    assert sim.plant.amplifier_input_v == 2.0
    afg.write("*RST")
    assert afg.query("*OPC?") == "1"
    default = ChannelState()
    assert float(afg.query("OUTP1:IMP?")) == default.load_ohm
    assert afg.query("OUTP1:STAT?") == "0"
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == 0.0
    assert sim.plant.amplifier_input_v == 0.0


@pytest.mark.parametrize("load, factor", [("50", 2.0), ("INFinity", 1.0), ("1000", 1050.0 / 1000.0)])
def test_the_load_setting_trap_reaches_the_plant(afg, sim: SimulatedBench, load: str, factor: float) -> None:
    """The amplifier input is high-Z: a 50 ohm setting doubles the level that reaches it."""
    level_v = 1.5
    afg.query(f"OUTP1:IMP {load};:SOUR1:FUNC DC;:SOUR1:VOLT:OFFS {level_v};*OPC?")
    assert sim.plant.amplifier_input_v == 0.0  # output still off
    afg.query("OUTP1:STAT ON;*OPC?")  # *OPC? waits until the write is done
    assert sim.plant.amplifier_input_v == pytest.approx(level_v * factor)


def test_a_raw_socket_client_gets_the_same_bytes(sim: SimulatedBench) -> None:
    port = int(sim.addresses["function_generator"].split("::")[2])
    with socket.create_connection(("127.0.0.1", port), timeout=2) as sock:
        sock.sendall(b"outp1:imp inf;:outp1:imp?;*OPC?\n")
        data = b""
        while not data.endswith(b"\n"):
            data += sock.recv(4096)
    assert data == b"9.9E+37;1\n"


def test_daq_reads_the_monitors_through_pyvisa(sim: SimulatedBench, afg) -> None:
    gain = sim.plant.settings.gain_v_per_v
    afg.query("OUTP1:IMP INF;:SOUR1:FUNC DC;:SOUR1:VOLT:OFFS 2;:OUTP1 ON;*OPC?")
    sim.plant.clock.sleep(10.0)  # ramp done
    rm = pyvisa.ResourceManager("@py")
    meter = rm.open_resource(sim.addresses["meter"], read_termination="\n", write_termination="\n", timeout=2000)
    try:
        assert meter.query("*IDN?").startswith("DEA-BENCH,SIMDAQ,")
        wiring = sim.meter.wiring
        volts = float(meter.query(f"MEASure:VOLTage:DC? (@{wiring.voltage_channel})"))
        noise = 6 * sim.plant.settings.sim.monitor_noise_v
        assert volts == pytest.approx(wiring.volts_per_kv * 2.0 * gain / 1e3, abs=noise)
        both = meter.query(f"MEAS:VOLT? (@{wiring.voltage_channel},{wiring.current_channel})").split(",")
        leak_ua = 2.0 * gain / sim.plant.settings.leakage_resistance_ohm / 1e-6
        assert float(both[1]) == pytest.approx(wiring.volts_per_ua * leak_ua, abs=noise)
        meter.write("MEAS:VOLT:DC? (@999)")
        meter.write("MEAS:VOLT:DC?")
        assert [int(meter.query("SYST:ERR?").split(",")[0]) for _ in range(2)] == [-222, -109]
    finally:
        meter.close()  # not rm.close(): it would close the afg fixture's session too
