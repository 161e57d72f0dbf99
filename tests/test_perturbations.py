"""Thesis 3.3: SRP, planetary attraction, the disturbed field, Table 3.7 and orbit keeping."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU
from scipy.integrate import solve_ivp

import jaxff
from jaxff import ConvergenceError, Status
from jaxff.ephemeris import DE421, julian_date
from jaxff.perturbations import (
    SRP,
    THESIS_P_L1,
    THESIS_P_L2,
    DisturbedModel,
    disturbance_accelerations,
    disturbed_rhs,
    jacobi_band_exit,
    keep_halo,
    planet_accelerations,
    srp_pressure,
    thesis_cr,
)

SYS = jaxff.SUN_EARTH_THESIS
ACC = SYS.length_km * 1e3 / SYS.time_s**2  # m/s² per nondimensional unit
VEL = SYS.length_km * 1e3 / SYS.time_s  # m/s per unit
EPOCH_3_7 = julian_date(2018, 6, 1, 12)
X_3_7 = 0.9919754554386


def test_srp_pressure_and_the_thesis_cr():
    # 3.3.1.1: P = L/(4π r² c) at the Sun–L1 and Sun–L2 distances: 4.63267e-6 and 4.45054e-6 N/m².
    L = np.asarray(jaxff.libration_points(MU))
    for i, printed in [(0, THESIS_P_L1), (1, THESIS_P_L2)]:
        r_m = (L[i, 0] + MU) * SYS.length_km * 1e3
        assert abs(float(srp_pressure(r_m)) / printed - 1) < 2e-4
    # The quoted mean a_x = 7.5996e-8 m/s² with S/m = 30/1800 needs C_R = 0.98426.
    assert abs(thesis_cr() - 0.98426) < 1e-5
    with pytest.raises(jaxff.JaxffInputError, match="mass"):
        SRP(mass_kg=0.0)


@pytest.fixture(scope="module")
def l1_state():
    guess = jnp.array([X_3_7, 0, -0.001885431277, 0, -0.01097102715, 0])
    return jaxff.correct_halo(MU, guess, 1.53)


THESIS_L1 = DisturbedModel(EPOCH_3_7, srp=SRP(pressure_n_m2=THESIS_P_L1), printed_sign=True)


@pytest.fixture(scope="module")
def disturbed_l1(l1_state):
    # Table 3.7's disturbed design: the symmetric correction in the thesis's model. It is not
    # a periodic orbit (test_table_3_7_disturbed_needs_the_printed_sign), so throw=False.
    o = l1_state
    return jaxff.correct_halo(MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=THESIS_L1, throw=False)


def _scipy_flow(model, x0, t0, t1):
    """Independent propagation of the disturbed model: scipy's DOP853 at rtol 1e-12 on the
    (jitted) vector field; only disturbed_rhs is shared with jaxff."""
    f = jax.jit(lambda t, y: disturbed_rhs(t, y, model))
    sol = solve_ivp(
        lambda t, y: np.asarray(f(t, y)), (t0, t1), np.asarray(x0, float), method="DOP853", rtol=1e-12, atol=1e-13
    )
    assert sol.success
    return sol.y[:, -1]


def test_planet_acceleration_orders_at_l1():
    # Fig. 3-30 to 3-36 (12 years from 1 June 2012, spacecraft at L1): maxima of the
    # direct attraction, thesis orders Mercury 3.5e-9, Venus 2e-7, Mars 1e-8,
    # Jupiter 3e-7, Saturn 2e-8, Uranus/Neptune 3e-10 m/s². Within a factor 2.5: the
    # thesis reads them off plots along a halo, we sample L1 itself.
    l1 = jnp.concatenate([jaxff.libration_points(MU)[0], jnp.zeros(3)])
    ts = jnp.linspace(0.0, 12 * 2 * np.pi, 600)
    thesis = {
        "mercury": 3.5e-9,
        "venus": 2e-7,
        "mars": 1e-8,
        "jupiter": 3e-7,
        "saturn": 2e-8,
        "uranus": 3e-10,
        "neptune": 3e-10,
    }
    m = DisturbedModel(julian_date(2012, 6, 1), srp=None, planets=tuple(thesis))
    a = jax.vmap(lambda t: planet_accelerations(t, l1, m))(ts)  # (time, planet, 3)
    peaks = np.asarray(jnp.max(jnp.linalg.norm(a, axis=2), axis=0)) * ACC
    for (planet, order), peak in zip(thesis.items(), peaks):
        assert order / 2.5 < peak < order * 2.5, (planet, peak)
    # The sum of the per-planet terms is the model's planetary acceleration.
    total = disturbance_accelerations(1.0, l1, m)[1]
    np.testing.assert_allclose(jnp.sum(planet_accelerations(1.0, l1, m), axis=0), total, rtol=1e-12)


def test_disturbed_field_reduces_to_the_cr3bp_and_mean_vs_de421(l1_state):
    x = l1_state.state0
    bare = DisturbedModel(EPOCH_3_7, srp=None, planet_form="none")
    np.testing.assert_array_equal(disturbed_rhs(0.3, x, bare), jaxff.cr3bp_rhs(0.3, x, MU))
    # The two ephemerides give the same planetary acceleration to ~1 % (Table A.1 is
    # good to ~0.06° for Jupiter, which dominates).
    a_me = disturbance_accelerations(0.0, x, DisturbedModel(EPOCH_3_7, srp=None))[1]
    a_de = disturbance_accelerations(0.0, x, DisturbedModel(EPOCH_3_7, srp=None, ephemeris=DE421()))[1]
    np.testing.assert_allclose(a_me, a_de, rtol=2e-2)
    # The complete (tidal) form is 3–4× smaller than the direct one at L1 (docs/perturbations.md).
    a_co = disturbance_accelerations(0.0, x, DisturbedModel(EPOCH_3_7, srp=None, planet_form="complete"))[1]
    assert 2.0 < float(jnp.linalg.norm(a_me) / jnp.linalg.norm(a_co)) < 6.0


def test_table_3_7_undisturbed(l1_state):
    # Table 3.7, undisturbed column: z = −0.001885431277, ẏ = −0.01097102715 (10 digits printed).
    assert abs(float(l1_state.state0[2]) + 0.001885431277) < 1e-11
    assert abs(float(l1_state.state0[4]) + 0.01097102715) < 1e-10


def test_table_3_7_disturbed_needs_the_printed_sign(l1_state, disturbed_l1):
    # Table 3.7, disturbed: z = −0.001782835456, ẏ = −0.01106286967, Δz = 15 348 km,
    # Δẏ = −2.73 m/s, T 3 h shorter. With eq. 3-33's printed (repulsive) planet sign,
    # the thesis's ephemeris and P_L1, jaxff lands 5 km and 2 mm/s from it; with the
    # physical sign the orbit moves the other way (erratum E10).
    o, d = l1_state, disturbed_l1
    assert abs(float(d.state0[2]) + 0.001782835456) < 1e-7  # 15 km: undocumented details
    assert abs(float(d.state0[4]) + 0.01106286967) < 2e-7  # 6 mm/s
    dz_km = float(d.state0[2] - o.state0[2]) * SYS.length_km
    assert abs(dz_km - 15348.1) < 50
    assert abs(float(d.state0[4] - o.state0[4]) * VEL + 2.73) < 0.05
    dt_h = float(d.period - o.period) * SYS.time_s / 3600
    assert -3.5 < dt_h < -2.5
    # ... but it is not an orbit. The symmetric conditions (y, ẋ, ż)(T/2) = 0 make an orbit
    # periodic only in a field that is time-invariant (the mirror image t → −t, y → −y of
    # the first half is then the second half). The planets move with the Julian date, so
    # the residual is met (1.6e-13) while the full period misses its start by 4.5e-4 (the
    # position alone by 24 800 km): correct_halo reports NOT_CLOSED (and raises with throw=True), with the
    # closure an independent scipy DOP853 propagation confirms to 1e-6 relative (the
    # integrators' 1e-12 tolerances grown by the orbit's ~1.5e3 multiplier).
    assert float(d.residual) < 1e-12 and int(d.status) == Status.NOT_CLOSED and not bool(d.converged)
    miss = np.max(np.abs(_scipy_flow(THESIS_L1, d.state0, 0.0, float(d.period)) - np.asarray(d.state0)))
    np.testing.assert_allclose(float(d.closure), miss, rtol=1e-6)
    assert 1e-4 < float(d.closure) < 1e-3
    with pytest.raises(ConvergenceError, match="NOT_CLOSED"):
        jaxff.correct_halo(MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=THESIS_L1)
    physical = DisturbedModel(EPOCH_3_7, srp=SRP(pressure_n_m2=THESIS_P_L1))
    p = jaxff.correct_halo(MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=physical, throw=False)
    assert float(p.state0[2] - o.state0[2]) * SYS.length_km < -10000  # opposite shift
    assert int(p.status) == Status.NOT_CLOSED and float(p.closure) > 1e-4  # measured 4.4e-4


def test_srp_only_model_is_autonomous_and_its_halo_closes(l1_state):
    # The control for the test above: with SRP alone (along the Sun-spacecraft line, a
    # function of position only, mirror-symmetric in y) the disturbed field is autonomous,
    # so the same symmetric correction gives a periodic orbit: CONVERGED, closing to 1e-12
    # (measured 1.3e-12; CLOSURE_TOL is 1e-7), 320 km from the CR3BP halo in z.
    o = l1_state
    srp = DisturbedModel(EPOCH_3_7, srp=SRP(pressure_n_m2=THESIS_P_L1), planet_form="none")
    d = jaxff.correct_halo(MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=srp)
    assert int(d.status) == Status.CONVERGED and float(d.closure) < 1e-10
    assert 10 < abs(float(d.state0[2] - o.state0[2])) * SYS.length_km < 1000


def test_jacobi_band_exit_closed_form():
    ts = np.linspace(0, 4, 401)
    c = 3.0 + 1e-6 * ts**2  # |C − C0| = 1e-6 t² grows monotonically: δ = 1e-6 at t_ref = 1
    t_exit, lo, up = jacobi_band_exit(ts, c, 1.0)
    assert abs(t_exit - 1.01) < 1e-12 and abs(up - 3.000001) < 1e-12 and abs(lo - 2.999999) < 1e-12


def _return_miss_km(model, state, t0, t1, dv):
    # Position miss after the arc [t0, t1] from the manoeuvre state with velocity change dv
    # (independent scipy propagation).
    s = np.asarray(state).copy()
    s[3:] += np.asarray(dv)
    return np.linalg.norm(_scipy_flow(model, s, t0, t1)[:3] - s[:3]) * SYS.length_km


@pytest.mark.slow  # ~30 s of compilation; the "thesis" scheme below runs in CI
def test_keep_halo_velocity_scheme(disturbed_l1):
    # After each minimum-norm ΔV the next x–z crossing is perpendicular, y = ẋ = ż = 0.
    d = disturbed_l1
    r = keep_halo(THESIS_L1, d.state0, float(d.period), n_manoeuvres=2, n_samples=50)
    assert r.dv.shape == (2, 3) and bool(np.all(r.converged)) and np.all(np.asarray(r.status) == Status.CONVERGED)
    for k in range(2):
        s = np.asarray(r.states[k]).copy()
        s[3:] += np.asarray(r.dv[k])
        xf = _scipy_flow(THESIS_L1, s, float(r.times[k]), float(r.crossing_times[k]))
        # Independent scipy propagation: perpendicular to 1e-9 (jaxff's tol 1e-11 plus the two
        # integrators' 1e-12 tolerances over half a period).
        assert np.max(np.abs(xf[[1, 3, 5]])) < 1e-9, k
        assert 0.4 < (r.crossing_times[k] - r.times[k]) / float(d.period) < 0.6
    # |ΔV| = 1.301 and 7.443 m/s (the thesis's Table 3.9, 8.31 and 5.22 m/s, comes from another,
    # unspecified, retargeting). Each is pinned to 1 % by the independent check: the ΔV scaled
    # by 0.99 or 1.01 leaves y, ẋ, ż of ~4e-6 at the crossing (measured 4.4e-6 and 5.5e-5),
    # three orders above the converged 5e-12.
    for k in range(2):
        for scale in (0.99, 1.01):
            s = np.asarray(r.states[k]).copy()
            s[3:] += scale * np.asarray(r.dv[k])
            xf = _scipy_flow(THESIS_L1, s, float(r.times[k]), float(r.crossing_times[k]))
            assert np.max(np.abs(xf[[1, 3, 5]])) > 1e-6, (k, scale)


def test_keep_halo_thesis_scheme_returns_after_one_period(disturbed_l1):
    # Scheme "thesis" (Table 4.1's chief before/after Newton): same position, new
    # velocity, and r(t + T) = r(t).
    d = disturbed_l1
    r = keep_halo(THESIS_L1, d.state0, float(d.period), n_manoeuvres=1, scheme="thesis", n_samples=50)
    assert bool(r.converged[0]) and int(r.status[0]) == Status.CONVERGED and float(r.residual[0]) <= 1e-11
    t0, t1 = float(r.times[0]), float(r.times[0]) + float(d.period)
    # Independent scipy propagation: back at the manoeuvre position to 2 m (jaxff's tol 1e-11
    # is 1.5 m; measured 1.27 m; the thesis's own chief returns to 0.21 m, Table 4.1).
    miss = _return_miss_km(THESIS_L1, r.states[0], t0, t1, r.dv[0])
    assert miss < 2e-3, miss
    # |ΔV| = 13.845 m/s, pinned by the return condition: the fixed-T return is ill-conditioned
    # (an unstable multiplier of ~1.5e3), so a ΔV off by 0.1 % misses by 1 100 km (measured).
    for scale in (0.999, 1.001):
        assert _return_miss_km(THESIS_L1, r.states[0], t0, t1, scale * np.asarray(r.dv[0])) > 500
    # Table 3.9's ΔV1 = 8.31 m/s: same order (our disturbed design is not the thesis's orbit:
    # its manoeuvre state, below, is ~40 km from the thesis's, and the return amplifies that).
    assert 8.31 / 2 < float(r.dv_ms[0]) < 8.31 * 2
    # The manoeuvre state is the thesis's chief "before" column to ~40 km, 5 mm/s.
    before = np.array(
        [
            0.988863916985417,
            0.000000190354307,
            0.002283164826074,
            0.000000173093585,
            0.009797574474637,
            -0.000000137742170,
        ]
    )
    assert np.max(np.abs(r.states[0][:3] - before[:3])) * SYS.length_km < 60
    assert np.max(np.abs(r.states[0][3:] - before[3:])) * VEL < 0.02


def test_keep_halo_failure_is_a_status_or_a_convergence_error(disturbed_l1):
    # No Newton step allowed: the return error of the uncorrected velocity (~1e-3, thousands
    # of km) is far above tol. throw=False reports MAX_ITERATIONS and stops the schedule at
    # that manoeuvre; throw=True raises a ConvergenceError naming it (it was JaxffInputError).
    d = disturbed_l1
    r = keep_halo(
        THESIS_L1, d.state0, float(d.period), n_manoeuvres=2, scheme="thesis", n_samples=20, max_iter=0, throw=False
    )
    assert r.status.shape == (1,) and int(r.status[0]) == Status.MAX_ITERATIONS and not bool(r.converged[0])
    assert int(r.iterations[0]) == 0 and float(r.residual[0]) > 1e-6
    assert float(r.ts[-1]) == pytest.approx(float(r.times[0]))  # the schedule stopped at the failed manoeuvre
    with pytest.raises(
        ConvergenceError, match=r"keep_halo \(manoeuvre 1 of 2, at t = .*MAX_ITERATIONS.*0 of 0 iterations"
    ):
        keep_halo(THESIS_L1, d.state0, float(d.period), n_manoeuvres=2, scheme="thesis", n_samples=20, max_iter=0)


def test_disturbed_flow_stm_vmap_and_epoch_derivative(l1_state):
    # The disturbed field is a pure f(t, y, args): flow_stm works under vmap, and the
    # final state is differentiable in the epoch (JD) through the DE421 series.
    x0 = l1_state.state0
    xs = jnp.stack([x0, x0.at[0].add(1e-6)])

    def final(epoch, x):
        m = DisturbedModel(epoch, srp=SRP(), ephemeris=DE421(), planet_form="complete")
        return jaxff.flow(disturbed_rhs, x, 0.0, 0.5, m)

    epoch = EPOCH_3_7
    # One compiled program for both derivatives (the state's STM and d/d epoch, under vmap):
    # each disturbed-field jacfwd compiles for ~10 s.
    d_epochs, stm = jax.vmap(jax.jacfwd(final, argnums=(0, 1)), in_axes=(None, 0))(jnp.asarray(epoch), xs)
    assert stm.shape == (2, 6, 6) and bool(jnp.all(jnp.isfinite(stm)))
    h = 1e-6
    fd = (final(epoch, x0.at[2].add(h)) - final(epoch, x0.at[2].add(-h))) / (2 * h)
    np.testing.assert_allclose(stm[0][:, 2], fd, rtol=1e-5, atol=1e-8)
    d_epoch = d_epochs[0]  # per day
    he = 0.05  # day: the planets move slowly, truncation ~he² |x'''| is negligible
    fd_e = (final(epoch + he, x0) - final(epoch - he, x0)) / (2 * he)
    np.testing.assert_allclose(d_epoch, fd_e, rtol=1e-4, atol=1e-14)
    assert float(jnp.max(jnp.abs(d_epoch))) > 0  # the epoch matters
