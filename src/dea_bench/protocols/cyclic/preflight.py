"""The cyclic kind's pre-flight: the membrane's checks at each step's peak, then the wave's own.

Every level a wave passes lies between 0 V and its peak, and a case's pressure is fixed,
so the membrane's checks (`dea_bench.protocols.preflight`: V_c, the limit pressure, the
true field, the bench's maximum) at the peak hold for the whole wave. Then, per wave:

- the amplifier must follow it: a square's edge ((high - low) / slew rate) within half of
  its shorter part, a sine's or triangle's steepest slope within half the slew rate;
- the generator must make it (`WaveformSetup.problems`: its frequency range for the
  shape, levels within LIMit:HIGH, duty range, smallest swing);
- the charging current C x the steepest slope must stay below half the run's current
  limit, or a breakdown could not be told from charging by the current;
- the water column's resonance f0 (`dea_bench.model.dynamics`): a wave within +-30 % of f0
  is refused (it would pump the column and the dome with it); elsewhere a note gives the
  column's amplification of the fundamental, 1 / |1 - (f / f0)^2| (undamped: a bound), and
  calls the step not quasi-static beyond 5 %; for a square, its odd harmonics near f0 that
  its slewed edges still carry (below ~0.35 / edge time) are named. A given relaxation time tau
  adds a note where 2 pi f tau > 0.1 (the elastomer lags the wave);
- how its frames sample it (`sampling.plan_frames`): timed grabs or stroboscopic.
"""

from __future__ import annotations

import math
from typing import Any

from dea_bench.core.constants import WATER_DENSITY_KG_M3
from dea_bench.drivers.function_generator import WaveformSetup
from dea_bench.model.dynamics import column_resonance_hz, membrane_capacitance_f
from dea_bench.protocols.common import CheckProgress, ProtocolCheck
from dea_bench.protocols.cyclic.protocol import CyclicProtocol, CyclicStep
from dea_bench.protocols.cyclic.sampling import plan_frames
from dea_bench.protocols.preflight import check_steps, preflight
from dea_bench.safety.guard import current_limit_a

# A wave this close to the column's resonance (relative) is refused.
RESONANCE_BAND = 0.3
# Above this amplification of the fundamental by the column (f / f0 ~ 0.22) the quasi-static
# model is no prediction of the amplitude (5 %, the order of the vision's own error).
QUASI_STATIC_GAIN = 1.05
# The part of the amplifier's slew rate a wave may ask for, and of a square's part an edge may take.
SLEW_FRACTION = 0.5
# The part of the current limit the charging current may take.
CHARGING_FRACTION = 0.5


def _amplifier(config: Any, name: str, default: float) -> float:
    value = getattr(getattr(config, "amplifier", None), name, None)
    return default if value is None else float(value)


def _frame_s(config: Any) -> float:
    timing = getattr(config, "timing", None)
    return float(timing().frame_s) if callable(timing) else 0.0


def wave_problems(protocol: CyclicProtocol, step: CyclicStep, config: Any, apex_m: float | None) -> list[str]:
    """What makes the amplifier, the generator or the current signature unable to carry `step`'s wave."""
    wave = step.wave
    if wave is None:
        return []
    where = f"{protocol.path}: step {step.index} ({step.label})"
    slew = _amplifier(config, "slew_rate_v_per_s", math.inf)
    problems = []
    swing_v = wave.high_v - wave.low_v
    if wave.shape == "SQU":
        edge_s = swing_v / slew
        part_s = min(wave.duty, 1.0 - wave.duty) * wave.period_s
        if not (edge_s <= SLEW_FRACTION * part_s):
            problems.append(
                f"{where}: the square's edge takes {edge_s * 1e3:.1f} ms at the amplifier's slew rate "
                f"{slew:g} V/s, more than half of its shorter part ({part_s * 1e3:.1f} ms): the output "
                "would never settle at its levels; lower the frequency or the swing"
            )
    else:
        slope = wave.max_slope_v_per_s()
        if not (slope <= SLEW_FRACTION * slew):
            problems.append(
                f"{where}: the wave's steepest slope {slope:.4g} V/s is more than half the amplifier's slew "
                f"rate {slew:g} V/s: the output would lag and distort it"
            )
    gain = _amplifier(config, "gain_v_per_v", 1.0)
    max_v = _amplifier(config, "max_output_v", wave.high_v)
    setup = WaveformSetup(
        wave.shape,
        wave.frequency_hz,
        wave.low_v / gain,
        wave.high_v / gain,
        duty_pct=wave.duty * 100.0,
        symmetry_pct=wave.symmetry * 100.0,
        burst_cycles=wave.cycles,
    )
    problems += [f"{where}: the generator cannot make it: {p}" for p in setup.problems(max_v / gain)]
    if apex_m is not None:
        capacitance_f = membrane_capacitance_f(protocol.membrane(step.radius_m), apex_m)
        charging_a = capacitance_f * min(wave.max_slope_v_per_s(), slew)
        limit_a = current_limit_a(protocol.spec.safety, config)
        if not (charging_a <= CHARGING_FRACTION * limit_a):
            problems.append(
                f"{where}: the charging current C dV/dt = {capacitance_f * 1e12:.0f} pF x "
                f"{min(wave.max_slope_v_per_s(), slew):.4g} V/s = {charging_a * 1e6:.2f} uA is more than half the "
                f"run's current limit {limit_a * 1e6:.2f} uA: a breakdown could not be told from charging"
            )
    return problems


def _harmonic_notes(where: str, wave: Any, f0: float, slew_v_per_s: float | None) -> list[str]:
    """A square's odd harmonics n f that fall near f0 within its edges' bandwidth (~0.35 / edge time)."""
    if wave.shape != "SQU":
        return []
    edge_s = (wave.high_v - wave.low_v) / slew_v_per_s if slew_v_per_s else 0.0
    reach_hz = 0.35 / edge_s if edge_s > 0.0 else math.inf
    near = [
        n
        for n in range(3, 200, 2)
        if n * wave.frequency_hz <= min(reach_hz, 2.0 * f0) and abs(n * wave.frequency_hz - f0) <= RESONANCE_BAND * f0
    ]
    if not near:
        return []
    return [
        f"{where}: the square's harmonic(s) {', '.join(str(n) for n in near)} x {wave.frequency_hz:g} Hz lie "
        f"within {RESONANCE_BAND:.0%} of f0 = {f0:.2f} Hz and below its edges' bandwidth {reach_hz:.3g} Hz: "
        "the column may ring after each edge"
    ]


def wave_notes(protocol: CyclicProtocol, step: CyclicStep, config: Any) -> tuple[list[str], list[str]]:
    """(problems, notes) of `step`'s frequency: the column's resonance, relaxation, frame sampling."""
    wave = step.wave
    if wave is None:
        return [], [f"step {step.index} ({step.label}): a frame every {step.frame_interval_s:g} s"]
    where = f"step {step.index} ({step.label})"
    problems, notes = [], []
    head = getattr(config, "pressure_head", None)
    density = float(getattr(head, "density_kg_m3", None) or WATER_DENSITY_KG_M3)
    f0 = column_resonance_hz(protocol.membrane(step.radius_m), step.pressure_pa, 0.0, density_kg_m3=density)
    f = wave.frequency_hz
    if f0 is not None:
        if abs(f - f0) <= RESONANCE_BAND * f0:
            problems.append(
                f"{protocol.path}: {where}: {f:g} Hz is within {RESONANCE_BAND:.0%} of the water column's "
                f"resonance f0 = {f0:.2f} Hz (dome + feed line of the head's height; dea_bench.model.dynamics): "
                "driving it there would pump the column and the dome with it"
            )
        else:
            gain = 1.0 / abs(1.0 - (f / f0) ** 2)  # an undamped column: the bound on its amplification
            verdict = "quasi-static" if gain <= QUASI_STATIC_GAIN else "NOT quasi-static"
            notes.append(
                f"{where}: {verdict}: f / f0 = {f / f0:.3g} (water column resonance f0 = {f0:.2f} Hz): the "
                f"column amplifies the fundamental by up to {gain:.3f}x"
            )
        notes += _harmonic_notes(
            where, wave, f0, getattr(getattr(config, "amplifier", None), "slew_rate_v_per_s", None)
        )
    tau = protocol.spec.relaxation_time
    if tau is not None and 2.0 * math.pi * f * tau > 0.1:
        notes.append(
            f"{where}: 2 pi f tau = {2.0 * math.pi * f * tau:.2g} with the relaxation time {tau:g} s: the "
            "elastomer lags the wave, and the quasi-static prediction overestimates the amplitude"
        )
    plan = plan_frames(wave, 0.0, _frame_s(config), step.frames_per_cycle, step.measure_every)
    notes.append(f"{where}: {plan.describe()}, {len(plan.times_s)} frames")
    return problems, notes


def check(protocol: CyclicProtocol, config: Any, progress: CheckProgress | None = None) -> ProtocolCheck:
    """Pre-flight every step of `protocol` on the bench `config` (nothing opened); `progress`
    hears of a slow one (the membrane's checks with the full solve)."""
    checks, problems = preflight(protocol, config, progress=progress)
    notes: list[str] = []
    apex_by_step = {c.step.index: c.apex_predicted_m for c in checks}
    slew = _amplifier(config, "slew_rate_v_per_s", math.inf)
    seen: set[tuple[Any, ...]] = set()
    for step in protocol.cyclic_steps(slew):
        problems += wave_problems(protocol, step, config, apex_by_step.get(step.index))
        key = (step.case, step.wave, step.level_v, step.duration_s, step.frames_per_cycle)
        if key in seen:  # a repeat: its notes once
            continue
        seen.add(key)
        more, lines = wave_notes(protocol, step, config)
        problems += more
        notes += lines
    timing = getattr(config, "timing", None)
    duration_s = protocol.estimated_duration_s(timing() if callable(timing) else None)
    return ProtocolCheck(protocol, problems, notes=notes, checks=checks, estimated_duration_s=duration_s)


__all__ = ["check", "check_steps", "wave_notes", "wave_problems"]
