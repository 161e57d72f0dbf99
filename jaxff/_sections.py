"""Surface-of-section crossings: the first crossing (differentiable) and Poincaré maps.

A section is the hyperplane g(X) = X[index] − value = 0 (e.g. y = 0 for the x–z
plane of symmetric orbits, thesis 3.2.2 method 2; App G). Crossings are bracketed
on a sampled trajectory, located on diffrax's dense interpolant by a safeguarded
Newton iteration, and — for `first_crossing` — finished with one exact step so that
derivatives are those of the implicit function t*(X₀) defined by g(X(t*; X₀)) = 0:

    dX(t*)/dX₀ = Φ − f (∂g/∂X · Φ) / (∂g/∂X · f)     (e.g. Howell 1984, eq. 10).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._errors import JaxffInputError, check_state, check_x64
from ._propagate import _as_arrays, _sampled, flow
from ._typing import RealScalarLike

__all__ = ["Crossing", "SectionCrossings", "first_crossing", "section_crossings", "poincare_map"]


class Crossing(eqx.Module):
    """One section crossing: `t` (time), `state` `(d,)`, `found` (bool)."""

    t: Array
    state: Array
    found: Array


class SectionCrossings(eqx.Module):
    """Crossings of one or many trajectories, padded to a fixed count.

    **Fields:** `ts` `(..., K)`, `states` `(..., K, d)` (NaN where no crossing),
    `count` `(...)` crossings found (≤ K).
    """

    ts: Array
    states: Array
    count: Array


def _dense(vector_field, state0, t0, t1, args, n_grid, rtol, atol):
    ts = jnp.linspace(t0, t1, n_grid)
    return ts, _sampled(vector_field, state0, t0, t1, args, ts, rtol=rtol, atol=atol, dense=True)


def _refine(vector_field, args, sol, index, value, a, b, iters=30):
    # Safeguarded Newton on the dense interpolant: Newton steps that leave the
    # bracket [a, b] are replaced by bisection; the bracket shrinks every step.
    def g(t):
        return sol.evaluate(t)[index] - value

    ga = g(a)

    def body(_, carry):
        a, b, ga, t = carry
        x = sol.evaluate(t)
        gt = x[index] - value
        dg = vector_field(t, x, args)[index]
        same = jnp.sign(gt) == jnp.sign(ga)
        a, ga = jnp.where(same, t, a), jnp.where(same, gt, ga)
        b = jnp.where(same, b, t)
        tn = t - gt / dg
        ok = (tn > jnp.minimum(a, b)) & (tn < jnp.maximum(a, b)) & jnp.isfinite(tn)
        return a, b, ga, jnp.where(ok, tn, 0.5 * (a + b))

    t0 = a - ga * (b - a) / (g(b) - ga)
    _, _, _, t = jax.lax.fori_loop(0, iters, body, (a, b, ga, t0))
    return t


def _brackets(ts, gs, direction):
    s0, s1 = gs[:-1], gs[1:]
    change = (s0 * s1 < 0) | ((s1 == 0) & (s0 != 0))
    if direction > 0:
        change &= s1 > s0
    elif direction < 0:
        change &= s1 < s0
    return change & jnp.isfinite(s0) & jnp.isfinite(s1)


def _check(index, state0, direction):
    check_x64()
    check_state(state0, None, "state0")
    if direction not in (-1, 0, 1):
        raise JaxffInputError(f"direction must be -1, 0 or +1; got {direction!r}")
    d = jnp.shape(state0)[-1]
    if not 0 <= index < d:
        raise JaxffInputError(f"index must be in [0, {d}); got {index!r}")


def first_crossing(
    vector_field: Callable,
    state0: Float[ArrayLike, " d"],
    args=None,
    *,
    t0: ArrayLike = 0.0,
    t_max: ArrayLike = 2.0 * jnp.pi,
    index: int = 1,
    value: RealScalarLike = 0.0,
    direction: int = 0,
    n_grid: int = 256,
    rtol: float = 1e-13,
    atol: float = 1e-13,
) -> Crossing:
    """First crossing of X[index] = value after `t0` (before `t_max`).

    Differentiable in `state0` and `args` (forward mode): the crossing time and
    state are the implicit functions of the initial state (module docstring).

    **Arguments:**

    - `vector_field`, `state0`, `args`: as for `propagate`.
    - `t0`, `t_max`: search window (vector field's time unit). A crossing at `t0`
      itself (where X₀ lies on the section) is not counted.
    - `index`, `value`: the section X[index] = value (default y = 0).
    - `direction`: +1 only crossings with X[index] increasing, −1 decreasing, 0 any.
    - `n_grid`: samples used to bracket the crossing; the window is resolved to
      (t_max − t0)/n_grid, so two crossings closer than that can be missed.
    - `rtol`, `atol`: integrator tolerances.

    **Returns:** a `Crossing`; `found` is False (and `t`, `state` NaN) when there is
    no crossing in the window.
    """
    _check(index, state0, direction)
    return _first_crossing(
        vector_field,
        jnp.asarray(state0, dtype=float),
        _as_arrays(args),
        jnp.asarray(t0, dtype=float),
        jnp.asarray(t_max, dtype=float),
        index=index,
        value=float(value),
        direction=direction,
        n_grid=n_grid,
        rtol=rtol,
        atol=atol,
    )


def _first_crossing(vector_field, state0, args, t0, t_max, *, index, value, direction, n_grid, rtol, atol):
    x0 = jax.lax.stop_gradient(state0)
    a_args = jax.lax.stop_gradient(args)
    ts, sol = _dense(vector_field, x0, t0, t_max, a_args, n_grid, rtol, atol)
    assert sol.ys is not None  # saved at the ts grid (diffrax types ys as optional)
    gs = sol.ys[:, index] - value
    change = _brackets(ts, gs, direction)
    found = jnp.any(change)
    i = jnp.argmax(change)
    t_sg = _refine(vector_field, a_args, sol, index, value, ts[i], ts[i + 1])
    t_sg = jax.lax.stop_gradient(jnp.where(found, t_sg, 0.5 * (t0 + t_max)))
    # One exact step from the (non-differentiated) root gives the implicit derivative.
    x = flow(vector_field, state0, t0, t_sg, args, rtol=rtol, atol=atol, throw=False)
    fx = vector_field(t_sg, x, args)
    dt = -(x[index] - value) / fx[index]
    nan = jnp.nan
    return Crossing(t=jnp.where(found, t_sg + dt, nan), state=jnp.where(found, x + fx * dt, nan), found=found)


def section_crossings(
    vector_field: Callable,
    state0: Float[ArrayLike, " d"],
    args=None,
    *,
    t0: ArrayLike = 0.0,
    t_max: ArrayLike,
    index: int = 1,
    value: RealScalarLike = 0.0,
    direction: int = 0,
    max_crossings: int = 64,
    n_grid: int = 4096,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> SectionCrossings:
    """All crossings of X[index] = value on [t0, t_max] (up to `max_crossings`).

    Crossings come from the dense interpolant (not differentiated). Arguments as
    `first_crossing`; `n_grid` should resolve the fastest return to the section.

    **Returns:** a `SectionCrossings` with `ts (K,)`, `states (K, d)`, `count`.
    """
    _check(index, state0, direction)
    return _section_crossings(
        vector_field,
        jnp.asarray(state0, dtype=float),
        _as_arrays(args),
        jnp.asarray(t0, dtype=float),
        jnp.asarray(t_max, dtype=float),
        index=index,
        value=float(value),
        direction=direction,
        max_crossings=max_crossings,
        n_grid=n_grid,
        rtol=rtol,
        atol=atol,
    )


@eqx.filter_jit
def _section_crossings(
    vector_field, state0, args, t0, t_max, *, index, value, direction, max_crossings, n_grid, rtol, atol
):
    ts, sol = _dense(vector_field, state0, t0, t_max, args, n_grid, rtol, atol)
    assert sol.ys is not None  # saved at the ts grid (diffrax types ys as optional)
    gs = sol.ys[:, index] - value
    change = _brackets(ts, gs, direction)
    (idx,) = jnp.nonzero(change, size=max_crossings, fill_value=0)
    valid = jnp.arange(max_crossings) < jnp.sum(change)
    tc = jax.vmap(lambda i: _refine(vector_field, args, sol, index, value, ts[i], ts[i + 1]))(idx)
    xs = jax.vmap(sol.evaluate)(tc)
    return SectionCrossings(
        ts=jnp.where(valid, tc, jnp.nan),
        states=jnp.where(valid[:, None], xs, jnp.nan),
        count=jnp.minimum(jnp.sum(change), max_crossings),
    )


def poincare_map(
    vector_field: Callable,
    states0: Float[ArrayLike, "n d"],
    args=None,
    *,
    t_max: ArrayLike,
    index: int = 1,
    value: RealScalarLike = 0.0,
    direction: int = 1,
    max_crossings: int = 64,
    n_grid: int = 4096,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> SectionCrossings:
    """Poincaré map of a batch of initial states (thesis App G): every crossing of
    the section X[index] = value in the given `direction`, for each state, computed
    as one `vmap`-ed batch.

    **Arguments:** `states0` `(n, d)`; the rest as `section_crossings`.

    **Returns:** `SectionCrossings` with `ts (n, K)`, `states (n, K, d)`, `count (n,)`.
    """
    states0 = jnp.asarray(states0, dtype=float)
    if states0.ndim != 2:
        raise JaxffInputError(f"states0 must be (n, d); got shape {states0.shape}")
    _check(index, states0, direction)

    def one(s):
        return section_crossings(
            vector_field,
            s,
            args,
            t_max=t_max,
            index=index,
            value=value,
            direction=direction,
            max_crossings=max_crossings,
            n_grid=n_grid,
            rtol=rtol,
            atol=atol,
        )

    return jax.vmap(one)(states0)
