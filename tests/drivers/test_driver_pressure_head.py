import math

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError, InstrumentTimeout, LimitError, SafetyAbort
from dea_bench.drivers.pressure_head import (
    TRANSDUCER_UNITS_PA,
    HeadSettings,
    ManualPressureHead,
    PressureHead,
    PressureTransducer,
    ZaberReply,
    ZaberStage,
    parse_transducer_reply,
    parse_warning_flags,
    parse_zaber_reply,
)
from scripted_transport import ScriptedTransport

METRES_PER_STEP = 1.984375e-7
SETTINGS = HeadSettings(head_zero_steps=1000, poll_interval_s=0.5, move_timeout_s=10.0, settle_time_s=2.0)


def idle(steps: int, flag: str = "--") -> str:
    return f"@01 0 OK IDLE {flag} {steps}"


def busy(steps: int) -> str:
    return f"@01 0 OK BUSY -- {steps}"


# The head reads the stage's top speed (`get maxspeed`) before its first move, to start
# polling near the end of a long move. A stage this fast leaves no wait before the polls.
FAST_MAXSPEED = "@01 0 OK IDLE -- 1638400000"  # 1e9 microsteps/s


def head(
    script: list, settings: HeadSettings = SETTINGS, maxspeed: str = FAST_MAXSPEED
) -> tuple[PressureHead, ScriptedTransport]:
    moves = [i for i, (sent, _) in enumerate(script) if sent.startswith("/1 move abs")]
    if moves:
        script = [*script[: moves[0]], ("/1 get maxspeed", maxspeed), *script[moves[0] :]]
    transport = ScriptedTransport(script)
    return PressureHead(ZaberStage(transport, 1, METRES_PER_STEP), settings), transport


def expected_steps(pressure_pa: float, settings: HeadSettings = SETTINGS) -> int:
    height_m = pressure_pa / (settings.water_density_kg_m3 * settings.gravity_m_s2)
    return settings.head_zero_steps + round(height_m / METRES_PER_STEP)


# -- parsers --------------------------------------------------------------------------


def test_parse_zaber_reply_fields():
    assert parse_zaber_reply("@01 0 OK BUSY -- 0\r\n") == ZaberReply(1, 0, True, True, "--", "0")
    reply = parse_zaber_reply("@01 0 OK IDLE WR 01 WR")
    assert reply.warning == "WR" and reply.has_warning and reply.data == "01 WR" and not reply.busy
    rejected = parse_zaber_reply("@01 0 RJ IDLE -- BADDATA")
    assert not rejected.ok and rejected.data == "BADDATA"


@pytest.mark.parametrize(
    "reply",
    [
        "",
        "OK",
        "@01 0 OK",
        "@0x 0 OK IDLE -- 0",
        "@01 0 MAYBE IDLE -- 0",
        "@01 0 OK SLEEPY -- 0",
        "@01 0 OK IDLE ?? 0",
        "#01 0 OK IDLE -- 0",
    ],
)
def test_parse_zaber_reply_refuses_garbage_quoting_it(reply):
    with pytest.raises(InstrumentError, match="get pos") as info:
        parse_zaber_reply(reply, "/1 get pos")
    assert repr(reply) in str(info.value)


def test_parse_warning_flags():
    assert parse_warning_flags("00") == []
    assert parse_warning_flags("02 WR NI") == ["WR", "NI"]
    with pytest.raises(InstrumentError):
        parse_warning_flags("02 WR")


def test_parse_transducer_reply():
    assert parse_transducer_reply("A +1.3700 +22.1 kPa", "A") == 1.37
    for bad in ("B +1.37", "A", "A 1,37", "A nan"):
        with pytest.raises(InstrumentError):
            parse_transducer_reply(bad, "A")


# -- the stage --------------------------------------------------------------------------


def test_stage_commands_bytes():
    transport = ScriptedTransport(
        [
            ("/1 home", "@01 0 OK BUSY WR 0"),
            ("/1 get pos", idle(0)),
            ("/1 warnings", "@01 0 OK IDLE NI 01 NI"),
            ("/1 warnings clear", "@01 0 OK IDLE NI 01 NI"),
            ("/1 stop", idle(0, "NI")),
            ("/1 estop", idle(0, "NI")),
        ]
    )
    stage = ZaberStage(transport, 1, METRES_PER_STEP)
    stage.home()
    assert stage.position_steps() == 0
    assert stage.warnings() == ["NI"]
    assert stage.clear_warnings() == ["NI"]
    stage.stop()
    stage.estop()
    transport.assert_all_used()


def test_stage_rejection_quotes_command_and_reply():
    transport = ScriptedTransport([("/1 move abs 5", "@01 0 RJ IDLE -- BADDATA")])
    with pytest.raises(InstrumentError, match=r"'/1 move abs 5' rejected: '@01 0 RJ IDLE -- BADDATA'"):
        ZaberStage(transport, 1, METRES_PER_STEP).move_abs_steps(5)


def test_stage_reply_from_another_device_is_an_error():
    transport = ScriptedTransport([("/2 get pos", idle(0))])
    with pytest.raises(InstrumentError, match="device 1"):
        ZaberStage(transport, 2, METRES_PER_STEP).poll()


@pytest.mark.parametrize("steps", [1.5, "10", True])
def test_move_needs_whole_steps_and_sends_nothing_otherwise(steps):
    transport = ScriptedTransport([])
    with pytest.raises(LimitError):
        ZaberStage(transport, 1, METRES_PER_STEP).move_abs_steps(steps)
    assert transport.sent == []


def test_stage_make_safe_stops_and_falls_back_to_estop():
    transport = ScriptedTransport(
        [("/1 stop", idle(0, "NI")), ("/1 stop", InstrumentTimeout("no reply")), ("/1 estop", idle(0, "NI"))]
    )
    stage = ZaberStage(transport, 1, METRES_PER_STEP)
    stage.make_safe()
    stage.make_safe()
    transport.assert_all_used()


# -- the pressure head -------------------------------------------------------------------


def test_set_pressure_moves_polls_until_idle_and_settles():
    pressure_pa = 1370.0
    target = expected_steps(pressure_pa)
    ph, transport = head(
        [
            ("/1 get pos", idle(SETTINGS.head_zero_steps)),
            (f"/1 move abs {target}", busy(SETTINGS.head_zero_steps)),
            ("/1 get pos", busy(target // 2)),
            ("/1 get pos", busy(target - 3)),
            ("/1 get pos", idle(target)),
        ]
    )
    clock = VirtualClock()
    commanded = ph.set_pressure_pa(pressure_pa, clock)
    transport.assert_all_used()
    # two busy polls, each followed by one poll interval, then the settle time
    assert clock.now() == pytest.approx(2 * SETTINGS.poll_interval_s + SETTINGS.settle_time_s)
    assert commanded == pytest.approx(pressure_pa, abs=SETTINGS.water_density_kg_m3 * 9.81 * METRES_PER_STEP)
    assert ph.commanded_pressure_pa == commanded
    assert ph.pressure_for_steps(target) == commanded


def test_rho_g_dh_conversion_round_trips():
    ph, _ = head([])
    rho_g = SETTINGS.water_density_kg_m3 * SETTINGS.gravity_m_s2
    steps = SETTINGS.head_zero_steps + 500_000
    assert ph.pressure_for_steps(steps) == pytest.approx(rho_g * 500_000 * METRES_PER_STEP)
    assert ph.steps_for_pressure(ph.pressure_for_steps(steps)) == steps


def test_not_homed_stage_is_homed_before_the_first_move(caplog):
    target = expected_steps(500.0)
    ph, transport = head(
        [
            ("/1 get pos", idle(0, "WR")),
            ("/1 home", "@01 0 OK BUSY WR 0"),
            ("/1 get pos", busy(0)),
            ("/1 get pos", idle(0)),
            (f"/1 move abs {target}", busy(0)),
            ("/1 get pos", idle(target)),
        ]
    )
    with caplog.at_level("INFO", logger="dea_bench.drivers.pressure_head"):
        ph.set_pressure_pa(500.0, VirtualClock())
    transport.assert_all_used()
    # A real bench's stage (the driver's default) warns: the reservoir moves on its own.
    (homing,) = [r for r in caplog.records if "not homed" in r.getMessage()]
    assert homing.levelname == "WARNING"


def test_not_homed_is_refused_when_homing_is_not_allowed():
    settings = HeadSettings(home_if_needed=False)
    ph, transport = head([("/1 get pos", idle(0, "WR"))], settings)
    with pytest.raises(InstrumentError, match="not homed"):
        ph.set_pressure_pa(100.0, VirtualClock())
    transport.assert_all_used()


def test_an_old_interruption_is_cleared_before_moving():
    target = expected_steps(200.0)
    ph, transport = head(
        [
            ("/1 get pos", idle(1200, "NI")),
            ("/1 warnings clear", "@01 0 OK IDLE NI 01 NI"),
            (f"/1 move abs {target}", busy(1200)),
            ("/1 get pos", idle(target)),
        ]
    )
    ph.set_pressure_pa(200.0, VirtualClock())
    transport.assert_all_used()


def test_a_stall_before_moving_is_refused():
    ph, transport = head([("/1 get pos", idle(1200, "FS"))])
    with pytest.raises(InstrumentError, match="FS"):
        ph.set_pressure_pa(200.0, VirtualClock())
    transport.assert_all_used()


def test_an_interrupted_move_is_an_error():
    target = expected_steps(800.0)
    ph, _ = head([("/1 get pos", idle(1000)), (f"/1 move abs {target}", busy(1000)), ("/1 get pos", idle(5000, "NI"))])
    with pytest.raises(InstrumentError, match="NI"):
        ph.set_pressure_pa(800.0, VirtualClock())
    assert ph.commanded_pressure_pa is None


def test_a_move_that_ends_off_target_is_an_error():
    target = expected_steps(800.0)
    off = target - SETTINGS.position_tolerance_steps - 1
    ph, _ = head([("/1 get pos", idle(1000)), (f"/1 move abs {target}", busy(1000)), ("/1 get pos", idle(off))])
    with pytest.raises(InstrumentError, match=f"ended at {off}"):
        ph.set_pressure_pa(800.0, VirtualClock())


def test_a_move_that_never_ends_times_out_on_the_clock_and_stops():
    target = expected_steps(800.0)
    polls = int(SETTINGS.move_timeout_s / SETTINGS.poll_interval_s) + 1
    script = [("/1 get pos", idle(1000)), (f"/1 move abs {target}", busy(1000))]
    script += [("/1 get pos", busy(1000))] * polls + [("/1 stop", idle(1000, "NI"))]
    ph, transport = head(script)
    clock = VirtualClock()
    with pytest.raises(InstrumentTimeout, match="still moving"):
        ph.set_pressure_pa(800.0, clock)
    transport.assert_all_used()
    assert clock.now() == pytest.approx(SETTINGS.move_timeout_s)


@pytest.mark.parametrize("pressure_pa", [-1.0, 3000.1, math.nan, math.inf])
def test_pressure_out_of_range_sends_nothing(pressure_pa):
    ph, transport = head([])
    with pytest.raises(LimitError, match="nothing sent"):
        ph.set_pressure_pa(pressure_pa, VirtualClock())
    assert transport.sent == []


def test_pressure_beyond_the_travel_sends_nothing():
    settings = HeadSettings(max_position_steps=100_000)
    ph, transport = head([], settings)
    with pytest.raises(LimitError, match="travel"):
        ph.set_pressure_pa(2000.0, VirtualClock())
    assert transport.sent == []


def test_head_make_safe_only_stops_even_after_a_timeout():
    ph, transport = head(
        [
            ("/1 get pos", InstrumentTimeout("stage: no reply")),
            ("/1 stop", idle(1000, "NI")),
            ("/1 stop", idle(1000, "NI")),
        ]
    )
    with pytest.raises(InstrumentTimeout):
        ph.set_pressure_pa(100.0, VirtualClock())
    ph.make_safe()
    ph.make_safe()
    transport.assert_all_used()


# -- manual head --------------------------------------------------------------------------


def test_manual_head_asks_for_the_water_height_and_needs_yes():
    prompts = []

    def ask(prompt: str) -> str:
        prompts.append(prompt)
        return " Yes\n"

    clock = VirtualClock()
    manual = ManualPressureHead(ask, SETTINGS)
    assert manual.set_pressure_pa(1370.0, clock) == 1370.0
    height_mm = 1370.0 / (SETTINGS.water_density_kg_m3 * SETTINGS.gravity_m_s2) * 1e3
    assert f"{height_mm:.1f} mm" in prompts[0]
    assert clock.now() == SETTINGS.settle_time_s
    assert manual.commanded_pressure_pa == 1370.0


@pytest.mark.parametrize("answer", ["", "no", "later", EOFError()])
def test_manual_head_refuses_to_continue_without_confirmation(answer):
    def ask(prompt: str) -> str:
        if isinstance(answer, Exception):
            raise answer
        return answer

    manual = ManualPressureHead(ask)
    with pytest.raises(SafetyAbort, match="pressure_not_confirmed"):
        manual.set_pressure_pa(500.0, VirtualClock())
    assert manual.commanded_pressure_pa is None


def test_manual_head_refuses_out_of_range_without_asking():
    asked = []
    manual = ManualPressureHead(lambda p: asked.append(p) or "yes")
    with pytest.raises(LimitError):
        manual.set_pressure_pa(math.nan, VirtualClock())
    assert asked == []
    manual.make_safe()
    assert asked == []


# -- transducer ---------------------------------------------------------------------------


@pytest.mark.parametrize("unit", ["kPa", "psi", "cmH2O"])
def test_transducer_converts_its_unit_to_pa(unit):
    transport = ScriptedTransport([("A", "A +1.3700 +23.4 ignored")])
    assert PressureTransducer(transport, unit).read_pressure_pa() == pytest.approx(1.37 * TRANSDUCER_UNITS_PA[unit])
    transport.assert_all_used()


def test_transducer_garbled_reply_names_it():
    transport = ScriptedTransport([("A", "A +1.3#00")])
    with pytest.raises(InstrumentError, match="transducer: garbled reply to 'A'"):
        PressureTransducer(transport).read_pressure_pa()


def test_transducer_unknown_unit_refused():
    with pytest.raises(ConfigError, match="furlong"):
        PressureTransducer(ScriptedTransport([]), "furlong")


def test_a_long_move_is_polled_from_one_interval_before_its_least_travel_time():
    # 1e5 microsteps/s: the move of `target` steps takes at least target / 1e5 s; the head
    # sleeps until one poll interval before that, then polls as before.
    target = expected_steps(1370.0)
    ph, transport = head(
        [
            ("/1 get pos", idle(SETTINGS.head_zero_steps)),
            (f"/1 move abs {target}", busy(SETTINGS.head_zero_steps)),
            ("/1 get pos", busy(target - 3)),
            ("/1 get pos", idle(target)),
        ],
        maxspeed="@01 0 OK IDLE -- 163840",
    )
    clock = VirtualClock()
    ph.set_pressure_pa(1370.0, clock)
    transport.assert_all_used()
    travel_s = (target - SETTINGS.head_zero_steps) / 1e5
    assert 2 * SETTINGS.poll_interval_s < travel_s < SETTINGS.move_timeout_s
    # asleep until one interval before the travel time, one busy poll and its interval, the settle
    assert clock.now() == pytest.approx(
        travel_s - SETTINGS.poll_interval_s + SETTINGS.poll_interval_s + SETTINGS.settle_time_s
    )


def test_a_stage_that_does_not_tell_its_speed_is_polled_from_the_start(caplog: pytest.LogCaptureFixture):
    target = expected_steps(1370.0)
    ph, transport = head(
        [
            ("/1 get pos", idle(SETTINGS.head_zero_steps)),
            (f"/1 move abs {target}", busy(SETTINGS.head_zero_steps)),
            ("/1 get pos", busy(target // 2)),
            ("/1 get pos", idle(target)),
        ],
        maxspeed="@01 0 RJ IDLE -- BADCOMMAND",
    )
    clock = VirtualClock()
    ph.set_pressure_pa(1370.0, clock)
    transport.assert_all_used()
    assert clock.now() == pytest.approx(SETTINGS.poll_interval_s + SETTINGS.settle_time_s)  # one busy poll
    assert "no top speed" in caplog.text
