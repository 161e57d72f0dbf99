"""Monte Carlo station keeping of a reference trajectory in any vector field f(t, y, args).

**Strategy: the target-point method** (Howell & Pernicka 1993, "Stationkeeping method for
libration point trajectories", J. Guidance, Control, and Dynamics 16(1), 151–159), with
its cost solved by Gauss–Newton iteration instead of once in linear theory.

At each manoeuvre time t_b the controller sees the navigated state x̂ = x + ν and picks
the impulse Δv that minimises

    J(Δv) = Q |Δv|² + Σᵢ ( R |r(tᵢ; Δv) − r_ref(tᵢ)|² + S |v(tᵢ; Δv) − v_ref(tᵢ)|² ),

over target points tᵢ = t_b + τᵢ (`TargetPoint.target_days`), where (r, v)(tᵢ; Δv) is
x̂ with its velocity raised by Δv, propagated in the controller's field, and Q, R, S
are scalar weights in m/s, km and m/s (Howell & Pernicka's Q, R, S matrices taken as
multiples of the identity). With one target point, R = 1, S = Q = 0 (the defaults) it is
plain position targeting: Φ_rv(t₁, t_b) Δv = r_ref(t₁) − r(t₁), solved by Newton's
method. Each Gauss–Newton step linearises about the current Δv with the state
transition matrix (∂x(tᵢ)/∂Δv = [Φ_rv; Φ_vv], `jax.jacfwd` of the propagation) and
solves the normal equations of the stacked, weighted residual; a fixed number of
iterations is taken (`TargetPoint.iterations`), so every Monte Carlo sample costs the
same under `vmap`. Howell & Pernicka solve the linear problem once; the iterations
remove the linearisation error (the step of the last one is reported as the residual).
A commanded burn below `dv_min_ms` is skipped.

**Error model** (`KeepingErrors`, all zero-mean Gaussian, independent between
manoeuvres and samples):

- injection: x(t₀) = x_ref(t₀) + (δr, δv), 1-σ per axis `injection_km`, `injection_kms`;
- navigation: the controller sees x + ν, 1-σ per axis `nav_km`, `nav_kms`, drawn afresh
  at every manoeuvre (white orbit-determination error);
- execution: Δv_exec = (1 + ε) |Δv| d, ε ~ N(0, `magnitude`²), d the commanded direction
  rotated by the angle |w| about the axis ⊥ to it, w ∈ ℝ² with 1-σ per axis `pointing_deg`.

The truth propagates arc by arc between manoeuvres, in the controller's field, or in a
different `truth_field` (model mismatch: an unmodelled or mis-modelled force, e.g. SRP,
that the controller does not predict; the reference stays that of the controller's field).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, PRNGKeyArray

from .._aot import aot
from .._errors import JaxffInputError, check_precision, check_state, check_x64
from .._propagate import Integrator
from .._solution import SolverResult
from .._status import Status

__all__ = ["KeepingErrors", "TargetPoint", "StationKeepingMC", "station_keeping_mc", "REFERENCE_INTEGRATOR"]

SECONDS_PER_DAY = 86400.0
DAYS_PER_YEAR = 365.25

#: Integrator of the reference between its patch points (adaptive Dopri8, rtol = atol = 1e-12
#: in the field's units): the reference is sampled once, outside the Monte Carlo loop.
REFERENCE_INTEGRATOR = Integrator(rtol=1e-12, atol=1e-12)


def _positive_or_zero(name, value):
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise JaxffInputError(f"{name} must be a finite number >= 0; got {value!r}")


class KeepingErrors(eqx.Module):
    """The Monte Carlo error model (1-σ values, zero-mean Gaussian, per axis).

    **Fields:**

    - `injection_km`, `injection_kms`: error of the initial state about the reference
      (km, km/s).
    - `nav_km`, `nav_kms`: navigation error of the state the controller sees at each
      manoeuvre (km, km/s; drawn anew each time).
    - `magnitude`: proportional magnitude error of each executed burn (fraction, 0.01 = 1 %).
    - `pointing_deg`: pointing error of each executed burn, per axis perpendicular to the
      commanded direction (degrees).

    The defaults (1 km, 1 mm/s navigation and injection; 1 %; 1°) are the assumptions of
    docs/station_keeping.md, of the order used in published L1/L2 analyses (see there).
    `KeepingErrors.none()` has all errors zero.
    """

    injection_km: float = 1.0
    injection_kms: float = 1e-6
    nav_km: float = 1.0
    nav_kms: float = 1e-6
    magnitude: float = 0.01
    pointing_deg: float = 1.0

    def __check_init__(self):
        for name in ("injection_km", "injection_kms", "nav_km", "nav_kms", "magnitude", "pointing_deg"):
            _positive_or_zero(f"KeepingErrors.{name}", getattr(self, name))

    @classmethod
    def none(cls) -> KeepingErrors:
        """No errors at all (a deterministic run)."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class TargetPoint(eqx.Module):
    """Settings of the target-point controller (module docstring).

    **Fields:**

    - `target_days`: offsets τᵢ of the target points after each manoeuvre, days, increasing
      (default one target 60 days ahead).
    - `position_weight` R (per km²), `velocity_weight` S (per (m/s)²), `dv_weight` Q (per
      (m/s)²) of the cost; Q = S = 0 with one target is exact position targeting.
    - `iterations`: Gauss–Newton iterations per manoeuvre (≥ 1; 1 is Howell & Pernicka's
      linear solution).
    - `dv_min_ms`: commanded burns below this (m/s) are not executed.
    """

    target_days: tuple[float, ...] = (60.0,)
    position_weight: float = 1.0
    velocity_weight: float = 0.0
    dv_weight: float = 0.0
    iterations: int = eqx.field(static=True, default=3)
    dv_min_ms: float = 0.0

    def __check_init__(self):
        t = tuple(self.target_days)
        if len(t) < 1 or not all(isinstance(x, (int, float)) and math.isfinite(x) and x > 0 for x in t):
            raise JaxffInputError(f"TargetPoint.target_days must be finite numbers > 0; got {self.target_days!r}")
        if any(b <= a for a, b in zip(t, t[1:])):
            raise JaxffInputError(f"TargetPoint.target_days must be increasing; got {self.target_days!r}")
        for name in ("position_weight", "velocity_weight", "dv_weight", "dv_min_ms"):
            _positive_or_zero(f"TargetPoint.{name}", getattr(self, name))
        if self.position_weight == 0 and self.velocity_weight == 0:
            raise JaxffInputError("TargetPoint needs position_weight > 0 or velocity_weight > 0")
        it = self.iterations
        if isinstance(it, bool) or not isinstance(it, (int, np.integer)) or it < 1:
            raise JaxffInputError(f"TargetPoint.iterations must be an integer >= 1; got {it!r}")


class StationKeepingMC(SolverResult):
    """Result of `station_keeping_mc`: one entry per Monte Carlo sample (the leading axis).

    **Fields:**

    - `burn_times`: `(k,)` manoeuvre times, days since the reference's first patch time.
    - `dv`: `(n_samples, k, 3)` executed burns, m/s, in the field's frame (zero where
      skipped or with keeping off).
    - `dv_commanded`: `(n_samples, k, 3)` the controller's burns, m/s, before the threshold
      (`dv_min_ms`) and the execution errors.
    - `dv_total`: `(n_samples,)` Σ |dv|, m/s.
    - `dv_per_year`: `(n_samples,)` `dv_total` over the simulated span (k × interval), m/s
      per Julian year.
    - `check_times`: `(m,)` days since the first patch at which the deviation is sampled
      (every segment end, the start included).
    - `deviation`: `(n_samples, m)` |r − r_ref| there, km.
    - `max_deviation`: `(n_samples,)` max of `deviation`, km.
    - `bound_km`: the deviation bound (km).
    - `initial_states`: `(n_samples, 6)` the injected states at t₀ (field units).
    - `states`: `(n_samples, k, 6)` the true states just before each manoeuvre (field units;
      `states[:, 0]` is `initial_states`).
    - `converged`: `status == Status.CONVERGED`.
    - `status`: per sample: `NONFINITE` if a state or burn went non-finite, else
      `DIVERGED` if the deviation ever exceeded `bound_km` (the sample did not stay
      with the reference), else `CONVERGED`.
    - `iterations`: Gauss–Newton iterations per manoeuvre (the same for all samples).
    - `residual`: per sample, the largest last Gauss–Newton step over its manoeuvres, m/s
      (how far the iteration was from converged).
    - `condition`: per sample, the largest 2-norm condition number of the weighted
      targeting Jacobian over its manoeuvres.
    """

    burn_times: Float[Array, " k"]
    dv: Float[Array, "n k 3"]
    dv_commanded: Float[Array, "n k 3"]
    dv_total: Float[Array, " n"]
    dv_per_year: Float[Array, " n"]
    check_times: Float[Array, " m"]
    deviation: Float[Array, "n m"]
    max_deviation: Float[Array, " n"]
    bound_km: Array
    initial_states: Float[Array, "n 6"]
    states: Float[Array, "n k 6"]
    converged: Bool[Array, " n"]
    status: Int[Array, " n"]
    iterations: Int[Array, " n"]
    residual: Float[Array, " n"]
    condition: Float[Array, " n"]

    def summary(self) -> dict[str, int | float]:
        """ΔV per year statistics (m/s/yr) over the converged samples: mean, median, 95th
        percentile (linear interpolation) and max; with `n_samples`, `n_converged`, the
        median and 95th percentile of `max_deviation` (km) and of the number of executed
        burns per sample. NaN statistics when no sample converged."""
        ok = np.asarray(self.converged)
        dvy = np.asarray(self.dv_per_year)[ok]
        dev = np.asarray(self.max_deviation)[ok]
        burns = (np.linalg.norm(np.asarray(self.dv), axis=-1) > 0).sum(axis=-1)[ok]

        def stat(fn, x):
            return float(fn(x)) if x.size else float("nan")

        return {
            "n_samples": int(ok.size),
            "n_converged": int(ok.sum()),
            "dv_per_year_mean": stat(np.mean, dvy),
            "dv_per_year_median": stat(np.median, dvy),
            "dv_per_year_p95": stat(lambda x: np.percentile(x, 95), dvy),
            "dv_per_year_max": stat(np.max, dvy),
            "max_deviation_median_km": stat(np.median, dev),
            "max_deviation_p95_km": stat(lambda x: np.percentile(x, 95), dev),
            "burns_median": stat(np.median, burns),
        }


def _segments(f, y, t0, t1, args, n, integrator):
    """x(t₁) from x(t₀) in `n` equal segments, each by `integrator.flow`, and the states at
    the n segment ends `(n, d)` (unused outputs are dropped by XLA)."""
    h = (t1 - t0) / n

    def body(y, i):
        y1 = integrator.flow(f, y, t0 + i * h, t0 + (i + 1) * h, args)
        return y1, y1

    return jax.lax.scan(body, y, jnp.arange(n))


def _twice(fn):
    """fn ↦ (x ↦ (fn(x), fn(x))) from one evaluation: `jax.jacfwd(..., has_aux=True)` then
    gives the Jacobian and the value from one forward-mode pass."""

    def both(x):
        r = fn(x)
        return r, r

    return both


def _rotate_pointing(dv, w):
    """dv turned by the angle |w| (rad) towards the perpendicular direction w₁e₁ + w₂e₂
    (e₁, e₂ ⊥ dv): the pointing error of an executed burn."""
    n = jnp.linalg.norm(dv)
    u = dv / jnp.where(n > 0, n, 1.0)
    # A perpendicular basis from the axis least aligned with u.
    # (A zero burn, skipped or with keeping off, has u = 0 and stays zero.)
    a = jnp.eye(3)[jnp.argmin(jnp.abs(u))]
    e1 = jnp.cross(u, a)
    ne1 = jnp.linalg.norm(e1)
    e1 = e1 / jnp.where(ne1 > 0, ne1, 1.0)
    e2 = jnp.cross(u, e1)
    theta = jnp.linalg.norm(w)
    perp = (w[0] * e1 + w[1] * e2) / jnp.where(theta > 0, theta, 1.0)
    return n * (jnp.cos(theta) * u + jnp.sin(theta) * perp)


@aot
@eqx.filter_jit
def _run(
    f,
    args,
    truth,
    keys,
    x_ref0,
    t0,
    h_seg,
    ref_checks,
    ref_targets,
    offsets,
    sig,
    wts,
    dv_min,
    scale_r,
    scale_v,
    *,
    n_burns,
    substeps,
    leg_segments,
    iterations,
    control,
    integrator,
):
    # sig = (inj_r, inj_v, nav_r, nav_v, magnitude, pointing_rad) in field units / fractions / rad;
    # wts = (√R, √S, √Q) already multiplied by the unit scales, so the residual is dimensionless.
    sqr, sqs, sqq = wts
    tf, targs = (f, args) if truth is None else truth
    interval = substeps * h_seg
    n_t = len(leg_segments)

    def predict(x, tb, dv):
        y = x.at[3:].add(dv)
        out, ta = [], tb
        for i in range(n_t):
            tnext = tb + offsets[i]
            y, _ = _segments(f, y, ta, tnext, args, leg_segments[i], integrator)
            out.append(y)
            ta = tnext
        return jnp.stack(out)

    def controller(x_nav, tb, targets):
        def residual(dv):
            ys = predict(x_nav, tb, dv)
            e = ys - targets
            return jnp.concatenate([(sqr * e[:, :3]).ravel(), (sqs * e[:, 3:]).ravel(), sqq * dv])

        def gn(carry, _):
            dv, _, _ = carry
            jac, r = jax.jacfwd(_twice(residual), has_aux=True)(dv)
            step = -jnp.linalg.lstsq(jac, r)[0]
            return (dv + step, jnp.linalg.norm(step), jnp.linalg.cond(jac)), None

        init = (jnp.zeros(3), jnp.asarray(jnp.inf), jnp.asarray(jnp.nan))
        (dv, last, cond), _ = jax.lax.scan(gn, init, None, length=iterations)
        return dv, last, cond

    def sample(key):
        k_inj, k_run = jax.random.split(key)
        z = jax.random.normal(k_inj, (6,))
        x = x_ref0 + jnp.concatenate([sig[0] * z[:3], sig[1] * z[3:]])
        burn_keys = jax.random.split(k_run, n_burns)

        def burn(x, inp):
            j, bkey, targets, checks = inp
            tb = t0 + j * interval
            kn, km, kp = jax.random.split(bkey, 3)
            zn = jax.random.normal(kn, (6,))
            x_nav = x + jnp.concatenate([sig[2] * zn[:3], sig[3] * zn[3:]])
            if control:
                dv_c, last, cond = controller(x_nav, tb, targets)
            else:
                dv_c, last, cond = jnp.zeros(3), jnp.asarray(0.0), jnp.asarray(jnp.nan)
            eps = sig[4] * jax.random.normal(km, ())
            w = sig[5] * jax.random.normal(kp, (2,))
            dv_x = (1.0 + eps) * _rotate_pointing(jnp.where(jnp.linalg.norm(dv_c) * scale_v < dv_min, 0.0, dv_c), w)
            x_next, ys = _segments(tf, x.at[3:].add(dv_x), tb, tb + interval, targs, substeps, integrator)
            dev = jnp.linalg.norm(ys[:, :3] - checks[:, :3], axis=1) * scale_r
            return x_next, (x, dv_c, dv_x, dev, last, cond)

        inputs = (jnp.arange(n_burns), burn_keys, ref_targets, ref_checks[1:].reshape(n_burns, substeps, 6))
        _, (xs, dv_c, dv_x, dev, last, cond) = jax.lax.scan(burn, x, inputs)
        dev0 = jnp.linalg.norm(x[:3] - x_ref0[:3]) * scale_r
        return xs, dv_c, dv_x, jnp.concatenate([dev0[None], dev.ravel()]), jnp.max(last), jnp.max(cond)

    return jax.vmap(sample)(keys)


def _reference_at(f, args, ref_times, ref_states, ts, integrator):
    """The reference at times `ts`: propagated from the last patch at or before each."""
    i = np.clip(np.searchsorted(ref_times, ts, side="right") - 1, 0, len(ref_times) - 1)
    return _flows(f, args, jnp.asarray(ref_states[i]), jnp.asarray(ref_times[i]), jnp.asarray(ts), integrator)


@aot
@eqx.filter_jit
def _flows(f, args, ys, tas, tbs, integrator):
    return jax.vmap(lambda y, a, b: integrator.flow(f, y, a, b, args))(ys, tas, tbs)


def station_keeping_mc(
    vector_field: Callable,
    args: Any,
    ref_times: Float[ArrayLike, " N"],
    ref_states: Float[ArrayLike, "N 6"],
    *,
    key: PRNGKeyArray,
    n_samples: int = 100,
    length_km: float = 1.0,
    time_s: float = 1.0,
    interval_days: float = 30.0,
    duration_days: float | None = None,
    strategy: TargetPoint = TargetPoint(),
    errors: KeepingErrors = KeepingErrors(),
    bound_km: float = 10_000.0,
    control: bool = True,
    substeps: int = 8,
    integrator: Integrator = Integrator(steps=2),
    reference_integrator: Integrator = REFERENCE_INTEGRATOR,
    truth_field: Callable | None = None,
    truth_args: Any = None,
) -> StationKeepingMC:
    """Monte Carlo station keeping of a reference trajectory (module docstring).

    Each of `n_samples` spacecraft starts at the reference's first patch with an injection
    error, then at every manoeuvre time t₀ + j·interval (j = 0 … k−1, the first at t₀)
    gets a navigated state, a target-point burn and an execution error, and propagates to
    the next manoeuvre in `vector_field`. `vmap` over samples, `lax.scan` over manoeuvres.

    **Arguments:**

    - `vector_field`, `args`: the dynamics f(t, y, args), y = (r, v) (6,), in units of
      `length_km` km and `time_s` s (1, 1 for a field in km, s), t in the same time unit
      as `ref_times`.
    - `ref_times`: `(N,)` increasing patch times of the reference (field time units).
    - `ref_states`: `(N, 6)` the reference states there (field units); between patches the
      reference is the propagation of the last patch at or before t
      (`reference_integrator`). A converged multiple-shooting solution or a periodic orbit
      sampled over several revolutions.
    - `key`: a `jax.random` key; the run is deterministic for a given key.
    - `n_samples`: Monte Carlo samples.
    - `length_km`, `time_s`: the field's length and time units in km and s.
    - `interval_days`: time between manoeuvres, days.
    - `duration_days`: simulated span, days (default: as long as the last target point of
      the last manoeuvre stays within the reference); k = floor(duration / interval)
      manoeuvres.
    - `strategy`: the `TargetPoint` controller settings.
    - `errors`: the `KeepingErrors` (1-σ values).
    - `bound_km`: a sample whose deviation from the reference ever exceeds this (km), or
      goes non-finite, is not converged.
    - `control`: False executes no burns (the uncontrolled drift, same random draws).
    - `substeps`: each arc between manoeuvres is propagated in this many equal segments;
      the deviation is checked at every segment end. Target legs use segments of the same
      length (rounded up to whole segments per leg).
    - `integrator`: the `Integrator` of each segment (truth and prediction). Default: 2
      fixed Dopri8 steps per segment (for the defaults, 30/8 = 3.75-day segments, 1.9-day
      steps); an adaptive one (`Integrator(rtol=..., atol=...)`) also works, slower.
    - `reference_integrator`: the `Integrator` sampling the reference between patches.
    - `truth_field`, `truth_args`: the field the truth propagates in, same state, units and
      time as `vector_field` (default: `vector_field`, `args`). The controller still predicts
      with `vector_field`; the reference is still that of `vector_field`.

    **Returns:** a `StationKeepingMC`.
    """
    check_x64()
    if not callable(vector_field):
        raise JaxffInputError(f"vector_field must be callable f(t, y, args); got {vector_field!r}")
    check_precision(args, "args")
    if truth_field is not None and not callable(truth_field):
        raise JaxffInputError(f"truth_field must be None or callable f(t, y, args); got {truth_field!r}")
    if truth_field is None and truth_args is not None:
        raise JaxffInputError("truth_args given without truth_field")
    check_precision(truth_args, "truth_args")
    check_state(ref_times, None, "ref_times")
    check_state(ref_states, None, "ref_states")
    ref_times = np.asarray(ref_times, dtype=float)
    ref_states = np.asarray(ref_states, dtype=float)
    if ref_times.ndim != 1 or ref_times.size < 2:
        raise JaxffInputError(f"ref_times must have shape (N,), N >= 2; got shape {ref_times.shape}")
    if ref_states.shape != (ref_times.size, 6):
        raise JaxffInputError(f"ref_states must have shape ({ref_times.size}, 6); got {ref_states.shape}")
    if not np.all(np.diff(ref_times) > 0):
        raise JaxffInputError("ref_times must be strictly increasing")
    for name, v in (("length_km", length_km), ("time_s", time_s), ("interval_days", interval_days)):
        if isinstance(v, bool) or not (math.isfinite(float(v)) and float(v) > 0):
            raise JaxffInputError(f"{name} must be a finite number > 0; got {v!r}")
    if not (math.isfinite(float(bound_km)) and float(bound_km) > 0):
        raise JaxffInputError(f"bound_km must be a finite number > 0; got {bound_km!r}")
    for name, v in (("n_samples", n_samples), ("substeps", substeps)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise JaxffInputError(f"{name} must be an integer >= 1; got {v!r}")
    if not isinstance(strategy, TargetPoint):
        raise JaxffInputError(f"strategy must be a TargetPoint; got {strategy!r}")
    if not isinstance(errors, KeepingErrors):
        raise JaxffInputError(f"errors must be KeepingErrors; got {errors!r}")
    for name, integ in (("integrator", integrator), ("reference_integrator", reference_integrator)):
        if not isinstance(integ, Integrator):
            raise JaxffInputError(f"{name} must be an Integrator; got {integ!r}")
    try:
        key_data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    except AttributeError:
        raise JaxffInputError(f"key must be a jax.random key; got {key!r}") from None
    if jnp.shape(key_data) != (2,):
        raise JaxffInputError(f"key must be a single jax.random key (PRNGKey(n) or key(n)); got shape {jnp.shape(key)}")

    day = SECONDS_PER_DAY / float(time_s)  # field time units per day
    span_days = (ref_times[-1] - ref_times[0]) / day
    last_target = float(strategy.target_days[-1]) if control else 0.0
    available = span_days - last_target
    duration = float(available if duration_days is None else duration_days)
    if not (math.isfinite(duration) and duration > 0):
        raise JaxffInputError(f"duration_days must be a finite number > 0; got {duration_days!r}")
    n_burns = int(math.floor(duration / float(interval_days) + 1e-9))
    if n_burns < 1:
        raise JaxffInputError(
            f"duration_days = {duration:g} holds no manoeuvre interval of {interval_days} days "
            f"(the reference spans {span_days:.1f} days, the last target is {last_target:g} days ahead)"
        )
    if n_burns * float(interval_days) + last_target > span_days * (1 + 1e-12):
        raise JaxffInputError(
            f"{n_burns} manoeuvres every {interval_days} days with targets up to {last_target:g} days "
            f"ahead need {n_burns * interval_days + last_target:.1f} days of reference; it spans {span_days:.1f}"
        )

    t0 = float(ref_times[0])
    interval = float(interval_days) * day
    h_seg = interval / substeps
    check_times = t0 + h_seg * np.arange(n_burns * substeps + 1)
    burn_times = t0 + interval * np.arange(n_burns)
    offsets = np.asarray(strategy.target_days, dtype=float) * day
    target_times = burn_times[:, None] + offsets[None, :]
    legs = np.diff(np.concatenate([[0.0], offsets]))
    leg_segments = tuple(int(max(1, math.ceil(leg / h_seg - 1e-9))) for leg in legs)

    ref_checks = _reference_at(vector_field, args, ref_times, ref_states, check_times, reference_integrator)
    ref_targets = _reference_at(
        vector_field, args, ref_times, ref_states, target_times.ravel(), reference_integrator
    ).reshape(n_burns, len(offsets), 6)

    vunit_kms = float(length_km) / float(time_s)
    ms = vunit_kms * 1e3  # m/s per field velocity unit
    sig = jnp.asarray(
        [
            errors.injection_km / length_km,
            errors.injection_kms / vunit_kms,
            errors.nav_km / length_km,
            errors.nav_kms / vunit_kms,
            errors.magnitude,
            math.radians(errors.pointing_deg),
        ]
    )
    wts = (
        math.sqrt(strategy.position_weight) * float(length_km),
        math.sqrt(strategy.velocity_weight) * ms,
        math.sqrt(strategy.dv_weight) * ms,
    )
    keys = jax.random.split(key, n_samples)
    xs, dv_c, dv_x, dev, last, cond = _run(
        vector_field,
        args,
        None if truth_field is None else (truth_field, truth_args),
        keys,
        jnp.asarray(ref_checks[0]),
        jnp.asarray(t0),
        jnp.asarray(h_seg),
        ref_checks,
        ref_targets,
        jnp.asarray(offsets),
        sig,
        tuple(jnp.asarray(w) for w in wts),
        jnp.asarray(float(strategy.dv_min_ms)),
        jnp.asarray(float(length_km)),
        jnp.asarray(ms),
        n_burns=n_burns,
        substeps=int(substeps),
        leg_segments=leg_segments,
        iterations=int(strategy.iterations),
        control=bool(control),
        integrator=integrator,
    )
    dv_ms, dvc_ms = dv_x * ms, dv_c * ms
    dv_total = jnp.sum(jnp.linalg.norm(dv_ms, axis=-1), axis=-1)
    years = n_burns * float(interval_days) / DAYS_PER_YEAR
    max_dev = jnp.max(dev, axis=-1)
    finite = jnp.all(jnp.isfinite(dev), axis=-1) & jnp.all(jnp.isfinite(dv_ms), axis=(-2, -1))
    status = jnp.where(
        ~finite, int(Status.NONFINITE), jnp.where(max_dev > bound_km, int(Status.DIVERGED), int(Status.CONVERGED))
    ).astype(jnp.int32)
    return StationKeepingMC(
        burn_times=jnp.asarray((burn_times - t0) / day),
        dv=dv_ms,
        dv_commanded=dvc_ms,
        dv_total=dv_total,
        dv_per_year=dv_total / years,
        check_times=jnp.asarray((check_times - t0) / day),
        deviation=dev,
        max_deviation=jnp.where(finite, max_dev, jnp.inf),
        bound_km=jnp.asarray(float(bound_km)),
        initial_states=xs[:, 0],
        states=xs,
        converged=status == int(Status.CONVERGED),
        status=status,
        iterations=jnp.full((n_samples,), int(strategy.iterations) if control else 0),
        residual=last * ms,
        condition=cond,
    )
