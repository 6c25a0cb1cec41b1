"""The simulated plant: amplifier, membrane truth, reservoir stage, clocks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.model import neo_hookean as nh
from dea_bench.model import predict, stability
from dea_bench.model.groups import groups, water_group
from dea_bench.model.membrane import Membrane
from dea_bench.simulators import membrane_truth
from dea_bench.simulators import plant as plant_module
from dea_bench.simulators.config import SimulationConfig
from dea_bench.simulators.plant import MembraneState, Plant, PlantSettings

SPECIMEN = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


def make_plant(clock=None, **sim_fields) -> Plant:
    sim = SimulationConfig(**sim_fields)
    settings = PlantSettings.from_bench(type("Cfg", (), {"simulation": sim})(), SPECIMEN)
    return Plant(settings, clock or VirtualClock())


def pressurise(plant: Plant, pressure_pa: float) -> None:
    """Move the reservoir to the head for `pressure_pa` and wait until it is there."""
    s = plant.settings
    plant.stage_home()
    plant.clock.sleep(plant.settings.sim.stage_travel_steps / plant.stage_speed_steps_per_s)
    steps = s.head_zero_steps + round(pressure_pa / (s.water_density_kg_m3 * s.gravity_m_s2 * s.metres_per_step))
    assert plant.stage_move_abs(steps)
    plant.clock.sleep(steps / plant.stage_speed_steps_per_s + 1.0)


def test_amplifier_slews_to_gain_times_input() -> None:
    plant = make_plant(monitor_noise_v=0.0)
    s = plant.settings
    plant.set_generator(2.0, True, math.inf)
    target_v = s.gain_v_per_v * 2.0
    dt = 0.25 * target_v / s.slew_rate_v_per_s
    plant.clock.sleep(dt)
    assert plant.hv_output_v == pytest.approx(s.slew_rate_v_per_s * dt)
    plant.clock.sleep(10 * dt)
    assert plant.hv_output_v == pytest.approx(target_v)
    plant.set_generator(2.0, False, math.inf)
    plant.clock.sleep(20 * dt)
    assert plant.hv_output_v == 0.0


def test_fifty_ohm_setting_doubles_the_input() -> None:
    plant = make_plant()
    plant.set_generator(1.0, True, 50.0)
    assert plant.amplifier_input_v == 2.0
    plant.set_generator(1.0, True, math.inf)
    assert plant.amplifier_input_v == 1.0


def test_output_is_clamped_to_the_amplifier_rating_not_the_bench_limit() -> None:
    plant = make_plant(amplifier_rating_v=5000.0)
    level_v = 9.0  # 2 x 9 x 500 = 9 kV asked for
    plant.set_generator(level_v, True, 50.0)
    plant.clock.sleep(10.0)
    assert plant.hv_output_v == 5000.0  # above a 3 kV bench limit: a driver bug shows


def _capacitance_f(plant: Plant) -> float:
    m = plant.settings.membrane
    prediction = predict(m, plant.pressure_at_membrane_pa(), plant.hv_output_v)
    stretch = 1.0 / (1.0 - prediction.pole_thickness_strain)
    return m.permittivity_f_per_m * math.pi * m.radius_m**2 * stretch**2 / m.thickness_m


def test_current_is_charging_plus_leakage() -> None:
    plant = make_plant(amplifier_slew_rate_v_per_s=1000.0, leakage_resistance_ohm=1e9)
    plant.set_generator(4.0, True, math.inf)
    plant.clock.sleep(0.5)
    during = plant.hv_current_a
    v = plant.hv_output_v
    assert during == pytest.approx(_capacitance_f(plant) * 1000.0 + v / 1e9, rel=1e-3)
    plant.clock.sleep(10.0)
    assert plant.hv_current_a == pytest.approx(plant.hv_output_v / 1e9)


def test_current_limit_slows_the_ramp() -> None:
    limit_a = 1e-8
    plant = make_plant(amplifier_current_limit_a=limit_a, leakage_resistance_ohm=1e14)
    plant.set_generator(4.0, True, math.inf)
    plant.clock.sleep(0.1)
    cap = _capacitance_f(plant)
    assert plant.hv_current_a <= limit_a * (1 + 1e-9)
    assert plant.hv_output_v < plant.settings.slew_rate_v_per_s * 0.1
    assert plant.hv_output_v == pytest.approx(limit_a / cap * 0.1, rel=0.05)


def test_stage_moves_at_finite_speed_and_sets_the_head() -> None:
    plant = make_plant()
    s = plant.settings
    assert "WR" in plant.warnings
    plant.stage_home()
    plant.clock.sleep(1e3)
    assert plant.warnings == set() and plant.stage_position_steps == 0
    plant.stage_move_abs(500_000)
    plant.clock.sleep(1.0)
    assert plant.stage_busy
    assert plant.stage_position_steps == round(plant.stage_speed_steps_per_s * 1.0)
    plant.clock.sleep(1e3)
    assert not plant.stage_busy
    head_m = (500_000 - s.head_zero_steps) * s.metres_per_step
    assert plant.pressure_pa == pytest.approx(s.water_density_kg_m3 * s.gravity_m_s2 * head_m)


def test_membrane_follows_the_model_with_the_configured_deviation() -> None:
    plant = make_plant(modulus_factor=1.25, thickness_factor=0.9)
    pressurise(plant, 1370.0)
    plant.set_generator(4.0, True, math.inf)
    plant.clock.sleep(5.0)
    truth = Membrane(SPECIMEN.radius_m, SPECIMEN.thickness_m * 0.9, SPECIMEN.youngs_modulus_pa * 1.25)
    expected = predict(truth, plant.pressure_pa, plant.hv_output_v)
    nominal = predict(SPECIMEN, plant.pressure_pa, plant.hv_output_v)
    assert plant.apex_m == pytest.approx(expected.apex_deflection_m, rel=1e-9)
    assert abs(plant.apex_m - nominal.apex_deflection_m) > 1e-5
    radius_m, deflection_m = plant.profile()
    assert radius_m[0] == 0.0 and radius_m[-1] == pytest.approx(SPECIMEN.radius_m)
    assert float(np.max(deflection_m)) == pytest.approx(plant.apex_m, rel=1e-3)


def test_no_equilibrium_snaps_then_breaks_down(monkeypatch: pytest.MonkeyPatch) -> None:
    real = membrane_truth.true_state
    snap_v = 1500.0

    def fake_truth(
        membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool = False
    ) -> MembraneState:
        if voltage_v < snap_v:
            return real(membrane, pressure_pa, voltage_v, water_column)
        return MembraneState(math.nan, "beyond_snap_through", 1.0)

    monkeypatch.setattr(membrane_truth, "true_state", fake_truth)
    plant = make_plant()
    pressurise(plant, 1000.0)
    apex_before = plant.apex_m
    plant.set_generator(4.0, True, math.inf)
    plant.clock.sleep(snap_v / plant.settings.slew_rate_v_per_s + 0.01)
    assert plant.membrane_state == "snapped"
    assert plant.apex_m > 2 * apex_before
    radius_m, deflection_m = plant.profile()
    assert float(np.max(deflection_m)) == pytest.approx(plant.apex_m)
    plant.clock.sleep(plant_module.SNAP_TO_BREAKDOWN_S + plant_module.RUPTURE_FLASH_S + 0.01)
    assert plant.membrane_state == "ruptured" and plant.profile() is None
    assert plant.hv_output_v < 0.01 * snap_v  # HV collapsed into the short
    assert plant.pressure_pa == 0.0


class ManualClock:
    """A clock without listeners, like the real one: the plant must integrate lazily."""

    def __init__(self) -> None:
        self.t_s = 0.0

    def now(self) -> float:
        return self.t_s

    def sleep(self, seconds: float) -> None:
        self.t_s += seconds


def test_real_clock_path_integrates_lazily_on_access() -> None:
    clock = ManualClock()
    plant = make_plant(clock)
    plant.set_generator(1.0, True, math.inf)
    clock.t_s = 0.01
    assert plant.hv_output_v == pytest.approx(plant.settings.slew_rate_v_per_s * 0.01)
    assert plant.time_s == 0.01


def test_noise_is_reproducible_from_the_seed() -> None:
    a, b, c = make_plant(seed=7), make_plant(seed=7), make_plant(seed=8)
    draws = [[p.gauss(1.0) for _ in range(5)] for p in (a, b, c)]
    assert draws[0] == draws[1] != draws[2]


@pytest.mark.parametrize(
    ("water_column", "voltage_v"), [(False, 2250.0), (True, 2250.0), (True, 150.0), (True, 2900.0)]
)
@pytest.mark.slow
def test_profile_is_the_model_profile_scaled_to_the_exact_apex(water_column: bool, voltage_v: float) -> None:
    """Between two voltage nodes (the shape interpolated; in the first cell, and next to the
    last node of a sweep) the profile is the model's own to a tenth of a pixel, and its
    apex is exact."""
    plant = make_plant()
    plant.settings = dataclasses.replace(plant.settings, water_column=water_column)
    pressurise(plant, 1370.0)
    gain = plant.settings.gain_v_per_v
    assert voltage_v % membrane_truth.PROFILE_NODE_V != 0.0  # between nodes
    plant.set_generator(voltage_v / gain, True, math.inf)
    plant.clock.sleep(1.0)
    radius_m, deflection_m = plant.profile()
    membrane, pressure_pa, voltage_v = plant.settings.membrane, plant.pressure_pa, plant.hv_output_v
    model = predict(membrane, pressure_pa, voltage_v, water_column=water_column)
    assert float(np.max(deflection_m)) == pytest.approx(model.apex_deflection_m, rel=1e-9)
    # the full solve's state (no V_c search): the model's fast shape is this to < 1 um
    group_p, group_phi2 = (float(g) for g in groups(membrane, pressure_pa, voltage_v))
    state = stability.equilibrium(group_p, group_phi2, dense=True, water=water_group(membrane) if water_column else 0.0)
    assert state.state is not None
    full = nh.profile(state.state, membrane_truth.PROFILE_POINTS)
    grid_m = np.linspace(0.0, SPECIMEN.radius_m, 200)
    ours = np.interp(grid_m, radius_m, deflection_m)
    exact = np.interp(grid_m, full.radius * membrane.radius_m, full.deflection * membrane.radius_m)
    metres_per_pixel = plant.settings.sim.camera.metres_per_pixel
    assert float(np.max(np.abs(ours - exact))) < 0.1 * metres_per_pixel  # a tenth of a pixel


def test_a_sweep_solves_one_shape_per_voltage_node(monkeypatch: pytest.MonkeyPatch) -> None:
    plant = make_plant()
    pressurise(plant, 1370.0)
    solved = []
    shape = membrane_truth.profile_shape
    monkeypatch.setattr(membrane_truth, "profile_shape", lambda *a, **k: solved.append(a[2]) or shape(*a, **k))
    for voltage_v in range(0, 3001, 100):
        plant.set_generator(voltage_v / plant.settings.gain_v_per_v, True, math.inf)
        plant.clock.sleep(0.5)
        assert plant.profile() is not None
    nodes = round(3000.0 / membrane_truth.PROFILE_NODE_V) + 1
    assert sorted(solved) == [node * membrane_truth.PROFILE_NODE_V for node in range(nodes)]


def test_past_the_models_snap_through_voltage_the_membrane_fails() -> None:
    """No monkeypatching: the default (large-strain) model's own fold decides."""
    plant = make_plant(amplifier_rating_v=5000.0)
    pressurise(plant, 1370.0)
    snap_v = predict(plant.settings.membrane, plant.pressure_pa, 0.0).snap_through_voltage_v
    if snap_v is None or not snap_v < plant.settings.rating_v:
        pytest.fail(f"the default model gives no snap-through below the rating ({snap_v!r} V)")
    plant.set_generator(plant.settings.rating_v / plant.settings.gain_v_per_v, True, math.inf)
    plant.clock.sleep(0.98 * snap_v / plant.settings.slew_rate_v_per_s)
    assert plant.membrane_state == "intact"
    plant.clock.sleep(0.04 * snap_v / plant.settings.slew_rate_v_per_s)
    assert plant.membrane_state == "snapped"
    snap_events = [text for _, text in plant.events if "snaps through" in text]
    assert len(snap_events) == 1
    plant.clock.sleep(1.0)
    assert plant.membrane_state == "ruptured" and plant.hv_output_v < 0.01 * snap_v


def test_an_idle_plant_skips_its_steps_and_reads_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """Idle stretches (output at its target, stage still) take no step; the readings every
    5 ms through a ramp, a hold, a stage move and back are those of a plant that steps."""

    def trace(plant: Plant) -> list[tuple[float, float, float]]:
        gain = plant.settings.gain_v_per_v
        pressurise(plant, 1370.0)
        out = []
        for level_v, hold_s in ((1000.0, 0.5), (1500.0, 0.3), (0.0, 0.2)):
            plant.set_generator(level_v / gain, True, math.inf)
            for _ in range(round(hold_s / 0.005)):
                plant.clock.sleep(0.005)
                out.append((plant.hv_output_v, plant.hv_current_a, plant.pressure_at_membrane_pa()))
        return out

    steps = {"skipping": 0, "stepping": 0}
    step = Plant._step

    def counted(name: str):  # type: ignore[no-untyped-def]
        def wrapper(self: Plant, dt_s: float) -> None:
            steps[name] += 1
            step(self, dt_s)

        return wrapper

    monkeypatch.setattr(Plant, "_step", counted("skipping"))
    skipping = trace(make_plant(monitor_noise_v=0.0))
    monkeypatch.setattr(Plant, "_settled", lambda self: False)
    monkeypatch.setattr(Plant, "_step", counted("stepping"))
    stepping = trace(make_plant(monitor_noise_v=0.0))
    assert len(skipping) == len(stepping) == 200
    assert np.allclose(skipping, stepping, rtol=0.0, atol=1e-9)
    # The slews (0.3 s of substeps) step in both; of the 200 ticks, the idle ones skip.
    assert steps["stepping"] - steps["skipping"] > 100


def test_the_daq_remembers_only_a_plain_scan_that_ran_without_error() -> None:
    """A watchdog's scan line, run once through the SCPI layer, is measured again without it:
    the same reply as the SCPI path gives; a compound line, a scan with a range or a bad
    channel list goes through the SCPI layer every time (its replies and errors as before)."""
    from dea_bench.simulators.meter import MonitorWiring, SimulatedDaq

    plant = make_plant(monitor_noise_v=0.0)
    pressurise(plant, 1370.0)
    plant.set_generator(2.0, True, math.inf)
    plant.clock.sleep(0.1)
    daq = SimulatedDaq(plant, MonitorWiring())
    scan = "MEAS:VOLT:DC? (@101,102)"
    first = daq.handle_line(scan)
    assert daq._scans == {scan: [101, 102]}
    assert daq.handle_line(scan) == first == daq.scpi.handle_line(scan)
    assert daq.handle_line(scan + ";*OPC?") == first + ";1"
    assert daq.handle_line("MEAS:VOLT:DC? AUTO,(@101)") == first.split(",")[0]
    assert daq.handle_line("MEAS:VOLT:DC? (@999)") is None and daq.handle_line("SYST:ERR?").startswith("-222")
    assert daq.handle_line("MEAS:VOLT:DC? (@999)") is None and daq.handle_line("SYST:ERR?").startswith("-222")
    assert list(daq._scans) == [scan]


def test_a_jittering_head_takes_a_new_offset_every_period_and_the_dome_follows() -> None:
    still = make_plant(seed=4)
    jitter = make_plant(seed=4, head_jitter_pa=3.0, head_jitter_period_s=1.0)
    for plant in (still, jitter):
        pressurise(plant, 1370.0)
    base_pa, base_apex_m = still.pressure_pa, still.apex_m
    offsets, apexes = [], []
    for _ in range(200):
        jitter.clock.sleep(0.5)
        offsets.append(jitter.pressure_pa - base_pa)
        apexes.append(jitter.apex_m)
    offsets_pa = np.array(offsets)
    # Two samples a period: each offset held for its period, then a new one.
    assert np.count_nonzero(np.diff(offsets_pa)) <= 101 and len(set(offsets_pa.round(9))) > 80
    assert float(np.std(offsets_pa)) == pytest.approx(3.0, rel=0.25) and abs(float(np.mean(offsets_pa))) < 0.8
    # The dome follows: a higher head, a higher dome.
    assert np.corrcoef(offsets_pa, np.array(apexes) - base_apex_m)[0, 1] > 0.99
    # Its own stream: the plant's other noise is the same draw for draw.
    assert jitter.gauss(1.0) == still.gauss(1.0)
    again = make_plant(seed=4, head_jitter_pa=3.0, head_jitter_period_s=1.0)
    pressurise(again, 1370.0)
    again.clock.sleep(0.5)
    assert again.pressure_pa - base_pa == offsets[0]  # seeded: the same offsets again
