"""What every protocol kind shares: the voltage steps, the metadata table, the report, the kind's shape.

`ProtocolKind` is what a kind gives the session (`dea_bench.session`), the commands and the
Python API; `dea_bench.protocols.registry` finds the kind of a file, an object or a run.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from dea_bench.core.fileio import FILE_MODEL_CONFIG
from dea_bench.core.ranges import (
    MAX_STEPS,
    MAX_VOLTAGE_V,
    MAX_WAIT_S,
)
from dea_bench.core.units import Duration, Voltage, VoltageRate

# Default breakdown field at the pole: PDMS is usually quoted at 80-100 V/um for thin
# pre-stretched films, but the balloon's membrane is hand-cast (defects), the grease
# electrode's edge concentrates the field, and the true field grows as the pole thins.
# 60 V/um leaves a third below the low end of the quoted range.
DEFAULT_BREAKDOWN_FIELD_V_PER_M = 60e6

# A film's thickness known only nominally: one standard uncertainty of 5 % of t0 (5 um on
# 100 um). A hand-cast PDMS film whose thickness was not measured carries the applicator's
# gap (set to a few um), its levelling on the plate and the ~1 % cure shrinkage: the films
# of one batch scatter by a few percent, and 5 % at one sigma is the customary +-10 % at two
# that an experimentalist would state for an unmeasured film. A film measured with a
# micrometer or profilometer states its own, smaller, uncertainty. The uniaxial study's
# default, and what the prediction band's plausibility check assumes where none is stated.
UNMEASURED_THICKNESS_TOLERANCE = 0.05


class VoltageSpec(BaseModel):
    """`[voltage]`: the steps (a list, or start/stop/step), the sweep shape and the timing."""

    model_config = FILE_MODEL_CONFIG

    steps: list[Voltage] | None = Field(default=None, max_length=MAX_STEPS)
    start: Voltage | None = Field(default=None, le=MAX_VOLTAGE_V)
    stop: Voltage | None = Field(default=None, le=MAX_VOLTAGE_V)
    step: Voltage | None = Field(default=None, gt=0, le=MAX_VOLTAGE_V)
    sweep: Literal["up", "up-down"] = "up"
    repeats: int = Field(default=1, ge=1, le=1000)
    dwell: Duration = Field(default=2.0, ge=0, le=MAX_WAIT_S, description="wait at each step before the frames, s")
    # 1 V/s is a 50-minute ramp to 3 kV; the bench's slew rate caps the top (pre-flight).
    ramp_rate: VoltageRate = Field(default=500.0, ge=1.0, le=1e6, description="V/s between steps")
    ramp_step: Voltage = Field(default=50.0, ge=1.0, le=MAX_VOLTAGE_V, description="largest ramp increment, V")

    @field_validator("steps")
    @classmethod
    def _steps_valid(cls, steps: list[float] | None) -> list[float] | None:
        if steps is None:
            return None
        if not steps:
            raise ValueError("steps must list at least one voltage")
        bad = [v for v in steps if not (0.0 <= v <= MAX_VOLTAGE_V)]
        if bad:
            raise ValueError(
                f"voltages must be >= 0 V (the amplifier is positive only) and <= {MAX_VOLTAGE_V:g} V, got {bad[:5]}"
            )
        return steps

    @field_validator("start", "stop")
    @classmethod
    def _non_negative(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and not (0.0 <= value < math.inf):
            raise ValueError(f"{info.field_name} must be >= 0 V, got {value!r}")
        return value

    @model_validator(mode="after")
    def _one_form(self) -> VoltageSpec:
        ranged = (self.start, self.stop, self.step)
        if self.steps is not None:
            if any(v is not None for v in ranged):
                raise ValueError("give either steps = [...] or start/stop/step, not both")
            return self
        if any(v is None for v in ranged):
            raise ValueError("give steps = [...] or all of start, stop and step")
        assert self.start is not None and self.stop is not None and self.step is not None
        if not (self.start <= self.stop):
            raise ValueError(f"start {self.start} V must not exceed stop {self.stop} V")
        count = (self.stop - self.start) / self.step
        if not (count < MAX_STEPS):  # before anything builds the list
            raise ValueError(
                f"step {self.step:g} V from {self.start:g} V to {self.stop:g} V makes {count:.3g} steps, "
                f"more than {MAX_STEPS}"
            )
        if abs(count - round(count)) > 1e-6:
            raise ValueError(f"step {self.step} V does not divide stop - start = {self.stop - self.start} V evenly")
        return self

    def step_count(self) -> int:
        """Return how many steps one pass of `sequence_v` has, without building it."""
        if self.steps is not None:
            levels = len(self.steps)
        else:
            assert self.start is not None and self.stop is not None and self.step is not None
            levels = round((self.stop - self.start) / self.step) + 1
        per_sweep = 2 * levels - 1 if self.sweep == "up-down" else levels
        return per_sweep * self.repeats

    def levels_v(self) -> list[float]:
        """Return one sweep's voltages in V (before up-down and repeats)."""
        if self.steps is not None:
            return list(self.steps)
        assert self.start is not None and self.stop is not None and self.step is not None
        count = round((self.stop - self.start) / self.step)
        # Round to the microvolt so 0.1 kV steps read 300.0, not 300.00000000000006.
        return [round(self.start + i * self.step, 6) for i in range(count + 1)]

    def sequence_v(self) -> list[float]:
        """Return every step voltage in V in run order (sweep shape and repeats applied)."""
        levels = self.levels_v()
        one = levels + levels[-2::-1] if self.sweep == "up-down" else levels
        return one * self.repeats


class MetadataSpec(BaseModel):
    """`[metadata]` (optional): who ran it, on which sample; copied into run.json as written.

    `operator`, `sample` and `notes` are named; any other key (`batch = "B7"`,
    `cured = 2026-12-01`) is kept too, as its TOML value.
    """

    model_config = ConfigDict(extra="allow", frozen=True)

    operator: str = ""
    sample: str = ""
    notes: str = ""

    def to_json(self) -> dict[str, object]:
        """Return every field, the extra ones included (dates as ISO text)."""
        return {
            key: value if isinstance(value, (str, int, float, bool)) else str(value)
            for key, value in self.model_dump().items()
        }


@dataclass(frozen=True)
class Report:
    """What a kind's report wrote: the summary text and the plot files."""

    summary: str
    plots: list[Path]


class CheckProgress(Protocol):
    """Who hears how a slow pre-flight goes (the command line's stderr): `begin` once, before
    any solve, with what will take long (`what`: "model neo-hookean-full solves each of the 9
    steps in full") and about how long, s; `advance` after each step solved (`done` of the
    `total` announced, `label` that step, `share` the part of the expected time its steps so
    far account for: the first step of a case carries a search of its own); `end` once. A
    fast pre-flight calls none of them."""

    def begin(self, what: str, total: int, expected_s: float) -> None: ...
    def advance(self, done: int, label: str, share: float) -> None: ...
    def end(self) -> None: ...


@dataclass(frozen=True)
class ProtocolCheck:
    """`check` of a protocol on a bench file: every problem, notes on the bench, the plan.

    `checks`: the kind's per-step verdicts (the balloon kind's `StepCheck`s; empty for a
    kind without a model prediction per step). An empty `problems` means the protocol may run.
    """

    protocol: Any
    problems: list[str]
    notes: list[str] = field(default_factory=list)
    checks: list[Any] = field(default_factory=list)
    estimated_duration_s: float = 0.0  # on this bench: its stage moves and frames included


@dataclass
class RunContext:
    """What the session hands a kind's `execute`: everything decided before the bench opens.

    `make_recorder(columns=...)` makes the run folder's Recorder with the kind's steps.csv
    columns; `bench_record` is what run.json says of a bench given as a BenchConfig.
    """

    protocol: Any
    config: Any  # dea_bench.bench.config.BenchConfig
    clock: Any  # dea_bench.core.clock.Clock
    run_dir: Path
    stop_event: threading.Event
    make_recorder: Callable[..., Any]
    live: Any = None
    on_step: Callable[[dict[str, Any]], None] | None = None
    check: ProtocolCheck | None = None
    refuse: Callable[[Any], list[str]] = lambda bench: []  # the open bench's own refusals (the watchdog's rate)
    pause_event: threading.Event | None = None  # set: pause (HV off, verified), cleared: resume (kinds that can)


@dataclass
class KindOutcome:
    """What a kind's `execute` returns: the guard's RunResult (None: refused once open), and extras."""

    result: Any  # dea_bench.safety.guard.RunResult
    run_id: str = ""
    refused: list[str] = field(default_factory=list)
    fit: Any = None  # a uniaxial study's StudyFit
    material_paths: list[str] = field(default_factory=list)


def run_on_specimen_bench(
    context: RunContext, columns: tuple[str, ...], loop: Callable[[Any, Any], Any]
) -> KindOutcome:
    """Open the bench with the protocol's first case's specimen (a `BenchSession`: its
    `remount(membrane)` changes the specimen), stop at the open bench's own refusals, else
    make the recorder with `columns`, run `loop(session, recorder)` and return its result;
    the bench is closed however this ends."""
    from dea_bench.bench import specimen_change  # the bench layer, loaded when a run opens one

    protocol = context.protocol
    specimen = protocol.membrane(protocol.cases()[0].radius_m)
    session = specimen_change.BenchSession(context.config, context.clock, specimen)
    try:
        refused = context.refuse(session.bench)
        if refused:
            return KindOutcome(None, refused=refused)
        recorder = context.make_recorder(columns=columns)
        return KindOutcome(loop(session, recorder), run_id=recorder.run_id)
    finally:
        session.close()


@dataclass(frozen=True)
class ProtocolKind:
    """One protocol kind, as the session, the commands and the Python API use it.

    `load(path)` validates a file; `check(protocol, config, progress=None)` pre-flights it
    (nothing opened; a `CheckProgress` hears how a slow pre-flight goes);
    `plan(check)` is what `dea-bench check` prints (lines, and the line it ends on when
    nothing is refused); `run_size_bytes(protocol, config)` the run folder's estimate;
    `execute(context)` opens the bench, runs the step loop over a guard and closes it;
    `report(run_dir, profile_steps, reference)` draws a recorded run; `is_run(run_dir)`
    says whether a run folder holds this kind; `protocol_type` is its protocol's class;
    `live_panel()` what its live page draws.
    """

    name: str
    protocol_type: type
    load: Callable[[Path], Any]
    check: Callable[..., ProtocolCheck]  # (protocol, config, progress: CheckProgress | None = None)
    plan: Callable[[ProtocolCheck], tuple[list[str], str]]
    run_size_bytes: Callable[[Any, Any], int]
    execute: Callable[[RunContext], KindOutcome]
    report: Callable[..., Report]
    is_run: Callable[[Path], bool]
    # The kind's panel on the live page (`run --view`): returns a dea_bench.run.live_page.LivePanel.
    live_panel: Callable[[], Any] | None = None
