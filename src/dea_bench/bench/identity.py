"""What a bench talked to: each instrument's identity, read when the bench opens, for the record.

`identify_at_open(name, address, identify)` runs a driver's identify call and turns any
failure (no reply within the open timeout, a reply that is no identity) into one
InstrumentError naming the instrument, its address and what came back, so a wrong or
unconfigured address reads as what it is. `dea_bench.bench.registry.identities(bench)`
gathers what each driver kept; `run_record_fields(bench)` is what run.json records: the
identities, whether the bench was simulated and, if so, its `[simulation]` settings.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, is_dataclass
from typing import Any, TypeVar

from dea_bench.core.errors import InstrumentError, InstrumentTimeout

log = logging.getLogger(__name__)
T = TypeVar("T")


def identify_at_open(name: str, address: str | None, identify: Callable[[], T]) -> T:
    """Return `identify()`; a timeout or a garbled identity fails the open, naming the address."""
    try:
        return identify()
    except InstrumentTimeout as exc:
        raise InstrumentTimeout(
            f"{name} at {address!r} did not identify itself within the open timeout: {exc}; "
            "check the address and that the instrument is on and connected"
        ) from exc
    except InstrumentError as exc:
        raise InstrumentError(
            f"{name} at {address!r} did not identify itself as expected: {exc}; "
            "is this address the instrument you meant?"
        ) from exc


def as_record(identity: Any) -> dict[str, Any] | None:
    """A driver's identity as a JSON-ready dict (a dataclass, a dict, or None)."""
    if identity is None:
        return None
    if is_dataclass(identity) and not isinstance(identity, type):
        return asdict(identity)
    if isinstance(identity, dict):
        return dict(identity)
    return {"identity": str(identity)}


def camera_identity(camera: Any) -> dict[str, Any]:
    """The camera's source and frame size, from the driver or the simulated camera."""
    describe = getattr(camera, "describe", None)
    if callable(describe):
        return dict(describe())
    size = getattr(camera, "size_px", None)
    if size is not None:  # the simulated camera: it renders the plant's dome
        return {
            "source": "simulated side view",
            "width_px": int(size[0]),
            "height_px": int(size[1]),
            "metres_per_pixel": float(getattr(camera, "metres_per_pixel", 0.0)),
        }
    return {"source": type(camera).__name__}


def run_record_fields(bench: Any) -> dict[str, Any]:
    """The run.json fields about the bench: `simulated`, `simulation` (its settings or None),
    `instruments` (every identity)."""
    from dea_bench.bench.registry import identities  # the registry builds on this module's helpers

    simulation = getattr(getattr(bench, "config", None), "simulation", None)
    if simulation is not None and not hasattr(simulation, "model_dump"):
        simulation = None  # not a bench file's [simulation] section (a test double)
    return {
        "simulated": simulation is not None,
        "simulation": simulation.model_dump(mode="json") if simulation is not None else None,
        "instruments": identities(bench),
    }


def describe_instruments(record: dict[str, Any]) -> list[str]:
    """One line per instrument for `dea-bench report`, from run.json's fields."""
    simulated = record.get("simulated")
    lines = [
        "bench: simulated (the [simulation] settings are in run.json)"
        if simulated
        else "bench: real instruments"
        if simulated is False
        else "bench: not recorded (a run from before instrument identities were kept)"
    ]
    for name, identity in (record.get("instruments") or {}).items():
        if identity is None:
            lines.append(f"  {name}: not fitted")
            continue
        shown = ", ".join(f"{key} {value}" for key, value in identity.items() if value not in (None, ""))
        lines.append(f"  {name}: {shown}")
    return lines
