"""The report of a uniaxial run: the paper's Fig. 2 (s_t against V^2/t^2 with the fits) and a summary.

The fit is redone from steps.csv, so an aborted or old run is reported the same way as
the run itself fitted it. Writes fig2_uniaxial.png and summary.txt into the run folder.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

from dea_bench.core.errors import ModelInputError
from dea_bench.core.units import format_quantity, format_uncertainty
from dea_bench.model.uniaxial import ModulusFit
from dea_bench.protocols.common import Report
from dea_bench.protocols.uniaxial.analysis import StudyFit, StudyPoint, analyse_study, points_from_rows
from dea_bench.run.record import read_run, read_steps

log = logging.getLogger(__name__)

_COLOURS = ("tab:green", "tab:blue", "tab:red", "tab:purple", "tab:orange", "tab:brown")  # Fig. 2's order


def is_uniaxial_run(run_dir: Path) -> bool:
    """True when the run folder holds a uniaxial study (its record says so)."""
    specimen = read_run(run_dir).get("specimen") or {}
    return isinstance(specimen, dict) and specimen.get("kind") == "uniaxial"


def summary_text(name: str, fit: StudyFit | None, points: list[StudyPoint], problem: str = "") -> str:
    """Return the text summary: E overall and per thickness and sample, what was left out."""
    lines = [f"uniaxial study {name}: {len(points)} steps recorded"]
    if fit is None:
        return "\n".join(lines + [f"no fit: {problem}"])
    e_pa, sigma_pa = fit.youngs_modulus_pa, fit.uncertainty_pa

    def shown(value_pa: float) -> str:  # to the uncertainty's second significant digit
        return format_quantity(value_pa, "MPa", sigma_pa if sigma_pa > 0.0 else None)

    lines.append(
        f"E = {shown(e_pa)} +- {format_uncertainty(sigma_pa, 'Pa')} "
        f"({shown(e_pa - sigma_pa)} .. {shown(e_pa + sigma_pa)}; {fit.n_points_used} points)"
    )
    lines.append(f"  {fit.uncertainty_text()}")
    for thickness_m, f in fit.per_thickness.items():
        tolerance = fit.per_thickness_tolerance.get(thickness_m, 0.0)
        lines.append(
            f"  t = {thickness_m * 1e6:g} um: slope {f.slope_m2_per_v2:.3e} m^2/V^2, {_part(f, tolerance)} "
            f"({f.n_points} points)"
        )
    for sample, f in fit.per_sample.items():
        lines.append(f"  sample {sample}: {_part(f, fit.per_sample_tolerance.get(sample, 0.0))}")
    for i in fit.outliers:
        p = points[i]
        lines.append(
            f"  OUTLIER step {p.step} (sample {p.sample}, {p.voltage_v:.0f} V, s_t = {p.thickness_strain:.5f}): "
            "flagged, left out of the fits"
        )
    for i, why in fit.excluded.items():
        lines.append(f"  excluded step {points[i].step} (sample {points[i].sample}): {why}")
    return "\n".join(lines)


def _part(fit: ModulusFit, thickness_tolerance: float) -> str:
    """One thickness's or strip's E, fit SE and uncertainty with the thickness, each to the
    uncertainty's second significant digit."""
    sigma_pa = _with_thickness(fit, thickness_tolerance)
    value = format_quantity(fit.youngs_modulus_pa, "MPa", sigma_pa if sigma_pa > 0.0 else None)
    return (
        f"E = {value}, fit SE {format_uncertainty(fit.standard_error_pa, 'Pa')}, "
        f"+- {format_uncertainty(sigma_pa, 'Pa')} with the thickness"
    )


def _with_thickness(fit: ModulusFit, thickness_tolerance: float) -> float:
    """Return a fit's 1-sigma uncertainty with its strips' thickness share, Pa."""
    return math.hypot(fit.standard_error_pa, 2.0 * thickness_tolerance * fit.youngs_modulus_pa)


def plot_fig2(
    points: list[StudyPoint], fit: StudyFit | None, path: Path, title: str = "", simulated: bool = False
) -> Path:
    """Plot s_t (with its 1-sigma error bars from the widths) against V^2/t^2 per thickness, with
    each thickness's fit line; `simulated` says so in the title. Save a PNG at `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    outliers = set(fit.outliers) if fit is not None else set()
    excluded = set(fit.excluded) if fit is not None else set()
    thicknesses = sorted({p.thickness_m for p in points})
    for k, thickness_m in enumerate(thicknesses):
        colour = _COLOURS[k % len(_COLOURS)]
        chosen = [(i, p) for i, p in enumerate(points) if p.thickness_m == thickness_m and i not in excluded]
        kept = [p for i, p in chosen if i not in outliers]
        sigma = [p.strain_uncertainty if math.isfinite(p.strain_uncertainty) else 0.0 for p in kept]
        ax.errorbar(
            [p.v2_over_t2_v2_per_m2 for p in kept],
            [p.thickness_strain for p in kept],
            yerr=sigma,
            fmt="x",
            color=colour,
            capsize=2,
            label=f"{thickness_m * 1e6:g} um",
        )
        flagged = [p for i, p in chosen if i in outliers]
        if flagged:
            ax.plot(
                [p.v2_over_t2_v2_per_m2 for p in flagged],
                [p.thickness_strain for p in flagged],
                "o",
                mfc="none",
                color=colour,
                ms=9,
                label=f"{thickness_m * 1e6:g} um outliers (not fitted)",
            )
        line = fit.per_thickness.get(thickness_m) if fit is not None else None
        if line is not None and kept:
            x_max = max(p.v2_over_t2_v2_per_m2 for p in kept)
            ax.plot(
                [0.0, x_max],
                [0.0, line.slope_m2_per_v2 * x_max],
                "-",
                color=colour,
                label=f"fit: E = {line.youngs_modulus_pa / 1e6:.3f} MPa",
            )
    ax.set_xlabel("V$^2$/t$^2$ (V$^2$/m$^2$)")
    ax.set_ylabel("thickness strain s$_t$")
    heading = (title or "uniaxial study") + (" (simulated bench)" if simulated else "")
    if fit is not None:
        heading += f": E = {fit.youngs_modulus_pa / 1e6:.4f} +- {fit.uncertainty_pa / 1e6:.2g} MPa"
    ax.set_title(heading, fontsize=10)
    ax.grid(True, alpha=0.3)
    sigmas = [p.strain_uncertainty for p in points if math.isfinite(p.strain_uncertainty)]
    span = max((abs(p.thickness_strain) for p in points), default=0.0)
    small = bool(sigmas) and max(sigmas) < 0.01 * span  # say it, or the reader sees no bars
    note = ", smaller than the markers" if small else ""
    ax.plot([], [], ls="none", label=f"error bars: 1 sigma of s_t (the widths' errors{note})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_uniaxial_report(run_dir: Path) -> Report:
    """Write fig2_uniaxial.png and summary.txt into `run_dir`; return what was written."""
    run_dir = Path(run_dir)
    info: dict[str, Any] = read_run(run_dir)
    name = str(info.get("protocol_name") or run_dir.name)
    permittivity_rel = float((info.get("specimen") or {}).get("permittivity_rel") or 2.72)
    outlier_sigma = _outlier_sigma(info)
    points = points_from_rows(read_steps(run_dir))
    fit, problem = None, ""
    try:
        fit = analyse_study(points, permittivity_rel, outlier_sigma)
    except ModelInputError as exc:
        problem = str(exc)
    summary = summary_text(name, fit, points, problem)
    (run_dir / "summary.txt").write_text(summary + "\n", encoding="utf-8")
    simulated = bool(info.get("simulated"))
    plots = [plot_fig2(points, fit, run_dir / "fig2_uniaxial.png", name, simulated)] if points else []
    return Report(summary=summary, plots=plots)


def _outlier_sigma(info: dict[str, Any]) -> float:
    """Return the study's outlier threshold from the protocol text in run.json (default 4)."""
    import tomllib

    text = (info.get("protocol") or {}).get("content") or ""
    try:
        return float(tomllib.loads(text).get("analysis", {}).get("outlier_sigma", 4.0))
    except (tomllib.TOMLDecodeError, TypeError, ValueError, AttributeError, RecursionError):
        return 4.0  # a protocol text in run.json that does not read: the default
