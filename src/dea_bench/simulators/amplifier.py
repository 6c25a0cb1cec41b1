"""The simulated generator channel, interlock loop and HV amplifier stage: what drives the membrane.

`HvStage` holds their state (the generator's level, output, load setting and waveform; the
interlock loop; the amplifier's output, current, its over-current trip, a burnt-through
short and the discharge spike of a breakdown) and integrates the output over a step: a
positive-only gain stage clamped to its rating, slew- and current-limited, with an
optional one-pole bandwidth, charging the membrane's capacitance and its leakage. The plant
(`dea_bench.simulators.plant`) owns it with its lock and its clock, and hands it what
depends on the membrane (capacitance, leakage) and the settings (`PlantSettings`).
Units: V, A, ohm, F, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dea_bench.simulators.waveform import Waveform

SOURCE_IMPEDANCE_OHM = 50.0  # the generator's output impedance
SHORT_RESISTANCE_OHM = 1.0e3  # the burnt-through membrane between the electrodes
# Integration substep while anything the faults or the monitors see changes (the HV output
# slewing, a waveform): short against the watchdog's 5 ms, so a fault's onset is exact.
MAX_SUBSTEP_S = 0.002


@dataclass
class HvStage:
    """The generator channel, the interlock loop and the amplifier's output (see the module docstring)."""

    gen_level_v: float = 0.0
    gen_on: bool = False
    gen_load_ohm: float = 50.0
    waveform: Waveform | None = None  # None: a DC level (gen_level_v)
    wave_origin_s: float = 0.0
    interlock_closed: bool = False  # open at power-up: the bench closes it to permit HV
    v_out: float = 0.0
    current_a: float = 0.0
    shorted: bool = False
    spike_a: float = 0.0
    spike_until_s: float = -math.inf
    tripped: bool = False  # the amplifier's own over-current trip, latched

    def permitted(self, settings: Any) -> bool:
        """True when the interlock permits HV (closed, or none fitted)."""
        return self.interlock_closed or not settings.interlock_fitted

    def substep_s(self) -> float:
        """The integration step while the output changes, s (a waveform's own, or MAX_SUBSTEP_S)."""
        if self.gen_on and self.waveform is not None:
            return self.waveform.step_s(MAX_SUBSTEP_S)
        return MAX_SUBSTEP_S

    def input_v(self, at_s: float) -> float:
        """The voltage at the amplifier's (high-Z) input at bench time `at_s`, V."""
        if not self.gen_on:
            return 0.0
        level_v = self.gen_level_v
        if self.waveform is not None:
            level_v = self.waveform.level_v(at_s, self.wave_origin_s, self.substep_s())
        # The generator scales its source so that the programmed level appears across the
        # load it was told about; across a high-Z input the real level is (R + 50)/R times
        # that: 2x for the default 50 ohm setting, 1x for INFinity.
        if math.isinf(self.gen_load_ohm):
            return level_v
        factor = (self.gen_load_ohm + SOURCE_IMPEDANCE_OHM) / self.gen_load_ohm
        return level_v * factor

    def target_v(self, settings: Any, at_s: float) -> float:
        """The output the amplifier drives towards at `at_s`, V."""
        # An open interlock, or the amplifier's own over-current trip, disables the HV stage:
        # the output discharges whatever the input.
        if not self.permitted(settings) or self.tripped:
            return 0.0
        # Positive output only, clamped to the amplifier's own rating (not the bench limit).
        target = settings.gain_v_per_v * self.input_v(at_s)
        return min(max(target, 0.0), settings.rating_v)

    def demand_a(self, t_s: float) -> float:
        """The output current at `t_s`, A: the discharge spike right after a breakdown, else the load's."""
        return self.spike_a if t_s < self.spike_until_s else self.current_a

    def step(
        self, settings: Any, t_s: float, dt_s: float, capacitance_f: Callable[[], float], leakage_ohm: float
    ) -> None:
        """Integrate the output from `t_s` over `dt_s` into the load (its capacitance, F, asked
        only when needed; its leakage, ohm): slew- and current-limited, one pole if set."""
        s = settings
        target = self.target_v(s, t_s + dt_s)  # the input at the end of the step
        if self.shorted:
            self.v_out = min(target, s.current_limit_a * SHORT_RESISTANCE_OHM)
            self.current_a = self.v_out / SHORT_RESISTANCE_OHM
            return
        leak_r = leakage_ohm
        target = min(target, s.current_limit_a * leak_r)  # leakage alone can hit the limit
        cap = capacitance_f()
        headroom_a = max(s.current_limit_a - max(target, self.v_out) / leak_r, 0.0)
        rate = min(s.slew_rate_v_per_s, headroom_a / cap)
        if math.isfinite(s.bandwidth_hz):  # one pole: the output lags the input, then slews
            previous_v = self.v_out
            follow = 1.0 - math.exp(-2.0 * math.pi * s.bandwidth_hz * dt_s)
            target = target if abs(target - previous_v) < 1e-6 else previous_v + (target - previous_v) * follow
            step = rate * dt_s
            self.v_out = (
                target if abs(target - previous_v) <= step else previous_v + math.copysign(step, target - previous_v)
            )
            self.current_a = cap * (self.v_out - previous_v) / dt_s + self.v_out / leak_r
            return
        delta = target - self.v_out
        step = rate * dt_s
        if abs(delta) <= step:
            self.v_out = target
            charging_a = 0.0
        else:
            self.v_out += math.copysign(step, delta)
            charging_a = math.copysign(cap * rate, delta)
        self.current_a = charging_a + self.v_out / leak_r
