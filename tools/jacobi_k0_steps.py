"""The sampled loop's own steps for the acceptance state of
tests/test_propagate.py::test_jacobi_conserved_ten_periods_eq_2_67 (docs/sampling.md): which
steps change the Jacobi constant most, how close to the Earth, and the embedded error estimate
against the true local error (a 64-substep Dopri8 reference from each step's start).

A copy of `dopri8_sampled_one` returns its step buffer (each stored step's start time, size and
start state); a sample grid that is dense around the Earth pass at t ≈ 29.0017 makes every step
there a stored one (the step sequence does not depend on the samples: the samples at the 2 001
times of the test are checked bit-identical to `sampled_states`').

    python tools/jacobi_k0_steps.py [TOL]   (default 1e-12, the test's)
"""

import inspect
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
import jaxff._sampling as S  # noqa: E402
from jaxff._propagate import _DOPRI8_B_ERROR, _dopri8_step_rolled, _rk8_fixed  # noqa: E402
from jaxff._sampling import sampled_states  # noqa: E402

MU = jaxff.SUN_EARTH_THESIS.mu
X0 = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
T = 10 * 3.06
TS = jnp.linspace(0.0, T, 2001)
R_EARTH = 4.2635e-5  # AU


def _buffer_copy():
    src = inspect.getsource(S.dopri8_sampled_one).replace("def dopri8_sampled_one(", "def buffered(")
    old = "    return samples, jnp.where(ok, y, jnp.inf), jnp.where(done | partial, n_acc, max_steps), n_att"
    assert old in src
    ns = dict(S.__dict__)
    exec(src.replace(old, "    return samples, starts, sizes, rows, ends"), ns)
    return ns["buffered"]


def _estimate(y, t, dt):
    ks, _ = _dopri8_step_rolled(jaxff.cr3bp_rhs, t, y, dt, MU, jaxff.cr3bp_rhs(t, y, MU))
    return dt * jnp.tensordot(jnp.asarray(_DOPRI8_B_ERROR), ks, axes=1)


def main(tol):
    base = jax.jit(
        lambda y0: sampled_states(
            jaxff.cr3bp_rhs, y0[None], TS, MU, rtol=tol, atol=tol, max_steps=100000, backward=False
        )
    )(X0)[0][0]
    fine = jnp.sort(jnp.concatenate([TS, jnp.linspace(0.0, T, 100001)[1:-1], jnp.linspace(28.99, 29.01, 200001)]))
    out = jax.jit(lambda y0: _buffer_copy()(jaxff.cr3bp_rhs, y0, fine, MU, tol, tol, 100000))(X0)
    samples, starts, sizes, rows, ends = map(np.asarray, out)
    same = np.max(np.abs(samples[np.searchsorted(np.asarray(fine), np.asarray(TS))] - np.asarray(base)))
    print("max |samples at the test's times - sampled_states'|:", same)
    n = int(np.sum(ends < len(fine)))
    starts, sizes, y = starts[:n], sizes[:n], rows[:n, 0]
    y1 = np.concatenate([y[1:], samples[-1:]])
    # A stored step's end is the next stored step's start only where no step between was unstored.
    contiguous = np.concatenate(
        [np.abs(starts[1:] - (starts[:-1] + sizes[:-1])) <= 1e-15 * np.abs(starts[1:]), [False]]
    )
    reference = jax.jit(jax.vmap(lambda y, t, dt: _rk8_fixed(jaxff.cr3bp_rhs, y, t, dt / 64, 64, MU)))
    yr = np.asarray(reference(jnp.asarray(y), jnp.asarray(starts), jnp.asarray(sizes)))
    err = np.asarray(jax.jit(jax.vmap(_estimate))(jnp.asarray(y), jnp.asarray(starts), jnp.asarray(sizes)))
    w = tol + np.maximum(np.abs(y), np.abs(y1)) * tol
    e_est = np.sqrt(np.mean((err / w) ** 2, axis=1))
    e_true = np.where(contiguous, np.sqrt(np.mean(((y1 - yr) / w) ** 2, axis=1)), 0.0)
    c, c1 = (np.asarray(jaxff.jacobi_constant(jnp.asarray(a), MU)) for a in (y, y1))
    jump = np.where(contiguous, np.abs(c1 - c), 0.0)
    r_e = np.linalg.norm(y[:, :3] - np.array([1 - MU, 0, 0]), axis=1)
    print(f"stored steps {n}, contiguous {contiguous.sum()}, closest step start {r_e.min() / R_EARTH:.3f} R_E")
    for q in np.argsort(jump)[::-1][:5]:
        print(
            f"t = {starts[q]:.6f} dt = {sizes[q]:.3e} r = {r_e[q] / R_EARTH:.3f} R_E |dC| = {jump[q]:.2e} "
            f"estimate {e_est[q]:.3f} true {e_true[q]:.3f}"
        )
    ok = contiguous & (e_est > 0)
    ratio = e_true[ok] / e_est[ok]
    print("true / estimate: median, 90 %, 99 %, max", np.quantile(ratio, [0.5, 0.9, 0.99, 1.0]))
    print("steps with true error > 1:", int(np.sum(e_true > 1)), "of", int(ok.sum()))


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 1e-12)
