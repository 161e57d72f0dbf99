"""LEO formation flight (thesis ch 6–8, App B–F): elements, frames, dynamics, ICs, OPTICs, keeping.

Chief of Table 8.1 throughout: a = 7092 km, e = 0, i = 70°, Ω = 45°, ω = M = 0.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import jaxff
from jaxff import ConvergenceError, Integrator, JaxffInputError, Status, leo

CHIEF = leo.ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)
N = float(CHIEF.n)
T = float(CHIEF.period)


# --------------------------------------------------------------------------------------
# Elements and Kepler


def test_kepler_equation_residual_and_implicit_derivative():
    m = jnp.linspace(-7.0, 7.0, 41)
    for e in (0.0, 0.1, 0.5, 0.9, 0.98):
        E = leo.kepler_eccentric_anomaly(m, e)
        # Machine-precision solve: |E − e sin E − M| at the float64 rounding of |M| ≤ 7.
        np.testing.assert_allclose(E - e * jnp.sin(E), m, atol=5e-15 * 8)
    # Implicit-function derivative vs central differences (h = 1e-6: FD error ~1e-10).
    for e in (0.2, 0.7):
        g = jax.grad(lambda mm, ee: leo.kepler_eccentric_anomaly(mm, ee), argnums=(0, 1))(1.3, e)
        h = 1e-6
        fd_m = (leo.kepler_eccentric_anomaly(1.3 + h, e) - leo.kepler_eccentric_anomaly(1.3 - h, e)) / (2 * h)
        fd_e = (leo.kepler_eccentric_anomaly(1.3, e + h) - leo.kepler_eccentric_anomaly(1.3, e - h)) / (2 * h)
        np.testing.assert_allclose(g, (fd_m, fd_e), rtol=1e-8)
    # One Kepler solver in the package: the planetary ephemeris uses the same function.
    assert jaxff.ephemeris.kepler_eccentric_anomaly is leo.kepler_eccentric_anomaly


def test_curtis_example_4_3_state_to_elements():
    # Curtis, Orbital Mechanics for Engineering Students (3rd ed.), Example 4.3, μ = 398600:
    # h = 58 310 km²/s, i = 153.2°, Ω = 255.3°, e = 0.1712, ω = 20.07°, θ = 28.45°.
    # Printed to 4 figures, so compared at the last printed digit.
    state = jnp.array([-6045.0, -3490.0, 2500.0, -3.457, 6.618, 2.533])
    a, e, i, raan, w, m = leo.state_to_elements(state, 398600.0)
    h = np.linalg.norm(np.cross(state[:3], state[3:]))
    assert abs(h - 58310) < 5  # printed to four figures
    assert abs(math.degrees(i) - 153.2) < 0.05
    assert abs(math.degrees(raan) - 255.3) < 0.05
    assert abs(e - 0.1712) < 5e-5
    assert abs(math.degrees(w) - 20.07) < 0.005
    E = 2 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(math.radians(28.45) / 2))
    assert abs(float(m) - (E - float(e) * math.sin(E))) < 1e-4
    # a from vis-viva: Curtis gives r_p = 6 986 km... a = h²/μ/(1 − e²) = 8 788 km.
    assert abs(a - 8788) < 1


@settings(max_examples=60, deadline=None)
@given(
    a=st.floats(6700, 45000),
    e=st.floats(0.001, 0.9),
    i=st.floats(0.01, math.pi - 0.01),
    raan=st.floats(0, 2 * math.pi - 1e-6),
    w=st.floats(0, 2 * math.pi - 1e-6),
    m=st.floats(0, 2 * math.pi - 1e-6),
)
def test_elements_state_round_trip(a, e, i, raan, w, m):
    if a * (1 - e) <= leo.R_EARTH:
        a = (leo.R_EARTH + 300) / (1 - e)
    el = jnp.array([a, e, i, raan, w, m])
    back = leo.state_to_elements(leo.elements_to_state(el))
    # Angles wrapped to [0, 2π): compare on the circle. 1e-8 rad / 1e-9 relative is ~1e5 ×
    # float64 round-off, the conditioning of ω and M for e ≥ 0.001.
    np.testing.assert_allclose(back[:3], el[:3], rtol=1e-9, atol=1e-9)
    d = np.angle(np.exp(1j * (np.asarray(back[3:]) - np.asarray(el[3:]))))
    np.testing.assert_allclose(d, 0, atol=1e-7)


def test_lvlh_round_trip_and_frame_rate_with_j2():
    s = leo.elements_to_state(CHIEF.elements.at[5].set(1.0))  # off the node: a_J2 has a normal part
    rel = jnp.array([-0.5, 0.2, 1.0, 1e-4, 1.05e-3, -2e-4])
    acc = leo.j2_acceleration(s[:3], CHIEF.mu, CHIEF.r_earth, CHIEF.j2) - CHIEF.mu * s[:3] / jnp.linalg.norm(s[:3]) ** 3
    np.testing.assert_allclose(leo.eci_to_lvlh(s, leo.lvlh_to_eci(s, rel, acc), acc), rel, atol=1e-15)
    c = leo.lvlh_frame(s[:3], s[3:])
    np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-15)
    # ω of lvlh_rate vs the frame's time derivative along (ṙ, v̇) = (v, a): Cᵀ Ċ = [ω]×.
    c0, cdot = jax.jvp(leo.lvlh_frame, (s[:3], s[3:]), (s[3:], acc))
    skew = c0.T @ cdot
    w = leo.lvlh_rate(s[:3], s[3:], acc)
    np.testing.assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], w, rtol=1e-10, atol=1e-18)
    assert abs(float(w[0])) > 1e-8  # J2 gives the frame an out-of-plane rate


def test_eci_to_ecef_eq_A41():
    r = leo.eci_to_ecef(0.3)
    np.testing.assert_allclose(r @ jnp.array([math.cos(0.3), math.sin(0.3), 0.0]), [1, 0, 0], atol=1e-15)


def test_deputy_elements_of_pco_state():
    rel = leo.pco_initial_conditions(CHIEF, 1.0, math.radians(60), j2=False)
    el = leo.deputy_elements(CHIEF, rel)
    pco = leo.pco_elements(CHIEF, 1.0, math.radians(60))
    # Without J2, the PCO relative state is the exact difference of the two Keplerian orbits,
    # so App B's inversion gives back the PCO deputy's a, e, i, Ω (1e-10 relative).
    np.testing.assert_allclose(el[:4], pco[:4], rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------------------
# Dynamics


def test_j2_acceleration_is_gradient_of_potential():
    # Φ_J2 = (μ J2 R² / 2r³)(3 z²/r² − 1) (Vallado eq. 8-21); a = −∇Φ.
    def phi(r):
        rn = jnp.linalg.norm(r)
        return CHIEF.mu * CHIEF.j2 * CHIEF.r_earth**2 / (2 * rn**3) * (3 * r[2] ** 2 / rn**2 - 1)

    r = jnp.array([4000.0, -3000.0, 5200.0])
    np.testing.assert_allclose(leo.j2_acceleration(r, CHIEF.mu, CHIEF.r_earth, CHIEF.j2), -jax.grad(phi)(r), rtol=1e-13)


def test_eq_A66_linearised_j2_against_autodiff_gradient():
    # App E eq. A-66 (with the (2,3) entry corrected, erratum E16) equals Cᵀ (∂a_J2/∂r) C
    # at a circular chief, for several arguments of latitude.
    for th in (0.3, 1.2, 2.5, 4.0):
        s = leo.elements_to_state(CHIEF.elements.at[5].set(th))
        c = leo.lvlh_frame(s[:3], s[3:])
        g = c.T @ jax.jacfwd(lambda r: leo.j2_acceleration(r, CHIEF.mu, CHIEF.r_earth, CHIEF.j2))(s[:3]) @ c
        m = leo.j2_gradient_lvlh(CHIEF.a, CHIEF.i, th, CHIEF.mu, CHIEF.r_earth, CHIEF.j2)
        np.testing.assert_allclose(m, g, atol=1e-12 * float(jnp.max(jnp.abs(g))))
        printed = -0.25 * math.sin(2 * float(CHIEF.i)) * math.sin(th)  # the thesis's (2,3) entry
        scale = 6 * float(CHIEF.j2 * CHIEF.mu * CHIEF.r_earth**2 / CHIEF.a**5)
        assert abs(printed * scale - float(g[1, 2])) > 1e-3 * scale


def test_mean_element_rates_eq_A55_to_A57():
    # Independent numbers for the Table 8.1 chief, Vallado eq. 9-41: Ω̇ = −(3/2)nJ2(R/a)²cos i.
    n, k = N, float(CHIEF.j2 * (CHIEF.r_earth / CHIEF.a) ** 2)
    rates = leo.mean_element_rates(CHIEF)
    ci = math.cos(math.radians(70))
    np.testing.assert_allclose(
        rates, [-1.5 * n * k * ci, 0.75 * n * k * (5 * ci**2 - 1), n * (1 + 0.75 * k * (3 * ci**2 - 1))], rtol=1e-14
    )
    # Wertz & Larson (SMAD 3rd ed., eq. 6-19): Ω̇ = −2.06474e14 a^(−7/2) cos i (1 − e²)^(−2)
    # deg/day (a in km; J2 = 1.08263e-3): −2.350 °/day. Same J2 to 3e-6, so 1e-4 relative.
    smad = -2.06474e14 * 7092.0**-3.5 * ci
    np.testing.assert_allclose(math.degrees(float(rates[0])) * 86400, smad, rtol=1e-4)


def _scipy_relative(rel0, t1, j2, ts):
    # Independent reference: scipy DOP853 on chief and deputy ECI states separately.
    mu, R, J = float(CHIEF.mu), float(CHIEF.r_earth), float(CHIEF.j2) if j2 else 0.0

    def f(t, y):
        out = []
        for k in (0, 6):
            r = y[k : k + 3]
            rn = np.linalg.norm(r)
            zz = 5 * r[2] ** 2 / rn**2
            aj = -1.5 * J * mu * R**2 / rn**5 * r * np.array([1 - zz, 1 - zz, 3 - zz])
            out += [y[k + 3 : k + 6], -mu * r / rn**3 + aj]
        return np.concatenate(out)

    c0 = np.asarray(CHIEF.state())
    d0 = np.asarray(
        leo.lvlh_to_eci(
            CHIEF.state(),
            rel0,
            None
            if not j2
            else leo.j2_acceleration(CHIEF.state()[:3], CHIEF.mu, CHIEF.r_earth, CHIEF.j2)
            - CHIEF.mu * CHIEF.state()[:3] / jnp.linalg.norm(CHIEF.state()[:3]) ** 3,
        )
    )
    sol = solve_ivp(f, (0, t1), np.concatenate([c0, d0]), method="DOP853", rtol=1e-13, atol=1e-10, t_eval=ts)
    return sol.y.T


def test_propagate_relative_matches_scipy_two_orbit_reference():
    rel0 = jnp.array([-0.5, 0.0, 1.0, 0.0, 1.0567e-3, 0.0])
    ts = np.linspace(0, 3 * T, 7)
    traj = leo.propagate_relative(CHIEF, rel0, 3, ts=jnp.asarray(ts))
    ref = _scipy_relative(rel0, 3 * T, True, ts)
    dr = ref[:, 6:9] - ref[:, :3]
    # scipy differences two 7000-km states: its own error ~1e-13 × 7000 km × growth; 2e-7 km
    # (0.2 mm) over three orbits.
    np.testing.assert_allclose(jnp.linalg.norm(traj.states[:, :3], axis=1), np.linalg.norm(dr, axis=1), atol=2e-7)


def test_thesis_eom_equals_reference_without_j2_and_is_close_with_j2():
    rel0 = jnp.array([-0.5, 0.0, 1.0, 0.0, 1.0570e-3, 0.0])
    for j2, tol in ((False, 1e-8), (True, 0.5)):
        a = leo.propagate_relative(CHIEF, rel0, 5, j2=j2, ts=jnp.linspace(0, 5 * T, 11))
        b = leo.propagate_relative(CHIEF, rel0, 5, j2=j2, ts=jnp.linspace(0, 5 * T, 11), model="thesis")
        # Without J2, eq. 6-9 is exact (1e-8 km = 10 µm: integrator level). With J2 the
        # thesis's mean-element chief and linearised J2 drift from the
        # reference by ~80 m per orbit (measured 0.41 km after five): a model error of the
        # thesis's J2 model, reported in docs/leo.md; bounded here so a change shows.
        err = float(jnp.max(jnp.abs(a.states[:, :3] - b.states[:, :3])))
        assert err < tol, (j2, err)


def test_cw_stm_closed_form_and_no_drift():
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3, 0], a[5, 2], a[3, 4], a[4, 3] = 3 * N**2, -(N**2), 2 * N, -2 * N
    for t in (100.0, 1234.5, T):
        np.testing.assert_allclose(leo.cw_stm(N, t), expm(a * t), atol=1e-9, rtol=1e-9)
    x0 = jnp.array([-0.5, 0.0, 1.0, 0.0, 1e-3 * N * 1000, 0.0])
    x0 = x0.at[4].set(-2 * N * x0[0])  # ẏ₀ = −2n x₀ (eq. 7-11 no-drift)
    ys = leo.cw_propagate(N, x0, jnp.array([0.0, T, 5 * T]))
    np.testing.assert_allclose(ys[1], ys[0], atol=1e-12)
    np.testing.assert_allclose(ys[2], ys[0], atol=1e-11)


# --------------------------------------------------------------------------------------
# Initial conditions (Tables 8.2 to 8.5)

# Thesis PCO columns: (x0, y0, z0) m, (ẋ0, ẏ0, ż0) m/s.
PCO_TABLES = {
    90: ((-500.0705, -0.021394, 999.9611), (8.38e-6, 1.0567, -4.38e-5)),  # Table 8.2
    60: ((-434.7454, -500.0303, 865.9962), (-0.26419, 0.91622, 0.5276)),  # Table 8.3
    30: ((-252.9385, -866.0593, 499.9394), (-0.45757, 0.53016, 0.91382)),  # Table 8.4
}


@pytest.mark.parametrize("phase", [90, 60, 30])
def test_pco_tables_8_2_to_8_4(phase):
    pos_t, vel_t = (np.array(v) for v in PCO_TABLES[phase])
    s = np.asarray(leo.pco_initial_conditions(CHIEF, 1.0, math.radians(phase))) * 1e3  # m, m/s
    # y0, z0 within 0.1 m; ẋ0 and ż0 within 1e-4 m/s (the tolerances).
    np.testing.assert_allclose(s[1:3], pos_t[1:3], atol=0.1)
    np.testing.assert_allclose(s[[3, 5]], vel_t[[0, 2]], atol=1e-4)
    # x0 and ẏ0: equal at 90°; at 60° and 30° the thesis's deputy sits δa ≈ −3.33 cos α m
    # below the chief (docs/errata.md E17): the along-track rate then changes by exactly
    # −(3/2) n δa, which ties the two differences together (checked to 5 %).
    dx, dvy = s[0] - pos_t[0], s[4] - vel_t[1]
    if phase == 90:
        assert abs(dx) < 1e-3 and abs(dvy) < 1e-4
    else:
        np.testing.assert_allclose(dx, 3.33 * math.cos(math.radians(phase)), rtol=0.03)
        np.testing.assert_allclose(dvy, -1.5 * N * dx, rtol=0.05)
    # With that offset as δa = −(16/3) J2 (R/a) sin 2i ρ cos α (one coefficient fitted to
    # x0 at 60°), all six components of the three tables agree to the 0.1 m and
    # 1e-4 m/s (measured ≤ 0.073 m, ≤ 4.2e-5 m/s): ẏ0 at 60° and 30° is a prediction.
    da = (
        -(16 / 3)
        * float(CHIEF.j2 * CHIEF.r_earth / CHIEF.a)
        * math.sin(2 * float(CHIEF.i))
        * math.cos(math.radians(phase))
    )
    s_fit = np.asarray(leo.pco_initial_conditions(CHIEF, 1.0, math.radians(phase), delta_a=da)) * 1e3
    np.testing.assert_allclose(s_fit[:3], pos_t, atol=0.1)
    np.testing.assert_allclose(s_fit[3:], vel_t, atol=1e-4)


def test_pco_table_8_5_phase_0_mirror_sense():
    # Table 8.5 (0°) prints the opposite in-plane sense (y0 = +1000 m, ẋ0 = +0.52832 m/s);
    # the formula's sense gives the mirror image: same magnitudes.
    s = np.asarray(leo.pco_initial_conditions(CHIEF, 1.0, 0.0)) * 1e3
    np.testing.assert_allclose(abs(s[1]), 1000, atol=0.1)
    np.testing.assert_allclose([abs(s[3]), s[5]], [0.52832, 1.0551], atol=1e-4)
    assert abs(s[0]) < 0.1 and abs(s[2]) < 0.5


def test_grom_circular_relative_orbit():
    # GROM (δa = δe = δM = 0): without J2 the relative orbit is x = 0, y = −A_y,
    # z = A_z sin(u − ψ) to first order (ρ²/a = 1.4e-4 km for 1 km).
    rel = leo.grom_initial_conditions(CHIEF, 0.3, 1.0, -math.pi / 2, j2=False)
    traj = leo.propagate_relative(CHIEF, rel, 1, j2=False, ts=jnp.linspace(0, T, 9))
    u = 2 * np.pi * np.arange(9) / 8
    np.testing.assert_allclose(traj.states[:, 1], -0.3, atol=5e-4)
    np.testing.assert_allclose(traj.states[:, 2], np.sin(u + np.pi / 2), atol=5e-4)
    np.testing.assert_allclose(traj.states[:, 0], 0.0, atol=5e-4)


@pytest.mark.parametrize("component", ["x", "y", "z", "vx", "vy", "vz"])
def test_energy_matching_all_six_cases(component):
    # Start from an energy-matched state (PCO with ẏ solved), perturb one component, solve.
    base = jnp.array([-0.3, 0.4, 0.8, 2e-4, 0.0, 5e-4])
    base = leo.energy_matching(CHIEF, base, "vy")
    k = ("x", "y", "z", "vx", "vy", "vz").index(component)
    bumped = base.at[k].add(0.05 if k < 3 else 5e-5)
    out = leo.energy_matching(CHIEF, bumped, component)
    from jaxff.leo._design import _energy_gap

    assert abs(float(_energy_gap(CHIEF, out))) < 1e-12 * float(CHIEF.mu / CHIEF.a)
    np.testing.assert_allclose(out[k], base[k], atol=1e-9 if k < 3 else 1e-12)


def test_appendix_C_sextic_printed_coefficient_is_wrong():
    # Eq. A-26, X⁴ coefficient: the thesis prints 6ẏ²θ̇ (and 6Dẏ²θ̇ for X²); expanding
    # (F + (ẏ + θ̇X)²)²(X² + D) − 4μ² gives 6ẏ²θ̇². Ours vanishes at the true root.
    from jaxff.leo._design import _chief_polar0, _sextic

    state = leo.energy_matching(CHIEF, jnp.array([-0.3, 0.4, 0.8, 2e-4, 0.0, 5e-4]), "vy")
    poly = _sextic(CHIEF, state, "x")
    r, _, w = _chief_polar0(CHIEF)
    X = r + state[0]
    assert abs(float(jnp.polyval(poly, X))) < 1e-9 * float(4 * CHIEF.mu**2)
    vy = state[4]
    printed = poly.at[2].add(6 * vy**2 * w - 6 * vy**2 * w**2)
    assert abs(float(jnp.polyval(printed, X))) > 1e3 * abs(float(jnp.polyval(poly, X)))


# --------------------------------------------------------------------------------------
# OPTICs


def test_optics_table_8_2_and_rank_problem():
    pos = jnp.array([-0.5, 0.0, 1.0])
    d0 = leo.optics(CHIEF, pos, j2=False)
    # Table 8.2: ẏ0 = 1.057 m/s (OPTICs YZ). Keplerian: 1.05704 m/s, i.e. −2n x0 + O(ρ²/a).
    assert abs(float(d0.state0[4]) * 1e3 - 1.057) < 1e-4
    # The rank problem: CW gives Φ_rv(T) = diag(0, −3T, 0); the nonlinear σ₁ is 3T to 1e-4
    # and σ₂, σ₃ are 1e-12 of it; one direction solved.
    np.testing.assert_allclose(d0.singular_values[0], 3 * T, rtol=1e-3)
    assert float(d0.singular_values[1]) < 1e-9 * float(d0.singular_values[0]) and int(d0.rank) == 1
    d1 = leo.optics(CHIEF, pos, j2=True)
    # With J2: 1.0582 m/s (σ₂/σ₁ = 4e-4, still rank 1 at rcond 1e-2); ≈ 1.057 to 1.2e-3.
    assert abs(float(d1.state0[4]) * 1e3 - 1.057) < 2e-3
    assert 1e-5 < float(d1.singular_values[1] / d1.singular_values[0]) < 1e-2
    assert bool(d1.converged) and float(d1.controllable_residual) < 1e-9
    # Verified by an independent integrator: the return error scipy sees equals the reported one.
    ref = _scipy_relative(d1.state0, T, True, [0.0, T])
    c = ref[-1, :6]
    from jaxff.leo._dynamics import _gravity

    back = leo.eci_to_lvlh(
        jnp.asarray(c), jnp.asarray(ref[-1, 6:]), _gravity(jnp.asarray(c[:3]), CHIEF.mu, CHIEF.r_earth, CHIEF.j2)
    )
    np.testing.assert_allclose(float(jnp.linalg.norm(back[:3] - pos)), float(d1.residual), atol=1e-6)


def test_optics_full_newton_option_and_failure_message():
    pos = jnp.array([0.0, 0.8660254, 0.4330127])
    guess = leo.cw_velocity_guess(CHIEF, pos, "xz")
    mn = leo.optics(CHIEF, pos, velocity_guess=guess)
    full = leo.optics(CHIEF, pos, velocity_guess=guess, rcond=0.0, throw=False)
    # rcond = 0 is the thesis's plain Newton: all three directions solved; it cancels the
    # whole return error but moves the velocity by centimetres per second along the
    # near-singular directions, where the minimum-norm step stays at the CW guess.
    assert int(full.rank) == 3 and int(mn.rank) == 1
    assert float(full.residual) < float(mn.residual)
    assert float(jnp.linalg.norm(full.state0[3:] - guess)) > 10 * float(jnp.linalg.norm(mn.state0[3:] - guess))
    # The solved part of Phi_rv is what `condition` reports: sigma_1/sigma_rank.
    s = np.asarray(full.singular_values)
    np.testing.assert_allclose([float(mn.condition), float(full.condition)], [1.0, s[0] / s[2]], rtol=1e-14)
    with pytest.raises(ConvergenceError, match="controllable return error"):
        leo.optics(CHIEF, pos, max_iter=0, tol=1e-30)
    # The fixed-step return map (50 steps over the period, the benchmark's fast path) gives
    # the adaptive velocity to 1e-14 km/s (measured 4e-16; Dopri8 at h = T/50 ≈ 2 min is far
    # inside the adaptive rtol 1e-12). Bad step counts are refused.
    fast = leo.optics(CHIEF, pos, velocity_guess=guess, integrator=Integrator(steps=50))
    np.testing.assert_allclose(fast.state0, mn.state0, rtol=0, atol=1e-14)
    with pytest.raises(JaxffInputError, match="fixed steps over the period must be >= 8"):
        leo.optics(CHIEF, pos, integrator=Integrator(steps=3))


def test_optics_failures_are_statuses_or_convergence_errors():
    pos = jnp.array([-0.5, 0.0, 1.0])
    # MAX_ITERATIONS: no step allowed (max_iter = 0) from the CW guess, whose return error
    # (19.6 m along-track with J2) is far above tol.
    d = leo.optics(CHIEF, pos, max_iter=0, throw=False)
    assert int(d.status) == Status.MAX_ITERATIONS and not bool(d.converged) and int(d.iterations) == 0
    assert float(d.controllable_residual) > 1e-3
    with pytest.raises(ConvergenceError, match=r"leo.optics did not converge: MAX_ITERATIONS.*after 0 of 0 iterations"):
        leo.optics(CHIEF, pos, max_iter=0)
    # NONFINITE: the adaptive solve of the period cannot finish in 5 steps; the failed
    # integration is a status, never an exception, with throw=False.
    short = Integrator(rtol=1e-12, atol=1e-13, max_steps=5)
    d = leo.optics(CHIEF, pos, integrator=short, throw=False)
    assert int(d.status) == Status.NONFINITE and not bool(d.converged) and np.isinf(float(d.residual))
    with pytest.raises(ConvergenceError, match="NONFINITE"):
        leo.optics(CHIEF, pos, integrator=short)
    # ILL_CONDITIONED: without J2, sigma_2 and sigma_3 of Phi_rv are ~1e-12 of sigma_1 (the CW
    # rank problem); the full Newton step (rcond = 0) solves along them anyway.
    d = leo.optics(CHIEF, pos, j2=False, rcond=0.0, throw=False)
    assert int(d.rank) == 3 and float(d.condition) > 1e12
    assert int(d.status) == Status.ILL_CONDITIONED and not bool(d.converged)
    # A batch reports per deputy; throw=True names the first failing one.
    b = leo.optics(
        CHIEF,
        jnp.stack([pos, pos]),
        velocity_guess=jnp.array([[0.0, 1.0567e-3, 0.0], [0.0, 0.5, 0.0]]),
        max_iter=2,
        throw=False,
    )
    assert np.asarray(b.status).tolist()[0] == Status.CONVERGED and np.asarray(b.status).tolist()[1] != Status.CONVERGED


def test_drift_over_90_orbits_optics_xz_beats_pco_at_30_deg():
    # Acceptance: 90 orbits with J2 at 30° phase (Figure 8-24).
    pco = leo.pco_initial_conditions(CHIEF, 1.0, math.radians(30))
    pos = jnp.array([0.0, 0.8660254, 0.4330127])  # Table 8.4 OPTICs XZ position
    xz = leo.optics(CHIEF, pos, velocity_guess=leo.cw_velocity_guess(CHIEF, pos, "xz"))
    drift = {}
    for name, s0 in (("pco", pco), ("xz", xz.state0)):
        rho = np.asarray(leo.propagate_relative(CHIEF, s0, 90, ts=jnp.linspace(0, 90 * T, 90 * 40 + 1)).rho)
        drift[name] = rho[-41:].max() - rho[:41].max()
    # Measured: PCO +4.3 km, OPTICs-XZ −0.001 km (its 0.43–0.97 km band is kept).
    assert abs(drift["xz"]) < 0.05 and drift["pco"] > 1.0, drift


def test_formation_keeping_energy_matching():
    pco = leo.pco_initial_conditions(CHIEF, 1.0, math.radians(30))
    k = leo.formation_keeping(CHIEF, pco, 3, samples_per_orbit=20)
    off = leo.formation_keeping(CHIEF, pco, 3, samples_per_orbit=20, correct=False)
    assert float(off.total_dv) == 0.0 and k.dv.shape == (3, 3)
    np.testing.assert_allclose(k.rho[:21], off.rho[:21], atol=1e-12)  # same first orbit
    # App F: after the impulse the deputy has the chief's Keplerian energy: vis-viva check.
    r, v, a = jnp.array([7000.0, 100.0, 50.0]), jnp.array([0.1, 7.6, 0.2]), 7092.0
    dv = leo.energy_matching_dv(r, v, a, CHIEF.mu)
    e = 0.5 * jnp.sum((v + dv) ** 2) - CHIEF.mu / jnp.linalg.norm(r)
    np.testing.assert_allclose(e, -CHIEF.mu / (2 * a), rtol=1e-14)
    assert float(jnp.linalg.norm(leo.energy_matching_dv(r, v, a, CHIEF.mu, root=-1))) > 15  # reversing root


# --------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(a=7092, e=0, i=70, raan=0.7, argp=0, mean_anomaly=0), "radians"),
        (dict(a=7092, e=1.0, i=1.2, raan=0, argp=0, mean_anomaly=0), "0 <= e < 1"),
        (dict(a=6000, e=0, i=1.2, raan=0, argp=0, mean_anomaly=0), "inside the Earth"),
        (dict(a=float("nan"), e=0, i=1.2, raan=0, argp=0, mean_anomaly=0), "finite"),
        (dict(a=np.float32(7092), e=0, i=1.2, raan=0, argp=0, mean_anomaly=0), "float64"),
    ],
)
def test_chief_orbit_rejects_bad_input(kwargs, match):
    with pytest.raises(JaxffInputError, match=match):
        leo.ChiefOrbit(**kwargs)


def test_design_functions_reject_bad_input():
    with pytest.raises(JaxffInputError, match="rho"):
        leo.pco_initial_conditions(CHIEF, 0.0, 0.3)
    with pytest.raises(JaxffInputError, match="model"):
        leo.propagate_relative(CHIEF, jnp.zeros(6).at[0].set(0.1), 1, model="cw")
    with pytest.raises(JaxffInputError, match="non-finite"):
        leo.optics(CHIEF, jnp.array([jnp.nan, 0.0, 1.0]))
    with pytest.raises(JaxffInputError, match="chief itself"):
        leo.optics(CHIEF, jnp.zeros(3))
    with pytest.raises(JaxffInputError, match="solve_for"):
        leo.energy_matching(CHIEF, jnp.zeros(6), "w")
    with pytest.raises(JaxffInputError, match="n_orbits"):
        leo.propagate_relative(CHIEF, jnp.zeros(6).at[0].set(0.1), -1)


def test_optics_batch_equals_one_at_a_time():
    pos = jnp.array([[-0.5, 0.0, 1.0], [0.0, 0.8660254, 0.4330127], [0.25, 1.0, 0.5]])
    batch = leo.optics(CHIEF, pos)
    assert batch.state0.shape == (3, 6) and batch.singular_values.shape == (3, 3)
    for k in range(3):
        one = leo.optics(CHIEF, pos[k])
        # vmap changes XLA's fusion, not the algorithm: 1e-12 m/s agreement (measured ~1e-16 km/s).
        np.testing.assert_allclose(batch.state0[k], one.state0, atol=1e-15)
        assert int(batch.iterations[k]) == int(one.iterations)


def test_fixed_step_propagation_matches_adaptive():
    # 50 fixed Dopri8 steps per orbit vs the adaptive 1e-12 solve: 1e-8 km over 90 orbits
    # (benchmarks); over 10 orbits we require 1e-7 km (0.1 mm). Integrator(steps=N) counts
    # the steps over the whole span, as everywhere in jaxff: 500 for 10 orbits.
    rel0 = leo.pco_initial_conditions(CHIEF, 1.0, math.radians(30))
    ref = leo.propagate_relative(CHIEF, rel0, 10, ts=jnp.linspace(0, 10 * T, 501))
    fx = leo.propagate_relative(CHIEF, rel0, 10, integrator=Integrator(steps=500))
    assert fx.states.shape == (501, 6)
    np.testing.assert_allclose(fx.ts, ref.ts, rtol=1e-14)
    np.testing.assert_allclose(fx.states, ref.states, atol=1e-7)
    with pytest.raises(JaxffInputError, match="need ts=None"):
        leo.propagate_relative(CHIEF, rel0, 10, integrator=Integrator(steps=500), ts=jnp.linspace(0, T, 3))
    with pytest.raises(JaxffInputError, match="below 8 steps per orbit"):
        leo.propagate_relative(CHIEF, rel0, 10, integrator=Integrator(steps=50))
    with pytest.raises(JaxffInputError, match="adaptive"):
        leo.formation_keeping(CHIEF, rel0, 2, integrator=Integrator(steps=50))
