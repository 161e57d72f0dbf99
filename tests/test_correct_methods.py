"""Thesis 3.2.2 method 2 (first y = 0 crossing, eq. 3-24), planar Lyapunov orbits and
full-period correction with a phase condition."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

GUESS_L1 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
TABLE_3_3_Z0, TABLE_3_3_YDOT0 = -0.001543996135220, -0.010527737547337


@pytest.fixture(scope="module")
def halo_l1():
    return jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x")


def test_method_2_with_x_frozen_gives_table_3_3():
    # Q⁻¹ = diag(0, 1, 1) freezes x: method 2 must land on the method-1 orbit of Table 3.3,
    # without a period guess. Tolerance 1e-10 as the acceptance for Table 3.3.
    o = jaxff.correct_halo_crossing(MU, GUESS_L1, weights=jnp.array([0.0, 1.0, 1.0]))
    assert float(o.state0[0]) == float(GUESS_L1[0])
    assert abs(float(o.state0[2]) - TABLE_3_3_Z0) < 1e-10
    assert abs(float(o.state0[4]) - TABLE_3_3_YDOT0) < 1e-10
    assert abs(float(o.period) - 3.0572831330) < 1e-9


def test_method_2_minimum_norm_step(halo_l1):
    # With Q = I the update is the minimum-norm step: the orbit found is a member of the
    # same family near the guess, x may move. It is periodic: a perpendicular crossing
    # at T/2, and X(T) returns to X(0) to within the orbit's instability (λ ≈ 1.6e3).
    o = jaxff.correct_halo_crossing(MU, GUESS_L1)
    assert bool(o.converged) and float(o.residual) < 1e-12
    xh = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period / 2, MU, rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(np.asarray(xh)[[1, 3, 5]])) < 1e-11
    xt = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period, MU, rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(np.asarray(xt - o.state0))) < 1e-8
    # Minimum norm: the step from the guess is no longer than method 1's (x fixed) step.
    d_min = np.linalg.norm(np.asarray(o.state0 - GUESS_L1)[[0, 2, 4]])
    d_m1 = np.linalg.norm(np.asarray(halo_l1.state0 - GUESS_L1)[[0, 2, 4]])
    assert d_min <= d_m1 * (1 + 1e-6)


def test_lyapunov_orbit_planar_and_periodic():
    s0, period = jaxff.richardson_lyapunov(MU, 1, 5e-4)
    o = jaxff.correct_lyapunov(MU, s0, period / 2)
    assert bool(o.converged) and float(o.state0[2]) == 0.0
    assert abs(float(o.period) - float(period)) < 1e-4  # third-order guess, A_x/γ = 0.05
    xt = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period, MU, rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(np.asarray(xt - o.state0))) < 1e-9
    # The same orbit from correct_halo with z = 0 (x fixed, 3×3 solve).
    h = jaxff.correct_halo(MU, o.state0, o.period / 2, fix="x")
    np.testing.assert_allclose(h.state0, o.state0, atol=1e-11)


def test_full_period_correction_from_a_non_symmetric_phase(halo_l1):
    # Start at T/3 along the Table 3.3 halo (y, ẋ, ż ≠ 0: no symmetry to use), perturbed.
    ts = jnp.linspace(0.0, halo_l1.period, 4)
    x13 = jaxff.propagate(jaxff.cr3bp_rhs, halo_l1.state0, 0.0, halo_l1.period, MU, ts=ts).ys[1]
    guess = x13 + jnp.array([1e-7, -1e-7, 1e-7, 0.0, 0.0, 0.0])
    for fix in ("x", "jacobi"):
        o = jaxff.correct_periodic(MU, guess, halo_l1.period * (1 + 1e-5), fix=fix)
        xt = jaxff.flow(jaxff.cr3bp_rhs, o.state0, 0.0, o.period, MU, rtol=1e-13, atol=1e-13)
        assert np.max(np.abs(np.asarray(xt - o.state0))) < 1e-10
        # A neighbouring family member: the period moves by ~dT/dx · 1e-7.
        assert abs(float(o.period - halo_l1.period)) < 1e-4
    assert abs(float(jaxff.jacobi_constant(o.state0, MU) - jaxff.jacobi_constant(guess, MU))) < 1e-12


def test_correction_input_errors():
    with pytest.raises(jaxff.JaxffInputError, match="weights"):
        jaxff.correct_halo_crossing(MU, GUESS_L1, weights=jnp.array([-1.0, 1.0, 1.0]))
    with pytest.raises(jaxff.JaxffInputError, match="fix"):
        jaxff.correct_periodic(MU, GUESS_L1, 3.0, fix="y")
    with pytest.raises(jaxff.JaxffInputError, match="finite"):
        jaxff.correct_lyapunov(MU, GUESS_L1, float("inf"))
    with pytest.raises(jaxff.JaxffInputError, match="non-finite"):
        jaxff.correct_halo(MU, GUESS_L1.at[0].set(jnp.nan), 1.53)
    with pytest.raises(jaxff.ConvergenceError, match="iterations"):
        jaxff.correct_halo_crossing(MU, GUESS_L1, max_iter=1, tol=1e-15)


def _reference_newton(f, df, u, tol, max_iter, backtrack=4):
    # The damped Newton rule of jaxff._root.Newton, written out in NumPy: a full
    # step, halved up to `backtrack` times while it does not reduce |f|.
    fu, k = f(u), 0
    while abs(fu) > tol and k < max_iter:
        du, h = -fu / df(u), 1.0
        un = u + du
        for _ in range(backtrack):
            if abs(f(un)) < abs(fu):
                break
            h *= 0.5
            un = u + h * du
        u, fu, k = un, f(un), k + 1
    return u, k, abs(fu)


@pytest.mark.parametrize("u0", [1.0, 1.5, 3.0])
def test_newton_loop_against_a_plain_reference(u0):
    # The solver loop runs over trial points (one residual evaluation site in the
    # compiled graph). On f = arctan (plain Newton diverges from |u0| > 1.39, so the
    # halving is exercised from 1.5 and 3.0) it must take the same iterates as the
    # written-out rule: same iteration count, same root.
    import jax

    from jaxff._root import Newton, newton_solve

    def solve(v, max_iter):
        sol = newton_solve(lambda u, _: jnp.arctan(u), v, solver=Newton(tol=1e-14, max_iter=max_iter))
        return sol.value, sol.iterations, sol.residual

    u, k, res = solve(jnp.array([u0]), 50)
    ru, rk, rres = _reference_newton(np.arctan, lambda u: 1.0 / (1.0 + u * u), u0, 1e-14, 50)
    assert int(k) == rk and abs(float(u[0]) - ru) < 1e-15 and float(res) <= 1e-14
    # Under vmap every lane advances on its own: the batch equals the single solves.
    ub, kb, _ = jax.vmap(lambda v: solve(v, 50))(jnp.array([[u0], [0.2]]))
    assert int(kb[0]) == rk and abs(float(ub[0, 0]) - ru) < 1e-15
    # max_iter = 0 reports the guess's residual without a step.
    u, k, res = solve(jnp.array([u0]), 0)
    assert int(k) == 0 and float(u[0]) == u0 and float(res) == pytest.approx(np.arctan(u0), rel=1e-15)
