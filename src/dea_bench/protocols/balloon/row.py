"""One steps.csv row of a balloon run: a frozen dataclass, from which every column list derives.

SI floats with the unit in every name; None where a value was not measured (no monitor,
an unmeasurable frame). The step loop builds a `StepRow`; the record's header is
`COLUMNS`; the calibration's columns and the report's number columns are taken from it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class StepRow:
    """A measured step (see docs/runs.md for each column)."""

    time_s: float
    step: int
    case: int
    voltage_set_v: float
    voltage_monitor_v: float | None
    current_a: float | None
    current_max_a: float | None
    pressure_set_pa: float
    pressure_measured_pa: float | None
    radius_m: float
    apex_predicted_m: float | None
    apex_measured_m: float | None
    apex_uncertainty_m: float | None
    error_m: float | None
    error_rel: float | None
    model: str
    prediction_status: str
    vision_quality: str
    step_status: str
    frame: str | None = None
    # the apex's uncertainty by source, m (dea_bench.protocols.balloon.uncertainty); the total
    # in quadrature is apex_uncertainty_m
    apex_sigma_fit_m: float | None = None
    apex_sigma_floor_m: float | None = None
    apex_sigma_rim_m: float | None = None
    apex_sigma_view_m: float | None = None
    apex_sigma_scale_m: float | None = None
    apex_sigma_pressure_m: float | None = None
    apex_sigma_repeat_m: float | None = None
    # live calibration and the tolerance band (dea_bench.protocols.balloon.calibration), SI
    apex_calibrated_m: float | None = None
    apex_predicted_low_m: float | None = None
    apex_predicted_high_m: float | None = None
    calibrated_modulus_pa: float | None = None
    calibrated_modulus_sigma_pa: float | None = None

    def as_record(self) -> dict[str, Any]:
        """The row as steps.csv and `on_step` get it: column name to value, in column order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(StepRow))
# What the live calibration fills in (its `row_values`), the last five columns.
CALIBRATION_COLUMNS: tuple[str, ...] = COLUMNS[COLUMNS.index("apex_calibrated_m") :]
# The apex uncertainty's terms (the budget's `ROW_COLUMNS`).
BUDGET_COLUMNS: tuple[str, ...] = COLUMNS[COLUMNS.index("apex_sigma_fit_m") : COLUMNS.index("apex_sigma_repeat_m") + 1]
# Text columns; every other column reads back as a float (an empty cell: not measured).
TEXT_COLUMNS: tuple[str, ...] = ("model", "prediction_status", "vision_quality", "step_status", "frame")
