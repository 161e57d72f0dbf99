"""`floquet_deputy` and `floquet_motion`: Floquet formation design (Barden & Howell 1998; Howell &
Marchand 2005) for the thesis's L1 chief (Table 4.1) and the optimum inclined square (4 deputies,
1 km, α = 102.5°), checked against an independent monodromy (the variational equations), brute-force
monodromy products, finite differences of the objective, OPTICs and the nonlinear flight
(`encke_rhs`)."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff
from jaxff._propagate import _rk8_fixed

TABLE_4_1_CHIEF = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
KM = 1.0 / jaxff.SUN_EARTH_THESIS.length_km  # 1 km, nondimensional
S = 100  # samples per period, as floquet_deputy's default


@pytest.fixture(scope="module")
def chief():
    orbit = jaxff.correct_halo(MU, jnp.array(TABLE_4_1_CHIEF), 1.53, fix="z")
    return jaxff.Chief.from_orbit(orbit)


@pytest.fixture(scope="module")
def modes(chief):
    return jaxff.floquet_modes(chief)


@pytest.fixture(scope="module")
def isf(chief):
    # The optimum inclined square of thesis ch 4 by OPTICs (the baseline).
    return jaxff.design_formation(chief, jaxff.inclined_square(KM, np.radians(102.5)))


@pytest.fixture(scope="module")
def design(chief, modes, isf):
    return jaxff.floquet_deputy(chief, isf.offset, modes=modes)


def _rel(chief, result):
    return np.asarray(result.state0) - np.asarray(chief.state0)


def _rho_km(chief, modes, rel, n_periods):
    _, x = jaxff.floquet_motion(chief, rel, n_periods, S, modes=modes)
    return np.linalg.norm(np.asarray(x)[..., :3], axis=-1) / KM


def _rms_objective(chief, modes, rel, n_periods=10):
    # floquet_deputy's default objective, recomputed from floquet_motion: mean over the N·S
    # samples kT + jT/S (the last point, t = NT, excluded) of (ρ − |offset|)².
    _, x = jaxff.floquet_motion(chief, rel, n_periods, S, modes=modes)
    rho = np.linalg.norm(np.asarray(x)[..., :-1, :3], axis=-1)
    return np.mean((rho - np.linalg.norm(rel[..., :3], axis=-1)[..., None]) ** 2, axis=-1)


def test_design_has_no_unstable_component(chief, modes, isf, design):
    assert design.state0.shape == (4, 6) and design.offset.shape == (4, 3)
    assert np.all(np.asarray(design.converged))
    rel = _rel(chief, design)
    np.testing.assert_array_equal(np.asarray(design.state0)[:, :3], np.asarray(chief.state0)[:3] + isf.offset)
    # Its own w_u: the stored state's unstable component is the rounding of a 1e-2 velocity
    # against a 1e-8 δv (ulp 1.7e-18 / |δx| ≈ 1e-10, times |w_u|): measured ≤ 1.7e-11 relative.
    cu = rel @ np.asarray(modes.unstable_left) / np.linalg.norm(rel, axis=1)
    assert np.all(np.abs(cu) < 1e-10)
    np.testing.assert_allclose(np.asarray(design.residual), np.abs(cu), rtol=1e-6, atol=1e-16)
    # OPTICs' deputies 2 and 4 carry an unstable component (its one-period burn): 1.4e-4.
    cu_optics = _rel(chief, isf) @ np.asarray(modes.unstable_left) / np.linalg.norm(_rel(chief, isf), axis=1)
    assert np.all(np.abs(cu_optics[[1, 3]]) > 1e-5)


def test_unstable_component_by_an_independent_monodromy(chief, design):
    # M from the 42 variational equations (adaptive Dopri8, not jax.jacfwd): its own left
    # eigenvector of λ_u, and the design re-propagated one period by it.
    _, m = jaxff.flow_stm_variational(jaxff.cr3bp_rhs, chief.state0, 0.0, chief.period, MU, rtol=1e-13, atol=1e-13)
    m = np.asarray(m)
    lam, vec = np.linalg.eig(m)
    e_u = np.real(vec[:, np.argmax(np.abs(lam))])
    lam_l, vec_l = np.linalg.eig(m.T)
    w_u = np.real(vec_l[:, np.argmax(np.abs(lam_l))])
    w_u = w_u / (w_u @ e_u)
    lam_u = float(np.max(np.abs(lam)))
    rel = _rel(chief, design)
    size = np.linalg.norm(rel, axis=1)
    # Tolerance 1e-9: the rounding floor of the stored state (1.7e-11, above) plus the two
    # monodromies' difference (~1e-12 in w_u, measured 4e-12); measured 1.6e-11. OPTICs' 2/4: 1.4e-4.
    assert np.all(np.abs(rel @ w_u) / size < 1e-9)
    # One period later the unstable component is λ_u times that, still ≤ 1e-9 |δx| λ_u, while
    # the state itself stays of its size (|M δx|/|δx| measured 0.87–1.02).
    x1 = rel @ m.T
    assert np.all(np.abs(x1 @ w_u) / (lam_u * size) < 1e-9)
    assert np.all(np.linalg.norm(x1, axis=1) / size < 1.5)


def test_bounded_in_the_linear_model_and_tighter_than_optics(chief, modes, isf, design):
    rho_f = _rho_km(chief, modes, _rel(chief, design), 20)
    rho_o = _rho_km(chief, modes, _rel(chief, isf), 20)  # OPTICs, unstable coordinate removed
    ten = slice(0, 10 * S + 1)
    # Measured (km): Floquet over 10 periods 0.605–1.456 (deputies 1/3), 0.481–1.565 (2/4);
    # over 20: 0.605–1.885, 0.366–2.045. The bands asserted hold those with ~0.05 km margin;
    # the default design trades the Jordan drift against the band over exactly n_periods = 10,
    # so it widens after (see the bounded test).
    assert np.all(rho_f[:, ten] > 0.45) and np.all(rho_f[:, ten] < 1.62)
    assert np.all(rho_f > 0.3) and np.all(rho_f < 2.1)
    width_f = np.ptp(rho_f[:, ten], axis=1)
    width_o = np.ptp(rho_o[:, ten], axis=1)
    # Deputies 2/4: OPTICs' one-period condition does not see the Jordan coordinate's drift
    # (0.084 km per period): its 10-period band is 0.480–2.010 km (width 1.53), the Floquet
    # design's 1.08. Deputies 1/3 are pure time shifts under OPTICs (band width 0.59, repeating);
    # the rms objective prefers a ρ nearer 1 km over a narrower band there (width 0.85).
    assert np.all(width_f[[1, 3]] < 0.8 * width_o[[1, 3]])
    # What the design minimises is lower than OPTICs' for every deputy (measured 0.205/0.232 km
    # rms vs 0.261/0.319); OPTICs (unstable coordinate removed) is a point of the same family
    # to within its tiny unstable component, so this is the optimality the solve promises.
    rms_f = np.sqrt(_rms_objective(chief, modes, _rel(chief, design))) / KM
    rms_o = np.sqrt(_rms_objective(chief, modes, _rel(chief, isf))) / KM
    assert np.all(rms_f < rms_o - 0.03)


def test_bounded_design_does_not_drift(chief, modes, isf):
    # bounded=True removes the Jordan coordinate as well: no secular drift, ρ(t) a quasi-periodic
    # function of the centre rotation (ν = 13.7° per period, ~26 periods a cycle). Its band over
    # periods 60–120 equals that over 0–60 (measured 0.40566/0.40564 km minimum, 1.21654/1.21666
    # maximum for deputy 2); the default design's grows from 3.1 to 6.0 km there.
    d = jaxff.floquet_deputy(chief, isf.offset, modes=modes, bounded=True)
    rel = _rel(chief, d)
    assert np.all(np.asarray(d.converged))
    assert np.all(np.abs(rel @ np.asarray(modes.dual[3])) / np.linalg.norm(rel, axis=1) < 1e-9)
    _, x = jaxff.floquet_motion(chief, rel, 120, 20, modes=modes)
    rho = np.linalg.norm(np.asarray(x)[..., :3], axis=-1) / KM
    first, second = rho[:, : 60 * 20], rho[:, 60 * 20 :]
    # 1 %: the 20-per-period sampling sees each cycle's extreme to ~0.5 % (sample spacing 9 d).
    np.testing.assert_allclose(second.max(1), first.max(1), rtol=1e-2)
    np.testing.assert_allclose(second.min(1), first.min(1), rtol=1e-2)
    assert np.all(rho < 1.6)


def test_objective_is_stationary_and_minimal(chief, modes, design):
    # The objective as a function of the two free velocity directions (⊥ w_v, so w_u·δx stays
    # 0), recomputed from floquet_motion: central differences at h (z scaled by |offset|, as the
    # solve's variables). Tolerance: the solve stops at a Newton step < 1e-10, so the gradient
    # is ≲ 1e-10 × the curvature; central differences add O(h²) = 1e-8 relative (measured
    # |g|/curvature ≤ 1e-9).
    rel = _rel(chief, design)
    w_v = np.asarray(modes.unstable_left)[3:]
    null = np.linalg.svd(w_v[None])[2][1:].T
    rho0 = np.linalg.norm(rel[:, :3], axis=1)
    f0 = _rms_objective(chief, modes, rel)
    for i in range(2):
        dx = np.zeros_like(rel)
        dx[:, 3:] = null[:, i] * rho0[:, None]
        for h in (1e-4, 1e-2):
            fp, fm = _rms_objective(chief, modes, rel + h * dx), _rms_objective(chief, modes, rel - h * dx)
            if h == 1e-4:
                grad, curv = (fp - fm) / (2 * h), (fp - 2 * f0 + fm) / h**2
                assert np.all(curv > 0) and np.all(np.abs(grad) < 1e-6 * curv)
            assert np.all(fp > f0) and np.all(fm > f0)  # a minimum: every perturbation increases it
    # and along a diagonal of the two
    dx = np.zeros_like(rel)
    dx[:, 3:] = (null[:, 0] - null[:, 1]) * rho0[:, None] * 1e-2
    assert np.all(_rms_objective(chief, modes, rel + dx) > f0)


def test_modal_motion_equals_monodromy_products(chief, modes, isf):
    # Over two periods the brute-force Φ(t) M^k δx₀ (k = 0, 1) is still accurate (the rounding
    # in the unstable direction has grown only 1 535×): the modal form with the unstable
    # coordinate kept must equal it. Φ(t) here: jax.jacfwd through 1 600 fixed Dopri8 steps (the
    # modal form uses 400) and M the adaptive monodromy of floquet_modes. Tolerance 1e-9
    # relative: Φ(T) and M differ by 8e-11 relative (the two integrations); measured 8.4e-11.
    rel = _rel(chief, isf)  # OPTICs: deputies 2/4 carry an unstable component that must grow
    period = float(chief.period)

    def traj(x0):
        return _rk8_fixed(jaxff.cr3bp_rhs, x0, 0.0, period / 1600, 1600, MU, save=True)[::16]

    phi = np.asarray(jax.jacfwd(traj)(chief.state0))
    m = np.asarray(modes.monodromy)
    brute = np.concatenate([np.einsum("jab,nb->nja", phi[:-1], rel), np.einsum("jab,nb->nja", phi, rel @ m.T)], 1)
    ts, modal = jaxff.floquet_motion(chief, rel, 2, S, modes=modes, keep_unstable=True)
    np.testing.assert_allclose(np.asarray(ts), np.arange(2 * S + 1) * period / S, rtol=1e-14)
    err = np.max(np.abs(np.asarray(modal) - brute)) / np.max(np.abs(brute))
    assert err < 1e-9
    # Without the unstable coordinate the two differ for OPTICs' deputies 2/4 (its 2.8e-4 km
    # unstable coordinate grows to 0.4 km in a period): the removal is real.
    _, dropped = jaxff.floquet_motion(chief, rel, 2, S, modes=modes)
    gap = np.max(np.abs(np.asarray(dropped)[1] - brute[1])) / np.max(np.abs(brute[1]))
    assert gap > 1e-2


def test_nonlinear_remainder_scales_with_rho(chief, modes, isf):
    # The design flown in the full CR3BP by encke_rhs against its linear motion over one
    # period, at 1, 10 and 100 km: the remainder is second order, so relative to ρ it grows
    # ∝ ρ (log-log slope 1; measured 2.17e-4, 2.17e-3, 2.17e-2 ρ for deputies 1/3, slope
    # 1.000). Range 0.9–1.1: third-order terms are ~ρ² relative, 2e-2 at 100 km.
    rem = []
    for km in (1.0, 10.0, 100.0):
        d = jaxff.floquet_deputy(chief, isf.offset * km, modes=modes)
        rel = _rel(chief, d)
        _, lin = jaxff.floquet_motion(chief, rel, 1, S, modes=modes)
        _, nl = jaxff.floquet_motion(chief, rel, 1, S, nonlinear=True)
        diff = np.linalg.norm(np.asarray(nl - lin)[..., :3], axis=-1).max(axis=1)
        rem.append(diff / (km * KM))
    rem = np.array(rem)  # (3 sizes, 4 deputies)
    assert np.all(rem[0] < 1e-3)  # 1 km: the linear model holds to 0.02 % of ρ over a period
    slopes = np.diff(np.log10(rem), axis=0)  # per decade of ρ
    assert np.all((slopes > 0.9) & (slopes < 1.1))


def test_objectives_and_shapes(chief, modes, isf, design):
    one = jaxff.floquet_deputy(chief, isf.offset[1], modes=modes)
    assert one.state0.shape == (6,) and one.converged.shape == ()
    # The same deputy alone or in a batch (vmap): the same answer to the solve's step tolerance.
    np.testing.assert_allclose(np.asarray(one.state0), np.asarray(design.state0[1]), rtol=0, atol=1e-10 * KM)
    # "std" and a callable equal to the default: the callable reproduces "rms" exactly.
    std = jaxff.floquet_deputy(chief, isf.offset, modes=modes, objective="std")
    assert np.all(np.asarray(std.converged))
    own = jaxff.floquet_deputy(chief, isf.offset, modes=modes, objective=lambda rho, rho0: jnp.mean((rho - rho0) ** 2))
    np.testing.assert_allclose(np.asarray(own.state0), np.asarray(design.state0), rtol=0, atol=1e-10 * KM)
    # The std design minimises the variance: lower than the rms design's (measured σ over 10
    # periods 0.131/0.116 km for deputies 1/2 vs 0.185/0.207 km).
    var = [np.var(_rho_km(chief, modes, _rel(chief, r), 10)[:, :-1], axis=1) for r in (std, design)]
    assert np.all(var[0] < var[1])
    # A FormationDesign: the relative state back from it, and its motion from the design itself
    _, a = jaxff.floquet_motion(chief, design, 1, 10, modes=modes)
    _, b = jaxff.floquet_motion(chief, _rel(chief, design), 1, 10, modes=modes)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_metrics_save_and_load(chief, design, tmp_path):
    m = jaxff.formation_metrics(chief, design.state0, KM, n_samples=400)
    rho = np.asarray(m.rho) / KM
    # One period of the nonlinear flight: ρ within the linear band of the first period
    # (0.60–1.46 km) to the 1-period remainder (2e-4 ρ).
    assert np.all(rho > 0.55) and np.all(rho < 1.6)
    path = tmp_path / "floquet.npz"
    jaxff.save(design, path)
    back = jaxff.load(path)
    assert isinstance(back, jaxff.FormationDesign)
    np.testing.assert_array_equal(np.asarray(back.state0), np.asarray(design.state0))
    np.testing.assert_array_equal(np.asarray(back.status), np.asarray(design.status))


def test_bad_inputs(chief, modes, isf):
    with pytest.raises(jaxff.JaxffInputError, match="nonzero"):
        jaxff.floquet_deputy(chief, np.zeros(3), modes=modes)
    with pytest.raises(jaxff.JaxffInputError, match="non-finite"):
        jaxff.floquet_deputy(chief, np.array([np.nan, 0.0, KM]), modes=modes)
    with pytest.raises(jaxff.JaxffInputError, match="shape"):
        jaxff.floquet_deputy(chief, np.ones(2) * KM, modes=modes)
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.floquet_deputy(chief, np.ones(3, dtype=np.float32) * KM, modes=modes)
    with pytest.raises(jaxff.JaxffInputError, match="objective"):
        jaxff.floquet_deputy(chief, isf.offset, modes=modes, objective="max")
    with pytest.raises(jaxff.JaxffInputError, match="n_periods"):
        jaxff.floquet_deputy(chief, isf.offset, modes=modes, n_periods=0)
    with pytest.raises(jaxff.JaxffInputError, match="samples_per_period"):
        jaxff.floquet_motion(chief, np.ones(6) * KM, 2, 1, modes=modes)
    with pytest.raises(jaxff.JaxffInputError):
        jaxff.floquet_motion(chief, np.ones(5) * KM, 2, modes=modes)
    with pytest.warns(jaxff.JaxffWarning, match="km"):  # 1 km passed as 1.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            jaxff.floquet_deputy(chief, np.array([0.0, 1.0, 0.0]), modes=modes, throw=False)


def test_converged_is_a_promise(chief, modes, isf):
    # Two Newton steps do not reach the 1e-10 step (the design takes 6): MAX_ITERATIONS, not
    # converged, and throw=True raises rather than returning it.
    short = jaxff.floquet_deputy(chief, isf.offset, modes=modes, max_iter=2, throw=False)
    assert not np.any(np.asarray(short.converged))
    assert np.all(np.asarray(short.status) == int(jaxff.Status.MAX_ITERATIONS))
    with pytest.raises(jaxff.ConvergenceError, match="MAX_ITERATIONS"):
        jaxff.floquet_deputy(chief, isf.offset, modes=modes, max_iter=2)
    # Under jax.jit the same design (offsets traced: the input checks are skipped, the status kept),
    # equal to the eager one to the velocity's rounding (ulp of 1e-2 is 1.7e-18).
    jitted = jax.jit(lambda o: jaxff.floquet_deputy(chief, o, modes=modes).state0)(isf.offset)
    np.testing.assert_allclose(
        np.asarray(jitted), np.asarray(jaxff.floquet_deputy(chief, isf.offset, modes=modes).state0), rtol=0, atol=1e-17
    )
