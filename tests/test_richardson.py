"""Richardson (1980) third-order halo orbits: coefficients re-derived independently,
and the published Sun–Earth L1 example (A_z = 110 000 km)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff
from jaxff._cr3bp import _grad_u
from jaxff.periodic._richardson import _coefficients

R_KM = jaxff.SUN_EARTH_THESIS.length_km
DAYS = jaxff.SUN_EARTH_THESIS.time_s / 86400.0


@pytest.mark.parametrize("point", [1, 2])
def test_legendre_coefficients_equal_potential_derivatives(point):
    # c_n are the Legendre coefficients of the potential about L: along the x axis the
    # scaled force is (1 + 2c₂)x + 3c₃x² + 4c₄x³ + …, so c₃ = γ U'''/6 and c₄ = γ² U''''/24.
    co = jaxff.richardson_coefficients(MU, point)
    fx = lambda x: _grad_u(x, 0.0, 0.0, MU)[0]  # noqa: E731
    d1 = jax.grad(fx)(co.x_point)
    d2 = jax.grad(jax.grad(fx))(co.x_point)
    d3 = jax.grad(jax.grad(jax.grad(fx)))(co.x_point)
    g = float(co.gamma)
    np.testing.assert_allclose(float(d1), 1 + 2 * float(co.c2), rtol=1e-12)
    np.testing.assert_allclose(g * float(d2) / 6, float(co.c3), rtol=1e-10)
    np.testing.assert_allclose(g**2 * float(d3) / 24, float(co.c4), rtol=1e-9)
    # λ is the in-plane frequency of the linearised flow (L1: 2.086453, erratum E1).
    eig = np.asarray(jaxff.libration_eigenvalues(MU, point))
    freqs = np.abs(eig.imag[np.abs(eig.real) < 1e-9])
    assert np.min(np.abs(freqs - float(co.lam))) < 1e-9


def _harmonic(f, t, n, kind):
    return 2 * np.mean(f * (np.cos(n * t) if kind == "c" else np.sin(n * t)))


def _balance(co, ax, az):
    """Harmonic balance of Richardson's equations, truncated at c₄, for given amplitudes.

    Returns the coefficients the third-order solution must have, computed from the
    first- and second-order terms only: (A, B, Z) such that x₃ = A cos 3τ, y₃ = B sin 3τ,
    z₃ = Z cos 3τ, and the second-order (x₂₀, x₂₂, y₂₂).
    """
    c2, c3, c4, lam, k = (float(getattr(co, n)) for n in ("c2", "c3", "c4", "lam", "k"))
    t = 2 * np.pi * np.arange(128) / 128
    x1, y1, z1 = -ax * np.cos(t), k * ax * np.sin(t), az * np.cos(t)
    # Second order: solve from the quadratic (c₃) terms.
    rx = 1.5 * c3 * (2 * x1**2 - y1**2 - z1**2)
    ry = -3 * c3 * x1 * y1
    x20 = -np.mean(rx) / (1 + 2 * c2)
    m2 = np.array([[-(4 * lam**2 + 1 + 2 * c2), -4 * lam], [-4 * lam, -(4 * lam**2 - c2 + 1)]])
    x22, y22 = np.linalg.solve(m2, [_harmonic(rx, t, 2, "c"), _harmonic(ry, t, 2, "s")])
    rz = -3 * c3 * x1 * z1
    z22 = _harmonic(rz, t, 2, "c") / (-3 * lam**2)  # z̈ + λ²z at 2τ
    z20 = np.mean(rz) / lam**2
    x2, y2, z2 = x20 + x22 * np.cos(2 * t), y22 * np.sin(2 * t), z20 + z22 * np.cos(2 * t)
    # Third order at 3τ: cross terms of first × second order, and cubic (c₄) terms.
    rx3 = 1.5 * c3 * (4 * x1 * x2 - 2 * y1 * y2 - 2 * z1 * z2) + 2 * c4 * x1 * (2 * x1**2 - 3 * y1**2 - 3 * z1**2)
    ry3 = -3 * c3 * (x1 * y2 + x2 * y1) - 1.5 * c4 * y1 * (4 * x1**2 - y1**2 - z1**2)
    rz3 = -3 * c3 * (x1 * z2 + x2 * z1) + c4 * z1 * (-6 * x1**2 + 1.5 * (y1**2 + z1**2))
    m3 = np.array([[-(9 * lam**2 + 1 + 2 * c2), -6 * lam], [-6 * lam, -(9 * lam**2 - c2 + 1)]])
    a3, b3 = np.linalg.solve(m3, [_harmonic(rx3, t, 3, "c"), _harmonic(ry3, t, 3, "s")])
    z3 = _harmonic(rz3, t, 3, "c") / (-8 * lam**2)
    return x20, x22, y22, z20, z22, a3, b3, z3


@pytest.mark.parametrize("point", [1, 2])
def test_second_and_third_order_coefficients_by_harmonic_balance(point):
    co = _coefficients(jnp.asarray(MU), point)
    g = {n: float(getattr(co, n)) for n in co.__dataclass_fields__}
    # A_z = 0 isolates the A_x² and A_x³ coefficients; A_x = 0 the A_z² ones
    # (the series is homogeneous in the amplitudes, so unit amplitudes suffice).
    x20, x22, y22, _, _, a3, b3, _ = _balance(co, 1.0, 0.0)
    np.testing.assert_allclose([x20, x22, y22], [g["a21"], g["a23"], g["b21"]], rtol=1e-12)
    np.testing.assert_allclose([a3, b3], [g["a31"], g["b31"]], rtol=1e-12)
    x20, x22, y22, z20, z22, _, _, _ = _balance(co, 0.0, 1.0)
    np.testing.assert_allclose([x20, x22, y22], [g["a22"], -g["a24"], -g["b22"]], rtol=1e-12)
    # A_x A_z² terms: subtract the A_x³ part.
    _, _, _, z20, z22, a3_11, b3_11, z3_11 = _balance(co, 1.0, 1.0)
    np.testing.assert_allclose([z22, z20], [g["d21"], -3 * g["d21"]], rtol=1e-12)
    np.testing.assert_allclose([a3_11 - g["a31"], b3_11 - g["b31"]], [-g["a32"], -g["b32"]], rtol=1e-11)
    # z₃ = d₃₂ A_z A_x² − d₃₁ A_z³; (1, 1) gives d₃₂ − d₃₁, (0, 1) gives −d₃₁.
    z3_01 = _balance(co, 0.0, 1.0)[7]
    np.testing.assert_allclose([z3_01, z3_11 - z3_01], [-g["d31"], g["d32"]], rtol=1e-11)


@pytest.mark.parametrize("point", [1, 2])
def test_a31_is_3c3_not_2c3(point):
    # The disputed coefficient: the balance above fixes a31; the "2 c3" variant misses it.
    right = float(_coefficients(jnp.asarray(MU), point).a31)
    wrong = float(_coefficients(jnp.asarray(MU), point, a31_c3_factor=2.0).a31)
    a3 = _balance(_coefficients(jnp.asarray(MU), point), 1.0, 0.0)[5]
    assert abs(a3 - right) < 1e-12 * abs(right)
    assert abs(a3 - wrong) > 5e-3 * abs(right)  # ~1 % off for Sun–Earth L1/L2


def test_richardson_example_sun_earth_l1_az_110000_km():
    # Richardson (1980), Sun–Earth L1, A_z = 110 000 km: A_x ≈ 206 000 km,
    # A_y ≈ 665 000 km, T ≈ 177.7 d. We correct the third-order guess and compare.
    state0, period = jaxff.richardson_halo(MU, 1, 110000.0 / R_KM)
    assert abs(float(period) * DAYS - 177.7) < 0.05  # the analytic period itself
    orbit = jaxff.correct_halo(MU, state0, period / 2, fix="z")
    assert int(orbit.iterations) <= 6
    ts = jnp.linspace(0.0, orbit.period, 2001)
    ys = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, orbit.period, MU, ts=ts).ys)
    ax_km = 0.5 * (ys[:, 0].max() - ys[:, 0].min()) * R_KM
    ay_km = np.abs(ys[:, 1]).max() * R_KM
    t_days = float(orbit.period) * DAYS
    # Third-order theory errs by O(A²) relative, (A_x/γ)² ≈ 0.14² ≈ 2 %: the exact
    # orbit is 208 300 km, 668 200 km and 177.86 d (1.1 %, 0.5 %, 0.09 % off).
    assert abs(ax_km - 206000) / 206000 < 0.02
    assert abs(ay_km - 665000) / 665000 < 0.01
    assert abs(t_days - 177.7) < 0.3
    # Northern (default): the largest |z| excursion is towards +z.
    assert ys[:, 2].max() > -ys[:, 2].min()


@pytest.mark.parametrize("point", [1, 2])
def test_richardson_guesses_converge_under_vmap(point):
    azs = jnp.array([50e3, 150e3, 300e3, 500e3]) / R_KM
    fam = jaxff.halo_family_richardson(MU, point, azs)
    assert bool(jnp.all(fam.converged)) and int(jnp.max(fam.iterations)) <= 8
    south = jaxff.halo_family_richardson(MU, point, azs[:1], northern=False)
    # Class I and II are mirror images in z.
    np.testing.assert_allclose(south.state0[0, 2], -fam.state0[0, 2], atol=1e-12)
    for i in range(len(fam)):
        ys = jaxff.richardson_orbit(MU, point, azs[i], jnp.linspace(0, float(fam.period[i]), 200))
        assert float(jnp.max(ys[:, 2])) > -float(jnp.min(ys[:, 2]))  # northern


def test_richardson_bad_input():
    with pytest.raises(jaxff.JaxffInputError, match="L1 and L2"):
        jaxff.richardson_halo(MU, 3, 1e-3)
    with pytest.raises(jaxff.JaxffInputError, match=">= 0"):
        jaxff.richardson_halo(MU, 1, -1e-3)
    with pytest.raises(jaxff.JaxffInputError, match="finite"):
        jaxff.richardson_halo(MU, 1, float("nan"))
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.richardson_halo(0.7, 1, 1e-3)
