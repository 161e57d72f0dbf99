"""Warm medians of hiten_peer's jaxff dense and tube rows with the stages unrolled or rolled.
usage: python repro/speed.py unrolled|rolled|default"""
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

v = sys.argv[1]
if v != "default":
    f = functools.partial(_sampling.sampled_states, unroll=(v == "unrolled"))
    _sampling.sampled_states = f
    _manifold.sampled_states = f
mu = 0.012150584269940356  # hiten's Earth–Moon mu (run.py passes it)
s, T = jaxff.richardson_halo(mu, 1, H.AZ)
orbit = jaxff.correct_halo(mu, s, T / 2, fix="z")
ts = jnp.linspace(0.0, H.N_PERIODS * orbit.period, H.N_SAMPLES)
block = jax.block_until_ready


def dense():
    return block(jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, ts[-1], mu, ts=ts).ys)


def tube():
    return block(
        jaxff.manifold(orbit, kind="stable", n_points=H.N_MANIFOLD, branches=(1,), t_final=H.T_MANIFOLD).ys
    )


for name, fn in (("dense", dense), ("tube", tube)):
    t = time.perf_counter()
    fn()
    first = time.perf_counter() - t
    w = []
    for _ in range(9 if name == "dense" else 5):
        t = time.perf_counter()
        fn()
        w.append(time.perf_counter() - t)
    print(f"{v} {name}: first {first:.2f} s, warm median {1e3 * np.median(w):.2f} ms (min {1e3 * min(w):.2f})")
