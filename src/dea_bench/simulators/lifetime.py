"""A stochastic dielectric lifetime for simulated specimens: Weibull in time, its scale an
inverse power law of the true field.

At a constant true field E the time to failure is Weibull with shape `shape` and scale
eta(E) = t0 (E / E0)^-n (`scale_s` = t0 at `reference_field_v_per_m` = E0, `exponent` = n),
the usual inverse-power-law model of electrical ageing. Under a field that changes (a
ramp, a square wave) the same law is applied as cumulative exposure: the specimen fails
when the damage D(t) = integral of (E(t') / E0)^n dt' / t0 reaches X = (-ln U)^(1/shape),
with U uniform on (0, 1) drawn once per specimen (`damage_threshold`): at a constant field
that is exactly the Weibull above, and a field of 0 does no damage. Seeded, pure numbers:
the tests' lifetime study and a plant that wants a breakdown drawn from it share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LifetimeLaw:
    """Weibull `shape`, characteristic life `scale_s` at the field `reference_field_v_per_m`,
    inverse-power-law `exponent`."""

    shape: float
    scale_s: float
    reference_field_v_per_m: float
    exponent: float

    def __post_init__(self) -> None:
        for name in ("shape", "scale_s", "reference_field_v_per_m", "exponent"):
            value = getattr(self, name)
            if not (0.0 < value < math.inf):
                raise ValueError(f"LifetimeLaw.{name} must be > 0 and finite; got {value!r}")

    def scale_at(self, field_v_per_m: float) -> float:
        """The Weibull scale (characteristic life, s) at a constant true field, V/m (inf at 0)."""
        if not (0.0 <= field_v_per_m < math.inf):
            raise ValueError(f"the field must be >= 0 and finite; got {field_v_per_m!r}")
        if field_v_per_m == 0.0:
            return math.inf
        return self.scale_s * (field_v_per_m / self.reference_field_v_per_m) ** -self.exponent

    def damage_rate_per_s(self, field_v_per_m: float) -> float:
        """dD/dt at a true field: 1 / t0 (E / E0)^n (the damage reaches X at failure)."""
        return (max(field_v_per_m, 0.0) / self.reference_field_v_per_m) ** self.exponent / self.scale_s


def damage_threshold(law: LifetimeLaw, rng: np.random.Generator) -> float:
    """One specimen's damage at failure, X = (-ln U)^(1/shape): Weibull of scale 1."""
    u = rng.uniform(np.finfo(float).tiny, 1.0)
    return float((-math.log(u)) ** (1.0 / law.shape))


def sample_time_to_failure(law: LifetimeLaw, field_v_per_m: float, rng: np.random.Generator) -> float:
    """One specimen's time to failure at a constant true field, s."""
    return law.scale_at(field_v_per_m) * damage_threshold(law, rng)


def sample_lifetimes(law: LifetimeLaw, field_v_per_m: float, count: int, seed: int) -> np.ndarray:
    """`count` specimens' times to failure at one field, s, from one seeded generator."""
    if count < 0:
        raise ValueError(f"count must be >= 0; got {count!r}")
    rng = np.random.default_rng(seed)
    return np.array([sample_time_to_failure(law, field_v_per_m, rng) for _ in range(count)])
