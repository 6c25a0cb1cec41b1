"""Model "neo-hookean-full": the full shooting solve of the neo-Hookean balloon, element by element.

The reference every other model is measured against. Each element is one bracketed
solve on the branch of model/neo_hookean.py, its status and bounds (the snap-through
fold V_c(p), the limit pressure p_lim(V), wrinkling) from the searches of
model/stability.py, and the answer is assembled like the table path's (assemble.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import dea_bench.model.budget as budget
import dea_bench.model.progress as progress
import dea_bench.model.stability as stability
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.core.errors import ModelInputError
from dea_bench.model.assemble import assemble
from dea_bench.model.groups import group_scales, groups, shear_modulus_pa, water_group
from dea_bench.model.membrane import Membrane
from dea_bench.model.neo_hookean import RTOL, pole_tension, profile
from dea_bench.model.result import NOT_CONVERGED, OK, OUTSIDE_VALIDITY, Prediction
from dea_bench.model.validity import min_membrane_apex_m

# The largest water column group G = rho g a^2/(mu H) the full solve with the column is measured
# over (docs/model-large.md: G = 0.047-0.94 solve in 0.3-25 s; G = 7.5 failed after ~1 min).
WATER_GROUP_MAX = 1.0


def predict_neo_hookean(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
    water_column: bool = False,
    prestretch: float = 1.0,
) -> Prediction:
    """Predict by the full shooting solve at every element (slow: ~0.1-1 s each), SI units.

    Returns the apex deflection, pole stretch and thickness strain, the true field at
    the pole, the snap-through voltage V_c(p) and limit pressure p_lim(V), and in
    `extra` the membrane tensions (N/m) at the pole and the hoop tension at the clamp.
    `tolerance` is unused: this is the reference every other model is measured against.
    With `water_column` (model/water.py) the pressure is the clamp plane's: each state
    costs ~1-3 s, and V_c a search of its own per pressure (~20 s, cached). `prestretch`
    lambda_p (1 <= lambda_p < 2): the clamp's equibiaxial pre-stretch, radius and
    thickness being the stress-free membrane's; V_c is then not computed (NaN, said).
    """
    if not (isinstance(prestretch, (int, float)) and 1.0 <= prestretch < 2.0):
        raise ModelInputError(f"prestretch must be a stretch in [1, 2), got {prestretch!r}")
    prestretch = float(prestretch)
    water = water_group(membrane) if water_column else 0.0

    pressure = np.asarray(pressure_pa, dtype=np.float64)
    voltage = np.asarray(voltage_v, dtype=np.float64)
    pressure, voltage = np.broadcast_arrays(pressure, voltage)
    group_p, group_phi2 = groups(membrane, pressure, voltage)
    scale_p, scale_phi2 = group_scales(membrane)
    mu_h = shear_modulus_pa(membrane) * membrane.thickness_m
    shape = pressure.shape
    n = pressure.size
    apex, l0, status = np.full(n, math.nan), np.full(n, math.nan), np.full(n, OK, dtype="<U24")
    v_c, p_lim = np.full(n, math.nan), np.full(n, math.nan)
    pole_n, hoop_n = np.full(n, math.nan), np.full(n, math.nan)
    last_state = None
    notes: dict[str, str] = {}  # status -> what the first such element said
    # With the column a taut dome needs a positive pressure at its apex, p - rho g d0 > 0: its
    # apex is below p / (rho g) = a P/G. Where that is below the membrane models' bending bound
    # (validity.py) no state of this model is valid, and the solve (a wrinkling search through
    # nearly slack states, ~1 min before it failed) is not run.
    # A column far larger than those measured (G > WATER_GROUP_MAX) is refused the same way:
    # there the pole-pressure searches leave the physical branch and fail after about a minute.
    shallow_m = min_membrane_apex_m(membrane.thickness_m) / membrane.radius_m  # the bound, / a
    for i, (p, f) in enumerate(zip(group_p.ravel(), group_phi2.ravel())):
        if water > WATER_GROUP_MAX or (water and 0.0 < p < water * shallow_m):  # (p = 0 too: its V_c, p_lim)
            status[i] = OUTSIDE_VALIDITY
            note = _shallow_note(float(p) / scale_p, membrane) if water <= WATER_GROUP_MAX else _large_note(water)
            notes.setdefault(OUTSIDE_VALIDITY, note)
            progress.element_done(i + 1, n)
            continue
        try:
            eq = stability.equilibrium(float(p), float(f), dense=profile_points > 0, water=water, prestretch=prestretch)
        except (ValueError, ArithmeticError, RuntimeError) as exc:  # a root finder or a log outside its domain
            # A status, never an exception: the element is "not converged", the note says why.
            status[i] = NOT_CONVERGED
            notes.setdefault(NOT_CONVERGED, f"the full solve failed at this state: {type(exc).__name__}: {exc}")
            continue
        status[i] = eq.status
        if eq.note:
            notes.setdefault(eq.status, eq.note)
        if eq.limit is not None:
            p_lim[i] = eq.limit.pressure / scale_p
        elif eq.status != NOT_CONVERGED:
            p_lim[i] = 0.0  # no taut state at any pressure at this voltage
        fold = eq.fold
        if water and prestretch == 1.0 and eq.status != NOT_CONVERGED:
            try:
                fold = _water_fold(float(p), water, notes)
            except (ValueError, ArithmeticError, RuntimeError) as exc:
                fold = None
                notes.setdefault("fold", f"no V_c with the column: {type(exc).__name__}: {exc}")
        if fold is not None:
            v_c[i] = math.sqrt(fold.phi2 / scale_phi2)
        elif p == 0.0 and prestretch == 1.0:
            v_c[i] = math.sqrt(stability.MAX_PHI2 / scale_phi2)
        if eq.state is not None:
            s = eq.state
            apex[i], l0[i] = s.apex * membrane.radius_m, s.l0
            pole_n[i] = mu_h * s.pole_tension / s.l0
            hoop_n[i] = mu_h * s.hoop_clamp / s.clamp_stretch
            last_state = s
        elif p == 0.0:  # flat: unloaded, or wrinkled by a voltage (the boundary state is flat)
            apex[i], l0[i], pole_n[i], hoop_n[i] = 0.0, prestretch, 0.0, 0.0
            if prestretch != 1.0:  # the pre-stretched flat membrane keeps its tension
                pole_n[i] = hoop_n[i] = mu_h * pole_tension(prestretch, float(f)) / prestretch
        progress.element_done(i + 1, n)  # a caller that shows progress (the pre-flight) hears of each element
    radius_m = deflection_m = None
    if profile_points and last_state is not None:
        prof = profile(last_state, profile_points)
        radius_m, deflection_m = prof.radius * membrane.radius_m, prof.deflection * membrane.radius_m
    elif profile_points and l0[0] == 1.0:
        radius_m = np.linspace(0.0, membrane.radius_m, profile_points)
        deflection_m = np.zeros(profile_points)
    extra = {
        "pole_tension_n_per_m": pole_n.reshape(shape),
        "hoop_tension_clamp_n_per_m": hoop_n.reshape(shape),
    }
    return assemble(
        "neo-hookean-full",
        membrane,
        voltage,
        apex.reshape(shape),
        l0.reshape(shape),
        status.reshape(shape),
        v_c.reshape(shape),
        p_lim.reshape(shape),
        radius_m=radius_m,
        deflection_m=deflection_m,
        extra=extra,
        notes=notes,
        pressure_pa=pressure,
        general=["snap-through voltage not computed with a pre-stretch"] if prestretch != 1.0 else [],
    )


def _water_fold(pressure: float, water: float, notes: dict[str, str]) -> Any:
    """Return the fold state at P with the water column, None (and a note) if unsolved."""
    if pressure <= 0.0:
        return None
    try:
        with budget.limit(budget.DEFAULT_EVALUATIONS * stability.WATER_BUDGET_FACTOR):
            return stability.fold_point(pressure, RTOL, water)
    except budget.BudgetExceeded as exc:
        notes.setdefault("v_c", f"snap-through voltage with the water column not converged: {exc}")
        return None


def _shallow_note(pressure_pa: float, membrane: Membrane) -> str:
    """Return why a load with the column is outside the membrane model: the head holds too little water."""
    head_m = pressure_pa / (WATER_DENSITY_KG_M3 * STANDARD_GRAVITY_M_S2)
    bound_m = min_membrane_apex_m(membrane.thickness_m)
    return (
        f"with the water column the head p = {pressure_pa:.4g} Pa holds a dome at most p/(rho g) = "
        f"{head_m * 1e3:.3g} mm high (the pressure at its apex must stay positive), below the membrane "
        f"models' bending bound {bound_m * 1e3:.3g} mm ({bound_m / membrane.thickness_m:.2f} t): "
        "no membrane state is valid here, none solved"
    )


def _large_note(water: float) -> str:
    """Return why a column this large is outside the full solve with the column."""
    return (
        f"the water column group G = rho g a^2/(mu H) = {water:.3g} is beyond the range the full solve "
        f"with the column is measured over (G <= {WATER_GROUP_MAX:g}): not solved"
    )
