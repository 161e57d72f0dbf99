"""The one root finder of jaxff: a forward-mode Newton method as an optimistix
`AbstractRootFinder`, and `newton_solve`, the call every corrector, OPTICs, keeping and
continuation solve goes through.

Newton's method (e.g. Dennis & Schnabel 1996, ch. 5-6) with

- one forward-mode pass per trial point: `jax.jacfwd` of the residual gives the residual
  (the primal) and its Jacobian (the tangents) from one integration, so the solve inside
  the residual is traced once;
- backtracking: a step that does not reduce the merit max|f| is halved, up to
  `backtrack` times; a full Newton step is taken whenever it reduces the merit, so
  quadratic convergence is kept. A residual that returns non-finite values for
  inadmissible points (τ ≤ 0, a step into a primary) is thereby kept out of them;
- weighted minimum-norm steps for underdetermined systems: min ΔuᵀQΔu subject to
  J Δu = −f with Q⁻¹ = diag(weight) (thesis eq. 3-24), computed as the pseudo-inverse
  solution of (J diag(√w)) z = −f, Δu = √w z; least-squares (Gauss–Newton) steps for
  overdetermined ones;
- a lineax linear solver as a field: `lx.AutoLinearSolver(well_posed=None)` (LU for
  square systems, QR otherwise) by default, `lx.SVD(rcond)` for rank-deficient problems;
- a user-supplied Jacobian: with `jacobian="aux"` the function returns
  `(f, (J, aux))` and no `jacfwd` is taken (e.g. when extra tangents ride on the same
  integration, as in the OPTICs implicit derivative);
- one extra evaluation after the solve (`extra_point`): fn at a point derived from the
  answer, through the same compiled trial evaluation (a periodic orbit's closure check
  propagates its start over the full period this way, with no second trace or compile
  of the integration).

The loop runs over trial points, not Newton steps: each optimistix step evaluates one
trial and either accepts it (a new Newton step starts from it) or halves the step. So
the integration inside the residual appears once in the compiled graph, and under
`vmap` every lane advances independently.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float, Int, PyTree

from ._status import Status, solver_status

__all__ = ["Newton", "RootSolution", "newton_solve"]


#: Halvings of a step whose trial point has a non-finite residual before it is taken
#: (and the solve ends NONFINITE): 2⁻³⁰ ≈ 1e-9 of the step.
_MAX_HALVINGS = 30


def _merit(f: Array) -> Array:
    """max|f|, and +inf when any component is not finite (so a failed integration is
    never accepted as an improvement)."""
    return jnp.where(jnp.all(jnp.isfinite(f)), jnp.max(jnp.abs(f)), jnp.inf)


class _NewtonState(eqx.Module):
    u: Array  # the last accepted iterate
    f: Array  # residual there
    jac: Array  # its Jacobian
    aux: PyTree
    du: Array  # the Newton step from u
    h: Array  # current fraction of the step
    n_bt: Array  # halvings of the current step so far
    k: Array  # accepted Newton steps
    first: Array  # the first pass evaluates the guess itself
    pending: Array  # False once the loop is done
    extra: Array  # the trial being evaluated is the extra point (`extra_point`)
    extra_aux: PyTree  # fn's aux there


def _where(cond):
    """`tree_map`-able select: `cond ? new : old`."""
    return lambda new, old: jnp.where(cond, new, old)


class Newton(optx.AbstractRootFinder):
    """Forward-mode Newton with backtracking and (weighted) minimum-norm steps.

    **Fields:**

    - `tol`: stop when the merit max|f| ≤ tol (same units as the residual).
    - `max_iter`: the Newton-step limit (0 evaluates the guess without a step).
      `tol` and `max_iter` are arrays inside the solve, so changing them does not
      recompile.
    - `backtrack`: how many times a step that does not reduce the merit is halved
      before it is taken anyway (0: plain Newton).
    - `weight`: `(n,)` non-negative weights of the unknowns for the minimum-norm step
      (Q⁻¹ diagonal; a weight of 0 freezes an unknown); `None`: all ones.
    - `linear_solver`: a lineax solver for the step (default: LU when square, QR else).
    - `jacobian`: `"fwd"` (J by `jax.jacfwd`) or `"aux"` (the function returns
      `(f, (J, aux))`).
    - `extra_point`: `None`, or a map u* ↦ u′: when the Newton iteration ends (for any
      reason), fn is evaluated once more at u′ = extra_point(u*) and its aux is
      returned (`RootSolution.extra_aux`); the answer, residual and Jacobian stay
      those of u*. The evaluation is the loop's own, so fn's integration is traced and
      compiled once (a separate call would compile it again: ~0.4 s for a Dopri8 scan).

    Use it through `newton_solve` (or `optx.root_find(..., max_steps=None)`).
    """

    tol: ArrayLike
    max_iter: ArrayLike
    backtrack: int = eqx.field(static=True)
    weight: Array | None
    linear_solver: lx.AbstractLinearSolver
    jacobian: str = eqx.field(static=True)
    extra_point: Callable | None = eqx.field(static=True)

    @property
    def rtol(self):
        return 0.0

    @property
    def atol(self):
        return self.tol

    @property
    def norm(self) -> Callable:  # pyright: ignore[reportIncompatibleVariableOverride]
        return _merit

    def __init__(
        self,
        tol: ArrayLike = 1e-12,
        max_iter: ArrayLike = 50,
        backtrack: int = 4,
        weight: Array | None = None,
        linear_solver: lx.AbstractLinearSolver = lx.AutoLinearSolver(well_posed=None),
        jacobian: str = "fwd",
        extra_point: Callable | None = None,
    ):
        # An explicit __init__: optimistix's abstract `rtol`/`atol`/`norm` are properties
        # here (derived from `tol`), not constructor arguments.
        if jacobian not in ("fwd", "aux"):
            raise ValueError(f"jacobian must be 'fwd' or 'aux'; got {jacobian!r}")
        self.tol = tol
        self.max_iter = max_iter
        self.backtrack = backtrack
        self.weight = weight
        self.linear_solver = linear_solver
        self.jacobian = jacobian
        self.extra_point = extra_point

    def _value_and_jac(self, fn, y, args):
        if self.jacobian == "aux":
            f, (jac, aux) = fn(y, args)
            return f, jac, aux

        def twice(v):
            f, aux = fn(v, args)
            return f, (f, aux)

        jac, (f, aux) = jax.jacfwd(twice, has_aux=True)(y)
        return f, jac, aux

    def _step(self, jac, f):
        if self.weight is None:
            op = lx.MatrixLinearOperator(jac)
            return lx.linear_solve(op, -f, self.linear_solver, throw=False).value
        sw = jnp.sqrt(jnp.asarray(self.weight, dtype=jac.dtype))
        op = lx.MatrixLinearOperator(jac * sw[None, :])
        return sw * lx.linear_solve(op, -f, self.linear_solver, throw=False).value

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        del fn, args, options, tags
        zeros = lambda sd: jnp.zeros(sd.shape, sd.dtype)  # noqa: E731
        if self.jacobian == "aux":
            jac_struct, aux_struct = aux_struct
        else:
            jac_struct = jax.ShapeDtypeStruct(f_struct.shape + y.shape, f_struct.dtype)
        aux0 = jax.tree_util.tree_map(zeros, aux_struct)
        return _NewtonState(
            u=y,
            f=zeros(f_struct),
            jac=zeros(jac_struct),
            aux=aux0,
            du=jnp.zeros_like(y),
            h=jnp.asarray(1.0, y.dtype),
            n_bt=jnp.asarray(0),
            k=jnp.asarray(0),
            first=jnp.asarray(True),
            pending=jnp.asarray(True),
            extra=jnp.asarray(False),
            extra_aux=aux0,
        )

    def step(self, fn, y, args, options, state: _NewtonState, tags):
        del options, tags
        ft, jt, at = self._value_and_jac(fn, y, args)
        s = state
        # A trial that is not better is halved up to `backtrack` times, then taken; one whose
        # residual is not finite (a failed integration, a point outside the physical region)
        # is halved up to `_MAX_HALVINGS` times before the solve gives up on it.
        finite = jnp.isfinite(_merit(ft))
        accept = (
            s.first | (_merit(ft) < _merit(s.f)) | ((s.n_bt >= self.backtrack) & finite) | (s.n_bt >= _MAX_HALVINGS)
        )
        pick = _where(accept)
        u, f, jac = pick(y, s.u), pick(ft, s.f), pick(jt, s.jac)
        aux = jax.tree_util.tree_map(pick, at, s.aux)
        k = jnp.where(accept & ~s.first, s.k + 1, s.k)
        du = pick(self._step(jt, ft), s.du)
        h = jnp.where(accept, jnp.ones_like(s.h), 0.5 * s.h)
        n_bt = jnp.where(accept, 0, s.n_bt + 1)
        res = _merit(f)
        pending = ~accept | ((res > self.tol) & (k < self.max_iter) & jnp.isfinite(res))
        new = _NewtonState(
            u=u,
            f=f,
            jac=jac,
            aux=aux,
            du=du,
            h=h,
            n_bt=n_bt,
            k=k,
            first=jnp.asarray(False),
            pending=pending,
            extra=jnp.asarray(False),
            extra_aux=s.extra_aux,
        )
        y_next = u + h * du
        if self.extra_point is not None:
            # This evaluation was the extra point: keep the Newton state, record its aux,
            # stop. Else, when Newton has just ended, evaluate the extra point next.
            was_extra = s.extra
            new = jax.tree_util.tree_map(_where(was_extra), s, new)
            start_extra = ~was_extra & ~pending
            extra_aux = jax.tree_util.tree_map(_where(was_extra), at, s.extra_aux)
            # Pending until the extra point has been evaluated.
            new = eqx.tree_at(
                lambda st: (st.pending, st.extra, st.extra_aux), new, (~was_extra, start_extra, extra_aux)
            )
            y_next = jnp.where(start_extra, self.extra_point(new.u), new.u + new.h * new.du)
        out_aux = new.aux if self.jacobian == "fwd" else (new.jac, new.aux)
        return y_next, new, out_aux

    def terminate(self, fn, y, args, options, state: _NewtonState, tags):
        del fn, y, args, options, tags
        return ~state.pending, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state: _NewtonState, tags, result):
        del fn, y, aux, args, options, tags, result
        out_aux = state.aux if self.jacobian == "fwd" else (state.jac, state.aux)
        stats = {"iterations": state.k, "residual": _merit(state.f), "jacobian": state.jac}
        if self.extra_point is not None:
            stats["extra_aux"] = state.extra_aux
        return state.u, out_aux, stats


class RootSolution(eqx.Module):
    """What `newton_solve` returns.

    **Fields:** `value` (the last accepted iterate), `iterations` (Newton steps),
    `residual` (max|f| there, +inf if not finite), `condition` (2-norm condition number
    of the Jacobian there), `jacobian`, `status` (`Status`: CONVERGED, MAX_ITERATIONS,
    NONFINITE or ILL_CONDITIONED), `aux` (the function's auxiliary output at `value`),
    `extra_aux` (its aux at the solver's `extra_point`, or None).
    """

    value: Float[Array, " n"]
    iterations: Int[Array, ""]
    residual: Float[Array, ""]
    condition: Float[Array, ""]
    jacobian: Float[Array, "m n"]
    status: Int[Array, ""]
    aux: Any
    extra_aux: Any = None

    @property
    def converged(self) -> Array:
        return self.status == int(Status.CONVERGED)


def _condition(jac: Array) -> Array:
    s = jnp.linalg.svd(jac, compute_uv=False)
    return jnp.where(s[-1] > 0, s[0] / s[-1], jnp.inf)


def newton_solve(
    fn: Callable,
    y0: Float[ArrayLike, " n"],
    args: PyTree = None,
    *,
    solver: Newton,
    has_aux: bool = False,
    condition: bool = True,
) -> RootSolution:
    """Solve f(y, args) = 0 with `solver` (a `Newton`) through `optx.root_find`.

    Never raises for a numerical failure: the outcome is in `status`. Gradients with
    respect to `args` (or closed-over values) use the implicit function theorem
    (`optx.ImplicitAdjoint`), never the iterations.

    **Arguments:**

    - `fn`: `fn(y, args) -> f` (or `(f, aux)` with `has_aux`; `(f, (J, aux))` when
      `solver.jacobian == "aux"`, then `has_aux` is implied).
    - `y0`: `(n,)` first guess.
    - `solver`: the `Newton` settings (tolerance, limits, linear solver).
    - `condition`: compute the Jacobian's condition number at the answer (one small
      SVD) and report ILL_CONDITIONED above `ILL_CONDITIONED_ABOVE`; False leaves
      `condition` NaN.

    **Returns:** a `RootSolution`.
    """
    y0 = jnp.asarray(y0, dtype=float)
    aux_mode = solver.jacobian == "aux"
    sol = optx.root_find(
        fn,
        solver,
        y0,
        args,
        has_aux=has_aux or aux_mode,
        max_steps=None,
        adjoint=optx.ImplicitAdjoint(),
        throw=False,
    )
    jac = sol.stats["jacobian"]
    res = sol.stats["residual"]
    res = jnp.where(sol.result == optx.RESULTS.successful, res, jnp.inf)
    cnd = _condition(jac) if condition else jnp.asarray(jnp.nan)
    status = solver_status(res <= solver.tol, res, cnd if condition else None)
    aux = sol.aux[1] if aux_mode else (sol.aux if has_aux else None)
    return RootSolution(
        value=sol.value,
        iterations=sol.stats["iterations"],
        residual=res,
        condition=cnd,
        jacobian=jac,
        status=status,
        aux=aux,
        extra_aux=sol.stats.get("extra_aux"),
    )
