"""A long-lived process that keeps many compiled jaxff programs alive, as a pytest worker
does: each distinct program stays in JAX's jit caches, and each loaded XLA:CPU executable
holds about 3 memory mappings per kernel (object file). Linux refuses new mappings past
vm.max_map_count (65530 by default): the next compile or cache read then aborts ("LLVM
ERROR: Unable to allocate section memory!") or segfaults inside XLA.

    python -X faulthandler map_pressure.py CACHE_DIR|off [--programs N] [--reserve M]
        [--guard FRACTION]

Program k is a sampled `jaxff.propagate` with 10 + k samples (a distinct program each, ~56
object files, ~170 mappings). --reserve M first maps M small anonymous regions (kept), to
stand for the mappings a long test worker already holds, so that the limit is reached
after a few programs. --guard F: after each program, jaxff._cache.relieve_memory_maps(F)
(jax.clear_caches() when the mappings exceed F × vm.max_map_count). Exit 0 when all N
programs ran."""

import argparse
import mmap
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxff  # noqa: E402
from jaxff._cache import memory_maps, relieve_memory_maps  # noqa: E402

p = argparse.ArgumentParser()
p.add_argument("cache")
p.add_argument("--programs", type=int, default=60)
p.add_argument("--reserve", type=int, default=0)
p.add_argument("--guard", type=float, default=0.0)
a = p.parse_args()
if a.cache != "off":
    jaxff.enable_compilation_cache(a.cache)

reserved = []
for i in range(a.reserve):
    # Alternating sizes and protections keep neighbouring regions from merging into one mapping.
    reserved.append(
        mmap.mmap(-1, 4096 * (1 + i % 2), prot=mmap.PROT_READ if i % 2 else mmap.PROT_READ | mmap.PROT_WRITE)
    )

mu = jaxff.SUN_EARTH_THESIS.mu
x0 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
cleared = 0
print(f"start: {memory_maps()} mappings (reserved {a.reserve})", flush=True)
for k in range(a.programs):
    tr = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.0, mu, ts=jnp.linspace(0.0, 1.0, 10 + k), rtol=1e-10, atol=1e-10)
    tr.ys.block_until_ready()
    if a.guard and relieve_memory_maps(a.guard):
        cleared += 1
    if k % 10 == 0:
        print(f"program {k}: {memory_maps()} mappings, cleared {cleared}", flush=True)
print(f"done {a.programs} programs, {memory_maps()} mappings, cleared {cleared}, pid {os.getpid()}", flush=True)
sys.exit(0)
