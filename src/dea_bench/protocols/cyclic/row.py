"""One steps.csv row of a cyclic run: one measured frame, at a known phase of its step's wave.

SI floats with the unit in every name; None where a value was not measured. A row that
closes a measured cycle carries that cycle's amplitude (highest minus lowest apex) and
mean, measured and predicted; every row carries the run's cycles completed and time at
voltage so far (`dea_bench.protocols.cyclic.counting`), which the lifetime table reads.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class FrameRow:
    """A measured frame (see docs/cyclic.md for each column)."""

    time_s: float
    step: int
    case: int
    waveform: str
    frequency_hz: float | None
    cycle: int | None  # the wave's cycle the frame fell in (None: a DC hold)
    phase: float | None  # in [0, 1) of that cycle
    voltage_set_v: float  # the output expected at the frame's time
    voltage_peak_v: float
    voltage_monitor_v: float | None
    current_a: float | None
    pressure_set_pa: float
    pressure_measured_pa: float | None
    radius_m: float
    apex_predicted_m: float | None
    apex_measured_m: float | None
    apex_uncertainty_m: float | None
    error_m: float | None
    vision_quality: str
    step_status: str
    cycles: int
    time_at_voltage_s: float
    measured_cycle: int | None = None  # the cycle this row closes (timed: the wave's; stroboscopic: the group)
    cycle_amplitude_m: float | None = None
    cycle_mean_m: float | None = None
    cycle_amplitude_predicted_m: float | None = None
    cycle_mean_predicted_m: float | None = None
    frame: str | None = None

    def as_record(self) -> dict[str, Any]:
        """The row as steps.csv and `on_step` get it: column name to value, in column order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(FrameRow))
TEXT_COLUMNS: tuple[str, ...] = ("waveform", "vision_quality", "step_status", "frame")
