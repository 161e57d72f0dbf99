"""formation_scan's default method "auto" (issue 19): the linear scan, its computed
second-order error bound, Newton refinement where the bound exceeds the accuracy, and the
Newton scan seeded from the linear solution (distant roots flagged DIVERGED).

The chief is the Table 4.1 L1 halo of tests/test_formation_ch4.py; the grid is 30° in α and
β (49 deputies), 500 ρ(t) samples per period."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU, refine_chunk_args

import jaxff
from jaxff.formation._metrics import _batch_stats, _samples

KM = jaxff.SUN_EARTH_THESIS.length_km
GRID = np.radians(np.arange(0.0, 181.0, 30.0))
STATS = ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max")
N = 500


@pytest.fixture(scope="module")
def chief():
    s = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, jnp.array(s), 1.53, fix="z"))


@pytest.fixture(scope="module")
def scans(chief):
    # The 30° scans by (method, ρ in km), each computed once for the module.
    cache = {}

    def get(method, rho_km, **kw):
        key = (method, rho_km, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = jaxff.formation_scan(chief, rho_km / KM, GRID, GRID, n_samples=N, method=method, **kw)
        return cache[key]

    return get


def _max_diff(a, b):
    return np.max(np.stack([np.abs(np.asarray(getattr(a, s)) - np.asarray(getattr(b, s))) for s in STATS]), axis=0)


def _old_default(chief, rho):
    # The previous default, independently: OPTICs by Newton from the chief's velocity (the
    # chief carries no STM), then every deputy's nonlinear ρ(t).
    bb, aa = np.meshgrid(GRID, GRID, indexing="ij")
    off = jaxff.formation_offset(rho, aa, bb).reshape(-1, 3)
    d = jaxff.optics(chief, off, throw=False)
    stats = _batch_stats(chief, d.state0, rho, _samples(chief, N), jaxff.Integrator())
    return d, [np.asarray(s).reshape(bb.shape) for s in stats]


@pytest.mark.parametrize("rho_km", [1.0, 100.0, 1000.0, 10000.0])
def test_error_bound_bounds_the_linear_scan(scans, rho_km):
    rho = rho_km / KM
    lin = scans("auto", rho_km, accuracy=np.inf)
    nl = scans("newton", rho_km)
    assert not np.any(np.asarray(lin.refined)) and np.all(np.asarray(nl.refined)) and nl.n_failed == 0
    diff, bound = _max_diff(lin, nl), np.asarray(lin.error_bound)
    # The Newton scan's own noise floor: 2.5e-4 ρ at 1 km (1.6e-12 nondimensional, 0.25 m:
    # its rtol = 1e-13 sampling and tol = 1e-13 return residual; two Newton scans from
    # different seeds differ by as much, test_auto_equals_the_old_newton_default), so the
    # comparison allows 3e-12 on top of the bound. From 100 km the truncation dominates:
    # measured diff / bound ≤ 0.52 (the bound is twice the second-order term).
    assert np.all(diff <= bound + 3e-12), np.max(diff / bound)
    if rho_km >= 100:
        assert np.all(diff <= bound) and np.max(diff / bound) > 0.3  # bounds it, and is not vacuous
    # The bound scales as ρ² (second order): max bound / ρ = 8.9e-6 at 1 km.
    np.testing.assert_allclose(np.max(bound) / rho, 8.91e-6 * rho_km, rtol=0.02)


def test_auto_equals_the_old_newton_default(chief):
    # At 1 km every bound is ≤ 8.9e-6 ρ < accuracy = 1e-4: "auto" is the linear scan. The
    # old default (Newton from the chief's velocity) agrees to 5e-4 ρ, the tolerance of the
    # Table 4.8 linear-vs-Newton check (its own noise is 2.5e-4 ρ); the argmins are equal.
    rho = 1.0 / KM
    auto = jaxff.formation_scan(chief, rho, GRID, GRID, n_samples=N)
    assert not np.any(np.asarray(auto.refined)) and auto.n_failed == 0
    d, old = _old_default(chief, rho)
    assert bool(np.all(d.converged))
    for name, o in zip(STATS, old):
        np.testing.assert_allclose(getattr(auto, name), o, rtol=0, atol=5e-4 * rho, err_msg=name)
    # β = 90° (row 3) holds the α ↔ 180° − α mirror tie; every other row's optimum is equal.
    a_old = GRID[np.argmin(old[1], axis=1)]
    np.testing.assert_array_equal(np.asarray(auto.best_alpha())[[0, 1, 2, 4, 5, 6]], a_old[[0, 1, 2, 4, 5, 6]])


def test_auto_refines_where_the_bound_is_large(scans):
    # At 100 km the bound spans 7.1e-5 ρ … 8.9e-4 ρ: some points stay linear, the others are
    # refined; the refined ones equal the Newton scan bit for bit, the linear ones the linear scan.
    rho = 100.0 / KM
    auto, lin, nl = scans("auto", 100.0), scans("linear", 100.0), scans("newton", 100.0)
    ref = np.asarray(auto.refined)
    assert 0 < ref.sum() < ref.size
    np.testing.assert_array_equal(ref, np.asarray(auto.error_bound) > 1e-4 * rho)
    for s in STATS:
        a = np.asarray(getattr(auto, s))
        np.testing.assert_array_equal(a[ref], np.asarray(getattr(nl, s))[ref])
        np.testing.assert_array_equal(a[~ref], np.asarray(getattr(lin, s))[~ref])
        # so every statistic is within the accuracy of the Newton scan (+ its noise floor)
        assert np.all(np.abs(a - np.asarray(getattr(nl, s))) <= 1e-4 * rho + 3e-12)


def test_newton_scan_at_1000_km(chief, scans):
    # Issue 19: from the chief's velocity the old default landed 3 of these 49 deputies on
    # distant roots (σ_req 2.6 million km) and called them converged. Seeded from the linear
    # solution, every point converges to its own root (σ_req ≤ 480 km), and equals a robust
    # Newton (optics from the linearised seed, the chief carrying its STM) to 1e-4 relative.
    rho = 1000.0 / KM
    nl, auto = scans("newton", 1000.0), scans("auto", 1000.0)
    assert nl.n_failed == 0 and bool(np.all(np.asarray(auto.refined)))
    sr = np.asarray(nl.sigma_req) * KM
    assert np.all(sr < 1000.0), sr.max()
    bb, aa = np.meshgrid(GRID, GRID, indexing="ij")
    off = jaxff.formation_offset(rho, aa, bb).reshape(-1, 3)
    d = jaxff.optics(chief.with_stm(), off, throw=False)
    assert bool(np.all(d.converged))
    robust = np.asarray(_batch_stats(chief, d.state0, rho, _samples(chief, N), jaxff.Integrator())[1]).reshape(bb.shape)
    np.testing.assert_allclose(np.asarray(nl.sigma_req), robust, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(auto.sigma_req), robust, rtol=1e-4)
    np.testing.assert_array_equal(
        np.asarray(nl.best_alpha())[[0, 1, 2, 4, 5, 6]], GRID[np.argmin(robust, axis=1)][[0, 1, 2, 4, 5, 6]]
    )


def test_distant_roots_are_flagged(chief):
    # The old seed (the chief's velocity) at 1 000 km: with 30 iterations 3 of these 49
    # deputies end far from their own root (σ_req 150 000–170 000 km, MAX_ITERATIONS here;
    # issue 19 saw such roots reported converged). The flag itself: a root farther than the
    # seed limit from the linear seed is DIVERGED. Checked by moving the reference seed by
    # 2× the limit (every root then "distant") and by the true seed (none).
    from jaxff.formation._scan import _refine_chunk

    rho = 1000.0 / KM
    bb, aa = np.meshgrid(GRID, GRID, indexing="ij")
    off = np.asarray(jaxff.formation_offset(rho, aa, bb)).reshape(-1, 3)
    ts = _samples(chief, N)
    d = jaxff.optics(chief, off, throw=False)  # the old default's seed
    d_stats = np.asarray(_batch_stats(chief, d.state0, rho, ts, jaxff.Integrator())[1]) * KM
    bad = ~(d_stats < 1e4)
    assert bad.sum() == 3 and not np.any(np.asarray(d.converged)[bad]), d_stats[bad]
    args = refine_chunk_args(chief, 1000.0, GRID, N)
    seeds, vlim = np.asarray(args[2]), np.asarray(args[3])
    ok = _refine_chunk(*args)
    assert np.all(np.asarray(ok[2]) == int(jaxff.Status.CONVERGED)) and np.all(np.asarray(ok[4]) * KM < 1e3)
    shift = np.zeros_like(seeds)
    shift[:, 0] = 2 * vlim
    far = _refine_chunk(*args, vref=jnp.asarray(seeds + shift))
    np.testing.assert_array_equal(np.asarray(far[2]), int(jaxff.Status.DIVERGED))
