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

from .._cr3bp import cr3bp_rhs, jacobi_constant
from .._errors import (
    ConvergenceError,
    JaxffInputError,
    check_finite_scalar,
    check_mu,
    check_state,
    check_x64,
    is_concrete,
)
from .._propagate import _rk8_fixed, flow
from .._sections import _first_crossing
from .._status import Status, solver_status

__all__ = [
    "PeriodicOrbit",
    "correct_halo",
    "correct_halo_crossing",
    "correct_lyapunov",
    "correct_periodic",
]

# The symmetric corrections, by kind: (state indices of the unknowns besides τ,
# state components that vanish at τ). One residual serves them all.
_KINDS = {
    "halo-x": ((2, 4), (3, 5, 1)),  # x fixed: z, ẏ, τ; (ẋ, ż, y)(τ) = 0 (eq. 3-13 to 3-16)
    "halo-z": ((0, 4), (3, 5, 1)),  # z fixed: x, ẏ, τ (eq. 3-27)
    "lyapunov-x": ((4,), (3, 1)),  # planar, x fixed: ẏ, τ; (ẋ, y)(τ) = 0
    "halo-free": ((0, 2, 4), (3, 5, 1)),  # x, z, ẏ, τ (pseudo-arclength families)
}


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
    - `condition`: 2-norm condition number of the last Newton Jacobian (None where the
      solver does not report it).

    `status` gives the `jaxff.Status` code (as data): converged, max iterations,
    non-finite, or ill-conditioned (condition > 1e12).
    """

    state0: Float[Array, "6"]
    period: Array
    mu: Array
    converged: Array
    iterations: Array
    residual: Array
    method: str = eqx.field(static=True, default="")
    condition: Array = None

    @property
    def status(self) -> Array:
        return solver_status(self.converged, self.residual, self.condition)


def _symmetric_residual(field, base, kind, rtol, atol, steps=None):
    """u = (unknown coordinates, τ) ↦ the components of X(τ) that must vanish."""
    free, comps = (jnp.array(c) for c in _KINDS[kind])
    vf, args = field

    def residual(u):
        x0 = base.at[free].set(u[:-1])
        if steps is None:
            xf = flow(vf, x0, 0.0, u[-1], args, rtol=rtol, atol=atol)
        else:
            xf = _rk8_fixed(vf, x0, 0.0, u[-1] / steps, steps, args)
        return xf[comps]

    return residual


@eqx.filter_jit
def _correct(field, base, tau, *, kind, tol, max_iter, rtol, atol, steps=None):
    free = jnp.array(_KINDS[kind][0])
    u0 = jnp.concatenate([base[free], tau[None]])
    u, k, res, cnd = _newton(
        _symmetric_residual(field, base, kind, rtol, atol, steps), u0, tol, max_iter, with_condition=True
    )
    return base.at[free].set(u[:-1]), u[-1], k, res, cnd


def _step(jac, f, weight):
    m, n = jac.shape
    if m == n:
        return -jnp.linalg.solve(jac, f)  # eq. 3-16
    if m < n:
        # Minimum-norm update of eq. 3-24: min ΔuᵀQΔu subject to D_f Δu = −f.
        wjt = weight[:, None] * jac.T  # Q⁻¹ D_fᵀ with Q diagonal
        return -wjt @ jnp.linalg.solve(jac @ wjt, f)
    return -jnp.linalg.lstsq(jac, f)[0]  # over-determined: Gauss–Newton


def _value_and_jacfwd(residual):
    """u ↦ (residual(u), ∂residual/∂u) from one forward-mode pass: the primal is also the
    aux output of `jacfwd`, so the solve inside `residual` is traced once."""

    def value_and_jac(u):
        def twice(v):
            r = residual(v)
            return r, r

        jac, f = jax.jacfwd(twice, has_aux=True)(u)
        return f, jac

    return value_and_jac


def _newton(residual, u0, tol, max_iter, weight=None, backtrack=4, with_condition=False, value_and_jac=None):
    """Newton's method in a `lax.while_loop`, with Jacobians from `jax.jacfwd`.

    One forward-mode solve per trial point yields both the residual (the primal)
    and its Jacobian (the tangents). A step that does not reduce max|f| is halved
    up to `backtrack` times (only then are extra solves spent); a plain Newton step
    is taken whenever it reduces the residual, so quadratic convergence is kept.

    The loop runs over trial points, not Newton steps: each pass evaluates one trial
    and either accepts it (a new Newton step starts from it) or halves the step. So the
    solve inside `residual` appears once in the compiled graph (the first guess, the
    full step and the backtracking share it), which cuts the compile time about
    threefold; under `vmap` every lane advances independently.

    `value_and_jac` (optional) replaces the `jacfwd` of `residual`: u ↦ (f, ∂f/∂u, aux),
    where aux (e.g. ∂f/∂p for the parameters p, riding on the same solve) is returned,
    taken at the solution, as a fourth output.
    """
    u0 = jnp.asarray(u0, dtype=float)
    weight = jnp.ones_like(u0) if weight is None else jnp.asarray(weight, dtype=float)
    with_aux = value_and_jac is not None
    if with_aux:
        f_shape, j_shape, aux_shape = jax.eval_shape(value_and_jac, u0)
    else:  # shapes from the residual alone: tracing its Jacobian only for shapes costs trace time
        plain = _value_and_jacfwd(residual)
        value_and_jac = lambda u: (*plain(u), None)  # noqa: E731
        f_shape = jax.eval_shape(residual, u0)
        j_shape, aux_shape = jax.ShapeDtypeStruct(f_shape.shape + u0.shape, f_shape.dtype), None

    def norm(f):
        return jnp.where(jnp.all(jnp.isfinite(f)), jnp.max(jnp.abs(f)), jnp.inf)

    def cond(c):
        return c[-1]

    def body(c):
        u, f, jac, aux, du, ut, h, n_bt, k, first, _ = c
        ft, jt, at = value_and_jac(ut)
        accept = first | (norm(ft) < norm(f)) | (n_bt >= backtrack)
        u, f, jac = (jnp.where(accept, new, old) for new, old in ((ut, u), (ft, f), (jt, jac)))
        aux = jax.tree_util.tree_map(lambda new, old: jnp.where(accept, new, old), at, aux)
        k = jnp.where(accept & ~first, k + 1, k)
        du = jnp.where(accept, _step(jt, ft, weight), du)
        h = jnp.where(accept, 1.0, 0.5 * h)
        n_bt = jnp.where(accept, 0, n_bt + 1)
        res = norm(f)
        pending = ~accept | ((res > tol) & (k < max_iter) & jnp.isfinite(res))
        return u, f, jac, aux, du, u + h * du, h, n_bt, k, jnp.asarray(False), pending

    zeros = lambda sd: jnp.zeros(sd.shape, sd.dtype)  # noqa: E731
    init = (
        u0,
        zeros(f_shape),
        zeros(j_shape),
        jax.tree_util.tree_map(zeros, aux_shape),
        jnp.zeros_like(u0),
        u0,
        jnp.asarray(1.0),
        jnp.asarray(0),
        jnp.asarray(0),
        jnp.asarray(True),
        jnp.asarray(True),
    )
    u, f, jac, aux, *_, k, _, _ = jax.lax.while_loop(cond, body, init)
    out = (u, k, norm(f))
    if with_condition:  # 2-norm condition number of the last Jacobian (ill-conditioning report)
        out += (jnp.linalg.cond(jac),)
    return out + (aux,) if with_aux else out


def _dyn(value, dtype=float):
    # Tolerances and iteration limits travel as arrays, so changing them reuses the
    # compiled solver instead of recompiling (eqx.filter_jit treats Python numbers
    # as static).
    return jnp.asarray(value, dtype=dtype)


def _raise_if_failed(orbit, throw, tol, max_iter, name, what):
    if throw and is_concrete(orbit.converged) and not bool(orbit.converged):
        raise ConvergenceError(
            f"{name} did not converge ({Status(int(orbit.status)).name}): residual {what} = {float(orbit.residual):.3e} > tol = "
            f"{tol:.1e} after {int(orbit.iterations)} of {max_iter} iterations "
            f"(state0 = {np.asarray(orbit.state0)}, T = {float(orbit.period):.6f})."
        )


def _check_common(mu, state0_guess, tol, max_iter):
    check_x64()
    check_mu(mu)
    check_state(state0_guess, 6, "state0_guess")
    if not (tol > 0):
        raise JaxffInputError(f"tol must be > 0; got {tol!r}")
    if int(max_iter) < 0:  # 0 evaluates the guess's residual without a step
        raise JaxffInputError(f"max_iter must be >= 0; got {max_iter!r}")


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
    vector_field=None,
    args=None,
    steps: int | None = None,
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
    - `vector_field`, `args`: another field f(t, y, args) to correct in, e.g.
      `perturbations.disturbed_rhs` with a `DisturbedModel` (thesis 3.3.3.1: the same
      symmetric conditions imposed in the disturbed dynamics). Default `cr3bp_rhs`, μ.
    - `steps`: instead of the adaptive solve, this many fixed Dopri8 steps over [0, τ]
      (`lax.scan`; ~3× faster). For Sun–Earth halos 40–120 steps give the same orbit to
      1e-15 in z₀ and within 5e-14 of the adaptive one (tests/test_periodic.py).

    **Returns:** a `PeriodicOrbit`. Works under `jit` and `vmap` (over guesses or μ).
    """
    _check_common(mu, state0_guess, tol, max_iter)
    check_finite_scalar(half_period_guess, "half_period_guess")
    if fix not in ("x", "z"):
        raise JaxffInputError(f"fix must be 'x' or 'z'; got {fix!r}")
    if is_concrete(state0_guess):  # NumPy here: an eager JAX scatter costs ~1 ms per call
        base = np.array(state0_guess, dtype=float)
        base[[1, 3, 5]] = 0.0
        base = jnp.asarray(base)
    else:
        base = jnp.asarray(state0_guess, dtype=float).at[jnp.array([1, 3, 5])].set(0.0)
    mu_arr = jnp.asarray(mu, dtype=float)
    tau0 = jnp.asarray(half_period_guess, dtype=float)
    field = (cr3bp_rhs, mu_arr) if vector_field is None else (vector_field, args)
    if steps is not None and int(steps) < 8:
        raise JaxffInputError(f"steps must be an integer >= 8; got {steps!r}")
    state0, tau, k, res, cnd = _correct(
        field,
        base,
        tau0,
        kind=f"halo-{fix}",
        tol=_dyn(tol),
        max_iter=_dyn(max_iter, int),
        rtol=rtol,
        atol=atol,
        steps=None if steps is None else int(steps),
    )
    orbit = PeriodicOrbit(
        state0=state0,
        period=2.0 * tau,
        mu=mu_arr,
        converged=res <= tol,
        iterations=k,
        residual=res,
        method=f"half-period symmetric correction, {fix} fixed (thesis 3.2.2 method 1)",
        condition=cnd,
    )
    _raise_if_failed(orbit, throw, tol, max_iter, "correct_halo", "max|(xdot, zdot, y)(T/2)|")
    return orbit


def correct_lyapunov(
    mu: ArrayLike,
    state0_guess: Float[Array, "6"],
    half_period_guess: ArrayLike,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    throw: bool = True,
) -> PeriodicOrbit:
    """Correct a planar Lyapunov orbit: x fixed, unknowns (ẏ, τ), residual (ẋ, y) at τ.

    The planar restriction of thesis 3.2.2 method 1 (z = ż = 0 throughout). A halo
    guess with z = 0 sent to `correct_halo` lands on the same orbit, but this 2×2
    solve stays well-posed at the halo bifurcation, where the 3×3 one is singular.

    **Arguments:** as `correct_halo` (z and ż of the guess are set to 0).

    **Returns:** a `PeriodicOrbit`.
    """
    _check_common(mu, state0_guess, tol, max_iter)
    check_finite_scalar(half_period_guess, "half_period_guess")
    base = jnp.asarray(state0_guess, dtype=float).at[jnp.array([1, 2, 3, 5])].set(0.0)
    mu_arr = jnp.asarray(mu, dtype=float)
    state0, tau, k, res, cnd = _correct(
        (cr3bp_rhs, mu_arr),
        base,
        jnp.asarray(half_period_guess, dtype=float),
        kind="lyapunov-x",
        tol=_dyn(tol),
        max_iter=_dyn(max_iter, int),
        rtol=rtol,
        atol=atol,
    )
    orbit = PeriodicOrbit(
        state0=state0,
        period=2.0 * tau,
        mu=mu_arr,
        converged=res <= tol,
        iterations=k,
        residual=res,
        method="planar Lyapunov half-period correction, x fixed",
        condition=cnd,
    )
    _raise_if_failed(orbit, throw, tol, max_iter, "correct_lyapunov", "max|(xdot, y)(T/2)|")
    return orbit


def correct_halo_crossing(
    mu: ArrayLike,
    state0_guess: Float[Array, "6"],
    *,
    weights: Float[Array, "3"] | None = None,
    t_max: float = 2.0 * np.pi,
    tol: float = 1e-12,
    max_iter: int = 50,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    throw: bool = True,
) -> PeriodicOrbit:
    """Thesis 3.2.2 method 2: correct (x, z, ẏ) so that the orbit crosses y = 0
    perpendicularly (ẋ = ż = 0) at its first return to the x–z plane.

    No period guess is needed: the crossing time is found on the trajectory
    (`first_crossing`) and differentiated as an implicit function. Two equations in
    three unknowns: each step is the minimum-norm update of eq. 3-24,
    ΔX = −Q⁻¹D_fᵀ(D_f Q⁻¹ D_fᵀ)⁻¹ F with Q = diag(1/weights), so the orbit found is
    the one nearest the guess in the Q-norm. (The thesis's eq. 3-25 "Q = I gives
    −D_f⁻¹F" holds only for a square D_f.)

    **Arguments:**

    - `mu`, `state0_guess`: as `correct_halo` (y, ẋ, ż set to 0).
    - `weights`: `(3,)` how freely x, z, ẏ may move (Q⁻¹ diagonal; default ones).
      A weight of 0 freezes a coordinate.
    - `t_max`: search window for the crossing, nondimensional time.
    - other arguments as `correct_halo`.

    **Returns:** a `PeriodicOrbit` (period = twice the crossing time).
    """
    _check_common(mu, state0_guess, tol, max_iter)
    w = jnp.ones(3) if weights is None else jnp.asarray(weights, dtype=float)
    check_state(w, 3, "weights")
    if is_concrete(w) and (np.any(np.asarray(w) < 0) or not np.any(np.asarray(w) > 0)):
        raise JaxffInputError(f"weights must be >= 0 and not all 0; got {np.asarray(w)}")
    base = jnp.asarray(state0_guess, dtype=float).at[jnp.array([1, 3, 5])].set(0.0)
    mu_arr = jnp.asarray(mu, dtype=float)
    state0, tau, k, res = _correct_crossing(
        mu_arr, base, w, jnp.asarray(t_max), tol=_dyn(tol), max_iter=_dyn(max_iter, int), rtol=rtol, atol=atol
    )
    orbit = PeriodicOrbit(
        state0=state0,
        period=2.0 * tau,
        mu=mu_arr,
        converged=res <= tol,
        iterations=k,
        residual=res,
        method="first y=0 crossing, minimum-norm update (thesis 3.2.2 method 2, eq. 3-24)",
    )
    _raise_if_failed(orbit, throw, tol, max_iter, "correct_halo_crossing", "max|(xdot, zdot)| at the y=0 crossing")
    return orbit


_CROSSING_FREE = jnp.array(_KINDS["halo-free"][0])  # x, z, ẏ


@eqx.filter_jit
def _correct_crossing(mu, base, weights, t_max, *, tol, max_iter, rtol, atol):
    def crossing(u):
        x0 = base.at[_CROSSING_FREE].set(u)
        return _first_crossing(
            cr3bp_rhs,
            x0,
            mu,
            jnp.asarray(0.0),
            t_max,
            index=1,
            value=0.0,
            direction=0,
            n_grid=256,
            rtol=rtol,
            atol=atol,
        )

    def residual(u):
        c = crossing(u)
        return jnp.stack([c.state[3], c.state[5]])

    u, k, res = _newton(residual, base[_CROSSING_FREE], tol, max_iter, weight=weights)
    return base.at[_CROSSING_FREE].set(u), crossing(u).t, k, res


_FIX_FULL = {"x": 0, "z": 2}


def correct_periodic(
    mu: ArrayLike,
    state0_guess: Float[Array, "6"],
    period_guess: ArrayLike,
    *,
    fix: str = "x",
    tol: float = 1e-11,
    max_iter: int = 50,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    throw: bool = True,
) -> PeriodicOrbit:
    """Full-period correction, for periodic orbits without the x–z symmetry.

    Unknowns: the whole state X₀ and T. Equations (8 for 7 unknowns, consistent):

    - periodicity X(T; X₀) − X₀ = 0 (6);
    - the phase condition f(X̂₀)·(X₀ − X̂₀) = 0, which pins the start to the
      hyperplane through the guess X̂₀ normal to the flow (Doedel et al. 1991);
    - the family parameter: x₀ (`fix="x"`), z₀ (`fix="z"`) or the Jacobi constant
      (`fix="jacobi"`) held at the guess's value.

    Because the Jacobi integral makes one periodicity equation redundant, the
    steps are Gauss–Newton (least squares), which converge quadratically on the
    consistent system.

    **Arguments:**

    - `mu`: mass ratio; `state0_guess`: `(6,)` any state near the orbit.
    - `period_guess`: T, nondimensional.
    - `fix`: `"x"`, `"z"` or `"jacobi"`.
    - `tol`: convergence threshold on max|X(T) − X₀| and the constraints.
    - other arguments as `correct_halo`.

    **Returns:** a `PeriodicOrbit` whose `state0` need not lie on the x–z plane.
    """
    _check_common(mu, state0_guess, tol, max_iter)
    check_finite_scalar(period_guess, "period_guess")
    if fix not in ("x", "z", "jacobi"):
        raise JaxffInputError(f"fix must be 'x', 'z' or 'jacobi'; got {fix!r}")
    mu_arr = jnp.asarray(mu, dtype=float)
    guess = jnp.asarray(state0_guess, dtype=float)
    state0, period, k, res = _correct_full(
        mu_arr,
        guess,
        jnp.asarray(period_guess, dtype=float),
        fix=fix,
        tol=_dyn(tol),
        max_iter=_dyn(max_iter, int),
        rtol=rtol,
        atol=atol,
    )
    # X(T) = X₀ also holds trivially at T = 0; a collapse towards it is a failure.
    orbit = PeriodicOrbit(
        state0=state0,
        period=period,
        mu=mu_arr,
        converged=(res <= tol) & (period > 0.5 * period_guess),
        iterations=k,
        residual=res,
        method=f"full-period correction with phase condition, {fix} fixed",
    )
    _raise_if_failed(orbit, throw, tol, max_iter, "correct_periodic", "max|X(T) - X0| (and constraints)")
    return orbit


@eqx.filter_jit
def _correct_full(mu, guess, period, *, fix, tol, max_iter, rtol, atol):
    f_hat = cr3bp_rhs(0.0, guess, mu)
    f_hat = f_hat / jnp.linalg.norm(f_hat)
    c_hat = jacobi_constant(guess, mu)

    def residual(u):
        x0, t = u[:6], u[6]
        xf = flow(cr3bp_rhs, x0, 0.0, t, mu, rtol=rtol, atol=atol)
        if fix == "jacobi":
            param = jacobi_constant(x0, mu) - c_hat
        else:
            i = _FIX_FULL[fix]
            param = x0[i] - guess[i]
        return jnp.concatenate([xf - x0, jnp.stack([jnp.dot(f_hat, x0 - guess), param])])

    u, k, res = _newton(residual, jnp.concatenate([guess, period[None]]), tol, max_iter)
    return u[:6], u[6], k, res
