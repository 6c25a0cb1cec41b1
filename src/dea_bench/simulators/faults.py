"""Fault injection for the simulated bench: when each `[[simulation.faults]]` fires, and what it does.

Triggers: `after_s` (bench time since the plant started), `at_voltage` (the true HV output
reaches it), `after_commands` (the instrument has received that many commands, one line
or one camera grab each; the fault acts from the next one on). Effects:

- breakdown: discharge spike over the current limit, HV collapses, the membrane ruptures;
- leak: the pressure at the membrane falls at `leak_rate_pa_per_s`;
- rupture: the membrane blows out, then there is no dome (and no pressure);
- timeout: the instrument neither acts on nor answers anything any more;
- garbled: the next `garbled_replies` replies are corrupted (truncated, junk appended);
- camera_loss: the camera delivers no more frames;
- camera_bump: the camera is knocked or refocused: its frames from then on show the scene
  `camera_zoom` x as large and `camera_shift_px` lower (the vision's scale and rim move);
- serial_disconnect: the serial server drops the connection and refuses new ones;
- reset: the function generator reverts to its *RST defaults (50 ohm, 1 MHz sine, output
  off) as after a power glitch: the plant sees the output off at once, the instrument
  applies the rest before it handles its next command (`take_reset`).

The injector decides *when* a fault fires and keeps the instrument-side fault state
(timed out, garbled, disconnected, camera lost); it never touches the plant. The plant
asks it what is due (`check_plant`, `count_command` return the faults that fired) and
applies the ones that act on the physics (breakdown, rupture, leak) itself. The injector
shares the plant's lock; its methods are called with it held or take it.
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING, Protocol

from dea_bench.simulators.config import FaultSpec

if TYPE_CHECKING:
    from dea_bench.simulators.plant import Plant

log = logging.getLogger(__name__)

GARBLE_JUNK = "#?~"  # printable, so a client's decoder works and its parser must object


class Droppable(Protocol):
    def drop_connections(self) -> None: ...


def garble(reply: str) -> str:
    """Corrupt a reply the way a bad line does: keep the first half, append junk."""
    return reply[: len(reply) // 2] + GARBLE_JUNK


class FaultInjector:
    """Holds every configured fault, fires each once, and keeps the resulting fault state."""

    def __init__(self, specs: list[FaultSpec], lock: threading.RLock, start_s: float) -> None:
        self._lock = lock
        self._start_s = start_s
        self._armed: list[FaultSpec] = list(specs)
        self.fired: list[tuple[float, FaultSpec]] = []
        self._commands: dict[str, int] = {}
        self._timed_out: set[str] = set()
        self._disconnected: set[str] = set()
        self._garble_left: dict[str, int] = {}
        self._camera_lost = False
        self._camera_view = (1.0, 0.0)  # (zoom, shift px) of the camera_bump faults fired so far
        self._reset_pending: set[str] = set()
        self._servers: dict[str, Droppable] = {}

    # ---- triggers ---------------------------------------------------------------------
    def due_times(self) -> list[float]:
        """Return the absolute bench times (s) of armed after_s faults (for the integrator)."""
        if not self._armed:
            return []
        return [self._start_s + spec.after_s for spec in self._armed if spec.after_s is not None]

    def check_plant(self, t_s: float, hv_output_v: float) -> list[FaultSpec]:
        """Fire the armed faults whose after_s or at_voltage trigger is met at bench time `t_s`.

        Returns the faults that fired (the plant applies breakdown, rupture and leak, and
        logs them all). Called with the plant's lock held.
        """
        if not self._armed:
            return []
        due = []
        for spec in list(self._armed):
            if spec.after_s is not None and t_s - self._start_s >= spec.after_s - 1e-12:
                due.append(spec)
            elif spec.at_voltage is not None and hv_output_v >= spec.at_voltage:
                due.append(spec)
        for spec in due:
            self._fire(spec, t_s)
        return due

    def count_command(self, instrument: str, t_s: float) -> list[FaultSpec]:
        """Count one command to `instrument` at `t_s`; fire its after_commands faults that are due.

        Returns the faults that fired.
        """
        with self._lock:
            count = self._commands.get(instrument, 0) + 1
            self._commands[instrument] = count
            if not self._armed:  # the usual case: nothing left to fire
                return []
            due = [
                spec
                for spec in self._armed
                if spec.after_commands is not None and spec.instrument == instrument and count > spec.after_commands
            ]
            for spec in due:
                self._fire(spec, t_s)
            return due

    def _fire(self, spec: FaultSpec, t_s: float) -> None:
        """Disarm and record `spec`; set the instrument-side state of the kinds that have one."""
        self._armed.remove(spec)
        self.fired.append((t_s, spec))
        log.info("fault fires: %s (%s)", spec.kind, spec.trigger)
        target = spec.target
        if spec.kind == "timeout":
            self._timed_out.add(target or "")
        elif spec.kind == "garbled":
            key = target or ""
            self._garble_left[key] = self._garble_left.get(key, 0) + spec.garbled_replies
        elif spec.kind == "camera_loss":
            self._camera_lost = True
        elif spec.kind == "camera_bump":
            zoom, shift_px = self._camera_view
            self._camera_view = (zoom * (spec.camera_zoom or 1.0), shift_px + (spec.camera_shift_px or 0.0))
        elif spec.kind == "reset":
            self._reset_pending.add(target or "function_generator")
        elif spec.kind == "serial_disconnect":
            self._disconnected.add(target or "")
            server = self._servers.get(target or "")
            if server is not None:
                server.drop_connections()

    # ---- state the instruments ask for -------------------------------------------------
    def register_server(self, instrument: str, server: Droppable) -> None:
        """Let a serial_disconnect fault drop `server`'s connections when it fires."""
        self._servers[instrument] = server

    def refusal(self, instrument: str) -> str | None:
        """Return "disconnected" or "timed_out" for an instrument that gets no answer, else None."""
        if not (self._disconnected or self._timed_out):  # no such fault has fired (a set's truth: atomic)
            return None
        with self._lock:
            if instrument in self._disconnected:
                return "disconnected"
            return "timed_out" if instrument in self._timed_out else None

    def disconnected(self, instrument: str) -> bool:
        with self._lock:
            return instrument in self._disconnected

    def take_garble(self, instrument: str) -> bool:
        """Return True (and use it up) if the next reply of `instrument` is to be garbled."""
        if not self._garble_left:  # no garbled fault has fired
            return False
        with self._lock:
            left = self._garble_left.get(instrument, 0)
            if left <= 0:
                return False
            self._garble_left[instrument] = left - 1
            return True

    def take_reset(self, instrument: str) -> bool:
        """Return True (once) if a reset fault has fired on `instrument` since the last call."""
        if not self._reset_pending:  # no reset has fired (a set's truth: atomic)
            return False
        with self._lock:
            if instrument not in self._reset_pending:
                return False
            self._reset_pending.discard(instrument)
            return True

    @property
    def camera_lost(self) -> bool:
        with self._lock:
            return self._camera_lost

    @property
    def camera_view(self) -> tuple[float, float]:
        """The camera's (zoom, shift px) after the camera_bump faults that fired: (1, 0) unbumped."""
        with self._lock:
            return self._camera_view


class InstrumentGate:
    """One instrument's view of the faults, as `serial_server` sessions use it."""

    def __init__(self, plant: Plant, instrument: str) -> None:
        self._plant = plant
        self._injector = plant.faults
        self.instrument = instrument

    def admit(self) -> str | None:
        """Bring the plant up to now (real clock), count this command, and return why it gets
        no answer: "disconnected", "timed_out", or None (one look at the faults for both)."""
        self._plant.count_command(self.instrument)
        return self._injector.refusal(self.instrument)

    def disconnected(self) -> bool:
        return self._injector.disconnected(self.instrument)

    def filter_reply(self, reply: str) -> str:
        return garble(reply) if self._injector.take_garble(self.instrument) else reply
