"""Orbital elements and the Earth-orbit frames (thesis App A, B, D; ch 6). Kepler's equation
is `jaxff._kepler.kepler_eccentric_anomaly` (re-exported here and in `jaxff.ephemeris`).

Units: km, km/s, s, radians. Frames:

- ECI: Earth-centred inertial (x to the vernal equinox, z to the north pole).
- ECEF: Earth-fixed, rotated from ECI by the Greenwich angle θ_g about z (eq. A-41).
- perifocal: x to periapsis, z along the angular momentum (6.1).
- LVLH (the chief's orbital frame of ch 6): x radial outward, z along the chief's
  angular momentum, y = z × x (along-track for a circular orbit).

References: Curtis, *Orbital Mechanics for Engineering Students* (3rd ed., 2014) §3–4;
Vallado, *Fundamentals of Astrodynamics and Applications* (4th ed., 2013) §2.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, check_state, check_x64, is_concrete
from .._kepler import kepler_eccentric_anomaly

__all__ = [
    "MU_EARTH",
    "R_EARTH",
    "J2_EARTH",
    "J2_THESIS",
    "OMEGA_EARTH",
    "ChiefOrbit",
    "kepler_eccentric_anomaly",
    "elements_to_state",
    "state_to_elements",
    "perifocal_to_eci",
    "eci_to_ecef",
    "lvlh_frame",
    "lvlh_rate",
    "eci_to_lvlh",
    "lvlh_to_eci",
    "deputy_elements",
]

#: Earth's gravitational parameter GM (km³/s²), EGM2008 / WGS-84.
MU_EARTH = 398600.4418
#: Earth's equatorial radius (km), WGS-84 (the thesis's eq. A-8 uses 6378.137 km).
R_EARTH = 6378.137
#: Earth's J2 (EGM2008 C̄₂₀ = −4.84165e-4 → J2 = −√5 C̄₂₀ = 1.082627e-3).
J2_EARTH = 1.08262668e-3
#: The J2 value printed in thesis App D (1.08284e-3; 2e-4 relative above EGM2008).
J2_THESIS = 1.08284e-3
#: Earth's rotation rate (rad/s), thesis App A iv (7.2921e-5) / WGS-84.
OMEGA_EARTH = 7.2921150e-5


class ChiefOrbit(eqx.Module):
    """The chief's orbit as classical elements at t = 0, and the Earth model it flies in.

    **Fields** (km, radians): `a` semi-major axis, `e` eccentricity (0 ≤ e < 1), `i`
    inclination (0 ≤ i ≤ π), `raan` Ω, `argp` ω, `mean_anomaly` M₀; `mu` (km³/s²),
    `r_earth` (km), `j2` of the Earth model (defaults: EGM2008/WGS-84).

    The thesis's Table 8.1 chief is `ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)`.
    Angles must be radians: an inclination outside [0, π] is refused (the usual sign of
    degrees passed by mistake); `from_degrees` converts.
    """

    a: Array
    e: Array
    i: Array
    raan: Array
    argp: Array
    mean_anomaly: Array
    mu: Array
    r_earth: Array
    j2: Array

    def __init__(self, a, e, i, raan, argp, mean_anomaly, *, mu=MU_EARTH, r_earth=R_EARTH, j2=J2_EARTH):
        check_x64()
        values = dict(a=a, e=e, i=i, raan=raan, argp=argp, mean_anomaly=mean_anomaly, mu=mu, r_earth=r_earth, j2=j2)
        if all(is_concrete(v) for v in values.values()):
            _check_chief(**{k: np.asarray(v) for k, v in values.items()})
        for k, v in values.items():
            setattr(self, k, jnp.asarray(v, dtype=float))

    @classmethod
    def from_degrees(cls, a, e, i_deg, raan_deg, argp_deg, mean_anomaly_deg, **kwargs) -> "ChiefOrbit":
        """Build from angles in degrees (a in km)."""
        return cls(a, e, *(math.radians(float(v)) for v in (i_deg, raan_deg, argp_deg, mean_anomaly_deg)), **kwargs)

    @property
    def n(self) -> Array:
        """Keplerian mean motion √(μ/a³) (rad/s)."""
        return jnp.sqrt(self.mu / self.a**3)

    @property
    def period(self) -> Array:
        """Keplerian period 2π/n (s); the 'one chief period' of the LEO OPTICs (7.3)."""
        return 2 * jnp.pi / self.n

    @property
    def elements(self) -> Float[Array, "6"]:
        """(a, e, i, Ω, ω, M₀)."""
        return jnp.stack([self.a, self.e, self.i, self.raan, self.argp, self.mean_anomaly])

    def state(self) -> Float[Array, "6"]:
        """The chief's ECI state (km, km/s) at t = 0 from its elements (osculating)."""
        return elements_to_state(self.elements, self.mu)


def _check_chief(a, e, i, raan, argp, mean_anomaly, mu, r_earth, j2):
    for name, v in dict(a=a, e=e, i=i, raan=raan, argp=argp, mean_anomaly=mean_anomaly, mu=mu).items():
        if v.dtype in (np.float32, np.float16):
            raise JaxffInputError(f"ChiefOrbit {name} was given as {v.dtype}; jaxff works in float64.")
        if not np.all(np.isfinite(v)):
            raise JaxffInputError(f"ChiefOrbit {name} must be finite; got {v.tolist()!r}.")
    if np.any(mu <= 0):
        raise JaxffInputError(f"mu must be > 0 (km^3/s^2); got {mu.tolist()!r}.")
    if np.any(e < 0) or np.any(e >= 1):
        raise JaxffInputError(f"eccentricity must satisfy 0 <= e < 1 (closed orbits only); got e={e.tolist()!r}.")
    if np.any(a <= 0):
        raise JaxffInputError(f"semi-major axis must be > 0 km; got a={a.tolist()!r}.")
    if np.any(a * (1 - e) <= r_earth):
        raise JaxffInputError(
            f"periapsis radius a(1-e) = {np.asarray(a * (1 - e)).tolist()!r} km is inside the Earth "
            f"(R = {float(r_earth)} km): a is in km, not in Earth radii or metres."
        )
    if np.any(i < 0) or np.any(i > np.pi):
        raise JaxffInputError(
            f"inclination i={i.tolist()!r} is outside [0, pi] rad: angles are radians "
            "(use ChiefOrbit.from_degrees or np.radians)."
        )


# ---------------------------------------------------------------------------------------
# Elements <-> state


def _rot_z(t):
    c, s = jnp.cos(t), jnp.sin(t)
    z, o = jnp.zeros_like(t), jnp.ones_like(t)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def _rot_x(t):
    c, s = jnp.cos(t), jnp.sin(t)
    z, o = jnp.zeros_like(t), jnp.ones_like(t)
    return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def perifocal_to_eci(i: ArrayLike, raan: ArrayLike, argp: ArrayLike) -> Float[Array, "3 3"]:
    """Rotation perifocal → ECI, R = R_z(Ω) R_x(i) R_z(ω) (thesis eq. A-52; Curtis eq. 4.49)."""
    i, raan, argp = (jnp.asarray(v, dtype=float) for v in (i, raan, argp))
    return _rot_z(raan) @ _rot_x(i) @ _rot_z(argp)


def elements_to_state(elements: Float[Array, "6"], mu: ArrayLike = MU_EARTH) -> Float[Array, "6"]:
    """Classical elements (a, e, i, Ω, ω, M) → ECI state (km, km/s).

    Kepler's equation for E, then the perifocal position a(cos E − e, √(1−e²) sin E, 0)
    (thesis eq. 6-2, A-51) and velocity √(μa)/r (−sin E, √(1−e²) cos E, 0), rotated by
    `perifocal_to_eci`. Differentiable in all elements.
    """
    check_x64()
    a, e, i, raan, argp, m = jnp.asarray(elements, dtype=float)
    E = kepler_eccentric_anomaly(m, e)
    eta = jnp.sqrt(1 - e**2)
    r = a * (1 - e * jnp.cos(E))
    r_pf = a * jnp.stack([jnp.cos(E) - e, eta * jnp.sin(E), jnp.zeros_like(E)])
    v_pf = jnp.sqrt(mu * a) / r * jnp.stack([-jnp.sin(E), eta * jnp.cos(E), jnp.zeros_like(E)])
    rot = perifocal_to_eci(i, raan, argp)
    return jnp.concatenate([rot @ r_pf, rot @ v_pf])


def _safe_norm(v):
    sq = jnp.sum(v * v)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def state_to_elements(state: Float[Array, "6"], mu: ArrayLike = MU_EARTH) -> Float[Array, "6"]:
    """ECI state → classical elements (a, e, i, Ω, ω, M), angles in [0, 2π).

    The standard algorithm (Curtis Alg. 4.2; Vallado Alg. 9), *not* the thesis's App B as
    printed (its eq. A-15 has (r·r)v for (r·v)v and eq. A-16 gives e = −|e|: see
    docs/errata.md). Degenerate cases: for e < 1e-11 the argument of periapsis is set to
    0 and M is the argument of latitude; for an equatorial orbit Ω = 0 and ω is measured
    from the x axis. Circular or equatorial singularities make those angles non-smooth.
    """
    state = jnp.asarray(state, dtype=float)
    r, v = state[:3], state[3:]
    rn, v2 = jnp.linalg.norm(r), jnp.dot(v, v)
    h = jnp.cross(r, v)
    hn = jnp.linalg.norm(h)
    hhat = h / hn
    i = jnp.arccos(jnp.clip(hhat[2], -1.0, 1.0))
    node = jnp.array([-h[1], h[0], 0.0])  # ẑ × h
    nn = _safe_norm(node)
    equatorial = nn < 1e-12 * hn
    nhat = jnp.where(equatorial, jnp.array([1.0, 0.0, 0.0]), node / jnp.where(equatorial, 1.0, nn))
    raan = jnp.where(equatorial, 0.0, jnp.mod(jnp.arctan2(nhat[1], nhat[0]), 2 * jnp.pi))
    evec = ((v2 - mu / rn) * r - jnp.dot(r, v) * v) / mu
    e = _safe_norm(evec)
    a = 1.0 / (2.0 / rn - v2 / mu)
    circular = e < 1e-11
    ehat = jnp.where(circular, nhat, evec / jnp.where(circular, 1.0, e))
    argp = jnp.where(circular, 0.0, jnp.arctan2(jnp.dot(jnp.cross(nhat, ehat), hhat), jnp.dot(nhat, ehat)))
    nu = jnp.arctan2(jnp.dot(jnp.cross(ehat, r), hhat), jnp.dot(ehat, r))
    E = 2 * jnp.arctan2(jnp.sqrt(1 - e) * jnp.sin(nu / 2), jnp.sqrt(1 + e) * jnp.cos(nu / 2))
    m = E - e * jnp.sin(E)
    return jnp.stack([a, e, i, raan, jnp.mod(argp, 2 * jnp.pi), jnp.mod(m, 2 * jnp.pi)])


# ---------------------------------------------------------------------------------------
# Frames


def eci_to_ecef(theta_g: ArrayLike) -> Float[Array, "3 3"]:
    """Rotation ECI → ECEF by the Greenwich angle θ_g (rad), thesis eq. A-41:
    [[cos θ, sin θ, 0], [−sin θ, cos θ, 0], [0, 0, 1]]."""
    return _rot_z(jnp.asarray(theta_g, dtype=float)).T


def lvlh_frame(r: Float[Array, "3"], v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """The chief's LVLH axes as the columns of C (LVLH → ECI), ch 6 / Fig. 6-1:
    x̂ = r/|r|, ẑ = h/|h| with h = r × v, ŷ = ẑ × x̂."""
    x = r / jnp.linalg.norm(r)
    h = jnp.cross(r, v)
    z = h / jnp.linalg.norm(h)
    return jnp.stack([x, jnp.cross(z, x), z], axis=1)


def lvlh_rate(r: Float[Array, "3"], v: Float[Array, "3"], accel: Float[Array, "3"] | None = None) -> Float[Array, "3"]:
    """Angular velocity of the LVLH frame w.r.t. ECI, in LVLH components (rad/s).

    ω = (r a_h / h, 0, h / r²) with a_h the chief's acceleration along ẑ (Casotto 2016,
    eq. 12; Alfriend et al. 2010 §4.2). For Keplerian motion (`accel=None` or a central
    force) ω = (0, 0, θ̇), θ̇ = h/r² — the thesis's eq. 6-7 rate.
    """
    h = jnp.cross(r, v)
    hn = jnp.linalg.norm(h)
    rn = jnp.linalg.norm(r)
    wx = 0.0 if accel is None else rn * jnp.dot(accel, h / hn) / hn
    return jnp.stack([jnp.asarray(wx, dtype=float), jnp.asarray(0.0), hn / rn**2])


def eci_to_lvlh(chief_state: Float[Array, "6"], deputy_state: Float[Array, "6"], chief_accel=None) -> Float[Array, "6"]:
    """Deputy relative state in the chief's LVLH frame (km, km/s), eq. 6-5 to 6-7:
    ρ = Cᵀ(r_d − r_c), ρ̇ = Cᵀ(v_d − v_c) − ω × ρ.

    `chief_accel`: the chief's ECI acceleration (for the frame rate ω, see `lvlh_rate`);
    default Keplerian.
    """
    rc, vc = chief_state[:3], chief_state[3:]
    c = lvlh_frame(rc, vc)
    w = lvlh_rate(rc, vc, chief_accel)
    rho = c.T @ (deputy_state[:3] - rc)
    return jnp.concatenate([rho, c.T @ (deputy_state[3:] - vc) - jnp.cross(w, rho)])


def lvlh_to_eci(
    chief_state: Float[Array, "6"], relative_state: Float[Array, "6"], chief_accel=None
) -> Float[Array, "6"]:
    """Deputy ECI state from its LVLH relative state (inverse of `eci_to_lvlh`; App B eq. A-1, A-2)."""
    rc, vc = chief_state[:3], chief_state[3:]
    c = lvlh_frame(rc, vc)
    w = lvlh_rate(rc, vc, chief_accel)
    rho, drho = relative_state[:3], relative_state[3:]
    return jnp.concatenate([rc + c @ rho, vc + c @ (drho + jnp.cross(w, rho))])


def deputy_elements(chief: ChiefOrbit, relative_state: Float[Array, "6"]) -> Float[Array, "6"]:
    """The deputy's osculating elements (a, e, i, Ω, ω, M) from its LVLH relative state
    at t = 0 (thesis App B): ECI by `lvlh_to_eci`, then `state_to_elements`."""
    check_x64()
    check_state(relative_state, 6, "relative_state")
    return state_to_elements(lvlh_to_eci(chief.state(), jnp.asarray(relative_state, dtype=float)), chief.mu)
