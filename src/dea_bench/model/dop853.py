"""Dormand-Prince 8(5,3) in Python floats for the branch ODE: scipy's DOP853, step for step.

A branch integration is a 4-state (6 with the quadratures) non-stiff system integrated
to rtol 1e-10 in a few hundred right-hand-side evaluations, thousands of times in a
search. Through `solve_ivp` most of its cost is numpy's per-call overhead on 4-element
arrays (each stage's dot product, each wrapped evaluation) and numpy-scalar arithmetic
inside the right-hand side. This module runs the same method in lists of floats: the
coefficients are read off scipy's `DOP853` class, and the initial step, the step-size
control, the event detection and the event's root on the step's dense output follow
scipy's code (scipy/integrate/_ivp/rk.py, common.py, ivp.py), so it makes the same
evaluations in the same order (the solve budget's counts do not change) and lands on
the same state to rounding (tests/model/test_dop853.py compares the two).

It does only what the branch needs: forward in t, terminal events with a direction, no
maximum step, and the state at the end; a dense solution over the whole range (for a
profile) stays with `solve_ivp`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from scipy.integrate import DOP853

from dea_bench.model.ode_events import TerminalEvent

Rhs = Callable[[float, list[float]], list[float]]

EPS = 2.220446049250313e-16  # machine epsilon of a double (scipy's event root tolerance is 4 EPS)
SAFETY = 0.9  # scipy's step-size controller: factor on the optimal step ...
MIN_FACTOR = 0.2  # ... never shrinking it below a fifth on a rejection ...
MAX_FACTOR = 10.0  # ... nor growing it more than tenfold on an acceptance
ERROR_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)


Row = tuple[tuple[int, float], ...]


def _row(row: Sequence[float]) -> Row:
    """A tableau row's nonzero coefficients as (stage, coefficient): a fifth of DOP853's are zero."""
    return tuple((j, float(a)) for j, a in enumerate(row) if a != 0.0)


_A = tuple(_row(row) for row in DOP853.A)  # stage s from stages 0..s-1 (row 0 is empty)
_C = tuple(float(c) for c in DOP853.C)
_B = _row(DOP853.B)  # the 8th-order solution from stages 0-11
_E3 = _row(DOP853.E3)  # the 3rd- and 5th-order error estimates from stages 0-12
_E5 = _row(DOP853.E5)
_A_EXTRA = tuple(_row(row) for row in DOP853.A_EXTRA)  # the dense output's stages 13-15
_C_EXTRA = tuple(float(c) for c in DOP853.C_EXTRA)
_D = tuple(_row(row) for row in DOP853.D)  # the interpolant's last four coefficients


@dataclass(frozen=True)
class Outcome:
    """How an integration ended: `status` 1 when event number `event` stopped it at `t`, 0
    when it reached the end of the range without one, -1 when the step fell below the
    rounding of t (scipy's "required step size is less than spacing between numbers")."""

    status: int
    event: int
    t: float
    y: list[float]


def _combine(stages: Sequence[Sequence[float]], row: Row) -> list[float]:
    """Return sum_j a_j K_j over a row's stages, per state (scipy's np.dot(K[:s].T, a[:s])).

    The branch's four states get one pass over the row with four accumulators: in CPython
    that is 3-4x faster than a sum per state, and the sums are most of a step's own cost.
    """
    if len(stages[0]) == 4:
        s0 = s1 = s2 = s3 = 0.0
        for j, a in row:
            k = stages[j]
            s0 += a * k[0]
            s1 += a * k[1]
            s2 += a * k[2]
            s3 += a * k[3]
        return [s0, s1, s2, s3]
    return [sum(a * stages[j][i] for j, a in row) for i in range(len(stages[0]))]


def _rms(values: Sequence[float]) -> float:
    return math.sqrt(sum(v * v for v in values)) / math.sqrt(len(values))


def _initial_step(
    fun: Rhs, t0: float, y0: list[float], f0: list[float], t_bound: float, rtol: float, atol: Sequence[float]
) -> float:
    """Return the first step's size (scipy's `select_initial_step`, Hairer, Norsett and Wanner II.4)."""
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    scale = [a + abs(v) * rtol for a, v in zip(atol, y0, strict=True)]
    d0 = _rms([v / s for v, s in zip(y0, scale, strict=True)])
    d1 = _rms([v / s for v, s in zip(f0, scale, strict=True)])
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = fun(t0 + h0, [v + h0 * d for v, d in zip(y0, f0, strict=True)])
    d2 = _rms([(b - a) / s for a, b, s in zip(f0, f1, scale, strict=True)]) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval)


@dataclass
class _Step:
    """One accepted step: from (t, y, f) to (t_new, y_new, f_new) with its 13 stages."""

    t: float
    y: list[float]
    t_new: float
    y_new: list[float]
    f_new: list[float]
    h: float
    stages: list[list[float]]


def _error_norm(stages: list[list[float]], h_abs: float, scale: list[float]) -> float:
    """DOP853's error norm: the 5th-order estimate damped by the 3rd (scipy's `_estimate_error_norm`)."""
    err5 = [e / s for e, s in zip(_combine(stages, _E5), scale, strict=True)]
    err3 = [e / s for e, s in zip(_combine(stages, _E3), scale, strict=True)]
    norm5 = math.sqrt(sum(e * e for e in err5))
    norm3 = math.sqrt(sum(e * e for e in err3))
    err5_2, err3_2 = norm5 * norm5, norm3 * norm3  # products, not ** 2, which raises on overflow
    if err5_2 == 0.0 and err3_2 == 0.0:
        return 0.0
    return h_abs * err5_2 / math.sqrt((err5_2 + 0.01 * err3_2) * len(scale))


def _step(
    fun: Rhs, t: float, y: list[float], f: list[float], h_abs: float, t_bound: float, rtol: float, atol: Sequence[float]
) -> tuple[_Step, float] | None:
    """Take one accepted step from t (or None below the rounding); return it and the next h."""
    min_step = 10.0 * abs(math.nextafter(t, math.inf) - t)
    h_abs = max(h_abs, min_step)
    rejected = False
    while True:
        if h_abs < min_step:
            return None
        t_new = min(t + h_abs, t_bound)
        h = t_new - t
        h_abs = abs(h)
        stages = [f]
        for row, c in zip(_A[1:], _C[1:], strict=True):
            dy = _combine(stages, row)
            stages.append(fun(t + c * h, [v + d * h for v, d in zip(y, dy, strict=True)]))
        y_new = [v + h * d for v, d in zip(y, _combine(stages, _B), strict=True)]
        f_new = fun(t + h, y_new)
        stages.append(f_new)
        scale = [a + max(abs(u), abs(v)) * rtol for a, u, v in zip(atol, y, y_new, strict=True)]
        error_norm = _error_norm(stages, h_abs, scale)
        if error_norm < 1.0:
            factor = MAX_FACTOR if error_norm == 0.0 else min(MAX_FACTOR, SAFETY * error_norm**ERROR_EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            return _Step(t, y, t_new, y_new, f_new, h, stages), h_abs * factor
        # max() keeps MIN_FACTOR when the norm is nan (a trial that left the reals), as scipy's does
        h_abs *= max(MIN_FACTOR, SAFETY * error_norm**ERROR_EXPONENT)
        rejected = True


def _dense(fun: Rhs, step: _Step) -> Callable[[float], list[float]]:
    """Return the step's 7th-degree interpolant (three more stages; scipy's `Dop853DenseOutput`)."""
    h, stages = step.h, list(step.stages)
    for row, c in zip(_A_EXTRA, _C_EXTRA, strict=True):
        dy = _combine(stages, row)
        stages.append(fun(step.t + c * h, [v + d * h for v, d in zip(step.y, dy, strict=True)]))
    delta = [b - a for a, b in zip(step.y, step.y_new, strict=True)]
    f_old = stages[0]
    coefficients = [
        delta,
        [h * k - d for k, d in zip(f_old, delta, strict=True)],
        [2.0 * d - h * (k1 + k0) for d, k1, k0 in zip(delta, step.f_new, f_old, strict=True)],
    ]
    coefficients += [[h * v for v in _combine(stages, row)] for row in _D]
    reversed_coefficients = coefficients[::-1]

    def at(t: float) -> list[float]:
        x = (t - step.t) / h
        value = [0.0] * len(step.y)
        for i, coefficient in enumerate(reversed_coefficients):
            weight = x if i % 2 == 0 else 1.0 - x
            value = [(v + c) * weight for v, c in zip(value, coefficient, strict=True)]
        return [v + y0 for v, y0 in zip(value, step.y, strict=True)]

    return at


def _crossed(before: float, after: float, direction: float) -> bool:
    """Whether an event's value crossed zero in its direction over a step (scipy's `find_active_events`)."""
    up = before <= 0.0 <= after
    down = before >= 0.0 >= after
    return (up and direction > 0) or (down and direction < 0) or ((up or down) and direction == 0)


def _root(event: TerminalEvent, dense: Callable[[float], list[float]], step: _Step) -> float:
    """Return where `event` crosses zero within the step, on its interpolant (scipy's
    `solve_event_equation`: Brent's method to 4 EPS)."""
    from scipy.optimize import brentq  # as solve_ivp does: only a step with a crossing needs it

    root: float = brentq(lambda t: event(t, dense(t)), step.t, step.t_new, xtol=4 * EPS, rtol=4 * EPS)
    return root


def integrate(
    fun: Rhs,
    t0: float,
    y0: Sequence[float],
    t_bound: float,
    *,
    rtol: float,
    atol: Sequence[float],
    events: Sequence[TerminalEvent],
) -> Outcome:
    """Integrate y' = fun(t, y) from t0 towards t_bound > t0 until the first terminal event.

    Exceptions raised by `fun` (a diverging trial, a spent budget) pass through. Where
    several events cross in one step, the earliest root stops it, as in `solve_ivp`.
    """
    t, y = t0, [float(v) for v in y0]
    f = fun(t, y)
    h_abs = _initial_step(fun, t, y, f, t_bound, rtol, atol)
    values = [event(t, y) for event in events]
    while True:
        taken = _step(fun, t, y, f, h_abs, t_bound, rtol, atol)
        if taken is None:
            return Outcome(-1, -1, t, y)
        step, h_abs = taken
        new_values = [event(step.t_new, step.y_new) for event in events]
        active = [k for k, event in enumerate(events) if _crossed(values[k], new_values[k], event.direction)]
        if active:
            dense = _dense(fun, step)
            root, first = min((_root(events[k], dense, step), k) for k in active)
            return Outcome(1, first, root, dense(root))
        if step.t_new >= t_bound:
            return Outcome(0, -1, step.t_new, step.y_new)
        t, y, f, values = step.t_new, step.y_new, step.f_new, new_values
