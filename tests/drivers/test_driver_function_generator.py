import math

import pytest

from dea_bench.core.errors import InstrumentError, InstrumentTimeout, LimitError
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.scpi import (
    format_number,
    parse_bool_reply,
    parse_error_reply,
    parse_float_reply,
    parse_idn,
)
from scripted_transport import ScriptedTransport

IDN = "TEKTRONIX,AFG3022C,C012345,SCPI:99.0 FV:1.0.9"
NO_ERROR = ("SYSTem:ERRor?", '0,"No error"')
LEVEL = "SOURce1:VOLTage:LEVel:IMMediate:OFFSet"


def configure_script(limit_v: float, impedance_reply: str = "9.9E+37", ch: int = 1) -> list:
    """The exchanges of configure_dc(limit_v) on a generator that accepts everything."""
    return [
        ("*CLS", None),
        (f"OUTPut{ch}:STATe OFF", None),
        (f"OUTPut{ch}:IMPedance INFinity", None),
        (f"OUTPut{ch}:IMPedance?", impedance_reply),
        (f"SOURce{ch}:VOLTage:LIMit:HIGH {format_number(limit_v)}", None),
        (f"SOURce{ch}:VOLTage:LIMit:LOW 0", None),
        (f"SOURce{ch}:FUNCtion:SHAPe DC", None),
        (f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet 0", None),
        (f"SOURce{ch}:VOLTage:LIMit:HIGH?", f"{limit_v:.4E}"),
        (f"SOURce{ch}:VOLTage:LIMit:LOW?", "0.0E+0"),
        (f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet?", "0.0E+0"),
        (f"SOURce{ch}:FUNCtion:SHAPe?", "DC"),
        NO_ERROR,
    ]


def configured(script_after: list, limit_v: float = 6.0) -> tuple[AFG3000, ScriptedTransport]:
    transport = ScriptedTransport(configure_script(limit_v) + script_after)
    generator = AFG3000(transport)
    generator.configure_dc(limit_v)
    return generator, transport


# -- pure parsers -------------------------------------------------------------------


def test_parse_float_reply_reads_scpi_numbers():
    assert parse_float_reply("+1.23450000E+00") == 1.2345
    assert parse_float_reply("9.9E+37\n") == 9.9e37


@pytest.mark.parametrize("reply", ["", "1.2.3", "ON", "nan", "inf", "\x00\x17"])
def test_parse_float_reply_refuses_garbage_quoting_command_and_reply(reply):
    with pytest.raises(InstrumentError, match="OFFSet\\?") as info:
        parse_float_reply(reply, "OFFSet?")
    assert repr(reply) in str(info.value)


def test_parse_idn_splits_four_fields():
    identity = parse_idn(IDN)
    assert (identity.manufacturer, identity.model, identity.serial) == ("TEKTRONIX", "AFG3022C", "C012345")
    assert identity.firmware == "SCPI:99.0 FV:1.0.9"


@pytest.mark.parametrize("reply", ["TEKTRONIX,AFG3022C", "", ",,,"])
def test_parse_idn_refuses_garbage(reply):
    with pytest.raises(InstrumentError, match=r"\*IDN\?"):
        parse_idn(reply)


def test_parse_error_reply():
    assert parse_error_reply('0,"No error"') == (0, "No error")
    assert parse_error_reply('-222,"Data out of range"') == (-222, "Data out of range")
    with pytest.raises(InstrumentError, match="SYSTem:ERRor"):
        parse_error_reply("-222 Data out of range")


def test_parse_bool_reply():
    assert parse_bool_reply("1") is True and parse_bool_reply("OFF") is False
    with pytest.raises(InstrumentError):
        parse_bool_reply("2")


# -- identity -------------------------------------------------------------------------


def test_identify_accepts_an_afg3000():
    transport = ScriptedTransport([("*IDN?", IDN)])
    assert AFG3000(transport).identify().model == "AFG3022C"
    transport.assert_all_used()


@pytest.mark.parametrize(
    "reply", ["KEYSIGHT TECHNOLOGIES,33500B,MY1,4.0", "TEKTRONIX,AFG1022,1,SCPI:99.0", "RIGOL,DG1022Z,1,1"]
)
def test_identify_refuses_other_generators(reply):
    transport = ScriptedTransport([("*IDN?", reply)])
    with pytest.raises(InstrumentError, match="AFG3000"):
        AFG3000(transport).identify()
    transport.assert_all_used()


# -- configure_dc ---------------------------------------------------------------------


def test_configure_dc_sends_every_byte_and_sets_configured():
    limit_v = 3000.0 / 500.0
    transport = ScriptedTransport(configure_script(limit_v))
    generator = AFG3000(transport)
    assert not generator.configured
    generator.configure_dc(limit_v)
    transport.assert_all_used()
    assert generator.configured and generator.limit_high_v == limit_v


def test_configure_dc_on_channel_2():
    transport = ScriptedTransport(configure_script(4.5, ch=2))
    AFG3000(transport, channel=2).configure_dc(4.5)
    transport.assert_all_used()


@pytest.mark.parametrize("impedance", ["5.0E+1", "1.0E+4", "1.0E+37"])
def test_the_50_ohm_trap_is_refused_and_nothing_more_is_sent(impedance):
    script = configure_script(6.0, impedance_reply=impedance)[:4]
    transport = ScriptedTransport(script)
    generator = AFG3000(transport)
    with pytest.raises(InstrumentError, match="not high-Z") as info:
        generator.configure_dc(6.0)
    assert "twice" in str(info.value)
    transport.assert_all_used()  # no limit, shape or level after the refusal
    assert not generator.configured
    with pytest.raises(InstrumentError, match="configure_dc"):
        generator.set_level_v(1.0)
    assert transport.sent == [cmd for cmd, _ in script]


def test_infinity_spelled_out_is_accepted():
    transport = ScriptedTransport(configure_script(6.0, impedance_reply="INFinity"))
    AFG3000(transport).configure_dc(6.0)
    transport.assert_all_used()


def test_configure_dc_lists_every_error_in_the_queue():
    script = configure_script(6.0)[:-1] + [
        ("SYSTem:ERRor?", '-222,"Data out of range"'),
        ("SYSTem:ERRor?", '-113,"Undefined header"'),
        NO_ERROR,
    ]
    transport = ScriptedTransport(script)
    generator = AFG3000(transport)
    with pytest.raises(InstrumentError) as info:
        generator.configure_dc(6.0)
    assert "-222" in str(info.value) and "-113" in str(info.value)
    assert not generator.configured
    transport.assert_all_used()


def test_configure_dc_refuses_a_limit_that_reads_back_wrong():
    script = configure_script(6.0)
    script[8] = ("SOURce1:VOLTage:LIMit:HIGH?", "1.0E+1")
    transport = ScriptedTransport(script)
    generator = AFG3000(transport)
    with pytest.raises(InstrumentError, match="LIMit:HIGH"):
        generator.configure_dc(6.0)
    assert not generator.configured


@pytest.mark.parametrize("limit_v", [0.0, -1.0, 10.5, math.nan, math.inf])
def test_configure_dc_refuses_an_impossible_limit_and_sends_nothing(limit_v):
    transport = ScriptedTransport([])
    with pytest.raises(LimitError):
        AFG3000(transport).configure_dc(limit_v)
    assert transport.sent == []


def test_a_garbled_impedance_reply_is_a_clear_error():
    script = configure_script(6.0, impedance_reply="9.9E+3#7")[:4]
    transport = ScriptedTransport(script)
    with pytest.raises(InstrumentError, match=r"function generator: garbled reply to 'OUTPut1:IMPedance\?'.*9.9E\+3#7"):
        AFG3000(transport).configure_dc(6.0)


# -- level and output -----------------------------------------------------------------


def test_set_level_v_sends_the_offset_and_checks_errors():
    generator, transport = configured([(f"{LEVEL} 2.5", None), NO_ERROR])
    generator.set_level_v(2.5)
    transport.assert_all_used()


def test_set_level_v_raises_a_refused_level():
    generator, transport = configured([(f"{LEVEL} 2.5", None), ("SYSTem:ERRor?", '-222,"Data out of range"'), NO_ERROR])
    with pytest.raises(InstrumentError, match="-222"):
        generator.set_level_v(2.5)
    transport.assert_all_used()


@pytest.mark.parametrize("level_v", [-0.001, 6.001, math.nan, math.inf, -math.inf])
def test_set_level_v_out_of_range_sends_nothing(level_v):
    generator, transport = configured([])
    sent_before = list(transport.sent)
    with pytest.raises(LimitError):
        generator.set_level_v(level_v)
    assert transport.sent == sent_before


def test_set_level_refused_until_configured_sends_nothing():
    transport = ScriptedTransport([])
    with pytest.raises(InstrumentError, match="configure_dc"):
        AFG3000(transport).set_level_v(1.0)
    assert transport.sent == []


def test_reset_unconfigures_until_configured_again():
    generator, transport = configured([("*RST", None), ("*OPC?", "1")])
    generator.reset()
    assert not generator.configured
    with pytest.raises(InstrumentError, match="configure_dc"):
        generator.set_level_v(1.0)
    transport.assert_all_used()


def test_output_on_rechecks_the_load_setting():
    generator, transport = configured(
        [("OUTPut1:IMPedance?", "9.9E+37"), ("OUTPut1:STATe ON", None), NO_ERROR, ("OUTPut1:STATe?", "1")]
    )
    generator.set_output(True)
    assert generator.output_enabled()
    transport.assert_all_used()


def test_output_on_after_a_reset_behind_our_back_is_refused():
    # The instrument was reset from the front panel: it reads 50 ohm again.
    generator, transport = configured([("OUTPut1:IMPedance?", "5.0E+1")])
    with pytest.raises(InstrumentError, match="not high-Z"):
        generator.set_output(True)
    transport.assert_all_used()
    assert not generator.configured


def test_output_on_refused_before_configure_sends_nothing():
    transport = ScriptedTransport([])
    with pytest.raises(InstrumentError):
        AFG3000(transport).set_output(True)
    assert transport.sent == []


def test_level_v_reads_the_offset():
    transport = ScriptedTransport([(f"{LEVEL}?", "1.5E+0")])
    assert AFG3000(transport).level_v() == 1.5


# -- make_safe ------------------------------------------------------------------------

# Output off, then DC (whatever the driver believes is loaded), then level 0, then the read-back.
SAFE = [("OUTPut1:STATe OFF", None), ("SOURce1:FUNCtion:SHAPe DC", None), (f"{LEVEL} 0", None), ("OUTPut1:STATe?", "0")]


def test_make_safe_turns_output_off_first_then_zero_and_is_idempotent():
    transport = ScriptedTransport(SAFE + SAFE)
    generator = AFG3000(transport)
    generator.make_safe()
    generator.make_safe()
    transport.assert_all_used()


def test_make_safe_still_zeroes_after_output_off_failed():
    transport = ScriptedTransport([("OUTPut1:STATe OFF", InstrumentTimeout("no reply"))] + SAFE[1:] + SAFE)
    generator = AFG3000(transport)
    with pytest.raises(InstrumentError, match="make_safe incomplete.*no reply"):
        generator.make_safe()
    generator.make_safe()  # works again once the link is back
    transport.assert_all_used()


def test_make_safe_raises_if_output_still_reads_on():
    transport = ScriptedTransport(SAFE[:3] + [("OUTPut1:STATe?", "1")])
    with pytest.raises(InstrumentError, match="still reads on"):
        AFG3000(transport).make_safe()


def test_close_is_not_make_safe():
    transport = ScriptedTransport([])
    AFG3000(transport).close()
    assert transport.closed and transport.sent == []


def test_bad_channel_refused():
    with pytest.raises(LimitError):
        AFG3000(ScriptedTransport([]), channel=3)
