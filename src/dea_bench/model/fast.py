"""The neo-Hookean balloon from the precomputed table: microseconds per prediction.

The table (data/neo_hookean_table.npz, built by `python -m dea_bench.model.table`, see
its docstring for the coordinates) holds the full solve's apex deflection and pole
stretch over the whole valid domain in (P, Phi^2), the fold curve Phi^2_c(P) (hence
V_c(p) and p_lim(V)) and the wrinkling boundary Phi^2_wr(P). Bicubic splines in
coordinates that remove the fold's square root make the map smooth; they are built at
load in numpy (model/spline.py), without scipy, whose import alone would cost more than
a `dea-bench predict`. The table is loaded, and its lookups answered, by model/lookup.py.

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

import math
from typing import Any

import numpy as np

from dea_bench.model.assemble import assemble, status_warnings
from dea_bench.model.groups import group_scales, groups, poisson_warning, water_group
from dea_bench.model.lookup import load_table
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
from dea_bench.model.validity import flag_bending, min_membrane_apex_m

ERROR_BOUND = 1e-3  # relative, on the apex deflection, over the valid domain
PROFILE_RTOL = 1e-7  # the ODE's relative tolerance for a shape: 1.5e-7 of the apex (1 nm; a pixel is ~25-50 um)
PROFILE_MISMATCH = 5e-4  # with the water column: |R*/pole - 1| accepted (the shape within 1e-4 of the apex)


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
    from dea_bench.model.water import BETA_MAX, limit_drop, limit_note, outside_note

    scale_p, scale_phi2 = group_scales(membrane)
    pressure, voltage = (a.ravel() for a in np.broadcast_arrays(np.asarray(pressure_pa, float), voltage_v))
    water = water_group(membrane)
    table = load_table()
    rows = _water_rows(table, pressure * scale_p, voltage * voltage * scale_phi2, water)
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


def _water_rows(table: Any, pressure: np.ndarray, phi2: np.ndarray, water: float) -> list[tuple[Any, ...]]:
    """Return `evaluate_water_scalar`'s answer for each (P, Phi^2), its fold searched once a pressure.

    The fold (V_c) depends on the pressure alone: a voltage sweep's 80 points are one
    bracketed root, not 80 (the same root each time, so the same numbers).
    """
    from dea_bench.model.water import evaluate_water_scalar, water_fold

    folds: dict[float, float] = {}
    rows = []
    for p, f in zip(pressure.tolist(), phi2.tolist()):
        if p not in folds:
            folds[p] = water_fold(table, p, water)
        apex, stretch, status, _, limit, beta = evaluate_water_scalar(table, p, f, water, with_fold=False)
        rows.append((apex, stretch, status, folds[p], limit, beta))
    return rows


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
