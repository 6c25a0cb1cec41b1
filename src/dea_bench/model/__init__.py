"""The balloon models: one `predict` entry point over named models (see registry).

The stability functions of the large-strain models (`snap_through_voltage`,
`limit_pressure`, in model/stability.py), the calibration (`calibrate_modulus`,
model/calibrate.py) and the tolerance band (`prediction_band`, model/band.py) are
imported on first use only.
"""

from __future__ import annotations

import importlib
from typing import Any

from dea_bench.model.membrane import Membrane
from dea_bench.model.registry import DEFAULT_MODEL, MODEL_NAMES, predict
from dea_bench.model.result import Prediction

__all__ = [
    "PredictionBand",
    "prediction_band",
    "Calibration",
    "CalibrationError",
    "calibrate_modulus",
    "DEFAULT_MODEL",
    "MODEL_NAMES",
    "Membrane",
    "Prediction",
    "predict",
    "snap_through_voltage",
    "limit_pressure",
]

_LAZY = {
    "snap_through_voltage": "dea_bench.model.stability",
    "limit_pressure": "dea_bench.model.stability",
    "calibrate_modulus": "dea_bench.model.calibrate",
    "Calibration": "dea_bench.model.calibrate",
    "CalibrationError": "dea_bench.model.calibrate",
    "prediction_band": "dea_bench.model.band",
    "PredictionBand": "dea_bench.model.band",
}


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'dea_bench.model' has no attribute {name!r}")
    return getattr(importlib.import_module(module_name), name)
