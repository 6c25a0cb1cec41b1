"""A SCPI meter or DAQ that reads the HV amplifier's analog monitor outputs, in volts."""

from __future__ import annotations

import functools
import logging
import math

from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.scpi import Identity, parse_float_reply, parse_idn
from dea_bench.drivers.transport import Transport

log = logging.getLogger(__name__)


def measure_command(channel: int) -> str:
    """Return the SCPI query that measures the DC voltage on `channel` (e.g. 101)."""
    return scan_command([channel])


def scan_command(channels: list[int]) -> str:
    """Return the SCPI query that measures the DC voltage on each of `channels`, in one scan."""
    return _scan_command(tuple(channels))


@functools.lru_cache(maxsize=64)  # a watchdog sends the same scan at every sample
def _scan_command(channels: tuple[int, ...]) -> str:
    for channel in channels:
        if not (isinstance(channel, int) and not isinstance(channel, bool) and 1 <= channel <= 9999):
            raise LimitError(f"meter channel {channel!r} is not an integer in 1..9999")
    if not channels:
        raise LimitError("meter scan: no channel given")
    return f"MEASure:VOLTage:DC? (@{','.join(str(channel) for channel in channels)})"


class ScpiMeter:
    """A multiplexing SCPI voltmeter (a DMM with a scanner card, or a DAQ)."""

    def __init__(self, transport: Transport, name: str = "meter") -> None:
        self._transport = transport
        self.name = name
        self.identity: Identity | None = None  # kept by identify(), for the run's record

    def identify(self) -> Identity:
        """Ask `*IDN?`; any maker is accepted (the command used is plain SCPI)."""
        reply = self._transport.query("*IDN?")
        try:
            identity = parse_idn(reply)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None
        log.info("%s: %s %s serial %s", self.name, identity.manufacturer, identity.model, identity.serial)
        self.identity = identity
        return identity

    def read_voltage_v(self, channel: int) -> float:
        """Measure the DC voltage at input `channel`, in V."""
        command = measure_command(channel)
        reply = self._transport.query(command)
        try:
            return parse_float_reply(reply, command)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None

    def read_voltages_v(self, channels: list[int]) -> list[float]:
        """Measure the DC voltage at each input of `channels` in one query (one scan), in V."""
        command = scan_command(channels)
        reply = self._transport.query(command)
        parts = reply.split(",")
        if len(parts) != len(channels):
            raise InstrumentError(f"{self.name}: {command!r} -> {reply!r}: expected {len(channels)} readings")
        try:  # float() as parse_float_reply has it; a reply it refuses goes there for the error
            values = [float(part) for part in parts]
            if all(map(math.isfinite, values)):
                return values
        except ValueError:
            pass
        try:
            return [parse_float_reply(part, command) for part in parts]
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None

    def make_safe(self) -> None:
        """Nothing to do: a meter drives no output. Present so a bench can treat all alike."""

    def close(self) -> None:
        """Release the transport."""
        self._transport.close()
