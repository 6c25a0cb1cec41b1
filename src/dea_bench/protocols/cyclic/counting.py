"""Cycles completed and time at voltage, counted from the bench time of a wave's trigger.

Counts are Python integers (no 16-bit or 32-bit counter to overflow: a lifetime test of
10^9 cycles counts as exactly as one of 10), computed from the elapsed bench time rather
than incremented, so a missed poll loses nothing. Time at voltage is the time the
expected output spends within `PEAK_BAND` of the step's peak: for a wave, the in-band
fraction of one cycle (sampled finely once) times the whole cycles, plus the part of the
cycle under way; for a DC hold, the time since the ramp reached the band. Pauses (HV off)
are outside every wave and hold, so they never count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from dea_bench.drivers.hv_output import Wave

# "At voltage": within this fraction of the peak (a square's top, a sine's crest).
PEAK_BAND = 0.05
# Samples of one cycle for its in-band fraction (a slewed square's edges resolved to 1e-4).
CYCLE_SAMPLES = 10_000


def in_band_s(wave: Wave, since_s: float, band: float = PEAK_BAND) -> float:
    """Time within `band` of the peak in the first `since_s` of one cycle of `wave`, s."""
    if since_s <= 0.0:
        return 0.0
    samples = max(2, math.ceil(CYCLE_SAMPLES * min(since_s / wave.period_s, 1.0)))
    t_s = (np.arange(samples) + 0.5) * (since_s / samples)
    one = replace(wave, cycles=None)  # the cycle's own shape, not the burst's end
    inside = one.level_v(t_s) >= (1.0 - band) * wave.high_v
    return float(np.count_nonzero(inside)) * since_s / samples


@dataclass
class WaveCount:
    """The cycles and time at voltage of one wave triggered at `start_s` (bench time, s)."""

    wave: Wave
    start_s: float
    band: float = PEAK_BAND
    _per_cycle_s: float = field(init=False)

    def __post_init__(self) -> None:
        self._per_cycle_s = in_band_s(self.wave, self.wave.period_s, self.band)

    def cycles_at(self, t_s: float) -> int:
        """Whole cycles completed by bench time `t_s` (at most the burst's)."""
        elapsed = (t_s - self.start_s) * self.wave.frequency_hz
        done = max(0, math.floor(elapsed + 1e-9))  # a sample exactly at a cycle's end counts it
        return done if self.wave.cycles is None else min(done, self.wave.cycles)

    def time_at_voltage_s(self, t_s: float) -> float:
        """Time within the band of the peak by bench time `t_s`, s."""
        whole = self.cycles_at(t_s)
        partial_s = 0.0
        if self.wave.cycles is None or whole < self.wave.cycles:
            partial_s = max(0.0, t_s - self.start_s - whole * self.wave.period_s)
        return whole * self._per_cycle_s + in_band_s(self.wave, min(partial_s, self.wave.period_s), self.band)


@dataclass
class HoldCount:
    """The time at voltage of a DC hold at `level_v`, reached (within the band) at `reached_s`."""

    level_v: float
    reached_s: float

    def time_at_voltage_s(self, t_s: float) -> float:
        """Time at the hold's level by bench time `t_s`, s (none for a hold at 0 V: a recovery)."""
        return max(0.0, t_s - self.reached_s) if self.level_v > 0.0 else 0.0


@dataclass
class RunCount:
    """A run's totals over its steps: cycles and time at voltage, with the step under way."""

    cycles_done: int = 0
    time_done_s: float = 0.0
    current: WaveCount | HoldCount | None = None

    def start(self, count: WaveCount | HoldCount) -> None:
        """A wave or a hold begins (the last one must have been closed)."""
        self.current = count

    def close(self, t_s: float) -> None:
        """The step under way ends at bench time `t_s` (its counts join the totals)."""
        cycles, time_s = self._current(t_s)
        self.cycles_done += cycles
        self.time_done_s += time_s
        self.current = None

    def _current(self, t_s: float) -> tuple[int, float]:
        count = self.current
        if count is None:
            return 0, 0.0
        cycles = count.cycles_at(t_s) if isinstance(count, WaveCount) else 0
        return cycles, count.time_at_voltage_s(t_s)

    def totals(self, t_s: float) -> tuple[int, float]:
        """(cycles, time at voltage s) by bench time `t_s`, the step under way included."""
        cycles, time_s = self._current(t_s)
        return self.cycles_done + cycles, self.time_done_s + time_s
