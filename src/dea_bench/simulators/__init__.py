"""Simulated instruments and the plant behind them, serving the real instruments' bytes.

Exports are loaded lazily, so that `dea_bench.bench.config` can import
`dea_bench.simulators.config` without pulling in the servers (and without import cycles).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "FaultSpec": "dea_bench.simulators.config",
    "SimulationConfig": "dea_bench.simulators.config",
    "Plant": "dea_bench.simulators.plant",
    "PlantSettings": "dea_bench.simulators.plant",
    "SimulatedBench": "dea_bench.simulators.bench",
    "start_simulated_bench": "dea_bench.simulators.bench",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dea_bench.simulators' has no attribute {name!r}")
    return getattr(import_module(module), name)
