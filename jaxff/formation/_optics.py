"""Formation design near L1/L2 by OPTICs (thesis 4.3, eq. 4-18 to 4-23).

A deputy starts at the chief's position plus an offset ρ̂(α, β) (eq. 4-20, synodic axes).
OPTICs ("optimal initial conditions") finds the deputy's initial velocity such that its
position one chief period later equals its initial position:

    r_d(t₀ + T; v) − r_d(t₀) = 0,      v ← v − Φ_rv⁻¹ Δr      (eq. 4-21, 4-22)

with Φ_rv = ∂r(T)/∂v from `jax.jacfwd` through the solve (the thesis's D_f of eq. 4-22).
The first guess is the chief's velocity (as the thesis). Works for any vector field
f(t, y, args): the CR3BP, or the disturbed model of thesis 4.2 (`perturbations`).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, ArrayLike, Float

from .._cr3bp import cr3bp_rhs
from .._errors import ConvergenceError, JaxffInputError, check_state, check_x64, is_concrete
from .._propagate import _rk8_fixed, flow, flow_stm
from .._status import solver_status
from ..periodic._correct import _newton

__all__ = ["Chief", "FormationDesign", "formation_offset", "optics"]


class Chief(eqx.Module):
    """The chief of a formation: its state at `t0`, its period and its dynamics.

    **Fields:** `state0` `(6,)` nondimensional synodic; `period` T; `t0` start time
    (nondimensional, since the model's epoch for a disturbed field); `args` of the
    field (μ for the CR3BP, a `DisturbedModel`); `vector_field` (static); `stm` the
    chief's Φ(t₀ + T, t₀) or None; `steps` (static): OPTICs' one-period return map by
    this many fixed Dopri8 steps instead of the adaptive solve (faster; 80 steps for a
    Sun–Earth halo agree with the adaptive solve to 1e-13 in the deputy velocity). `Chief.from_orbit(orbit)` wraps a CR3BP `PeriodicOrbit`.

    With `stm` (`chief.with_stm()`), `optics` starts each deputy from the linearised
    solution δv = Φ_rv⁻¹ (I − Φ_rr) δr instead of the chief's velocity: for km-size
    offsets one Newton step then reaches the tolerance (half the solves).
    """

    state0: Float[Array, "6"]
    period: Array
    t0: Array
    args: object
    vector_field: object = eqx.field(static=True, default=cr3bp_rhs)
    stm: Array | None = None
    steps: int | None = eqx.field(static=True, default=None)

    def __init__(self, state0, period, *, t0=0.0, args=None, vector_field=cr3bp_rhs, stm=None, steps=None):
        check_state(state0, 6, "chief state0")
        self.state0 = jnp.asarray(state0, dtype=float)
        self.period = jnp.asarray(period, dtype=float)
        self.t0 = jnp.asarray(t0, dtype=float)
        self.args = args
        self.vector_field = vector_field
        self.stm = None if stm is None else jnp.asarray(stm, dtype=float)
        if steps is not None and (int(steps) != steps or int(steps) < 8):
            raise JaxffInputError(f"steps must be an integer >= 8; got {steps!r}")
        self.steps = None if steps is None else int(steps)

    @classmethod
    def from_orbit(cls, orbit, *, with_stm: bool = False, steps: int | None = None) -> "Chief":
        """A chief on a CR3BP `PeriodicOrbit` (x–z plane start, t0 = 0)."""
        chief = cls(orbit.state0, orbit.period, args=orbit.mu, steps=steps)
        return chief.with_stm() if with_stm else chief

    def with_stm(self, *, rtol: float = 1e-13, atol: float = 1e-13) -> "Chief":
        """This chief with its one-period state transition matrix (`flow_stm`) attached."""
        _, phi = flow_stm(
            self.vector_field, self.state0, self.t0, self.t0 + self.period, self.args, rtol=rtol, atol=atol
        )
        return Chief(
            self.state0,
            self.period,
            t0=self.t0,
            args=self.args,
            vector_field=self.vector_field,
            stm=phi,
            steps=self.steps,
        )

    def linear_velocity(self, offset: Float[ArrayLike, "... 3"]) -> Float[Array, "... 3"]:
        """Deputy velocities of the OPTICs problem linearised about the chief (needs `stm`):
        Φ_rr δr + Φ_rv δv = δr after one period, δv = Φ_rv⁻¹ (I − Φ_rr) δr."""
        if self.stm is None:
            raise JaxffInputError("this Chief has no stm: use chief.with_stm()")
        rr, rv = self.stm[:3, :3], self.stm[:3, 3:]
        dv = jnp.linalg.solve(rv, (jnp.eye(3) - rr) @ jnp.reshape(offset, (-1, 3)).T).T
        return (self.state0[3:] + dv).reshape(jnp.shape(offset))


def formation_offset(rho: ArrayLike, alpha: ArrayLike, beta: ArrayLike) -> Float[Array, "... 3"]:
    """Deputy offset of thesis eq. 4-20 in synodic axes:
    (ρ cos α cos β, ρ cos α sin β, ρ sin α).

    **Arguments:** `rho` (any length unit, returned in it), elevation `alpha` and
    azimuth `beta` in radians. Broadcasts.

    **Returns:** `(..., 3)` offsets.
    """
    rho, a, b = (jnp.asarray(v, dtype=float) for v in (rho, alpha, beta))
    if is_concrete(rho) and np.any(np.asarray(rho) <= 0):
        raise JaxffInputError(f"rho must be > 0; got {np.asarray(rho)}")
    return _offset(rho, a, b)


@jax.jit
def _offset(rho, a, b):  # one compiled call (eagerly, the ten operations cost ~1 ms)
    return jnp.stack(
        jnp.broadcast_arrays(rho * jnp.cos(a) * jnp.cos(b), rho * jnp.cos(a) * jnp.sin(b), rho * jnp.sin(a)), axis=-1
    )


class FormationDesign(eqx.Module):
    """OPTICs result for one or many deputies.

    **Fields:** `state0` `(..., 6)` deputy initial states; `offset` `(..., 3)`;
    `converged`, `iterations`, `residual` (max |r(t₀+T) − r(t₀)|, nondimensional).
    """

    state0: Array
    offset: Array
    converged: Array
    iterations: Array
    residual: Array

    @property
    def status(self) -> Array:
        """`jaxff.Status` codes (as data), shaped like `converged`."""
        return solver_status(self.converged, self.residual)


def _return_residual(chief, offset, v, rtol, atol):
    """Eq. 4-18: r(t₀ + T) − r(t₀) for the deputy at r_c(t₀) + offset with velocity v."""
    r0 = chief.state0[:3] + offset
    x = jnp.concatenate([r0, v])
    if chief.steps is None:
        xf = flow(chief.vector_field, x, chief.t0, chief.t0 + chief.period, chief.args, rtol=rtol, atol=atol)
    else:
        xf = _rk8_fixed(chief.vector_field, x, chief.t0, chief.period / chief.steps, chief.steps, chief.args)
    return xf[:3] - r0


@functools.partial(jax.custom_jvp, nondiff_argnums=(5, 6))
def _implicit_velocity(chief, offset, v0, tol, max_iter, rtol, atol):
    """The OPTICs velocity v*(chief, offset), differentiable by the implicit function theorem.

    Newton (eq. 4-22) gives v* with F(v*; p) = 0, F the return residual. Its derivative
    is dv* = −(∂F/∂v)⁻¹ (∂F/∂p) dp: one 3×3 solve at the converged point, never a
    derivative of the Newton iterations themselves. Returns `(v*, iterations, residual)`.
    """
    v, k, res = _newton(lambda v: _return_residual(chief, offset, v, rtol, atol), v0, tol, max_iter)
    return v, k.astype(float), res


@functools.partial(_implicit_velocity.defjvp, symbolic_zeros=True)
def _implicit_velocity_jvp(rtol, atol, primals, tangents):
    chief, offset, v0, tol, max_iter = primals
    d_chief, d_offset = tangents[:2]  # v* depends on neither the first guess nor tol
    is_zero = lambda t: isinstance(t, SymbolicZero)  # noqa: E731
    if all(is_zero(t) for t in jax.tree_util.tree_leaves(d_chief, is_leaf=is_zero)):
        # Only the offset moves (the (α, β) gradients): ∂F/∂offset = Φ_rr − I rides on
        # Newton's own solves as three more tangents, so no extra integration is needed.
        def value_and_jac(v):
            def f(w):
                r = _return_residual(chief, offset + w[:3], v + w[3:], rtol, atol)
                return r, r

            jac, r = jax.jacfwd(f, has_aux=True)(jnp.zeros(6))
            return r, jac[:, 3:], jac  # jac = [Φ_rr − I | Φ_rv] at v

        v, k, res, jac = _newton(None, v0, tol, max_iter, value_and_jac=value_and_jac)
        dv = jnp.zeros_like(v) if is_zero(d_offset) else -jnp.linalg.solve(jac[:, 3:], jac[:, :3] @ d_offset)
        return (v, k.astype(float), res), (dv, jnp.zeros_like(res), jnp.zeros_like(res))
    d_chief = jax.tree_util.tree_map(
        lambda t: jnp.zeros(t.shape, t.dtype) if is_zero(t) else t, d_chief, is_leaf=is_zero
    )
    d_offset = jnp.zeros_like(offset) if is_zero(d_offset) else d_offset
    v, k, res = _implicit_velocity(chief, offset, v0, tol, max_iter, rtol, atol)

    def along(w):  # F(v + w[:3]; p + w[3] dp): one forward pass gives ∂F/∂v (Φ_rv) and ∂F/∂p dp
        c = jax.tree_util.tree_map(lambda x, d: x if d.dtype == jax.dtypes.float0 else x + w[3] * d, chief, d_chief)
        return _return_residual(c, offset + w[3] * d_offset, v + w[:3], rtol, atol)

    jac = jax.jacfwd(along)(jnp.zeros(4))
    dv = -jnp.linalg.solve(jac[:, :3], jac[:, 3])
    return (v, k, res), (dv, jnp.zeros_like(k), jnp.zeros_like(res))


def _solve_one(chief, offset, v0, tol, max_iter, rtol, atol):
    v, k, res = _implicit_velocity(chief, offset, v0, tol, max_iter, rtol, atol)
    return jnp.concatenate([chief.state0[:3] + offset, v]), k, res


@eqx.filter_jit
def _optics_batch(chief, offsets, v0s, tol, max_iter, rtol, atol):
    return jax.vmap(lambda o, v: _solve_one(chief, o, v, tol, max_iter, rtol, atol))(offsets, v0s)


def optics(
    chief: Chief,
    offset: Float[Array, "... 3"],
    *,
    velocity_guess: Float[Array, "... 3"] | None = None,
    tol: float = 1e-13,
    max_iter: int = 30,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    throw: bool = True,
) -> FormationDesign:
    """OPTICs: deputy initial velocities for position periodicity over one chief period.

    **Arguments:**

    - `chief`: a `Chief` (or a `PeriodicOrbit`, wrapped with `Chief.from_orbit`).
    - `offset`: `(3,)` or `(n, 3)` deputy offsets from the chief, nondimensional
      synodic (`formation_offset(rho / length_km, alpha, beta)`); all deputies are
      solved as one `vmap` batch. A zero offset corrects the chief itself (Table 4.1).
    - `velocity_guess`: first guess; default the chief's velocity (thesis 4.3), or the
      linearised solution when the chief carries its `stm` (`Chief.with_stm`).
    - `tol`: convergence on max |Δr| (1e-13 ≈ 1.5 cm for Sun–Earth).
    - `max_iter`, `rtol`, `atol`: Newton limit and integrator tolerances.
    - `throw`: raise `ConvergenceError` if any deputy fails (outside `jit`).

    **Returns:** a `FormationDesign` shaped like `offset`.
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    offset = jnp.asarray(offset, dtype=float)
    check_state(offset, None, "offset")
    if offset.shape[-1] != 3:
        raise JaxffInputError(f"offset must be (..., 3); got shape {offset.shape}")
    batch = offset.shape[:-1]
    flat = offset.reshape(-1, 3)
    if velocity_guess is None and chief.stm is not None:
        velocity_guess = chief.linear_velocity(flat).reshape(batch + (3,))
    v0 = (
        jnp.broadcast_to(chief.state0[3:], flat.shape)
        if velocity_guess is None
        else jnp.broadcast_to(jnp.asarray(velocity_guess, dtype=float), batch + (3,)).reshape(-1, 3)
    )
    states, k, res = _optics_batch(chief, flat, v0, jnp.asarray(tol), jnp.asarray(max_iter), rtol, atol)
    design = FormationDesign(
        state0=states.reshape(batch + (6,)),
        offset=offset,
        converged=(res <= tol).reshape(batch),
        iterations=k.reshape(batch),
        residual=res.reshape(batch),
    )
    if throw and is_concrete(design.converged) and not bool(jnp.all(design.converged)):
        bad = int(jnp.sum(~design.converged))
        raise ConvergenceError(
            f"optics: {bad} of {flat.shape[0]} deputies did not converge: worst residual "
            f"max|r(T) - r0| = {float(jnp.max(res)):.3e} > tol = {tol:.1e} after up to {int(jnp.max(k))} of {max_iter} iterations"
        )
    return design
