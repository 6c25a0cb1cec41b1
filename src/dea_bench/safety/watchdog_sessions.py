"""The watchdog's own instrument sessions on a bench: a second meter session, a second generator one.

The step loop's sessions are busy with its own calls (a ramp increment, a poll, a
retried timeout); the watchdog must never wait for them, nor share a session across
threads. So it opens its own: the meter (both monitors in one scan), the generator
(output off and level 0 in two writes, then the output state read back, which also
proves the writes were taken), and, when the bench has one, the interlock relay (opened
when the generator's own HV off does not read back off). A real bench needs instruments
that accept a second session (LAN SCPI sockets and VXI-11 do; check a USB one).
"""

from __future__ import annotations

import logging
from typing import Any

from dea_bench.core.errors import InstrumentError
from dea_bench.drivers.function_generator import AFG3000
from dea_bench.drivers.hv_amplifier import AmplifierSettings, read_monitors
from dea_bench.drivers.interlock import RelayInterlock
from dea_bench.drivers.meter import ScpiMeter
from dea_bench.drivers.transport import SAFETY_POOL, Transport, open_visa

log = logging.getLogger(__name__)


class BenchWatchdogSessions:
    """The watchdog's meter, generator and (optional) interlock sessions (`watchdog.WatchdogSessions`)."""

    def __init__(
        self,
        meter: ScpiMeter,
        generator: AFG3000,
        interlock: RelayInterlock | None,
        settings: AmplifierSettings,
        timeout_s: float,
        addresses: dict[str, str | None],
    ) -> None:
        self.meter = meter
        self.generator = generator
        self.interlock = interlock
        self.timeout_s = timeout_s
        self._addresses = addresses
        self._voltage = settings.voltage_monitor
        self._current = settings.current_monitor
        self._channels = [m.channel for m in (self._voltage, self._current) if m is not None]

    def read(self) -> tuple[float | None, float | None]:
        """Read (voltage monitor V, current A) in one scan of the meter."""
        return read_monitors(self.meter, self._voltage, self._current)

    def trip(self) -> str:
        """Output off and level 0 at once on the watchdog's generator session, read back; the
        interlock if that does not read back off. Raise InstrumentError when neither does."""
        problems = []
        try:
            self.generator.output_off()
            self.generator.zero_level()
            if not self.generator.output_enabled():
                return "generator output reads off (watchdog session)"
            problems.append("the generator's output still reads on")
        except InstrumentError as exc:
            problems.append(f"generator: {exc}")
        if self.interlock is not None:
            try:
                self.interlock.open()
                if self.interlock.is_open():
                    return f"interlock reads open (watchdog session; {'; '.join(problems)})"
                problems.append("the interlock still reads closed")
            except InstrumentError as exc:
                problems.append(f"interlock: {exc}")
        raise InstrumentError("watchdog HV off not read back: " + "; ".join(problems))

    def check_trip_path(self) -> None:
        """Ask the generator session (and the relay's) for its state: InstrumentError when one
        does not answer. The watchdog asks once a second: its HV off must not be found dead
        only when it is needed."""
        self.generator.output_enabled()
        if self.interlock is not None:
            self.interlock.is_open()

    def describe(self) -> dict[str, Any]:
        """The sessions' addresses and the meter channels scanned."""
        return {
            "meter": self._addresses.get("meter"),
            "function_generator": self._addresses.get("function_generator"),
            "interlock": self._addresses.get("interlock") if self.interlock is not None else None,
            "channels": self._channels,
        }

    def close(self) -> None:
        """Close every session (each guarded)."""
        for device in (self.meter, self.generator, self.interlock):
            if device is None:
                continue
            try:
                device.close()
            except Exception as exc:  # keep closing the others
                log.warning("watchdog: closing a session failed: %s", exc)


def open_watchdog_sessions(
    config: Any,
    addresses: dict[str, str | None],
    settings: AmplifierSettings,
    meter_transport: Transport | None = None,
) -> BenchWatchdogSessions | None:
    """Open the watchdog's sessions for a bench `config`; None without a meter or any monitor.

    `meter_transport`: an already open link to the meter for the watchdog's samples (a
    simulated bench on the virtual clock passes an in-process one); None opens a VISA
    session at the meter's address.
    """
    meter_config = getattr(config, "meter", None)
    if meter_config is None or (settings.voltage_monitor is None and settings.current_monitor is None):
        return None
    opened: list[Any] = []

    def session(role: str, section: Any) -> Transport:
        """A VISA session of the watchdog's own at `role`'s address, with its section's settings."""
        return open_visa(
            addresses.get(role) or "",
            name=f"watchdog {role.split('_')[-1]}",
            visa_library=section.visa_library,
            timeout_s=section.timeout_s,
            pool=SAFETY_POOL,  # not the step loop's ResourceManager: closing that leaves these open
        )

    try:
        meter = ScpiMeter(meter_transport or session("meter", meter_config), name="watchdog meter")
        opened.append(meter)
        fg = config.function_generator
        generator = AFG3000(session("function_generator", fg), channel=fg.channel, name="watchdog generator")
        opened.append(generator)
        interlock = None
        if getattr(config, "interlock", None) is not None:
            ic = config.interlock
            interlock = RelayInterlock(session("interlock", ic), channel=ic.channel, name="watchdog interlock")
            opened.append(interlock)
    except BaseException:
        for device in opened:
            try:
                device.close()
            except Exception:  # already failing: the open's error is the one to report
                log.warning("watchdog: closing a session after a failed open failed")
        raise
    return BenchWatchdogSessions(meter, generator, interlock, settings, meter_config.timeout_s, addresses)
