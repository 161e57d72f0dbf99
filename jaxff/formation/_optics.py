"""Formation design near L1/L2 by OPTICs (thesis 4.3, eq. 4-18 to 4-23).

A deputy starts at the chief's position plus an offset ρ̂(α, β) (eq. 4-20, synodic axes).
OPTICs ("optimal initial conditions") finds the deputy's initial velocity such that its
position one chief period later equals its initial position:

    r_d(t₀ + T; v) − r_d(t₀) = 0,      v ← v − Φ_rv⁻¹ Δr      (eq. 4-21, 4-22)

with Φ_rv = ∂r(T)/∂v from `jax.jacfwd` through the solve (the thesis's D_f of eq. 4-22),
solved by chord steps (Φ_rv from one autodiff pass at the first guess, then plain return
maps; `_chord_primal`) and, where they stall, the library's one root finder
(`jaxff._root.newton_solve`; `method="newton"` uses it throughout). The first guess is
the chief's velocity (as the thesis). Works for any vector field f(t, y, args): the
CR3BP, or the disturbed model of thesis 4.2 (`perturbations`), where a zero offset
corrects the chief itself by the same position return (Table 4.1).
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, ArrayLike, Float

from .._aot import aot
from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError, JaxffWarning, check_state, check_x64, dynamic, is_concrete
from .._propagate import Integrator
from .._root import Newton, _condition, newton_solve
from .._solution import SolverResult
from .._status import Status, raise_if_failed, solver_status

__all__ = ["OPTICS_RTOL", "RESOLVED_OFFSET", "Chief", "FormationDesign", "formation_offset", "optics"]

#: A distance at or above this (nondimensional) is almost surely given in km: for
#: Sun–Earth units 1e-3 is 1e-3 AU ≈ 150 000 km, no formation's size.
RHO_PLAUSIBLE_BELOW = 1e-3

#: OPTICs' relative tolerance: a deputy converges when max|Δr| ≤ min(tol, OPTICS_RTOL·|offset|),
#: so the return residual stays a small fraction of the formation's size whatever ρ is (an
#: absolute 1e-13 alone is 1.5 cm for Sun–Earth: at ρ = 1 cm that is no design at all).
OPTICS_RTOL = 1e-4

#: The smallest nonzero offset (nondimensional) the barycentric return map resolves to
#: `OPTICS_RTOL`: positions near 1 carry ~1e-16 rounding per step, and the return residual's
#: noise floor is ~1e-15–5e-14 after one period, so below ~5e-11 (7.5 m for Sun–Earth,
#: 1.9 cm for Earth–Moon) Newton chases rounding noise and ρ(t) is noise-dominated (measured:
#: σ/ρ of a single deputy is 0.1262 from 1 km to 30 m, 0.1266 at 10 m, 0.1441 at 1 m, 3.5 at
#: 10 cm). Such offsets are refused rather than "converged".
RESOLVED_OFFSET = 5e-11

#: Fewer fixed steps per chief period than this cannot resolve a halo (a Sun–Earth halo
#: needs ~80 for 1e-13 in the deputy velocity).
_MIN_CHIEF_STEPS = 8


def _warn_rho(rho, name: str, stacklevel: int = 3) -> None:
    """`JaxffWarning` when a concrete distance is ≥ `RHO_PLAUSIBLE_BELOW` (km given?)."""
    if not is_concrete(rho):
        return
    r = np.abs(np.asarray(rho, dtype=float))
    if r.size and np.nanmax(r) >= RHO_PLAUSIBLE_BELOW:
        warnings.warn(
            f"{name} = {float(np.nanmax(r)):.6g} is >= {RHO_PLAUSIBLE_BELOW:g} in the chief's nondimensional length "
            "unit (for Sun–Earth 1e-3 AU ≈ 150 000 km): did you pass km? Use rho_km / system.length_km "
            "(e.g. jaxff.SUN_EARTH_THESIS.length_km).",
            JaxffWarning,
            stacklevel=stacklevel,
        )


def _check_resolved(rho, name: str) -> None:
    """Refuse a concrete nonzero distance below `RESOLVED_OFFSET` (nondimensional)."""
    r = np.abs(np.asarray(rho, dtype=float))
    small = (r > 0) & (r < RESOLVED_OFFSET)
    if np.any(small):
        raise JaxffInputError(
            f"{name} = {float(np.min(r[small])):.3g} (nondimensional) is below {RESOLVED_OFFSET:g}, the smallest "
            "offset the barycentric OPTICs return map resolves (7.5 m for Sun–Earth, 1.9 cm for Earth–Moon): "
            "positions near 1 carry ~1e-16 rounding per step, so the design would be rounding noise. "
            "The linearised scan (formation_scan(..., method='linear')) is exact in ρ at any size."
        )


def _warn_degrees(stacklevel: int = 3, **angles) -> None:
    """`JaxffWarning` for a concrete angle array whose every nonzero element exceeds 2π in
    magnitude (and that has one): such values are degrees, not radians."""
    for name, a in angles.items():
        if not is_concrete(a):
            continue
        a = np.abs(np.asarray(a, dtype=float))
        nonzero = a[a != 0]
        if nonzero.size and np.all(nonzero > 2 * np.pi):
            warnings.warn(
                f"every nonzero {name} exceeds 2π in magnitude (largest {float(np.max(nonzero)):.6g}): angles are "
                "radians; did you pass degrees? Use np.radians.",
                JaxffWarning,
                stacklevel=stacklevel,
            )


class Chief(eqx.Module):
    """The chief of a formation: its state at `t0`, its period and its dynamics.

    **Fields:**

    - `state0` `(6,)`: nondimensional synodic state at `t0`.
    - `period`: T, nondimensional.
    - `t0`: start time (nondimensional; since the model's epoch for a disturbed field).
    - `args`: of the field (μ for the CR3BP, a `DisturbedModel`).
    - `vector_field` (static): f(t, y, args), default `cr3bp_rhs`.
    - `stm`: the chief's Φ(t₀ + T, t₀) or None.
    - `integrator`: the `Integrator` of the chief's one-period maps: OPTICs' return map,
      `with_stm`, and Φ(t) in the linearised scan. Default adaptive Dopri8 at
      rtol = atol = 1e-13; `Integrator(steps=120)` takes 120 fixed Dopri8 steps per
      period (~3× faster; for a Sun–Earth halo within 1e-13 of the adaptive answer in the
      deputy velocity).

    - `relative` (static): the return condition. False (default, thesis eq. 4-18): the
      deputy's position returns to its start, r(t₀ + T) = r(t₀) — for a periodic chief (or
      to correct a disturbed chief itself, Table 4.1). True: its position relative to the
      chief returns, r(t₀ + T) − r_c(t₀ + T) = r(t₀) − r_c(t₀) — for a chief that is not
      periodic, such as one revolution of a quasi-halo of the real solar system
      (`EphemerisOrbit.chief`). The chief's own arc is integrated in each residual.

    `Chief.from_orbit(orbit)` wraps a CR3BP `PeriodicOrbit`. With `stm`
    (`chief.with_stm()`), `optics` starts each deputy from the linearised solution
    δv = Φ_rv⁻¹ (I − Φ_rr) δr instead of the chief's velocity, and its chord steps use the
    chief's Φ_rv(T) (no tangents): for km-size offsets one step then reaches the tolerance.
    """

    state0: Float[Array, "6"]
    period: Array
    t0: Array
    args: object
    vector_field: Callable = eqx.field(static=True, default=cr3bp_rhs)
    stm: Array | None = None
    integrator: Integrator = Integrator()
    relative: bool = eqx.field(static=True, default=False)

    def __init__(
        self,
        state0,
        period,
        *,
        t0: ArrayLike = 0.0,
        args=None,
        vector_field=cr3bp_rhs,
        stm=None,
        integrator: Integrator = Integrator(),
        relative: bool = False,
    ):
        check_x64()
        check_state(state0, 6, "chief state0")
        if not isinstance(integrator, Integrator):
            raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
        if integrator.steps is not None and integrator.steps < _MIN_CHIEF_STEPS:
            raise JaxffInputError(
                f"Integrator(steps={integrator.steps}) cannot resolve a chief period: use steps >= {_MIN_CHIEF_STEPS} "
                "(120 for a Sun–Earth halo) or the adaptive default"
            )
        self.state0 = jnp.asarray(state0, dtype=float)
        self.period = jnp.asarray(period, dtype=float)
        self.t0 = jnp.asarray(t0, dtype=float)
        self.args = args
        self.vector_field = vector_field
        self.stm = None if stm is None else jnp.asarray(stm, dtype=float)
        self.integrator = integrator
        self.relative = bool(relative)

    @classmethod
    def from_orbit(cls, orbit, *, with_stm: bool = False, integrator: Integrator = Integrator()) -> Chief:
        """A chief on a CR3BP `PeriodicOrbit` (x–z plane start, t0 = 0)."""
        chief = cls(orbit.state0, orbit.period, args=orbit.mu, integrator=integrator)
        return chief.with_stm() if with_stm else chief

    def with_stm(self) -> Chief:
        """This chief with its one-period state transition matrix attached (`jax.jacfwd`
        through the chief's `integrator`)."""
        return Chief(
            self.state0,
            self.period,
            t0=self.t0,
            args=self.args,
            vector_field=self.vector_field,
            stm=_monodromy(self),
            integrator=self.integrator,
            relative=self.relative,
        )

    def linear_velocity(self, offset: Float[ArrayLike, "... 3"]) -> Float[Array, "... 3"]:
        """Deputy velocities of the OPTICs problem linearised about the chief (needs `stm`):
        Φ_rr δr + Φ_rv δv = δr after one period, δv = Φ_rv⁻¹ (I − Φ_rr) δr."""
        if self.stm is None:
            raise JaxffInputError("this Chief has no stm: use chief.with_stm()")
        rr, rv = self.stm[:3, :3], self.stm[:3, 3:]
        dv = jnp.linalg.solve(rv, (jnp.eye(3) - rr) @ jnp.reshape(offset, (-1, 3)).T).T
        return (self.state0[3:] + dv).reshape(jnp.shape(offset))


def _period_map(chief, x):
    """φ(t₀ + T; t₀, x) by the chief's integrator (inf where an adaptive solve fails)."""
    return chief.integrator.flow(chief.vector_field, x, chief.t0, chief.t0 + chief.period, chief.args)


@eqx.filter_jit
def _monodromy(chief):
    return jax.jacfwd(lambda s: _period_map(chief, s))(chief.state0)


def formation_offset(rho: ArrayLike, alpha: ArrayLike, beta: ArrayLike) -> Float[Array, "... 3"]:
    """Deputy offset of thesis eq. 4-20 in synodic axes:
    (ρ cos α cos β, ρ cos α sin β, ρ sin α).

    **Arguments:** `rho` > 0 in the chief's length unit (nondimensional; a value
    ≥ 1e-3 warns: 1e-3 AU is 150 000 km, so km were probably passed), elevation `alpha`
    and azimuth `beta` in radians (an array whose every nonzero value exceeds 2π warns:
    degrees). Broadcasts.

    **Returns:** `(..., 3)` offsets, in the unit of `rho`.
    """
    check_x64()
    rho, a, b = (jnp.asarray(v, dtype=float) for v in (rho, alpha, beta))
    if is_concrete(rho) and np.any(np.asarray(rho) <= 0):
        raise JaxffInputError(f"rho must be > 0; got {np.asarray(rho)}")
    _warn_rho(rho, "rho")
    _warn_degrees(alpha=a, beta=b)
    return _offset(rho, a, b)


@jax.jit
def _offset(rho, a, b):  # one compiled call (eagerly, the ten operations cost ~1 ms)
    return jnp.stack(
        jnp.broadcast_arrays(rho * jnp.cos(a) * jnp.cos(b), rho * jnp.cos(a) * jnp.sin(b), rho * jnp.sin(a)), axis=-1
    )


class FormationDesign(SolverResult):
    """OPTICs result for one or many deputies (a `SolverResult`).

    **Fields:** `state0` `(..., 6)` deputy initial states; `offset` `(..., 3)`;
    `converged` (`status == Status.CONVERGED`), `iterations` (Newton steps),
    `residual` (max |r(t₀+T) − r(t₀)|, nondimensional), `status` (`jaxff.Status`),
    `condition` (2-norm condition number of Φ_rv at the answer), each shaped `(...)`.
    """

    state0: Array
    offset: Array
    converged: Array
    iterations: Array
    residual: Array
    status: Array
    condition: Array


def _return_residual(chief, offset, v):
    """Eq. 4-18: r(t₀ + T) − r(t₀) for the deputy at r_c(t₀) + offset with velocity v; for a
    `relative` chief, the same of the position relative to the chief."""
    r0 = chief.state0[:3] + offset
    r1 = _period_map(chief, jnp.concatenate([r0, v]))[:3]
    if chief.relative:
        return r1 - _period_map(chief, chief.state0)[:3] - offset
    return r1 - r0


def _residual(v, args):
    chief, offset = args
    return _return_residual(chief, offset, v)


def _with_jacobians(v, args):
    """The residual and, from one forward pass with six tangents, ∂F/∂v = Φ_rv (Newton's
    Jacobian) and ∂F/∂offset = Φ_rr − I (the offset derivative, at no extra solve)."""
    chief, offset = args

    def f(w):
        r = _return_residual(chief, offset + w[:3], v + w[3:])
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(jnp.zeros(6))
    return r, (jac[:, 3:], jac[:, :3])


def _info(sol):
    # (iterations, residual, status, condition) as one float vector: the custom JVP's
    # non-differentiable outputs (integer outputs would need float0 tangents).
    return jnp.stack([sol.iterations, sol.residual, sol.status, sol.condition]).astype(float)


@functools.partial(jax.custom_jvp, nondiff_argnums=(5,))
def _implicit_velocity(chief, offset, v0, tol, max_iter, condition):
    """The OPTICs velocity v*(chief, offset), differentiable by the implicit function theorem.

    Newton (eq. 4-22, `newton_solve`) gives v* with F(v*; p) = 0, F the return residual.
    Its derivative is dv* = −(∂F/∂v)⁻¹ (∂F/∂p) dp: one 3×3 solve at the converged point,
    never a derivative of the Newton iterations (a custom JVP, cheaper than optimistix's
    `ImplicitAdjoint`: the offset tangents ride on Newton's own solves). Returns
    `(v*, info)` with info = (iterations, residual, status, condition) as floats.
    """
    sol = newton_solve(_residual, v0, (chief, offset), solver=Newton(tol, max_iter), condition=condition)
    return sol.value, _info(sol)


@functools.partial(_implicit_velocity.defjvp, symbolic_zeros=True)
def _implicit_velocity_jvp(condition, primals, tangents):
    chief, offset, v0, tol, max_iter = primals
    d_chief, d_offset = tangents[:2]  # v* depends on neither the first guess nor tol
    is_zero = lambda t: isinstance(t, SymbolicZero)  # noqa: E731
    if all(is_zero(t) for t in jax.tree_util.tree_leaves(d_chief, is_leaf=is_zero)):
        # Only the offset moves (the (α, β) gradients): ∂F/∂offset = Φ_rr − I rides on
        # Newton's own solves as three more tangents (Newton's Jacobian hook), so no
        # extra integration is needed.
        solver = Newton(tol, max_iter, jacobian="aux")
        sol = newton_solve(_with_jacobians, v0, (chief, offset), solver=solver, condition=condition)
        v = sol.value
        dv = jnp.zeros_like(v) if is_zero(d_offset) else -jnp.linalg.solve(sol.jacobian, sol.aux @ d_offset)
        info = _info(sol)
        return (v, info), (dv, jnp.zeros_like(info))
    d_chief = jax.tree_util.tree_map(
        lambda t: jnp.zeros(t.shape, t.dtype) if is_zero(t) else t, d_chief, is_leaf=is_zero
    )
    d_offset = jnp.zeros_like(offset) if is_zero(d_offset) else d_offset
    v, info = _implicit_velocity(chief, offset, v0, tol, max_iter, condition)

    def along(w):  # F(v + w[:3]; p + w[3] dp): one forward pass gives ∂F/∂v (Φ_rv) and ∂F/∂p dp
        c = jax.tree_util.tree_map(lambda x, d: x if d.dtype == jax.dtypes.float0 else x + w[3] * d, chief, d_chief)
        return _return_residual(c, offset + w[3] * d_offset, v + w[:3])

    jac = jax.jacfwd(along)(jnp.zeros(4))
    dv = -jnp.linalg.solve(jac[:, :3], jac[:, 3])
    return (v, info), (dv, jnp.zeros_like(info))


#: Chord steps of the single-deputy solve (`_chord_velocity`) before Newton takes over: the
#: contraction factor is ‖Φ_rv(v₀)⁻¹ Φ_rv(v) − I‖ = O(|v − v₀|), ~1e-5 for a 1-km deputy
#: (two steps from the chief's velocity reach 1e-13), ~1e-2 at 1 000 km.
_CHORD_STEPS = 8


def _chord_primal(chief, offset, v0, tol, max_iter, condition):
    """The OPTICs velocity by chord steps, then Newton: `(v*, info)` as `_implicit_velocity`.

    One forward pass with three tangents gives F(v₀) and Φ_rv(v₀) (autodiff, as Newton's;
    for a chief that carries its `stm`, the chief's Φ_rv(T) and one plain pass); then chord
    steps v ← v − Φ_rv(v₀)⁻¹ F(v), each one plain return map (no tangents, ~1/7
    of a Newton evaluation), while the residual decreases, up to min(`_CHORD_STEPS`,
    `max_iter`). Converged means what it means for Newton: max|F| ≤ `tol` by the chief's
    integrator. A deputy the chord steps do not converge goes on by Newton (`newton_solve`,
    the previous path) from its best iterate with the iterations left. `iterations` counts
    chord and Newton steps; `condition` is that of the chord Jacobian when the chord steps
    converge (it differs from the answer's Φ_rv's by O(|v* − v₀|), or O(ρ) for the chief's).
    """

    if chief.stm is not None:  # the chief's own Φ_rv(T): no tangents at all (contraction O(ρ))
        jac, f0 = chief.stm[:3, 3:], _return_residual(chief, offset, v0)
    else:

        def first(w):
            r = _return_residual(chief, offset, v0 + w)
            return r, r

        jac, f0 = jax.jacfwd(first, has_aux=True)(jnp.zeros(3))
    lu = jax.scipy.linalg.lu_factor(jac)
    steps = jnp.minimum(_CHORD_STEPS, max_iter)
    res0 = jnp.max(jnp.abs(f0))
    res0 = jnp.where(jnp.isfinite(res0), res0, jnp.inf)

    def cond(c):
        k, _, _, res, stalled = c
        return (k < steps) & (res > tol) & ~stalled

    def body(c):
        k, v, f, res, _ = c
        v_new = v - jax.scipy.linalg.lu_solve(lu, f)
        f_new = _return_residual(chief, offset, v_new)
        r_new = jnp.max(jnp.abs(f_new))
        better = jnp.isfinite(r_new) & (r_new < res)
        keep = lambda a, b: jnp.where(better, a, b)  # noqa: E731
        return k + better.astype(k.dtype), keep(v_new, v), keep(f_new, f), keep(r_new, res), ~better

    k, v, _, res, _ = jax.lax.while_loop(cond, body, (jnp.asarray(0, jnp.asarray(max_iter).dtype), v0, f0, res0, False))

    def done():
        cnd = _condition(jac) if condition else jnp.asarray(jnp.nan)
        status = solver_status(True, res, cnd if condition else None)
        return v, jnp.stack([k, res, status, cnd]).astype(float)

    def newton():
        sol = newton_solve(_residual, v, (chief, offset), solver=Newton(tol, max_iter - k), condition=condition)
        info = _info(sol)
        return sol.value, info.at[0].add(k)

    return jax.lax.cond(res <= tol, done, newton)


@functools.partial(jax.custom_jvp, nondiff_argnums=(5,))
def _chord_velocity(chief, offset, v0, tol, max_iter, condition):
    """`_implicit_velocity` solved by `_chord_primal` (the single-deputy default of
    `optics`). Its derivative is `_implicit_velocity`'s rule, unchanged: under `jacfwd`/`grad`
    the primal is Newton's, as before."""
    return _chord_primal(chief, offset, v0, tol, max_iter, condition)


@functools.partial(_chord_velocity.defjvp, symbolic_zeros=True)
def _chord_velocity_jvp(condition, primals, tangents):
    return _implicit_velocity_jvp(condition, primals, tangents)


def _deputy_tol(offset, tol, rtol=OPTICS_RTOL):
    """min(tol, rtol·|offset|) for a nonzero offset, `tol` for the chief itself (zero
    offset). A setting, not differentiated."""
    n = jnp.sqrt(jnp.sum(jax.lax.stop_gradient(offset) ** 2))
    return jnp.where(n > 0, jnp.minimum(tol, rtol * n), tol)


def _solve_one(chief, offset, v0, tol, max_iter, condition=True, chord=False):
    """One deputy: `(state0, info)`, info = (iterations, residual, status, condition).
    `tol` is the absolute cap; the deputy's tolerance is `_deputy_tol`. `chord`: solve by
    `_chord_velocity` (chord steps, then Newton) instead of Newton alone."""
    solve = _chord_velocity if chord else _implicit_velocity
    v, info = solve(chief, offset, v0, _deputy_tol(offset, tol), max_iter, condition)
    return jnp.concatenate([chief.state0[:3] + offset, v]), info


def _first_guess(chief, offsets):
    """Newton's first guesses `(n, 3)`: the linearised solution when the chief carries its
    STM, else the chief's velocity (thesis 4.3). Traced inside `optics` and the scan alike."""
    if chief.stm is not None:
        return chief.linear_velocity(offsets)
    return jnp.broadcast_to(chief.state0[3:], offsets.shape)


@aot
@eqx.filter_jit
def _optics_batch(chief, offsets, v0s, tol, max_iter, condition=True, chord=False):
    return jax.vmap(lambda o, v: _solve_one(chief, o, v, tol, max_iter, condition, chord))(offsets, v0s)


@aot
@eqx.filter_jit
def _optics_design(chief, offset, velocity_guess, tol, max_iter, chord=True):
    # The whole of `optics` after its input checks, as one compiled call: the first guesses,
    # the batch of solves and the result's fields (eagerly these dozen small operations
    # cost as much as the solve itself for one deputy).
    batch = offset.shape[:-1]
    flat = offset.reshape(-1, 3)
    if velocity_guess is not None:
        v0 = jnp.broadcast_to(jnp.asarray(velocity_guess, dtype=float), batch + (3,)).reshape(-1, 3)
    else:
        v0 = _first_guess(chief, flat)
    if flat.shape[0] == 1:
        # One deputy: no vmap, so the chord solve's lax.cond is a real branch (Newton runs only
        # where the chord steps stall).
        state, info = _solve_one(chief, flat[0], v0[0], tol, max_iter, chord=chord)
        states, info = state[None], info[None]
    else:
        # A batch: under vmap the lax.cond runs both sides (Newton's check pass for the lanes
        # the chord steps converged), still fewer tangent passes than Newton throughout.
        states, info = _optics_batch(chief, flat, v0, tol, max_iter, chord=chord)
    status = info[:, 2].astype(jnp.int32).reshape(batch)
    return FormationDesign(
        state0=states.reshape(batch + (6,)),
        offset=offset,
        converged=status == int(Status.CONVERGED),
        iterations=info[:, 0].astype(jnp.int32).reshape(batch),
        residual=info[:, 1].reshape(batch),
        status=status,
        condition=info[:, 3].reshape(batch),
    )


def optics(
    chief: Chief,
    offset: Float[ArrayLike, "... 3"],
    *,
    velocity_guess: Float[ArrayLike, "... 3"] | None = None,
    tol: float = 1e-13,
    max_iter: int = 30,
    method: str = "chord",
    throw: bool = True,
) -> FormationDesign:
    """OPTICs: deputy initial velocities for position periodicity over one chief period.

    **Arguments:**

    - `chief`: a `Chief` (or a `PeriodicOrbit`, wrapped with `Chief.from_orbit`); its
      `integrator` integrates the return map.
    - `offset`: `(3,)` or `(n, 3)` deputy offsets from the chief, nondimensional
      synodic (`formation_offset(rho_km / system.length_km, alpha, beta)`; an offset of
      length ≥ 1e-3 warns: km were probably passed); all deputies are solved as one `vmap`
      batch. A zero offset corrects the chief itself (Table 4.1).
    - `velocity_guess`: first guess; default the chief's velocity (thesis 4.3), or the
      linearised solution when the chief carries its `stm` (`Chief.with_stm`).
    - `tol`: convergence on max |Δr| ≤ min(`tol`, `OPTICS_RTOL` × |offset|), nondimensional
      (1e-13 ≈ 1.5 cm for Sun–Earth; `OPTICS_RTOL` = 1e-4 takes over below ρ ≈ 1e-9, 150 m,
      so the residual stays a fixed fraction of the formation size). A zero offset (the
      chief itself) uses `tol`. A nonzero offset below `RESOLVED_OFFSET` (5e-11: 7.5 m for
      Sun–Earth) is refused: the barycentric return map does not resolve it.
    - `max_iter`: Newton iteration limit (0 evaluates the guess).
    - `method`: "chord" (default): each deputy takes chord steps — Φ_rv from one forward
      pass with three tangents at the first guess (the chief's Φ_rv(T) when it carries its
      `stm`), then v ← v − Φ_rv⁻¹ Δr with one plain return map each (no tangents) — and goes
      on by Newton where they stall; `condition` is then the chord Jacobian's. "newton":
      Newton steps throughout (eq. 4-22; the previous default). Both converge by the same
      residual test; the answers agree to the return map's noise
      (tests/test_optics_defaults.py).
    - `throw`: raise `ConvergenceError` if any deputy fails (inside `jit`, an
      `EquinoxRuntimeError` through `eqx.error_if`); with `throw=False` a failure is
      reported in `status` and never raises.

    **Returns:** a `FormationDesign` shaped like `offset`.
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    offset = jnp.asarray(offset, dtype=float)
    check_state(offset, None, "offset")
    if offset.shape[-1] != 3:
        raise JaxffInputError(f"offset must be (..., 3); got shape {offset.shape}")
    if is_concrete(offset):
        norms = np.linalg.norm(np.asarray(offset), axis=-1)
        _warn_rho(norms, "|offset|")
        _check_resolved(norms, "|offset|")
    if method not in ("chord", "newton"):
        raise JaxffInputError(f"method must be 'chord' or 'newton'; got {method!r}")
    design = _optics_design(chief, offset, velocity_guess, dynamic(tol), dynamic(max_iter, int), method == "chord")
    concrete = is_concrete((tol, max_iter))
    detail = (
        f"residual is max|r(t0 + T) - r(t0)| (nondimensional), tol = min({tol:.1e}, {OPTICS_RTOL:g} |offset|)"
        if concrete
        else ""
    )
    return raise_if_failed(design, throw, "optics", detail, int(max_iter) if concrete else None)
