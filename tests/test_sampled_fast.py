"""`manifold` through jaxff's own sampled Dopri8 (`jaxff._sampling.sampled_states`, issue 19
item 4) against the diffrax `SaveAt(ts)` path it replaced, and an rtol 1e-15 solve.

The two paths take slightly different step sequences (jaxff's loop is `Integrator.flow`'s;
diffrax's initial step and end-clipping differ in the last bits), so they agree to integration
error, not to rounding: each is compared with the 1e-15 reference and the sampler's error must
stay within a small factor of diffrax's own. (`propagate` stays on diffrax: see docs/sampling.md.)
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HALO_L1_TABLE_3_3, HALO_PERIOD_APPROX, MU

import jaxff
from jaxff import _propagate as P
from jaxff.periodic import _manifold as M

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

X0 = jnp.array(HALO_L1_TABLE_3_3)
N = 101  # every test samples N times: one compiled program per direction


def _diffrax(state0, t0, t1, ts, rtol=1e-12, max_steps=None, throw=True):
    """The previous default: diffrax's SaveAt(ts) solve (`propagate` before issue 19 item 4)."""
    return P._run(
        jaxff.cr3bp_rhs,
        state0,
        t0,
        t1,
        MU,
        ts,
        method="dopri8",
        rtol=rtol,
        atol=rtol,
        dt=None,
        max_steps=max_steps,
        dense=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint(),
        throw=throw,
    )


def _err(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def _fast(state0, t0, t1, ts):
    """One lane through `sampled_states` at rtol = atol = 1e-12, t0 and t1 as extra samples
    (the loop runs from the first sample to the last): (samples at ts, attempted steps)."""
    from jaxff import _sampling as S

    grid = jnp.concatenate([jnp.array([t0]), ts, jnp.array([t1])])
    samples, _, _, n_att, ok, overflow = S.sampled_states(
        jaxff.cr3bp_rhs, state0[None], grid, MU, rtol=1e-12, atol=1e-12, max_steps=100_000, backward=t1 < t0
    )
    assert bool(ok[0]) and not bool(overflow)
    return samples[0, 1:-1], int(n_att[0])


@pytest.mark.parametrize("backward", [False, True])
def test_sampler_matches_diffrax_and_reference(backward):
    # One Sun–Earth halo period, forward and backward, samples strictly inside [t0, t1] too.
    t1 = -HALO_PERIOD_APPROX if backward else HALO_PERIOD_APPROX
    ts = jnp.linspace(0.0, t1, N)
    fast, n_att = _fast(X0, 0.0, t1, ts)
    slow = _diffrax(X0, 0.0, t1, ts)
    ref = _diffrax(X0, 0.0, t1, ts, rtol=1e-15)
    e_fast, e_slow = _err(fast, ref.ys), _err(slow.ys, ref.ys)
    # Measured (both directions; the backward arc is the forward one's mirror image): fast
    # 3.17e-11, diffrax 3.44e-11 from the reference, the paths 3.31e-11 apart (31 against 32
    # steps). Bounds: within 2× diffrax's own error plus 1e-12 (rtol) of slack; the gap ≤ 1e-10
    # (3× measured: integration error at rtol 1e-12 over a period, not rounding).
    assert e_fast <= 2 * e_slow + 1e-12, (e_fast, e_slow)
    assert _err(fast, slow.ys) <= 1e-10
    # Attempted steps: diffrax's `num_steps` meaning; the sequences differ by a few steps.
    assert abs(n_att - int(slow.stats["num_steps"])) <= 0.1 * int(slow.stats["num_steps"]) + 2
    # Interior samples (neither t0 nor t1 in ts): the same polynomial evaluation.
    inner = ts[10:60]
    part, _ = _fast(X0, 0.0, t1, jnp.concatenate([inner, inner[-1:].repeat(51)]))
    assert _err(part[:50], fast[10:60]) <= 1e-12
    # Jacobi constant along the samples: as conserved as on the diffrax path (measured 5.0e-13
    # against 4.8e-13).
    c_fast = np.asarray(jaxff.jacobi_constant(fast, MU))
    c_slow = np.asarray(jaxff.jacobi_constant(slow.ys, MU))
    assert np.max(np.abs(c_fast - c_fast[0])) <= max(2 * np.max(np.abs(c_slow - c_slow[0])), 1e-12)


def test_manifold_fast_tube_matches_diffrax_tube():
    # A small stable tube of the Table 3.3 halo (4 seeds, 2 branches, 1.5 time units backwards).
    orbit = jaxff.correct_halo(MU, X0, HALO_PERIOD_APPROX / 2, fix="z")
    integ = jaxff.Integrator(rtol=1e-11, atol=1e-11)
    m = jaxff.manifold(orbit, kind="stable", n_points=4, t_final=1.5, n_samples=N, integrator=integ)
    assert np.all(np.isfinite(np.asarray(m.ys)))
    slow = M._tube_diffrax(orbit.mu, m.seeds, t_final=-1.5, n_samples=N, integrator=integ)
    ref = M._tube_diffrax(
        orbit.mu, m.seeds, t_final=-1.5, n_samples=N, integrator=jaxff.Integrator(rtol=1e-15, atol=1e-15)
    )
    e_fast, e_slow = _err(m.ys, ref), _err(slow, ref)
    # Measured: fast 1.98e-10, diffrax 1.99e-10 from the reference, 2.6e-10 apart. Bound: within
    # 2× diffrax's own error plus 1e-11 (rtol) of slack.
    assert e_fast <= 2 * e_slow + 1e-11, (e_fast, e_slow)
    np.testing.assert_allclose(np.asarray(m.ts[0]), np.linspace(0.0, -1.5, N), atol=1e-15)


def test_formation_wrapper_keeps_its_rows_setting(monkeypatch):
    # The scans' `dopri8_sampled` moved to jaxff._sampling; formation._sampling's `_MAX_ROWS`
    # still sizes it (tests shrink it to force the diffrax fallback).
    from jaxff.formation import _sampling as FS

    ts = jnp.linspace(0.0, HALO_PERIOD_APPROX, N)
    monkeypatch.setattr(FS, "_MAX_ROWS", 4)
    *_, overflow = FS.dopri8_sampled(jaxff.cr3bp_rhs, X0[None], ts, MU, 1e-12, 1e-12, 200_000, keep=3)
    assert bool(overflow)


def test_default_stages_are_rolled_and_match_the_unrolled_version():
    # The unrolled stages (merge 580c6ed, reverted) crashed XLA while compiling in 2 of 3 full
    # suite runs; the default traces the field once per step (a fori_loop over the 13 stages):
    # f0 and f1 of the initial step, one stage body. The unrolled version traces it 2 + 13 times,
    # so this fails if the default goes back to it.
    from jaxff import _sampling as S

    calls = []

    def field(t, y, args):
        calls.append(1)
        return jaxff.cr3bp_rhs(t, y, args)

    ts = jnp.linspace(0.0, HALO_PERIOD_APPROX, N)
    kw = dict(rtol=1e-12, atol=1e-12, max_steps=100_000, backward=False)

    def traces(y0s, rows=None, **unroll):
        calls.clear()
        jax.make_jaxpr(lambda y: S.sampled_states(field, y, ts, MU, **kw, max_rows=rows, **unroll)[0])(y0s)
        return len(calls)

    two = jnp.stack([X0, X0])
    # Measured: 4 rolled (one lane and the batched manifold loop), 16 unrolled.
    assert traces(X0[None]) <= 4 and traces(two, N) <= 4, (traces(X0[None]), traces(two, N))
    assert traces(X0[None], unroll=True) >= 15  # the control: the check sees the unrolled stages
    # Rolled against unrolled: the same step rules in another summation order (zero tableau
    # entries included), so the same steps (measured: 27 accepted, 31 attempted, equal) and
    # samples equal to rounding amplified over one period: measured 9.8e-14 (one lane; 4.0e-13
    # for two lanes of the batched loop); bound 1e-11, 100× measured and 3× below either's
    # distance from the rtol 1e-15 reference (3.2e-11). One lane only: each unrolled compile
    # costs seconds.
    a = S.sampled_states(jaxff.cr3bp_rhs, X0[None], ts, MU, **kw)
    b = S.sampled_states(jaxff.cr3bp_rhs, X0[None], ts, MU, **kw, unroll=True)
    assert bool(a[4][0]) and bool(b[4][0])
    assert _err(a[0], b[0]) <= 1e-11, _err(a[0], b[0])
    assert abs(int(a[2][0]) - int(b[2][0])) <= 1  # accepted steps
