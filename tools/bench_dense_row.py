"""The hiten peer row "10 periods, 10 000 samples" (benchmarks/hiten_peer.py `dense`) for
`propagate`'s new default and its opt-out `engine="diffrax"` (the previous default),
and the default with μ a constant of the program (a field that closes over it), interleaved in
one process: min and median of N warm calls each, and the Jacobi drifts.

    python tools/bench_dense_row.py MU [N]   (MU: hiten's Earth–Moon μ, from `hiten_peer.py hiten`)
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "benchmarks"))
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
from hiten_peer import AZ, N_PERIODS, N_SAMPLES, _jacobi_drift  # noqa: E402

import jaxff  # noqa: E402

mu = float(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 15
s, T = jaxff.richardson_halo(mu, 1, AZ)
orbit = jaxff.correct_halo(mu, s, T / 2, fix="z")
ts = jnp.linspace(0.0, N_PERIODS * orbit.period, N_SAMPLES)
runs = {
    engine: (
        lambda e=engine: jax.block_until_ready(
            jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, ts[-1], mu, ts=ts, engine=e)
        )
    )
    for engine in ("auto", "diffrax")
}


def closed(t, y, args):  # μ a constant of the program (what baking concrete args would give)
    del args
    return jaxff.cr3bp_rhs(t, y, mu)


runs["auto, mu constant"] = lambda: jax.block_until_ready(
    jaxff.propagate(closed, orbit.state0, 0.0, ts[-1], None, ts=ts)
)
times = {k: [] for k in runs}
first = {}
for k, f in runs.items():
    t = time.perf_counter()
    f()
    first[k] = time.perf_counter() - t
for _ in range(n):
    for k, f in runs.items():
        t = time.perf_counter()
        f()
        times[k].append(time.perf_counter() - t)
for k, f in runs.items():
    tr = f()
    print(
        f"{k}: min {min(times[k]) * 1e3:.2f} ms median {np.median(times[k]) * 1e3:.2f} ms first {first[k]:.2f} s "
        f"steps {int(tr.num_steps)} jacobi drift {_jacobi_drift(np.asarray(tr.ys), mu):.2e}"
    )
print(
    f"old/new (min) {min(times['diffrax']) / min(times['auto']):.2f}, (median) {np.median(times['diffrax']) / np.median(times['auto']):.2f}"
)
