"""The neo-Hookean balloon from the precomputed table: microseconds per prediction.

The table (data/neo_hookean_table.npz, built by `python -m dea_bench.model.table`, see
its docstring for the coordinates) holds the full solve's apex deflection and pole
stretch over the whole valid domain in (P, Phi^2), the fold curve Phi^2_c(P) (hence
V_c(p) and p_lim(V)) and the wrinkling boundary Phi^2_wr(P). Bicubic splines in
coordinates that remove the fold's square root make the map smooth; they are built at
load in numpy (model/spline.py), without scipy, whose import alone would cost more than
a `dea-bench predict`.

Stated error bound: |d0_fast / d0_full - 1| <= ERROR_BOUND over the valid domain,
checked by tests/model/test_model_fast.py against the full solve at random states, near the
fold included. The status boundaries (fold, limit pressure, wrinkling) come from the
same splines, to about 1e-5 relative in Phi^2; within that band of a boundary the
status can differ from the full solve's.

For a wrinkled input the deflection is the state at the wrinkling boundary (same
pressure, the largest taut voltage): the last valid state, flagged by the status.

The fast dome shape (`profile_shape`): one branch integration of model/neo_hookean.py
at the table's pole stretch, what the simulated camera draws and what a profile asked of
this model is (scaled to the table's apex; within 1 um of the full solve's profile,
tests/model/test_model_shape.py). It imports scipy.integrate on first use only.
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
from dea_bench.model.assemble import assemble, status_warnings
from dea_bench.model.groups import group_scales, groups, poisson_warning, water_group
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import (
    BEYOND_LIMIT_PRESSURE,
    BEYOND_SNAP_THROUGH,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
    Prediction,
    pole_fields,
)
from dea_bench.model.spline import BSpline, BSplineSurface, Pchip, interpolating_spline
from dea_bench.model.validity import flag_bending, min_membrane_apex_m

TABLE_PATH = Path(__file__).resolve().parent.parent / "data" / "neo_hookean_table.npz"
ERROR_BOUND = 1e-3  # relative, on the apex deflection, over the valid domain
_THIRD = 1.0 / 3.0


FINE_POINTS = 257  # the bicubic table resampled for bilinear lookup (error ~1e-6)
KAPPA_POINTS = 65  # the water correction is smooth: a coarser lookup grid will do
CURVE_POINTS = 4097  # 1-D curves resampled for linear lookup
PROFILE_RTOL = 1e-7  # the ODE's relative tolerance for a shape: 1.5e-7 of the apex (1 nm; a pixel is ~25-50 um)
PROFILE_MISMATCH = 5e-4  # with the water column: |R*/pole - 1| accepted (the shape within 1e-4 of the apex)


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


def predict_neo_hookean_fast(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
    water_column: bool = False,
) -> Prediction:
    """Predict the neo-Hookean balloon from the table (within ERROR_BOUND of the full solve).

    Same fields and statuses as the full solve ("neo-hookean-full"); a profile, when
    asked for, is `profile_shape` scaled to the table's apex (one branch integration,
    ~5-30 ms, within 1 um of the full solve's profile), re-solved in full only where
    the table gives no taut dome (flat, wrinkled: not on the hot path). With
    `water_column` the pressure is the clamp plane's and falls with height inside the
    dome (model/water.py): ~0.1 ms per element instead of ~20 us.
    """
    if water_column:
        return _predict_water(membrane, pressure_pa, voltage_v, profile_points)
    scale_p, scale_phi2 = group_scales(membrane)
    if np.size(pressure_pa) == 1 and np.size(voltage_v) == 1 and not profile_points:
        return _predict_scalar(
            membrane, float(np.ravel(pressure_pa)[0]), float(np.ravel(voltage_v)[0]), scale_p, scale_phi2
        )
    pressure = np.asarray(pressure_pa, dtype=np.float64).ravel()
    voltage = np.asarray(voltage_v, dtype=np.float64).ravel()
    if pressure.shape != voltage.shape:
        pressure, voltage = (a.ravel() for a in np.broadcast_arrays(pressure, voltage))
    apex, stretch, status, fold, limit = load_table().evaluate(pressure * scale_p, voltage * voltage * scale_phi2)
    radius_m = deflection_m = None
    if profile_points:
        radius_m, deflection_m = _profile(
            membrane, float(pressure[0]), float(voltage[0]), profile_points, False, apex[0] * membrane.radius_m
        )
    with np.errstate(invalid="ignore"):  # NaN fold above p_lim(0) stays NaN
        v_c = np.sqrt(fold / scale_phi2)
    return assemble(
        "neo-hookean",
        membrane,
        voltage,
        apex * membrane.radius_m,
        stretch,
        status,
        v_c,
        limit / scale_p,
        radius_m=radius_m,
        deflection_m=deflection_m,
        pressure_pa=pressure,
    )


def state_scalar(
    membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool = False
) -> tuple[float, float, str]:
    """Return (apex m, pole stretch, status) for one load on the table path: the state only.

    The hot path of a simulated plant, which asks for the state at every change of its
    output voltage: no V_c search (with the water column that is a root of its own, ~1 ms),
    no validity flags, no warnings (`predict` gives those). Statuses as the table has them;
    beyond the fold or the limit pressure the apex is NaN; with the column, where the fast
    path is not within its bound (model/water.py `water_status`: past BETA_MAX, next to the
    column's limit pressure) the status is outside_validity, the apex the map's.
    """
    return _state(membrane, pressure_pa, voltage_v, water_column)[:3]


def _state(
    membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool
) -> tuple[float, float, str, float]:
    """Return `state_scalar`'s (apex m, pole stretch, status) and the column's drop beta (0 without)."""
    scale_p, scale_phi2 = group_scales(membrane)
    pressure, phi2 = pressure_pa * scale_p, voltage_v * voltage_v * scale_phi2
    table = load_table()
    beta = 0.0
    if water_column:
        from dea_bench.model.water import evaluate_water_scalar

        apex, stretch, status, _, _, beta = evaluate_water_scalar(
            table, pressure, phi2, water_group(membrane), with_fold=False
        )
    else:
        apex, stretch, status, _, _ = table.evaluate_scalar(pressure, phi2)
    if status in (BEYOND_SNAP_THROUGH, BEYOND_LIMIT_PRESSURE):
        return math.nan, math.nan, status, beta
    return apex * membrane.radius_m, stretch, status, beta


def _predict_scalar(
    membrane: Membrane, pressure_pa: float, voltage_v: float, scale_p: float, scale_phi2: float
) -> Prediction:
    """The microsecond path: one input, plain floats, the same fields as `assemble`."""
    apex, stretch, status, fold, limit = load_table().evaluate_scalar(
        pressure_pa * scale_p, voltage_v * voltage_v * scale_phi2
    )
    v_c = math.sqrt(fold / scale_phi2) if fold == fold else math.nan  # NaN above p_lim(0)
    limit_pa = limit / scale_p
    warnings: tuple[str, ...] = ()
    apex_m = apex * membrane.radius_m
    if status == OK and apex_m < min_membrane_apex_m(membrane.thickness_m):
        status, bending = flag_bending(status, apex_m, pressure_pa, voltage_v, membrane.thickness_m, 0.5)
        warnings = tuple(bending)
    elif status != OK:
        warnings = tuple(status_warnings(np.array([status]), np.array([v_c]), np.array([limit_pa])))
        if status in (BEYOND_SNAP_THROUGH, BEYOND_LIMIT_PRESSURE):
            apex_m = stretch = math.nan
    incompressible = poisson_warning(membrane)
    if incompressible:
        warnings += (incompressible,)
    return Prediction(
        model="neo-hookean",
        apex_deflection_m=apex_m,
        **pole_fields(voltage_v, membrane.thickness_m, stretch * stretch),
        status=status,
        pole_stretch=stretch,
        snap_through_voltage_v=v_c,
        limit_pressure_pa=limit_pa,
        warnings=warnings,
    )


def _predict_water(membrane: Membrane, pressure_pa: Any, voltage_v: Any, profile_points: int) -> Prediction:
    """The table path with the water column, element by element (model/water.py)."""
    from dea_bench.model.water import BETA_MAX, evaluate_water_scalar, limit_drop, limit_note, outside_note

    scale_p, scale_phi2 = group_scales(membrane)
    pressure, voltage = (a.ravel() for a in np.broadcast_arrays(np.asarray(pressure_pa, float), voltage_v))
    water = water_group(membrane)
    table = load_table()
    rows = [evaluate_water_scalar(table, p * scale_p, v * v * scale_phi2, water) for p, v in zip(pressure, voltage)]
    apex, stretch, status, fold, limit, beta = (np.array(column) for column in zip(*rows))
    status = status.astype("<U24")
    radius_m = deflection_m = None
    drawn = status[0] in (OK, WRINKLED) or (status[0] == OUTSIDE_VALIDITY and beta[0] <= BETA_MAX)
    if profile_points and drawn:  # next to the column's limit: the map's shape, as `profile_shape` says
        radius_m, deflection_m = _profile(
            membrane, float(pressure[0]), float(voltage[0]), profile_points, True, apex[0] * membrane.radius_m
        )
    with np.errstate(invalid="ignore"):
        v_c = np.sqrt(fold / scale_phi2)
    notes = {}
    outside = np.flatnonzero(status == OUTSIDE_VALIDITY)
    if outside.size:  # what the first such element is outside of
        i = int(outside[0])
        notes[OUTSIDE_VALIDITY] = outside_note(float(pressure[i] * scale_p), float(limit[i]), float(beta[i]))
    drop_at_limit = max((limit_drop(table, float(v * v * scale_phi2), water, float(g)) for v, g in zip(voltage, limit)))
    general = [limit_note(drop_at_limit)] if drop_at_limit > BETA_MAX else []
    return assemble(
        "neo-hookean",
        membrane,
        voltage,
        apex * membrane.radius_m,
        stretch,
        status,
        v_c,
        limit / scale_p,
        radius_m=radius_m,
        deflection_m=deflection_m,
        pressure_pa=pressure,
        extra={"water_column_drop": beta},
        notes=notes,
        general=general,
    )


def profile_shape(
    membrane: Membrane, pressure_pa: float, voltage_v: float, points: int, water_column: bool = False
) -> tuple[np.ndarray, np.ndarray] | None:
    """Return (radius_m, deflection / apex) from the axis to the clamp, or None (no taut dome).

    One branch integration at the fast path's pole stretch, instead of the full solve, at
    PROFILE_RTOL: the shape to ~1.5e-7 of the apex (1e-9 m here), a quarter of the reference
    tolerance's cost (a camera's pixel is ~25-50 um). With the water column the fast path's
    stretch is the dry table's at the effective pressure, ~1e-3 off the column's own, and
    its shape ~4e-4 of the apex off (0.07 px at a 165 px apex). Its apex is good to ~5e-5,
    and so is the pole pressure P - G d0/a: the shape is the state of that pole pressure
    (`nh.water_state_at_pole`, two integrations from the stretch), to PROFILE_MISMATCH.
    The simulated camera's frames (simulators/plant.py) and `predict(..., profile_points=N)`
    on this model both draw this shape; ~5-70 ms where the full solve takes 0.3-13 s.
    """
    from dea_bench.model import neo_hookean as nh  # scipy.integrate: loaded by a shape only
    from dea_bench.model.water import BETA_MAX

    apex_m, stretch, status, beta = _state(membrane, pressure_pa, voltage_v, water_column)
    # With the column, next to its limit pressure (outside_validity within BETA_MAX) the map's
    # taut state is still the best the table has: its shape is drawn (the simulated camera's
    # frames there are as they were before that state was flagged), its apex flagged.
    drawn = status == OK or (status == OUTSIDE_VALIDITY and beta <= BETA_MAX)
    if not drawn or not (apex_m > 0.0):
        return None
    pressure, phi2 = (float(g) for g in groups(membrane, pressure_pa, voltage_v))
    state = None
    if water_column:
        water = water_group(membrane)
        pole = pressure - water * apex_m / membrane.radius_m
        table, step = load_table(), 1e-4 * pole
        dl0_dpole = (table.evaluate_scalar(pole + step, phi2)[1] - table.evaluate_scalar(pole - step, phi2)[1]) / (
            2.0 * step
        )
        state = nh.water_state_at_pole(
            stretch, phi2, water, pole, dl0_dpole, rtol=PROFILE_RTOL, mismatch=PROFILE_MISMATCH
        )
        if state is None:  # next to the fold, where the slope runs away: the pole pressure's search
            state = nh.integrate_branch(stretch, phi2, dense=True, water=water, rtol=PROFILE_RTOL)
    else:
        state = nh.integrate_branch(stretch, phi2, dense=True, rtol=PROFILE_RTOL)
    if state is None:
        return None
    prof = nh.profile(state, points)
    deflection = np.maximum(prof.deflection, 0.0)
    return prof.radius * membrane.radius_m, deflection / float(np.max(deflection))


def _profile(
    membrane: Membrane, pressure_pa: float, voltage_v: float, points: int, water_column: bool, apex_m: float
) -> tuple[Any, Any]:
    """Return (radius_m, deflection_m) of one state: `profile_shape` scaled to the table's `apex_m`.

    Where it gives none (no taut dome: flat, wrinkled, no equilibrium) the full solve's
    profile instead, as before the shape was fast.
    """
    shape = profile_shape(membrane, pressure_pa, voltage_v, points, water_column)
    if shape is not None:
        return shape[0], shape[1] * apex_m
    if water_column:
        return _water_profile(membrane, pressure_pa, voltage_v, water_group(membrane), points)
    from dea_bench.model.full import predict_neo_hookean

    full = predict_neo_hookean(membrane, np.array([pressure_pa]), np.array([voltage_v]), profile_points=points)
    return full.radius_m, full.deflection_m


def _water_profile(
    membrane: Membrane, pressure_pa: float, voltage_v: float, water: float, points: int
) -> tuple[Any, Any]:
    """Return (radius_m, deflection_m) of the column's state: the full solve's root, no fold search.

    (A full prediction with the column also searches V_c, ~20 s: a profile does not need it.)
    """
    from dea_bench.model.neo_hookean import profile
    from dea_bench.model.stability import equilibrium

    group_p, group_phi2 = (float(g) for g in groups(membrane, pressure_pa, voltage_v))
    eq = equilibrium(group_p, group_phi2, dense=True, water=water)
    if eq.state is None:
        return None, None
    prof = profile(eq.state, points)
    return prof.radius * membrane.radius_m, prof.deflection * membrane.radius_m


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
