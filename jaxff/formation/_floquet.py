"""Floquet modes of the chief's monodromy matrix (Barden & Howell 1998; Howell & Marchand 2005).

Over one period the chief's state transition matrix M = Φ(t₀ + T, t₀) (the monodromy of a
periodic chief) maps a deputy's relative state δx(t₀) to δx(t₀ + T) to first order. A halo's
M is symplectic, so its eigenvalues come in reciprocal pairs (thesis 3.2.3.2):

- the hyperbolic pair λ_u > 1 (unstable: 1 535 for the thesis's L1 chief), λ_s = 1/λ_u;
- the periodic pair at 1: the flow direction f(X₀) (a deputy displaced along the chief's own
  orbit) and a generalised eigenvector g with (M − I) g = f(X₀)/|f(X₀)| (a Jordan block: a
  neighbouring orbit of another period, which drifts along track linearly in time);
- the centre pair e^{±iν} on the unit circle: a rotation by ν per period in the plane of the
  real and imaginary parts of its eigenvector, the linearisation of the quasi-halo tori.

In the real basis B = [e_u, e_s, e_f, g, Re v_c, Im v_c] (columns) M is block diagonal,

    B⁻¹ M B = diag(λ_u, λ_s, [[1, 1], [0, 1]], [[cos ν, sin ν], [−sin ν, cos ν]]),

and the rows of B⁻¹ (`dual`) give a relative state's modal coordinates c = B⁻¹ δx: c[0] is its
unstable component (the left eigenvector w_u, normalised w_u·e_u = 1). A deputy with c[0] = 0
does not leave the chief at the rate λ_u per period (Barden & Howell 1998, "Fundamental motions
near collinear libration points and their transitions", J. Astronaut. Sci. 46(4); Howell &
Marchand 2005, "Natural and non-natural spacecraft formations near the L1 and L2 libration
points in the Sun–Earth/Moon ephemeris system", Dyn. Syst. 20(1)).

On these modes: `floquet_motion` propagates a relative state over many periods in modal
coordinates (c_{k+1} = A c_k, δx(kT + t) = Φ(t) B c_k; never Φ(t) M^k δx₀, whose products
amplify rounding ×λ_u per period), or flies it in the full model by `encke_rhs`;
`floquet_deputy` designs deputies with no unstable component whose linear ρ(t) is the
steadiest over a number of periods (docs/floquet.md).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, check_state, check_x64, dynamic, is_concrete
from .._propagate import _rk8_fixed
from .._status import Status, combine_status, raise_if_failed, solver_status
from ._optics import Chief, FormationDesign, _warn_rho
from ._relative import encke_rhs

__all__ = ["FloquetModes", "floquet_deputy", "floquet_modes", "floquet_motion"]

#: Names of the six modal coordinates, in the order of `FloquetModes.basis`' columns.
MODE_NAMES = ("unstable", "stable", "flow", "period", "centre_re", "centre_im")


class FloquetModes(eqx.Module):
    """The chief's one-period Floquet modes (`floquet_modes`). CR3BP units: nondimensional,
    synodic; the relative state is δx = X_deputy − X_chief at the chief's `t0`.

    **Fields:**

    - `monodromy` `(6, 6)`: M = Φ(t₀ + T, t₀).
    - `eigenvalues` `(6,)` complex: λ_u, λ_s, the two of the periodic pair, e^{iν}, e^{−iν}.
    - `basis` `(6, 6)` real: columns e_u, e_s (unit eigenvectors), e_f = f(X₀)/|f(X₀)|,
      g ((M − I) g = e_f, in the periodic pair's invariant plane, minimum norm), Re v_c, Im v_c
      (v_c the unit eigenvector of e^{iν}, its phase chosen so that Re v_c ⊥ Im v_c).
    - `dual` `(6, 6)`: B⁻¹; `dual @ δx` are the modal coordinates (`MODE_NAMES` order).
    - `block` `(6, 6)`: B⁻¹ M B as computed (block diagonal to rounding: the check of the
      decomposition).
    - `rotation`: ν = arg e^{iν} ∈ (0, π), radians per period; NaN when the second pair is
      real (a chief past a bifurcation: then `eigenvalues[4:]` are that pair and
      `basis[:, 4:]` its real eigenvectors). For a chief that is not periodic the complex
      pair lies off the unit circle (|λ| = 0.988 for a DE421 revolution) and its block of
      `block` is |λ| times the rotation.
    - `unstable_growth`: |λ_u|, the factor by which the unstable coordinate grows per period.
    - `period`, `t0`: the chief's (nondimensional).
    """

    monodromy: Float[Array, "6 6"]
    eigenvalues: Array
    basis: Float[Array, "6 6"]
    dual: Float[Array, "6 6"]
    block: Float[Array, "6 6"]
    rotation: Array
    unstable_growth: Array
    period: Array
    t0: Array

    @property
    def unstable_left(self) -> Float[Array, "6"]:
        """w_u (row of `dual`): w_u·δx is a relative state's unstable component."""
        return self.dual[0]

    def coordinates(self, rel_state: Float[ArrayLike, "... 6"]) -> Float[Array, "... 6"]:
        """Modal coordinates B⁻¹ δx of relative states (deputy − chief), `MODE_NAMES` order."""
        return jnp.asarray(rel_state, dtype=float) @ self.dual.T


def _unit(v):
    return v / np.linalg.norm(v)


def floquet_modes(chief) -> FloquetModes:
    """The Floquet modes of a chief's monodromy matrix (module docstring; Barden & Howell
    1998, Howell & Marchand 2005).

    **Arguments:** `chief`: a `Chief` (its `stm` is used when attached, else computed by
    `jax.jacfwd` through its `integrator`) or a CR3BP `PeriodicOrbit`. For a chief that is
    not periodic (one revolution of an ephemeris quasi-halo, `EphemerisOrbit.chief`) M is
    its one-revolution transition matrix and the "periodic pair" the two eigenvalues nearest
    1; the unstable coordinate is as meaningful as for a periodic chief.

    **Returns:** `FloquetModes`. Raises `JaxffInputError` when M is not finite or has no
    eigenvalue of modulus > 1 + 1e-6 (no unstable mode: not a halo or Lyapunov orbit).
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    if chief.stm is None:
        chief = chief.with_stm()
    m = np.asarray(chief.stm, dtype=float)
    if not np.all(np.isfinite(m)):
        raise JaxffInputError("the chief's monodromy matrix is not finite: its period's integration failed")
    lam, vec = np.linalg.eig(m)
    iu = int(np.argmax(np.abs(lam)))
    if not abs(lam[iu]) > 1 + 1e-6:
        raise JaxffInputError(f"the chief's monodromy has no unstable eigenvalue (largest |λ| = {abs(lam[iu]):.6g})")
    rest = [k for k in range(6) if k != iu]
    is_ = min(rest, key=lambda k: abs(lam[k] - 1 / lam[iu]))
    rest.remove(is_)
    periodic = sorted(rest, key=lambda k: abs(lam[k] - 1))[:2]
    centre = [k for k in rest if k not in periodic]
    e_u, e_s = _unit(np.real(vec[:, iu])), _unit(np.real(vec[:, is_]))
    lam_c = lam[centre]
    # A complex pair (on the unit circle for a periodic chief; a revolution of a non-periodic
    # one, e.g. an ephemeris quasi-halo, puts it slightly off it): the real and imaginary
    # parts of one eigenvector. A real pair (past a bifurcation): its two eigenvectors.
    complex_pair = abs(np.imag(lam_c[0])) > 1e-12
    if complex_pair:
        k = centre[int(np.argmax(np.imag(lam_c)))]
        v = vec[:, k]
        # Phase making Re v ⊥ Im v (the principal axes of the eigen-ellipse): v ← v e^{iφ}.
        a, b = np.real(v), np.imag(v)
        phi = 0.5 * np.arctan2(-2 * a @ b, a @ a - b @ b)
        v = v * np.exp(1j * phi)
        v = v / np.linalg.norm(v)
        c1, c2 = np.real(v), np.imag(v)
        lam_c = np.array([lam[k], np.conj(lam[k])])
        rotation = float(np.angle(lam[k]))
    else:
        c1, c2 = _unit(np.real(vec[:, centre[0]])), _unit(np.real(vec[:, centre[1]]))
        rotation = float("nan")
    # The periodic pair's invariant plane: the oblique projector along the other four modes,
    # P = I − Σ v_k w_kᵀ over them (w_k their left eigenvectors, w_k·v_k = 1; well defined,
    # unlike the periodic pair's own nearly parallel eigenvectors of a Jordan block).
    lam_left, vec_left = np.linalg.eig(m.T)
    p_per = np.eye(6, dtype=complex)
    for k in (iu, is_, *centre):
        w = vec_left[:, int(np.argmin(np.abs(lam_left - lam[k])))]
        p_per -= np.outer(vec[:, k], w) / (w @ vec[:, k])
    p_per = np.real(p_per)
    f = np.asarray(chief.vector_field(chief.t0, chief.state0, chief.args), dtype=float)
    e_f = _unit(p_per @ f)
    g = np.linalg.lstsq((m - np.eye(6)) @ p_per, e_f, rcond=None)[0]
    g = p_per @ g
    g = g - (g @ e_f) * e_f  # the minimum-norm choice (g is defined up to multiples of e_f)
    basis = np.stack([e_u, e_s, e_f, g, c1, c2], axis=1)
    if not np.all(np.isfinite(basis)) or np.linalg.cond(basis) > 1e12:
        raise JaxffInputError("the chief's Floquet basis is singular: its monodromy's modes are not separable")
    dual = np.linalg.inv(basis)
    eig = np.array([lam[iu], lam[is_], lam[periodic[0]], lam[periodic[1]], lam_c[0], lam_c[1]])
    return FloquetModes(
        monodromy=jnp.asarray(m),
        eigenvalues=jnp.asarray(eig),
        basis=jnp.asarray(basis),
        dual=jnp.asarray(dual),
        block=jnp.asarray(dual @ m @ basis),
        rotation=jnp.asarray(rotation),
        unstable_growth=jnp.asarray(abs(lam[iu])),
        period=chief.period,
        t0=chief.t0,
    )


# ---------------------------------------------------------------------------------------------
# Relative motion over many periods in the modal form, and the Floquet deputy design.

#: Fixed Dopri8 steps per chief period behind Φ(t) (`floquet_motion`, `floquet_deputy`) and
#: the nonlinear flight: the thesis's Sun–Earth halo needs ~120 for 1e-13 in a one-period map
#: (`Chief.integrator`); with 400, Φ(T) is within 8.5e-11 (relative, max entry) of the adaptive
#: monodromy at 1e-13 (measured, tests/test_floquet.py), the two integrations' difference.
STM_STEPS = 400

#: The 2-D solve of `floquet_deputy` has converged when its Newton step is below this, in
#: velocity units scaled by |offset| (the free velocity components are O(1) there: a halo's
#: relative velocity is ~2π/T ≈ 2 per unit offset): 1e-10 is far above the step's rounding
#: (~1e-16 × the Hessian's condition) and far below any change ρ(t) could show.
STEP_TOL = 1e-10

#: The unstable coordinate w_u·δx of a design is "at rounding" when it is at most this many
#: times ε Σᵢ |w_u,i| (|X_c,i| + |δx_i|), the rounding of forming the deputy's state
#: X_c + δx (the floor of any deputy stored as an absolute state).
UNSTABLE_ROUNDING_FACTOR = 8.0

_OBJECTIVES = {
    # mean over samples of (ρ(t) − |offset|)²: ρ held at its designed size
    "rms": lambda rho, rho0: jnp.mean((rho - rho0) ** 2),
    # the variance of ρ(t) about its own mean: the band, whatever its centre
    "std": lambda rho, rho0: jnp.var(rho),
}


def _check_motion_args(n_periods, samples_per_period):
    if not isinstance(n_periods, (int, np.integer)) or isinstance(n_periods, bool) or n_periods < 1:
        raise JaxffInputError(f"n_periods must be an integer >= 1; got {n_periods!r}")
    if not isinstance(samples_per_period, (int, np.integer)) or samples_per_period < 2:
        raise JaxffInputError(f"samples_per_period must be an integer >= 2; got {samples_per_period!r}")


def _substeps(samples_per_period: int) -> int:
    return max(1, -(-STM_STEPS // samples_per_period))


def _sampled_flow_stm(field, args, x0, t0, h, n, every):
    """The states X(t₀ + k·every·h) and Φ(t₀ + k·every·h, t₀), k = 0 … n/every, of `n` fixed
    Dopri8 steps of size `h` (`(m, 6)`, `(m, 6, 6)`): one `jax.jacfwd` pass, the states its
    primal (not integrated again)."""

    def traj(x):
        ys = _rk8_fixed(field, x, t0, h, n, args, save=True)[::every]
        return ys, ys

    phi, ys = jax.jacfwd(traj, has_aux=True)(x0)
    return ys, phi


def _sampled_stm(chief, samples_per_period: int):
    """Φ(t₀ + jT/S, t₀), j = 0 … S, `(S + 1, 6, 6)`: `jax.jacfwd` through fixed Dopri8 steps
    (≥ `STM_STEPS` per period, an integer number per sample)."""
    sub = _substeps(samples_per_period)
    n = samples_per_period * sub
    return _sampled_flow_stm(chief.vector_field, chief.args, chief.state0, chief.t0, chief.period / n, n, sub)[1]


def _ideal_block(block):
    """B⁻¹ M B with its off-block entries (rounding of the decomposition) set to zero: the
    unstable coordinate then maps to λ_u times itself only, so a zero stays exactly zero."""
    mask = np.zeros((6, 6))
    mask[0, 0] = mask[1, 1] = 1.0
    mask[2:4, 2:4] = mask[4:, 4:] = 1.0
    return block * mask


def _modal_maps(modes, phi, n_periods: int, keep_unstable: bool):
    """The linear maps L `(N S + 1, 6, 6)` with δx(kT + jT/S) = L[kS + j] δx₀ (and the last
    at NT): L = Φ(jT/S) B A^k D, A the ideal block, D = B⁻¹ with its unstable row zeroed
    unless `keep_unstable`. The powers A^k are a scan of 6×6 products in modal coordinates,
    where nothing grows but (if kept) the unstable coordinate, by exactly λ_u^k."""
    b, a = modes.basis, _ideal_block(modes.block)
    d = modes.dual if keep_unstable else modes.dual.at[0].set(0.0)

    def step(c, _):
        return a @ c, c

    c_last, cs = jax.lax.scan(step, d, None, length=n_periods)  # cs[k] = A^k D
    body = jnp.einsum("jab,bc,kcd->kjad", phi[:-1], b, cs).reshape(-1, 6, 6)
    return jnp.concatenate([body, (b @ c_last)[None]])


@eqx.filter_jit
def _linear_motion(chief, modes, rel, n_periods, samples_per_period, keep_unstable):
    phi = _sampled_stm(chief, samples_per_period)
    maps = _modal_maps(modes, phi, n_periods, keep_unstable)
    return jnp.einsum("nab,...b->...na", maps, rel)


@eqx.filter_jit
def _nonlinear_motion(chief, rel, n_periods, samples_per_period):
    sub = _substeps(samples_per_period)
    n = samples_per_period * sub
    h = chief.period / n

    def fly(x):
        y0 = jnp.concatenate([chief.state0, x])
        ys = _rk8_fixed(encke_rhs, y0, chief.t0, h, n * n_periods, (chief.vector_field, chief.args), save=True)
        return ys[::sub, 6:]

    flat = rel.reshape(-1, 6)
    return jax.vmap(fly)(flat).reshape(rel.shape[:-1] + (n_periods * samples_per_period + 1, 6))


def _relative_states(chief, rel_state):
    if isinstance(rel_state, FormationDesign):
        return jnp.asarray(rel_state.state0, dtype=float) - chief.state0
    check_state(rel_state, 6, "rel_state")
    return jnp.asarray(rel_state, dtype=float)


def floquet_motion(
    chief,
    rel_state,
    n_periods: int = 10,
    samples_per_period: int = 100,
    *,
    modes: FloquetModes | None = None,
    keep_unstable: bool = False,
    nonlinear: bool = False,
) -> tuple[Float[Array, " n"], Float[Array, "... n 6"]]:
    """A deputy's relative motion over many chief periods, in the linear model by its Floquet
    modes (module docstring; Barden & Howell 1998), or flown in the full model.

    Linear (default): δx(kT + t) = Φ(t) B c_k with c_k = A^k B⁻¹ δx₀ in Floquet coordinates,
    A = B⁻¹ M B (`FloquetModes.block`, its off-block rounding removed) and Φ(t) the chief's
    state transition matrix at the samples of one period (`jax.jacfwd` through
    `STM_STEPS` fixed Dopri8 steps). Never Φ(t) M^k δx₀: a product of monodromies amplifies
    the rounding of every other mode into the unstable direction, ×λ_u (1 535 for the
    thesis's L1 chief) per period, so it is noise after ~5 periods; in modal coordinates
    nothing grows but the unstable coordinate itself, which is removed (set to zero, the
    motion on the bounded modes: what a designed deputy flies) unless `keep_unstable`
    (then it grows by exactly λ_u^k).

    `nonlinear=True`: the deputy flown in the chief's full vector field by `encke_rhs`
    (chief and offset together, the same fixed steps; the chief's own integration error, and
    every rounding in the unstable direction, grow ×λ_u per period: after a few periods this
    is where the unstable mode takes over).

    **Arguments:**

    - `chief`: a `Chief` or a CR3BP `PeriodicOrbit` (periodic: the modal form assumes it).
    - `rel_state` `(..., 6)`: deputy − chief at `t0`, nondimensional synodic; or a
      `FormationDesign` (`state0 − chief.state0`).
    - `n_periods`, `samples_per_period`: integers; samples at kT + jT/S.
    - `modes`: `floquet_modes(chief)` when already computed.

    **Returns:** `(ts, states)`: `ts` `(N S + 1,)` times since `t0`; `states`
    `(..., N S + 1, 6)` relative states (nondimensional).
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    _check_motion_args(n_periods, samples_per_period)
    rel = _relative_states(chief, rel_state)
    if rel.shape[-1] != 6:
        raise JaxffInputError(f"rel_state must be (..., 6); got shape {rel.shape}")
    ts = chief.period * jnp.arange(n_periods * samples_per_period + 1) / samples_per_period
    if nonlinear:
        return ts, _nonlinear_motion(chief, rel, int(n_periods), int(samples_per_period))
    if modes is None:
        modes = floquet_modes(chief)
    return ts, _linear_motion(chief, modes, rel, int(n_periods), int(samples_per_period), bool(keep_unstable))


def _newton_min(f, z0, max_iter):
    """Minimise f: Rᵏ → R (k = 1 or 2) by Newton steps with the autodiff Hessian (a gradient
    step where it is not positive definite), halving a step until f does not increase.
    Returns (z, iterations, converged, hessian): converged when the Newton step at the answer
    is below `STEP_TOL` and the Hessian is positive definite (a minimum)."""
    grad, hess = jax.grad(f), jax.hessian(f)
    eye = jnp.eye(z0.shape[0])

    def direction(z):
        g, h = grad(z), hess(z)
        pd = jnp.all(jnp.linalg.eigvalsh(h) > 0)
        newton = -jnp.linalg.solve(jnp.where(pd, h, eye), g)
        scale = jnp.maximum(jnp.trace(jnp.abs(h)), 1e-300)
        step = jnp.where(pd, newton, -g / scale)
        return step, pd & (jnp.linalg.norm(step) <= STEP_TOL * (1.0 + jnp.linalg.norm(z)))

    def cond(c):
        k, _, _, done = c
        return (k < max_iter) & ~done

    def body(c):
        k, z, fz, _ = c
        s, small = direction(z)

        def shrink(a):
            t, _ = a
            return t * 0.5, f(z + t * 0.5 * s)

        def worse(a):
            t, ft = a
            return (t > 2.0**-30) & ~(ft <= fz)

        t, ft = jax.lax.while_loop(worse, shrink, (1.0, f(z + s)))
        accept = ft <= fz
        z_new = jnp.where(accept, z + t * s, z)
        f_new = jnp.where(accept, ft, fz)
        return k + 1, z_new, f_new, small | ~accept | ~jnp.isfinite(f_new)

    k, z, _, _ = jax.lax.while_loop(cond, body, (jnp.asarray(0), z0, f(z0), False))
    _, converged = direction(z)
    return z, k, converged, hess(z)


def _constraint_rows(modes, bounded: bool):
    """Rows of B⁻¹ the design sets to zero: the unstable coordinate, and with `bounded` the
    Jordan ("period") coordinate too."""
    return modes.dual[jnp.array([0, 3])] if bounded else modes.dual[:1]


def _design_one(chief, modes, maps_r, offset, objective, max_iter, bounded):
    """One deputy: `(state0, iterations, residual, status, condition)`."""
    w = _constraint_rows(modes, bounded)  # (k, 6)
    w_r, w_v = w[:, :3], w[:, 3:]
    r_c, v_c = chief.state0[:3], chief.state0[3:]
    # The position the deputy's absolute state really holds (exact by Sterbenz's lemma when
    # r_c + offset is within a factor 2 of r_c, or r_c = 0): its rounding is compensated in δv.
    off = (r_c + offset) - r_c
    rho0 = jnp.linalg.norm(offset)
    # W δx = 0: δv = δv_p + N z, δv_p its minimum-norm solution, N (3, 3 − k) orthonormal ⊥ W_v.
    u, sv, vt = jnp.linalg.svd(w_v)
    k = w.shape[0]
    dv_p = vt[:k].T @ ((u.T @ (-w_r @ off)) / sv)
    null = vt[k:].T
    base = maps_r[..., :3] @ off + maps_r[..., 3:] @ dv_p  # (n, 3)
    gen = maps_r[..., 3:] @ null * rho0  # (n, 3, 3 − k): z scaled by |offset|

    def f(z):
        return objective(jnp.linalg.norm(base + gen @ z, axis=-1), rho0)

    # First guess: the linearised OPTICs velocity (position periodic over one period),
    # projected on the plane W δx = 0.
    m = modes.monodromy
    dv_lin = jnp.linalg.solve(m[:3, 3:], (jnp.eye(3) - m[:3, :3]) @ off)
    z0 = null.T @ (dv_lin - dv_p) / rho0
    z, its, newton_ok, hess = _newton_min(f, z0, max_iter)
    v = v_c + dv_p + null @ (z * rho0)
    state0 = jnp.concatenate([r_c + offset, v])
    rel = state0 - chief.state0
    c = w @ rel
    eps = jnp.finfo(float).eps
    bound = UNSTABLE_ROUNDING_FACTOR * eps * jnp.abs(w) @ (jnp.abs(chief.state0) + jnp.abs(rel))
    residual = jnp.max(jnp.abs(c)) / jnp.linalg.norm(rel)
    condition = jnp.linalg.cond(hess)
    status = solver_status(newton_ok, residual, condition)
    status = combine_status(status, ~jnp.all(jnp.isfinite(state0)), Status.NONFINITE)
    status = combine_status(status, ~jnp.all(jnp.abs(c) <= bound), Status.ILL_CONDITIONED)
    return state0, its, residual, status, condition


@eqx.filter_jit
def _floquet_design(chief, modes, offset, n_periods, samples_per_period, objective, max_iter, bounded):
    phi = _sampled_stm(chief, samples_per_period)
    maps = _modal_maps(modes, phi, n_periods, False)[:-1, :3]  # N S samples, position rows
    batch = offset.shape[:-1]
    flat = offset.reshape(-1, 3)
    state0, its, res, status, cnd = jax.vmap(
        lambda o: _design_one(chief, modes, maps, o, objective, max_iter, bounded)
    )(flat)
    return FormationDesign(
        state0=state0.reshape(batch + (6,)),
        offset=offset,
        converged=(status == int(Status.CONVERGED)).reshape(batch),
        iterations=its.astype(jnp.int32).reshape(batch),
        residual=res.reshape(batch),
        status=status.astype(jnp.int32).reshape(batch),
        condition=cnd.reshape(batch),
    )


def floquet_deputy(
    chief,
    offset: ArrayLike,
    *,
    n_periods: int = 10,
    objective: str | Callable = "rms",
    samples_per_period: int = 100,
    bounded: bool = False,
    modes: FloquetModes | None = None,
    max_iter: int = 30,
    throw: bool = True,
) -> FormationDesign:
    """Floquet formation design: deputy velocities with no unstable Floquet component whose
    linear ρ(t) is the steadiest over `n_periods` chief periods (Barden & Howell 1998; Howell
    & Marchand 2005: deputies on the chief's centre and periodic modes).

    For the deputy at `chief.state0[:3] + offset` the relative state δx = (offset, δv)
    (nondimensional synodic) must satisfy w_u·δx = 0 (w_u = `floquet_modes(chief).unstable_left`,
    one linear condition on δv): δv = δv_p + N z, δv_p its minimum-norm solution and N an
    orthonormal basis of the plane ⊥ w_v. The two free components z minimise a statistic of
    ρ(t) = |δr(t)| at the `samples_per_period` × `n_periods` samples of the linear motion
    (`floquet_motion`, unstable coordinate zero), by Newton steps with the autodiff Hessian
    from the linearised OPTICs velocity (projected on the plane) as first guess. ρ(t) is
    affine-then-norm in z, so each step costs a few products with a precomputed
    `(N S, 3, 2)` map: the whole design is one compiled, `vmap`ped call after `floquet_modes`.

    **Arguments:**

    - `chief`: a `Chief` or a CR3BP `PeriodicOrbit`, periodic: the linear motion repeats its
      one-period monodromy (for one revolution of an ephemeris quasi-halo the unstable
      condition is exact, the multi-period objective an approximation).
    - `offset` `(3,)` or `(n, 3)`: deputy offsets, nondimensional synodic (1 km is
      1/`system.length_km`; a length ≥ 1e-3 warns: km were probably passed), nonzero.
    - `n_periods`: periods the objective sees (integer ≥ 1). With one period the Jordan
      ("period") coordinate's drift is barely visible; ten show it (docs/floquet.md).
    - `objective`: "rms" (default): mean over samples of (ρ(t) − |offset|)², ρ held at the
      designed size; "std": the variance of ρ(t) about its mean (the band, wherever it is
      centred); or a callable `objective(rho, rho0) -> scalar` (`rho` the `(N S,)` samples,
      `rho0` = |offset|, nondimensional), smooth and jittable (a static argument of the
      compiled design: pass the same function object to reuse it).
    - `samples_per_period`: ρ samples per period (integer ≥ 2).
    - `bounded`: also set the Jordan ("period") coordinate to zero (a second linear
      condition, B⁻¹[3]·δx = 0): the deputy then has the chief's period, no secular
      along-track drift, and its linear ρ(t) is bounded for all time (centre rotation,
      stable decay); one free velocity component is left for the objective. Default False:
      the two free components trade the drift against the band over exactly `n_periods`.
    - `modes`: `floquet_modes(chief)` when already computed.
    - `max_iter`: Newton iteration limit of the 2-D (1-D with `bounded`) solve.
    - `throw`: raise `ConvergenceError` if any deputy fails; with False the status says.

    **Returns:** a `FormationDesign` shaped like `offset` (as `optics`):

    - `state0` `(..., 6)`: chief.state0 + (offset, δv). Its position's rounding is
      compensated in δv, so the state as stored has w_u·(state0 − chief.state0) at rounding.
    - `iterations`: Newton steps of the 2-D solve.
    - `residual`: |w_u·δx| / |δx|, δx = state0 − chief.state0 as stored (the unstable
      component relative to the relative state; ~1e-11 for a 1-km Sun–Earth deputy, the
      rounding of a velocity of 1e-2 against a δv of 1e-8); with `bounded` the larger of it
      and the period coordinate's.
    - `converged` (`status == Status.CONVERGED`): the Newton step fell below `STEP_TOL`
      at a positive definite Hessian (a minimum), `state0` is finite, and |w_u·δx| (and the
      period coordinate with `bounded`) is at most `UNSTABLE_ROUNDING_FACTOR` ×
      ε Σᵢ|w_u,i|(|X_c,i| + |δx_i|) (rounding); else
      MAX_ITERATIONS, NONFINITE or ILL_CONDITIONED (also for a Hessian condition > 1e12).
    - `condition`: the 2-norm condition number of the objective's 2×2 Hessian at the answer.
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    check_state(offset, None, "offset")  # before the conversion: a float32 offset is refused
    offset = jnp.asarray(offset, dtype=float)
    if offset.ndim == 0 or offset.shape[-1] != 3:
        raise JaxffInputError(f"offset must be (..., 3); got shape {offset.shape}")
    _check_motion_args(n_periods, samples_per_period)
    if is_concrete(offset):
        norms = np.linalg.norm(np.asarray(offset), axis=-1)
        if np.any(norms <= 0):
            raise JaxffInputError("every offset must be nonzero: a Floquet deputy is designed about the chief")
        _warn_rho(norms, "|offset|")
    if isinstance(objective, str):
        if objective not in _OBJECTIVES:
            raise JaxffInputError(f"objective must be one of {sorted(_OBJECTIVES)} or a callable; got {objective!r}")
        objective = _OBJECTIVES[objective]
    elif not callable(objective):
        raise JaxffInputError(f"objective must be a name or a callable; got {type(objective).__name__}")
    if modes is None:
        modes = floquet_modes(chief)
    design = _floquet_design(
        chief, modes, offset, int(n_periods), int(samples_per_period), objective, dynamic(max_iter, int), bool(bounded)
    )
    detail = "residual is |w_u·δx| / |δx| (the unstable Floquet component, relative)"
    return raise_if_failed(design, throw, "floquet_deputy", detail, int(max_iter) if is_concrete(max_iter) else None)
