"""What `check` (and `run`, before it energizes) says about the watchdog of a bench file.

- Without a current monitor the watchdog cannot see a breakdown's current: refused unless
  the bench file says `allow_no_current_monitor = true`.
- On a real clock the watchdog samples in a thread, so its meter session must answer at
  `watchdog_rate_hz`: the achievable rate is measured on a session of its own (both
  monitors, as the watchdog reads them; nothing is energized) and a rate it cannot
  sustain is refused with the figure. On the virtual clock a sample costs no bench time.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from dea_bench.core.errors import InstrumentError
from dea_bench.safety.watchdog import WatchdogSessions

log = logging.getLogger(__name__)

RATE_SAMPLES = 40  # samples timed to measure the achievable rate ...
RATE_MAX_S = 1.0  # ... or fewer, when they take longer than this (wall time)


@dataclass(frozen=True)
class RateMeasurement:
    """The watchdog's achievable sample rate on its own meter session: n samples in seconds (wall)."""

    samples: int
    seconds: float

    @property
    def achievable_hz(self) -> float:
        """Samples per second of wall time."""
        return self.samples / self.seconds if self.seconds > 0 else float("inf")


def current_monitor_problems(config: Any) -> tuple[list[str], list[str]]:
    """Return (problems, notes) about a bench file's current monitor (a BenchConfig; anything
    without `allow_no_current_monitor`, such as a test double, has none)."""
    allow = getattr(config, "allow_no_current_monitor", None)
    if allow is None:
        return [], []
    amplifier = config.amplifier
    if amplifier.current_monitor is not None and config.meter is not None:
        return [], []
    what = (
        "the bench has no current monitor ([amplifier.current_monitor] read by a [meter]): the watchdog "
        "cannot detect a breakdown by its current"
    )
    if allow:
        return [], [f"{what} (allowed by allow_no_current_monitor = true)"]
    return [f"{what}; fit one, or set allow_no_current_monitor = true in the bench file to energize without it"], []


def measure_rate(sessions: WatchdogSessions, samples: int = RATE_SAMPLES, max_s: float = RATE_MAX_S) -> RateMeasurement:
    """Time up to `samples` watchdog reads (fewer if they take longer than `max_s`), wall time."""
    sessions.read()  # the first read of a session may set things up: not timed
    start = time.perf_counter()
    count = 0
    while count < samples:
        sessions.read()
        count += 1
        if time.perf_counter() - start > max_s:
            break
    return RateMeasurement(count, time.perf_counter() - start)


def rate_problems(rate_hz: float, measurement: RateMeasurement) -> list[str]:
    """Refuse a watchdog rate the measured session cannot sustain."""
    achievable = measurement.achievable_hz
    if achievable >= rate_hz:
        return []
    return [
        f"watchdog_rate_hz = {rate_hz:g} Hz: the watchdog's meter session sustains only {achievable:.0f} Hz "
        f"(measured: {measurement.samples} samples of the monitors in {measurement.seconds * 1e3:.0f} ms); "
        "lower watchdog_rate_hz or read the monitors with a faster meter or DAQ"
    ]


def runs_on_real_clock(config: Any, realtime: bool = False) -> bool:
    """True when a run on this bench file samples the watchdog in a thread (a real bench, or realtime)."""
    simulation = getattr(config, "simulation", None)
    return simulation is None or realtime or bool(simulation.realtime)


def watchdog_rate_check(config: Any, open_sessions: Any = None) -> tuple[list[str], list[str]]:
    """Return (problems, notes) about the watchdog's rate on the bench file `config`.

    On a real clock the rate is measured: on a simulated bench its simulators are started
    for it; `open_sessions()` (tests) replaces how the sessions are opened.
    """
    rate_hz = float(config.watchdog_rate_hz)
    if not runs_on_real_clock(config):
        return [], [f"watchdog: {rate_hz:g} Hz of bench time (virtual clock: a sample costs no bench time)"]
    sim = None
    sessions = None
    try:
        if open_sessions is not None:
            sessions = open_sessions()
        else:
            sessions, sim = _open_for_check(config)
        if sessions is None:
            return [], ["watchdog: no monitor to sample"]
        measurement = measure_rate(sessions)
    except InstrumentError as exc:
        return [f"watchdog: its sample rate could not be measured (nothing was energized): {exc}"], []
    finally:
        if sessions is not None:
            sessions.close()
        if sim is not None:
            sim.stop()
    notes = [
        f"watchdog: {rate_hz:g} Hz; its meter session sustains {measurement.achievable_hz:.0f} Hz "
        f"(measured over {measurement.samples} samples)"
    ]
    return rate_problems(rate_hz, measurement), notes


def _open_for_check(config: Any) -> tuple[WatchdogSessions | None, Any]:
    """Open the watchdog's sessions on the bench file's instruments (its simulators first, if simulated)."""
    from dea_bench.core.clock import RealClock
    from dea_bench.safety.watchdog_sessions import open_watchdog_sessions

    addresses: dict[str, str | None] = {
        "function_generator": config.function_generator.address,
        "meter": config.meter.address if config.meter else None,
        "interlock": config.interlock.address if config.interlock else None,
    }
    sim = None
    if config.simulation is not None:
        from dea_bench.simulators import start_simulated_bench

        sim = start_simulated_bench(config, RealClock())
        addresses.update(sim.addresses)
    try:
        return open_watchdog_sessions(config, addresses, config.amplifier.settings()), sim
    except BaseException:
        if sim is not None:
            sim.stop()
        raise
