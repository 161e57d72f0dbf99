"""`richardson_halo` as one compiled program (issue 19 item 4) equals the eager evaluation
of the same series, keeps its range checks, and works under jit/vmap."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff.periodic._richardson import _coefficients, _state_and_period

MU_EM = jaxff.EARTH_MOON.mu
MU_SE = jaxff.SUN_EARTH_THESIS.mu


def _eager(mu, point, az, northern):
    # The previous implementation, op by op (no jit): the reference.
    with jax.disable_jit():
        co = _coefficients(jnp.asarray(mu), point)
        return _state_and_period(co, jnp.asarray(az), None, northern)


@pytest.mark.parametrize(
    "mu, point, az, northern",
    [(MU_EM, 1, 0.05, True), (MU_EM, 2, 0.03, False), (MU_SE, 1, 110000 / 149597870.66, True), (MU_SE, 2, 1e-4, True)],
)
def test_compiled_equals_eager(mu, point, az, northern):
    s, t = jaxff.richardson_halo(mu, point, az, northern=northern)
    s0, t0 = _eager(mu, point, az, northern)
    # 1e-15 relative (a few ulps: XLA may fuse/reorder the same float64 operations);
    # absolute 1e-17 for the exact zeros (y, ẋ, ż).
    np.testing.assert_allclose(np.asarray(s), np.asarray(s0), rtol=1e-15, atol=1e-17)
    np.testing.assert_allclose(float(t), float(t0), rtol=1e-15)
    assert float(s[1]) == 0.0 and float(s[3]) == 0.0 and float(s[5]) == 0.0


def test_range_checks_kept():
    gamma = float(_coefficients(jnp.asarray(MU_EM), 1).gamma)
    with pytest.raises(jaxff.JaxffInputError, match="beyond the range"):
        jaxff.richardson_halo(MU_EM, 1, 1.01 * gamma)
    with pytest.warns(jaxff.JaxffWarning, match="above 0.5"):
        jaxff.richardson_halo(MU_EM, 1, 0.6 * gamma)
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.richardson_halo(MU_EM, 1, -0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jaxff.richardson_halo(MU_EM, 1, 0.05)  # in range: no warning


def test_under_jit_and_vmap():
    azs = jnp.array([0.01, 0.03, 0.05])
    s, t = jax.jit(jax.vmap(lambda a: jaxff.richardson_halo(MU_EM, 1, a)))(azs)
    for i, a in enumerate(np.asarray(azs)):
        s0, t0 = _eager(MU_EM, 1, float(a), True)
        np.testing.assert_allclose(np.asarray(s[i]), np.asarray(s0), rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(float(t[i]), float(t0), rtol=1e-15)
