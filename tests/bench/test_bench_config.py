import math
import threading
from pathlib import Path

import pytest

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.open import Bench, HvOffUnverified, open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError
from dea_bench.simulators.config import FaultSpec, SimulationConfig

BENCHES = Path(__file__).resolve().parents[2] / "benches"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bench.toml"
    path.write_text(text)
    return path


def problems_of(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_bench(path)
    return info.value.problems


# -- the schema -----------------------------------------------------------------------


def test_no_file_is_the_built_in_simulated_bench_with_monitors():
    config = load_bench(None)
    assert config.simulated and isinstance(config.simulation, SimulationConfig)
    assert config.meter is not None and config.transducer is not None
    assert config.amplifier.voltage_monitor is not None and config.amplifier.current_monitor is not None
    assert config.amplifier.max_output_v == 3000.0
    assert config.problems() == []


def test_the_example_bench_files_load():
    # The real example's addresses are placeholders (tests/bench/test_real_bench_addresses.py).
    config = load_bench(BENCHES / "simulated.toml")
    assert config.simulated
    assert config.amplifier.max_output_v == 3000.0


def test_units_are_parsed_to_si(tmp_path):
    config = load_bench(
        write(
            tmp_path,
            """
[amplifier]
max_output_v = "2.5kV"
slew_rate_v_per_s = "2kV/s"
current_limit_a = "200uA"
[pressure_head]
metres_per_step = "0.5um"
max_pressure_pa = "1.5kPa"
settle_time_s = "2min"
[simulation]
""",
        )
    )
    amp, head = config.amplifier, config.pressure_head
    assert (amp.max_output_v, amp.slew_rate_v_per_s) == (2500.0, 2000.0)
    assert amp.current_limit_a == pytest.approx(200e-6)
    assert head.metres_per_step == pytest.approx(0.5e-6) and head.max_pressure_pa == 1500.0
    assert head.settle_time_s == 120.0


def test_above_3kv_is_refused_naming_field_and_value(tmp_path):
    problems = problems_of(write(tmp_path, '[amplifier]\nmax_output_v = "5kV"\n[simulation]\n'))
    assert len(problems) == 1
    assert "bench.toml: amplifier.max_output_v = '5kV'" in problems[0]
    assert "allow_above_3kv" in problems[0]


def test_above_3kv_allowed_explicitly(tmp_path):
    config = load_bench(write(tmp_path, '[amplifier]\nallow_above_3kv = true\nmax_output_v = "5kV"\n[simulation]\n'))
    assert config.amplifier.max_output_v == 5000.0


def test_a_gain_too_low_for_the_generator_range_is_refused(tmp_path):
    # 3 kV at 200 V/V needs 15 V from the generator: more than its 10 V into high-Z.
    problems = problems_of(write(tmp_path, "[amplifier]\ngain_v_per_v = 200.0\n[simulation]\n"))
    assert any("max_output_v" in p and "15 V" in p for p in problems)


def test_every_problem_is_listed_at_once(tmp_path):
    problems = problems_of(
        write(
            tmp_path,
            """
[amplifier]
max_output_v = "3 kPa"
gain_v_per_v = -5
colour = "red"
[pressure_head]
mode = "hydraulic"
[transducer]
unit = "furlong"
[simulation]
""",
        )
    )
    text = "\n".join(problems)
    assert "amplifier.max_output_v = '3 kPa'" in text
    assert "amplifier.gain_v_per_v = -5" in text
    assert "amplifier.colour: unknown field" in text
    assert "pressure_head.mode = 'hydraulic'" in text
    assert "transducer.unit = 'furlong'" in text
    assert all(p.startswith(str(tmp_path / "bench.toml")) for p in problems)


def test_camera_hints_for_the_vision_are_parsed_with_units(tmp_path):
    config = load_bench(
        write(
            tmp_path,
            "[camera]\nwidth = 1920\nheight = 1080\nroi_px = [100, 50, 1800, 1000]\n"
            'rim_row_px = 760.5\ntilt_rad = -0.004\nmetres_per_pixel = "25.4um"\n[simulation]\n',
        )
    )
    camera = config.camera
    assert camera.roi_px == [100, 50, 1800, 1000] and camera.rim_row_px == 760.5 and camera.tilt_rad == -0.004
    assert camera.metres_per_pixel == pytest.approx(25.4e-6)


def test_the_cameras_elevation_distance_and_tone_curve_are_hints_too(tmp_path):
    config = load_bench(
        write(tmp_path, '[camera]\nelevation_rad = -0.05\ndistance_m = "250mm"\ngamma = 2.2\n[simulation]\n')
    )
    camera = config.camera
    assert camera.elevation_rad == -0.05 and camera.distance_m == pytest.approx(0.25) and camera.gamma == 2.2
    from dea_bench.vision.hints import resolve_hints

    hints = resolve_hints(camera)
    assert (hints.elevation_rad, hints.distance_m, hints.gamma) == (-0.05, pytest.approx(0.25), 2.2)


@pytest.mark.parametrize(
    "lines, field",
    [
        ("elevation_rad = 0.9", "camera.elevation_rad"),
        ("gamma = 4", "camera.gamma"),
        ('distance_m = "-1m"', "camera.distance_m"),
        ("roi_px = [0, 0, 10, 10]", "camera.roi_px"),
        ("roi_px = [0, 0, 100]", "camera.roi_px"),
        ("width = 640\nroi_px = [0, 0, 700, 400]", "camera.roi_px"),
        ("tilt_rad = 0.01", "camera.tilt_rad"),
        ('metres_per_pixel = "-2um"', "camera.metres_per_pixel"),
        ("rim_row_px = 500\ntilt_rad = 1.2", "camera.tilt_rad"),
    ],
)
def test_bad_camera_hints_are_refused_naming_the_field(tmp_path, lines, field):
    problems = problems_of(write(tmp_path, f"[camera]\n{lines}\n[simulation]\n"))
    assert any(field in problem for problem in problems), problems


def test_the_cameras_lens_is_read_as_calibrate_camera_prints_it(tmp_path):
    lines = "width = 1280\nheight = 960\nfx_px = 1100.5\ncy_px = 470.25\nk1 = -0.2\nk2 = 0.05\np1 = 0.001\n"
    config = load_bench(write(tmp_path, f"[camera]\n{lines}[simulation]\n"))
    lens = config.camera.lens(1280, 960)
    assert lens is not None and (lens.fx_px, lens.fy_px, lens.cx_px, lens.cy_px) == (1100.5, 1100.5, 639.5, 470.25)
    assert (lens.k1, lens.k2, lens.p1, lens.p2, lens.k3) == (-0.2, 0.05, 0.001, 0.0, 0.0)
    from dea_bench.vision.hints import lens_of, resolve_hints

    hints = resolve_hints(config.camera)
    assert hints.lens_size_px == (1280, 960) and lens_of(hints, 1280, 960) == lens
    with pytest.raises(ValueError, match="calibrated on 1280x960 frames, this frame is 640x480"):
        lens_of(hints, 640, 480)


@pytest.mark.parametrize(
    "lines, problem",
    [
        ("k1 = -0.2", "camera.k1 = -0.2: a lens is calibrated for one frame size; give camera.width"),
        ("width = 1280\nheight = 960\nk1 = -0.2", "camera.k1 = -0.2: the distortion coefficients are in units"),
        ("width = 1280\nheight = 960\nfx_px = 900\ncx_px = 1500\nk1 = -0.1", "camera.cx_px = 1500.0: the principal"),
        ("width = 1280\nheight = 960\nfx_px = 900\nk1 = 0.6\nk2 = -3", "camera.k1 = 0.6: the lens model folds over"),
        ("k1 = 80", "camera.k1 = 80: must be at most 50"),
        ("p2 = 1.5", "camera.p2 = 1.5: must be at most 1"),
        ("fx_px = 0.5", "camera.fx_px = 0.5: must be at least 1"),
        ('k3 = "big"', "camera.k3 = 'big': not a number"),
    ],
)
def test_an_impossible_lens_is_refused_naming_file_field_and_value(tmp_path, lines, problem):
    path = write(tmp_path, f"[camera]\n{lines}\n[simulation]\n")
    problems = problems_of(path)
    assert any(line.startswith(f"{path}: {problem}") for line in problems), problems


def test_the_simulated_cameras_own_lens_is_checked_at_the_cameras_size(tmp_path):
    path = write(tmp_path, "[simulation.camera]\nfx_px = 900\nk1 = 0.6\nk2 = -3\n")
    says = "simulation.camera.k1 = 0.6: the lens model folds over within the 1280x960"
    assert any(says in problem for problem in problems_of(path))


@pytest.mark.parametrize("value", ["nan", "inf", "-3.0"])
def test_nan_inf_and_negative_voltages_are_refused(tmp_path, value):
    problems = problems_of(write(tmp_path, f"[amplifier]\nmax_output_v = {value}\n[simulation]\n"))
    assert any("amplifier.max_output_v" in p for p in problems)


def test_a_real_bench_needs_every_address(tmp_path):
    problems = problems_of(write(tmp_path, "[meter]\n[transducer]\n"))
    for field in ("function_generator.address", "meter.address", "pressure_head.address", "transducer.address"):
        assert any(field in p and "required for a real bench" in p for p in problems), field


def test_a_manual_head_needs_no_address_but_cannot_be_simulated(tmp_path):
    config = load_bench(
        write(
            tmp_path,
            '[function_generator]\naddress = "TCPIP0::1.2.3.4::5025::SOCKET"\n[pressure_head]\nmode = "manual"\n',
        )
    )
    assert config.pressure_head.mode == "manual"
    problems = problems_of(write(tmp_path, '[pressure_head]\nmode = "manual"\n[simulation]\n'))
    assert any("pressure_head.mode" in p for p in problems)


def test_a_monitor_needs_a_meter(tmp_path):
    problems = problems_of(write(tmp_path, "[amplifier.current_monitor]\nvolts_per_ua = 0.1\n[simulation]\n"))
    assert any("amplifier.current_monitor" in p and "[meter]" in p for p in problems)


def test_pressure_and_travel_ranges_must_be_ordered(tmp_path):
    problems = problems_of(
        write(
            tmp_path,
            "[pressure_head]\nmin_pressure_pa = 500\nmax_pressure_pa = 100\n"
            "min_position_steps = 10\nmax_position_steps = 5\n[simulation]\n",
        )
    )
    assert any("pressure_head.max_pressure_pa = 100" in p for p in problems)
    assert any("pressure_head.max_position_steps = 5" in p for p in problems)


def test_the_reservoir_diameter_is_a_length_and_absent_means_a_level_that_does_not_move(tmp_path):
    assert load_bench(write(tmp_path, "[simulation]\n")).pressure_head.reservoir_diameter is None
    for text, metres in (('"36mm"', 0.036), ('"11.3 mm"', 0.0113), ('"0.1m"', 0.1)):
        config = load_bench(write(tmp_path, f"[pressure_head]\nreservoir_diameter = {text}\n[simulation]\n"))
        assert config.pressure_head.reservoir_diameter == pytest.approx(metres, rel=1e-12)


@pytest.mark.parametrize(
    "value, says",
    [
        ("36", "bare number"),  # 36 m or 36 mm: the unit is required, as for every length
        ('"36"', "bare number"),
        ('"0mm"', "reservoir_diameter"),
        ('"-36mm"', "reservoir_diameter"),
        ('"1mm"', "reservoir_diameter"),  # a capillary, not a reservoir
        ('"5m"', "reservoir_diameter"),  # no bench carries a 5 m tank on a stage
        ('"nan mm"', "reservoir_diameter"),
        ('"inf"', "reservoir_diameter"),
        ('"36kPa"', "unit"),
    ],
)
def test_a_bad_reservoir_diameter_is_refused_naming_field_and_value(tmp_path, value, says):
    problems = problems_of(write(tmp_path, f"[pressure_head]\nreservoir_diameter = {value}\n[simulation]\n"))
    assert len(problems) == 1
    assert "pressure_head.reservoir_diameter" in problems[0] and says in problems[0], problems


def test_simulation_faults_are_validated_through_the_bench_file(tmp_path):
    problems = problems_of(write(tmp_path, '[simulation]\n[[simulation.faults]]\nkind = "leak"\nafter_s = 5\n'))
    assert any("simulation.faults.0" in p and "leak_rate_pa_per_s" in p for p in problems)


# -- the open bench ---------------------------------------------------------------------


def sim_config(**simulation) -> BenchConfig:
    base = load_bench(None)
    return base.model_copy(update={"simulation": SimulationConfig(**simulation)})


def test_open_the_simulated_bench_through_the_real_stacks():
    clock = VirtualClock()
    with open_bench(load_bench(None), clock) as bench:
        assert bench.generator.configured
        assert bench.generator.identity.model == "AFG3022C"
        assert bench.generator.load_impedance_ohm() >= 9.9e37  # the trap was disarmed
        assert bench.plant is not None and bench.sim is not None
        bench.pressure_head.set_pressure_pa(1000.0, clock)
        assert bench.transducer.read_pressure_pa() == pytest.approx(1000.0, abs=10.0)
        bench.amplifier.set_voltage_v(1500.0)
        bench.amplifier.enable()
        clock.sleep(1.0)
        assert bench.plant.hv_output_v == pytest.approx(1500.0, rel=1e-3)  # 1x, not 2x: high-Z
        assert bench.amplifier.measured_voltage_v() == pytest.approx(1500.0, abs=20.0)
        frame = bench.camera.grab()
        assert frame.image.size > 0 and frame.timestamp_s == clock.now()
        assert bench.make_safe() == []
        clock.sleep(1.0)
        assert bench.plant.hv_output_v == pytest.approx(0.0, abs=1e-6)
        assert not bench.generator.output_enabled()
        assert bench.make_safe() == []  # idempotent
    assert bench.sim._stopped


def with_generator_timeout(config: BenchConfig, timeout_s: float) -> BenchConfig:
    generator = config.function_generator.model_copy(update={"timeout_s": timeout_s})
    return config.model_copy(update={"function_generator": generator})


def test_bench_make_safe_goes_on_after_the_generator_stops_answering():
    fault = FaultSpec(kind="timeout", instrument="function_generator", after_s=10.0)
    clock = VirtualClock()
    with open_bench(with_generator_timeout(sim_config(faults=[fault]), 0.1), clock) as bench:
        bench.amplifier.set_voltage_v(500.0)
        clock.sleep(20.0)  # the generator goes silent
        with pytest.raises(InstrumentError, match="function generator"):
            bench.amplifier.set_voltage_v(600.0)
        failures = bench.make_safe()
        assert failures and all("function generator" in str(f) for f in failures)
        # The stage after the generator was still reached, and still answers.
        assert bench.pressure_head.stage.position_steps() >= 0


def test_opening_against_a_silent_generator_fails_cleanly_and_stops_the_simulators():
    fault = FaultSpec(kind="timeout", instrument="function_generator", after_commands=0)
    threads_before = threading.active_count()
    with pytest.raises(InstrumentError, match=r"function generator: no reply to '\*IDN\?'"):
        open_bench(with_generator_timeout(sim_config(faults=[fault]), 0.1), VirtualClock())
    assert threading.active_count() == threads_before  # every simulator thread was joined


class _Device:
    def __init__(self, log: list, name: str, fail: bool = False) -> None:
        self.log, self.name, self.fail = log, name, fail

    def make_safe(self) -> None:
        self.log.append(self.name)
        if self.fail:
            raise InstrumentError(f"{self.name} failed")

    def close(self) -> None:
        self.log.append(f"close {self.name}")


class _Generator(_Device):
    def __init__(self, log: list, reads_on: bool = False) -> None:
        super().__init__(log, "generator")
        self.reads_on = reads_on

    def output_enabled(self) -> bool:
        return self.reads_on


class _Amplifier(_Device):
    off_path = "generator"

    def output_reads_off(self) -> bool:
        return not self.generator.output_enabled()

    def __init__(self, log: list, generator: _Generator, fail: bool) -> None:
        super().__init__(log, "amplifier", fail)
        self.generator = generator
        self.settings = load_bench(None).amplifier.settings()

    def measured_voltage_v(self) -> float:
        return 0.0


def _fake_bench(log: list, *, generator_reads_on: bool = False) -> Bench:
    generator = _Generator(log, reads_on=generator_reads_on)
    return Bench(
        config=load_bench(None),
        generator=generator,  # type: ignore[arg-type]
        amplifier=_Amplifier(log, generator, fail=True),  # type: ignore[arg-type]
        meter=None,
        pressure_head=_Device(log, "pressure head", fail=True),  # type: ignore[arg-type]
        transducer=None,
        camera=_Device(log, "camera"),  # type: ignore[arg-type]
        clock=VirtualClock(),
    )


def test_bench_make_safe_order_and_guarding():
    log: list = []
    bench = _fake_bench(log)
    failures = bench.make_safe()
    assert log == ["amplifier", "generator", "pressure head", "camera"]
    # The amplifier's make_safe raised, but the generator reads off and the monitor 0 V:
    # HV off is verified by what is read back, and the error is kept as evidence.
    assert [str(f) for f in failures] == ["pressure head failed"]
    assert bench.last_hv_off is not None and bench.last_hv_off.verified
    assert "amplifier failed" in bench.last_hv_off.attempts[0].errors[0]
    log.clear()
    with bench:
        pass
    assert log[:4] == ["amplifier", "generator", "pressure head", "camera"]  # exit: safe first
    assert log[4:] == ["close generator", "close pressure head", "close camera"]
    bench.close()
    assert len(log) == 7  # closing twice does nothing


def test_bench_make_safe_reports_hv_off_unverified_and_still_reaches_the_others():
    log: list = []
    bench = _fake_bench(log, generator_reads_on=True)  # no interlock: no second path
    failures = bench.make_safe()
    assert log == ["amplifier", "generator", "pressure head", "camera"]
    assert isinstance(failures[0], HvOffUnverified) and "NOT verified" in str(failures[0])
    assert bench.last_hv_off is not None and not bench.last_hv_off.verified


def test_a_real_bench_that_cannot_be_reached_fails_clearly(tmp_path):
    config = load_bench(
        write(
            tmp_path,
            """
[function_generator]
address = "TCPIP0::127.0.0.1::1::SOCKET"
timeout_s = 0.1
[pressure_head]
mode = "manual"
""",
        )
    )
    with pytest.raises(InstrumentError, match="function generator"):
        open_bench(config, VirtualClock(), ask=lambda prompt: "yes")


def test_max_output_is_finite_everywhere():
    assert math.isfinite(load_bench(None).amplifier.max_output_v)


def with_short_timeout(config: BenchConfig, instrument: str) -> BenchConfig:
    """A short wall-clock timeout on the faulted instrument only (a timeout fault then costs
    0.5 s); the others keep theirs, so a loaded machine cannot make them time out at open."""
    section = getattr(config, instrument)
    return config.model_copy(update={instrument: section.model_copy(update={"timeout_s": 0.5})})


@pytest.mark.parametrize(
    "kind, instrument, read, error",
    [
        ("garbled", "meter", lambda b: b.amplifier.measured_voltage_v(), r"meter: garbled reply to 'MEASure"),
        ("garbled", "transducer", lambda b: b.transducer.read_pressure_pa(), r"transducer: garbled reply to 'A'"),
        ("garbled", "pressure_head", lambda b: b.pressure_head.stage.poll(), r"stage: garbled reply to '/1 get pos'"),
        (
            "garbled",
            "function_generator",
            lambda b: b.generator.output_enabled(),
            r"garbled reply to 'OUTPut1:STATe\?'",
        ),
        ("timeout", "transducer", lambda b: b.transducer.read_pressure_pa(), r"transducer: no reply to 'A'"),
        ("timeout", "meter", lambda b: b.amplifier.measured_current_a(), r"meter: no reply to 'MEASure"),
        ("serial_disconnect", "pressure_head", lambda b: b.pressure_head.stage.poll(), r"pressure-head stage"),
        ("serial_disconnect", "transducer", lambda b: b.transducer.read_pressure_pa(), r"transducer"),
    ],
)
def test_each_instrument_fault_ends_in_a_clear_driver_error(kind, instrument, read, error):
    fault = FaultSpec(kind=kind, instrument=instrument, after_s=1.0)
    clock = VirtualClock()
    with open_bench(with_short_timeout(sim_config(faults=[fault]), instrument), clock) as bench:
        read(bench)  # answers normally before the fault
        clock.sleep(2.0)
        with pytest.raises(InstrumentError, match=error):
            read(bench)


def test_a_failure_late_in_opening_makes_safe_and_closes_what_was_opened(monkeypatch):
    import dea_bench.bench.registry as bench_module
    from dea_bench.drivers.function_generator import AFG3000

    calls = []
    real_make_safe, real_close = AFG3000.make_safe, AFG3000.close
    monkeypatch.setattr(AFG3000, "make_safe", lambda self: calls.append("make_safe") or real_make_safe(self))
    monkeypatch.setattr(AFG3000, "close", lambda self: calls.append("close") or real_close(self))

    def broken_transducer(*args, **kwargs):
        raise InstrumentError("transducer: not there")

    monkeypatch.setattr(bench_module, "PressureTransducer", broken_transducer)
    threads_before = threading.active_count()
    with pytest.raises(InstrumentError, match="not there"):
        open_bench(load_bench(None), VirtualClock())
    assert calls == ["make_safe", "close"]
    assert threading.active_count() == threads_before
