"""What every model returns: one Prediction, scalar or vectorised."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# Status names, shared by every model and by the pre-flight check.
OK = "ok"
WRINKLED = "wrinkled"  # hoop tension lost at the clamp: the taut solution is not physical
BEYOND_SNAP_THROUGH = "beyond_snap_through"  # voltage above the fold V_c(p): no equilibrium
BEYOND_LIMIT_PRESSURE = "beyond_limit_pressure"  # pressure above p_lim(V): no equilibrium
OUTSIDE_VALIDITY = "outside_validity"  # an equilibrium exists but this model is not valid there
BENDING_DOMINATED = "bending_dominated"  # apex too small against the thickness for a membrane model
NOT_CONVERGED = "not_converged"  # the solve spent its budget: the warning says what it reached
STATUSES = (
    OK,
    WRINKLED,
    BEYOND_SNAP_THROUGH,
    BEYOND_LIMIT_PRESSURE,
    OUTSIDE_VALIDITY,
    BENDING_DOMINATED,
    NOT_CONVERGED,
)

WRINKLED_WARNING = (
    "hoop tension lost at the clamp (wrinkled): the taut solution is not physical; the values given "
    "are those of the taut state on the wrinkling boundary at this pressure (the largest taut voltage)"
)


@dataclass(frozen=True)
class Prediction:
    """A model's answer for one input or an array of inputs (same shapes throughout).

    Where `status` is not "ok" for an element, its numeric fields hold the last valid
    value or NaN *and* the status says so: consumers must check `status`, never `isnan`.
    Fields that a model does not provide are None.
    """

    model: str
    apex_deflection_m: Any  # float or ndarray, m
    pole_thickness_strain: Any  # 1 - 1/(lambda1*lambda2) at the pole
    field_nominal_v_per_m: Any  # V / H
    field_true_v_per_m: Any  # V * lambda1 * lambda2 / H at the pole
    status: Any  # str or ndarray of str, one of STATUSES
    pole_stretch: Any = None  # lambda0 at the pole
    snap_through_voltage_v: Any = None  # V_c at the given pressure (large-strain models)
    limit_pressure_pa: Any = None  # p_lim at the given voltage (large-strain models)
    radius_m: Any = None  # profile abscissa (undeformed-to-deformed radius), m
    deflection_m: Any = None  # profile delta(r), m, same length as radius_m
    warnings: tuple[str, ...] = ()
    reason: str = ""  # why this model was chosen (model selection)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> Any:
        """True (or a boolean array) where status is "ok"."""
        return np.asarray(self.status) == OK

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-ready dict (arrays as lists, NaN as None)."""
        out: dict[str, Any] = {}
        for key in (
            "model",
            "reason",
            "apex_deflection_m",
            "pole_thickness_strain",
            "pole_stretch",
            "field_nominal_v_per_m",
            "field_true_v_per_m",
            "status",
            "snap_through_voltage_v",
            "limit_pressure_pa",
            "radius_m",
            "deflection_m",
        ):
            value = getattr(self, key)
            if value is None:
                continue
            out[key] = _jsonable(value)
        out["warnings"] = list(self.warnings)
        out.update({k: _jsonable(v) for k, v in self.extra.items()})
        return out


def pole_fields(voltage_v: Any, thickness_m: float, area_stretch: Any) -> dict[str, Any]:
    """Return the Prediction fields set by the pole's area stretch lambda1*lambda2.

    pole_thickness_strain = 1 - 1/area, field_nominal = V/H, field_true = V*area/H;
    floats or arrays alike.
    """
    return {
        "pole_thickness_strain": 1.0 - 1.0 / area_stretch,
        "field_nominal_v_per_m": voltage_v / thickness_m,
        "field_true_v_per_m": voltage_v * area_stretch / thickness_m,
    }


def counted(message: str, count: int, total: int) -> str:
    """Return `message`, with "(count of total points)" when there is more than one point."""
    return message if total == 1 else f"{message} ({count} of {total} points)"


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.str_):
        return str(value)
    return value
