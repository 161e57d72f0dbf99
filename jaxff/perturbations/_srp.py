"""Solar radiation pressure (thesis 3.3.1.1; Montenbruck & Gill, *Satellite Orbits*
2000, §3.4, cannonball model).

    a_SRP = P_SR C_R S / m · r̂,     P_SR = L / (4π r² c)

r̂ the Sun→spacecraft unit vector, r the Sun–spacecraft distance. The thesis quotes
P_SR = 4.63267e-6 N/m² at L1 and 4.45054e-6 N/m² at L2 (S = 30 m², m = 1800 kg) and an
x acceleration oscillating about 7.5996e-8 m/s². With its P at L1 that needs
C_R = 7.5996e-8 / (4.63267e-6 · 30/1800) = 0.98426 (`thesis_cr`): jaxff's default
C_R = 1 (a black body, the thesis's own definition of 1) gives 7.721e-8 m/s².
"""

from __future__ import annotations

from typing import overload

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, check_x64, is_concrete

__all__ = [
    "SRP",
    "SOLAR_LUMINOSITY_W",
    "SPEED_OF_LIGHT_M_S",
    "THESIS_P_L1",
    "THESIS_P_L2",
    "srp_pressure",
    "srp_acceleration",
    "thesis_cr",
]

SOLAR_LUMINOSITY_W = 3.828e26  # IAU 2015 nominal solar luminosity (thesis 3.3.1.1)
SPEED_OF_LIGHT_M_S = 299_792_458.0
THESIS_P_L1 = 4.63267e-6  # N/m², thesis 3.3.1.1
THESIS_P_L2 = 4.45054e-6


@overload
def _as_array(v: None) -> None: ...
@overload
def _as_array(v: ArrayLike) -> Array | np.ndarray: ...
def _as_array(v):
    # Python and NumPy numbers become float64 NumPy arrays, not jnp arrays: the default
    # `SRP()` is built when jaxff is imported, possibly before the user enables x64, and a
    # jnp array made then would be float32 for good (and refused by `flow`'s args check).
    # JAX arrays and tracers (a sweep or a gradient over a field) are kept as they are.
    if v is None:
        return None
    if isinstance(v, jax.Array):
        return v
    return np.asarray(v, dtype=np.float64)


class SRP(eqx.Module):
    """Cannonball SRP parameters (SI units).

    **Fields:** `area_m2` S (default 30), `mass_kg` m (1800), `cr` C_R (1.0; 0
    transparent, 1 black, 2 white as the thesis defines it), `luminosity_w` L,
    `pressure_n_m2`: a fixed P_SR (e.g. `THESIS_P_L1`) or `None` for L/(4πr²c)
    at the actual distance.
    """

    # Values are stored as arrays, so a sweep over them reuses one compiled solve.
    area_m2: Array | np.ndarray = eqx.field(default=30.0, converter=_as_array)
    mass_kg: Array | np.ndarray = eqx.field(default=1800.0, converter=_as_array)
    cr: Array | np.ndarray = eqx.field(default=1.0, converter=_as_array)
    luminosity_w: Array | np.ndarray = eqx.field(default=SOLAR_LUMINOSITY_W, converter=_as_array)
    pressure_n_m2: Array | np.ndarray | None = eqx.field(default=None, converter=_as_array)

    def __check_init__(self):
        for name in ("area_m2", "mass_kg"):
            v = getattr(self, name)
            if is_concrete(v) and not float(v) > 0:
                raise JaxffInputError(f"SRP.{name} must be > 0; got {float(v)!r}")
        if is_concrete(self.cr) and not 0 <= float(self.cr) <= 2:
            raise JaxffInputError(f"SRP.cr must be in [0, 2]; got {float(self.cr)!r}")


def srp_pressure(distance_m: ArrayLike, srp: SRP = SRP()) -> Array:
    """P_SR = L/(4π r² c) in N/m² at `distance_m` from the Sun (or the fixed value)."""
    check_x64()
    if srp.pressure_n_m2 is not None:
        return jnp.asarray(srp.pressure_n_m2, dtype=float) + 0.0 * jnp.asarray(distance_m, dtype=float)
    r = jnp.asarray(distance_m, dtype=float)
    return jnp.asarray(srp.luminosity_w) / (4.0 * jnp.pi * r**2 * SPEED_OF_LIGHT_M_S)


def srp_acceleration(r_sun_sc_m: Float[Array, "... 3"], srp: SRP = SRP()) -> Float[Array, "... 3"]:
    """a_SRP = P_SR C_R S/m · r̂ in m/s², for the Sun→spacecraft vector `r_sun_sc_m` [m]."""
    check_x64()
    r_vec = jnp.asarray(r_sun_sc_m, dtype=float)
    r = jnp.linalg.norm(r_vec, axis=-1, keepdims=True)
    return srp_pressure(r, srp) * srp.cr * srp.area_m2 / srp.mass_kg * r_vec / r


def thesis_cr(
    a_x: float = 7.5996e-8, pressure: float = THESIS_P_L1, area_m2: float = 30.0, mass_kg: float = 1800.0
) -> float:
    """The C_R implied by the thesis's quoted mean SRP acceleration: a/(P S/m)."""
    check_x64()
    return a_x / (pressure * area_m2 / mass_kg)
