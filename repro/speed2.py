"""Same-process, interleaved warm timings of the dense and tube rows, stages unrolled vs rolled."""
import functools
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, "benchmarks")
import hiten_peer as H  # noqa: E402

import jaxff  # noqa: E402
from jaxff import _sampling  # noqa: E402
from jaxff.periodic import _manifold  # noqa: E402

orig = _sampling.sampled_states
mu = 0.012150584269940356
s, T = jaxff.richardson_halo(mu, 1, H.AZ)
orbit = jaxff.correct_halo(mu, s, T / 2, fix="z")
ts = jnp.linspace(0.0, H.N_PERIODS * orbit.period, H.N_SAMPLES)
block = jax.block_until_ready


def use(unroll):
    f = functools.partial(orig, unroll=unroll)
    _sampling.sampled_states = f
    _manifold.sampled_states = f


def dense():
    return block(jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, ts[-1], mu, ts=ts).ys)


def tube():
    return block(jaxff.manifold(orbit, kind="stable", n_points=H.N_MANIFOLD, branches=(1,), t_final=H.T_MANIFOLD).ys)


res = {}
for name, fn, reps in (("dense", dense, 15), ("tube", tube, 9)):
    out = {}
    for u in (True, False):
        use(u)
        t = time.perf_counter()
        out[u] = fn()
        res[(name, u, "first")] = time.perf_counter() - t
    for _ in range(reps):
        for u in (True, False):
            use(u)
            t = time.perf_counter()
            fn()
            res.setdefault((name, u), []).append(time.perf_counter() - t)
    d = float(np.max(np.abs(np.asarray(out[True]) - np.asarray(out[False]))))
    mu_, mr = np.median(res[(name, True)]), np.median(res[(name, False)])
    print(
        f"{name}: unrolled {1e3 * mu_:.2f} ms (first {res[(name, True, 'first')]:.1f} s), rolled {1e3 * mr:.2f} ms "
        f"(first {res[(name, False, 'first')]:.1f} s), rolled/unrolled {mr / mu_:.2f}, max |diff| {d:.2e}"
    )
