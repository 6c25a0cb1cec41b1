"""The specimen: a clamped circular membrane, in SI units."""

from __future__ import annotations

import math
from dataclasses import dataclass

from dea_bench.core.constants import VACUUM_PERMITTIVITY_F_PER_M
from dea_bench.core.errors import ModelInputError


@dataclass(frozen=True)
class Membrane:
    """A circular elastomer membrane clamped on a pipe of inner radius `radius_m`.

    radius_m: clamp radius a, m. thickness_m: undeformed thickness t = H, m.
    youngs_modulus_pa: E, Pa (neo-Hookean shear modulus mu = E/3 at nu = 0.5).
    poisson_ratio: nu (0.5 for an incompressible elastomer). permittivity_rel: eps_r.
    """

    radius_m: float
    thickness_m: float
    youngs_modulus_pa: float
    poisson_ratio: float = 0.5
    permittivity_rel: float = 2.72

    def __post_init__(self) -> None:
        for name in ("radius_m", "thickness_m", "youngs_modulus_pa", "permittivity_rel"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ModelInputError(f"{name} must be a positive finite number, got {value!r}")
        nu = self.poisson_ratio
        if not (isinstance(nu, (int, float)) and 0.0 <= nu <= 0.5):
            raise ModelInputError(f"poisson_ratio must be in [0, 0.5], got {nu!r}")

    @property
    def permittivity_f_per_m(self) -> float:
        """Absolute permittivity eps = eps_r * eps0, F/m."""
        return self.permittivity_rel * VACUUM_PERMITTIVITY_F_PER_M

    @property
    def shear_modulus_pa(self) -> float:
        """Shear modulus mu = E / (2 (1 + nu)), Pa (E/3 when incompressible)."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
