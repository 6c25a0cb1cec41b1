"""The second way to remove HV: a relay in the amplifier's remote HV-enable (interlock) loop.

The HV amplifier only delivers HV while its interlock loop is closed. A relay channel of
a switch unit or DAQ (Keysight 34970A/DAQ970A actuator card, or any SCPI relay box that
speaks `ROUTe:CLOSe`/`ROUTe:OPEN`) sits in that loop, on its own instrument session, so
HV can be removed when the generator does not answer. Fail-safe by wiring: a relay that
loses power opens, and an open loop means no HV.

`arm()` closes the loop (HV permitted), `open()` opens it (HV removed), `is_open()` reads
the relay state back. `make_safe()` opens it and checks the read-back.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.scpi import Identity, parse_bool_reply, parse_idn
from dea_bench.drivers.transport import Transport

log = logging.getLogger(__name__)


def channel_list(channel: int) -> str:
    """Return the SCPI channel list `(@<channel>)` for one relay channel (1..9999)."""
    if not (isinstance(channel, int) and not isinstance(channel, bool) and 1 <= channel <= 9999):
        raise LimitError(f"interlock channel {channel!r} is not an integer in 1..9999")
    return f"(@{channel})"


class RelayInterlock:
    """One relay channel in the amplifier's interlock loop (closed = HV permitted)."""

    def __init__(self, transport: Transport, channel: int, name: str = "interlock") -> None:
        self._transport = transport
        self._channels = channel_list(channel)
        self.channel = channel
        self.name = name
        self.identity: Identity | None = None
        self._monitor: Callable[[], float | None] | None = None
        self._monitor_close: Callable[[], None] | None = None

    def attach_monitor(self, read_voltage_v: Callable[[], float | None], close: Callable[[], None]) -> None:
        """Give this path a voltage-monitor reading of its own (a meter session on the interlock's
        session pool), so that verifying the relay's HV off does not need the generator path's
        sessions; `close` releases it with the interlock."""
        self._monitor, self._monitor_close = read_voltage_v, close

    @property
    def monitor(self) -> Callable[[], float | None] | None:
        """The path's own voltage-monitor reading (V), None when it has none."""
        return self._monitor

    def identify(self) -> Identity:
        """Ask `*IDN?`; any maker is accepted (the relay commands are plain SCPI)."""
        reply = self._transport.query("*IDN?")
        try:
            self.identity = parse_idn(reply)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None
        return self.identity

    def arm(self) -> None:
        """Close the relay (HV permitted) and check that it reads closed."""
        self._transport.write(f"ROUTe:CLOSe {self._channels}")
        if self.is_open():
            raise InstrumentError(f"{self.name}: relay {self.channel} still reads open after ROUTe:CLOSe")

    def open(self) -> None:
        """Open the relay (HV removed), without any check first."""
        self._transport.write(f"ROUTe:OPEN {self._channels}")

    def is_open(self) -> bool:
        """Read the relay state back: True when the loop is open (HV removed)."""
        command = f"ROUTe:CLOSe? {self._channels}"
        reply = self._transport.query(command)
        try:
            return not parse_bool_reply(reply, command)
        except InstrumentError as exc:
            raise InstrumentError(f"{self.name}: {exc}") from None

    def make_safe(self) -> None:
        """Open the relay and check that it reads open; raises InstrumentError if not."""
        self.open()
        if not self.is_open():
            raise InstrumentError(f"{self.name}: relay {self.channel} still reads closed after ROUTe:OPEN")

    def close(self) -> None:
        """Release the transport and the attached monitor's (does not make safe)."""
        try:
            self._transport.close()
        finally:
            if self._monitor_close is not None:
                self._monitor_close()
