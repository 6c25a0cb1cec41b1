"""The coordinates of the neo-Hookean table (see table.py): shared by its two builders.

The dry table (table.py) and the water-column correction (water_table.py) sample the
same regions on the same kind of nodes; both take them from here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def lobatto(n: int) -> np.ndarray:
    """Return n Chebyshev-Lobatto nodes on [0, 1] (clustered at both ends)."""
    return 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, n))


def region_b_pressure(x: Any, p_star: float) -> Any:
    """Return P at region B's coordinate xB (P ~ xB^3 near 0, P* - P ~ (1 - xB)^2 near 1)."""
    return p_star * (1.0 - (1.0 - x) ** 2) ** 3
