"""Planet positions in the Sun–(Earth+Moon) synodic frame of a given date (thesis 3.3.1.2).

The frame at Julian date JD has its x axis from the Sun to the Earth–Moon barycentre
(EMB), its z axis along the EMB's orbital angular momentum r × v, and y = z × x — the
CR3BP's rotating frame, oriented by the ephemeris at that instant. Lengths are divided
by the system's length unit (the thesis's AU). Two origins:

- heliocentric synodic, R̄_P (the thesis's R_Pi, eq. 3-31): the Sun at 0;
- barycentric synodic (the CR3BP's): R̄_P − (μ, 0, 0), the Sun at (−μ, 0, 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._errors import check_x64

__all__ = ["synodic_axes", "heliocentric_synodic", "barycentric_synodic"]


def synodic_axes(ephemeris, jd: ArrayLike) -> Float[Array, "3 3"]:
    """Rows x̂, ŷ, ẑ of the synodic frame at `jd`, in the ephemeris's axes.

    The EMB velocity is the tangent of one `jax.jvp` of the ephemeris position in `jd`.
    """
    check_x64()
    jd = jnp.asarray(jd, dtype=float)
    r, v = jax.jvp(lambda j: ephemeris.heliocentric("earthmoon", j), (jd,), (jnp.ones_like(jd),))
    x = r / jnp.linalg.norm(r)
    h = jnp.cross(r, v)
    z = h / jnp.linalg.norm(h)
    return jnp.stack([x, jnp.cross(z, x), z])


def heliocentric_synodic(ephemeris, body: str, jd: ArrayLike, length_km: float) -> Float[Array, "3"]:
    """R̄_P: the body relative to the Sun in synodic axes, in units of `length_km`."""
    check_x64()
    axes = synodic_axes(ephemeris, jd)
    return axes @ ephemeris.heliocentric(body, jd) / length_km


def barycentric_synodic(ephemeris, body: str, jd: ArrayLike, length_km: float, mu: ArrayLike) -> Float[Array, "3"]:
    """The body in the CR3BP's barycentric synodic frame (Sun at (−μ, 0, 0))."""
    check_x64()
    return heliocentric_synodic(ephemeris, body, jd, length_km) - jnp.array([1.0, 0.0, 0.0]) * mu
