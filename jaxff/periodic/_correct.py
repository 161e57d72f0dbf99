"""Symmetric half-period differential correction of halo and Lyapunov orbits
(thesis 3.2.2, method 1, eq. 3-13 to 3-16 and 3-27/3-28; Howell 1984).

A periodic orbit symmetric about the x–z plane starts on it perpendicularly,
X₀ = (x, 0, z, 0, ẏ, 0), and crosses it perpendicularly again at τ = T/2:
y(τ) = ẋ(τ) = ż(τ) = 0. Newton's method solves these three equations for three of
(x, z, ẏ, τ) with the fourth fixed. The Jacobian D_f is `jax.jacfwd` of the residual
through the diffrax solve (it equals the thesis's [Φ₄₃ Φ₄₅ f₄; Φ₆₃ Φ₆₅ f₆; Φ₂₃ Φ₂₅ f₂]).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._cr3bp import cr3bp_rhs
from .._errors import ConvergenceError, JaxffInputError, check_mu, check_state, check_x64, is_concrete
from .._propagate import flow

__all__ = ["PeriodicOrbit", "correct_halo"]

# Which entries of X₀ are unknowns, for each fixed coordinate.
_FREE = {"x": (2, 4), "z": (0, 4)}


class PeriodicOrbit(eqx.Module):
    """A corrected periodic orbit of the CR3BP.

    **Fields:**

    - `state0`: initial state `(6,)` on the x–z plane, nondimensional.
    - `period`: full period T = 2τ, nondimensional time.
    - `mu`: mass ratio.
    - `converged`: whether the residual reached `tol`.
    - `iterations`: Newton iterations taken.
    - `residual`: max-norm of (ẋ, ż, y) at τ, nondimensional.
    - `method`: a label of the correction used (static).
    """

    state0: Float[Array, "6"]
    period: Array
    mu: Array
    converged: Array
    iterations: Array
    residual: Array
    method: str = eqx.field(static=True, default="")


def _residual_fn(mu, base, fix, rtol, atol):
    i, j = _FREE[fix]

    def residual(u):
        x0 = base.at[i].set(u[0]).at[j].set(u[1])
        xf = flow(cr3bp_rhs, x0, 0.0, u[2], mu, rtol=rtol, atol=atol)
        return jnp.stack([xf[3], xf[5], xf[1]])  # (ẋ, ż, y) at τ: eq. 3-13

    return residual


@eqx.filter_jit
def _correct(mu, base, tau, *, fix, tol, max_iter, rtol, atol):
    i, j = _FREE[fix]
    u0 = jnp.stack([base[i], base[j], tau])
    u, k, res = _newton(_residual_fn(mu, base, fix, rtol, atol), u0, tol, max_iter)
    return base.at[i].set(u[0]).at[j].set(u[1]), u[2], k, res


def _newton(residual, u0, tol, max_iter):
    # One forward-mode solve per iteration yields both the residual (the primal) and
    # its Jacobian D_f (the tangents); they are carried to the next step.
    def value_and_jac(u):
        jac, f = jax.jacfwd(lambda v: (residual(v), residual(v)), has_aux=True)(u)
        return f, jac

    def cond(carry):
        _, f, _, k = carry
        res = jnp.max(jnp.abs(f))
        return (res > tol) & (k < max_iter) & jnp.isfinite(res)

    def body(carry):
        u, f, jac, k = carry
        u = u - jnp.linalg.solve(jac, f)  # eq. 3-16
        f, jac = value_and_jac(u)
        return u, f, jac, k + 1

    f0, jac0 = value_and_jac(u0)
    u, f, _, k = jax.lax.while_loop(cond, body, (u0, f0, jac0, jnp.asarray(0)))
    return u, k, jnp.max(jnp.abs(f))


def correct_halo(
    mu: ArrayLike,
    state0_guess: Float[Array, "6"],
    half_period_guess: ArrayLike,
    *,
    fix: str = "x",
    tol: float = 1e-12,
    max_iter: int = 50,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    throw: bool = True,
) -> PeriodicOrbit:
    """Correct a symmetric halo (or planar Lyapunov) orbit by Newton's method.

    Thesis 3.2.2, method 1: unknowns (z, ẏ, τ) with x fixed (`fix="x"`, eq. 3-16) or
    (x, ẏ, τ) with z fixed (`fix="z"`, eq. 3-27); residual (ẋ, ż, y) at t = τ.

    **Arguments:**

    - `mu`: mass ratio.
    - `state0_guess`: `(6,)` guess; y, ẋ, ż are set to 0.
    - `half_period_guess`: guess of τ = T/2, nondimensional.
    - `fix`: `"x"` or `"z"`, the coordinate held fixed.
    - `tol`: convergence threshold on max|(ẋ, ż, y)(τ)|.
    - `max_iter`: Newton iteration limit.
    - `rtol`, `atol`: integrator tolerances (tighter than `tol` so the residual is
      not integrator noise).
    - `throw`: raise `ConvergenceError` when not converged (only outside `jit`;
      inside, read `converged`).

    **Returns:** a `PeriodicOrbit`. Works under `jit` and `vmap` (over guesses or μ).
    """
    check_x64()
    check_mu(mu)
    check_state(state0_guess, 6, "state0_guess")
    if fix not in _FREE:
        raise JaxffInputError(f"fix must be 'x' or 'z'; got {fix!r}")
    base = jnp.asarray(state0_guess, dtype=float).at[jnp.array([1, 3, 5])].set(0.0)
    mu_arr = jnp.asarray(mu, dtype=float)
    tau0 = jnp.asarray(half_period_guess, dtype=float)
    state0, tau, k, res = _correct(
        mu_arr, base, tau0, fix=fix, tol=tol, max_iter=max_iter, rtol=rtol, atol=atol
    )
    orbit = PeriodicOrbit(
        state0=state0,
        period=2.0 * tau,
        mu=mu_arr,
        converged=res <= tol,
        iterations=k,
        residual=res,
        method=f"half-period symmetric correction, {fix} fixed (thesis 3.2.2 method 1)",
    )
    if throw and is_concrete(orbit.converged) and not bool(orbit.converged):
        raise ConvergenceError(
            f"correct_halo did not converge: residual max|(xdot, zdot, y)(T/2)| = "
            f"{float(res):.3e} > tol = {tol:.1e} after {int(k)} of {max_iter} iterations "
            f"(state0 = {np.asarray(state0)}, T/2 = {float(tau):.6f})."
        )
    return orbit
