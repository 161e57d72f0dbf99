"""Synodic ↔ inertial transformations for CR3BP states (thesis App A-ii, App J).

Nondimensional: the synodic frame rotates at ω = 1 about z, and coincides with the
barycentric inertial frame at t = `t_ref` (default 0). Positions rotate by
R(θ) with θ = t − t_ref; velocities pick up the transport term ω × r
(thesis eq. A-78, A-79).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._errors import check_x64

__all__ = ["synodic_to_inertial", "inertial_to_synodic", "rotation_z"]


def rotation_z(theta: ArrayLike) -> Float[Array, "... 3 3"]:
    """C_s^i: rotation about z by θ, mapping synodic axes to inertial axes."""
    check_x64()
    theta = jnp.asarray(theta)
    c, s = jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack(
        [jnp.stack([c, -s, zero], -1), jnp.stack([s, c, zero], -1), jnp.stack([zero, zero, one], -1)],
        -2,
    )


def synodic_to_inertial(
    state: Float[ArrayLike, "... 6"], t: ArrayLike, t_ref: ArrayLike = 0.0, omega: ArrayLike = 1.0
) -> Float[Array, "... 6"]:
    """Synodic `[r, v]` at time `t` → barycentric inertial `[R, V]` (eq. A-78, A-79).

    R = C r, V = C(v + ω ẑ × r), with C = `rotation_z(ω(t − t_ref))`; ω = 1 in
    nondimensional CR3BP units. Works on `(6,)` or batches `(..., 6)` with matching
    `t`. This is also the rotating frame of the three-body problem (eq. 2-6, 2-7).
    """
    state = jnp.asarray(state)
    c = rotation_z(omega * (jnp.asarray(t) - t_ref))
    r, v = state[..., :3], state[..., 3:]
    w = jnp.array([0.0, 0.0, 1.0]) * omega
    big_r = jnp.einsum("...ij,...j->...i", c, r)
    big_v = jnp.einsum("...ij,...j->...i", c, v + jnp.cross(w, r))
    return jnp.concatenate([big_r, big_v], axis=-1)


def inertial_to_synodic(
    state: Float[ArrayLike, "... 6"], t: ArrayLike, t_ref: ArrayLike = 0.0, omega: ArrayLike = 1.0
) -> Float[Array, "... 6"]:
    """Inverse of `synodic_to_inertial`: r = Cᵀ R, v = Cᵀ V − ω ẑ × r."""
    check_x64()
    state = jnp.asarray(state)
    ct = jnp.swapaxes(rotation_z(omega * (jnp.asarray(t) - t_ref)), -1, -2)
    w = jnp.array([0.0, 0.0, 1.0]) * omega
    r = jnp.einsum("...ij,...j->...i", ct, state[..., :3])
    v = jnp.einsum("...ij,...j->...i", ct, state[..., 3:]) - jnp.cross(w, r)
    return jnp.concatenate([r, v], axis=-1)
