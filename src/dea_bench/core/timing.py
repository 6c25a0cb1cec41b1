"""The bench's part of a run's plan: how long setting a pressure and grabbing a frame take.

A leaf: the protocol plans with it (`Protocol.estimated_duration_s`), the bench file
fills it (`BenchConfig.timing`).
"""

from __future__ import annotations

from dataclasses import dataclass

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3


@dataclass(frozen=True)
class BenchTiming:
    """What a bench adds to a protocol's plan, in bench time (s) (see `BenchConfig.timing`).

    head_speed_m_per_s: how fast the reservoir moves (None: a head set by hand, whose time
    is the operator's); head_settle_s: the head's own wait after a move; head_start_m: the
    reservoir's height (above the membrane) when the run starts; frame_s: one frame's grab.
    """

    head_speed_m_per_s: float | None = None
    head_settle_s: float = 0.0
    head_start_m: float = 0.0
    frame_s: float = 0.0
    water_density_kg_m3: float = WATER_DENSITY_KG_M3
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
