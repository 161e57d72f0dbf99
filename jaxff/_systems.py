"""CR3BP systems: mass ratio, units, presets and unit conversions.

The numerical core is nondimensional (length unit = distance between the
primaries, time unit = 1/ω, so the primaries' period is 2π). Conversions to km,
km/s, seconds, days and years live here and nowhere else.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp

from ._errors import JaxffInputError, check_mu, is_concrete

__all__ = ["CR3BP", "SUN_EARTH_THESIS", "EARTH_MOON", "G_THESIS", "SECONDS_PER_DAY"]

#: Universal gravitational constant used by the thesis (2.3.1), m³ kg⁻¹ s⁻².
G_THESIS = 6.67408e-11
SECONDS_PER_DAY = 86400.0
DAYS_PER_JULIAN_YEAR = 365.25


class CR3BP(eqx.Module):
    """A circular restricted three-body system and its unit system.

    **Fields:**

    - `mu`: mass ratio μ = m₂/(m₁+m₂) of the smaller primary, in (0, 0.5].
    - `length_km`: the length unit, the distance between the primaries [km].
    - `time_s`: the time unit, 1/ω with ω = √(G(m₁+m₂)/R³) [s] (thesis eq. 2-38).
    - `name`: a label (static).

    In nondimensional units the larger primary sits at (−μ, 0, 0) and the smaller
    at (1−μ, 0, 0) of the barycentric synodic frame (thesis eq. 2-46, 2-47).
    """

    mu: float
    length_km: float
    time_s: float
    name: str = eqx.field(static=True, default="")

    def __check_init__(self):
        check_mu(self.mu)
        for field in ("length_km", "time_s"):
            value = getattr(self, field)
            if is_concrete(value) and not (math.isfinite(float(value)) and float(value) > 0):
                raise JaxffInputError(f"CR3BP.{field} must be > 0; got {value!r}.")

    # -- constructors --------------------------------------------------------------
    @classmethod
    def from_gm(cls, gm1_km3s2: float, gm2_km3s2: float, distance_km: float, name=""):
        """Build a system from the primaries' GM values [km³/s²] and distance [km].

        μ = GM₂/(GM₁+GM₂); the time unit is 1/ω = √(R³/(GM₁+GM₂)) (Kepler's third
        law, thesis eq. 2-38).
        """
        if not (gm1_km3s2 > 0 and gm2_km3s2 > 0 and distance_km > 0):
            raise JaxffInputError("from_gm needs GM1 > 0, GM2 > 0 [km^3/s^2] and distance > 0 [km].")
        if gm2_km3s2 > gm1_km3s2:
            raise JaxffInputError("from_gm: the first primary must be the larger one (GM1 >= GM2).")
        total = gm1_km3s2 + gm2_km3s2
        return cls(
            mu=gm2_km3s2 / total,
            length_km=distance_km,
            time_s=math.sqrt(distance_km**3 / total),
            name=name,
        )

    @classmethod
    def from_masses(cls, m1_kg: float, m2_kg: float, distance_km: float, G=G_THESIS, name=""):
        """Build a system from masses [kg], distance [km] and G [m³ kg⁻¹ s⁻²]."""
        gm1 = G * m1_kg * 1e-9
        gm2 = G * m2_kg * 1e-9
        return cls.from_gm(gm1, gm2, distance_km, name=name)

    # -- derived units ---------------------------------------------------------------
    @property
    def omega_rad_s(self):
        """Angular rate ω of the synodic frame [rad/s]."""
        return 1.0 / self.time_s

    @property
    def velocity_kms(self):
        """The velocity unit, length_km / time_s [km/s]."""
        return self.length_km / self.time_s

    @property
    def acceleration_kms2(self):
        """The acceleration unit, length_km / time_s² [km/s²]."""
        return self.length_km / self.time_s**2

    # -- conversions (nondimensional <-> dimensional) ---------------------------------
    def to_km(self, length):
        """Nondimensional length → km."""
        return length * self.length_km

    def from_km(self, length_km):
        """km → nondimensional length."""
        return length_km / self.length_km

    def to_kms(self, velocity):
        """Nondimensional velocity → km/s."""
        return velocity * self.velocity_kms

    def from_kms(self, velocity_kms):
        """km/s → nondimensional velocity."""
        return velocity_kms / self.velocity_kms

    def to_seconds(self, time):
        """Nondimensional time → s."""
        return time * self.time_s

    def from_seconds(self, seconds):
        """s → nondimensional time."""
        return seconds / self.time_s

    def to_days(self, time):
        """Nondimensional time → days (86 400 s)."""
        return time * self.time_s / SECONDS_PER_DAY

    def from_days(self, days):
        """days → nondimensional time."""
        return days * SECONDS_PER_DAY / self.time_s

    def to_years(self, time):
        """Nondimensional time → Julian years (365.25 d)."""
        return self.to_days(time) / DAYS_PER_JULIAN_YEAR

    def from_years(self, years):
        """Julian years → nondimensional time."""
        return self.from_days(years * DAYS_PER_JULIAN_YEAR)

    def state_to_dimensional(self, state):
        """`(…, 6)` nondimensional state → `[km, km, km, km/s, km/s, km/s]`."""
        state = jnp.asarray(state)
        return jnp.concatenate([state[..., :3] * self.length_km, state[..., 3:] * self.velocity_kms], axis=-1)

    def state_from_dimensional(self, state):
        """`(…, 6)` state in km, km/s → nondimensional."""
        state = jnp.asarray(state)
        return jnp.concatenate([state[..., :3] / self.length_km, state[..., 3:] / self.velocity_kms], axis=-1)


# Thesis 2.3.1: m_SUN = 1.9886294261178590e30 kg, m_BARY = 6.045476730900739e24 kg,
# G = 6.67408e-11, R = 1 AU = 149 597 870.66 km; μ printed as 3.040012519674380e-6.
_M_SUN = 1.9886294261178590e30
_M_BARY = 6.045476730900739e24
_AU_KM = 149_597_870.66

#: Sun–(Earth+Moon barycentre) system of the thesis (2.3.1). μ is the printed value.
SUN_EARTH_THESIS = CR3BP(
    mu=3.040012519674380e-6,
    length_km=_AU_KM,
    time_s=math.sqrt((_AU_KM * 1e3) ** 3 / (G_THESIS * (_M_SUN + _M_BARY))),
    name="Sun-EarthMoon (thesis 2.3.1)",
)

#: Earth–Moon system: GM_E = 398 600.435436 km³/s², GM_M = 4 902.800066 km³/s²
#: (JPL DE421 values), mean distance 384 400 km.
EARTH_MOON = CR3BP.from_gm(398_600.435436, 4_902.800066, 384_400.0, name="Earth-Moon")
