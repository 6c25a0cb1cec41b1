"""The water head that pressurises the balloon: p = rho g dh.

`ZaberStage` speaks Zaber ASCII to the motorized vertical stage that carries the
reservoir; `PressureHead` turns a pressure into a stage position and waits until the
stage is idle; `ManualPressureHead` asks the operator instead; `PressureTransducer`
reads the measured gauge pressure from an Alicat-style sensor.

Sign convention: stage steps increase upwards, and at `head_zero_steps` the
reservoir's water level is level with the membrane, so
p = rho * g * (steps - head_zero_steps) * metres_per_step.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from dea_bench.core.clock import Clock
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.core.errors import ConfigError, InstrumentError, InstrumentTimeout, LimitError, SafetyAbort
from dea_bench.core.units import TRANSDUCER_UNITS_PA  # one table for the bench file, this driver and the simulator
from dea_bench.drivers.transport import Transport
from dea_bench.drivers.zaber_ascii import split_checksum

log = logging.getLogger(__name__)

# Zaber ASCII's speed unit: a `maxspeed` of 1.6384 is 1 microstep/s (the protocol manual).
MAXSPEED_UNITS_PER_STEP_S = 1.6384


@dataclass(frozen=True)
class ZaberReply:
    """A Zaber ASCII reply `@01 0 [ID] OK IDLE -- 0`: device, axis, OK/RJ, BUSY/IDLE, flag, data,
    and the message ID when the command carried one."""

    device: int
    axis: int
    ok: bool
    busy: bool
    warning: str
    data: str
    message_id: int | None = None

    @property
    def has_warning(self) -> bool:
        """True when the flag field shows a warning (it is `--` when there is none)."""
        return self.warning != "--"


def parse_zaber_reply(reply: str, command: str = "") -> ZaberReply:
    """Parse one Zaber ASCII reply line (with or without a message ID and a `:CC` checksum);
    garbled text or a wrong checksum raises InstrumentError."""
    garbled = f"garbled reply to {command!r}: {reply!r} is not '@DD A [ID] OK|RJ BUSY|IDLE FLAG DATA[:CC]'"
    text, checksum_ok = split_checksum(reply.strip())
    if checksum_ok is False:
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} fails its checksum")
    tokens = text.split()
    message_id = None
    if len(tokens) > 2 and tokens[2].isdigit():  # the ID sits between the axis and OK/RJ
        message_id = int(tokens.pop(2))
    if len(tokens) < 5 or not tokens[0].startswith("@"):
        raise InstrumentError(garbled)
    device_text, axis_text, status, state, warning = tokens[:5]
    if not (device_text[1:].isdigit() and axis_text.isdigit()):
        raise InstrumentError(garbled)
    if status not in ("OK", "RJ") or state not in ("BUSY", "IDLE"):
        raise InstrumentError(garbled)
    if not (len(warning) == 2 and (warning == "--" or warning.isalpha())):
        raise InstrumentError(garbled)
    return ZaberReply(
        device=int(device_text[1:]),
        axis=int(axis_text),
        ok=status == "OK",
        busy=state == "BUSY",
        warning=warning,
        data=" ".join(tokens[5:]),
        message_id=message_id,
    )


@dataclass(frozen=True)
class ZaberIdentity:
    """What a Zaber device says about itself: `get deviceid`, `get version`, `get system.serial`."""

    device_id: int
    firmware: str
    serial: str


def parse_warning_flags(data: str, command: str = "warnings") -> list[str]:
    """Parse the data of a `warnings` reply ("00" or "02 WR NI") into the list of flags."""
    tokens = data.split()
    if not tokens or not tokens[0].isdigit() or int(tokens[0]) != len(tokens) - 1:
        raise InstrumentError(f"garbled reply to {command!r}: warning data {data!r} is not 'COUNT FLAG...'")
    return tokens[1:]


def parse_transducer_reply(reply: str, unit_id: str, command: str = "A") -> float:
    """Parse an Alicat-style frame "A +1.3700 ..." into the gauge pressure in its unit."""
    tokens = reply.strip().split()
    if len(tokens) < 2 or tokens[0] != unit_id:
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} does not start with unit id {unit_id!r}")
    try:
        value = float(tokens[1])
    except ValueError:
        raise InstrumentError(f"garbled reply to {command!r}: pressure {tokens[1]!r} is not a number") from None
    if not math.isfinite(value):
        raise InstrumentError(f"garbled reply to {command!r}: pressure {tokens[1]!r} is not finite")
    return value


class ZaberStage:
    """One Zaber device in ASCII protocol; positions in microsteps."""

    def __init__(
        self,
        transport: Transport,
        device: int = 1,
        metres_per_step: float = 1e-6,
        name: str = "pressure-head stage",
    ) -> None:
        if not (isinstance(device, int) and 1 <= device <= 99):
            raise LimitError(f"Zaber device number {device!r} is not in 1..99")
        if not (metres_per_step > 0 and math.isfinite(metres_per_step)):
            raise LimitError(f"metres_per_step {metres_per_step!r} must be positive")
        self._transport = transport
        self.device = device
        self.metres_per_step = metres_per_step
        self.name = name
        self.identity: ZaberIdentity | None = None  # kept by identify(), for the run's record

    def identify(self) -> ZaberIdentity:
        """Read the device id, firmware version and serial number, and keep them."""
        device_id = self.command("get deviceid").data
        if not device_id.isdigit():
            raise InstrumentError(f"{self.name}: garbled device id {device_id!r} in reply to 'get deviceid'")
        self.identity = ZaberIdentity(
            int(device_id), self.command("get version").data, self.command("get system.serial").data
        )
        log.info("%s: Zaber device id %s firmware %s serial %s", self.name, *vars(self.identity).values())
        return self.identity

    def command(self, text: str) -> ZaberReply:
        """Send `/<device> <text>` and return the parsed reply; a rejection raises InstrumentError."""
        full = f"/{self.device} {text}"
        raw = self._transport.query(full)
        try:
            reply = parse_zaber_reply(raw, full)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None
        if reply.device != self.device:
            raise InstrumentError(f"{self.name}: reply to {full!r} came from device {reply.device}: {raw!r}")
        if not reply.ok:
            raise InstrumentError(f"{self.name}: {full!r} rejected: {raw!r}")
        return reply

    def move_abs_steps(self, position_steps: int) -> ZaberReply:
        """Start an absolute move to `position_steps` (int microsteps); returns at once."""
        if isinstance(position_steps, bool) or not isinstance(position_steps, int):
            raise LimitError(f"{self.name}: position {position_steps!r} is not an integer number of steps")
        return self.command(f"move abs {position_steps}")

    def poll(self) -> ZaberReply:
        """Ask `get pos`: the reply carries BUSY/IDLE, the warning flag and the position."""
        return self.command("get pos")

    def position_steps(self) -> int:
        """Read the position in microsteps."""
        return self.position_from_reply(self.poll())

    def position_from_reply(self, reply: ZaberReply) -> int:
        """The position in microsteps carried by a `get pos` reply."""
        try:
            return int(reply.data)
        except ValueError:
            raise InstrumentError(f"{self.name}: garbled position {reply.data!r} in reply to 'get pos'") from None

    def max_speed_steps_per_s(self) -> float:
        """Read the speed moves run at (`get maxspeed`), in microsteps/s."""
        data = self.command("get maxspeed").data
        try:
            speed = float(data) / MAXSPEED_UNITS_PER_STEP_S
        except ValueError:
            raise InstrumentError(f"{self.name}: garbled speed {data!r} in reply to 'get maxspeed'") from None
        if not (speed > 0 and math.isfinite(speed)):
            raise InstrumentError(f"{self.name}: speed {data!r} in reply to 'get maxspeed' is not positive")
        return speed

    def home(self) -> ZaberReply:
        """Start homing (clears the WR 'no reference position' flag when done)."""
        return self.command("home")

    def stop(self) -> ZaberReply:
        """Decelerate to a stop (sets the NI flag if a move was interrupted)."""
        return self.command("stop")

    def estop(self) -> ZaberReply:
        """Stop abruptly, without deceleration."""
        return self.command("estop")

    def warnings(self) -> list[str]:
        """Read the active warning flags (e.g. ["WR"]); empty when none."""
        return parse_warning_flags(self.command("warnings").data)

    def clear_warnings(self) -> list[str]:
        """Clear the clearable warnings; return the flags that were set before."""
        return parse_warning_flags(self.command("warnings clear").data, "warnings clear")

    def wait_until_idle(
        self, clock: Clock, timeout_s: float, poll_interval_s: float, travel_s: float = 0.0
    ) -> ZaberReply:
        """Poll `get pos` every `poll_interval_s` until IDLE; InstrumentTimeout after `timeout_s`.

        `travel_s`: the least time the move can take (its distance at the top speed): the
        polls start one interval before it (a 28 s move: 3 polls, not 280)."""
        start_s = clock.now()
        clock.sleep(min(travel_s - poll_interval_s, timeout_s))  # nothing for a short or unknown move
        while True:
            reply = self.poll()
            if not reply.busy:
                return reply
            if clock.now() - start_s >= timeout_s:
                raise InstrumentTimeout(f"{self.name}: still moving after {timeout_s} s (last reply {reply})")
            clock.sleep(poll_interval_s)

    def make_safe(self) -> None:
        """Stop motion (decelerating; `estop` if `stop` fails). Does not move anywhere."""
        try:
            self.stop()
        except Exception as exc:
            log.error("%s: stop failed (%s); trying estop", self.name, exc)
            self.estop()

    def close(self) -> None:
        """Release the transport (does not stop the stage)."""
        self._transport.close()


@dataclass(frozen=True)
class HeadSettings:
    """Hydrostatics, limits and motion settings of the pressure head (SI units, steps)."""

    water_density_kg_m3: float = WATER_DENSITY_KG_M3
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    min_pressure_pa: float = 0.0
    max_pressure_pa: float = 3000.0
    head_zero_steps: int = 0
    min_position_steps: int = 0
    max_position_steps: int = 2_000_000
    position_tolerance_steps: int = 2
    settle_time_s: float = 0.0
    move_timeout_s: float = 120.0
    poll_interval_s: float = 0.1
    home_if_needed: bool = True

    def __post_init__(self) -> None:
        for name in ("water_density_kg_m3", "gravity_m_s2", "move_timeout_s", "poll_interval_s"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise LimitError(f"pressure head {name} must be positive, got {value!r}")
        if not (self.min_pressure_pa <= self.max_pressure_pa):
            raise LimitError(
                f"pressure head min_pressure_pa {self.min_pressure_pa!r} > max_pressure_pa {self.max_pressure_pa!r}"
            )
        if not (self.min_position_steps <= self.max_position_steps):
            raise LimitError("pressure head min_position_steps > max_position_steps")

    def check_pressure(self, pressure_pa: float) -> None:
        """Refuse a pressure outside [min_pressure_pa, max_pressure_pa] (NaN included)."""
        if not (self.min_pressure_pa <= pressure_pa <= self.max_pressure_pa):
            raise LimitError(
                f"pressure {pressure_pa!r} Pa is outside [{self.min_pressure_pa}, {self.max_pressure_pa}] Pa; "
                "nothing sent"
            )

    def head_height_m(self, pressure_pa: float) -> float:
        """Water level above the membrane that gives `pressure_pa`: h = p / (rho g), m."""
        return pressure_pa / (self.water_density_kg_m3 * self.gravity_m_s2)


class PressureHead:
    """A motorized pressure head: set a gauge pressure in Pa, wait until the stage is idle."""

    def __init__(self, stage: ZaberStage, settings: HeadSettings, *, homing_log_level: int = logging.WARNING) -> None:
        self.stage = stage
        self.settings = settings
        # Homing before the first move is worth a warning on a real bench (the reservoir
        # moves on its own); a simulated stage starts unhomed every time, so there it is info.
        self.homing_log_level = homing_log_level
        self.commanded_pressure_pa: float | None = None
        self._speed_steps_per_s: float | None = None  # the stage's top speed, read at the first move

    def steps_for_pressure(self, pressure_pa: float) -> int:
        """Stage position (microsteps) that gives `pressure_pa`, rounded to a whole step."""
        height_m = self.settings.head_height_m(pressure_pa)
        return self.settings.head_zero_steps + round(height_m / self.stage.metres_per_step)

    def pressure_for_steps(self, position_steps: int) -> float:
        """Gauge pressure at stage position `position_steps`: rho g (steps - zero) m_per_step, Pa."""
        s = self.settings
        height_m = (position_steps - s.head_zero_steps) * self.stage.metres_per_step
        return s.water_density_kg_m3 * s.gravity_m_s2 * height_m

    def set_pressure_pa(self, pressure_pa: float, clock: Clock) -> float:
        """Move the reservoir to give `pressure_pa` and wait until idle and settled.

        Returns the commanded pressure after rounding to a whole step, Pa. Refuses out of
        range before sending anything; homes first if the stage has no reference
        (WR) and `home_if_needed`; raises InstrumentError if the move was interrupted,
        stalled or ended off target, InstrumentTimeout (after stopping) if it never ends.
        """
        s = self.settings
        s.check_pressure(pressure_pa)
        target_steps = self.steps_for_pressure(pressure_pa)
        if not (s.min_position_steps <= target_steps <= s.max_position_steps):
            raise LimitError(
                f"{self.stage.name}: {pressure_pa!r} Pa needs position {target_steps} steps, outside the "
                f"travel [{s.min_position_steps}, {s.max_position_steps}]; nothing sent"
            )
        start_steps = self._prepare(clock)
        travel_s = self._travel_s(abs(target_steps - start_steps))
        self.commanded_pressure_pa = None  # unknown while moving
        self.stage.move_abs_steps(target_steps)
        final = self._wait(clock, travel_s)
        if final.has_warning:
            raise InstrumentError(
                f"{self.stage.name}: move to {target_steps} steps ended with warning {final.warning} "
                f"({final}); the head is not where it was asked to be"
            )
        position = self.stage.position_from_reply(final)
        if not (abs(position - target_steps) <= s.position_tolerance_steps):
            raise InstrumentError(f"{self.stage.name}: move to {target_steps} steps ended at {position} steps")
        clock.sleep(s.settle_time_s)  # let the water level settle after the stage stops
        self.commanded_pressure_pa = self.pressure_for_steps(target_steps)
        log.info("pressure head: %.1f Pa (%d steps)", self.commanded_pressure_pa, target_steps)
        return self.commanded_pressure_pa

    def _travel_s(self, distance_steps: int) -> float:
        """The least time a move of `distance_steps` takes: at the stage's top speed (read once;
        0, so polled from the start, when the stage does not tell it)."""
        if self._speed_steps_per_s is None:
            try:
                self._speed_steps_per_s = self.stage.max_speed_steps_per_s()
            except InstrumentError as exc:
                log.warning("%s: no top speed (%s): a move is polled from its start", self.stage.name, exc)
                self._speed_steps_per_s = math.inf
        return distance_steps / self._speed_steps_per_s

    def _prepare(self, clock: Clock) -> int:
        """Deal with the flags left from before: home if unreferenced, clear an interruption.
        Return the position the move starts from, microsteps."""
        reply = self.stage.poll()
        if reply.warning.startswith("F"):  # F* flags are faults (FS stall, FQ encoder...)
            raise InstrumentError(f"{self.stage.name}: fault flag {reply.warning} before moving: {reply}")
        if reply.warning == "WR":
            if not self.settings.home_if_needed:
                raise InstrumentError(f"{self.stage.name}: not homed (WR) and home_if_needed is false")
            log.log(self.homing_log_level, "%s: not homed (WR): homing before the first move", self.stage.name)
            self.stage.home()
            reply = self._wait(clock)
            if reply.warning == "WR":
                raise InstrumentError(f"{self.stage.name}: still not homed after 'home': {reply}")
        if reply.has_warning:
            log.info("%s: clearing warning %s before moving", self.stage.name, reply.warning)
            self.stage.clear_warnings()
        return self.stage.position_from_reply(reply)

    def _wait(self, clock: Clock, travel_s: float = 0.0) -> ZaberReply:
        s = self.settings
        try:
            return self.stage.wait_until_idle(clock, s.move_timeout_s, s.poll_interval_s, travel_s)
        except InstrumentTimeout:
            self.stage.make_safe()  # a move that never ends is stopped where it is
            raise

    def check(self) -> None:
        """Ask the stage where it is; raise InstrumentError if it does not answer, moves or faults.

        Between moves the head must stand still at the commanded position: a stage that
        stops answering, reports a fault flag, moves on its own or drifts off its target
        no longer holds the pressure the run relies on.
        """
        reply = self.stage.poll()
        if reply.warning.startswith("F"):
            raise InstrumentError(f"{self.stage.name}: fault flag {reply.warning}: {reply}")
        if self.commanded_pressure_pa is None:
            return  # no move finished yet: nothing to hold
        if reply.busy:
            raise InstrumentError(f"{self.stage.name}: moving when it should stand still: {reply}")
        position = self.stage.position_from_reply(reply)
        target = self.steps_for_pressure(self.commanded_pressure_pa)
        if not (abs(position - target) <= self.settings.position_tolerance_steps):
            raise InstrumentError(f"{self.stage.name}: at {position} steps, not at its target {target} steps")

    def make_safe(self) -> None:
        """Stop motion where it is, and nothing more.

        The reservoir is not driven anywhere in an emergency: lowering it drops the
        pressure suddenly (the membrane snaps back, and a ruptured one would siphon
        water), raising it inflates the membrane further, and either move can be the
        wrong one when the cause is unknown (a stall, a leak, a breakdown). Stopping is
        the only move that is never worse than the present state.
        """
        self.stage.make_safe()

    def close(self) -> None:
        """Release the stage's transport."""
        self.stage.close()


class ManualPressureHead:
    """A pressure head set by hand: asks the operator through `ask` and waits for 'yes'."""

    def __init__(self, ask: Callable[[str], str] = input, settings: HeadSettings | None = None) -> None:
        self._ask = ask
        self.settings = settings or HeadSettings()
        self.commanded_pressure_pa: float | None = None

    def set_pressure_pa(self, pressure_pa: float, clock: Clock) -> float:
        """Ask the operator to set `pressure_pa` (as a water height) and confirm; returns it, Pa."""
        self.settings.check_pressure(pressure_pa)
        height_mm = self.settings.head_height_m(pressure_pa) * 1e3
        prompt = (
            f"Set the reservoir's water level {height_mm:.1f} mm above the membrane "
            f"(p = rho g h = {pressure_pa:.0f} Pa), then type 'yes': "
        )
        self.commanded_pressure_pa = None
        try:
            answer = self._ask(prompt)
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            raise SafetyAbort(
                "pressure_not_confirmed", f"operator did not confirm {pressure_pa:.0f} Pa (answered {answer!r})"
            )
        clock.sleep(self.settings.settle_time_s)
        self.commanded_pressure_pa = pressure_pa
        return pressure_pa

    def check(self) -> None:
        """Nothing to ask: a head set by hand has no line to lose (the transducer, if any, watches)."""

    def make_safe(self) -> None:
        """Nothing to stop: no motor. Does not prompt, so a shutdown never waits on a person."""

    def close(self) -> None:
        """Nothing to release."""


class PressureTransducer:
    """An Alicat-style gauge (poll with the unit id, CR-terminated); readings in Pa."""

    def __init__(self, transport: Transport, unit: str = "kPa", unit_id: str = "A", name: str = "transducer") -> None:
        if unit not in TRANSDUCER_UNITS_PA:
            raise ConfigError(f"transducer unit {unit!r} is not one of {', '.join(TRANSDUCER_UNITS_PA)}")
        if not (len(unit_id) == 1 and unit_id.isalpha() and unit_id.isupper()):
            raise ConfigError(f"transducer unit id {unit_id!r} is not one letter A-Z")
        self._transport = transport
        self.unit = unit
        self.unit_id = unit_id
        self.name = name
        self.identity: dict[str, object] | None = None  # kept by identify(), for the run's record

    def identify(self) -> dict[str, object]:
        """Poll once (the protocol has no identity query): a gauge that answers with its unit id
        is the one configured; keep the unit id, the unit and that first reading."""
        reading_pa = self.read_pressure_pa()
        self.identity = {"protocol": "Alicat-style poll", "unit_id": self.unit_id, "unit": self.unit}
        self.identity["reading_at_open_pa"] = round(reading_pa, 3)
        return self.identity

    def read_pressure_pa(self) -> float:
        """Read the gauge pressure, Pa."""
        reply = self._transport.query(self.unit_id)
        try:
            value = parse_transducer_reply(reply, self.unit_id, self.unit_id)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None
        return value * TRANSDUCER_UNITS_PA[self.unit]

    def make_safe(self) -> None:
        """Nothing to do: a sensor drives nothing."""

    def close(self) -> None:
        """Release the transport."""
        self._transport.close()
