"""The general three-body problem (thesis 2.1): inertial, centre-of-mass and rotating
formulations, the ten integrals of motion, and the two case studies of 2.1.4.

A three-body state is a `(3, 6)` array, one row `[x, y, z, vx, vy, vz]` per body.
Units are whatever G, the masses and the lengths are given in (the thesis's case
studies use G = 1, total mass 1, unit distance, so the period is 2π).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._errors import check_x64
from ._frames import inertial_to_synodic, synodic_to_inertial

__all__ = [
    "three_body_rhs",
    "three_body_rotating_rhs",
    "center_of_mass",
    "to_center_of_mass_frame",
    "inertial_to_rotating",
    "rotating_to_inertial",
    "ThreeBodyIntegrals",
    "integrals_of_motion",
    "ThreeBodyCase",
    "equal_masses_case",
    "sun_bary_satellite_case",
]


def _gravity(pos, G, masses):
    # a_i = Σ_{j≠i} G m_j (r_j − r_i)/|r_j − r_i|³ (thesis eq. 2-1, 2-2)
    diff = pos[None, :, :] - pos[:, None, :]  # r_j − r_i, indexed [i, j]
    dist = jnp.linalg.norm(diff + jnp.eye(3)[:, :, None], axis=-1)  # eye avoids 0/0
    inv3 = (1.0 - jnp.eye(3)) / dist**3
    return G * jnp.einsum("ij,j,ijk->ik", inv3, masses, diff)


def three_body_rhs(t: ArrayLike, y: Float[ArrayLike, "3 6"], args) -> Float[Array, "3 6"]:
    """Newtonian three-body vector field in an inertial frame (thesis eq. 2-2, 2-3).

    **Arguments:** `t` (unused), `y` the `(3, 6)` state, `args = (G, masses)` with
    `masses` of shape `(3,)`.
    """
    check_x64()
    del t
    G, masses = args
    y = jnp.asarray(y)
    return jnp.concatenate([y[:, 3:], _gravity(y[:, :3], G, jnp.asarray(masses))], axis=1)


def three_body_rotating_rhs(t: ArrayLike, y: Float[ArrayLike, "3 6"], args) -> Float[Array, "3 6"]:
    """Three-body vector field in a frame rotating at constant ω about z (eq. 2-37).

    r̈ = Σ G m_j r_ij/|r_ij|³ − (2Ω̃ṙ + Ω̃²r), with Ω = (0, 0, ω) and Ω̇ = 0; the
    frame's origin is the (unaccelerated) centre of mass.

    **Arguments:** `args = (G, masses, omega)`.
    """
    del t
    G, masses, omega = args
    y = jnp.asarray(y)
    pos, vel = y[:, :3], y[:, 3:]
    w = jnp.array([0.0, 0.0, 1.0]) * omega
    coriolis = 2.0 * jnp.cross(w, vel)
    centrifugal = jnp.cross(w, jnp.cross(w, pos))
    acc = _gravity(pos, G, jnp.asarray(masses)) - coriolis - centrifugal
    return jnp.concatenate([vel, acc], axis=1)


def center_of_mass(y: Float[ArrayLike, "... 3 6"], masses) -> Float[Array, "... 6"]:
    """Centre-of-mass position and velocity `[r_CoM, v_CoM]` (thesis eq. 2-4)."""
    check_x64()
    masses = jnp.asarray(masses)
    return jnp.einsum("...ij,i->...j", y, masses) / jnp.sum(masses)


def to_center_of_mass_frame(y: Float[ArrayLike, "... 3 6"], masses) -> Float[Array, "... 3 6"]:
    """States relative to the non-rotating centre-of-mass frame (thesis eq. 2-5)."""
    return jnp.asarray(y) - center_of_mass(y, masses)[..., None, :]


def inertial_to_rotating(y: Float[ArrayLike, "... 6"], t: ArrayLike, omega: ArrayLike = 1.0):
    """CoM-inertial `[r, v]` → the frame rotating at ω about z (thesis eq. 2-6, 2-7).

    r_m = Rot(ωt) r, v_m = Rot(ωt) v − Ω × r_m; the same map as
    `inertial_to_synodic` (one implementation, in `_frames.py`).
    """
    return inertial_to_synodic(y, t, 0.0, omega)


def rotating_to_inertial(y: Float[ArrayLike, "... 6"], t: ArrayLike, omega: ArrayLike = 1.0):
    """Inverse of `inertial_to_rotating` (= `synodic_to_inertial` with rate ω)."""
    return synodic_to_inertial(y, t, 0.0, omega)


class ThreeBodyIntegrals(eqx.Module):
    """The ten integrals of motion of the three-body problem (thesis eq. 2-18 to 2-36).

    **Fields:**

    - `c1`: centre-of-mass velocity (1/M) Σ m_k v_k (eq. 2-12).
    - `c2`: r_CoM(t) − t v_CoM, the CoM position at t = 0 (eq. 2-15).
    - `c3`: total angular momentum Σ m_k r_k × v_k (eq. 2-18, 2-19).
    - `c4`: total energy T + V = ½ Σ m_k v_k² − G Σ_{k<j} m_k m_j / r_kj (eq. 2-36).
    """

    c1: Array
    c2: Array
    c3: Array
    c4: Array

    def as_array(self) -> Float[Array, "... 10"]:
        """The ten constants `[c11, c12, c13, c21, c22, c23, c31, c32, c33, c4]`."""
        return jnp.concatenate([self.c1, self.c2, self.c3, self.c4[..., None]], axis=-1)


def integrals_of_motion(t: ArrayLike, y: Float[ArrayLike, "... 3 6"], G, masses) -> ThreeBodyIntegrals:
    """Evaluate the ten integrals of motion at time(s) `t` for inertial state(s) `y`."""
    masses, t, y = jnp.asarray(masses), jnp.asarray(t), jnp.asarray(y)
    com = center_of_mass(y, masses)
    c1 = com[..., 3:]
    c2 = com[..., :3] - t[..., None] * c1
    pos, vel = y[..., :3], y[..., 3:]
    c3 = jnp.einsum("i,...ik->...k", masses, jnp.cross(pos, vel))
    kinetic = 0.5 * jnp.einsum("i,...i->...", masses, jnp.sum(vel**2, -1))
    potential = 0.0
    for i, j in ((0, 1), (1, 2), (0, 2)):
        rij = jnp.linalg.norm(pos[..., j, :] - pos[..., i, :], axis=-1)
        potential = potential - G * masses[i] * masses[j] / rij
    return ThreeBodyIntegrals(c1=c1, c2=c2, c3=c3, c4=kinetic + potential)


class ThreeBodyCase(eqx.Module):
    """A three-body initial value problem: `y0` `(3, 6)`, `G`, `masses`, `omega`,
    and `period` (2π/ω). `y0` is inertial (CoM frame where the CoM is at rest)."""

    y0: Array
    G: float
    masses: Array
    omega: float
    period: float


def equal_masses_case(com_velocity=(0.5, 1.0, 0.0), *, rounded: bool = False) -> ThreeBodyCase:
    """Thesis 2.1.4.1: three equal masses 1/3 on an equilateral triangle of side 1.

    G = 1, so ω = √(GM/r³) = 1 and the period is 2π. The bodies start on the
    Lagrange equilateral solution, rigidly rotating about the CoM (thesis rounds
    1/√3 to 0.5774), plus a uniform CoM velocity (thesis: (0.5, 1, 0); pass zeros
    for Fig. 2-4/2-5). `rounded=True` uses the thesis's printed 4-digit positions
    and velocities instead, which start slightly off the equilateral solution.
    """
    omega = 1.0
    if rounded:
        pos = np.array([[0.0, 0.5774, 0.0], [-0.5, -0.2887, 0.0], [0.5, -0.2887, 0.0]])
        vel = np.array([[-0.0774, 1.0, 0.0], [0.7887, 0.5, 0.0], [0.7887, 1.5, 0.0]])
        vel = vel - np.array([0.5, 1.0, 0.0]) + np.asarray(com_velocity, float)
    else:
        s = 1.0 / np.sqrt(3.0)
        pos = np.array([[0.0, s, 0.0], [-0.5, -0.5 * s, 0.0], [0.5, -0.5 * s, 0.0]])
        vel = np.cross([0.0, 0.0, omega], pos) + np.asarray(com_velocity, float)
    y0 = np.concatenate([pos, vel], axis=1)
    return ThreeBodyCase(y0=jnp.asarray(y0), G=1.0, masses=jnp.full(3, 1.0 / 3.0), omega=omega, period=2 * np.pi)


def sun_bary_satellite_case() -> ThreeBodyCase:
    """Thesis 2.1.4.2: Sun, Earth–Moon barycentre and a 1000 kg satellite near L1.

    Unit masses 0.999996959987480, 3.040012519674380e-6, 5.028573684083036e-28 (sum
    1), G = 1, Sun–Bary distance 1, so ω = 1. The bodies start at rest in the
    rotating frame at Sun (0,0,0), Bary (1,0,0), satellite (0.992, 0, −0.001783),
    shifted so that the centre of mass is the origin (the rotating frame of eq. 2-37
    is centred there); `y0` is the corresponding inertial state at t = 0.
    """
    masses = np.array([0.999996959987480, 3.040012519674380e-6, 5.028573684083036e-28])
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.992, 0.0, -0.001783]])
    pos = pos - (masses @ pos) / masses.sum()
    vel = np.cross([0.0, 0.0, 1.0], pos)
    y0 = np.concatenate([pos, vel], axis=1)
    return ThreeBodyCase(y0=jnp.asarray(y0), G=1.0, masses=jnp.asarray(masses), omega=1.0, period=2 * np.pi)
