"""Switching a run's HV between DC and a periodic wave, always through 0 V with the output settled.

The guard (`dea_bench.safety.guard.BenchGuard`) owns the HV; these are the steps a cyclic
step takes on it:

- `start_wave(guard, wave)`: ramp to 0 V, output off, wait until the voltage monitor reads
  the output discharged (abort `hv_not_settled` if it does not within the amplifier's
  hv_off_timeout), program the wave (the driver goes through output off and DC 0 V
  itself, and reads every setting back), start the watchdog expecting the wave at rest,
  switch on, trigger the burst; the poll and the watchdog follow the wave from the bench
  time of the trigger;
- `end_wave(guard)`: output off once the burst has ended (the wave rests at its low level),
  settled, then back to DC 0 V (the generator configured anew: load setting, limits);
- `check_configuration(guard)`: read the generator's whole configuration back; a
  difference (a generator reset mid-test: 50 ohm, limits gone, output off) aborts
  `instrument_reset` with the HV off. The driver then stays unconfigured, so nothing, not
  even a reconnect, switches the output on again in this run.

A real AFG changes shape at once with the output on, at the running phase and with the
old levels (a held DC level followed by a square is a square around that level): hence
never a switch with the output on.
"""

from __future__ import annotations

import logging
from typing import Any

from dea_bench.core.errors import InstrumentError
from dea_bench.drivers.hv_output import Wave
from dea_bench.safety.guard import INSTRUMENT_RESET

log = logging.getLogger(__name__)

# How often the settle wait reads the voltage monitor, s of bench time.
SETTLE_POLL_S = 0.02


def await_output_settled(guard: Any) -> float | None:
    """Wait until the voltage monitor reads at most the amplifier's hv_off_threshold (V),
    polling every SETTLE_POLL_S; abort `hv_not_settled` after its hv_off_timeout. Return the
    last reading, V (None: no voltage monitor, the discharge time is waited instead)."""
    amplifier = guard.bench.amplifier
    settings = amplifier.settings
    deadline_s = guard.now() + settings.hv_off_timeout_s
    while True:
        monitor_v = guard.call("voltage monitor", amplifier.measured_voltage_v)
        if monitor_v is None:
            guard.sleep(settings.hv_off_timeout_s)
            return None
        if monitor_v <= settings.hv_off_threshold_v:
            return float(monitor_v)
        if guard.now() >= deadline_s:
            guard.abort(
                "hv_not_settled",
                f"the output still reads {monitor_v:.0f} V {settings.hv_off_timeout_s:g} s after output off "
                f"(threshold {settings.hv_off_threshold_v:g} V): no change of waveform with HV on",
            )
        guard.sleep(SETTLE_POLL_S)


def start_wave(guard: Any, wave: Wave) -> float:
    """Go from DC to `wave` through 0 V (see the module docstring); return the bench time, s,
    at which its burst was triggered."""
    amplifier = guard.bench.amplifier
    guard.ramp_to(0.0)
    guard.disable()
    settled_v = await_output_settled(guard)
    guard.call("amplifier", amplifier.set_waveform, wave)
    guard.setpoint_v = wave.high_v
    guard.event(
        "wave_programmed",
        shape=wave.shape,
        low_v=wave.low_v,
        high_v=wave.high_v,
        frequency_hz=wave.frequency_hz,
        duty=wave.duty,
        symmetry=wave.symmetry,
        cycles=wave.cycles,
        settled_v=settled_v,
    )
    guard.enable(wave)
    guard.poll()
    guard.call("amplifier", amplifier.trigger)
    start_s = guard.now()
    if guard.watchdog is not None:
        guard.watchdog.wave_started(start_s)
    else:
        guard.output.start_wave(start_s)
    guard.event("wave_started", start_s=start_s)
    return start_s


def end_wave(guard: Any) -> None:
    """After the burst: output off, settled, back to DC 0 V (the generator configured anew)."""
    amplifier = guard.bench.amplifier
    guard.disable()
    await_output_settled(guard)
    guard.call("amplifier", amplifier.configure)
    guard.setpoint_v = 0.0
    guard.output.set(0.0, guard.now())
    guard.event("wave_ended")


def check_configuration(guard: Any) -> None:
    """Read the generator's configuration back; abort `instrument_reset` (HV off) on any difference."""
    verify = getattr(guard.bench.amplifier, "verify_configuration", None)
    if verify is None:
        return
    try:
        verify()
    except InstrumentError as exc:
        guard.abort(INSTRUMENT_RESET, f"{exc}")
