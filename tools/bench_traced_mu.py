"""Why the sampled loop is slower with μ a traced argument than a constant (docs/sampling.md).

5 000 fixed Dopri8 steps of the CR3BP under one jit, rolled and unrolled stages, μ a constant or
traced (also carried in the loop tuple, or broadcast to a vector); min of 9 interleaved calls,
and the kernel counts of each optimised HLO.

    python tools/bench_traced_mu.py
"""

import re
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxff  # noqa: E402
from jaxff._propagate import _dopri8_step, _dopri8_step_rolled  # noqa: E402

MU = 0.012154535289174722
Y0 = jnp.array([0.82, 0.0, 0.05, 0.0, 0.2, 0.0])
N_STEPS = 5000


def loop(mu, y, step=_dopri8_step_rolled):
    def body(i, y):
        return step(jaxff.cr3bp_rhs, 0.0, y, 1e-3, mu, jaxff.cr3bp_rhs(0.0, y, mu))[1]

    return jax.lax.fori_loop(0, N_STEPS, body, y)


def loop_carry(mu, y):
    def body(i, c):
        y, mu = c
        return _dopri8_step_rolled(jaxff.cr3bp_rhs, 0.0, y, 1e-3, mu, jaxff.cr3bp_rhs(0.0, y, mu))[1], mu

    return jax.lax.fori_loop(0, N_STEPS, body, (y, mu))[0]


def rhs_vec(t, y, muv):  # μ read from a (6,) vector
    return jaxff.cr3bp_rhs(t, y, muv[0])


def loop_vec(muv, y):
    def body(i, y):
        return _dopri8_step_rolled(rhs_vec, 0.0, y, 1e-3, muv, rhs_vec(0.0, y, muv))[1]

    return jax.lax.fori_loop(0, N_STEPS, body, y)


def main():
    m = jnp.asarray(MU)
    cases = {
        "rolled, mu constant": (jax.jit(lambda y: loop(MU, y)), (Y0,)),
        "rolled, mu traced": (jax.jit(lambda y, m: loop(m, y)), (Y0, m)),
        "rolled, mu traced, in the carry": (jax.jit(lambda y, m: loop_carry(m, y)), (Y0, m)),
        "rolled, mu traced, a (6,) vector": (jax.jit(lambda y, m: loop_vec(jnp.full(6, m), y)), (Y0, m)),
        "unrolled, mu constant": (jax.jit(lambda y: loop(MU, y, _dopri8_step)), (Y0,)),
        "unrolled, mu traced": (jax.jit(lambda y, m: loop(m, y, _dopri8_step)), (Y0, m)),
    }
    for f, a in cases.values():
        jax.block_until_ready(f(*a))
    times = {k: [] for k in cases}
    for _ in range(9):
        for k, (f, a) in cases.items():
            t = time.perf_counter()
            jax.block_until_ready(f(*a))
            times[k].append(time.perf_counter() - t)
    for k, (f, a) in cases.items():
        hlo = f.lower(*a).compile().as_text()
        fusions = len(re.findall(r" fusion\(", hlo))
        print(f"{k}: min {min(times[k]) * 1e3:.2f} ms; optimised HLO {len(hlo.splitlines())} lines, {fusions} fusions")


if __name__ == "__main__":
    main()
