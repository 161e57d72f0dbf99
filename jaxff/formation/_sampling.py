"""Adaptive Dopri8 trajectories sampled at many times, for the scans' ρ(t) (issue 19).

`diffrax.diffeqsolve(..., saveat=SaveAt(ts))` stops its step loop for every saved time and
interpolates there: a deputy of a Sun–Earth halo takes 36 adaptive Dopri8 steps per period
at rtol = atol = 1e-13 and is saved 4 000 times, so the saving costs ~13× the integration
(measured: 0.108 s against 0.008 s for 64 deputies on this 2-core CPU). Here the step loop is
jaxff's own adaptive Dopri8 (`jaxff._propagate._dopri8_adaptive_counted`: diffrax's
`PIDController` rules, the same step sequence and end state as `Integrator.flow`) and
every accepted step that contains a sample stores its dense-output polynomial
(Dormand & Prince's 8th-order interpolant, diffrax's `Dopri8` one: y(t + θh) = y +
θ·p(θ), p of degree 5 from the 14 stages); a second, vectorised pass evaluates each
sample's polynomial. The step loop does no per-sample work, so sampling costs about one
integration plus one polynomial per sample.

Forward in time only (ts increasing from t₀ to t₁), Dopri8 only. A failed solve (the
step limit reached, a non-finite step) gives +inf at every sample, and the end state inf,
as `Integrator.flow` does.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from .._propagate import _DOPRI8_B_ERROR, _dopri8_step_rolled

#: Dense-output coefficients (6, 14): p(θ) = Σ_d θ^(5−d) Σ_s C[d, s] h k_s.
_DENSE = np.asarray(diffrax.Dopri8.interpolation_cls.eval_coeffs, dtype=float).T


#: Stored steps per batch (rows of the dense-output buffer): a batch whose integration needs
#: more sample-holding steps than this falls back to diffrax's `SaveAt(ts)` (a Sun–Earth
#: halo period takes 36 steps).
_MAX_ROWS = 1024


def dopri8_sampled(vector_field, y0s, ts, args, rtol, atol, max_steps, keep: int | None = None):
    """Adaptive Dopri8 of a batch of states from ts[0] to ts[-1], sampled at every `ts`.

    **Arguments:** `vector_field` f(t, y, args); `y0s` `(B, d)` states at ts[0] (one lane
    each, integrated side by side with their own step sizes); `ts` `(n,)` increasing;
    tolerances and the step limit as `Integrator` (diffrax's PIDController rules, Hairer's
    initial step); `args` shared by the lanes; `keep`: sample only the first `keep`
    components (the positions: 3), default all.

    **Returns:** `(samples (B, n, keep), y1 (B, d), accepted steps (B,))`. y1 is the end
    state of the step loop (the computation of `Integrator.flow`), not an interpolated
    sample. A lane that fails is inf in both.

    The loop is batched by hand rather than by `vmap`: the lanes share one row counter,
    so each iteration writes one row of the step buffer in place (under `vmap` every lane
    would scatter into its own buffer, which XLA copies each iteration: 12× slower).
    """
    sg = jax.lax.stop_gradient
    ts = jnp.asarray(ts, dtype=float)
    y0s = jnp.asarray(y0s, dtype=float)
    b, d = y0s.shape
    n = ts.shape[0]
    k = d if keep is None else int(keep)
    rows_max = min(n, _MAX_ROWS)
    t0, t1 = ts[0], ts[-1]
    field = jax.vmap(vector_field, in_axes=(0, 0, None))
    step = jax.vmap(_dopri8_step_rolled, in_axes=(None, 0, 0, 0, None, 0))
    t0s = jnp.full((b,), t0)
    f0 = field(t0s, y0s, args)
    rms = lambda x: jnp.sqrt(jnp.mean(x * x, axis=-1))  # noqa: E731
    # Initial step size: Hairer's algorithm, as `_dopri8_adaptive_counted`.
    ys0, fs0 = sg(y0s), sg(f0)
    scale = atol + jnp.abs(ys0) * rtol
    d0, d1 = rms(ys0 / scale), rms(fs0 / scale)
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))
    f1 = sg(field(t0s + h0, ys0 + h0[:, None] * fs0, args))
    d2 = rms((f1 - fs0) / scale) / h0
    dmax = jnp.maximum(d1, d2)
    h = jnp.minimum(100.0 * h0, jnp.where(dmax <= 1e-15, jnp.maximum(1e-6, 1e-3 * h0), (0.01 / dmax) ** (1 / 9)))
    dense = jnp.asarray(_DENSE)
    b_err = jnp.asarray(_DOPRI8_B_ERROR)
    sample = jnp.arange(n)

    def active(c):
        return ~c[5] & (c[4] < max_steps)

    def cond(c):
        return jnp.any(active(c)) & (c[8] < rows_max)

    def body(c):
        t, y, f, h, i, done, n_acc, j, r, owner, starts, sizes, rows = c
        run = active(c)
        last = h >= jnp.abs(t1 - t)
        dt = jnp.where(last, t1 - t, h)
        ks, y1 = step(vector_field, t, y, dt, args, f)  # ks (B, 14, d)
        err = dt[:, None] * jnp.einsum("s,bsd->bd", b_err, ks)
        finite = jnp.all(jnp.isfinite(y1), axis=-1) & jnp.all(jnp.isfinite(err), axis=-1)
        weights = atol + jnp.maximum(jnp.abs(y), jnp.abs(jnp.where(finite[:, None], y1, y))) * rtol
        e = jnp.where(finite, rms(jnp.where(finite[:, None], err, 0.0) / weights), jnp.inf)
        accept = (e < 1) & run
        factor = jnp.clip(
            0.9 * jnp.where(e > 0, 1.0 / e, jnp.inf) ** (1 / 9),
            jnp.where(accept, 1.0, 0.2),
            jnp.where(accept, 10.0, 0.9),
        )
        t_new = jnp.where(last, t1, t + dt)
        # The step [t, t_new] holds the samples j … (first index past t_new) − 1 (the last
        # step every remaining one).
        j_new = jnp.where(last, n, jnp.searchsorted(ts, t_new, side="right"))
        store = accept & (j_new > j)
        mine = store[:, None] & (sample[None] >= j[:, None]) & (sample[None] < j_new[:, None])
        row = jnp.concatenate([y[:, None, :k], dt[:, None, None] * jnp.einsum("ps,bsk->bpk", dense, ks[..., :k])], 1)
        a = accept[:, None]
        return (
            jnp.where(accept, t_new, t),
            jnp.where(a, y1, y),
            jnp.where(a, ks[:, -1], f),
            jnp.where(run, jnp.abs(dt) * factor, h),
            i + 1,
            done | (accept & last),
            n_acc + accept,
            jnp.where(accept, j_new, j),
            r + jnp.any(store),
            jnp.where(mine, r, owner),
            jax.lax.dynamic_update_index_in_dim(starts, t, r, 0),
            jax.lax.dynamic_update_index_in_dim(sizes, dt, r, 0),
            jax.lax.dynamic_update_index_in_dim(rows, row, r, 0),
        )

    zero = jnp.asarray(0)
    zeros_b = jnp.zeros((b,), dtype=int)
    init = (
        t0s,
        y0s,
        f0,
        h,
        zero,
        jnp.full((b,), t1 == t0),
        zeros_b,
        zeros_b,
        zero,
        jnp.zeros((b, n), dtype=int),
        jnp.zeros((rows_max, b)),
        jnp.ones((rows_max, b)),
        jnp.zeros((rows_max, b, 7, k)),
    )
    c = jax.lax.while_loop(cond, body, init)
    _, y, _, _, _, done, n_acc, _, _, owner, starts, sizes, rows = c
    ok = done & jnp.all(jnp.isfinite(y), axis=-1)
    # Each sample's step polynomial at θ = (τ − t_step) / h_step, by Horner's rule.
    lane = jnp.arange(b)[:, None]
    theta = ((ts[None] - starts[owner, lane]) / sizes[owner, lane])[..., None]
    rs = rows[owner, lane]  # (B, n, 7, k)
    p = rs[..., 1, :]
    for q in range(2, 7):
        p = p * theta + rs[..., q, :]
    samples = jnp.where(ok[:, None, None], rs[..., 0, :] + theta * p, jnp.inf)
    y = jnp.where(ok[:, None], y, jnp.inf)
    n_acc = jnp.where(done, n_acc, max_steps)
    overflow = jnp.any(active(c))
    return samples, y, n_acc, overflow
