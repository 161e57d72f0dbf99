"""Kepler's equation, the one solver of the package (LEO elements and the mean-element
planetary ephemeris both use it).

M = E − e sin E (thesis App D eq. A-50; Curtis §3.4, Vallado Alg. 2) for the eccentric
anomaly E of a closed orbit (0 ≤ e < 1), elementwise, jit/vmap-able, differentiated by
the implicit function theorem rather than through the iterations.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from ._errors import check_x64

__all__ = ["kepler_eccentric_anomaly"]

#: Newton iterations: from the starting values below, 12 reach float64 round-off for
#: e < 0.99 (quadratic convergence; tests/test_leo.py and tests/test_ephemeris.py).
_ITERATIONS = 12


def _kepler_newton(mean_anomaly, e):
    # Newton's method on E − e sin E − M = 0 with M reduced to [−π, π), started at
    # E₀ = M + e sin M (e ≤ 0.8) or E₀ = π sign M (Vallado Alg. 2's E₀ = M ± e idea for high e).
    m = jnp.mod(mean_anomaly + jnp.pi, 2 * jnp.pi) - jnp.pi
    e0 = jnp.where(e > 0.8, jnp.pi * jnp.sign(m), m + e * jnp.sin(m))

    def body(_, E):
        return E - (E - e * jnp.sin(E) - m) / (1 - e * jnp.cos(E))

    E = jax.lax.fori_loop(0, _ITERATIONS, body, e0)
    return E + (mean_anomaly - m)


@jax.custom_jvp
def kepler_eccentric_anomaly(mean_anomaly: ArrayLike, e: ArrayLike) -> Array:
    """Solve Kepler's equation M = E − e sin E for the eccentric anomaly E (rad).

    **Arguments:** `mean_anomaly` M (rad, any real: the revolutions are kept, E − M is
    2π-periodic), `e` eccentricity (0 ≤ e < 1). Elementwise, broadcasting.

    **Returns:** E (rad), at machine precision for e < 0.99: 12 Newton steps (thesis
    App D eq. A-50) on M reduced to [−π, π). Differentiable by the implicit function
    theorem, not through the iterations: dE = (dM + sin E de) / (1 − e cos E).
    jit/vmap/grad-able.
    """
    check_x64()
    return _kepler_newton(jnp.asarray(mean_anomaly, dtype=float), jnp.asarray(e, dtype=float))


@kepler_eccentric_anomaly.defjvp
def _kepler_jvp(primals, tangents):
    m, e = (jnp.asarray(p, dtype=float) for p in primals)
    dm, de = (jnp.asarray(t, dtype=float) for t in tangents)
    E = _kepler_newton(m, e)
    return E, (dm + jnp.sin(E) * de) / (1 - e * jnp.cos(E))
