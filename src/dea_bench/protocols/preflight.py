"""The pre-flight check: predict every step and list every reason not to energize.

Nothing here touches hardware. The safety reference is always the large-strain
neo-Hookean model (the linear models have no snap-through and would wave through a
state that does not exist), whatever model the protocol compares against.

Ramp points need no check of their own: within a case the pressure is fixed, so V_c is
one number and the true field and the limit-pressure test are monotonic in V; every ramp
point lies between two checked step voltages (or 0 V, where each case's pressure is
checked).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dea_bench.protocols.common import CheckProgress
from dea_bench.protocols.specimen import Case, Step
from dea_bench.safety.watchdog_check import current_monitor_problems

log = logging.getLogger(__name__)

SAFETY_MODEL = "neo-hookean"


class MembraneProtocol(Protocol):
    """What the pre-flight reads of a protocol on an inflated membrane (the balloon's, the cyclic kind's).

    `spec` has `safety` (`SafetySpec`), `voltage` (`ramp_rate`) and optionally `water_column`;
    `steps()` lists each step at the highest voltage it reaches.
    """

    @property
    def path(self) -> Path: ...
    @property
    def spec(self) -> Any: ...
    @property
    def model(self) -> str: ...
    def steps(self) -> list[Step]: ...
    def cases(self) -> list[Case]: ...
    def membrane(self, radius_m: float) -> Any: ...


@dataclass(frozen=True)
class ModelApi:
    """The model functions the pre-flight and the runner call (injectable for tests)."""

    predict: Callable[..., Any]
    snap_through_voltage: Callable[[Any, float], float]
    limit_pressure: Callable[[Any, float], float]

    @classmethod
    def default(cls) -> ModelApi:
        """Return the project's model: `dea_bench.model.predict` and its stability limits."""
        from dea_bench.model import predict
        from dea_bench.model.stability import limit_pressure, snap_through_voltage

        return cls(predict, snap_through_voltage, limit_pressure)


@dataclass(frozen=True)
class StepCheck:
    """One step with its prediction (protocol model) and safety figures (neo-Hookean)."""

    step: Step
    model: str
    apex_predicted_m: float | None
    status: str
    safety_status: str
    field_true_v_per_m: float | None
    pole_thickness_strain: float | None
    snap_through_voltage_v: float | None
    limit_pressure_pa: float | None
    problems: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        """Return True when this step raised no problem."""
        return not self.problems


def _element(value: Any, i: int) -> Any:
    """Return element `i` of an array field, the value of a scalar one, None for None."""
    if value is None:
        return None
    array = np.asarray(value)
    return array.reshape(-1)[i].item() if array.ndim else array.item()


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def _describe(step: Step) -> str:
    return (
        f"step {step.index} (case {step.case}: a = {step.radius_m * 1e3:g} mm, "
        f"p = {step.pressure_pa / 1e3:g} kPa, V = {step.voltage_v / 1e3:g} kV)"
    )


def predict_case(
    protocol: MembraneProtocol, steps: list[Step], model: str, api: ModelApi, water_column: bool = False
) -> Any:
    """Return one vectorised Prediction for `steps` (all of one case) with `model`."""
    membrane = protocol.membrane(steps[0].radius_m)
    voltages_v = np.array([s.voltage_v for s in steps], dtype=float)
    if water_column:
        return api.predict(membrane, steps[0].pressure_pa, voltages_v, model=model, water_column=True)
    return api.predict(membrane, steps[0].pressure_pa, voltages_v, model=model)


def _group_by_case(steps: list[Step]) -> list[list[Step]]:
    groups: list[list[Step]] = []
    for step in steps:
        if groups and groups[-1][0].case == step.case:
            groups[-1].append(step)
        else:
            groups.append([step])
    return groups


# A pre-flight expected to take longer than this (s) says so before it starts and shows each
# step solved (`CheckProgress`); a shorter one stays silent, as every fast model's is.
SLOW_CHECK_S = 3.0


def check_steps(
    protocol: MembraneProtocol,
    bench_config: Any = None,
    api: ModelApi | None = None,
    *,
    water_column: bool | None = None,
    progress: CheckProgress | None = None,
) -> list[StepCheck]:
    """Return a StepCheck for every step of `protocol` (problems included).

    The protocol model's prediction includes the water column where the run has one
    (`water_column`, default from the protocol and the bench: `water_column_for`);
    the safety reference's margins stay without it, whose V_c and p_lim are the lower.
    `progress` hears of a pre-flight that will be slow (its model's cost class: `SlowCheck`).
    """
    api = api or ModelApi.default()
    water = _water_column(protocol, bench_config, water_column)
    safety = protocol.spec.safety
    max_output_v = _bench_value(bench_config, "max_output_v")
    checks: list[StepCheck] = []
    groups = _group_by_case(protocol.steps())
    second = protocol.model != SAFETY_MODEL or water  # the protocol model's own prediction, besides the reference
    slow = SlowCheck.start(progress, protocol.model, groups if second else [], water)
    for group in groups:
        membrane = protocol.membrane(group[0].radius_m)
        pressure_pa = group[0].pressure_pa
        ref = predict_case(protocol, group, SAFETY_MODEL, api)
        pred = ref
        if second:
            with slow.case(group):
                pred = predict_case(protocol, group, protocol.model, api, water_column=water)
        snap_v = _element(ref.snap_through_voltage_v, 0)
        if snap_v is None:
            snap_v = api.snap_through_voltage(membrane, pressure_pa)
        snap_v = _finite(snap_v)
        case_problems = _settle_problems(protocol, group, membrane, api)
        for i, step in enumerate(group):
            limit_pa = _element(ref.limit_pressure_pa, i)
            if limit_pa is None:
                limit_pa = api.limit_pressure(membrane, step.voltage_v)
            limit_pa = _finite(limit_pa)
            status = str(_element(pred.status, i))
            safety_status = str(_element(ref.status, i))
            field_v_per_m = _finite(_element(ref.field_true_v_per_m, i))
            problems = case_problems if i == 0 else []
            where = _describe(step)
            problems += _limit_problems(where, step, safety, max_output_v, snap_v, limit_pa, field_v_per_m)
            flagged = {SAFETY_MODEL: (safety_status, ref), protocol.model: (status, pred)}  # one entry for one model
            for name, (value, result) in flagged.items():
                if value != "ok":
                    problems.append(f"{where}: the {name} model flags the state {value!r}{_why(result, value)}")
            checks.append(
                StepCheck(
                    step=step,
                    model=str(getattr(pred, "model", protocol.model)),
                    apex_predicted_m=_finite(_element(pred.apex_deflection_m, i)) if status == "ok" else None,
                    status=status,
                    safety_status=safety_status,
                    field_true_v_per_m=field_v_per_m,
                    pole_thickness_strain=_finite(_element(ref.pole_thickness_strain, i)),
                    snap_through_voltage_v=snap_v,
                    limit_pressure_pa=limit_pa,
                    problems=tuple(problems),
                )
            )
    slow.end()
    return checks


class SlowCheck:
    """The pre-flight's side of `CheckProgress`: whether it is slow, and each step solved.

    Slow is known before any solve, from the model registry's cost class
    (`dea_bench.model.registry.expected_seconds`: only the full shooting solve costs seconds
    an element), so the line that says so comes first, not after a silent first step. The
    steps are counted by the model's own element hook (`dea_bench.model.progress`), inside
    the one vectorised call per case whose statuses and warnings the check reads. A display
    that fails is left out, never the check.
    """

    def __init__(self, progress: CheckProgress | None, each_s: list[float] | None = None) -> None:
        self.progress, self.each_s, self.done = progress, each_s or [], 0

    @classmethod
    def start(cls, progress: CheckProgress | None, model: str, groups: list[list[Step]], water: bool) -> SlowCheck:
        """Announce a slow pre-flight to `progress` (and return the counter); a fast one: a silent counter."""
        from dea_bench.model.registry import element_seconds

        each_s = [s for group in groups for s in element_seconds(model, len(group), water_column=water)]
        expected_s = sum(each_s)
        if progress is None or not expected_s > SLOW_CHECK_S:
            return cls(None)
        slow = cls(progress, each_s)
        column = " with the water column" if water else ""
        what = f"model {model} solves each of the {len(each_s)} steps in full{column}"
        slow._call("begin", what, len(each_s), expected_s)
        return slow

    @contextmanager
    def case(self, group: list[Step]) -> Iterator[None]:
        """Count the steps of `group` as the model solves them."""
        if self.progress is None:
            yield
            return
        from dea_bench.model.progress import observe

        first = self.done

        def solved(done: int, total: int) -> None:
            if total == len(group) and 1 <= done <= total:
                self.done = first + done
                share = sum(self.each_s[: self.done]) / sum(self.each_s)
                self._call("advance", self.done, _label(group[done - 1]), share)

        with observe(solved):
            yield
        self.done = first + len(group)

    def end(self) -> None:
        if self.progress is not None:
            self._call("end")

    def _call(self, name: str, *args: Any) -> None:
        try:
            getattr(self.progress, name)(*args)
        except Exception:  # the terminal went away, a display's bug: the check goes on without it
            log.warning("pre-flight progress display failed; the check goes on without it", exc_info=True)
            self.progress = None


def _label(step: Step) -> str:
    return f"step {step.index}: case {step.case}, V = {step.voltage_v / 1e3:g} kV"


def water_column_for(protocol: Any, bench_config: Any) -> bool:
    """Return whether the run's predictions include the water column.

    The protocol's `water_column` if it says; else the bench's `pressure_head.medium`
    ("water" by default: the dome is filled from the reservoir).
    """
    chosen = getattr(getattr(protocol, "spec", None), "water_column", None)
    if chosen is not None:
        return bool(chosen)
    head = getattr(bench_config, "pressure_head", None)
    return getattr(head, "medium", "water") == "water"


def prediction_water_column(protocol: MembraneProtocol, bench_config: Any, water_column: bool | None = None) -> bool:
    """Return whether the protocol model's predictions carry the water column (its model must have one)."""
    return _water_column(protocol, bench_config, water_column)


def _water_column(protocol: MembraneProtocol, bench_config: Any, water_column: bool | None) -> bool:
    from dea_bench.model.registry import WATER_MODELS

    water = water_column_for(protocol, bench_config) if water_column is None else water_column
    return bool(water) and protocol.model in WATER_MODELS


def _why(result: Any, status: str) -> str:
    """Return ": <the model's warning for this status>" when it names it (e.g. the bound)."""
    for warning in getattr(result, "warnings", ()):
        if status in warning:
            return f": {warning}"
    return ""


def _limit_problems(
    where: str,
    step: Step,
    safety: Any,
    max_output_v: float | None,
    snap_v: float | None,
    limit_pa: float | None,
    field_v_per_m: float | None,
) -> list[str]:
    """Return the step's problems against the bench's output, the margins and breakdown."""
    problems = []
    if max_output_v is not None and not (step.voltage_v <= max_output_v):
        problems.append(f"{where}: above the bench's max output {max_output_v / 1e3:g} kV")
    if snap_v is not None:
        allowed_v = (1.0 - safety.snap_through_margin) * snap_v
        if not (step.voltage_v <= allowed_v):
            problems.append(
                f"{where}: within the snap-through margin: the predicted snap-through voltage "
                f"is V_c = {snap_v / 1e3:.3f} kV, and with snap_through_margin = "
                f"{safety.snap_through_margin:g} a step may reach at most {allowed_v / 1e3:.3f} kV"
            )
    if limit_pa is not None:
        allowed_pa = (1.0 - safety.limit_pressure_margin) * limit_pa
        if not (step.pressure_pa <= allowed_pa):
            problems.append(
                f"{where}: within the limit-pressure margin: the predicted limit pressure at "
                f"this voltage is {limit_pa / 1e3:.3f} kPa, and with limit_pressure_margin = "
                f"{safety.limit_pressure_margin:g} the pressure may be at most {allowed_pa / 1e3:.3f} kPa"
            )
    if field_v_per_m is not None and not (field_v_per_m <= safety.breakdown_field):
        problems.append(
            f"{where}: true field at the pole {field_v_per_m / 1e6:.1f} V/um exceeds "
            f"breakdown_field {safety.breakdown_field / 1e6:g} V/um"
        )
    return problems


def _settle_problems(protocol: MembraneProtocol, group: list[Step], membrane: Any, api: ModelApi) -> list[str]:
    """Check the case's pressure at 0 V, where the runner sets it, if no step checks it."""
    if any(step.voltage_v == 0.0 for step in group):
        return []
    limit_pa = _finite(api.limit_pressure(membrane, 0.0))
    margin = protocol.spec.safety.limit_pressure_margin
    pressure_pa = group[0].pressure_pa
    if limit_pa is not None and not (pressure_pa <= (1.0 - margin) * limit_pa):
        return [
            f"case {group[0].case}: p = {pressure_pa / 1e3:g} kPa at 0 V (set before the first step) is "
            f"within limit_pressure_margin = {margin:g} of the limit pressure {limit_pa / 1e3:.3f} kPa"
        ]
    return []


def _bench_value(bench_config: Any, name: str) -> float | None:
    """Return `bench_config.amplifier.<name>` or None (no bench, or not configured)."""
    amplifier = getattr(bench_config, "amplifier", None)
    value = getattr(amplifier, name, None)
    return None if value is None else float(value)


def bench_problems(protocol: MembraneProtocol, bench_config: Any) -> list[str]:
    """Return the problems between the protocol and the bench that no single step shows."""
    problems = []
    voltage = protocol.spec.voltage
    slew_v_per_s = _bench_value(bench_config, "slew_rate_v_per_s")
    if slew_v_per_s is not None and not (voltage.ramp_rate <= slew_v_per_s):
        problems.append(
            f"{protocol.path}: voltage.ramp_rate = {voltage.ramp_rate:g} V/s is above the amplifier's "
            f"slew rate {slew_v_per_s:g} V/s (the monitor would lag the setpoint and look like a breakdown)"
        )
    bench_current_a = _bench_value(bench_config, "current_limit_a")
    current_a = protocol.spec.safety.current_limit
    if current_a is not None and bench_current_a is not None and not (current_a <= bench_current_a):
        problems.append(
            f"{protocol.path}: safety.current_limit = {current_a * 1e6:g} uA is above the amplifier's "
            f"current limit {bench_current_a * 1e6:g} uA: the amplifier would limit first and the run "
            "could not see a breakdown by its current"
        )
    problems += _pressure_head_problems(protocol, getattr(bench_config, "pressure_head", None))
    problems += current_monitor_problems(bench_config)[0]
    return problems


def _pressure_head_problems(protocol: MembraneProtocol, head: Any) -> list[str]:
    """Each case's pressure within the head's range, and its stage position within the travel."""
    if head is None or not hasattr(head, "settings"):
        return []
    settings = head.settings()
    problems = []
    for case in protocol.cases():
        pressure_pa = case.pressure_pa
        where = f"{protocol.path}: case {case.index} ({case.label})"
        if not (settings.min_pressure_pa <= pressure_pa <= settings.max_pressure_pa):
            problems.append(
                f"{where}: p = {pressure_pa:g} Pa is outside the bench's pressure_head range "
                f"[{settings.min_pressure_pa:g}, {settings.max_pressure_pa:g}] Pa"
            )
        elif head.mode == "stage":
            steps = settings.head_zero_steps + round(settings.head_height_m(pressure_pa) / head.metres_per_step)
            if not (settings.min_position_steps <= steps <= settings.max_position_steps):
                problems.append(
                    f"{where}: p = {pressure_pa:g} Pa needs the stage at {steps} steps, outside its travel "
                    f"[{settings.min_position_steps}, {settings.max_position_steps}] steps"
                )
    return problems


def preflight(
    protocol: MembraneProtocol,
    bench_config: Any = None,
    api: ModelApi | None = None,
    progress: CheckProgress | None = None,
) -> tuple[list[StepCheck], list[str]]:
    """Return (the step table, every problem). An empty problem list means go. `progress`
    hears of a pre-flight that will take long (`check_steps`)."""
    checks = check_steps(protocol, bench_config, api, progress=progress)
    problems = bench_problems(protocol, bench_config)
    for check in checks:
        problems.extend(check.problems)
    for problem in problems:
        log.debug("pre-flight: %s", problem)
    return checks, problems
