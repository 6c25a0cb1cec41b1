"""The open bench: every instrument of a bench file, connected and configured.

`open_bench(config, clock)` connects the drivers. A bench with a `[simulation]` section
first starts the simulated instruments on loopback and then connects to them through
the same pyvisa and pyserial stacks as to real hardware. `Bench.make_safe()` reaches
every instrument, HV first, each step guarded.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from dea_bench.bench.registry import INSTRUMENTS, Instrument, Opening, addresses_of, identities, make_safe_order
from dea_bench.core.bounded import call_bounded
from dea_bench.core.clock import Clock, VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError
from dea_bench.drivers.camera import Camera
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.hv_amplifier import HVAmplifier
from dea_bench.drivers.interlock import RelayInterlock
from dea_bench.drivers.meter import ScpiMeter
from dea_bench.drivers.pressure_head import (
    ManualPressureHead,
    PressureHead,
    PressureTransducer,
)
from dea_bench.model.membrane import Membrane
from dea_bench.safety.hv_off import HvOffResult, remove_hv
from dea_bench.safety.watchdog import WatchdogSessions

if TYPE_CHECKING:
    from dea_bench.simulators.bench import SimulatedBench
    from dea_bench.simulators.plant import Plant
from dea_bench.bench.config import (
    CAMERA_CALL_TIMEOUT_S,
    BenchConfig,
)

log = logging.getLogger(__name__)


class HvOffUnverified(InstrumentError):
    """Neither path verified the HV off: the operator must switch the amplifier off by hand."""

    def __init__(self, result: HvOffResult) -> None:
        super().__init__(result.summary())
        self.result = result


@dataclass
class Bench:
    """Every instrument of one open bench. Use as a context manager: exit makes safe, then closes."""

    config: BenchConfig
    generator: AFG3000
    amplifier: HVAmplifier
    meter: ScpiMeter | None
    pressure_head: PressureHead | ManualPressureHead
    transducer: PressureTransducer | None
    camera: Camera
    clock: Clock
    interlock: RelayInterlock | None = None
    plant: Plant | None = None  # the simulated truth (tests and benchmarks read it)
    sim: SimulatedBench | None = None
    addresses: dict[str, str | None] = field(default_factory=dict)  # what each instrument was opened at
    last_hv_off: HvOffResult | None = field(default=None, repr=False)
    _closed: bool = field(default=False, repr=False)

    def identities(self) -> dict[str, Any]:
        """Every instrument's identity as read at open (IDN, device id, firmware, serial...)."""
        return identities(self)

    def open_watchdog(self) -> WatchdogSessions | None:
        """Open the watchdog's own sessions (meter, generator, interlock); None without a monitor to watch.

        See `dea_bench.safety.watchdog_sessions`.
        """
        from dea_bench.safety.watchdog_sessions import open_watchdog_sessions

        meter_transport = None
        if self.sim is not None and isinstance(self.clock, VirtualClock) and self.config.meter is not None:
            # A dry run on the virtual clock: its samples go in-process to the same simulated
            # meter (see dea_bench.simulators.in_process); the generator and interlock stay on VISA.
            meter_transport = self.sim.in_process_transport("meter", self.config.meter.timeout_s)
        return open_watchdog_sessions(self.config, self.addresses, self.amplifier.settings, meter_transport)

    def remove_hv(self) -> HvOffResult:
        """Remove the HV now (generator, then interlock if needed) and verify it; never raises.

        The result is kept as `last_hv_off`. See `dea_bench.safety.hv_off`.
        """
        settings = self.amplifier.settings
        self.last_hv_off = remove_hv(
            self.amplifier,
            self.interlock,
            self.clock,
            threshold_v=settings.hv_off_threshold_v,
            timeout_s=settings.hv_off_timeout_s,
        )
        return self.last_hv_off

    def make_safe(self) -> list[Exception]:
        """HV off (verified) first, then the interlock open, the stage stopped, the camera; return what failed.

        Every step is attempted whatever the others did; failures are logged and
        returned, never raised, so the caller decides. HV off that no path verified is
        returned as HvOffUnverified (also kept as `last_hv_off`).
        """
        steps: list[tuple[str, Callable[[], None]]] = [("HV", self._remove_hv_or_raise)]
        for entry in make_safe_order():
            driver = getattr(self, entry.attr, None)
            if driver is None:
                continue
            steps.append((entry.label, _step(entry, driver, "make_safe")))
        return _run_guarded(steps, "make_safe")

    def _remove_hv_or_raise(self) -> None:
        result = self.remove_hv()
        if not result.verified:
            raise HvOffUnverified(result)

    def close(self) -> None:
        """Close every transport and the camera, then stop the simulators; idempotent."""
        if self._closed:
            return
        self._closed = True
        steps: list[tuple[str, Callable[[], None]]] = []
        for entry in INSTRUMENTS:
            driver = getattr(self, entry.attr, None)
            if driver is None or entry.name == "amplifier":  # the amplifier is its generator, meter and interlock
                continue
            steps.append((entry.label, _step(entry, driver, "close")))
        if self.sim is not None:
            steps.append(("simulators", self.sim.stop))
        _run_guarded(steps, "close")

    def __enter__(self) -> Bench:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            self.make_safe()
        finally:
            self.close()


def _step(entry: Instrument, driver: Any, method: str) -> Callable[[], None]:
    """`driver.method`, bounded in time for the camera (a camera call can hang)."""
    call: Callable[[], None] = getattr(driver, method)
    if entry.name != "camera":
        return call

    def bounded() -> None:
        call_bounded(call, CAMERA_CALL_TIMEOUT_S, f"camera {method}")

    return bounded


def _run_guarded(steps: list[tuple[str, Callable[[], None]]], what: str) -> list[Exception]:
    """Run each step whatever the others did; return what failed. One readable line per failure
    on the terminal (the record keeps them too); the traceback at DEBUG only (`-vv`)."""
    failures: list[Exception] = []
    for name, step in steps:
        try:
            step()
        except Exception as exc:  # keep going: the next instrument matters as much
            log.error("%s failed for %s: %s", what, name, one_line(exc))
            log.debug("%s failed for %s: the traceback", what, name, exc_info=True)
            failures.append(exc)
    return failures


def one_line(exc: BaseException) -> str:
    """`Type: message` on one line (an instrument's reply may hold line breaks)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def open_bench(
    config: BenchConfig,
    clock: Clock,
    specimen: Membrane | None = None,
    *,
    ask: Callable[[str], str] = input,
) -> Bench:
    """Connect and configure every instrument of `config` (starting the simulators first if simulated).

    The generator is identified and configured for DC into high-Z with its hardware
    limit at max_output_v / gain, output off. `specimen` is the simulated membrane
    (the protocol's, before the simulation's deviations); `ask` prompts the operator of
    a manual pressure head. If anything fails, what was opened is made safe and closed.
    """
    problems = config.problems()
    if problems:
        raise ConfigError(problems)
    sim = None
    addresses = addresses_of(config)
    if config.simulation is not None:
        from dea_bench.simulators import start_simulated_bench

        sim = start_simulated_bench(config, clock, specimen)
        addresses.update(sim.addresses)
    opening = Opening(config, clock, addresses, sim, ask, {})
    try:
        bench = _connect(opening)
    except BaseException:
        _undo(opening.devices)
        if sim is not None:
            _run_guarded([("simulators", sim.stop)], "cleanup after a failed open")
        raise
    log.info("bench open: %s", config.description or ("simulated" if sim else "real"))
    return bench


def _undo(devices: dict[str, Any]) -> None:
    """Make safe what holds energy and close everything `open_bench` opened before it failed."""
    steps: list[tuple[str, Callable[[], None]]] = []
    entries = [e for e in INSTRUMENTS if e.name in devices and e.name != "amplifier"]
    steps += [(e.label, devices[e.name].make_safe) for e in entries if e.has_energy]
    steps += [(e.label, devices[e.name].close) for e in entries]
    _run_guarded(steps, "cleanup after a failed open")


def _connect(opening: Opening) -> Bench:
    """Open every instrument of the registry that the bench file has, in the registry's order."""
    config = opening.config
    for entry in INSTRUMENTS:
        section = entry.section(config)
        if section is not None:
            opening.devices[entry.name] = entry.open(opening, section)
    devices = opening.devices
    sim = opening.sim
    return Bench(
        config=config,
        generator=devices["function_generator"],
        amplifier=devices["amplifier"],
        meter=devices.get("meter"),
        pressure_head=devices["pressure_head"],
        transducer=devices.get("transducer"),
        camera=devices["camera"],
        clock=opening.clock,
        interlock=devices.get("interlock"),
        plant=getattr(sim, "plant", None),
        sim=sim,
        addresses=dict(opening.addresses),
    )
