"""The HV seam: what any HV output must do for the guard, the watchdog and the HV-off check.

Everything that energizes the membrane or proves it de-energized goes through an
`HvOutput`: the guard sets, enables and disables it; `dea_bench.safety.hv_off` proves it
off by its own read-back (`output_reads_off`) and its voltage monitor; the step loop and
the watchdog read its monitors. `dea_bench.drivers.hv_amplifier.HVAmplifier` (a function
generator programming an amplifier of fixed gain) is the one on this bench; another HV
source (an amplifier with its own serial interface, a supply with a remote setpoint) is a
driver that fits this protocol, and nothing above the drivers changes. docs/hv-seam.md
is the page a new HV driver is written from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

# The periodic shapes an HV output is asked for (the AFG3000's names).
WAVE_SHAPES = ("SIN", "SQU", "RAMP")


@dataclass(frozen=True)
class Wave:
    """A periodic output at the HV terminal, V: what a cyclic step tells the amplifier to make.

    `shape` "SIN", "SQU" or "RAMP" between `low_v` and `high_v` at `frequency_hz`; `duty`
    the square's fraction of the period high, `symmetry` the ramp's fraction rising (0.5: a
    triangle); `cycles` per burst (None: until stopped). The square's edges slew at
    `slew_v_per_s` (the amplifier's). Every shape starts at `low_v` (the sine at -90
    degrees, the square with its high part, the ramp rising) and rests there before its
    start and after its last cycle.
    """

    shape: str
    low_v: float
    high_v: float
    frequency_hz: float
    duty: float = 0.5
    symmetry: float = 0.5
    cycles: int | None = None
    slew_v_per_s: float = math.inf

    @property
    def period_s(self) -> float:
        """One cycle, s."""
        return 1.0 / self.frequency_hz

    def level_v(self, since_start_s: np.ndarray | float) -> np.ndarray:
        """The output expected `since_start_s` after the burst's start, V (vectorised)."""
        t = np.asarray(since_start_s, dtype=float)
        low, swing = self.low_v, self.high_v - self.low_v
        x = np.mod(t * self.frequency_hz, 1.0)
        if self.shape == "SIN":
            v = low + swing * 0.5 * (1.0 - np.cos(2.0 * np.pi * x))
        elif self.shape == "SQU":
            tau = x * self.period_s
            high_s = self.duty * self.period_s
            # The edges complete within each part (the pre-flight refuses a square they would not).
            rising = np.minimum(self.high_v, low + self.slew_v_per_s * tau)
            falling = np.maximum(low, self.high_v - self.slew_v_per_s * (tau - high_s))
            v = np.where(tau < high_s, rising, falling)
        elif self.shape == "RAMP":
            s = self.symmetry
            up = x / s if s > 0 else np.ones_like(x)
            down = (1.0 - x) / (1.0 - s) if s < 1 else np.zeros_like(x)
            v = low + swing * np.where(x < s, up, down)
        else:
            raise ValueError(f"shape {self.shape!r} is not one of {', '.join(WAVE_SHAPES)}")
        outside = t < 0.0
        if self.cycles is not None:
            outside = outside | (t >= self.cycles * self.period_s)
        return np.where(outside, low, v)

    def max_slope_v_per_s(self) -> float:
        """The steepest the output moves, V/s: the pre-flight's figure against the slew rate."""
        swing = self.high_v - self.low_v
        if self.shape == "SIN":
            return math.pi * self.frequency_hz * swing
        if self.shape == "RAMP":
            fastest = min(self.symmetry, 1.0 - self.symmetry)
            return math.inf if fastest <= 0.0 else swing * self.frequency_hz / fastest
        return self.slew_v_per_s


class HvSettings(Protocol):
    """The output's calibration the run reads (SI: V, V/V, V/s, A, s)."""

    @property
    def gain_v_per_v(self) -> float: ...
    @property
    def max_output_v(self) -> float: ...
    @property
    def slew_rate_v_per_s(self) -> float: ...
    @property
    def current_limit_a(self) -> float: ...
    @property
    def hv_off_threshold_v(self) -> float: ...
    @property
    def hv_off_timeout_s(self) -> float: ...


class HvOutput(Protocol):
    """An HV output in volts at the HV terminal; its monitors read None when not fitted.

    `set_voltage_v` refuses (LimitError, nothing sent) outside [0, max_output_v];
    `make_safe` switches the output off first, then the setpoint to 0, and is idempotent;
    `output_reads_off` reads the output's own state back from the instrument (never a
    cached flag); `off_path` names that path in the record ("generator" for an amplifier
    programmed by a function generator).
    """

    @property
    def settings(self) -> HvSettings: ...
    @property
    def off_path(self) -> str: ...

    enabled: bool
    setpoint_v: float | None

    def enable(self) -> None: ...
    def disable(self) -> None: ...
    def set_voltage_v(self, voltage_v: float) -> None: ...
    def output_reads_off(self) -> bool: ...
    def measured_voltage_v(self) -> float | None: ...
    def measured_current_a(self) -> float | None: ...
    def measured_monitors(self) -> tuple[float | None, float | None]: ...
    def make_safe(self) -> None: ...


class HvWaveOutput(HvOutput, Protocol):
    """An HV output that also makes periodic waves (the cyclic kind needs one).

    `set_waveform(wave)` programs `wave` through 0 V and leaves the output off (LimitError,
    nothing sent, outside [0, max_output_v]); `trigger()` starts one burst of `wave.cycles`;
    `configure()` goes back to DC at 0 V, output off; `verify_configuration()` reads back
    everything set and raises InstrumentError (output off) on a difference;
    `configuration_lost()` names the settings an instrument reset would undo (the load
    setting, the hardware limits), empty when they hold.
    """

    def set_waveform(self, wave: Wave) -> None: ...
    def trigger(self) -> None: ...
    def configure(self) -> None: ...
    def verify_configuration(self) -> None: ...
    def configuration_lost(self) -> list[str]: ...
