"""The breakdown and overvoltage signatures, and the output they are judged against.

One home for the step loop's poll (`dea_bench.safety.guard`) and the watchdog
(`dea_bench.safety.watchdog`): both judge a reading of the monitors with `judge`, against
the output the amplifier should have now (`OutputTrajectory`: the last setpoint,
approached at the amplifier's slew rate). The signatures:

- current over the run's limit (`breakdown`);
- voltage monitor collapsed below (1 - monitor_collapse) x the expected output, once that
  is above monitor_check_above (`breakdown`);
- voltage monitor above (1 + monitor_over) x the larger of the expected output and the
  setpoint, + monitor_check_above (`overvoltage`).

NaN never passes a check (`not (x <= limit)`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SignatureLimits:
    """The signatures' thresholds, SI (the run's `[safety]` and the amplifier's slew rate)."""

    current_limit_a: float
    monitor_collapse: float
    monitor_check_above_v: float
    monitor_over: float
    slew_rate_v_per_s: float


def judge(
    setpoint_v: float,
    expected_v: float,
    monitor_v: float | None,
    current_a: float | None,
    limits: SignatureLimits,
    seen_by: str = "",
) -> tuple[str, str] | None:
    """Return (reason, detail) when the monitors show a breakdown or overvoltage signature, else None.

    `setpoint_v`: the amplifier's setpoint (V); `expected_v`: the output it should have now
    (V); `monitor_v`, `current_a`: the monitors (None: not read); `seen_by`: who saw it, for
    the detail ("the watchdog").
    """
    by = f" (seen by {seen_by})" if seen_by else ""
    if current_a is not None and not (current_a <= limits.current_limit_a):
        return "breakdown", (
            f"current {current_a * 1e6:.2f} uA is over the limit {limits.current_limit_a * 1e6:.2f} uA "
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
    high_v = (1.0 + limits.monitor_over) * max(expected_v, setpoint_v) + limits.monitor_check_above_v
    if not (monitor_v <= high_v):
        return "overvoltage", (
            f"voltage monitor {monitor_v:.0f} V is far above the setpoint {setpoint_v:.0f} V "
            f"(above {high_v:.0f} V{'; seen by ' + seen_by if seen_by else ''})"
        )
    return None


class OutputTrajectory:
    """The output the amplifier should have: the last setpoint, approached at the slew rate (V, s)."""

    def __init__(self, slew_rate_v_per_s: float) -> None:
        self.slew_v_per_s = slew_rate_v_per_s
        self.setpoint_v = 0.0
        self._from_v = 0.0
        self._since_s = 0.0

    def set(self, setpoint_v: float, t_s: float, from_v: float | None = None) -> None:
        """The setpoint becomes `setpoint_v` at `t_s`, from the output then (or `from_v`)."""
        self._from_v = self.at(t_s) if from_v is None else from_v
        self._since_s = t_s
        self.setpoint_v = setpoint_v

    @property
    def since_s(self) -> float:
        """Bench time of the last `set` (`at` is exact from then on, not before it)."""
        return self._since_s

    def at(self, t_s: float) -> float:
        """Return the output expected at bench time `t_s` (V), for `t_s` at or after `since_s`."""
        elapsed_s = t_s - self._since_s
        reach_v = self.slew_v_per_s * elapsed_s if elapsed_s > 0.0 else 0.0  # an infinite slew: 0 at the set
        if self.setpoint_v >= self._from_v:
            return min(self.setpoint_v, self._from_v + reach_v)
        return max(self.setpoint_v, self._from_v - reach_v)
