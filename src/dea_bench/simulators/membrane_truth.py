"""The simulated membrane's truth: its state at (pressure, voltage) and its frames' shape.

The state is the project's default model's table path (`model/fast.py` `state_scalar`);
the shape one branch integration at the table's pole stretch (`profile_shape`), cached on
a grid of pressure and voltage nodes. The plant asks for both at its present pressure and
HV output (`plant.truth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dea_bench.model.fast import profile_shape, state_scalar
from dea_bench.model.membrane import Membrane

PROFILE_POINTS = 96  # profile samples from the axis to the clamp, for the camera
PROFILE_GRID_PA = 5.0  # the frames' shape: solved once per cell of this pressure ...
PROFILE_NODE_V = 500.0  # ... at voltage nodes this far apart, interpolated between them
PROFILE_GRID_V = 25.0  # ... (or once per cell of this voltage where a node has no taut state)
_NO_EQUILIBRIUM = ("beyond_snap_through", "beyond_limit_pressure")


@dataclass(frozen=True)
class MembraneState:
    """The true membrane at one (pressure, voltage): apex (m), its status and the pole's area stretch."""

    apex_m: float
    status: str
    area_stretch: float  # lambda1 * lambda2 at the pole

    @property
    def exists(self) -> bool:
        """False beyond snap-through or the limit pressure: no equilibrium, the membrane fails."""
        return self.status not in _NO_EQUILIBRIUM


def true_state(membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool = False) -> MembraneState:
    """Return the true membrane state from the project's default model's table path (the state
    only, no V_c or warnings: the plant's hot path); with `water_column` the pressure falls
    with height inside the dome (a water-filled pipe). The frames' profile: `profile_shape`
    (model/fast.py: one branch integration at the table's pole stretch)."""
    apex_m, stretch, status = state_scalar(membrane, pressure_pa, voltage_v, water_column)
    if status in _NO_EQUILIBRIUM or not math.isfinite(apex_m):
        # No state exists: the plant makes the membrane fail, the numbers are not used.
        return MembraneState(math.nan, status if status in _NO_EQUILIBRIUM else "beyond_snap_through", 1.0)
    return MembraneState(apex_m, status, stretch * stretch)


class MembraneTruth:
    """The true membrane state at the last (pressure, voltage) asked, and its shape; not
    thread-safe on its own (the plant calls it under its lock). The membrane and the water
    column come with each call: they are the plant's settings of the moment."""

    def __init__(self) -> None:
        self._key: tuple[float, float] | None = None
        self._state: MembraneState | None = None
        self._shapes: dict[tuple[int, str, int], tuple[np.ndarray, np.ndarray] | None] = {}

    def state(self, membrane: Membrane, water_column: bool, pressure_pa: float, voltage_v: float) -> MembraneState:
        """The state at (pressure Pa, voltage V), rounded to 1e-6 (solved again only when they move)."""
        key = (round(pressure_pa, 6), round(voltage_v, 6))
        if key != self._key or self._state is None:
            self._state = true_state(membrane, key[0], key[1], water_column=water_column)
            self._key = key
        return self._state

    def shape(self, membrane: Membrane, water_column: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """Return (radius_m, deflection / apex) for the last state asked (`state`), or None.

        A shape is one integration of the membrane equations from the pole at the fast
        path's pole stretch (a few ms; the full solve would search the fold and the limit
        pressure too, ~1 s). It is solved at voltage nodes PROFILE_NODE_V apart, once per
        PROFILE_GRID_PA of pressure, and interpolated by the parabola through the two nodes
        around the state and the node before them (after them at the first cell): 0.010 px
        at most, a = 16 mm at 1.37 kPa with the water column, 0-3 kV, at 50 um/px (linear
        between nodes 250 V apart: 0.013 px). A sweep by 100 V to 3 kV solves 7 shapes,
        not 31. Where a node has no taut state (past the fold) the parabola falls back to
        the line through the two nodes, and where one of those has none, the state's own
        cell of PROFILE_GRID_V is solved instead. Each state scales the shape to its exact apex.
        """
        p_pa, v_v = self._key or (0.0, 0.0)
        p_cell = round(p_pa / PROFILE_GRID_PA)
        below = math.floor(v_v / PROFILE_NODE_V)
        x = v_v / PROFILE_NODE_V  # in node units
        on_node = x - below <= 1e-9
        low = self._shape_at(membrane, water_column, p_cell, ("node", below))
        high = low if on_node else self._shape_at(membrane, water_column, p_cell, ("node", below + 1))
        if low is None or high is None:
            return self._shape_at(membrane, water_column, p_cell, ("cell", round(v_v / PROFILE_GRID_V)), v_v)
        if on_node:
            return low
        third_node = below - 1 if below >= 1 else below + 2
        third = self._shape_at(membrane, water_column, p_cell, ("node", third_node))
        nodes = [(below, low[1]), (below + 1, high[1])] + ([(third_node, third[1])] if third is not None else [])
        mixed = np.zeros_like(low[1])
        for i, (node_i, shape_i) in enumerate(nodes):  # Lagrange weights (all on one radius grid)
            weight = 1.0
            for j, (node_j, _) in enumerate(nodes):
                if j != i:
                    weight *= (x - node_j) / (node_i - node_j)
            mixed += weight * shape_i
        return low[0], mixed

    def _shape_at(
        self,
        membrane: Membrane,
        water_column: bool,
        p_cell: int,
        where: tuple[str, int],
        voltage_v: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The shape of one node (or cell), solved once, on a uniform radius grid (so two can be mixed)."""
        key = (p_cell, *where)
        if key not in self._shapes:
            m = membrane
            at_v = where[1] * PROFILE_NODE_V if voltage_v is None else voltage_v
            shape = profile_shape(m, p_cell * PROFILE_GRID_PA, at_v, PROFILE_POINTS, water_column)
            if shape is not None:
                radius_m = np.linspace(0.0, m.radius_m, PROFILE_POINTS)
                shape = radius_m, np.interp(radius_m, shape[0], shape[1])
            if len(self._shapes) >= 512:  # a long run visits many cells: keep memory bounded
                self._shapes.clear()
            self._shapes[key] = shape
        return self._shapes[key]
