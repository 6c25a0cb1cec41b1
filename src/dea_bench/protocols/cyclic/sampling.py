"""When a wave's frames are taken: at known phases, timed within each cycle or stroboscopic.

A camera needs `frame_s` of bench time per frame. When a cycle's `n` phases are at least
that far apart (T / n >= frame_s), the frames are timed grabs at phases (j + 1/2) / n of
each measured cycle. Faster waves are sampled stroboscopically: one frame every m T + T / n
(m the fewest whole periods that leave the camera its frame time), so successive frames
step through the phases by 1 / n and n frames, spanning n (m T + T / n) of bench time, make
one equivalent cycle. Either way every frame's phase is known from the bench time it was
taken at, and the half-phase offset keeps frames off a square's edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dea_bench.drivers.hv_output import Wave


@dataclass(frozen=True)
class FramePlan:
    """The frames of one wave: their bench times (s), how they sample it, and how they group into cycles."""

    times_s: list[float]
    mode: str  # "timed" or "stroboscopic"
    frames_per_cycle: int
    spacing_s: float  # between consecutive frames of one measured cycle
    periods_per_frame: int  # whole periods skipped between frames (stroboscopic), else 0

    def describe(self) -> str:
        """One line for the plan and the record."""
        if self.mode == "timed":
            return (
                f"timed grabs: {self.frames_per_cycle} phases per measured cycle, {self.spacing_s * 1e3:.1f} ms apart"
            )
        return (
            f"stroboscopic: one frame every {self.periods_per_frame} period(s) + 1/{self.frames_per_cycle} "
            f"({self.spacing_s:.4g} s), {self.frames_per_cycle} frames per equivalent cycle"
        )


def plan_frames(wave: Wave, start_s: float, frame_s: float, frames_per_cycle: int, measure_every: int = 1) -> FramePlan:
    """The frames of `wave` triggered at `start_s` (s) with a camera needing `frame_s` (s) a frame."""
    assert wave.cycles is not None, "a measured wave is a burst of known length"
    period_s, n = wave.period_s, frames_per_cycle
    end_s = start_s + wave.cycles * period_s
    if period_s / n >= frame_s:
        times = [
            start_s + (cycle + (j + 0.5) / n) * period_s
            for cycle in range(0, wave.cycles, measure_every)
            for j in range(n)
        ]
        return FramePlan(times, "timed", n, period_s / n, 0)
    periods = max(1, math.ceil((frame_s - period_s / n) / period_s))
    spacing_s = periods * period_s + period_s / n
    times = []
    group_s = n * spacing_s
    group = 0
    while True:
        first_s = start_s + group * measure_every * group_s + 0.5 * period_s / n
        if first_s + (n - 1) * spacing_s >= end_s:
            break
        times += [first_s + j * spacing_s for j in range(n)]
        group += 1
    return FramePlan(times, "stroboscopic", n, spacing_s, periods)


def phase_of(wave: Wave, start_s: float, t_s: float) -> tuple[int, float]:
    """(cycle index, phase in [0, 1)) of bench time `t_s` in `wave` triggered at `start_s`."""
    cycles = (t_s - start_s) * wave.frequency_hz
    whole = math.floor(cycles)
    return whole, cycles - whole
