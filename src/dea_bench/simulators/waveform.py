"""What a generator channel puts out, as a function of bench time: the plant samples it.

`Waveform` holds a channel's programmed waveform (shape, frequency, amplitude, offset,
phase, polarity, pulse duty, ramp symmetry, burst). `level_v(t_s, origin_s, step_s)` is
the programmed level at bench time `t_s` (the load-setting factor is the plant's business),
with the waveform's phase counted from `origin_s`. A waveform too fast for the plant's
integration step `step_s` is given by its mean over a cycle: an amplifier whose bandwidth
and slew rate sit far below the generator's frequency passes only that mean, and the
plant then integrates in steps it can afford.

Shapes modelled: SIN, SQU, PULS, RAMP (closed forms); PRN (noise) drives at its mean, the
offset, since a 25 MHz-wide noise averages out in any HV amplifier; every other built-in
or user shape drives at its peak, offset + amplitude / 2, the safe side of not knowing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# A waveform is resolved with at least this many plant steps per cycle ...
STEPS_PER_CYCLE = 32
# ... and never with steps below this, s (faster waveforms act through their cycle mean).
MIN_STEP_S = 2.5e-4
RESOLVED_SHAPES = ("SIN", "SQU", "PULS", "RAMP")


def unit_shape(shape: str, cycle_fraction: float, duty: float = 0.5, symmetry: float = 1.0) -> float:
    """The shape's normalised value in [-1, 1] at `cycle_fraction` in [0, 1) of its period.

    SIN starts at 0 rising; SQU and PULS are high (+1) for the first `duty` of the period;
    RAMP rises from -1 to +1 over the first `symmetry` of the period and falls back over
    the rest (symmetry 1: a sawtooth, 0.5: a triangle).
    """
    x = cycle_fraction % 1.0
    if shape == "SIN":
        return math.sin(2.0 * math.pi * x)
    if shape == "SQU":
        return 1.0 if x < 0.5 else -1.0
    if shape == "PULS":
        return 1.0 if x < duty else -1.0
    if shape == "RAMP":
        if symmetry > 0.0 and x < symmetry:
            return -1.0 + 2.0 * x / symmetry
        return 1.0 - 2.0 * (x - symmetry) / (1.0 - symmetry) if symmetry < 1.0 else -1.0
    raise ValueError(f"no closed form for shape {shape!r}")


def cycle_mean(shape: str, duty: float = 0.5) -> float:
    """The normalised shape's mean over one period (0 for SIN, SQU, RAMP; 2 duty - 1 for PULS)."""
    return 2.0 * duty - 1.0 if shape == "PULS" else 0.0


@dataclass(frozen=True)
class Waveform:
    """One channel's programmed output (V as programmed, before the load-setting factor)."""

    shape: str
    frequency_hz: float
    amplitude_vpp: float
    offset_v: float
    phase_rad: float = 0.0
    duty: float = 0.5  # PULS: fraction of the period at the high level
    symmetry: float = 1.0  # RAMP: fraction of the period rising
    inverted: bool = False  # OUTPut:POLarity INVerted: mirrored about the offset
    burst_cycles: float | None = None  # None: continuous; else cycles per trigger (inf allowed)
    burst_timer_s: float | None = None  # internal trigger period; None: manual triggers only
    burst_delay_s: float = 0.0
    trigger_s: float | None = None  # bench time of the last manual trigger (*TRG), if any
    # Bench time at which the generator's phase accumulator was at 0 (a continuous
    # waveform keeps running through a change of shape, levels or duty); None: the plant
    # counts the phase from the change (bursts, and callers that do not say).
    origin_s: float | None = None

    @property
    def time_varying(self) -> bool:
        """True when the level changes with time (a resolved periodic shape)."""
        return self.shape in RESOLVED_SHAPES and self.amplitude_vpp > 0.0

    def changes_with_time(self, max_step_s: float) -> bool:
        """True when the level the plant sees changes with time at steps of `max_step_s` or
        finer (a waveform acting through its cycle mean is constant, unless it bursts)."""
        if not self.time_varying:
            return False
        return self.burst_cycles is not None or self.frequency_hz * self.step_s(max_step_s) <= 1.0 / 8.0

    def step_s(self, max_step_s: float) -> float:
        """The plant step that resolves this waveform, s (at most `max_step_s`)."""
        if not self.time_varying:
            return max_step_s
        step = 1.0 / (STEPS_PER_CYCLE * self.frequency_hz)
        return min(max_step_s, step) if step >= MIN_STEP_S else max_step_s

    def peak_v(self) -> float:
        """The highest level the channel can put out, V."""
        return self.offset_v + 0.5 * self.amplitude_vpp

    def level_v(self, t_s: float, origin_s: float, step_s: float) -> float:
        """The programmed level at bench time `t_s`, V; phase counted from `origin_s`."""
        if self.shape == "PRN":
            return self.offset_v
        if self.shape not in RESOLVED_SHAPES:
            return self.peak_v()
        half = 0.5 * self.amplitude_vpp * (-1.0 if self.inverted else 1.0)
        start = self.phase_rad / (2.0 * math.pi)
        since = self._burst_time_s(t_s, origin_s)
        if since is None:  # between bursts the channel rests at its start level
            idle = -1.0 if self.shape == "PULS" else unit_shape(self.shape, start, self.duty, self.symmetry)
            return self.offset_v + half * idle
        if self.frequency_hz * step_s > 1.0 / 8.0:  # too fast for the plant's step
            return self.offset_v + half * cycle_mean(self.shape, self.duty)
        u = unit_shape(self.shape, self.frequency_hz * since + start, self.duty, self.symmetry)
        return self.offset_v + half * u

    def _burst_time_s(self, t_s: float, origin_s: float) -> float | None:
        """Time into the running waveform, s; None while a burst waits for its trigger."""
        if self.burst_cycles is None:
            return t_s - origin_s
        length_s = self.burst_cycles / self.frequency_hz
        starts = []
        if self.burst_timer_s is not None and t_s >= origin_s:
            starts.append(origin_s + math.floor((t_s - origin_s) / self.burst_timer_s) * self.burst_timer_s)
        if self.trigger_s is not None and t_s >= self.trigger_s:
            starts.append(self.trigger_s)
        for start_s in sorted(starts, reverse=True):
            since = t_s - start_s - self.burst_delay_s
            if 0.0 <= since < length_s:
                return since
        return None
