"""The thesis's mean-element planetary ephemeris (App H, Table A.1 and A.2).

Each element is a cubic in T, Julian centuries since JD 2415020.0 (1900 January 0.5):
L mean longitude, a semi-major axis [AU], e, i, ω argument of perihelion, Ω longitude of
the ascending node [deg], referred to the mean ecliptic and equinox of date. They are the
elements of Meeus, *Astronomical Formulae for Calculators* (1979), valid for a few
centuries around 1900 and accurate to about 1′ for the inner planets (see
`docs/perturbations.md` for the comparison with DE421 over 2012–2024).

The Earth row gives L and the mean anomaly M; the longitude of perihelion is
ϖ = L − M and i = 0 (thesis's note under Table A.1). These are the elements of the
Earth (the geocentric Sun turned round), which the thesis uses for the Earth–Moon
barycentre.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, check_x64
from .._kepler import kepler_eccentric_anomaly
from .._systems import G_THESIS
from ._time import julian_centuries_1900

__all__ = ["PLANETS", "THESIS_PLANET_MASSES_KG", "MeanElementEphemeris", "kepler_eccentric_anomaly"]

#: Planets of the thesis's disturbance model (3.3.1.2), in Table A.1 order.
PLANETS = ("mercury", "venus", "earth", "mars", "jupiter", "saturn", "uranus", "neptune")

#: Table A.2 masses, kg (Earth without the Moon; the Earth+Moon value is 60.455e23).
THESIS_PLANET_MASSES_KG = {
    "mercury": 3.3022e23,
    "venus": 48.685e23,
    "earth": 59.720e23,
    "earthmoon": 60.455e23,
    "mars": 6.4185e23,
    "jupiter": 18986e23,
    "saturn": 5684.6e23,
    "uranus": 868.10e23,
    "neptune": 1024.3e23,
}

# Table A.1: per planet, rows c0..c3, columns L, a, e, i, ω, Ω (Earth: L, a, e, i, M, –).
_TABLE_A1 = {
    "mercury": [
        [178.179078, 0.3870986, 0.20561421, 7.002881, 28.753753, 47.145944],
        [149474.07078, 0, 2.046e-5, 0.0018608, 0.3702806, 1.1852083],
        [3.011e-4, 0, -3.0e-8, -1.83e-5, 1.208e-4, 1.739e-4],
        [0, 0, 0, 0, 0, 0],
    ],
    "venus": [
        [342.767053, 0.7233316, 6.82069e-3, 3.393631, 54.384186, 75.779647],
        [58519.21191, 0, -4.774e-5, 1.0058e-3, 0.5081861, 0.89985],
        [3.097e-4, 0, 9.1e-8, -1.0e-6, -1.3864e-3, 4.100e-4],
        [0, 0, 0, 0, 0, 0],
    ],
    "earth": [
        [99.69668, 1.0000002, 1.675104e-2, 0, 358.47583, 0],
        [36000.76892, 0, -4.18e-5, 0, 35999.04975, 0],
        [3.025e-4, 0, -1.26e-7, 0, -1.5e-4, 0],
        [0, 0, 0, 0, -3.3e-6, 0],
    ],
    "mars": [
        [293.737334, 1.5236883, 9.33129e-2, 1.850333, 285.431761, 48.786442],
        [19141.69551, 0, 9.2064e-5, -6.750e-4, 1.0697667, 0.7709917],
        [3.107e-4, 0, -7.7e-8, 1.26e-5, 1.313e-4, -1.4e-6],
        [0, 0, 0, 0, 4.14e-6, -5.33e-6],
    ],
    "jupiter": [
        [238.049257, 5.202561, 4.83347e-2, 1.308736, 273.277558, 99.443414],
        [3036.301986, 0, 1.64180e-4, -5.6961e-3, 0.5594317, 1.0105300],
        [3.347e-4, 0, -4.676e-7, 3.9e-6, 7.0405e-4, 3.5222e-4],
        [-1.65e-6, 0, -1.7e-9, 0, 5.08e-6, -8.51e-6],
    ],
    "saturn": [
        [266.564377, 9.554747, 5.58923e-2, 2.492519, 338.307800, 112.790414],
        [1223.509884, 0, -3.4550e-4, -3.9189e-3, 1.0852207, 0.8731951],
        [3.245e-4, 0, -7.28e-7, -1.549e-5, 9.7854e-4, -1.5218e-4],
        [-5.8e-6, 0, 7.4e-10, 4e-8, 9.92e-6, -5.31e-6],
    ],
    "uranus": [
        [244.197470, 19.21814, 4.63444e-2, 0.772464, 98.071581, 73.477111],
        [429.863546, 0, -2.658e-5, 6.253e-4, 0.9857650, 0.4986678],
        [3.160e-4, 0, 7.7e-8, 3.95e-5, -1.0745e-3, 0.0013117],
        [-6.0e-7, 0, 0, 0, -6.1e-7, 0],
    ],
    "neptune": [
        [84.457994, 30.10957, 8.99704e-3, 1.779242, 276.045975, 130.681389],
        [219.885914, 0, 6.330e-6, -9.5436e-3, 0.3256394, 1.0989350],
        [3.205e-4, 0, -2e-9, -9.1e-6, 1.4095e-4, 2.4987e-4],
        [-6.0e-7, 0, 0, 0, 4.113e-6, -4.718e-6],
    ],
}

_AU_KM = 149597870.66  # thesis 2.3.1


class MeanElementEphemeris(eqx.Module):
    """Heliocentric positions from the thesis's mean elements (Table A.1).

    `heliocentric(body, jd)` gives km in the mean ecliptic and equinox of date;
    `elements(body, jd)` the six elements. Bodies: `PLANETS` (and `"earthmoon"`, an
    alias of `"earth"`, as the thesis uses it). jit/vmap/grad-able in `jd`.
    """

    table: Float[Array, "8 4 6"] = eqx.field(
        default_factory=lambda: jnp.asarray(np.array([_TABLE_A1[p] for p in PLANETS], dtype=float))
    )
    au_km: float = eqx.field(static=True, default=_AU_KM)

    def _index(self, body: str) -> int:
        body = "earth" if body == "earthmoon" else body
        if body not in PLANETS:
            raise JaxffInputError(f"unknown body {body!r} for the mean-element ephemeris; choose from {PLANETS}")
        return PLANETS.index(body)

    def elements(self, body: str, jd: ArrayLike) -> Array:
        """(L, a, e, i, ω, Ω) at `jd` (degrees, AU); for the Earth (L, a, e, 0, M, 0)."""
        check_x64()
        t = julian_centuries_1900(jd)
        c = self.table[self._index(body)]
        return c[0] + t * (c[1] + t * (c[2] + t * c[3]))

    def heliocentric(self, body: str, jd: ArrayLike) -> Float[Array, "3"]:
        """Heliocentric ecliptic position, km (two-body orbit from the mean elements)."""
        check_x64()
        el = self.elements(body, jd)
        d = jnp.pi / 180.0
        lon, a, e, inc, w, node = el[0] * d, el[1], el[2], el[3] * d, el[4] * d, el[5] * d
        if self._index(body) == PLANETS.index("earth"):
            m = w  # the Earth row carries M; ϖ = L − M, i = 0
            varpi = lon - m
            w, node = varpi, 0.0 * varpi
        else:
            m = lon - w - node  # M = L − ϖ, ϖ = ω + Ω
        ea = kepler_eccentric_anomaly(jnp.mod(m, 2.0 * jnp.pi), e)
        nu = 2.0 * jnp.arctan2(jnp.sqrt(1.0 + e) * jnp.sin(ea / 2.0), jnp.sqrt(1.0 - e) * jnp.cos(ea / 2.0))
        r = a * (1.0 - e * jnp.cos(ea)) * self.au_km
        u = w + nu  # argument of latitude
        return r * jnp.stack(
            [
                jnp.cos(node) * jnp.cos(u) - jnp.sin(node) * jnp.sin(u) * jnp.cos(inc),
                jnp.sin(node) * jnp.cos(u) + jnp.cos(node) * jnp.sin(u) * jnp.cos(inc),
                jnp.sin(u) * jnp.sin(inc),
            ]
        )

    def gm(self, body: str) -> float:
        """G·m from Table A.2 with the thesis's G, km³/s²."""
        return G_THESIS * THESIS_PLANET_MASSES_KG[body] * 1e-9
