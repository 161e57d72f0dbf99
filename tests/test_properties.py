"""Property tests (issue 9, hypothesis): conservation, symmetry, symplecticity, OPTICs fixed
point, vmap = loop, determinism. Shapes are fixed so each property compiles once."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jaxff

MU = jaxff.SUN_EARTH_THESIS.mu
L1 = float(np.asarray(jaxff.libration_points(MU))[0, 0])
HALO = jaxff.correct_halo(
    MU, jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]), 1.53, fix="x"
)

# Bounded states near L1 (±7.5e5 km, ±1.5 km/s in the thesis's units ×30). Some of them
# reach the Earth within 1.5 time units (hypothesis found (0.9921875, 0, 0, 0, 0.0078125, 0)
# passing 6 900 km from its centre at t ≈ 0.5, where the STM's error is 1e-8, not 1e-13 × |Φ|²),
# so each property assumes a flight clear of the Earth (`_clear_of_earth`).
near_l1 = st.tuples(
    st.floats(L1 - 0.005, L1 + 0.005),
    st.floats(-0.005, 0.005),
    st.floats(-0.005, 0.005),
    st.floats(-0.01, 0.01),
    st.floats(-0.01, 0.01),
    st.floats(-0.01, 0.01),
).map(lambda s: jnp.asarray(s))
durations = st.floats(0.1, 1.5)


def _clear_of_earth(state, t, r_min=1e-3):
    """The flight from `state` over [0, t] stays ≥ r_min (1e-3 AU ≈ 150 000 km, ~24 Earth
    radii: outside it Earth's gravity gradient is below ~1e-3 of the Sun's ×1e3) from the Earth."""
    tr = jaxff.propagate(jaxff.cr3bp_rhs, state, 0.0, t, MU, ts=jnp.linspace(0.0, t, 400), rtol=1e-10, atol=1e-10)
    return float(jnp.min(jnp.linalg.norm(tr.ys[:, :3] - jnp.array([1.0 - MU, 0.0, 0.0]), axis=1))) >= r_min


@settings(max_examples=20, deadline=None)
@given(state=near_l1, t=durations)
def test_jacobi_constant_is_conserved(state, t):
    assume(_clear_of_earth(state, t))
    end = jaxff.flow(jaxff.cr3bp_rhs, state, 0.0, t, MU, rtol=1e-13, atol=1e-13)
    c0, c1 = jaxff.jacobi_constant(state, MU), jaxff.jacobi_constant(end, MU)
    # Dopri8 at 1e-13 keeps C to ~1e-12 over these arcs (C ≈ 3; 1e-11 leaves a margin of 10).
    assert abs(float(c1 - c0)) < 1e-11


@settings(max_examples=20, deadline=None)
@given(state=near_l1, t=durations)
def test_mirror_symmetry_under_time_reversal(state, t):
    assume(_clear_of_earth(state, t))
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
    assume(_clear_of_earth(state, t))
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
        # vmap changes XLA's fusion and so the rounding inside each step (a residual at the
        # 1e-13 tolerance may then take one step more or less). Newton throughout: measured
        # ≤ 1.4e-15 apart (velocities ~1e-2). The default chord steps converge linearly, so a
        # lane stopping one step apart lands on a different iterate under the tolerance:
        # measured 1.6e-14 (issue 19); 5e-14 bounds it, far inside the residual test's own
        # bound ‖Φ_rv⁻¹‖·2·tol ≈ 2e-11.
        np.testing.assert_allclose(batch.state0[k], one.state0, rtol=0, atol=5e-14)
        nb = jaxff.optics(chief, offs, method="newton")
        np.testing.assert_allclose(nb.state0[k], jaxff.optics(chief, offs[k], method="newton").state0, atol=1e-14)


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


EM_MU = 1.215058560962404e-02
_EM_S0, _EM_T = jaxff.richardson_halo(EM_MU, 2, 0.05)
#: The references of tools/basins.py: Sun–Earth L1 (Table 3.3) and Earth–Moon L2 halos.
_REFERENCES = {
    "sun-earth": (MU, HALO, L1),
    "earth-moon": (
        EM_MU,
        jaxff.correct_halo(EM_MU, _EM_S0, _EM_T / 2, fix="x"),
        float(np.asarray(jaxff.libration_points(EM_MU))[1, 0]),
    ),
}
_FREE = {"x": (2, 4), "z": (0, 4)}


def _cr3bp_numpy(t, y, mu):
    # Thesis eq. 2-62 (synodic CR3BP), written out independently of jaxff.cr3bp_rhs.
    x, yy, z, vx, vy, vz = y
    r1 = np.sqrt((x + mu) ** 2 + yy**2 + z**2) ** 3
    r2 = np.sqrt((x - 1 + mu) ** 2 + yy**2 + z**2) ** 3
    ax = 2 * vy + x - (1 - mu) * (x + mu) / r1 - mu * (x - 1 + mu) / r2
    ay = -2 * vx + yy - (1 - mu) * yy / r1 - mu * yy / r2
    az = -(1 - mu) * z / r1 - mu * z / r2
    return [vx, vy, vz, ax, ay, az]


@settings(max_examples=16, deadline=None)
@given(
    system=st.sampled_from(sorted(_REFERENCES)),
    fix=st.sampled_from(["x", "z"]),
    errors=st.tuples(*[st.floats(-0.05, 0.05)] * 3),
)
def test_converged_means_an_independent_propagation_closes(system, fix, errors):
    # Random guesses: a reference halo with relative errors up to 5 % on the free unknowns
    # and on τ (as tools/basins.py: x's error relative to its distance from the libration
    # point). Whatever orbit correct_halo returns, if it says
    # converged then scipy's DOP853 (rtol = atol = 1e-12, a different integrator and an
    # independently written field) over the returned period must close to CLOSURE_TOL =
    # 1e-7, the tolerance `converged` promises: scipy's own error, ~1e-12 per unit time
    # grown by the unstable multiplier (≤ 1.6e3 for these orbits), is ≤ ~1e-8, so a closed
    # orbit passes with a margin and one that misses by more than the promise fails. The
    # trajectory must also go round an orbit (leave its start by > 1e-4; every orbit near
    # these references is larger), which the τ → 0 root of issue 16 would not.
    from scipy.integrate import solve_ivp

    from jaxff.periodic._correct import CLOSURE_TOL

    mu, ref, x_l = _REFERENCES[system]
    guess = np.asarray(ref.state0).copy()
    for i, e in zip(_FREE[fix], errors[:2]):
        guess[i] += e * (abs(guess[i] - x_l) if i == 0 else abs(guess[i]))
    tau = 0.5 * float(ref.period) * (1.0 + errors[2])
    o = jaxff.correct_halo(mu, jnp.asarray(guess), tau, fix=fix, throw=False)
    assert int(o.status) in {int(s) for s in jaxff.Status}
    assert bool(o.converged) == (int(o.status) == jaxff.Status.CONVERGED)
    if not bool(o.converged):
        return
    s0, period = np.asarray(o.state0), float(o.period)
    sol = solve_ivp(_cr3bp_numpy, (0.0, period), s0, method="DOP853", rtol=1e-12, atol=1e-12, args=(mu,))
    assert sol.success
    assert np.max(np.abs(sol.y[:, -1] - s0)) < CLOSURE_TOL
    assert np.max(np.linalg.norm(sol.y[:3] - s0[:3, None], axis=0)) > 1e-4
