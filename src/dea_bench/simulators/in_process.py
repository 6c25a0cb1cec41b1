"""An in-process transport to a simulated instrument: the same lines, the same fault gate, no socket.

For the watchdog of a dry run on the virtual clock: it reads the meter at every 5 ms
of bench time, and on a virtual clock a round trip through TCP and pyvisa-py (0.15 to
0.3 ms of wall time) costs the run its speed while adding nothing to what happens in
bench time (a virtual clock does not move during a query). The driver above it sends
the same SCPI text to the same simulated instrument session, through the same fault
gate: a timeout fault is a timeout here too, garbled replies are garbled. The step
loop's own sessions, and every session on the real clock, stay on the real stacks.
"""

from __future__ import annotations

import logging

from dea_bench.core.errors import InstrumentError, InstrumentTimeout
from dea_bench.drivers.transport import BaseTransport
from dea_bench.simulators.serial_server import LineGate, LineHandler

log = logging.getLogger("dea_bench.drivers.transport")  # the messages a real transport logs, under its name


class InProcessTransport(BaseTransport):
    """A `Transport` that hands each line to `handler.handle_line` through `gate`."""

    def __init__(self, handler: LineHandler, gate: LineGate | None, name: str, timeout_s: float) -> None:
        super().__init__(name, timeout_s)
        self._handler = handler
        self._gate = gate
        self._replies: list[str] = []

    def query(self, message: str) -> str:
        """Send `message` and return its reply: write and read in one call (the watchdog's
        scan, 200 times a second), with the base class's errors and DEBUG lines. A reply
        left unread by an earlier `write` is dropped first, as the serial transport flushes
        stale input."""
        if self._closed:
            self._require_open(message)  # raises, with the base class's message
        self._last_command = message
        self._replies.clear()
        debug = log.isEnabledFor(logging.DEBUG)
        if debug:
            log.debug("%s <- %r", self.name, message)
        try:
            reply = self._exchange(message)
        except OSError as exc:
            raise InstrumentError(f"{self.name}: link failed sending {message!r}: {exc}") from exc
        if reply is None:
            raise InstrumentTimeout(f"{self.name}: no reply to {message!r} within {self.timeout_s} s")
        if debug:
            log.debug("%s -> %r", self.name, reply)
        return reply

    def _write(self, message: str) -> None:
        reply = self._exchange(message)
        if reply is not None:
            self._replies.append(reply)

    def _exchange(self, message: str) -> str | None:
        """Hand `message` through the gate to the instrument; its reply, or None (no reply, or a
        hung instrument, which neither acts nor answers); OSError for a dropped connection."""
        gate = self._gate
        if gate is not None:
            refusal = gate.admit()
            if refusal == "disconnected":
                raise OSError("the simulated instrument dropped the connection")
            if refusal == "timed_out":
                return None
        reply = self._handler.handle_line(message)
        if reply is not None and gate is not None:
            reply = gate.filter_reply(reply)
        return reply

    def _read(self) -> str:
        if not self._replies:
            raise TimeoutError  # no reply: what a real session sees after its timeout
        return self._replies.pop(0)

    def _close(self) -> None:
        self._replies.clear()
