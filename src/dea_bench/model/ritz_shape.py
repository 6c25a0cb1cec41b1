"""The Ritz coefficients of the balloon model, derived from the assumed shape.

Shape (the corrected, simply supported small-deflection plate shape; the paper's
Eq. 13 prints the factor (5+nu)/(1+nu) inverted and squares the first bracket, which
makes the membrane dip below the clamp):

    w(r) = d0 f(rho),  f = (1 - rho^2)(1 - k rho^2),  k = (1+nu)/(5+nu),  rho = r/a
    u(r) = r (a - r)(c0 + c1 r),  c0 = kappa0 d0^2/a^3,  c1 = kappa1 d0^2/a^4

so u = (d0^2/a) g(rho) with g = rho (1 - rho)(kappa0 + kappa1 rho). With these, every
energy of Eqs. 8, 12 and 19 is a polynomial integral over rho in [0, 1], done exactly
here with numpy.polynomial (no quadrature error):

    U1 (bending, Eq. 8)    = pi alpha E t^3 d0^2 / a^2,  alpha = I1 / (12 (1 - nu^2))
    U2 (stretching, Eq. 12) = pi beta E t d0^4 / a^2,    beta = min_kappa I2 / (1 - nu^2)
    W  (load, Eq. 19)      = pi gamma a^2 p d0,          gamma = 2 int f rho drho
    Maxwell term           = -pi J (eps V^2 / t) d0^2,   J = int f'^2 rho drho

I2 is quadratic in (kappa0, kappa1), so its minimum (Eq. 15) is one 2x2 linear solve.
At nu = 0.5 this gives kappa0 = 387/484 = 0.7996 and kappa1 = -125/484 = -0.258
(the paper prints 0.799 and -0.148: the second is not reproduced), alpha = 0.4408,
beta = 0.4015, gamma = 5/11, and Eq. 21's 2 alpha = 0.882, 4 beta = 1.61, Eq. 22's
(gamma / 4 beta)^(1/3) = 0.657.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import Polynomial

_RHO = Polynomial([0.0, 1.0])


@dataclass(frozen=True)
class RitzCoefficients:
    """Dimensionless Ritz constants of the balloon model for one Poisson's ratio."""

    poisson_ratio: float
    shape_k: float  # k in f = (1 - rho^2)(1 - k rho^2)
    kappa0: float  # c0 = kappa0 d0^2 / a^3
    kappa1: float  # c1 = kappa1 d0^2 / a^4
    alpha: float  # U1 = pi alpha E t^3 d0^2 / a^2 (Eq. 17: 0.441)
    beta: float  # U2 = pi beta E t d0^4 / a^2 (Eq. 18: 0.402)
    gamma: float  # W = pi gamma a^2 p d0 (Eq. 19: 5/11)
    maxwell_j: float  # J = int_0^1 f'(rho)^2 rho drho (Maxwell softening)
    clamp_strain: float = math.nan  # e_r at the clamp in units of (d0/a)^2 (e_t = 0 there)

    @property
    def eq21_bending(self) -> float:
        """Coefficient of (E t^3 / a^2) d0 in Eq. 21 (printed 0.882): 2 alpha."""
        return 2.0 * self.alpha

    @property
    def eq21_stretching(self) -> float:
        """Coefficient of (E t / a^2) d0^3 in Eq. 21 (printed 1.61): 4 beta."""
        return 4.0 * self.beta

    @property
    def eq22(self) -> float:
        """Coefficient of a (p a / E t)^(1/3) in Eq. 22 (printed 0.657)."""
        return (self.gamma / (4.0 * self.beta)) ** (1.0 / 3.0)


def shape_polynomial(poisson_ratio: float) -> Polynomial:
    """Return f(rho) = (1 - rho^2)(1 - k rho^2), the normalised deflection w / d0."""
    k = (1.0 + poisson_ratio) / (5.0 + poisson_ratio)
    return (1.0 - _RHO**2) * (1.0 - k * _RHO**2)


def _integral01(poly: Polynomial) -> float:
    antiderivative = poly.integ()
    return float(antiderivative(1.0) - antiderivative(0.0))


def _divide_by_rho(poly: Polynomial) -> Polynomial:
    """Return poly / rho; poly must vanish at rho = 0 (true for f' and for g)."""
    coef = poly.coef
    if abs(coef[0]) > 1e-14 * max(1.0, float(np.max(np.abs(coef)))):
        raise ValueError("polynomial does not vanish at rho = 0")
    return Polynomial(coef[1:]) if len(coef) > 1 else Polynomial([0.0])


def _strain_energy_form(poisson_ratio: float):
    """Return B(x, y) = int (x_r y_r + x_t y_t + nu (x_r y_t + x_t y_r)) rho drho.

    x and y are (radial, hoop) strain pairs; B(e, e) is the integrand of Eq. 9/12
    ((e_r + e_t)^2 - 2 (1 - nu) e_r e_t = e_r^2 + e_t^2 + 2 nu e_r e_t).
    """

    def form(x: tuple[Polynomial, Polynomial], y: tuple[Polynomial, Polynomial]) -> float:
        integrand = x[0] * y[0] + x[1] * y[1] + poisson_ratio * (x[0] * y[1] + x[1] * y[0])
        return _integral01(integrand * _RHO)

    return form


def derive_membrane_minimum(poisson_ratio: float) -> tuple[float, float, float]:
    """Return (kappa0, kappa1, I2_min): Eq. 15, the in-plane field that minimises U2.

    Strains in units of (d0/a)^2: e_r = g' + f'^2/2, e_t = g / rho, with
    g = sum_i kappa_i rho (1 - rho) rho^i. I2 = kappa.A.kappa + 2 b.kappa + c.
    """
    f_prime = shape_polynomial(poisson_ratio).deriv()
    form = _strain_energy_form(poisson_ratio)
    basis = [_RHO * (1.0 - _RHO) * _RHO**i for i in range(2)]
    basis_strains = [(g.deriv(), _divide_by_rho(g)) for g in basis]
    rotation_strain = (f_prime**2 / 2.0, Polynomial([0.0]))
    a_matrix = np.array([[form(x, y) for y in basis_strains] for x in basis_strains])
    b_vector = np.array([form(x, rotation_strain) for x in basis_strains])
    c_scalar = form(rotation_strain, rotation_strain)
    kappa = -np.linalg.solve(a_matrix, b_vector)
    i2_min = c_scalar + float(kappa @ b_vector)
    return float(kappa[0]), float(kappa[1]), i2_min


def membrane_energy_integral(poisson_ratio: float, kappa0: float, kappa1: float) -> float:
    """Return I2(kappa0, kappa1) = int (e_r^2 + e_t^2 + 2 nu e_r e_t) rho drho (for checks)."""
    f_prime = shape_polynomial(poisson_ratio).deriv()
    g = _RHO * (1.0 - _RHO) * (kappa0 + kappa1 * _RHO)
    strain = (g.deriv() + f_prime**2 / 2.0, _divide_by_rho(g))
    return _strain_energy_form(poisson_ratio)(strain, strain)


@lru_cache(maxsize=32)
def ritz_coefficients(poisson_ratio: float = 0.5) -> RitzCoefficients:
    """Derive the Ritz constants for Poisson's ratio nu (0 <= nu <= 0.5), cached.

    >>> c = ritz_coefficients(0.5)
    >>> round(c.eq21_bending, 3), round(c.eq21_stretching, 2), round(c.eq22, 3)
    (0.882, 1.61, 0.657)
    """
    nu = float(poisson_ratio)
    if not (0.0 <= nu <= 0.5):
        raise ValueError(f"poisson_ratio must be in [0, 0.5], got {poisson_ratio!r}")
    f = shape_polynomial(nu)
    f_prime = f.deriv()
    f_second = f_prime.deriv()
    slope_over_rho = _divide_by_rho(f_prime)
    bending = f_second**2 + slope_over_rho**2 + 2.0 * nu * f_second * slope_over_rho
    i1 = _integral01(bending * _RHO)
    kappa0, kappa1, i2_min = derive_membrane_minimum(nu)
    return RitzCoefficients(
        poisson_ratio=nu,
        shape_k=(1.0 + nu) / (5.0 + nu),
        kappa0=kappa0,
        kappa1=kappa1,
        alpha=i1 / (12.0 * (1.0 - nu**2)),
        beta=i2_min / (1.0 - nu**2),
        gamma=2.0 * _integral01(f * _RHO),
        maxwell_j=_integral01(f_prime**2 * _RHO),
        clamp_strain=-(kappa0 + kappa1) + 0.5 * float(f_prime(1.0)) ** 2,  # g'(1) + f'(1)^2/2
    )


def deflection_shape(rho: np.ndarray, poisson_ratio: float) -> np.ndarray:
    """Return f(rho) = w / d0 at normalised radii rho = r / a."""
    k = (1.0 + poisson_ratio) / (5.0 + poisson_ratio)
    rho2 = np.square(rho)
    return (1.0 - rho2) * (1.0 - k * rho2)


def radial_shape(rho: np.ndarray, coefficients: RitzCoefficients) -> np.ndarray:
    """Return g(rho) = u a / d0^2 = rho (1 - rho)(kappa0 + kappa1 rho)."""
    return rho * (1.0 - rho) * (coefficients.kappa0 + coefficients.kappa1 * rho)


def eq13_as_printed(rho: np.ndarray, poisson_ratio: float) -> np.ndarray:
    """Return the paper's Eq. 13 shape as printed (for the record: it dips below 0)."""
    k_printed = (5.0 + poisson_ratio) / (1.0 + poisson_ratio)
    return (1.0 - np.square(rho)) ** 2 * (1.0 - k_printed * np.square(rho))


def eq13_zero_crossing(poisson_ratio: float) -> float:
    """Return rho where the printed Eq. 13 crosses zero: sqrt((1+nu)/(5+nu))."""
    return math.sqrt((1.0 + poisson_ratio) / (5.0 + poisson_ratio))
