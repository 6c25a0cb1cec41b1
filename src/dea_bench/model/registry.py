"""`predict`: validate once, dispatch to a model by name, return scalars for scalars.

Model function contract (every module in the dispatch table):

    fn(membrane, pressure_pa, voltage_v, *, profile_points=0, tolerance=None) -> Prediction

`pressure_pa` (Pa) and `voltage_v` (V) arrive validated (finite, >= 0) as 1-D float64
arrays of equal length n, n = 1 for scalar input. The function returns a Prediction
whose per-element fields (apex_deflection_m, pole_thickness_strain, fields, status,
pole_stretch, snap_through_voltage_v, limit_pressure_pa, and `extra` values that are
arrays of n elements) hold n values in input order; status is an array of str (for
n = 1 a model may return Python floats and a str instead: its microsecond path). The
registry reshapes them to the broadcast input shape, or to Python float/str for scalar
input. `radius_m` and `deflection_m` (the profile, only when profile_points > 0, which
the registry allows only for scalar input) are passed through untouched.

Modules are imported only when their model is first used, so asking for "paper" never
loads scipy or a table.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.model.inputs import check_membrane, check_profile_points, check_tolerance, validate_loads
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import Prediction

_MODELS: dict[str, str] = {
    "paper": "dea_bench.model.ritz:predict_paper",
    "ritz-maxwell": "dea_bench.model.ritz:predict_ritz_maxwell",
    "hencky": "dea_bench.model.hencky:predict_hencky",
    "neo-hookean": "dea_bench.model.fast:predict_neo_hookean_fast",
    "neo-hookean-full": "dea_bench.model.full:predict_neo_hookean",
    "auto": "dea_bench.model.select:predict_auto",
}
MODEL_NAMES: tuple[str, ...] = tuple(_MODELS)


@dataclass(frozen=True)
class Cost:
    """What a slow model's call costs, s: each element, each element with the water column,
    and once per pressure with the water column (the snap-through fold's own search, cached)."""

    element_s: float
    element_water_s: float
    pressure_water_s: float


# The models whose calls take seconds, and roughly how many (one core of a 2020s laptop; the
# default sweep's 9 steps at one pressure with the water column: 3-6 s; ~24 branch
# integrations with the column a state, ~24 and ~23 dry ones for its fold). The closed forms and
# the table ("paper", "ritz-maxwell", "hencky", "neo-hookean", "auto" without a tolerance)
# answer a whole sweep in milliseconds and are not here. A caller that must say up front that
# a call will be slow (the pre-flight, before a minute without output) reads this cost class
# before any solve: timing the first element instead would leave that element's 1-20 s
# silent, and could not tell a slow model from a fast one's first call paying its imports.
MODEL_COST: dict[str, Cost] = {"neo-hookean-full": Cost(element_s=0.3, element_water_s=1.0, pressure_water_s=1.0)}


def expected_seconds(name: str | None, elements: int, *, water_column: bool = False, pressures: int = 1) -> float:
    """Return about how long a call of model `name` on `elements` states at `pressures`
    pressures takes, s (0 for a fast model: see MODEL_COST)."""
    cost = MODEL_COST.get(DEFAULT_MODEL if name is None else name)
    if cost is None or elements <= 0:
        return 0.0
    if water_column:
        return elements * cost.element_water_s + pressures * cost.pressure_water_s
    return elements * cost.element_s


def element_seconds(name: str | None, elements: int, *, water_column: bool = False) -> list[float]:
    """Return about how long each element of a call at one pressure takes, s: `expected_seconds`
    element by element, the fold's search charged to the first (where the solve caches it)."""
    each = [expected_seconds(name, 1, water_column=water_column, pressures=0)] * max(0, elements)
    if each:
        each[0] += expected_seconds(name, elements, water_column=water_column) - sum(each)
    return each


DEFAULT_MODEL = "neo-hookean"
WATER_MODELS = ("neo-hookean", "neo-hookean-full", "auto")  # the models with a water column

ModelFunction = Callable[..., Prediction]
_loaded: dict[str, ModelFunction] = {}

_PER_ELEMENT = (
    "apex_deflection_m",
    "pole_thickness_strain",
    "field_nominal_v_per_m",
    "field_true_v_per_m",
    "status",
    "pole_stretch",
    "snap_through_voltage_v",
    "limit_pressure_pa",
)


def model_function(name: str) -> ModelFunction:
    """Return the model function registered as `name`, importing its module once."""
    function = _loaded.get(name)
    if function is not None:
        return function
    target = _MODELS.get(name) if isinstance(name, str) else None
    if target is None:
        raise ModelInputError(f"model must be one of {', '.join(MODEL_NAMES)}; got {name!r}")
    module_name, _, attribute = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise  # a missing dependency inside the module must not be hidden
        raise ModelInputError(f"model {name!r} is not available yet ({module_name} does not exist)") from exc
    function = getattr(module, attribute, None)
    if function is None:
        raise ModelInputError(f"model {name!r} is not available yet ({target} is missing)")
    _loaded[name] = function
    return function


def predict(
    membrane: Membrane,
    pressure_pa: Any,
    voltage_v: Any = 0.0,
    *,
    model: str | None = None,
    profile_points: int = 0,
    tolerance: float | None = None,
    water_column: bool = False,
    prestretch: float = 1.0,
) -> Prediction:
    """Predict the balloon's state at pressure `pressure_pa` (Pa) and voltage `voltage_v` (V).

    Scalars in, scalars out; arrays broadcast. `model=None` uses DEFAULT_MODEL. With
    `water_column` the pressure is the head at the clamp plane and falls with height
    inside the dome (the large-strain models and "auto" only: model/water.py).
    `prestretch` lambda_p > 1: the clamp holds the membrane pre-stretched equibiaxially
    (model "neo-hookean-full" only; radius and thickness of the stress-free disk). Raises
    ModelInputError for a bad membrane, negative/NaN/inf loads, unknown models.

    >>> m = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    >>> round(predict(m, 1370.0, model="paper").apex_deflection_m * 1e3, 2)
    6.82
    """
    check_membrane(membrane)
    loads = validate_loads(pressure_pa, voltage_v)
    points = check_profile_points(profile_points, loads.scalar)
    tol = check_tolerance(tolerance)
    name = DEFAULT_MODEL if model is None else model
    function = model_function(name)
    options: dict[str, Any] = {"profile_points": points, "tolerance": tol}
    if water_column is not False:
        if not isinstance(water_column, bool):
            raise ModelInputError(f"water_column must be True or False, got {water_column!r}")
        if name not in WATER_MODELS:
            raise ModelInputError(
                f"the water column is in the large-strain models only ({', '.join(WATER_MODELS)}); "
                f"model {name!r} has uniform pressure"
            )
        options["water_column"] = True
    if prestretch != 1.0:
        if name != "neo-hookean-full":
            raise ModelInputError(f"prestretch is in model neo-hookean-full only, not {name!r}")
        options["prestretch"] = prestretch
    result = function(membrane, loads.pressure_pa, loads.voltage_v, **options)
    return _shape_result(result, loads.size, loads.shape, loads.scalar)


def _shape_result(result: Prediction, size: int, shape: tuple[int, ...], scalar: bool) -> Prediction:
    changes = {}
    for key in _PER_ELEMENT:
        value = getattr(result, key)
        if value is not None:
            changes[key] = _reshape(value, size, shape, scalar)
    extra = {k: _reshape(v, size, shape, scalar, promote=float) for k, v in result.extra.items()}
    return replace(result, extra=extra, **changes)


def _reshape(value: Any, size: int, shape: tuple[int, ...], scalar: bool, promote: type | tuple = (float, str)) -> Any:
    """Return a per-element value in the caller's shape (a Python scalar for scalars)."""
    if isinstance(value, np.ndarray):
        if value.size != size:
            return value  # not per-element (e.g. a profile): pass through
        return value.item() if scalar else value.reshape(shape)
    if not scalar and size == 1 and isinstance(value, promote):
        dtype = "<U24" if isinstance(value, str) else np.float64
        return np.full(shape, value, dtype=dtype)  # a model's scalar fast path, for an input of shape (1,)
    return value
