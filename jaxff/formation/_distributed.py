"""Scans over several processes on JAX's distributed runtime (docs/distributed.md).

A scan's grid is cut into chunks (`formation_scan`'s `chunk`), the same cut in every
process and for any process count P. With P > 1 (`jax.process_count()`, after
`jax.distributed.initialize` or `initialize_distributed`), process k computes the chunks
j with j mod P = k on its own local devices (the chunks are independent: no collective
runs while they are computed), keeps its finished chunks in its own checkpoint folder
(`<checkpoint>/p<k>/`, its own lock), and at the end every process receives every chunk
by one `jax.experimental.multihost_utils.process_allgather` (an all-gather: the bytes
are moved, never added, so the result is bit for bit the one-process run's on the same
kind of machine and devices per process).
"""

from __future__ import annotations

import os

import jax
import numpy as np

from .._errors import JaxffInputError

__all__ = ["initialize_distributed"]


def initialize_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    local_device_ids=None,
    initialization_timeout: int = 300,
) -> tuple[int, int]:
    """Join the JAX distributed runtime for a multi-process `formation_scan` or
    `formation_sweep`: selects gloo CPU collectives (`jax_cpu_collectives_implementation`,
    needed for the final gather on CPU; GPUs use NCCL), then
    `jax.distributed.initialize(coordinator, num_processes, process_id)`.

    Call it in every process before any other JAX call (before an array is made or a
    device is listed). `coordinator` is `"host:port"` of process 0 (its port free on that
    host); with all three arguments None, JAX detects the cluster (SLURM's `srun`, Open
    MPI, TPU pods) from the environment. Calling `jax.distributed.initialize` yourself
    (with gloo selected on CPU) is equivalent.

    **Returns:** `(jax.process_index(), jax.process_count())`.
    """
    if coordinator is not None and (not isinstance(coordinator, str) or ":" not in coordinator):
        raise JaxffInputError(f"coordinator must be 'host:port'; got {coordinator!r}")
    if num_processes is not None and int(num_processes) < 1:
        raise JaxffInputError(f"num_processes must be >= 1; got {num_processes!r}")
    if process_id is not None and num_processes is not None and not 0 <= int(process_id) < int(num_processes):
        raise JaxffInputError(f"process_id must be in [0, {num_processes}); got {process_id!r}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=coordinator,
        num_processes=None if num_processes is None else int(num_processes),
        process_id=None if process_id is None else int(process_id),
        local_device_ids=local_device_ids,
        initialization_timeout=int(initialization_timeout),
    )
    return jax.process_index(), jax.process_count()


def _layout() -> tuple[int, int]:
    # (this process's index, the process count): (0, 1) without the distributed runtime.
    return jax.process_index(), jax.process_count()


def _owner(j: int, n_proc: int) -> int:
    # The process that computes chunk j: round robin, so every process gets ~1/P of the
    # chunks wherever a large scan stops.
    return j % n_proc


def _process_folder(checkpoint, k: int, n_proc: int):
    # Process k's own checkpoint folder: `checkpoint/p<k>/` when P > 1, the folder itself for one process.
    if checkpoint is None or n_proc == 1:
        return checkpoint
    return os.path.join(os.fspath(checkpoint), f"p{k}")


def _gather_chunks(outs: list, sizes: list[int], spec: list[tuple[tuple[int, ...], np.dtype]], chunk: int) -> list:
    """Every chunk's arrays in every process: `outs[j]` is this process's list of field
    arrays for the chunks it owns (`_owner`), None for the others; `sizes[j]` the chunk's
    length, `spec` each field's trailing shape and dtype. One all-gather of an array per
    field shaped `(P, ⌈n_chunks/P⌉, chunk, …)` (short chunks zero-padded, then cut)."""
    from jax.experimental import multihost_utils

    k, n_proc = _layout()
    n_chunks = len(outs)
    q = -(-n_chunks // n_proc)
    local = [np.zeros((q, chunk) + tuple(shape), dtype=dtype) for shape, dtype in spec]
    for j in range(k, n_chunks, n_proc):
        if outs[j] is None:
            raise AssertionError(f"process {k} has no result for its chunk {j}")
        for buf, a in zip(local, outs[j]):
            buf[j // n_proc, : sizes[j]] = a
    gathered = multihost_utils.process_allgather(local)
    return [[np.asarray(g[_owner(j, n_proc), j // n_proc, : sizes[j]]) for g in gathered] for j in range(n_chunks)]


def _from_process_0(tree):
    """Process 0's value of a PyTree of NumPy arrays in every process (an all-gather,
    row 0: bit for bit, where a broadcast by summation would turn −0.0 into +0.0)."""
    from jax.experimental import multihost_utils

    if jax.process_count() == 1:
        return tree
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    got = multihost_utils.process_allgather([np.asarray(a) for a in leaves])
    return jax.tree_util.tree_unflatten(treedef, [np.array(g[0]) for g in got])


def _check_same_call(what: str, key: dict) -> None:
    """Refuse (JaxffInputError, in every process) a multi-process call whose processes were
    given different scans: the sha256 of each one's `key` (a JSON object: grid, ρ, chief,
    vector field, settings) is all-gathered and compared. A no-op for one process."""
    import hashlib
    import json

    if jax.process_count() == 1:
        return
    from jax.experimental import multihost_utils

    mine = np.frombuffer(hashlib.sha256(json.dumps(key, sort_keys=True).encode()).digest(), dtype=np.uint8)
    every = np.asarray(multihost_utils.process_allgather(mine))
    other = [k for k in range(every.shape[0]) if not np.array_equal(every[k], every[0])]
    if other:
        raise JaxffInputError(
            f"{what} on {every.shape[0]} processes: process {other[0]} was called with a different {what} "
            "than process 0 (every process must make the same call)"
        )


def _barrier(name: str) -> None:
    # All processes wait here (a no-op for one process).
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
