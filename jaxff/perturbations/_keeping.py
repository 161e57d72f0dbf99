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
from jaxtyping import Array, ArrayLike, Float

from .._cr3bp import jacobi_constant
from .._errors import JaxffInputError
from .._propagate import flow, propagate
from ..periodic._correct import _newton
from ._disturbed import DisturbedModel, disturbed_rhs

__all__ = ["KeepingResult", "jacobi_band_exit", "jacobi_history", "keep_halo"]


def jacobi_band_exit(
    ts: Float[ArrayLike, " n"], jacobi: Float[ArrayLike, " n"], t_ref: float
) -> tuple[float, float, float]:
    """Critical time of thesis Fig. 3-44.

    **Arguments:** `ts`, `jacobi`: C(t) samples; `t_ref`: end of the window that sets
    the band half-width δ = max |C − C₀| on [0, t_ref].

    **Returns:** `(t_exit, c_low, c_up)`; `t_exit` is NaN if C stays in the band.
    """
    ts, c = np.asarray(ts), np.asarray(jacobi)
    c0 = c[0]
    ref = ts <= t_ref
    delta = np.max(np.abs(c[ref] - c0))
    out = (~ref) & (np.abs(c - c0) > delta)
    t_exit = float(ts[np.argmax(out)]) if np.any(out) else float("nan")
    return t_exit, float(c0 - delta), float(c0 + delta)


class KeepingResult(eqx.Module):
    """Manoeuvre history of `keep_halo`.

    **Fields:** `times` `(k,)` manoeuvre times (nondimensional since the epoch);
    `dv` `(k, 3)` ΔV, nondimensional; `dv_ms` `(k,)` |ΔV| in m/s; `states` `(k, 6)`
    states just before each manoeuvre; `crossing_times` `(k,)` the targeted times (the
    perpendicular crossing, or the return after T); `ts`, `ys`: the whole trajectory with manoeuvres; `scheme` (static).
    """

    times: Array
    dv: Array
    dv_ms: Array
    states: Array
    crossing_times: Array
    ts: Array
    ys: Array
    scheme: str = eqx.field(static=True, default="velocity")


@eqx.filter_jit
def _retarget_velocity(model, state, t, tau, tol, max_iter):
    # Unknowns (v, τ); residual (y, ẋ, ż) at t + τ; minimum-norm step with τ free.
    def residual(u):
        x0 = state.at[3:].set(u[:3])
        xf = flow(disturbed_rhs, x0, t, t + u[3], model, rtol=1e-12, atol=1e-12)
        return jnp.stack([xf[1], xf[3], xf[5]])

    weight = jnp.array([1.0, 1.0, 1.0, 1e6])  # Q⁻¹: moving τ costs (almost) nothing
    u, k, res = _newton(residual, jnp.concatenate([state[3:], tau[None]]), tol, max_iter, weight=weight)
    return u[:3], u[3], res


@eqx.filter_jit
def _return_velocity(model, state, t, period, tol, max_iter):
    # Unknowns v; residual r(t + T) − r(t) (eq. 4-18 with ρ = 0); D_f = Φ_rv by autodiff.
    def residual(v):
        xf = flow(disturbed_rhs, state.at[3:].set(v), t, t + period, model, rtol=1e-12, atol=1e-12)
        return xf[:3] - state[:3]

    # The fixed-T return is ill-conditioned (cond D_f ~ 2e4 with λ ≈ 1.5e3 per period):
    # full Newton steps overshoot, so allow deep step halving.
    v, k, res = _newton(residual, state[3:], tol, max_iter, backtrack=25)
    return v, res


def keep_halo(
    model: DisturbedModel,
    state0: Float[Array, "6"],
    period: float,
    *,
    n_manoeuvres: int = 2,
    scheme: str = "velocity",
    n_samples: int = 200,
    tol: float = 1e-11,
    max_iter: int = 60,
) -> KeepingResult:
    """Propagate a halo in the disturbed model with the thesis's manoeuvre schedule.

    **Arguments:**

    - `model`: the `DisturbedModel` (epoch = t 0).
    - `state0`: initial state on the x–z plane (e.g. a disturbed `correct_halo` result).
    - `period`: the orbit's period T, nondimensional.
    - `n_manoeuvres`: number of ΔVs (at T/2, 3T/2, 5T/2, …).
    - `scheme`: `"velocity"` or `"thesis"` (module docstring).
    - `n_samples`: samples per arc for `ts`, `ys`.

    **Returns:** a `KeepingResult`.
    """
    if scheme not in ("velocity", "thesis"):
        raise JaxffInputError(f"scheme must be 'velocity' or 'thesis'; got {scheme!r}")
    sys = model.system
    vunit = sys.length_km / sys.time_s * 1e3
    times = [0.5 * period + k * period for k in range(n_manoeuvres)]
    state = jnp.asarray(state0, dtype=float)
    t_prev = 0.0
    ts_all, ys_all, dvs, before, crossings = [], [], [], [], []
    for tk in times + [times[-1] + 0.5 * period]:
        ts = jnp.linspace(t_prev, tk, n_samples)
        arc = propagate(disturbed_rhs, state, t_prev, tk, model, ts=ts, rtol=1e-12, atol=1e-12)
        ts_all.append(np.asarray(ts))
        ys_all.append(np.asarray(arc.ys))
        state = arc.ys[-1]
        if len(dvs) == n_manoeuvres:
            break
        before.append(np.asarray(state))
        if scheme == "velocity":
            v_new, tau_k, res = _retarget_velocity(
                model, state, jnp.asarray(tk), jnp.asarray(0.5 * period), jnp.asarray(tol), jnp.asarray(max_iter)
            )
            if not float(res) <= tol:
                raise JaxffInputError(f"manoeuvre at t = {tk:.4f} did not converge (residual {float(res):.2e})")
            new = state.at[3:].set(v_new)
            crossings.append(tk + float(tau_k))
        else:
            v_new, res = _return_velocity(
                model, state, jnp.asarray(tk), jnp.asarray(period), jnp.asarray(tol), jnp.asarray(max_iter)
            )
            if not float(res) <= tol:
                raise JaxffInputError(f"manoeuvre at t = {tk:.4f} did not converge (residual {float(res):.2e})")
            new = state.at[3:].set(v_new)
            crossings.append(tk + period)
        dvs.append(np.asarray(new[3:] - state[3:]))
        state = new
        t_prev = tk
    dv = np.array(dvs)
    return KeepingResult(
        times=np.array(times),
        dv=dv,
        dv_ms=np.linalg.norm(dv, axis=1) * vunit,
        states=np.array(before),
        crossing_times=np.array(crossings),
        ts=np.concatenate(ts_all),
        ys=np.concatenate(ys_all),
        scheme=scheme,
    )


def jacobi_history(result: KeepingResult, mu) -> Array:
    """C(t) along a `KeepingResult` trajectory (thesis Fig. 3-44, 3-45)."""
    return jax.vmap(lambda y: jacobi_constant(y, mu))(jnp.asarray(result.ys))
