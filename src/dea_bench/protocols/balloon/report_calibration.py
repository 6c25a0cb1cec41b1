"""What the report says about a run's live calibration and prediction band.

A run with `calibrate` other than "none" records, beside the nominal prediction, the
prediction with the modulus fitted to the specimen (`apex_calibrated_m`), and run.json
lists the fits (`specimen_fit`). A step a fit used is not a test of the calibrated model
(at a first-step fit its calibrated error is zero by construction), so its calibrated
error is left out of the statistics and the plots mark it. With stated tolerances every
row has a band (`apex_predicted_low_m` .. `apex_predicted_high_m`, about the nominal
prediction); a measured point outside it by more than its own uncertainty allows is the
`outside_band` warning. A band from an uncertainty no measurement of the film's thickness
justifies is said to be implausibly narrow (`specimen.implausible_band_note`), and a run whose
modulus came from a material file (a uniaxial study) says how that E and the balloon's live
fit compare: the two routes to E.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Any

import numpy as np

from dea_bench.protocols.balloon.report_plots import Curve
from dea_bench.protocols.balloon.rundata import RunData
from dea_bench.protocols.specimen import SAME_THICKNESS_REL, implausible_band_note

log = logging.getLogger(__name__)

OUTSIDE_BAND_STATUS = "warn:outside_band"
# Two routes to E agree when they differ by at most this many standard uncertainties of their
# difference: the band rule's 2 sigma (calibration.BAND_SIGMAS, not imported: it brings scipy),
# which two right answers exceed by chance one time in twenty-two.
ROUTES_AGREE_SIGMAS = 2.0


def good_fits(data: RunData) -> list[dict[str, Any]]:
    """Return run.json's fits that fitted a modulus (a failed fit records only its error)."""
    fits = data.info.get("specimen_fit") or []
    return [f for f in fits if "modulus_pa" in f and "error" not in f]


def calibrated_error_m(data: RunData) -> np.ndarray:
    """Return measured minus calibrated apex per row, m: NaN where either is missing or
    where the row's step was a fit point (not independent of its own measurement)."""
    c = data.columns
    error = c["apex_measured_m"] - c["apex_calibrated_m"]
    return np.where(data.fit_rows(), math.nan, error)


def has_calibration(data: RunData) -> bool:
    """True when any row has a calibrated prediction."""
    return bool(np.isfinite(data.columns["apex_calibrated_m"]).any())


def has_band(data: RunData) -> bool:
    """True when any row has a prediction band (the specimen stated tolerances)."""
    c = data.columns
    return bool((np.isfinite(c["apex_predicted_low_m"]) | np.isfinite(c["apex_predicted_high_m"])).any())


def band_label(data: RunData) -> str:
    """Return the band's legend text: which tolerances it spans."""
    band = data.info.get("prediction_band") or {}
    parts = [
        f"{name} ±{float(band[key]) * 100:g} %"
        for name, key in (("t", "thickness_tolerance"), ("E", "modulus_tolerance"))
        if band.get(key)
    ]
    return "band from the stated tolerances" + (f" ({', '.join(parts)})" if parts else "")


def fit_note(data: RunData) -> str:
    """Return how the calibrated modulus was fitted, for the legend."""
    fits = good_fits(data)
    modes = {f.get("mode") for f in fits}
    if modes == {"running"}:
        return "refitted at every measured step"
    steps = sorted({int(f["step"]) for f in fits})
    if len(steps) == 1:
        return f"fitted at step {steps[0]}"
    return "fitted at each case's first step"


def calibrated_curve(data: RunData, k: int, points: int = 80) -> Curve | None:
    """Return the calibrated model's apex over series `k`'s voltage range (None: none to draw).

    Drawn as a curve only where it is one: a voltage sweep whose case has a single fit
    (first-step), predicted as the run did (the fitted modulus, the fit's water column,
    the default model). Otherwise (refitted every step, or a radius or pressure sweep
    whose points come from different fits) the report joins the recorded values.
    """
    from dea_bench.model import Membrane, predict

    if data.axis.name != "voltage":
        return None
    series = data.series[k]
    cases = {int(v) for v in data.columns["case"][series.rows] if np.isfinite(v)}
    fits = [f for f in good_fits(data) if int(f.get("case", -1)) in cases]
    if len(cases) != 1 or len(fits) != 1:
        return None
    fit = fits[0]
    rows = series.rows[np.isfinite(data.columns["apex_calibrated_m"][series.rows])]
    x = data.x[rows]
    if x.size == 0:
        return None
    specimen = data.info.get("specimen") or {}
    try:
        nominal = Membrane(
            radius_m=series.radius_m,
            thickness_m=float(specimen["thickness_m"]),
            youngs_modulus_pa=float(specimen["youngs_modulus_pa"]),
            poisson_ratio=float(specimen.get("poisson_ratio", 0.5)),
            permittivity_rel=float(specimen.get("permittivity_rel", 2.72)),
        )
        membrane = replace(nominal, youngs_modulus_pa=float(fit["modulus_pa"]))
        grid = np.linspace(float(np.min(x)), float(np.max(x)), points)
        result = predict(membrane, series.pressure_pa, grid, water_column=bool(fit.get("water_column")))
    except Exception as exc:  # a report must still be drawn without the model
        log.warning("no calibrated curve for %s: %s", series.label, exc)
        return None
    ok = np.asarray(result.status) == "ok"
    apex = np.where(ok, np.asarray(result.apex_deflection_m, dtype=float), math.nan)
    keep = np.isfinite(apex)
    return Curve(grid[keep], apex[keep]) if keep.any() else None


def summary_lines(data: RunData) -> list[str]:
    """Return the summary's lines on the calibrated prediction, the fits and the band."""
    lines = []
    fits = good_fits(data)
    if has_calibration(data):
        lines.append(_error_line(data))
        lines.append(_fits_line(data, fits))
    elif (data.info.get("specimen_fit") or []) and not fits:
        lines.append("live calibration: no fit succeeded; " + str(data.info["specimen_fit"][0].get("error", "")))
    if has_band(data):
        lines.append(_band_line(data))
        narrow = narrow_band_line(data)
        if narrow:
            lines.append(narrow)
    lines += routes_lines(data)
    return lines


def from_material(data: RunData) -> bool:
    """True when the run's modulus came from a material file (run.json's specimen.modulus_source)."""
    source = str((data.info.get("specimen") or {}).get("modulus_source") or "")
    return bool(source) and source != "protocol file"


def narrow_band_line(data: RunData) -> str | None:
    """Return the summary's line on a band built from an implausibly small uncertainty
    (`specimen.implausible_band_note`, from run.json's band and specimen), or None."""
    band = data.info.get("prediction_band") or {}
    specimen = data.info.get("specimen") or {}
    material_tolerance = _number(specimen.get("material_thickness_tolerance"))
    note = implausible_band_note(
        _number(band.get("modulus_tolerance")) or 0.0,
        _number(band.get("thickness_tolerance")) or 0.0,
        from_material(data),
        material_tolerance,
    )
    if note is None:
        return None
    outside = sum(1 for r in data.rows if r.get("step_status") == OUTSIDE_BAND_STATUS)
    measured = int(np.isfinite(data.columns["apex_measured_m"]).sum())
    return f"{note.removeprefix('note: ')} ({outside} of {measured} measured steps warned outside_band)"


def routes_lines(data: RunData) -> list[str]:
    """Return, for a run whose modulus came from a material file (a uniaxial study), how the
    two routes to E compare, one line per case with a live fit: the balloon's fitted E
    against the material's, the difference in sigmas of the two uncertainties combined,
    whether they agree (within ROUTES_AGREE_SIGMAS), and the thickness each assumed."""
    if not from_material(data):
        return []
    specimen = data.info.get("specimen") or {}
    material_pa = _number(specimen.get("youngs_modulus_pa"))
    if material_pa is None:
        return []
    material_sigma_pa = _number(specimen.get("youngs_modulus_uncertainty_pa"))
    thickness_m = _number(specimen.get("thickness_m"))
    strips_m = [float(t) for t in specimen.get("material_thickness_m") or [] if _number(t) is not None]
    by_case: dict[int, dict[str, Any]] = {}
    for fit in good_fits(data):
        by_case[int(fit.get("case", 0))] = fit  # the case's last fit
    lines = []
    for case, fit in list(by_case.items())[:4]:
        lines.append(
            _route_line(data, case, fit, material_pa, material_sigma_pa, thickness_m, strips_m, len(by_case) > 1)
        )
    return lines


def _route_line(
    data: RunData,
    case: int,
    fit: dict[str, Any],
    material_pa: float,
    material_sigma_pa: float | None,
    thickness_m: float | None,
    strips_m: list[float],
    several: bool,
) -> str:
    balloon_pa = float(fit["modulus_pa"])
    balloon_sigma_pa = _number(fit.get("modulus_sigma_pa"))
    which = f"case {case}, " if several else ""
    text = (
        f"two routes to E: the balloon's live calibration ({which}step {fit['step']}) "
        f"{_modulus(balloon_pa, balloon_sigma_pa)} against the material file's "
        f"{_modulus(material_pa, material_sigma_pa)}"
    )
    difference_pa = balloon_pa - material_pa
    sigmas = [s for s in (balloon_sigma_pa, material_sigma_pa) if s is not None and s > 0.0]
    if sigmas:
        combined_pa = math.hypot(*sigmas)
        z = difference_pa / combined_pa
        verdict = (
            f"they agree (within {ROUTES_AGREE_SIGMAS:g} sigma)"
            if abs(z) <= ROUTES_AGREE_SIGMAS
            else f"they disagree (beyond {ROUTES_AGREE_SIGMAS:g} sigma)"
        )
        text += (
            f": difference {difference_pa / 1e3:+.3g} kPa ({difference_pa / material_pa:+.1%}), "
            f"{z:+.2f} x the combined sigma {combined_pa / 1e3:.2g} kPa: {verdict}"
        )
        if material_sigma_pa is None:
            text += " (the material file states no uncertainty: the live fit's alone)"
    else:
        text += (
            f": difference {difference_pa / 1e3:+.3g} kPa ({difference_pa / material_pa:+.1%}), "
            "no uncertainty to judge it by"
        )
    text += "; " + _thickness_text(data, fit, balloon_pa, material_pa, thickness_m, strips_m)
    return text


def _thickness_text(
    data: RunData,
    fit: dict[str, Any],
    balloon_pa: float,
    material_pa: float,
    thickness_m: float | None,
    strips_m: list[float],
) -> str:
    """Which thickness each route assumed; for one film, what their ratio says of its thickness."""
    own = "the live fit's sigma is the apex's alone (the balloon measures E t: this membrane's thickness is not in it)"
    if thickness_m is None or not strips_m:
        return own
    same = any(abs(t - thickness_m) <= SAME_THICKNESS_REL * t for t in strips_m)
    strips = "/".join(f"{t * 1e6:g}" for t in strips_m)
    if not same:
        return (
            f"the live fit assumed this membrane's {thickness_m * 1e6:g} um, the material its strips' {strips} um: "
            f"two films, whose thickness errors differ; {own}"
        )
    text = f"both assumed t = {thickness_m * 1e6:g} um; {own}"
    voltages = [float(r.get("voltage_set_v") or "nan") for r in data.rows if r.get("step") == str(fit.get("step"))]
    strip = "uniaxial" in str((data.info.get("specimen") or {}).get("modulus_source") or "")
    if strip and fit.get("mode") != "running" and voltages and voltages[0] == 0.0:
        # At 0 V the balloon fits mu H (its groups are p a / (mu H)), the strip E t^2 (Eq. 1): a
        # film (1 + d) x as thick as stated reads (1 + d) x E on the balloon, (1 + d)^2 x on the strip.
        text += (
            "; one film (1 + d) x as thick as stated reads E (1 + d) on the balloon at 0 V and E (1 + d)^2 "
            f"on the strip, so the ratio strip / balloon {material_pa / balloon_pa:.3f} is 1 + d if both are this film"
        )
    return text


def _modulus(value_pa: float, sigma_pa: float | None) -> str:
    if sigma_pa is None or not math.isfinite(sigma_pa):
        return f"{value_pa / 1e6:.4g} MPa (no uncertainty)"
    return f"{value_pa / 1e6:.4g} MPa ± {sigma_pa / 1e3:.2g} kPa"


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def _error_line(data: RunData) -> str:
    c, rows = data.columns, data.rows
    error = calibrated_error_m(data)
    compared = np.isfinite(error)
    n_fit = int(data.fit_rows().sum())
    left_out = f" ({n_fit} fit step{'s' if n_fit != 1 else ''} left out)" if n_fit else ""
    if not compared.any() and n_fit:
        return (
            "calibrated apex error: none to give, every step with a calibrated prediction was a fit step "
            "(its own measurement is in the fit)"
        )
    if not compared.any():
        return "calibrated apex error: no step to compare"
    rel = error / c["apex_calibrated_m"]
    i_max = int(np.nanargmax(np.abs(error)))
    return (
        f"calibrated apex error over {int(compared.sum())} steps{left_out}: "
        f"max |error| {abs(error[i_max]) * 1e3:.3f} mm ({abs(rel[i_max]):.1%}) at step {rows[i_max]['step']}, "
        f"{data.axis.show(data.x[i_max])}; mean |error| {np.nanmean(np.abs(error)) * 1e3:.3f} mm "
        f"({np.nanmean(np.abs(rel)):.1%}); mean error {np.nanmean(error) * 1e3:+.3f} mm"
    )


def _fits_line(data: RunData, fits: list[dict[str, Any]]) -> str:
    by_case: dict[int, list[dict[str, Any]]] = {}
    for fit in fits:
        by_case.setdefault(int(fit.get("case", 0)), []).append(fit)
    parts = []
    for case, case_fits in list(by_case.items())[:4]:
        last = case_fits[-1]
        sigma = last.get("modulus_sigma_pa")
        spread = f" ± {sigma / 1e3:.2g} kPa" if isinstance(sigma, int | float) and math.isfinite(sigma) else ""
        nominal = float(last.get("nominal_modulus_pa") or math.nan)
        how = f"step {last['step']}"
        if len(case_fits) > 1:
            how = f"the last of {len(case_fits)} fits, {how}"
        parts.append(
            f"case {case}: E = {last['modulus_pa'] / 1e6:.4g} MPa{spread} "
            f"({last['modulus_pa'] / nominal:.3f} x nominal {nominal / 1e6:.4g} MPa; {how})"
        )
    more = "; ..." if len(by_case) > 4 else ""
    return "live calibration: " + "; ".join(parts) + more


def _band_line(data: RunData) -> str:
    c, rows = data.columns, data.rows
    measured = np.isfinite(c["apex_measured_m"])
    outside = [r["step"] for r in rows if r.get("step_status") == OUTSIDE_BAND_STATUS]
    inside = (c["apex_measured_m"] >= c["apex_predicted_low_m"]) & (c["apex_measured_m"] <= c["apex_predicted_high_m"])
    sigmas = (data.info.get("prediction_band") or {}).get("warn_outside_sigmas")
    by = f" by more than {sigmas:g} sigma" if sigmas else ""
    text = f"{band_label(data)}: {int(inside.sum())} of {int(measured.sum())} measured steps inside the band; "
    if not outside:
        return text + f"none outside it{by} (the outside_band warning)"
    plural = "s" if len(outside) > 1 else ""
    return text + f"{len(outside)} outside it{by} (warned outside_band) at step{plural} {_steps_text(outside)}"


def _steps_text(steps: list[str], most: int = 8) -> str:
    return ", ".join(steps[:most]) + (f", ... ({len(steps)} in all)" if len(steps) > most else "")
