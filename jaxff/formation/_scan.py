"""α×β scans (thesis 4.3.2, 4.4.2: Figures 4-31 to 4-36, 4-73 to 4-78, Tables 4.8, 4.9,
4.15, 4.16): OPTICs for a deputy at every (α, β) of a grid, then its ρ(t) statistics.

The grid is flattened and processed in chunks; each chunk is one compiled, `vmap`-ed
batch, split across every local JAX device: the Newton scan by XLA's SPMD partitioner
(each device runs its share of the Newton solves and sampled propagations; the devices
only agree, by a scalar reduction, on when each loop ends), the linear scan by
`jax.shard_map` (no communication).

- CPU: expose the cores as devices before JAX starts,
  `XLA_FLAGS=--xla_force_host_platform_device_count=2` (two cores here);
- GPU: every visible GPU is a local device, nothing to set;
- several processes or hosts: call `jaxff.initialize_distributed(...)` (or
  `jax.distributed.initialize`) in each, then the same `formation_scan` call in each:
  process k computes the chunks j ≡ k (mod P), checkpoints them in `checkpoint/p<k>/`,
  and every process returns the whole scan, bit for bit the one-process result
  (`_distributed.py`, docs/distributed.md).

Finished chunks can be written to a folder (`checkpoint=`) and are skipped on a rerun,
so an interrupted scan resumes where it stopped. Each chunk carries the scan's full key
(`checkpoint_key`: grid, ρ, vector field and its arguments, tolerances, method,
samples, chief, jaxff version), checked before the chunk is reused: a chunk of another
scan is refused, a damaged one is named in a warning and recomputed. Chunks are written
atomically and durably (`jaxff._io.atomic_savez`), and the folder is locked while a scan
uses it (`jaxff._io.folder_lock`): a second writer is refused. docs/checkpoints.md has
the rules.
"""

from __future__ import annotations

import functools
import glob
import hashlib
import inspect
import json
import os
import re
import sys as _sys
import time
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import Array, ArrayLike

from .._aot import aot
from .._errors import JaxffInputError, JaxffWarning
from .._io import atomic_savez_arrays, atomic_write_bytes, folder_lock, remove_temporaries
from .._propagate import Integrator, _rk8_dense, _sampled, _ys, variational_rhs
from .._status import Status, combine_status, solver_status
from ._distributed import _check_same_call, _from_process_0, _gather_chunks, _layout, _owner, _process_folder
from ._metrics import (
    N_SAMPLES,
    STATISTICS,
    FormationStatistics,
    _as_chief,
    _batch_stats,
    _check_sampling,
    _samples,
    _stats,
)
from ._optics import (
    Chief,
    _check_resolved,
    _deputy_tol,
    _first_guess,
    _monodromy,
    _offset,
    _solve_one,
    _warn_degrees,
    _warn_rho,
)
from ._sampling import dopri8_sampled

__all__ = ["FormationScan", "checkpoint_key", "formation_scan"]

_STATS = STATISTICS
#: Bumped when the chunk files' contents change, so an old checkpoint folder is refused.
#: 3: every chunk carries the scan's full key (`checkpoint_key`) under `__key__`.
_CHECKPOINT_VERSION = 3
_KEY = "__key__"
_KEY_FILE = "key.json"


class FormationScan(FormationStatistics):
    """Statistics of an α×β scan, each `(len(betas), len(alphas))`, in ρ's units.

    **Fields:** `alphas`, `betas` (radians); `rho` (required distance); `sigma`,
    `sigma_req`, `max_dev`, `rho_min`, `rho_max` (`FormationStatistics`); `converged`
    (`status == Status.CONVERGED`), `residual` (OPTICs), `status` (`jaxff.Status`:
    the OPTICs solve's, NONFINITE where ρ(t)'s integration failed); `state0`
    `(nβ, nα, 6)` deputy states; `refined` (bool: the point's OPTICs and ρ(t) are
    nonlinear, by Newton — every point of a `"newton"` scan, none of a `"linear"` one, those
    whose bound exceeded the accuracy in `"auto"`); `error_bound` (the computed bound on
    the linear scan's error in every statistic, ρ's units; `"auto"` and `"linear"`, None
    for `"newton"`). Failed points have NaN statistics (never mixed into a
    minimum); `n_failed` counts them.
    `save(path)` / `FormationScan.load(path)` round-trip through `.npz` exactly.
    """

    alphas: Array
    betas: Array
    rho: Array
    sigma: Array
    sigma_req: Array
    max_dev: Array
    rho_min: Array
    rho_max: Array
    converged: Array
    residual: Array
    status: Array
    state0: Array
    refined: Array | None = None
    error_bound: Array | None = None

    @property
    def n_failed(self) -> int:
        return int(np.sum(~np.asarray(self.converged)))

    def best_alpha(self, statistic: str = "sigma_req") -> Array:
        """For each β, the grid α minimising `statistic` (thesis Tables 4.8, 4.15), radians."""
        if statistic not in _STATS[:3]:
            raise JaxffInputError(f"statistic must be one of {_STATS[:3]}; got {statistic!r}")
        return self.alphas[np.nanargmin(np.asarray(self.statistic(statistic)), axis=1)]

    def refined_alpha(self, statistic: str = "sigma_req", row: int = 0) -> float:
        """The minimising α of one β row, refined by a parabola through the grid minimum
        and its two neighbours (radians); the grid value at an end of the grid."""
        s = np.asarray(self.statistic(statistic))[row]
        a = np.asarray(self.alphas)
        i = int(np.nanargmin(s))
        if i == 0 or i == len(a) - 1:
            return float(a[i])
        y0, y1, y2 = s[i - 1 : i + 2]
        h = a[i + 1] - a[i]
        return float(a[i] + 0.5 * h * (y0 - y2) / (y0 - 2 * y1 + y2))

    def save(self, path, **metadata) -> None:
        """`jaxff.save(self, path, **metadata)`: exact `.npz` with a version header."""
        from .._persist import save

        save(self, path, **metadata)

    @classmethod
    def load(cls, path) -> "FormationScan":
        """`jaxff.load(path)`, checked to be a `FormationScan`."""
        from .._persist import load

        obj = load(path)
        if not isinstance(obj, cls):
            raise JaxffInputError(f"{path} holds a {type(obj).__name__}, not a FormationScan")
        return obj


def _with_stats_status(states, res, status, stats):
    # A point whose ρ(t) integration failed (non-finite statistics) is NONFINITE.
    bad = ~jnp.all(jnp.isfinite(jnp.stack(stats)), axis=0)
    return (states, res, combine_status(status, bad, Status.NONFINITE)) + tuple(stats)


def _chunk_core(chief, offsets, rho_req, ts, tol, max_iter, integrator):
    # As `optics`: the linearised solution seeds Newton when the chief has its STM.
    v0 = _first_guess(chief, offsets)
    states, info = jax.vmap(lambda o, v: _solve_one(chief, o, v, tol, max_iter))(offsets, v0)
    stats = _batch_stats(chief, states, rho_req, ts, integrator)
    return _with_stats_status(states, info[:, 1], info[:, 2].astype(jnp.int32), stats)


@aot
@eqx.filter_jit
def _scan_chunk(chief, offsets, rho_req, ts, tol, max_iter, integrator, mesh):
    if mesh is None:
        return _chunk_core(chief, offsets, rho_req, ts, tol, max_iter, integrator)
    # The deputies are split over the mesh by XLA's SPMD partitioner (the batch axis of
    # every array sharded, the chief replicated). Not `shard_map`: inside it lineax
    # refuses Newton's linear solves (the manual mesh's sharding enters the vector's
    # structure but not the operator's).
    batch = NamedSharding(mesh, PartitionSpec("devices"))
    offsets = jax.lax.with_sharding_constraint(offsets, batch)
    out = _chunk_core(chief, offsets, rho_req, ts, tol, max_iter, integrator)
    return jax.lax.with_sharding_constraint(out, batch)


def _dense_steps(n_samples, steps):
    # Fixed steps for uniform samples through the dense output: the smallest divisor of
    # n_samples − 1 that is at least `steps` (q = (n_samples − 1)/n samples per step).
    m = int(n_samples) - 1
    return next((d for d in range(int(steps), m + 1) if m % d == 0), None)


@aot
@eqx.filter_jit
def _chief_stm_samples(chief, ts):
    # Φ(t, t₀) along the chief at the sample times, by the chief's integrator. Fixed steps:
    # jacfwd through fixed Dopri8 steps sampled by the dense output (2.2 ms for 4 000
    # samples, 9e-12 relative from the adaptive answer; adaptive when no divisor of
    # n_samples − 1 fits); adaptive: the 42 variational equations at its rtol/atol.
    steps = chief.integrator.steps
    n = _dense_steps(ts.shape[0], steps) if steps is not None else None
    if n is not None:
        q = (ts.shape[0] - 1) // n
        flow_samples = lambda y: _rk8_dense(chief.vector_field, y, chief.t0, chief.period / n, n, q, chief.args)  # noqa: E731
        return jax.jacfwd(flow_samples)(chief.state0)
    y0 = jnp.concatenate([chief.state0, jnp.eye(6).ravel()])
    sol = _sampled(
        variational_rhs,
        y0,
        ts[0],
        ts[-1],
        (chief.vector_field, chief.args),
        ts,
        rtol=chief.integrator.rtol,
        atol=chief.integrator.atol,
        max_steps=chief.integrator.max_steps,
    )
    return _ys(sol)[:, 6:].reshape(-1, 6, 6)


@jax.jit
def _linear_chunk(phis, chief_state, offsets, rho_req):
    # Linearised OPTICs about the chief: Φ_rr δr + Φ_rv δv = δr at T, so δv = K δr with
    # K = Φ_rv⁻¹ (I − Φ_rr); then δr(t) = A(t) δr with A(t) = Φ_rr(t) + Φ_rv(t) K and
    # ρ(t)² = δrᵀ H(t) δr, H = AᵀA (six distinct entries). Written out, XLA fuses ρ and the
    # statistics into one loop over (deputy, sample) with six products per element: 2× faster
    # than |Φ_r(t) δX₀| over the 3×6 entries, 7× faster than an einsum and a transposed reduction.
    phi_t = phis[-1]
    k = jnp.linalg.solve(phi_t[:3, 3:], jnp.eye(3) - phi_t[:3, :3])
    dx = jnp.concatenate([offsets, offsets @ k.T], axis=-1)
    res = jnp.max(jnp.abs(dx @ phi_t[:3].T - offsets), axis=-1)  # the linear map's own return error
    res = jnp.where(jnp.all(jnp.isfinite(dx), axis=-1), res, jnp.inf)
    a = phis[:, :3, :3] + phis[:, :3, 3:] @ k
    h = jnp.einsum("tki,tkj->tij", a, a)
    sq = sum(
        (1.0 if i == j else 2.0) * offsets[:, i, None] * offsets[:, j, None] * h[None, :, i, j]
        for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    )
    states = chief_state[None] + dx
    return states, res, _stats(jnp.sqrt(sq), rho_req)


def _linear_core(phis, chief_state, offsets, rho_req, tol, cond):
    states, res, stats = _linear_chunk(phis, chief_state, offsets, rho_req)
    # The linear "solve" is one 3×3 solve with Φ_rv(T), the same for every deputy: its
    # condition number is the chief's (`cond`, replicated). A failed adaptive sampling
    # leaves every later sample inf, Φ(T) included, so `res` flags it (a finiteness test of
    # the statistics, as the Newton scan's, would cost a third of this chunk).
    status = solver_status(res <= tol, res, jnp.broadcast_to(cond, res.shape))
    return (states, res, status) + tuple(stats)


@aot
@eqx.filter_jit
def _linear_sharded(phis, chief_state, offsets, rho_req, tol, mesh):
    # The linear chunk with its deputies split over the mesh (Φ(t) replicated).
    cond = jnp.linalg.cond(phis[-1][:3, 3:])
    if mesh is None:
        return _linear_core(phis, chief_state, offsets, rho_req, tol, cond)
    batch, rep = PartitionSpec("devices"), PartitionSpec()
    core = jax.shard_map(
        _linear_core, mesh=mesh, in_specs=(rep, rep, batch, rep, rep, rep), out_specs=batch, check_vma=False
    )
    return core(phis, chief_state, offsets, rho_req, tol, cond)


# ------------------------------------------------ second-order bound and refinement

#: The pairs (i, j), i ≤ j, of the offset's components in the second-order term.
_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _second_order_rhs(t, y, args):
    # The chief x, a_i = Φ(t) u_i (3 directions) and c_p = Ψ(t)[u_i, u_j] for the six pairs:
    # ȧ = J a, ċ_p = J c_p + ∂²f[a_i, a_j] (the second-order variational equations).
    vector_field, inner = args
    x, a, c = y[:6], y[6:24].reshape(3, 6), y[24:].reshape(6, 6)
    jac = jax.jacfwd(vector_field, argnums=1)(t, x, inner)
    hess = jax.jacfwd(jax.jacfwd(vector_field, argnums=1), argnums=1)(t, x, inner)
    d2 = jnp.stack([jnp.einsum("kab,a,b->k", hess, a[i], a[j]) for i, j in _PAIRS])
    return jnp.concatenate([vector_field(t, x, inner), (a @ jac.T).ravel(), (c @ jac.T + d2).ravel()])


@aot
@eqx.filter_jit
def _second_order_samples(chief, ts, phis):
    """G_p(t) `(n_t, 6, 3)`, the second-order position error of the linear scan: for the offset
    δr the linear solution's error in the deputy's relative position is, to second order,

        e(t) = ½ Σ_ij δr_i δr_j G_ij(t),  G_ij(t) = Ψ_r(t)[u_i, u_j] − Φ_rv(t) Φ_rv(T)⁻¹ Ψ_r(T)[u_i, u_j]

    with u_i = (e_i, K e_i) the linear initial displacement per unit offset (K = Φ_rv⁻¹(I − Φ_rr)),
    Ψ the flow's second derivative (second-order variational equations along the chief, by
    the adaptive Dopri8 at the chief integrator's tolerances). The second term is the
    return condition's second-order velocity correction δv₂ = −½ Φ_rv(T)⁻¹ Σ δr_i δr_j Ψ_r(T)[u_i, u_j]
    propagated linearly. Also returns H `(6, 3)` = −Φ_rv(T)⁻¹ Ψ_r(T)[u_i, u_j] (δv₂'s coefficients)."""
    phi_t = phis[-1]
    k = jnp.linalg.solve(phi_t[:3, 3:], jnp.eye(3) - phi_t[:3, :3])
    u = jnp.concatenate([jnp.eye(3), k], axis=0).T  # (3, 6): u_i
    y0 = jnp.concatenate([chief.state0, u.ravel(), jnp.zeros(36)])
    integ = chief.integrator
    sol = _sampled(
        _second_order_rhs,
        y0,
        ts[0],
        ts[-1],
        (chief.vector_field, chief.args),
        ts,
        rtol=integ.rtol,
        atol=integ.atol,
        max_steps=integ.max_steps,
    )
    c = _ys(sol)[:, 24:].reshape(-1, 6, 6)[:, :, :3]  # Ψ_r(t)[u_i, u_j]
    dv = -jnp.linalg.solve(phi_t[:3, 3:], c[-1].T).T  # (6, 3)
    g = c + jnp.einsum("tab,pb->tpa", phis[:, :3, 3:], dv)
    return g, dv


def _pair_weights(offsets):
    # ½ δr_i δr_j summed over (i, j) and (j, i): ½ δr_i² on the diagonal, δr_i δr_j off it.
    return jnp.stack([(0.5 if i == j else 1.0) * offsets[:, i] * offsets[:, j] for i, j in _PAIRS], axis=-1)


#: The computed bound is this multiple of the second-order term's maximum over the period:
#: the statistics are 1-Lipschitz in the sup norm of ρ(t), and |ρ − ρ_lin| ≤ |e(t)| + O(ρ³);
#: the margin covers the third order (measured on the L1 30° grid against the Newton scan:
#: at 100, 1 000 and 10 000 km the true error is 1.00, 1.00 and 1.04 times the second-order
#: term's maximum, i.e. ≤ 0.52 of the bound; tests/test_formation_auto.py).
_BOUND_MARGIN = 2.0


@jax.jit
def _second_order_bound(g, offsets):
    # max_t |e(t)| per deputy, times the margin; and the second-order velocity correction's
    # weights (returned for the Newton seeds).
    w = _pair_weights(offsets)
    e = jnp.einsum("np,tpa->nta", w, g)
    return _BOUND_MARGIN * jnp.max(jnp.sqrt(jnp.sum(e * e, axis=-1)), axis=-1)


@eqx.filter_jit
def _refine_chunk_vmapped(chief, offsets, v0, vlim, rho_req, ts, tol, max_iter, integrator, mesh, vref=None):
    # The previous refinement (kept as the reference of tests/test_formation_newton.py): every
    # lane's Newton in one vmapped while loop (run as long as the slowest lane), then ρ(t) by
    # diffrax's SaveAt(ts). A root farther than `vlim` from its seed is DIVERGED.
    vref = v0 if vref is None else vref

    def core(offsets, v0, vlim, vref):
        states, info = jax.vmap(lambda o, v: _solve_one(chief, o, v, tol, max_iter))(offsets, v0)
        stats = _batch_stats(chief, states, rho_req, ts, integrator)
        status = info[:, 2].astype(jnp.int32)
        far = jnp.sqrt(jnp.sum((states[:, 3:] - vref) ** 2, axis=-1)) > vlim
        status = jnp.where((status == int(Status.CONVERGED)) & far, int(Status.DIVERGED), status)
        return _with_stats_status(states, info[:, 1], status, stats)

    if mesh is None:
        return core(offsets, v0, vlim, vref)
    batch = NamedSharding(mesh, PartitionSpec("devices"))
    offsets, v0, vlim, vref = (jax.lax.with_sharding_constraint(a, batch) for a in (offsets, v0, vlim, vref))
    return jax.lax.with_sharding_constraint(core(offsets, v0, vlim, vref), batch)


def _constrain(mesh, *arrays):
    # The batch axis of each array split over the mesh's devices (nothing without a mesh).
    if mesh is None:
        return arrays
    batch = NamedSharding(mesh, PartitionSpec("devices"))
    return tuple(jax.lax.with_sharding_constraint(a, batch) for a in arrays)


@aot
@eqx.filter_jit
def _chief_samples(chief, ts, integrator):
    # The chief's positions at `ts` and its end state, by the sampler of the deputies (so
    # their integration errors are alike), once per chunk.
    r, y1, _, overflow = dopri8_sampled(
        chief.vector_field,
        chief.state0[None],
        ts,
        chief.args,
        integrator.rtol,
        integrator.atol,
        integrator.max_steps,
        keep=3,
    )
    return r[0], y1[0], overflow


@aot
@eqx.filter_jit
def _sampled_pass(chief, offsets, v, chief_r, chief_end, rho_req, ts, tol, integrator, mesh):
    # Each deputy (r_c(t₀) + offset, v) integrated once, sampled at `ts` (`dopri8_sampled`):
    # its ρ(t) statistics and, from the step loop's own end state (that of the chief's
    # return map when `integrator` is the chief's), its return residual (eq. 4-18; the
    # relative one for a `relative` chief) and whether it meets the deputy's tolerance.
    offsets, v = _constrain(mesh, offsets, v)
    states = jnp.concatenate([chief.state0[:3] + offsets, v], axis=-1)
    r, y1, _, overflow = dopri8_sampled(
        chief.vector_field, states, ts, chief.args, integrator.rtol, integrator.atol, integrator.max_steps, keep=3
    )
    stats = _stats(jnp.linalg.norm(r - chief_r[None], axis=-1), rho_req)
    ret = y1[:, :3] - (chief_end[:3] + offsets if chief.relative else states[:, :3])
    res = jnp.where(jnp.all(jnp.isfinite(ret), axis=-1), jnp.max(jnp.abs(ret), axis=-1), jnp.inf)
    ok = res <= jax.vmap(lambda o: _deputy_tol(o, tol))(offsets)
    out = _constrain(mesh, ret, res, ok, *stats)
    return out[:3], out[3:], overflow


@aot
@eqx.filter_jit
def _newton_batch(chief, offsets, v0, tol, max_iter, mesh):
    # OPTICs by Newton for a batch of deputies (one vmapped while loop): velocities, residuals,
    # status.
    offsets, v0 = _constrain(mesh, offsets, v0)
    states, info = jax.vmap(lambda o, v: _solve_one(chief, o, v, tol, max_iter))(offsets, v0)
    return _constrain(mesh, states[:, 3:], info[:, 1], info[:, 2].astype(jnp.int32))


@aot
@eqx.filter_jit
def _chief_rv(chief):
    # Φ_rv(T) of the chief and its condition number: the chord iterations' Jacobian, and the
    # condition reported for the deputies they converge (their own Φ_rv is not formed; at
    # formation sizes it equals the chief's to O(ρ)).
    rv = _monodromy(chief)[:3, 3:]
    return rv, jnp.linalg.cond(rv)


def _buckets(chunk: int, n_dev: int):
    # The compiled batch sizes of the compacted passes: chunk/16, chunk/4 and chunk, each a
    # multiple of the device count (three compilations at most, whatever the straggler count).
    sizes = {max(n_dev, -(-max(chunk // q, 1) // n_dev) * n_dev) for q in (16, 4, 1)}
    top = -(-chunk // n_dev) * n_dev
    return sorted(s for s in sizes if s <= top)


def _take(a, idx, size):
    # a[idx] padded to `size` rows with copies of its last row (one compiled shape per bucket).
    return jnp.asarray(_pad(np.asarray(a)[idx], size))


#: Newton's first round of accepted steps before the compaction: the lanes still short of the
#: tolerance after it are gathered into a smaller batch for the rest of `max_iter` (the vmapped
#: while loop otherwise runs every lane as long as the slowest).
_FIRST_ROUND = 1

#: Chord steps (Newton steps with the chief's Φ_rv(T) as the Jacobian) before a deputy still
#: short of the tolerance goes to Newton. Their contraction factor is ‖Φ_rv,c⁻¹ Φ_rv,d − I‖ =
#: O(ρ): ~1e-2 at 1 000 km for the L1 halo (3 steps from the seed), ~1e-5 at 1 km (1 step).
_CHORD_STEPS = 8


def _refine_chunk(chief, offsets, v0, vlim, rho_req, ts, tol, max_iter, integrator, mesh, vref=None):
    """Newton refinement of a chunk of deputies from their seeds (the linear solution plus its
    second-order correction), then their nonlinear ρ(t) statistics: `(state0, residual,
    status, σ, σ_req, max_dev, ρ_min, ρ_max)`, the fields `_refine_chunk_vmapped` computes.

    When the sampling `integrator` is the chief's adaptive Dopri8 (the default):

    1. Sampled passes: each deputy is integrated once per pass, sampled at `ts`
       (`dopri8_sampled`); the step loop's end state is the return map's own computation,
       so the pass gives the return residual F (eq. 4-18) and ρ(t) from one integration.
       A deputy whose residual meets its tolerance (`_deputy_tol`, as `optics`) is
       converged, with the statistics of that very integration: at ρ = 1 km, 340 of 361
       seeds at once (0 steps), no Jacobian, no second integration.
    2. The others take a chord step v ← v − Φ_rv,c⁻¹ F (Φ_rv,c the chief's Φ_rv(T): a
       simplified Newton step, no tangents; the next pass evaluates it), up to
       `_CHORD_STEPS` = min(8, max_iter), only the unconverged lanes compacted into each
       pass. A deputy whose residual stops decreasing (or that uses them all) goes back
       to its best iterate and on to:
    3. Newton (`_solve_one`, the OPTICs solve), `max_iter` steps, compacted after
       `_FIRST_ROUND` (a Newton restarted at an accepted iterate takes the same steps: its
       state there is h = 1, no halvings); then one more sampled pass for its ρ(t).

    Any other sampling integrator: step 3 for every deputy, then its ρ(t) sampled. Every
    compacted batch is padded to one of `_buckets`. Converged means what it meant: the
    return residual ≤ the deputy's tolerance, by the chief's integrator. A root farther
    than `vlim` from its seed (in velocity; from `vref` when given) is a distant root, not
    this deputy's OPTICs: DIVERGED. A sampler that would need more than `_MAX_ROWS` stored
    steps (never for a halo period) falls back to `_refine_chunk_vmapped`.
    """
    m = offsets.shape[0]
    fallback = lambda: _refine_chunk_vmapped(  # noqa: E731
        chief, offsets, v0, vlim, rho_req, ts, tol, max_iter, integrator, mesh, vref
    )
    vref = np.asarray(v0 if vref is None else vref)
    n_dev = 1 if mesh is None else mesh.devices.size
    sizes = _buckets(m, n_dev)
    tol_j = jnp.asarray(tol, dtype=float)
    if not (integrator.method == "dopri8" and integrator.steps is None):
        return fallback()
    chief_r, chief_end, overflow = _chief_samples(chief, ts, integrator)
    if bool(overflow):
        return fallback()
    offsets_np, v = np.asarray(offsets), np.array(v0, dtype=float)
    res = np.full(m, np.inf)
    status = np.full(m, int(Status.MAX_ITERATIONS), dtype=np.int32)
    stats = [np.full(m, np.nan) for _ in _STATS]

    def batches(lanes):
        size = next((b for b in sizes if b >= lanes.size), sizes[-1])
        return size, [lanes[i : i + size] for i in range(0, lanes.size, size)]

    def sampled(lanes):
        # One sampled pass over `lanes` at their current v: (F, residual, ok, stats), or None
        # when the sampler's buffer overflows.
        size, parts = batches(lanes)
        outs = []
        for part in parts:
            (f, r, ok), st, over = _sampled_pass(
                chief,
                _take(offsets_np, part, size),
                _take(v, part, size),
                chief_r,
                chief_end,
                rho_req,
                ts,
                tol_j,
                integrator,
                mesh,
            )
            if bool(over):
                return None
            outs.append([np.asarray(a)[: part.size] for a in (f, r, ok, *st)])
        return [np.concatenate(c) for c in zip(*outs)]

    newton = np.arange(m)
    if integrator == chief.integrator:
        rv, cond = (np.asarray(a) for a in _chief_rv(chief))
        todo, newton = np.arange(m), []
        best, v_best = np.full(m, np.inf), v.copy()
        steps = min(_CHORD_STEPS, int(max_iter))
        for k in range(steps + 1):
            if todo.size == 0:
                break
            got = sampled(todo)
            if got is None:
                return fallback()
            f, r, ok, *st = got
            done = todo[ok]
            res[done] = r[ok]
            status[done] = np.asarray(solver_status(np.ones(done.size, bool), r[ok], cond))
            for s_, a in zip(stats, st):
                s_[done] = a[ok]
            better = ~ok & (r < best[todo])
            stuck = todo[~ok & ~better]  # no progress: back to the best iterate, then Newton
            v[stuck] = v_best[stuck]
            go = todo[better]
            if k == steps:
                newton.append(go)
            else:
                best[go], v_best[go] = r[better], v[go]
                v[go] = v[go] - np.linalg.solve(rv, f[better].T).T
            newton.append(stuck)
            todo = go if k < steps else todo[:0]
        newton = np.sort(np.concatenate(newton)) if newton else np.arange(0)
    todo = newton
    first = min(_FIRST_ROUND, int(max_iter))
    for it in (first, int(max_iter) - first):
        if todo.size == 0 or (it == 0 and todo is not newton):
            break
        size, parts = batches(todo)
        out = [], [], []
        for part in parts:
            got = _newton_batch(chief, _take(offsets_np, part, size), _take(v, part, size), tol_j, np.asarray(it), mesh)
            for o, g in zip(out, got):
                o.append(np.asarray(g)[: part.size])
        v[todo], res[todo], status[todo] = (np.concatenate(o) for o in out)
        todo = todo[status[todo] == int(Status.MAX_ITERATIONS)]
    if newton.size:
        got = sampled(newton)
        if got is None:
            return fallback()
        for s_, a in zip(stats, got[3:]):
            s_[newton] = a
    far = np.sqrt(np.sum((v - vref) ** 2, axis=-1)) > np.asarray(vlim)
    status = np.where((status == int(Status.CONVERGED)) & far, int(Status.DIVERGED), status)
    states = np.concatenate([np.asarray(chief.state0)[:3] + offsets_np, v], axis=-1)
    bad = ~np.all(np.isfinite(np.stack(stats)), axis=0)
    status = np.where((status == int(Status.CONVERGED)) & bad, int(Status.NONFINITE), status).astype(np.int32)
    return (states, res, status, *stats)


#: A refined root is flagged DIVERGED when it leaves its seed (in velocity) by more than this
#: multiple of the second-order velocity correction (plus the return map's noise floor).
_SEED_FACTOR = 100.0


def _mesh(devices):
    devices = jax.local_devices() if devices is None else list(devices)
    return None if len(devices) < 2 else Mesh(np.array(devices), ("devices",))


# ---------------------------------------------------------------- checkpoint key


def _digest(*parts) -> str:
    # sha256 over arrays (dtype, shape, bytes) and strings: equal exactly when the values are.
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, str):
            h.update(b"s" + p.encode())
        else:
            a = np.ascontiguousarray(np.asarray(p))
            h.update(f"a{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()[:32]


_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


def _callable_id(f, depth: int = 0) -> tuple[str, str]:
    """(qualified name, digest of the code and captured values) of a vector field: a
    function by its module, qualname, bytecode, names and constants with its closure's
    numbers/arrays; `functools.partial`, `jax.jit` wrappers and callable
    objects by what they wrap."""
    if isinstance(f, functools.partial):
        name, code = _callable_id(f.func, depth + 1)
        return f"partial({name})", _digest(code, _leaves_digest((f.args, f.keywords)))
    f = inspect.unwrap(f) if hasattr(f, "__wrapped__") else f
    code = getattr(f, "__code__", None)
    name = f"{getattr(f, '__module__', None) or '?'}.{getattr(f, '__qualname__', None) or type(f).__qualname__}"
    if code is None:  # a callable object (an eqx.Module field, ...): its type and its leaves
        return f"{type(f).__module__}.{type(f).__qualname__}", _leaves_digest(f)
    parts = [_code_id(code)]
    for cell in getattr(f, "__closure__", None) or ():
        try:
            v = cell.cell_contents
        except ValueError:  # an empty cell
            continue
        parts.append(_value_id(v, depth))
    return name, _digest(*parts)


def _code_id(code) -> str:
    # Bytecode, names and constants (nested functions' code included), not the file name
    # or line numbers: moving a function in its file keeps its key.
    consts = [_code_id(c) if inspect.iscode(c) else repr(c) for c in code.co_consts]
    return _digest(code.co_code.hex(), repr(code.co_names), repr(code.co_varnames), *consts)


def _value_id(v, depth: int) -> str:
    if isinstance(v, (bool, int, float, complex, str, bytes)) or v is None:
        return repr(v)
    if isinstance(v, (np.ndarray, np.generic, jax.Array)):
        return _digest(v)
    if callable(v) and depth < 4:
        return "".join(_callable_id(v, depth + 1))
    return _ADDRESS.sub("", f"<{type(v).__module__}.{type(v).__qualname__}>")


def _leaves_digest(tree) -> str:
    # A PyTree (the field's `args`: μ, a DisturbedModel …): its structure (static fields
    # included, addresses removed) and the exact bytes of every leaf.
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    parts = [_ADDRESS.sub("", str(treedef))]
    for v in leaves:
        parts.append(_value_id(v, 0))
    return _digest(*parts)


def _integrator_key(integrator: Integrator) -> dict:
    return dict(
        method=integrator.method,
        rtol=float(integrator.rtol),
        atol=float(integrator.atol),
        steps=None if integrator.steps is None else int(integrator.steps),
        max_steps=int(integrator.max_steps),
    )


def checkpoint_key(
    chief: Chief,
    rho: float,
    alphas: ArrayLike,
    betas: ArrayLike,
    n_samples: int,
    chunk: int,
    tol: float,
    max_iter: int,
    integrator: Integrator,
    method: str,
) -> dict:
    """The key that identifies a `formation_scan`'s checkpoint (a JSON object): two scans
    share chunks only if their keys are equal. It holds

    - `checkpoint_version`, `jaxff_version`;
    - `method`, `rho` (nondimensional), `tol`, `max_iter`, `n_samples`, `chunk`
      (after rounding to the device count), the grid shape and a digest of the exact
      `alphas` and `betas` (radians);
    - `integrator` (the ρ(t) sampling's) and `chief_integrator` settings;
    - `chief`: a digest of the chief's state0, period, t0 and STM;
    - `vector_field` (module.qualname) and `vector_field_code`: a digest of its bytecode,
      names and constants (not its file or line) and the numbers/arrays its closure captured (values read from globals are not
      seen: pass parameters through `args`);
    - `args`: a digest of the field's arguments (the PyTree's structure and static
      fields, and the bytes of every leaf: μ, a `DisturbedModel`'s epoch, SRP, planets…).

    Digests are sha256 (128 bits shown) of the exact bytes: equal values give equal keys,
    on any machine."""
    from .. import __version__

    chief = _as_chief(chief)
    alphas = np.atleast_1d(np.asarray(alphas, dtype=float))
    betas = np.atleast_1d(np.asarray(betas, dtype=float))
    field, code = _callable_id(chief.vector_field)
    stm = "none" if chief.stm is None else _digest(chief.stm)
    return dict(
        checkpoint_version=_CHECKPOINT_VERSION,
        jaxff_version=__version__,
        method=str(method),
        rho=float(rho),
        tol=float(tol),
        max_iter=int(max_iter),
        n_samples=int(n_samples),
        chunk=int(chunk),
        grid=[int(betas.shape[0]), int(alphas.shape[0])],
        alphas=_digest(alphas),
        betas=_digest(betas),
        integrator=_integrator_key(integrator),
        chief_integrator=_integrator_key(chief.integrator),
        chief=_digest(chief.state0, chief.period, chief.t0, stm),
        vector_field=field,
        vector_field_code=code,
        args=_leaves_digest(chief.args),
    )


_DIGESTS = ("alphas", "betas", "chief", "args", "vector_field_code")


def _differences(ours: dict, theirs: dict) -> str:
    # "rho (6.7e-09 there, 1.3e-08 here), integrator.rtol (…), args": what differs, with
    # the values where they are readable (digests are named only).
    shown = []
    for k in sorted(set(ours) | set(theirs)):
        a, b = ours.get(k), theirs.get(k)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            shown += [f"{k}.{s} ({b.get(s)!r} there, {a.get(s)!r} here)" for s in sorted(a) if a.get(s) != b.get(s)]
        elif k in _DIGESTS or isinstance(a, (dict, list)) or isinstance(b, (dict, list)):
            shown.append(k)
        else:
            shown.append(f"{k} ({b!r} there, {a!r} here)")
    return "differs in " + ", ".join(shown)


_CHUNK_RE = re.compile(r"chunk_(\d{6,})\.npz")


class _Checkpoint:
    """A checkpoint folder during one scan: locked (`_io.folder_lock`) while in use; on
    entry, leftover temporaries are removed, `key.json` and every `chunk_*.npz` are
    checked against the key (a different scan's file is refused; a damaged one is named
    in a warning and recomputed), and the verified chunks are returned by index."""

    _FIELDS = ("state0", "residual", "status") + _STATS

    def __init__(self, folder, key, n_chunks, chunk, n):
        self.folder, self.key, self.n_chunks, self.chunk, self.n = os.fspath(folder), key, n_chunks, chunk, n
        self.key = json.loads(json.dumps(key))  # as it reads back
        self._lock = None

    def __enter__(self) -> dict:
        if os.path.exists(self.folder) and not os.path.isdir(self.folder):
            raise JaxffInputError(f"checkpoint {self.folder} is a file, not a folder")
        os.makedirs(self.folder, exist_ok=True)
        self._lock = folder_lock(self.folder, "checkpoint folder")
        self._lock.__enter__()
        try:
            return self._open()
        except BaseException:
            self._lock.__exit__(None, None, None)
            raise

    def __exit__(self, *exc):
        assert self._lock is not None
        self._lock.__exit__(*exc)

    def _path(self, j: int) -> str:
        return os.path.join(self.folder, f"chunk_{j:06d}.npz")

    def _refuse(self, what: str, why: str):
        return JaxffInputError(
            f"checkpoint folder {self.folder} holds a different scan: {what} {why}; "
            "use an empty folder (or delete the folder to recompute)"
        )

    def _open(self) -> dict:
        remove_temporaries(self.folder)  # a killed writer's; we hold the lock
        key_path = os.path.join(self.folder, _KEY_FILE)
        rewrite = True
        if os.path.lexists(key_path):
            try:
                with open(key_path, "rb") as f:
                    theirs = json.loads(f.read().decode())
                if not isinstance(theirs, dict):
                    raise ValueError(f"a JSON {type(theirs).__name__}, not an object")
            except (OSError, ValueError) as e:
                warnings.warn(
                    f"checkpoint {key_path} is damaged ({e}); rewriting it (every chunk carries its own key)",
                    JaxffWarning,
                    stacklevel=4,
                )
            else:
                if theirs != self.key:
                    raise self._refuse(_KEY_FILE, _differences(self.key, theirs))
                rewrite = os.path.islink(key_path)
        done = {}
        for p in sorted(glob.glob(os.path.join(glob.escape(self.folder), "chunk_*.npz"))):
            match = _CHUNK_RE.fullmatch(os.path.basename(p))
            if match is None:
                continue
            j = int(match.group(1))
            got = self._read(p, j)
            if got is not None:
                done[j] = got
        if rewrite:
            atomic_write_bytes(key_path, (json.dumps(self.key, indent=1) + "\n").encode())
        return done

    def _read(self, p: str, j: int):
        # A verified chunk's arrays, None (warned) for a damaged one; a foreign one raises.
        m = min(self.chunk, self.n - j * self.chunk) if j < self.n_chunks else None
        try:
            with open(p, "rb") as f, np.load(f, allow_pickle=False) as d:
                if _KEY not in d.files:
                    raise self._refuse(os.path.basename(p), "has no checkpoint key (written by an older jaxff)")
                theirs = json.loads(str(d[_KEY]))
                if not isinstance(theirs, dict):
                    raise ValueError("its key is not a JSON object")
                index = theirs.pop("index", None)
                if theirs != self.key:
                    raise self._refuse(os.path.basename(p), _differences(self.key, theirs))
                if index != j or m is None:
                    raise self._refuse(os.path.basename(p), f"is chunk {index} of this scan, stored as chunk {j}")
                out = [d[k] for k in self._FIELDS]
            for k, a in zip(self._FIELDS, out):
                shape, dtype = ((m, 6) if k == "state0" else (m,)), (np.int32 if k == "status" else np.float64)
                if a.shape != shape or a.dtype != dtype:
                    raise ValueError(f"{k} is {a.dtype} {a.shape}, expected {np.dtype(dtype)} {shape}")
            return out
        except JaxffInputError:
            raise
        except Exception as e:  # truncated, bad CRC, not a zip, a member missing: recompute
            warnings.warn(
                f"checkpoint chunk {p} is damaged ({type(e).__name__}: {e}); recomputing it", JaxffWarning, stacklevel=5
            )
            return None

    def write(self, j: int, res) -> None:
        head = np.array(json.dumps(dict(self.key, index=j)))
        # Not fsync-ed (a chunk is verified when read: a power loss costs its recomputation,
        # and 50 000 chunks of a large scan would wait for the disk 100 000 times).
        atomic_savez_arrays(self._path(j), {_KEY: head, **dict(zip(self._FIELDS, res))}, durable=False)


def _pad(a, chunk: int):
    # A last, short chunk filled up with copies of its last row (one compiled chunk size).
    return a if len(a) == chunk else np.concatenate([a, np.repeat(a[-1:], chunk - len(a), axis=0)])


def _chunk_loop(n, chunk, done, ckpt, progress, what, compute, owned=None, label="formation_scan"):
    # Every chunk's result arrays: from `done` (verified checkpoint chunks) or `compute(i)` (the
    # padded chunk starting at grid index i), cut to the chunk's length and then written to
    # the checkpoint; a progress line on stderr per chunk (`label: k/n what`, counting this
    # process's chunks). With `owned` (chunk index → bool, a multi-process scan), the chunks of
    # other processes are None.
    n_mine = sum(min(chunk, n - i) for i in range(0, n, chunk) if owned is None or owned(i // chunk))
    outs, k = [], 0
    t_start = time.time()
    for i in range(0, n, chunk):
        m = min(chunk, n - i)
        if owned is not None and not owned(i // chunk):
            outs.append(None)
            continue
        if i // chunk in done:
            outs.append(done[i // chunk])
        else:
            res = [np.asarray(a)[:m] for a in compute(i)]
            outs.append(res)
            if ckpt is not None:
                ckpt.write(i // chunk, res)
        k += m
        if progress:
            el = time.time() - t_start
            print(
                f"\r{label}: {k}/{n_mine} {what}, {el:.1f} s elapsed, ~{el / k * (n_mine - k):.0f} s left",
                end="",
                file=_sys.stderr,
            )
    return outs


def _run_chunks(
    chief, offsets, ts, rho, tol, max_iter, integrator, method, mesh, chunk, progress, ckpt, done, owned=None
):
    # Every chunk's (state0, residual, status, statistics…): from `done` or computed.
    n = offsets.shape[0]
    args = (np.asarray(float(rho)), ts, np.asarray(tol, dtype=float), np.asarray(max_iter))  # NumPy: no eager transfers
    missing = any(j not in done and (owned is None or owned(j)) for j in range(-(-n // chunk)))
    phis = _chief_stm_samples(chief, ts) if method == "linear" and missing else None

    def compute(i):
        off = jnp.asarray(_pad(offsets[i : i + chunk], chunk))
        if phis is not None:
            return _linear_sharded(phis, chief.state0, off, args[0], args[2], mesh)
        return _scan_chunk(chief, off, *args, integrator, mesh)

    return _chunk_loop(n, chunk, done, ckpt, progress, "deputies", compute, owned)


def _linear_pass(chief, offsets, ts, rho, tol, mesh, chunk):
    # The linear scan of every deputy with its second-order bound, seeds and seed limits for
    # Newton (no checkpoint: it is recomputed in milliseconds, identically).
    phis = _chief_stm_samples(chief, ts)
    g, dvc = _second_order_samples(chief, ts, phis)
    n = offsets.shape[0]
    outs, bounds = [], []
    for i in range(0, n, chunk):
        m = min(chunk, n - i)
        off = jnp.asarray(_pad(offsets[i : i + chunk], chunk))
        res = _linear_sharded(phis, chief.state0, off, np.asarray(float(rho)), np.asarray(tol, dtype=float), mesh)
        outs.append([np.asarray(a)[:m] for a in res])
        bounds.append(np.asarray(_second_order_bound(g, off))[:m])
    lin = [np.concatenate(c) for c in zip(*outs)]
    bound = np.concatenate(bounds)
    w = np.asarray(_pair_weights(jnp.asarray(offsets)))
    dv2 = w @ np.asarray(dvc)
    dv1 = lin[0][:, 3:] - np.asarray(chief.state0)[3:]
    seeds = lin[0][:, 3:] + dv2
    vlim = _SEED_FACTOR * np.linalg.norm(dv2, axis=-1) + 1e-3 * np.linalg.norm(dv1, axis=-1)
    return lin, bound, seeds, vlim


def _refine(
    chief, offsets, seeds, vlim, ts, rho, tol, max_iter, integrator, mesh, chunk, progress, ckpt, done, owned=None
):
    # The Newton chunks of the refined deputies (in grid order), from `done` or computed.
    args = (np.asarray(float(rho)), ts, np.asarray(tol, dtype=float), np.asarray(max_iter))

    def compute(i):
        off, v0, lim = (jnp.asarray(_pad(a[i : i + chunk], chunk)) for a in (offsets, seeds, vlim))
        return _refine_chunk(chief, off, v0, lim, *args, integrator, mesh)

    return _chunk_loop(offsets.shape[0], chunk, done, ckpt, progress, "Newton deputies", compute, owned)


#: Each chunk's arrays (trailing shape, dtype): state0, residual, status and the statistics.
_CHUNK_SPEC = [((6,), np.dtype(np.float64)), ((), np.dtype(np.float64)), ((), np.dtype(np.int32))] + [
    ((), np.dtype(np.float64))
] * len(_STATS)


def _owns(proc: int, n_proc: int, j: int) -> bool:
    return _owner(j, n_proc) == proc


def _owned_chunks(loop, ckpt, n, chunk, owned, spec=_CHUNK_SPEC):
    # `loop(ckpt, done, owned)`'s chunks, under the checkpoint folder's lock (held until this
    # process's chunks are done); with several processes, every chunk gathered from its owner
    # (`spec`: each result array's shape and dtype per grid point).
    if ckpt is None:
        outs = loop(None, {}, owned)
    else:
        with ckpt as done:
            outs = loop(ckpt, done, owned)
    if owned is None:
        return outs
    return _gather_chunks(outs, [min(chunk, n - i) for i in range(0, n, chunk)], spec, chunk)


def _local(devices):
    # The devices a process shards its chunks over: its own (a multi-process scan's chunks
    # are independent, so no global mesh).
    if devices is None:
        return None
    devices = list(devices)
    other = [d for d in devices if d.process_index != jax.process_index()]
    if other:
        raise JaxffInputError(
            f"devices must be this process's own (jax.local_devices()); got {other[0]} of process "
            f"{other[0].process_index}: a multi-process scan shards each chunk over its process's devices"
        )
    return devices


def formation_scan(
    chief: Chief,
    rho: float,
    alphas: ArrayLike,
    betas: ArrayLike,
    *,
    chunk: int = 64,
    n_samples: int = N_SAMPLES,
    progress: bool = False,
    checkpoint: str | os.PathLike | None = None,
    devices=None,
    tol: float = 1e-13,
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
    method: str = "auto",
    accuracy: float = 1e-4,
) -> FormationScan:
    """α×β scan: OPTICs for a deputy at every (α, β), then its ρ(t) statistics.

    **Arguments:**

    - `chief`; `rho` the required distance (nondimensional; ≥ 1e-3 warns: km?);
      `alphas`, `betas` radians (an array whose every nonzero value exceeds 2π warns:
      degrees?).
    - `chunk`: deputies per compiled batch (memory ∝ chunk × n_samples); rounded up to
      a multiple of the device count. The last chunk is padded, so every chunk reuses
      one compilation.
    - `n_samples`: ρ(t) samples per period (4 000 ≈ hourly for Sun–Earth).
    - `progress`: a progress line on stderr per chunk (default off: the library is quiet;
      the `jaxff scan` command turns it on).
    - `checkpoint`: folder for finished chunks; a rerun of the same scan (equal
      `checkpoint_key`) skips them. A folder that holds another scan's key or chunks is
      refused (`JaxffInputError` naming what differs); a truncated or corrupt chunk or
      `key.json` is named in a `JaxffWarning` and recomputed; leftover `*.tmp-*` files of
      a killed run are removed. The folder is locked (`jaxff.lock`) for the scan's
      duration: a second scan on it, in any process or thread, is refused.
    - `devices`: JAX devices to shard over (default all local devices; this process's own).

    With several processes (`jax.process_count() > 1`: `jaxff.initialize_distributed` or
    `jax.distributed.initialize` called first), call it with the same arguments in every
    process: process k computes the chunks j with j mod P = k (for `"auto"`/`"newton"`, of the
    Newton refinement; the linear pass is computed by every process and process 0's copy
    used), keeps them in `checkpoint/p<k>/` (its own key and lock; a rerun with the same P
    resumes), and every process returns the whole scan by an all-gather: bit for bit the
    one-process result with the same `chunk` and devices per process (docs/distributed.md).
    - `tol`, `max_iter`: as `optics` (the return map is integrated by the chief's
      `integrator`).
    - `integrator`: of the sampled ρ(t) trajectories (adaptive; default Dopri8 at
      rtol = atol = 1e-13), as `formation_metrics`.
    - `method`: `"auto"` (default), `"newton"` or `"linear"`.
      `"linear"`: OPTICs and ρ(t) linearised about the chief, from its state
      transition matrix sampled once (δv solves Φ_rr δr + Φ_rv δv = δr at T; δX(t) =
      Φ(t) δX₀); ~100× faster than Newton. `residual` is then the linear map's own return
      error. Φ(t) is sampled by the chief's integrator: with fixed `steps`, by fixed Dopri8
      steps and their dense output (the smallest divisor of n_samples − 1 that is at least
      `steps`; 2× faster than the adaptive sampling).
      `"auto"`: the linear scan plus, per point, a computed bound on its error
      (`error_bound`): 2 × max_t |e(t)|, e(t) = ½ Σ δr_i δr_j G_ij(t) the exact second-order
      term of the deputy's relative position (second-order variational equations along the
      chief, once per scan; the statistics are 1-Lipschitz in max_t |ρ − ρ_lin|). Points whose
      bound exceeds `accuracy`·ρ (and any the linear scan failed) are refined by Newton;
      `refined` marks them. At L1 this keeps every point linear up to ~10 km and refines
      every point from ~1 000 km.
      `"newton"`: every point refined: OPTICs by Newton and a nonlinear ρ(t).
      Newton starts from the linear solution plus its second-order velocity correction δv₂
      (not the chief's velocity), and a root farther from that seed than 100 |δv₂| +
      1e-3 |δv₁| (in velocity) is a distant root of the return map, not this deputy's:
      `Status.DIVERGED`, NaN statistics. With the default integrators each refinement pass
      integrates a deputy once, sampled at the ρ(t) times: a seed that meets the tolerance
      keeps that integration's statistics (no Jacobian, no second solve); the others take
      chord steps (the chief's Φ_rv(T) as Newton's Jacobian), then Newton where those stall,
      only the unconverged deputies in each later pass (`_refine_chunk`). Converged means
      the same return residual ≤ tol.
    - `accuracy`: `"auto"`'s accepted error bound, relative to ρ (default 1e-4: at 1 km the
      Newton scan's own reproducibility is ~2.5e-4 ρ, its noise floor, so Newton is not
      more accurate there).

    Never raises for a numerical failure: a failed point has its `status` and NaN
    statistics.

    **Returns:** a `FormationScan` with arrays shaped `(len(betas), len(alphas))`.
    """
    chief = _as_chief(chief)
    integrator = _check_sampling(integrator)
    alphas = np.atleast_1d(np.asarray(alphas, dtype=float))
    betas = np.atleast_1d(np.asarray(betas, dtype=float))
    if not float(rho) > 0:
        raise JaxffInputError(f"rho must be > 0; got {rho!r}")
    _warn_rho(rho, "rho")
    _warn_degrees(alphas=alphas, betas=betas)
    if int(chunk) < 1:
        raise JaxffInputError(f"chunk must be >= 1; got {chunk!r}")
    if method not in ("auto", "newton", "linear"):
        raise JaxffInputError(f"method must be 'auto', 'newton' or 'linear'; got {method!r}")
    if not float(accuracy) >= 0:
        raise JaxffInputError(f"accuracy must be >= 0; got {accuracy!r}")
    if method == "newton":  # the linearised scan (and "auto", refining only at large ρ) is exact in ρ at any size
        _check_resolved(rho, "rho")
    mesh = _mesh(_local(devices))
    n_dev = 1 if mesh is None else mesh.devices.size
    chunk = -(-int(chunk) // n_dev) * n_dev
    bb, aa = np.meshgrid(betas, alphas, indexing="ij")
    offsets = np.asarray(_offset(float(rho), aa, bb)).reshape(-1, 3)
    n = offsets.shape[0]
    ts = _samples(chief, int(n_samples))
    shape = (betas.shape[0], alphas.shape[0])
    key = None
    proc, n_proc = _layout()
    if checkpoint is not None or n_proc > 1:
        key = checkpoint_key(chief, rho, alphas, betas, n_samples, chunk, tol, max_iter, integrator, method)
        if method == "auto":
            key["accuracy"] = float(accuracy)
        _check_same_call("formation_scan", key)
        if checkpoint is None:
            key = None
    refined = bound = None
    # Several processes (jax.distributed): this one computes its chunks (`_owner`), keeps them
    # in its own folder (checkpoint/p<k>/) and receives the others' by an all-gather.
    owned = None if n_proc == 1 else functools.partial(_owns, proc, n_proc)
    folder = _process_folder(checkpoint, proc, n_proc)
    if method == "linear":
        ckpt = None if key is None else _Checkpoint(folder, key, -(-n // chunk), chunk, n)
        run = (chief, offsets, ts, rho, tol, max_iter, integrator, method, mesh, chunk, progress)
        outs = _owned_chunks(functools.partial(_run_chunks, *run), ckpt, n, chunk, owned)
        states, res, status, *stats = (np.concatenate(c) for c in zip(*outs))
        refined = np.zeros(n, dtype=bool)
    else:
        (states, res, status, *stats), bound, seeds, vlim = _from_process_0(
            _linear_pass(chief, offsets, ts, rho, tol, mesh, chunk)
        )  # (every process computes it; process 0's decides which points are refined)
        if method == "auto":
            refined = ~(bound <= float(accuracy) * float(rho)) | (status != int(Status.CONVERGED))
        else:
            refined = np.ones(n, dtype=bool)
        idx = np.flatnonzero(refined)
        m = idx.size
        if m:
            ckpt = (
                None if key is None else _Checkpoint(folder, dict(key, refined=_digest(idx)), -(-m // chunk), chunk, m)
            )
            run = (
                chief,
                offsets[idx],
                seeds[idx],
                vlim[idx],
                ts,
                rho,
                tol,
                max_iter,
                integrator,
                mesh,
                chunk,
                progress,
            )
            outs = _owned_chunks(functools.partial(_refine, *run), ckpt, m, chunk, owned)
            r_states, r_res, r_status, *r_stats = (np.concatenate(c) for c in zip(*outs))
            states, res, status = states.copy(), res.copy(), status.copy()
            states[idx], res[idx], status[idx] = r_states, r_res, r_status
            stats = [s.copy() for s in stats]
            for s_, r_ in zip(stats, r_stats):
                s_[idx] = r_
        if method == "newton":
            bound = None
    if progress:
        print(file=_sys.stderr)
    converged = status == int(Status.CONVERGED)
    stats = [np.where(converged, s, np.nan).reshape(shape) for s in stats]
    fields = dict(
        alphas=alphas,
        betas=betas,
        rho=np.asarray(float(rho)),
        **dict(zip(_STATS, stats)),
        converged=converged.reshape(shape),
        residual=res.reshape(shape),
        status=status.reshape(shape),
        state0=states.reshape(shape + (6,)),
        refined=refined.reshape(shape),
        error_bound=None if bound is None else bound.reshape(shape),
    )
    return FormationScan(**jax.device_put(fields))  # jnp arrays, in one transfer
