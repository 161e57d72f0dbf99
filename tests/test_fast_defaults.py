"""The fast default of `correct_halo` (issue 19): Newton on fixed Dopri8 steps sized by an
adaptive pass, then the adaptive residual and closure of that answer (adaptive Newton
iterations where the residual is above tol). Checked against the previous default
(`fixed_start=False`: adaptive Newton throughout) on three orbits, with the same status
meaning, under vmap and forward-mode differentiation."""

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


@pytest.mark.parametrize("name", list(CASES))
def test_default_matches_the_adaptive_answer(name):
    # Tolerance 1e-12 on state and period (the issue's): the fixed-step answer's adaptive
    # residual is ≤ tol = 1e-12, so it is the adaptive root up to J⁻¹ × that residual
    # (measured 5e-14 in state and 5e-13 in T for Table 3.3).
    mu, guess, tau, fix = CASES[name]
    new = jaxff.correct_halo(mu, guess, tau, fix=fix)
    old = jaxff.correct_halo(mu, guess, tau, fix=fix, fixed_start=False)
    assert bool(new.converged) and bool(old.converged)
    assert int(new.status) == int(old.status) == Status.CONVERGED
    assert float(jnp.max(jnp.abs(new.state0 - old.state0))) < 1e-12
    assert abs(float(new.period - old.period)) < 1e-12
    # The residual and closure are the adaptive integrator's, as before.
    assert float(new.residual) <= 1e-12
    assert float(new.closure) < 1e-9 and abs(float(new.closure) - float(old.closure)) < 1e-9
    assert np.isfinite(float(new.condition))
    np.testing.assert_allclose(float(new.condition), float(old.condition), rtol=1e-6)


def test_polish_branch_when_the_fixed_answer_is_not_enough():
    # tol = 1e-14: the 40-step answer's adaptive residual (~5e-14) is above it, so adaptive
    # Newton iterations continue from it; the answer is then the adaptive one to 1e-13.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-14, throw=False)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, tol=1e-14, throw=False, fixed_start=False)
    assert int(new.status) == int(old.status)
    assert float(jnp.max(jnp.abs(new.state0 - old.state0))) < 1e-13
    assert abs(float(new.period - old.period)) < 1e-12


def test_not_closed_and_degenerate_meanings_unchanged():
    # A time-dependent field: the symmetric conditions hold, the orbit does not close.
    def forced(t, y, mu):
        return jaxff.cr3bp_rhs(t, y, mu) + jnp.array([0.0, 0.0, 0.0, 1e-6 * jnp.sin(t), 0.0, 0.0])

    kw = dict(fix="x", throw=False, vector_field=forced, args=jnp.asarray(SE))
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, **kw)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, fixed_start=False, **kw)
    assert int(new.status) == int(old.status) == Status.NOT_CLOSED
    assert not bool(new.converged)
    # max_iter = 0: the guess itself, not converged, in both.
    new = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=0, throw=False)
    old = jaxff.correct_halo(SE, TABLE_3_3, 1.53, max_iter=0, throw=False, fixed_start=False)
    assert int(new.status) == int(old.status) != Status.CONVERGED
    np.testing.assert_array_equal(np.asarray(new.state0), np.asarray(old.state0))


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
    d_new = jax.jacfwd(lambda m: jaxff.correct_halo(m, TABLE_3_3, 1.53, throw=False).state0)(jnp.asarray(SE))
    d_old = jax.jacfwd(lambda m: jaxff.correct_halo(m, TABLE_3_3, 1.53, throw=False, fixed_start=False).state0)(
        jnp.asarray(SE)
    )
    assert np.all(np.isfinite(np.asarray(d_new))) and float(jnp.max(jnp.abs(d_old))) > 1e-3
    np.testing.assert_allclose(
        np.asarray(d_new), np.asarray(d_old), rtol=1e-6, atol=1e-9 * float(jnp.max(jnp.abs(d_old)))
    )
