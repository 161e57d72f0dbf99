"""`correct_halo(fixed_start=True)` (issue 19; opt-in while its first call compiles ~2× longer):
Newton on uniform Dopri8 steps sized by an adaptive pass, Jacobians by `jax.jacfwd` through
those steps, then the adaptive residual and closure of the answer. Checked against the
default (`fixed_start=False`: adaptive Newton throughout) on three orbits, with the same
status meaning, under vmap and forward-mode differentiation."""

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
    return {
        "table3.3": (SE, TABLE_3_3, 1.53, "x"),
        "richardson-se-l2": (SE, np.asarray(s_l2), float(t_l2) / 2, "z"),
        "richardson-em-l1": (EM, np.asarray(s_em), float(t_em) / 2, "z"),
    }


CASES = _cases()


def _dist(a, b):
    return float(jnp.max(jnp.abs(a.state0 - b.state0))), abs(float(a.period - b.period))


@pytest.mark.parametrize("name", list(CASES))
def test_default_matches_the_adaptive_answer(name):
    # The adaptive default stops anywhere below tol = 1e-12, so its answer is its own root
    # (its residual's, Newton continued to the noise floor: `root`) only to ~|J⁻¹|·tol:
    # measured up to 3.0e-12 in state and 1.2e-10 in T on these orbits. The fixed-step answer
    # is held to the 1e-12 against that root (measured 1.0e-13 state, 8.6e-13 T), and
    # against the default's answer to the default's own distance from it plus 1e-12.
    mu, guess, tau, fix = CASES[name]
    new = jaxff.correct_halo(mu, guess, tau, fix=fix, fixed_start=True)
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
    assert bool(new.converged) == (float(new.residual) <= 1e-14 and float(new.closure) <= jaxff.CLOSURE_TOL)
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


def test_vmap_matches_the_adaptive_default():
    guesses = jnp.stack([jnp.asarray(TABLE_3_3), jnp.asarray(TABLE_3_3).at[2].add(1e-5)])
    batch = jax.vmap(lambda g: jaxff.correct_halo(SE, g, 1.53, throw=False, fixed_start=True))(guesses)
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
