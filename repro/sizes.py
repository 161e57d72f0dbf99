"""Size of the compiled programs (StableHLO ops, optimised-HLO instructions) unrolled vs rolled."""
import time
import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxff  # noqa: E402
from jaxff import _sampling  # noqa: E402
from jaxff.perturbations import DisturbedModel, disturbed_rhs  # noqa: E402

X0 = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
MU = jaxff.SUN_EARTH_THESIS.mu
kw = dict(rtol=1e-12, atol=1e-12, max_steps=100000, backward=False)
seeds = X0[None] + 1e-6 * jnp.linspace(-1, 1, 100)[:, None]
cases = {
    "sym": (jaxff.cr3bp_rhs, X0[None], jnp.linspace(0, 3.06, 3003), MU, {}),
    "oem": (disturbed_rhs, X0[None], jnp.linspace(0, 3.06, 27), DisturbedModel(2461406.75), {}),
    "tube": (jaxff.cr3bp_rhs, seeds, jnp.linspace(0, 4.0, 400), MU, dict(max_rows=400)),
}
for name, (f, y0, ts, args, extra) in cases.items():
    for unroll in (True, False):
        t = time.perf_counter()
        low = _sampling.sampled_states.lower(f, y0, ts, args, **kw, **extra, unroll=unroll)
        txt = low.as_text()
        t1 = time.perf_counter()
        comp = low.compile()
        t2 = time.perf_counter()
        hlo = getattr(comp, "compiled", comp).as_text()
        print(f"{name} unroll={unroll}: stablehlo {txt.count(chr(10))} lines, optimised HLO {hlo.count(chr(10))} lines, "
              f"lower {t1 - t:.1f} s, compile {t2 - t1:.1f} s", flush=True)
