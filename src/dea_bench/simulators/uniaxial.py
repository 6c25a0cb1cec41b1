"""A simulated uniaxial DEA: a PDMS strip under a hanging weight, and the camera that films it.

The plant holds the truth for one mounted sample: its true thickness and modulus (the
nominal values with the configured deviation and per-sample scatter, drawn from a seeded
generator), the in-plane stretch of the hanging load, and the electrode's size at the
applied voltage. The material is incompressible (l1 l2 t constant). The load stretches
the strip along the vertical (y) as in free uniaxial tension, lambda_y = lambda and
lambda_x = lambda_t = lambda^-1/2 (neo-Hookean, mu = E/3, when given a mass). The voltage
then thins it by the thickness strain of Eq. 1 with the true, loaded thickness, and the
area grows as 1/(1 - s_t), shared equally by the two directions (small strain).

The camera renders the electrode as a dark rectangle on the lighter strip and background,
with exact anti-aliased edges, then lighting, blur and noise: only what the electrode
measurement needs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.optimize import brentq
from scipy.special import erf

from dea_bench.core.clock import Clock
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2
from dea_bench.drivers.camera import Frame
from dea_bench.model.uniaxial import uniaxial_thickness_strain

log = logging.getLogger(__name__)

# Above this thickness strain a real strip has pulled in or broken down; Eq. 1 means nothing.
MAX_THICKNESS_STRAIN = 0.3


@dataclass(frozen=True)
class UniaxialSimConfig:
    """The simulated strip, its deviations from nominal, and the camera (SI units, px)."""

    youngs_modulus_pa: float = 1.0e6
    modulus_deviation: float = 0.0  # true E = nominal x (1 + deviation) for every sample
    modulus_scatter_rel: float = 0.0  # per-sample relative std of E (curing, the paper's spread)
    thickness_deviation: float = 0.0  # true t = nominal x (1 + deviation) for every sample
    thickness_scatter_rel: float = 0.0  # per-sample relative std of the true thickness
    permittivity_rel: float = 2.72
    electrode_width_m: float = 8.0e-3  # unloaded, horizontal (x)
    electrode_height_m: float = 6.0e-3  # unloaded, vertical (y, along the load)
    strip_width_m: float = 12.0e-3  # unloaded
    metres_per_pixel: float = 30.0e-6
    size_px: tuple[int, int] = (640, 560)  # (width, height)
    noise_std: float = 2.0  # grey levels
    blur_px: float = 1.0  # Gaussian sigma, px
    lighting: Literal["uniform", "gradient"] = "uniform"
    background_level: float = 185.0
    strip_level: float = 205.0
    electrode_level: float = 45.0
    seed: int = 0

    def __post_init__(self) -> None:
        positive = (
            "youngs_modulus_pa",
            "permittivity_rel",
            "electrode_width_m",
            "electrode_height_m",
            "strip_width_m",
            "metres_per_pixel",
        )
        for name in positive:
            value = getattr(self, name)
            if not (0.0 < value < math.inf):
                raise ValueError(f"UniaxialSimConfig.{name} must be > 0 and finite, got {value!r}")
        for name in ("modulus_deviation", "thickness_deviation"):
            if not (-0.9 < getattr(self, name) < 10.0):
                raise ValueError(f"UniaxialSimConfig.{name} must be in (-0.9, 10), got {getattr(self, name)!r}")
        for name in ("modulus_scatter_rel", "thickness_scatter_rel", "noise_std", "blur_px"):
            if not (0.0 <= getattr(self, name) < math.inf):
                raise ValueError(f"UniaxialSimConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not (self.strip_width_m > self.electrode_width_m):
            raise ValueError("UniaxialSimConfig: the strip must be wider than the electrode")


@dataclass
class _Sample:
    sample_id: str
    nominal_thickness_m: float
    thickness_m: float  # true, unloaded
    youngs_modulus_pa: float  # true
    load_stretch: float = 1.0
    offset_px: tuple[float, float] = (0.0, 0.0)


def load_stretch_from_mass(mass_kg: float, youngs_modulus_pa: float, width_m: float, thickness_m: float) -> float:
    """Return the stretch lambda of an incompressible neo-Hookean strip under a hanging mass.

    Nominal stress m g / (w t) = mu (lambda - lambda^-2), mu = E / 3 (uniaxial tension).
    """
    if not (0.0 <= mass_kg < math.inf):
        raise ValueError(f"mass_kg {mass_kg!r} must be >= 0")
    nominal_stress_pa = mass_kg * STANDARD_GRAVITY_M_S2 / (width_m * thickness_m)
    shear_pa = youngs_modulus_pa / 3.0
    if nominal_stress_pa == 0.0:
        return 1.0
    return float(brentq(lambda lam: shear_pa * (lam - lam**-2) - nominal_stress_pa, 1.0, 100.0, xtol=1e-12))


class UniaxialPlant:
    """The truth of a mounted strip: its electrode size in m at the voltage `voltage_source()` gives.

    `voltage_source` returns the HV actually across the strip in V (the simulated
    amplifier's output; 0 when it is off).
    """

    def __init__(self, config: UniaxialSimConfig, voltage_source: Callable[[], float]) -> None:
        self.config = config
        self.voltage_source = voltage_source
        self._rng = np.random.default_rng(config.seed)
        self.sample: _Sample | None = None
        self.loaded = False

    def mount(self, sample_id: str, nominal_thickness_m: float) -> None:
        """Mount a new strip (unloaded): draw its true thickness and modulus."""
        if not (0.0 < nominal_thickness_m < 1e-2):
            raise ValueError(f"nominal thickness {nominal_thickness_m!r} m is not a membrane thickness")
        c = self.config
        thickness_m = nominal_thickness_m * (1.0 + c.thickness_deviation)
        thickness_m *= 1.0 + c.thickness_scatter_rel * self._rng.standard_normal()
        modulus_pa = c.youngs_modulus_pa * (1.0 + c.modulus_deviation)
        modulus_pa *= 1.0 + c.modulus_scatter_rel * self._rng.standard_normal()
        dx, dy = (float(v) for v in self._rng.uniform(-10.0, 10.0, size=2))
        self.sample = _Sample(
            sample_id,
            nominal_thickness_m,
            max(thickness_m, 0.1 * nominal_thickness_m),
            max(modulus_pa, 0.05 * c.youngs_modulus_pa),
            offset_px=(dx, dy),
        )
        self.loaded = False
        log.info("simulated strip %s mounted: t = %.2f um, E = %.4g Pa", sample_id, thickness_m * 1e6, modulus_pa)

    def hang_load(self, *, mass_kg: float | None = None, prestretch: float | None = None) -> None:
        """Hang the weight: the strip stretches along y by `prestretch`, or as `mass_kg` pulls it."""
        sample = self._mounted()
        if prestretch is not None:
            if not (1.0 <= prestretch < 10.0):
                raise ValueError(f"prestretch {prestretch!r} must be in [1, 10)")
            sample.load_stretch = float(prestretch)
        elif mass_kg is not None:
            sample.load_stretch = load_stretch_from_mass(
                mass_kg, sample.youngs_modulus_pa, self.config.strip_width_m, sample.thickness_m
            )
        else:
            sample.load_stretch = 1.0
        self.loaded = True

    def unload(self) -> None:
        """Take the weight off."""
        self.loaded = False

    def _mounted(self) -> _Sample:
        if self.sample is None:
            raise RuntimeError("no strip is mounted on the simulated uniaxial rig")
        return self.sample

    def loaded_thickness_m(self) -> float:
        """Return the true thickness in m with the load (and no voltage)."""
        sample = self._mounted()
        stretch = sample.load_stretch if self.loaded else 1.0
        return sample.thickness_m / math.sqrt(stretch)

    def thickness_strain(self) -> float:
        """Return the true thickness strain at the present voltage (Eq. 1, true loaded thickness)."""
        sample = self._mounted()
        voltage_v = max(0.0, float(self.voltage_source()))
        strain = float(
            uniaxial_thickness_strain(
                voltage_v, self.loaded_thickness_m(), sample.youngs_modulus_pa, self.config.permittivity_rel
            )
        )
        return min(strain, MAX_THICKNESS_STRAIN)

    def electrode_size_m(self) -> tuple[float, float]:
        """Return the electrode's true (width x, height y) in m now."""
        sample = self._mounted()
        stretch = sample.load_stretch if self.loaded else 1.0
        in_plane = 1.0 / math.sqrt(1.0 - self.thickness_strain())
        width_m = self.config.electrode_width_m / math.sqrt(stretch) * in_plane
        height_m = self.config.electrode_height_m * stretch * in_plane
        return width_m, height_m

    def strip_width_m(self) -> float:
        """Return the strip's true width in m now (it thins with the electrode region)."""
        sample = self._mounted()
        stretch = sample.load_stretch if self.loaded else 1.0
        return self.config.strip_width_m / math.sqrt(stretch)


def render_strip(
    electrode_px: tuple[float, float, float, float],
    strip_px: tuple[float, float],
    *,
    size_px: tuple[int, int],
    background_level: float = 185.0,
    strip_level: float = 205.0,
    electrode_level: float = 45.0,
    lighting: str = "uniform",
    blur_px: float = 1.0,
    noise_std: float = 2.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Return a uint8 gray frame (h, w): a vertical strip with a dark electrode rectangle.

    `electrode_px` = (left, top, right, bottom) and `strip_px` = (left, right) in
    continuous coordinates (pixel (j, i) covers [i, i+1) x [j, j+1)). The Gaussian blur
    (`blur_px`, sigma) and the pixel integration are exact, so the truth is the given
    rectangle; then lighting, noise and 8 bits.
    """
    width, height = size_px
    cols = np.arange(width, dtype=float)
    rows = np.arange(height, dtype=float)
    # The scene is separable (a vertical strip, a rectangle) and a Gaussian blur is too, so
    # each axis is blurred and pixel-integrated exactly: the optics blur the scene before
    # the pixels integrate it, as in a real camera (a blur applied to the rendered pixels
    # would not be, and would bias sub-pixel edges by ~0.015 px with the sub-pixel phase).
    strip_x = _blurred_coverage(strip_px[0], strip_px[1], cols, blur_px)
    electrode = np.outer(
        _blurred_coverage(electrode_px[1], electrode_px[3], rows, blur_px),
        _blurred_coverage(electrode_px[0], electrode_px[2], cols, blur_px),
    )
    image = background_level + (strip_level - background_level) * strip_x[np.newaxis, :] * np.ones((height, 1))
    image = image + (electrode_level - strip_level) * electrode
    if lighting == "gradient":
        # A lamp to the upper left: 35 % falloff across the frame, diagonal.
        xx, yy = np.meshgrid(cols / width, rows / height)
        image = image * (1.0 - 0.35 * (0.6 * xx + 0.4 * yy))
    elif lighting != "uniform":
        raise ValueError(f"lighting {lighting!r} is not 'uniform' or 'gradient'")
    image = image.astype(np.float32)
    if noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng()
        image = image + rng.normal(0.0, noise_std, size=image.shape).astype(np.float32)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def _step_integral(u: np.ndarray) -> np.ndarray:
    """Return the antiderivative of the normal CDF, u Phi(u) + phi(u)."""
    return u * 0.5 * (1.0 + erf(u / math.sqrt(2.0))) + np.exp(-0.5 * u * u) / math.sqrt(2.0 * math.pi)


def _blurred_coverage(lo: float, hi: float, grid: np.ndarray, sigma: float) -> np.ndarray:
    """Return the mean over each pixel [i, i+1) of the interval [lo, hi) blurred by a Gaussian of `sigma` px."""
    if not sigma > 0:
        return np.clip(np.minimum(hi, grid + 1.0) - np.maximum(lo, grid), 0.0, 1.0)

    def step_mean(edge: float) -> np.ndarray:  # mean of Phi((x - edge)/sigma) over each pixel
        return sigma * (_step_integral((grid + 1.0 - edge) / sigma) - _step_integral((grid - edge) / sigma))

    return step_mean(lo) - step_mean(hi)


@dataclass
class SimulatedUniaxialCamera:
    """A Camera (grab() -> Frame) that films the simulated strip face on."""

    plant: UniaxialPlant
    clock: Clock
    # Called before each frame; may raise InstrumentError (the bench plant's camera_loss fault).
    before_grab: Callable[[], None] | None = None
    _index: int = field(default=0, init=False)
    _rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.plant.config.seed + 1)

    def truth_px(self) -> tuple[float, float, float, float]:
        """Return the electrode's true (left, top, right, bottom) in px in the next frame."""
        c = self.plant.config
        width_m, height_m = self.plant.electrode_size_m()
        offset = self.plant.sample.offset_px if self.plant.sample is not None else (0.0, 0.0)
        cx = c.size_px[0] / 2.0 + offset[0]
        cy = c.size_px[1] / 2.0 + offset[1]
        half_w, half_h = width_m / c.metres_per_pixel / 2.0, height_m / c.metres_per_pixel / 2.0
        return cx - half_w, cy - half_h, cx + half_w, cy + half_h

    def grab(self) -> Frame:
        """Render and return the next frame of the strip as it is now."""
        if self.before_grab is not None:
            self.before_grab()
        c = self.plant.config
        left, top, right, bottom = self.truth_px()
        centre_x = 0.5 * (left + right)
        half_strip = self.plant.strip_width_m() / c.metres_per_pixel / 2.0
        image = render_strip(
            (left, top, right, bottom),
            (centre_x - half_strip, centre_x + half_strip),
            size_px=c.size_px,
            background_level=c.background_level,
            strip_level=c.strip_level,
            electrode_level=c.electrode_level,
            lighting=c.lighting,
            blur_px=c.blur_px,
            noise_std=c.noise_std,
            rng=self._rng,
        )
        frame = Frame(image=image, timestamp_s=self.clock.now(), index=self._index)
        self._index += 1
        return frame

    def make_safe(self) -> None:
        """Nothing to make safe on a camera."""

    def close(self) -> None:
        """Nothing to close."""


class SimulatedOperator:
    """Does what the operator is asked to do, on the simulated rig (mount, load, unload)."""

    def __init__(self, plant: UniaxialPlant) -> None:
        self.plant = plant

    def mount(self, sample_id: str, nominal_thickness_m: float) -> None:
        """Mount the sample unloaded."""
        self.plant.mount(sample_id, nominal_thickness_m)

    def hang_load(self, mass_kg: float | None, prestretch: float | None) -> None:
        """Hang the load."""
        self.plant.hang_load(mass_kg=mass_kg, prestretch=prestretch)

    def unload(self) -> None:
        """Take the load off."""
        self.plant.unload()
