"""Tektronix AFG3000-series function generator as a DC source for the HV amplifier.

The amplifier's input is high-Z. The generator's default load setting is 50 ohm, and
with that setting it doubles its real output so that a matched 50 ohm load would see
the programmed value: into the amplifier a 3 kV target becomes 6 kV. So the driver
sets `OUTPut<n>:IMPedance INFinity`, reads it back and refuses to go on unless it
reads high-Z; it clamps the level in hardware with `LIMit:HIGH` = V_max / gain; and it
forgets its configuration on `*RST` (which restores 50 ohm) so that no level can be
set until `configure_dc` has run again. Enabling the output re-reads the load setting
too, in case the instrument was reset behind the driver's back (power cycle, front
panel).

The generic SCPI reply parsers and number formatting live in `dea_bench.drivers.scpi`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TypeVar

from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.scpi import (
    Identity,
    format_number,
    parse_bool_reply,
    parse_error_reply,
    parse_float_reply,
    parse_idn,
)
from dea_bench.drivers.transport import Transport

log = logging.getLogger(__name__)
T = TypeVar("T")

# The AFG3000 answers `OUTPut:IMPedance?` with 9.9E+37 for INFinity (SCPI's +infinity).
HIGH_Z_REPLY_MIN_OHM = 9.9e37
# The AFG3000's DC offset range into a high-Z setting, V.
MAX_LEVEL_HIGH_Z_V = 10.0
# Read-back of a level or limit may differ by the generator's 1 mV resolution.
LEVEL_TOLERANCE_V = 1e-3
# The error queue of an AFG3000 holds at most 32 entries; more reads mean a garbled queue.
ERROR_QUEUE_MAX = 32


class AFG3000:
    """One channel of a Tektronix AFG3000 (e.g. AFG3022C) used as a DC level, in volts."""

    def __init__(self, transport: Transport, channel: int = 1, name: str = "function generator") -> None:
        if channel not in (1, 2):
            raise LimitError(f"function generator channel {channel!r} is not 1 or 2")
        self._transport = transport
        self.channel = channel
        self.name = name
        self.identity: Identity | None = None
        self.configured = False
        self.limit_high_v: float | None = None

    # -- identity and reset -------------------------------------------------------

    def identify(self) -> Identity:
        """Ask `*IDN?` and refuse anything but a Tektronix AFG3000-series generator."""
        identity = self._ask("*IDN?", parse_idn)
        if identity.manufacturer.upper() != "TEKTRONIX" or not identity.model.upper().startswith("AFG3"):
            raise InstrumentError(
                f"{self.name}: *IDN? says {identity.manufacturer},{identity.model}: this driver is "
                "for the Tektronix AFG3000 series only (its load-setting and limit commands are "
                "not verified on other generators)"
            )
        self.identity = identity
        log.info("%s: %s %s serial %s firmware %s", self.name, *vars(identity).values())
        return identity

    def reset(self) -> None:
        """Send `*RST` (restores 50 ohm, output off, level 0) and wait for it; unconfigures."""
        self.configured = False  # *RST restores the 50 ohm setting: the trap is armed again
        self.limit_high_v = None
        self._transport.write("*RST")
        reply = self._query("*OPC?")
        if reply.strip() != "1":
            raise InstrumentError(f"{self.name}: garbled reply to '*OPC?' after *RST: {reply!r}")

    # -- configuration ------------------------------------------------------------

    def configure_dc(self, limit_high_v: float) -> None:
        """Configure a DC output into high-Z, clamped to [0, limit_high_v] V, output off, level 0.

        The low limit is 0 V, not a negative margin: the amplifier is positive-only, so no
        negative input is ever wanted, and level 0 still lies inside [LOW, HIGH].
        Raises InstrumentError (output left off) if the load setting does not read back
        high-Z, a read-back differs, or the error queue holds anything.
        """
        if not (0.0 < limit_high_v <= MAX_LEVEL_HIGH_Z_V):
            raise LimitError(f"{self.name}: limit_high_v {limit_high_v!r} V is outside (0, {MAX_LEVEL_HIGH_Z_V}] V")
        self.configured = False
        self.limit_high_v = None
        ch = self.channel
        write = self._transport.write
        write("*CLS")
        write(f"OUTPut{ch}:STATe OFF")
        write(f"OUTPut{ch}:IMPedance INFinity")
        self._require_high_z(f"OUTPut{ch}:IMPedance INFinity")
        write(f"SOURce{ch}:VOLTage:LIMit:HIGH {format_number(limit_high_v)}")
        write(f"SOURce{ch}:VOLTage:LIMit:LOW 0")
        write(f"SOURce{ch}:FUNCtion:SHAPe DC")
        write(f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet 0")
        problems = self._check_readbacks(limit_high_v)
        problems += [f"error {code}, {message!r}" for code, message in self.read_errors()]
        if problems:
            raise InstrumentError(
                f"{self.name}: configure_dc({limit_high_v!r}) failed, output left off: " + "; ".join(problems)
            )
        self.limit_high_v = limit_high_v
        self.configured = True
        log.info("%s: channel %d DC into high-Z, limit [0, %g] V", self.name, ch, limit_high_v)

    def _check_readbacks(self, limit_high_v: float) -> list[str]:
        ch = self.channel
        problems = []
        expected = (
            (f"SOURce{ch}:VOLTage:LIMit:HIGH?", limit_high_v),
            (f"SOURce{ch}:VOLTage:LIMit:LOW?", 0.0),
            (f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet?", 0.0),
        )
        for command, want in expected:
            got = self._ask(command, parse_float_reply)
            if not (abs(got - want) <= LEVEL_TOLERANCE_V):
                problems.append(f"{command} reads {got!r}, expected {want!r}")
        shape = self._query(f"SOURce{ch}:FUNCtion:SHAPe?").strip().upper()
        if shape != "DC":
            problems.append(f"SOURce{ch}:FUNCtion:SHAPe? reads {shape!r}, expected 'DC'")
        return problems

    def load_impedance_ohm(self) -> float:
        """Read the load setting in ohm (9.9e37 means INFinity, i.e. high-Z)."""
        command = f"OUTPut{self.channel}:IMPedance?"
        reply = self._query(command)
        if reply.strip().upper() in ("INF", "INFINITY"):  # accepted spelling of high-Z too
            return math.inf
        return self._parse(reply, command, parse_float_reply)

    def _require_high_z(self, after: str) -> None:
        impedance_ohm = self.load_impedance_ohm()
        if not (impedance_ohm >= HIGH_Z_REPLY_MIN_OHM):
            self.configured = False
            raise InstrumentError(
                f"{self.name}: load setting reads {impedance_ohm:g} ohm after {after!r}, not high-Z "
                f"(>= {HIGH_Z_REPLY_MIN_OHM:g}): the amplifier's input is high-Z, so it would see "
                "twice the programmed level; refusing"
            )

    def read_errors(self) -> list[tuple[int, str]]:
        """Drain `SYSTem:ERRor?` until `0,...`; return every (code, message) found."""
        errors: list[tuple[int, str]] = []
        for _ in range(ERROR_QUEUE_MAX + 1):
            code, message = self._ask("SYSTem:ERRor?", parse_error_reply)
            if code == 0:
                return errors
            errors.append((code, message))
        raise InstrumentError(f"{self.name}: error queue did not empty after {ERROR_QUEUE_MAX + 1} reads: {errors!r}")

    def _raise_errors(self, after: str) -> None:
        errors = self.read_errors()
        if errors:
            listed = "; ".join(f"error {code}, {message!r}" for code, message in errors)
            raise InstrumentError(f"{self.name}: after {after!r}: {listed}")

    # -- level and output ---------------------------------------------------------

    def set_level_v(self, level_v: float) -> None:
        """Set the DC level in V (float, 0 to limit_high_v); refused before configure_dc."""
        if not self.configured or self.limit_high_v is None:
            raise InstrumentError(
                f"{self.name}: not configured for DC into high-Z: call configure_dc() first "
                "(again after any *RST); nothing sent"
            )
        if not (0.0 <= level_v <= self.limit_high_v):
            raise LimitError(f"{self.name}: level {level_v!r} V is outside [0, {self.limit_high_v}] V; nothing sent")
        command = self._offset_command(level_v)
        self._transport.write(command)
        self._raise_errors(command)

    def level_v(self) -> float:
        """Read the DC level (the offset) in V."""
        return self._ask(f"SOURce{self.channel}:VOLTage:LEVel:IMMediate:OFFSet?", parse_float_reply)

    def set_output(self, on: bool) -> None:
        """Switch the channel's output on or off; on needs configure_dc and a high-Z read-back."""
        command = f"OUTPut{self.channel}:STATe {'ON' if on else 'OFF'}"
        if on:
            if not self.configured:
                raise InstrumentError(f"{self.name}: not configured: call configure_dc() before output on")
            self._require_high_z("a check before output on")
        self._transport.write(command)
        self._raise_errors(command)

    def output_enabled(self) -> bool:
        """Read whether the channel's output is on."""
        return self._ask(f"OUTPut{self.channel}:STATe?", parse_bool_reply)

    # -- safety -------------------------------------------------------------------

    def output_off(self) -> None:
        """Send output off, without any check first (the first step of making safe)."""
        self._transport.write(f"OUTPut{self.channel}:STATe OFF")

    def zero_level(self) -> None:
        """Send level 0 V, configured or not (0 lies inside any limits this driver sets)."""
        self._transport.write(self._offset_command(0.0))

    def make_safe(self) -> None:
        """Output off first, then level 0, then check the output reads off.

        Each step is attempted even if an earlier one raised; idempotent; raises
        InstrumentError listing every failed step.
        """
        failures: list[Exception] = []
        for step in (self.output_off, self.zero_level):
            try:
                step()
            except Exception as exc:  # keep going: the next step matters as much
                log.error("%s: make_safe step %s failed: %s", self.name, step.__name__, exc)
                failures.append(exc)
        try:
            if self.output_enabled():
                failures.append(InstrumentError(f"{self.name}: output still reads on after output off"))
        except Exception as exc:
            failures.append(exc)
        if failures:
            raise InstrumentError(
                f"{self.name}: make_safe incomplete: " + "; ".join(str(exc) for exc in failures)
            ) from failures[0]

    def close(self) -> None:
        """Release the transport (does not make safe)."""
        self._transport.close()

    def _offset_command(self, level_v: float) -> str:
        return f"SOURce{self.channel}:VOLTage:LEVel:IMMediate:OFFSet {format_number(level_v)}"

    def _query(self, command: str) -> str:
        return self._transport.query(command)

    def _ask(self, command: str, parser: Callable[[str, str], T]) -> T:
        return self._parse(self._transport.query(command), command, parser)

    def _parse(self, reply: str, command: str, parser: Callable[[str, str], T]) -> T:
        try:
            return parser(reply, command)
        except InstrumentError as exc:  # add which instrument said it
            raise InstrumentError(f"{self.name}: {exc}") from None
