import pytest

from dea_bench.core.errors import InstrumentError, InstrumentTimeout, LimitError
from dea_bench.drivers.meter import ScpiMeter, measure_command
from scripted_transport import ScriptedTransport


def test_read_voltage_sends_measure_with_channel_list():
    transport = ScriptedTransport([("MEASure:VOLTage:DC? (@101)", "+1.23450000E+00")])
    assert ScpiMeter(transport).read_voltage_v(101) == 1.2345
    transport.assert_all_used()


def test_identify_reads_idn():
    transport = ScriptedTransport([("*IDN?", "DEA-BENCH,SIMDAQ,SIM0001,1.0")])
    assert ScpiMeter(transport).identify().model == "SIMDAQ"


@pytest.mark.parametrize("channel", [0, -101, 1.5, True, 10000])
def test_bad_channel_sends_nothing(channel):
    transport = ScriptedTransport([])
    with pytest.raises(LimitError):
        ScpiMeter(transport).read_voltage_v(channel)
    assert transport.sent == []


def test_garbled_reading_names_meter_command_and_reply():
    transport = ScriptedTransport([("MEASure:VOLTage:DC? (@102)", "+1.2#E+00")])
    with pytest.raises(InstrumentError, match=r"meter: garbled reply to 'MEASure:VOLTage:DC\? \(@102\)'.*1\.2#E"):
        ScpiMeter(transport).read_voltage_v(102)


def test_timeout_propagates():
    transport = ScriptedTransport([("MEASure:VOLTage:DC? (@101)", InstrumentTimeout("meter: no reply"))])
    with pytest.raises(InstrumentTimeout):
        ScpiMeter(transport).read_voltage_v(101)


def test_make_safe_sends_nothing():
    transport = ScriptedTransport([])
    ScpiMeter(transport).make_safe()
    assert transport.sent == []


def test_measure_command():
    assert measure_command(115) == "MEASure:VOLTage:DC? (@115)"
