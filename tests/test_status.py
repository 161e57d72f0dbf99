"""Solver status as data and integration failures (issue 9)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import ConvergenceError, Status
from jaxff._status import solver_status
from jaxff.periodic._correct import DEGENERATE_FRACTION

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


# Real solves that end in each failure status (issue 16): throw=False returns the status,
# throw=True raises a ConvergenceError naming it.

EM_MU = 1.215058560962404e-02  # Earth–Moon


def _reaches(call, code):
    o = call(throw=False)
    assert int(o.status) == code and not bool(o.converged), Status(int(o.status)).name
    with pytest.raises(ConvergenceError, match=code.name):
        call(throw=True)
    return o


def test_max_iterations_under_jit():
    # throw=True under eqx.filter_jit: the check is compiled in (eqx.error_if) and raises
    # when run; throw=False under jit returns the status.
    with pytest.raises(eqx.EquinoxRuntimeError, match="MAX_ITERATIONS"):
        eqx.filter_jit(lambda g: jaxff.correct_halo(MU, g, 1.53, max_iter=1))(GUESS)
    o = eqx.filter_jit(lambda g: jaxff.correct_halo(MU, g, 1.53, max_iter=1, throw=False))(GUESS)
    assert int(o.status) == Status.MAX_ITERATIONS
    ok = eqx.filter_jit(lambda g: jaxff.correct_halo(MU, g, 1.53))(GUESS)  # a converged solve passes the check
    assert int(ok.status) == Status.CONVERGED


def test_degenerate_earth_moon_snippet_of_issue_16():
    # The issue's snippet: Earth–Moon L2, Richardson A_z = 0.12, z fixed. The third-order
    # guess is poor there (A_z/γ₂ ≈ 0.7) and Newton drives τ down; the old corrector
    # returned τ → 0 (period −1.7e-15) as converged. Now the iterates stop at the τ bound
    # (DEGENERATE_FRACTION of the guess) and the answer is DEGENERATE.
    s0, t = jaxff.richardson_halo(EM_MU, 2, 0.12)
    o = _reaches(lambda throw: jaxff.correct_halo(EM_MU, s0, t / 2, fix="z", throw=throw), Status.DEGENERATE)
    assert float(o.period) <= DEGENERATE_FRACTION * float(t) * (1 + 1e-12)
    fam = jaxff.halo_family_richardson(EM_MU, 2, jnp.array([0.05, 0.08, 0.12]), throw=False)
    assert fam.status.tolist() == [Status.CONVERGED, Status.CONVERGED, Status.DEGENERATE]
    # The two converged members are real orbits: period near the guess's and closed.
    assert np.all(np.asarray(fam.period[:2]) > 3.0) and np.all(np.asarray(fam.closure[:2]) < 1e-10)
    with pytest.raises(ConvergenceError, match=r"DEGENERATE.*failed members \[2\]"):
        jaxff.halo_family_richardson(EM_MU, 2, jnp.array([0.05, 0.08, 0.12]))


def test_not_closed_in_a_non_autonomous_field():
    # The symmetric half-period conditions do not make an orbit periodic in the disturbed
    # model by Julian date (SRP and planets, thesis 3.3): the correction meets its residual,
    # but the full-period propagation misses its start by ~4e-4 (66 000 km) ≫ CLOSURE_TOL.
    from jaxff.ephemeris import julian_date
    from jaxff.perturbations import SRP, THESIS_P_L1, DisturbedModel, disturbed_rhs

    guess = jnp.array([0.9919754554386, 0, -0.001885431277, 0, -0.01097102715, 0])  # Table 3.7
    o = jaxff.correct_halo(MU, guess, 1.53)
    model = DisturbedModel(julian_date(2018, 6, 1, 12), srp=SRP(pressure_n_m2=THESIS_P_L1))
    d = _reaches(
        lambda throw: jaxff.correct_halo(
            MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=model, throw=throw
        ),
        Status.NOT_CLOSED,
    )
    assert float(d.residual) <= 1e-12 and float(d.closure) > 1e-5


def test_nonfinite_when_the_integration_fails():
    # Five adaptive steps cannot cover T/2: the integration fails, its result is inf and
    # the solve reports NONFINITE instead of raising diffrax's max-steps error.
    o = _reaches(
        lambda throw: jaxff.correct_halo(MU, GUESS, 1.53, integrator=jaxff.Integrator(max_steps=5), throw=throw),
        Status.NONFINITE,
    )
    assert not np.isfinite(float(o.residual))


def test_ill_conditioned_planar_orbit_with_z_fixed():
    # A planar Lyapunov orbit corrected with z fixed at 0: ż(τ) ≡ 0 in the plane, so a row
    # of the 3×3 Jacobian vanishes (and the family direction is free): condition = inf.
    s0, t = jaxff.richardson_lyapunov(MU, 1, 5e-4)
    ly = jaxff.correct_lyapunov(MU, s0, t / 2)
    o = _reaches(
        lambda throw: jaxff.correct_halo(MU, ly.state0, ly.period / 2, fix="z", throw=throw), Status.ILL_CONDITIONED
    )
    assert float(o.residual) <= 1e-12 and not float(o.condition) < 1e12
