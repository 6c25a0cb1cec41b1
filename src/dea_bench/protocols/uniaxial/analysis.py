"""From electrode widths to E: Eq. 2 per step, the Eq. 1 fit per thickness and overall.

Per step (Koike & Hayakawa 2021, Eq. 2, the volume v = l1 l2 t0 conserved):
t_off = v / (l1_off l2_off), t_on = v / (l1_on l2_on), s_t = (t_off - t_on) / t_off
= 1 - l1_off l2_off / (l1_on l2_on). The thickness in V^2/t^2 is t_off (the loaded strip
before the voltage, from its unloaded electrode l1 x l2) or, without an unloaded frame,
the nominal t0. E comes from `dea_bench.model.uniaxial.fit_youngs_modulus` (slope through
the origin, Eq. 1).

Outliers are flagged, never silently dropped: a point further than `outlier_sigma`
sigmas from its own sample's line (the spread of the other points, or the point's own
strain error if larger; flagged one at a time, worst first) is listed and left out of
the fits; points whose vision quality is not "ok" are listed as excluded.
The study's statistical uncertainty is the larger of the overall fit's standard error and
the standard error of the mean of the per-sample moduli (the strips differ by more than
the noise: curing, thickness errors, as the paper says).

The thickness is not measured by the camera: every V^2/t^2 rests on the stated t0 (t_off
is t0 times a ratio of widths), and E goes as 1/t^2 (Eq. 1). A strip whose true t0 is
(1 + d) times the stated one strains as if its x = V^2/t^2 were (1 + d)^-2 times the
stated one, and moves the slope through the origin by its share of sum(x^2),
w_j = sum_j(x^2) / sum(x^2): to first order d(ln E) = 2 sum_j w_j d_j. The
thickness errors are taken as common to the strips (one applicator, one micrometer: they
do not average out over strips), so the relative uncertainty of E from the thickness is
2 sum_j w_j r_j for the strips' relative 1-sigma thickness uncertainties r_j: 2 r when
they share one. It is combined with the statistical one in quadrature:
sigma_E / E = sqrt((sigma_stat / E)^2 + (2 sigma_t / t)^2).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.core.units import format_uncertainty
from dea_bench.model.uniaxial import ModulusFit, fit_youngs_modulus, thickness_strain_from_widths

log = logging.getLogger(__name__)


def loaded_thickness_m(
    thickness_m: float, width1_m: float, width2_m: float, width1_off_m: float, width2_off_m: float
) -> float:
    """Return t_off = l1 l2 t0 / (l1_off l2_off) in m (Eq. 2; widths in any one unit, e.g. px)."""
    widths = (width1_m, width2_m, width1_off_m, width2_off_m)
    if not all(0.0 < w < math.inf for w in widths) or not (0.0 < thickness_m < math.inf):
        raise ModelInputError(f"loaded thickness needs positive finite t0 and widths, got {thickness_m!r}, {widths!r}")
    return thickness_m * (width1_m * width2_m) / (width1_off_m * width2_off_m)


def step_strain(
    width1_off: float,
    width2_off: float,
    width1_on: float,
    width2_on: float,
    width1_sigma: float = 0.0,
    width2_sigma: float = 0.0,
) -> tuple[float, float]:
    """Return (s_t by Eq. 2, its 1-sigma error) from the widths off and on (any one unit).

    `width*_sigma` is the 1-sigma error of one width measurement (the same off and on):
    s_t = 1 - A_off / A_on, so d s_t = (A_off / A_on) sqrt(sum (sigma_i / w_i)^2).
    """
    strain = float(thickness_strain_from_widths(width1_off, width2_off, width1_on, width2_on))
    ratio = 1.0 - strain
    relative = [
        (width1_sigma / width1_off),
        (width2_sigma / width2_off),
        (width1_sigma / width1_on),
        (width2_sigma / width2_on),
    ]
    return strain, ratio * math.sqrt(sum(r * r for r in relative))


@dataclass(frozen=True)
class StudyPoint:
    """One measured step: its sample, thicknesses (m), voltage (V), strain and quality."""

    step: int
    sample: str
    thickness_m: float  # nominal, unloaded t0
    thickness_off_m: float  # the t of V^2/t^2
    voltage_v: float
    thickness_strain: float  # NaN when not measured
    quality: str
    strain_uncertainty: float = math.nan  # 1 sigma from the widths' errors, NaN if unknown
    thickness_uncertainty_m: float = math.nan  # 1 sigma of thickness_m, NaN if the record states none

    @property
    def v2_over_t2_v2_per_m2(self) -> float:
        """Return V^2 / t_off^2 in V^2/m^2 (the abscissa of Fig. 2)."""
        return (self.voltage_v / self.thickness_off_m) ** 2


@dataclass(frozen=True)
class StudyFit:
    """The study's fits: overall, per thickness (nominal, m), per sample; what was left out."""

    overall: ModulusFit
    per_thickness: dict[float, ModulusFit]
    per_sample: dict[str, ModulusFit]
    outliers: list[int]  # indices into the points
    excluded: dict[int, str]  # index -> why (vision quality, no strain)
    between_sample_sem_pa: float | None
    n_points_used: int
    residual_scale: float = 0.0  # the spread of the kept strain residuals at the last check
    notes: list[str] = field(default_factory=list)
    # The strips' relative 1-sigma thickness uncertainty, weighted as it moves E (see the module):
    # overall, per thickness and per sample; E's share is twice it.
    thickness_tolerance: float = 0.0
    per_thickness_tolerance: dict[float, float] = field(default_factory=dict)
    per_sample_tolerance: dict[str, float] = field(default_factory=dict)
    thickness_unstated: list[str] = field(default_factory=list)  # samples whose record states none

    @property
    def youngs_modulus_pa(self) -> float:
        """Return the study's E in Pa (the overall fit)."""
        return self.overall.youngs_modulus_pa

    @property
    def statistical_uncertainty_pa(self) -> float:
        """Return the larger of the overall fit's standard error and the between-sample SEM, Pa."""
        sem = self.between_sample_sem_pa or 0.0
        return max(self.overall.standard_error_pa, sem)

    @property
    def thickness_uncertainty_pa(self) -> float:
        """Return E's 1-sigma uncertainty from the strips' stated thickness, 2 (sigma_t / t) E, Pa."""
        return 2.0 * self.thickness_tolerance * self.youngs_modulus_pa

    @property
    def uncertainty_pa(self) -> float:
        """Return E's 1-sigma uncertainty, Pa: the statistical and the thickness's in quadrature."""
        return math.hypot(self.statistical_uncertainty_pa, self.thickness_uncertainty_pa)

    def uncertainty_text(self) -> str:
        """Return what the 1-sigma interval is made of: the statistics and the thickness, each to
        two significant digits."""
        se = format_uncertainty(self.overall.standard_error_pa, "Pa")
        if self.between_sample_sem_pa:
            sem = format_uncertainty(self.between_sample_sem_pa, "Pa")
            statistical = f"the larger of the fit's SE {se} and the between-sample SEM {sem}"
        else:
            statistical = f"the fit's SE {se}"
        tolerance = f"{self.thickness_tolerance * 100:.3g} %"
        text = (
            f"1 sigma = sqrt(statistical^2 + thickness^2): statistical"
            f" {format_uncertainty(self.statistical_uncertainty_pa, 'Pa')} ({statistical}), thickness"
            f" {format_uncertainty(self.thickness_uncertainty_pa, 'Pa')}"
            f" (2 x the strips' {tolerance} thickness uncertainty: E goes as 1/t^2)"
        )
        if self.thickness_unstated:
            text += f"; no thickness uncertainty recorded for {', '.join(self.thickness_unstated)}: left out"
        return text


def _floats(row: Mapping[str, object], name: str) -> float:
    value = row.get(name)
    if value is None or value == "":
        return math.nan
    return float(value)  # type: ignore[arg-type]


def _metres(row: Mapping[str, object], stem: str) -> float:
    """`<stem>_m`, or an older record's `<stem>_um` in metres (NaN where neither is given)."""
    if row.get(f"{stem}_m") not in (None, ""):
        return _floats(row, f"{stem}_m")
    return _floats(row, f"{stem}_um") * 1e-6


def points_from_rows(rows: Iterable[Mapping[str, object]]) -> list[StudyPoint]:
    """Return the study points of steps.csv rows (strings or numbers; empty = missing)."""
    points = []
    for row in rows:
        points.append(
            StudyPoint(
                step=int(float(row["step"])),  # type: ignore[arg-type]
                sample=str(row["sample"]),
                thickness_m=_metres(row, "thickness"),
                thickness_off_m=_metres(row, "thickness_off"),
                voltage_v=_floats(row, "voltage_set_v"),
                thickness_strain=_floats(row, "thickness_strain"),
                quality=str(row.get("quality") or ""),
                strain_uncertainty=_floats(row, "thickness_strain_uncertainty"),
                thickness_uncertainty_m=_metres(row, "thickness_uncertainty"),
            )
        )
    return points


def _fit(points: Sequence[StudyPoint], permittivity_rel: float) -> ModulusFit | None:
    """Fit E to `points`, or None when they cannot give a slope (too few, or flat)."""
    try:
        return fit_youngs_modulus(
            [p.voltage_v for p in points],
            [p.thickness_off_m for p in points],
            [p.thickness_strain for p in points],
            permittivity_rel=permittivity_rel,
        )
    except ModelInputError as exc:
        log.info("no fit for %d points: %s", len(points), exc)
        return None


def thickness_tolerance_of(points: Sequence[StudyPoint]) -> float:
    """Return the relative 1-sigma thickness uncertainty that moves a fit of `points` as the
    strips' own do: sum_j w_j r_j, w_j the sample's share of sum(x^2) (see the module); E's
    relative uncertainty from the thickness is twice it. A point without one counts 0.
    """
    total = sum(p.v2_over_t2_v2_per_m2**2 for p in points)
    if not total > 0.0:
        return 0.0
    weighted = 0.0
    for p in points:
        relative = p.thickness_uncertainty_m / p.thickness_m
        if math.isfinite(relative):
            weighted += p.v2_over_t2_v2_per_m2**2 * relative
    return weighted / total


def _flag_outliers(
    points: Sequence[StudyPoint], usable: list[int], fallback_slope: float, outlier_sigma: float
) -> tuple[list[int], float]:
    """Return (indices of the outliers, the last residual scale), flagged one at a time, worst first.

    Each point is compared with its own sample's least-squares line (so a strip stiffer
    than the others is not an outlier). The candidate is the largest residual; its scale
    is the larger of the standard deviation of all the other residuals and its own strain
    error (off and on frames at the same sub-pixel phase, at low voltages, agree better
    than the vision's floor, so the pooled spread alone can be too small). A candidate
    beyond `outlier_sigma` is flagged, the lines refitted, and so on: one bad point cannot
    tilt its line and drag its neighbours out with it.
    """
    kept = list(usable)
    outliers: list[int] = []
    scale = 0.0
    while len(outliers) < len(usable) // 2:
        slopes = {}
        for sample in {points[i].sample for i in kept}:
            x = np.array([points[i].v2_over_t2_v2_per_m2 for i in kept if points[i].sample == sample])
            strain = np.array([points[i].thickness_strain for i in kept if points[i].sample == sample])
            sxx = float(np.dot(x, x))
            slopes[sample] = float(np.dot(x, strain)) / sxx if sxx > 0 else fallback_slope
        residuals = np.array(
            [points[i].thickness_strain - slopes[points[i].sample] * points[i].v2_over_t2_v2_per_m2 for i in kept]
        )
        # The scale is the spread of the others: the candidate (the largest residual)
        # left out, so an outlier cannot hide itself by inflating the scale.
        candidate = int(np.argmax(np.abs(residuals)))
        others = np.delete(residuals, candidate)
        scale = float(np.std(others, ddof=1)) if others.size >= 3 else 0.0
        sigma = points[kept[candidate]].strain_uncertainty
        point_scale = max(scale, sigma) if math.isfinite(sigma) else scale
        if not point_scale > 0:
            break  # noise-free data: nothing to compare with
        if not (abs(residuals[candidate]) > outlier_sigma * point_scale):
            break
        outliers.append(kept.pop(candidate))
    return sorted(outliers), scale


def analyse_study(points: Sequence[StudyPoint], permittivity_rel: float = 2.72, outlier_sigma: float = 4.0) -> StudyFit:
    """Fit E to the study: flag outliers about each sample's line, fit overall, per thickness, per sample.

    Raises ModelInputError when the usable points cannot give a positive slope.
    """
    excluded: dict[int, str] = {}
    usable: list[int] = []
    for i, point in enumerate(points):
        if point.quality != "ok":
            excluded[i] = f"vision quality {point.quality or 'missing'}"
        elif not (
            math.isfinite(point.thickness_strain) and point.thickness_off_m > 0 and math.isfinite(point.voltage_v)
        ):
            excluded[i] = "no strain or thickness"
        else:
            usable.append(i)
    first = _fit([points[i] for i in usable], permittivity_rel)
    if first is None:
        raise ModelInputError(f"the study has {len(usable)} usable points: too few, or no strain growing with V^2/t^2")

    outliers, scale = _flag_outliers(points, usable, first.slope_m2_per_v2, outlier_sigma)
    kept = [points[i] for i in usable if i not in outliers]
    overall = _fit(kept, permittivity_rel)
    if overall is None:
        raise ModelInputError("no fit is left once the outliers are flagged")
    for i in outliers:
        log.warning(
            "uniaxial point %d (sample %s, %.0f V) flagged as an outlier",
            points[i].step,
            points[i].sample,
            points[i].voltage_v,
        )

    per_thickness = {}
    for thickness in sorted({p.thickness_m for p in kept}):
        fit = _fit([p for p in kept if p.thickness_m == thickness], permittivity_rel)
        if fit is not None:
            per_thickness[thickness] = fit
    per_sample = {}
    for sample in dict.fromkeys(p.sample for p in kept):
        fit = _fit([p for p in kept if p.sample == sample], permittivity_rel)
        if fit is not None:
            per_sample[sample] = fit
    moduli = [fit.youngs_modulus_pa for fit in per_sample.values()]
    sem = float(np.std(moduli, ddof=1) / math.sqrt(len(moduli))) if len(moduli) >= 2 else None
    unstated = list(dict.fromkeys(p.sample for p in kept if not math.isfinite(p.thickness_uncertainty_m)))
    return StudyFit(
        overall,
        per_thickness,
        per_sample,
        outliers,
        excluded,
        sem,
        len(kept),
        scale,
        thickness_tolerance=thickness_tolerance_of(kept),
        per_thickness_tolerance={
            t: thickness_tolerance_of([p for p in kept if p.thickness_m == t]) for t in per_thickness
        },
        per_sample_tolerance={s: thickness_tolerance_of([p for p in kept if p.sample == s]) for s in per_sample},
        thickness_unstated=unstated,
    )
