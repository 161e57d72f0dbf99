"""Issue 22 items 8, 9, 10 and `libration_eigenvalues` under `jit` (the numerics helper's).

- 8: `flow(..., throw=False)` that stops at a primary returned the finite state at the
  stopping time (t ≈ 1e-8 here), with no flag. Now: NaN, and the status on request.
- 9: `libration_stability(1e-16, 4)` said "saddle" (an eigen-solve's ~1e-8 error in the
  slow pair, itself ≈ √(27μ/4) = 2.6e-8); L4/L5 are linearly stable for μ < Routh's
  0.0385….
- 10: `richardson_halo` far beyond its expansion's range returned a meaningless state
  (x = 62, T = 0.8 d for A_z = 100 γ) without a word.
- `libration_eigenvalues` raised `TracerArrayConversionError` under `jit` (NumPy eigvals).
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HALO_L1_TABLE_3_3, MU

import jaxff
from jaxff import Status

EM_MU = jaxff.EARTH_MOON.mu
# 1e-6 from the Moon, at rest: it falls in within ~1e-8 time units, and the adaptive step
# collapses there.
AT_THE_MOON = np.array([1 - EM_MU + 1e-6, 0, 0, 0, 0, 0])
FAST = dict(method="tsit5", rtol=1e-10, atol=1e-10)  # compiles in a third of Dopri8's time


# ---- item 8 ---------------------------------------------------------------------------


def test_flow_throw_false_at_a_primary_is_nan_with_status():
    y = jaxff.flow(jaxff.cr3bp_rhs, AT_THE_MOON, 0.0, 1.0, EM_MU, throw=False, **FAST)
    assert np.all(np.isnan(np.asarray(y))), y  # before: a finite state at t ≈ 1e-8
    y2, status = jaxff.flow(jaxff.cr3bp_rhs, AT_THE_MOON, 0.0, 1.0, EM_MU, throw=False, return_status=True, **FAST)
    assert np.all(np.isnan(np.asarray(y2))) and int(status) == Status.NONFINITE
    # propagate's Trajectory says the same, and where it stopped.
    tr = jaxff.propagate(jaxff.cr3bp_rhs, AT_THE_MOON, 0.0, 1.0, EM_MU, throw=False, **FAST)
    assert not bool(tr.successful) and int(tr.status) == Status.NONFINITE and float(tr.ts[-1]) < 1e-6


def test_flow_success_has_converged_status_and_throw_true_raises():
    y, status = jaxff.flow(jaxff.cr3bp_rhs, np.asarray(HALO_L1_TABLE_3_3), 0.0, 1.0, MU, return_status=True, **FAST)
    assert int(status) == Status.CONVERGED and np.all(np.isfinite(np.asarray(y)))
    with pytest.raises(Exception, match="(?i)step|max_steps|solve"):
        jaxff.flow(jaxff.cr3bp_rhs, AT_THE_MOON, 0.0, 1.0, EM_MU, **FAST)


def test_flow_throw_false_under_vmap_leaves_good_lanes_alone():
    good = np.array([0.83, 0, 0.1, 0, 0.2, 0])
    states = jnp.stack([jnp.asarray(AT_THE_MOON), jnp.asarray(good)])
    ys, status = jax.vmap(
        lambda s: jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, 0.5, EM_MU, throw=False, return_status=True, **FAST)
    )(states)
    assert np.all(np.isnan(np.asarray(ys[0]))) and np.all(np.isfinite(np.asarray(ys[1])))
    assert status.tolist() == [Status.NONFINITE, Status.CONVERGED]
    np.testing.assert_allclose(ys[1], jaxff.flow(jaxff.cr3bp_rhs, good, 0.0, 0.5, EM_MU, **FAST), rtol=0, atol=1e-12)


# ---- item 9 ---------------------------------------------------------------------------


@pytest.mark.parametrize("point", [4, 5])
@pytest.mark.parametrize("mu, stable", [(1e-16, True), (1e-12, True), (0.01, True), (0.04, False)])
def test_triangular_stability_follows_routh(mu, stable, point):
    assert (mu < jaxff.ROUTH_MU) == stable
    s = jaxff.libration_stability(mu, point)
    assert s.stable is stable
    assert s.kind == ("center x center x center" if stable else "complex saddle x center")
    eig = np.asarray(s.eigenvalues)
    if stable:
        # λ² = (−1 ± √(1 − 27μ(1−μ)))/2 (Szebehely 1967 §5.5); the slow pair ≈ ±i√(27μ/4).
        root = np.sqrt(1 - 27 * mu * (1 - mu))
        w = np.sqrt([(1 + root) / 2, 13.5 * mu * (1 - mu) / (1 + root)])  # the slow one without cancellation
        np.testing.assert_allclose(np.abs(eig.imag), [1, 1, w[0], w[0], w[1], w[1]], rtol=1e-12)
        assert np.all(eig.real == 0)
        if mu < 1e-10:
            assert abs(abs(eig[4].imag) / np.sqrt(27 * mu / 4) - 1) < 1e-9
    else:  # a complex quartet ±a ± ib with a > 0 and the z centre ±i
        assert np.sum(np.abs(eig.real) > 1e-3) == 4 and np.sum(np.abs(np.abs(eig.imag) - 1) < 1e-12) == 2


@pytest.mark.parametrize("mu", [1e-16, 1e-12, 0.01, 0.04])
def test_collinear_points_are_saddles_for_every_mu(mu):
    for p in (1, 2, 3):
        s = jaxff.libration_stability(mu, p)
        assert not s.stable and s.kind == "saddle x center x center", (mu, p, s.eigenvalues)
    # L3's saddle is weak, λ ≈ √(21μ/8) (Szebehely §4.5): resolved to 1e-6 relative even at
    # μ = 1e-16, where 1 − k₁ − k₂ in U_yy cancels to the last bit.
    if mu < 1e-10:
        lam = float(np.asarray(jaxff.libration_eigenvalues(mu, 3))[0].real)
        assert abs(lam / np.sqrt(21 * mu / 8) - 1) < 1e-6


@pytest.mark.parametrize("mu", [MU, 0.01, 0.04, 0.3, 0.5])
@pytest.mark.parametrize("point", [1, 2, 3, 4, 5])
def test_eigenvalues_match_an_eigen_solve_of_the_jacobian(mu, point):
    # The independent route: NumPy's general eigen-solve of the 6×6 autodiff Jacobian
    # (accurate to ~1e-8 here: no eigenvalue below 1e-3 for these μ).
    pos = np.asarray(jaxff.libration_points(mu))[point - 1]
    a = np.asarray(jaxff.cr3bp_jacobian(np.concatenate([pos, np.zeros(3)]), mu))
    ref = np.linalg.eigvals(a)
    eig = np.asarray(jaxff.libration_eigenvalues(mu, point))
    for e in eig:
        assert np.min(np.abs(ref - e)) < 1e-7 * max(1.0, abs(e)), (e, ref)
    for r in ref:
        assert np.min(np.abs(eig - r)) < 1e-7 * max(1.0, abs(r)), (r, eig)


# ---- libration_eigenvalues under jit / vmap --------------------------------------------


@pytest.mark.parametrize("point", [1, 3, 4])
def test_libration_eigenvalues_under_jit_and_vmap(point):
    eager = np.asarray(jaxff.libration_eigenvalues(EM_MU, point))
    jitted = jax.jit(jaxff.libration_eigenvalues, static_argnums=1)(EM_MU, point)
    np.testing.assert_allclose(jitted, eager, rtol=0, atol=1e-14)
    closure = jax.jit(lambda m: jaxff.libration_eigenvalues(m, point))(jnp.asarray(EM_MU))
    np.testing.assert_allclose(closure, eager, rtol=0, atol=1e-14)
    mus = jnp.array([MU, EM_MU, 0.04])
    batch = jax.vmap(lambda m: jaxff.libration_eigenvalues(m, point))(mus)
    for i, m in enumerate(np.asarray(mus)):
        np.testing.assert_allclose(batch[i], jaxff.libration_eigenvalues(float(m), point), rtol=0, atol=1e-14)


@pytest.mark.ill_typed  # a traced point violates `point: int`; this is what a user without the checks meets
def test_traced_point_index_gets_a_clear_error():
    # Before: "unknown libration point Traced<...>", which hid the fix (make it static).
    with pytest.raises(jaxff.JaxffInputError, match="static_argnums"):
        jax.jit(jaxff.libration_eigenvalues)(EM_MU, 1)


# ---- item 10 --------------------------------------------------------------------------


@pytest.mark.parametrize("mu, point", [(MU, 1), (MU, 2), (EM_MU, 1), (EM_MU, 2)])
def test_richardson_beyond_gamma_refused(mu, point):
    gamma = float(jaxff.richardson_coefficients(mu, point).gamma)
    with pytest.raises(jaxff.JaxffInputError, match=r"beyond the range of Richardson's expansion.*γ_L"):
        jaxff.richardson_halo(mu, point, 100 * gamma)  # before: x = 62, T = 0.8 d (Sun–Earth L1)
    with pytest.raises(jaxff.JaxffInputError, match=r"beyond the range"):
        jaxff.richardson_halo(mu, point, 1.01 * gamma)
    with pytest.raises(jaxff.JaxffInputError, match=r"richardson_lyapunov.*beyond the range"):
        jaxff.richardson_lyapunov(mu, point, 1.5 * gamma)
    with pytest.raises(jaxff.JaxffInputError, match=r"richardson_orbit.*beyond the range"):
        jaxff.richardson_orbit(mu, point, 2 * gamma, jnp.linspace(0.0, 1.0, 3))


def test_richardson_poor_range_warns_and_good_range_is_silent():
    gamma = float(jaxff.richardson_coefficients(EM_MU, 2).gamma)
    with pytest.warns(jaxff.JaxffWarning, match=r"above 0.5 γ_L"):
        jaxff.richardson_halo(EM_MU, 2, 0.12)  # A_z/γ = 0.72: corrects to a degenerate orbit
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s0, t = jaxff.richardson_halo(EM_MU, 2, 0.3 * gamma)
        jaxff.richardson_halo(MU, 1, 110000.0 / jaxff.SUN_EARTH_THESIS.length_km)  # Richardson's example
    assert np.all(np.isfinite(np.asarray(s0))) and float(t) > 0


def test_halo_family_richardson_checks_the_expansion_range():
    # Item 10 for the family builder: the same range rule as richardson_halo (A_z ≥ γ_L refused).
    gamma = float(jaxff.periodic._richardson._coefficients(jnp.asarray(MU), 0).gamma)
    with pytest.raises(jaxff.JaxffInputError, match="beyond the range"):
        jaxff.halo_family_richardson(MU, 1, jnp.array([0.1 * gamma, 2.0 * gamma]))
