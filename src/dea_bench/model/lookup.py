"""The shipped neo-Hookean table, loaded for lookups: the maps and curves of model/fast.py.

`load_table` reads data/neo_hookean_table.npz (built by `python -m dea_bench.model.table`),
builds its splines in numpy (model/spline.py) and resamples them for bilinear and linear
lookup. `Table` answers the apex, pole stretch, status, fold and limit pressure at (P,
Phi^2) (`evaluate`, `evaluate_scalar`), the wrinkling boundary (`wrinkle_scalar`) and the
water column's corrections; the fast predictor (model/fast.py), the water column's fast
path (model/water.py) and the searches' starts (model/stability.py) read it. It imports
no predictor, so the searches can start from it without an import circle.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.model.result import BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED
from dea_bench.model.spline import BSpline, BSplineSurface, Pchip, interpolating_spline

TABLE_PATH = Path(__file__).resolve().parent.parent / "data" / "neo_hookean_table.npz"
_THIRD = 1.0 / 3.0


FINE_POINTS = 257  # the bicubic table resampled for bilinear lookup (error ~1e-6)
KAPPA_POINTS = 65  # the water correction is smooth: a coarser lookup grid will do
CURVE_POINTS = 4097  # 1-D curves resampled for linear lookup


@dataclass(frozen=True)
class FineGrid:
    """Two fields on a uniform N x N grid over [0, 1]^2, interpolated bilinearly.

    Resampled at load time from the bicubic splines of the shipped table: a bilinear
    lookup is a handful of numpy operations, several times cheaper than evaluating a
    bicubic spline, and on this grid it adds an error of ~1e-6 (h^2/8 times the
    curvature) to the table's own.
    """

    values: np.ndarray  # (N * N, 2)
    n: int

    @classmethod
    def resample(cls, first: BSplineSurface, second: BSplineSurface, points: int = 0) -> FineGrid:
        points = points or FINE_POINTS
        axis = np.linspace(0.0, 1.0, points)
        values = np.stack([first.grid(axis, axis), second.grid(axis, axis)], axis=-1)
        return cls(values=values.reshape(-1, 2), n=points)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return both fields at points (x, y) in [0, 1]^2 (vectorised)."""
        last = self.n - 1
        u, v = x * last, y * last
        i = np.minimum(u.astype(np.intp), last - 1)
        j = np.minimum(v.astype(np.intp), last - 1)
        s, t = u - i, v - j
        k = i * self.n + j
        a, b = self.values[k], self.values[k + 1]
        c, d = self.values[k + self.n], self.values[k + self.n + 1]
        s, t = s[:, None], t[:, None]
        out = (a * (1.0 - t) + b * t) * (1.0 - s) + (c * (1.0 - t) + d * t) * s
        return out[:, 0], out[:, 1]

    def scalar(self, x: float, y: float) -> tuple[float, float]:
        """Return both fields at one point, in plain floats."""
        last = self.n - 1
        u, v = x * last, y * last
        i, j = min(int(u), last - 1), min(int(v), last - 1)
        s, t = u - i, v - j
        k = i * self.n + j
        a, b, c, d = self.values[k], self.values[k + 1], self.values[k + self.n], self.values[k + self.n + 1]
        first = (a[0] * (1 - t) + b[0] * t) * (1 - s) + (c[0] * (1 - t) + d[0] * t) * s
        second = (a[1] * (1 - t) + b[1] * t) * (1 - s) + (c[1] * (1 - t) + d[1] * t) * s
        return float(first), float(second)


@dataclass(frozen=True)
class FineCurve:
    """A 1-D curve resampled on a uniform grid of [low, high], interpolated linearly."""

    low: float
    high: float
    values: np.ndarray

    @classmethod
    def resample(cls, curve: Any, low: float, high: float) -> FineCurve:
        return cls(low=low, high=high, values=np.asarray(curve(np.linspace(low, high, CURVE_POINTS))))

    def __call__(self, x: Any) -> Any:
        grid = np.linspace(self.low, self.high, self.values.size)
        return np.interp(x, grid, self.values)

    def scalar(self, x: float) -> float:
        u = (min(max(x, self.low), self.high) - self.low) / (self.high - self.low) * (self.values.size - 1)
        i = min(int(u), self.values.size - 2)
        t = u - i
        return float(self.values[i] * (1.0 - t) + self.values[i + 1] * t)


@dataclass(frozen=True)
class Table:
    """The loaded table: lookups over regions A (fold-limited) and B (wrinkle-limited).

    fold_a stays a cubic spline: near the fold the apex moves like the square root of
    the distance to it, so Phi^2_c(P) must be accurate to ~1e-8.
    """

    p_top: float
    p_star: float
    phi2_cap: float
    region_a: FineGrid  # f, g over (xA, q)
    region_b: FineGrid  # f, g over (xB, w)
    fold_a: BSpline  # Phi^2_c / xA^2 against xA
    fold_b: FineCurve
    wrinkle_b: FineCurve
    limit: FineCurve
    kappa_a: FineGrid | None = None  # water column: kappa0, kappa1 over (xA, q) (model/water.py)
    kappa_b: FineGrid | None = None  # ... and over (xB, s)
    # ... and kappa_lim0, kappa_lim1, d_lim/a of the limit point against Phi^2
    kappa_lim: Callable[[float], tuple[float, float, float]] | None = None

    def evaluate(self, pressure: np.ndarray, phi2: np.ndarray) -> tuple[np.ndarray, ...]:
        """Return d0/a, l0, status, Phi^2_c(P) and P_lim(Phi^2) for 1-D group arrays."""
        n = pressure.shape[0]
        apex = np.zeros(n)
        stretch = np.ones(n)
        fold = np.empty(n)
        status = np.full(n, OK, dtype="<U24")
        beyond_p = pressure >= self.p_top
        region_a = (pressure >= self.p_star) & ~beyond_p
        region_b = (pressure > 0.0) & (pressure < self.p_star)
        fold[beyond_p] = math.nan
        fold[pressure == 0.0] = self.phi2_cap
        if region_a.any():
            p = pressure[region_a]
            x = np.sqrt((self.p_top - p) / (self.p_top - self.p_star))
            c = self.fold_a(x) * x * x
            fold[region_a] = c
            q = np.sqrt(np.clip(1.0 - phi2[region_a] / np.where(c > 0.0, c, 1.0), 0.0, 1.0))
            p13 = np.cbrt(p)
            f, g = self.region_a(x, q)
            apex[region_a] = f * p13
            stretch[region_a] = 1.0 + g * p13 * p13
        if region_b.any():
            p = pressure[region_b]
            p13 = np.cbrt(p)
            x = 1.0 - np.sqrt(np.maximum(1.0 - p13 / self.p_star**_THIRD, 0.0))
            c = self.fold_b(x)
            fold[region_b] = c
            boundary = self.wrinkle_b(x) * p13 * p13
            f2 = phi2[region_b]
            wrinkled = np.zeros(n, dtype=bool)
            wrinkled[region_b] = f2 > boundary
            status[wrinkled] = WRINKLED
            f2 = np.minimum(f2, boundary)
            q = np.sqrt(np.clip(1.0 - f2 / c, 0.0, 1.0))
            q_wr = np.sqrt(np.clip(1.0 - boundary / c, 0.0, 1.0))
            # s = (q - q_wr)/(1 - q_wr), written without the cancellation at small P
            f, g = self.region_b(x, np.clip(1.0 - f2 / boundary * (1.0 + q_wr) / (1.0 + q), 0.0, 1.0))
            apex[region_b] = f * p13
            stretch[region_b] = 1.0 + g * p13 * p13
        status[(pressure == 0.0) & (phi2 > 0.0)] = WRINKLED
        beyond_v = ~beyond_p & (pressure > 0.0) & (phi2 >= fold)
        status[beyond_v] = BEYOND_SNAP_THROUGH
        status[beyond_p] = BEYOND_LIMIT_PRESSURE
        limit = np.where(phi2 <= self.phi2_cap, self.limit(phi2), 0.0)
        return apex, stretch, status, fold, limit

    def kappa_scalar(self, pressure: float, phi2: float) -> tuple[float, float]:
        """Return the water column's kappa0, kappa1 at (P, Phi^2) (coordinates clipped)."""
        if self.kappa_a is None or self.kappa_b is None:
            raise ModelInputError("this neo-Hookean table has no water-column correction: rebuild it")
        if pressure >= self.p_star:
            x = math.sqrt(max(self.p_top - pressure, 0.0) / (self.p_top - self.p_star))
            fold = self.fold_a.scalar(x) * x * x
            q = math.sqrt(min(max(1.0 - phi2 / fold, 0.0), 1.0)) if fold > 0.0 else 1.0
            return self.kappa_a.scalar(x, q)
        p13 = pressure**_THIRD
        x = 1.0 - math.sqrt(max(1.0 - p13 / self.p_star**_THIRD, 0.0))
        fold = self.fold_b.scalar(x)
        boundary = self.wrinkle_b.scalar(x) * p13 * p13
        taut = min(phi2, boundary)
        q = math.sqrt(min(max(1.0 - taut / fold, 0.0), 1.0))
        q_wr = math.sqrt(min(max(1.0 - boundary / fold, 0.0), 1.0))
        s = 1.0 - taut / boundary * (1.0 + q_wr) / (1.0 + q) if boundary > 0.0 else 1.0
        return self.kappa_b.scalar(x, min(max(s, 0.0), 1.0))

    def wrinkle_scalar(self, pressure: float) -> float:
        """Return the wrinkling boundary Phi^2_wr(P) for 0 < P < P* (NaN elsewhere)."""
        if not 0.0 < pressure < self.p_star:
            return math.nan
        p13 = pressure**_THIRD
        x = 1.0 - math.sqrt(max(1.0 - p13 / self.p_star**_THIRD, 0.0))
        return float(self.wrinkle_b.scalar(x)) * p13 * p13

    def evaluate_scalar(self, pressure: float, phi2: float) -> tuple[float, float, str, float, float]:
        """Return what `evaluate` does for one (P, Phi^2), in plain floats (the hot path)."""
        limit = self.limit.scalar(phi2) if phi2 <= self.phi2_cap else 0.0
        if pressure >= self.p_top:
            return 0.0, 1.0, BEYOND_LIMIT_PRESSURE, math.nan, limit
        if pressure == 0.0:
            return 0.0, 1.0, OK if phi2 == 0.0 else WRINKLED, self.phi2_cap, limit
        p13 = pressure**_THIRD
        status = OK
        if pressure >= self.p_star:
            x = math.sqrt((self.p_top - pressure) / (self.p_top - self.p_star))
            fold = self.fold_a.scalar(x) * x * x
            q = math.sqrt(min(max(1.0 - phi2 / fold, 0.0), 1.0)) if fold > 0.0 else 1.0
            f, g = self.region_a.scalar(x, q)
        else:
            x = 1.0 - math.sqrt(max(1.0 - p13 / self.p_star**_THIRD, 0.0))
            fold = self.fold_b.scalar(x)
            boundary = self.wrinkle_b.scalar(x) * p13 * p13
            if phi2 > boundary:
                status = WRINKLED
            taut = min(phi2, boundary)
            q = math.sqrt(min(max(1.0 - taut / fold, 0.0), 1.0))
            q_wr = math.sqrt(min(max(1.0 - boundary / fold, 0.0), 1.0))
            s = 1.0 - taut / boundary * (1.0 + q_wr) / (1.0 + q)  # (q - q_wr)/(1 - q_wr)
            f, g = self.region_b.scalar(x, min(max(s, 0.0), 1.0))
        if phi2 >= fold:
            status = BEYOND_SNAP_THROUGH
        return f * p13, 1.0 + g * p13 * p13, status, fold, limit


@functools.lru_cache(maxsize=2)
def load_table(path: Path = TABLE_PATH) -> Table:
    """Load the shipped table once, build its splines (model/spline.py) and resample them for lookup."""
    with np.load(path) as data:
        d = {k: data[k] for k in data.files}

    def bicubic(x: str, y: str, z: str) -> BSplineSurface:
        return BSplineSurface.interpolate(d[x], d[y], d[z])

    phi2_cap = float(d["phi2_cap"])
    water: dict[str, Any] = {}
    if "kappa_a" in d:
        for region, x, y in (("a", "kxa", "kqa"), ("b", "kxb", "ksb")):
            grid = d[f"kappa_{region}"]
            first, second = (BSplineSurface.interpolate(d[x], d[y], grid[..., k]) for k in range(2))
            water[f"kappa_{region}"] = FineGrid.resample(first, second, points=KAPPA_POINTS)
    if "kappa_lim" in d:
        spline = interpolating_spline(d["klim_phi2"], d["kappa_lim"])
        curves = [FineCurve.resample(lambda f, k=k: spline(f)[..., k], 0.0, phi2_cap) for k in range(3)]
        water["kappa_lim"] = lambda f: (curves[0].scalar(f), curves[1].scalar(f), curves[2].scalar(f))
    return Table(
        p_top=float(d["p_top"]),
        p_star=float(d["p_star"]),
        phi2_cap=phi2_cap,
        region_a=FineGrid.resample(bicubic("xa", "qa", "fa"), bicubic("xa", "qa", "ga")),
        region_b=FineGrid.resample(bicubic("xb", "wb", "fb"), bicubic("xb", "wb", "gb")),
        # Phi^2_c = xA^2 h(xA) with h smooth (Phi^2_c is linear in P_lim(0) - P)
        fold_a=interpolating_spline(d["xa_fold"][1:], d["fold_a_fine"][1:] / d["xa_fold"][1:] ** 2),
        fold_b=FineCurve.resample(_capped_fold(d["xb_fold"], d["fold_b_fine"], phi2_cap), 0.0, 1.0),
        wrinkle_b=FineCurve.resample(interpolating_spline(d["xb"], d["wrinkle_b"]), 0.0, 1.0),
        limit=FineCurve.resample(Pchip.through(*_unique(d["curve_phi2"], d["curve_p"])), 0.0, phi2_cap),
        **water,
    )


def _capped_fold(x: np.ndarray, fold: np.ndarray, cap: float) -> Any:
    """Return Phi^2_c(xB): a cubic spline where it lies below the cap, monotone next to it.

    Towards P* the fold must be sharp (the apex moves like its square root); at small P
    it is the conservative cap, and a cubic through the kink would ring.
    """
    free = fold < cap
    first = int(np.argmax(free))
    cubic = interpolating_spline(x[first:], fold[first:])
    near = Pchip.through(x[: first + 2], fold[: first + 2])
    return lambda at: np.where(at < x[first + 1], near(at), cubic(at))


def _unique(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated abscissae (the fold is capped at small P), keeping the largest y."""
    keep = np.concatenate([np.diff(x) > 0.0, [True]])
    return x[keep], y[keep]
