"""One fresh-process compile of the fast sampled path for a test's program (crash hunt).

usage: python -X faulthandler repro/compile_one.py CASE VARIANT
CASE: sym (test_symmetry: CR3BP, 3003 samples), oem (test_oem's disturbed SRP+planets chief),
      tube (manifold, 100 lanes), fast (test_sampled_fast's forward+backward N=101)
VARIANT: orig/unrolled (unrolled stages everywhere, as 580c6ed), rolled (rolled everywhere),
      default (the library as it is: propagate rolled, manifold unrolled).
"""
import functools
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import _sampling  # noqa: E402
from jaxff.periodic import _manifold  # noqa: E402

case, variant = sys.argv[1], sys.argv[2]
if variant in ("orig", "unrolled", "rolled"):  # orig: 580c6ed's unrolled stages everywhere
    f = functools.partial(_sampling.sampled_states, unroll=(variant != "rolled"))
    _sampling.sampled_states = f
    _manifold.sampled_states = f
X0 = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
MU = jaxff.SUN_EARTH_THESIS.mu
t = time.perf_counter()
if case == "sym":
    ts = jnp.linspace(0.0, 3.06, 3001)
    tr = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, ts[-1], MU, ts=ts)
    assert tr.solution is None
    out = tr.ys
elif case == "fast":
    for t1 in (3.06, -3.06):
        tr = jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, t1, MU, ts=jnp.linspace(0.0, t1, 101))
        assert tr.solution is None
    out = tr.ys
elif case == "oem":
    from jaxff.perturbations import DisturbedModel, disturbed_rhs

    dm = DisturbedModel(2461406.5 + 0.25)
    y0 = jnp.asarray(X0)
    tr = jaxff.propagate(disturbed_rhs, y0, 0.0, 3.06, dm, ts=jnp.linspace(0.0, 3.06, 27))
    assert tr.solution is None
    out = tr.ys
elif case == "tube":
    # manifold's program: 100 lanes side by side, 400 samples, backward, 512 rows
    seeds = X0[None] + 1e-6 * jnp.linspace(-1, 1, 100)[:, None] * jnp.array([1.0, 0, 0, 0, 1.0, 0])
    ts = jnp.linspace(0.0, -4.0, 400)
    out = _manifold.sampled_states(
        jaxff.cr3bp_rhs, seeds, ts, MU, rtol=1e-11, atol=1e-11, max_steps=4096, backward=True, max_rows=400
    )[0]
jax.block_until_ready(out)
print(f"{case} {variant} ok {time.perf_counter() - t:.1f}s finite={bool(np.all(np.isfinite(np.asarray(out))))}")
