"""Families of halo and Lyapunov orbits: continuation, per-member properties, bifurcations.

- Natural-parameter continuation (thesis 3.2.3.3 and 3.2.4.2): step x (or z) by a
  fixed increment and re-correct from the previous member. The thesis steps x by
  2e-5 towards the Earth at L1 (Fig. 3-8) and z by 2e-5 at L2 (Fig. 3-20).
- Pseudo-arclength continuation (Keller 1977; Doedel et al. 1991), which the thesis
  lacks: the unknowns u = (x, z, ẏ, τ) move along the family's tangent, the null
  vector of the 3×4 Jacobian of (ẋ, ż, y)(τ), so families pass folds in x or z.
  (The thesis's "curve integration" of method 2 is the same idea in (x, z, ẏ); its
  tangent formula has a sign error, see `docs/errata.md`.)
- A family from Richardson guesses: every member corrected at once under `vmap`.

Every member is solved by the library's one root finder (`jaxff._root.newton_solve`)
and checked as `correct_halo` checks its answer: a member is `converged` only when its
residual meets `tol`, its period is not degenerate (above `DEGENERATE_FRACTION` of the
predicted one, not an equilibrium) and an independent adaptive full-period propagation
closes to `closure_tol`. A member that fails keeps its status (MAX_ITERATIONS, NONFINITE,
ILL_CONDITIONED, DEGENERATE, NOT_CLOSED); the continuation goes on from the last member
that converged.

Members are stacked in an `OrbitFamily`; `family_properties` gives period, A_x,
A_y, A_z, Jacobi constant, monodromy eigenvalues (moduli in reciprocal pairs),
stability indices and bifurcation flags, batched over the members.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from .._aot import aot
from .._cr3bp import cr3bp_rhs, jacobi_constant
from .._errors import JaxffInputError, check_mu, check_x64, is_concrete
from .._errors import dynamic as _dyn
from .._propagate import Integrator, _sampled, _ys
from .._root import newton_solve
from .._solution import SolverResult
from .._status import Status, raise_if_failed
from ._correct import (
    _KINDS,
    CLOSURE_TOL,
    DEGENERATE_FRACTION,
    PeriodicOrbit,
    _closing_newton,
    _correct,
    _orbit_checks,
    _orbit_status,
    _symmetric_residual,
)
from ._richardson import _coefficients, _point_index, _state_and_period, check_range
from ._stability import _monodromy, _pair

__all__ = [
    "OrbitFamily",
    "FamilyProperties",
    "continue_natural",
    "continue_arclength",
    "halo_family_richardson",
    "family_properties",
]


class OrbitFamily(SolverResult):
    """Members of one family of symmetric periodic orbits, stacked.

    **Fields** (one row per member, as the fields of `PeriodicOrbit`):

    - `state0` `(n, 6)`, `period` `(n,)` (full period), nondimensional; `mu`.
    - `converged` `(n,)`: `status == Status.CONVERGED` (residual ≤ tol, a non-degenerate
      period, and the full-period closure ≤ the closure tolerance).
    - `iterations` `(n,)`, `residual` `(n,)`, `status` `(n,)`, `condition` `(n,)`,
      `closure` `(n,)`: as `PeriodicOrbit`. The starting member of a continuation keeps
      the values of the orbit it was given.

    `family[i]` is the i-th member as a `PeriodicOrbit`; `len(family)` the number of members.
    """

    state0: Float[Array, "n 6"]
    period: Float[Array, " n"]
    mu: Array
    converged: Bool[Array, " n"]
    iterations: Int[Array, " n"]
    residual: Float[Array, " n"]
    status: Int[Array, " n"]
    condition: Float[Array, " n"]
    closure: Float[Array, " n"]

    def __len__(self) -> int:
        return int(self.state0.shape[0])

    def __getitem__(self, i) -> PeriodicOrbit:
        return PeriodicOrbit(
            state0=self.state0[i],
            period=self.period[i],
            mu=self.mu,
            converged=self.converged[i],
            iterations=self.iterations[i],
            residual=self.residual[i],
            status=self.status[i],
            condition=self.condition[i],
            closure=self.closure[i],
        )


def _check_orbit(orbit):
    check_x64()
    if not isinstance(orbit, PeriodicOrbit):
        raise JaxffInputError(f"expected a PeriodicOrbit; got {type(orbit).__name__}")
    if np.ndim(orbit.state0) != 1:
        raise JaxffInputError("continuation starts from one orbit (state0 of shape (6,)), not a batch")
    if is_concrete(orbit.converged) and not bool(orbit.converged):
        raise JaxffInputError(
            f"the starting orbit is not converged (status {Status(int(orbit.status)).name}); correct it first"
        )


def _check_solver_args(tol, max_iter, closure_tol):
    if not (tol > 0):
        raise JaxffInputError(f"tol must be > 0; got {tol!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or int(max_iter) < 0:
        raise JaxffInputError(f"max_iter must be an integer >= 0; got {max_iter!r}")
    if not (closure_tol > 0):
        raise JaxffInputError(f"closure_tol must be > 0; got {closure_tol!r}")


def _member(field, sol, state0, period, period_guess, closure_tol):
    """The checks of `correct_halo` on one member: (fields of the member, its status).
    `sol` comes from a `_closing_newton` solve (X(T) in `sol.extra_aux`)."""
    degenerate, closure, not_closed = _orbit_checks(
        field, state0, period, period_guess, closure_tol, True, final_state=sol.extra_aux
    )
    status = _orbit_status(sol, degenerate, not_closed)
    return status, (state0, period, sol.iterations, sol.residual, status, sol.condition, closure)


def _family(orbit, members):
    # Prepend the starting orbit (its own solver fields) to the scanned members.
    first = (orbit.state0, orbit.period, orbit.iterations, orbit.residual, orbit.status, orbit.condition, orbit.closure)
    state0, period, iters, res, status, cond, closure = (
        jnp.concatenate([jnp.asarray(a)[None], b.astype(jnp.asarray(a).dtype)]) for a, b in zip(first, members)
    )
    return OrbitFamily(
        state0=state0,
        period=period,
        mu=jnp.asarray(orbit.mu),
        converged=status == int(Status.CONVERGED),
        iterations=iters,
        residual=res,
        status=status,
        condition=cond,
        closure=closure,
    )


def _raise(family, throw, name, tol, max_iter):
    if throw and is_concrete(family.status):
        bad = np.flatnonzero(np.asarray(family.status) != int(Status.CONVERGED))
        detail = f"tol = {tol:.1e}; failed members {bad.tolist()}" if bad.size else ""
        return raise_if_failed(family, throw, name, detail, max_iter)
    return raise_if_failed(family, throw, name, "", max_iter)


def continue_natural(
    orbit: PeriodicOrbit,
    *,
    parameter: str = "x",
    step: float = 2e-5,
    n_members: int = 20,
    predictor: str = "constant",
    planar: bool | None = None,
    tol: float = 1e-12,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
    closure_tol: float = CLOSURE_TOL,
    throw: bool = True,
) -> OrbitFamily:
    """Natural-parameter continuation of a symmetric orbit (thesis 3.2.3.3, 3.2.4.2).

    Member k has x₀ (or z₀) = that of `orbit` + k·`step` and is corrected with the
    other coordinate, ẏ and τ free (the residual of `correct_halo`, or of
    `correct_lyapunov` for planar orbits), and checked as they check their answers
    (non-degenerate period, full-period closure). The members are solved in one
    compiled `lax.scan`.

    **Arguments:**

    - `orbit`: a converged starting member (on the x–z plane).
    - `parameter`: `"x"` (thesis Fig. 3-8: L1 towards the Earth is `step > 0`) or `"z"`
      (thesis Fig. 3-20/3-23, L2).
    - `step`: increment of the parameter, nondimensional (2e-5 ≈ 2 992 km Sun–Earth).
    - `n_members`: members returned, the starting orbit included.
    - `predictor`: `"constant"` (the thesis: the previous member with the parameter
      stepped) or `"secant"` (extrapolate from the last two members; larger steps).
    - `planar`: continue as planar Lyapunov orbits; default: when z₀ = 0.
    - `tol`, `max_iter`, `integrator`, `closure_tol`: as `correct_halo`.
    - `throw`: raise `ConvergenceError` (under `jit`: `EquinoxRuntimeError`) if any
      member fails; `throw=False` returns the family with every member's `status`.

    **Returns:** an `OrbitFamily`. A member that fails keeps its failure status
    (`converged=False`); its parameter value is kept and the next member is predicted
    from the last converged one.
    """
    _check_orbit(orbit)
    _check_solver_args(tol, max_iter, closure_tol)
    if parameter not in ("x", "z"):
        raise JaxffInputError(f"parameter must be 'x' or 'z'; got {parameter!r}")
    if predictor not in ("constant", "secant"):
        raise JaxffInputError(f"predictor must be 'constant' or 'secant'; got {predictor!r}")
    if not (np.isfinite(step) and step != 0):
        raise JaxffInputError(f"step must be finite and non-zero; got {step!r}")
    if int(n_members) < 1:
        raise JaxffInputError(f"n_members must be >= 1; got {n_members!r}")
    if planar is None:
        planar = bool(np.asarray(orbit.state0)[2] == 0.0)
    if planar and parameter != "x":
        raise JaxffInputError("planar (Lyapunov) families are continued in x")
    kind = "lyapunov-x" if planar else f"halo-{parameter}"
    members = _natural(
        orbit.mu,
        orbit.state0,
        0.5 * orbit.period,
        _dyn(step),
        _dyn(tol),
        _dyn(max_iter, int),
        _dyn(closure_tol),
        kind=kind,
        n=int(n_members),
        secant=predictor == "secant",
        integrator=integrator,
    )
    return _raise(_family(orbit, members), throw, "continue_natural", tol, max_iter)


@aot
@eqx.filter_jit
def _natural(mu, state0, tau, step, tol, max_iter, closure_tol, *, kind, n, secant, integrator):
    free = jnp.array(_KINDS[kind][0])
    p = 0 if kind in ("halo-x", "lyapunov-x") else 2  # the stepped coordinate
    field = (cr3bp_rhs, mu, mu)
    solver = _closing_newton(tol, max_iter, True)

    def body(carry, _):
        s, t, ds, dt = carry
        guess = s.at[p].add(step)
        tg = t
        if secant:
            guess = (s + ds).at[p].set(s[p] + step)
            tg = t + dt
        residual = _symmetric_residual(field, guess, kind, integrator, DEGENERATE_FRACTION * tg, with_state=True)
        sol = newton_solve(residual, jnp.concatenate([guess[free], tg[None]]), solver=solver, has_aux=True)
        new_s, new_t = guess.at[free].set(sol.value[:-1]), sol.value[-1]
        status, member = _member(field, sol, new_s, 2.0 * new_t, 2.0 * tg, closure_tol)
        ok = status == int(Status.CONVERGED)
        # Keep stepping the parameter from a failed member's guess, but predict
        # from the last good pair.
        s_next = jnp.where(ok, new_s, guess)
        t_next = jnp.where(ok, new_t, tg)
        ds_n = jnp.where(ok, new_s - s, ds)
        dt_n = jnp.where(ok, new_t - t, dt)
        return (s_next, t_next, ds_n, dt_n), member

    init = (state0, tau, jnp.zeros(6).at[p].set(step), jnp.zeros(()))
    _, members = jax.lax.scan(body, init, None, length=n - 1)
    return members


def continue_arclength(
    orbit: PeriodicOrbit,
    *,
    step: float = 1e-3,
    n_members: int = 20,
    direction: str = "+x",
    tol: float = 1e-12,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
    closure_tol: float = CLOSURE_TOL,
    throw: bool = True,
) -> OrbitFamily:
    """Pseudo-arclength continuation of a symmetric halo family (Keller 1977).

    Unknowns u = (x, z, ẏ, τ); equations (ẋ, ż, y)(τ) = 0 and the arclength
    condition (u − u_k)·t_k = Δs, where t_k is the unit null vector of the 3×4
    Jacobian at member k (oriented to keep going the same way). Unlike natural
    continuation this passes folds, where x or z turns back. Each member is checked
    as `correct_halo` checks its answer (τ above `DEGENERATE_FRACTION` of the previous
    member's, full-period closure).

    **Arguments:**

    - `orbit`: converged starting member (x–z plane crossing).
    - `step`: Δs, in the Euclidean norm of (x, z, ẏ, τ), nondimensional.
      τ changes slowly along halo families, so Δs ≈ the change in (x, z, ẏ).
    - `n_members`: members returned, the start included.
    - `direction`: initial sense of the tangent: `"+x"`, `"-x"`, `"+z"`, `"-z"`.
    - `tol`, `max_iter`, `integrator`, `closure_tol`: as `correct_halo`.
    - `throw`: as `continue_natural`.

    **Returns:** an `OrbitFamily`. After a failed member the next one is predicted
    from the last converged member again (the same step: the failure then repeats, so
    the rest of the family reports it too).
    """
    _check_orbit(orbit)
    _check_solver_args(tol, max_iter, closure_tol)
    if direction not in ("+x", "-x", "+z", "-z"):
        raise JaxffInputError(f"direction must be '+x', '-x', '+z' or '-z'; got {direction!r}")
    if not (np.isfinite(step) and step > 0):
        raise JaxffInputError(f"step must be > 0; got {step!r}")
    if int(n_members) < 1:
        raise JaxffInputError(f"n_members must be >= 1; got {n_members!r}")
    axis = 0 if direction[1] == "x" else 1
    sign = 1.0 if direction[0] == "+" else -1.0
    members = _arclength(
        orbit.mu,
        orbit.state0,
        0.5 * orbit.period,
        _dyn(step),
        _dyn(tol),
        _dyn(max_iter, int),
        _dyn(closure_tol),
        n=int(n_members),
        axis=axis,
        sign=sign,
        integrator=integrator,
    )
    return _raise(_family(orbit, members), throw, "continue_arclength", tol, max_iter)


_U = np.array(_KINDS["halo-free"][0])  # (x, z, ẏ) in the state (NumPy: no JAX backend started on import)


def _tangent(jac, prev):
    # Null vector of the 3×4 Jacobian: last right-singular vector, oriented along prev.
    t = jnp.linalg.svd(jac)[2][-1]
    return jnp.where(jnp.dot(t, prev) < 0, -t, t)


@aot
@eqx.filter_jit
def _arclength(mu, state0, tau, step, tol, max_iter, closure_tol, *, n, axis, sign, integrator):
    field = (cr3bp_rhs, mu, mu)
    solver = _closing_newton(tol, max_iter, True)
    base = jnp.zeros(6)
    u_start = jnp.concatenate([state0[_U], tau[None]])
    start = _symmetric_residual(field, base, "halo-free", integrator, DEGENERATE_FRACTION * tau)
    t_start = _tangent(jax.jacfwd(start)(u_start), jnp.zeros(4).at[axis].set(sign))

    def body(carry, _):
        u, t = carry
        residual = _symmetric_residual(
            field, base, "halo-free", integrator, DEGENERATE_FRACTION * u[3], with_state=True
        )

        def augmented(v, _=None):
            r, xf = residual(v)
            return jnp.concatenate([r, jnp.dot(v - u, t)[None] - step]), xf

        sol = newton_solve(augmented, u + step * t, solver=solver, has_aux=True)
        v = sol.value
        status, member = _member(field, sol, base.at[_U].set(v[:3]), 2.0 * v[3], 2.0 * u[3], closure_tol)
        ok = status == int(Status.CONVERGED)
        # The first three rows of the augmented Jacobian at v are the family's 3×4 one
        # (no extra integration for the next tangent).
        t_new = _tangent(sol.jacobian[:3], t)
        return (jnp.where(ok, v, u), jnp.where(ok, t_new, t)), member

    _, members = jax.lax.scan(body, (u_start, t_start), None, length=n - 1)
    return members


@aot
@eqx.filter_jit
def _richardson_batch(mu, point_index, azs, tol, max_iter, closure_tol, *, northern, fix, integrator):
    # One compiled program for the guesses and all corrections (run eagerly under vmap,
    # the Richardson coefficients alone cost ~80 small compilations).
    co = _coefficients(mu, point_index)

    field = (cr3bp_rhs, mu, mu)

    def one(az):
        s0, period = _state_and_period(co, az, None, northern)
        base = s0.at[jnp.array([1, 3, 5])].set(0.0)
        return _correct(
            field,
            base,
            0.5 * period,
            tol,
            max_iter,
            closure_tol,
            kind=f"halo-{fix}",
            integrator=integrator,
            closure_check=True,
            fixed_start=True,
        )

    return jax.vmap(one)(azs)


def halo_family_richardson(
    mu: ArrayLike,
    point: int,
    azs: Float[ArrayLike, " n"],
    *,
    northern: bool = True,
    fix: str = "z",
    tol: float = 1e-12,
    max_iter: int = 50,
    integrator: Integrator = Integrator(),
    closure_tol: float = CLOSURE_TOL,
    throw: bool = True,
) -> OrbitFamily:
    """A halo family from Richardson guesses, every member corrected at once (`vmap`).

    Each member is corrected as `correct_halo` corrects the third-order guess `richardson_halo(mu, point,
    az)` with its half period, and carries `correct_halo`'s checks and status. Third
    order is a poor guess for large A_z (it errs by O((A_z/γ)²) relative): there a
    member may fail, e.g. Earth–Moon L2 at A_z = 0.12 with `fix="z"` ends DEGENERATE
    (the iterates run to the τ bound), and is reported so.

    **Arguments:**

    - `mu`: mass ratio; `point`: 1 or 2.
    - `azs`: `(n,)` Richardson amplitudes A_z, nondimensional.
    - `northern`: as `richardson_halo`.
    - `fix`: coordinate held at the Richardson value during correction (`"z"`
      default: it stays well-posed towards the bifurcation, where z → 0).
    - `tol`, `max_iter`, `integrator`, `closure_tol`: as `correct_halo`
      (`Integrator(steps=n)`: fixed Dopri8 steps per half period).
    - `throw`: as `continue_natural`.

    **Returns:** an `OrbitFamily` ordered like `azs`.
    """
    check_x64()
    check_mu(mu)
    _check_solver_args(tol, max_iter, closure_tol)
    if fix not in ("x", "z"):
        raise JaxffInputError(f"fix must be 'x' or 'z'; got {fix!r}")
    azs = jnp.atleast_1d(jnp.asarray(azs, dtype=float))
    if is_concrete(azs) and (not np.all(np.isfinite(azs)) or np.any(np.asarray(azs) < 0)):
        raise JaxffInputError(f"azs must be finite and >= 0; got {np.asarray(azs)}")
    mu_arr = jnp.asarray(mu, dtype=float)
    if is_concrete(azs):  # the expansion's range (refused at A ≥ γ_L, warned above γ_L/2)
        check_range(_coefficients(mu_arr, _point_index(point)), azs, what="halo_family_richardson")
    o = _richardson_batch(
        mu_arr,
        _point_index(point),
        azs,
        _dyn(tol),
        _dyn(max_iter, int),
        _dyn(closure_tol),
        northern=northern,
        fix=fix,
        integrator=integrator,
    )
    family = OrbitFamily(
        state0=o.state0,
        period=o.period,
        mu=mu_arr,
        converged=o.converged,
        iterations=o.iterations,
        residual=o.residual,
        status=o.status,
        condition=o.condition,
        closure=o.closure,
    )
    return _raise(family, throw, "halo_family_richardson", tol, max_iter)


class FamilyProperties(eqx.Module):
    """Per-member quantities of an `OrbitFamily` (all nondimensional CR3BP units).

    **Fields:**

    - `period` `(n,)`; `ax`, `ay`, `az` `(n,)`: half the x extent, max |y|, max |z|.
    - `jacobi` `(n,)`: Jacobi constant C (eq. 2-67).
    - `eigenvalues` `(n, 6)`: monodromy eigenvalues in reciprocal pairs,
      the pair nearest 1 (the trivial pair) last.
    - `moduli` `(n, 6)`: their |λ| (thesis Fig. 3-9, 3-10).
    - `stability_indices` `(n, 2)`: ν = ½(λ + 1/λ) of the two non-trivial pairs
      (complex only for a complex quartet).
    - `stable` `(n,)`: linearly stable (every non-trivial |ν| ≤ 1, ν real).
    - `det_error` `(n,)`: |det M − 1|, a check of the monodromy (det Φ = 1 for a
      Hamiltonian flow).
    - `bifurcations`: `(k, 2)` int array of (member i, pair j): ν_j crosses ±1 between
      members i and i+1 (tangent or period-doubling bifurcation, e.g. the
      Lyapunov → halo switch of thesis Fig. 3-12 to 3-14).

    Rows of members that did not converge are NaN. All fields are `jnp` arrays.
    """

    period: Array
    ax: Array
    ay: Array
    az: Array
    jacobi: Array
    eigenvalues: Complex[Array, "n 6"]
    moduli: Array
    stability_indices: Complex[Array, "n 2"]
    stable: Array
    det_error: Array
    bifurcations: Array


@aot
@eqx.filter_jit
def _batch_geometry(mu, states, periods, *, n_samples, integrator):
    def one(s, period):
        ts = jnp.linspace(0.0, period, n_samples)
        ys = _ys(
            _sampled(
                cr3bp_rhs,
                s,
                jnp.asarray(0.0),
                period,
                mu,
                ts,
                rtol=integrator.rtol,
                atol=integrator.atol,
                max_steps=integrator.max_steps,
            )
        )
        return (
            0.5 * (jnp.max(ys[:, 0]) - jnp.min(ys[:, 0])),
            jnp.max(jnp.abs(ys[:, 1])),
            jnp.max(jnp.abs(ys[:, 2])),
            jacobi_constant(s, mu),
            _monodromy(mu, s, period, integrator),
        )

    return jax.vmap(one)(states, periods)


def _sort_pairs(eigs):
    # Reciprocal pairs, with the pair nearest λ = 1 (the trivial pair) moved last.
    p = _pair(eigs).reshape(3, 2)
    d = [abs(a - 1) + abs(b - 1) for a, b in p]
    j = int(np.argmin(d))
    order = [i for i in range(3) if i != j] + [j]
    return p[order].reshape(6)


def family_properties(
    family: OrbitFamily, *, n_samples: int = 400, integrator: Integrator = Integrator()
) -> FamilyProperties:
    """Period, amplitudes, Jacobi constant, monodromy eigenvalues, stability indices
    and bifurcation flags of every member (batched: one `vmap`-ed propagation and
    monodromy per member; eigenvalues with numpy).

    **Arguments:**

    - `family`: an `OrbitFamily` (members not converged get NaN rows).
    - `n_samples`: samples per period for the amplitudes.
    - `integrator`: adaptive settings of the sampled orbit (its `rtol`, `atol`,
      `max_steps`) and of the monodromy (all of it; `steps` allowed there).

    **Returns:** a `FamilyProperties`.
    """
    check_x64()
    if not isinstance(family, OrbitFamily):
        raise JaxffInputError(f"expected an OrbitFamily; got {type(family).__name__}")
    ax, ay, az, jac, stm = _batch_geometry(
        family.mu, family.state0, family.period, n_samples=int(n_samples), integrator=integrator
    )
    stm = np.asarray(stm)
    conv = np.asarray(family.converged)
    n = stm.shape[0]
    eig = np.full((n, 6), np.nan + 0j)
    for i in range(n):
        if conv[i] and np.all(np.isfinite(stm[i])):
            eig[i] = _sort_pairs(np.linalg.eigvals(stm[i]))
    lam = eig[:, [0, 2]]
    nu = 0.5 * (lam + 1.0 / lam)
    real = np.abs(nu.imag) < 1e-9 * np.maximum(1.0, np.abs(nu.real))
    stable = np.all(real & (np.abs(nu.real) <= 1.0 + 1e-9), axis=1) & conv
    # Flag a bifurcation where a non-trivial ν crosses +1 or −1 between neighbours.
    # The two non-trivial pairs are matched between members by sorting ν by real part.
    nur = np.sort(nu.real, axis=1)
    flags = []
    for i in range(n - 1):
        if not (conv[i] and conv[i + 1]):
            continue
        for j in range(2):
            a, b = nur[i, j], nur[i + 1, j]
            if (a - 1) * (b - 1) < 0 or (a + 1) * (b + 1) < 0:
                flags.append((i, j))
    det_err = np.abs(np.linalg.det(stm) - 1.0)
    nanif = lambda a: jnp.asarray(np.where(conv, np.asarray(a), np.nan))  # noqa: E731
    return FamilyProperties(
        period=jnp.asarray(nanif(family.period)),
        ax=jnp.asarray(nanif(ax)),
        ay=jnp.asarray(nanif(ay)),
        az=jnp.asarray(nanif(az)),
        jacobi=jnp.asarray(nanif(jac)),
        eigenvalues=jnp.asarray(eig),
        moduli=jnp.asarray(np.abs(eig)),
        stability_indices=jnp.asarray(nu),
        stable=jnp.asarray(stable),
        det_error=jnp.asarray(nanif(det_err)),
        bifurcations=jnp.asarray(np.array(flags, dtype=int).reshape(-1, 2)),
    )
