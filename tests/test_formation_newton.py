"""The Newton scan's refinement (issue 19): the hand-batched sampled Dopri8
(`jaxff.formation._sampling.dopri8_sampled`), the fused seed pass and the compacted Newton
rounds of `_refine_chunk`, against the previous refinement (`_refine_chunk_vmapped`: every lane
in one vmapped Newton, ρ(t) by diffrax's SaveAt(ts)), computed here.

The chief is the Table 4.1 L1 halo (tests/test_formation_ch4.py); the grid is 30° in α and β
(49 deputies), 500 ρ(t) samples per period."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU, refine_chunk_args

import jaxff
from jaxff._cr3bp import cr3bp_rhs
from jaxff._propagate import _sampled
from jaxff.formation import _sampling, _scan
from jaxff.formation._metrics import _samples

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

KM = jaxff.SUN_EARTH_THESIS.length_km
GRID = np.radians(np.arange(0.0, 181.0, 30.0))
N = 500
#: Rows of the 30° grid without the β = 90° mirror tie (α ↔ 180° − α give equal σ_req there).
UNTIED = [0, 1, 2, 4, 5, 6]


@pytest.fixture(scope="module")
def chief():
    s = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, jnp.array(s), 1.53, fix="z"))


def _scan_with(chief, rho_km, refine=None, **kw):
    # formation_scan(method="newton"), its Newton chunks by `refine` (default: the current one).
    saved = _scan._refine_chunk
    if refine is not None:
        _scan._refine_chunk = refine
    try:
        return jaxff.formation_scan(chief, rho_km / KM, GRID, GRID, n_samples=N, method="newton", **kw)
    finally:
        _scan._refine_chunk = saved


@pytest.fixture(scope="module")
def scans(chief):
    cache = {}

    def get(rho_km, previous):
        key = (rho_km, previous)
        if key not in cache:
            cache[key] = _scan_with(chief, rho_km, _scan._refine_chunk_vmapped if previous else None)
        return cache[key]

    return get


def test_sampler_against_diffrax_and_the_flow(chief):
    # Three deputies 1 000 km off the chief. The step loop has Integrator.flow's rules, but an
    # error estimate summed in another order changes a step size in its last bits, and so the
    # end state by up to the integration's own error: measured 0 (64 deputies) to 3.3e-13 (these
    # three) from the flow; 1e-12 allowed. The samples come from the steps' 8th-order dense output, as diffrax's
    # SaveAt(ts) (same interpolant, its own step loop): both are within 3e-12 of a solve at
    # rtol = atol = 1e-15 (measured 2.27e-12 and 2.39e-12: the global error of rtol 1e-13),
    # and within 5e-12 of each other (measured 3.9e-12).
    ts = _samples(chief, N)
    off = np.asarray(jaxff.formation_offset(1000.0 / KM, np.radians([0.0, 30.0, 60.0]), np.radians([0.0, 45.0, 90.0])))
    y0 = jnp.concatenate([chief.state0[None, :3] + off, jnp.broadcast_to(chief.state0[3:], (3, 3))], axis=-1)
    r, y1, steps, overflow = jax.jit(
        lambda y: _sampling.dopri8_sampled(cr3bp_rhs, y, ts, MU, 1e-13, 1e-13, 200_000, keep=3)
    )(y0)
    assert not bool(overflow) and r.shape == (3, N, 3)
    flow = jax.vmap(lambda y: jaxff.Integrator().flow(cr3bp_rhs, y, ts[0], ts[-1], MU))(y0)
    np.testing.assert_allclose(y1, flow, rtol=0, atol=1e-12)
    assert np.all(np.asarray(steps) > 20)
    sol = jax.vmap(lambda y: _sampled(cr3bp_rhs, y, ts[0], ts[-1], MU, ts, rtol=1e-13, atol=1e-13).ys)(y0)
    ref = jax.vmap(lambda y: _sampled(cr3bp_rhs, y, ts[0], ts[-1], MU, ts, rtol=1e-15, atol=1e-15).ys)(y0)
    assert float(jnp.max(jnp.abs(r - ref[..., :3]))) < 3e-12
    assert float(jnp.max(jnp.abs(sol[..., :3] - ref[..., :3]))) < 3e-12
    assert float(jnp.max(jnp.abs(r - sol[..., :3]))) < 5e-12
    # A failed solve (step limit) is inf at every sample and at the end, never an exception.
    r5, y5, n5, _ = _sampling.dopri8_sampled(cr3bp_rhs, y0, ts, MU, 1e-13, 1e-13, 5, keep=3)
    assert np.all(np.isinf(np.asarray(r5))) and np.all(np.isinf(np.asarray(y5))) and np.all(np.asarray(n5) == 5)


@pytest.mark.parametrize("rho_km", [1.0, 1000.0])
def test_newton_scan_equals_the_previous_refinement(scans, rho_km):
    # The acceptance of issue 19: the same per-β optima and σ_req within 1e-4 relative of the
    # previous Newton scan. Measured max relative σ_req differences: 2.7e-5 at 1 km (the ρ(t)
    # sampling's noise at 1 km: two rtol = 1e-13 integrators differ by ~2e-12 in position, 3e-4
    # ρ), 1.5e-8 at 1 000 km.
    new, old = scans(rho_km, False), scans(rho_km, True)
    assert new.n_failed == 0 and old.n_failed == 0
    np.testing.assert_array_equal(np.asarray(new.status), np.asarray(old.status))
    np.testing.assert_allclose(np.asarray(new.sigma_req), np.asarray(old.sigma_req), rtol=1e-4)
    np.testing.assert_array_equal(np.asarray(new.best_alpha())[UNTIED], np.asarray(old.best_alpha())[UNTIED])
    # The OPTICs velocities: two points of residual ≤ tol = 1e-13 near one root, by Newton or by
    # chord steps (measured 2.2e-14 at 1 km, 4.4e-13 at 1 000 km).
    np.testing.assert_allclose(np.asarray(new.state0), np.asarray(old.state0), rtol=0, atol=1e-12)
    assert np.all(np.asarray(new.residual) <= 1e-13)


def test_seeds_at_the_tolerance_take_no_newton_step(chief, scans):
    # At 1 km most linear seeds (plus δv₂) already meet tol = 1e-13: the fused pass keeps them
    # as they are (state0 equal to the seed exactly), the others are Newton-refined.
    rho = 1.0 / KM
    bb, aa = np.meshgrid(GRID, GRID, indexing="ij")
    off = np.asarray(jaxff.formation_offset(rho, aa, bb)).reshape(-1, 3)
    _, _, seeds, _ = _scan._linear_pass(chief, off, _samples(chief, N), rho, 1e-13, None, off.shape[0])
    v = np.asarray(scans(1.0, False).state0).reshape(-1, 6)[:, 3:]
    at_seed = np.all(v == seeds, axis=-1)
    assert 0.5 * at_seed.size < at_seed.sum() < at_seed.size


def _chunk_args(chief, rho_km, n=N):
    return refine_chunk_args(chief, rho_km, GRID, n)


def test_chord_steps_reach_newtons_root(chief):
    # At 1 000 km no seed meets the tolerance: chord steps (the chief's Φ_rv(T) as the
    # Jacobian) converge every deputy to the root Newton finds, both within tol = 1e-13 of it in
    # the return residual (velocities measured 4.4e-13 apart here, 5.2e-13 on the 10° grid).
    args = _chunk_args(chief, 1000.0)
    new, old = _scan._refine_chunk(*args), _scan._refine_chunk_vmapped(*args)
    np.testing.assert_array_equal(np.asarray(new[2]), int(jaxff.Status.CONVERGED))
    np.testing.assert_array_equal(np.asarray(old[2]), int(jaxff.Status.CONVERGED))
    np.testing.assert_allclose(np.asarray(new[0]), np.asarray(old[0]), rtol=0, atol=1e-12)
    assert np.all(np.asarray(new[1]) <= 1e-13)


def test_compacted_newton_rounds_take_the_same_steps(chief, monkeypatch):
    # No chord steps: every deputy short of the tolerance goes to Newton, one round on the whole
    # chunk, the rest compacted (buckets of 4 and 16 of the 64-deputy chunk). A Newton restarted
    # at an accepted iterate takes the same steps, so the velocities equal the single vmapped
    # Newton's (measured: to the last bit; 1e-15 allowed).
    monkeypatch.setattr(_scan, "_CHORD_STEPS", 0)
    args = _chunk_args(chief, 1000.0)
    new, old = _scan._refine_chunk(*args), _scan._refine_chunk_vmapped(*args)
    np.testing.assert_allclose(np.asarray(new[0]), np.asarray(old[0]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.asarray(new[2]), np.asarray(old[2]))
    # The same without the fused pass (a sampling integrator other than the chief's: Newton
    # for every deputy, then ρ(t) sampled).
    other = jaxff.Integrator(max_steps=100_000)
    new = _scan._refine_chunk(*args[:8], other, None)
    np.testing.assert_allclose(np.asarray(new[0]), np.asarray(old[0]), rtol=0, atol=1e-15)
    assert _scan._buckets(64, 1) == [4, 16, 64] and _scan._buckets(49, 1) == [3, 12, 49]
    assert _scan._buckets(64, 2) == [4, 16, 64] and _scan._buckets(3, 2) == [2, 4]


def test_sampler_overflow_falls_back(chief, monkeypatch):
    # More sample-holding steps than the sampler's buffer holds: it reports the overflow (its
    # lanes inf), and a chunk whose chief sampling overflows is computed by the previous
    # refinement instead, bit for bit.
    ts = _samples(chief, 50)
    monkeypatch.setattr(_sampling, "_MAX_ROWS", 4)
    r, y1, _, overflow = _sampling.dopri8_sampled(cr3bp_rhs, chief.state0[None], ts, MU, 1e-13, 1e-13, 200_000, keep=3)
    assert bool(overflow) and np.all(np.isinf(np.asarray(r))) and np.all(np.isinf(np.asarray(y1)))
    monkeypatch.setattr(_sampling, "_MAX_ROWS", 1024)
    args = _chunk_args(chief, 1.0)
    monkeypatch.setattr(_scan, "_chief_samples", lambda *a: (None, None, np.asarray(True)))
    for a, b in zip(_scan._refine_chunk(*args), _scan._refine_chunk_vmapped(*args)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
