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

from dea_bench.bench.identity import bench_identities, identify_at_open
from dea_bench.core.bounded import call_bounded
from dea_bench.core.clock import Clock, VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError
from dea_bench.drivers.camera import Camera, open_camera
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.hv_amplifier import HVAmplifier
from dea_bench.drivers.interlock import RelayInterlock
from dea_bench.drivers.meter import ScpiMeter
from dea_bench.drivers.pressure_head import (
    ManualPressureHead,
    PressureHead,
    PressureTransducer,
    ZaberStage,
)
from dea_bench.drivers.transport import open_serial, open_visa
from dea_bench.model.membrane import Membrane
from dea_bench.safety.hv_off import HvOffResult, remove_hv
from dea_bench.safety.watchdog import WatchdogSessions

if TYPE_CHECKING:
    from dea_bench.simulators.bench import SimulatedBench
    from dea_bench.simulators.plant import Plant
from dea_bench.bench.config import (
    CAMERA_CALL_TIMEOUT_S,
    BenchConfig,
    PressureHeadConfig,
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
        return bench_identities(self)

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
        steps: list[tuple[str, Callable[[], None]]] = [
            ("HV", self._remove_hv_or_raise),
            ("function generator", self.generator.make_safe),
        ]
        if self.interlock is not None:
            steps.append(("interlock", self.interlock.make_safe))
        steps += [
            ("pressure head", self.pressure_head.make_safe),
            ("camera", lambda: call_bounded(self.camera.make_safe, CAMERA_CALL_TIMEOUT_S, "camera make_safe")),
        ]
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
        steps: list[tuple[str, Callable[[], None]]] = [
            ("function generator", self.generator.close),
            ("pressure head", self.pressure_head.close),
            ("camera", lambda: call_bounded(self.camera.close, CAMERA_CALL_TIMEOUT_S, "camera close")),
        ]
        if self.meter is not None:
            steps.append(("meter", self.meter.close))
        if self.interlock is not None:
            steps.append(("interlock", self.interlock.close))
        if self.transducer is not None:
            steps.append(("transducer", self.transducer.close))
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


def _run_guarded(steps: list[tuple[str, Callable[[], None]]], what: str) -> list[Exception]:
    failures: list[Exception] = []
    for name, step in steps:
        try:
            step()
        except Exception as exc:  # keep going: the next instrument matters as much
            log.exception("%s failed for %s", what, name)
            failures.append(exc)
    return failures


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
    addresses = {
        "function_generator": config.function_generator.address,
        "meter": config.meter.address if config.meter else None,
        "interlock": config.interlock.address if config.interlock else None,
        "pressure_head": config.pressure_head.address,
        "transducer": config.transducer.address if config.transducer else None,
    }
    if config.simulation is not None:
        from dea_bench.simulators import start_simulated_bench

        sim = start_simulated_bench(config, clock, specimen)
        addresses.update(sim.addresses)
    opened = _Opened()
    try:
        bench = _connect(config, clock, addresses, sim, ask, opened)
    except BaseException:
        opened.undo()
        if sim is not None:
            _run_guarded([("simulators", sim.stop)], "cleanup after a failed open")
        raise
    log.info("bench open: %s", config.description or ("simulated" if sim else "real"))
    return bench


class _Opened:
    """What `open_bench` has opened so far, to make safe and close if a later step fails."""

    def __init__(self) -> None:
        self.make_safe: list[tuple[str, Callable[[], None]]] = []
        self.close: list[tuple[str, Callable[[], None]]] = []

    def add(self, name: str, device: Any, has_energy: bool = False) -> None:
        if has_energy:
            self.make_safe.append((name, device.make_safe))
        self.close.append((name, device.close))

    def undo(self) -> None:
        _run_guarded(self.make_safe + self.close, "cleanup after a failed open")


def _connect(
    config: BenchConfig,
    clock: Clock,
    addresses: dict[str, str | None],
    sim: SimulatedBench | None,
    ask: Callable[[str], str],
    opened: _Opened,
) -> Bench:
    meter = None
    if config.meter is not None:
        mc = config.meter
        meter = ScpiMeter(
            open_visa(addresses["meter"] or "", name="meter", visa_library=mc.visa_library, timeout_s=mc.timeout_s)
        )
        opened.add("meter", meter)
        identify_at_open("meter", addresses["meter"], meter.identify)
    fg = config.function_generator
    generator = AFG3000(
        open_visa(
            addresses["function_generator"] or "",
            name="function generator",
            visa_library=fg.visa_library,
            timeout_s=fg.timeout_s,
        ),
        channel=fg.channel,
    )
    opened.add("function generator", generator, has_energy=True)
    identify_at_open("function generator", addresses["function_generator"], generator.identify)
    interlock = None
    if config.interlock is not None:
        ic = config.interlock
        interlock = RelayInterlock(
            open_visa(
                addresses["interlock"] or "", name="interlock", visa_library=ic.visa_library, timeout_s=ic.timeout_s
            ),
            channel=ic.channel,
        )
        opened.add("interlock", interlock, has_energy=True)
        identify_at_open("interlock", addresses["interlock"], interlock.identify)
        interlock.make_safe()  # open until HV is enabled
    amplifier = HVAmplifier(generator, config.amplifier.settings(), meter, interlock)
    amplifier.configure()  # output off, high-Z checked, hardware limit max_output_v / gain
    pressure_head = _open_pressure_head(
        config.pressure_head, addresses["pressure_head"], ask, simulated=config.simulation is not None
    )
    opened.add("pressure head", pressure_head, has_energy=True)
    if isinstance(pressure_head, PressureHead):
        identify_at_open("pressure-head stage", addresses["pressure_head"], pressure_head.stage.identify)
    transducer = None
    if config.transducer is not None:
        tc = config.transducer
        transducer = PressureTransducer(
            open_serial(
                addresses["transducer"] or "",
                name="transducer",
                baudrate=tc.baudrate,
                timeout_s=tc.timeout_s,
                write_termination="\r",
                read_termination="\r",
            ),
            unit=tc.unit,
            unit_id=tc.unit_id,
        )
        opened.add("transducer", transducer)
        identify_at_open("transducer", addresses["transducer"], transducer.identify)
    camera: Camera
    if sim is not None:
        camera = sim.camera
    else:
        camera = open_camera(config.camera.source, clock, config.camera.width, config.camera.height)
    opened.add("camera", camera)
    return Bench(
        config=config,
        generator=generator,
        amplifier=amplifier,
        meter=meter,
        pressure_head=pressure_head,
        transducer=transducer,
        camera=camera,
        clock=clock,
        interlock=interlock,
        plant=getattr(sim, "plant", None),
        sim=sim,
        addresses=dict(addresses),
    )


def _open_pressure_head(
    config: PressureHeadConfig, address: str | None, ask: Callable[[str], str], *, simulated: bool
) -> PressureHead | ManualPressureHead:
    if config.mode == "manual":
        return ManualPressureHead(ask, config.settings())
    # Zaber ASCII: commands end with LF, replies with CR LF.
    transport = open_serial(
        address or "",
        name="pressure-head stage",
        baudrate=config.baudrate,
        timeout_s=config.timeout_s,
        write_termination="\n",
        read_termination="\r\n",
    )
    stage = ZaberStage(transport, device=config.device, metres_per_step=config.metres_per_step)
    # A simulated stage is unhomed at every start: its homing is routine, not a warning.
    return PressureHead(stage, config.settings(), homing_log_level=logging.INFO if simulated else logging.WARNING)
