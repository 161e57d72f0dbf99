"""Quasi-halo invariant tori around a chief: the invariant-circle (stroboscopic map) method.

A quasi-periodic orbit near the chief's halo lies on a 2-torus with frequencies (ω₁, ω₂).
Sampled every T = 2π/ω₁ it visits an *invariant circle* u(θ) of the time-T map φ_T, and the
map turns the circle by the rotation number ρ = ω₂T:

    φ_T(u(θ)) = u(θ + ρ)                                              (1)

(Gómez & Mondelo 2001, "The dynamics around the collinear equilibrium points of the RTBP",
Physica D 157; Olikara & Scheeres 2012, "Numerical method for computing quasi-periodic
orbits and their stability in the restricted three-body problem", Adv. Astronaut. Sci. 145,
the GMOS method). The circle is discretised by N points (N odd) at θ_j = 2πj/N and the
rotated circle by Fourier interpolation, R(ρ) = F⁻¹ diag(e^{ikρ}) F, k = −K…K, K = (N − 1)/2,
i.e. the real N × N matrix R_jl = D(θ_j + ρ − θ_l) with the Dirichlet kernel
D(x) = (1 + 2 Σ_{k=1}^K cos kx)/N.

Choices made here (`quasi_halo_torus`'s docstring states them to the user):

- **Coordinates relative to the chief.** A 1 km Sun–Earth torus is 7e-9 in nondimensional
  units; the unknowns are the points relative to the chief's state at t₀, u_j = X_j − X_c,
  scaled by the torus's size, and every arc is flown as (chief, δ) with `encke_rhs` from
  (X_c(t_k), u), so δ keeps ~1e-16 of its own size.
- **The stroboscopic time is the chief's period**, T = T_c. The chief returns to itself, so
  the relative map u ↦ φ_T(X_c + u) − φ_T(X_c) has no chief-offset term and its invariant
  circles are those of (1) to the chief's own closure |φ_T(X_c) − X_c| (reported as
  `chief_closure`). Fixing T picks the one-parameter sub-family of tori whose longitudinal
  period equals the chief's (Olikara & Scheeres fix one frequency the same way for
  continuation), parametrised here by the torus's size; their energy differs from the
  chief's at second order in the size.
- **Multiple shooting in time.** Each point's period is cut into `arcs` arcs at
  t_k = t₀ + kT/arcs with continuity conditions (as `jaxff.multiple_shooting`; here the arcs
  are relative to the chief and the last arc ends on the rotated circle), which divides the
  unstable mode's growth (×1 535 per period for the Table 4.1 chief) among the arcs.
- **Conditions.** Invariance (N·arcs·6 rows), the θ-phase condition
  Σ_j ⟨u_j − ũ_j, ∂_θũ_j⟩ = 0 and the flow-phase condition Σ_j ⟨u_j − ũ_j, f(X_c + ũ_j)⟩ = 0
  (ũ the first guess; they remove the shifts of the solution along θ and along the flow),
  and the size condition max_θ |r(θ)| = size. The unknowns are the patch states and ρ: two
  more rows than unknowns. The invariance rows alone are twice rank deficient (the energy
  integral and the centre pair; measured for the Table 4.1 chief: two singular values below
  1e-13 of the largest, the next 2e-4), the phase and size rows fill the kernel, so the full
  system has full column rank and is consistent up to the Fourier truncation; Newton's step
  is its least-squares solution (`lineax.QR`; Gauss–Newton, quadratic on a consistent system).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._aot import aot
from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError, check_x64, is_concrete
from .._propagate import Integrator
from .._root import Newton, newton_solve
from .._solution import SolverResult
from .._status import Status, combine_status, raise_if_failed
from ._floquet import floquet_modes
from ._optics import Chief, _warn_rho
from ._relative import encke_rhs

__all__ = [
    "CHIEF_CLOSURE_MAX",
    "INVARIANCE_TOL",
    "QuasiHaloTorus",
    "quasi_halo_torus",
    "torus_family",
    "torus_states",
]

#: The default bound on `invariance_error` for `converged` (relative to the torus's size):
#: the brief's 1e-6, about 1.5 mm for a 1 km Sun–Earth torus.
INVARIANCE_TOL = 1e-6

#: A chief whose one-period return max|φ_T(X_c) − X_c| exceeds this (nondimensional; 150 m
#: for Sun–Earth) is refused as not periodic: the tori of its relative map then need not
#: be tori of the CR3BP (a corrected halo closes to ~1e-13; the Table 4.1 chief to 1.5e-13).
CHIEF_CLOSURE_MAX = 1e-9

#: Fewer points than this cannot hold the circle's second harmonics (K = 2).
_MIN_POINTS = 5

#: The least share of the circle's first Fourier harmonic in its amplitude for a circle
#: that winds once (`_first_harmonic_share`; the tori up to 222 000 km measure > 0.998).
_WINDS_ONCE = 0.5

#: Samples per point of the dense grid on which max_θ |r(θ)| is bracketed before its
#: Newton refinement (the maxima of a near-ellipse are ~π apart, so this is ample).
_SIZE_GRID = 16


class QuasiHaloTorus(SolverResult):
    """An invariant circle of a quasi-halo torus around a chief (`quasi_halo_torus`).

    CR3BP units (nondimensional), synodic frame.

    **Fields:**

    - `circle` `(N, 6)`: synodic states of the circle's points, `chief_state + relative`.
    - `relative` `(N, 6)`: the same relative to the chief, deputy − chief: the precise
      quantity (computed relative; `circle` rounds it to the ~1e-16 of the chief's state).
    - `theta` `(N,)`: the points' angles θ_j = 2πj/N (radians).
    - `chief_state` `(6,)`: the chief's state at its `t0`.
    - `period`: the stroboscopic time T (the chief's period, nondimensional).
    - `rotation`: the rotation number ρ (radians, in (−π, π]): flowing the point at θ for
      `period` lands on the point at θ + ρ, φ_T(u(θ)) = u(θ + ρ).
    - `size`: max over θ of |r(θ) − r_c|, the largest position distance of the
      (Fourier-interpolated) circle from the chief (nondimensional).
    - `invariance_error`: an independent check of (1) relative to `size`: the points at
      θ_j and at the midpoints θ_j + π/N (Fourier-interpolated), each flown for one `period`
      in one arc, against the interpolated circle at θ + ρ; the largest 2-norm of the
      6-vector mismatch over the 2N points, divided by `size`.
    - `chief_closure`: max|φ_T(X_c) − X_c| of the chief (nondimensional): how far the
      relative invariance (what is solved and checked) is from the absolute one.
    - `converged` (`status == Status.CONVERGED`), `iterations` (Newton steps), `residual`
      (the Newton merit: max-norm of the scaled conditions, in units of `size`), `status`
      (`jaxff.Status`; NOT_CLOSED when `invariance_error` exceeds its tolerance),
      `condition` (2-norm condition number of the scaled Jacobian at the answer).

    A `torus_family` result stacks these fields along a leading axis.
    """

    circle: Float[Array, "*b N 6"]
    relative: Float[Array, "*b N 6"]
    theta: Float[Array, "*b N"]
    chief_state: Float[Array, "*b 6"]
    period: Array
    rotation: Array
    size: Array
    invariance_error: Array
    chief_closure: Array
    converged: Array
    iterations: Array
    residual: Array
    status: Array
    condition: Array


# ----------------------------------------------------------------------------------------
# Fourier interpolation on the circle (odd N)


def _kernel(x, n: int, order: int = 0):
    """The Dirichlet kernel D(x) = (1 + 2 Σ_{k=1}^K cos kx)/N (K = (N − 1)/2) or its
    `order`-th derivative: the trigonometric interpolant of values u_l at θ_l = 2πl/N is
    u(θ) = Σ_l u_l D(θ − θ_l)."""
    k = jnp.arange(1, (n - 1) // 2 + 1, dtype=float)
    kx = x[..., None] * k
    if order == 0:
        return (1.0 + 2.0 * jnp.sum(jnp.cos(kx), axis=-1)) / n
    if order == 1:
        return -2.0 * jnp.sum(k * jnp.sin(kx), axis=-1) / n
    return -2.0 * jnp.sum(k * k * jnp.cos(kx), axis=-1) / n


def _weights(theta, n: int, order: int = 0):
    """`(..., N)` interpolation weights D^(order)(θ − θ_l) at the angles `theta`."""
    nodes = 2.0 * jnp.pi * jnp.arange(n) / n
    return _kernel(jnp.asarray(theta)[..., None] - nodes, n, order)


def _interpolate(u, theta, order: int = 0):
    """The trigonometric interpolant of the `(N, d)` node values `u` (or its `order`-th
    θ-derivative) at `theta`: `(..., d)`."""
    return _weights(theta, u.shape[0], order) @ u


def _rotate(u, rho, order: int = 0):
    """R(ρ)u: the circle's values at θ_j + ρ, `(N, d)` (`order` = 1: ∂/∂ρ of it)."""
    n = u.shape[0]
    return _interpolate(u, 2.0 * jnp.pi * jnp.arange(n) / n + rho, order)


def _farthest(r):
    """θ* maximising |r(θ)|² of the interpolated `(N, 3)` positions, on a grid of
    `_SIZE_GRID`·N angles refined by four Newton steps on ∂_θ|r|² = 0 (not differentiated:
    the value |r(θ*)| has the envelope derivative ∂|r(θ)|/∂r at fixed θ = θ*)."""
    r = jax.lax.stop_gradient(r)
    n = r.shape[0]
    grid = 2.0 * jnp.pi * jnp.arange(_SIZE_GRID * n) / (_SIZE_GRID * n)
    th = grid[jnp.argmax(jnp.sum(_interpolate(r, grid) ** 2, axis=-1))]

    def refine(th, _):
        p, dp, ddp = (_interpolate(r, th, k) for k in (0, 1, 2))
        g, h = 2.0 * p @ dp, 2.0 * (dp @ dp + p @ ddp)
        step = jnp.where(h < 0, -g / jnp.where(h < 0, h, -1.0), 0.0)  # only towards a maximum
        return th + jnp.clip(step, -jnp.pi / (_SIZE_GRID * n), jnp.pi / (_SIZE_GRID * n)), None

    return jax.lax.scan(refine, th, None, length=4)[0]


def _size(r):
    """max_θ |r(θ)| of the interpolated `(N, 3)` positions."""
    return jnp.linalg.norm(_interpolate(r, _farthest(r)))


# ----------------------------------------------------------------------------------------
# The linear seed: the chief's centre pair


def _centre_pair(chief: Chief):
    """(ν, v): the chief's centre eigenvalue e^{iν} (0 < ν < π, from `floquet_modes`) and
    its eigenvector v, re-phased so that Re v is the position ellipse's semi-major axis
    (u(0) is the farthest point from the chief), with a positive largest position
    component and |Re v_r| = 1; None when the chief has no centre pair."""
    modes = floquet_modes(chief)
    nu = float(modes.rotation)
    if not np.isfinite(nu):
        return None
    v = np.asarray(modes.basis[:, 4]) + 1j * np.asarray(modes.basis[:, 5])
    # Re(e^{iθ} v) = a cos θ − b sin θ with a = Re v, b = Im v: the position part's largest
    # distance from the chief is at the phase φ maximising |Re(e^{iφ} v_r)|².
    a, b = v[:3].real, v[:3].imag
    phi = 0.5 * math.atan2(-2.0 * a @ b, a @ a - b @ b)
    v = v * np.exp(1j * phi)
    re = v[:3].real
    v = v * np.sign(re[np.argmax(np.abs(re))]) / np.linalg.norm(re)
    return nu, v


def _ellipse(v, n: int):
    """The linear circle Re(e^{iθ_j} v), `(N, 6)`: invariant under the monodromy M with
    rotation ν when M v = e^{iν} v, since M Re(e^{iθ} v) = Re(e^{i(θ+ν)} v)."""
    theta = 2.0 * np.pi * np.arange(n) / n
    return (np.exp(1j * theta)[:, None] * v[None, :]).real


# ----------------------------------------------------------------------------------------
# The solve


class _Problem(eqx.Module):
    """What one torus solve needs besides its unknowns (arrays are dynamic)."""

    chief_states: Array  # (arcs, 6): X_c(t_k)
    times: Array  # (arcs + 1,): t_k
    mu: Array
    scale: Array  # the target size s (unknowns and conditions are in units of s)
    seed: Array  # (N, 6) scaled first-guess circle ũ (the phase conditions' reference)
    integrator: Integrator = eqx.field(static=True)


def _encke_flow(integrator, mu, xc, u, ta, tb):
    """δ(t_b) of the deputy at X_c + u at t_a, flown with its chief in Encke's form."""
    return integrator.flow(encke_rhs, jnp.concatenate([xc, u]), ta, tb, (cr3bp_rhs, mu))[6:]


def _arc_stm(integrator, mu, xc, u, ta, tb):
    def fl(w):
        d = _encke_flow(integrator, mu, xc, w, ta, tb)
        return d, d

    stm, end = jax.jacfwd(fl, has_aux=True)(u)
    return end, stm


def _algebraic(z, ends, p: _Problem, n: int, arcs: int):
    """The conditions given the arc ends (scaled): continuity and invariance rows, the two
    phase rows and the size row. Linear in `ends` (with coefficient 1), so its Jacobian in
    z (cheap: no integration) plus the arcs' STMs give the whole Jacobian."""
    patches = z[:-1].reshape(arcs, n, 6)
    rho = z[-1]
    u0 = patches[0]
    targets = jnp.concatenate([patches[1:], _rotate(u0, rho)[None]], axis=0)
    rows = [(ends - targets).ravel()]
    seed = p.seed
    dtheta = _interpolate(seed, 2.0 * jnp.pi * jnp.arange(n) / n, 1)
    rows.append(jnp.atleast_1d(jnp.sum((u0 - seed) * dtheta) / jnp.sqrt(jnp.sum(dtheta**2))))
    g = jax.vmap(lambda x: cr3bp_rhs(0.0, x, p.mu))(p.chief_states[0] + p.scale * seed)
    rows.append(jnp.atleast_1d(jnp.sum((u0 - seed) * g) / jnp.sqrt(jnp.sum(g**2))))
    rows.append(jnp.atleast_1d(jnp.linalg.norm(_interpolate(u0[:, :3], _farthest(u0[:, :3]))) - 1.0))
    return jnp.concatenate(rows)


def _arc_ends(z, p: _Problem, n: int, arcs: int):
    """The scaled ends of all N·arcs arcs (one `vmap` batch) and their `(N·arcs, 6, 6)` STMs."""
    u = z[:-1].reshape(arcs * n, 6) * p.scale
    xc = jnp.repeat(p.chief_states, n, axis=0)
    ta, tb = jnp.repeat(p.times[:-1], n), jnp.repeat(p.times[1:], n)
    ends, stm = jax.vmap(lambda x, w, a, b: _arc_stm(p.integrator, p.mu, x, w, a, b))(xc, u, ta, tb)
    return ends.reshape(arcs, n, 6) / p.scale, stm


def _residual(z, p: _Problem, n: int, arcs: int):
    ends, stm = _arc_ends(z, p, n, arcs)
    f = _algebraic(z, ends, p, n, arcs)
    # ∂F/∂z = ∂(algebraic)/∂z at fixed ends + the arcs' STMs in the rows of their ends
    # (block diagonal over the arcs, in the columns of the arcs' start patches).
    jac = jax.jacfwd(lambda w: _algebraic(w, ends, p, n, arcs))(z)
    m = arcs * n
    blocks = jnp.einsum("ij,iab->iajb", jnp.eye(m), stm).reshape(6 * m, 6 * m)
    jac = jac.at[: 6 * m, : 6 * m].add(blocks)
    return f, (jac, None)


def _chief_arcs(chief: Chief, integrator: Integrator, arcs: int):
    """X_c(t_k), k = 0 … arcs, by the chief's own flow arc by arc."""
    times = chief.t0 + chief.period * jnp.arange(arcs + 1) / arcs
    states = [chief.state0]
    for k in range(arcs):
        states.append(integrator.flow(cr3bp_rhs, states[-1], times[k], times[k + 1], chief.args))
    return jnp.stack(states), times


@aot
@eqx.filter_jit
def _solve(chief, scale, seed, rho0, tol, max_iter, invariance_tol, *, n, arcs, integrator):
    chief_states, times = _chief_arcs(chief, integrator, arcs)
    p = _Problem(chief_states[:-1], times, jnp.asarray(chief.args, dtype=float), scale, seed, integrator)
    # First guess of the later patches: the seed circle flown arc by arc (exact for the
    # linear flow, so the continuity rows start at the seed's nonlinear error).
    patches = [seed]
    for k in range(arcs - 1):
        step = jax.vmap(lambda w, k=k: _encke_flow(integrator, p.mu, chief_states[k], w, times[k], times[k + 1]))
        patches.append(step(patches[-1] * scale) / scale)
    z0 = jnp.concatenate([jnp.stack(patches).ravel(), jnp.atleast_1d(rho0)])
    solver = Newton(tol=tol, max_iter=max_iter, linear_solver=lx.QR(), jacobian="aux")
    sol = newton_solve(lambda w, q: _residual(w, q, n, arcs), z0, p, solver=solver)
    z = sol.value
    u0 = z[:-1].reshape(arcs, n, 6)[0] * scale
    rho = jnp.angle(jnp.exp(1j * z[-1]))  # into (−π, π]; R(ρ) is 2π-periodic in ρ
    size = _size(u0[:, :3])
    err = _invariance_error(u0, rho, chief.state0, times[0], times[-1], p.mu, _check_integrator(integrator, arcs), size)
    closure = jnp.max(jnp.abs(chief_states[-1] - chief.state0))
    status = combine_status(sol.status, ~(_first_harmonic_share(u0) >= _WINDS_ONCE), Status.DEGENERATE)
    status = combine_status(status, ~(err <= invariance_tol), Status.NOT_CLOSED)
    theta = 2.0 * jnp.pi * jnp.arange(n) / n
    return QuasiHaloTorus(
        circle=chief.state0 + u0,
        relative=u0,
        theta=theta,
        chief_state=chief.state0,
        period=chief.period,
        rotation=rho,
        size=size,
        invariance_error=err,
        chief_closure=closure,
        converged=status == int(Status.CONVERGED),
        iterations=sol.iterations,
        residual=sol.residual,
        status=status,
        condition=sol.condition,
    )


def _check_integrator(integrator: Integrator, arcs: int) -> Integrator:
    """The invariance check's integrator: ten times tighter than the solve's (adaptive), or
    twice the solve's step density (fixed steps, over the full period in one arc), so that
    the solve's own integration error shows in the check. (With the same tolerance, a second
    step sequence repeats most of the first's error: for the 1 km torus at the default
    1e-13 the check gave 3e-10 where scipy at 3e-14 measures 3e-9; at 1e-14, 3e-9.)"""
    if integrator.steps is not None:
        return Integrator(steps=2 * arcs * integrator.steps, max_steps=integrator.max_steps)
    return Integrator(
        method=integrator.method,
        rtol=integrator.rtol / 10,
        atol=integrator.atol / 10,
        max_steps=integrator.max_steps,
    )


def _first_harmonic_share(u):
    """‖c₁‖² / Σ_{k≥1} ‖c_k‖² of the circle's Fourier coefficients c_k (k = 1 … K): ~1 for
    a circle that winds once around the chief (a near-ellipse), ~0 for one covered twice."""
    c = jnp.fft.fft(u, axis=0)[1 : (u.shape[0] - 1) // 2 + 1]
    power = jnp.sum(jnp.abs(c) ** 2, axis=-1)
    return power[0] / jnp.sum(power)


def _invariance_error(u0, rho, xc, t0, t1, mu, integrator, size):
    """max over θ_j and θ_j + π/N of |φ_T(u(θ)) − u(θ + ρ)| / size (one arc each)."""
    n = u0.shape[0]
    theta = jnp.pi * jnp.arange(2 * n) / n  # nodes (even) and midpoints (odd)
    start = _interpolate(u0, theta)
    end = jax.vmap(lambda w: _encke_flow(integrator, mu, xc, w, t0, t1))(start)
    miss = jnp.linalg.norm(end - _interpolate(u0, theta + rho), axis=-1)
    return jnp.where(jnp.all(jnp.isfinite(miss)), jnp.max(miss) / size, jnp.inf)


# ----------------------------------------------------------------------------------------
# Public API


def _check_chief(chief) -> None:
    if not isinstance(chief, Chief):
        raise JaxffInputError(f"chief must be a jaxff.Chief (Chief.from_orbit(orbit)); got {type(chief).__name__}")
    if chief.vector_field is not cr3bp_rhs or chief.relative:
        raise JaxffInputError(
            "quasi_halo_torus needs a CR3BP chief (Chief.from_orbit of a PeriodicOrbit): the stroboscopic torus "
            "of a time-dependent (disturbed, ephemeris) model is not defined by one period's map"
        )
    if not is_concrete(chief):
        raise JaxffInputError("quasi_halo_torus takes a concrete chief (not traced under jit/vmap)")
    if not (np.isfinite(float(chief.period)) and float(chief.period) > 0):
        raise JaxffInputError(f"the chief's period must be finite and > 0; got {float(chief.period)!r}")


def _check_size(size) -> float:
    if not is_concrete(size) or np.ndim(size) != 0:
        raise JaxffInputError(f"size must be a concrete scalar; got {size!r}")
    s = float(size)
    if not (math.isfinite(s) and s > 0):
        raise JaxffInputError(f"size must be finite and > 0 (nondimensional); got {size!r}")
    _warn_rho(s, "size", stacklevel=5)  # _warn_rho ← _check_size ← _prepare ← quasi_halo_torus ← the caller
    return s


def _check_settings(n_points, arcs, tol, max_iter, invariance_tol) -> None:
    if isinstance(n_points, bool) or int(n_points) != n_points or n_points < _MIN_POINTS or n_points % 2 == 0:
        raise JaxffInputError(
            f"n_points must be an odd integer >= {_MIN_POINTS} (the interpolant of an even number of points has an "
            f"unpaired Nyquist mode); got {n_points!r}"
        )
    if isinstance(arcs, bool) or int(arcs) != arcs or arcs < 1:
        raise JaxffInputError(f"arcs must be an integer >= 1; got {arcs!r}")
    for name, v in (("tol", tol), ("invariance_tol", invariance_tol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise JaxffInputError(f"{name} must be a finite float > 0; got {v!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 0:
        raise JaxffInputError(f"max_iter must be an integer >= 0; got {max_iter!r}")


def _closure(chief: Chief, integrator: Integrator) -> float:
    end = _chief_flow(chief, integrator)
    return float(jnp.max(jnp.abs(end - chief.state0)))


@aot
@eqx.filter_jit
def _chief_flow(chief, integrator):
    return integrator.flow(cr3bp_rhs, chief.state0, chief.t0, chief.t0 + chief.period, chief.args)


def _linear_seed(chief: Chief, n: int):
    pair = _centre_pair(chief)
    if pair is None:
        lam = np.asarray(floquet_modes(chief).eigenvalues)
        raise JaxffInputError(
            "the chief's monodromy has no centre pair e^{±iν} on the unit circle, so no quasi-halo tori "
            f"surround it; its eigenvalues are {np.array2string(lam, precision=6)}"
        )
    nu, v = pair
    return nu, _ellipse(v, n)


def _prepare(chief, size, n_points, arcs, tol, max_iter, invariance_tol, integrator):
    """Check the inputs of a torus solve; returns (size, integrator)."""
    check_x64()
    _check_chief(chief)
    s = _check_size(size)
    _check_settings(n_points, arcs, tol, max_iter, invariance_tol)
    integrator = chief.integrator if integrator is None else integrator
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    closure = _closure(chief, integrator)
    if not closure <= CHIEF_CLOSURE_MAX:
        raise JaxffInputError(
            f"the chief is not periodic: its state returns to within {closure:.3e} after one period (nondimensional; "
            f"at most {CHIEF_CLOSURE_MAX:g} is accepted). Correct it first (correct_halo) and build the Chief from "
            "the corrected orbit."
        )
    return s, integrator


def _torus(chief, s, circle, rho0, n, arcs, tol, max_iter, invariance_tol, integrator, throw):
    """One solve from the first guess `circle` `(N, 6)` (relative, in units of `s`) and ρ₀."""
    torus = _solve(
        chief,
        jnp.asarray(s),
        jnp.asarray(circle, dtype=float),
        jnp.asarray(rho0, dtype=float),
        jnp.asarray(tol, dtype=float),
        jnp.asarray(max_iter),
        jnp.asarray(invariance_tol, dtype=float),
        n=n,
        arcs=int(arcs),
        integrator=integrator,
    )

    def detail():
        return (
            f"invariance error {float(torus.invariance_error):.3e} of the size (tol {invariance_tol:g}), "
            f"condition {float(torus.condition):.3e}"
        )

    return raise_if_failed(torus, throw, "quasi_halo_torus", detail, max_iter)


def quasi_halo_torus(
    chief: Chief,
    size: Float[ArrayLike, ""],
    *,
    n_points: int = 11,
    arcs: int = 2,
    tol: float = 1e-10,
    invariance_tol: float = INVARIANCE_TOL,
    max_iter: int = 12,
    integrator: Integrator | None = None,
    seed: QuasiHaloTorus | None = None,
    throw: bool = True,
) -> QuasiHaloTorus:
    """The invariant circle of the quasi-halo torus of a given size around a CR3BP chief
    (Gómez & Mondelo 2001; Olikara & Scheeres 2012: the GMOS method; module docstring).

    The circle's N points sit at θ_j = 2πj/N relative to the chief's state at its `t0`;
    flowing the point at θ for the chief's period lands on the circle rotated forward,
    φ_T(u(θ)) = u(θ + ρ). The stroboscopic time is fixed to the chief's period, which picks
    the tori whose longitudinal period is the chief's (one per size). Deputies placed on the
    circle (`torus_states`) stay on the torus: a natural formation that never repeats
    exactly, with no unstable component to grow.

    **Arguments:**

    - `chief`: a CR3BP `Chief` on a periodic orbit (`Chief.from_orbit`); its `stm`
      (`chief.with_stm()`) is used for the seed when present. A chief whose one-period
      return exceeds `CHIEF_CLOSURE_MAX`, or whose monodromy has no centre pair, is refused.
    - `size`: the torus's size, max_θ |r(θ) − r_c| over the interpolated circle at t₀ (the
      largest position distance from the chief; nondimensional, e.g. 1 km is
      1/`SUN_EARTH_THESIS.length_km`; a value ≥ 1e-3 warns: km given?).
    - `n_points`: N, odd, ≥ 5 (Fourier modes up to K = (N − 1)/2). Around the Table 4.1
      chief 11 points hold the tori to an invariance error of 4e-9 up to 10 000 km and 1e-6
      at 50 000 km; 21 points to 3e-9 at 220 000 km (`invariance_error` tells when N is too
      small).
    - `arcs`: shooting arcs per period (≥ 1); each arc's states are unknowns, so the
      unstable mode's growth over an arc is its period's to the power 1/arcs.
    - `tol`: Newton's tolerance on the max-norm of the conditions, in units of `size`.
    - `invariance_tol`: `converged` needs `invariance_error` ≤ this (default 1e-6).
    - `max_iter`: Newton steps.
    - `integrator`: how the arcs are flown (default: the chief's `integrator`; fixed `steps`
      are per arc). The invariance check flies with one ten times tighter.
    - `seed`: a torus to start from (its circle rescaled to `size` and its rotation);
      default the linear seed, the monodromy's centre eigen-ellipse u(θ) = s·Re(e^{iθ} v)
      with M v = e^{iν} v, rotation ν. From the linear seed Newton converges up to
      ~10 000 km for the Table 4.1 chief; larger tori by `torus_family`.
    - `throw`: raise `ConvergenceError` when not converged (default); `throw=False`
      returns the result with its `status`.

    Not for use under `jit`/`vmap`/`grad`: the checks and the seed need concrete values (the
    solve itself is one compiled program, reused for every size with the same settings), and
    no derivative of the torus is offered or tested.

    **Returns:** a `QuasiHaloTorus` (CR3BP units, synodic frame). `converged` means: the
    Newton merit ≤ `tol`, the Jacobian's condition number ≤ 1e12, the circle winds once
    around the chief (its first Fourier harmonic carries at least half of its amplitude;
    else DEGENERATE: a circle covered twice also solves the discrete equations, with half
    the rotation), and `invariance_error` ≤ `invariance_tol` (else NOT_CLOSED).
    """
    s, integrator = _prepare(chief, size, n_points, arcs, tol, max_iter, invariance_tol, integrator)
    n = int(n_points)
    if seed is None:
        rho0, circle = _linear_seed(chief, n)
    else:
        if not isinstance(seed, QuasiHaloTorus) or np.shape(seed.relative) != (n, 6):
            raise JaxffInputError(f"seed must be one QuasiHaloTorus with n_points = {n} points")
        rho0, circle = float(seed.rotation), np.asarray(seed.relative) / float(seed.size)
    return _torus(chief, s, circle, rho0, n, arcs, tol, max_iter, invariance_tol, integrator, throw)


def torus_family(
    chief: Chief,
    sizes: Float[ArrayLike, " k"],
    *,
    n_points: int = 11,
    arcs: int = 2,
    tol: float = 1e-10,
    invariance_tol: float = INVARIANCE_TOL,
    max_iter: int = 12,
    integrator: Integrator | None = None,
    throw: bool = True,
) -> QuasiHaloTorus:
    """Quasi-halo tori of several sizes by continuation in the size: the first from the
    linear seed, the second from the first rescaled, each later one from the secant
    through the two before it (circle and rotation extrapolated linearly in the size).

    **Arguments:** `chief` and the keywords as `quasi_halo_torus`; `sizes` `(k,)`
    nondimensional, in the order to continue (increasing, in steps of ~20 % beyond
    10 000 km for the Table 4.1 chief). With `throw=False` a member that does not converge
    is kept with its status and the continuation goes on from the last converged ones.

    **Returns:** a `QuasiHaloTorus` whose fields are stacked along a leading axis of length
    k (`circle` `(k, N, 6)`, `rotation` `(k,)`, ...); `family_member[i]` style indexing is
    `jax.tree_util.tree_map(lambda x: x[i], family)`.
    """
    sizes = np.asarray(sizes, dtype=float)
    if sizes.ndim != 1 or sizes.size == 0:
        raise JaxffInputError(f"sizes must be a non-empty 1-D array; got shape {np.shape(sizes)}")
    n = int(n_points)
    out, done = [], []  # done: (size, relative circle, rotation) of the converged members
    for s in sizes:
        s, integ = _prepare(chief, s, n_points, arcs, tol, max_iter, invariance_tol, integrator)
        if not done:
            rho0, circle = _linear_seed(chief, n)
            circle = np.asarray(circle)
        elif len(done) == 1:
            ((s1, u1, r1),) = done
            rho0, circle = r1, u1 / s1
        else:
            (s0, u0, r0), (s1, u1, r1) = done[-2:]
            w = (s - s1) / (s1 - s0)
            rho0, circle = r1 + w * (r1 - r0), (u1 + w * (u1 - u0)) / s
        t = _torus(chief, s, circle, rho0, n, arcs, tol, max_iter, invariance_tol, integ, throw)
        out.append(t)
        if bool(t.converged):
            done.append((s, np.asarray(t.relative), float(t.rotation)))
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *out)


def torus_states(
    torus: QuasiHaloTorus, theta: Float[ArrayLike, "..."], *, relative: bool = False
) -> Float[Array, "... 6"]:
    """States on a torus's invariant circle at angles `theta` (radians), by the circle's
    Fourier interpolation: synodic states `chief_state + u(θ)` (nondimensional), or with
    `relative=True` the states relative to the chief, u(θ). Deputies started there at the
    chief's t₀ stay on the torus. `torus` is one `quasi_halo_torus` (not a stacked family
    member; index it first)."""
    check_x64()
    if np.ndim(torus.relative) != 2:
        raise JaxffInputError("torus_states takes one torus (index a torus_family result first)")
    th = jnp.asarray(theta, dtype=float)
    if is_concrete(th) and not np.all(np.isfinite(np.asarray(th))):
        raise JaxffInputError("theta must be finite")
    u = _interpolate(torus.relative, th)
    return u if relative else torus.chief_state + u
