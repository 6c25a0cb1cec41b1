"""The run-time safety settings every HV run shares (the `[safety]` table's common part).

Balloon and uniaxial protocols both extend `RunSafety` with what their own pre-flight
needs (snap-through margins, a field limit); the bench guard that watches a run reads
only these fields.
"""

from __future__ import annotations

from pydantic import BaseModel, Field

from dea_bench.core.fileio import FILE_MODEL_CONFIG
from dea_bench.core.units import Current, Duration, Fraction, Voltage


class RunSafety(BaseModel):
    """Abort thresholds and polling that hold for any HV run, whatever the specimen."""

    model_config = FILE_MODEL_CONFIG

    current_limit: Current | None = Field(default=None, gt=0, description="None: the bench's")
    monitor_collapse: Fraction = Field(
        default=0.5, gt=0, lt=1, description="monitor below this fraction of the setpoint"
    )
    monitor_check_above: Voltage = Field(default=200.0, ge=0, description="monitor check only above this setpoint")
    monitor_over: Fraction = Field(
        default=0.2, gt=0, le=10, description="watchdog: monitor above this fraction over the setpoint (+ check_above)"
    )
    retries: int = Field(default=2, ge=0, le=10, description="retries after an instrument timeout")
    poll_interval: Duration = Field(default=0.5, ge=1e-3, le=60, description="safety poll period in a dwell")
    stage_check_interval: Duration = Field(
        default=1.0, ge=1e-3, le=3600, description="how often slow instruments (stage, interlock) are checked"
    )
