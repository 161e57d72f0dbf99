"""Halo orbit keeping in the disturbed model (thesis 3.3.3.2, Fig. 3-43 to 3-47, Table 3.9).

- `jacobi_band_exit`: the trigger of Fig. 3-44. C(t) is compared with the band
  [C₀ − δ, C₀ + δ], δ = max |C − C₀| over a reference window [0, t_ref]; the critical
  time is the first t > t_ref at which C leaves the band (the thesis: ≈ T/2).
- `keep_halo`: the thesis's schedule — the first manoeuvre at T/2, then one every T.
  At each manoeuvre the velocity is re-targeted so that the next crossing of the x–z
  plane (≈ T/2 later) is perpendicular, y = ẋ = ż = 0:

  * `scheme="velocity"` (default): the position is kept and the minimum-norm velocity
    change is solved for (unknowns Δv and the crossing time; eq. 3-24's step). This is
    an impulsive manoeuvre.
  * `scheme="thesis"`: as the thesis does it (its Table 4.1 shows the chief "before" and
    "after Newton iteration" at the first manoeuvre): keep the position and solve for
    the velocity that brings the spacecraft back to the same position one period T
    later, r(t + T) = r(t) — the OPTICs condition of eq. 4-18 applied to the chief.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._aot import aot
from .._cr3bp import jacobi_constant
from .._errors import JaxffInputError, check_state, check_x64
from .._propagate import Integrator, propagate
from .._root import Newton, newton_solve
from .._solution import SolverResult
from .._status import Status, raise_if_failed
from .._typing import RealScalarLike
from ..periodic._correct import DEGENERATE_FRACTION
from ._disturbed import DisturbedModel, disturbed_rhs

__all__ = ["HaloKeepingResult", "KEEPING_INTEGRATOR", "jacobi_band_exit", "jacobi_history", "keep_halo"]

#: The default integrator of `keep_halo` (the arcs and both retargeting solves):
#: adaptive Dopri8 at rtol = atol = 1e-12 (nondimensional), below its tol of 1e-11.
KEEPING_INTEGRATOR = Integrator(rtol=1e-12, atol=1e-12)


def jacobi_band_exit(
    ts: Float[ArrayLike, " n"], jacobi: Float[ArrayLike, " n"], t_ref: float
) -> tuple[float, float, float]:
    """Critical time of thesis Fig. 3-44.

    **Arguments:** `ts`, `jacobi`: C(t) samples; `t_ref`: end of the window that sets
    the band half-width δ = max |C − C₀| on [0, t_ref].

    **Returns:** `(t_exit, c_low, c_up)`; `t_exit` is NaN if C stays in the band.
    """
    check_x64()
    ts, c = np.asarray(ts), np.asarray(jacobi)
    c0 = c[0]
    ref = ts <= t_ref
    delta = np.max(np.abs(c[ref] - c0))
    out = (~ref) & (np.abs(c - c0) > delta)
    t_exit = float(ts[np.argmax(out)]) if np.any(out) else float("nan")
    return t_exit, float(c0 - delta), float(c0 + delta)


class HaloKeepingResult(SolverResult):
    """Manoeuvre history of `keep_halo` (a `SolverResult`, one entry per manoeuvre).

    **Fields:**

    - `times`: `(k,)` manoeuvre times (nondimensional since the epoch).
    - `dv`: `(k, 3)` ΔV, nondimensional; `dv_ms`: `(k,)` |ΔV| in m/s.
    - `states`: `(k, 6)` states just before each manoeuvre.
    - `crossing_times`: `(k,)` the targeted times (the perpendicular crossing, or the
      return after T).
    - `ts`, `ys`: the whole trajectory with the manoeuvres applied.
    - `converged`, `iterations`, `residual`, `status`, `condition`: `(k,)`, of each
      manoeuvre's Newton solve (`residual`: max-norm of its targeting residual,
      nondimensional; `condition`: of its Jacobian). `converged` is per manoeuvre;
      `bool(result.converged.all())` for the whole schedule.

    With `throw=False` the schedule stops at the first manoeuvre whose solve fails: `k`
    is then the number of manoeuvres attempted, and the trajectory ends at that one.
    """

    times: Float[Array, " k"]
    dv: Float[Array, "k 3"]
    dv_ms: Float[Array, " k"]
    states: Float[Array, "k 6"]
    crossing_times: Float[Array, " k"]
    ts: Float[Array, " n"]
    ys: Float[Array, "n 6"]
    converged: Bool[Array, " k"]
    iterations: Int[Array, " k"]
    residual: Float[Array, " k"]
    status: Int[Array, " k"]
    condition: Float[Array, " k"]


@aot
@eqx.filter_jit
def _retarget_velocity(model, state, t, tau, tol, max_iter, integrator):
    # Unknowns (v, τ); residual (y, ẋ, ż) at t + τ; minimum-norm step with τ free. The
    # crossing time is kept above DEGENERATE_FRACTION of its guess (the residual is +inf
    # there, so Newton halves a step that leaves): a perpendicular crossing at τ → 0 is
    # not the next one.
    def residual(u, _):
        x0 = state.at[3:].set(u[:3])
        xf = integrator.flow(disturbed_rhs, x0, t, t + u[3], model)
        return jnp.where(u[3] > DEGENERATE_FRACTION * tau, jnp.stack([xf[1], xf[3], xf[5]]), jnp.inf)

    weight = jnp.array([1.0, 1.0, 1.0, 1e6])  # Q⁻¹: moving τ costs (almost) nothing
    solver = Newton(tol=tol, max_iter=max_iter, weight=weight)
    return newton_solve(residual, jnp.concatenate([state[3:], tau[None]]), solver=solver)


@aot
@eqx.filter_jit
def _return_velocity(model, state, t, period, tol, max_iter, integrator):
    # Unknowns v; residual r(t + T) − r(t) (eq. 4-18 with ρ = 0); D_f = Φ_rv by autodiff.
    def residual(v, _):
        xf = integrator.flow(disturbed_rhs, state.at[3:].set(v), t, t + period, model)
        return xf[:3] - state[:3]

    # The fixed-T return is ill-conditioned (cond D_f ~ 2e4 with λ ≈ 1.5e3 per period):
    # full Newton steps overshoot, so allow deep step halving.
    return newton_solve(residual, state[3:], solver=Newton(tol=tol, max_iter=max_iter, backtrack=25))


def keep_halo(
    model: DisturbedModel,
    state0: Float[ArrayLike, "6"],
    period: RealScalarLike,
    *,
    n_manoeuvres: int = 2,
    scheme: str = "velocity",
    n_samples: int = 200,
    tol: float = 1e-11,
    max_iter: int = 60,
    integrator: Integrator = KEEPING_INTEGRATOR,
    throw: bool = True,
) -> HaloKeepingResult:
    """Propagate a halo in the disturbed model with the thesis's manoeuvre schedule.

    **Arguments:**

    - `model`: the `DisturbedModel` (epoch = t 0).
    - `state0`: initial state on the x–z plane (e.g. a disturbed `correct_halo` result).
    - `period`: the orbit's period T, nondimensional.
    - `n_manoeuvres`: number of ΔVs (at T/2, 3T/2, 5T/2, …).
    - `scheme`: `"velocity"` or `"thesis"` (module docstring).
    - `n_samples`: samples per arc for `ts`, `ys`.
    - `tol`, `max_iter`: each retargeting solve's tolerance (max-norm of its residual,
      nondimensional) and Newton iteration limit.
    - `integrator`: an adaptive `Integrator` for the arcs and the solves (default
      `KEEPING_INTEGRATOR`, rtol = atol = 1e-12).
    - `throw`: raise `ConvergenceError` (naming the manoeuvre, status, residual and
      iterations) when a retargeting solve fails. With `throw=False` no numerical
      failure raises: the failed solve's status is reported and the schedule stops there.

    **Returns:** a `HaloKeepingResult`.
    """
    check_x64()
    if scheme not in ("velocity", "thesis"):
        raise JaxffInputError(f"scheme must be 'velocity' or 'thesis'; got {scheme!r}")
    check_state(state0, 6, "state0")
    if isinstance(n_manoeuvres, bool) or int(n_manoeuvres) != n_manoeuvres or int(n_manoeuvres) < 1:
        raise JaxffInputError(f"n_manoeuvres must be an integer >= 1; got {n_manoeuvres!r}")
    if not (float(period) > 0 and np.isfinite(float(period))):
        raise JaxffInputError(f"period must be a finite number > 0 (nondimensional); got {period!r}")
    if not (tol > 0):
        raise JaxffInputError(f"tol must be > 0; got {tol!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or int(max_iter) < 0:
        raise JaxffInputError(f"max_iter must be an integer >= 0 (0 evaluates the guess); got {max_iter!r}")
    if not isinstance(integrator, Integrator) or integrator.steps is not None:
        raise JaxffInputError(
            f"keep_halo samples its arcs adaptively: integrator must be an adaptive Integrator (steps=None); got {integrator!r}"
        )
    sys = model.system
    vunit = sys.length_km / sys.time_s * 1e3
    times = [0.5 * period + k * period for k in range(int(n_manoeuvres))]
    state = jnp.asarray(state0, dtype=float)
    tol_a, max_iter_a = jnp.asarray(tol, dtype=float), jnp.asarray(max_iter)
    what = "max|(y, xdot, zdot)| at the targeted crossing" if scheme == "velocity" else "max|r(t + T) - r(t)|"
    t_prev = 0.0
    ts_all, ys_all, dvs, before, crossings, sols = [], [], [], [], [], []
    for tk in times + [times[-1] + 0.5 * period]:
        ts = jnp.linspace(t_prev, tk, n_samples)
        arc = propagate(
            disturbed_rhs,
            state,
            t_prev,
            tk,
            model,
            ts=ts,
            method=integrator.method,
            rtol=integrator.rtol,
            atol=integrator.atol,
            max_steps=integrator.max_steps,
            throw=throw,
        )
        ts_all.append(ts)
        ys_all.append(arc.ys)
        state = arc.ys[-1]
        if len(dvs) == n_manoeuvres:  # the arc after the last manoeuvre
            break
        before.append(state)
        if scheme == "velocity":
            sol = _retarget_velocity(
                model, state, jnp.asarray(tk), jnp.asarray(0.5 * period), tol_a, max_iter_a, integrator
            )
            v_new, crossing = sol.value[:3], tk + sol.value[3]
        else:
            sol = _return_velocity(model, state, jnp.asarray(tk), jnp.asarray(period), tol_a, max_iter_a, integrator)
            v_new, crossing = sol.value, jnp.asarray(tk + period)
        j = len(dvs)
        raise_if_failed(
            sol,
            throw,
            f"keep_halo (manoeuvre {j + 1} of {n_manoeuvres}, at t = {tk:.4f})",
            f"residual is {what}, tol = {tol:.1e}",
            max_iter,
        )
        sols.append(sol)
        crossings.append(crossing)
        dvs.append(v_new - state[3:])
        if not bool(sol.converged):  # throw=False: report it and stop the schedule here
            break
        state = state.at[3:].set(v_new)
        t_prev = tk
    dv = jnp.stack(dvs)
    stat = lambda name: jnp.stack([getattr(s, name) for s in sols])  # noqa: E731
    return HaloKeepingResult(
        times=jnp.asarray(times[: len(dvs)]),
        dv=dv,
        dv_ms=jnp.linalg.norm(dv, axis=1) * vunit,
        states=jnp.stack(before),
        crossing_times=jnp.stack(crossings),
        ts=jnp.concatenate(ts_all),
        ys=jnp.concatenate(ys_all),
        converged=stat("status") == int(Status.CONVERGED),
        iterations=stat("iterations"),
        residual=stat("residual"),
        status=stat("status"),
        condition=stat("condition"),
    )


def jacobi_history(result: HaloKeepingResult, mu) -> Array:
    """C(t) along a `HaloKeepingResult` trajectory (thesis Fig. 3-44, 3-45)."""
    check_x64()
    return jax.vmap(lambda y: jacobi_constant(y, mu))(jnp.asarray(result.ys))
