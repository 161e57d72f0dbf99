"""Quasi-halo invariant tori around the Table 4.1 chief (`jaxff.quasi_halo_torus`, issue 18).

Checked against computations that share nothing with jaxff's: scipy `solve_ivp(DOP853)` of
chief and deputy together in Encke's relative form with this file's own right-hand side
(the point-mass difference by Battin's f(q), not jaxff's algebra), and the chief's monodromy
from scipy's variational equations, whose centre stability index ½(λ + 1/λ) = cos ν gives the
linear rotation ν in closed form.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU
from scipy.integrate import solve_ivp

import jaxff
from jaxff.formation import _torus
from jaxff.formation._torus import _first_harmonic_share

SYS = jaxff.SUN_EARTH_THESIS
KM = 1.0 / SYS.length_km  # 1 km, nondimensional
TABLE_4_1_CHIEF = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]

#: The goal of issue 18 for the invariance of the 1 km and 100 km tori, relative to the size.
INVARIANCE_GOAL = 1e-6


@pytest.fixture(scope="module")
def chief():
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, jnp.array(TABLE_4_1_CHIEF), 1.53, fix="z"))


@pytest.fixture(scope="module")
def tori(chief):
    return {km: jaxff.quasi_halo_torus(chief, km * KM) for km in (1, 10, 100)}


# ----------------------------------------------------------------------------------------
# the independent propagation


def _pm_difference(d, delta):
    """D/|D|³ − d/|d|³, D = d + δ, by Battin's f(q) (1999, §8.3): with q = δ·(2d + δ)/|d|²,
    |D|³/|d|³ = (1 + q)^{3/2} and 1 − (1 + q)^{3/2} = −q(3 + 3q + q²)/(1 + (1 + q)^{3/2})."""
    q = delta @ (2.0 * d + delta) / (d @ d)
    a = (1.0 + q) ** 1.5
    big = d + delta
    return (delta - q * (3.0 + 3.0 * q + q * q) / (1.0 + a) * d) / (big @ big) ** 1.5


def _encke_np(t, y):
    r, v, dr, dv = y[:3], y[3:6], y[6:9], y[9:]
    d1, d2 = r - np.array([-MU, 0.0, 0.0]), r - np.array([1.0 - MU, 0.0, 0.0])
    acc = -(1 - MU) * d1 / np.linalg.norm(d1) ** 3 - MU * d2 / np.linalg.norm(d2) ** 3
    dacc = -(1 - MU) * _pm_difference(d1, dr) - MU * _pm_difference(d2, dr)
    acc = acc + np.array([r[0] + 2.0 * v[1], r[1] - 2.0 * v[0], 0.0])
    dacc = dacc + np.array([dr[0] + 2.0 * dv[1], dr[1] - 2.0 * dv[0], 0.0])
    return np.concatenate([v, acc, dv, dacc])


def _fly(chief_state, rel, duration, size):
    """The deputy's relative state after `duration` (deputy − chief, both flown by scipy).
    DOP853 at rtol 1e-13 with the δ components' atol scaled to the size: the local errors are
    ~1e-13 of δ, grown by at most the unstable factor 1 535 per period over a few hundred
    steps, i.e. ≲ 1e-8 of the size, two orders below the 1e-6 that is checked."""
    atol = np.concatenate([np.full(6, 1e-15), np.full(6, 1e-15 * size)])
    y0 = np.concatenate([np.asarray(chief_state), np.asarray(rel)])
    sol = solve_ivp(_encke_np, (0.0, duration), y0, method="DOP853", rtol=1e-13, atol=atol)
    assert sol.success
    return sol.y[6:, -1]


def _scipy_nu(chief):
    """ν from the centre stability index of scipy's monodromy (variational equations)."""

    def rhs(t, y):
        x, phi = y[:6], y[6:].reshape(6, 6)
        r = x[:3]
        d1, d2 = r - np.array([-MU, 0.0, 0.0]), r - np.array([1.0 - MU, 0.0, 0.0])
        n1, n2 = np.linalg.norm(d1), np.linalg.norm(d2)
        u = -(1 - MU) * (np.eye(3) / n1**3 - 3 * np.outer(d1, d1) / n1**5)
        u -= MU * (np.eye(3) / n2**3 - 3 * np.outer(d2, d2) / n2**5)
        u[0, 0] += 1.0
        u[1, 1] += 1.0
        a = np.zeros((6, 6))
        a[:3, 3:] = np.eye(3)
        a[3:, :3] = u
        a[3, 4], a[4, 3] = 2.0, -2.0
        f = _encke_np(t, np.concatenate([x, np.zeros(6)]))[:6]
        return np.concatenate([f, (a @ phi).ravel()])

    y0 = np.concatenate([np.asarray(chief.state0), np.eye(6).ravel()])
    sol = solve_ivp(rhs, (0.0, float(chief.period)), y0, method="DOP853", rtol=1e-13, atol=1e-14)
    lam = np.linalg.eigvals(sol.y[6:, -1].reshape(6, 6))
    # The centre pair: on the unit circle, farthest from 1 (the other unit pair is the
    # periodic orbit's own, 1 ± ~1e-7 i). cos ν = ½(λ + 1/λ) is real there.
    centre = lam[np.abs(np.abs(lam) - 1) < 1e-6]
    lam_c = centre[np.argmax(np.abs(centre - 1))]
    return math.acos(float(np.real(0.5 * (lam_c + 1 / lam_c))))


# ----------------------------------------------------------------------------------------
# invariance


@pytest.mark.parametrize("km", [1, 100])
def test_invariance_by_an_independent_propagation(tori, km):
    # Every circle point and four Fourier-interpolated ones (two midpoints, two arbitrary
    # angles), flown one period by scipy, land on the interpolated circle at θ + ρ to
    # INVARIANCE_GOAL of the size (measured: ~4e-9, scipy's own integration error).
    torus = tori[km]
    s, rho, period = float(torus.size), float(torus.rotation), float(torus.period)
    assert bool(torus.converged) and float(torus.invariance_error) <= INVARIANCE_GOAL
    assert abs(s / (km * KM) - 1) < 1e-10  # the size condition (Newton's tol 1e-10)
    n = torus.theta.shape[0]
    thetas = np.concatenate([np.asarray(torus.theta), np.pi / n * np.array([1.0, 7.0]), [0.123, 2.5]])
    starts = np.asarray(jaxff.torus_states(torus, thetas, relative=True))
    targets = np.asarray(jaxff.torus_states(torus, thetas + rho, relative=True))
    # the interpolant passes through the nodes (to rounding: the kernel's sums of cosines vanish to ~1e-16)
    assert np.allclose(starts[:n], torus.relative, rtol=0, atol=1e-14 * s)
    err = max(np.linalg.norm(_fly(torus.chief_state, u, period, s) - t) / s for u, t in zip(starts, targets))
    assert err <= INVARIANCE_GOAL, err


def test_rotation_convention_forward(tori):
    # φ_T(u(θ)) = u(θ + ρ), not u(θ − ρ): the sign of the rotation. θ + ρ matches to the
    # invariance goal; θ − ρ is 2|sin ρ|·|u'| ≈ 0.47 of the size away.
    torus = tori[1]
    s, rho = float(torus.size), float(torus.rotation)
    assert rho > 0
    u = np.asarray(jaxff.torus_states(torus, 0.4, relative=True))
    end = _fly(torus.chief_state, u, float(torus.period), s)
    forward = np.linalg.norm(end - np.asarray(jaxff.torus_states(torus, 0.4 + rho, relative=True))) / s
    backward = np.linalg.norm(end - np.asarray(jaxff.torus_states(torus, 0.4 - rho, relative=True))) / s
    assert forward <= INVARIANCE_GOAL and backward > 0.1, (forward, backward)
    # and the synodic states are the chief's plus the relative ones
    assert np.allclose(jaxff.torus_states(torus, 0.4), np.asarray(torus.chief_state) + u, rtol=0, atol=1e-15)


def test_the_torus_is_hyperbolic(chief, tori):
    # Deputies on the torus stay on it only as well as they are placed: the off-torus part of a
    # point grows by the chief's unstable factor λ_u per period (the torus inherits the halo's
    # hyperbolicity). Measured for the point θ = 2.5 of the 1 km torus, flown by scipy: 3.8e-9
    # of the size off u(θ + ρ) after one period, 5.8e-6 off u(θ + 2ρ) after two, 8.9e-3 off
    # u(θ + 3ρ) after three: a ratio of 1 534.9 against λ_u = 1 535.1 (±20 % leaves room for
    # the stable and centre parts of the placement error, ≲ 1e-3 of it after two periods).
    torus = tori[1]
    s, rho, period = float(torus.size), float(torus.rotation), float(torus.period)
    u = np.asarray(jaxff.torus_states(torus, 2.5, relative=True))
    off = [
        np.linalg.norm(
            _fly(torus.chief_state, u, k * period, s)
            - np.asarray(jaxff.torus_states(torus, 2.5 + k * rho, relative=True))
        )
        / s
        for k in (2, 3)
    ]
    lam_u = float(jaxff.floquet_modes(chief).unstable_growth)
    assert 0.8 < off[1] / off[0] / lam_u < 1.2, (off, lam_u)


# ----------------------------------------------------------------------------------------
# the linear limit


def test_rotation_tends_to_the_linear_centre_angle(chief, tori):
    # ν from the centre stability index of an independent (scipy) monodromy. The rotation at
    # 1 km equals ν to O(size): measured |ρ − ν| = 8.8e-11 rad = 0.013 of the size, most of it
    # ν's own integration uncertainty (~1e-10: jaxff's monodromy at rtol 1e-13 and 1e-14 differ
    # by 6.4e-11 in ν).
    nu = _scipy_nu(chief)
    rho = {km: float(t.rotation) for km, t in tori.items()}
    assert abs(rho[1] - nu) <= float(tori[1].size)
    # The shift grows as size² (the amplitude–frequency dependence of the centre manifold's
    # normal form, ρ = ν + c s² + O(s⁴)): (ρ₁₀₀ − ρ₁₀)/(ρ₁₀ − ρ₁) = (100² − 10²)/(10² − 1) = 100
    # (measured 100.06; differences of one integrator's rotations, so its bias cancels and the
    # noise is ~1e-12 rad of ρ₁₀ − ρ₁ = 7.6e-10: ±5 % is ample, a linear law would give 10).
    ratio = (rho[100] - rho[10]) / (rho[10] - rho[1])
    assert 95 < ratio < 105, ratio
    # jaxff's own Floquet ν agrees with scipy's to that uncertainty (measured 7.6e-11)
    assert abs(float(jaxff.floquet_modes(chief).rotation) - nu) < 3e-10


def test_torus_reduces_to_the_linear_eigen_ellipse(chief, tori):
    # u(θ)/size against the best-fitting centre eigen-ellipse Re(e^{iθ} β v) (β complex: the
    # ellipse's scale and phase): the relative difference is the nonlinear part, O(size), so
    # 1 km → 10 km multiplies it by 10 (measured: 7.6e-6 → 7.6e-5, ratio 10.000; accepted 8–12:
    # the O(size²) part is ~1e-5 of it and the noise ~1e-10).
    modes = jaxff.floquet_modes(chief)
    v = np.asarray(modes.basis[:, 4]) + 1j * np.asarray(modes.basis[:, 5])

    def deviation(torus):
        u = np.asarray(torus.relative) / float(torus.size)
        e = np.exp(1j * np.asarray(torus.theta))[:, None] * v
        a = np.stack([e.real.ravel(), -e.imag.ravel()], axis=1)  # Re(e^{iθ}βv) = Re β·Re(e v) − Im β·Im(e v)
        fit = (a @ np.linalg.lstsq(a, u.ravel(), rcond=None)[0]).reshape(u.shape)
        return np.max(np.linalg.norm(u - fit, axis=1)) / np.max(np.linalg.norm(fit, axis=1))

    d1, d10 = deviation(tori[1]), deviation(tori[10])
    assert d1 < 1e-4  # the 1 km torus is the eigen-ellipse to 1e-4 (measured 7.6e-6)
    assert 8 < d10 / d1 < 12, (d1, d10)


def test_jacobian_rank_at_the_answer(chief, tori):
    # The invariance and continuity rows (6·N·arcs) of the 6·N·arcs + 1 unknowns are twice rank
    # deficient (the energy integral and the centre pair: kernel = θ-shift, flow shift, size);
    # the phase and size rows make the whole system full column rank. Measured: the two smallest
    # singular values of the invariance rows at 2e-14 and 3e-16 of the largest, the next 1.9e-4;
    # the whole Jacobian's smallest 1.9e-4 (condition 5.2e3). Thresholds 1e-10 and 1e-6 sit
    # four decades from both.
    torus, n, arcs = tori[1], 11, 2
    s = float(torus.size)
    chief_states, times = _torus._chief_arcs(chief, chief.integrator, arcs)
    seed = jnp.asarray(torus.relative) / s
    p = _torus._Problem(chief_states[:-1], times, jnp.asarray(MU), jnp.asarray(s), seed, chief.integrator)
    mid = jax.jit(jax.vmap(lambda w: _torus._encke_flow(chief.integrator, p.mu, chief_states[0], w, 0.0, times[1])))
    z = jnp.concatenate([jnp.stack([seed, mid(seed * s) / s]).ravel(), jnp.atleast_1d(torus.rotation)])
    f, (jac, _) = eqx.filter_jit(lambda z, p: _torus._residual(z, p, n, arcs))(z, p)
    assert float(jnp.max(jnp.abs(f))) < 1e-9  # at the answer (its patches re-flown: ~1e-10)
    m = 6 * n * arcs
    sv_rows = np.linalg.svd(np.asarray(jac[:m]), compute_uv=False)
    sv = np.linalg.svd(np.asarray(jac), compute_uv=False)
    assert np.sum(sv_rows / sv_rows[0] < 1e-10) == 2 and sv_rows[-3] / sv_rows[0] > 1e-6
    assert sv[-1] / sv[0] > 1e-6 and jac.shape == (m + 3, m + 1)


# ----------------------------------------------------------------------------------------
# the result


def test_result_fields_and_save_load(tori, tmp_path):
    torus = tori[1]
    n = torus.theta.shape[0]
    assert torus.circle.shape == (n, 6) and torus.relative.shape == (n, 6) and n % 2 == 1
    assert np.allclose(torus.theta, 2 * np.pi * np.arange(n) / n, rtol=0, atol=0)
    assert np.array_equal(torus.circle, torus.chief_state + torus.relative)
    assert int(torus.status) == int(jaxff.Status.CONVERGED) and int(torus.iterations) >= 1
    assert float(torus.residual) <= 1e-10 and float(torus.condition) < 1e12
    assert float(torus.chief_closure) < 1e-12  # the corrected chief returns to 1e-13
    # the size is the largest distance of the interpolated circle: no denser sample exceeds it
    dense = np.asarray(jaxff.torus_states(torus, np.linspace(0, 2 * np.pi, 4001), relative=True))
    assert np.max(np.linalg.norm(dense[:, :3], axis=1)) <= float(torus.size) * (1 + 1e-12)
    assert np.max(np.linalg.norm(dense[:, :3], axis=1)) >= float(torus.size) * (1 - 1e-6)
    path = tmp_path / "torus.npz"
    jaxff.save(torus, path)
    back = jaxff.load(path)
    assert type(back) is jaxff.QuasiHaloTorus
    for f in ("circle", "relative", "rotation", "invariance_error", "status"):
        assert np.array_equal(getattr(back, f), getattr(torus, f))


def test_too_few_points_are_not_converged(chief):
    # The invariance check is what tells N is too small: N = 5 (harmonics up to 2) cannot
    # hold the 1 000 km torus's third harmonics (measured invariance error 4e-5 > 1e-6: the
    # unstable mode amplifies the interpolation error of the midpoints ×1 535), though Newton's
    # own residual at the nodes converges; NOT_CLOSED, and ConvergenceError with throw=True.
    torus = jaxff.quasi_halo_torus(chief, 1000 * KM, n_points=5, throw=False)
    assert float(torus.residual) <= 1e-10
    assert float(torus.invariance_error) > INVARIANCE_GOAL and not bool(torus.converged)
    assert int(torus.status) == int(jaxff.Status.NOT_CLOSED)
    with pytest.raises(jaxff.ConvergenceError, match="invariance error"):
        jaxff.quasi_halo_torus(chief, 1000 * KM, n_points=5)


def test_family_continues_and_stacks(chief, tori, tmp_path):
    fam = jaxff.torus_family(chief, np.array([1.0, 10.0, 100.0]) * KM)
    assert fam.circle.shape == (3, 11, 6) and fam.rotation.shape == (3,)
    assert np.all(fam.converged) and np.all(fam.invariance_error <= INVARIANCE_GOAL)
    # the first member is the linear-seed solve itself; the others, from the continuation's
    # seeds, are the same tori (ρ and size are independent of the θ-phase the seed fixes): to
    # the Newton tolerance (1e-10 of the size) and the integration (~1e-11 rad)
    assert np.array_equal(fam.relative[0], tori[1].relative)
    for i, km in enumerate((1, 10, 100)):
        assert abs(float(fam.rotation[i]) - float(tori[km].rotation)) < 1e-10
        assert abs(float(fam.size[i]) / float(tori[km].size) - 1) < 1e-10
    member = jax.tree_util.tree_map(lambda x: x[1], fam)
    assert jaxff.torus_states(member, 0.0).shape == (6,)
    assert _first_harmonic_share(fam.relative[2]) > 0.99
    jaxff.save(fam, tmp_path / "family.npz")  # a stacked family saves and loads as one result
    assert np.array_equal(jaxff.load(tmp_path / "family.npz").circle, fam.circle)


# ----------------------------------------------------------------------------------------
# bad input


def test_bad_input(chief):
    err = jaxff.JaxffInputError
    for bad in (0.0, -KM, float("nan"), float("inf")):
        with pytest.raises(err, match="size"):
            jaxff.quasi_halo_torus(chief, bad)
    for n in (10, 3, 1, True):
        with pytest.raises(err, match="n_points"):
            jaxff.quasi_halo_torus(chief, KM, n_points=n)
    with pytest.raises(err, match="arcs"):
        jaxff.quasi_halo_torus(chief, KM, arcs=0)
    with pytest.raises(err, match="not periodic"):  # a 1e-7 (15 km) miss grows ×1 535 in one period
        off = jaxff.Chief(chief.state0 + jnp.array([1e-7, 0, 0, 0, 0, 0]), chief.period, args=chief.args)
        jaxff.quasi_halo_torus(off, KM)
    with pytest.raises(err, match="CR3BP chief"):
        jaxff.quasi_halo_torus(jaxff.Chief(chief.state0, chief.period, args=chief.args, relative=True), KM)
    with pytest.raises(err, match="sizes"):
        jaxff.torus_family(chief, np.array([]))
    # a size of 2e-3 (300 000 km) is legal but warned (km given?); here the even N is refused after it
    with pytest.warns(jaxff.JaxffWarning, match="km"), pytest.raises(err, match="n_points"):
        jaxff.quasi_halo_torus(chief, 2e-3, n_points=4)


@pytest.mark.slow
def test_family_continues_to_large_tori(chief):
    # torus_family's secant continuation in 20 % steps from 10 000 to 61 900 km with 21 points
    # (11 reach the 1e-6 invariance only to ~50 000 km; measured: 3–4 Newton steps each, ρ rising
    # from 0.23959 to 0.25438); the largest member checked by scipy at three angles, as above.
    sizes = 1e4 * 1.2 ** np.arange(11) * KM
    fam = jaxff.torus_family(chief, sizes, n_points=21)
    assert np.all(fam.converged) and np.all(fam.invariance_error <= INVARIANCE_GOAL)
    assert np.all(np.diff(np.asarray(fam.rotation)) > 0)
    last = jax.tree_util.tree_map(lambda x: x[-1], fam)
    s, rho = float(last.size), float(last.rotation)
    for th in (0.0, 1.0, 4.0):
        u = np.asarray(jaxff.torus_states(last, th, relative=True))
        target = np.asarray(jaxff.torus_states(last, th + rho, relative=True))
        assert np.linalg.norm(_fly(last.chief_state, u, float(last.period), s) - target) / s <= INVARIANCE_GOAL
