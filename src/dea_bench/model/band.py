"""A low/high band on a prediction from the specimen's stated tolerances.

The apex of the large-strain model falls monotonically with the thickness and with the
modulus (both stiffen the membrane: P = p a/(mu H), Phi^2 = eps V^2/(mu H^2)) and rises
with the pressure, on the taut branch. So over the box of inputs

    H (1 +- thickness_tolerance), E (1 +- modulus_tolerance), p +- pressure_resolution_pa

the extremes of the apex are at two corners: thick, stiff and low pressure gives the low
end; thin, soft and high pressure the high end. Two fast-path evaluations, vectorised
over the loads. A corner with no taut state (the soft corner beyond the fold, say) has
no number: its end of the band is NaN and its status says why.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dea_bench.core.errors import ModelInputError
from dea_bench.model.membrane import Membrane


@dataclass(frozen=True)
class PredictionBand:
    """Nominal apex and its band, m (floats for scalar loads, else arrays).

    low_status / high_status: the model's status at each corner ("ok", or why the end is
    NaN or flagged). `contains(apex_m)` says whether a measurement lies in the band.
    """

    nominal_m: Any
    low_m: Any
    high_m: Any
    low_status: Any
    high_status: Any

    def contains(self, apex_m: Any) -> Any:
        """Return True (or a bool array) where low <= apex <= high (False at a NaN end)."""
        return (np.asarray(self.low_m) <= apex_m) & (np.asarray(apex_m) <= self.high_m)


def prediction_band(
    membrane: Membrane,
    pressure_pa: Any,
    voltage_v: Any = 0.0,
    *,
    thickness_tolerance: float = 0.0,
    modulus_tolerance: float = 0.0,
    pressure_resolution_pa: float = 0.0,
    water_column: bool = False,
    model: str | None = None,
) -> PredictionBand:
    """Return the apex band (m) for relative thickness and modulus tolerances and a pressure resolution (Pa).

    `model` is the large-strain model used (default: the fast table path).

    >>> m = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    >>> b = prediction_band(m, 1370.0, 0.0, thickness_tolerance=0.05, modulus_tolerance=0.1)
    >>> round(b.low_m * 1e3, 2), round(b.nominal_m * 1e3, 2), round(b.high_m * 1e3, 2)
    (7.07, 7.61, 8.3)
    """
    from dea_bench.model.registry import predict

    for name, value in (("thickness_tolerance", thickness_tolerance), ("modulus_tolerance", modulus_tolerance)):
        if not (0.0 <= value < 1.0):
            raise ModelInputError(f"{name} must be a fraction in [0, 1), got {value!r}")
    if not (0.0 <= pressure_resolution_pa < np.inf):
        raise ModelInputError(f"pressure_resolution_pa must be finite and >= 0, got {pressure_resolution_pa!r}")
    options: dict[str, Any] = {"model": model, "water_column": water_column}
    nominal = predict(membrane, pressure_pa, voltage_v, **options)
    stiff = replace(
        membrane,
        thickness_m=membrane.thickness_m * (1.0 + thickness_tolerance),
        youngs_modulus_pa=membrane.youngs_modulus_pa * (1.0 + modulus_tolerance),
    )
    soft = replace(
        membrane,
        thickness_m=membrane.thickness_m * (1.0 - thickness_tolerance),
        youngs_modulus_pa=membrane.youngs_modulus_pa * (1.0 - modulus_tolerance),
    )
    pressure = np.asarray(pressure_pa, dtype=np.float64)
    low_p: Any = np.maximum(pressure - pressure_resolution_pa, 0.0)
    high_p: Any = pressure + pressure_resolution_pa
    if pressure.ndim == 0:  # scalars in, scalars out
        low_p, high_p = float(low_p), float(high_p)
    low = predict(stiff, low_p, voltage_v, **options)
    high = predict(soft, high_p, voltage_v, **options)
    return PredictionBand(
        nominal_m=nominal.apex_deflection_m,
        low_m=low.apex_deflection_m,
        high_m=high.apex_deflection_m,
        low_status=low.status,
        high_status=high.status,
    )
