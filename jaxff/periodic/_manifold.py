"""Stable and unstable invariant manifolds of a periodic orbit (thesis 3.2.3.2, Fig. 3-7).

Seeding (Gómez, Jorba, Masdemont & Simó 1993; Koon et al. 2011 §4.4): let v be the
eigenvector of the monodromy matrix M = Φ(T, 0) for the real eigenvalue λ_u > 1
(unstable) or 1/λ_u (stable). At the point X(tᵢ) of the orbit the direction is
vᵢ = Φ(tᵢ, 0) v (the eigenvector of Φ(tᵢ + T, tᵢ)); the seeds are

    X(tᵢ) ± ε vᵢ / ‖vᵢ[:3]‖,

so ε is a position offset (nondimensional; ε = 1e-6 is 150 km for Sun–Earth).
Unstable seeds are integrated forward, stable ones backward, all as one batch: jaxff's
hand-batched adaptive Dopri8 (`jaxff._sampling.sampled_states`, each sample on its step's
dense-output polynomial), with diffrax's `SaveAt(ts)` under `vmap` as the fallback where a
lane fails or the step buffer overflows.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError, check_x64
from .._propagate import Integrator, _sampled, _ys
from .._sampling import _MAX_BUFFER, sampled_states
from ._correct import PeriodicOrbit
from ._stability import monodromy

__all__ = ["Manifold", "manifold"]


class Manifold(eqx.Module):
    """A bundle of trajectories on one invariant manifold of a periodic orbit.

    **Fields:**

    - `seeds` `(m, 6)`: initial states (m = `n_points` × number of branches).
    - `phases` `(m,)`: times tᵢ on the orbit the seeds start from.
    - `branch` `(m,)`: +1 or −1, the side of the orbit (sign of ε).
    - `ts` `(m, k)`: sample times (negative for the stable manifold).
    - `ys` `(m, k, 6)`: states; NaN past the point where an integration failed.
    - `kind`: `"stable"` or `"unstable"` (static).
    """

    seeds: Float[Array, "m 6"]
    phases: Array
    branch: Array
    ts: Array
    ys: Float[Array, "m k 6"]
    kind: str = eqx.field(static=True, default="unstable")


def manifold(
    orbit: PeriodicOrbit,
    *,
    kind: str = "unstable",
    n_points: int = 40,
    eps: float = 1e-6,
    t_final: float = 4.0,
    n_samples: int = 400,
    branches: tuple[int, ...] = (1, -1),
    integrator: Integrator = Integrator(rtol=1e-11, atol=1e-11),
) -> Manifold:
    """Stable or unstable manifold tube of a periodic orbit.

    **Arguments:**

    - `orbit`: a converged `PeriodicOrbit` (unstable: a real pair λ, 1/λ with λ > 1).
    - `kind`: `"unstable"` (integrated forward) or `"stable"` (backward).
    - `n_points`: seeds equally spaced in time along one period.
    - `eps`: position offset along the eigen-direction, nondimensional (> 0).
    - `t_final`: integration time, nondimensional (> 0; 2π ≈ one year Sun–Earth).
    - `n_samples`: samples per trajectory.
    - `branches`: sides to seed, any of +1, −1 (the two halves of the tube).
    - `integrator`: adaptive Dopri8 settings (`rtol`, `atol`, `max_steps`) of the seed
      and tube integrations (default rtol = atol = 1e-11); fixed `steps` are not
      accepted: a tube leaves the orbit's neighbourhood, where a fixed step size is
      not controlled. The monodromy uses `monodromy`'s default.

    **Returns:** a `Manifold`.
    """
    check_x64()
    if kind not in ("stable", "unstable"):
        raise JaxffInputError(f"kind must be 'stable' or 'unstable'; got {kind!r}")
    if not (eps > 0 and np.isfinite(eps)):
        raise JaxffInputError(f"eps must be > 0; got {eps!r}")
    if not (t_final > 0 and np.isfinite(t_final)):
        raise JaxffInputError(f"t_final must be > 0; got {t_final!r}")
    if not branches or any(b not in (1, -1) for b in branches):
        raise JaxffInputError(f"branches must be a non-empty tuple of +1/-1; got {branches!r}")
    if integrator.steps is not None or integrator.method != "dopri8":
        raise JaxffInputError(
            "manifold integrates adaptively with Dopri8: pass Integrator(rtol=..., atol=..., max_steps=...) "
            f"without steps or another method; got {integrator!r}"
        )
    m = np.asarray(monodromy(orbit))
    if not np.all(np.isfinite(m)):
        raise JaxffInputError("the orbit's monodromy matrix is not finite (is the orbit converged? see orbit.status)")
    w, v = np.linalg.eig(m)
    k = int(np.argmax(np.abs(w)))
    if abs(w[k].imag) > 1e-8 * abs(w[k]) or abs(w[k]) <= 1.0 + 1e-6:
        raise JaxffInputError(
            f"orbit has no real unstable eigenvalue (largest |λ| = {abs(w[k]):.6g}); no hyperbolic manifolds"
        )
    if kind == "stable":
        k = int(np.argmin(np.abs(w)))
    v0 = jnp.asarray(np.real(v[:, k]))
    phases = jnp.linspace(0.0, orbit.period, n_points, endpoint=False)
    b = jnp.asarray(branches, dtype=float)
    tf = float(t_final) if kind == "unstable" else -float(t_final)
    seeds = _seeds(orbit.mu, orbit.state0, v0, phases, b, eps=float(eps), integrator=integrator)
    ts = jnp.linspace(0.0, tf, int(n_samples))
    lanes = seeds.shape[0]
    # Step-buffer rows (sample-holding steps of the batch): 512 first (a tube of 4.7 time
    # units takes ~330 attempted steps), 4× more where that overflows, then diffrax.
    rows, limit = min(int(n_samples), 512), max(2, min(int(n_samples), _MAX_BUFFER // (7 * 6 * lanes)))
    while True:
        samples, _, _, _, ok, overflow = sampled_states(
            cr3bp_rhs,
            seeds,
            ts,
            orbit.mu,
            rtol=integrator.rtol,
            atol=integrator.atol,
            max_steps=integrator.max_steps,
            backward=tf < 0,
            max_rows=rows,
        )
        if not bool(overflow) or rows >= limit:
            break
        rows = min(4 * rows, limit)
    if bool(overflow) or not bool(jnp.all(ok)):  # diffrax: NaN only past each failure
        ys = _tube_diffrax(orbit.mu, seeds, t_final=tf, n_samples=int(n_samples), integrator=integrator)
    else:
        ys = samples
    ts = jnp.broadcast_to(ts, (lanes, int(n_samples)))
    nb = len(branches)
    return Manifold(seeds=seeds, phases=jnp.repeat(phases, nb), branch=jnp.tile(b, n_points), ts=ts, ys=ys, kind=kind)


@eqx.filter_jit
def _seeds(mu, state0, v0, phases, branches, *, eps, integrator):
    def seed_at(t):
        f = lambda x: integrator.flow(cr3bp_rhs, x, 0.0, t, mu)  # noqa: E731
        xt, vt = jax.jvp(f, (state0,), (v0,))  # X(tᵢ) and Φ(tᵢ, 0) v in one solve
        return xt, vt / jnp.linalg.norm(vt[:3])

    xs, vs = jax.vmap(seed_at)(phases)
    return (xs[:, None, :] + eps * branches[None, :, None] * vs[:, None, :]).reshape(-1, 6)


@eqx.filter_jit
def _tube_diffrax(mu, seeds, *, t_final, n_samples, integrator):
    ts = jnp.linspace(0.0, t_final, n_samples)

    def run(s):
        sol = _sampled(
            cr3bp_rhs,
            s,
            jnp.asarray(0.0),
            jnp.asarray(t_final),
            mu,
            ts,
            rtol=integrator.rtol,
            atol=integrator.atol,
            max_steps=integrator.max_steps,
        )
        assert sol.ys is not None  # saved at ts
        # Samples past a failure (diffrax fills them with inf) become NaN.
        ys = _ys(sol)
        return jnp.where(jnp.isfinite(ys), ys, jnp.nan)

    return jax.vmap(run)(seeds)
