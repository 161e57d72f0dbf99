"""`correct_halo`'s default fixed-step start (issue 19; `fixed_start=True`): Newton on uniform
Dopri8 steps sized by an adaptive pass, Jacobians by `jax.jacfwd` through those steps, then the
adaptive Newton from there (usually one step; the fallback where the uniform steps were too
coarse) and an adaptive closure.
Checked against the previous default (`fixed_start=False`: adaptive Newton throughout) on
seven orbits (Sun–Earth L1/L2, Earth–Moon L1/L2 halos, fix x and z, an NRHO, a planar Lyapunov orbit),
with the same status meaning, under jit, vmap and forward-mode differentiation, and in
`halo_family_richardson`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import Status

SE = jaxff.SUN_EARTH_THESIS.mu
EM = jaxff.EARTH_MOON.mu
TABLE_3_3 = np.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])


def _cases():
    s_l2, t_l2 = jaxff.richardson_halo(SE, 2, 110_000.0 / 149_597_870.7)
    s_em, t_em = jaxff.richardson_halo(EM, 1, 0.05)
    s_em2, t_em2 = jaxff.richardson_halo(EM, 2, 0.03)
    s_ly, t_ly = jaxff.richardson_lyapunov(SE, 1, 5e-4)
    return {
        "table3.3": (SE, TABLE_3_3, 1.53, "x"),
        "richardson-se-l2": (SE, np.asarray(s_l2), float(t_l2) / 2, "z"),
        "richardson-em-l1": (EM, np.asarray(s_em), float(t_em) / 2, "z"),
        "richardson-em-l1-fix-x": (EM, np.asarray(s_em), float(t_em) / 2, "x"),
        "richardson-em-l2": (EM, np.asarray(s_em2), float(t_em2) / 2, "z"),
        # Planar (z = ż = 0 stays so): the 3×3 solve is regular away from the bifurcation.
        "lyapunov-se-l1": (SE, np.asarray(s_ly), float(t_ly) / 2, "x"),
        # An Earth–Moon L2 NRHO (tests/test_to_ephemeris.py's seed): the adaptive steps crowd
        # into perilune, 1.5 × N uniform ones leave the adaptive residual at ~7e-5, and the
        # adaptive phase (the fallback) converges from there.
        "nrho-em-l2": (EM, np.array([1.02134, 0.0, -0.18162, 0.0, -0.10176, 0.0]), 1.50206 / 2, "x"),
    }


CASES = _cases()


def _dist(a, b):
    return float(jnp.max(jnp.abs(a.state0 - b.state0))), abs(float(a.period - b.period))


@pytest.mark.parametrize("name", list(CASES))
def test_default_matches_the_adaptive_answer(name):
    # The adaptive default stops anywhere below tol = 1e-12, so its answer is its own root
    # (its residual's, Newton continued to the noise floor: `root`) only to ~|J⁻¹|·tol:
    # measured up to 3.0e-12 in state and 1.2e-10 in T on these orbits. The fixed-step answer
    # (the default call) is held to the 1e-12 against that root (measured ≤ 6e-15 in
    # state, ≤ 1.5e-13 in T: it ends with the adaptive Newton's step from ~1e-9; a version that
    # ended on uniform steps missed the NRHO by 7e-5), and against the previous default's answer
    # to that one's own distance from it plus 1e-12.
    mu, guess, tau, fix = CASES[name]
    new = jaxff.correct_halo(mu, guess, tau, fix=fix)
    old = jaxff.correct_halo(mu, guess, tau, fix=fix, fixed_start=False)
    root = jaxff.correct_halo(
        mu, old.state0, old.period / 2, fix=fix, fixed_start=False, tol=1e-16, max_iter=2, throw=False
    )
    assert bool(new.converged) and bool(old.converged)
    assert int(new.status) == int(old.status) == Status.CONVERGED
    assert float(root.residual) < 1e-13
    d_new, d_old = _dist(new, root), _dist(old, root)
    assert d_new[0] < 1e-12 and d_new[1] < 1e-12
    d = _dist(new, old)
    assert d[0] < d_old[0] + 1e-12 and d[1] < d_old[1] + 1e-12
    # The residual and closure are the adaptive integrator's, as before.
    assert float(new.residual) <= 1e-12
    assert float(new.closure) < 1e-9 and abs(float(new.closure) - float(old.closure)) < 1e-9
    # The Jacobian is forward-mode through the uniform steps: its condition number equals
    # the adaptive one's to 1e-8 relative (both exact derivatives of discrete flows accurate
    # to ~1e-13; a central-difference Jacobian differed by 2e-7–5e-6 on these orbits).
    assert np.isfinite(float(new.condition))
    np.testing.assert_allclose(float(new.condition), float(old.condition), rtol=1e-8)


@pytest.mark.parametrize("name", ["table3.3", "richardson-em-l1"])
def test_residual_and_closure_are_the_adaptive_integrators(name):
    # An independent adaptive propagation of the answer (the correction's integrator, called
    # on its own) gives the reported residual at T/2 and closure at T: the residual to 1e-14
    # absolute (the same steps, rounding: measured 6e-15; it is 4e-14–2e-13 itself), the
    # closure to 1e-11 (legs [0, τ], [τ, 2τ] against one [0, T] solve).
    mu, guess, tau, fix = CASES[name]
    new = jaxff.correct_halo(mu, guess, tau, fix=fix, fixed_start=True)
    integ = jaxff.periodic._correct.CORRECTION_INTEGRATOR
    xh = integ.flow(jaxff.cr3bp_rhs, new.state0, 0.0, new.period / 2, jnp.asarray(mu))
    assert abs(float(jnp.max(jnp.abs(xh[jnp.array([3, 5, 1])]))) - float(new.residual)) < 1e-14
    xt = integ.flow(jaxff.cr3bp_rhs, new.state0, 0.0, new.period, jnp.asarray(mu))
    assert abs(float(jnp.max(jnp.abs(xt - new.state0))) - float(new.closure)) < 1e-11


def test_tight_tol_status_is_the_adaptive_residuals():
    # tol = 1e-14, at the adaptive residual's noise floor: the fixed-step answer's adaptive
    # residual decides, so `converged` holds only where that residual is <= tol, and the
    # answer is the adaptive one to 1e-13 (state) / 1e-12 (period) either way.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-14, throw=False, fixed_start=True)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-14, throw=False, fixed_start=False)
    assert bool(new.converged) == (
        float(new.residual) <= 1e-14 and float(new.closure) <= jaxff.periodic._correct.CLOSURE_TOL
    )
    assert float(jnp.max(jnp.abs(new.state0 - old.state0))) < 1e-13
    assert abs(float(new.period - old.period)) < 1e-12


def test_not_closed_and_degenerate_meanings_unchanged():
    # A time-dependent field: the symmetric conditions hold, the orbit does not close.
    def forced(t, y, mu):
        return jaxff.cr3bp_rhs(t, y, mu) + jnp.array([0.0, 0.0, 0.0, 1e-6 * jnp.sin(t), 0.0, 0.0])

    kw = dict(fix="x", throw=False, vector_field=forced, args=jnp.asarray(SE))
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, fixed_start=True, **kw)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, fixed_start=False, **kw)
    assert int(new.status) == int(old.status) == Status.NOT_CLOSED
    assert not bool(new.converged)
    # max_iter = 0: the guess itself, not converged, in both.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=0, throw=False, fixed_start=True)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=0, throw=False, fixed_start=False)
    assert int(new.status) == int(old.status) != Status.CONVERGED
    np.testing.assert_array_equal(np.asarray(new.state0), np.asarray(old.state0))


def test_fixed_start_true_is_the_default():
    a = jaxff.correct_halo(SE, TABLE_3_3, 1.53)
    b = jaxff.correct_halo(SE, TABLE_3_3, 1.53, fixed_start=True)
    np.testing.assert_array_equal(np.asarray(a.state0), np.asarray(b.state0))
    assert float(a.period) == float(b.period) and int(a.iterations) == int(b.iterations)


def test_iteration_limit_and_too_few_steps_are_not_converged():
    # max_iter = 3: Table 3.3 needs 7 uniform-step iterations, so that phase uses the limit up
    # and the adaptive phase only evaluates its start: MAX_ITERATIONS, as the adaptive Newton's
    # at the same limit, with the iterations counted across the phases.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=3, throw=False)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=3, throw=False, fixed_start=False)
    assert int(new.status) == int(old.status) == Status.MAX_ITERATIONS
    assert not bool(new.converged) and int(new.iterations) == 3
    with pytest.raises(jaxff.ConvergenceError, match="MAX_ITERATIONS"):
        jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=3)

    # tol = 1e-16, below the adaptive residual's noise floor (~1e-14): no phase reaches it,
    # the iteration limit ends the solve, not converged, as the adaptive Newton's.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-16, max_iter=12, throw=False)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-16, max_iter=12, throw=False, fixed_start=False)
    assert int(new.status) == int(old.status) == Status.MAX_ITERATIONS and not bool(new.converged)


def test_closure_legs_under_a_small_step_limit():
    # A step limit of 25: the closure here is two adaptive legs, [0, τ] in the residual and
    # [τ, 2τ], of ~20 steps each, so the answer converges; the adaptive Newton's single [0, 2τ]
    # closure needs 40 > 25 steps and ends NOT_CLOSED there. (The fallback itself, the
    # adaptive Newton going on where the uniform steps were too coarse, is the NRHO case.)
    few = jaxff.Integrator(max_steps=25)
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, integrator=few, throw=False)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, integrator=few, throw=False, fixed_start=False)
    ref = jaxff.correct_halo(SE, TABLE_3_3, 1.53)
    assert int(new.status) == Status.CONVERGED and float(new.residual) <= 1e-12
    assert int(old.status) == Status.NOT_CLOSED and not bool(old.converged)
    # The same orbit as without the limit, to the adaptive Newton's own spread below tol.
    assert float(jnp.max(jnp.abs(new.state0 - ref.state0))) < 1e-11


def test_jit_matches_eager():
    # Inside an outer jit (traced guess and half period) the same solve runs: equal to the
    # eager call to rounding. XLA fuses the outer program differently, so the fixed-step
    # residual differs in its last bits and the answer by |J⁻¹| times that (measured 1.5e-15
    # in state): bounds 1e-13 in state, 1e-12 in T, ~100× the rounding, far below the 1e-12
    # agreement the answers are held to above.
    f = jax.jit(lambda g, tau: jaxff.correct_halo(SE, g, tau, throw=False))
    a = f(jnp.asarray(TABLE_3_3), jnp.asarray(1.53))
    b = jaxff.correct_halo(SE, TABLE_3_3, 1.53)
    assert bool(a.converged) and int(a.status) == int(b.status) and int(a.iterations) == int(b.iterations)
    assert float(jnp.max(jnp.abs(a.state0 - b.state0))) < 1e-13 and abs(float(a.period - b.period)) < 1e-12


def test_family_members_match_the_adaptive_corrections():
    # halo_family_richardson corrects its members with the same fixed-step start under vmap;
    # each member is held to 1e-12 of its adaptive residual's root (as above), and is the
    # single correct_halo call on its guess to 1e-14 (the same solve, batched).
    azs = jnp.array([0.01, 0.03, 0.05])
    integ = jaxff.Integrator()  # the family's default integrator
    fam = jaxff.halo_family_richardson(EM, 1, azs)
    assert bool(jnp.all(fam.converged))
    for i in range(len(azs)):
        s0, t = jaxff.richardson_halo(EM, 1, azs[i])
        one = jaxff.correct_halo(EM, s0, t / 2, fix="z", integrator=integ)
        old = jaxff.correct_halo(EM, s0, t / 2, fix="z", integrator=integ, fixed_start=False)
        root = jaxff.correct_halo(
            EM,
            old.state0,
            old.period / 2,
            fix="z",
            integrator=integ,
            fixed_start=False,
            tol=1e-16,
            max_iter=2,
            throw=False,
        )
        assert float(jnp.max(jnp.abs(fam.state0[i] - root.state0))) < 1e-12
        assert abs(float(fam.period[i] - root.period)) < 1e-12
        assert float(jnp.max(jnp.abs(fam.state0[i] - one.state0))) < 1e-14
        assert abs(float(fam.period[i] - one.period)) < 1e-14


def test_vmap_matches_the_adaptive_default():
    guesses = jnp.stack([jnp.asarray(TABLE_3_3), jnp.asarray(TABLE_3_3).at[2].add(1e-5)])
    batch = jax.vmap(lambda g: jaxff.correct_halo(SE, g, 1.53, throw=False))(guesses)
    for i in range(2):
        one = jaxff.correct_halo(SE, guesses[i], 1.53, fixed_start=False)
        assert float(jnp.max(jnp.abs(batch.state0[i] - one.state0))) < 1e-12
        assert bool(batch.converged[i])


@pytest.mark.slow  # ~45 s: the JVP of both corrections compiles
def test_jacfwd_matches_the_adaptive_default():
    # d(state0)/dμ by the implicit function theorem: the fixed-step root's derivative
    # equals the adaptive one's to 1e-6 relative (both ~1e0–1e2; the residuals' Jacobians
    # differ by the fixed steps' discretisation error, ~1e-13 relative).
    d_new = jax.jacfwd(lambda m: jaxff.correct_halo(m, TABLE_3_3, 1.53, throw=False, fixed_start=True).state0)(
        jnp.asarray(SE)
    )
    d_old = jax.jacfwd(lambda m: jaxff.correct_halo(m, TABLE_3_3, 1.53, throw=False, fixed_start=False).state0)(
        jnp.asarray(SE)
    )
    assert np.all(np.isfinite(np.asarray(d_new))) and float(jnp.max(jnp.abs(d_old))) > 1e-3
    np.testing.assert_allclose(
        np.asarray(d_new), np.asarray(d_old), rtol=1e-6, atol=1e-9 * float(jnp.max(jnp.abs(d_old)))
    )
