"""The table's splines in numpy (model/spline.py) against scipy.interpolate, which the table used before.

scipy is imported here only: the loaded table must give what scipy's splines gave,
over the table's whole domain (the fold's neighbourhood and the extrapolated ends
included), to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator, RectBivariateSpline, make_interp_spline

from dea_bench.model import lookup
from dea_bench.model.spline import BSplineSurface, Pchip, interpolating_spline, not_a_knot_knots

RTOL = 1e-12


def close(mine: np.ndarray, reference: np.ndarray) -> None:
    """Relative to each value, with a floor at the field's scale (zeros stay exact to 1e-12 of it)."""
    scale = np.maximum(np.abs(reference), 1e-3 * np.max(np.abs(reference)))
    worst = float(np.max(np.abs(mine - reference) / scale))
    assert worst <= RTOL, f"relative error {worst:.3g}"


@pytest.fixture(scope="module")
def data() -> dict[str, np.ndarray]:
    with np.load(lookup.TABLE_PATH) as npz:
        return {k: npz[k] for k in npz.files}


@pytest.fixture(scope="module")
def table() -> lookup.Table:
    lookup.load_table.cache_clear()
    return lookup.load_table()


def test_random_splines_match_scipy() -> None:
    rng = np.random.default_rng(7)
    for n in (4, 5, 9, 43):
        x = np.sort(rng.uniform(-1.0, 2.0, n))
        y = rng.normal(size=(n, 3))
        # the end pieces extrapolate, as scipy's do: half an end interval out (the table reads
        # the fold spline a fraction of its first interval below its first node)
        ends = np.diff(not_a_knot_knots(x)[3 : n + 1])[[0, -1]]
        at = np.linspace(x[0] - 0.5 * ends[0], x[-1] + 0.5 * ends[1], 2001)
        close(interpolating_spline(x, y)(at), make_interp_spline(x, y, k=3)(at))
        one = interpolating_spline(x, y[:, 0])
        reference = make_interp_spline(x, y[:, 0], k=3)
        close(np.array([one.scalar(float(v)) for v in at[::37]]), reference(at[::37]))
        z = rng.normal(size=(n, n + 2))
        yy = np.sort(rng.uniform(0.0, 1.0, n + 2))
        gx, gy = np.linspace(x[0] - 0.3, x[-1] + 0.3, 101), np.linspace(-0.2, 1.2, 57)  # held at the edges
        ref_grid = RectBivariateSpline(x, yy, z, kx=3, ky=3, s=0)(gx, gy)
        close(BSplineSurface.interpolate(x, yy, z).grid(gx, gy), ref_grid)


def test_pchip_matches_scipy_at_extrema_flats_and_ends() -> None:
    rng = np.random.default_rng(11)
    cases = [
        (np.array([0.0, 1.0]), np.array([1.0, 3.0])),  # two nodes: a line
        (np.arange(6.0), np.array([0.0, 1.0, 1.0, 0.5, 2.0, 2.0])),  # flat pieces, a minimum
        (np.array([0.0, 0.1, 1.0, 1.2]), np.array([0.0, 1.0, 1.1, -3.0])),  # an end slope capped at 3 m0
    ]
    for n in (3, 8, 40):
        x = np.sort(rng.uniform(0.0, 1.0, n))
        cases.append((x, np.cumsum(rng.uniform(0.0, 1.0, n))))  # monotone, as the limit curve
        cases.append((x, rng.normal(size=n)))
    for x, y in cases:
        at = np.linspace(x[0] - 0.1, x[-1] + 0.1, 3001)
        close(Pchip.through(x, y)(at), PchipInterpolator(x, y)(at))


def test_the_loaded_table_is_the_scipy_table(data: dict[str, np.ndarray], table: lookup.Table) -> None:
    """Each lookup the table resamples at load, against scipy's spline on the same grid."""
    axis = np.linspace(0.0, 1.0, lookup.FINE_POINTS)
    for grid, (x, y, f, g) in ((table.region_a, ("xa", "qa", "fa", "ga")), (table.region_b, ("xb", "wb", "fb", "gb"))):
        for k, z in enumerate((f, g)):
            reference = RectBivariateSpline(data[x], data[y], data[z], kx=3, ky=3)(axis, axis)
            close(grid.values[:, k].reshape(axis.size, axis.size), reference)
    kappa_axis = np.linspace(0.0, 1.0, lookup.KAPPA_POINTS)
    for grid, (x, y, z) in ((table.kappa_a, ("kxa", "kqa", "kappa_a")), (table.kappa_b, ("kxb", "ksb", "kappa_b"))):
        assert grid is not None
        for k in range(2):
            reference = RectBivariateSpline(data[x], data[y], data[z][..., k], kx=3, ky=3)(kappa_axis, kappa_axis)
            close(grid.values[:, k].reshape(kappa_axis.size, kappa_axis.size), reference)
    cap = float(data["phi2_cap"])
    curve = np.linspace(0.0, 1.0, lookup.CURVE_POINTS)
    close(table.wrinkle_b.values, make_interp_spline(data["xb"], data["wrinkle_b"], k=3)(curve))
    phi2 = np.linspace(0.0, cap, lookup.CURVE_POINTS)
    keep = np.concatenate([np.diff(data["curve_phi2"]) > 0.0, [True]])
    close(table.limit.values, PchipInterpolator(data["curve_phi2"][keep], data["curve_p"][keep])(phi2))
    kappa_lim = make_interp_spline(data["klim_phi2"], data["kappa_lim"], k=3)(phi2)
    assert table.kappa_lim is not None
    close(np.array([table.kappa_lim(float(f)) for f in phi2[::16]]), kappa_lim[::16])
    # Phi^2_c(P) in region B: a pchip next to the cap, the cubic beyond
    xb, fold = data["xb_fold"], data["fold_b_fine"]
    first = int(np.argmax(fold < cap))
    near = PchipInterpolator(xb[: first + 2], fold[: first + 2])(curve)
    far = make_interp_spline(xb[first:], fold[first:], k=3)(curve)
    close(table.fold_b.values, np.where(curve < xb[first + 1], near, far))


def test_the_fold_spline_is_scipy_s_up_to_the_fold(data: dict[str, np.ndarray], table: lookup.Table) -> None:
    """Phi^2_c / xA^2 is evaluated at every call: down to xA -> 0 (P -> P_lim(0)), extrapolated."""
    x = data["xa_fold"][1:]
    reference = make_interp_spline(x, data["fold_a_fine"][1:] / x**2, k=3)
    at = np.concatenate([np.geomspace(1e-9, x[0], 200), np.linspace(x[0], 1.0, 4001)])
    close(table.fold_a(at), reference(at))
    close(np.array([table.fold_a.scalar(float(v)) for v in at[::9]]), reference(at[::9]))
