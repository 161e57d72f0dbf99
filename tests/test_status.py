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


def test_integration_failure_is_an_error_or_a_status_never_a_short_trajectory():
    x0 = GUESS.at[2].set(-0.0015437)
    with pytest.raises(Exception, match="max_steps|maximum number of"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 3.0, MU, max_steps=5)
    traj = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 3.0, MU, max_steps=5, throw=False, ts=jnp.linspace(0, 3, 4))
    assert not bool(traj.successful)
    assert not np.all(np.isfinite(np.asarray(traj.ys)[-1]))  # unreached samples are not finite: no silent truncation
