"""Section crossings: the first return to y = 0 (method 2) and Poincaré maps (App G)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

HALO = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
HALF_PERIOD = 3.0572831330230423 / 2  # Table 3.3 orbit, from correct_halo


def test_first_crossing_is_the_half_period():
    c = jaxff.first_crossing(jaxff.cr3bp_rhs, HALO, MU)
    assert bool(c.found)
    # Crossing time to 1e-10: the method-1 τ is converged to a 1e-12 residual.
    assert abs(float(c.t) - HALF_PERIOD) < 1e-10
    assert abs(float(c.state[1])) < 1e-14


def test_crossing_derivative_matches_finite_differences():
    # Implicit-function derivative dX(t*)/dX₀ = Φ − f ∂y/∂X₀ / ẏ vs central differences
    # (h = 1e-7: truncation ~h²·|X'''| ≈ 1e-10, rounding ~1e-16/h ≈ 1e-9; |J| ~ 1e3).
    def f(s):
        c = jaxff.first_crossing(jaxff.cr3bp_rhs, s, MU)
        return jnp.concatenate([c.state, c.t[None]])

    jac = np.asarray(jax.jacfwd(f)(HALO))
    h = 1e-7
    for i in (0, 2, 4):  # y₀ ≠ 0 would move the start off the section
        fd = (np.asarray(f(HALO.at[i].add(h))) - np.asarray(f(HALO.at[i].add(-h)))) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-5, atol=1e-5)


def test_no_crossing_reported_as_not_found():
    c = jaxff.first_crossing(jaxff.cr3bp_rhs, HALO, MU, t_max=1.0)
    assert not bool(c.found) and bool(jnp.isnan(c.t))


def test_section_crossings_of_a_halo_every_half_period():
    sc = jaxff.section_crossings(jaxff.cr3bp_rhs, HALO, MU, t_max=4 * HALF_PERIOD - 0.1)
    assert int(sc.count) == 3
    # Before the divergence of Fig. 3-6 the crossings are k·T/2 (1e-8: grows with λ^(t/T)).
    np.testing.assert_allclose(sc.ts[:3], HALF_PERIOD * np.arange(1, 4), atol=1e-8)
    assert np.all(np.abs(np.asarray(sc.states[:3, 1])) < 1e-10)


def test_poincare_map_batch():
    # Planar states on the x axis at one Jacobi constant (App G style map), y = 0, ẏ > 0.
    xs = jnp.linspace(0.9885, 0.9895, 4)
    c0 = float(jaxff.jacobi_constant(HALO, MU))
    u = jax.vmap(lambda x: jaxff.effective_potential(jnp.array([x, 0.0, 0.0]), MU))(xs)
    vy = jnp.sqrt(2 * u - c0)
    states = jnp.zeros((4, 6)).at[:, 0].set(xs).at[:, 4].set(vy)
    pm = jaxff.poincare_map(jaxff.cr3bp_rhs, states, MU, t_max=10.0, max_crossings=8, n_grid=2048)
    assert pm.states.shape == (4, 8, 6) and pm.count.shape == (4,)
    got = np.asarray(pm.states)
    ok = ~np.isnan(got[..., 0])
    assert np.all(np.abs(got[ok][:, 1]) < 1e-9) and np.all(got[ok][:, 4] > 0)
    # Jacobi constant is kept at the crossings (dense output ~1e-11).
    cj = np.asarray(jaxff.jacobi_constant(jnp.asarray(got[ok]), MU))
    np.testing.assert_allclose(cj, c0, atol=1e-9)


def test_section_input_errors():
    with pytest.raises(jaxff.JaxffInputError, match="direction"):
        jaxff.first_crossing(jaxff.cr3bp_rhs, HALO, MU, direction=2)
    with pytest.raises(jaxff.JaxffInputError, match="index"):
        jaxff.first_crossing(jaxff.cr3bp_rhs, HALO, MU, index=6)
