"""The measured apex's uncertainty budget, per step: what each source adds, and their total.

The vision gives the terms that come from the frames (`dea_bench.vision.ApexBudget`: the
edge fit's, the locator's floor, the rim's, the view's, the scale's). A run adds two
that no frame can show:

- **pressure**: the dome follows the pressure, and the prediction it is compared with is
  at the set pressure. The transducer is read twice, back to back, right after a step's
  frames: the head cannot move between the two readings, so half their squared difference,
  averaged over the run's steps, is the transducer's own noise (which does not move the
  dome); the mean square deviation of the pair's mean from the set pressure, less what
  that noise gives it, is the pressure's true deviation squared (an offset of the head
  included). Without a transducer: a stage's resolution (one step of head, uniform over
  it). It reaches the apex through the model's d(apex)/dp at the step's state (the default
  model, the run's water column; a central difference over +-1 % of the pressure). A
  pressure that changes faster than the two readings' interval looks like the
  transducer's noise and is not counted here (the repeat term sees it).
- **repeat**: the dome's repeatability from step to step, from the run itself. Over a
  case's measured steps so far, the error against the prediction (the prediction takes the
  known curve out; the specimen's own departure from it is smooth) is fitted by a parabola
  in the voltage; what the fit leaves is the scatter of those steps (a voltage visited
  twice, as on an up-down sweep, counts its two visits' difference). Pooled over the run's
  cases, the scatter's variance less what the step-to-step terms already explain (the
  fit's, the floor's - the apex moves across the pixels from step to step - and the
  pressure's) is the repeat term squared. The scatter's variance, from nu degrees of
  freedom, is taken times nu / (nu - 2), the variance of a Student t of nu degrees of
  freedom, so that a step's error over its total uncertainty has unit variance. Below
  MIN_DOF (4: the factor would be over 2) there is no estimate yet: the term is left empty
  and the total has the others only. Steps without a prediction do not enter.

The rim's, the view's and the scale's terms are the same for every step of a run (one rim
and one scale, carried from frame to frame): a parabola takes them out of the scatter, so
they stay named terms. The total, in quadrature, is steps.csv's `apex_uncertainty_m`: the
report's error bars and the band rule (`outside_band`) use it. docs/runs.md, "The apex's
uncertainty".
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError

log = logging.getLogger(__name__)

COMPONENTS = ("fit", "floor", "rim", "view", "scale", "pressure", "repeat")
ROW_COLUMNS: tuple[str, ...] = tuple(f"apex_sigma_{name}_m" for name in COMPONENTS)
TREND_DEGREE = 2  # a case's trend: a parabola in the voltage
MIN_DOF = 4.0  # the scatter is used from this many degrees of freedom on (a t factor of at most 2)
SLOPE_STEP = 0.01  # d(apex)/dp: a central difference over +-1 % of the pressure
# A stated range read as a uniform distribution over it: its standard deviation is the width / sqrt(12).
UNIFORM_WIDTH_SIGMA = 1.0 / math.sqrt(12.0)


@dataclass(frozen=True)
class StepBudget:
    """One step's apex uncertainty by source, m (None: not known for this step).

    vision_m: the vision's own total (the five frame terms), which a measurer without a
    budget gives as a whole.
    """

    vision_m: float
    fit_m: float | None = None
    floor_m: float | None = None
    rim_m: float | None = None
    view_m: float | None = None
    scale_m: float | None = None
    pressure_m: float | None = None
    repeat_m: float | None = None

    @property
    def total_m(self) -> float:
        """Every known term in quadrature, m."""
        return math.sqrt(self.vision_m**2 + (self.pressure_m or 0.0) ** 2 + (self.repeat_m or 0.0) ** 2)

    @property
    def varying_var_m2(self) -> float:
        """The variance (m^2) of the terms that change from step to step: the fit's, the floor's,
        the pressure's (a measurer without a budget: its whole uncertainty)."""
        if self.fit_m is None or self.floor_m is None:
            frames_m2 = self.vision_m**2
        else:
            frames_m2 = self.fit_m**2 + self.floor_m**2
        return frames_m2 + (self.pressure_m or 0.0) ** 2

    def row_fields(self) -> dict[str, Any]:
        """The steps.csv columns (`ROW_COLUMNS`) and the total (`apex_uncertainty_m`)."""
        out: dict[str, Any] = {f"apex_sigma_{name}_m": getattr(self, f"{name}_m") for name in COMPONENTS}
        out["apex_uncertainty_m"] = self.total_m
        return out


@dataclass(frozen=True)
class _Scatter:
    """What one case's trend leaves: the residual sum of squares, what the named step-to-step
    terms explain of it (sum M_ii var_i, M the trend's residual maker) and its degrees of freedom."""

    rss_m2: float = 0.0
    named_m2: float = 0.0
    dof: float = 0.0


@dataclass
class RepeatEstimate:
    """The run's pooled step-to-step scatter (see the module): the finished cases' and the
    present case's, and the estimate."""

    done: _Scatter = field(default_factory=_Scatter)
    current: _Scatter = field(default_factory=_Scatter)

    def finish_case(self) -> None:
        """The present case is over: its scatter joins the finished ones'."""
        d, c = self.done, self.current
        self.done = _Scatter(d.rss_m2 + c.rss_m2, d.named_m2 + c.named_m2, d.dof + c.dof)
        self.current = _Scatter()

    @property
    def dof(self) -> float:
        """The degrees of freedom the run's scatter has so far."""
        return self.done.dof + self.current.dof

    def repeat_m(self) -> float | None:
        """The repeat term (m), or None below MIN_DOF degrees of freedom."""
        nu = self.dof
        if not nu >= MIN_DOF:
            return None
        scatter_m2 = (self.done.rss_m2 + self.current.rss_m2) / nu * nu / (nu - 2.0)
        named_m2 = (self.done.named_m2 + self.current.named_m2) / nu
        return math.sqrt(max(scatter_m2 - named_m2, 0.0))


def case_scatter(x: np.ndarray, y: np.ndarray, variances_m2: np.ndarray, degree: int = TREND_DEGREE) -> _Scatter:
    """What a polynomial of `degree` in x (least squares) leaves of y: see `_Scatter`."""
    if x.size == 0:
        return _Scatter()
    maker = residual_maker(x, degree)
    return _Scatter(float(y @ maker @ y), float(np.diag(maker) @ variances_m2), float(np.trace(maker)))


def residual_maker(x: np.ndarray, degree: int = TREND_DEGREE) -> np.ndarray:
    """M = I - Q Q^T, Q an orthonormal basis of the polynomials of `degree` on the points x (of
    the rank the distinct values of x allow): M y is what the best such polynomial leaves of y."""
    span = float(np.ptp(x))
    t = (x - float(np.mean(x))) / (span if span > 0 else 1.0)
    design = np.vander(t, degree + 1, increasing=True)
    u, s, _ = np.linalg.svd(design, full_matrices=False)
    rank = int(np.count_nonzero(s > 1e-9 * max(float(s[0]), 1e-300)))
    basis = u[:, :rank]
    return np.eye(x.size) - basis @ basis.T


@dataclass(frozen=True)
class _Measured:
    voltage_v: float
    error_m: float  # measured - predicted
    varying_m2: float


class RunBudget:
    """The run's budget keeper: the pressure's noise and the repeatability, step after step."""

    def __init__(self, protocol: Any, bench_config: Any, water_column: bool) -> None:
        self.protocol = protocol
        self.water_column = water_column
        self.has_transducer = getattr(bench_config, "transducer", None) is not None
        self.head_resolution_pa = _head_resolution_pa(bench_config)
        self.deviations_pa2: list[float] = []  # (the pair's mean - the set pressure)^2, Pa^2
        self.differences_pa2: list[float] = []  # (first - second reading)^2, Pa^2
        self.repeat = RepeatEstimate()
        self._case: int | None = None
        self._history: list[_Measured] = []
        self._slopes: dict[int, float | None] = {}  # step index -> d(apex)/dp, m/Pa

    def start_case(self, steps: list[Any]) -> None:
        """A new case (one pipe and pressure): its steps' d(apex)/dp, and a new history."""
        self.repeat.finish_case()
        self._history = []
        self._case = steps[0].case if steps else None
        slopes = apex_slopes_m_per_pa(self.protocol, steps, self.water_column)
        self._slopes = dict(zip((s.index for s in steps), slopes, strict=True))

    def pressure_sigma_pa(self) -> float | None:
        """The pressure's true deviation from the set pressure so far, Pa (see the module); a
        stage's resolution without a transducer; None for a head set by hand without one."""
        if self.deviations_pa2:
            noise_pa2 = 0.5 * float(np.mean(self.differences_pa2)) if self.differences_pa2 else 0.0
            return math.sqrt(max(float(np.mean(self.deviations_pa2)) - 0.5 * noise_pa2, 0.0))
        if self.has_transducer:
            return None
        return self.head_resolution_pa * UNIFORM_WIDTH_SIGMA if self.head_resolution_pa is not None else None

    def transducer_noise_pa(self) -> float | None:
        """The transducer's own noise, Pa, from the back-to-back pairs (None: no pair yet)."""
        return math.sqrt(0.5 * float(np.mean(self.differences_pa2))) if self.differences_pa2 else None

    def step(
        self,
        step: Any,
        measurement: Any,
        measured_m: float | None,
        predicted_m: float | None,
        pressure_readings_pa: tuple[float | None, ...] = (),
    ) -> StepBudget | None:
        """Return the step's budget (None when the apex was not measured), and learn from it.

        pressure_readings_pa: the transducer's readings right after the step's frames (two, back
        to back; one is taken as it is, with no estimate of the transducer's noise from it).
        """
        readings = [float(r) for r in pressure_readings_pa if r is not None and math.isfinite(float(r))]
        if readings:
            self.deviations_pa2.append((float(np.mean(readings)) - step.pressure_pa) ** 2)
        if len(readings) == 2:
            self.differences_pa2.append((readings[0] - readings[1]) ** 2)
        vision_m = _finite(getattr(measurement, "apex_uncertainty_m", None))
        if measured_m is None or vision_m is None:
            return None
        frames = getattr(measurement, "budget", None)
        terms = {f"{name}_m": _finite(getattr(frames, f"{name}_m", None)) for name in COMPONENTS[:5]}
        slope = self._slopes.get(step.index)
        sigma_pa = self.pressure_sigma_pa()
        pressure_m = abs(slope) * sigma_pa if slope is not None and sigma_pa is not None else None
        known = StepBudget(vision_m, **terms, pressure_m=pressure_m)
        self._learn(step, measured_m, predicted_m, known.varying_var_m2)
        return replace(known, repeat_m=self.repeat.repeat_m())

    def _learn(self, step: Any, measured_m: float, predicted_m: float | None, varying_m2: float) -> None:
        if step.case != self._case:  # a caller that did not start the case: a new history anyway
            self.repeat.finish_case()
            self._case, self._history = step.case, []
        if predicted_m is None:  # only the steps whose curve the prediction takes out
            return
        self._history.append(_Measured(step.voltage_v, measured_m - predicted_m, varying_m2))
        x = np.array([m.voltage_v for m in self._history])
        y = np.array([m.error_m for m in self._history])
        variances = np.array([m.varying_m2 for m in self._history])
        self.repeat.current = case_scatter(x, y, variances)


def apex_slopes_m_per_pa(protocol: Any, steps: list[Any], water_column: bool) -> list[float | None]:
    """d(apex)/dp (m/Pa) at each step of one case: the default model, central difference over
    +-SLOPE_STEP of the pressure; None where either side has no taut state."""
    if not steps:
        return []
    from dea_bench.model import predict

    membrane = protocol.membrane(steps[0].radius_m)
    pressure_pa = steps[0].pressure_pa
    if not pressure_pa > 0.0:
        return [None] * len(steps)
    voltages_v = np.array([s.voltage_v for s in steps], dtype=float)
    dp = SLOPE_STEP * pressure_pa
    sides = []
    for p in (pressure_pa + dp, pressure_pa - dp):
        try:
            result = predict(membrane, p, voltages_v, water_column=water_column)
        except ModelInputError as exc:  # outside the model's inputs: no slope, no pressure term
            log.warning("d(apex)/dp at %.0f Pa: %s; the steps get no pressure term", pressure_pa, exc)
            return [None] * len(steps)
        apex = np.asarray(result.apex_deflection_m, dtype=float).reshape(-1)
        status = np.asarray(result.status).reshape(-1)
        sides.append(np.where(status == "ok", apex, np.nan))
    slopes = (sides[0] - sides[1]) / (2.0 * dp)
    return [float(s) if math.isfinite(s) else None for s in slopes]


def _head_resolution_pa(bench_config: Any) -> float | None:
    """One stage step of head, Pa (None: a head set by hand)."""
    head = getattr(bench_config, "pressure_head", None)
    if head is None or getattr(head, "mode", "stage") != "stage":
        return None
    return float(head.water_density_kg_m3 * head.gravity_m_s2 * head.metres_per_step)


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None
