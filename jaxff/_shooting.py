"""Multiple shooting for any vector field: N patch states joined by N − 1 arcs.

The trajectory is cut at patch points X₀ … X_{N−1} at times t₀ < t₁ < … < t_{N−1}.
Newton's method moves the patches (and, optionally, the arc durations and the epoch
t₀) until every arc lands on the next patch:

    F_i = φ(t_{i+1}; t_i, X_i) − X_{i+1} = 0,   i = 0 … N − 2

plus the optional constraints (periodicity X_{N−1} = X₀ in the chosen components,
fixed components, a fixed Jacobi constant or total duration, a Poincaré phase
condition). The system is underdetermined (7N − 1 unknowns for 6(N − 1) continuity
conditions with free times), so each Newton step is the minimum-norm solution of
J Δu = −F (Pavlak 2013, *Trajectory design and orbit maintenance strategies in
multi-body dynamical regimes*, PhD thesis, Purdue, §3.4; Howell & Pernicka 1988, the
"two-level" method's first level; the thesis's eq. 3-24 minimum-norm update).

- The N − 1 arcs are integrated as one `vmap` batch, each with its state transition
  matrix Φ_i from `jax.jacfwd` through the `Integrator` (6 tangents per arc, not the
  7N of a Jacobian of the whole residual).
- The Jacobian is assembled from the blocks: ∂F_i/∂X_i = Φ_i, ∂F_i/∂X_{i+1} = −I,
  ∂F_i/∂t_{i+1} = f(t_{i+1}, φ_i), ∂F_i/∂t_i = −Φ_i f(t_i, X_i) (the flow identity;
  for a time-dependent field an earlier epoch shift also moves the arc:
  ∂F_i/∂t_k = f(t_{i+1}, φ_i) − Φ_i f(t_i, X_i) for k < i with t_i = t₀ + Σ d_k).
- The step is jaxff's shared `Newton` (backtracking, `lineax` QR for the minimum-norm
  least-squares solve; `lx.SVD` for rank-deficient constraint sets).
- Gradients of the converged solution with respect to `args` (an epoch, an SRP
  area-to-mass ratio, μ) are implicit-function derivatives at the answer,
  du/dp = −J⁺ ∂F/∂p (one forward tangent through the arcs per parameter direction),
  never derivatives of the iterations. Forward mode (`jax.jvp`, `jax.jacfwd`), as every
  jaxff integration.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._aot import aot
from ._cr3bp import jacobi_constant
from ._errors import JaxffInputError, check_precision, check_x64, is_concrete
from ._io import register_result
from ._propagate import Integrator
from ._root import Newton, newton_solve
from ._solution import SolverResult
from ._status import Status, combine_status, raise_if_failed

__all__ = ["ShootingSolution", "multiple_shooting"]


class ShootingSolution(SolverResult):
    """What `multiple_shooting` returns (units and frame: those of the vector field).

    **Fields:**

    - `states` `(N, 6)`: the patch states X_i at the answer.
    - `times` `(N,)`: the patch times t_i.
    - `defects` `(N − 1, 2)`: per arc, |φ(t_{i+1}; t_i, X_i) − X_{i+1}| of the position
      (first three components) and of the velocity (last three), 2-norms, after the solve.
    - `defect_vectors` `(N − 1, 6)`: the same mismatches as vectors.
    - `worst_arc`: the index i of the arc with the largest scaled defect
      (max(|Δr|/tol_r, |Δv|/tol_v)).
    - `periodicity` `(6,)`: X_{N−1} − X₀ (zeros when not periodic).
    - `converged`: every defect and constraint met, arcs of positive length, finite
      answer, Jacobian well conditioned (`Status`).
    - `iterations`, `residual` (the Newton merit: max over arcs and constraints of
      max(|Δr|_∞, |Δv|_∞ · tol_r/tol_v), in position units: ≤ tol_r iff both defects meet
      their tolerances), `status`, `condition` (of the scaled Jacobian).
    """

    states: Float[Array, "N 6"]
    times: Float[Array, " N"]
    defects: Float[Array, "M 2"]
    defect_vectors: Float[Array, "M 6"]
    worst_arc: Int[Array, ""]
    periodicity: Float[Array, "6"]
    converged: Array
    iterations: Array
    residual: Array
    status: Array
    condition: Array


register_result(ShootingSolution)  # savable with jaxff.save / jaxff.load


class _Layout(eqx.Module):
    """Static description of the unknowns and constraints."""

    n: int = eqx.field(static=True)
    free_epoch: bool = eqx.field(static=True)
    free_times: bool = eqx.field(static=True)
    periodic: tuple = eqx.field(static=True)  # components of X_{N-1} − X_0 constrained
    fixed: tuple = eqx.field(static=True)  # (patch, component) pairs held at the guess
    jacobi: bool = eqx.field(static=True)
    duration: bool = eqx.field(static=True)
    phase: bool = eqx.field(static=True)
    vel_weight: float = eqx.field(static=True)  # tol_r / tol_v

    @property
    def n_time(self) -> int:
        return int(self.free_epoch) + (self.n - 1) * int(self.free_times)


def _unpack(u, times0, lay: _Layout):
    n = lay.n
    x = u[: 6 * n].reshape(n, 6)
    rest = u[6 * n :]
    t0 = rest[0] if lay.free_epoch else times0[0]
    if lay.free_times:
        d = rest[int(lay.free_epoch) :]
    else:
        d = jnp.diff(times0)
    t = jnp.concatenate([t0[None], t0 + jnp.cumsum(d)])
    return x, t, d


def _pack(x, times, lay: _Layout):
    parts = [jnp.ravel(x)]
    if lay.free_epoch:
        parts.append(times[:1])
    if lay.free_times:
        parts.append(jnp.diff(times))
    return jnp.concatenate(parts)


def _residual_fn(field, integrator: Integrator, lay: _Layout, times0, guess_x, targets):
    """Two residuals of the same constraints: `fn(u, args) → (F, (J, aux))` for
    `Newton(jacobian="aux")`, and `fn_f(u, args) → F` (arcs without STMs) for the
    implicit derivative. Rows are scaled so that one tolerance (position units) serves."""
    n = lay.n
    m = n - 1
    w = jnp.concatenate([jnp.ones(3), jnp.full(3, lay.vel_weight)])

    def arc_stm(xi, ta, tb, args):
        def fl(s):
            y = integrator.flow(field, s, ta, tb, args)
            return y, y

        stm, end = jax.jacfwd(fl, has_aux=True)(xi)
        return end, stm

    def rows_f(u, x, t, d, ends, args):
        defect = ends - x[1:]
        rows = [(defect * w).ravel()]
        per = x[-1] - x[0]
        if lay.periodic:
            idx = np.asarray(lay.periodic)
            rows.append(per[idx] * w[idx])
        if lay.fixed:
            flat = np.asarray([6 * p + c for p, c in lay.fixed])
            rows.append(u[flat] - jnp.ravel(guess_x)[flat])
        if lay.jacobi:
            rows.append(jnp.atleast_1d(jacobi_constant(x[0], args) - targets["jacobi"]))
        if lay.duration:
            rows.append(jnp.atleast_1d(t[-1] - t[0] - targets["duration"]))
        if lay.phase:
            rows.append(jnp.atleast_1d(jnp.dot(targets["phase_direction"], x[0] - guess_x[0])))
        f = jnp.concatenate(rows)
        # Arcs must keep a positive length: a step that reverses one is not admissible.
        return jnp.where(jnp.all(d > 0), f, jnp.inf), defect, per

    def rows_j(u, x, t, ends, stm, args):
        nu = u.shape[0]
        f_end = jax.vmap(field, in_axes=(0, 0, None))(t[1:], ends, args)
        f_start = jax.vmap(field, in_axes=(0, 0, None))(t[:-1], x[:-1], args)
        jx = jnp.einsum("ij,iab->iajb", jnp.eye(m, n), stm) - jnp.einsum("ij,ab->iajb", jnp.eye(m, n, k=1), jnp.eye(6))
        cols = [jx.reshape(6 * m, 6 * n)]
        g = f_end - jnp.einsum("iab,ib->ia", stm, f_start)  # ∂F_i/∂(a shift of all earlier times)
        if lay.free_epoch:
            cols.append(g.reshape(6 * m, 1))
        if lay.free_times:
            below = jnp.tril(jnp.ones((m, m)), -1)
            jd = jnp.einsum("ik,ia->iak", below, g) + jnp.einsum("ik,ia->iak", jnp.eye(m), f_end)
            cols.append(jd.reshape(6 * m, m))
        rows = [jnp.concatenate(cols, axis=1) * jnp.tile(w, m)[:, None]]
        if lay.periodic:
            idx = np.asarray(lay.periodic)
            k = np.arange(idx.size)
            jp = jnp.zeros((idx.size, nu)).at[k, 6 * (n - 1) + idx].set(1.0).at[k, idx].add(-1.0)
            rows.append(jp * w[idx][:, None])
        if lay.fixed:
            flat = np.asarray([6 * p + c for p, c in lay.fixed])
            rows.append(jnp.zeros((flat.size, nu)).at[np.arange(flat.size), flat].set(1.0))
        if lay.jacobi:
            grad_c = jax.grad(lambda s: jacobi_constant(s, args))(x[0])
            rows.append(jnp.zeros((1, nu)).at[0, :6].set(grad_c))
        if lay.duration:
            rows.append(jnp.zeros((1, nu)).at[0, 6 * n + int(lay.free_epoch) :].set(1.0))
        if lay.phase:
            rows.append(jnp.zeros((1, nu)).at[0, :6].set(targets["phase_direction"]))
        return jnp.concatenate(rows, axis=0)

    def fn(u, args):
        x, t, d = _unpack(u, times0, lay)
        ends, stm = jax.vmap(arc_stm, in_axes=(0, 0, 0, None))(x[:-1], t[:-1], t[1:], args)
        f, defect, per = rows_f(u, x, t, d, ends, args)
        return f, (rows_j(u, x, t, ends, stm, args), (defect, per))

    def fn_f(u, args):
        x, t, d = _unpack(u, times0, lay)
        flow = lambda xi, ta, tb: integrator.flow(field, xi, ta, tb, args)  # noqa: E731
        ends = jax.vmap(flow)(x[:-1], t[:-1], t[1:])
        return rows_f(u, x, t, d, ends, args)[0]

    return fn, fn_f


def _default_periodic(x0):
    """All six components but the velocity component of largest magnitude: with an
    energy integral (the CR3BP's Jacobi constant) that one follows from the other five and
    the integral, and keeping it would make the constraints rank deficient."""
    if not is_concrete(x0):
        raise JaxffInputError(
            "periodic=True with traced states (under jit/vmap) needs periodic_components: the default drops the "
            "largest velocity component of the first patch, which is not known at trace time"
        )
    drop = 3 + int(np.argmax(np.abs(np.asarray(x0)[3:])))
    return tuple(i for i in range(6) if i != drop)


def _check_inputs(states, times, tol, max_iter):
    check_x64()
    check_precision((states, times), "states/times")
    s = np.asarray(states) if is_concrete(states) else None
    if np.ndim(states) != 2 or np.shape(states)[-1] != 6 or np.shape(states)[0] < 2:
        raise JaxffInputError(f"states must have shape (N, 6) with N >= 2; got {np.shape(states)}")
    if np.shape(times) != (np.shape(states)[0],):
        raise JaxffInputError(f"times must have shape (N,) = ({np.shape(states)[0]},); got {np.shape(times)}")
    if s is not None and not np.all(np.isfinite(s)):
        raise JaxffInputError("states must be finite")
    if is_concrete(times):
        t = np.asarray(times, dtype=float)
        if not np.all(np.isfinite(t)):
            raise JaxffInputError("times must be finite")
        if not np.all(np.diff(t) > 0):
            raise JaxffInputError("times must increase strictly (t_0 < t_1 < ... < t_{N-1})")
    tols = np.atleast_1d(np.asarray(tol, dtype=float))
    if tols.size not in (1, 2) or not np.all(np.isfinite(tols)) or not np.all(tols > 0):
        raise JaxffInputError(f"tol must be a float > 0 or a (position, velocity) pair of them; got {tol!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 0:
        raise JaxffInputError(f"max_iter must be an integer >= 0; got {max_iter!r}")
    return (float(tols[0]), float(tols[-1]))


def _implicit(fn_f, u_star, jac, args):
    """u* itself in value; its tangent with respect to `args` is the implicit-function
    derivative du*/dp = −J⁺ ∂F/∂p (minimum-norm, as the Newton steps), with ∂F/∂p·ṗ one
    forward tangent of the residual (arcs without their STMs) at the answer:
    u = u* − J⁺ (F(u*, p) − F(u*, p)|_const), whose value is exactly u*."""
    u_star = jax.lax.stop_gradient(u_star)
    f = fn_f(u_star, args)
    df = f - jax.lax.stop_gradient(f)
    op = lx.MatrixLinearOperator(jax.lax.stop_gradient(jac))
    return u_star - lx.linear_solve(op, df, lx.QR(), throw=False).value


@aot
@eqx.filter_jit
def _shoot(
    field, states, times, args, tol_r, max_iter, targets, *, lay, integrator, linear_solver, backtrack, implicit
):
    fn, fn_f = _residual_fn(field, integrator, lay, times, states, targets)
    u0 = _pack(states, times, lay)
    args_sg = jax.lax.stop_gradient(args)
    solver = Newton(tol=tol_r, max_iter=max_iter, backtrack=backtrack, linear_solver=linear_solver, jacobian="aux")
    sol = newton_solve(fn, u0, args_sg, solver=solver)
    u = _implicit(fn_f, sol.value, sol.jacobian, args) if implicit else sol.value
    x, t, d = _unpack(u, times, lay)
    defect, per = sol.aux
    scaled = jnp.maximum(
        jnp.max(jnp.abs(defect[:, :3]), axis=1), jnp.max(jnp.abs(defect[:, 3:]), axis=1) * lay.vel_weight
    )
    defects = jnp.stack([jnp.linalg.norm(defect[:, :3], axis=1), jnp.linalg.norm(defect[:, 3:], axis=1)], axis=1)
    degenerate = ~jnp.all(d > 0) | ~jnp.all(jnp.isfinite(u))
    status = combine_status(sol.status, degenerate, Status.DEGENERATE)
    return ShootingSolution(
        states=x,
        times=t,
        defects=defects,
        defect_vectors=defect,
        worst_arc=jnp.argmax(scaled).astype(jnp.int32),
        periodicity=per,
        converged=status == int(Status.CONVERGED),
        iterations=sol.iterations,
        residual=sol.residual,
        status=status,
        condition=sol.condition,
    )


def multiple_shooting(
    vector_field: Callable,
    states: Float[ArrayLike, "N 6"],
    times: Float[ArrayLike, " N"],
    args: Any = None,
    *,
    periodic: bool = False,
    periodic_components: Sequence[int] | None = None,
    free_times: bool = True,
    free_epoch: bool = False,
    fixed: Sequence[tuple[int, int]] = (),
    jacobi: float | None = None,
    duration: float | None = None,
    phase: bool = False,
    tol: float | tuple[float, float] = 1e-10,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
    linear_solver: lx.AbstractLinearSolver | None = None,
    backtrack: int = 4,
    throw: bool = True,
) -> ShootingSolution:
    """Converge a patched trajectory by multiple shooting (module docstring).

    **Arguments:**

    - `vector_field`: f(t, y, args) → ẏ for a `(6,)` state (the CR3BP's `cr3bp_rhs`, the
      thesis's `disturbed_rhs`, the ephemeris model's `ephemeris_rhs`, ...). Units and
      frame are the field's; all results are in them.
    - `states` `(N, 6)`, `times` `(N,)` (strictly increasing): the first guess of the
      patch points, e.g. samples of a CR3BP orbit.
    - `args`: the field's arguments (dynamic: a change does not recompile; a forward-mode
      derivative with respect to them is the implicit-function derivative of the answer).
    - `periodic`: also require X_{N−1} = X₀ in `periodic_components` (default: all six but
      the largest velocity component of the first guess's X₀, which an energy integral
      fixes; pass `range(6)` for a field without one). For an autonomous field pair it with
      `phase=True` (or a fixed component) to remove the freedom along the orbit.
    - `free_times`: the arc durations are unknowns (default); else the patch times stay
      at `times`.
    - `free_epoch`: t₀ is an unknown too (only meaningful for a time-dependent field).
    - `fixed`: `(patch, component)` pairs held at their guessed values.
    - `jacobi`: fix the Jacobi constant of X₀ (CR3BP fields only: `args` is μ).
    - `duration`: fix t_{N−1} − t₀ (e.g. n periods); needs `free_times`.
    - `phase`: the Poincaré phase condition f(t₀, X₀⁽⁰⁾)·(X₀ − X₀⁽⁰⁾) = 0.
    - `tol`: defect tolerance, a float (position and velocity in the field's units) or a
      `(position, velocity)` pair, e.g. (1 m, 1 mm/s) in the field's units; every component
      of every defect meets it (the 2-norms in `defects` are at most √3 times it).
    - `max_iter`: Newton steps; `backtrack`: halvings of a step that does not reduce the
      merit (see `Newton`).
    - `integrator`: how each arc is integrated (default adaptive Dopri8, rtol = atol = 1e-13).
    - `linear_solver`: the minimum-norm step's solver: default `lx.QR()`; `lx.SVD()` for a
      rank-deficient constraint set.
    - `throw`: raise `ConvergenceError` naming the worst arc when not converged;
      `throw=False` returns the result with its `status` and `defects`.

    **Returns:** a `ShootingSolution`. Works under `jit` and `vmap` (over guesses or `args`).
    """
    tol_r, tol_v = _check_inputs(states, times, tol, max_iter)
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    states = jnp.asarray(states, dtype=float)
    times = jnp.asarray(times, dtype=float)
    n = int(states.shape[0])
    fixed_t = tuple((int(p), int(c)) for p, c in fixed)
    for p, c in fixed_t:
        if not (0 <= p < n and 0 <= c < 6):
            raise JaxffInputError(f"fixed entries are (patch, component) with 0 <= patch < {n}, 0 <= component < 6")
    if periodic:
        comps = (
            _default_periodic(states[0])
            if periodic_components is None
            else tuple(sorted({int(c) for c in periodic_components}))
        )
        if not comps or not all(0 <= c < 6 for c in comps):
            raise JaxffInputError(f"periodic_components must be indices in 0..5; got {periodic_components!r}")
    else:
        comps = ()
    if duration is not None and not free_times:
        raise JaxffInputError("a fixed duration needs free_times=True")
    lay = _Layout(
        n=n,
        free_epoch=bool(free_epoch),
        free_times=bool(free_times),
        periodic=comps,
        fixed=fixed_t,
        jacobi=jacobi is not None,
        duration=duration is not None,
        phase=bool(phase),
        vel_weight=tol_r / tol_v,
    )
    n_unknowns = 6 * n + lay.n_time
    n_rows = 6 * (n - 1) + len(comps) + len(fixed_t) + int(lay.jacobi) + int(lay.duration) + int(lay.phase)
    if n_rows > n_unknowns:
        raise JaxffInputError(f"{n_rows} constraints for {n_unknowns} unknowns: the problem is overdetermined")
    targets = {}
    if jacobi is not None:
        targets["jacobi"] = jnp.asarray(jacobi, dtype=float)
    if duration is not None:
        targets["duration"] = jnp.asarray(duration, dtype=float)
    if phase:
        targets["phase_direction"] = jnp.asarray(vector_field(times[0], states[0], args), dtype=float)
    solver = lx.QR() if linear_solver is None else linear_solver
    result = _shoot(
        vector_field,
        states,
        times,
        args,
        jnp.asarray(tol_r),
        jnp.asarray(max_iter),
        targets,
        lay=lay,
        integrator=integrator,
        linear_solver=solver,
        backtrack=int(backtrack),
        # Traced args (under a user's jvp, jit or vmap) may carry tangents: then the answer gets
        # its implicit derivative (one more residual evaluation); concrete args need none.
        implicit=not is_concrete(args),
    )
    return raise_if_failed(result, throw, "multiple_shooting", lambda: _failure_detail(result, tol_r, tol_v), max_iter)


def _failure_detail(result: ShootingSolution, tol_r: float, tol_v: float) -> str:
    if not is_concrete(result.defects) or np.ndim(result.defects) != 2:
        return ""
    k = int(result.worst_arc)
    dr, dv = np.asarray(result.defects[k])
    t = np.asarray(result.times)
    return (
        f"largest defect on arc {k} (t = {t[k]:.9g} to {t[k + 1]:.9g}): |Δr| = {dr:.3e}, |Δv| = {dv:.3e} "
        f"(tol {tol_r:.1e}, {tol_v:.1e})"
    )
