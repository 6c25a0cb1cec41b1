"""Every driver against its simulator through the real stacks (pyvisa @py TCPIP SOCKET, pyserial
socket://), the 50 ohm trap on the plant, and every fault kind ending in a clear driver error."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
import pyvisa

from dea_bench.bench.config import BenchConfig
from dea_bench.bench.open import Bench, open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError, InstrumentTimeout
from dea_bench.model.membrane import Membrane
from dea_bench.vision import measure_frame

SPECIMEN = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
PRESSURE_PA = 1370.0


FAULT_TIMEOUT_S = 0.15  # wall time a timed-out instrument costs per command
TIMEOUT_S = 2.0  # everyone else: generous, so a loaded machine does not fail the test


def bench_config(faults: list[dict] | None = None, **sim_fields) -> BenchConfig:
    faulty = {f.get("instrument") for f in faults or [] if f["kind"] == "timeout"}

    def timeout_s(name: str) -> float:
        return FAULT_TIMEOUT_S if name in faulty else TIMEOUT_S

    return BenchConfig.model_validate(
        {
            "function_generator": {"timeout_s": timeout_s("function_generator")},
            "amplifier": {
                "voltage_monitor": {"channel": 101, "volts_per_kv": 2.0},
                "current_monitor": {"channel": 102, "volts_per_ua": 0.05},
            },
            "meter": {"timeout_s": timeout_s("meter")},
            "pressure_head": {"timeout_s": timeout_s("pressure_head"), "poll_interval_s": 0.5},
            "transducer": {"timeout_s": timeout_s("transducer"), "unit": "kPa"},
            "camera": {"width": 640, "height": 480},
            "simulation": {"faults": faults or [], "camera": {"metres_per_pixel": 60e-6}, **sim_fields},
        }
    )


@pytest.fixture()
def clock() -> VirtualClock:
    return VirtualClock()


def opened(config: BenchConfig, clock: VirtualClock) -> Iterator[Bench]:
    bench = open_bench(config, clock, SPECIMEN)
    try:
        yield bench
    finally:
        bench.make_safe()
        bench.close()


@pytest.fixture()
def bench(clock: VirtualClock) -> Iterator[Bench]:
    yield from opened(bench_config(), clock)


def test_open_configures_the_generator_for_high_z(bench: Bench) -> None:
    channel = bench.sim.generator.channels[bench.generator.channel]
    assert math.isinf(channel.load_ohm) and channel.shape == "DC" and not channel.output_on
    gain = bench.config.amplifier.gain_v_per_v
    assert channel.limit_high_v == pytest.approx(bench.config.amplifier.max_output_v / gain)


def test_hv_setpoint_reaches_the_plant_and_the_monitors_read_it(bench: Bench, clock: VirtualClock) -> None:
    plant, amplifier = bench.plant, bench.amplifier
    amplifier.set_voltage_v(2500.0)
    amplifier.enable()
    clock.sleep(amplifier.ramp_time_s(0.0, 2500.0) + 0.1)
    assert plant.hv_output_v == pytest.approx(2500.0)
    noise_v = plant.settings.sim.monitor_noise_v
    assert amplifier.measured_voltage_v() == pytest.approx(2500.0, abs=6 * noise_v / 2.0 * 1e3)
    leak_a = 2500.0 / plant.settings.leakage_resistance_ohm
    assert amplifier.measured_current_a() == pytest.approx(leak_a, abs=6 * noise_v / 0.05 * 1e-6)
    bench.make_safe()
    assert not plant.hv_output_enabled
    clock.sleep(1.0)
    assert plant.hv_output_v == 0.0


def test_the_50_ohm_trap_doubles_the_amplifier_input(bench: Bench, clock: VirtualClock) -> None:
    """Another client resets the generator (50 ohm again) and sets a level: the HV doubles,
    and the driver refuses to switch on until the load reads high-Z again."""
    plant, gain = bench.plant, bench.config.amplifier.gain_v_per_v
    rm = pyvisa.ResourceManager("@py")
    other = rm.open_resource(
        bench.sim.addresses["function_generator"], read_termination="\n", write_termination="\n", timeout=2000
    )
    try:
        level_v = 2.0
        other.query(f"*RST;:SOUR1:FUNC DC;:SOUR1:VOLT:OFFS {level_v};:OUTP1 ON;*OPC?")
        clock.sleep(5.0)
        assert plant.amplifier_input_v == pytest.approx(2 * level_v)
        assert plant.hv_output_v == pytest.approx(2 * level_v * gain)
        assert bench.amplifier.measured_voltage_v() == pytest.approx(2 * level_v * gain, rel=0.01)
        other.query("OUTP1 OFF;*OPC?")
    finally:
        other.close()  # not rm.close(): pyvisa shares the @py library and would close the driver's session too
    with pytest.raises(InstrumentError, match="high-Z"):
        bench.amplifier.enable()
    assert not plant.hv_output_enabled
    bench.amplifier.configure()  # what the driver does after any *RST
    bench.amplifier.set_voltage_v(1000.0)
    bench.amplifier.enable()
    clock.sleep(1.0)
    assert plant.amplifier_input_v == pytest.approx(1000.0 / gain)


def test_pressure_head_and_transducer(bench: Bench, clock: VirtualClock) -> None:
    plant = bench.plant
    commanded_pa = bench.pressure_head.set_pressure_pa(PRESSURE_PA, clock)  # homes first (WR)
    assert commanded_pa == pytest.approx(PRESSURE_PA, abs=0.01)
    assert plant.pressure_pa == pytest.approx(commanded_pa)
    assert bench.transducer.read_pressure_pa() == pytest.approx(
        plant.pressure_pa, abs=6 * plant.settings.sim.pressure_noise_pa
    )


def test_camera_frames_measure_the_true_apex(bench: Bench, clock: VirtualClock) -> None:
    bench.pressure_head.set_pressure_pa(PRESSURE_PA, clock)
    frame = bench.camera.grab()
    assert frame.image.shape == (480, 640) and frame.timestamp_s == clock.now()
    measured = measure_frame(frame.image, pipe_radius_m=SPECIMEN.radius_m)
    assert measured.quality == "ok"
    assert measured.apex_deflection_m == pytest.approx(bench.plant.apex_m, abs=3 * 60e-6)


# ---- faults: each ends in a clear error at the driver ---------------------------------------


@pytest.mark.parametrize(
    "instrument, call, error",
    [
        ("function_generator", lambda b, c: b.generator.level_v(), InstrumentTimeout),
        ("meter", lambda b, c: b.amplifier.measured_voltage_v(), InstrumentTimeout),
        ("pressure_head", lambda b, c: b.pressure_head.set_pressure_pa(PRESSURE_PA, c), InstrumentTimeout),
        ("transducer", lambda b, c: b.transducer.read_pressure_pa(), InstrumentTimeout),
    ],
)
def test_timeout_fault(clock: VirtualClock, instrument: str, call, error: type) -> None:
    faults = [{"kind": "timeout", "after_s": 1.0, "instrument": instrument}]
    for bench in opened(bench_config(faults), clock):
        clock.sleep(1.0)
        with pytest.raises(error, match="did not answer|timed out|timeout|no reply"):
            call(bench, clock)


@pytest.mark.parametrize(
    "instrument, call",
    [
        ("function_generator", lambda b, c: b.generator.level_v()),
        ("meter", lambda b, c: b.amplifier.measured_current_a()),
        ("pressure_head", lambda b, c: b.pressure_head.set_pressure_pa(PRESSURE_PA, c)),
        ("transducer", lambda b, c: b.transducer.read_pressure_pa()),
    ],
)
def test_garbled_fault(clock: VirtualClock, instrument: str, call) -> None:
    faults = [{"kind": "garbled", "after_s": 1.0, "instrument": instrument}]
    for bench in opened(bench_config(faults), clock):
        clock.sleep(1.0)
        with pytest.raises(InstrumentError, match="garbled|not a number|cannot parse|unexpected"):
            call(bench, clock)


@pytest.mark.parametrize(
    "instrument, call",
    [
        ("pressure_head", lambda b, c: b.pressure_head.set_pressure_pa(PRESSURE_PA, c)),
        ("transducer", lambda b, c: b.transducer.read_pressure_pa()),
    ],
)
def test_serial_disconnect_fault(clock: VirtualClock, instrument: str, call) -> None:
    faults = [{"kind": "serial_disconnect", "after_s": 1.0, "instrument": instrument}]
    for bench in opened(bench_config(faults), clock):
        clock.sleep(1.0)
        with pytest.raises(InstrumentError) as info:
            call(bench, clock)
        assert not isinstance(info.value, InstrumentTimeout)  # a dropped line, not a slow one


def test_camera_loss_fault(clock: VirtualClock) -> None:
    faults = [{"kind": "camera_loss", "after_commands": 1, "instrument": "camera"}]
    for bench in opened(bench_config(faults), clock):
        bench.camera.grab()
        with pytest.raises(InstrumentError, match="no frame"):
            bench.camera.grab()


def test_breakdown_fault_shows_on_the_monitors(clock: VirtualClock) -> None:
    faults = [{"kind": "breakdown", "at_voltage": "2kV"}]
    for bench in opened(bench_config(faults), clock):
        bench.pressure_head.set_pressure_pa(PRESSURE_PA, clock)
        bench.amplifier.set_voltage_v(3000.0)
        bench.amplifier.enable()
        clock.sleep(bench.amplifier.ramp_time_s(0.0, 2000.0) + 0.05)
        limit_a = bench.config.amplifier.current_limit_a
        assert bench.amplifier.measured_current_a() > limit_a  # the spike, over the limit
        assert bench.amplifier.measured_voltage_v() < 0.05 * 2000.0  # HV collapsed
        clock.sleep(2.0)
        assert bench.transducer.read_pressure_pa() == pytest.approx(0.0, abs=10.0)  # ruptured
        frame = bench.camera.grab()
        assert measure_frame(frame.image, pipe_radius_m=SPECIMEN.radius_m).quality == "no_dome"


def test_leak_fault_shows_on_the_transducer(clock: VirtualClock) -> None:
    rate = 4.0
    faults = [{"kind": "leak", "after_s": 500.0, "leak_rate_pa_per_s": rate}]
    for bench in opened(bench_config(faults, pressure_noise_pa=0.0), clock):
        commanded_pa = bench.pressure_head.set_pressure_pa(PRESSURE_PA, clock)
        clock.sleep(500.0 - clock.now() + 50.0)
        assert bench.transducer.read_pressure_pa() == pytest.approx(commanded_pa - 50.0 * rate, abs=0.01)
        assert bench.pressure_head.commanded_pressure_pa == commanded_pa  # the head does not know


def test_rupture_fault_leaves_no_dome(clock: VirtualClock) -> None:
    faults = [{"kind": "rupture", "after_s": 500.0}]
    for bench in opened(bench_config(faults), clock):
        bench.pressure_head.set_pressure_pa(PRESSURE_PA, clock)
        before = measure_frame(bench.camera.grab().image, pipe_radius_m=SPECIMEN.radius_m)
        assert before.quality == "ok"
        clock.sleep(501.0 - clock.now())
        after = measure_frame(bench.camera.grab().image, pipe_radius_m=SPECIMEN.radius_m)
        assert after.quality == "no_dome"
        assert bench.transducer.read_pressure_pa() == pytest.approx(0.0, abs=10.0)
