"""Gradient-based formation design (beyond the thesis's grid search, 4.3.2).

A formation statistic as a differentiable function of the offset angles,

    J(α, β) = σ_req(ρ(t; v*(α, β))) / ρ_req     (or σ / ρ_req, max_dev / ρ_req),

where v*(α, β) is the OPTICs velocity. Its derivative goes through v* by the implicit
function theorem (`_optics._implicit_velocity`: one 3×3 solve with Φ_rv at the
converged point, not a derivative of the Newton iterations), then through the sampled
propagation in forward mode (diffrax `ForwardMode`), so `jax.jacfwd` gives ∇J with
one tangent per parameter riding on the same solves. Reverse mode (`jax.grad`) is not
supported: diffrax's forward-mode solve cannot be transposed.

`optimise_alpha` minimises J over α at fixed β with optax's L-BFGS.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike

from .._aot import aot
from .._errors import ConvergenceError, JaxffInputError
from .._propagate import Integrator
from .._status import Status
from ._metrics import N_SAMPLES, _as_chief, _check_sampling, _samples, _stats, _trajectory
from ._optics import _implicit_velocity, formation_offset

__all__ = ["AlphaOptimisation", "formation_gradient", "formation_objective", "optimise_alpha"]

_INDEX = {"sigma": 0, "sigma_req": 1, "max_dev": 2}


def formation_objective(
    chief,
    rho: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
    *,
    statistic: str = "sigma_req",
    n_samples: int = N_SAMPLES,
    tol: float = 1e-13,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
) -> Array:
    """A deputy's ρ(t) statistic over one chief period, relative to ρ_req (dimensionless).

    Differentiable with `jax.jacfwd`/`jax.jvp` in `alpha`, `beta`, `rho` (and the
    chief's state). Same sampling as `formation_scan`, so on a grid point the value
    equals the scan's statistic divided by ρ.

    **Arguments:** `chief`; `rho` required distance (nondimensional); `alpha`, `beta`
    radians; `statistic` `"sigma_req"` (default), `"sigma"` or `"max_dev"` (max_dev is
    only piecewise smooth); `tol`, `max_iter` of OPTICs (whose return map the chief's
    integrator integrates); `integrator` of the sampled ρ(t) (adaptive, default
    rtol = atol = 1e-13).

    **Returns:** a scalar array.
    """
    chief, rho, solve = _prepare(chief, rho, statistic, n_samples, tol, max_iter, integrator)
    return _objective(chief, rho, jnp.asarray(alpha, dtype=float), jnp.asarray(beta, dtype=float), *solve)


def _prepare(chief, rho, statistic, n_samples, tol, max_iter, integrator):
    # Shared by formation_objective and formation_gradient: checks, and the solver
    # settings as arrays (changing them, or the statistic, reuses the compilation).
    if statistic not in _INDEX:
        raise JaxffInputError(f"statistic must be one of {tuple(_INDEX)}; got {statistic!r}")
    integrator = _check_sampling(integrator)
    solve = (
        jnp.asarray(tol, dtype=float),
        jnp.asarray(max_iter),
        jnp.asarray(_INDEX[statistic]),
        int(n_samples),
        integrator,
    )
    return _as_chief(chief), jnp.asarray(rho, dtype=float), solve


@aot
@eqx.filter_jit
def _objective(chief, rho, alpha, beta, tol, max_iter, statistic, n_samples, integrator):
    offset = formation_offset(rho, alpha, beta)
    # No condition number: the objective does not report it.
    v, info = _implicit_velocity(chief, offset, chief.state0[3:], tol, max_iter, False)
    ts = _samples(chief, n_samples)
    yd = _trajectory(chief, jnp.concatenate([chief.state0[:3] + offset, v]), ts, integrator, forward=True)
    yc = _trajectory(chief, chief.state0, ts, integrator, forward=True)
    r = jnp.linalg.norm(yd[:, :3] - yc[:, :3], axis=-1)
    j = jnp.stack(_stats(r, rho)[:3])[statistic] / rho  # statistic: an index array (no recompile)
    return jnp.where(info[2] == int(Status.CONVERGED), j, jnp.nan)  # NaN where OPTICs failed


@aot
@eqx.filter_jit
def _value_and_grad(chief, rho, angles, tol, max_iter, statistic, n_samples, integrator):
    f = lambda ab: _objective(chief, rho, ab[0], ab[1], tol, max_iter, statistic, n_samples, integrator)  # noqa: E731

    def value_twice(ab):
        y = f(ab)  # one traced solve: the primal is also the aux output
        return y, y

    g, val = jax.jacfwd(value_twice, has_aux=True)(angles)
    return val, g


def formation_gradient(
    chief,
    rho: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
    *,
    statistic: str = "sigma_req",
    n_samples: int = N_SAMPLES,
    tol: float = 1e-13,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
) -> tuple[Array, Array]:
    """`formation_objective` and its gradient (∂J/∂α, ∂J/∂β) per radian, in one forward-mode pass.

    **Returns:** `(J, grad)` with `grad` of shape `(2,)`.
    """
    chief, rho, solve = _prepare(chief, rho, statistic, n_samples, tol, max_iter, integrator)
    angles = jnp.stack([jnp.asarray(alpha, dtype=float), jnp.asarray(beta, dtype=float)])
    return _value_and_grad(chief, rho, angles, *solve)


class AlphaOptimisation(eqx.Module):
    """Result of `optimise_alpha`.

    **Fields:** `alpha` the optimum elevation (radians); `beta`; `value` the statistic
    there (÷ ρ_req); `gradient` dJ/dα there (per radian); `history` `(k, 3)` rows of
    (α, J, dJ/dα) per step; `steps`; `converged` (|Δα| < `xtol`).
    """

    alpha: float
    beta: float
    value: float
    gradient: float
    history: np.ndarray
    steps: int
    converged: bool


def optimise_alpha(
    chief,
    rho: float,
    alpha0: float,
    beta: float = 0.0,
    *,
    statistic: str = "sigma_req",
    max_steps: int = 20,
    xtol: float = 1e-4,
    max_step: float = np.radians(10.0),
    n_samples: int = N_SAMPLES,
    throw: bool = True,
    **tolerances,
) -> AlphaOptimisation:
    """Minimise a formation statistic over the elevation α at fixed β by L-BFGS (optax).

    Each step evaluates J and dJ/dα together (`jax.jacfwd` through OPTICs by implicit
    differentiation); the optax L-BFGS direction is capped at `max_step` (a trust
    region: far from the minimum J is not quadratic); the first step is a unit
    gradient step capped the same way. Where J is concave (negative secant curvature)
    the L-BFGS direction would climb: the memory is reset and a capped steepest-descent
    step taken instead, so the iteration only stops at a minimum.

    **Arguments:** `chief`; `rho` (nondimensional); `alpha0`, `beta` radians (the
    thesis's scans start from 90°); `statistic` as `formation_objective`; `max_steps`;
    `xtol` convergence on |Δα| (radians; 1e-4 ≈ 0.006°); `max_step` radians;
    `throw` raise `ConvergenceError` if not converged; `tolerances` (`tol`,
    `max_iter`, `integrator`) go to `formation_objective`.

    **Returns:** an `AlphaOptimisation`.
    """
    chief = _as_chief(chief)
    kw: dict[str, Any] = dict(statistic=statistic, n_samples=int(n_samples))
    kw.update(tolerances)
    solver = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0))
    params = jnp.asarray(float(alpha0))
    state = solver.init(params)
    history, converged = [], False
    for k in range(int(max_steps)):
        val, grad = formation_gradient(chief, rho, params, beta, **kw)
        g = grad[0]
        history.append((float(params), float(val), float(g)))
        if not np.isfinite(float(val)):
            break
        updates, state = solver.update(g, state, params)
        step = float(jnp.clip(jnp.asarray(updates), -max_step, max_step))  # updates: a scalar array (params is)
        if step * float(g) >= 0 and float(g) != 0:
            # Not a descent direction: the secant pair had negative curvature (J concave
            # there). Restart L-BFGS with a capped steepest-descent step.
            state = solver.init(params)
            step = -float(np.sign(g)) * float(max_step)
        if abs(step) < xtol:
            converged = True
            break
        params = params + step
    a, v, g = history[-1]
    result = AlphaOptimisation(
        alpha=a,
        beta=float(beta),
        value=v,
        gradient=g,
        history=np.array(history),
        steps=len(history),
        converged=converged,
    )
    if throw and not converged:
        raise ConvergenceError(
            f"optimise_alpha did not converge in {len(history)} steps: last α = {np.degrees(a):.4f}°, "
            f"J = {v:.6g}, dJ/dα = {g:.3e} per rad"
        )
    return result
