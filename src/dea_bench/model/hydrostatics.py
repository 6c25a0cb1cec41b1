"""Two facts of the water around the dome, shared by the simulated reservoir and the head correction.

- The head a reservoir loses per volume drawn from it: k = rho g / A, A its cross-section.
- The spherical cap through the apex and the rim: V = pi d0 (3 a^2 + d0^2) / 6, the dome's
  volume where no taut profile is known (4-5 % below the neo-Hookean dome's at a = 16 mm).
"""

from __future__ import annotations

import math


def pa_per_m3(diameter_m: float, water_density_kg_m3: float, gravity_m_s2: float) -> float:
    """Return k = rho g / A, Pa per m^3 drawn from a reservoir of inner diameter `diameter_m` (m)."""
    return water_density_kg_m3 * gravity_m_s2 / (math.pi * diameter_m**2 / 4.0)


def cap_volume_m3(apex_m: float, clamp_radius_m: float) -> float:
    """Return the volume (m^3) of the spherical cap of height `apex_m` on a rim of radius `clamp_radius_m`."""
    return math.pi * apex_m * (3.0 * clamp_radius_m**2 + apex_m**2) / 6.0
