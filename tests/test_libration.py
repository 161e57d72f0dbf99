"""Thesis 2.3: libration points (Table 2.1, 2.2), eigenvalues (Table 2.3, 2.4),
Jacobi constants (Table 2.5)."""

import numpy as np
import pytest

import jaxff

MU = jaxff.SUN_EARTH_THESIS.mu
AU = jaxff.SUN_EARTH_THESIS.length_km


def test_table_2_2_positions():
    L = np.asarray(jaxff.libration_points(MU))
    # Table 2.2 prints 14 decimals; 1e-11 is the tolerance and leaves room
    # for the thesis's own root-finder tolerance.
    assert abs(L[0, 0] - 0.98998643221187) <= 1e-11
    assert abs(L[1, 0] - 1.01007474491390) <= 1e-11
    assert abs(L[2, 0] - (-1.00000126667188)) <= 1e-11
    assert abs(L[3, 0] - 0.499996959987480) <= 1e-14
    assert abs(L[3, 1] - 0.86602540378444) <= 1e-14
    assert abs(L[4, 1] + 0.86602540378444) <= 1e-14
    assert np.all(L[:, 2] == 0.0)


def test_table_2_2_distances_km():
    L = np.asarray(jaxff.libration_points(MU))
    earth_x = 1.0 - MU
    # Distances from the Earth–Moon barycentre in km; Table 2.2 prints 16 digits, but
    # 1e-11 in x is 1.5 m, so compare to 2 m.
    assert abs((earth_x - L[0, 0]) * AU - 1.497553639413139e6) < 2.0
    assert abs((L[1, 0] - earth_x) * AU - 1.507615165962172e6) < 2.0
    assert abs((earth_x - L[2, 0]) * AU - 299.1954760320168e6) < 2.0
    assert abs(L[0, 0] * AU - 148.0998622411871e6) < 2.0


@pytest.mark.parametrize("point", [1, 2, 3])
def test_table_2_1_quintic_roots_equal_libration_points(point):
    # Independent route: the thesis's quintic coefficients (Table 2.1) and numpy.roots.
    coeffs = jaxff.collinear_quintic_coefficients(MU, point)
    roots = np.roots(coeffs)
    real = roots[np.abs(roots.imag) < 1e-9].real
    x = float(jaxff.libration_points(MU)[point - 1, 0])
    # numpy.roots (companion-matrix eigenvalues) is accurate to ~1e-13 here.
    assert np.min(np.abs(real - x)) < 1e-12


def test_points_are_equilibria():
    L = jaxff.libration_points(MU)
    for p in range(5):
        state = np.concatenate([np.asarray(L[p]), np.zeros(3)])
        f = np.asarray(jaxff.cr3bp_rhs(0.0, state, MU))
        assert np.max(np.abs(f)) < 1e-13


def test_table_2_5_jacobi_constants():
    L = np.asarray(jaxff.libration_points(MU))
    expected = [3.000897861039225, 3.000893807647872, 3.000003040012327, 2.999996959996722, 2.999996959996722]
    for p in range(5):
        c = float(jaxff.jacobi_constant(np.concatenate([L[p], np.zeros(3)]), MU))
        assert abs(c - expected[p]) <= 1e-12, (p + 1, c)


def test_table_2_3_L1_eigenvalues_erratum():
    # The thesis prints ±1.4141, ±1.2670, ±2.3675i (wrong); the correct values are
    # ±2.5327, ±2.0865i, ±2.0152i (docs/errata.md). Two routes: eigen-solve of the
    # autodiff Jacobian and the corrected closed form.
    eig = np.asarray(jaxff.libration_eigenvalues(MU, 1))
    closed = np.asarray(jaxff.collinear_eigenvalues_closed_form(MU, 1))
    np.testing.assert_allclose(eig, closed, atol=1e-12)
    np.testing.assert_allclose(eig, [2.5327, -2.5327, 2.0865j, -2.0865j, 2.0152j, -2.0152j], atol=5e-5)
    assert abs(float(jaxff.collinear_gamma(MU, 1)) - 4.0611) < 5e-5


def test_table_2_3_L2_eigenvalues_match_thesis():
    eig = np.asarray(jaxff.libration_eigenvalues(MU, 2))
    # Thesis: ±2.4843, ±2.0570i, ±1.9851i; γ = 3.9405. Printed to 4 decimals.
    np.testing.assert_allclose(eig, [2.4843, -2.4843, 2.0570j, -2.0570j, 1.9851j, -1.9851j], atol=5e-5)
    assert abs(float(jaxff.collinear_gamma(MU, 2)) - 3.9405) < 5e-5
    np.testing.assert_allclose(eig, jaxff.collinear_eigenvalues_closed_form(MU, 2), atol=1e-12)


def test_table_2_3_L3_eigenvalues_erratum():
    # Thesis prints ±1, ±0.7494, ±1.8872i with γ = −1 (wrong). With γ = 1 + (7/8)μ+…
    # the saddle is weak: λ ≈ ±√(21μ/8), ω_xy ≈ ω_z ≈ 1.
    eig = np.asarray(jaxff.libration_eigenvalues(MU, 3))
    np.testing.assert_allclose(eig, jaxff.collinear_eigenvalues_closed_form(MU, 3), atol=1e-12)
    assert abs(eig[0].real - np.sqrt(21 * MU / 8)) < 1e-6
    assert abs(eig[2].imag - 1.0) < 1e-5 and abs(eig[4].imag - 1.0) < 1e-5


@pytest.mark.parametrize("point", [4, 5])
def test_table_2_4_triangular_eigenvalues(point):
    eig = np.asarray(jaxff.libration_eigenvalues(MU, point))
    # Thesis: ±1.0000i twice and ±0.0045i; all purely imaginary (stable).
    assert np.max(np.abs(eig.real)) < 1e-10
    np.testing.assert_allclose(np.abs(eig.imag), [1, 1, 1, 1, 0.0045, 0.0045], atol=5e-5)
    # Closed form of the slow (long-period) mode for small μ: ω² ≈ 27μ/4.
    assert abs(abs(eig[4].imag) - np.sqrt(27 * MU / 4)) < 1e-7


def test_stability_classification():
    for p in (1, 2, 3):
        s = jaxff.libration_stability(MU, p)
        assert not s.stable and s.kind == "saddle x center x center"
    assert jaxff.libration_stability(MU, 4).stable
    # Routh's criterion: above μ ≈ 0.0385 the triangular points turn unstable.
    assert jaxff.libration_stability(0.03, 4).stable
    assert not jaxff.libration_stability(0.05, 4).stable
    assert abs(jaxff.ROUTH_MU - 0.0385208965) < 1e-9


def test_thesis_jacobian_has_sign_errors():
    # The thesis's F41 (eq. 2-81) has −3(1−μ)(x+μ)²/r₁⁵; the autodiff Jacobian has +.
    L1 = np.asarray(jaxff.libration_points(MU)[0])
    x = L1[0]
    a = np.asarray(jaxff.cr3bp_jacobian(np.concatenate([L1, np.zeros(3)]), MU))
    r1, r2 = abs(x + MU), abs(x - 1 + MU)
    correct = (
        1 - (1 - MU) / r1**3 + 3 * (1 - MU) * (x + MU) ** 2 / r1**5 - MU / r2**3 + 3 * MU * (x - 1 + MU) ** 2 / r2**5
    )
    thesis = (
        1 - (1 - MU) / r1**3 - 3 * (1 - MU) * (x + MU) ** 2 / r1**5 - MU / r2**3 - 3 * MU * (x - 1 + MU) ** 2 / r2**5
    )
    assert abs(a[3, 0] - correct) < 1e-9 * abs(correct)
    assert abs(a[3, 0] - thesis) > 1.0


def test_libration_points_other_systems():
    # Earth–Moon L1/L2 distances from the Moon: 58 020 km and 64 520 km (standard values,
    # e.g. Koon et al. 2011 Table 2.1 gives γ1 = 0.15093, γ2 = 0.16783).
    em = jaxff.EARTH_MOON
    L = np.asarray(jaxff.libration_points(em.mu))
    assert abs((1 - em.mu - L[0, 0]) - 0.15093) < 2e-4
    assert abs((L[1, 0] - 1 + em.mu) - 0.16783) < 2e-4
    # μ = 1/2: L1 at the origin by symmetry.
    assert abs(float(jaxff.libration_points(0.5)[0, 0])) < 1e-15


@pytest.mark.parametrize("bad", [0, 6, -1, *(pytest.param(b, marks=pytest.mark.ill_typed) for b in (1.5, "L1", None))])
def test_unknown_point_rejected(bad):
    with pytest.raises(jaxff.JaxffInputError, match="libration point"):
        jaxff.libration_eigenvalues(MU, bad)


@pytest.mark.parametrize("mu", [0.0, 0.7, -1e-3, float("inf")])
def test_invalid_mu_libration(mu):
    with pytest.raises(jaxff.JaxffInputError, match="mass ratio"):
        jaxff.libration_points(mu)


def test_eq_2_89_sextic_erratum():
    # The thesis's expanded characteristic polynomial has λ² coefficient −3γ²+2γ+1;
    # expanding its own factored form (λ²+γ)(λ⁴+(2−γ)λ²+(1+2γ)(1−γ)) gives −3γ²+3γ+1.
    g = float(jaxff.collinear_gamma(MU, 1))
    eig = np.asarray(jaxff.libration_eigenvalues(MU, 1))
    corrected = np.roots([1, 0, 2, 0, -3 * g * g + 3 * g + 1, 0, g * (1 + g - 2 * g * g)])
    printed = np.roots([1, 0, 2, 0, -3 * g * g + 2 * g + 1, 0, g * (1 + g - 2 * g * g)])

    def worst_match(roots):  # largest distance from an eigenvalue to its nearest root
        return max(np.min(np.abs(roots - e)) for e in eig)

    assert worst_match(corrected) < 1e-9
    assert worst_match(printed) > 0.1
