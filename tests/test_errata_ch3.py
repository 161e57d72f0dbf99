"""Evidence for the chapter-3 errata E7, E8 (docs/errata.md)."""

from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
from conftest import MU

import jaxff
from jaxff._sections import first_crossing
from jaxff.periodic._correct import _CROSSING_FREE

HALO = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])


def test_method_2_tangent_sign():
    # E7: the 2×3 Jacobian of (ẋ, ż) at the first y = 0 crossing w.r.t. (x, z, ẏ).
    def f(u):
        c = first_crossing(jaxff.cr3bp_rhs, HALO.at[_CROSSING_FREE].set(u), MU)
        return jnp.stack([c.state[3], c.state[5]])

    g = np.asarray(jax.jacfwd(f)(HALO[_CROSSING_FREE]))
    (f1x, f1z, f1y), (f2x, f2z, f2y) = g
    k1 = f1z * f2y - f1y * f2z
    k2 = -f1x * f2y + f1y * f2x
    k3_thesis = -f1x * f2z + f1z * f2x
    k_thesis = np.array([k1, k2, k3_thesis])
    k_right = np.cross(g[0], g[1])
    np.testing.assert_allclose(k_right[:2], [k1, k2], rtol=1e-12)  # K₁, K₂ are right
    scale = np.linalg.norm(g) * np.linalg.norm(k_right)
    assert np.max(np.abs(g @ k_right)) < 1e-12 * scale  # a tangent of the solution curve
    assert np.max(np.abs(g @ k_thesis)) > 1e-3 * scale  # the printed K leaves it


def _adams_bashforth(n):
    # β_j = (1/h)∫_{t_i}^{t_i+h} ℓ_j(t) dt for the Lagrange basis on t_i, t_i−h, …
    # (exact rational arithmetic via polynomial coefficients).
    coeffs = []
    for j in range(n):
        poly = [Fraction(1)]
        for m in range(n):
            if m == j:
                continue
            # factor (s + m)/(m − j) in s = (t − t_i)/h, node t_i − m h at s = −m
            new = [Fraction(0)] * (len(poly) + 1)
            for d, c in enumerate(poly):
                new[d] += c * m / (m - j)
                new[d + 1] += c / (m - j)
            poly = new
        coeffs.append(sum(c / (d + 1) for d, c in enumerate(poly)))
    return coeffs


def test_adams_bashforth_table_3_2():
    # E8: rows 1–4 of Table 3-2 are right; row 5 starts with 1901/720, not 190/720.
    table = {
        1: [1],
        2: [Fraction(3, 2), Fraction(-1, 2)],
        3: [Fraction(23, 12), Fraction(-16, 12), Fraction(5, 12)],
        4: [Fraction(55, 24), Fraction(-59, 24), Fraction(37, 24), Fraction(-9, 24)],
    }
    for n, row in table.items():
        assert _adams_bashforth(n) == row
    printed_5 = [Fraction(v, 720) for v in (190, -2774, 2616, -1274, 251)]
    derived_5 = _adams_bashforth(5)
    assert derived_5 == [Fraction(v, 720) for v in (1901, -2774, 2616, -1274, 251)]
    assert sum(derived_5) == 1 and sum(printed_5) == Fraction(-991, 720)
