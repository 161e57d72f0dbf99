"""Circular restricted three-body problem: vector fields, potential, Jacobi constant,
zero-velocity (Hill) regions and the planar force map.

All kernels are pure JAX functions with diffrax's signature `f(t, y, args)`.
Nondimensional units: larger primary (mass 1−μ) at (−μ, 0, 0), smaller (mass μ)
at (1−μ, 0, 0), unit distance between them, time unit 1/ω (thesis 2.2.2).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from ._errors import check_mu, check_state, check_x64

__all__ = [
    "cr3bp_rhs",
    "cr3bp_rhs_centered",
    "cr3bp_rhs_dimensional",
    "cr3bp_inertial_rhs",
    "cr3bp_jacobian",
    "effective_potential",
    "jacobi_constant",
    "zero_velocity_function",
    "hill_region",
    "force_map",
]


def _distances(x, y, z, mu):
    r1 = jnp.sqrt((x + mu) ** 2 + y**2 + z**2)
    r2 = jnp.sqrt((x - 1.0 + mu) ** 2 + y**2 + z**2)
    return r1, r2


def _grad_u(x, y, z, mu):
    # ∇U of the effective potential (thesis eq. 2-62): the acceleration of a particle
    # at rest in the synodic frame. Shared by the vector field, the force map and the
    # libration-point root solve, so the gravity model lives in one place.
    r1, r2 = _distances(x, y, z, mu)
    k1 = (1.0 - mu) / r1**3
    k2 = mu / r2**3
    return (
        x - k1 * (x + mu) - k2 * (x - 1.0 + mu),
        y - k1 * y - k2 * y,
        -k1 * z - k2 * z,
    )


def cr3bp_rhs(t: ArrayLike, state: Float[ArrayLike, "6"], mu: ArrayLike) -> Float[Array, "6"]:
    """Nondimensional CR3BP vector field, barycentric synodic frame (thesis eq. 2-58).

    ẍ =  x + 2ẏ − (1−μ)(x+μ)/r₁³ − μ(x−1+μ)/r₂³
    ÿ =  y − 2ẋ − (1−μ)y/r₁³ − μy/r₂³
    z̈ =       − (1−μ)z/r₁³ − μz/r₂³

    **Arguments:**

    - `t`: nondimensional time (unused: the system is autonomous).
    - `state`: `[x, y, z, ẋ, ẏ, ż]`, nondimensional.
    - `mu`: mass ratio μ.

    **Returns:** the time derivative of `state`, shape `(6,)`.
    """
    check_x64()
    del t
    x, y, z, vx, vy, vz = jnp.asarray(state)
    ux, uy, uz = _grad_u(x, y, z, mu)
    return jnp.stack([vx, vy, vz, ux + 2.0 * vy, uy - 2.0 * vx, uz])


def cr3bp_rhs_centered(t: ArrayLike, state: Float[ArrayLike, "6"], args) -> Float[Array, "6"]:
    """CR3BP vector field with the origin at a collinear libration point (eq. 2-59).

    The state is measured from the point at `(Lx, 0, 0)`; the frame is only
    translated, so the equations are those of `cr3bp_rhs` with x → x + Lx.

    **Arguments:**

    - `t`: nondimensional time (unused).
    - `state`: state relative to the libration point, nondimensional.
    - `args`: `(mu, Lx)`, Lx the barycentric x of the libration point.
    """
    check_x64()
    mu, lx = args
    shifted = jnp.asarray(state).at[0].add(lx)
    return cr3bp_rhs(t, shifted, mu)


def cr3bp_rhs_dimensional(t: ArrayLike, state: Float[ArrayLike, "6"], args) -> Float[Array, "6"]:
    """Dimensional CR3BP vector field in the synodic frame (thesis eq. 2-39).

    ẍ = ω²x + 2ωẏ − GM₁(x+x₁)/r₁³ − GM₂(x−x₂)/r₂³, etc., with ω = √(G(M₁+M₂)/R³),
    x₁ = μR, x₂ = (1−μ)R (eq. 2-46, 2-47).

    **Arguments:**

    - `t`: time [s] (unused).
    - `state`: `[x, y, z, ẋ, ẏ, ż]` in km and km/s, barycentric synodic frame.
    - `args`: `(GM1, GM2, R)` in km³/s², km³/s² and km.
    """
    check_x64()
    del t
    gm1, gm2, big_r = args
    omega2 = (gm1 + gm2) / big_r**3
    omega = jnp.sqrt(omega2)
    x1 = gm2 / (gm1 + gm2) * big_r
    x2 = big_r - x1
    x, y, z, vx, vy, vz = jnp.asarray(state)
    r1 = jnp.sqrt((x + x1) ** 2 + y**2 + z**2)
    r2 = jnp.sqrt((x - x2) ** 2 + y**2 + z**2)
    k1 = gm1 / r1**3
    k2 = gm2 / r2**3
    ax = omega2 * x + 2.0 * omega * vy - k1 * (x + x1) - k2 * (x - x2)
    ay = omega2 * y - 2.0 * omega * vx - k1 * y - k2 * y
    az = -k1 * z - k2 * z
    return jnp.stack([vx, vy, vz, ax, ay, az])


def cr3bp_inertial_rhs(t: ArrayLike, state: Float[ArrayLike, "6"], mu: ArrayLike) -> Float[Array, "6"]:
    """CR3BP in the barycentric *inertial* frame (thesis App J, eq. A-80).

    The primaries move on circles: larger at −μ(cos t, sin t, 0), smaller at
    (1−μ)(cos t, sin t, 0); at t = 0 the inertial and synodic axes coincide.

    **Arguments:**

    - `t`: nondimensional time (the rotation angle of the synodic frame).
    - `state`: inertial `[X, Y, Z, Ẋ, Ẏ, Ż]`, nondimensional.
    - `mu`: mass ratio μ.
    """
    check_x64()
    c, s, mu = jnp.cos(t), jnp.sin(t), jnp.asarray(mu)
    p1 = jnp.stack([-mu * c, -mu * s, 0.0 * c])
    p2 = jnp.stack([(1.0 - mu) * c, (1.0 - mu) * s, 0.0 * c])
    state = jnp.asarray(state)
    r = state[:3]
    d1 = r - p1
    d2 = r - p2
    acc = -(1.0 - mu) * d1 / jnp.linalg.norm(d1) ** 3 - mu * d2 / jnp.linalg.norm(d2) ** 3
    return jnp.concatenate([state[3:], acc])


def cr3bp_jacobian(state: Float[ArrayLike, "6"], mu: ArrayLike) -> Float[Array, "6 6"]:
    """The 6×6 Jacobian A = ∂f/∂X of `cr3bp_rhs` (thesis eq. 2-80 to 2-82).

    Computed by `jax.jacfwd`, not by hand: the hand-written partials of the thesis
    carry sign errors (see `docs/errata.md`).
    """
    check_x64()
    return jax.jacfwd(cr3bp_rhs, argnums=1)(0.0, state, mu)


def effective_potential(position: Float[ArrayLike, "... 3"], mu: ArrayLike) -> Float[Array, "..."]:
    """Effective (pseudo-)potential U = ½(x²+y²) + (1−μ)/r₁ + μ/r₂ (thesis eq. 2-62).

    **Arguments:**

    - `position`: `(..., 3)` nondimensional positions.
    - `mu`: mass ratio μ.
    """
    check_x64()
    check_mu(mu)
    position = jnp.asarray(position)
    x, y, z = position[..., 0], position[..., 1], position[..., 2]
    r1, r2 = _distances(x, y, z, mu)
    return 0.5 * (x**2 + y**2) + (1.0 - mu) / r1 + mu / r2


def jacobi_constant(state: Float[ArrayLike, "... 6"], mu: ArrayLike) -> Float[Array, "..."]:
    """Jacobi constant C = x² + y² + 2(1−μ)/r₁ + 2μ/r₂ − v² (thesis eq. 2-67).

    Works on a single `(6,)` state or any batch `(..., 6)`.
    """
    check_x64()
    check_state(state, 6)
    state = jnp.asarray(state)
    v2 = jnp.sum(state[..., 3:] ** 2, axis=-1)
    return 2.0 * effective_potential(state[..., :3], mu) - v2


def zero_velocity_function(
    x: Float[ArrayLike, "..."], y: Float[ArrayLike, "..."], mu: ArrayLike, z: ArrayLike = 0.0
) -> Float[Array, "..."]:
    """2U(x, y, z): the Jacobi constant of a particle at rest (thesis eq. 2-84).

    The zero-velocity curve for a Jacobi constant C is the level set 2U = C.
    """
    check_x64()
    x = jnp.asarray(x)
    pos = jnp.stack(jnp.broadcast_arrays(x, jnp.asarray(y), jnp.asarray(z) + 0 * x), -1)
    return 2.0 * effective_potential(pos, mu)


def hill_region(
    C: ArrayLike, mu: ArrayLike, x: Float[ArrayLike, " nx"], y: Float[ArrayLike, " ny"]
) -> Bool[Array, "ny nx"]:
    """Hill region of the plane z = 0 for Jacobi constant C (thesis 2.4).

    **Arguments:**

    - `C`: Jacobi constant.
    - `mu`: mass ratio μ.
    - `x`, `y`: 1-D grid coordinates, nondimensional.

    **Returns:** boolean array `(len(y), len(x))`, True where motion is allowed
    (v² = 2U − C ≥ 0). The boundary is the zero-velocity curve.
    """
    check_x64()
    xx, yy = jnp.meshgrid(jnp.asarray(x), jnp.asarray(y))
    return zero_velocity_function(xx, yy, mu) >= C


def force_map(mu: ArrayLike, x: Float[ArrayLike, " nx"], y: Float[ArrayLike, " ny"]) -> Float[Array, "ny nx"]:
    """Magnitude of the net force per unit mass on a particle at rest (eq. 2-73, 2-74).

    |∇U| in the plane z = 0, nondimensional (multiply by ω²R for m/s² or km/s²).
    Returns an array `(len(y), len(x))`; it vanishes at the five libration points.
    """
    check_x64()
    check_mu(mu)
    xx, yy = jnp.meshgrid(jnp.asarray(x), jnp.asarray(y))
    fx, fy, _ = _grad_u(xx, yy, 0.0, mu)
    return jnp.sqrt(fx**2 + fy**2)
