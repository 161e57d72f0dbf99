"""Property tests (issue 9, hypothesis): conservation, symmetry, symplecticity, OPTICs fixed
point, vmap = loop, determinism. Shapes are fixed so each property compiles once."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxff

MU = jaxff.SUN_EARTH_THESIS.mu
L1 = float(np.asarray(jaxff.libration_points(MU))[0, 0])
HALO = jaxff.correct_halo(
    MU, jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]), 1.53, fix="x"
)

# Bounded states near L1 (±7.5e5 km, ±1.5 km/s in the thesis's units ×30): no primary is
# approached within a short flight, so every example is a valid test of the integrator.
near_l1 = st.tuples(
    st.floats(L1 - 0.005, L1 + 0.005),
    st.floats(-0.005, 0.005),
    st.floats(-0.005, 0.005),
    st.floats(-0.01, 0.01),
    st.floats(-0.01, 0.01),
    st.floats(-0.01, 0.01),
).map(lambda s: jnp.asarray(s))
durations = st.floats(0.1, 1.5)


@settings(max_examples=20, deadline=None)
@given(state=near_l1, t=durations)
def test_jacobi_constant_is_conserved(state, t):
    end = jaxff.flow(jaxff.cr3bp_rhs, state, 0.0, t, MU, rtol=1e-13, atol=1e-13)
    c0, c1 = jaxff.jacobi_constant(state, MU), jaxff.jacobi_constant(end, MU)
    # Dopri8 at 1e-13 keeps C to ~1e-12 over these arcs (C ≈ 3; 1e-11 leaves a margin of 10).
    assert abs(float(c1 - c0)) < 1e-11


@settings(max_examples=20, deadline=None)
@given(state=near_l1, t=durations)
def test_mirror_symmetry_under_time_reversal(state, t):
    # CR3BP symmetry: if X(t) solves it, so does M X(−t), M = diag(1, −1, 1, −1, 1, −1).
    fwd = jaxff.flow(jaxff.cr3bp_rhs, state, 0.0, t, MU, rtol=1e-13, atol=1e-13)
    back = jaxff.flow(jaxff.cr3bp_rhs, jaxff.mirror_state(state), 0.0, -t, MU, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(back, jaxff.mirror_state(fwd), atol=1e-11)


def _canonical_form():
    # In canonical coordinates (q, p = v + ω × q), the flow is symplectic: ΦᵀJΦ = J. In the
    # (q, v) coordinates jaxff uses, Φ preserves Tᵀ J T with p = T(q, v).
    k = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t = np.block([[np.eye(3), np.zeros((3, 3))], [k, np.eye(3)]])
    j = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
    return t.T @ j @ t


@settings(max_examples=15, deadline=None)
@given(state=near_l1, t=durations)
def test_stm_is_symplectic(state, t):
    _, phi = jaxff.flow_stm(jaxff.cr3bp_rhs, state, 0.0, t, MU, rtol=1e-13, atol=1e-13)
    w = _canonical_form()
    phi = np.asarray(phi)
    scale = np.max(np.abs(phi)) ** 2
    # Φ has entries up to ~1e2 here; the form is preserved to ~1e-13 × |Φ|².
    np.testing.assert_allclose(phi.T @ w @ phi, w, atol=1e-11 * scale)


@settings(max_examples=8, deadline=None)
@given(dv=st.tuples(*[st.floats(-2e-6, 2e-6)] * 3))
def test_optics_on_the_chief_returns_the_chief_velocity(dv):
    chief = jaxff.Chief.from_orbit(HALO)
    d = jaxff.optics(chief, jnp.zeros(3), velocity_guess=HALO.state0[3:] + jnp.asarray(dv))
    # The chief's velocity is the locally unique periodic one: back to 1e-11 (Newton tol 1e-13
    # on position, /|Φ_rv| ~ 1e2 on velocity).
    np.testing.assert_allclose(d.state0[3:], HALO.state0[3:], atol=1e-11)


def test_vmap_of_optics_equals_a_loop():
    chief = jaxff.Chief.from_orbit(HALO)
    offs = jaxff.formation_offset(
        1.0 / 1.496e8, jnp.radians(jnp.array([-30.0, 45.0, 100.0])), jnp.radians(jnp.array([90.0, 0.0, 20.0]))
    )
    batch = jaxff.optics(chief, offs)
    for k in range(3):
        one = jaxff.optics(chief, offs[k])
        # vmap changes XLA's fusion and so the rounding inside each Newton step (a residual
        # at the 1e-13 tolerance may then take one step more or less): measured ≤ 1.4e-15
        # apart (velocities ~1e-2); 1e-14 bounds it.
        np.testing.assert_allclose(batch.state0[k], one.state0, rtol=0, atol=1e-14)


_DETERMINISM = """
import jax; jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, jaxff
o = jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]), 1.53, fix="x")
print(o.state0.tobytes().hex(), float(o.period).hex())
"""


def test_determinism_bit_identical_across_runs():
    a = jax.jit(lambda s: jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU))(HALO.state0)
    b = jax.jit(lambda s: jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, 1.0, MU))(HALO.state0)
    assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    run = subprocess.run([sys.executable, "-c", _DETERMINISM], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    # Another process (fresh JIT compilation) gives the same bits as this one.
    assert run.stdout.split() == [np.asarray(HALO.state0).tobytes().hex(), float(HALO.period).hex()]
