"""A simulated Zaber stage (ASCII protocol) carrying the water reservoir.

Requests follow the Zaber ASCII protocol manual: `/[device] [axis] [message id] command
[data][:checksum]`, e.g. `/1 move abs 10000`, `/1 0 12 get pos`, `/1 0 00 get pos:2D`.
Replies are `@01 0 [12] OK BUSY -- 0`: device, axis, the message ID if one was sent, OK or
RJ, BUSY or IDLE, the highest-priority warning flag (`--` none; FS stall > WR not homed >
NI motion interrupted), then the data, and a checksum when `comm.checksum` is 1. A command
with a wrong checksum is discarded without a reply; a line for another device number gets
no reply (a daisy chain with nobody at that address); device 0 addresses every device.
`help` answers its reply and then info lines (`#01 0 ...`).

Settings (`get`/`set`): pos, maxspeed, accel, limit.max, limit.min, limit.home.pos,
resolution, peripheralid (axis scope); deviceid, version, version.build, system.serial,
system.axiscount, system.voltage, system.temperature, comm.* (device scope; read-only
ones refuse `set`). Positions are microsteps; `maxspeed` is in the manual's units,
microsteps/s x 1.6384. Until homed the controller counts from its power-up position.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from dea_bench.drivers.zaber_ascii import Command, parse_command, reply_prefix, with_checksum
from dea_bench.simulators.plant import Plant

FLAG_PRIORITY = ("FS", "WR", "NI")  # fault > warning > notice
SPEED_UNITS_PER_STEP_S = 1.6384  # the manual's maxspeed unit: 1 microstep/s = 1.6384 data units
AXIS_COUNT = 1
HELP_LINES = (
    "dea-bench simulated Zaber stage, one axis; commands:",
    "home, move abs|rel <steps>, move vel <speed>, move min|max, stop, estop,",
    "get|set <setting>, warnings [clear], help",
)


@dataclass(frozen=True)
class DeviceIdentity:
    """What the simulated controller reports about itself (`get deviceid`, `version`, ...)."""

    device_id: int = 50081
    firmware: str = "7.38"
    build: int = 16310
    serial: int = 123456


@dataclass
class _Setting:
    read: Callable[[], str]
    write: Callable[[str], bool] | None  # returns False for unusable data
    device_scope: bool = False


class SimulatedZaberStage:
    """One single-axis Zaber device on top of the plant's reservoir stage."""

    def __init__(self, plant: Plant, *, device: int = 1, identity: DeviceIdentity | None = None) -> None:
        self._plant = plant
        self.device = device
        self.identity = identity or DeviceIdentity()
        self.checksum_replies = False
        self.accel = 205  # stored for `get`/`set`; the plant's stage moves at constant speed
        travel = plant.settings.sim.stage_travel_steps
        self.limit_min = 0
        self.limit_max = travel
        self._settings = self._make_settings()

    def handle_line(self, line: str) -> str | None:
        """Handle one request line; return the reply line(s) (no final terminator) or None."""
        command = parse_command(line)
        if command is None:
            return None  # not a command, or a corrupted one
        if command.device not in (None, 0, self.device):
            return None
        axis = command.axis or 0
        if axis > AXIS_COUNT:
            return self._reply(command, "RJ", "BADAXIS")
        return self._execute(command, list(command.words))

    # ---- commands ------------------------------------------------------------------
    def _execute(self, command: Command, words: list[str]) -> str:
        plant = self._plant
        if not words:
            return self._reply(command, "OK", "0")
        verb, args = words[0], words[1:]
        if verb == "move":
            return self._move(command, args)
        if verb == "get" and len(args) == 1:
            return self._get(command, args[0])
        if verb == "set" and len(args) == 2:
            return self._set(command, args[0], args[1])
        if verb == "home" and not args:
            plant.stage_home()
            return self._reply(command, "OK", "0")
        if verb in ("stop", "estop") and not args:
            plant.stage_stop(emergency=verb == "estop")
            return self._reply(command, "OK", "0")
        if verb == "warnings" and args in ([], ["clear"]):
            flags = plant.clear_warnings() if args else set(plant.stage_warnings)
            ordered = [f for f in FLAG_PRIORITY if f in flags]
            data = " ".join([f"{len(ordered):02d}", *ordered])
            return self._reply(command, "OK", data, flags=flags)
        if verb == "help" and not args:
            info = [
                self._frame(reply_prefix("#", self.device, command.axis or 0, command.message_id), text)
                for text in HELP_LINES
            ]
            return "\r\n".join([self._reply(command, "OK", "0"), *info])
        if verb in ("move", "home", "stop", "estop", "warnings", "get", "set", "help"):
            return self._reply(command, "RJ", "BADDATA")  # a known command with unusable data
        return self._reply(command, "RJ", "BADCOMMAND")

    def _move(self, command: Command, args: list[str]) -> str:
        plant = self._plant
        speed_steps_per_s = self._maxspeed_steps_per_s
        target: int | None = None
        if len(args) == 2 and args[0] in ("abs", "rel"):
            steps = _integer(args[1])
            if steps is not None:
                target = steps + (plant.stage_position_steps if args[0] == "rel" else 0)
        elif len(args) == 1 and args[0] in ("min", "max"):
            target = self.limit_min if args[0] == "min" else self.limit_max
        elif len(args) == 2 and args[0] == "vel":
            speed = _integer(args[1])
            if speed is not None and speed != 0:  # runs to the limit in its direction
                target = self.limit_max if speed > 0 else self.limit_min
                speed_steps_per_s = abs(speed) / SPEED_UNITS_PER_STEP_S
            elif speed == 0:
                plant.stage_stop()
                return self._reply(command, "OK", "0")
        if target is None or not (self.limit_min <= target <= self.limit_max):
            return self._reply(command, "RJ", "BADDATA")
        plant.set_stage_speed(speed_steps_per_s)
        if not plant.stage_move_abs(target):
            return self._reply(command, "RJ", "BADDATA")
        return self._reply(command, "OK", "0")

    def _get(self, command: Command, name: str) -> str:
        setting = self._settings.get(name)
        if setting is None:
            return self._reply(command, "RJ", "BADCOMMAND")
        if setting.device_scope and command.axis:
            return self._reply(command, "RJ", "DEVICEONLY")
        return self._reply(command, "OK", setting.read())

    def _set(self, command: Command, name: str, value: str) -> str:
        setting = self._settings.get(name)
        if setting is None or setting.write is None:
            return self._reply(command, "RJ", "BADCOMMAND")
        if setting.device_scope and command.axis:
            return self._reply(command, "RJ", "DEVICEONLY")
        if not setting.write(value):
            return self._reply(command, "RJ", "BADDATA")
        return self._reply(command, "OK", "0")

    # ---- settings --------------------------------------------------------------------
    @property
    def _maxspeed_steps_per_s(self) -> float:
        return self._plant.stage_max_speed_steps_per_s

    def _make_settings(self) -> dict[str, _Setting]:
        plant, ident = self._plant, self.identity

        def fixed(value: object, device_scope: bool = True) -> _Setting:
            return _Setting(lambda: str(value), None, device_scope)

        return {
            "pos": _Setting(lambda: str(plant.stage_position_steps), None),
            "maxspeed": _Setting(
                lambda: str(round(self._maxspeed_steps_per_s * SPEED_UNITS_PER_STEP_S)), self._set_maxspeed
            ),
            "accel": _Setting(lambda: str(self.accel), self._set_accel),
            "limit.max": _Setting(lambda: str(self.limit_max), self._set_limit_max),
            "limit.min": _Setting(lambda: str(self.limit_min), self._set_limit_min),
            "limit.home.pos": fixed(0, device_scope=False),
            "resolution": fixed(64, device_scope=False),
            "peripheralid": fixed(0, device_scope=False),  # an integrated device
            "deviceid": fixed(ident.device_id),
            "version": fixed(ident.firmware),
            "version.build": fixed(ident.build),
            "system.serial": fixed(ident.serial),
            "system.axiscount": fixed(AXIS_COUNT),
            "system.voltage": fixed("24.0"),
            "system.temperature": fixed("30.0"),
            "comm.address": fixed(self.device),
            "comm.protocol": fixed(1),  # ASCII
            "comm.alert": _Setting(lambda: "0", lambda v: v == "0", True),  # no alerts are sent
            "comm.checksum": _Setting(lambda: "1" if self.checksum_replies else "0", self._set_checksum, True),
        }

    def _set_maxspeed(self, value: str) -> bool:
        speed = _number(value)
        if speed is None or speed <= 0:
            return False
        self._plant.set_stage_max_speed(speed / SPEED_UNITS_PER_STEP_S)
        return True

    def _set_accel(self, value: str) -> bool:
        accel = _number(value)
        if accel is None or accel < 0:
            return False
        self.accel = round(accel)
        return True

    def _set_limit_max(self, value: str) -> bool:
        limit = _integer(value)
        if limit is None or not (self.limit_min <= limit <= self._plant.settings.sim.stage_travel_steps):
            return False
        self.limit_max = limit
        return True

    def _set_limit_min(self, value: str) -> bool:
        limit = _integer(value)
        if limit is None or not (0 <= limit <= self.limit_max):
            return False
        self.limit_min = limit
        return True

    def _set_checksum(self, value: str) -> bool:
        if value not in ("0", "1"):
            return False
        self.checksum_replies = value == "1"
        return True

    # ---- replies ---------------------------------------------------------------------
    def _reply(self, command: Command, status: str, data: str, *, flags: set[str] | None = None) -> str:
        plant = self._plant
        busy = "BUSY" if plant.stage_busy else "IDLE"
        current = plant.stage_warnings if flags is None else flags
        flag = next((f for f in FLAG_PRIORITY if f in current), "--")
        prefix = reply_prefix("@", self.device, command.axis or 0, command.message_id)
        return self._frame(prefix, f"{status} {busy} {flag} {data}")

    def _frame(self, prefix: str, body: str) -> str:
        line = f"{prefix} {body}"
        return with_checksum(line) if self.checksum_replies else line


def _number(text: str) -> float | None:
    """A setting's data: a decimal number (speeds and accelerations take fractions)."""
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _integer(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None
