"""Thesis App J: one orbit propagated in the synodic and in the inertial frame agrees."""

import jax.numpy as jnp
import numpy as np
from conftest import HALO_L1_TABLE_3_3, HALO_PERIOD_APPROX, MU
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jaxff


def test_app_j_synodic_vs_inertial_propagation():
    x0 = jnp.array(HALO_L1_TABLE_3_3)
    ts = jnp.linspace(0.0, HALO_PERIOD_APPROX, 5)
    syn = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, ts[-1], MU, ts=ts).ys
    inertial0 = jaxff.synodic_to_inertial(x0, 0.0)
    ine = jaxff.propagate(jaxff.cr3bp_inertial_rhs, inertial0, 0.0, ts[-1], MU, ts=ts).ys
    syn_in_inertial = jaxff.synodic_to_inertial(syn, ts)
    # The thesis (Table A.7, RK4 dt = 1 s) finds ~1e-6 AU differences after one orbit;
    # adaptive Dopri8 at 1e-12 agrees to ~1e-9 (unstable-mode amplification ~1.6e3).
    np.testing.assert_allclose(syn_in_inertial, ine, atol=5e-9)


def test_inertial_velocity_includes_transport_term():
    # A point at rest in the synodic frame moves at v = ω × r inertially.
    s = jnp.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(jaxff.synodic_to_inertial(s, 0.0), [1, 0, 0, 0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(jaxff.synodic_to_inertial(s, np.pi / 2), [0, 1, 0, -1, 0, 0], atol=1e-15)


finite = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6), st.floats(-10.0, 10.0))
def test_frame_round_trip(state, t):
    s = jnp.array(state)
    back = jaxff.inertial_to_synodic(jaxff.synodic_to_inertial(s, t), t)
    np.testing.assert_allclose(back, s, atol=1e-14)
    # Same convention as the three-body module's rotating frame.
    np.testing.assert_allclose(jaxff.rotating_to_inertial(s, t), jaxff.synodic_to_inertial(s, t), atol=1e-14)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.985, 0.995), st.floats(-0.003, 0.003), st.floats(-0.012, 0.012))
def test_jacobi_conserved_random_states(x, z, vy):
    s = jnp.array([x, 0.0, z, 0.0, vy, 0.0])
    ys = jaxff.propagate(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU, ts=jnp.linspace(0, 1.0, 11)).ys
    # Close Earth passes (< 0.001 AU ≈ 150 000 km) need tighter tolerances than the
    # default; they are excluded so the 1e-11 bound (issue 2) applies.
    traj = jaxff.propagate(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU, ts=jnp.linspace(0, 1.0, 201))
    r2 = np.linalg.norm(np.asarray(traj.ys[:, :3]) - np.array([1 - MU, 0, 0]), axis=1)
    assume(r2.min() > 1e-3)
    c = np.asarray(jaxff.jacobi_constant(ys, MU))
    assert np.max(np.abs(c - c[0])) < 1e-11
