"""The bench file (TOML): every instrument's section, validated, and the built-in simulated bench.

`load_bench(path)` validates a bench file (None = the built-in simulated bench);
`dea_bench.bench.open` connects what it names.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import AfterValidator, BaseModel, Field, ValidationInfo, field_validator

from dea_bench.core.addresses import placeholder_problems
from dea_bench.core.bench_defaults import (
    AMPLIFIER_GAIN_V_PER_V,
    AMPLIFIER_SLEW_RATE_V_PER_S,
    CAMERA_HEIGHT_PX,
    CAMERA_WIDTH_PX,
    STAGE_METRES_PER_STEP,
)
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.core.errors import ConfigError
from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model
from dea_bench.core.timing import BenchTiming
from dea_bench.core.units import (
    Acceleration,
    Current,
    Density,
    Duration,
    Fraction,
    Length,
    Pressure,
    Speed,
    Voltage,
    VoltageRate,
)
from dea_bench.drivers.function_generator import MAX_LEVEL_HIGH_Z_V
from dea_bench.drivers.hv_amplifier import AmplifierSettings, Monitor
from dea_bench.drivers.pressure_head import (
    TRANSDUCER_UNITS_PA,
    HeadSettings,
)
from dea_bench.simulators.config import LensFields, SimulationConfig

if TYPE_CHECKING:
    pass

log = logging.getLogger(__name__)

# The paper drives its membranes at 0-3 kV; more needs an explicit opt-in in the file.
DEFAULT_MAX_OUTPUT_V = 3000.0
# A camera driver that blocks (a USB camera gone, a stream that hangs) must not hold up
# the shutdown; the instruments on a transport are bounded by its timeout instead.
CAMERA_CALL_TIMEOUT_S = 2.0


# pyvisa's backends: pyvisa-py, the system's IVI VISA (NI, Keysight), pyvisa-sim; any
# other value must be the path of a VISA library file.
VISA_BACKENDS = ("@py", "@ivi", "@sim", "")


def _check_visa_library(value: str) -> str:
    if value in VISA_BACKENDS or Path(value).is_file():
        return value
    raise ValueError(f"visa_library {value!r} is not one of {', '.join(map(repr, VISA_BACKENDS))} nor a library file")


VisaLibrary = Annotated[str, AfterValidator(_check_visa_library)]


class _Section(BaseModel):
    model_config = FILE_MODEL_CONFIG


class FunctionGeneratorConfig(_Section):
    """`[function_generator]`: the Tektronix AFG3000 that programs the amplifier."""

    address: str | None = None
    channel: Literal[1, 2] = 1
    visa_library: VisaLibrary = "@py"
    timeout_s: Duration = Field(default=2.0, gt=0, le=60)


class VoltageMonitorConfig(_Section):
    """`[amplifier.voltage_monitor]`: meter channel and scale (V at the meter per kV output)."""

    channel: int = Field(default=101, ge=1, le=9999)
    volts_per_kv: float = Field(default=1.0, gt=0, le=1e3, allow_inf_nan=False)


class CurrentMonitorConfig(_Section):
    """`[amplifier.current_monitor]`: meter channel and scale (V at the meter per uA output)."""

    channel: int = Field(default=102, ge=1, le=9999)
    volts_per_ua: float = Field(default=0.01, gt=0, le=1e3, allow_inf_nan=False)


class AmplifierConfig(_Section):
    """`[amplifier]`: the analog-programmed HV amplifier, calibrated against an HV probe."""

    gain_v_per_v: float = Field(default=AMPLIFIER_GAIN_V_PER_V, gt=0, le=1e5, allow_inf_nan=False)
    allow_above_3kv: bool = False
    max_output_v: Voltage = Field(default=DEFAULT_MAX_OUTPUT_V, validate_default=True)
    slew_rate_v_per_s: VoltageRate = Field(default=AMPLIFIER_SLEW_RATE_V_PER_S, ge=1.0, le=1e9)
    current_limit_a: Current = Field(default=1.0e-3, gt=0, le=1.0)
    # At its current limit the amplifier holds the current there ("limit") or switches
    # its HV off until the HV enable is cycled ("trip"): set it as the amplifier is set.
    overcurrent: Literal["limit", "trip"] = "limit"
    hv_off_threshold_v: Voltage = Field(default=30.0, gt=0, le=1000)
    hv_off_timeout_s: Duration = Field(default=2.0, gt=0, le=60)
    voltage_monitor: VoltageMonitorConfig | None = None
    current_monitor: CurrentMonitorConfig | None = None

    @field_validator("max_output_v")
    @classmethod
    def _check_max_output(cls, value: float, info: ValidationInfo) -> float:
        if not (value > 0):
            raise ValueError(f"max_output_v must be > 0 V, got {value:g} V")
        if value > DEFAULT_MAX_OUTPUT_V and not info.data.get("allow_above_3kv", False):
            raise ValueError(
                f"max_output_v = {value:g} V is above {DEFAULT_MAX_OUTPUT_V:g} V; "
                "set allow_above_3kv = true in [amplifier] if the bench is rated for it"
            )
        gain = info.data.get("gain_v_per_v")
        if gain is not None and not (value / gain <= MAX_LEVEL_HIGH_Z_V):
            raise ValueError(
                f"max_output_v = {value:g} V with gain_v_per_v = {gain:g} needs a generator level of "
                f"{value / gain:g} V, above the AFG3000's {MAX_LEVEL_HIGH_Z_V:g} V into high-Z: "
                "check gain_v_per_v (the amplifier's volts out per volt in) or lower max_output_v"
            )
        return value

    def settings(self) -> AmplifierSettings:
        """The driver's view of this section."""
        vmon, imon = self.voltage_monitor, self.current_monitor
        return AmplifierSettings(
            gain_v_per_v=self.gain_v_per_v,
            max_output_v=self.max_output_v,
            slew_rate_v_per_s=self.slew_rate_v_per_s,
            current_limit_a=self.current_limit_a,
            hv_off_threshold_v=self.hv_off_threshold_v,
            hv_off_timeout_s=self.hv_off_timeout_s,
            voltage_monitor=Monitor(vmon.channel, vmon.volts_per_kv) if vmon else None,
            current_monitor=Monitor(imon.channel, imon.volts_per_ua) if imon else None,
        )


class MeterConfig(_Section):
    """`[meter]`: the SCPI meter or DAQ that reads the amplifier's monitors (optional)."""

    address: str | None = None
    visa_library: VisaLibrary = "@py"
    timeout_s: Duration = Field(default=2.0, gt=0, le=60)


class InterlockConfig(_Section):
    """`[interlock]`: a relay in the amplifier's HV-enable loop, the second way to remove HV.

    On its own instrument session (not the generator's), so it works when the generator
    does not answer. Closed = HV permitted; the bench opens it whenever HV must be off.
    """

    address: str | None = None
    channel: int = Field(default=201, ge=1, le=9999)
    visa_library: VisaLibrary = "@py"
    timeout_s: Duration = Field(default=1.0, gt=0, le=60)


class PressureHeadConfig(_Section):
    """`[pressure_head]`: the reservoir on a Zaber stage ("stage"), or set by hand ("manual")."""

    mode: Literal["stage", "manual"] = "stage"
    address: str | None = None
    baudrate: int = Field(default=115200, ge=300, le=10_000_000)
    device: int = Field(default=1, ge=1, le=99)
    timeout_s: Duration = Field(default=2.0, gt=0, le=60)
    metres_per_step: Length = Field(default=STAGE_METRES_PER_STEP, ge=1e-10, le=1e-2)
    head_zero_steps: int = Field(default=0, ge=-(10**9), le=10**9)
    min_position_steps: int = Field(default=0, ge=-(10**9), le=10**9)
    max_position_steps: int = Field(default=2_000_000, ge=-(10**9), le=10**9, validate_default=True)
    water_density_kg_m3: Density = Field(default=WATER_DENSITY_KG_M3, ge=100.0, le=1e5)
    gravity_m_s2: Acceleration = Field(default=STANDARD_GRAVITY_M_S2, ge=1.0, le=100.0)
    min_pressure_pa: Pressure = Field(default=0.0, ge=-100e3, le=100e3)
    max_pressure_pa: Pressure = Field(default=3000.0, ge=-100e3, le=100e3, validate_default=True)
    position_tolerance_steps: int = Field(default=2, ge=0, le=10**6)
    settle_time_s: Duration = Field(default=0.0, ge=0, le=3600)
    # How fast the stage carries the reservoir (its configured maximum speed): how long a
    # case's pressure takes to set, in the plan (`check`, the live line's time left).
    speed_m_per_s: Speed = Field(default=5e-3, ge=1e-6, le=1.0)
    # The reservoir's inner diameter: the water the dome holds comes out of it, so its level
    # (the head) falls by V_dome / area as the dome fills. None: so wide that it does not
    # move. From a 5 mm tube (the dome's few cm^3 would empty a metre of it) to a 2 m tank.
    reservoir_diameter: Length | None = Field(default=None, ge=5e-3, le=2.0)
    move_timeout_s: Duration = Field(default=120.0, gt=0, le=86_400)
    poll_interval_s: Duration = Field(default=0.1, ge=1e-3, le=60)
    home_if_needed: bool = True
    # What fills the pipe and the dome: with water the pressure falls by rho g z inside the
    # dome (the models' water column, on by default; a protocol's water_column overrides).
    medium: Literal["water", "air"] = "water"

    @field_validator("max_pressure_pa")
    @classmethod
    def _check_pressure_range(cls, value: float, info: ValidationInfo) -> float:
        low = info.data.get("min_pressure_pa")
        if low is not None and not (low <= value):
            raise ValueError(f"max_pressure_pa = {value:g} Pa is below min_pressure_pa = {low:g} Pa")
        return value

    @field_validator("max_position_steps")
    @classmethod
    def _check_travel(cls, value: int, info: ValidationInfo) -> int:
        low = info.data.get("min_position_steps")
        if low is not None and not (low <= value):
            raise ValueError(f"max_position_steps = {value} is below min_position_steps = {low}")
        return value

    def settings(self) -> HeadSettings:
        """The driver's view of this section."""
        return HeadSettings(
            water_density_kg_m3=self.water_density_kg_m3,
            gravity_m_s2=self.gravity_m_s2,
            min_pressure_pa=self.min_pressure_pa,
            max_pressure_pa=self.max_pressure_pa,
            head_zero_steps=self.head_zero_steps,
            min_position_steps=self.min_position_steps,
            max_position_steps=self.max_position_steps,
            position_tolerance_steps=self.position_tolerance_steps,
            settle_time_s=self.settle_time_s,
            move_timeout_s=self.move_timeout_s,
            poll_interval_s=self.poll_interval_s,
            home_if_needed=self.home_if_needed,
        )


class TransducerConfig(_Section):
    """`[transducer]`: an Alicat-style gauge pressure transducer (optional)."""

    address: str | None = None
    baudrate: int = Field(default=19200, ge=300, le=10_000_000)
    unit: str = "kPa"
    unit_id: str = Field(default="A", pattern=r"^[A-Z]$")
    timeout_s: Duration = Field(default=1.0, gt=0, le=60)

    @field_validator("unit")
    @classmethod
    def _known_unit(cls, value: str) -> str:
        if value not in TRANSDUCER_UNITS_PA:
            raise ValueError(f"unit {value!r} is not one of {', '.join(TRANSDUCER_UNITS_PA)}")
        return value


class CameraConfig(LensFields):
    """`[camera]`: a device index, a stream URL, or a folder of images / a video to replay.

    Optional hints for a view the vision cannot decide alone (`dea_bench.vision.hints`):
    roi_px = [x0, y0, x1, y1] (px of the full frame, x1 and y1 exclusive), the region the
    dome stays in; rim_row_px, the rim's row at the frame's middle column, and tilt_rad
    (the rim's angle, y growing with x for a positive tilt); metres_per_pixel, the scale
    (a length per pixel, e.g. "25.4um"); elevation_rad, the camera's elevation above the
    clamp plane (negative below); distance_m, the camera's distance from the pipe's axis;
    gamma, the camera's tone curve (edges are located in linear light); the lens (fx_px, fy_px,
    cx_px, cy_px, k1, k2, p1, p2, k3: `LensFields`, as `dea-bench calibrate-camera` prints them,
    with the width and height it was calibrated at), which the vision corrects every frame for.
    metres_per_pixel_tolerance, the given scale's relative +- tolerance (e.g. "0.2%").
    """

    source: int | str = 0
    width: int | None = Field(default=None, gt=0, le=20_000)
    height: int | None = Field(default=None, gt=0, le=20_000)
    roi_px: list[int] | None = None  # [x0, y0, x1, y1]
    rim_row_px: float | None = Field(default=None, ge=0, le=20_000)
    tilt_rad: float | None = Field(default=None, ge=-0.5, le=0.5)
    metres_per_pixel: Length | None = Field(default=None, gt=0, le=1e-2)
    # A given scale's stated relative +- tolerance (its uncertainty in the apex's budget).
    metres_per_pixel_tolerance: Fraction | None = Field(default=None, ge=0, lt=1)
    # The camera's elevation above the clamp plane (negative: below), checked against the
    # frame's own estimate; its distance from the pipe's axis (perspective). Optional.
    elevation_rad: float | None = Field(default=None, ge=-0.5, le=0.5)
    distance_m: Length | None = Field(default=None, gt=0, le=100.0)
    # The camera's tone curve, grey = linear^(1/gamma) (1: linear, ~2.2: sRGB); else estimated.
    gamma: float | None = Field(default=None, ge=0.5, le=3.0)
    # One frame's grab, in the plan: a video camera's frame period (30 fps by default).
    frame_interval_s: Duration = Field(default=1.0 / 30.0, ge=0, le=60)

    @field_validator("roi_px")
    @classmethod
    def _check_roi(cls, value: list[int] | None, info: ValidationInfo) -> list[int] | None:
        if value is not None:
            if len(value) != 4:
                raise ValueError(f"roi_px {value}: four whole pixel numbers [x0, y0, x1, y1]")
            x0, y0, x1, y1 = value
            if not (0 <= x0 and 0 <= y0 and x1 - x0 >= 32 and y1 - y0 >= 32):
                raise ValueError(f"roi_px {value}: needs 0 <= x0, 0 <= y0 and at least 32 px to x1 and y1")
            width, height = info.data.get("width"), info.data.get("height")
            if (width is not None and x1 > width) or (height is not None and y1 > height):
                raise ValueError(f"roi_px {value} reaches beyond the {width}x{height} frame")
        return value

    @field_validator("tilt_rad")
    @classmethod
    def _tilt_with_rim(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and info.data.get("rim_row_px") is None:
            raise ValueError("tilt_rad is a hint only together with rim_row_px")
        return value


class BenchConfig(_Section):
    """A whole bench file. With `[simulation]` the bench is simulated and addresses are unused."""

    description: str = ""
    # The watchdog samples the monitors this often while HV can be on (its own meter session).
    watchdog_rate_hz: float = Field(default=200.0, ge=1.0, le=10_000.0, allow_inf_nan=False)
    # Without a current monitor the watchdog cannot see a breakdown's current: refused unless allowed.
    allow_no_current_monitor: bool = False
    function_generator: FunctionGeneratorConfig = Field(default_factory=FunctionGeneratorConfig)
    amplifier: AmplifierConfig = Field(default_factory=AmplifierConfig)
    meter: MeterConfig | None = None
    interlock: InterlockConfig | None = None
    pressure_head: PressureHeadConfig = Field(default_factory=PressureHeadConfig)
    transducer: TransducerConfig | None = None
    camera: CameraConfig = Field(default_factory=CameraConfig)
    simulation: SimulationConfig | None = None

    def timing(self) -> BenchTiming:
        """What this bench adds to a protocol's plan (`Protocol.estimated_duration_s`)."""
        head = self.pressure_head
        sim = self.simulation
        speed = None
        if head.mode == "stage":
            speed = sim.stage_speed_m_per_s if sim is not None and sim.stage_speed_m_per_s else head.speed_m_per_s
        frame_s = sim.camera.frame_interval_s if sim is not None else self.camera.frame_interval_s
        start_m = 0.0
        if sim is not None and sim.start_steps is not None:
            start_m = (sim.start_steps - head.head_zero_steps) * head.metres_per_step
        return BenchTiming(
            head_speed_m_per_s=speed,
            head_settle_s=head.settle_time_s,
            head_start_m=start_m,
            frame_s=frame_s,
            water_density_kg_m3=head.water_density_kg_m3,
            gravity_m_s2=head.gravity_m_s2,
        )

    @property
    def simulated(self) -> bool:
        """True when the bench file has a `[simulation]` section."""
        return self.simulation is not None

    def problems(self) -> list[str]:
        """Return the cross-section problems as 'field: message' lines (empty when none)."""
        problems = []
        camera = self.camera
        problems += camera.lens_problems("camera", (camera.width, camera.height))
        if self.simulation is not None:
            size = (camera.width or CAMERA_WIDTH_PX, camera.height or CAMERA_HEIGHT_PX)
            problems += self.simulation.camera.lens_problems("simulation.camera", size)
        amp = self.amplifier
        for name, monitor in (("voltage_monitor", amp.voltage_monitor), ("current_monitor", amp.current_monitor)):
            if monitor is not None and self.meter is None:
                problems.append(f"amplifier.{name}: needs a [meter] section to be read")
        if self.simulated:
            if "source" in self.camera.model_fields_set:  # refused, never silently ignored
                problems.append(
                    f"camera.source = {self.camera.source!r}: a simulated bench renders its own frames and "
                    "cannot use a camera source; remove it, or remove [simulation] to run on this camera"
                )
            if self.pressure_head.mode == "manual":
                problems.append("pressure_head.mode = 'manual': a simulated bench has a stage; use 'stage'")
            return problems
        required = [("function_generator.address", self.function_generator.address)]
        if self.meter is not None:
            required.append(("meter.address", self.meter.address))
        if self.interlock is not None:
            required.append(("interlock.address", self.interlock.address))
        if self.pressure_head.mode == "stage":
            required.append(("pressure_head.address", self.pressure_head.address))
        if self.transducer is not None:
            required.append(("transducer.address", self.transducer.address))
        for name, value in required:
            if not value:
                problems.append(f"{name}: required for a real bench (there is no [simulation] section)")
        serial_fields = {"pressure_head.address", "transducer.address"}
        kinds = {name: "serial" if name in serial_fields else "visa" for name, _ in required}
        problems += placeholder_problems(required, kinds)
        return problems


def simulated_bench_config() -> BenchConfig:
    """The built-in simulated bench: every default, both monitors, a meter, an interlock, a transducer."""
    return BenchConfig(
        description="built-in simulated bench",
        amplifier=AmplifierConfig(voltage_monitor=VoltageMonitorConfig(), current_monitor=CurrentMonitorConfig()),
        meter=MeterConfig(),
        interlock=InterlockConfig(),
        transducer=TransducerConfig(),
        simulation=SimulationConfig(),
    )


def load_bench(path: Path | None) -> BenchConfig:
    """Load and check a bench file; None gives the built-in simulated bench.

    Raises ConfigError listing every problem as 'FILE: field = VALUE: message'.
    """
    if path is None:
        return simulated_bench_config()
    config = load_model(path, BenchConfig)
    problems = config.problems()
    if problems:
        raise ConfigError([f"{path}: {problem}" for problem in problems])
    return config
