import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_driver_function_generator import LEVEL, NO_ERROR, configure_script

from dea_bench.core.errors import InstrumentError, InstrumentTimeout, LimitError
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.hv_amplifier import AmplifierSettings, HVAmplifier, Monitor
from dea_bench.drivers.meter import ScpiMeter
from dea_bench.drivers.scpi import format_number
from scripted_transport import ScriptedTransport

SETTINGS = AmplifierSettings(
    gain_v_per_v=500.0,
    max_output_v=3000.0,
    slew_rate_v_per_s=1000.0,
    current_limit_a=1e-3,
    voltage_monitor=Monitor(101, 1.0),  # V per kV
    current_monitor=Monitor(102, 0.01),  # V per uA
)


def amplifier(script: list, settings: AmplifierSettings = SETTINGS, meter_script: list | None = None):
    transport = ScriptedTransport(configure_script(settings.generator_limit_v) + script)
    meter_transport = ScriptedTransport(meter_script or [])
    meter = ScpiMeter(meter_transport)
    amp = HVAmplifier(AFG3000(transport), settings, meter)
    amp.configure()
    return amp, transport, meter_transport


def test_configure_sets_the_hardware_limit_to_max_output_over_gain():
    amp, transport, _ = amplifier([])
    limit = SETTINGS.max_output_v / SETTINGS.gain_v_per_v
    assert f"SOURce1:VOLTage:LIMit:HIGH {format_number(limit)}" in transport.sent
    transport.assert_all_used()
    assert amp.setpoint_v == 0.0 and not amp.enabled


@pytest.mark.parametrize("voltage_v", [0.0, 1234.5, 3000.0])
def test_set_voltage_sends_voltage_over_gain(voltage_v):
    level = voltage_v / SETTINGS.gain_v_per_v
    amp, transport, _ = amplifier([(f"{LEVEL} {format_number(level)}", None), NO_ERROR])
    amp.set_voltage_v(voltage_v)
    transport.assert_all_used()
    assert amp.setpoint_v == voltage_v


@pytest.mark.parametrize("voltage_v", [-1.0, -1e-9, 3000.001, 6000.0, math.nan, math.inf, -math.inf])
def test_bad_setpoint_is_refused_and_sends_nothing(voltage_v):
    amp, transport, _ = amplifier([])
    sent_before = list(transport.sent)
    with pytest.raises(LimitError, match="nothing sent"):
        amp.set_voltage_v(voltage_v)
    assert transport.sent == sent_before
    assert amp.setpoint_v == 0.0


def test_setpoint_before_configure_sends_nothing():
    transport = ScriptedTransport([])
    amp = HVAmplifier(AFG3000(transport), SETTINGS)
    with pytest.raises(InstrumentError, match="configure_dc"):
        amp.set_voltage_v(100.0)
    assert transport.sent == []


def test_enable_and_disable_go_through_the_generator_output():
    amp, transport, _ = amplifier(
        [
            ("OUTPut1:IMPedance?", "9.9E+37"),
            ("OUTPut1:STATe ON", None),
            NO_ERROR,
            ("OUTPut1:STATe OFF", None),
            NO_ERROR,
        ]
    )
    amp.enable()
    assert amp.enabled
    amp.disable()
    assert not amp.enabled
    transport.assert_all_used()


def test_monitors_are_read_through_their_scales():
    true_v, true_a = 2500.0, 3.2e-6
    reply_v = f"{true_v / 1e3 * SETTINGS.voltage_monitor.volts_per_unit:+.8E}"
    reply_i = f"{true_a / 1e-6 * SETTINGS.current_monitor.volts_per_unit:+.8E}"
    amp, _, meter_transport = amplifier(
        [], meter_script=[("MEASure:VOLTage:DC? (@101)", reply_v), ("MEASure:VOLTage:DC? (@102)", reply_i)]
    )
    assert amp.measured_voltage_v() == pytest.approx(true_v)
    assert amp.measured_current_a() == pytest.approx(true_a)
    meter_transport.assert_all_used()


def test_both_monitors_are_read_in_one_scan():
    true_v, true_a = 2500.0, 3.2e-6
    reply_v = f"{true_v / 1e3 * SETTINGS.voltage_monitor.volts_per_unit:+.8E}"
    reply_i = f"{true_a / 1e-6 * SETTINGS.current_monitor.volts_per_unit:+.8E}"
    amp, _, meter_transport = amplifier([], meter_script=[("MEASure:VOLTage:DC? (@101,102)", f"{reply_v},{reply_i}")])
    voltage_v, current_a = amp.measured_monitors()
    assert voltage_v == pytest.approx(true_v) and current_a == pytest.approx(true_a)
    meter_transport.assert_all_used()


def test_no_monitors_read_none_and_send_nothing():
    settings = AmplifierSettings(500.0, 3000.0, 1000.0, 1e-3)
    transport = ScriptedTransport([])
    amp = HVAmplifier(AFG3000(transport), settings)
    assert amp.measured_voltage_v() is None and amp.measured_current_a() is None
    assert amp.measured_monitors() == (None, None)
    assert transport.sent == []


def test_ramp_time_from_slew_rate():
    amp = HVAmplifier(AFG3000(ScriptedTransport([])), SETTINGS)
    assert amp.ramp_time_s(500.0, 2500.0) == pytest.approx(2000.0 / SETTINGS.slew_rate_v_per_s)


SAFE = [("OUTPut1:STATe OFF", None), ("SOURce1:FUNCtion:SHAPe DC", None), (f"{LEVEL} 0", None)]


def test_make_safe_output_off_first_then_zero_idempotent():
    amp, transport, _ = amplifier(SAFE + SAFE)
    amp.make_safe()
    amp.make_safe()
    transport.assert_all_used()
    assert not amp.enabled and amp.setpoint_v == 0.0


def test_make_safe_zeroes_even_when_output_off_timed_out_and_recovers():
    amp, transport, _ = amplifier([("OUTPut1:STATe OFF", InstrumentTimeout("link down"))] + SAFE[1:] + SAFE)
    with pytest.raises(InstrumentError, match="link down"):
        amp.make_safe()
    assert transport.sent[-1] == f"{LEVEL} 0"  # the second barrier was still sent
    amp.make_safe()
    transport.assert_all_used()


def test_make_safe_reports_both_failures():
    amp, _, _ = amplifier(
        [("OUTPut1:STATe OFF", InstrumentTimeout("first")), ("SOURce1:FUNCtion:SHAPe DC", InstrumentError("second"))]
    )
    with pytest.raises(InstrumentError, match="first.*second"):
        amp.make_safe()


@pytest.mark.parametrize(
    "field, value", [("gain_v_per_v", 0.0), ("max_output_v", math.nan), ("slew_rate_v_per_s", -1.0)]
)
def test_settings_refuse_bad_values(field, value):
    values = dict(gain_v_per_v=500.0, max_output_v=3000.0, slew_rate_v_per_s=1e3, current_limit_a=1e-3)
    values[field] = value
    with pytest.raises(LimitError, match=field):
        AmplifierSettings(**values)


class AcceptingTransport:
    """A generator link that accepts every command (its error queue is always empty)."""

    def __init__(self) -> None:
        self.sent: list[str] = []

    def write(self, message: str) -> None:
        self.sent.append(message)

    def query(self, message: str) -> str:
        self.sent.append(message)
        return '0,"No error"'

    def close(self) -> None:
        pass


@given(
    gain=st.floats(100.0, 1000.0),
    fraction=st.floats(0.0, 1.0),
)
def test_any_accepted_setpoint_programs_a_level_inside_the_hardware_clamp(gain, fraction):
    settings = AmplifierSettings(gain, 3000.0, 1000.0, 1e-3)
    transport = AcceptingTransport()
    generator = AFG3000(transport)
    generator.configured, generator.limit_high_v = True, settings.generator_limit_v  # as configure_dc leaves it
    voltage_v = fraction * settings.max_output_v
    HVAmplifier(generator, settings).set_voltage_v(voltage_v)
    level_text = transport.sent[-2].rsplit(" ", 1)[1]
    # What the generator receives, after formatting, never exceeds the clamp it was given.
    assert 0.0 <= float(level_text) <= float(format_number(settings.generator_limit_v))
    assert float(level_text) == pytest.approx(voltage_v / gain, rel=1e-6, abs=1e-9)
