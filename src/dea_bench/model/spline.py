"""Cubic interpolating B-splines and pchip in numpy: the neo-Hookean table's curves without scipy.

The table (fast.py) is loaded by every `dea-bench predict`; scipy.interpolate alone
costs more to import than the whole answer. The splines the table needs are small
(at most 43 nodes), so they are built here from their definitions:

- the cubic interpolating spline with not-a-knot ends (what `make_interp_spline(x, y, k=3)`
  and, on a grid, `RectBivariateSpline(x, y, z, kx=3, ky=3, s=0)` give): knots
  x0 x0 x0 x0, x2 ... x(n-3), x(n-1) x4 times, and coefficients from the collocation
  system B c = y (dense: n <= 43), one axis after the other for a surface;
- pchip, the monotone piecewise cubic Hermite interpolant (Fritsch-Carlson slopes by
  the weighted harmonic mean, Moler's one-sided ends), as `PchipInterpolator`.

The curves extrapolate with their end pieces; the surface is held at its edges.
tests/model/test_model_spline.py checks them against scipy over the table's whole domain.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

DEGREE = 3


def not_a_knot_knots(x: np.ndarray) -> np.ndarray:
    """Return the knots of the cubic not-a-knot interpolant through abscissae x (n >= 4)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < DEGREE + 1 or not np.all(np.diff(x) > 0.0):
        raise ValueError(f"need at least {DEGREE + 1} increasing abscissae, got {x!r}")
    return np.concatenate([np.full(DEGREE + 1, x[0]), x[2:-2], np.full(DEGREE + 1, x[-1])])


def basis(knots: np.ndarray, x: np.ndarray, degree: int = DEGREE) -> tuple[np.ndarray, np.ndarray]:
    """Return (interval, values): for each x, the index l of its knot interval and the
    degree + 1 B-splines B_(l-degree) .. B_l that do not vanish there.

    Cox-de Boor's recursion; outside the knots the end intervals are used (extrapolation).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = knots.size - degree - 1  # number of coefficients
    interval = np.clip(np.searchsorted(knots, x, side="right") - 1, degree, n - 1)
    h = np.zeros((x.size, degree + 1))
    h[:, 0] = 1.0
    for j in range(1, degree + 1):
        previous = h[:, :j].copy()
        h[:, 0] = 0.0
        for m in range(1, j + 1):
            right = knots[interval + m]
            left = knots[interval + m - j]
            w = previous[:, m - 1] / (right - left)  # right > left: interior knots are distinct
            h[:, m - 1] += w * (right - x)
            h[:, m] = w * (x - left)
    return interval, h


def _spline_sum(knots: np.ndarray, coefficients: np.ndarray, x: np.ndarray, degree: int) -> np.ndarray:
    """Return sum_j c_j B_j(x) of the given degree (coefficients (n,) or (n, m))."""
    interval, values = basis(knots, x, degree)
    c = coefficients[interval[:, None] - degree + np.arange(degree + 1)]  # (N, degree + 1[, m])
    if c.ndim == 3:
        return np.einsum("na,nam->nm", values, c)
    return np.sum(values * c, axis=1)


def basis_matrix(knots: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return the dense matrix B[i, j] = B_j(x_i) (shape (len(x), number of coefficients))."""
    interval, values = basis(knots, x)
    out = np.zeros((interval.size, knots.size - DEGREE - 1))
    rows = np.arange(interval.size)[:, None]
    out[rows, interval[:, None] - DEGREE + np.arange(DEGREE + 1)] = values
    return out


@dataclass(frozen=True, eq=False)
class BSpline:
    """A cubic spline sum_j c_j B_j(x); `coefficients` (n,) or (n, m) for m curves at once.

    Evaluated through its pieces: on each knot interval the cubic in s = x - x_i is
    fitted once to the B-spline form at four points, so a call costs one search and one
    Horner step (the curve is evaluated on every prediction, the B-spline sum would be
    several times slower).
    """

    knots: np.ndarray
    coefficients: np.ndarray
    breaks: np.ndarray = field(init=False, repr=False)  # the distinct knots, x_0 .. x_(n-1)
    pieces: np.ndarray = field(init=False, repr=False)  # (4, intervals[, m]): c0 s^3 + c1 s^2 + c2 s + c3
    # plain floats for `scalar` (1-D coefficients only): numpy element access is slower
    _interior: np.ndarray = field(init=False, repr=False)
    _breaks: list[float] = field(init=False, repr=False)
    _pieces: list[tuple[float, float, float, float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # the Taylor coefficients at each interval's left end, from the derivative splines
        # (degree k - 1, coefficients k (c_(i+1) - c_i) / (t_(i+k+1) - t_(i+1)), knots t[1:-1])
        n = self.knots.size - DEGREE - 1
        breaks = self.knots[DEGREE : n + 1]
        knots, coefficients = self.knots, np.asarray(self.coefficients, dtype=np.float64)
        taylor = []
        for order in range(DEGREE + 1):
            degree = DEGREE - order
            taylor.append(_spline_sum(knots, coefficients, breaks[:-1], degree) / math.factorial(order))
            if degree:
                span = knots[degree + 1 : degree + 1 + coefficients.shape[0] - 1] - knots[1 : coefficients.shape[0]]
                span = span.reshape(span.shape + (1,) * (coefficients.ndim - 1))
                coefficients = degree * np.diff(coefficients, axis=0) / span
                knots = knots[1:-1]
        pieces = np.stack(taylor[::-1])  # c0 s^3 + c1 s^2 + c2 s + c3
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "pieces", pieces)
        object.__setattr__(self, "_interior", breaks[1:-1].copy())
        object.__setattr__(self, "_breaks", [float(v) for v in breaks])
        if pieces.ndim == 2:
            object.__setattr__(self, "_pieces", [tuple(float(v) for v in col) for col in pieces.T])

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        """Return the spline at x (any shape; trailing axis m for vector coefficients)."""
        x = np.asarray(x, dtype=np.float64)
        # the interval, end pieces extended outside: a search among the interior breaks
        i = np.searchsorted(self._interior, x, side="right")
        s = x - self.breaks.take(i)
        c0, c1, c2, c3 = (piece.take(i, axis=0) for piece in self.pieces)
        if c0.ndim > s.ndim:  # vector coefficients: s broadcasts over the trailing axis
            s = s[..., None]
        return ((c0 * s + c1) * s + c2) * s + c3

    def scalar(self, x: float) -> float:
        """Return the (1-D) spline at one point in plain floats: the hot path of a prediction."""
        if self.pieces.ndim != 2:
            raise ValueError("scalar() evaluates a single curve")
        b = self._breaks
        i = min(max(bisect.bisect_right(b, x) - 1, 0), len(b) - 2)
        s = x - b[i]
        c0, c1, c2, c3 = self._pieces[i]
        return ((c0 * s + c1) * s + c2) * s + c3


def interpolating_spline(x: np.ndarray, y: np.ndarray) -> BSpline:
    """Return the cubic not-a-knot spline through (x, y); y (n,) or (n, m)."""
    knots = not_a_knot_knots(x)
    return BSpline(knots, np.linalg.solve(basis_matrix(knots, x), np.asarray(y, dtype=np.float64)))


@dataclass(frozen=True, eq=False)
class BSplineSurface:
    """A bicubic tensor-product spline sum_ij C_ij B_i(x) B_j(y) (interpolating on its grid)."""

    knots_x: np.ndarray
    knots_y: np.ndarray
    coefficients: np.ndarray  # (nx, ny)

    @classmethod
    def interpolate(cls, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> BSplineSurface:
        """Return the surface through z[i, j] at (x[i], y[j]), not-a-knot along both axes."""
        knots_x, knots_y = not_a_knot_knots(x), not_a_knot_knots(y)
        along_x = np.linalg.solve(basis_matrix(knots_x, x), np.asarray(z, dtype=np.float64))
        coefficients = np.linalg.solve(basis_matrix(knots_y, y), along_x.T).T
        return cls(knots_x, knots_y, coefficients)

    def grid(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Return the surface on the grid x (outer) by y (inner), shape (len(x), len(y)).

        Outside its nodes the surface is held at its edge (as FITPACK's bispev, which
        `RectBivariateSpline` calls, does), not extrapolated: the water table's region B
        starts at xB = 0.03 and is read down to 0 (model/water_table.py).
        """
        ix, bx = basis(self.knots_x, np.clip(x, self.knots_x[0], self.knots_x[-1]))
        iy, by = basis(self.knots_y, np.clip(y, self.knots_y[0], self.knots_y[-1]))
        # four nonzero B-splines per point and axis: summed directly rather than through
        # dense matrix products, which a threaded BLAS makes slow on a busy machine
        c = self.coefficients
        along_y = sum(by[:, b] * c[:, iy - DEGREE + b] for b in range(DEGREE + 1))  # (nx, len(y))
        return np.asarray(sum(bx[:, a, None] * along_y[ix - DEGREE + a, :] for a in range(DEGREE + 1)))


@dataclass(frozen=True, eq=False)
class Pchip:
    """The monotone piecewise cubic Hermite interpolant through (x, y), as power-basis pieces."""

    x: np.ndarray
    pieces: np.ndarray  # (4, n - 1): c0 s^3 + c1 s^2 + c2 s + c3 with s = x - x_i

    @classmethod
    def through(cls, x: np.ndarray, y: np.ndarray) -> Pchip:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        if x.ndim != 1 or x.size < 2 or y.shape != x.shape or not np.all(np.diff(x) > 0.0):
            raise ValueError("pchip needs at least 2 increasing abscissae and one value each")
        d = _pchip_slopes(x, y)
        dx = np.diff(x)
        slope = np.diff(y) / dx
        t = (d[:-1] + d[1:] - 2 * slope) / dx
        return cls(x, np.stack((t / dx, (slope - d[:-1]) / dx - t, d[:-1], y[:-1])))

    def __call__(self, at: np.ndarray | float) -> np.ndarray:
        at = np.asarray(at, dtype=np.float64)
        i = np.clip(np.searchsorted(self.x, at, side="right") - 1, 0, self.x.size - 2)
        s = at - self.x[i]
        c = self.pieces[:, i]
        return ((c[0] * s + c[1]) * s + c[2]) * s + c[3]


def _pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return pchip's slopes at the nodes (zero at a local extremum, shape-preserving ends)."""
    h = np.diff(x)
    m = np.diff(y) / h
    if x.size == 2:
        return np.array([m[0], m[0]])
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    flat = (np.sign(m[1:]) != np.sign(m[:-1])) | (m[1:] == 0.0) | (m[:-1] == 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):  # the flat nodes are masked below
        mean = (w1 / m[:-1] + w2 / m[1:]) / (w1 + w2)
        inner = np.where(flat, 0.0, 1.0 / mean)
    return np.concatenate([[_pchip_end(h[0], h[1], m[0], m[1])], inner, [_pchip_end(h[-1], h[-2], m[-1], m[-2])]])


def _pchip_end(h0: float, h1: float, m0: float, m1: float) -> float:
    """Return the end slope: the one-sided three-point estimate, kept shape-preserving."""
    d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > 3.0 * abs(m0):
        return float(3.0 * m0)
    return float(d)
