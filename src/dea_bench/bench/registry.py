"""The instrument registry: every instrument a bench can have, written down once.

Each `Instrument` says where its section is in the bench file, what address it is opened
at, how its driver is opened and identified, whether it holds energy (made safe if a
later instrument fails to open), where it comes in `Bench.make_safe`, and what run.json
records of it. `open_bench` (`dea_bench.bench.open`) walks `INSTRUMENTS` in order; the
record's `instruments` and the make-safe order are read from it too. A new instrument is
one entry here, its section in `bench.config` and its driver.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from dea_bench.bench.identity import as_record, camera_identity, identify_at_open
from dea_bench.core.clock import Clock
from dea_bench.drivers.camera import open_camera
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.hv_amplifier import HVAmplifier, read_monitors
from dea_bench.drivers.interlock import RelayInterlock
from dea_bench.drivers.meter import ScpiMeter
from dea_bench.drivers.pressure_head import ManualPressureHead, PressureHead, PressureTransducer, ZaberStage
from dea_bench.drivers.transport import SAFETY_POOL, open_serial, open_visa

if TYPE_CHECKING:
    from dea_bench.bench.config import BenchConfig
    from dea_bench.simulators.bench import SimulatedBench


@dataclass
class Opening:
    """What an opener is given: the bench file, the clock, the addresses, what is open so far."""

    config: BenchConfig
    clock: Clock
    addresses: dict[str, str | None]
    sim: SimulatedBench | None
    ask: Callable[[str], str]
    devices: dict[str, Any]

    def address(self, name: str) -> str:
        return self.addresses.get(name) or ""


@dataclass(frozen=True)
class Instrument:
    """One instrument of the bench (see the module docstring).

    `name`: its bench-file section, its key in the addresses and in run.json; `attr`: the
    `Bench` attribute that holds its driver; `section(config)`: its section, None when
    the bench has none; `open(opening, section)`: the connected driver; `identity(driver)`:
    what run.json records; `safe_rank`: its place in `Bench.make_safe` after the HV
    (None: nothing to make safe); `has_energy`: made safe if a later instrument fails to open;
    `addressed`: it has an address of its own (the simulators serve one for it).
    """

    name: str
    label: str
    attr: str
    section: Callable[[BenchConfig], Any]
    open: Callable[[Opening, Any], Any]
    identity: Callable[[Any], dict[str, Any] | None]
    safe_rank: int | None = None
    has_energy: bool = False
    addressed: bool = True


def _visa(opening: Opening, name: str, label: str, section: Any, pool: str | None = None) -> Any:
    return open_visa(
        opening.address(name), name=label, visa_library=section.visa_library, timeout_s=section.timeout_s, pool=pool
    )


def _open_meter(opening: Opening, section: Any) -> ScpiMeter:
    meter = ScpiMeter(_visa(opening, "meter", "meter", section))
    opening.devices["meter"] = meter  # closed if what follows fails
    identify_at_open("meter", opening.addresses.get("meter"), meter.identify)
    return meter


def _open_generator(opening: Opening, section: Any) -> AFG3000:
    generator = AFG3000(_visa(opening, "function_generator", "function generator", section), channel=section.channel)
    opening.devices["function_generator"] = generator
    identify_at_open("function generator", opening.addresses.get("function_generator"), generator.identify)
    return generator


def _open_interlock(opening: Opening, section: Any) -> RelayInterlock:
    # The second HV-off path shares no session pool with the generator's: the relay and the
    # meter session that verifies it are on the safety pool (docs/hv-seam.md).
    interlock = RelayInterlock(_visa(opening, "interlock", "interlock", section, SAFETY_POOL), channel=section.channel)
    opening.devices["interlock"] = interlock
    meter_section = opening.config.meter
    voltage = opening.config.amplifier.settings().voltage_monitor
    if meter_section is not None and voltage is not None:
        meter = ScpiMeter(
            _visa(opening, "meter", "interlock-path meter", meter_section, SAFETY_POOL), name="interlock-path meter"
        )
        interlock.attach_monitor(lambda: read_monitors(meter, voltage, None)[0], meter.close)
    identify_at_open("interlock", opening.addresses.get("interlock"), interlock.identify)
    interlock.make_safe()  # open until HV is enabled
    return interlock


def _open_amplifier(opening: Opening, section: Any) -> HVAmplifier:
    devices = opening.devices
    amplifier = HVAmplifier(
        devices["function_generator"], section.settings(), devices.get("meter"), devices.get("interlock")
    )
    amplifier.configure()  # output off, high-Z checked, hardware limit max_output_v / gain
    return amplifier


def _open_pressure_head(opening: Opening, section: Any) -> PressureHead | ManualPressureHead:
    if section.mode == "manual":
        return ManualPressureHead(opening.ask, section.settings())
    # Zaber ASCII: commands end with LF, replies with CR LF.
    transport = open_serial(
        opening.address("pressure_head"),
        name="pressure-head stage",
        baudrate=section.baudrate,
        timeout_s=section.timeout_s,
        write_termination="\n",
        read_termination="\r\n",
    )
    stage = ZaberStage(transport, device=section.device, metres_per_step=section.metres_per_step)
    # A simulated stage is unhomed at every start: its homing is routine, not a warning.
    level = logging.INFO if opening.config.simulation is not None else logging.WARNING
    head = PressureHead(stage, section.settings(), homing_log_level=level)
    opening.devices["pressure_head"] = head
    identify_at_open("pressure-head stage", opening.addresses.get("pressure_head"), stage.identify)
    return head


def _open_transducer(opening: Opening, section: Any) -> PressureTransducer:
    transducer = PressureTransducer(
        open_serial(
            opening.address("transducer"),
            name="transducer",
            baudrate=section.baudrate,
            timeout_s=section.timeout_s,
            write_termination="\r",
            read_termination="\r",
        ),
        unit=section.unit,
        unit_id=section.unit_id,
    )
    opening.devices["transducer"] = transducer
    identify_at_open("transducer", opening.addresses.get("transducer"), transducer.identify)
    return transducer


def _open_camera(opening: Opening, section: Any) -> Any:
    if opening.sim is not None:
        return opening.sim.camera
    return open_camera(section.source, opening.clock, section.width, section.height)


def _kept(driver: Any) -> dict[str, Any] | None:
    return as_record(getattr(driver, "identity", None))


def _head_identity(head: Any) -> dict[str, Any] | None:
    stage = getattr(head, "stage", None)
    return _kept(stage) if stage is not None else {"kind": "manual"}


# In the order they are opened: the amplifier is built on the generator, meter and interlock.
INSTRUMENTS: tuple[Instrument, ...] = (
    Instrument("meter", "meter", "meter", lambda c: c.meter, _open_meter, _kept),
    Instrument(
        "function_generator",
        "function generator",
        "generator",
        lambda c: c.function_generator,
        _open_generator,
        _kept,
        safe_rank=1,
        has_energy=True,
    ),
    Instrument(
        "interlock",
        "interlock",
        "interlock",
        lambda c: c.interlock,
        _open_interlock,
        _kept,
        safe_rank=2,
        has_energy=True,
    ),
    Instrument(
        "amplifier",
        "HV amplifier",
        "amplifier",
        lambda c: c.amplifier,
        _open_amplifier,
        lambda a: None,
        addressed=False,
    ),
    Instrument(
        "pressure_head",
        "pressure head",
        "pressure_head",
        lambda c: c.pressure_head,
        _open_pressure_head,
        _head_identity,
        safe_rank=3,
        has_energy=True,
    ),
    Instrument("transducer", "transducer", "transducer", lambda c: c.transducer, _open_transducer, _kept),
    Instrument(
        "camera", "camera", "camera", lambda c: c.camera, _open_camera, camera_identity, safe_rank=4, addressed=False
    ),
)


def instrument(name: str) -> Instrument:
    """Return the registry's entry called `name`; KeyError for another."""
    for entry in INSTRUMENTS:
        if entry.name == name:
            return entry
    raise KeyError(name)


def addresses_of(config: BenchConfig) -> dict[str, str | None]:
    """Every addressed instrument's address in the bench file (None: not on this bench)."""
    out: dict[str, str | None] = {}
    for entry in INSTRUMENTS:
        if entry.addressed:
            section = entry.section(config)
            out[entry.name] = getattr(section, "address", None) if section is not None else None
    return out


def make_safe_order() -> list[Instrument]:
    """The instruments `Bench.make_safe` reaches after the HV, in order."""
    return sorted((e for e in INSTRUMENTS if e.safe_rank is not None), key=lambda e: e.safe_rank or 0)


def identities(bench: Any) -> dict[str, Any]:
    """Every instrument's identity as its driver kept it at open (None: not fitted), for run.json.

    Read duck-typed, so a test double of a bench gives Nones rather than an error."""
    out: dict[str, Any] = {}
    for entry in INSTRUMENTS:
        if entry.name == "amplifier":
            continue  # it is the generator, the meter and the interlock, recorded as such
        driver = getattr(bench, entry.attr, None)
        out[entry.name] = entry.identity(driver) if driver is not None else None
    return out
