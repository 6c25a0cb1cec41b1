"""Validate and broadcast model inputs once, at the entry of `predict`.

Shared by every model module. The rules: a load (pressure, voltage) is a real float or
an array of them; negative, NaN and infinite values are refused with a ModelInputError
that names the argument and the offending value (zero is a legal physical input).
Scalars take a fast path (no numpy until the model needs it), because a scalar
prediction must cost microseconds.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.model.membrane import Membrane


@dataclass(frozen=True)
class LoadInputs:
    """Validated loads: 1-D float64 arrays of equal length n (n = 1 for scalar input).

    `shape` is the broadcast shape of the caller's inputs (() for scalars); `scalar`
    says whether every input was a scalar, so results are returned as Python scalars.
    """

    pressure_pa: np.ndarray
    voltage_v: np.ndarray
    shape: tuple[int, ...]
    scalar: bool

    @property
    def size(self) -> int:
        """Number of load points n."""
        return int(self.pressure_pa.shape[0])


def check_nonnegative(name: str, value: Any) -> float | np.ndarray:
    """Return `value` as a float (scalar input) or a float64 ndarray, all finite and >= 0.

    Raises ModelInputError naming `name` and the first offending value (with its index
    for arrays) for negative, NaN, infinite, boolean or non-numeric input.
    """
    if isinstance(value, (float, int)) and not isinstance(value, bool):
        number = float(value)
        if not (0.0 <= number < math.inf):  # chained form: NaN fails it too
            raise ModelInputError(f"{name} must be finite and >= 0, got {value!r}")
        return number
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return check_nonnegative(name, float(value))
    try:
        array = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ModelInputError(f"{name} is not a number or an array of numbers: {value!r}") from exc
    if array.dtype.kind not in "iuf" or array.dtype == np.bool_:
        raise ModelInputError(f"{name} must be real numbers, got {array.dtype} values {value!r}")
    array = array.astype(np.float64, copy=False)
    if array.ndim == 0:
        return check_nonnegative(name, float(array))
    if array.size == 0:
        raise ModelInputError(f"{name} is an empty array")
    bad = ~((array >= 0.0) & (array < np.inf))
    if bad.any():
        index = np.unravel_index(int(np.argmax(bad)), array.shape)
        where = index[0] if len(index) == 1 else index
        raise ModelInputError(
            f"{name}[{where}] = {float(array[index])!r} must be finite and >= 0 "
            f"({int(bad.sum())} of {array.size} values are not)"
        )
    return array


def validate_loads(pressure_pa: Any, voltage_v: Any) -> LoadInputs:
    """Validate pressure (Pa) and voltage (V) and broadcast them to 1-D arrays."""
    pressure = check_nonnegative("pressure_pa", pressure_pa)
    voltage = check_nonnegative("voltage_v", voltage_v)
    if isinstance(pressure, float) and isinstance(voltage, float):
        return LoadInputs(np.array([pressure]), np.array([voltage]), (), True)
    try:
        p_b, v_b = np.broadcast_arrays(np.asarray(pressure), np.asarray(voltage))
    except ValueError as exc:
        raise ModelInputError(
            f"pressure_pa of shape {np.shape(pressure)} and voltage_v of shape {np.shape(voltage)} do not broadcast"
        ) from exc
    return LoadInputs(p_b.ravel().copy(), v_b.ravel().copy(), p_b.shape, False)


def check_membrane(membrane: Any) -> Membrane:
    """Return `membrane` if it is a Membrane (which validates itself), else raise."""
    if not isinstance(membrane, Membrane):
        raise ModelInputError(f"membrane must be a dea_bench.model.Membrane, got {type(membrane).__name__}")
    return membrane


def check_profile_points(profile_points: Any, scalar: bool) -> int:
    """Return the number of profile points (int >= 0); profiles need scalar loads."""
    if isinstance(profile_points, bool) or not isinstance(profile_points, numbers.Integral):
        raise ModelInputError(f"profile_points must be an integer >= 0, got {profile_points!r}")
    count = int(profile_points)
    if not (0 <= count <= 100_000):
        raise ModelInputError(f"profile_points must be in [0, 100000], got {profile_points!r}")
    if count == 1:
        raise ModelInputError("profile_points must be 0 or at least 2 (pole and clamp), got 1")
    if count and not scalar:
        raise ModelInputError(f"profile_points={count} needs scalar pressure_pa and voltage_v")
    return count


def check_tolerance(tolerance: Any) -> float | None:
    """Return the relative tolerance (0 < tol < 1) or None."""
    if tolerance is None:
        return None
    if isinstance(tolerance, bool) or not isinstance(tolerance, numbers.Real):
        raise ModelInputError(f"tolerance must be a relative number in (0, 1), got {tolerance!r}")
    value = float(tolerance)
    if not (0.0 < value < 1.0):
        raise ModelInputError(f"tolerance must be a relative number in (0, 1), got {tolerance!r}")
    return value
