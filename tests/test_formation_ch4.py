"""Thesis chapter 4 near L1 and L2: the chiefs, the formation types, Tables 4.1, 4.8 and
4.15, gradient-based optimisation of α, multi-period drift, sharding and resumable scans.

The chiefs are CR3BP halos whose x–z-plane crossing has the z of the thesis's chief
(Table 4.1 at L1, Table 4.14 at L2), x and ẏ corrected (`correct_halo(fix="z")`). The
thesis's chiefs fly in its disturbed model; ours differ from them by 3 154 km (L1) and
4 248 km (L2) in x. With them jaxff reproduces 54 of the 57 entries of each of Tables
4.8 and 4.15; the other three are exact ties (see `test_tables_4_8_and_4_15`).
"""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

SYS = jaxff.SUN_EARTH_THESIS
KM = SYS.length_km
VEL_MM = KM / SYS.time_s * 1e6  # mm/s per nondimensional velocity unit
RHO = 1.0 / KM  # ρ = 1 km
TABLE_4_1_CHIEF = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
TABLE_4_14_CHIEF = [1.011239967214, 0.0, -0.000850376654, 0.0, -0.009166722628, 0.0]


def _chief(state):
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, jnp.array(state), 1.53, fix="z"))


@pytest.fixture(scope="module")
def chief_l1():
    return _chief(TABLE_4_1_CHIEF)


@pytest.fixture(scope="module")
def chief_l2():
    return _chief(TABLE_4_14_CHIEF)


def test_chiefs_match_the_thesis_geometry(chief_l1, chief_l2):
    # Same z as the thesis's chiefs; x within 3 154 / 4 248 km, periods 177.66 d vs the
    # thesis's 177.5833 d (Table 4.1) and 180.31 d vs 180.5 d (Table 4.14).
    for ch, ref, t_days, dx_km in [
        (chief_l1, TABLE_4_1_CHIEF, 177.5833, 3154),
        (chief_l2, TABLE_4_14_CHIEF, 180.5, 4248),
    ]:
        s = np.asarray(ch.state0)
        assert s[2] == ref[2] and abs(abs(s[0] - ref[0]) * KM - dx_km) < 5
        assert abs(float(ch.period) * SYS.time_s / 86400 - t_days) < 0.3


def test_table_4_1_deputy_velocity(chief_l1):
    # Table 4.1: deputy at ρ = 1 km, α = −30°, β = 90°. Its velocity minus the chief's
    # ("after Newton" columns) is (0.1512, −0.0963, −0.1265) mm/s in the thesis. Ours,
    # with a CR3BP chief 3 154 km away and without the disturbances, agrees to 4e-3 mm/s;
    # we allow 0.01 mm/s (7 % of the smallest component).
    thesis = (
        np.array([0.000079287255726, 0.009561447356541, -0.000003817998113])
        - np.array([0.000079282180680, 0.009561450590853, -0.000003813751236])
    ) * VEL_MM
    d = jaxff.optics(chief_l1, jaxff.formation_offset(RHO, np.radians(-30.0), np.radians(90.0)))
    rel = np.asarray(d.state0[3:] - chief_l1.state0[3:]) * VEL_MM
    np.testing.assert_allclose(rel, thesis, atol=0.01)
    # Periodicity check (Table 4.1: 0.186 m for the deputy): an independent propagation
    # returns within 0.2 m.
    xf = jaxff.flow(jaxff.cr3bp_rhs, d.state0, 0.0, chief_l1.period, MU, rtol=1e-13, atol=1e-13)
    assert float(jnp.linalg.norm(xf[:3] - d.state0[:3])) * KM * 1e3 < 0.2


@pytest.mark.slow  # ~50 s: the disturbed field (7 planets' mean elements per RHS call)
def test_table_4_1_in_the_thesis_model():
    # Table 4.1 with the thesis's chief position and model (CR3BP + SRP + the printed-sign
    # planets at 1 June 2018 12:00, t0 = half the disturbed period): OPTICs on the chief
    # (ρ = 0) then on the deputy. Periodicity checks: chief 8 mm, deputy 1 cm by an
    # independent propagation (thesis 0.21 m, 0.19 m); deputy − chief velocity
    # (0.1518, −0.0991, −0.1232) mm/s vs the thesis's (0.1512, −0.0963, −0.1265).
    from jaxff.ephemeris import julian_date
    from jaxff.perturbations import SRP, THESIS_P_L1, DisturbedModel, disturbed_rhs, keep_halo

    m = DisturbedModel(julian_date(2018, 6, 1, 12), srp=SRP(pressure_n_m2=THESIS_P_L1), printed_sign=True)
    o = jaxff.correct_halo(MU, jnp.array([0.9919754554386, 0, -0.001885431277, 0, -0.01097102715, 0]), 1.53)
    d = jaxff.correct_halo(MU, o.state0, o.period / 2, vector_field=disturbed_rhs, args=m, throw=False)
    keep = keep_halo(m, d.state0, float(d.period), n_manoeuvres=1, scheme="thesis", n_samples=20)
    v_guess = keep.states[0][3:] + keep.dv[0]  # our own chief's velocity 43 km away
    start = jnp.concatenate([jnp.array(TABLE_4_1_CHIEF[:3]).at[1].set(0.000000190354307), v_guess])
    guess = jaxff.Chief(start, d.period, t0=float(keep.times[0]), args=m, vector_field=disturbed_rhs)
    chief = jaxff.Chief(
        jaxff.optics(guess, jnp.zeros(3)).state0, d.period, t0=guess.t0, args=m, vector_field=disturbed_rhs
    )
    dep = jaxff.optics(chief, jaxff.formation_offset(RHO, np.radians(-30.0), np.radians(90.0)))
    for s in (chief.state0, dep.state0):
        xf = jaxff.flow(disturbed_rhs, s, chief.t0, chief.t0 + chief.period, m, rtol=1e-13, atol=1e-13)
        assert float(jnp.linalg.norm(xf[:3] - s[:3])) * KM * 1e3 < 0.2
    thesis = (
        np.array([0.000079287255726, 0.009561447356541, -0.000003817998113])
        - np.array([0.000079282180680, 0.009561450590853, -0.000003813751236])
    ) * VEL_MM
    np.testing.assert_allclose(np.asarray(dep.state0[3:] - chief.state0[3:]) * VEL_MM, thesis, atol=0.01)


def test_quasi_plane_inclination(chief_l1):
    # 4.3.1.3: 126.7775° for the thesis's chief; ours is 3 154 km away: 126.82°.
    i = np.degrees(float(jaxff.quasi_plane_inclination(chief_l1)))
    assert abs(i - 126.7775) < 0.1


def test_formation_types_and_their_tables(chief_l1):
    # Table 4.3 / 4.5 / 4.7 print the deputies' initial positions; their offsets from
    # the chief follow from Tables 4.2 / 4.4 / 4.6 (eq. 4-20). Printed to 1e-12 AU
    # (ISF: 12 decimals), 1e-15 (ETF).
    c = np.array([0.988863916985417, 0.000000190354307, 0.002283164826074])  # Table 4.1 chief
    etf = np.array(
        [
            [0.988863916985417, 0.000000190354307, 0.002283171510662],
            [0.988863916985417, 0.000000184565285, 0.002283161483781],
            [0.988863916985417, 0.000000196143330, 0.002283161483781],
        ]
    )
    np.testing.assert_allclose(np.asarray(jaxff.equilateral_triangle(RHO).offsets()), etf - c, atol=2e-15)
    isf = np.array(
        [
            [0.988863916985, 0.000000197038, 0.002283164826],
            [0.988863912983, 0.000000190354, 0.002283170180],
            [0.988863916985, 0.000000183669, 0.002283164826],
            [0.988863920987, 0.000000190354, 0.002283159471],
        ]
    )
    f = jaxff.inclined_square(RHO, np.radians(126.7775))
    np.testing.assert_allclose(np.asarray(f.offsets()), isf - c, atol=1.5e-12)
    sf = jaxff.square(RHO).offsets()
    np.testing.assert_allclose(np.asarray(sf), [[0, RHO, 0], [0, 0, RHO], [0, -RHO, 0], [0, 0, -RHO]], atol=1e-24)
    assert len(jaxff.uniform_aligned([1, 2, 3, 4], 1.0)) == 4 and len(jaxff.successive_pairs([1, 2, 3], 1.0)) == 6
    with pytest.raises(jaxff.JaxffInputError, match="rho > 0"):
        jaxff.uniform_aligned([1.0, 0.0], 1.0)

    # One batch designs the whole ISF. The thesis (4.3.1.3): ρ of deputies 2 and 4 "varies
    # between 1 km to 1.45 km"; ours peaks at 1.445 km (and dips to 0.82 km at the
    # quarter periods, which the thesis's description leaves out).
    d = jaxff.design_formation(chief_l1, jaxff.inclined_square(RHO, jaxff.quasi_plane_inclination(chief_l1)))
    assert d.state0.shape == (4, 6) and bool(jnp.all(d.converged))
    m = jaxff.formation_metrics(chief_l1, d.state0, RHO, n_samples=500)
    assert np.all(np.abs(np.asarray(m.rho_max[np.array([1, 3])]) * KM - 1.45) < 0.03)
    # Inter-deputy distances start at √2 ρ (neighbours) and 2ρ (opposite), Fig. 4-22.
    dist, pairs = jaxff.pair_distances(m.relative)
    assert pairs[0] == (0, 1) and len(pairs) == 6
    np.testing.assert_allclose(
        np.asarray(dist[:, 0]) * KM, [np.sqrt(2), 2, np.sqrt(2), np.sqrt(2), 2, np.sqrt(2)], rtol=1e-6
    )
    # The plane of the four deputies: starts with the ISF tilt, area 2ρ² of the square.
    plane = jaxff.formation_plane(m.relative)
    np.testing.assert_allclose(float(plane.area[0]), 2 * RHO**2, rtol=1e-6)
    assert float(plane.rms_out_of_plane[0]) < 1e-6 * RHO
    # Optimum ISF (α = 102.5°, 4.3.2.1): neighbour distances "between 1.5 km to 1.0 km"
    # (Fig. 4-48); ours 0.90–1.51 km. Deputies 2 and 4: ρ 0.84–1.0 km (ours 0.835–1.0).
    d = jaxff.design_formation(chief_l1, jaxff.inclined_square(RHO, np.radians(102.5)))
    m = jaxff.formation_metrics(chief_l1, d.state0, RHO, n_samples=500)
    dist, _ = jaxff.pair_distances(m.relative, pairs=[(0, 1), (1, 2), (2, 3), (3, 0)])
    assert 1.45 < float(jnp.max(dist)) * KM < 1.55 and 0.85 < float(jnp.min(dist)) * KM < 1.0
    np.testing.assert_allclose(np.asarray(m.rho_min[np.array([1, 3])]) * KM, 0.84, atol=0.02)


# Thesis Table 4.8 (L1) and Table 4.15 (L2): α (degrees) minimising each statistic for
# β = 0, 10, …, 180 on the 10° grid.
TABLE_4_8 = dict(
    sigma=[100, 100, 100, 100, 110, 110, 110, 110, 110, 90, 70, 70, 70, 70, 70, 80, 80, 80, 80],
    sigma_req=[110, 110, 110, 110, 110, 110, 120, 120, 130, 50, 50, 60, 60, 70, 70, 70, 70, 70, 70],
    max_dev=[110, 110, 110, 110, 110, 110, 120, 120, 120, 90, 60, 60, 60, 70, 70, 70, 70, 70, 70],
)
TABLE_4_15 = dict(
    sigma=[110, 110, 110, 110, 110, 120, 120, 120, 130, 140, 50, 60, 60, 60, 70, 70, 70, 70, 70],
    sigma_req=[50, 50, 120, 120, 120, 130, 130, 140, 150, 180, 30, 40, 50, 50, 60, 60, 60, 130, 130],
    max_dev=[120, 120, 120, 120, 130, 130, 130, 140, 150, 0, 30, 40, 50, 50, 50, 60, 60, 60, 60],
)
GRID = np.radians(np.arange(0.0, 181.0, 10.0))


@pytest.mark.parametrize("point", ["L1", "L2"])
def test_tables_4_8_and_4_15(point, chief_l1, chief_l2):
    chief, table = (chief_l1, TABLE_4_8) if point == "L1" else (chief_l2, TABLE_4_15)
    # 500 samples per period instead of hourly (4 262): the argmins are the same (checked
    # at 300, 500, 1 000 and 4 000), the run 8× shorter.
    scan = jaxff.formation_scan(chief, RHO, GRID, GRID, chunk=64, n_samples=500, progress=False)
    assert scan.n_failed == 0
    for stat, printed in table.items():
        ours = np.rint(np.degrees(scan.best_alpha(stat))).astype(int)
        differ = np.flatnonzero(ours != np.array(printed))
        # Every entry matches except, possibly, β = 90° (row 9) …
        assert set(differ) <= {9}, (stat, differ, ours)
        # … where α and 180° − α are the same deputy mirrored by the CR3BP symmetry
        # (x, −y, z, −ẋ, ẏ, −ż, −t) about the chief's x–z-plane start: ρ(t) of one is
        # ρ(T − t) of the other, so their statistics tie (to ≤ 1.1e-4 here, where
        # neighbouring grid points differ by ≥ 5e-3) and the thesis's choice is the
        # mirror of ours.
        row = np.asarray(getattr(scan, stat))[9]
        np.testing.assert_allclose(row, row[::-1], rtol=3e-4)
        if differ.size:
            assert printed[9] == 180 - ours[9]
    # The β = 0 optimum of σ (L1 100°, L2 110°): ρ stays within 0.84–1.0 km (L1) and
    # 0.82–1.0 km (L2) in the thesis (4.3.2.1, 4.4.2.1); ours 0.84–1.0 and 0.82–1.0.
    i = int(np.argmin(scan.sigma[0]))
    lo, hi = float(scan.rho_min[0, i]) * KM, float(scan.rho_max[0, i]) * KM
    assert abs(lo - (0.84 if point == "L1" else 0.82)) < 0.02 and abs(hi - 1.0) < 0.01, (lo, hi)
    # The linearised scan (the chief's STM sampled once): same argmins everywhere, and every
    # statistic within 5e-4 ρ (0.5 m for 1 km; the neglected second-order terms are
    # ~ρ²·|∂²Φ|, measured ≤ 0.25 m), OPTICs velocities within 1e-4 relative.
    lin = jaxff.formation_scan(chief, RHO, GRID, GRID, chunk=64, n_samples=500, progress=False, method="linear")
    for stat in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max"):
        np.testing.assert_allclose(getattr(lin, stat), getattr(scan, stat), rtol=0, atol=5e-4 * RHO, err_msg=stat)
    # Argmins, every row: off β = 90° the best grid α beats the runner-up by ≥ 6.8e-4 ρ
    # (measured over both tables), more than twice the linearisation error (≤ 2.6e-4 ρ), so
    # the linear scan must pick the same α. At β = 90° (row 9) α and 180° − α are the mirror
    # tie above; the linear map keeps that symmetry exactly (its two values agree to rounding,
    # measured 3e-13 relative), so rounding picks one of the pair.
    for stat in table:
        a_lin, a_nl = np.degrees(lin.best_alpha(stat)), np.degrees(scan.best_alpha(stat))
        off_tie = np.arange(19) != 9
        np.testing.assert_array_equal(a_lin[off_tie], a_nl[off_tie], err_msg=stat)
        assert a_lin[9] in (a_nl[9], 180.0 - a_nl[9]), (stat, a_lin[9], a_nl[9])
        row = np.asarray(getattr(lin, stat))[9]
        np.testing.assert_allclose(row, row[::-1], rtol=1e-10, err_msg=stat)
    dv_lin = np.asarray(lin.state0[..., 3:] - chief.state0[3:])
    dv_nl = np.asarray(scan.state0[..., 3:] - chief.state0[3:])
    assert np.max(np.abs(dv_lin - dv_nl)) < 1e-4 * np.max(np.abs(dv_nl))


def test_optimise_alpha_matches_the_fine_grid(chief_l1, chief_l2):
    # Issue acceptance: from α = 90° at β = 0, L-BFGS (optax) with gradients through
    # OPTICs reaches the optimum of the 1° grid (Table 4.9 case 1: α 100–112°) within
    # 0.5° (observed 0.003°) in a handful of steps.
    n = 500
    opt = jaxff.optimise_alpha(chief_l1, RHO, np.radians(90.0), 0.0, n_samples=n)
    assert opt.steps <= 10
    scan = jaxff.formation_scan(
        chief_l1, RHO, np.radians(np.arange(100.0, 113.0)), np.radians([0.0]), chunk=13, n_samples=n, progress=False
    )
    grid = np.degrees(scan.refined_alpha("sigma_req"))
    assert abs(np.degrees(opt.alpha) - grid) < 0.5
    assert 102.0 < np.degrees(opt.alpha) < 110.0  # thesis 4.3.2: 102–104° (fine), 100–110° (coarse)
    # The objective is the scan's statistic (÷ ρ) to integration noise (2e-6 relative).
    f = lambda x: float(jaxff.formation_gradient(chief_l1, RHO, x, 0.0, n_samples=n)[0])  # noqa: E731
    np.testing.assert_allclose(f(np.radians(106.0)), scan.sigma_req[0, 6] / RHO, rtol=1e-4)
    # Gradient against a central difference (h = 1e-3 rad: truncation h²J'''/6 ≈ 1e-5
    # and noise 1e-7/h ≈ 1e-4 relative; we allow 2e-3).
    a, h = np.radians(95.0), 1e-3
    j, g = jaxff.formation_gradient(chief_l1, RHO, a, 0.0, n_samples=n)
    np.testing.assert_allclose(float(g[0]), (f(a + h) - f(a - h)) / (2 * h), rtol=2e-3)
    # L2 (Table 4.16 case 1, 4.4.2.1): the thesis finds α = 110–112° and picks 110.5°. Its σ
    # minimum is ours: 111.33° from 90° (the path crosses a concave stretch, where the
    # safeguard restarts L-BFGS with a descent step).
    opt2 = jaxff.optimise_alpha(chief_l2, RHO, np.radians(90.0), 0.0, statistic="sigma", n_samples=n)
    assert 110.0 < np.degrees(opt2.alpha) < 112.0 and opt2.steps <= 12


def test_optics_implicit_derivative_against_finite_differences(chief_l1):
    # dv*/dα by the implicit function theorem vs a central difference (h = 0.01 rad:
    # truncation ~1e-4 relative; 3e-5 observed; we allow 5e-4).
    f = lambda a: jaxff.optics(chief_l1, jaxff.formation_offset(RHO, a, 0.3), throw=False).state0[3:]  # noqa: E731
    a, h = 1.2, 1e-2
    np.testing.assert_allclose(jax.jacfwd(f)(a), (f(a + h) - f(a - h)) / (2 * h), rtol=5e-4)


def test_optics_derivative_paths_agree(chief_l1):
    # The JVP rule has two paths: offset-only tangents ride on Newton's solves
    # (∂F/∂offset = Φ_rr − I as extra tangents), any chief tangent takes one more
    # solve. The deputy starts at r_c + offset, so moving the chief's position by e
    # must give the same dv* as moving the offset by e: both are the same implicit
    # derivative, computed by different code (observed 2e-13 relative; 1e-10 allows
    # for two integrations at rtol 1e-13 amplified by the conditioning of Φ_rv).
    off = jaxff.formation_offset(RHO, 1.2, 0.3)
    e = jnp.array([0.3, -0.5, 0.8])
    by_offset = jax.jvp(lambda o: jaxff.optics(chief_l1, o, throw=False).state0[3:], (off,), (e,))[1]

    def moved(s):
        c = jaxff.Chief(chief_l1.state0.at[:3].add(s * e), chief_l1.period, args=chief_l1.args)
        return jaxff.optics(c, off, velocity_guess=chief_l1.state0[3:], throw=False).state0[3:]

    by_chief = jax.jvp(moved, (0.0,), (1.0,))[1]
    np.testing.assert_allclose(by_chief, by_offset, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(by_offset))))


def test_drift_over_several_periods(chief_l1):
    # Beyond one period the unstable mode takes over: the return error grows by about
    # λ_max ≈ 1.6e3 per period until ρ leaves the ±20 % band.
    d = jaxff.optics(chief_l1, jaxff.formation_offset(RHO, np.radians(106.0), 0.0))
    drift = jaxff.formation_drift(chief_l1, d.state0[None], RHO, n_periods=3, samples_per_period=200)
    assert 1400 < drift.lambda_max < 1700
    assert 0.2 * drift.lambda_max < float(drift.growth[0]) < 5 * drift.lambda_max
    assert 1.0 < float(drift.exit_period[0]) < 3.0
    assert float(drift.return_error[0, 0]) < 1e-3 * RHO  # < 1 m after one period


def test_checkpointed_scan_resumes(chief_l1, tmp_path):
    # A scan writes each finished chunk atomically; a rerun skips finished chunks (here:
    # one chunk deleted as if the run had been killed) and gives the same arrays.
    alphas, betas = np.radians([95.0, 105.0, 115.0]), np.radians([0.0, 10.0])
    # (method="newton": every chunk is written; "auto" at 1 km is the linear scan, which
    # checkpoints only its Newton-refined points, none here.)
    kw = dict(chunk=2, n_samples=200, progress=False, checkpoint=tmp_path, method="newton")
    first = jaxff.formation_scan(chief_l1, RHO, alphas, betas, **kw)
    chunks = sorted(tmp_path.glob("chunk_*.npz"))
    assert len(chunks) == 3 and not list(tmp_path.glob("*.tmp*"))
    chunks[1].unlink()
    again = jaxff.formation_scan(chief_l1, RHO, alphas, betas, **kw)
    for k in ("sigma", "sigma_req", "max_dev", "state0", "residual"):
        np.testing.assert_array_equal(getattr(again, k), getattr(first, k))
    with pytest.raises(jaxff.JaxffInputError, match="different scan"):
        jaxff.formation_scan(chief_l1, RHO, alphas[:2], betas, **kw)


def test_scan_sharded_over_two_cpu_devices(chief_l1):
    # The same scan on 2 forced host devices (jax.shard_map over the batch) equals the
    # single-device one to integration noise (vmap batches differ in composition: 3e-6).
    script = textwrap.dedent(
        f"""
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        import jaxff
        assert len(jax.devices()) == 2
        ch = jaxff.Chief(np.array({np.asarray(chief_l1.state0).tolist()}), {float(chief_l1.period)!r}, args={MU!r})
        grid = np.radians([90.0, 100.0, 110.0]), np.radians([0.0, 30.0])
        s = jaxff.formation_scan(ch, {RHO!r}, *grid, chunk=6, n_samples=200, progress=False)
        np.save("sigma_req.npy", s.sigma_req)
        lin = jaxff.formation_scan(ch, {RHO!r}, *grid, chunk=6, n_samples=200, progress=False, method="linear")
        np.save("sigma_req_linear.npy", lin.sigma_req)
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-c", script], check=True, cwd=tmp, env=env, timeout=300)
        sharded = np.load(os.path.join(tmp, "sigma_req.npy"))
        sharded_linear = np.load(os.path.join(tmp, "sigma_req_linear.npy"))
    single = jaxff.formation_scan(
        chief_l1, RHO, np.radians([90.0, 100.0, 110.0]), np.radians([0.0, 30.0]), chunk=6, n_samples=200, progress=False
    )
    np.testing.assert_allclose(sharded, single.sigma_req, rtol=1e-4)
    # The linear scan's chunks are split the same way. The sharded program rounds differently
    # in the last bit, and K = Φ_rv⁻¹(I − Φ_rr) (condition ~2 100) amplifies that: measured
    # 7e-12 relative, so we allow 1e-10 (the linearisation error itself is 6e-5).
    lin = jaxff.formation_scan(
        chief_l1,
        RHO,
        np.radians([90.0, 100.0, 110.0]),
        np.radians([0.0, 30.0]),
        chunk=6,
        n_samples=200,
        progress=False,
        method="linear",
    )
    np.testing.assert_allclose(sharded_linear, lin.sigma_req, rtol=1e-10)


def test_chief_stm_seed_needs_one_newton_step(chief_l1):
    # Seeding OPTICs with the linearised solution (the chief's monodromy, issue 7): for the
    # Table 4.1 deputy one Newton step reaches the 1e-13 tolerance, where the chief's
    # velocity as the guess needs two; both land on the same velocity: two points whose
    # return residuals are r₁ and r₂ differ by at most ‖Φ_rv⁻¹‖₂ (r₁ + r₂) (linearised;
    # ‖Φ_rv⁻¹‖₂ ≈ 6.3 here, so ≤ 1e-12 at the 1e-13 tolerance; measured 2.7e-15).
    off = jaxff.formation_offset(RHO, np.radians(-30.0), np.radians(90.0))
    plain = jaxff.optics(chief_l1, off)
    seeded_chief = chief_l1.with_stm()
    seeded = jaxff.optics(seeded_chief, off)
    assert int(seeded.iterations) == 1 < int(plain.iterations)
    inv_rv = np.linalg.norm(np.linalg.inv(np.asarray(seeded_chief.stm)[:3, 3:]), 2)
    bound = inv_rv * (float(seeded.residual) + float(plain.residual))
    np.testing.assert_allclose(seeded.state0, plain.state0, rtol=0, atol=bound)
    with pytest.raises(jaxff.JaxffInputError, match="with_stm"):
        chief_l1.linear_velocity(off)
    # The Newton scan (issue 19) seeds every deputy from the linear solution plus its
    # second-order velocity correction, with or without the chief's STM: the same velocity
    # as the seeded optics to the same ‖Φ_rv⁻¹‖₂ (r₁ + r₂) bound.
    scan = jaxff.formation_scan(
        chief_l1, RHO, np.radians([-30.0]), np.radians([90.0]), chunk=1, n_samples=20, progress=False, method="newton"
    )
    assert bool(scan.converged[0, 0])
    atol = inv_rv * (float(scan.residual[0, 0]) + float(seeded.residual))
    np.testing.assert_allclose(scan.state0[0, 0], seeded.state0, rtol=0, atol=atol)
    # Fixed Dopri8 steps for the return map (Chief.steps, the benchmark's fast path): 120 per
    # period give the adaptive answer to 1e-13 (measured 3e-14 ≈ 1e-9 m/s).
    fast = jaxff.optics(
        jaxff.Chief(
            chief_l1.state0, chief_l1.period, args=chief_l1.args, integrator=jaxff.Integrator(steps=120)
        ).with_stm(),
        off,
    )
    assert bool(fast.converged)
    np.testing.assert_allclose(fast.state0, plain.state0, rtol=0, atol=1e-13)
    with pytest.raises(jaxff.JaxffInputError, match="steps"):
        jaxff.Chief(chief_l1.state0, chief_l1.period, args=chief_l1.args, integrator=jaxff.Integrator(steps=4))


def test_linear_scan_fixed_step_chief_matches_adaptive(chief_l1):
    # A chief with `steps` samples Φ(t) by fixed Dopri8 steps and their dense output (the
    # benchmark's fast path): 500 samples -> 499 steps (499 is prime), 4 000 -> 129 steps of
    # 31 samples each. Both agree with the adaptive 42-equation sampling to 1e-9 relative in
    # the statistics (measured 7e-12 at 4 000 samples: the adaptive answer's own error
    # amplified by |Φ| ~ 1e3 stays far below the linearisation error, 5e-4 ρ).
    from jaxff.formation._scan import _dense_steps

    assert _dense_steps(4000, 120) == 129 and _dense_steps(500, 120) == 499 and _dense_steps(10, 120) is None
    fixed = jaxff.Chief(chief_l1.state0, chief_l1.period, args=chief_l1.args, integrator=jaxff.Integrator(steps=120))
    grid = np.radians(np.arange(0.0, 181.0, 45.0))
    for n in (500, 4000):
        a = jaxff.formation_scan(chief_l1, RHO, grid, grid, chunk=25, n_samples=n, progress=False, method="linear")
        b = jaxff.formation_scan(fixed, RHO, grid, grid, chunk=25, n_samples=n, progress=False, method="linear")
        for stat in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max"):
            np.testing.assert_allclose(getattr(b, stat), getattr(a, stat), rtol=1e-9, err_msg=f"{stat} n={n}")
