import math

import numpy as np
import pytest

import jaxff


def test_sun_earth_thesis_preset_2_3_1():
    s = jaxff.SUN_EARTH_THESIS
    assert s.mu == 3.040012519674380e-6
    assert s.length_km == 149_597_870.66
    # 1/ω from G = 6.67408e-11 and the thesis masses: one revolution (2π time units)
    # is 365.2422 d with these constants (a year to within the 0.014 d spread between
    # tropical and sidereal years).
    year_days = s.to_days(2 * math.pi)
    assert abs(year_days - 365.2422) < 1e-3
    # μ implied by the thesis masses agrees with the printed μ to 3e-11 relative (the
    # thesis's printed total mass 1.98863547655321e30 is not exactly m_SUN + m_BARY).
    mu_from_masses = 6.045476730900739e24 / (1.9886294261178590e30 + 6.045476730900739e24)
    assert abs(mu_from_masses - s.mu) / s.mu < 1e-10


def test_from_gm_matches_thesis_section_3_2_3_1():
    # GM values quoted in 3.2.3.1; μ = GM_BARY/(GM_SUN+GM_BARY).
    s = jaxff.CR3BP.from_gm(1.327227188067e11, 4.034799534017e5, 149_597_870.66)
    assert abs(s.mu - jaxff.SUN_EARTH_THESIS.mu) / s.mu < 1e-9
    assert abs(s.time_s - jaxff.SUN_EARTH_THESIS.time_s) / s.time_s < 1e-9


def test_earth_moon_preset():
    em = jaxff.EARTH_MOON
    assert abs(em.mu - 0.01215058) < 1e-7  # standard Earth–Moon mass ratio
    # sidereal month from Kepler's law with the mean distance: ≈ 27.3 d
    assert abs(em.to_days(2 * math.pi) - 27.28) < 0.1


def test_conversions_round_trip():
    s = jaxff.SUN_EARTH_THESIS
    assert np.isclose(s.from_km(s.to_km(0.01)), 0.01, rtol=1e-15)
    assert np.isclose(s.from_kms(s.to_kms(0.02)), 0.02, rtol=1e-15)
    assert np.isclose(s.from_days(s.to_days(1.3)), 1.3, rtol=1e-15)
    assert np.isclose(s.from_years(s.to_years(1.3)), 1.3, rtol=1e-15)
    assert np.isclose(s.from_seconds(3600.0), 3600.0 / s.time_s)
    # Earth's orbital speed is one velocity unit: ≈ 29.78 km/s
    assert abs(s.velocity_kms - 29.78) < 0.01
    st = np.array([0.99, 0.0, 0.001, 0.0, 0.01, 0.0])
    np.testing.assert_allclose(s.state_from_dimensional(s.state_to_dimensional(st)), st, rtol=1e-15)


@pytest.mark.parametrize("mu", [0.0, -0.1, 0.6, float("nan")])
def test_invalid_mu_rejected(mu):
    with pytest.raises(jaxff.JaxffInputError, match="mass ratio"):
        jaxff.CR3BP(mu=mu, length_km=1.0, time_s=1.0)


def test_invalid_units_rejected():
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.CR3BP(mu=0.01, length_km=-1.0, time_s=1.0)
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.CR3BP.from_gm(1.0, 2.0, 1.0)  # smaller primary first
