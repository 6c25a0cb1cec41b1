"""Live calibration: the run learns the specimen's modulus and predicts with it.

A protocol's `calibrate` says when: "first-step" (the default: after the first measured
step of each case, normally 0 kV), "first-case" (once for the study, on the first case's
first measured step, the fitted modulus carried to every later case: a study whose cases
have one step each, like a sweep of pipe radii or pressures, then tests the calibration on
every case but the first instead of fitting each point to itself), "running" (refit on
every measured step so far, by least squares over them) or "none". The fit is `dea_bench.model.calibrate_modulus`
(thickness held at its nominal value, see docs/model-large.md), with the water column
when the run has one (`water_column`: the protocol's, else the bench's
`pressure_head.medium`). Every later step of the case is then predicted with the fitted
modulus too, and gets a band from the specimen's stated tolerances.

The safety rule: a softer specimen snaps through earlier. After each calibration,
before the next energized step, the pre-flight's margins are re-run with the calibrated
modulus (dry: without the column, as the pre-flight itself, which is the lower V_c and
p_lim) for the case's remaining steps; the *case* ends at the first of them that now
falls inside a margin, before applying it: HV off (verified), reason
`margin_after_calibration`, the event naming the step, the new V_c and the margin, the
case's remaining steps skipped; the run goes on with the next case (`case_end`).

The step loop (runner.py) calls three hooks per case: `observe` after a step is measured,
`before_step` before a step is applied, `row_fields` for the step's record.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from dea_bench.core.errors import ModelInputError
from dea_bench.protocols.balloon.row import CALIBRATION_COLUMNS
from dea_bench.protocols.preflight import prediction_water_column, water_column_for

log = logging.getLogger(__name__)

MODES = ("first-step", "first-case", "none", "running")
ROW_COLUMNS = CALIBRATION_COLUMNS  # the steps.csv columns it fills (dea_bench.protocols.balloon.row)
MARGIN_REASON = "margin_after_calibration"
# A measured apex warns `outside_band` when it lies outside the prediction band by more
# than this many of its own one-sigma uncertainties: at 1 sigma one point in six lying
# on an edge of the band would warn by noise alone, at 2 sigma one in forty-four.
BAND_SIGMAS = 2.0
OUTSIDE_BAND = "outside_band"
__all__ = [
    "BAND_SIGMAS",
    "MARGIN_REASON",
    "MODES",
    "OUTSIDE_BAND",
    "outside_band",
    "ROW_COLUMNS",
    "CaseCalibration",
    "Tolerances",
    "water_column_for",
]


@dataclass(frozen=True)
class Tolerances:
    """The specimen's stated tolerances for the band: relative thickness and modulus, Pa."""

    thickness: float = 0.0
    modulus: float = 0.0
    pressure_pa: float = 0.0

    @classmethod
    def of(cls, protocol: Any, bench_config: Any) -> Tolerances:
        """Read them from the protocol's [specimen] (or its material's uncertainty) and the head's resolution."""
        specimen = protocol.spec.specimen
        modulus = specimen.modulus_tolerance
        if modulus is None and protocol.youngs_modulus_uncertainty_pa:
            modulus = protocol.youngs_modulus_uncertainty_pa / protocol.youngs_modulus_pa
        head = getattr(bench_config, "pressure_head", None)
        resolution_pa = 0.0
        if head is not None and getattr(head, "mode", "stage") == "stage":  # one stage step of head
            resolution_pa = float(head.water_density_kg_m3 * head.gravity_m_s2 * head.metres_per_step)
        return cls(float(specimen.thickness_tolerance or 0.0), float(modulus or 0.0), resolution_pa)

    @property
    def any(self) -> bool:
        """True when the specimen states a tolerance: the head's resolution alone (a stage step,
        ~2 mPa) makes no band worth the name, and no band means the warn tolerance judges."""
        return self.thickness > 0.0 or self.modulus > 0.0


@dataclass
class CaseCalibration:
    """The live calibration of one case (one pipe radius and pressure)."""

    protocol: Any
    bench_config: Any
    membrane: Any
    pressure_pa: float
    mode: str
    water_column: bool
    tolerances: Tolerances
    api: Any = None
    fit: Any = None  # the latest dea_bench.model.Calibration
    observations: list[tuple[float, float, float | None]] = field(default_factory=list)  # (V, apex, sigma)
    unchecked: bool = False  # a new fit whose margins are not re-run yet
    problems: dict[int, str] = field(default_factory=dict)  # step index -> the margin it now breaks
    margin_checks: dict[int, Any] = field(default_factory=dict)  # step index -> its calibrated StepCheck
    fits: list[dict[str, Any]] = field(default_factory=list)
    _bands: dict[int, tuple[float | None, float | None]] = field(default_factory=dict, repr=False)

    @classmethod
    def start(
        cls, protocol: Any, bench_config: Any, step: Any, api: Any = None, carried: Any = None
    ) -> CaseCalibration:
        """Begin a case: the nominal specimen at the case's radius and pressure; in mode
        "first-case", an earlier case's fit (`carried`) is this case's from its start."""
        mode = getattr(protocol.spec, "calibrate", "first-step")
        case = cls(
            protocol=protocol,
            bench_config=bench_config,
            membrane=protocol.membrane(step.radius_m),
            pressure_pa=step.pressure_pa,
            mode=mode,
            water_column=water_column_for(protocol, bench_config),
            tolerances=Tolerances.of(protocol, bench_config),
            api=api,
        )
        if mode == "first-case" and carried is not None:
            # The study's modulus on this case's pipe and pressure; its margins are re-run
            # before this case's first energized step, as after any fit.
            membrane = replace(case.membrane, youngs_modulus_pa=carried.modulus_pa)
            case.fit = replace(carried, membrane=membrane, pressure_pa=step.pressure_pa)
            case.unchecked = True
        return case

    # ---- the hooks ------------------------------------------------------------------------
    def observe(self, step: Any, measured_m: float | None, sigma_m: float | None) -> dict[str, Any] | None:
        """Record a measured step; fit when the mode says so. Return the new fit's record, or None."""
        if self.mode == "none" or measured_m is None or not measured_m > 0.0:
            return None
        if self.mode in ("first-step", "first-case") and self.fit is not None:
            return None
        self.observations.append((step.voltage_v, measured_m, sigma_m))
        try:
            fit = self._fit()
        except ModelInputError as exc:  # no modulus gives this apex: say so, keep the nominal model
            log.warning("live calibration after step %d: %s", step.index, exc)
            return {"step": step.index, "case": step.case, "error": str(exc)}
        self.fit, self.unchecked = fit, True
        record = {
            "case": step.case,
            "step": step.index,
            "mode": self.mode,
            "modulus_pa": fit.modulus_pa,
            "modulus_sigma_pa": fit.modulus_sigma_pa,
            "nominal_modulus_pa": fit.nominal_modulus_pa,
            "water_column": self.water_column,
            "points": len(self.observations),
        }
        self.fits.append(record)
        return record

    def before_step(self, step: Any, remaining: list[Any]) -> str | None:
        """Return why `step` must not be applied (a margin broken after a calibration), or None.

        The first energized step after a fit re-runs the margins for `remaining` (this
        step and the case's later ones) with the fitted modulus.
        """
        if self.fit is None or not step.voltage_v > 0.0:
            return None
        if self.unchecked:
            self.problems = self._margin_problems(remaining)
            self.unchecked = False
        return self.problems.get(step.index)

    def row_fields(self, step: Any) -> dict[str, Any]:
        """Return the step's calibrated prediction, band and fitted modulus (SI, None where none)."""
        out: dict[str, Any] = dict.fromkeys(ROW_COLUMNS)
        if self.fit is not None:
            calibrated = self.fit.predict(step.pressure_pa, step.voltage_v)
            if str(calibrated.status) == "ok":
                out["apex_calibrated_m"] = float(calibrated.apex_deflection_m)
            out["calibrated_modulus_pa"] = self.fit.modulus_pa
            out["calibrated_modulus_sigma_pa"] = self.fit.modulus_sigma_pa
        out["apex_predicted_low_m"], out["apex_predicted_high_m"] = self.band_m(step)
        return out

    def band_record(self) -> dict[str, Any] | None:
        """Return the band's inputs for run.json (None: no tolerance stated, no band)."""
        if not self.tolerances.any:
            return None
        return {
            "thickness_tolerance": self.tolerances.thickness,
            "modulus_tolerance": self.tolerances.modulus,
            "pressure_resolution_pa": self.tolerances.pressure_pa,
            "warn_outside_sigmas": BAND_SIGMAS,
        }

    def band_m(self, step: Any) -> tuple[float | None, float | None]:
        """Return the step's prediction band (low, high), m, from the stated tolerances; None
        for an end without a taut state, (None, None) without tolerances. Computed once a step.

        Around the run's own prediction: the protocol's model, with the water column when
        its predictions carry it (so the band holds `apex_predicted_m`).
        """
        if not self.tolerances.any:
            return None, None
        cached = self._bands.get(step.index)
        if cached is None:
            from dea_bench.model import prediction_band

            band = prediction_band(
                self.membrane,
                step.pressure_pa,
                step.voltage_v,
                thickness_tolerance=self.tolerances.thickness,
                modulus_tolerance=self.tolerances.modulus,
                pressure_resolution_pa=self.tolerances.pressure_pa,
                water_column=prediction_water_column(self.protocol, self.bench_config),
                model=getattr(self.protocol, "model", None),
            )
            cached = self._bands[step.index] = (_finite(band.low_m), _finite(band.high_m))
        return cached

    # ---- the fit and the margins -----------------------------------------------------------
    def _fit(self) -> Any:
        from dea_bench.model import calibrate_modulus

        fits = [
            calibrate_modulus(self.membrane, self.pressure_pa, v, apex, sigma, water_column=self.water_column)
            for v, apex, sigma in self.observations
        ]
        if len(fits) == 1:
            return fits[0]
        return self._least_squares(fits)

    def _least_squares(self, fits: list[Any]) -> Any:
        """Return the modulus minimising sum ((apex(E) - measured)/sigma)^2 over the observations.

        Bracketed by the single-point fits (the minimum lies between their extremes), with
        sigma = its fit's when given, else equal weights; its uncertainty from the curvature.
        """
        from dea_bench.model import predict

        moduli = [f.modulus_pa for f in fits]
        low, high = min(moduli), max(moduli)
        sigmas = [s if s else 1.0 for _, _, s in self.observations]

        def cost(modulus_pa: float) -> float:
            membrane = replace(self.membrane, youngs_modulus_pa=modulus_pa)
            total = 0.0
            for (v, apex, _), sigma in zip(self.observations, sigmas, strict=True):
                result = predict(membrane, self.pressure_pa, v, water_column=self.water_column)
                total += ((float(result.apex_deflection_m) - apex) / sigma) ** 2
            return total

        best = low if high <= low else minimize_scalar(cost, bounds=(low, high), method="bounded").x
        best = float(best)
        sigma_pa = None
        if all(s is not None for _, _, s in self.observations):
            step = 1e-3 * best
            curvature = (cost(best + step) - 2.0 * cost(best) + cost(best - step)) / step**2
            sigma_pa = math.sqrt(2.0 / curvature) if curvature > 0.0 else math.inf
        return replace(
            fits[-1],
            membrane=replace(self.membrane, youngs_modulus_pa=best),
            modulus_pa=best,
            modulus_sigma_pa=sigma_pa,
        )

    def _margin_problems(self, remaining: list[Any]) -> dict[int, str]:
        """Re-run the pre-flight's per-step checks with the fitted modulus; problems by step."""
        from dea_bench.protocols.preflight import ModelApi, check_steps

        calibrated = replace(self.protocol, youngs_modulus_pa=self.fit.modulus_pa)
        wanted = {s.index for s in remaining}
        out = {}
        for check in check_steps(calibrated, self.bench_config, self.api or ModelApi.default(), water_column=False):
            if check.step.index in wanted:
                self.margin_checks[check.step.index] = check
            if check.step.index in wanted and check.problems:
                out[check.step.index] = (
                    f"after the live calibration (E = {self.fit.modulus_pa / 1e6:.4g} MPa, "
                    f"nominal {self.fit.nominal_modulus_pa / 1e6:.4g} MPa): {'; '.join(check.problems)}"
                )
        return out

    def margin_data(self, step: Any) -> dict[str, Any]:
        """Return the event fields of a margin stop: the step, the new V_c and p_lim, the margins broken."""
        from dea_bench.model import predict

        safety = self.protocol.spec.safety
        check = self.margin_checks.get(step.index)
        if check is not None:
            v_c, p_lim = check.snap_through_voltage_v, check.limit_pressure_pa
        else:  # not re-checked (a caller that skipped before_step): the same dry reference
            calibrated = replace(self.membrane, youngs_modulus_pa=self.fit.modulus_pa)
            result = predict(calibrated, step.pressure_pa, step.voltage_v)
            v_c, p_lim = result.snap_through_voltage_v, result.limit_pressure_pa
        v_c, p_lim = _finite(v_c), _finite(p_lim)
        margins = []
        if v_c is not None and not (step.voltage_v <= (1.0 - safety.snap_through_margin) * v_c):
            margins.append("snap_through_margin")
        if p_lim is not None and not (step.pressure_pa <= (1.0 - safety.limit_pressure_margin) * p_lim):
            margins.append("limit_pressure_margin")
        return {
            "step": step.index,
            "voltage_v": step.voltage_v,
            "snap_through_voltage_v": v_c,
            "snap_through_margin": safety.snap_through_margin,
            "limit_pressure_pa": p_lim,
            "limit_pressure_margin": safety.limit_pressure_margin,
            "margins": margins,  # empty: another pre-flight check (field, a flagged state)
            "calibrated_modulus_pa": self.fit.modulus_pa,
        }

    def case_end(self, step: Any, remaining: list[Any], problem: str) -> dict[str, Any]:
        """Return the `case_ended` event of a case ended before `step` (`remaining`: it and the
        case's later steps, all skipped), naming the step, the new V_c and the margin."""
        data = self.margin_data(step)
        v_c = data["snap_through_voltage_v"]
        v_c_text = "none" if v_c is None else f"{v_c / 1e3:.3f} kV"
        return {
            "reason": MARGIN_REASON,
            "case": step.case,
            **data,
            "skipped_steps": [s.index for s in remaining],
            "detail": (
                f"case {step.case} ended before step {step.index}: step {step.index} not applied "
                f"(V = {step.voltage_v / 1e3:g} kV; calibrated V_c = {v_c_text} at "
                f"p = {step.pressure_pa / 1e3:g} kPa): {problem}"
            ),
        }


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    number = float(np.asarray(value))
    return number if math.isfinite(number) else None


def outside_band(
    measured_m: float, sigma_m: float | None, low_m: float | None, high_m: float | None, sigmas: float = BAND_SIGMAS
) -> str | None:
    """Return why `measured_m` lies outside the band [low_m, high_m] widened by `sigmas` x
    `sigma_m` (m), or None: inside, or no band. An end that is None (no taut state at that
    corner of the tolerances, or no band) bounds nothing on its side.
    """
    widen_m = sigmas * sigma_m if sigma_m is not None and math.isfinite(sigma_m) and sigma_m > 0.0 else 0.0
    band = f"{_mm(low_m)} .. {_mm(high_m)} mm"
    widened = f" by more than {sigmas:g} sigma ({sigmas:g} x {widen_m / sigmas * 1e3:.3f} mm)" if widen_m else ""
    if low_m is not None and not (measured_m >= low_m - widen_m):
        below_m = low_m - measured_m
        return (
            f"measured apex {measured_m * 1e3:.3f} mm is {below_m * 1e3:.3f} mm below the prediction band "
            f"{band} (from the stated tolerances){widened}"
        )
    if high_m is not None and not (measured_m <= high_m + widen_m):
        above_m = measured_m - high_m
        return (
            f"measured apex {measured_m * 1e3:.3f} mm is {above_m * 1e3:.3f} mm above the prediction band "
            f"{band} (from the stated tolerances){widened}"
        )
    return None


def _mm(value_m: float | None) -> str:
    return "?" if value_m is None else f"{value_m * 1e3:.3f}"
