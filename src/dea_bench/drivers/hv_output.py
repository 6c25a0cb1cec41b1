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

from typing import Protocol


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
