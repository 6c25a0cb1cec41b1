"""The breakdown and overvoltage signatures, and the output they are judged against.

One home for the step loop's poll (`dea_bench.safety.guard`) and the watchdog
(`dea_bench.safety.watchdog`): both judge a reading of the monitors with `judge`, against
the output the amplifier should have now (`OutputTrajectory`: the last setpoint,
approached at the amplifier's slew rate; or a periodic `Wave`, followed from the bench
time its burst was triggered). The signatures:

- current over the run's limit, plus the charging current C dV/dt the expected output
  draws from the membrane's capacitance C (`breakdown`);
- voltage monitor collapsed below (1 - monitor_collapse) x the lowest output expected
  around the reading, once that is above monitor_check_above (`breakdown`);
- voltage monitor above (1 + monitor_over) x the larger of the highest expected output
  and the setpoint (the wave's peak), + monitor_check_above (`overvoltage`);
- in a wave, the monitor above (1 + monitor_over) x the highest output expected around
  the reading + monitor_check_above while that is below the peak: the output does not
  follow the wave down (`output_stuck`).

"Around the reading" is within `phase_window_s` either side: the bench's clock and the
generator's phase, and a meter's scan, agree only to a few ms. For a DC setpoint the
expected output is one value and the window changes nothing.

NaN never passes a check (`not (x <= limit)`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dea_bench.drivers.hv_output import Wave

# How far apart the bench's time of a reading and the generator's phase may be, s: the
# trigger's latency on a LAN or USB instrument and a meter's scan (a few ms each).
PHASE_WINDOW_S = 5e-3
# Points a window is sampled at for the expected output's range and slope.
WINDOW_POINTS = 41


@dataclass(frozen=True)
class SignatureLimits:
    """The signatures' thresholds, SI (the run's `[safety]` and the amplifier's slew rate)."""

    current_limit_a: float
    monitor_collapse: float
    monitor_check_above_v: float
    monitor_over: float
    slew_rate_v_per_s: float
    phase_window_s: float = PHASE_WINDOW_S


def judge(
    setpoint_v: float,
    expected_v: float,
    monitor_v: float | None,
    current_a: float | None,
    limits: SignatureLimits,
    seen_by: str = "",
    *,
    expected_high_v: float | None = None,
    charging_a: float = 0.0,
) -> tuple[str, str] | None:
    """Return (reason, detail) when the monitors show a breakdown, overvoltage or stuck-output
    signature, else None.

    `setpoint_v`: the amplifier's setpoint (V; a wave's peak); `expected_v`: the output it
    should have now, or the lowest around now in a wave (V); `expected_high_v`: a wave's
    highest output around now (None: a DC setpoint, `expected_v`); `charging_a`: the
    charging current the expected output draws, A; `monitor_v`, `current_a`: the monitors
    (None: not read); `seen_by`: who saw it, for the detail ("the watchdog").
    """
    by = f" (seen by {seen_by})" if seen_by else ""
    allowed_a = limits.current_limit_a + charging_a
    if current_a is not None and not (current_a <= allowed_a):
        charging = f" + {charging_a * 1e6:.2f} uA charging" if charging_a > 0.0 else ""
        return "breakdown", (
            f"current {current_a * 1e6:.2f} uA is over the limit {limits.current_limit_a * 1e6:.2f} uA{charging} "
            f"at setpoint {setpoint_v:.0f} V{by}"
        )
    if monitor_v is None:
        return None
    low_v = (1.0 - limits.monitor_collapse) * expected_v
    if expected_v >= limits.monitor_check_above_v and not (monitor_v >= low_v):
        return "breakdown", (
            f"voltage monitor collapsed to {monitor_v:.0f} V where the output should be "
            f"{expected_v:.0f} V (below {low_v:.0f} V) at setpoint {setpoint_v:.0f} V{by}"
        )
    top_v = expected_v if expected_high_v is None else expected_high_v
    high_v = (1.0 + limits.monitor_over) * max(top_v, setpoint_v) + limits.monitor_check_above_v
    if not (monitor_v <= high_v):
        return "overvoltage", (
            f"voltage monitor {monitor_v:.0f} V is far above the setpoint {setpoint_v:.0f} V "
            f"(above {high_v:.0f} V{'; seen by ' + seen_by if seen_by else ''})"
        )
    if expected_high_v is not None:
        follow_v = (1.0 + limits.monitor_over) * expected_high_v + limits.monitor_check_above_v
        if not (monitor_v <= follow_v):
            return "output_stuck", (
                f"voltage monitor {monitor_v:.0f} V where the wave should be at most {expected_high_v:.0f} V "
                f"(above {follow_v:.0f} V): the output does not follow the wave down{by}"
            )
    return None


class OutputTrajectory:
    """The output the amplifier should have (V over bench time s): the last setpoint,
    approached at the slew rate, or a wave (`set_wave`) once its burst has started."""

    def __init__(self, slew_rate_v_per_s: float) -> None:
        self.slew_v_per_s = slew_rate_v_per_s
        self.setpoint_v = 0.0  # what the record calls the setpoint: the DC target, or a wave's peak
        self._target_v = 0.0  # the DC level the output slews to (a wave's rest before its start)
        self._from_v = 0.0
        self._since_s = 0.0
        self.wave: Wave | None = None
        self.wave_start_s: float | None = None  # None: armed, resting at the wave's low level
        self.capacitance_f = 0.0  # the load's, for the charging current C dV/dt (0: not counted)

    def set(self, setpoint_v: float, t_s: float, from_v: float | None = None) -> None:
        """The setpoint becomes `setpoint_v` at `t_s`, from the output then (or `from_v`); a wave ends."""
        self._from_v = self.at(t_s) if from_v is None else from_v
        self._since_s = t_s
        self.setpoint_v = self._target_v = setpoint_v
        self.wave = None
        self.wave_start_s = None

    def set_wave(self, wave: Wave, t_s: float, start_s: float | None = None, from_v: float | None = None) -> None:
        """From `t_s` the output is `wave`: at rest at its low level (reached from the output
        then, or `from_v`) until `start_s` (None: not yet triggered), then following it. The
        setpoint is its peak."""
        self.set(wave.low_v, t_s, from_v)
        self.wave, self.wave_start_s = wave, start_s
        self.setpoint_v = wave.high_v

    def start_wave(self, start_s: float) -> None:
        """The wave's burst was triggered at bench time `start_s`."""
        self.wave_start_s = start_s

    def _levels_v(self, times_s: np.ndarray) -> np.ndarray:
        if self.wave is None or self.wave_start_s is None:
            return np.array([self.at(float(t)) for t in times_s])
        rest_v = np.array([self._dc_at(float(t)) for t in times_s])
        return np.where(times_s < self.wave_start_s, rest_v, self.wave.level_v(times_s - self.wave_start_s))

    def expected_range(self, t_s: float, window_s: float) -> tuple[float, float]:
        """The lowest and highest output expected within `window_s` of `t_s`, V (DC: `at(t_s)` twice)."""
        if self.wave is None or self.wave_start_s is None:
            level_v = self.at(t_s)
            return level_v, level_v
        levels_v = self._levels_v(np.linspace(t_s - window_s, t_s + window_s, WINDOW_POINTS))
        return float(levels_v.min()), float(levels_v.max())

    def charging_a(self, t_s: float, window_s: float) -> float:
        """The largest charging current C |dV/dt| the expected output draws within `window_s` of `t_s`, A."""
        if self.capacitance_f <= 0.0:
            return 0.0
        if self.wave is None or self.wave_start_s is None:  # a slewing DC level, or at rest
            moving = self._dc_at(max(t_s - window_s, self._since_s)) != self._dc_at(t_s + window_s)
            return self.capacitance_f * self.slew_v_per_s if moving and math.isfinite(self.slew_v_per_s) else 0.0
        times_s = np.linspace(t_s - window_s, t_s + window_s, WINDOW_POINTS)
        slopes = np.abs(np.diff(self._levels_v(times_s))) / np.diff(times_s)
        slope = min(float(slopes.max()), self.wave.max_slope_v_per_s())
        return self.capacitance_f * slope

    @property
    def since_s(self) -> float:
        """Bench time of the last change: a `set`, or a wave's start (`at` is exact from then on)."""
        return self._since_s if self.wave_start_s is None else max(self._since_s, self.wave_start_s)

    def at(self, t_s: float) -> float:
        """Return the output expected at bench time `t_s` (V), for `t_s` at or after `since_s`."""
        if self.wave is not None and self.wave_start_s is not None and t_s >= self.wave_start_s:
            return float(self.wave.level_v(t_s - self.wave_start_s))
        return self._dc_at(t_s)

    def _dc_at(self, t_s: float) -> float:
        elapsed_s = t_s - self._since_s
        reach_v = self.slew_v_per_s * elapsed_s if elapsed_s > 0.0 else 0.0  # an infinite slew: 0 at the set
        if self._target_v >= self._from_v:
            return min(self._target_v, self._from_v + reach_v)
        return max(self._target_v, self._from_v - reach_v)
