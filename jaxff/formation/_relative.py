"""Relative motion in the chief's orbital frame (thesis 4.2, eq. 4-13 to 4-17).

The frame (eq. 4-13): e_x = r/|r|, e_z = r × v/|r × v|, e_y = e_z × e_x, from the chief's
synodic position and velocity. C = [e_x e_y e_z] maps orbital to synodic components
(eq. 4-14), Ω̃ = CᵀĊ (eq. 4-15). With ρ_syn = C ρ,

    ρ̈ = Cᵀ [a(X_c + Δ) − a(X_c)] − 2Ω̃ρ̇ − (Ω̃̇ + Ω̃²)ρ        (eq. 4-16, 4-17)

where a is the synodic acceleration of the chosen vector field (CR3BP or the disturbed
model of 3.3, which carries the SRP and planet differences of eq. 4-17) and
Δ = (Cρ, Ċρ + Cρ̇). Ċ and C̈ (hence Ω, Ω̇) come from `jax.jvp` of C along the chief's
flow — exact, no finite differences. The thesis's ω-terms of eq. 4-17 are inside a,
which is written in the rotating synodic frame.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._cr3bp import cr3bp_rhs
from .._errors import check_x64

__all__ = ["orbital_frame", "orbital_frame_rates", "relative_rhs", "to_orbital", "from_orbital"]


def orbital_frame(chief_state: Float[Array, "6"]) -> Float[Array, "3 3"]:
    """C (eq. 4-14): columns e_x, e_y, e_z of the chief's orbital frame in synodic axes."""
    check_x64()
    r, v = chief_state[:3], chief_state[3:]
    ex = r / jnp.linalg.norm(r)
    h = jnp.cross(r, v)
    ez = h / jnp.linalg.norm(h)
    return jnp.stack([ex, jnp.cross(ez, ex), ez], axis=1)


def _unskew(m):
    return jnp.stack([m[2, 1], m[0, 2], m[1, 0]])


def orbital_frame_rates(vector_field, t, chief_state, args):
    """(C, Ċ, C̈, Ω, Ω̇): the frame, its derivatives along the chief's flow, and the
    angular velocity Ω (Ω̃ = CᵀĊ, eq. 4-15) and Ω̇ in orbital components."""
    f = lambda x: vector_field(t, x, args)  # noqa: E731  (the chief's field, frozen t)
    fx = f(chief_state)
    c, cdot = jax.jvp(orbital_frame, (chief_state,), (fx,))
    # C̈ = d/dt [∂C/∂X · f(X)] = ∂²C/∂X²[f, f] + ∂C/∂X · (∂f/∂X f + ∂f/∂t)
    g = lambda x: jax.jvp(orbital_frame, (x,), (f(x),))[1]  # noqa: E731
    _, cddot_x = jax.jvp(g, (chief_state,), (fx,))
    _, ft = jax.jvp(lambda tt: vector_field(tt, chief_state, args), (t,), (jnp.ones_like(t),))
    cddot = cddot_x + jax.jvp(orbital_frame, (chief_state,), (ft,))[1]
    w_skew = c.T @ cdot
    wdot_skew = cdot.T @ cdot + c.T @ cddot  # d/dt (CᵀĊ)
    return c, cdot, cddot, _unskew(w_skew), _unskew(wdot_skew)


def relative_rhs(t, y: Float[Array, "12"], args) -> Float[Array, "12"]:
    """Chief + deputy-relative field: y = (chief state (6), ρ (3), ρ̇ (3)) with ρ in the
    chief's orbital frame (eq. 4-17). `args = (vector_field, field_args)`, e.g.
    `(cr3bp_rhs, mu)` or `(disturbed_rhs, model)`."""
    vector_field, fargs = args
    xc, rho, rhod = y[:6], y[6:9], y[9:12]
    c, cdot, cddot, _, _ = orbital_frame_rates(vector_field, t, xc, fargs)
    fc = vector_field(t, xc, fargs)
    xd = xc + jnp.concatenate([c @ rho, cdot @ rho + c @ rhod])
    da = vector_field(t, xd, fargs)[3:] - fc[3:]
    w = c.T @ cdot  # Ω̃
    wdot = cdot.T @ cdot + c.T @ cddot
    rhodd = c.T @ da - 2.0 * w @ rhod - (wdot + w @ w) @ rho
    return jnp.concatenate([fc, rhod, rhodd])


def to_orbital(chief_state, deputy_state, vector_field=cr3bp_rhs, args=None, t=0.0) -> Float[Array, "6"]:
    """Deputy relative state (ρ, ρ̇) in the chief's orbital frame (eq. 4-15, 4-16)."""
    c, cdot, *_ = orbital_frame_rates(vector_field, jnp.asarray(t, dtype=float), chief_state, args)
    d = deputy_state - chief_state
    return jnp.concatenate([c.T @ d[:3], c.T @ (d[3:] - cdot @ (c.T @ d[:3]))])


def from_orbital(chief_state, rel_state, vector_field=cr3bp_rhs, args=None, t=0.0) -> Float[Array, "6"]:
    """Inverse of `to_orbital`: the deputy's synodic state."""
    c, cdot, *_ = orbital_frame_rates(vector_field, jnp.asarray(t, dtype=float), chief_state, args)
    rho, rhod = rel_state[:3], rel_state[3:]
    return chief_state + jnp.concatenate([c @ rho, cdot @ rho + c @ rhod])
