"""The simulated water supply: what sets the pressure at the membrane (Pa).

The head rho g h from the stage's height above its zero, a jitter on it (`[simulation]
head_jitter_pa` every `head_jitter_period_s`, from a random stream of its own), a leak that
grows a loss at its rate, and with a finite reservoir the level the dome's own volume draws
down (`reservoir.membrane_pressure`, solved per supply and HV output and kept). The plant
(`dea_bench.simulators.plant`) owns it under its lock and hands it the stage's position,
the time, the membrane's state and the output.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from dea_bench.model.hydrostatics import pa_per_m3
from dea_bench.simulators.reservoir import DomeVolume, membrane_pressure

# The head's jitter: (seed, this, period index), apart from the plant's other streams.
JITTER_STREAM = 29


class WaterSupply:
    """The head, its jitter, a leak and a finite reservoir (see the module docstring)."""

    def __init__(self, settings: Any, start_s: float, dome_volume: DomeVolume) -> None:
        self.settings = settings
        self.start_s = start_s
        self.leak_rate_pa_per_s = 0.0
        self.leak_loss_pa = 0.0
        self._jitter: tuple[int, float] | None = None  # (period index, offset Pa) of the head's jitter
        # A finite reservoir: k = rho g / A (None: its level does not move), and the last
        # solution of the pressure at the membrane for (supply, HV output).
        d_m = settings.reservoir_diameter_m
        self.reservoir_k = None if d_m is None else pa_per_m3(d_m, settings.water_density_kg_m3, settings.gravity_m_s2)
        self._reservoir_key: tuple[float, float] | None = None
        self._reservoir_pa = 0.0
        self._dome_volume = dome_volume
        self.dome_volume_m3 = 0.0  # the water the dome holds above the clamp plane (with a finite reservoir)

    def head_pa(self, stage_steps: float) -> float:
        """The water head at the stage's true position (microsteps, fractional while it moves), Pa."""
        s = self.settings
        head_m = (stage_steps - s.head_zero_steps) * s.metres_per_step
        return float(s.water_density_kg_m3 * s.gravity_m_s2 * head_m)

    def jitter_pa(self, t_s: float) -> float:
        """The head's jitter at bench time `t_s`, Pa: a new normal offset (rms head_jitter_pa)
        every head_jitter_period_s, drawn from its own stream (0 without jitter)."""
        sim = self.settings.sim
        sigma_pa = float(getattr(sim, "head_jitter_pa", 0.0) or 0.0)
        if not sigma_pa > 0.0:
            return 0.0
        index = max(math.floor((t_s - self.start_s) / sim.head_jitter_period_s), 0)
        if self._jitter is None or self._jitter[0] != index:
            stream = np.random.default_rng([sim.seed, JITTER_STREAM, index])
            self._jitter = (index, float(stream.normal(0.0, sigma_pa)))
        return self._jitter[1]

    def step_leak(self, stage_steps: float, dt_s: float) -> None:
        """Grow the leak's loss over `dt_s` (never beyond the head)."""
        if self.leak_rate_pa_per_s > 0 and self.head_pa(stage_steps) - self.leak_loss_pa > 0:
            head_pa = self.head_pa(stage_steps)
            self.leak_loss_pa = min(head_pa, self.leak_loss_pa + self.leak_rate_pa_per_s * dt_s)

    def pressure_pa(
        self, stage_steps: float, t_s: float, membrane_state: str, v_out: float, log: Callable[[str], None]
    ) -> float:
        """The gauge pressure at the membrane, Pa (what a transducer reads)."""
        if membrane_state == "ruptured":
            return 0.0  # the water runs out through the hole
        head = self.head_pa(stage_steps)
        if head > 0:
            head += self.jitter_pa(t_s)
        supply = max(head - self.leak_loss_pa, 0.0) if head > 0 else head
        if self.reservoir_k is None or not (supply > 0.0):
            return supply
        return self._reservoir_pressure_pa(supply, membrane_state, v_out, log)

    def _reservoir_pressure_pa(
        self, supply_pa: float, membrane_state: str, v_out: float, log: Callable[[str], None]
    ) -> float:
        """The pressure at the membrane below a finite reservoir: supply - k V_dome (solved)."""
        k = self.reservoir_k
        assert k is not None
        if membrane_state != "intact":  # failing: it holds what it held
            return max(supply_pa - k * self.dome_volume_m3, 0.0)
        key = (supply_pa, v_out)
        if key != self._reservoir_key:
            start = self._reservoir_pa if self._reservoir_key is not None else None
            state = membrane_pressure(supply_pa, k, lambda p: self._dome_volume(p, v_out), start)
            if not state.converged:
                log(f"reservoir: no converged pressure at supply {supply_pa:.1f} Pa ({state.method})")
            self._reservoir_key, self._reservoir_pa = key, state.pressure_pa
            self.dome_volume_m3 = state.volume_m3 if math.isfinite(state.volume_m3) else self.dome_volume_m3
        return self._reservoir_pa
