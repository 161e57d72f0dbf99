"""`propagate_relative`'s default stepping (issue 19): uniform Dopri8 steps whose every step
passes the adaptive controller's error test, else the adaptive solve (the previous default).

Chief of Table 8.1: a = 7092 km, e = 0, i = 70°, Ω = 45°, ω = M = 0.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import JaxffInputError, leo
from jaxff.leo import _dynamics

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

CHIEF = leo.ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)
T = float(CHIEF.period)
REL0 = jnp.array([-0.5, 0.0, 1.0, 0.0, 1.0567e-3, 0.0])  # Table 8.2's PCO state (km, km/s)


def test_default_matches_the_previous_default_over_90_orbits():
    # The benchmark's call: OPTICs XZ deputy, 90 orbits, 100 samples per orbit. The previous
    # default (adaptive Dopri8, rtol 1e-12) and the uniform one differ by 8e-9 km and 5e-12 km/s
    # (measured); each is within 3e-9 (uniform) and 7e-9 km (adaptive) of an rtol-1e-14 solve,
    # so the difference is the adaptive solve's own global error (along-track, growing with
    # time). Bounds: 5e-8 km, 5e-11 km/s — 6× and 10× the measured difference; a step-grid
    # or dense-output mistake is ≥ 1e-6 km (a sample θ off by 1e-9 of a step is 1e-6 km).
    # leo.optics(CHIEF, pos, velocity_guess=leo.cw_velocity_guess(CHIEF, pos, "xz")).state0 for
    # pos = (0, 0.8660254, 0.4330127) km, to the digits printed here (any state would do).
    s0 = jnp.array([0.0, 0.8660254, 0.4330127, 4.5773744e-04, -8.58586429e-08, -4.8691958e-11])
    new = leo.propagate_relative(CHIEF, s0, 90)
    old = leo.propagate_relative(CHIEF, s0, 90, stepping="adaptive")
    assert new.states.shape == old.states.shape == (9001, 6)
    np.testing.assert_array_equal(new.ts, old.ts)
    np.testing.assert_allclose(new.states[:, :3], old.states[:, :3], rtol=0, atol=5e-8)
    np.testing.assert_allclose(new.states[:, 3:], old.states[:, 3:], rtol=0, atol=5e-11)
    # The chief's absolute ECI state: 3e-5 km apart after 90 orbits (rtol 1e-12 of 7 000 km
    # per step, accumulated along-track); 3e-4 km bound.
    np.testing.assert_allclose(new.chief, old.chief, rtol=0, atol=3e-4)
    # The check that kept the uniform answer: every step passed the adaptive test (measured
    # largest step error 0.41 at the 60 steps per orbit used; 1.97 at 50).
    ts = _dynamics._times(CHIEF, 90, None)
    n = _dynamics._uniform_count(CHIEF, ts, leo.LEO_INTEGRATOR)
    assert n == 90 * 60
    states, _, e_max = _dynamics._reference_uniform(CHIEF, s0, ts, True, leo.LEO_INTEGRATOR, n)
    assert 0.0 < float(e_max) <= 1.0
    np.testing.assert_array_equal(states, new.states)


def test_a_failed_step_check_falls_back_to_the_adaptive_solve(monkeypatch):
    # Force the check to fail: 20 steps per orbit (largest step error ~2e4, far above 1).
    ts = jnp.linspace(0.0, 2 * T, 201)
    _, _, e_max = _dynamics._reference_uniform(CHIEF, REL0, ts, True, leo.LEO_INTEGRATOR, 40)
    assert float(e_max) > 10.0
    monkeypatch.setattr(_dynamics, "_UNIFORM_PER_ORBIT", 20)
    old = leo.propagate_relative(CHIEF, REL0, 2, stepping="adaptive")
    # Eager: the adaptive program itself, so the same bits.
    got = leo.propagate_relative(CHIEF, REL0, 2)
    np.testing.assert_array_equal(got.states, old.states)
    np.testing.assert_array_equal(got.chief, old.chief)
    # Under jit (rel_state0 traced): the lax.cond takes the adaptive branch; another program,
    # so roundoff-level differences only (1e-12 km, 1e-15 km/s bounds; the uniform answer at
    # 20 steps per orbit is 1e-3 km off).
    jitted = jax.jit(lambda r: leo.propagate_relative(CHIEF, r, 2).states)(REL0)
    np.testing.assert_allclose(jitted[:, :3], old.states[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(jitted[:, 3:], old.states[:, 3:], rtol=0, atol=1e-15)


def test_vmap_of_the_default_gives_the_eager_answer():
    # Traced rel_state0: uniform steps and the adaptive fallback in one program (a lax.cond,
    # both branches under vmap, selected per deputy). The check passes here, so the uniform
    # answer. Another compiled program than the eager one: roundoff in g(r_c + δr) − g(r_c),
    # ~1e-12 relative per evaluation, gives 2.5e-12 km over two orbits (measured); bounds
    # 1e-11 km, 1e-14 km/s. The adaptive answer is 1.8e-10 km away, so a branch taken wrongly
    # fails. (jit with a failing check: the fallback test.)
    rel1 = REL0.at[0].set(-0.4)
    batch = jax.vmap(lambda r: leo.propagate_relative(CHIEF, r, 2).states)(jnp.stack([REL0, rel1]))
    for got, r in zip(batch, (REL0, rel1)):
        want = leo.propagate_relative(CHIEF, r, 2).states
        np.testing.assert_allclose(got[:, :3], want[:, :3], rtol=0, atol=1e-11)
        np.testing.assert_allclose(got[:, 3:], want[:, 3:], rtol=0, atol=1e-14)


def test_arbitrary_sample_times_use_the_dense_output():
    # Sample times off the step grid (random, sorted, both ends included): the interpolant of
    # each step against the adaptive solve's own dense output at the same times. Measured
    # 4e-10 km over 3 orbits; bound 1e-8 km (the interpolant's error at this step size is
    # ~1e-10 km, a wrong θ or step index is > 1e-4 km).
    rng = np.random.default_rng(0)
    ts = np.concatenate([[0.0], np.sort(rng.uniform(0, 3 * T, 60)), [3 * T]])
    new = leo.propagate_relative(CHIEF, REL0, 3, ts=jnp.asarray(ts))
    old = leo.propagate_relative(CHIEF, REL0, 3, ts=jnp.asarray(ts), stepping="adaptive")
    np.testing.assert_allclose(new.states[:, :3], old.states[:, :3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(new.states[:, 3:], old.states[:, 3:], rtol=0, atol=1e-11)
    with pytest.raises(JaxffInputError, match="increasing"):  # not monotone: refused, not mis-sampled
        leo.propagate_relative(CHIEF, REL0, 3, ts=jnp.asarray([0.0, 2 * T, T, 3 * T]))
    with pytest.raises(JaxffInputError, match="stepping"):
        leo.propagate_relative(CHIEF, REL0, 3, stepping="fixed")


def test_step_count_rules():
    ts = jnp.linspace(0.0, 10 * T, 1001)
    count = _dynamics._uniform_count
    assert count(CHIEF, ts, leo.LEO_INTEGRATOR) == 600  # 60 per orbit at rtol 1e-12
    # (1e-12/rtol)^(1/8): rtol 1e-10 → 60/10^(1/4) = 33.7 per orbit.
    assert count(CHIEF, ts, jaxff.Integrator(rtol=1e-10, atol=1e-11)) == math.ceil(600 / 10**0.25)
    # (1 − e)^(−3): e = 0.1 → 82.3 per orbit (one period of that chief is T too: same a).
    ecc = leo.ChiefOrbit.from_degrees(7092, 0.1, 70, 45, 0, 0)
    assert count(ecc, ts, leo.LEO_INTEGRATOR) == math.ceil(600 / 0.9**3)
    # Adaptive: e > 0.2, another method, an empty span, more steps than max_steps, a traced
    # chief (the count is static).
    assert count(leo.ChiefOrbit.from_degrees(9000, 0.25, 70, 45, 0, 0), ts, leo.LEO_INTEGRATOR) is None
    assert count(CHIEF, ts, jaxff.Integrator(method="tsit5", rtol=1e-10, atol=1e-10)) is None
    assert count(CHIEF, jnp.zeros(3), leo.LEO_INTEGRATOR) is None
    assert count(CHIEF, ts, jaxff.Integrator(rtol=1e-12, atol=1e-13, max_steps=599)) is None  # the limit holds
    seen = []
    jax.eval_shape(lambda c: seen.append(count(c, ts, leo.LEO_INTEGRATOR)), CHIEF)
    assert seen == [None]


def test_factored_gravity_equals_two_body_plus_j2_acceleration():
    # `_gravity` (the field of every LEO propagation) is two-body + J2 factored to one division
    # and one square root; `j2_acceleration` (eq. A-68) is the public, term-by-term form. Same
    # physics: equal to rounding at LEO and GEO radii, off the equator and on it, one state and
    # a (2, 3) batch. Measured ≤ 6e-16 relative; bound 1e-14 (a wrong factor is ≥ 1e-3).
    rng = np.random.default_rng(7)
    rs = np.concatenate([rng.normal(size=(20, 3)) * 7000.0, [[42164.0, 0.0, 0.0], [0.0, 0.0, 6700.0]]])
    args = (CHIEF.mu, CHIEF.r_earth, CHIEF.j2)
    ref = np.stack(
        [np.asarray(leo.j2_acceleration(jnp.asarray(r), *args)) - args[0] * r / np.linalg.norm(r) ** 3 for r in rs]
    )
    got = np.asarray(_dynamics._gravity(jnp.asarray(rs), *args))
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=0)
    np.testing.assert_allclose(np.asarray(_dynamics._gravity(jnp.asarray(rs[0]), *args)), ref[0], rtol=1e-14, atol=0)
