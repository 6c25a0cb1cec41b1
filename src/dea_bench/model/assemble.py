"""Build the neo-Hookean Prediction from per-element results: shared by the table and the full solve.

Both paths (fast.py, full.py) reach the same answer in the groups of model/groups.py;
this module turns it into SI fields, statuses and their warnings in one way, so the
two paths cannot drift apart in what they say.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dea_bench.model.groups import poisson_warning
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import (
    BEYOND_LIMIT_PRESSURE,
    BEYOND_SNAP_THROUGH,
    NOT_CONVERGED,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
    WRINKLED_WARNING,
    Prediction,
    counted,
    pole_fields,
)
from dea_bench.model.validity import flag_bending


def assemble(
    name: str,
    membrane: Membrane,
    voltage_v: np.ndarray,
    apex_m: np.ndarray,
    pole_stretch: np.ndarray,
    status: np.ndarray,
    snap_through_voltage_v: np.ndarray,
    limit_pressure_pa: np.ndarray,
    *,
    radius_m: Any = None,
    deflection_m: Any = None,
    extra: dict[str, Any] | None = None,
    reason: str = "",
    notes: dict[str, str] | None = None,
    pressure_pa: Any = None,
    general: list[str] | None = None,
) -> Prediction:
    """Build a neo-Hookean Prediction (shared with the fast path); NaN where not ok.

    `notes`: per status, what the first such element said (the not-converged reach, an
    outside-validity reason; "v_c": a snap-through voltage left unsolved); `general`:
    warnings for the whole call. With `pressure_pa`
    (Pa, the inputs), taut states whose apex is too small for a membrane model are
    flagged "bending_dominated" (model/validity.py).
    """
    bending: list[str] = []
    if pressure_pa is not None:
        status, bending = flag_bending(status, apex_m, pressure_pa, voltage_v, membrane.thickness_m, 0.5)
    not_ok = status != OK
    warnings: list[str] = []
    if not_ok.any():
        warnings = status_warnings(status, snap_through_voltage_v, limit_pressure_pa, notes)
        # a state beyond a limit (or unsolved) has no deflection; a wrinkled one keeps the
        # state on the wrinkling boundary at its pressure
        gone = (status == BEYOND_SNAP_THROUGH) | (status == BEYOND_LIMIT_PRESSURE) | (status == NOT_CONVERGED)
        apex_m = np.where(gone, math.nan, apex_m)
        pole_stretch = np.where(gone, math.nan, pole_stretch)
    warnings += bending
    warnings += [text for key, text in (notes or {}).items() if key == "v_c"] + list(general or [])
    incompressible = poisson_warning(membrane)
    if incompressible:
        warnings.append(incompressible)
    return Prediction(
        model=name,
        apex_deflection_m=apex_m,
        **pole_fields(voltage_v, membrane.thickness_m, pole_stretch * pole_stretch),
        status=status,
        pole_stretch=pole_stretch,
        snap_through_voltage_v=snap_through_voltage_v,
        limit_pressure_pa=limit_pressure_pa,
        radius_m=radius_m,
        deflection_m=deflection_m,
        warnings=tuple(warnings),
        reason=reason,
        extra=dict(extra or {}),
    )


def status_warnings(
    status: np.ndarray, v_c: np.ndarray, p_lim: np.ndarray, notes: dict[str, str] | None = None
) -> list[str]:
    """One warning per kind of invalid state, with the nearest valid bound."""
    out = []
    total = status.size
    notes = notes or {}
    for kind, text in (
        (BEYOND_SNAP_THROUGH, "voltage at or beyond the snap-through fold V_c(p) = {v}: no equilibrium"),
        (BEYOND_LIMIT_PRESSURE, "pressure at or beyond the limit pressure p_lim(V) = {p}: no equilibrium"),
        (WRINKLED, WRINKLED_WARNING),
        (NOT_CONVERGED, notes.get(NOT_CONVERGED, "not converged")),
        (OUTSIDE_VALIDITY, notes.get(OUTSIDE_VALIDITY, "outside the model's validity")),
    ):
        mask = status == kind
        count = int(np.count_nonzero(mask))
        if not count:
            continue
        first = np.flatnonzero(mask.ravel())[0]
        message = text.format(v=f"{float(np.ravel(v_c)[first]):.6g} V", p=f"{float(np.ravel(p_lim)[first]):.6g} Pa")
        out.append(counted(message, count, total))
    return out
