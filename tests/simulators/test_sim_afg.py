"""The simulated AFG3022C through pyvisa (@py, TCPIP SOCKET) and raw sockets, checked against
the AFG3000 series reference manual: the default setup, ranges, unit conversions, coupling,
the status system, and what the plant sees."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator
from types import SimpleNamespace

import pytest
import pyvisa

from dea_bench.core.clock import VirtualClock
from dea_bench.simulators.afg import ChannelState
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.config import SimulationConfig

Resource = pyvisa.resources.MessageBasedResource


@pytest.fixture()
def sim() -> Iterator[SimulatedBench]:
    bench = start_simulated_bench(None, VirtualClock())
    yield bench
    bench.stop()


def open_afg(address: str) -> tuple[pyvisa.ResourceManager, Resource]:
    rm = pyvisa.ResourceManager("@py")
    resource = rm.open_resource(address, read_termination="\n", write_termination="\n", timeout=2000)
    return rm, resource


@pytest.fixture()
def afg(sim: SimulatedBench) -> Iterator[Resource]:
    rm, resource = open_afg(sim.addresses["function_generator"])
    yield resource
    resource.close()
    rm.close()


def error(afg: Resource) -> int:
    return int(afg.query("SYSTem:ERRor?").split(",")[0])


def errors(afg: Resource) -> list[int]:
    codes = []
    while (code := error(afg)) != 0:
        codes.append(code)
    return codes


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


# The manual's default setup (what *RST restores), query -> reply, on either channel.
DEFAULTS = [
    ("SOUR{n}:FUNC?", "SIN"),
    ("SOUR{n}:FREQ?", 1e6),
    ("SOUR{n}:VOLT?", 1.0),
    ("SOUR{n}:VOLT:OFFS?", 0.0),
    ("SOUR{n}:VOLT:HIGH?", 0.5),
    ("SOUR{n}:VOLT:LOW?", -0.5),
    ("SOUR{n}:VOLT:UNIT?", "VPP"),
    ("SOUR{n}:VOLT:LIM:HIGH?", 5.0),
    ("SOUR{n}:VOLT:LIM:LOW?", -5.0),
    ("SOUR{n}:PHAS?", 0.0),
    ("SOUR{n}:FUNC:RAMP:SYMM?", "100.0"),
    ("SOUR{n}:PULS:DCYC?", "50.0"),
    ("SOUR{n}:PULS:WIDT?", 500e-9),
    ("SOUR{n}:PULS:PER?", 1e-6),
    ("SOUR{n}:PULS:TRAN?", 18e-9),
    ("SOUR{n}:PULS:TRAN:TRA?", 18e-9),
    ("SOUR{n}:PULS:DEL?", 0.0),
    ("SOUR{n}:BURS?", "0"),
    ("SOUR{n}:BURS:MODE?", "TRIG"),
    ("SOUR{n}:BURS:NCYC?", 5.0),
    ("SOUR{n}:BURS:TDEL?", 0.0),
    ("SOUR{n}:AM?", "0"),
    ("SOUR{n}:FREQ:MODE?", "CW"),
    ("OUTP{n}?", "0"),
    ("OUTP{n}:IMP?", 50.0),
    ("OUTP{n}:POL?", "NORM"),
    ("TRIG:SOUR?", "TIM"),
    ("TRIG:TIM?", 1e-3),
    ("TRIG:SLOP?", "POS"),
    ("OUTP:TRIG:MODE?", "TRIG"),
]


def check_reply(reply: str, expected: str | float) -> None:
    if isinstance(expected, str):
        assert reply == expected
    else:
        assert float(reply) == pytest.approx(expected, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("channel", [1, 2])
def test_rst_restores_the_default_setup_on_both_channels(afg, channel: int) -> None:
    afg.write(f"SOUR{channel}:FUNC SQU;FREQ 2kHz;:OUTP{channel}:IMP INF;:OUTP{channel} ON;:TRIG:SOUR EXT")
    afg.write(f"SOUR{channel}:PULS:DCYC 20;:SOUR{channel}:BURS ON;:OUTP{channel}:POL INV")
    afg.write("*RST")
    for query, expected in DEFAULTS:
        check_reply(afg.query(query.format(n=channel)), expected)
    assert errors(afg) == []


def test_every_query_answers_in_long_and_short_form(afg) -> None:
    """Each query form the simulator knows gets exactly one reply, and nothing is queued."""
    long_forms = [
        "SOURce2:FUNCtion:SHAPe?",
        "SOURce2:FREQuency:FIXed?",
        "SOURce2:FREQuency:CW?",
        "SOURce2:VOLTage:LEVel:IMMediate:AMPLitude?",
        "SOURce2:VOLTage:LEVel:IMMediate:OFFSet?",
        "SOURce2:VOLTage:LEVel:IMMediate:HIGH?",
        "SOURce2:VOLTage:LEVel:IMMediate:LOW?",
        "SOURce2:PULSe:TRANsition:LEADing?",
        "SOURce2:PULSe:HOLD?",
        "SOURce2:PHASe:ADJust?",
        "SOURce2:BURSt:STATe?",
        "TRIGger:SEQuence:SOURce?",
        "OUTPut2:STATe?",
        "SYSTem:VERSion?",
        "SYSTem:ERRor:NEXT?",
        "*STB?",
        "*ESR?",
        "*ESE?",
        "*SRE?",
        "*OPT?",
        "*TST?",
        "*OPC?",
        "*IDN?",
    ]
    for query in long_forms:
        assert afg.query(query) != "", query
    assert errors(afg) == []


def test_an_unknown_header_queues_113_and_a_query_gets_no_reply(afg) -> None:
    afg.timeout = 300  # bounded: the instrument never answers an unknown query
    afg.write("SOUR1:VOLT:AMPLITUDEX?")
    with pytest.raises(pyvisa.errors.VisaIOError):
        afg.read()
    afg.timeout = 2000
    afg.write("SOUR1:BOGUS 1")
    assert errors(afg) == [-113, -113]
    assert afg.query("*OPC?") == "1"  # nothing stale was left behind


@pytest.mark.parametrize(
    "shape, top_hz",
    [("SIN", 25e6), ("SQU", 12.5e6), ("PULS", 12.5e6), ("RAMP", 250e3), ("GAUS", 250e3), ("USER1", 12.5e6)],
)
def test_frequency_range_per_shape(afg, shape: str, top_hz: float) -> None:
    afg.write(f"SOUR1:FUNC {shape}")
    afg.write(f"SOUR1:FREQ {top_hz * 1.001:.9g}")
    assert errors(afg) == [-222]
    afg.write(f"SOUR1:FREQ {top_hz:.9g}")
    assert errors(afg) == []
    assert float(afg.query("SOUR1:FREQ?")) == top_hz
    assert float(afg.query("SOUR1:FREQ? MAX")) == top_hz


def test_a_frequency_beyond_the_new_shape_is_clamped_into_its_range(afg) -> None:
    afg.write("SOUR1:FUNC SIN;FREQ 1MHz")
    afg.write("SOUR1:FUNC RAMP")
    assert float(afg.query("SOUR1:FREQ?")) == 250e3


@pytest.mark.parametrize("load, top_vpp, bottom_vpp", [("50", 10.0, 0.01), ("INF", 20.0, 0.02), ("150", 15.0, 0.015)])
def test_amplitude_range_follows_the_load_setting(afg, load: str, top_vpp: float, bottom_vpp: float) -> None:
    # The source swings 20 Vpp open circuit behind 50 ohm: R / (R + 50) of it across R.
    afg.write(f"OUTP1:IMP {load}")
    afg.write(f"SOUR1:VOLT:LIM:HIGH MAX;LOW MIN;:SOUR1:VOLT {top_vpp}")
    assert errors(afg) == []
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(top_vpp)
    afg.write(f"SOUR1:VOLT {top_vpp * 1.01}")
    afg.write(f"SOUR1:VOLT {bottom_vpp * 0.99}")
    assert errors(afg) == [-222, -222]
    afg.write("SOUR1:VOLT MIN")
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(bottom_vpp)


def test_offset_and_amplitude_share_the_peak(afg) -> None:
    """Into 50 ohm the output stays within +-5 V: |offset| + amplitude / 2 <= 5 V."""
    afg.write("SOUR1:FUNC SIN;:SOUR1:VOLT 4")
    afg.write("SOUR1:VOLT:OFFS 3")
    assert errors(afg) == []
    afg.write("SOUR1:VOLT:OFFS 3.01")
    afg.write("SOUR1:VOLT 4.1")
    assert errors(afg) == [-222, -222]
    assert float(afg.query("SOUR1:VOLT:HIGH?")) == pytest.approx(5.0)
    assert float(afg.query("SOUR1:VOLT:LOW?")) == pytest.approx(1.0)


def test_high_and_low_set_amplitude_and_offset(afg) -> None:
    afg.write("SOUR2:VOLT:HIGH 2;LOW -1")
    assert errors(afg) == []
    assert float(afg.query("SOUR2:VOLT?")) == pytest.approx(3.0)
    assert float(afg.query("SOUR2:VOLT:OFFS?")) == pytest.approx(0.5)
    assert float(afg.query("SOUR1:VOLT?")) == 1.0  # the other channel is untouched


@pytest.mark.parametrize("shape, divisor", [("SIN", 2 * math.sqrt(2)), ("SQU", 2.0), ("RAMP", 2 * math.sqrt(3))])
def test_vrms_and_dbm_from_the_crest_factor_and_the_load(afg, shape: str, divisor: float) -> None:
    afg.write(f"SOUR1:FUNC {shape};:SOUR1:VOLT 2")
    afg.write("SOUR1:VOLT:UNIT VRMS")
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(2.0 / divisor)
    afg.write("SOUR1:VOLT:UNIT DBM")  # into the 50 ohm load setting: P = Vrms^2 / 50 ohm
    vrms = 2.0 / divisor
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(10 * math.log10(vrms**2 / 50.0 / 1e-3))
    afg.write("SOUR1:VOLT 0")  # 0 dBm = 1 mW into 50 ohm
    afg.write("SOUR1:VOLT:UNIT VPP")
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(math.sqrt(1e-3 * 50.0) * divisor)
    assert errors(afg) == []


def test_amplitude_unit_suffixes_and_exponent_forms(afg) -> None:
    """The forms generic drivers write: lower case, exponent numbers, a unit suffix."""
    afg.write("source1:function:shape SIN")
    afg.write("source1:voltage:amplitude 1.000000e+00VRMS")
    assert float(afg.query("source1:voltage:amplitude?")) == pytest.approx(2 * math.sqrt(2))
    afg.write("source1:voltage:amplitude 500mVpp")
    afg.write("source1:voltage:offset -1.000000e-01V")
    afg.write("source1:frequency:fixed 1.000000e+03")
    afg.write("output1:state on")
    assert errors(afg) == []
    assert float(afg.query("SOUR1:VOLT?")) == pytest.approx(0.5)
    assert float(afg.query("SOUR1:FREQ?")) == 1e3
    afg.write("source1:voltage:amplitude 1furlong")
    assert errors(afg) == [-104]


def test_dbm_needs_a_finite_load_and_a_shape_with_a_crest_factor(afg) -> None:
    afg.write("OUTP1:IMP INF;:SOUR1:VOLT:UNIT DBM")
    afg.write("OUTP1:IMP 50;:SOUR1:FUNC PULS;:SOUR1:VOLT:UNIT VRMS")
    assert errors(afg) == [-221, -221]
    afg.write("SOUR1:FUNC SIN;:SOUR1:VOLT:UNIT DBM;:OUTP1:IMP INF")
    assert afg.query("SOUR1:VOLT:UNIT?") == "VPP"  # DBM cannot stand at high-Z


def test_pulse_width_duty_and_period_are_coupled(afg) -> None:
    afg.write("SOUR1:FUNC PULS;FREQ 1kHz;:SOUR1:PULS:WIDT 250us")
    assert afg.query("SOUR1:PULS:DCYC?") == "25.0"
    afg.write("SOUR1:PULS:PER 2ms")  # HOLD DUTY (the default) keeps 25 %
    assert float(afg.query("SOUR1:FREQ?")) == pytest.approx(500.0)
    assert float(afg.query("SOUR1:PULS:WIDT?")) == pytest.approx(500e-6)
    afg.write("SOUR1:PULS:HOLD WIDT;:SOUR1:PULS:PER 1ms")
    assert float(afg.query("SOUR1:PULS:WIDT?")) == pytest.approx(500e-6)
    assert afg.query("SOUR1:PULS:DCYC?") == "50.0"
    afg.write("SOUR1:PULS:DCYC 100")
    afg.write("SOUR1:PULS:TRAN 1ms")  # longer than 0.625 x the width
    assert errors(afg) == [-222, -222]


def test_phase_in_radians_or_degrees(afg) -> None:
    afg.write("SOUR1:PHAS 90DEG")
    assert float(afg.query("SOUR1:PHAS?")) == pytest.approx(math.pi / 2)
    afg.write("SOUR1:PHAS -1.0")
    assert float(afg.query("SOUR1:PHAS?")) == pytest.approx(-1.0)
    afg.write("SOUR1:PHAS 181DEG")
    assert errors(afg) == [-222]


def test_limits_clamp_the_levels(afg) -> None:
    afg.write("SOUR1:FUNC DC;:SOUR1:VOLT:OFFS 3")
    afg.write("SOUR1:VOLT:LIM:HIGH 2")
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == 2.0
    afg.write("SOUR1:VOLT:OFFS 2.5")
    afg.write("SOUR1:VOLT:LIM:LOW 3")  # LOW above HIGH
    assert errors(afg) == [-222, -222]


@pytest.mark.parametrize("load, refused_v, accepted_v", [("50", 5.01, 5.0), ("INFinity", 10.01, 10.0)])
def test_dc_offset_range_depends_on_the_load_setting(afg, load: str, refused_v: float, accepted_v: float) -> None:
    afg.write(f"OUTP1:IMP {load};:SOUR1:FUNC DC")
    afg.write("SOUR1:VOLT:LIM:HIGH MAX;LOW MIN")
    afg.write("SOUR1:VOLT:OFFS 1")
    afg.write(f"SOUR1:VOLT:OFFS {refused_v}")
    assert error(afg) == -222
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == 1.0  # unchanged
    afg.write(f"SOUR1:VOLT:OFFS {-refused_v}")
    assert error(afg) == -222
    afg.write(f"SOUR1:VOLT:OFFS {accepted_v}")
    assert error(afg) == 0
    assert float(afg.query("SOUR1:VOLT:OFFS?")) == accepted_v


@pytest.mark.parametrize(
    "message, code",
    [
        ("SOUR1:VOLT:OFFS NaN", -224),
        ("SOUR3:VOLT:OFFS 1", -114),
        ("SOUR1:FUNC:SHAP TRIANGLE", -224),
        ("OUTP1:STAT MAYBE", -224),
        ("OUTP1:POL UPSIDEDOWN", -224),
        ("OUTP1:IMP 0.5", -222),
        ("OUTP1:IMP", -109),
        ("SOUR1:VOLT:AMPLITUDEX 1", -113),
        ("SOUR1:BURS:NCYC 0", -222),
        ("SOUR1:AM:STAT ON", -221),
        ("SOUR1:FREQ:MODE SWE", -221),
        ("TRIG:TIM 1000", -222),
    ],
)
def test_refusals(afg, message: str, code: int) -> None:
    afg.write(message)
    assert errors(afg) == [code]


def test_status_system(afg) -> None:
    assert afg.query("*ESR?") == "128"  # PON: first read after power-up
    assert afg.query("*ESR?") == "0"
    afg.write("*ESE 60;*SRE 32")  # CME|EXE|DDE|QYE summarised into ESB, ESB into MSS
    assert (afg.query("*ESE?"), afg.query("*SRE?")) == ("60", "32")
    assert afg.query("*STB?") == "0"
    afg.write("BOGUS")
    assert int(afg.query("*STB?")) == 0x04 | 0x20 | 0x40  # EAV, ESB, MSS
    afg.write("*CLS")
    assert afg.query("*STB?") == "0"
    afg.write("*OPC")
    assert afg.query("*ESR?") == "1"
    assert (afg.query("*OPT?"), afg.query("*TST?"), afg.query("SYST:VERS?")) == ("0", "0", "1999.0")
    afg.write("*WAI")
    assert errors(afg) == []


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


def read_monitor_kv(meter: Resource, sim: SimulatedBench) -> float:
    wiring = sim.meter.wiring
    return float(meter.query(f"MEAS:VOLT:DC? (@{wiring.voltage_channel})")) / wiring.volts_per_kv


def test_a_1hz_sine_drives_the_monitors(afg, sim: SimulatedBench) -> None:
    """A client programs a 1 Hz, 2 Vpp sine on 1 V into high-Z and reads the voltage monitor
    through the meter: it follows gain x (1 + sin 2 pi f t), which the slew rate allows."""
    plant, clock = sim.plant, sim.plant.clock
    gain = plant.settings.gain_v_per_v
    assert gain * 2.0 * math.pi * 1.0 < plant.settings.slew_rate_v_per_s  # no slew limiting
    afg.query("OUTP1:IMP INF;:SOUR1:FUNC SIN;FREQ 1;VOLT 2;VOLT:OFFS 1;:OUTP1 ON;*OPC?")
    start_s = plant.time_s  # the waveform's phase counts from here
    _, meter = open_afg(sim.addresses["meter"])
    noise_kv = 6 * plant.settings.sim.monitor_noise_v / sim.meter.wiring.volts_per_kv
    try:
        for quarter in range(8, 13):  # the third cycle, after the start-up slew
            clock.sleep(start_s + quarter / 4.0 - plant.time_s)
            expected_kv = gain * (1.0 + math.sin(2 * math.pi * quarter / 4.0)) / 1e3
            assert read_monitor_kv(meter, sim) == pytest.approx(expected_kv, abs=noise_kv + 1e-3)
    finally:
        meter.close()
    afg.query("OUTP1 OFF;*OPC?")
    clock.sleep(1.0)
    assert plant.hv_output_v == 0.0


def test_the_amplifier_bandwidth_attenuates_a_sine_at_its_corner() -> None:
    """One pole at f_c: at f = f_c the output swing is 1 / sqrt(2) of gain x the input's."""
    config = SimpleNamespace(simulation=SimulationConfig(amplifier_bandwidth_hz=1.0, monitor_noise_v=0.0))
    with start_simulated_bench(config, VirtualClock()) as sim:
        rm, afg = open_afg(sim.addresses["function_generator"])
        try:
            afg.query("OUTP1:IMP INF;:SOUR1:FUNC SIN;FREQ 1;VOLT 1;VOLT:OFFS 1;:OUTP1 ON;*OPC?")
        finally:
            afg.close()
            rm.close()
        plant = sim.plant
        plant.clock.sleep(5.0)  # five time constants of the pole and more
        samples = []
        for _ in range(400):  # one cycle
            plant.clock.sleep(1.0 / 400)
            samples.append(plant.hv_output_v)
        swing_v = max(samples) - min(samples)
        assert swing_v == pytest.approx(plant.settings.gain_v_per_v * 1.0 / math.sqrt(2.0), rel=0.03)


def test_a_triggered_burst_runs_its_cycles_after_trg(afg, sim: SimulatedBench) -> None:
    plant, clock = sim.plant, sim.plant.clock
    afg.query("OUTP1:IMP INF;:SOUR1:FUNC SQU;FREQ 10;VOLT 2;VOLT:OFFS 1;:TRIG:SOUR EXT;*OPC?")
    afg.query("SOUR1:BURS:MODE TRIG;NCYC 3;:SOUR1:BURS ON;:OUTP1 ON;*OPC?")
    clock.sleep(1.0)
    assert plant.amplifier_input_v == pytest.approx(2.0)  # waiting: the square's start level
    afg.query("*TRG;*OPC?")
    trigger_s = plant.time_s
    levels = []
    for k in range(8):  # half-periods of the 10 Hz square: high, low, ... then resting
        clock.sleep(trigger_s + 0.025 + 0.05 * k - plant.time_s)
        levels.append(plant.amplifier_input_v)
    assert levels == pytest.approx([2.0, 0.0] * 3 + [2.0, 2.0])


def test_a_megahertz_sine_reaches_the_amplifier_as_its_mean(afg, sim: SimulatedBench) -> None:
    """The *RST sine (1 MHz, 1 Vpp) on a 1 V offset: far beyond what the amplifier follows,
    it drives the output at gain x the mean, and the plant needs no fine steps for it."""
    plant = sim.plant
    afg.query("*RST;:OUTP1:IMP INF;:SOUR1:VOLT:OFFS 1;:OUTP1 ON;*OPC?")
    plant.clock.sleep(3600.0)  # an hour of bench time: cheap, the level is constant
    assert plant.hv_output_v == pytest.approx(plant.settings.gain_v_per_v * 1.0)
