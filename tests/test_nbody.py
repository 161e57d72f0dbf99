"""Thesis 2.1: general three-body problem, the ten integrals of motion, case studies."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxff

HOUR = 2 * np.pi / 8766.0  # thesis: dt = 7.1677e-4 revolution-radians = 1 h of a year


def _integrals(case, ts, ys):
    return np.asarray(jax.vmap(lambda t, y: jaxff.integrals_of_motion(t, y, case.G, case.masses).as_array())(ts, ys))


def test_integrals_conserved_adaptive_equal_masses():
    case = jaxff.equal_masses_case()
    ts = jnp.linspace(0.0, 10 * case.period, 401)
    traj = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, ts[-1], (case.G, case.masses), ts=ts)
    I = _integrals(case, ts, traj.ys)  # noqa: E741  (the integrals of motion)
    # The ten constants are O(1); Dopri8 at rtol = atol = 1e-12 keeps them to ~1e-10
    # even through the close encounters after the configuration breaks up.
    assert np.max(np.abs(I - I[0])) < 1e-9


def test_rk4_one_hour_drift_as_thesis_describes():
    # Thesis 2.1.4.1 (Fig. 2-6 to 2-14): with RK4 at dt = 1 h the rounded equilateral
    # start breaks up after about three periods and the integrals then drift.
    case = jaxff.equal_masses_case(rounded=True)
    ts = jnp.linspace(0.0, 10 * case.period, 201)
    args = (case.G, case.masses)
    drifts = {}
    for name, dt in (("5h", 5 * HOUR), ("1h", HOUR), ("6min", HOUR / 10)):
        traj = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, ts[-1], args, ts=ts, method="rk4", dt=dt)
        I = _integrals(case, ts, traj.ys)  # noqa: E741  (the integrals of motion)
        drifts[name] = np.max(np.abs(I - I[0]), axis=1)
    first_three = ts <= 3 * case.period
    # Before the break-up the integrals hold to ~1e-13 at dt = 1 h ...
    assert np.max(drifts["1h"][first_three]) < 1e-11
    # ... after the close encounters they drift by orders of magnitude more.
    assert drifts["1h"][-1] > 1e-7
    # The drift shrinks with the step (not grows, as the thesis's text suggests; see
    # docs/errata.md): 5 h > 1 h > 6 min.
    assert drifts["5h"][-1] > drifts["1h"][-1] > drifts["6min"][-1]
    # The configuration really does break up: a side length leaves 1 by > 10 %.
    traj = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, 3 * case.period, args, method="rk4", dt=HOUR)
    p = np.asarray(traj.ys[-1][:, :3])
    assert abs(np.linalg.norm(p[0] - p[1]) - 1.0) > 0.1


def test_equal_masses_initial_velocities_match_thesis():
    case = jaxff.equal_masses_case()
    # Thesis 2.1.4.1 prints v1 = (−0.0774, 1), v2 = (0.7887, 0.5), v3 = (0.7887, 1.5).
    np.testing.assert_allclose(case.y0[:, 3:5], [[-0.0774, 1.0], [0.7887, 0.5], [0.7887, 1.5]], atol=5e-5)
    com = jaxff.center_of_mass(case.y0, case.masses)
    np.testing.assert_allclose(com, [0, 0, 0, 0.5, 1.0, 0], atol=1e-15)


def test_rotating_frame_formulation_agrees_with_inertial():
    case = jaxff.equal_masses_case(com_velocity=(0.0, 0.0, 0.0))
    t1 = 2.0
    yi = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, t1, (case.G, case.masses)).ys[-1]
    ym0 = jaxff.inertial_to_rotating(case.y0, 0.0, case.omega)
    ym = jaxff.propagate(jaxff.three_body_rotating_rhs, ym0, 0.0, t1, (case.G, case.masses, case.omega)).ys[-1]
    np.testing.assert_allclose(jaxff.rotating_to_inertial(ym, t1, case.omega), yi, atol=1e-10)
    # The Lagrange equilateral solution is a fixed point of the rotating frame.
    np.testing.assert_allclose(ym[:, :3], ym0[:, :3], atol=1e-10)


def test_sun_bary_satellite_case():
    case = jaxff.sun_bary_satellite_case()
    ts = jnp.linspace(0.0, case.period, 101)
    traj = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, case.period, (case.G, case.masses), ts=ts)
    I = _integrals(case, ts, traj.ys)  # noqa: E741  (the integrals of motion)
    assert np.max(np.abs(I - I[0])) < 1e-11
    # The Bary returns to its start after one revolution (two-body circular motion).
    np.testing.assert_allclose(traj.ys[-1][1, :3], case.y0[1, :3], atol=1e-9)
    # The satellite, at rest in the rotating frame at x = 0.992 (inside L1), stays
    # in the Earth's neighbourhood over the first revolution (Fig. 2-17).
    rot = jax.vmap(jaxff.inertial_to_rotating)(traj.ys[:, 2], ts)
    bary_rot = jax.vmap(jaxff.inertial_to_rotating)(traj.ys[:, 1], ts)
    dist = np.linalg.norm(rot[:, :3] - bary_rot[:, :3], axis=1)
    assert np.max(dist) < 0.02
