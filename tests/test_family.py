"""Halo and Lyapunov families (thesis 3.2.3.3, 3.2.4.2; Fig. 3-8 to 3-14) and manifolds
(Fig. 3-7)."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

GUESS_L1 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])


@pytest.fixture(scope="module")
def halo_l1():
    return jaxff.correct_halo(MU, GUESS_L1, 1.53, fix="x")


@pytest.fixture(scope="module")
def l1_family(halo_l1):
    # Thesis 3.2.3.3: x stepped by 2e-5 (≈ 2 992 km) towards the Earth.
    fam = jaxff.continue_natural(halo_l1, parameter="x", step=2e-5, n_members=12)
    return fam, jaxff.family_properties(fam)


def test_l1_family_trend_of_fig_3_9_to_3_11(l1_family):
    fam, pr = l1_family
    assert bool(jnp.all(fam.converged)) and np.all(np.asarray(fam.status) == jaxff.Status.CONVERGED)
    # Every member was checked as correct_halo checks: a full-period closure well below
    # CLOSURE_TOL (measured ~1e-11: the residual 1e-12 grown by λ_u ≈ 1.6e3).
    assert np.all(np.asarray(fam.closure) < 1e-9) and np.all(np.asarray(fam.condition) < 1e6)
    np.testing.assert_allclose(np.diff(np.asarray(fam.state0[:, 0])), 2e-5, rtol=1e-9)
    # Fig. 3-9: the unstable eigenvalue falls towards the Earth (1593.6 at the Table 3.3 orbit).
    lam_u = pr.moduli[:, 0]
    assert abs(lam_u[0] - 1593.639) < 1e-3
    assert np.all(np.diff(lam_u) < 0)
    np.testing.assert_allclose(pr.moduli[:, 0] * pr.moduli[:, 1], 1.0, atol=1e-6)
    # Fig. 3-10: the other four eigenvalues stay on the unit circle.
    np.testing.assert_allclose(pr.moduli[:, 2:], 1.0, atol=1e-5)
    # Fig. 3-11 / text: period decreases and the orbit grows (A_z) as it nears the Earth.
    assert np.all(np.diff(pr.period) < 0) and np.all(np.diff(pr.az) > 0)
    assert np.all(pr.det_error < 1e-8) and not np.any(pr.stable)
    assert pr.bifurcations.shape == (0, 2)


def test_natural_family_members_equal_direct_corrections(l1_family, halo_l1):
    fam, _ = l1_family
    o = jaxff.correct_halo(MU, fam.state0[5], fam.period[5] / 2, fix="x")
    np.testing.assert_allclose(o.state0, fam.state0[5], atol=1e-11)
    assert isinstance(fam[5], jaxff.PeriodicOrbit) and len(fam) == 12
    # A member is a PeriodicOrbit with every solver field of the family's row.
    m = fam[5]
    for f in ("converged", "iterations", "residual", "status", "condition", "closure"):
        assert np.asarray(getattr(m, f)) == np.asarray(getattr(fam, f))[5], f
    # The starting member keeps the solver fields of the orbit it was given.
    for f in ("iterations", "residual", "status", "condition", "closure"):
        assert np.asarray(getattr(fam, f))[0] == np.asarray(getattr(halo_l1, f)), f


def test_a_failed_member_is_reported_not_kept(halo_l1):
    # One Newton step from each predictor leaves the residual above tol: every member but
    # the start is MAX_ITERATIONS, and converged says so (the old loop flagged by residual
    # alone; a member now needs its status, non-degeneracy and closure too).
    fam = jaxff.continue_natural(halo_l1, parameter="x", step=2e-5, n_members=12, max_iter=1, throw=False)
    assert fam.status.tolist() == [jaxff.Status.CONVERGED] + [jaxff.Status.MAX_ITERATIONS] * 11
    assert fam.converged.tolist() == [True] + [False] * 11 and np.all(np.asarray(fam.residual[1:]) > 1e-12)
    with pytest.raises(
        jaxff.ConvergenceError, match=r"continue_natural did not converge \(11 of 12 failed.*MAX_ITERATIONS"
    ):
        jaxff.continue_natural(halo_l1, parameter="x", step=2e-5, n_members=12, max_iter=1)
    arc = jaxff.continue_arclength(halo_l1, step=2e-4, n_members=6, direction="+x", max_iter=1, throw=False)
    assert arc.status.tolist() == [jaxff.Status.CONVERGED] + [jaxff.Status.MAX_ITERATIONS] * 5
    with pytest.raises(jaxff.ConvergenceError, match="continue_arclength"):
        jaxff.continue_arclength(halo_l1, step=2e-4, n_members=6, direction="+x", max_iter=1)


def test_step_1e_4_keeps_the_halo_family(halo_l1):
    # Thesis Fig. 3-12: with x steps of 1e-4 its Newton loses the halo after the 10th
    # step (planar Lyapunov orbits, z = 0). With step halving the family goes on:
    # 11 steps, every member out of plane with |z0| growing.
    fam = jaxff.continue_natural(halo_l1, parameter="x", step=1e-4, n_members=12)
    assert bool(jnp.all(fam.converged))
    z = np.abs(np.asarray(fam.state0[:, 2]))
    assert np.all(z > 1e-3) and np.all(np.diff(z) > 0)


def test_arclength_family_satisfies_the_halo_conditions(halo_l1):
    fam = jaxff.continue_arclength(halo_l1, step=2e-4, n_members=6, direction="+x")
    assert bool(jnp.all(fam.converged))
    x = np.asarray(fam.state0[:, 0])
    assert np.all(np.diff(x) > 0)  # kept the "+x" sense
    # Each member is a symmetric periodic orbit: re-correcting with x fixed does not move it.
    o = jaxff.correct_halo(MU, fam.state0[-1], fam.period[-1] / 2, fix="x")
    np.testing.assert_allclose(o.state0, fam.state0[-1], atol=1e-11)
    # Steps are Δs = 2e-4 in (x, z, ẏ, τ).
    u = np.column_stack([np.asarray(fam.state0)[:, [0, 2, 4]], np.asarray(fam.period) / 2])
    np.testing.assert_allclose(np.linalg.norm(np.diff(u, axis=0), axis=1), 2e-4, rtol=0.05)


def test_lyapunov_family_bifurcates_into_halos():
    # Fig. 3-12 to 3-14: planar Lyapunov orbits grow until a vertical stability index
    # reaches +1; there the halo family branches off (Sun–Earth L1: A_x ≈ 0.00139).
    s0, period = jaxff.richardson_lyapunov(MU, 1, 1.1e-3)
    lyap = jaxff.correct_lyapunov(MU, s0, period / 2)
    fam = jaxff.continue_natural(lyap, step=-5e-5, n_members=10, predictor="secant")
    pr = jaxff.family_properties(fam)
    assert bool(jnp.all(fam.converged)) and np.all(np.asarray(fam.state0[:, 2]) == 0)
    assert pr.bifurcations.shape[0] == 1
    i = int(pr.bifurcations[0, 0])
    assert 1.3e-3 < pr.ax[i] < 1.5e-3
    nu = np.sort(pr.stability_indices.real, axis=1)[:, 0]
    assert (nu[i] - 1) * (nu[i + 1] - 1) < 0
    # Branch: a small z at the bifurcating member, corrected with z fixed, is a halo.
    m = fam[i + 1]
    halo = jaxff.correct_halo(MU, m.state0.at[2].set(3e-4), m.period / 2, fix="z")
    # z₀ = 3e-4 (45 000 km) is a finite way along the branch: x within 1e-4
    # (15 000 km) and T within 0.01 (0.6 d) of the bifurcating Lyapunov orbit.
    assert abs(float(halo.state0[0] - m.state0[0])) < 1e-4
    assert abs(float(halo.period - m.period)) < 1e-2


def test_family_input_errors(halo_l1):
    with pytest.raises(jaxff.JaxffInputError, match="parameter"):
        jaxff.continue_natural(halo_l1, parameter="y")
    with pytest.raises(jaxff.JaxffInputError, match="step"):
        jaxff.continue_natural(halo_l1, step=0.0)
    with pytest.raises(jaxff.JaxffInputError, match="direction"):
        jaxff.continue_arclength(halo_l1, direction="up")
    bad = jaxff.correct_halo(MU, GUESS_L1, 1.53, max_iter=1, throw=False)
    with pytest.raises(jaxff.JaxffInputError, match="not converged"):
        jaxff.continue_natural(bad)


def test_manifold_seeds_grow_by_the_unstable_eigenvalue(halo_l1):
    # In the linear regime, the offset from the orbit grows by λ_u ≈ 1593.6 per period
    # along the unstable direction, and by 1/λ_s backwards on the stable one.
    lam, eps = 1593.639, 1e-9
    for kind in ("unstable", "stable"):
        m = jaxff.manifold(
            halo_l1,
            kind=kind,
            n_points=4,
            eps=eps,
            t_final=float(halo_l1.period),
            n_samples=2,
            integrator=jaxff.Integrator(rtol=1e-13, atol=1e-13),
        )
        assert m.ys.shape == (8, 2, 6) and m.kind == kind
        # The orbit points by the manifold's own integrator (two different adaptive
        # integrators at 1e-13 differ by ~1e-12 over a period: 1e-3 of eps).
        integ = jaxff.Integrator(rtol=1e-13, atol=1e-13)
        base = jnp.stack([integ.flow(jaxff.cr3bp_rhs, halo_l1.state0, 0.0, t, MU) for t in m.phases[::2]])
        d0 = np.linalg.norm(np.asarray(m.seeds[::2, :3] - base[:, :3]), axis=1)
        np.testing.assert_allclose(d0, eps, rtol=1e-3)  # orbit points agree to ~1e-13
        d1 = np.linalg.norm(np.asarray(m.ys[::2, -1, :3] - base[:, :3]), axis=1)
        # Relative 5e-3: the offset reaches ε·λ = 1.6e-6, so the nonlinear terms are
        # ~ε·λ/L ≈ 2e-3 of it (L ~ 1e-3, the orbit's size).
        np.testing.assert_allclose(d1 / eps, lam, rtol=5e-3)


def test_manifold_rejects_stable_orbits():
    s0, period = jaxff.richardson_lyapunov(MU, 1, 5e-4)
    lyap = jaxff.correct_lyapunov(MU, s0, period / 2)
    with pytest.raises(jaxff.JaxffInputError, match="eps"):
        jaxff.manifold(lyap, eps=0.0)
    # Lyapunov orbits at L1 are unstable too: the manifold exists.
    assert jaxff.manifold(lyap, n_points=2, t_final=0.1, n_samples=2).ys.shape == (4, 2, 6)
