"""Thesis App H: Julian dates, the mean-element ephemeris (Table A.1) and DE421 in JAX."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from astropy.time import Time

import jaxff
from jaxff.ephemeris import (
    DE421,
    MeanElementEphemeris,
    heliocentric_synodic,
    julian_centuries_1900,
    julian_centuries_j2000,
    julian_date,
    kepler_eccentric_anomaly,
)


@pytest.fixture(scope="module")
def de421():
    return DE421()


def test_julian_date_matches_astropy_1900_to_2050():
    rng = np.random.default_rng(0)
    n = 400
    years = rng.integers(1900, 2051, n)
    months = rng.integers(1, 13, n)
    days = rng.integers(1, 29, n)
    hours, minutes, seconds = rng.integers(0, 24, n), rng.integers(0, 60, n), rng.uniform(0, 60, n)
    jd = np.asarray(julian_date(years, months, days, hours, minutes, seconds))
    iso = [
        f"{y:04d}-{m:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:09.6f}"
        for y, m, d, h, mi, s in zip(years, months, days, hours, minutes, seconds)
    ]
    ref = Time(iso, format="isot", scale="tdb").jd
    # 1e-8 d = 0.9 ms: the float64 spacing of JD ~2.4e6 is 4.7e-10 d.
    np.testing.assert_allclose(jd, ref, atol=1e-8, rtol=0)
    # App H's worked epochs.
    assert float(julian_date(2000, 1, 1, 12)) == 2451545.0
    assert float(julian_centuries_1900(2415020.0)) == 0.0
    assert float(julian_centuries_j2000(2451545.0 + 36525.0)) == 1.0
    # Before the Gregorian reform the bias is 0 (Julian calendar): 1582-10-04 → 15 is one day.
    assert float(julian_date(1582, 10, 15) - julian_date(1582, 10, 4)) == 1.0


def test_julian_date_rejects_bad_months():
    with pytest.raises(jaxff.JaxffInputError, match="month"):
        julian_date(2018, 13, 1)


def test_kepler_equation_against_brentq():
    from scipy.optimize import brentq

    for m, e in [(0.1, 0.2056), (3.0, 0.0934), (5.5, 0.0167), (1e-3, 0.25)]:
        ref = brentq(lambda E: E - e * np.sin(E) - m, 0, 2 * np.pi, xtol=1e-15, rtol=1e-15)
        assert abs(float(kepler_eccentric_anomaly(m, e)) - ref) < 1e-14


def test_de421_matches_jplephem(de421):
    import de421 as pkg
    from jplephem import Ephemeris

    eph = Ephemeris(pkg)
    jd = np.linspace(2415021.0, 2470170.0, 997)
    pos = jax.jit(lambda j, b: de421.position(b, j), static_argnums=1)
    for body in ("sun", "mercury", "venus", "earthmoon", "mars", "jupiter", "saturn", "uranus", "neptune", "moon"):
        diff = np.abs(np.asarray(pos(jnp.asarray(jd), body)) - eph.position(body, jd).T).max()
        assert diff < 1e-3, (body, diff)  # km: the acceptance is 1 m; we see < 2e-6 km


def test_de421_time_derivative_is_the_velocity(de421):
    import de421 as pkg
    from jplephem import Ephemeris

    eph = Ephemeris(pkg)
    jd = jnp.array([2451545.0, 2456080.5, 2458271.0, 2465000.25])
    for body in ("earthmoon", "jupiter", "venus"):
        v = jax.vmap(jax.jacfwd(lambda j: de421.position(body, j)))(jd)  # km/day
        ref = eph.position_and_velocity(body, np.asarray(jd))[1].T
        np.testing.assert_allclose(np.asarray(v), ref, atol=1e-6, rtol=0)
        g = jax.grad(lambda j: de421.position(body, j)[0])(jd[0])
        assert abs(float(g) - ref[0, 0]) < 1e-6


def test_de421_epoch_range(de421):
    with pytest.raises(jaxff.JaxffInputError, match="1900"):
        de421.position("venus", 2400000.5)
    with pytest.raises(jaxff.JaxffInputError, match="unknown body"):
        de421.position("vulcan", 2451545.0)
    # Traced out-of-range dates give NaN, not a wrong position.
    assert bool(jnp.all(jnp.isnan(jax.jit(lambda j: de421.position("venus", j))(2400000.5))))


def test_mean_elements_against_de421_2012_to_2024(de421):
    # Table A.1's elements are of Meeus (1979): the inner planets to ~0.05°, the giants
    # worse (no mutual perturbations). Angles between the two heliocentric directions.
    me = MeanElementEphemeris()
    jd = jnp.linspace(julian_date(2012, 1, 1), julian_date(2024, 12, 31), 60)
    worst = {}
    for body in ("mercury", "venus", "earthmoon", "mars", "jupiter", "saturn"):
        # compare in each ephemeris's own synodic frame (axes differ: ecliptic of date vs ICRF)
        a_s = jax.vmap(lambda j: heliocentric_synodic(me, body, j, 1.0))(jd)
        b_s = jax.vmap(lambda j: heliocentric_synodic(de421, body, j, 1.0))(jd)
        cosang = jnp.sum(a_s * b_s, 1) / jnp.linalg.norm(a_s, axis=1) / jnp.linalg.norm(b_s, axis=1)
        worst[body] = float(jnp.max(jnp.degrees(jnp.arccos(jnp.clip(cosang, -1, 1)))))
    assert worst["earthmoon"] < 1e-9  # the synodic x axis is the EMB by construction
    assert worst["venus"] < 0.1 and worst["mars"] < 0.2 and worst["mercury"] < 0.1
    assert worst["jupiter"] < 0.5 and worst["saturn"] < 1.0
