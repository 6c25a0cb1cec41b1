"""The AFG3000 driver's waveforms (sine, square with duty, ramp/triangle, bursts) against the
simulated AFG3022C; the spike a naive shape change makes and the driver's order that avoids
it, read from the plant's true HV output; and an instrument reset mid-test caught by read-back."""

from __future__ import annotations

import math
from collections.abc import Iterator
from types import SimpleNamespace

import pytest
from test_driver_function_generator import configure_script

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.function_generator import AFG3000, WaveformSetup
from dea_bench.drivers.transport import Transport, open_transport
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.config import FaultSpec, SimulationConfig
from scripted_transport import ScriptedTransport

LIMIT_V = 6.0  # 3 kV / 500 V/V


def simulated(faults: list[dict] | None = None) -> SimulatedBench:
    config = SimpleNamespace(
        simulation=SimulationConfig(monitor_noise_v=0.0, faults=[FaultSpec(**f) for f in faults or []])
    )
    return start_simulated_bench(config, VirtualClock())


@pytest.fixture()
def sim() -> Iterator[SimulatedBench]:
    bench = simulated()
    yield bench
    bench.stop()


class LatencyTransport:
    """A transport that costs `latency_s` of bench time per command (a real bus is not instant)
    and samples the plant's true HV output at each millisecond of it. Each write is followed
    by `*OPC?`, so the simulator has acted on it before bench time moves on."""

    def __init__(self, inner: Transport, sim: SimulatedBench, latency_s: float = 0.02) -> None:
        self._inner, self._sim, self._latency_s = inner, sim, latency_s
        self.samples: list[tuple[float, float]] = []

    def wait(self, duration_s: float) -> None:
        plant = self._sim.plant
        for _ in range(round(duration_s / 1e-3)):
            plant.clock.sleep(1e-3)
            self.samples.append((plant.time_s, plant.hv_output_v))

    def write(self, message: str) -> None:
        self._inner.write(message)
        assert self._inner.query("*OPC?") == "1"
        self.wait(self._latency_s)

    def read(self) -> str:
        return self._inner.read()

    def query(self, message: str) -> str:
        reply = self._inner.query(message)
        self.wait(self._latency_s)
        return reply

    def close(self) -> None:
        self._inner.close()

    def max_since(self, t_s: float) -> float:
        return max(v for t, v in self.samples if t >= t_s)


def generator(sim: SimulatedBench, latency_s: float = 0.0) -> tuple[AFG3000, LatencyTransport]:
    inner = open_transport(sim.addresses["function_generator"], name="function generator", timeout_s=2.0)
    transport = LatencyTransport(inner, sim, latency_s)
    gen = AFG3000(transport)
    gen.identify()
    gen.configure_dc(LIMIT_V)
    return gen, transport


def levels_over(sim: SimulatedBench, duration_s: float, n: int) -> list[float]:
    """The amplifier's input (the generator's true output into high-Z) at n instants."""
    plant, out = sim.plant, []
    for _ in range(n):
        plant.clock.sleep(duration_s / n)
        out.append(plant.amplifier_input_v)
    return out


# -- refusals: nothing sent ----------------------------------------------------------


@pytest.mark.parametrize(
    "setup",
    [
        WaveformSetup("SIN", 1.0, 0.0, LIMIT_V + 0.01),  # peak over LIMit:HIGH
        WaveformSetup("SIN", 1.0, -0.1, 2.0),  # the amplifier is positive-only
        WaveformSetup("SIN", 1.0, 0.0, math.nan),
        WaveformSetup("SIN", 1.0, 2.0, 1.0),  # high below low
        WaveformSetup("SIN", 1.0, 1.0, 1.0),  # a constant: that is DC
        WaveformSetup("SIN", 0.0, 0.0, 1.0),
        WaveformSetup("SIN", math.inf, 0.0, 1.0),
        WaveformSetup("RAMP", 1e6, 0.0, 1.0),  # beyond a ramp's 250 kHz
        WaveformSetup("SQU", 1.0, 0.0, 1.0, duty_pct=0.0),
        WaveformSetup("RAMP", 1.0, 0.0, 1.0, symmetry_pct=120.0),
        WaveformSetup("SQU", 1.0, 0.0, 1.0, burst_cycles=0),
        WaveformSetup("SQU", 1.0, 0.0, 1.0, burst_cycles=2_000_000),
        WaveformSetup("PULS", 1.0, 0.0, 1.0),  # not a shape this driver programs
    ],
)
def test_a_setup_outside_the_limit_or_the_ranges_is_refused_and_nothing_is_sent(setup: WaveformSetup) -> None:
    transport = ScriptedTransport(configure_script(LIMIT_V))  # nothing after configure_dc
    gen = AFG3000(transport)
    gen.configure_dc(LIMIT_V)
    with pytest.raises(LimitError, match="nothing sent"):
        gen.configure_waveform(setup)
    transport.assert_all_used()


def test_a_waveform_before_configure_dc_is_refused_and_nothing_is_sent() -> None:
    transport = ScriptedTransport([])
    with pytest.raises(InstrumentError, match="configure_dc"):
        AFG3000(transport).configure_waveform(WaveformSetup("SIN", 1.0, 0.0, 1.0))


def test_set_level_is_refused_while_a_waveform_is_set(sim: SimulatedBench) -> None:
    gen, _ = generator(sim)
    gen.configure_waveform(WaveformSetup("SIN", 1.0, 0.0, 1.0))
    with pytest.raises(InstrumentError, match="not DC"):
        gen.set_level_v(1.0)
    gen.configure_dc(LIMIT_V)  # back to DC: the level works again
    gen.set_level_v(1.0)
    assert gen.level_v() == pytest.approx(1.0)


# -- what reaches the amplifier -----------------------------------------------------


def test_a_sine_spans_its_low_and_high_levels_starting_low(sim: SimulatedBench) -> None:
    gen, _ = generator(sim)
    gen.configure_waveform(WaveformSetup("SIN", 1.0, 0.5, 2.5))
    assert not gen.output_enabled()  # left off: on only when asked
    assert sim.plant.amplifier_input_v == 0.0
    gen.set_output(True)
    assert sim.plant.amplifier_input_v == pytest.approx(0.5, abs=0.01)  # phase -90 deg: the low level
    values = levels_over(sim, 1.0, 400)
    assert min(values) == pytest.approx(0.5, abs=1e-3) and max(values) == pytest.approx(2.5, abs=1e-3)
    assert sum(values) / len(values) == pytest.approx(1.5, abs=0.01)
    gen.verify_configuration()
    gen.make_safe()
    assert sim.plant.amplifier_input_v == 0.0


@pytest.mark.parametrize("duty_pct, shape", [(50.0, "SQU"), (25.0, "PULS"), (80.0, "PULS")])
def test_a_square_has_its_duty_cycle(sim: SimulatedBench, duty_pct: float, shape: str) -> None:
    gen, transport = generator(sim)
    setup = WaveformSetup("SQU", 2.0, 0.0, 3.0, duty_pct=duty_pct)
    gen.configure_waveform(setup)
    assert transport.query("SOURce1:FUNCtion:SHAPe?") == shape
    gen.set_output(True)
    values = levels_over(sim, 1.0, 1000)  # two periods
    assert set(round(v, 6) for v in values) == {0.0, 3.0}
    assert sum(v > 1.5 for v in values) / len(values) == pytest.approx(duty_pct / 100.0, abs=0.01)
    gen.verify_configuration()


def test_a_triangle_rises_and_falls_linearly(sim: SimulatedBench) -> None:
    gen, _ = generator(sim)
    gen.configure_waveform(WaveformSetup("RAMP", 1.0, 0.0, 2.0, symmetry_pct=50.0))
    gen.set_output(True)
    values = levels_over(sim, 1.0, 100)
    start = sim.plant.time_s
    # slope 2 f (high - low) = 4 V/s either way: steps of 0.04 V between samples
    steps = [abs(b - a) for a, b in zip(values, values[1:], strict=False)]
    assert max(steps) == pytest.approx(0.04, abs=1e-3)
    assert max(values) == pytest.approx(2.0, abs=0.03) and min(values) == pytest.approx(0.0, abs=0.03)
    assert start > 0


def test_a_triggered_burst_runs_n_cycles_and_rests_at_the_low_level(sim: SimulatedBench) -> None:
    gen, _ = generator(sim)
    gen.configure_waveform(WaveformSetup("SQU", 10.0, 0.2, 2.0, duty_pct=50.0, burst_cycles=3))
    gen.set_output(True)
    assert levels_over(sim, 1.0, 10) == pytest.approx([0.2] * 10)  # waiting for the trigger, low
    plant = sim.plant
    gen.trigger_burst()
    trigger_s = plant.time_s
    levels = []
    for k in range(8):  # half-periods of the 10 Hz square: high, low, x3, then resting low
        plant.clock.sleep(trigger_s + 0.025 + 0.05 * k - plant.time_s)
        levels.append(plant.amplifier_input_v)
    assert levels == pytest.approx([2.0, 0.2] * 3 + [0.2, 0.2])
    gen.verify_configuration()


def test_trigger_burst_is_refused_without_a_burst(sim: SimulatedBench) -> None:
    gen, _ = generator(sim)
    gen.configure_waveform(WaveformSetup("SIN", 1.0, 0.0, 1.0))
    with pytest.raises(InstrumentError, match="no triggered burst"):
        gen.trigger_burst()


# -- what the simulated AFG does on a shape change ------------------------------------


def test_a_shape_change_with_the_output_on_lands_at_the_running_phase(sim: SimulatedBench) -> None:
    """A 1 Hz sine, 0..2 V; a quarter period after its start it is at 1 V rising... the
    shape changes to a sawtooth (RAMP 100 %) at that phase: -1 + 2 x 0.25 = -0.5 of the
    half-swing, 0.5 V, at once; then to DC: the offset, 1 V, at once."""
    _, transport = generator(sim)
    plant = sim.plant
    transport.write("SOUR1:FUNC SIN;FREQ 1;VOLT:HIGH 2;VOLT:LOW 0;:SOUR1:PHAS 0;:OUTP1 ON")
    origin = sim.generator.channels[1].phase_origin_s
    plant.clock.sleep(origin + 2.25 - plant.time_s)
    assert plant.amplifier_input_v == pytest.approx(2.0, abs=1e-6)  # the sine's top
    transport.write("SOUR1:FUNC RAMP;FUNC:RAMP:SYMM 100")
    assert plant.amplifier_input_v == pytest.approx(0.5, abs=1e-6)
    transport.write("SOUR1:FUNC DC")
    assert plant.amplifier_input_v == pytest.approx(1.0, abs=1e-6)


def held_dc_after_a_wave(sim: SimulatedBench, latency_s: float) -> tuple[AFG3000, LatencyTransport]:
    """A 1 Hz 0..4 V square earlier (its 4 Vpp stays programmed), now a held 2 V DC (1 kV)."""
    gen, transport = generator(sim, latency_s)
    gen.configure_waveform(WaveformSetup("SQU", 1.0, 0.0, 4.0))
    gen.configure_dc(LIMIT_V)
    gen.set_level_v(2.0)
    gen.set_output(True)
    transport.wait(1.0)
    assert sim.plant.hv_output_v == pytest.approx(1000.0)
    # Wait until the square's running phase is in its high half (deterministic on the virtual clock).
    origin = sim.generator.channels[1].phase_origin_s
    plant = sim.plant
    plant.clock.sleep(origin + math.ceil(plant.time_s - origin) + 0.05 - plant.time_s)
    return gen, transport


def test_a_naive_switch_from_dc_to_a_square_makes_a_spike(sim: SimulatedBench) -> None:
    """Shape first, levels after, output on throughout: for a moment the square runs with the
    old offset (2 V) and amplitude (4 Vpp), far over both the held 1 kV and the new 0.5 kV."""
    _, transport = held_dc_after_a_wave(sim, latency_s=0.02)
    start = sim.plant.time_s
    for command in ("SOUR1:FUNC SQU", "SOUR1:FREQ 1", "SOUR1:VOLT:LOW 0", "SOUR1:VOLT:HIGH 1"):
        transport.write(command)
    transport.wait(2.0)
    assert transport.max_since(start) > 1000.0 + 100.0  # the spike: 40 ms at 10 kV/s toward 2 kV


def test_the_drivers_switch_from_dc_to_a_square_goes_through_zero(sim: SimulatedBench) -> None:
    gen, transport = held_dc_after_a_wave(sim, latency_s=0.02)
    start = sim.plant.time_s
    gen.configure_waveform(WaveformSetup("SQU", 1.0, 0.0, 1.0))
    assert sim.plant.hv_output_v == 0.0  # off and settled before anything asks for on
    switched = sim.plant.time_s
    gen.set_output(True)
    transport.wait(3.0)
    assert transport.max_since(start) <= 1000.0 + 1e-6  # never above the held level ...
    assert transport.max_since(switched) <= 500.0 + 1e-6  # ... and then never above the new peak
    assert transport.max_since(switched + 1.0) == pytest.approx(500.0)  # the square runs


def test_the_drivers_switch_from_a_wave_to_dc_goes_through_zero(sim: SimulatedBench) -> None:
    gen, transport = generator(sim, latency_s=0.02)
    gen.configure_waveform(WaveformSetup("SIN", 1.0, 0.0, 4.0))
    gen.set_output(True)
    transport.wait(2.3)
    start = sim.plant.time_s
    gen.configure_dc(LIMIT_V)
    assert sim.plant.hv_output_v == 0.0  # off and settled: the sine's last value is gone
    switched = sim.plant.time_s
    gen.set_level_v(0.5)
    gen.set_output(True)
    transport.wait(1.0)
    assert min(v for t, v in transport.samples if start <= t <= switched) == 0.0
    assert transport.max_since(switched) <= 250.0 + 1e-6
    assert sim.plant.hv_output_v == pytest.approx(250.0)


# -- an instrument reset mid-test --------------------------------------------------------


def test_a_reset_fault_needs_the_generator() -> None:
    assert FaultSpec(kind="reset", after_s=1.0).target == "function_generator"
    with pytest.raises(ValueError, match="not allowed"):
        FaultSpec(kind="reset", after_commands=3, instrument="meter")


def test_a_generator_reset_mid_test_is_caught_by_read_back_and_never_re_energized() -> None:
    sim = simulated([{"kind": "reset", "after_s": 10.0}])
    try:
        plant = sim.plant
        gen, transport = generator(sim)
        gen.set_level_v(1.0)
        gen.set_output(True)
        plant.clock.sleep(1.0)
        gen.verify_configuration()  # all as set
        assert plant.hv_output_v == pytest.approx(500.0)
        plant.clock.sleep(10.0)  # the generator resets at 10 s: output off at once
        assert plant.hv_output_v == 0.0
        assert any("reset" in text for _, text in plant.events)
        with pytest.raises(InstrumentError, match="IMPedance.*not high-Z") as info:
            gen.verify_configuration()
        assert "reads off, the driver last switched it on" in str(info.value)
        assert transport.query("SOUR1:FUNC?") == "SIN"  # the *RST defaults
        assert transport.query("OUTP1:STAT?") == "0"
        # No path back to HV without configuring anew: not this driver, nor a reconnect.
        with pytest.raises(InstrumentError, match="configure"):
            gen.set_output(True)
        with pytest.raises(InstrumentError, match="configure_dc"):
            gen.set_level_v(1.0)
        again = AFG3000(open_transport(sim.addresses["function_generator"], name="again", timeout_s=2.0))
        with pytest.raises(InstrumentError, match="configure"):
            again.set_output(True)
        plant.clock.sleep(1.0)
        assert plant.hv_output_v == 0.0
    finally:
        sim.stop()


def test_a_reset_after_commands_acts_before_the_next_command() -> None:
    sim = simulated([{"kind": "reset", "after_commands": 0, "instrument": "function_generator"}])
    try:
        inner = open_transport(sim.addresses["function_generator"], name="g", timeout_s=2.0)
        inner.write("OUTP1:IMP INF")
        assert inner.query("OUTP1:IMP?") == "9.9E+37"  # fired on the first command, not again
        assert len(sim.plant.faults.fired) == 1
    finally:
        sim.stop()


def test_a_reset_while_a_waveform_runs_is_caught_by_read_back() -> None:
    """*RST's sine is a sine too: the levels, the frequency and the load setting give it away."""
    sim = simulated([{"kind": "reset", "after_s": 5.0}])
    try:
        gen, _ = generator(sim)
        gen.configure_waveform(WaveformSetup("SIN", 2.0, 0.0, 3.0))
        gen.set_output(True)
        sim.plant.clock.sleep(1.0)
        gen.verify_configuration()
        sim.plant.clock.sleep(5.0)
        assert sim.plant.hv_output_v == 0.0
        with pytest.raises(InstrumentError) as info:
            gen.verify_configuration()
        text = str(info.value)
        assert "HIGH? reads 0.5" in text and "FREQuency:FIXed? reads 1000000.0" in text and "not high-Z" in text
        assert not gen.configured
    finally:
        sim.stop()
