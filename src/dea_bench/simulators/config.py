"""The `[simulation]` section of a bench file: how the simulated bench deviates and fails.

All quantities are SI floats inside; in the file they may be written with units
("5kV", "2mm/s", "30s") through the `dea_bench.core.units` field types.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

from pydantic import BaseModel, Field, ValidationInfo, field_validator, model_validator

from dea_bench.core.fileio import FILE_MODEL_CONFIG
from dea_bench.core.lens import COEFFICIENTS, MAX_RADIAL, MAX_TANGENTIAL, Lens, LensError, lens_from
from dea_bench.core.units import Current, Duration, Length, Pressure, PressureRate, Speed, Voltage, VoltageRate
from dea_bench.core.units import Field as ElectricField

FaultKind = Literal[
    "breakdown", "leak", "rupture", "timeout", "garbled", "camera_loss", "camera_bump", "serial_disconnect", "reset"
]
InstrumentName = Literal["function_generator", "meter", "interlock", "pressure_head", "transducer", "camera"]

TRIGGERS = ("at_voltage", "after_s", "after_commands")
# The simulated camera's bench time per grab, at most: a camera slower than one frame a
# second is none a run can use (every step grabs its frames, and the run, the watchdog's
# samples included, waits through each grab: "1h" made a 9-step dry run take 30 min).
MAX_FRAME_INTERVAL_S = 1.0
# Kinds that act on one instrument, and which instruments they may act on.
_KIND_INSTRUMENTS: dict[str, tuple[str, ...]] = {
    "timeout": ("function_generator", "meter", "interlock", "pressure_head", "transducer"),
    "garbled": ("function_generator", "meter", "interlock", "pressure_head", "transducer"),
    "serial_disconnect": ("pressure_head", "transducer"),
    "camera_loss": ("camera",),
    "camera_bump": ("camera",),
    "reset": ("function_generator",),
}


class FaultSpec(BaseModel):
    """One `[[simulation.faults]]` table: a fault `kind`, exactly one trigger, its details.

    Triggers: `at_voltage` (V, when the true HV output reaches it), `after_s` (s of bench
    time since the bench started), `after_commands` (after that many commands to
    `instrument`). `instrument` is required with `after_commands` and names the target of
    timeout, garbled and serial_disconnect faults (camera_loss and camera_bump imply the camera).
    """

    model_config = FILE_MODEL_CONFIG

    kind: FaultKind
    at_voltage: Voltage | None = Field(default=None, le=1e5)
    after_s: Duration | None = Field(default=None, le=1e7)
    after_commands: int | None = Field(default=None, ge=0, le=10**9)
    instrument: InstrumentName | None = None
    leak_rate_pa_per_s: PressureRate | None = Field(default=None, le=1e6)
    spike_current_a: Current | None = Field(default=None, le=10.0)
    garbled_replies: int = Field(default=1, ge=1, le=10**6)
    # camera_bump: the camera is knocked or refocused mid-run; the frames from then on show the
    # scene `camera_zoom` x as large (1.02: 2 % more pixels per metre) about the rim's centre,
    # and `camera_shift_px` lower in the frame (px, up when negative).
    camera_zoom: float | None = Field(default=None, ge=0.5, le=2.0, allow_inf_nan=False)
    camera_shift_px: float | None = Field(default=None, ge=-200.0, le=200.0, allow_inf_nan=False)

    @field_validator("at_voltage", "after_s")
    @classmethod
    def _non_negative(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and not (0.0 <= value < math.inf):
            raise ValueError(f"{info.field_name} must be >= 0, got {value!r}")
        return value

    @field_validator("leak_rate_pa_per_s", "spike_current_a")
    @classmethod
    def _positive(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and not (0.0 < value < math.inf):
            raise ValueError(f"{info.field_name} must be > 0 and finite, got {value!r}")
        return value

    @model_validator(mode="after")
    def _check_trigger_and_target(self) -> FaultSpec:
        given = {name: getattr(self, name) for name in TRIGGERS if getattr(self, name) is not None}
        if len(given) != 1:
            shown = ", ".join(f"{k}={v!r}" for k, v in given.items()) or "none"
            raise ValueError(f"fault {self.kind!r} needs exactly one trigger of {', '.join(TRIGGERS)}; got {shown}")
        if self.after_commands is not None and self.instrument is None:
            raise ValueError(
                f"fault {self.kind!r}: after_commands={self.after_commands} needs an instrument "
                f"(one of {', '.join(get_args(InstrumentName))})"
            )
        allowed = _KIND_INSTRUMENTS.get(self.kind)
        if allowed is not None:
            target = self.target
            if target not in allowed:
                raise ValueError(
                    f"fault {self.kind!r}: instrument={self.instrument!r} is not allowed; "
                    f"use one of {', '.join(allowed)}"
                )
        if self.kind == "leak" and self.leak_rate_pa_per_s is None:
            raise ValueError("fault 'leak' needs leak_rate_pa_per_s (Pa/s, > 0)")
        if self.kind != "leak" and self.leak_rate_pa_per_s is not None:
            raise ValueError(f"fault {self.kind!r}: leak_rate_pa_per_s applies only to kind 'leak'")
        if self.kind == "camera_bump" and self.camera_zoom is None and self.camera_shift_px is None:
            raise ValueError("fault 'camera_bump' needs camera_zoom (e.g. 1.02) or camera_shift_px (e.g. 3)")
        if self.kind != "camera_bump" and (self.camera_zoom is not None or self.camera_shift_px is not None):
            raise ValueError(f"fault {self.kind!r}: camera_zoom and camera_shift_px apply only to kind 'camera_bump'")
        if self.kind != "breakdown" and self.spike_current_a is not None:
            raise ValueError(f"fault {self.kind!r}: spike_current_a applies only to kind 'breakdown'")
        return self

    @property
    def trigger(self) -> str:
        """Return the name of the one trigger given."""
        return next(name for name in TRIGGERS if getattr(self, name) is not None)

    @property
    def target(self) -> str | None:
        """Return the instrument this fault acts on (camera for camera_loss), or None."""
        if self.kind in ("camera_loss", "camera_bump"):
            return self.instrument or "camera"
        if self.kind == "reset":
            return self.instrument or "function_generator"
        return self.instrument


class LensFields(BaseModel):
    """A camera's lens in OpenCV's model (`dea_bench.core.lens`), all optional: the focal
    length fx_px, fy_px (px; fy_px defaults to fx_px), the principal point cx_px, cy_px (px,
    OpenCV's pixel coordinates; default the frame's centre) and the distortion coefficients
    k1, k2, p1, p2, k3 (dimensionless), as `dea-bench calibrate-camera` prints them."""

    model_config = FILE_MODEL_CONFIG

    fx_px: float | None = Field(default=None, ge=1.0, le=1e6, allow_inf_nan=False)
    fy_px: float | None = Field(default=None, ge=1.0, le=1e6, allow_inf_nan=False)
    cx_px: float | None = Field(default=None, ge=-0.5, le=20_000, allow_inf_nan=False)
    cy_px: float | None = Field(default=None, ge=-0.5, le=20_000, allow_inf_nan=False)
    k1: float | None = Field(default=None, ge=-MAX_RADIAL, le=MAX_RADIAL, allow_inf_nan=False)
    k2: float | None = Field(default=None, ge=-MAX_RADIAL, le=MAX_RADIAL, allow_inf_nan=False)
    p1: float | None = Field(default=None, ge=-MAX_TANGENTIAL, le=MAX_TANGENTIAL, allow_inf_nan=False)
    p2: float | None = Field(default=None, ge=-MAX_TANGENTIAL, le=MAX_TANGENTIAL, allow_inf_nan=False)
    k3: float | None = Field(default=None, ge=-MAX_RADIAL, le=MAX_RADIAL, allow_inf_nan=False)

    @property
    def distorts(self) -> bool:
        """True when a distortion coefficient other than 0 is given."""
        return any(getattr(self, name) not in (None, 0.0) for name in COEFFICIENTS)

    def lens(self, width_px: int, height_px: int) -> Lens | None:
        """The lens for frames of width x height px (None: no distortion given); LensError if impossible."""
        return lens_from(self, width_px, height_px)

    def lens_problems(self, section: str, size_px: tuple[int | None, int | None]) -> list[str]:
        """'section.field = VALUE: message' for a lens no camera of frames size_px (w, h) has."""
        if not self.distorts:
            return []
        width, height = size_px
        if width is None or height is None:
            first = next(name for name in COEFFICIENTS if getattr(self, name) not in (None, 0.0))
            return [
                f"{section}.{first} = {getattr(self, first)!r}: a lens is calibrated for one frame size; give"
                f" {section}.width and {section}.height (as `dea-bench calibrate-camera` prints them)"
            ]
        try:
            self.lens(width, height)
        except LensError as exc:
            return [f"{section}.{exc}"]
        return []


class CameraSceneConfig(LensFields):
    """`[simulation.camera]`: how the simulated camera renders the side view. The lens fields
    (`LensFields`) are the true lens the frames are drawn through; without them the camera
    draws the bench's [camera] lens, when that section gives one (a dry run then rehearses the
    vision's correction)."""

    metres_per_pixel: Length = Field(default=50e-6, ge=1e-7, le=1e-2)
    noise_std: float = Field(default=2.0, ge=0, le=255, description="grey-level noise sigma")
    blur_px: float = Field(default=0.8, ge=0, le=50, description="optical blur sigma, px")
    lighting: Literal["uniform", "gradient", "vignette"] = "uniform"
    tilt_rad: float = Field(default=0.0, ge=-0.5, le=0.5)
    frame_interval_s: Duration = Field(default=0.0, ge=0, description="bench time per grab")
    # A hard view to rehearse (defaults: the plain view above). The backdrop is fixed for
    # the camera's life, as a real one is; only the noise changes from frame to frame.
    pipe: Literal["opaque", "transparent"] = "opaque"
    cut_line: Literal["none", "bright", "dark"] = "none"
    cut_line_px: float = Field(default=1.5, gt=0, le=50, description="width of the pipe's cut top line, px")
    background_grey: float = Field(default=200.0, ge=0, le=255)
    texture_grey: float = Field(default=0.0, ge=0, le=100, description="backdrop texture, +- grey levels")
    texture_px: float = Field(default=8.0, ge=1, le=500, description="backdrop texture blotch size, px")
    highlight_grey: float = Field(default=90.0, ge=0, le=255, description="peak of the dome's specular highlight")
    jpeg_quality: int | None = Field(default=None, ge=1, le=100)

    @field_validator("frame_interval_s")
    @classmethod
    def _bounded_grab(cls, value: float) -> float:
        if not (0.0 <= value <= MAX_FRAME_INTERVAL_S):
            raise ValueError(
                f"must be 0 to {MAX_FRAME_INTERVAL_S:g} s (bench time per grab: a run waits through every "
                "grab, so a slower camera is none a run can use)"
            )
        return value


class LifetimeConfig(BaseModel):
    """`[simulation.lifetime]`: a stochastic dielectric lifetime (dea_bench.simulators.lifetime).

    At a constant true field E the specimen breaks down after a Weibull time of shape
    `shape` and scale `scale` x (E / `reference_field`)^-`exponent`; under a changing field
    the damage accumulates as cumulative exposure. The specimen's draw comes from the
    simulation's `seed` (a stream of its own: the noise of a seeded run is unchanged).
    """

    model_config = FILE_MODEL_CONFIG

    shape: float = Field(gt=0, le=100, allow_inf_nan=False)
    scale: Duration = Field(gt=0, le=1e9)
    reference_field: ElectricField = Field(gt=0, le=1e10)
    exponent: float = Field(default=8.0, gt=0, le=100, allow_inf_nan=False)


class SimulationConfig(BaseModel):
    """`[simulation]`: a simulated bench, its true specimen deviations, noise, and faults.

    The specimen is the protocol's membrane (given at open time) with its modulus and
    thickness scaled by `modulus_factor` and `thickness_factor`; the default specimen is
    the paper's (a = 16 mm, t = 100 um, E = 0.80 MPa). The true amplifier may differ from
    the bench file's: `amplifier_*` fields left unset take the bench file's values.
    """

    model_config = FILE_MODEL_CONFIG

    realtime: bool = False
    seed: int = Field(default=0, ge=0, le=2**63 - 1)  # numpy's generators take no negative seed

    modulus_factor: float = Field(default=1.0, gt=0, le=10)
    thickness_factor: float = Field(default=1.0, gt=0, le=10)
    specimen_radius_m: Length = Field(default=16e-3, ge=0.5e-3, le=0.5)
    specimen_thickness_m: Length = Field(default=100e-6, ge=1e-6, le=10e-3)
    specimen_youngs_modulus_pa: Pressure = Field(default=0.80e6, ge=1e3, le=1e9)

    apex_noise_m: Length = Field(default=5e-6, ge=0, le=1e-2)
    monitor_noise_v: Voltage = Field(default=1e-3, ge=0, le=10.0)
    pressure_noise_pa: Pressure = Field(default=1.0, ge=0, le=1e4)
    # The true head wanders (the water's surface, the stage's vibration): every
    # head_jitter_period_s of bench time it takes a new offset, normal of this rms; the dome
    # follows it and the transducer reads it (plus its own noise). 0: a still head.
    head_jitter_pa: Pressure = Field(default=0.0, ge=0, le=1e3)
    head_jitter_period_s: Duration = Field(default=1.0, gt=0, le=1e6)

    amplifier_rating_v: Voltage = Field(default=5000.0, gt=0, le=1e5)
    amplifier_gain_v_per_v: float | None = Field(default=None, gt=0, le=1e5)
    amplifier_slew_rate_v_per_s: VoltageRate | None = Field(default=None, ge=1.0, le=1e9)
    amplifier_current_limit_a: Current | None = Field(default=None, gt=0, le=1.0)
    # What the true amplifier does at its current limit: "limit" (holds the current there)
    # or "trip" (switches its HV off, latched until the HV enable is cycled); unset: the bench file's.
    amplifier_overcurrent: Literal["limit", "trip"] | None = None
    # Small-signal bandwidth of the true amplifier (one pole), Hz; unset: the slew rate alone.
    amplifier_bandwidth_hz: float | None = Field(default=None, gt=0, le=1e7, allow_inf_nan=False)
    leakage_resistance_ohm: float = Field(default=1e11, ge=1e3, le=1e16)

    stage_speed_m_per_s: Speed | None = Field(default=None, ge=1e-6, le=1.0)  # None: [pressure_head] speed
    stage_travel_steps: int = Field(default=2_000_000, gt=0, le=10**9)
    start_steps: int | None = Field(default=None, ge=0, le=10**9)

    camera: CameraSceneConfig = Field(default_factory=CameraSceneConfig)
    faults: list[FaultSpec] = Field(default_factory=list)
    lifetime: LifetimeConfig | None = None  # None: the specimen does not age

    @field_validator(
        "modulus_factor",
        "thickness_factor",
        "specimen_youngs_modulus_pa",
        "pressure_noise_pa",
        "head_jitter_pa",
        "leakage_resistance_ohm",
    )
    @classmethod
    def _finite(cls, value: float, info: ValidationInfo) -> float:
        if not math.isfinite(value):
            raise ValueError(f"{info.field_name} must be finite, got {value!r}")
        return value
