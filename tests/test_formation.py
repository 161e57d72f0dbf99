"""Formation design near L1 (thesis 4.3): eq. 4-20 offsets, OPTICs (eq. 4-18 to 4-23),
ρ(t) statistics and an α×β scan. (Issue 5 in progress: the thesis's formations, the
disturbed chief of Table 4.1 and the optimisation come next.)"""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

KM = jaxff.SUN_EARTH_THESIS.length_km
GUESS_L1 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])


@pytest.fixture(scope="module")
def chief():
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, GUESS_L1, 1.53))


def test_table_4_1_offset():
    # Table 4.1: the deputy's "before Newton" position minus the chief's, from ρ = 1 km,
    # α = −30°, β = 90° (eq. 4-20).
    chief = np.array([0.988863916985417, 0.000000190354307, 0.002283164826074])
    deputy = np.array([0.988863916985417, 0.000000196143330, 0.002283161483781])
    off = np.asarray(jaxff.formation_offset(1.0 / KM, np.radians(-30.0), np.radians(90.0)))
    # The table prints 15 decimals of AU (1.5e-7 km): agreement to that rounding.
    np.testing.assert_allclose(off, deputy - chief, atol=1e-15)
    with pytest.raises(jaxff.JaxffInputError, match="rho"):
        jaxff.formation_offset(0.0, 0.0, 0.0)


ALPHAS = np.radians(np.arange(0.0, 181.0, 30.0))  # 7 deputies: one compiled batch for all tests


@pytest.fixture(scope="module")
def scan(chief):
    return jaxff.formation_scan(
        chief, 1.0 / KM, ALPHAS, np.radians([0.0, 90.0]), chunk=7, n_samples=500, progress=False
    )


def test_optics_periodicity_and_batch(chief, scan):
    offs = jaxff.formation_offset(1.0 / KM, ALPHAS, 0.0).at[3].set(0.0)  # row 3: ρ = 0, the chief itself
    d = jaxff.optics(chief, offs, rtol=1e-13, atol=1e-13)
    assert d.state0.shape == (7, 6) and bool(jnp.all(d.converged))
    # Position periodicity after one chief period, checked by an independent propagation:
    # sub-metre as Table 4.1's 0.19 m (OPTICs' own residual is ≤ 1e-13 ≈ 1.5 cm; a second
    # integration differs by ~5 cm because velocity errors grow ×λ ≈ 1.6e3 per period).
    for s in d.state0[:3]:
        xf = jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, chief.period, MU, rtol=1e-13, atol=1e-13)
        assert float(jnp.max(jnp.abs(xf[:3] - s[:3]))) * KM * 1e3 < 0.2
    np.testing.assert_allclose(d.state0[:, :3], chief.state0[:3] + offs, atol=0)
    # The deputy's velocity differs from the chief's by mm/s–cm/s for a 1 km offset.
    dv = (
        np.linalg.norm(np.asarray(d.state0[:, 3:] - chief.state0[3:]), axis=1)
        * KM
        / jaxff.SUN_EARTH_THESIS.time_s
        * 1e3
    )
    assert np.all(dv < 0.1)
    # ρ = 0: OPTICs on the chief itself returns (to tol) the periodic chief's velocity.
    np.testing.assert_allclose(d.state0[3], chief.state0, atol=1e-10)
    # The same solves as the scan's β = 0 row.
    np.testing.assert_allclose(np.delete(np.asarray(d.state0), 3, 0), np.delete(scan.state0[0], 3, 0), atol=1e-14)


def test_metrics_and_scan(chief, scan):
    assert scan.sigma_req.shape == (2, 7) and bool(np.all(scan.converged))
    m = jaxff.formation_metrics(chief, scan.state0[0], 1.0 / KM, n_samples=500, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(m.sigma_req, scan.sigma_req[0], rtol=1e-12)
    rho = np.asarray(m.rho[2])
    # ρ(0) = 1 km to the float64 spacing of positions near 1 AU (~1e-16 AU = 15 nm, times
    # cancellation); ρ(T) = 1 km to the OPTICs tolerance (1e-13 AU = 1.5 cm).
    assert abs(rho[0] * KM - 1.0) < 1e-6 and abs(rho[-1] * KM - 1.0) < 1e-4
    np.testing.assert_allclose(float(m.sigma[2]), np.std(rho), rtol=1e-12)
    np.testing.assert_allclose(float(m.sigma_req[2]), np.sqrt(np.mean((rho - 1.0 / KM) ** 2)), rtol=1e-12)
    assert np.all(scan.rho_min <= 1.0 / KM + 1e-12) and np.all(scan.rho_max >= 1.0 / KM - 1e-12)
    assert scan.best_alpha().shape == (2,)


def test_scan_save_and_load(scan, tmp_path):
    scan.save(tmp_path / "scan.npz")
    back = jaxff.FormationScan.load(tmp_path / "scan.npz")
    np.testing.assert_array_equal(back.sigma_req, scan.sigma_req)
    np.testing.assert_array_equal(back.state0, scan.state0)


def test_relative_eom_in_the_orbital_frame(chief):
    # Eq. 4-13 to 4-17: the relative EOM in the chief's orbital frame, integrated with the
    # chief, agree with differencing two absolute propagations (to integrator tolerance:
    # 2 mm on 0.9 km over half a period, i.e. 2e-6 relative; we allow 1 cm).
    from jaxff.formation import from_orbital, orbital_frame_rates, relative_rhs, to_orbital

    xc = chief.state0
    xd = jaxff.optics(chief, jaxff.formation_offset(1.0 / KM, np.radians(-30.0), np.radians(90.0))).state0
    rel0 = to_orbital(xc, xd, args=MU)
    np.testing.assert_allclose(from_orbital(xc, rel0, args=MU), xd, atol=1e-18)
    c, cdot, _, w, wdot = orbital_frame_rates(jaxff.cr3bp_rhs, 0.0, xc, MU)
    np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(c.T @ cdot, -(c.T @ cdot).T, atol=1e-15)  # Ω̃ is skew (eq. 4-15)
    # Ω̇ from the second jvp against a central difference of Ω along the chief's flow.
    h = 1e-4
    om = lambda t: orbital_frame_rates(jaxff.cr3bp_rhs, t, jaxff.flow(jaxff.cr3bp_rhs, xc, 0.0, t, MU), MU)[3]  # noqa: E731
    np.testing.assert_allclose(wdot, (om(h) - om(-h)) / (2 * h), rtol=1e-6, atol=1e-9)
    half = float(chief.period) / 2
    ts = jnp.linspace(0.0, half, 6)
    rel = jaxff.propagate(
        relative_rhs, jnp.concatenate([xc, rel0]), 0.0, half, (jaxff.cr3bp_rhs, MU), ts=ts, rtol=1e-13, atol=1e-16
    )
    yc = jaxff.propagate(jaxff.cr3bp_rhs, xc, 0.0, half, MU, ts=ts, rtol=1e-13, atol=1e-16).ys
    yd = jaxff.propagate(jaxff.cr3bp_rhs, xd, 0.0, half, MU, ts=ts, rtol=1e-13, atol=1e-16).ys
    ref = jnp.stack([to_orbital(a, b, args=MU) for a, b in zip(yc, yd)])
    assert float(jnp.max(jnp.abs(rel.ys[:, 6:9] - ref[:, :3]))) * KM * 1e3 < 0.01  # m
