"""Initial conditions of a LEO deputy: CW, PCO, GROM, energy matching and OPTICs (thesis ch 7).

Relative states are LVLH (x radial, y along-track, z cross-track), km and km/s.

The rank problem of the LEO OPTICs. In Keplerian motion, after exactly one period the
Clohessy–Wiltshire solution returns x and z to their initial values whatever the initial
velocity, and y(T) − y₀ = −(6n x₀ + 3ẏ₀)T (eq. 7-11): Φ_rv(T) has rank one
(∂y/∂ẏ₀ = −3T, everything else 0). Nonlinearity and J2 lift the two zero singular values
only slightly (σ₂/σ₁ ≈ 1e-4 to 1e-3), so the plain Newton step of eq. 7-24 would spend
large velocity changes on a tiny return error. `optics` therefore takes minimum-norm
(Gauss–)Newton steps with a truncated-SVD pseudo-inverse (eq. 3-24 with Q = I), through
jaxff's one root finder (`jaxff._root.Newton` with `lineax.SVD(rcond)`): directions whose
singular value is at most `rcond`·σ₁ are left at the first guess, the well-determined ones
are solved. The residual the solver sees is the return error projected on the kept
left-singular vectors (`_controllable`), so its merit is the controllable return error
and the step is the truncated-SVD step of the full system. The solution returned is the
velocity nearest the guess (in the 2-norm) that cancels the controllable part of the
return error; the singular values and the residual left in the uncontrollable directions
are reported.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._aot import aot
from .._errors import JaxffInputError, check_state, check_x64, is_concrete
from .._propagate import Integrator
from .._root import Newton, newton_solve
from .._solution import SolverResult
from .._status import ILL_CONDITIONED_ABOVE, Status, combine_status, raise_if_failed
from ._dynamics import (
    LEO_INTEGRATOR,
    _earth_args,
    _to_lvlh_many,
    eci_rhs,
    initial_joint_state,
    mean_elements,
    relative_eci_rhs,
    thesis_relative_rhs,
)
from ._elements import ChiefOrbit, elements_to_state, kepler_eccentric_anomaly, perifocal_to_eci

__all__ = [
    "cw_stm",
    "cw_propagate",
    "cw_velocity_guess",
    "pco_elements",
    "pco_initial_conditions",
    "grom_elements",
    "grom_initial_conditions",
    "relative_state_from_elements",
    "energy_matching",
    "LEODesign",
    "optics",
]


# ---------------------------------------------------------------------------------------
# Clohessy–Wiltshire


def cw_stm(n: ArrayLike, t: ArrayLike) -> Float[Array, "6 6"]:
    """Clohessy–Wiltshire state transition matrix e^{A t} (eq. 7-8 to 7-11; Curtis eq. 7.53).

    `n` mean motion (rad/s), `t` time (s). State (x, y, z, ẋ, ẏ, ż) in LVLH.
    """
    check_x64()
    n, t = jnp.asarray(n, dtype=float), jnp.asarray(t, dtype=float)
    s, c = jnp.sin(n * t), jnp.cos(n * t)
    return jnp.array(
        [
            [4 - 3 * c, 0, 0, s / n, 2 * (1 - c) / n, 0],
            [6 * (s - n * t), 1, 0, 2 * (c - 1) / n, (4 * s - 3 * n * t) / n, 0],
            [0, 0, c, 0, 0, s / n],
            [3 * n * s, 0, 0, c, 2 * s, 0],
            [6 * n * (c - 1), 0, 0, -2 * s, 4 * c - 3, 0],
            [0, 0, -n * s, 0, 0, c],
        ]
    )


def cw_propagate(n: ArrayLike, rel_state0: Float[Array, "6"], ts: Float[Array, " m"]) -> Float[Array, "m 6"]:
    """CW closed-form relative states at times `ts` (s) from `rel_state0` at t = 0."""
    rel_state0 = jnp.asarray(rel_state0, dtype=float)
    return jax.vmap(lambda t: cw_stm(n, t) @ rel_state0)(jnp.asarray(ts, dtype=float))


def cw_velocity_guess(chief: ChiefOrbit, position: Float[Array, "3"], plane: str = "yz") -> Float[Array, "3"]:
    """The CW velocity that makes a bounded relative orbit from `position` (km/s).

    Always the no-drift condition ẏ₀ = −2n x₀ (eq. 7-11). `plane="yz"`: ẋ₀ = ż₀ = 0
    (with z₀ = ±2x₀ the yz projection is a circle, 7.1); `plane="xz"`: ẋ₀ = n z₀,
    ż₀ = 0 (with x₀ = 0 the xz projection is a circle).
    """
    p = jnp.asarray(position, dtype=float)
    n = chief.n
    if plane == "yz":
        return jnp.stack([0.0 * n, -2 * n * p[0], 0.0 * n])
    if plane == "xz":
        return jnp.stack([n * p[2], -2 * n * p[0], 0.0 * n])
    raise JaxffInputError(f"plane must be 'yz' or 'xz'; got {plane!r}")


# ---------------------------------------------------------------------------------------
# Relative state from elements (eq. 6-10)


def relative_state_from_elements(
    chief: ChiefOrbit, deputy_elements: Float[Array, "6"], t: ArrayLike = 0.0, *, j2: bool = True
) -> Float[Array, "6"]:
    """LVLH relative state at time t of a deputy given by mean elements (eq. 6-10).

    Both satellites on the analytic propagator of App D (J2 secular rates when `j2`):
    ρ = C(θ_c)ᵀ (r_d − r_c) with the chief's orbital frame built from its elements,
    C = R_z(Ω) R_x(i) R_z(ω + ν) (eq. 6-10), and ρ̇ the exact time derivative of that
    (the thesis differences positions one sample apart, App B eq. A-3). With J2 the
    element frame precesses with Ω̇; it differs from the r × v frame of `eci_to_lvlh`
    by ~Ω̇ r/v ≈ 5e-4 rad.
    """

    def rel_pos(s):
        el_c = mean_elements(chief, s, j2=j2)
        el_d = mean_elements(chief, s, j2=j2, elements=deputy_elements)
        a, e, i, raan, w, m = el_c
        E = kepler_eccentric_anomaly(m, e)
        nu = 2 * jnp.arctan2(jnp.sqrt(1 + e) * jnp.sin(E / 2), jnp.sqrt(1 - e) * jnp.cos(E / 2))
        frame = perifocal_to_eci(i, raan, w + nu)
        r_c = elements_to_state(el_c, chief.mu)[:3]
        r_d = elements_to_state(el_d, chief.mu)[:3]
        return frame.T @ (r_d - r_c)

    t = jnp.asarray(t, dtype=float)
    rho, drho = jax.jvp(rel_pos, (t,), (jnp.ones_like(t),))
    return jnp.concatenate([rho, drho])


def _check_rho(rho, name="rho"):
    if is_concrete(rho):
        r = np.asarray(rho)
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise JaxffInputError(f"{name} must be finite and > 0 (km); got {rho!r}")


def pco_elements(chief: ChiefOrbit, rho: ArrayLike, phase: ArrayLike, *, delta_a: ArrayLike = 0.0) -> Float[Array, "6"]:
    """Deputy mean elements of the projected circular orbit (PCO) of radius ρ (km) and
    phase α (rad), thesis eq. 7-16 to 7-21 (Alfriend et al. 2010 §5.7) for a
    near-circular chief:

        δi = (ρ/a) cos α,  δΩ = −ρ sin α / (a sin i),
        (e cos ω, e sin ω)_d = (e cos ω, e sin ω)_c + (ρ/2a)(sin α, cos α),
        λ_d = λ_c − δΩ cos i  (λ = ω + M),  a_d = a_c + δa.

    Linearised, the relative orbit is x = −(ρ/2) sin(u+α), y = −ρ cos(u+α),
    z = ρ sin(u+α) (u the chief's argument of latitude): the sense of Tables 8.2 to 8.4.
    `delta_a` (km, default 0 as in 7.1) adds a semi-major-axis offset, e.g. a J2 drift
    compensation; the thesis's Tables 8.3 and 8.4 need δa = −(16/3) J2 (R/a) sin 2i ρ cos α
    (erratum E17, an empirical fit).
    """
    _check_rho(rho)
    rho, al = jnp.asarray(rho, dtype=float), jnp.asarray(phase, dtype=float)
    a, e, i, raan, w, m = chief.elements
    di = rho / a * jnp.cos(al)
    draan = -rho * jnp.sin(al) / (a * jnp.sin(i))
    q1 = e * jnp.cos(w) + rho / (2 * a) * jnp.sin(al)
    q2 = e * jnp.sin(w) + rho / (2 * a) * jnp.cos(al)
    e_d = jnp.hypot(q1, q2)
    w_d = jnp.arctan2(q2, q1)
    lam_d = w + m - draan * jnp.cos(i)
    return jnp.stack([a + jnp.asarray(delta_a, dtype=float), e_d, i + di, raan + draan, w_d, lam_d - w_d])


def pco_initial_conditions(
    chief: ChiefOrbit, rho: ArrayLike, phase: ArrayLike, *, j2: bool = True, delta_a: ArrayLike = 0.0
) -> Float[Array, "6"]:
    """PCO relative LVLH state (km, km/s) at t = 0 for radius ρ (km), phase α (rad).

    The deputy elements of `pco_elements`, both orbits on the mean-element propagator
    (J2 rates when `j2`), relative state by eq. 6-10 (`relative_state_from_elements`).
    Table 8.2 (α = 90°): (−500.07, −0.02, 999.96) m, ẏ₀ = 1.0567 m/s.
    """
    check_x64()
    return relative_state_from_elements(chief, pco_elements(chief, rho, phase, delta_a=delta_a), 0.0, j2=j2)


def grom_elements(
    chief: ChiefOrbit, along_track: ArrayLike, cross_track: ArrayLike, psi: ArrayLike
) -> Float[Array, "6"]:
    """Deputy mean elements of GROM (S. S. Lee 2010; thesis eq. 7-28 to 7-30):

        δi = A_z cos(ω+ψ)/a,  δΩ = A_z sin(ω+ψ)/(a sin i),
        δω = −A_y/a − A_z sin(ω+ψ)/(a tan i),   δa = δe = δM = 0.

    A_y along-track and A_z cross-track sizes (km), ψ the relative phase (rad). The
    thesis prints −A_y/(a e) in δω (erratum E15: infinite for the circular orbits GROM
    assumes); −A_y/a gives the along-track offset −A_y.
    """
    a, e, i, raan, w, m = chief.elements
    ay, az, psi = (jnp.asarray(v, dtype=float) for v in (along_track, cross_track, psi))
    di = az * jnp.cos(w + psi) / a
    draan = az * jnp.sin(w + psi) / (a * jnp.sin(i))
    dw = -ay / a - az * jnp.sin(w + psi) / (a * jnp.tan(i))
    return jnp.stack([a, e, i + di, raan + draan, w + dw, m])


def grom_initial_conditions(
    chief: ChiefOrbit, along_track: ArrayLike, cross_track: ArrayLike, psi: ArrayLike, *, j2: bool = True
) -> Float[Array, "6"]:
    """GROM relative LVLH state (km, km/s) at t = 0 (`grom_elements`, eq. 6-10)."""
    check_x64()
    return relative_state_from_elements(chief, grom_elements(chief, along_track, cross_track, psi), 0.0, j2=j2)


# ---------------------------------------------------------------------------------------
# Energy matching (eq. 7-1 to 7-3, App C)

_COMPONENTS = ("x", "y", "z", "vx", "vy", "vz")


def _chief_polar0(chief):
    # r_c, ṙ_c and θ̇ of the Keplerian chief at t = 0 (eq. 7-2 needs them).
    s = chief.state()
    r = jnp.linalg.norm(s[:3])
    r_dot = jnp.dot(s[:3], s[3:]) / r
    theta_dot = jnp.linalg.norm(jnp.cross(s[:3], s[3:])) / r**2
    return r, r_dot, theta_dot


def _energy_gap(chief, state):
    # ε_deputy − ε_chief of eq. 7-1/7-2 (km²/s²), deputy inertial velocity in LVLH axes.
    r, r_dot, w = _chief_polar0(chief)
    x, y, z, vx, vy, vz = state
    v2 = (vx - w * y + r_dot) ** 2 + (vy + w * (x + r)) ** 2 + vz**2
    return 0.5 * v2 - chief.mu / jnp.sqrt((r + x) ** 2 + y**2 + z**2) + chief.mu / (2 * chief.a)


def _sextic(chief, state, which):
    # App C cases a and b: squaring (S)²(X² + D) = 4μ² gives a degree-6 polynomial.
    r, r_dot, w = _chief_polar0(chief)
    x, y, z, vx, vy, vz = state
    mu, e_term = chief.mu, chief.mu / chief.a
    if which == "x":  # X = x + r
        f = (vx - w * y + r_dot) ** 2 + vz**2 + e_term
        quad = jnp.stack([w**2, 2 * vy * w, vy**2 + f])  # S(X) = (vy + wX)² + f
        d = y**2 + z**2
    else:  # y
        f = (vy + w * (x + r)) ** 2 + vz**2 + e_term
        c = vx + r_dot
        quad = jnp.stack([w**2, -2 * c * w, c**2 + f])  # S(y) = (c − wy)² + f
        d = (x + r) ** 2 + z**2
    s2 = jnp.convolve(quad, quad)
    poly = jnp.convolve(s2, jnp.stack([1.0, 0.0, d]))
    return poly.at[-1].add(-4 * mu**2)


def energy_matching(
    chief: ChiefOrbit, state: Float[Array, "6"], solve_for: str, *, root: str = "physical"
) -> Float[Array, "6"]:
    """Solve ε_deputy = ε_chief (eq. 7-1) for one component of an LVLH relative state.

    **Arguments:**

    - `chief`: the `ChiefOrbit` (its state at t = 0 gives r_c, ṙ_c, θ̇ of eq. 7-2).
    - `state`: `(6,)` relative state (km, km/s); the entry named by `solve_for` is the
      first guess (its sign picks the root where there are two of opposite sign).
    - `solve_for`: one of "x", "y", "z", "vx", "vy", "vz" (App C cases a–f).
    - `root`: "physical" (default) — the real root nearest the first guess that
      satisfies the unsquared equation; cases a and b are the sextics of App C
      (eq. A-26 and A-31, solved by companion-matrix eigenvalues, spurious roots of the
      squaring rejected, then two Newton polishes on the energy itself).

    **Returns:** the state with the solved component. The energy gap left is ~1e-16 of
    μ/a. NaN only where no real root exists (e.g. a velocity too small to reach the
    chief's energy), which a caller can test with `jnp.isnan`.
    """
    check_x64()
    check_state(state, 6, "state")
    if solve_for not in _COMPONENTS:
        raise JaxffInputError(f"solve_for must be one of {_COMPONENTS}; got {solve_for!r}")
    if root != "physical":
        raise JaxffInputError("root must be 'physical'")
    state = jnp.asarray(state, dtype=float)
    k = _COMPONENTS.index(solve_for)
    r, r_dot, w = _chief_polar0(chief)
    x, y, z, vx, vy, vz = state
    guess = state[k]
    mu = chief.mu
    c_term = 2 * mu / jnp.sqrt((r + x) ** 2 + y**2 + z**2)
    e_term = mu / chief.a
    if solve_for in ("vx", "vy", "vz"):
        # Cases d–f: (v + D)² = C − E − (other squares) (eq. ).
        if solve_for == "vx":
            shift, others = r_dot - w * y, (vy + w * (x + r)) ** 2 + vz**2
        elif solve_for == "vy":
            shift, others = w * (x + r), (vx - w * y + r_dot) ** 2 + vz**2
        else:
            shift, others = 0.0 * r, (vx - w * y + r_dot) ** 2 + (vy + w * (x + r)) ** 2
        disc = c_term - e_term - others
        sq = jnp.where(disc >= 0, jnp.sqrt(jnp.where(disc >= 0, disc, 0.0)), jnp.nan)
        roots = jnp.stack([-shift + sq, -shift - sq])
        value = roots[jnp.argmin(jnp.abs(roots - guess))]
    elif solve_for == "z":
        # Case c: z = ±√(4μ²/F² − D) (eq. A-33), F the kinetic terms plus μ/a.
        f = (vx - w * y + r_dot) ** 2 + (vy + w * (x + r)) ** 2 + vz**2 + e_term
        disc = 4 * mu**2 / f**2 - (r + x) ** 2 - y**2
        mag = jnp.where(disc >= 0, jnp.sqrt(jnp.where(disc >= 0, disc, 0.0)), jnp.nan)
        value = jnp.where(guess < 0, -mag, mag)
    else:
        poly = _sextic(chief, state, solve_for)
        cand = jnp.roots(poly / poly[0], strip_zeros=False)
        cand_val = jnp.real(cand) - (r if solve_for == "x" else 0.0)
        gaps = jax.vmap(lambda v: _energy_gap(chief, state.at[k].set(v)))(cand_val)
        real = jnp.abs(jnp.imag(cand)) <= 1e-6 * jnp.abs(cand)
        ok = real & (jnp.abs(gaps) <= 1e-6 * e_term)  # the unsquared equation holds
        dist = jnp.where(ok, jnp.abs(cand_val - guess), jnp.inf)
        value = jnp.where(jnp.any(ok), cand_val[jnp.argmin(dist)], jnp.nan)

        def polish(v, _):
            g, dg = jax.jvp(lambda u: _energy_gap(chief, state.at[k].set(u)), (v,), (jnp.ones_like(v),))
            return v - g / dg, None

        value, _ = jax.lax.scan(polish, value, None, length=2)
    return state.at[k].set(value)


# ---------------------------------------------------------------------------------------
# OPTICs for LEO (7.3)


class LEODesign(SolverResult):
    """Result of the LEO `optics` (a `SolverResult`).

    **Fields** (one entry per deputy; arrays carry the batch shape of `position`):

    - `state0`: `(6,)` LVLH relative state (km, km/s): the given position and the
      solved velocity.
    - `converged`: `status == Status.CONVERGED`: the controllable return error is
      ≤ `tol`, everything finite, and the solved part of Φ_rv well-conditioned.
    - `iterations`: minimum-norm (Gauss–)Newton steps taken.
    - `residual`: |ρ(T) − ρ(0)| after one chief period (km, 2-norm of all three
      components): the whole return miss, most of it in the directions the velocity
      does not control (so it is not what `tol` bounds).
    - `status`: the `jaxff.Status` code set by the solver. The rank deficiency the
      minimum-norm step handles is not an error.
    - `condition`: σ₁/σ_rank, the condition number of the solved part of Φ_rv (the
      accuracy of the step); the full σ₁/σ₃ is `singular_values[..., 0] /
      singular_values[..., 2]` (∞ in CW). Above 1e12 (possible with `rcond=0`) the
      status is ILL_CONDITIONED.
    - `controllable_residual`: the return error in the directions the velocity controls
      (km): max |uᵢᵀ(ρ(T) − ρ(0))| over the kept left-singular vectors uᵢ of Φ_rv — what
      the solve drives below `tol` (for rank 1 the 2-norm of that part).
    - `singular_values`: `(3,)` of Φ_rv(T) = ∂ρ(T)/∂ρ̇(0) at the solution (s).
    - `rank`: how many directions were solved (singular values > rcond·σ₁).
    """

    state0: Float[Array, "*batch 6"]
    converged: Bool[Array, "*batch"]
    iterations: Int[Array, "*batch"]
    residual: Float[Array, "*batch"]
    status: Int[Array, "*batch"]
    condition: Float[Array, "*batch"]
    controllable_residual: Float[Array, "*batch"]
    singular_values: Float[Array, "*batch 3"]
    rank: Int[Array, "*batch"]


def _return_map(chief, position, model, j2, integrator):
    # v ↦ ρ(T) − ρ(0): the position return error after one Keplerian chief period (km).
    t1 = chief.period

    def solve(field, y0, args):  # adaptive Dopri8, or `integrator.steps` fixed Dopri8 steps over [0, T]
        return integrator.flow(field, y0, 0.0, t1, args)

    if model == "thesis":

        def f(v):
            return solve(thesis_relative_rhs, jnp.concatenate([position, v]), (chief, j2))[:3] - position

        return f
    args = _earth_args(chief, j2)
    if integrator.steps is not None:
        # Fixed steps: chief and deputy on the same step grid, the chief once (it does not
        # depend on v), the deputy alone with the Jacobian's tangents: half the work and
        # half the compiled graph of the joint 12-state solve. Differencing the two absolute
        # states costs ~1e-16 × 7 000 km ≈ 1e-12 km, far below tol.
        c0 = chief.state()
        c1 = solve(eci_rhs, c0, args)

        def f(v):
            y0, _ = initial_joint_state(chief, jnp.concatenate([position, v]), j2)
            d1 = solve(eci_rhs, y0[:6] + y0[6:], args)
            return _to_lvlh_many(c1[None], (d1 - c1)[None], args)[0, :3] - position

        return f

    def f(v):
        y0, _ = initial_joint_state(chief, jnp.concatenate([position, v]), j2)
        y = solve(relative_eci_rhs, y0, args)
        return _to_lvlh_many(y[None, :6], y[None, 6:], args)[0, :3] - position

    return f


def _controllable(return_map, rcond):
    """The residual `newton_solve` drives to zero, with its Jacobian supplied (`jacobian="aux"`).

    One forward-mode pass gives f = ρ(T) − ρ(0) and Φ_rv = ∂f/∂v; with Φ_rv = U S Vᵀ and
    K the kept directions (σᵢ > rcond·σ₁), the solve sees c = diag(K) Uᵀ f (the return error
    along the kept left-singular vectors, zero in the others) and its Jacobian
    diag(K) Uᵀ Φ_rv = diag(K) S Vᵀ. Its pseudo-inverse step −V S⁺ diag(K) Uᵀ f is the
    truncated-SVD minimum-norm step of the full system, so the iteration is unchanged by
    the projection, and the merit max|c| is the controllable return error (km).
    aux: (f, σ, rank).
    """

    def fn(v, _):
        def twice(u):
            r = return_map(u)
            return r, r

        jac, f = jax.jacfwd(twice, has_aux=True)(v)
        u, s, vt = jnp.linalg.svd(jac)
        keep = s > rcond * s[0]  # lineax's SVD(rcond) truncation, so the step sees the same rank
        # A failed integration (f = inf, J = 0) must not look solved after the projection.
        finite = jnp.all(jnp.isfinite(f)) & jnp.all(jnp.isfinite(jac))
        c = jnp.where(finite, jnp.where(keep, u.T @ f, 0.0), jnp.inf)
        jc = jnp.where(keep[:, None], s[:, None] * vt, 0.0)
        return c, (jc, (f, s, jnp.sum(keep)))

    return fn


def _optics_solve(chief, position, v0, tol, max_iter, rcond, *, model, j2, integrator):
    fn = _controllable(_return_map(chief, position, model, j2, integrator), rcond)
    solver = Newton(tol=tol, max_iter=max_iter, backtrack=0, linear_solver=lx.SVD(rcond=rcond), jacobian="aux")
    sol = newton_solve(fn, v0, solver=solver, condition=False)
    f, s, rank = sol.aux
    # The condition of the solved directions, σ₁/σ_rank: the rank deficiency itself is
    # handled (those directions are left at the guess), not an error.
    solved = s[jnp.clip(rank - 1, 0, 2)]
    cond = jnp.where(solved > 0, s[0] / solved, jnp.inf)
    status = combine_status(sol.status, ~(cond <= ILL_CONDITIONED_ABOVE), Status.ILL_CONDITIONED)
    res = jnp.where(jnp.all(jnp.isfinite(f)), jnp.linalg.norm(f), jnp.inf)
    return sol.value, sol.iterations, res, sol.residual, s, rank, status, cond


@aot
@eqx.filter_jit
def _optics_batch(chief, position, velocity_guess, tol, max_iter, rcond, *, model, j2, integrator):
    # One compiled call from the inputs to the result: the guesses, the vmapped solves and the
    # assembly (eager reshapes and comparisons outside would each compile a small program on
    # the first call).
    batch = position.shape[:-1]
    flat = position.reshape(-1, 3)
    if velocity_guess is None:
        v0 = jax.vmap(lambda p: cw_velocity_guess(chief, p, "yz"))(flat)
    else:
        v0 = jnp.broadcast_to(velocity_guess, batch + (3,)).reshape(-1, 3)
    v, k, res, ctrl, s, rank, status, cond = jax.vmap(
        lambda p, v: _optics_solve(chief, p, v, tol, max_iter, rcond, model=model, j2=j2, integrator=integrator)
    )(flat, v0)
    shape = lambda a: a.reshape(batch + a.shape[1:])  # noqa: E731
    return LEODesign(
        state0=shape(jnp.concatenate([flat, v], axis=-1)),
        converged=shape(status == int(Status.CONVERGED)),
        iterations=shape(k),
        residual=shape(res),
        status=shape(status),
        condition=shape(cond),
        controllable_residual=shape(ctrl),
        singular_values=shape(s),
        rank=shape(rank),
    )


def optics(
    chief: ChiefOrbit,
    position: Float[ArrayLike, "... 3"],
    *,
    j2: bool = True,
    velocity_guess: Float[ArrayLike, "*batch 3"] | None = None,
    model: str = "nonlinear",
    rcond: float = 1e-2,
    tol: float = 1e-9,
    max_iter: int = 20,
    integrator: Integrator = LEO_INTEGRATOR,
    throw: bool = True,
) -> LEODesign:
    """LEO OPTICs (thesis 7.3): the deputy velocity whose position returns after one
    chief period, ρ(T) = ρ(0) (eq. 7-22 to 7-25), with Φ_rv from `jax.jacfwd`.

    Solved by `jaxff`'s one root finder (`Newton` through `optimistix.root_find`) with
    minimum-norm steps from a truncated SVD (`lineax.SVD(rcond)`, eq. 3-24 with Q = I):
    the directions of Φ_rv whose singular value is at most rcond·σ₁ are left at the
    guess (the rank problem, module docstring), the others solved; no backtracking.

    **Arguments:**

    - `chief`: the `ChiefOrbit`; one period is `chief.period` (Keplerian, 2π/n).
    - `position`: `(3,)` or `(..., 3)` LVLH relative positions (km), solved as one `vmap`
      batch. The thesis's variants are
      positions: "pure" (the PCO position for the phase), "circular YZ forced" and
      "circular XZ forced" (Tables 8.2 to 8.5 list them), each started from
      `cw_velocity_guess(chief, position, "yz" | "xz")`.
    - `j2`: include J2; `model`: "nonlinear" (reference, two ECI propagations) or
      "thesis" (eq. A-62 + A-66).
    - `velocity_guess`: first guess (km/s); default `cw_velocity_guess(..., "yz")`
      (no-drift ẏ₀ = −2n x₀, ẋ₀ = ż₀ = 0).
    - `rcond`: singular values of Φ_rv at most rcond·σ₁ are not solved for (see the
      module notes on the rank problem); `rcond=0` is the thesis's full Newton step.
    - `tol`: on the controllable return error (km; 1e-9 km = 1 µm): converged when
      max |uᵢᵀ(ρ(T) − ρ(0))| over the solved directions is ≤ tol.
    - `max_iter`: iteration limit (0 evaluates the guess).
    - `integrator`: the `Integrator` of the return map over one period. Default
      `LEO_INTEGRATOR` (adaptive Dopri8, rtol 1e-12, atol 1e-13). `Integrator(steps=50)`
      takes 50 fixed Dopri8 steps over the period (`lax.scan`; the adaptive velocity to
      1e-14 km/s for the Table 8.1 chief, tests/test_leo.py, at ~3× the speed); at
      least 8 steps.
    - `throw`: raise `ConvergenceError` (inside `jit`, an `EquinoxRuntimeError`) unless
      every deputy converged; `throw=False` never raises for a numerical failure and
      reports it in `status` (MAX_ITERATIONS, NONFINITE, ILL_CONDITIONED).

    **Returns:** a `LEODesign`.
    """
    check_x64()
    check_state(position, 3, "position")
    if model not in ("nonlinear", "thesis"):
        raise JaxffInputError(f"unknown model {model!r}; choose 'nonlinear' or 'thesis'")
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    if integrator.steps is not None and integrator.steps < 8:
        raise JaxffInputError(f"fixed steps over the period must be >= 8; got Integrator(steps={integrator.steps})")
    if is_concrete(tol) and not (np.asarray(tol) > 0):
        raise JaxffInputError(f"tol must be > 0 (km); got {tol!r}")
    if is_concrete(max_iter) and (isinstance(max_iter, bool) or int(max_iter) != max_iter or int(max_iter) < 0):
        raise JaxffInputError(f"max_iter must be an integer >= 0 (0 evaluates the guess); got {max_iter!r}")
    if is_concrete(rcond) and not (0 <= np.asarray(rcond) < 1):
        raise JaxffInputError(
            f"rcond must satisfy 0 <= rcond < 1 (a fraction of the largest singular value); got {rcond!r}"
        )
    position = jnp.asarray(position, dtype=float)
    if is_concrete(position) and np.any(np.all(np.asarray(position) == 0, axis=-1)):
        raise JaxffInputError("position must not be the chief itself (rho = 0)")
    if velocity_guess is not None:
        check_state(velocity_guess, 3, "velocity_guess")
        velocity_guess = jnp.asarray(velocity_guess, dtype=float)
    design = _optics_batch(
        chief,
        position,
        velocity_guess,
        jnp.asarray(tol, dtype=float),
        jnp.asarray(max_iter),
        jnp.asarray(rcond, dtype=float),
        model=model,
        j2=bool(j2),
        integrator=integrator,
    )
    return raise_if_failed(design, throw, "leo.optics", _detail(design, tol), max_iter)


def _detail(design, tol):
    what = "residual is the whole return miss |rho(T) - rho0| (km); tol bounds its controllable part"
    tol = f"{float(tol):.1e} km" if is_concrete(tol) else "tol"
    if not is_concrete(design.controllable_residual):
        return f"{what} (tol = {tol})"
    ctrl, s = np.asarray(design.controllable_residual), np.asarray(design.singular_values)
    return (
        f"{what}: worst controllable return error {float(np.max(ctrl)):.3e} km (tol = {tol}), "
        f"largest singular value of Phi_rv {float(np.max(s)):.4g} s"
    )
