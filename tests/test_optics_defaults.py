"""Issue 19 (fast by default): the single-deputy `optics` default (chord steps with one
autodiff Jacobian, Newton where they stall) against the previous default, Newton throughout
(`method="newton"`), on the Table 4.1 chief.

Tolerance rule used below: both answers meet the same residual test max|F| ≤ tol
(F the return residual, eq. 4-18), so their velocities differ by at most
‖Φ_rv⁻¹‖₂ · (|F_chord| + |F_newton|) · √3 (max-norm to 2-norm), to first order; the tests
assert that bound with a factor 2 of slack for the second-order terms.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU
from scipy.integrate import solve_ivp

import jaxff

KM = jaxff.SUN_EARTH_THESIS.length_km
CHIEF_L1 = jnp.array([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0])  # Table 4.1


@pytest.fixture(scope="module")
def chief():
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, CHIEF_L1, 1.53, fix="z"))


def _offset(rho_km):
    return jaxff.formation_offset(rho_km / KM, math.radians(-30.0), math.radians(90.0))


def _bound(chief, new, old):
    # First-order velocity difference allowed by the two residuals (module docstring).
    rv = np.asarray(chief.stm)
    inv = np.linalg.norm(np.linalg.inv(rv[:3, 3:]), 2)
    return 2.0 * math.sqrt(3.0) * inv * (float(new.residual) + float(old.residual))


def _scipy_return(chief, state0):
    # Independent propagation (scipy DOP853, rtol = atol = 1e-13) of the deputy over one period.
    def f(t, s):
        x, y, z, vx, vy, vz = s
        r1 = math.sqrt((x + MU) ** 2 + y * y + z * z) ** 3
        r2 = math.sqrt((x - 1 + MU) ** 2 + y * y + z * z) ** 3
        ax = 2 * vy + x - (1 - MU) * (x + MU) / r1 - MU * (x - 1 + MU) / r2
        ay = -2 * vx + y - (1 - MU) * y / r1 - MU * y / r2
        az = -(1 - MU) * z / r1 - MU * z / r2
        return [vx, vy, vz, ax, ay, az]

    s0 = np.asarray(state0)
    sol = solve_ivp(f, (0.0, float(chief.period)), s0, method="DOP853", rtol=1e-13, atol=1e-13)
    return np.max(np.abs(sol.y[:3, -1] - s0[:3]))


@pytest.mark.parametrize("rho_km", [1.0, 100.0])
def test_chord_default_matches_the_newton_default(chief, rho_km):
    stm_chief = chief.with_stm()
    off = _offset(rho_km)
    new = jaxff.optics(chief, off)
    old = jaxff.optics(chief, off, method="newton")
    assert bool(new.converged) and bool(old.converged)
    # `converged` means what it meant: the residual test at the same tolerance (1e-13 here,
    # below OPTICS_RTOL·|offset| for ρ ≥ 1 km).
    assert float(new.residual) <= 1e-13
    dv = float(jnp.max(jnp.abs(new.state0 - old.state0)))
    assert dv <= _bound(stm_chief, new, old), (dv, _bound(stm_chief, new, old))
    # Condition number: the chord Jacobian's, Φ_rv at the first guess, O(|v* − v0|) from the answer's.
    assert abs(float(new.condition) / float(old.condition) - 1) < 0.1
    if rho_km == 1.0:
        # 1 km: two chord steps, the same count as Newton's two steps.
        assert int(new.iterations) == int(old.iterations) == 2
        # Independent check: scipy (DOP853 at 1e-13) returns the deputy to its start to
        # its own global error over one period (measured 1.2e-11), and the two answers'
        # scipy returns agree far below that (they differ by ~1e-14 in velocity).
        r_new, r_old = _scipy_return(chief, new.state0), _scipy_return(chief, old.state0)
        assert r_new < 5e-11
        assert abs(r_new - r_old) < 1e-12


def test_chord_with_the_chief_stm(chief):
    # A chief with its monodromy: chord steps with the chief's Φ_rv(T), no tangents.
    c = chief.with_stm()
    off = _offset(1.0)
    new = jaxff.optics(c, off)
    old = jaxff.optics(c, off, method="newton")
    assert bool(new.converged) and int(new.iterations) == 1 == int(old.iterations)
    assert float(jnp.max(jnp.abs(new.state0 - old.state0))) <= _bound(c, new, old)


def test_stalled_chord_goes_on_by_newton(chief):
    # 10 000 km: the chord steps stall at once (contraction ~ O(ρ) is > 1 from the chief's
    # velocity), so the default is Newton from the first guess: the previous answer exactly.
    off = _offset(10_000.0)
    new = jaxff.optics(chief, off, throw=False)
    old = jaxff.optics(chief, off, method="newton", throw=False)
    assert int(new.status) == int(old.status) == int(jaxff.Status.CONVERGED)
    np.testing.assert_allclose(np.asarray(new.state0), np.asarray(old.state0), rtol=0, atol=1e-15)
    assert int(new.iterations) >= int(old.iterations)


def test_iteration_limits_and_the_chief_itself(chief):
    off = _offset(1.0)
    for it in (0, 1):
        new = jaxff.optics(chief, off, max_iter=it, throw=False)
        old = jaxff.optics(chief, off, max_iter=it, method="newton", throw=False)
        assert int(new.status) == int(old.status) == int(jaxff.Status.MAX_ITERATIONS)
        assert int(new.iterations) == int(old.iterations) == it
        np.testing.assert_allclose(float(new.residual), float(old.residual), rtol=1e-3)
    # A zero offset corrects the chief itself (Table 4.1): the same converged state.
    new = jaxff.optics(chief, jnp.zeros(3))
    old = jaxff.optics(chief, jnp.zeros(3), method="newton")
    assert bool(new.converged) and bool(old.converged)
    assert float(jnp.max(jnp.abs(new.state0 - old.state0))) <= _bound(chief.with_stm(), new, old)
    with pytest.raises(jaxff.JaxffInputError, match="method"):
        jaxff.optics(chief, off, method="broyden")


def test_jacfwd_through_optics_is_unchanged(chief):
    # The derivative rule is the previous one (implicit function theorem at Newton's answer).
    off = _offset(1.0)
    f = lambda m: lambda o: jaxff.optics(chief, o, method=m, throw=False).state0[3:]  # noqa: E731
    new = np.asarray(jax.jacfwd(f("chord"))(off))
    old = np.asarray(jax.jacfwd(f("newton"))(off))
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-9 * np.max(np.abs(old)))


def test_a_batch_takes_the_same_chord_steps(chief):
    # Under vmap the chord solve's branch runs both sides; each lane still converges by the
    # same residual test, within the module's bound of the previous (Newton) batch, and
    # equal to the single-deputy calls to vmap's rounding (1e-15 measured for Newton batches).
    c = chief.with_stm()
    offs = jaxff.formation_offset(1.0 / KM, np.radians([-30.0, 45.0, 100.0]), np.radians([90.0, 0.0, 20.0]))
    new = jaxff.optics(chief, offs)
    old = jaxff.optics(chief, offs, method="newton")
    assert np.all(np.asarray(new.converged))
    for k in range(3):
        one = jaxff.optics(chief, offs[k])
        dv = float(jnp.max(jnp.abs(new.state0[k] - old.state0[k])))
        assert dv <= 2.0 * math.sqrt(3.0) * np.linalg.norm(np.linalg.inv(np.asarray(c.stm)[:3, 3:]), 2) * (
            float(new.residual[k]) + float(old.residual[k])
        )
        np.testing.assert_allclose(np.asarray(new.state0[k]), np.asarray(one.state0), rtol=0, atol=1e-14)
