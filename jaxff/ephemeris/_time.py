"""Julian dates (thesis App H; Meeus, *Astronomical Algorithms* 1998, ch. 7).

    JD = bias + 1720994.5 + day + int(30.6001 (month + 1)) + int(365.25 year) + hour/24 + …

with January and February counted as months 13 and 14 of the previous year and the
Gregorian bias 2 − int(year/100) + int(int(year/100)/4) from 15 October 1582 on (0 before).
The time scale is whatever the calendar date is in; jaxff's ephemerides read it as TDB.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._errors import JaxffInputError, check_x64, is_concrete

__all__ = ["JD_1900", "JD_J2000", "julian_date", "julian_centuries_1900", "julian_centuries_j2000"]

#: JD of 1900 January 0.5 (the thesis's epoch for Table A.1, "January 1900").
JD_1900 = 2415020.0
#: JD of J2000.0 (2000 January 1, 12 h TT).
JD_J2000 = 2451545.0


def julian_date(
    year: ArrayLike, month: ArrayLike, day: ArrayLike, hour: ArrayLike = 0, minute: ArrayLike = 0, second: ArrayLike = 0
) -> Array:
    """Julian date of a calendar date and time (thesis App H; Meeus ch. 7).

    **Arguments:** `year`, `month` (1–12), `day` (1–31, may carry a fraction),
    `hour`, `minute`, `second`. Arrays broadcast; works under `jit`/`vmap`
    (the integer parts are `floor`s, equal to `int()` for the years ≥ 0 it is meant for).

    **Returns:** JD in days (float64 array).
    """
    check_x64()
    if is_concrete(month) and np.any((np.asarray(month) < 1) | (np.asarray(month) > 12)):
        raise JaxffInputError(f"month must be in 1..12; got {month!r}")
    if is_concrete(day) and np.any((np.asarray(day) < 1) | (np.asarray(day) >= 32)):
        raise JaxffInputError(f"day must be in [1, 32); got {day!r}")
    y = jnp.asarray(year, dtype=float)
    m = jnp.asarray(month, dtype=float)
    early = m <= 2
    y = jnp.where(early, y - 1.0, y)
    m = jnp.where(early, m + 12.0, m)
    a = jnp.floor(y / 100.0)
    bias = 2.0 - a + jnp.floor(a / 4.0)
    # Julian calendar before 1582-10-15 (thesis: bias = 0 there).
    ymd = jnp.asarray(year, dtype=float) * 10000 + jnp.asarray(month, dtype=float) * 100 + jnp.asarray(day, dtype=float)
    bias = jnp.where(ymd < 15821015.0, 0.0, bias)
    frac = (
        jnp.asarray(hour, dtype=float)
        + jnp.asarray(minute, dtype=float) / 60.0
        + jnp.asarray(second, dtype=float) / 3600.0
    ) / 24.0
    return (
        bias + 1720994.5 + jnp.asarray(day, dtype=float) + jnp.floor(30.6001 * (m + 1.0)) + jnp.floor(365.25 * y) + frac
    )


def julian_centuries_1900(jd: ArrayLike) -> Array:
    """Julian centuries of 36 525 days since JD 2415020.0 (thesis App H): T = (JD − 2415020)/36525."""
    check_x64()
    return (jnp.asarray(jd, dtype=float) - JD_1900) / 36525.0


def julian_centuries_j2000(jd: ArrayLike) -> Array:
    """Julian centuries since J2000.0: T = (JD − 2451545)/36525."""
    check_x64()
    return (jnp.asarray(jd, dtype=float) - JD_J2000) / 36525.0
