"""Model "auto": the cheapest model whose error bound meets the tolerance, per call.

"Model only what a scene needs." Candidates in order of cost: paper < ritz-maxwell <
hencky < neo-hookean (table) < neo-hookean-full. The reference is the full neo-Hookean
solve; its table path is within fast.ERROR_BOUND of it everywhere in the valid domain and
costs microseconds, so every call first evaluates the table (which also supplies the
large-strain statuses and bounds), and a cheaper model's error bound for each input is

    |d0_model / d0_table - 1| + ERROR_BOUND   (triangle inequality on the full solve).

This is computed for the actual inputs rather than read from a stored error field: the
linear models also depend on a/t (bending) and on nu, which the (P, Phi^2) table does not
carry. For arrays one model is picked that meets the tolerance at every element. A
cheaper model is only eligible where the large-strain state is "ok" and the model's own
status is "ok": the linear models have no fold, so they are never the safety reference.
"""

from __future__ import annotations

import numpy as np

from dea_bench.model.fast import ERROR_BOUND, predict_neo_hookean_fast
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import OK, OUTSIDE_VALIDITY, Prediction

CHEAPER_MODELS = ("paper", "ritz-maxwell", "hencky")


def error_bounds(cheap: Prediction, reference: Prediction) -> np.ndarray:
    """Return each element's relative error bound of `cheap` against the full solve.

    Infinite where either prediction is not "ok" (no bound can be claimed there).
    """
    model_m = np.asarray(cheap.apex_deflection_m, dtype=np.float64)
    ref_m = np.asarray(reference.apex_deflection_m, dtype=np.float64)
    valid = (np.asarray(cheap.status) == OK) & (np.asarray(reference.status) == OK)
    with np.errstate(divide="ignore", invalid="ignore"):  # d0 = 0 at p = 0 handled below
        relative = np.where(
            ref_m > 0.0,
            np.abs(model_m / np.where(ref_m > 0.0, ref_m, 1.0) - 1.0),
            np.where(model_m == ref_m, 0.0, np.inf),
        )
    return np.where(valid, relative + ERROR_BOUND, np.inf)


def predict_auto(
    membrane: Membrane,
    pressure_pa: np.ndarray,
    voltage_v: np.ndarray,
    *,
    profile_points: int = 0,
    tolerance: float | None = None,
    water_column: bool = False,
) -> Prediction:
    """Pick and run the cheapest model meeting the relative `tolerance` on d0, SI units.

    Without a tolerance this is the table path. Prediction.model names the model picked
    and Prediction.reason says why; the snap-through voltage and limit pressure always
    come from the large-strain model. With `water_column` (the scene has one) the
    reference includes it, and the column is kept in the answer only where leaving it
    out would exceed the tolerance (`_predict_auto_water`).
    """
    from dea_bench.model.registry import model_function

    if water_column:
        return _predict_auto_water(membrane, pressure_pa, voltage_v, profile_points, tolerance)
    reference = predict_neo_hookean_fast(membrane, pressure_pa, voltage_v, profile_points=profile_points)
    if tolerance is None:
        return _replace(reference, "neo-hookean", "no tolerance given: the default large-strain model")
    tried: list[tuple[str, float]] = []  # (model, its error bound) of each model passed over
    for name in CHEAPER_MODELS:
        cheap = model_function(name)(membrane, pressure_pa, voltage_v, profile_points=profile_points)
        bound = float(np.max(error_bounds(cheap, reference)))
        if bound <= tolerance:
            reason = f"{name}: error bound {bound:.3%} <= {tolerance:.3%}" + _tried(tried)
            return _replace(cheap, name, reason, reference)
        tried.append((name, bound))
    if ERROR_BOUND <= tolerance:
        reason = f"neo-hookean: table error bound {ERROR_BOUND:.3%} <= {tolerance:.3%}" + _tried(tried)
        return _replace(reference, "neo-hookean", reason)
    from dea_bench.model.full import predict_neo_hookean

    full = predict_neo_hookean(membrane, pressure_pa, voltage_v, profile_points=profile_points)
    reason = f"neo-hookean-full: tolerance {tolerance:.3%} is below the table's bound {ERROR_BOUND:.3%}"
    return _replace(full, "neo-hookean-full", reason + _tried(tried))


def _predict_auto_water(
    membrane: Membrane, pressure_pa: np.ndarray, voltage_v: np.ndarray, profile_points: int, tolerance: float | None
) -> Prediction:
    """Auto with a water column in the scene: include it only if its effect exceeds the tolerance.

    The reference is the table path with the column. Candidates, cheapest first: the
    dry models (the linear ones and the dry table), whose bound against the reference
    is |d0/d0_ref - 1| + ERROR_BOUND (for the dry table that is the column's effect plus
    its bound), then the table with the column, then the full solve with it.
    """
    from dea_bench.model.registry import model_function

    reference = predict_neo_hookean_fast(
        membrane, pressure_pa, voltage_v, profile_points=profile_points, water_column=True
    )
    dry = predict_neo_hookean_fast(membrane, pressure_pa, voltage_v, profile_points=profile_points)
    effect = float(np.max(error_bounds(dry, reference))) - ERROR_BOUND
    if tolerance is None:
        reason = f"no tolerance given: the default large-strain model, with the water column (effect {effect:.3%})"
        return _replace(reference, "neo-hookean", reason)
    verdict = (
        f"water column effect {effect:.3%} <= {tolerance:.3%}: left out"
        if effect + ERROR_BOUND <= tolerance
        else f"water column effect {effect:.3%} > {tolerance:.3%}: included"
    )
    tried: list[tuple[str, float]] = []
    for name in (*CHEAPER_MODELS, "neo-hookean"):
        cheap = dry if name == "neo-hookean" else model_function(name)(membrane, pressure_pa, voltage_v)
        bound = float(np.max(error_bounds(cheap, reference)))
        if bound <= tolerance:
            reason = f"{name}: error bound {bound:.3%} <= {tolerance:.3%}; {verdict}" + _tried(tried)
            return _replace(cheap, name, reason, reference)
        tried.append((name, bound))
    # Where the table with the column is outside its validity (next to its limit pressure, a
    # large drop) its bound is not met: the full solve answers those loads.
    outside = int(np.count_nonzero(np.asarray(reference.status) == OUTSIDE_VALIDITY))
    if ERROR_BOUND <= tolerance and not outside:
        reason = f"neo-hookean with the water column: table bound {ERROR_BOUND:.3%}; {verdict}" + _tried(tried)
        return _replace(reference, "neo-hookean", reason)
    from dea_bench.model.full import predict_neo_hookean

    full = predict_neo_hookean(membrane, pressure_pa, voltage_v, profile_points=profile_points, water_column=True)
    if outside:
        why = f"the table with the column is outside its validity at {outside} of {np.size(reference.status)} points"
    else:
        why = f"tolerance {tolerance:.3%} below the table's bound"
    reason = f"neo-hookean-full with the water column: {why}; {verdict}"
    return _replace(full, "neo-hookean-full", reason + _tried(tried))


def _tried(tried: list[tuple[str, float]]) -> str:
    if not tried:
        return ""
    parts = ", ".join(
        f"{name} {bound:.3%}" if np.isfinite(bound) else f"{name} not valid here" for name, bound in tried
    )
    return f" (cheaper: {parts})"


def _replace(result: Prediction, name: str, reason: str, bounds: Prediction | None = None) -> Prediction:
    """Return `result` named `name` with `reason`; large-strain bounds from `bounds`."""
    from dataclasses import replace

    changes: dict = {"model": name, "reason": reason}
    if bounds is not None:
        changes["snap_through_voltage_v"] = bounds.snap_through_voltage_v
        changes["limit_pressure_pa"] = bounds.limit_pressure_pa
    return replace(result, **changes)
