"""Solver status as data and integration failures (issue 9)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import ConvergenceError, Status
from jaxff._status import solver_status

MU = jaxff.SUN_EARTH_THESIS.mu
GUESS = jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])


def test_status_codes_of_a_halo_correction():
    ok = jaxff.correct_halo(MU, GUESS, 1.53, fix="x")
    assert int(ok.status) == Status.CONVERGED and 1e2 < float(ok.condition) < 1e5  # well-conditioned 3×3
    short = jaxff.correct_halo(MU, GUESS, 1.53, fix="x", max_iter=1, throw=False)
    assert int(short.status) == Status.MAX_ITERATIONS and not bool(short.converged)
    with pytest.raises(ConvergenceError, match=r"MAX_ITERATIONS.*residual.*after 1 of 1 iterations"):
        jaxff.correct_halo(MU, GUESS, 1.53, fix="x", max_iter=1)


def test_solver_status_rules_and_vmap():
    codes = jax.vmap(solver_status)(
        jnp.array([True, False, False, True]),
        jnp.array([1e-14, 1e-3, jnp.nan, 1e-14]),
        jnp.array([10.0, 10.0, 10.0, 1e13]),
    )
    assert codes.tolist() == [Status.CONVERGED, Status.MAX_ITERATIONS, Status.NONFINITE, Status.ILL_CONDITIONED]


def test_batched_optics_reports_status_per_deputy():
    chief = jaxff.Chief.from_orbit(jaxff.correct_halo(MU, GUESS, 1.53, fix="x"))
    offs = jaxff.formation_offset(1.0 / 1.496e8, jnp.radians(jnp.array([0.0, 60.0])), 0.0)
    d = jaxff.optics(chief, offs, max_iter=0, throw=False)  # no step taken: not converged
    assert d.status.shape == (2,) and np.all(np.asarray(d.status) == Status.MAX_ITERATIONS)


def test_optics_that_cannot_converge_returns_max_iterations_or_raises():
    # The Table 4.1 deputy from the chief's velocity needs two Newton steps to reach 1e-13
    # (tests/test_formation_ch4.py): with max_iter = 0 or 1 it cannot converge.
    import equinox as eqx

    chief = jaxff.Chief.from_orbit(jaxff.correct_halo(MU, GUESS, 1.53, fix="x"))
    off = jaxff.formation_offset(1.0 / 1.496e8, jnp.radians(-30.0), jnp.radians(90.0))
    for n in (0, 1):
        d = jaxff.optics(chief, off, max_iter=n, throw=False)
        assert int(d.status) == Status.MAX_ITERATIONS and not bool(d.converged), n
        assert int(d.iterations) == n and float(d.residual) > 1e-13 and np.isfinite(float(d.condition))
    with pytest.raises(ConvergenceError, match=r"optics did not converge: MAX_ITERATIONS.*after 1 of 1 iterations"):
        jaxff.optics(chief, off, max_iter=1)
    # Under jit the status is data (throw=False) or a compiled-in check (throw=True).
    quiet = eqx.filter_jit(lambda c, o: jaxff.optics(c, o, max_iter=1, throw=False))(chief, off)
    assert int(quiet.status) == Status.MAX_ITERATIONS
    loud = eqx.filter_jit(lambda c, o: jaxff.optics(c, o, max_iter=1).state0)
    with pytest.raises(eqx.EquinoxRuntimeError, match="optics did not converge: MAX_ITERATIONS"):
        jax.block_until_ready(loud(chief, off))
    ok = eqx.filter_jit(lambda c, o: jaxff.optics(c, o).state0)(chief, off)  # converges: no error
    np.testing.assert_array_equal(ok, jaxff.optics(chief, off).state0)


def test_integration_failure_is_an_error_or_a_status_never_a_short_trajectory():
    x0 = GUESS.at[2].set(-0.0015437)
    with pytest.raises(Exception, match="max_steps|maximum number of"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 3.0, MU, max_steps=5)
    traj = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 3.0, MU, max_steps=5, throw=False, ts=jnp.linspace(0, 3, 4))
    assert not bool(traj.successful)
    assert not np.all(np.isfinite(np.asarray(traj.ys)[-1]))  # unreached samples are not finite: no silent truncation
