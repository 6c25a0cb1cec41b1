"""The simulated uniaxial strip: incompressible, Eq. 1 at the applied voltage, filmed truthfully."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, VACUUM_PERMITTIVITY_F_PER_M
from dea_bench.simulators.uniaxial import (
    SimulatedUniaxialCamera,
    UniaxialPlant,
    UniaxialSimConfig,
    load_stretch_from_mass,
)
from dea_bench.vision.electrode import measure_electrode


class _Source:
    """A settable voltage (V), standing in for the amplifier output."""

    def __init__(self) -> None:
        self.voltage_v = 0.0

    def __call__(self) -> float:
        return self.voltage_v


def _plant(**overrides: float) -> tuple[UniaxialPlant, _Source]:
    source = _Source()
    config = UniaxialSimConfig(size_px=(400, 340), metres_per_pixel=40e-6, **overrides)  # type: ignore[arg-type]
    return UniaxialPlant(config, source), source


def _volume(plant: UniaxialPlant) -> float:
    width_m, height_m = plant.electrode_size_m()
    return width_m * height_m * plant.loaded_thickness_m() * (1.0 - plant.thickness_strain())


def test_volume_is_conserved_under_load_and_voltage() -> None:
    plant, source = _plant()
    plant.mount("a", 100e-6)
    unloaded = _volume(plant)
    plant.hang_load(mass_kg=0.01)
    assert plant.loaded_thickness_m() < 100e-6
    assert _volume(plant) == pytest.approx(unloaded, rel=1e-12)
    source.voltage_v = 2500.0
    assert plant.thickness_strain() > 0.005
    assert _volume(plant) == pytest.approx(unloaded, rel=1e-12)


def test_strain_is_eq1_on_the_true_loaded_thickness_and_modulus() -> None:
    plant, source = _plant(modulus_deviation=0.2, thickness_deviation=-0.05)
    plant.mount("a", 100e-6)
    plant.hang_load(prestretch=1.21)
    source.voltage_v = 3000.0
    thickness_m = 100e-6 * 0.95 / 1.1
    modulus_pa = 1.0e6 * 1.2
    expected = 2.72 * VACUUM_PERMITTIVITY_F_PER_M * 3000.0**2 / (modulus_pa * thickness_m**2)
    assert plant.thickness_strain() == pytest.approx(expected, rel=1e-12)
    # Off: no strain; the electrode only carries the load's stretch.
    source.voltage_v = 0.0
    width_m, height_m = plant.electrode_size_m()
    assert width_m == pytest.approx(8e-3 / 1.1) and height_m == pytest.approx(6e-3 * 1.21)


def test_mass_gives_the_neo_hookean_stretch() -> None:
    mass_kg, modulus_pa, width_m, thickness_m = 0.02, 1.0e6, 12e-3, 100e-6
    stretch = load_stretch_from_mass(mass_kg, modulus_pa, width_m, thickness_m)
    nominal_stress_pa = mass_kg * STANDARD_GRAVITY_M_S2 / (width_m * thickness_m)
    assert modulus_pa / 3 * (stretch - stretch**-2) == pytest.approx(nominal_stress_pa, rel=1e-9)
    # Small load: the linear limit, strain = stress / E.
    small = load_stretch_from_mass(1e-5, modulus_pa, width_m, thickness_m)
    assert small - 1.0 == pytest.approx(1e-5 * STANDARD_GRAVITY_M_S2 / (width_m * thickness_m) / modulus_pa, rel=1e-3)
    assert load_stretch_from_mass(0.0, modulus_pa, width_m, thickness_m) == 1.0


def test_scatter_is_seeded_and_per_sample() -> None:
    draws = []
    for _ in range(2):
        plant, _ = _plant(modulus_scatter_rel=0.1, thickness_scatter_rel=0.05, seed=5)
        plant.mount("a", 100e-6)
        first = (plant.sample.youngs_modulus_pa, plant.sample.thickness_m)  # type: ignore[union-attr]
        plant.mount("b", 100e-6)
        draws.append((first, (plant.sample.youngs_modulus_pa, plant.sample.thickness_m)))  # type: ignore[union-attr]
    assert draws[0] == draws[1]
    assert draws[0][0] != draws[0][1]


def test_camera_frames_show_the_true_electrode() -> None:
    plant, source = _plant(noise_std=3.0, blur_px=1.2, lighting="gradient")
    clock = VirtualClock()
    camera = SimulatedUniaxialCamera(plant, clock)
    plant.mount("a", 80e-6)
    plant.hang_load(mass_kg=0.005)
    source.voltage_v = 2000.0
    left, top, right, bottom = camera.truth_px()
    clock.sleep(1.5)
    frame = camera.grab()
    assert frame.timestamp_s == 1.5 and frame.index == 0 and frame.image.dtype == np.uint8
    m = measure_electrode(frame.image)
    assert m.quality == "ok"
    assert m.width_px == pytest.approx(right - left, abs=0.1)
    assert m.height_px == pytest.approx(bottom - top, abs=0.1)
    width_m, height_m = plant.electrode_size_m()
    assert (right - left) * 40e-6 == pytest.approx(width_m)
    assert camera.grab().index == 1


def test_bad_config_and_unmounted_strip_are_refused() -> None:
    with pytest.raises(ValueError, match="metres_per_pixel"):
        UniaxialSimConfig(metres_per_pixel=math.nan)
    with pytest.raises(ValueError, match="wider"):
        UniaxialSimConfig(strip_width_m=5e-3)
    plant, _ = _plant()
    with pytest.raises(RuntimeError, match="no strip"):
        plant.electrode_size_m()
    plant.mount("a", 100e-6)
    with pytest.raises(ValueError, match="prestretch"):
        plant.hang_load(prestretch=0.9)
