"""Lifetime statistics: a two-parameter Weibull fit of times (or cycles) to failure with
right-censored survivors, its confidence intervals, and the Weibull probability plot.

The fit is lifelines' `WeibullFitter` (maximum likelihood with right censoring; its
`lambda_` is the scale, `rho_` the shape, S(t) = exp(-(t / scale)^shape)), chosen because it
is a maintained, MIT-licensed survival library whose Weibull fitter takes censored data as
given (durations plus an event flag), returns the parameters' covariance and Wald
intervals, and needs nothing but numpy, scipy, pandas and autograd. The intervals are
lifelines' own: Wald intervals on each parameter, estimate +- z se (with 10 specimens the
shape's is wide and symmetric; a likelihood-ratio interval would be a little tighter on
the low side). scipy.stats, the fallback the project kept in mind, has no censored
Weibull fit of its own (`weibull_min.fit` takes complete samples only); the tests
compare against it on a complete sample and against the closed form the likelihood
gives for the scale at the fitted shape, eta = (sum t_i^beta / r)^(1 / beta) over all n
specimens with r failures.

The plot's points are median ranks: Bernard's approximation F = (j - 0.3) / (n + 0.4) on
Johnson's adjusted ranks j, which let each survivor push the later failures' ranks up
(j_k = j_{k-1} + (n + 1 - j_{k-1}) / (1 + reverse rank)); survivors are not plotted. The axes
are ln t and ln(-ln(1 - F)) (labelled in t and in % failed), on which a Weibull CDF is the
straight line y = shape (ln t - ln scale); the band is the line's pointwise confidence
band by the delta method from the fit's covariance.

Pure numbers in, numbers out (and a PNG): nothing here knows a run folder; the reader of
run folders is `dea_bench.protocols.lifetime.lifetime_table`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

# Fewer failures leave the shape unidentified (one failure: the likelihood grows without
# bound in the shape).
MIN_FAILURES = 2


@dataclass(frozen=True)
class WeibullFit:
    """A fitted two-parameter Weibull, F(t) = 1 - exp(-(t / scale)^shape).

    `scale` is in the unit of the durations (s, or cycles); `shape_ci` and `scale_ci` are
    the (low, high) confidence intervals at `confidence`; `covariance` is [[var scale,
    cov], [cov, var shape]].
    """

    shape: float
    scale: float
    shape_ci: tuple[float, float]
    scale_ci: tuple[float, float]
    confidence: float
    specimens: int
    failures: int
    log_likelihood: float
    covariance: tuple[tuple[float, float], tuple[float, float]]
    method: str = "lifelines WeibullFitter: maximum likelihood, right-censored, Wald intervals"

    def cdf(self, t: float | np.ndarray) -> float | np.ndarray:
        """The fraction failed by `t`."""
        return 1.0 - np.exp(-((np.asarray(t, dtype=float) / self.scale) ** self.shape))

    def quantile(self, fraction: float) -> float:
        """The time by which `fraction` of the specimens have failed (0.5: the median life)."""
        return float(self.scale * (-math.log1p(-fraction)) ** (1.0 / self.shape))

    def line_band(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """y = ln(-ln(1 - F(t))) of the fitted line and its pointwise band (low, high) at `confidence`."""
        x = np.log(np.asarray(t, dtype=float))
        y = self.shape * (x - math.log(self.scale))
        grad_scale = -self.shape / self.scale
        grad_shape = x - math.log(self.scale)
        (v_ss, v_sb), (_, v_bb) = self.covariance
        variance = grad_scale**2 * v_ss + 2.0 * grad_scale * grad_shape * v_sb + grad_shape**2 * v_bb
        z = float(stats.norm.ppf(0.5 + self.confidence / 2.0))
        half = z * np.sqrt(np.maximum(variance, 0.0))
        return y, y - half, y + half

    def to_json(self) -> dict[str, object]:
        return {
            "shape": self.shape,
            "scale": self.scale,
            "shape_ci": list(self.shape_ci),
            "scale_ci": list(self.scale_ci),
            "confidence": self.confidence,
            "specimens": self.specimens,
            "failures": self.failures,
            "log_likelihood": self.log_likelihood,
            "median": self.quantile(0.5),
            "method": self.method,
        }


Numbers = Sequence[float] | np.ndarray
Flags = Sequence[bool] | np.ndarray


def _checked(durations: Numbers, failed: Flags) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(durations, dtype=float)
    event = np.asarray(failed, dtype=bool)
    if t.ndim != 1 or event.shape != t.shape:
        raise ValueError(f"durations and failed must be 1-D and of one length; got {t.shape} and {event.shape}")
    bad = [repr(float(v)) for v in t if not (0.0 < v < math.inf)]
    if bad:
        raise ValueError(f"every duration must be > 0 and finite; got {', '.join(bad[:5])}")
    if int(event.sum()) < MIN_FAILURES:
        raise ValueError(
            f"a Weibull fit needs at least {MIN_FAILURES} failures; got {int(event.sum())} of {t.size} specimens"
        )
    return t, event


def fit_weibull(
    durations: Sequence[float] | np.ndarray, failed: Sequence[bool] | np.ndarray, confidence: float = 0.95
) -> WeibullFit:
    """Fit a two-parameter Weibull to `durations` (s or cycles, > 0), `failed[i]` False for a
    survivor right-censored at `durations[i]`. ValueError for bad input or < 2 failures."""
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie in (0, 1); got {confidence!r}")
    t, event = _checked(durations, failed)
    from lifelines import WeibullFitter  # slow to import: only when a fit is asked for

    fitter = WeibullFitter(alpha=1.0 - confidence).fit(t, event)
    # The parameters' intervals are in the summary ("coef lower 95%", "coef upper 95%");
    # `confidence_interval_` is the survival function's band, not the parameters'.
    summary = fitter.summary
    lower = next(c for c in summary.columns if str(c).startswith("coef lower"))
    upper = next(c for c in summary.columns if str(c).startswith("coef upper"))
    cov = fitter.variance_matrix_.loc[["lambda_", "rho_"], ["lambda_", "rho_"]].to_numpy(dtype=float)
    return WeibullFit(
        shape=float(fitter.rho_),
        scale=float(fitter.lambda_),
        shape_ci=(float(summary.loc["rho_", lower]), float(summary.loc["rho_", upper])),
        scale_ci=(float(summary.loc["lambda_", lower]), float(summary.loc["lambda_", upper])),
        confidence=confidence,
        specimens=int(t.size),
        failures=int(event.sum()),
        log_likelihood=float(fitter.log_likelihood_),
        covariance=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
    )


def median_ranks(
    durations: Sequence[float] | np.ndarray, failed: Sequence[bool] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The failures' times, sorted, and their median-rank estimates of F (Johnson's adjusted
    ranks with Bernard's approximation; survivors shift the ranks and are not returned)."""
    t = np.asarray(durations, dtype=float)
    event = np.asarray(failed, dtype=bool)
    n = t.size
    # A failure and a survivor at one time: the failure first (the survivor outlived it).
    order = np.lexsort((~event, t))
    times, fractions = [], []
    rank = 0.0
    for position, index in enumerate(order):
        if not event[index]:
            continue
        reverse_rank = n - position
        rank += (n + 1.0 - rank) / (1.0 + reverse_rank)
        times.append(t[index])
        fractions.append((rank - 0.3) / (n + 0.4))
    return np.array(times), np.array(fractions)


def weibull_y(fraction: float | np.ndarray) -> float | np.ndarray:
    """ln(-ln(1 - F)): the Weibull plot's ordinate."""
    return np.log(-np.log1p(-np.asarray(fraction, dtype=float)))


def plot_weibull(
    path: Path | str,
    durations: Sequence[float] | np.ndarray,
    failed: Sequence[bool] | np.ndarray,
    fit: WeibullFit,
    *,
    unit: str = "s",
    title: str = "Weibull probability plot",
    truth: tuple[float, float] | None = None,
) -> Path:
    """Draw the Weibull probability plot (PNG, Agg) and return its path.

    The failures at their median ranks, the survivors as ticks on the time axis, the
    fitted line, its confidence band, and (`truth` = (shape, scale)) a known law dashed.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    t, event = np.asarray(durations, dtype=float), np.asarray(failed, dtype=bool)
    times, fractions = median_ranks(t, event)
    low_t = min(float(t.min()), fit.quantile(0.01)) / 1.5
    high_t = max(float(t.max()), fit.quantile(0.99)) * 1.5
    grid = np.geomspace(low_t, high_t, 200)
    line, band_low, band_high = fit.line_band(grid)

    fig, ax = plt.subplots(figsize=(7.0, 5.2), dpi=110)
    try:
        ax.set_xscale("log")
        band_label = f"{fit.confidence:.0%} band"
        ax.fill_between(grid, band_low, band_high, color="tab:blue", alpha=0.18, lw=0, label=band_label)
        ax.plot(
            grid,
            line,
            color="tab:blue",
            label=f"fit: shape {fit.shape:.2f} [{fit.shape_ci[0]:.2f}, {fit.shape_ci[1]:.2f}], "
            f"scale {fit.scale:.4g} {unit} [{fit.scale_ci[0]:.4g}, {fit.scale_ci[1]:.4g}]",
        )
        if truth is not None:
            true_shape, true_scale = truth
            ax.plot(
                grid,
                true_shape * (np.log(grid) - math.log(true_scale)),
                color="0.3",
                ls="--",
                lw=1.0,
                label=f"true: shape {true_shape:.2f}, scale {true_scale:.4g} {unit}",
            )
        ax.plot(times, weibull_y(fractions), "o", color="tab:red", label=f"failed ({fit.failures})")
        survivors = t[~event]
        if survivors.size:  # a survivor has no rank: a tick on the time axis where its test ended
            ax.plot(
                survivors,
                np.full(survivors.size, 0.02),
                marker="|",
                ms=16,
                mew=2,
                ls="none",
                color="tab:green",
                transform=ax.get_xaxis_transform(),
                label=f"survived, censored ({survivors.size}): ticks at the end of each test",
            )
            ends, counts = np.unique(survivors, return_counts=True)
            for end, count in zip(ends, counts):
                if count > 1:  # tied ends (a test's fixed length) draw one tick: say how many
                    ax.annotate(
                        f"x{count}",
                        (end, 0.05),
                        xycoords=("data", "axes fraction"),
                        color="tab:green",
                        fontsize=8,
                        ha="center",
                    )
        percents = np.array([0.5, 1, 2, 5, 10, 20, 30, 50, 63.2, 80, 90, 95, 99, 99.9])
        ax.set_yticks(weibull_y(percents / 100.0))
        ax.set_yticklabels([f"{p:g}" for p in percents])
        ax.set_ylim(float(weibull_y(0.003)), float(weibull_y(0.999)))
        ax.set_xlim(low_t, high_t)
        from matplotlib.ticker import FuncFormatter, NullFormatter

        plain = FuncFormatter(lambda value, _: f"{value:g}")
        ax.xaxis.set_major_formatter(plain)  # 30, 40, 100, not 3 x 10^1
        ax.xaxis.set_minor_formatter(plain if high_t / low_t < 20.0 else NullFormatter())
        ax.axhline(0.0, color="0.7", lw=0.6)  # 63.2 %: t = scale
        ax.set_xlabel(f"time to failure ({unit}, log scale: ln t)")
        ax.set_ylabel("failed, % (scale: ln(-ln(1 - F)))")
        ax.set_title(f"{title}: {fit.specimens} specimens, {fit.failures} failed")
        ax.grid(True, which="both", color="0.9", lw=0.5)
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        out = Path(path)
        fig.savefig(out)
    finally:
        plt.close(fig)
    return out
