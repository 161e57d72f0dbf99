"""Formation keeping over many chief periods: burns that hold each deputy's distance band.

A deputy started on its OPTICs state (thesis 4.3) leaves the chief within a few periods:
the halo's unstable Floquet mode grows by λ_u per period (1 535 for the thesis's L1 chief),
and the periodic pair's Jordan drift and the centre rotation (ν per period) change the shape
of ρ(t) = |r_deputy − r_chief| from one period to the next. `keep_formation` plans impulsive
burns at t₀ + k·T/b (b = `burns_per_period`) so that every deputy's ρ(t) stays inside a band
[ρ_lo, ρ_hi] for `n_periods` periods, and reports the plan and the flown motion.

Flight: every arc between burns is flown as (chief, deputy − chief) with `encke_rhs` (the
CR3BP difference without cancellation) by fixed Dopri8 steps (`_rk8_dense`, a `lax.scan`,
so reverse- and forward-mode differentiable), sampled through the tableau's dense output.
The chief restarts each arc from its own trajectory (for a `Chief`: the periodic orbit's
state at the burn's phase; for an `EphemerisOrbit`: revolution r's converged patch
`orbit.chief(r)`, flown to the burn's phase), so the chief's own integration error does not
accumulate over the horizon. Deputies are independent: one `vmap` over them.

Methods (`method`):

- `"none"`: fly the given initial states, no burns.
- `"optics"` (the baseline, thesis 4.3 repeated): at the start of every period re-solve
  OPTICs (`optics`) from the deputy's arriving relative position and fire the velocity
  difference; flown and measured exactly as the other methods.
- `"optimised"`: the feedback-stabilised plan. At burn k (phase t_k) the burn is

      Δv_k = −(w(t_k)·δx_k⁻) / |w_v|² · w_v + B_k a_k,

  where w(t) = w_u Φ(t, t₀)⁻¹ is the chief's unstable left eigenvector carried to the
  burn's phase (w_u = `floquet_modes(chief).unstable_left` of the period's transition matrix
  from the flight's own fixed steps, unit norm; w_v its velocity part), δx_k⁻ the arriving relative
  state, and B_k a_k the free part: by default (`free_unstable=True`) B_k = [N_k, 10⁻³ ŵ_v]
  with N_k a 3×2 orthonormal basis of w_v's null space and ŵ_v = w_v/|w_v| (a_k ∈ R³: any
  burn direction; the 10⁻³ evens the optimiser's variables, as a burn along ŵ_v moves ρ ~λ_u
  times more); with `free_unstable=False` B_k = N_k (a_k ∈ R², burns that add no unstable
  component). Every burn removes the unstable component that arrived (numerical, nonlinear
  and any the previous burn injected on purpose), so an injected unstable component lives one
  arc only, each arc is flown from a controlled state, and the map a → ρ(t) stays well
  conditioned over any horizon; a plan in raw Δv's would not be (∂ρ(10T)/∂Δv₀ ~ λ_u⁹). The
  free unstable column pays: the linear removal leaves the relative motion's nonlinear unstable
  part (an estimate: δ·|D²f|/|Df| ~ δ/r_Earth ~ 7e-7 for 1 km at 1.5e6 km from the Earth), which regrows ×λ_u each
  period; with it the optimiser pre-compensates (deputies 1 and 3 of the thesis's formation:
  1.4e-6 → 2e-11 m/s over 10 periods).
  The plan minimises Σ_k sqrt(|Δv_k|² + ε²) (ε = `SMOOTH_EPS` `dv_scale`, a smoothed norm) subject
  to ρ_lo(1 + m) ≤ ρ ≤ ρ_hi(1 − m) at the optimisation samples (m = `inner_margin`), by
  sequential linearisation: the flown samples and burns and their Jacobians with respect
  to a (`jax.jacfwd` through the fixed-step scan) define an affine model, an augmented
  Lagrangian (optimistix BFGS inside, `_augmented_lagrangian`) solves the constrained problem
  on it, and the plan is flown again with the same
  Jacobian; the relative motion is nearly linear at km scales, so two or three rounds converge
  (a round that moves no parameter by more than `ROUND_TOL` ends them).

References: Barden & Howell 1998 (J. Astronaut. Sci. 46(4)) and Howell & Marchand 2005
(Dyn. Syst. 20(1)) for the Floquet modes and the idea of controlling only the unstable and
drift modes; Battin 1999 §8.3 (Encke); Nocedal & Wright 2006 (*Numerical Optimization*, §17.4) for the augmented Lagrangian; the thesis
(ch 4) for OPTICs. Units: nondimensional, synodic (the chief's system), unless a name says km
or m/s.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._aot import aot
from .._errors import JaxffInputError, check_x64
from .._propagate import _rk8_dense
from .._solution import SolverResult
from .._status import Status, raise_if_failed
from .._systems import SUN_EARTH_THESIS
from ._floquet import _sampled_flow_stm, floquet_modes
from ._optics import Chief, optics
from ._relative import encke_rhs

__all__ = ["FormationKeeping", "keep_formation"]

#: Fixed Dopri8 steps per chief period (every arc takes `STEPS_PER_PERIOD // burns_per_period`).
#: tests/test_keeping.py::test_step_convergence: for the thesis's L1 chief a 1 km deputy's relative
#: position after one period differs from the 2×-steps answer by 1.7e-5 mm (asserted < 1e-3 mm;
#: the ×1 535 unstable growth within the period included, ≪ the 1 mm join tolerance).
STEPS_PER_PERIOD = 1600
#: Dense-output samples per step: with 1 600 steps per 177.7-day period, 3 per step is a sample
#: every 0.89 h (hourly or finer, the verification of the band).
SAMPLES_PER_STEP = 3
#: A linearisation round that moves no plan parameter by more than this (in `dv_scale`, so
#: 1e-8 m/s by default) ends the rounds; a deputy whose last round moved more is not converged.
ROUND_TOL = 1e-4
#: ε of the smoothed norm sqrt(|Δv|² + ε²), in `dv_scale` (1e-10 m/s by default: below it the
#: optimiser no longer distinguishes burns, so it must lie below the smallest burns that matter).
SMOOTH_EPS = 1e-6
#: With `free_unstable`, the plan's third column is ŵ_v scaled by this (its ρ sensitivity is
#: ~λ_u larger than the null-space columns'; the scale evens the optimiser's variables).
UNSTABLE_COLUMN = np.array([1.0, 1.0, 1e-3])
#: Default velocity scale of the plan's parameters and of ε in the smoothed norm (`dv_scale`):
#: 1e-4 m/s in `SUN_EARTH_THESIS` units (nondimensional velocity).
DV_SCALE = 1e-4 / (SUN_EARTH_THESIS.length_km / SUN_EARTH_THESIS.time_s * 1e3)


class FormationKeeping(SolverResult):
    """A keeping plan and its flight (`keep_formation`). Nondimensional synodic units of the
    chief's system (time from the first chief's `t0`; relative states are deputy − chief).

    **Fields:**

    - `burn_times` `(k,)`: burn epochs (the first at the chief's `t0`).
    - `burn_states` `(n_dep, k, 6)`: relative states just before each burn.
    - `burn_dv` `(n_dep, k, 3)`: the burns (synodic velocity increments).
    - `ts` `(n,)`: sample epochs over the whole horizon (≤ hourly by default), the burn epochs
      among them; `rho` `(n_dep, n)`: |r_deputy − r_chief| there; `rel_states` `(n_dep, n, 6)`.
    - `final_state` `(n_dep, 6)`: the relative state at the end of the horizon.
    - `dv_total` `(n_dep,)`: Σ_k |Δv_k|.
    - `band` `(n_dep, 2)`: the band [ρ_lo, ρ_hi] the plan keeps; `held` `(n_dep,)`: ρ inside it at
      every sample.
    - `plan` `(n_dep, k, 3)` (`(n_dep, k, 2)` with `free_unstable=False`): the free parameters
      a_k of `"optimised"` (zeros otherwise; nondimensional velocity along B_k's columns).
    - `converged` `(n_dep,)`: band held at every sample, everything finite and (for
      `"optimised"`) the optimiser converged; `status` (`Status.DIVERGED` where the band is left,
      `NONFINITE`, `MAX_ITERATIONS` where the augmented Lagrangian or the linearisation rounds did not converge).
    - `iterations`: linearisation rounds; `residual` `(n_dep,)`: the largest band violation
      (nondimensional, 0 when held); `condition` `(n_dep,)`: 2-norm condition number of the
      band constraints' Jacobian ∂(ρ²/2)/∂(a/dv_scale) at the optimisation samples (NaN except
      for `"optimised"`).
    """

    burn_times: Array
    burn_states: Array
    burn_dv: Array
    ts: Array
    rho: Array
    rel_states: Array
    final_state: Array
    dv_total: Array
    band: Array
    held: Array
    plan: Array
    converged: Array
    iterations: Array
    residual: Array
    status: Array
    condition: Array


# ---------------------------------------------------------------- the arcs (chief side)


def _revolution_chiefs(chief, n_periods):
    """One `Chief` per period: the same periodic chief, or revolution r of an `EphemerisOrbit`."""
    if isinstance(chief, Chief):
        return [chief] * n_periods
    if hasattr(chief, "chief") and hasattr(chief, "n_revs"):
        if n_periods > chief.n_revs:
            raise JaxffInputError(f"n_periods = {n_periods} exceeds the ephemeris orbit's {chief.n_revs} revolutions")
        return [chief.chief(r) for r in range(n_periods)]
    return [Chief.from_orbit(chief)] * n_periods


class _Arcs(eqx.Module):
    """Per-burn tables: start epoch, step, chief state, unit unstable left vector, null basis."""

    t: Array  # (k,)
    h: Array  # (k,)
    xc: Array  # (k, 6)
    w: Array  # (k, 6)
    null: Array  # (k, 3, p): B_k, p = 3 (free_unstable) or 2


@aot
@eqx.filter_jit
def _chief_phases(field, args, x0, t0, step, b, n_arc):
    """The chief's states and Φ(t_m, t₀) at the b burn phases and the period's end (fixed Dopri8)."""
    return _sampled_flow_stm(field, args, x0, t0, step, b * n_arc, n_arc)


def _unstable_left(chief, m):
    """w_u, unit norm: `floquet_modes`'s `unstable_left` for `chief` with `m` (its one-period or
    one-revolution transition matrix, from the flight's own fixed steps) as its monodromy."""
    c = Chief(chief.state0, chief.period, t0=chief.t0, args=chief.args, vector_field=chief.vector_field, stm=m)
    w = np.asarray(floquet_modes(c).unstable_left)
    return w / np.linalg.norm(w)


def _arcs(chiefs, b, n_arc, free_unstable=False):
    t, h, xc, w, null = [], [], [], [], []
    cache = {}
    shift, prev = 0.0, None
    for c in chiefs:
        key = id(c)
        # A periodic chief repeated: period p starts at t₀ + p·T (its own phases shifted by p·T).
        shift = shift + float(c.period) if c is prev else 0.0
        prev = c
        if key not in cache:
            period, t0 = float(c.period), float(c.t0)
            step = period / (b * n_arc)
            states, phis = _chief_phases(c.vector_field, c.args, c.state0, c.t0, step, b, n_arc)
            states, phis = np.asarray(states), np.asarray(phis)  # (b + 1, 6), (b + 1, 6, 6)
            wu = _unstable_left(c, phis[b])
            rows = []
            for m in range(b):
                wm = np.linalg.solve(phis[m].T, wu)  # w_u Φ(t_m)⁻¹
                wm = wm / np.linalg.norm(wm)
                _, _, vt = np.linalg.svd(wm[None, 3:])
                rows.append(
                    (
                        t0 + m * period / b,
                        step,
                        states[m],
                        wm,
                        vt.T[:, ::-1] * UNSTABLE_COLUMN if free_unstable else vt[1:].T,
                    )
                )
            cache[key] = rows
        for row in cache[key]:
            for lst, v in zip((t, h, xc, w, null), (row[0] + shift, *row[1:])):
                lst.append(v)
    return _Arcs(*(jnp.asarray(np.array(v), dtype=float) for v in (t, h, xc, w, null)))


# ---------------------------------------------------------------- the flight (deputy side)


def _fly(x0, a, extra, stab, arcs, field, args, n_arc, q):
    """One deputy: relative state x0 at the first burn, parameters a (k, p), extra burns
    (k, 3), `stab` 1.0 to remove the arriving unstable component at each burn (else 0.0).
    Returns (states before the burns (k, 6), burns (k, 3), samples (k·n_arc·q + 1, 6))."""

    def arc(x, inp):
        t, h, xc, w, null, ak, ek = inp
        wv = w[3:]
        dv = -stab * (w @ x) / (wv @ wv) * wv + null @ ak + ek
        xp = x.at[3:].add(dv)
        ys = _rk8_dense(encke_rhs, jnp.concatenate([xc, xp]), t, h, n_arc, q, (field, args))
        return ys[-1, 6:], (x, dv, ys[:-1, 6:])

    xs = (arcs.t, arcs.h, arcs.xc, arcs.w, arcs.null, a, extra)
    x_end, (xb, dvs, samples) = jax.lax.scan(arc, x0, xs)
    return xb, dvs, jnp.concatenate([samples.reshape(-1, 6), x_end[None]])


def _fly_all(x0s, a, extra, stab, arcs, field, args, n_arc, q):
    f = lambda x0, ai, ei: _fly(x0, ai, ei, stab, arcs, field, args, n_arc, q)  # noqa: E731
    return jax.vmap(f)(x0s, a, extra)


_fly_all_jit = aot(eqx.filter_jit(_fly_all))


def _rho_of(a, x0, arcs, field, args, n_arc, q, sub):
    """(sampled positions (m, 3), burns (k, 3)) as a function of the plan a: the model that is linearised."""
    _, dvs, samples = _fly(x0, a, jnp.zeros(a.shape[:-1] + (3,)), 1.0, arcs, field, args, n_arc, q)
    return samples[::sub, :3], dvs


@aot
@eqx.filter_jit
def _sampled_jit(a, x0s, arcs, field, args, n_arc, q, sub):
    return jax.vmap(lambda ai, x0: _rho_of(ai, x0, arcs, field, args, n_arc, q, sub))(a, x0s)


@aot
@eqx.filter_jit
def _linearise(a, x0s, arcs, field, args, n_arc, q, sub):
    def one(ai, x0):
        def f(z):
            out = _rho_of(z, x0, arcs, field, args, n_arc, q, sub)
            return out, out

        jac, val = jax.jacfwd(f, has_aux=True)(ai)  # the flight once: its primal is the value
        return val, jac

    return jax.vmap(one)(a, x0s)


def keeping_objective(a, x0, band, arcs, field, args, n_arc, q, *, dv_unit, eps=SMOOTH_EPS, weight=1e3, sub=1):
    """The plan's merit for one deputy (differentiable in `a`, forward and reverse mode):
    Σ_k sqrt(|Δv_k/dv_unit|² + ε²) + weight · Σ_samples (max(0, ρ_lo² − ρ²)² + max(0, ρ² − ρ_hi²)²)/ρ_lo⁴.
    `a` `(k, p)` in nondimensional velocity; used by the gradient tests (the optimiser solves
    the constrained form of the same problem, see the module docstring)."""
    pos, dvs = _rho_of(a, x0, arcs, field, args, n_arc, q, sub)
    cost = jnp.sum(jnp.sqrt(jnp.sum((dvs / dv_unit) ** 2, axis=-1) + eps**2))
    r2 = jnp.sum(pos * pos, axis=-1)
    lo2, hi2 = band[0] ** 2, band[1] ** 2
    pen = jnp.sum(jnp.maximum(lo2 - r2, 0.0) ** 2 + jnp.maximum(r2 - hi2, 0.0) ** 2) / lo2**2
    return cost + weight * pen


#: Augmented-Lagrangian settings of the plan's inner problem (`_augmented_lagrangian`): the
#: largest constraint violation accepted (in units of ρ_lo², i.e. 1e-9 of the band's lower bound
#: squared, far inside `inner_margin`), the complementarity accepted, the first penalty weight
#: and its growth when the violation does not fall to a quarter.
AL_FEASIBILITY = 1e-9
AL_COMPLEMENTARITY = 1e-7
AL_PENALTY0 = 10.0
AL_GROWTH = 10.0


def _affine_problem(base, jac, dv0, jdv, band, margin, dv_unit, eps):
    """The inner problem of a round on the affine model pos = base + jac·δa, Δv = dv0 + jdv·δa
    (δa = dv_unit·z): the objective Σ sqrt(|Δv/dv_unit|² + ε²) and the constraints c(z) ≥ 0,
    (ρ² − ρ_lo²(1+m)²)/ρ_lo² and (ρ_hi²(1−m)² − ρ²)/ρ_lo² at every sample."""
    nk = dv0.shape[0]
    jflat = jac.reshape(jac.shape[0], 3, -1) * dv_unit
    dflat = jdv.reshape(nk, 3, -1)
    lo2, hi2 = (band[0] * (1 + margin)) ** 2, (band[1] * (1 - margin)) ** 2

    def objective(z):
        v = dv0 / dv_unit + dflat @ z
        return jnp.sum(jnp.sqrt(jnp.sum(v * v, 1) + eps**2))

    def constraints(z):
        r2 = jnp.sum((base + jflat @ z) ** 2, 1)
        return jnp.concatenate([(r2 - lo2) / lo2, (hi2 - r2) / lo2])

    return objective, constraints


@aot
@eqx.filter_jit
def _augmented_lagrangian(base, jac, dv0, jdv, band, margin, dv_unit, eps, z0, max_iter):
    """Solve a round's inner problem (`_affine_problem`) by the augmented Lagrangian with
    Powell–Hestenes–Rockafellar multipliers for inequalities (Nocedal & Wright 2006,
    *Numerical Optimization*, 2nd ed., §17.4): minimise f(z) + Σ [max(0, λ − μc)² − λ²]/(2μ)
    over z by optimistix's BFGS, then λ ← max(0, λ − μc), μ ← `AL_GROWTH` μ where the largest
    violation did not fall to a quarter; until the violation ≤ `AL_FEASIBILITY` and
    |min(λ, c)| ≤ `AL_COMPLEMENTARITY` (the KKT conditions to tolerance) or `max_iter`
    multiplier updates. Returns `(z, ok)`."""
    import optimistix as optx

    objective, constraints = _affine_problem(base, jac, dv0, jdv, band, margin, dv_unit, eps)

    def lagrangian(z, a):
        lam, mu = a
        return objective(z) + jnp.sum(jnp.maximum(0.0, lam - mu * constraints(z)) ** 2 - lam**2) / (2 * mu)

    solver = optx.BFGS(rtol=1e-12, atol=1e-12)

    def done(z, lam):
        c = constraints(z)
        return (jnp.max(jnp.maximum(-c, 0.0)) <= AL_FEASIBILITY) & (
            jnp.max(jnp.abs(jnp.minimum(lam, c))) <= AL_COMPLEMENTARITY
        )

    def body(carry):
        k, z, lam, mu, viol_prev = carry
        z = optx.minimise(lagrangian, solver, z, args=(lam, mu), max_steps=5000, throw=False).value
        c = constraints(z)
        viol = jnp.max(jnp.maximum(-c, 0.0))
        lam = jnp.maximum(0.0, lam - mu * c)
        mu = jnp.where(viol > 0.25 * viol_prev, AL_GROWTH * mu, mu)
        return k + 1, z, lam, mu, viol

    def cond(carry):
        k, z, lam, _, _ = carry
        return (k < max_iter) & ((k < 1) | ~done(z, lam))

    m = constraints(z0).shape[0]
    carry = (jnp.asarray(0), z0, jnp.zeros(m), jnp.asarray(AL_PENALTY0), jnp.asarray(jnp.inf))
    _, z, lam, _, _ = jax.lax.while_loop(cond, body, carry)
    return z, done(z, lam) & jnp.all(jnp.isfinite(z))


# ---------------------------------------------------------------- the public function


def _initial_states(deputies, chief0):
    state = getattr(deputies, "state0", deputies)
    x = np.asarray(state, dtype=float)
    if x.ndim == 1:
        x = x[None]
    if x.ndim != 2 or x.shape[1] != 6:
        raise JaxffInputError(f"deputies must be (n_dep, 6) synodic states or a design result; got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise JaxffInputError("deputies contain non-finite values")
    return x - np.asarray(chief0.state0, dtype=float)[None]


def _check_band(band, n_dep):
    band = np.asarray(band, dtype=float)
    if band.shape != (n_dep, 2):
        raise JaxffInputError(f"band must have shape ({n_dep}, 2); got {band.shape}")
    if not np.all(np.isfinite(band)) or np.any(band[:, 0] >= band[:, 1]) or np.any(band[:, 0] < 0):
        raise JaxffInputError("band must be finite with 0 <= lo < hi for every deputy")
    return band


def keep_formation(
    chief,
    deputies,
    n_periods,
    *,
    burns_per_period=1,
    band=None,
    band_margin: float = 0.05,
    method: str = "optimised",
    steps_per_period: int = STEPS_PER_PERIOD,
    samples_per_step: int = SAMPLES_PER_STEP,
    opt_subsample: int = 48,
    inner_margin: float = 2e-3,
    max_rounds: int = 4,
    max_iter: int = 50,
    dv_scale: float = DV_SCALE,
    throw: bool = True,
    free_unstable: bool = True,
) -> FormationKeeping:
    """Plan and fly formation-keeping burns for `n_periods` chief periods (module docstring).

    **Arguments:**

    - `chief`: a `Chief` (CR3BP periodic: every period starts from `chief.state0`, burns at
      t₀ + k·T/b) or an `EphemerisOrbit` (`to_ephemeris`; period r is revolution r,
      `orbit.chief(r)`: its `state0`, `t0`, `period` and field; revolutions differ in length).
    - `deputies`: `(n_dep, 6)` deputy synodic states at the chief's `t0` (nondimensional), or a
      design result with `state0` (`optics`, `design_formation`, `floquet_deputy`).
    - `n_periods`: periods (revolutions) to keep, ≥ 1.
    - `burns_per_period` (b): burn epochs t₀ + m·T/b, m = 0 … b − 1, each period (≥ 1;
      `"optics"` fires only at m = 0, its other burns are zero).
    - `band`: `(n_dep, 2)` [ρ_lo, ρ_hi] (nondimensional), or None: each deputy's one-period
      band widened by `band_margin` — the given initial state flown one period without burns
      gives ρ_min, ρ_max, and the band is [(1 − band_margin) ρ_min, (1 + band_margin) ρ_max]
      (default 0.05: [0.95 ρ_min, 1.05 ρ_max]).
    - `method`: `"none"`, `"optics"` (the baseline) or `"optimised"`.
    - `steps_per_period`: fixed Dopri8 steps per period (`STEPS_PER_PERIOD`, rounded up to a
      multiple of b); `samples_per_step`: dense samples per step (the verification samples).
    - `opt_subsample`: the optimisation uses every `opt_subsample`-th sample (100 per period
      by default); `inner_margin`: the optimiser keeps ρ inside [ρ_lo(1 + m), ρ_hi(1 − m)] so
      that the band holds between its samples; `max_rounds`: linearisation rounds;
      `max_iter`: the augmented Lagrangian's multiplier updates per round (each a BFGS solve); `dv_scale`: the plan's velocity unit
      (nondimensional; default `DV_SCALE`, 1e-4 m/s Sun–Earth): the optimiser's variables are
      a/dv_scale, and the smoothed norm's ε is `SMOOTH_EPS` · dv_scale.
    - `free_unstable`: the plan's free burns span all three directions (default) or only w_v's
      null space (module docstring).
    - `throw`: raise `ConvergenceError` when any deputy is not `converged` (band left, not
      finite, optimiser not converged); with `throw=False` the result carries the status.

    **Returns:** `FormationKeeping`. Raises `JaxffInputError` for n_periods < 1,
    burns_per_period < 1, a band with ρ_lo ≥ ρ_hi or not finite, non-finite deputies or an
    unknown method; `ConvergenceError` as `throw` says. `converged` is True only where the band holds at every sample of the
    final flight, the flight is finite and the optimiser converged.
    """
    check_x64()
    if isinstance(n_periods, bool) or int(n_periods) != n_periods or n_periods < 1:
        raise JaxffInputError(f"n_periods must be an integer >= 1; got {n_periods!r}")
    if isinstance(burns_per_period, bool) or int(burns_per_period) != burns_per_period or burns_per_period < 1:
        raise JaxffInputError(f"burns_per_period must be an integer >= 1; got {burns_per_period!r}")
    if method not in ("none", "optics", "optimised"):
        raise JaxffInputError(f"method must be 'none', 'optics' or 'optimised'; got {method!r}")
    if not (0 <= band_margin < 1):
        raise JaxffInputError(f"band_margin must be in [0, 1); got {band_margin!r}")
    if int(steps_per_period) < 1 or int(samples_per_step) < 1 or int(opt_subsample) < 1:
        raise JaxffInputError("steps_per_period, samples_per_step and opt_subsample must be >= 1")
    n_periods, b = int(n_periods), int(burns_per_period)
    chiefs = _revolution_chiefs(chief, n_periods)
    c0 = chiefs[0]
    x0s = _initial_states(deputies, c0)
    n_dep = x0s.shape[0]
    if band is not None:
        band = _check_band(band, n_dep)
    n_arc = max(1, math.ceil(steps_per_period / b))
    q = int(samples_per_step)
    field, args = c0.vector_field, c0.args
    arcs = _arcs(chiefs, b, n_arc, free_unstable and method == "optimised")
    k = n_periods * b
    npar = int(arcs.null.shape[-1])
    zeros_a, zeros_e = jnp.zeros((n_dep, k, npar)), jnp.zeros((n_dep, k, 3))

    if band is None:
        one = jax.tree_util.tree_map(lambda v: v[:b], arcs)
        _, _, s1 = _fly_all_jit(jnp.asarray(x0s), zeros_a[:, :b], zeros_e[:, :b], 0.0, one, field, args, n_arc, q)
        r1 = np.linalg.norm(np.asarray(s1)[..., :3], axis=-1)
        band = _check_band(np.stack([(1 - band_margin) * r1.min(1), (1 + band_margin) * r1.max(1)], axis=1), n_dep)

    dv_unit = float(dv_scale)
    plan = np.zeros((n_dep, k, npar))
    ok_opt = np.ones(n_dep, bool)
    condition = np.full(n_dep, np.nan)
    rounds = 0
    if method == "none":
        flown = _fly_all_jit(jnp.asarray(x0s), zeros_a, zeros_e, 0.0, arcs, field, args, n_arc, q)
    elif method == "optics":
        flown = _optics_flight(chiefs, x0s, arcs, field, args, n_arc, q, b)
    else:
        x0j = jnp.asarray(x0s)
        # Round 1 linearises (jacfwd); later rounds re-fly the plan and keep that Jacobian
        # (a chord step: the relative motion is nearly linear, so the Jacobian hardly moves).
        (pos, dvs), (jp, jd) = _linearise(jnp.asarray(plan), x0j, arcs, field, args, n_arc, q, opt_subsample)
        jp, jd = np.asarray(jp), np.asarray(jd)
        for rounds in range(1, max_rounds + 1):
            if rounds > 1:
                pos, dvs = _sampled_jit(jnp.asarray(plan), x0j, arcs, field, args, n_arc, q, opt_subsample)
            pos, dvs = np.asarray(pos), np.asarray(dvs)
            settled = np.zeros(n_dep, bool)
            for i in range(n_dep):
                jac = jp[i].reshape(pos.shape[1], 3, -1)
                jdv = jd[i].reshape(k, 3, -1)
                if rounds == 1:
                    condition[i] = np.linalg.cond(np.einsum("si,sij->sj", pos[i], jac) * dv_unit)
                z, ok = _augmented_lagrangian(
                    pos[i], jac, dvs[i], jdv, band[i], inner_margin, dv_unit, SMOOTH_EPS, jnp.zeros(npar * k), max_iter
                )
                z, ok = np.asarray(z), bool(ok)
                plan[i] += (z * dv_unit).reshape(k, npar)
                settled[i] = float(np.max(np.abs(z))) < ROUND_TOL
                ok_opt[i] = ok and settled[i]
            if np.all(settled):
                break
        flown = _fly_all_jit(x0j, jnp.asarray(plan), zeros_e, 1.0, arcs, field, args, n_arc, q)

    xb, dvs, samples = (np.asarray(v) for v in flown)
    ts = _sample_times(arcs, n_arc, q)
    rho = np.linalg.norm(samples[..., :3], axis=-1)
    finite = np.all(np.isfinite(samples), axis=(1, 2)) & np.all(np.isfinite(dvs), axis=(1, 2))
    viol = np.maximum(band[:, :1] - rho, 0.0).max(1)
    viol = np.maximum(viol, np.maximum(rho - band[:, 1:], 0.0).max(1))
    viol = np.where(finite, viol, np.inf)
    held = finite & (viol == 0.0)
    status = np.where(
        ~finite,
        Status.NONFINITE,
        np.where(~held, Status.DIVERGED, np.where(ok_opt, Status.CONVERGED, Status.MAX_ITERATIONS)),
    ).astype(np.int32)
    result = FormationKeeping(
        burn_times=jnp.asarray(np.asarray(arcs.t)),
        burn_states=jnp.asarray(xb),
        burn_dv=jnp.asarray(dvs),
        ts=jnp.asarray(ts),
        rho=jnp.asarray(rho),
        rel_states=jnp.asarray(samples),
        final_state=jnp.asarray(samples[:, -1]),
        dv_total=jnp.asarray(np.linalg.norm(dvs, axis=-1).sum(1)),
        band=jnp.asarray(band),
        held=jnp.asarray(held),
        plan=jnp.asarray(plan),
        converged=jnp.asarray(status == Status.CONVERGED),
        iterations=jnp.asarray(rounds),
        residual=jnp.asarray(viol),
        status=jnp.asarray(status),
        condition=jnp.asarray(condition),
    )
    return raise_if_failed(result, throw, f"keep_formation (method={method!r})", max_iter=max_rounds)


def _sample_times(arcs, n_arc, q):
    t, h = np.asarray(arcs.t), np.asarray(arcs.h)
    frac = np.arange(n_arc * q) / q
    ts = (t[:, None] + frac[None] * h[:, None]).reshape(-1)
    return np.concatenate([ts, [t[-1] + n_arc * h[-1]]])


def _optics_flight(chiefs, x0s, arcs, field, args, n_arc, q, b):
    """The baseline: each period, OPTICs from the arriving relative position, then fly."""
    n_dep = x0s.shape[0]
    x = jnp.asarray(x0s)
    xbs, dvss, samples = [], [], []
    for p, c in enumerate(chiefs):
        sl = slice(p * b, (p + 1) * b)
        one = jax.tree_util.tree_map(lambda v: v[sl], arcs)
        design = optics(c, x[:, :3], throw=False)
        target = np.asarray(design.state0)[:, 3:] - np.asarray(c.state0)[None, 3:]
        extra = np.zeros((n_dep, b, 3))
        extra[:, 0] = target - np.asarray(x)[:, 3:]
        xb, dvs, s = _fly_all_jit(
            x, jnp.zeros((n_dep, b, arcs.null.shape[-1])), jnp.asarray(extra), 0.0, one, field, args, n_arc, q
        )
        xbs.append(xb)
        dvss.append(dvs)
        samples.append(s[:, :-1])
        x = s[:, -1]
    samples.append(x[:, None])
    return jnp.concatenate(xbs, 1), jnp.concatenate(dvss, 1), jnp.concatenate(samples, 1)
