"""Formation design near L1 (thesis 4.3): eq. 4-20 offsets, OPTICs (eq. 4-18 to 4-23),
ρ(t) statistics and an α×β scan. (Issue 5 in progress: the thesis's formations, the
disturbed chief of Table 4.1 and the optimisation come next.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff
from jaxff._errors import JaxffWarning

KM = jaxff.SUN_EARTH_THESIS.length_km
VEL_M_S = KM / jaxff.SUN_EARTH_THESIS.time_s * 1e3  # m/s per nondimensional velocity unit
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
        chief, 1.0 / KM, ALPHAS, np.radians([0.0, 90.0]), chunk=7, n_samples=500, progress=False, method="newton"
    )


def test_optics_periodicity_and_batch(chief, scan):
    offs = jaxff.formation_offset(1.0 / KM, ALPHAS, 0.0).at[3].set(0.0)  # row 3: ρ = 0, the chief itself
    d = jaxff.optics(chief, offs)
    assert d.state0.shape == (7, 6) and bool(jnp.all(d.converged))
    # Position periodicity after one chief period, checked by an independent propagation:
    # sub-metre as Table 4.1's 0.19 m (OPTICs' own residual is ≤ 1e-13 ≈ 1.5 cm; a second
    # integration differs by ~5 cm because velocity errors grow ×λ ≈ 1.6e3 per period).
    for s in d.state0[:3]:
        xf = jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, chief.period, MU, rtol=1e-13, atol=1e-13)
        assert float(jnp.max(jnp.abs(xf[:3] - s[:3]))) * KM * 1e3 < 0.2
    np.testing.assert_allclose(d.state0[:, :3], chief.state0[:3] + offs, atol=0)
    assert np.all(np.asarray(d.status) == jaxff.Status.CONVERGED) and np.all(np.asarray(d.residual) <= 1e-13)
    # Φ_rv is well conditioned (measured 4.6e3), far from ILL_CONDITIONED (1e12).
    assert np.all((1e2 < np.asarray(d.condition)) & (np.asarray(d.condition) < 1e5))
    # The deputy's velocity minus the chief's (0.4–0.9 mm/s here for 1 km) against the
    # linearised solution δv = Φ_rv⁻¹ (I − Φ_rr) δr, Φ from the 42 variational equations
    # (an independent integration). They differ by the second-order terms, ~ρ/r ≈ 1e-6
    # relative (ρ = 1 km, r ≈ 1.5e6 km from the Earth; measured ≤ 2.5e-6), and OPTICs'
    # own velocity error, tol/|Φ_rv| ≈ 1e-15, is far below; we allow 1e-5 of |Δv| (a vector
    # norm: the smallest component, 7 % of |Δv|, carries the same absolute error).
    _, phi = jaxff.flow_stm_variational(jaxff.cr3bp_rhs, chief.state0, 0.0, chief.period, MU, rtol=1e-13, atol=1e-13)
    phi = np.asarray(phi)
    lin = np.linalg.solve(phi[:3, 3:], (np.eye(3) - phi[:3, :3]) @ np.asarray(offs).T).T
    dv = np.asarray(d.state0[:, 3:] - chief.state0[3:])
    moved = np.arange(7) != 3
    assert np.all(np.linalg.norm(dv[moved], axis=1) * VEL_M_S > 3e-4)  # a real, mm/s-scale Δv
    err = np.linalg.norm(dv[moved] - lin[moved], axis=1) / np.linalg.norm(dv[moved], axis=1)
    assert np.all(err < 1e-5), err
    # ρ = 0: OPTICs on the chief itself returns (to tol) the periodic chief's velocity.
    np.testing.assert_allclose(d.state0[3], chief.state0, atol=1e-10)
    # The same solves as the scan's β = 0 row (Newton): `method="newton"` to 1e-13 (one deputy
    # vs a vmapped chunk: the same iterations in another rounding order; measured 9.1e-15 on the
    # adaptive-Newton chief, 3.3e-14 on the fixed-step default's chief, whose state0 differs in its
    # last bits; both far inside the bound below); the default chord steps stop on another
    # iterate under the same tolerance, measured 8.7e-14 apart (1e-12 allowed, inside the
    # residual test's bound ‖Φ_rv⁻¹‖·2·tol ≈ 2e-11).
    row = np.delete(scan.state0[0], 3, 0)
    newton = jaxff.optics(chief, offs, method="newton")
    np.testing.assert_allclose(np.delete(np.asarray(newton.state0), 3, 0), row, atol=1e-13)
    np.testing.assert_allclose(np.delete(np.asarray(d.state0), 3, 0), row, atol=1e-12)


def test_metrics_and_scan(chief, scan):
    assert scan.sigma_req.shape == (2, 7) and bool(np.all(scan.converged))
    m = jaxff.formation_metrics(chief, scan.state0[0], 1.0 / KM, n_samples=500, integrator=jaxff.Integrator())
    # The scan samples ρ(t) by jaxff's Dopri8 loop and its dense output, formation_metrics by
    # diffrax's SaveAt(ts): two rtol = 1e-13 integrations, 3.0e-14 apart here (4.5e-6 ρ).
    np.testing.assert_allclose(m.sigma_req, scan.sigma_req[0], rtol=0, atol=1e-5 / KM)
    rho = np.asarray(m.rho[2])
    # ρ(0) = 1 km to the float64 spacing of positions near 1 AU (~1e-16 AU = 15 nm, times
    # cancellation); ρ(T) = 1 km to the OPTICs tolerance (1e-13 AU = 1.5 cm) plus the
    # difference of two adaptive integrators at 1e-13 over one period (OPTICs' return map,
    # jaxff's Dopri8 loop, and the metrics' diffrax sampling: measured 1.6e-13 AU in ρ(T)),
    # 3e-4 km = 30 cm.
    assert abs(rho[0] * KM - 1.0) < 1e-6 and abs(rho[-1] * KM - 1.0) < 3e-4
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


def test_plausibility_warnings_name_the_likely_intent(chief):
    # Issue 16 item 4: legal but almost surely mistaken inputs warn (JaxffWarning) with the fix.
    rad = np.radians([0.0, 30.0, 90.0])
    with pytest.warns(JaxffWarning, match=r"did you pass km\? Use rho_km / system.length_km"):
        jaxff.formation_offset(1.0, 0.3, 0.0)  # ρ = 1 km passed as 1: 1 AU
    with pytest.warns(JaxffWarning, match=r"alpha.*did you pass degrees\? Use np.radians"):
        jaxff.formation_offset(1.0 / KM, np.array([0.0, 30.0, 90.0]), 0.0)  # zeros are ambiguous, the rest beyond 2π
    with pytest.warns(JaxffWarning, match=r"beta.*degrees"):
        jaxff.formation_offset(1.0 / KM, 0.3, -90.0)
    with pytest.warns(JaxffWarning, match=r"\|offset\|.*did you pass km"):
        jaxff.optics(chief, jnp.array([0.0, 1.0, 0.0]), max_iter=0, throw=False)
    with pytest.warns(JaxffWarning, match=r"rho.*did you pass km"):
        with pytest.raises(jaxff.JaxffInputError, match="chunk"):  # warned before the (cheap) refusal
            jaxff.formation_scan(chief, 1.0, rad, rad, chunk=0, progress=False)
    with pytest.warns(JaxffWarning, match=r"alphas.*degrees"):
        with pytest.raises(jaxff.JaxffInputError, match="chunk"):
            jaxff.formation_scan(chief, 1.0 / KM, np.array([0.0, 90.0, 180.0]), rad, chunk=0, progress=False)
    # Plausible inputs stay silent: radians (up to 2π, and negative), a 1 000 km deputy (6.7e-6).
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", JaxffWarning)
        jaxff.formation_offset(1000.0 / KM, np.radians([-180.0, 0.0, 350.0]), 2 * np.pi)
        jaxff.formation_offset(1.0 / KM, 0.0, 0.0)
        jaxff.optics(chief, jaxff.formation_offset(1000.0 / KM, 0.3, 0.0), max_iter=0, throw=False)
    # Traced values are not checked (no warning at trace time, none at run time).
    with warnings.catch_warnings():
        warnings.simplefilter("error", JaxffWarning)
        jax.jit(jaxff.formation_offset)(1.0, 30.0, 90.0)


def test_optics_tolerance_scales_with_rho_and_unresolved_offsets_are_refused(chief):
    # Issue 22 item 2: with an absolute tol of 1e-13 alone (1.5 cm for Sun–Earth), a 1 m
    # deputy "converged" with σ/ρ = 0.36 against 0.126 at 1 km. The tolerance is now
    # min(tol, OPTICS_RTOL·|offset|), and an offset below RESOLVED_OFFSET is refused.
    from jaxff.formation._optics import OPTICS_RTOL, RESOLVED_OFFSET

    ratios = {}
    for rho_km in (1.0, 0.03):
        rho = rho_km / KM
        d = jaxff.optics(chief, jaxff.formation_offset(rho, np.radians(30.0), 0.0))
        # The returned residual honours the relative tolerance (3e-13 absolute would pass
        # the old check at 30 m = 2e-10: 1.5e-3 of ρ).
        assert float(d.residual) <= OPTICS_RTOL * rho
        m = jaxff.formation_metrics(chief, d.state0, rho, n_samples=400, integrator=jaxff.Integrator())
        ratios[rho_km] = float(m.sigma) / rho
    # σ/ρ is a property of the geometry, not of ρ (linear regime): measured 0.1262 at 1 km
    # and 0.1263 at 30 m; 0.5 % allows the metrics' 1e-13 integration noise at 30 m.
    assert ratios[0.03] == pytest.approx(ratios[1.0], rel=5e-3)
    with pytest.raises(jaxff.JaxffInputError, match="below 5e-11"):
        jaxff.optics(chief, jaxff.formation_offset(0.5 * RESOLVED_OFFSET, 0.3, 0.0))
    # The chief itself (zero offset) is still corrected with the absolute tol.
    assert bool(jaxff.optics(chief, jnp.zeros(3)).converged)


def test_newton_scan_refuses_an_unresolved_rho_and_the_linear_scan_takes_it(chief):
    # Issue 22 item 2, the scan: below RESOLVED_OFFSET the Newton scan would report rounding
    # noise as converged; the linear scan's ρ(t)² = δrᵀH(t)δr scales exactly with ρ².
    from jaxff.formation._optics import RESOLVED_OFFSET

    a, b = np.radians([10.0, 40.0]), np.radians([0.0])
    with pytest.raises(jaxff.JaxffInputError, match="below 5e-11"):
        jaxff.formation_scan(chief, 0.5 * RESOLVED_OFFSET, a, b, n_samples=20, progress=False, method="newton")
    small = jaxff.formation_scan(chief, 0.5 * RESOLVED_OFFSET, a, b, n_samples=20, method="linear", progress=False)
    big = jaxff.formation_scan(chief, 1.0 / KM, a, b, n_samples=20, method="linear", progress=False)
    # σ/ρ of the linear scan is independent of ρ to rounding (1e-12 relative).
    np.testing.assert_allclose(
        np.asarray(small.sigma) / (0.5 * RESOLVED_OFFSET), np.asarray(big.sigma) * KM, rtol=1e-10
    )
