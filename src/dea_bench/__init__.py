"""dea-bench: bench controller for balloon-type dielectric elastomer actuators.

The stable Python interface, for scripts and notebooks (docs/python.md):

>>> import dea_bench as db
>>> membrane = db.Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
>>> round(db.predict(membrane, 1370.0, 3000.0).apex_deflection_m * 1e3, 2)
8.49

- the model: `Membrane`, `predict` (SI floats: metres, pascals, volts);
- the bench: `load_bench`, `open_bench` (a context manager that makes safe on exit),
  `VirtualClock`, `RealClock`;
- the camera's frames: `measure_frame`, `measure_frames`;
- protocols: `load_protocol`, `check_protocol`, `run_protocol` (with `on_step` for a
  live plot), `RunOutcome`, `PreflightRefused`;
- records: `make_report`, `load_run`, `list_runs`; units at the edges: `parse_quantity`.

The names are imported on first use (a module-level `__getattr__`), so `import
dea_bench` and `dea-bench --help` stay fast and load no numpy, scipy, OpenCV or
matplotlib until something needs them.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("dea-bench")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+unknown"

# name -> the module that defines it
_API: dict[str, str] = {
    "Membrane": "dea_bench.model",
    "Prediction": "dea_bench.model",
    "predict": "dea_bench.model",
    "MODEL_NAMES": "dea_bench.model",
    "load_bench": "dea_bench.bench.config",
    "Bench": "dea_bench.bench.open",
    "BenchConfig": "dea_bench.bench.config",
    "open_bench": "dea_bench.api",
    "check_protocol": "dea_bench.api",
    "run_protocol": "dea_bench.api",
    "RunOutcome": "dea_bench.api",
    "PreflightRefused": "dea_bench.api",
    "VirtualClock": "dea_bench.core.clock",
    "RealClock": "dea_bench.core.clock",
    "measure_frame": "dea_bench.vision",
    "measure_frames": "dea_bench.vision",
    "ProfileMeasurement": "dea_bench.vision",
    "load_protocol": "dea_bench.protocols.balloon.protocol",
    "BalloonProtocol": "dea_bench.protocols.balloon.protocol",
    "Protocol": "dea_bench.protocols.balloon.protocol",  # the older name of BalloonProtocol, kept for db.Protocol
    "make_report": "dea_bench.session",
    "load_run": "dea_bench.protocols.balloon.rundata",
    "list_runs": "dea_bench.protocols.balloon.rundata",
    "parse_quantity": "dea_bench.core.units",
}

# public names whose object was renamed in its module (typing.Protocol is not shadowed there)
_RENAMED = {"Protocol": "BalloonProtocol"}

__all__ = ["__version__", *sorted(_API)]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'dea_bench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), _RENAMED.get(name, name))
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
