"""Device tests: run on a lab's own bench, opt-in (see docs/readme/device-tests.md).

    pytest tests/bench/test_bench_with_device.py --bench benches/real-bench.toml -rs
    ... --energize     also the short low-voltage HV test
    ... --move-stage   also the 1 mm stage excursion

Without `--bench` every test here is skipped. Each test gets a freshly opened bench
(the `bench` fixture of conftest.py), which is made safe and closed afterwards whatever
happened. Waiting is on the wall clock, in short polls with a deadline.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from dea_bench.bench.open import Bench
from dea_bench.core.clock import Clock
from dea_bench.core.ramp import ramp_points
from dea_bench.drivers.function_generator import (
    HIGH_Z_REPLY_MIN_OHM,
    LEVEL_TOLERANCE_V,
    parse_bool_reply,
    parse_float_reply,
)
from dea_bench.drivers.pressure_head import PressureHead

pytestmark = pytest.mark.device

# With HV off the current monitor should read its offset only: a tenth of the limit is generous.
IDLE_CURRENT_FRACTION = 0.1
# A gauge reading this far outside the bench file's pressure range is not plausible.
PRESSURE_MARGIN_PA = 1000.0
# The --energize test: ramp step, hold, and how long the monitor may take to follow.
RAMP_STEP_V = 10.0
HOLD_S = 1.0
MONITOR_POLL_S = 0.05
SETTLE_TIMEOUT_S = 1.0
DISCHARGE_TIMEOUT_S = 2.0
# The --move-stage test moves the reservoir by this much and back (about 10 Pa of head).
STAGE_EXCURSION_M = 1e-3


def scpi_query(bench: Bench, command: str) -> str:
    """Ask the generator directly, to read back its own state rather than the driver's belief."""
    return bench.generator._transport.query(command)


def wait_until(
    clock: Clock,
    read: Callable[[], float],
    done: Callable[[float], bool],
    timeout_s: float,
    poll_s: float = MONITOR_POLL_S,
) -> float:
    """Poll `read()` until `done(value)` or `timeout_s` of clock time; return the last value."""
    deadline_s = clock.now() + timeout_s
    while True:
        value = read()
        if done(value) or clock.now() >= deadline_s:
            return value
        clock.sleep(poll_s)


def require_voltage_monitor(bench: Bench) -> None:
    if bench.meter is None or bench.amplifier.settings.voltage_monitor is None:
        pytest.skip("the bench file has no [meter] with an [amplifier.voltage_monitor]")


def assert_safe_state(bench: Bench) -> None:
    """The generator's output reads off, its level 0 V, its load high-Z, its queue empty."""
    generator, ch = bench.generator, bench.generator.channel
    assert parse_bool_reply(scpi_query(bench, f"OUTPut{ch}:STATe?")) is False
    assert abs(generator.level_v()) <= LEVEL_TOLERANCE_V
    assert generator.load_impedance_ohm() >= HIGH_Z_REPLY_MIN_OHM
    assert generator.read_errors() == []
    assert bench.amplifier.setpoint_v == 0.0


def test_generator_identifies_as_afg3000(bench: Bench) -> None:
    """Touches the generator: `*IDN?` only."""
    identity = bench.generator.identify()
    assert identity.manufacturer.upper() == "TEKTRONIX"
    assert identity.model.upper().startswith("AFG3")
    assert identity.serial


def test_configure_dc_reads_back_high_z_and_hardware_limits(bench: Bench) -> None:
    """Touches the generator: configure_dc again (output stays off, level 0), then read-backs."""
    amplifier = bench.config.amplifier
    limit_high_v = amplifier.max_output_v / amplifier.gain_v_per_v
    generator, ch = bench.generator, bench.generator.channel
    generator.configure_dc(limit_high_v)
    assert generator.read_errors() == []  # configure_dc drained it; nothing new since
    assert parse_float_reply(scpi_query(bench, f"OUTPut{ch}:IMPedance?")) >= HIGH_Z_REPLY_MIN_OHM
    high_v = parse_float_reply(scpi_query(bench, f"SOURce{ch}:VOLTage:LIMit:HIGH?"))
    low_v = parse_float_reply(scpi_query(bench, f"SOURce{ch}:VOLTage:LIMit:LOW?"))
    assert high_v == pytest.approx(limit_high_v, abs=LEVEL_TOLERANCE_V)
    assert low_v == pytest.approx(0.0, abs=LEVEL_TOLERANCE_V)
    assert scpi_query(bench, f"SOURce{ch}:FUNCtion:SHAPe?").strip().upper() == "DC"
    assert parse_bool_reply(scpi_query(bench, f"OUTPut{ch}:STATe?")) is False
    assert generator.read_errors() == []


def test_make_safe_leaves_output_off_at_level_zero(bench: Bench) -> None:
    """Touches every instrument's make_safe (output off, level 0, stage stop), twice; no HV."""
    assert bench.make_safe() == []
    assert bench.make_safe() == []  # idempotent
    assert_safe_state(bench)


def test_monitors_read_near_zero_with_hv_off(bench: Bench, hv_tolerance_v: float) -> None:
    """Touches the meter: `*IDN?` and one reading per amplifier monitor, with HV off."""
    require_voltage_monitor(bench)
    assert bench.meter is not None
    assert bench.meter.identify().model
    assert bench.generator.output_enabled() is False
    voltage_v = bench.amplifier.measured_voltage_v()
    assert voltage_v is not None and math.isfinite(voltage_v)
    assert abs(voltage_v) <= hv_tolerance_v, f"voltage monitor reads {voltage_v:.1f} V with HV off"
    current_a = bench.amplifier.measured_current_a()
    if current_a is not None:  # the current monitor is optional
        limit_a = bench.amplifier.settings.current_limit_a
        assert math.isfinite(current_a)
        assert abs(current_a) <= IDLE_CURRENT_FRACTION * limit_a, (
            f"current monitor reads {current_a * 1e6:.1f} uA with HV off (limit {limit_a * 1e6:.0f} uA)"
        )


def test_transducer_reads_plausible_pressure(bench: Bench) -> None:
    """Touches the transducer: one reading, with HV off."""
    if bench.transducer is None:
        pytest.skip("the bench file has no [transducer]")
    settings = bench.config.pressure_head
    pressure_pa = bench.transducer.read_pressure_pa()
    assert math.isfinite(pressure_pa)
    low_pa = settings.min_pressure_pa - PRESSURE_MARGIN_PA
    high_pa = settings.max_pressure_pa + PRESSURE_MARGIN_PA
    assert low_pa <= pressure_pa <= high_pa, f"transducer reads {pressure_pa:.0f} Pa"


def test_stage_reports_position_and_flags(bench: Bench) -> None:
    """Touches the stage: `get pos` and `warnings` only; no motion."""
    head = bench.pressure_head
    if not isinstance(head, PressureHead):
        pytest.skip("the pressure head is manual: no stage")
    reply = head.stage.poll()
    flags = head.stage.warnings()
    assert all(len(flag) == 2 and flag.isalpha() for flag in flags)
    assert not [flag for flag in flags if flag.startswith("F")], f"stage fault flags {flags}"
    # The poll shows the highest-priority flag; it must be one of those listed.
    assert reply.warning in flags if flags else reply.warning == "--"
    position_steps = head.stage.position_from_reply(reply)
    if "WR" not in flags:  # without a reference the count is from power-up, anything goes
        s = head.settings
        assert s.min_position_steps <= position_steps <= s.max_position_steps


@pytest.mark.move_stage
def test_stage_moves_a_millimetre_and_back(bench: Bench, bench_clock: Clock) -> None:
    """Touches the stage: homes it if it reports WR (as a run would), then moves 1 mm and back.

    The excursion goes towards the head's zero (less pressure on the membrane), or up
    when already there; if the test fails mid-way the stage is only stopped, never
    driven back (the bench's make_safe policy).
    """
    head = bench.pressure_head
    if not isinstance(head, PressureHead):
        pytest.skip("the pressure head is manual: no stage")
    stage, s = head.stage, head.settings
    flags = stage.warnings()
    assert not [flag for flag in flags if flag.startswith("F")], f"stage fault flags {flags}"
    if "WR" in flags:
        if not s.home_if_needed:
            pytest.skip("stage not homed (WR) and home_if_needed is false: home it, then rerun")
        stage.home()
        stage.wait_until_idle(bench_clock, s.move_timeout_s, s.poll_interval_s)
        assert "WR" not in stage.warnings()
    stage.clear_warnings()
    start_steps = stage.position_steps()
    delta_steps = max(1, round(STAGE_EXCURSION_M / stage.metres_per_step))
    down = start_steps > s.head_zero_steps and start_steps - delta_steps >= s.min_position_steps
    target_steps = start_steps - delta_steps if down else start_steps + delta_steps
    assert s.min_position_steps <= target_steps <= s.max_position_steps, "no room for a 1 mm excursion"
    for goal_steps in (target_steps, start_steps):
        stage.move_abs_steps(goal_steps)
        final = stage.wait_until_idle(bench_clock, s.move_timeout_s, s.poll_interval_s)
        assert not final.has_warning, f"move to {goal_steps} steps ended with {final}"
        assert abs(stage.position_from_reply(final) - goal_steps) <= s.position_tolerance_steps


def test_camera_delivers_a_frame_with_timestamp(bench: Bench, bench_clock: Clock) -> None:
    """Touches the camera: two grabs."""
    before_s = bench_clock.now()
    first = bench.camera.grab()
    second = bench.camera.grab()
    after_s = bench_clock.now()
    image = first.image
    assert image.dtype == np.uint8 and image.size > 0 and image.ndim in (2, 3)
    camera = bench.config.camera
    if camera.width is not None:
        assert image.shape[1] == camera.width
    if camera.height is not None:
        assert image.shape[0] == camera.height
    assert before_s <= first.timestamp_s <= second.timestamp_s <= after_s
    assert second.index == first.index + 1


@pytest.mark.energize
def test_low_voltage_tracks_monitor_and_make_safe_discharges(
    bench: Bench, bench_clock: Clock, hv_test_v: float, hv_tolerance_v: float
) -> None:
    """Touches the HV: ramps to --hv-test-v (100 V) at the bench's slew rate, holds 1 s, makes safe.

    The voltage monitor must follow the setpoint within --hv-tolerance-v during the
    hold and fall back to ~0 V after make_safe; output off, level 0 and high-Z are
    checked afterwards (the configuration it started from).
    """
    require_voltage_monitor(bench)
    amplifier = bench.amplifier
    assert hv_test_v <= amplifier.settings.max_output_v
    assert_safe_state(bench)
    readings_v: list[float] = []
    currents_a: list[float] = []
    try:
        amplifier.enable()
        previous_v = 0.0
        for point_v in ramp_points(0.0, hv_test_v, RAMP_STEP_V):
            amplifier.set_voltage_v(point_v)
            bench_clock.sleep((point_v - previous_v) / amplifier.settings.slew_rate_v_per_s)
            previous_v = point_v
        settled_v = wait_until(
            bench_clock, read_monitor(bench), lambda v: abs(v - hv_test_v) <= hv_tolerance_v, SETTLE_TIMEOUT_S
        )
        assert abs(settled_v - hv_test_v) <= hv_tolerance_v, (
            f"monitor reads {settled_v:.1f} V {SETTLE_TIMEOUT_S} s after a ramp to {hv_test_v:g} V"
        )
        end_s = bench_clock.now() + HOLD_S
        while bench_clock.now() < end_s:
            readings_v.append(read_monitor(bench)())
            current_a = amplifier.measured_current_a()
            if current_a is not None:
                currents_a.append(current_a)
            bench_clock.sleep(MONITOR_POLL_S)
    finally:
        failures = bench.make_safe()
    assert failures == []
    worst_v = max(readings_v, key=lambda v: abs(v - hv_test_v))
    assert abs(worst_v - hv_test_v) <= hv_tolerance_v, f"monitor read {worst_v:.1f} V at {hv_test_v:g} V"
    assert all(abs(i) < amplifier.settings.current_limit_a for i in currents_a)
    after_v = wait_until(bench_clock, read_monitor(bench), lambda v: abs(v) <= hv_tolerance_v, DISCHARGE_TIMEOUT_S)
    assert abs(after_v) <= hv_tolerance_v, f"monitor still reads {after_v:.1f} V after make_safe"
    assert_safe_state(bench)


def read_monitor(bench: Bench) -> Callable[[], float]:
    """Return a reader of the voltage monitor in V (the bench has one: checked by the caller)."""

    def read() -> float:
        volts = bench.amplifier.measured_voltage_v()
        assert volts is not None and math.isfinite(volts)
        return volts

    return read
