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

__all__ = ["encke_rhs", "orbital_frame", "orbital_frame_rates", "relative_rhs", "to_orbital", "from_orbital"]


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


def _point_mass_difference(d, delta):
    """D/|D|³ − d/|d|³ with D = d + δ, without the cancellation of the plain difference
    (Battin 1999, *An Introduction to the Mathematics and Methods of Astrodynamics*, §8.3,
    Encke's method): |D|³ − |d|³ = (|D|² − |d|²)(|D|² + |D||d| + |d|²)/(|D| + |d|), and
    |D|² − |d|² = δ·(2d + δ) from δ alone, so the result carries δ's own relative
    precision (~1e-16) instead of 1e-16/|δ|."""
    big = d + delta
    nd, nb = jnp.sqrt(d @ d), jnp.sqrt(big @ big)
    dsq = delta @ (2.0 * d + delta)  # |D|² − |d|²
    dcube = dsq * (nb * nb + nb * nd + nd * nd) / (nb + nd)  # |D|³ − |d|³
    return (delta * nd**3 - d * dcube) / (nb**3 * nd**3)


def encke_rhs(t, y: Float[Array, "12"], args) -> Float[Array, "12"]:
    """Chief and deputy together in the synodic frame, the deputy as its offset from the
    chief (Encke's form): y = (X_c (6), δ = X_d − X_c (6)),

        Ẋ_c = f(t, X_c),     δ̇ = f(t, X_c + δ) − f(t, X_c).

    `args = (vector_field, field_args)`. For `cr3bp_rhs` the difference is formed without
    cancellation: the rotating-frame terms are linear in δ, and each primary's term is
    −m [D/|D|³ − d/|d|³] by `_point_mass_difference` (Battin §8.3), so δ keeps ~1e-16 of
    its own size. A 1 km Sun–Earth offset is 7e-9 in nondimensional units, where the plain
    difference keeps only ~1e-8 of it; the unstable mode multiplies that by ~1 500 per
    period. Any other field takes the plain difference f(X_c + δ) − f(X_c).

    Units: those of the vector field (nondimensional for the CR3BP, thesis eq. 2-58).
    """
    vector_field, fargs = args
    xc, delta = y[:6], y[6:]
    fc = vector_field(t, xc, fargs)
    if vector_field is not cr3bp_rhs:
        return jnp.concatenate([fc, vector_field(t, xc + delta, fargs) - fc])
    mu = fargs
    r, dr, dv = xc[:3], delta[:3], delta[3:]
    one = jnp.asarray(1.0, dtype=r.dtype)
    p1 = jnp.stack([-mu, 0.0 * mu, 0.0 * mu])
    p2 = jnp.stack([one - mu, 0.0 * mu, 0.0 * mu])
    grav = -(one - mu) * _point_mass_difference(r - p1, dr) - mu * _point_mass_difference(r - p2, dr)
    rot = jnp.stack([dr[0] + 2.0 * dv[1], dr[1] - 2.0 * dv[0], 0.0 * dr[2]])
    return jnp.concatenate([fc, dv, grav + rot])
