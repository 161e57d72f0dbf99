"""Design sweeps beyond one α×β grid: chiefs × ρ × β × α by the linearised OPTICs
(`formation_scan`'s `method="linear"`, thesis 4.3.2), chunked, checkpointed and
distributed over processes as `formation_scan` (docs/distributed.md)."""

from __future__ import annotations

import functools
import json
import os
import sys as _sys
from collections.abc import Sequence

import equinox as eqx
import jax
import numpy as np
from jax.sharding import PartitionSpec
from jaxtyping import Array, ArrayLike, Float, Int

from .._errors import JaxffInputError, check_x64
from .._status import Status
from ._distributed import _check_same_call, _layout, _process_folder
from ._metrics import N_SAMPLES, STATISTICS, FormationStatistics, _as_chief, _samples
from ._optics import Chief, _offset, _warn_degrees, _warn_rho
from ._scan import (
    _Checkpoint,
    _chief_stm_samples,
    _chunk_loop,
    _digest,
    _linear_core,
    _local,
    _mesh,
    _owned_chunks,
    _owns,
    _pad,
    checkpoint_key,
)

__all__ = ["FormationSweep", "formation_sweep"]


class FormationSweep(FormationStatistics):
    """Statistics of a chiefs × ρ × β × α sweep by the linearised OPTICs, each shaped
    `(n_chief, len(rhos), len(betas), len(alphas))`, in ρ's units (nondimensional).

    **Fields:** `rhos` (required distances), `alphas`, `betas` (radians); `sigma`,
    `sigma_req`, `max_dev`, `rho_min`, `rho_max` (`FormationStatistics`); `residual` (the
    linear map's own return error), `status` (`jaxff.Status`, as `formation_scan`'s linear
    scan), `converged` (`status == Status.CONVERGED`). Failed points have NaN statistics.
    Entry `[c, r]` is bit for bit `formation_scan(chiefs[c], rhos[r], alphas, betas,
    method="linear")`'s statistics (tests/test_distributed.py). The deputy states are not
    kept (48 bytes a design); `formation_scan` or `optics` gives them for a chosen design.
    """

    rhos: Float[Array, " n_rho"]
    alphas: Float[Array, " n_alpha"]
    betas: Float[Array, " n_beta"]
    sigma: Array
    sigma_req: Array
    max_dev: Array
    rho_min: Array
    rho_max: Array
    residual: Array
    status: Int[Array, "n_chief n_rho n_beta n_alpha"]
    converged: Array

    @property
    def n_failed(self) -> int:
        return int(np.sum(~np.asarray(self.converged)))

    def save(self, path, **metadata) -> None:
        """`jaxff.save(self, path, **metadata)`: exact `.npz` with a version header."""
        from .._persist import save

        save(self, path, **metadata)

    @classmethod
    def load(cls, path) -> "FormationSweep":
        """`jaxff.load(path)`, checked to be a `FormationSweep`."""
        from .._persist import load

        obj = load(path)
        if not isinstance(obj, cls):
            raise JaxffInputError(f"{path} holds a {type(obj).__name__}, not a FormationSweep")
        return obj


class _SweepCheckpoint(_Checkpoint):
    # A sweep's chunks: residual, status and the statistics (no states), each a full chunk
    # (the padding included: a chief's last chunk is as long as the others).
    _FIELDS = ("residual", "status") + STATISTICS


@eqx.filter_jit
def _sweep_chunk(phis, chief_state, offsets, rho_req, tol, mesh):
    # `_linear_core` with a required distance per deputy (`rho_req` (chunk, 1)), the deputies
    # split over the mesh (Φ(t) replicated).
    import jax.numpy as jnp

    cond = jnp.linalg.cond(phis[-1][:3, 3:])
    if mesh is None:
        return _linear_core(phis, chief_state, offsets, rho_req, tol, cond)[1:]
    batch, rep = PartitionSpec("devices"), PartitionSpec()
    core = jax.shard_map(
        lambda *a: _linear_core(*a)[1:],
        mesh=mesh,
        in_specs=(rep, rep, batch, batch, rep, rep),
        out_specs=batch,
        check_vma=False,
    )
    return core(phis, chief_state, offsets, rho_req, tol, cond)


def _sweep_key(chiefs, rhos, alphas, betas, n_samples, chunk, tol) -> dict:
    # `checkpoint_key` of each chief (ρ and the method fixed), with the ρ values and the chiefs' list.
    keys = [checkpoint_key(c, 1.0, alphas, betas, n_samples, chunk, tol, 0, c.integrator, "linear") for c in chiefs]
    per_chief = ("chief", "chief_integrator", "vector_field", "vector_field_code", "args")
    base = {k: v for k, v in keys[0].items() if k not in per_chief + ("rho", "max_iter", "integrator")}
    return dict(
        base,
        kind="formation_sweep",
        rhos=_digest(rhos),
        n_rho=int(rhos.shape[0]),
        chiefs=[{k: key[k] for k in per_chief} for key in keys],
    )


def formation_sweep(
    chiefs: Sequence[Chief],
    rhos: ArrayLike,
    alphas: ArrayLike,
    betas: ArrayLike,
    *,
    chunk: int = 4096,
    n_samples: int = N_SAMPLES,
    progress: bool = False,
    checkpoint: str | os.PathLike | None = None,
    devices=None,
    tol: float = 1e-13,
) -> FormationSweep:
    """Linearised OPTICs and ρ(t) statistics for every design of chiefs × ρ × β × α.

    The linear scan of `formation_scan(method="linear")` (thesis 4.3.2: δv from the chief's
    state transition matrix, Φ_rr δr + Φ_rv δv = δr at T; ρ(t) = |Φ_r(t) δX₀|, n_samples
    uniform samples over the chief's period), for each chief and each ρ: Φ(t) is sampled
    once per chief, and every (ρ, β, α) of that chief is one flattened list, cut into
    `chunk`-sized compiled batches (the last padded).

    **Arguments:**

    - `chiefs`: `Chief`s or periodic orbits (e.g. the members of a halo family,
      `[family.orbit(i) for i in ...]`: the chief amplitude axis). An epoch axis is a
      list of chiefs too: each chief's `args` (and `t0`) carry its model's epoch (e.g.
      `Chief(state0, period, args=DisturbedModel(jd), vector_field=disturbed_rhs)`), so
      chiefs at several epochs are swept as several chiefs.
    - `rhos`: required distances (nondimensional, each > 0); `alphas`, `betas` radians.
    - `chunk`: designs per compiled batch (memory ∝ chunk × n_samples; rounded up to a
      multiple of the device count).
    - `n_samples`, `tol`: as `formation_scan` (`tol` the linear map's return error accepted).
    - `progress`: a progress line on stderr per chunk.
    - `checkpoint`: folder for finished chunks (a rerun of the same sweep reuses them;
      another sweep's folder is refused, a damaged chunk recomputed; locked while in use),
      as `formation_scan`'s; `checkpoint/p<k>/` per process with several processes.
    - `devices`: this process's JAX devices to split each chunk over (default all local).

    With several processes (`jaxff.initialize_distributed` first), call it in every process
    alike: chunk g (numbered over all chiefs) is computed by process g mod P, and every
    process returns the whole sweep, bit for bit the one-process one.

    **Returns:** a `FormationSweep` with arrays `(len(chiefs), len(rhos), len(betas), len(alphas))`.
    """
    check_x64()
    if isinstance(chiefs, (Chief, str)) or not isinstance(chiefs, Sequence) or len(chiefs) == 0:
        raise JaxffInputError("chiefs must be a non-empty list of Chiefs or periodic orbits")
    chiefs = [_as_chief(c) for c in chiefs]
    rhos = np.atleast_1d(np.asarray(rhos, dtype=float))
    alphas = np.atleast_1d(np.asarray(alphas, dtype=float))
    betas = np.atleast_1d(np.asarray(betas, dtype=float))
    if rhos.ndim != 1 or alphas.ndim != 1 or betas.ndim != 1:
        raise JaxffInputError("rhos, alphas and betas must be 1-D")
    if not np.all(rhos > 0):
        raise JaxffInputError(f"every rho must be > 0; got {rhos[~(rhos > 0)][:3]}")
    _warn_rho(rhos.max(), "rho")
    _warn_degrees(alphas=alphas, betas=betas)
    if int(chunk) < 1:
        raise JaxffInputError(f"chunk must be >= 1; got {chunk!r}")
    if int(n_samples) < 2:
        raise JaxffInputError(f"n_samples must be >= 2; got {n_samples!r}")
    mesh = _mesh(_local(devices))
    n_dev = 1 if mesh is None else mesh.devices.size
    chunk = -(-int(chunk) // n_dev) * n_dev
    n_c, n_r, n_b, n_a = len(chiefs), rhos.shape[0], betas.shape[0], alphas.shape[0]
    per = n_r * n_b * n_a  # designs of one chief
    per_chunks = -(-per // chunk)
    bb, aa = np.meshgrid(betas, alphas, indexing="ij")
    offsets = np.concatenate([np.asarray(_offset(float(r), aa, bb)).reshape(-1, 3) for r in rhos])
    rho_req = np.repeat(rhos, n_b * n_a)[:, None]
    proc, n_proc = _layout()
    folder = _process_folder(checkpoint, proc, n_proc)
    n_total = n_c * per_chunks
    ckpt = None
    if checkpoint is not None or n_proc > 1:
        key = json.loads(json.dumps(_sweep_key(chiefs, rhos, alphas, betas, int(n_samples), chunk, float(tol))))
        _check_same_call("formation_sweep", key)
        if checkpoint is not None:
            ckpt = _SweepCheckpoint(folder, key, n_total, chunk, n_total * chunk)
    tol_ = np.asarray(tol, dtype=float)

    phis = {}  # the chief's STM samples, computed when its first missing chunk comes

    def compute(i):
        c, j = divmod(i // chunk, per_chunks)
        if c not in phis:
            phis.clear()
            phis[c] = _chief_stm_samples(chiefs[c], _samples(chiefs[c], int(n_samples)))
        i = j * chunk
        off, req = (jax.numpy.asarray(_pad(a[i : i + chunk], chunk)) for a in (offsets, rho_req))
        return _sweep_chunk(phis[c], chiefs[c].state0, off, req, tol_, mesh)

    def loop(ckpt, done, owned):
        outs = _chunk_loop(n_total * chunk, chunk, done, ckpt, progress, "designs", compute, owned, "formation_sweep")
        if progress:
            print(file=_sys.stderr)
        return outs

    owned = None if n_proc == 1 else functools.partial(_owns, proc, n_proc)
    spec = [((), np.dtype(np.float64)), ((), np.dtype(np.int32))] + [((), np.dtype(np.float64))] * len(STATISTICS)
    outs = _owned_chunks(loop, ckpt, n_total * chunk, chunk, owned, spec)
    shape = (n_c, n_r, n_b, n_a)
    fields = [np.concatenate(f) for f in zip(*outs)]  # chief-major: each chief's chunks in turn
    res, status, *stats = (f.reshape(n_c, per_chunks * chunk)[:, :per].reshape(shape) for f in fields)
    converged = status == int(Status.CONVERGED)
    stats = [np.where(converged, s, np.nan) for s in stats]
    fields = dict(rhos=rhos, alphas=alphas, betas=betas, **dict(zip(STATISTICS, stats)))
    return FormationSweep(**jax.device_put(dict(fields, residual=res, status=status, converged=converged)))
