"""A cyclic step in a few numbers: per-cycle amplitude and mean, their drift, the hysteresis
loop's area; a hold's creep. Computed from the step's recorded rows (the record holds every
number it is made of), once the step ends.

- amplitude: highest minus lowest measured apex of each measured cycle, m (its mean and
  spread over the step's cycles, and the quasi-static prediction's);
- drift: the least-squares slope of the cycles' mean apex against bench time, m/s (creep
  under a wave), with the first and last cycle's mean;
- hysteresis: the area the apex-against-voltage loop of each measured cycle encloses
  (frames ordered by phase; the sign says which way round), m V, and its excess over the
  same loop drawn through the quasi-static prediction at the same phases (a few phases on
  a curved apex(V) enclose an area even without hysteresis): the excess is the hysteresis,
  with its uncertainty from the frames' apex uncertainties (the area is linear in them);
- a DC hold's creep: the last measured apex minus the first, m, and its slope against
  the logarithm of the time since the hold's level was reached, m per decade.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dea_bench.protocols.cyclic.protocol import CyclicStep
from dea_bench.protocols.cyclic.row import FrameRow


def _slope(x: list[float], y: list[float]) -> float | None:
    if len(x) < 2 or len(set(x)) < 2:
        return None
    return float(np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)[0])


def loop_area_m_v(rows: list[FrameRow], column: str = "apex_measured_m") -> float | None:
    """The area of one cycle's apex-against-voltage loop (shoelace, frames ordered by phase), m V."""
    points = sorted((r.phase, r.voltage_set_v, getattr(r, column)) for r in rows if r.phase is not None)
    if len(points) < 3 or any(p[2] is None for p in points):
        return None
    v = np.array([p[1] for p in points], float)
    w = np.array([p[2] for p in points], float)
    return float(0.5 * (np.dot(v, np.roll(w, -1)) - np.dot(w, np.roll(v, -1))))


def loop_area_sigma_m_v(rows: list[FrameRow]) -> float | None:
    """The standard uncertainty of `loop_area_m_v` from each frame's apex uncertainty, m V.

    The shoelace area is 1/2 sum w_i (v_(i-1) - v_(i+1)) (cyclic), linear in the apexes, so
    sigma^2 = 1/4 sum sigma_i^2 (v_(i-1) - v_(i+1))^2 (the voltages are the expected output: exact).
    """
    points = sorted((r.phase, r.voltage_set_v, r.apex_uncertainty_m) for r in rows if r.phase is not None)
    if len(points) < 3 or any(p[2] is None for p in points):
        return None
    v = np.array([p[1] for p in points], float)
    s = np.array([p[2] for p in points], float)
    return float(0.5 * np.sqrt(np.sum((s * (np.roll(v, 1) - np.roll(v, -1))) ** 2)))


def step_summary(step: CyclicStep, rows: list[FrameRow]) -> dict[str, Any]:
    """The step's summary (SI, unit-suffixed keys; None where nothing was measured)."""
    measured = [r for r in rows if r.apex_measured_m is not None]
    out: dict[str, Any] = {
        "step": step.index,
        "case": step.case,
        "waveform": step.waveform,
        "label": step.label,
        "frames": len(rows),
        "frames_measured": len(measured),
    }
    if step.wave is None:
        reached_s = rows[0].time_s if rows else None
        creep = measured[-1].apex_measured_m - measured[0].apex_measured_m if len(measured) >= 2 else None  # type: ignore[operator]
        late = [r for r in measured if reached_s is not None and r.time_s > reached_s]
        decades = [math.log10(r.time_s - reached_s) for r in late] if reached_s is not None else []
        out.update(
            level_v=step.level_v,
            apex_first_m=measured[0].apex_measured_m if measured else None,
            apex_last_m=measured[-1].apex_measured_m if measured else None,
            apex_predicted_m=rows[-1].apex_predicted_m if rows else None,
            creep_m=creep,
            creep_m_per_decade=_slope(decades, [r.apex_measured_m for r in late]),  # type: ignore[misc]
        )
        return out
    closing = [r for r in rows if r.measured_cycle is not None]
    amplitudes = [r.cycle_amplitude_m for r in closing if r.cycle_amplitude_m is not None]
    predicted = [r.cycle_amplitude_predicted_m for r in closing if r.cycle_amplitude_predicted_m is not None]
    means = [(r.time_s, r.cycle_mean_m) for r in closing if r.cycle_mean_m is not None]
    areas, excess, sigmas = [], [], []
    per_cycle = len(rows) // max(len(closing), 1) if closing else 0
    for k, _ in enumerate(closing):
        cycle_rows = rows[k * per_cycle : (k + 1) * per_cycle]
        area = loop_area_m_v(cycle_rows)
        quasi_static = loop_area_m_v(cycle_rows, "apex_predicted_m")
        if area is not None:
            areas.append(area)
            if quasi_static is not None:
                excess.append(area - quasi_static)
                sigma = loop_area_sigma_m_v(cycle_rows)
                if sigma is not None:
                    sigmas.append(sigma)
    out.update(
        frequency_hz=step.wave.frequency_hz,
        low_v=step.wave.low_v,
        high_v=step.wave.high_v,
        cycles=step.wave.cycles,
        cycles_measured=len(closing),
        amplitude_m=float(np.mean(amplitudes)) if amplitudes else None,
        amplitude_sd_m=float(np.std(amplitudes, ddof=1)) if len(amplitudes) >= 2 else None,
        amplitude_predicted_m=float(np.mean(predicted)) if predicted else None,
        mean_first_m=means[0][1] if means else None,
        mean_last_m=means[-1][1] if means else None,
        drift_m_per_s=_slope([t for t, _ in means], [m for _, m in means]),
        hysteresis_area_m_v=float(np.mean(areas)) if areas else None,
        hysteresis_excess_m_v=float(np.mean(excess)) if excess else None,
        # the mean's uncertainty: each cycle's from its frames' apex uncertainties, over sqrt(cycles)
        hysteresis_excess_sigma_m_v=float(np.sqrt(np.sum(np.square(sigmas))) / len(sigmas)) if sigmas else None,
    )
    return out
