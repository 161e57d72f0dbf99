"""Thesis 3.2.2–3.2.4: halo differential correction and monodromy stability."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

GUESS_L1 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
GUESS_L2 = jnp.array([1.00842815565444, 0.0, 0.002, 0.0, 0.009810393065200, 0.0])


@pytest.fixture(scope="module")
def halo_l1():
    return jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x")


def test_table_3_3_l1_x_fixed(halo_l1):
    o = halo_l1
    assert bool(o.converged) and float(o.residual) <= 1e-12
    # Table 3.3 computed state: z0 = −0.001543996135220, ẏ0 = −0.010527737547337.
    # Issue acceptance 1e-10; the thesis's RK4 (dt = 1 h) solution and ours agree to ~5e-14.
    assert abs(float(o.state0[2]) - (-0.001543996135220)) <= 1e-10
    assert abs(float(o.state0[4]) - (-0.010527737547337)) <= 1e-10
    assert float(o.state0[0]) == 0.991841763696132  # x held fixed exactly
    # Thesis 3.2.3.1: converged at the 8th Newton step (its stop rule is the step size).
    assert 5 <= int(o.iterations) <= 10
    # Half-period crossing is perpendicular, to the integrator's accuracy.
    xf = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period / 2, MU)
    assert np.max(np.abs(np.asarray(xf)[[1, 3, 5]])) < 1e-12


def test_table_3_4_periodicity_and_eigenvalues(halo_l1):
    o = halo_l1
    x_T = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period, MU, rtol=1e-13, atol=1e-13)
    # Table 3.4: |ΔX| ≈ 15 m after one period with RK4 (1e-10 AU); adaptive is ~100× better.
    assert np.max(np.abs(np.asarray(x_T - o.state0)[:3])) * jaxff.SUN_EARTH_THESIS.length_km < 0.05  # km
    eig = np.asarray(jaxff.monodromy_eigenvalues(o))
    # Table 3.4 to 7 significant digits: 1593.639, 0.000627494557, 0.980248301428 ± 0.197770744924i.
    assert abs(eig[0] - 1593.639) / 1593.639 < 5e-7
    assert abs(eig[1] - 0.000627494557) / 0.000627494557 < 5e-7
    center = eig[np.abs(np.abs(eig) - 1) < 1e-6]
    center = center[np.abs(center.imag) > 0.1]
    np.testing.assert_allclose(sorted(center.imag), [-0.197770744924, 0.197770744924], rtol=5e-7)
    np.testing.assert_allclose(center.real, 0.980248301428, rtol=5e-7)
    # The trivial pair is 1 to the accuracy of the STM (|M| ~ 1.6e3 ⇒ ~1e-6).
    trivial = eig[2:4] if abs(eig[2] - 1) < 1e-4 else eig[4:6]
    np.testing.assert_allclose(trivial, 1.0, atol=1e-5)
    assert abs(np.linalg.det(np.asarray(jaxff.monodromy(o))) - 1.0) < 1e-7
    nu = np.asarray(jaxff.stability_indices(o))
    # Thesis: |ν| = 796.82, 1, 0.980248.
    assert abs(nu[0].real - 796.82) < 0.01
    np.testing.assert_allclose(sorted(np.abs(nu[1:])), [0.980248, 1.0], atol=1e-6)


def test_table_3_5_l2_z_fixed_converges():
    o = jaxff.correct_halo(MU, GUESS_L2, 1.5, fix="z")
    assert bool(o.converged)
    assert float(o.state0[2]) == 0.002
    # A halo about L2 (x ≈ 1.0080, beyond the Earth at 1−μ), prograde ẏ > 0 as in the thesis.
    assert 1.0 < float(o.state0[0]) < float(jaxff.libration_points(MU)[1, 0])
    assert float(o.state0[4]) > 0
    assert 2.9 < float(o.period) < 3.2


def test_jit_and_vmap_over_guesses(halo_l1):
    zs = jnp.array([-0.00187, -0.0018, -0.0017])
    guesses = jnp.tile(GUESS_L1, (3, 1)).at[:, 2].set(zs)
    batch = jax.jit(jax.vmap(lambda g: jaxff.correct_halo(MU, g, 1.53, throw=False)))(guesses)
    assert batch.state0.shape == (3, 6) and bool(jnp.all(batch.converged))
    # Same x fixed ⇒ every guess converges to the same orbit.
    np.testing.assert_allclose(batch.state0, jnp.tile(halo_l1.state0, (3, 1)), atol=1e-11)


def test_non_convergence_reports_residual_and_iterations():
    with pytest.raises(jaxff.ConvergenceError, match=r"residual .* after 1 of 1 iterations"):
        jaxff.correct_halo(MU, GUESS_L1, 1.53, max_iter=1, tol=1e-14)
    o = jaxff.correct_halo(MU, GUESS_L1, 1.53, max_iter=1, tol=1e-14, throw=False)
    assert not bool(o.converged) and int(o.iterations) == 1 and float(o.residual) > 1e-14


def test_bad_input():
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="y")
    with pytest.raises(jaxff.JaxffInputError, match="mass ratio"):
        jaxff.correct_halo(0.7, GUESS_L1, 1.53)
    with pytest.raises(jaxff.JaxffInputError, match="non-finite"):
        jaxff.correct_halo(MU, GUESS_L1.at[0].set(jnp.inf), 1.53)


def test_fixed_step_correction_is_the_same_orbit(halo_l1):
    # Integrator(steps=n): fixed Dopri8 steps over the half period (the benchmark's fast
    # path). 60 and 120 steps agree to 1e-14 in z0 (converged in n), and with the adaptive
    # 1e-13 solve to 1e-13 (measured 5e-14: the adaptive solve's own tolerance).
    a = jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x", integrator=jaxff.Integrator(steps=60))
    b = jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x", integrator=jaxff.Integrator(steps=120))
    assert bool(a.converged) and float(a.residual) <= 1e-12
    np.testing.assert_allclose(a.state0, b.state0, atol=1e-14)
    np.testing.assert_allclose(a.state0, halo_l1.state0, atol=1e-13)
    np.testing.assert_allclose(a.period, halo_l1.period, atol=2e-12)
    # Three fixed steps over T/2 ≈ 1.53 do not resolve the orbit: Newton converges on the
    # discrete map (residual < tol), but the independent adaptive full-period propagation
    # misses its start by ~3e-6 > CLOSURE_TOL = 1e-7, so the answer is NOT_CLOSED.
    c = jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x", integrator=jaxff.Integrator(steps=3), throw=False)
    assert float(c.residual) <= 1e-12 and int(c.status) == jaxff.Status.NOT_CLOSED
    assert float(c.closure) > 1e-6 and not bool(c.converged)
    with pytest.raises(jaxff.JaxffInputError, match="steps"):
        jaxff.Integrator(steps=0)
