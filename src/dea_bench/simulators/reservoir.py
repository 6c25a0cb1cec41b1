"""A finite reservoir: the head falls as the dome fills.

The water the dome holds above the clamp plane comes out of the reservoir, so its level
falls by V_dome / A and the pressure at the membrane is

    p = rho g (head - V_dome(p, V) / A) - leak = supply - k V_dome(p, V),   k = rho g / A,

with V_dome the dome's volume at that very pressure and voltage: an implicit equation in p.

Why a fixed-point iteration p <- supply - k V_dome(p) converges: it is a contraction when
k dV/dp < 1. For a = 16 mm, 100 um, 0.8 MPa at 1.37 kPa, dV/dp is 1.8e-9 m^3/Pa at 3 kV
(from the energy minimisation in the tests), so k dV/dp = 0.18 for a 1 cm^2 reservoir and
0.018 for 10 cm^2: the error shrinks five- to fifty-fold per plain step; a secant step
through the last two makes it superlinear, and a warm start from the last solution needs
three or four volumes. dV/dp grows without bound only at the fold
(the limit pressure, snap-through), where the iteration can stall or oscillate. The guard:
every correction must be at most half the one before, the volume must exist (an
equilibrium at the trial pressure), and there is a cap on the steps; otherwise the root is
bracketed instead. g(p) = p + k V(p) - supply grows with p wherever the dome grows with
the pressure, so it has one root on [0, supply]: g(supply) = k V >= 0, and g(0) < 0 unless
the dome at no pressure already holds the whole head (then p = 0). A trial pressure with
no equilibrium counts as a dome that would draw the whole head (g = p > 0), so the root
lies below it, where the membrane exists; if g jumps across zero there instead (the dome
at the fold holds less than the supply pushes in), the answer is the pressure just past
the fold: no state, and the plant's membrane fails as beyond snap-through.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import brentq

from dea_bench.model.hydrostatics import cap_volume_m3

if TYPE_CHECKING:
    from dea_bench.model.membrane import Membrane

# The pressure is solved to this (a transducer resolves ~0.1 Pa; the truth keys round to 1e-6).
PRESSURE_TOL_PA = 1e-6
# A bracketed "root" this far off the equation is the jump at the fold, not a root.
FOLD_JUMP_PA = 1e-3
MAX_FIXED_POINT_STEPS = 25  # the plain step, contracting by 0.18, reaches 1e-6 Pa from 1 kPa in ~13

# The dome's volume: the exact apex times a shape factor V/(pi a^2 d0), solved every
# VOLUME_GRID_PA (it moves by ~4e-5 per Pa, near linearly) at voltage nodes VOLUME_NODE_V
# apart, and interpolated between them. From the shape without the water column: one
# integration, not the water's ~6; the column changes the factor by -0.4 to +0.6 % over
# 0.5-2 kPa, 0-3 kV (a = 16 mm), nearly alike at 0 and 3 kV. The volume is within 0.3 % of
# the energy minimisation's (tests/membrane_energy.py) at 1.1-1.4 kPa, the drop 0 -> 3 kV
# within 0.3 % (tests/simulators/test_sim_reservoir.py).
VOLUME_GRID_PA = 50.0
VOLUME_NODE_V = 250.0
VOLUME_POINTS = 96  # the trapezoid rule on these: 1.1e-4 of V

# V_dome(p) in m^3 at one voltage, or None where no equilibrium exists at p.
VolumeAt = Callable[[float], "float | None"]


@dataclass(frozen=True)
class ReservoirState:
    """The solved pressure at the membrane (Pa), the dome's volume there (m^3), how it was
    found ("fixed_point", "bracket"; "empty": p = 0; "beyond_fold": the pressure just past
    the fold, where no equilibrium exists and the membrane fails) and whether it converged."""

    pressure_pa: float
    volume_m3: float
    method: str
    converged: bool = True


def membrane_pressure(
    supply_pa: float, k_pa_per_m3: float, volume_at: VolumeAt, start_pa: float | None = None
) -> ReservoirState:
    """Solve p = supply_pa - k V(p) (Pa) for a positive supply (head less leak, Pa).

    A fixed-point iteration from `start_pa` (default: the supply), guarded; a bracket on
    [0, supply] with Brent's method when it does not contract (see the module docstring).
    """
    if not (supply_pa > 0.0 and k_pa_per_m3 > 0.0):
        raise ValueError(f"supply {supply_pa!r} Pa and k {k_pa_per_m3!r} Pa/m^3 must both be positive")
    pressure_pa = supply_pa if start_pa is None else min(max(start_pa, 0.0), supply_pa)
    last_change_pa = math.inf
    previous: tuple[float, float] | None = None  # (p, T(p)) of the step before, for the secant
    for _ in range(MAX_FIXED_POINT_STEPS):
        volume_m3 = volume_at(pressure_pa)
        if volume_m3 is None:
            break
        mapped_pa = supply_pa - k_pa_per_m3 * volume_m3  # T(p)
        new_pa = mapped_pa
        if previous is not None and previous[0] != pressure_pa:
            # The secant root of g(p) = p - T(p) through the last two steps: superlinear,
            # where the plain step gains a factor 1/(k dV/dp) (~4 volumes a warm solve, not ~9).
            slope = (mapped_pa - previous[1]) / (pressure_pa - previous[0])  # T' = -k dV/dp
            if slope < 0.5:
                new_pa = pressure_pa + (mapped_pa - pressure_pa) / (1.0 - slope)
        change_pa = abs(new_pa - pressure_pa)
        if abs(mapped_pa - pressure_pa) <= PRESSURE_TOL_PA:
            return ReservoirState(mapped_pa, volume_m3, "fixed_point")
        if not (0.0 <= new_pa <= supply_pa) or not (change_pa <= 0.5 * last_change_pa):
            break  # leaves the range, or does not contract: bracket it
        previous = (pressure_pa, mapped_pa)
        pressure_pa, last_change_pa = new_pa, change_pa
    return _bracketed(supply_pa, k_pa_per_m3, volume_at)


def _bracketed(supply_pa: float, k_pa_per_m3: float, volume_at: VolumeAt) -> ReservoirState:
    no_state_from = [math.inf]  # the lowest trial pressure without an equilibrium

    def excess_pa(pressure_pa: float) -> float:
        volume_m3 = volume_at(pressure_pa)
        if volume_m3 is None:  # no equilibrium: a dome that would draw the whole head
            no_state_from[0] = min(no_state_from[0], pressure_pa)
            return pressure_pa
        return pressure_pa + k_pa_per_m3 * volume_m3 - supply_pa

    at_zero = excess_pa(0.0)
    if at_zero >= 0.0:  # the dome at no pressure already holds the head
        return ReservoirState(0.0, supply_pa / k_pa_per_m3, "empty")
    at_supply = excess_pa(supply_pa)
    if at_supply == 0.0:  # no water drawn at all
        return ReservoirState(supply_pa, 0.0, "bracket")
    if not (at_supply > 0.0):  # cannot happen for V >= 0 (a NaN volume would)
        return ReservoirState(supply_pa, math.nan, "bracket", converged=False)
    pressure_pa = float(brentq(excess_pa, 0.0, supply_pa, xtol=PRESSURE_TOL_PA, rtol=1e-12, maxiter=200))
    volume_m3 = volume_at(pressure_pa)
    if volume_m3 is not None and abs(pressure_pa + k_pa_per_m3 * volume_m3 - supply_pa) <= FOLD_JUMP_PA:
        return ReservoirState(pressure_pa, volume_m3, "bracket")
    # A jump, not a root: the fold lies here, and no equilibrium holds the water the supply
    # pushes in. The answer is the pressure just past it, where the membrane has no state.
    fold_pa = min(no_state_from[0], supply_pa) if volume_m3 is not None else pressure_pa
    return ReservoirState(fold_pa, (supply_pa - fold_pa) / k_pa_per_m3, "beyond_fold")


def shape_volume_factor(radius_m: np.ndarray, shape: np.ndarray, clamp_radius_m: float) -> float:
    """Return V / (pi a^2 d0) for a profile shape (deflection / apex) on radii from the axis to the clamp.

    V = int 2 pi r z dr, by the trapezoid rule (1e-4 of V on the frames' 96 points, a = 16 mm).
    """
    r = np.asarray(radius_m, dtype=float)
    s = np.asarray(shape, dtype=float)
    return float(np.trapezoid(2.0 * r * s, r)) / clamp_radius_m**2


class DomeVolume:
    """The dome's volume above the clamp plane, m^3, at (pressure Pa, voltage V); None where
    no equilibrium exists.

    `true_state(membrane, p, v, water_column=...)` gives the apex (the plant's truth);
    `profile_shape(membrane, p, v, points)` the shape (radius m, deflection / apex) or None
    (no taut dome: the spherical cap through apex and rim, `cap_volume_m3`, is used instead).
    """

    def __init__(
        self,
        membrane: Membrane,
        water_column: bool,
        true_state: Callable[..., Any],
        profile_shape: Callable[..., tuple[np.ndarray, np.ndarray] | None],
    ) -> None:
        self.membrane = membrane
        self.water_column = water_column
        self._true_state = true_state
        self._profile_shape = profile_shape
        self._factors: dict[tuple[int, int], float | None] = {}

    def __call__(self, pressure_pa: float, voltage_v: float) -> float | None:
        state = self._true_state(self.membrane, pressure_pa, voltage_v, water_column=self.water_column)
        if not state.exists:
            return None
        a_m, apex_m = self.membrane.radius_m, float(state.apex_m)
        p_at, v_at = pressure_pa / VOLUME_GRID_PA, voltage_v / VOLUME_NODE_V
        cell, node = math.floor(p_at), math.floor(v_at)
        factor = 0.0
        for c, p_weight in ((cell, 1.0 - (p_at - cell)), (cell + 1, p_at - cell)):
            for n, v_weight in ((node, 1.0 - (v_at - node)), (node + 1, v_at - node)):
                if p_weight * v_weight <= 1e-12:
                    continue
                node_factor = self._factor(c, n)
                if node_factor is None:  # no taut shape there (wrinkled, past the fold)
                    return cap_volume_m3(apex_m, a_m)
                factor += p_weight * v_weight * node_factor
        return math.pi * a_m**2 * apex_m * factor

    def _factor(self, cell: int, node: int) -> float | None:
        """V / (pi a^2 d0) of the shape at cell x VOLUME_GRID_PA, node x VOLUME_NODE_V (solved once)."""
        if (cell, node) not in self._factors:
            m = self.membrane
            shape = self._profile_shape(m, cell * VOLUME_GRID_PA, node * VOLUME_NODE_V, VOLUME_POINTS)
            factor = None if shape is None else shape_volume_factor(shape[0], shape[1], m.radius_m)
            if len(self._factors) >= 4096:  # a long run visits many cells: keep memory bounded
                self._factors.clear()
            self._factors[(cell, node)] = factor
        return self._factors[(cell, node)]
