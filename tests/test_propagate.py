"""Propagation, STM by jacfwd through diffrax, and its independent checks."""

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HALO_L1_TABLE_3_3, HALO_PERIOD_APPROX, MU
from scipy.integrate import solve_ivp

import jaxff

X0 = jnp.array(HALO_L1_TABLE_3_3)


def test_jacobi_conserved_ten_periods_eq_2_67():
    T = 10 * HALO_PERIOD_APPROX
    ts = jnp.linspace(0.0, T, 2001)
    traj = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, T, MU, ts=ts, rtol=1e-12, atol=1e-12)
    c = np.asarray(jaxff.jacobi_constant(traj.ys, MU))
    # Issue acceptance: ≤ 1e-11 at rtol = atol = 1e-12 (C ≈ 3, so relative 3e-12).
    assert np.max(np.abs(c - c[0])) <= 1e-11


def _scipy_dop853(t1):
    """X(t1) from X0 by scipy's DOP853 at rtol = atol = 1e-13 (the independent reference)."""
    sol = solve_ivp(
        lambda t, y: np.asarray(jaxff.cr3bp_rhs(t, y, MU)),
        (0.0, t1),
        np.asarray(X0),
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
    )
    return sol.y[:, -1]


def test_matches_scipy_dop853():
    # Independent integrator: scipy's DOP853 at rtol = atol = 1e-13 over one period.
    # The halo's unstable mode amplifies errors by ~1.6e3 per period, so agreement to
    # 1e-9 means both solutions are accurate to about 1e-12 per unit time.
    T = HALO_PERIOD_APPROX
    y1 = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, T, MU).ys[-1]
    np.testing.assert_allclose(y1, _scipy_dop853(T), atol=1e-9)


def test_stm_matches_variational_equations():
    t1 = HALO_PERIOD_APPROX
    y_ad, phi_ad = jaxff.flow_stm(jaxff.cr3bp_rhs, X0, 0.0, t1, MU)
    y_ve, phi_ve = jaxff.flow_stm_variational(jaxff.cr3bp_rhs, X0, 0.0, t1, MU)
    # Issue acceptance: ≤ 1e-8 relative (to the largest entry, ~1e3 over one period).
    rel = np.max(np.abs(phi_ad - phi_ve)) / np.max(np.abs(phi_ve))
    assert rel <= 1e-8
    np.testing.assert_allclose(y_ad, y_ve, atol=1e-10)


def test_stm_matches_central_differences():
    t1 = 1.0
    _, phi = jaxff.flow_stm(jaxff.cr3bp_rhs, X0, 0.0, t1, MU)
    h = 1e-6
    fd = np.zeros((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        yp = jaxff.flow(jaxff.cr3bp_rhs, X0 + e, 0.0, t1, MU, rtol=1e-13, atol=1e-13)
        ym = jaxff.flow(jaxff.cr3bp_rhs, X0 - e, 0.0, t1, MU, rtol=1e-13, atol=1e-13)
        fd[:, j] = (yp - ym) / (2 * h)
    # Central differences: truncation O(h²·|Φ''|) ~ 1e-8 and rounding O(1e-13/h) ~ 1e-7
    # relative to |Φ| ~ 10; 1e-6 relative covers both.
    rel = np.max(np.abs(fd - phi)) / np.max(np.abs(phi))
    assert rel < 1e-6


def test_stm_determinant_and_symplectic():
    _, phi = jaxff.flow_stm(jaxff.cr3bp_rhs, X0, 0.0, HALO_PERIOD_APPROX, MU)
    phi = np.asarray(phi)
    # Liouville: the CR3BP flow preserves volume, det Φ = 1. With |Φ| ~ 1.6e3 the
    # determinant amplifies entry errors ~1e-12 by |Φ|² ~ 1e6 ⇒ allow 1e-7.
    assert abs(np.linalg.det(phi) - 1.0) < 1e-7
    # Symplecticity in the canonical variables (q, p) with p = v + ω × q:
    # p = M v_state, so Ψ = M Φ M⁻¹ must satisfy Ψᵀ J Ψ = J.
    M = np.eye(6)
    M[3, 1], M[4, 0] = -1.0, 1.0
    psi = M @ phi @ np.linalg.inv(M)
    J = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
    err = np.max(np.abs(psi.T @ J @ psi - J)) / np.max(np.abs(psi)) ** 2
    assert err < 1e-10


def test_jit_and_vmap_over_batch():
    batch = X0 + jnp.linspace(-1e-5, 1e-5, 5)[:, None] * jnp.array([1.0, 0, 0, 0, 0, 0])
    f = jax.jit(jax.vmap(lambda s: jaxff.flow_stm(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU)))
    ys, phis = f(batch)
    assert ys.shape == (5, 6) and phis.shape == (5, 6, 6)
    for i in range(5):
        y_i, phi_i = jaxff.flow_stm(jaxff.cr3bp_rhs, batch[i], 0.0, 1.0, MU)
        # vmap changes the adaptive step sequence (steps are shared across the batch),
        # so agreement is to integrator tolerance, not bitwise.
        np.testing.assert_allclose(ys[i], y_i, atol=1e-11)
        np.testing.assert_allclose(phis[i], phi_i, rtol=1e-8, atol=1e-9)


def test_vmap_over_mu():
    mus = jnp.array([MU, 2 * MU, 5 * MU])
    ys = jax.vmap(lambda m: jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, 0.5, m))(mus)
    for i, m in enumerate(mus):
        np.testing.assert_allclose(ys[i], jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, 0.5, float(m)), atol=1e-11)


def test_stm_derivative_wrt_time_is_vector_field():
    t1 = 0.7
    dy_dt = jax.jacfwd(lambda t: jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, t, MU))(t1)
    y1 = jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, t1, MU)
    np.testing.assert_allclose(dy_dt, jaxff.cr3bp_rhs(t1, y1, MU), atol=1e-10)


def test_backward_propagation_returns_to_start():
    y1 = jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, 1.5, MU)
    y0 = jaxff.flow(jaxff.cr3bp_rhs, y1, 1.5, 0.0, MU)
    # Half a period: error amplification ~40, integrator error ~1e-13 ⇒ 1e-11.
    np.testing.assert_allclose(y0, X0, atol=1e-11)


def test_rk4_fixed_step_converges_at_fourth_order():
    # The thesis's discrete model: classical RK4 with dt = 1 h (7.17e-4 time units).
    t1 = 1.0
    ref = jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, t1, MU, rtol=1e-13, atol=1e-13)
    errs = []
    for dt in (0.02, 0.01):
        y = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, t1, MU, method="rk4", dt=dt).ys[-1]
        errs.append(np.max(np.abs(y - ref)))
    order = np.log2(errs[0] / errs[1])
    assert 3.7 < order < 4.3
    hour = jaxff.SUN_EARTH_THESIS.from_seconds(3600.0)
    y_h = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, t1, MU, method="rk4", dt=hour).ys[-1]
    assert np.max(np.abs(y_h - ref)) < 1e-12


def test_hourly_sampling_over_a_year_is_cheap():
    s = jaxff.SUN_EARTH_THESIS
    year = s.from_days(365.25)
    ts = jnp.arange(0.0, year, s.from_seconds(3600.0))
    traj = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, ts[-1], MU, ts=ts)
    start = time.perf_counter()
    traj = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, ts[-1], MU, ts=ts)
    traj.ys.block_until_ready()
    assert traj.ys.shape == (8766, 6)
    # The samples come from the dense interpolant, not from extra steps.
    assert int(traj.num_steps) < 2000
    # Not a speed assertion (benchmarks/ measures speed); a sanity bound only.
    assert time.perf_counter() - start < 10.0


def test_dense_output_evaluate():
    traj = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, 1.0, MU, dense=True)
    np.testing.assert_allclose(traj.evaluate(1.0), traj.ys[-1], atol=1e-14)
    mid = jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, 0.37, MU)
    np.testing.assert_allclose(traj.evaluate(0.37), mid, atol=1e-11)


def test_centered_and_dimensional_fields_agree():
    s = jaxff.SUN_EARTH_THESIS
    lx = float(jaxff.libration_points(MU)[0, 0])
    rel = X0.at[0].add(-lx)
    y_c = jaxff.flow(jaxff.cr3bp_rhs_centered, rel, 0.0, 1.0, (MU, lx))
    y_b = jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, 1.0, MU)
    np.testing.assert_allclose(y_c.at[0].add(lx), y_b, atol=1e-11)
    # Dimensional (eq. 2-39) in km, s with GM values consistent with μ and the time unit.
    gm_total = s.length_km**3 / s.time_s**2
    args = ((1 - MU) * gm_total, MU * gm_total, s.length_km)
    y_d = jaxff.flow(jaxff.cr3bp_rhs_dimensional, s.state_to_dimensional(X0), 0.0, s.to_seconds(1.0), args)
    np.testing.assert_allclose(s.state_from_dimensional(y_d), y_b, atol=1e-10)


def test_max_steps_failure_is_reported():
    traj = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, 3.0, MU, max_steps=5, throw=False)
    assert not bool(traj.successful)
    with pytest.raises(Exception, match="(?i)max.*steps|maximum"):
        jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, 3.0, MU, max_steps=5)


def test_bad_input_errors():
    with pytest.raises(jaxff.JaxffInputError, match="non-finite"):
        jaxff.propagate(jaxff.cr3bp_rhs, X0.at[2].set(jnp.nan), 0.0, 1.0, MU)
    with pytest.raises(jaxff.JaxffInputError, match="rk4"):
        jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, 1.0, MU, method="rk4")
    with pytest.raises(jaxff.JaxffInputError, match="unknown method"):
        jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, 1.0, MU, method="euler")
    with pytest.raises(jaxff.JaxffInputError, match="float64"):
        jaxff.jacobi_constant(np.asarray(X0, dtype=np.float32), MU)
    with pytest.raises(jaxff.JaxffInputError, match="t1"):
        jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, float("inf"), MU)


@pytest.mark.ill_typed  # a (5,) state where (..., 6) is annotated: jaxff's own message
def test_wrong_state_shape_is_rejected():
    with pytest.raises(jaxff.JaxffInputError, match="shape"):
        jaxff.jacobi_constant(np.zeros(5), MU)


def test_integrator_flow_adaptive_dopri8_against_scipy_and_diffrax():
    # Integrator.flow's adaptive Dopri8 is jaxff's own while_loop (issue 16 speed); it
    # must match an independent integrator (scipy DOP853, rtol = atol = 1e-13) over one
    # period to the same 1e-9 as diffrax does in test_matches_scipy_dop853 (the unstable
    # mode amplifies ~1e-12 local errors by ~1.6e3), and diffrax's own Dopri8 at the same
    # tolerances to 1e-10.
    T = HALO_PERIOD_APPROX
    integ = jaxff.Integrator()
    ours = np.asarray(integ.flow(jaxff.cr3bp_rhs, X0, 0.0, T, MU))
    ref = _scipy_dop853(T)
    assert np.max(np.abs(ours - ref)) <= 1e-9
    dfx = np.asarray(jaxff.flow(jaxff.cr3bp_rhs, X0, 0.0, T, MU, rtol=1e-13, atol=1e-13))
    assert np.max(np.abs(ours - dfx)) <= 1e-10
    # Backward over the same interval returns to the start (same 1e-9 budget), and a zero
    # interval is the identity.
    back = integ.flow(jaxff.cr3bp_rhs, jnp.asarray(ours), T, 0.0, MU)
    assert np.max(np.abs(np.asarray(back) - np.asarray(X0))) <= 1e-9
    assert np.array_equal(np.asarray(integ.flow(jaxff.cr3bp_rhs, X0, 1.0, 1.0, MU)), np.asarray(X0))


def test_integrator_flow_adaptive_derivatives_and_failure():
    # Forward-mode derivatives through the adaptive loop (step sizes not differentiated, as
    # in diffrax): the STM over one period against the 42 variational equations integrated
    # by diffrax (independent of jacfwd; ≤ 1e-8 relative to its largest entry, as
    # test_stm_matches_variational_equations), central differences over t = 1 (1e-6
    # relative: truncation and rounding as in test_stm_matches_central_differences), and
    # ∂φ/∂t₁ = f(φ(t₁)) (the last step lands on t₁).
    integ = jaxff.Integrator()
    T = HALO_PERIOD_APPROX
    stm = np.asarray(jax.jacfwd(lambda s: integ.flow(jaxff.cr3bp_rhs, s, 0.0, T, MU))(X0))
    _, phi_ve = jaxff.flow_stm_variational(jaxff.cr3bp_rhs, X0, 0.0, T, MU, rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(stm - np.asarray(phi_ve))) <= 1e-8 * np.max(np.abs(np.asarray(phi_ve)))
    f = lambda s: np.asarray(integ.flow(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU))  # noqa: E731
    h = 1e-6
    fd = np.stack([(f(X0.at[j].add(h)) - f(X0.at[j].add(-h))) / (2 * h) for j in range(6)], 1)
    stm1 = np.asarray(jax.jacfwd(lambda s: integ.flow(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU))(X0))
    assert np.max(np.abs(stm1 - fd)) <= 1e-6 * np.max(np.abs(stm1))
    dt1 = np.asarray(jax.jacfwd(lambda t: integ.flow(jaxff.cr3bp_rhs, X0, 0.0, t, MU))(jnp.asarray(T)))
    assert (
        np.max(np.abs(dt1 - np.asarray(jaxff.cr3bp_rhs(0.0, integ.flow(jaxff.cr3bp_rhs, X0, 0.0, T, MU), MU)))) <= 1e-10
    )
    # max_steps reached: +inf, never an exception or a finite state short of t₁.
    short = jaxff.Integrator(max_steps=5).flow(jaxff.cr3bp_rhs, X0, 0.0, T, MU)
    assert np.all(np.isinf(np.asarray(short)))
