"""A finite reservoir in the simulated plant: the head falls by the water the dome draws."""

from __future__ import annotations

import math

import pytest

from dea_bench.bench.config import BenchConfig, PressureHeadConfig
from dea_bench.core.clock import VirtualClock
from dea_bench.model.membrane import Membrane
from dea_bench.simulators.config import SimulationConfig
from dea_bench.simulators.plant import Plant, PlantSettings
from dea_bench.simulators.reservoir import membrane_pressure
from membrane_energy import Disc, dome_volume_m3

SPECIMEN_DISC = Disc(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
HEAD_PA = 1370.0


def diameter_m(area_m2: float) -> float:
    return math.sqrt(4.0 * area_m2 / math.pi)


def make_plant(reservoir_diameter_m: float | None) -> Plant:
    d = SPECIMEN_DISC
    membrane = Membrane(d.radius_m, d.thickness_m, d.youngs_modulus_pa)
    settings = PlantSettings(
        membrane=membrane,
        sim=SimulationConfig(monitor_noise_v=0.0),
        water_column=True,
        reservoir_diameter_m=reservoir_diameter_m,
    )
    return Plant(settings, VirtualClock())


def raise_head(plant: Plant, head_pa: float) -> float:
    """Home, then move the reservoir to the head for `head_pa`; return the head it reached, Pa
    (rho g h from the stage position, computed here)."""
    s = plant.settings
    plant.stage_home()
    plant.clock.sleep(s.sim.stage_travel_steps / plant.stage_speed_steps_per_s)
    rho_g_step = s.water_density_kg_m3 * s.gravity_m_s2 * s.metres_per_step
    steps = s.head_zero_steps + round(head_pa / rho_g_step)
    assert plant.stage_move_abs(steps)
    plant.clock.sleep(steps / plant.stage_speed_steps_per_s + 1.0)
    return (plant.stage_position_steps - s.head_zero_steps) * rho_g_step


def at_voltage(plant: Plant, voltage_v: float) -> float:
    plant.set_generator(voltage_v / plant.settings.gain_v_per_v, True, math.inf)
    plant.clock.sleep(2.0)
    assert plant.hv_output_v == pytest.approx(voltage_v)
    return plant.pressure_pa


@pytest.mark.parametrize("area_m2", [1e-4, 10e-4])
def test_the_head_falls_by_the_water_the_dome_draws(area_m2: float) -> None:
    plant = make_plant(diameter_m(area_m2))
    head_pa = raise_head(plant, HEAD_PA)
    p0_pa = plant.pressure_pa
    p3_pa = at_voltage(plant, 3000.0)
    # The dome's volume at the plant's own pressures, from the energy minimisation written
    # apart from the package (the water column in its load, as in the plant).
    s = plant.settings
    rho_g = s.water_density_kg_m3 * s.gravity_m_s2
    v0_m3 = dome_volume_m3(SPECIMEN_DISC, p0_pa, 0.0, 8e-3, rho_g)
    v3_m3 = dome_volume_m3(SPECIMEN_DISC, p3_pa, 3000.0, 8e-3, rho_g)
    k_pa_per_m3 = rho_g / area_m2
    # The first fill: p = head - rho g V / A, to 0.5 % of the fill.
    assert head_pa - p0_pa == pytest.approx(k_pa_per_m3 * v0_m3, rel=5e-3)
    # The drop as the dome grows, 0 -> 3 kV: rho g dV / A, to 2 %.
    assert p0_pa - p3_pa == pytest.approx(k_pa_per_m3 * (v3_m3 - v0_m3), rel=2e-2)
    assert p3_pa < p0_pa < head_pa


def test_without_a_diameter_nothing_changes() -> None:
    plant = make_plant(None)
    head_pa = raise_head(plant, HEAD_PA)
    assert plant.pressure_pa == pytest.approx(head_pa, rel=1e-12)
    assert at_voltage(plant, 3000.0) == pytest.approx(head_pa, rel=1e-12)
    assert plant.dome_volume_m3 == 0.0


def test_a_leak_still_lowers_the_pressure_below_a_finite_reservoir() -> None:
    plant = make_plant(diameter_m(10e-4))
    raise_head(plant, HEAD_PA)
    before_pa = plant.pressure_pa
    plant.start_leak(5.0)
    plant.clock.sleep(10.0)
    # 50 Pa less supply; a smaller dome gives a little of it back (k dV/dp ~ 0.02).
    assert before_pa - plant.pressure_pa == pytest.approx(50.0, rel=0.05)


def test_the_plant_takes_the_diameter_from_the_bench_files_pressure_head() -> None:
    config = BenchConfig(pressure_head=PressureHeadConfig(reservoir_diameter=0.036), simulation=SimulationConfig())
    assert PlantSettings.from_bench(config).reservoir_diameter_m == 0.036
    assert PlantSettings.from_bench(BenchConfig(simulation=SimulationConfig())).reservoir_diameter_m is None


# -- the implicit equation p = supply - k V(p), against closed forms -------------------------


@pytest.mark.parametrize("k_times_c", [0.01, 0.18, 0.9, 3.0, 40.0])
def test_the_pressure_solves_the_implicit_equation(k_times_c: float) -> None:
    # V = c p: p = supply / (1 + k c). k c > 1 is no contraction: the bracket must find it.
    supply_pa, k = 1500.0, 1e8
    c = k_times_c / k
    state = membrane_pressure(supply_pa, k, lambda p: c * p)
    assert state.converged
    assert state.pressure_pa == pytest.approx(supply_pa / (1.0 + k_times_c), abs=1e-5)
    assert state.volume_m3 == pytest.approx(c * state.pressure_pa, rel=1e-9)
    if k_times_c > 1.0:  # the first plain step overshoots below zero: the guard brackets it
        assert state.method == "bracket"


def test_no_equilibrium_at_the_head_puts_the_pressure_below_where_the_membrane_exists() -> None:
    # No state above a fold. The root without one is 1500/1.1 = 1364 Pa: with the fold at
    # 1400 Pa it exists (the bracket finds it, the supply's own trial having no state); with
    # the fold at 1200 Pa it lies beyond, and no equilibrium holds the water pushed in.
    supply_pa, k = 1500.0, 1e8

    def volume(fold_pa: float):  # type: ignore[no-untyped-def]
        return lambda p: 1e-9 * p if p <= fold_pa else None

    found = membrane_pressure(supply_pa, k, volume(1400.0))
    assert (found.method, found.converged) == ("bracket", True)
    assert found.pressure_pa == pytest.approx(supply_pa / 1.1, abs=1e-5)
    beyond = membrane_pressure(supply_pa, k, volume(1200.0))
    assert beyond.method == "beyond_fold"
    assert volume(1200.0)(beyond.pressure_pa) is None  # the plant's membrane then fails
    assert beyond.pressure_pa == pytest.approx(1200.0, abs=1e-3)
    assert beyond.volume_m3 == pytest.approx((supply_pa - beyond.pressure_pa) / k, rel=1e-9)


def test_a_dome_that_holds_the_whole_head_at_no_pressure_leaves_none() -> None:
    state = membrane_pressure(100.0, 1e8, lambda p: 2e-6 + 1e-10 * p)  # k V(0) = 200 Pa > 100 Pa
    assert (state.pressure_pa, state.method) == (0.0, "empty")


@pytest.mark.parametrize("supply_pa, k", [(0.0, 1e8), (-5.0, 1e8), (100.0, 0.0), (math.nan, 1e8)])
def test_a_supply_or_reservoir_that_is_not_positive_is_refused(supply_pa: float, k: float) -> None:
    with pytest.raises(ValueError, match="must both be positive"):
        membrane_pressure(supply_pa, k, lambda p: 0.0)
