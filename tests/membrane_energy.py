"""An independent reference for the inflated dielectric balloon: minimise its energy.

Written apart from the package (which shoots the equilibrium ODEs from the pole): a
meridian of N straight elements on the undeformed disk (reference radius R_i = a i/N),
nodes (r_i, z_i) free except r_0 = 0 (axis) and r_N = a, z_N = 0 (clamp). Per element,
meridian stretch l1 = |node_{i+1} - node_i| / (R_{i+1} - R_i), hoop stretch l2 = r/R at
the element's midpoint, and the free energy at fixed voltage

    G = sum 2 pi R dR [ mu H/2 (l1^2 + l2^2 + 1/(l1 l2)^2 - 3) - (eps V^2 / 2h) l1 l2 ] - p Vol,

h = H/(l1 l2) the current thickness (the electric term is -C V^2/2 of the element, the
battery's work included), Vol the exact volume under the piecewise-conical meridian. With
a water column (density rho, p the head at the clamp plane z = 0) the load's potential
is -p Vol + rho g int z dV: the reservoir supplies water at pressure p, and the water in
the dome rises against gravity (the second term is the water's potential energy). The
minimum is found by Newton's method on the analytic gradient with a finite-difference
Hessian; the apex is extrapolated to h -> 0 from two meshes (error O(1/N^2)).

Constants are the SI values themselves, not the package's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

EPS0_F_PER_M = 8.8541878128e-12  # CODATA 2018 vacuum permittivity


@dataclass(frozen=True)
class Disc:
    """The specimen in SI units: clamp radius a, thickness H, Young's modulus E, eps_r."""

    radius_m: float
    thickness_m: float
    youngs_modulus_pa: float
    permittivity_rel: float = 2.72
    prestretch: float = 1.0  # the stress-free disk has radius a / prestretch, clamped at a

    @property
    def mu_pa(self) -> float:
        return self.youngs_modulus_pa / 3.0  # incompressible: E = 3 mu


def _unpack(u: np.ndarray, n: int, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Return all r_i, z_i from the unknowns u = [z_0, r_1, z_1, ..., r_{N-1}, z_{N-1}]."""
    r = np.concatenate([[0.0], u[1::2], [radius_m]])
    z = np.concatenate([u[0::2], [0.0]])
    return r, z


def energy_and_gradient(
    u: np.ndarray, disc: Disc, n: int, pressure_pa: float, voltage_v: float, rho_g: float = 0.0
) -> tuple[float, np.ndarray]:
    """Return G (J) and dG/du for the node-ordered unknowns u (m); rho_g in N/m^3 (0: no water)."""
    a, big_h, mu = disc.radius_m, disc.thickness_m, disc.mu_pa
    electric = disc.permittivity_rel * EPS0_F_PER_M * voltage_v**2 / (2.0 * big_h)  # eps V^2 / 2H
    r, z = _unpack(u, n, a)
    ref = np.linspace(0.0, a / disc.prestretch, n + 1)
    dref = a / disc.prestretch / n
    mid_ref = 0.5 * (ref[:-1] + ref[1:])
    weight = 2.0 * math.pi * mid_ref * dref
    dr, dz = np.diff(r), np.diff(z)
    l1 = np.hypot(dr, dz) / dref
    l2 = 0.5 * (r[:-1] + r[1:]) / mid_ref
    j = l1 * l2
    density = 0.5 * mu * big_h * (l1**2 + l2**2 + 1.0 / j**2 - 3.0) - electric * j * j
    volume_terms = math.pi / 3.0 * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2) * (z[:-1] - z[1:])
    g = float(np.sum(weight * density) - pressure_pa * np.sum(volume_terms))
    # int z dV over the slab of each conical piece: pi/12 (z_i - z_{i+1}) (each term below)
    za, zb, ra, rb = z[:-1], z[1:], r[:-1], r[1:]
    moment = (
        math.pi / 12.0 * (za - zb) * (ra * ra * (3.0 * za + zb) + 2.0 * ra * rb * (za + zb) + rb * rb * (za + 3.0 * zb))
    )
    g += rho_g * float(np.sum(moment))
    d_l1 = weight * (mu * big_h * (l1 - 1.0 / (l1**3 * l2**2)) - 2.0 * electric * l1 * l2**2)
    d_l2 = weight * (mu * big_h * (l2 - 1.0 / (l1**2 * l2**3)) - 2.0 * electric * l1**2 * l2)
    grad_r, grad_z = np.zeros(n + 1), np.zeros(n + 1)
    c1 = d_l1 / (l1 * dref * dref)
    grad_r[1:] += c1 * dr
    grad_r[:-1] -= c1 * dr
    grad_z[1:] += c1 * dz
    grad_z[:-1] -= c1 * dz
    half = d_l2 / (2.0 * mid_ref)
    grad_r[:-1] += half
    grad_r[1:] += half
    height = z[:-1] - z[1:]
    grad_r[:-1] -= pressure_pa * math.pi / 3.0 * (2.0 * r[:-1] + r[1:]) * height
    grad_r[1:] -= pressure_pa * math.pi / 3.0 * (r[:-1] + 2.0 * r[1:]) * height
    spread = pressure_pa * math.pi / 3.0 * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2)
    grad_z[:-1] -= spread
    grad_z[1:] += spread
    if rho_g:
        c = rho_g * math.pi / 12.0
        shape = ra * ra * (3.0 * za + zb) + 2.0 * ra * rb * (za + zb) + rb * rb * (za + 3.0 * zb)
        dz_ = za - zb
        grad_z[:-1] += c * (shape + dz_ * (3.0 * ra * ra + 2.0 * ra * rb + rb * rb))
        grad_z[1:] += c * (-shape + dz_ * (ra * ra + 2.0 * ra * rb + 3.0 * rb * rb))
        grad_r[:-1] += c * dz_ * (2.0 * ra * (3.0 * za + zb) + 2.0 * rb * (za + zb))
        grad_r[1:] += c * dz_ * (2.0 * ra * (za + zb) + 2.0 * rb * (za + 3.0 * zb))
    out = np.empty_like(u)
    out[0::2] = grad_z[:n]
    out[1::2] = grad_r[1:n]
    return g, out


HALF_BAND = 3  # in node order, an unknown couples to at most 3 neighbours on each side


def banded_hessian(u: np.ndarray, args: tuple, step_m: float) -> np.ndarray:
    """Return the Hessian in solve_banded's layout, by central differences of the gradient.

    Columns 2*HALF_BAND + 1 apart touch disjoint rows, so they are perturbed together:
    2 (2*HALF_BAND + 1) gradients give the whole band.
    """
    size = u.size
    colors = 2 * HALF_BAND + 1
    bands = np.zeros((colors, size))
    rows = np.arange(size)
    for color in range(colors):
        columns = np.arange(color, size, colors)
        step = np.zeros(size)
        step[columns] = step_m
        column_of_row = columns[np.clip(np.rint((rows - color) / colors).astype(int), 0, columns.size - 1)]
        near = np.abs(rows - column_of_row) <= HALF_BAND
        diff = (energy_and_gradient(u + step, *args)[1] - energy_and_gradient(u - step, *args)[1]) / (2.0 * step_m)
        bands[HALF_BAND + rows[near] - column_of_row[near], column_of_row[near]] = diff[near]
    return bands


def solve_apex(
    disc: Disc, pressure_pa: float, voltage_v: float, n: int, guess_apex_m: float, rho_g: float = 0.0
) -> float:
    """Return the apex height (m) of the energy minimum on an N-element mesh."""
    return float(solve_nodes(disc, pressure_pa, voltage_v, n, guess_apex_m, rho_g)[0])


def solve_nodes(
    disc: Disc, pressure_pa: float, voltage_v: float, n: int, guess_apex_m: float, rho_g: float = 0.0
) -> np.ndarray:
    """Return the unknowns u = [z_0, r_1, z_1, ...] (m) of the energy minimum on an N-element mesh."""
    a = disc.radius_m
    rho = np.linspace(0.0, 1.0, n + 1)
    u = np.empty(2 * n - 1)
    u[0::2] = guess_apex_m * (1.0 - rho[:n] ** 2)
    u[1::2] = a * rho[1:n]
    args = (disc, n, pressure_pa, voltage_v, rho_g)
    for _ in range(80):
        _, grad = energy_and_gradient(u, *args)
        step = solve_banded((HALF_BAND, HALF_BAND), banded_hessian(u, args, 1e-7 * a), -grad)
        size = np.max(np.abs(step)) / a
        u = u + (step if size < 0.02 else step * (0.02 / size))  # damp the first steps
        if size < 1e-12:
            return u
    raise RuntimeError("Newton did not converge")


def dome_volume_m3(disc: Disc, pressure_pa: float, voltage_v: float, guess_apex_m: float, rho_g: float = 0.0) -> float:
    """Return the volume above the clamp plane (m^3), exact under the piecewise-conical
    meridian, extrapolated to h -> 0 from N = 200 and 400 (Richardson, O(h^2))."""
    volumes = []
    for n in (200, 400):
        r, z = _unpack(solve_nodes(disc, pressure_pa, voltage_v, n, guess_apex_m, rho_g), n, disc.radius_m)
        volumes.append(float(np.sum(math.pi / 3.0 * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2) * (z[:-1] - z[1:]))))
    return (4.0 * volumes[1] - volumes[0]) / 3.0


def apex_extrapolated_m(
    disc: Disc, pressure_pa: float, voltage_v: float, guess_apex_m: float, rho_g: float = 0.0
) -> float:
    """Return the apex (m) extrapolated to h -> 0 from N = 200 and 400 (Richardson, O(h^2))."""
    coarse = solve_apex(disc, pressure_pa, voltage_v, 200, guess_apex_m, rho_g)
    fine = solve_apex(disc, pressure_pa, voltage_v, 400, coarse, rho_g)
    return (4.0 * fine - coarse) / 3.0
