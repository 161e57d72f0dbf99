"""Jacobi drift over 10 periods of the Table 3.3 state against the closest Earth pass, for starts
x₀ + k·2e-16 (docs/sampling.md, "Tolerances of the sampled default").

Per start: diffrax's Dopri8 at rtol = atol = 1e-12 (a `SaveAt(ts, steps=True)` solve, its drift
and the closest pass over its step states), and jaxff's sampled loop at 1e-12, 3e-13 and 1e-13
(a copy of `dopri8_sampled_one` that also tracks the closest pass over its step starts; its
samples are checked bit-identical to `sampled_states`).

    python tools/jacobi_drift_study.py [K]   (K starts, default 40; ~2 minutes on 2 busy cores)
"""

import inspect
import sys

import jax

jax.config.update("jax_enable_x64", True)
import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
import jaxff._sampling as S  # noqa: E402
from jaxff._sampling import sampled_states  # noqa: E402

MU = jaxff.SUN_EARTH_THESIS.mu
EARTH = jnp.array([1 - MU, 0.0, 0.0])
R_EARTH = 4.2635e-5  # the Earth's equatorial radius, AU
X0 = jnp.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
T = 10 * 3.06
TS = jnp.linspace(0.0, T, 2001)
TOLS = (1e-12, 3e-13, 1e-13)


def _tracking_copy():
    """`dopri8_sampled_one` with one more carry: min |r − r_Earth| over the accepted steps' starts."""
    src = inspect.getsource(S.dopri8_sampled_one).replace("def dopri8_sampled_one(", "def tracking(")
    edits = [
        (
            "t, y, f, h, i, _, n_acc, j, r, starts, sizes, ends, rows = c",
            "t, y, f, h, i, _, n_acc, j, r, starts, sizes, ends, rows, rmin = c",
        ),
        (
            "            jax.lax.dynamic_update_index_in_dim(rows, row, r, 0),\n        )",
            "            jax.lax.dynamic_update_index_in_dim(rows, row, r, 0),\n"
            "            jnp.minimum(rmin, jnp.linalg.norm(y[:3] - EARTH)),\n        )",
        ),
        ("        jnp.zeros((n, 7, d)),\n    )", "        jnp.zeros((n, 7, d)),\n        jnp.asarray(jnp.inf),\n    )"),
        (
            "_, y, _, _, n_att, done, n_acc, j, _, starts, sizes, ends, rows = jax.lax.while_loop",
            "_, y, _, _, n_att, done, n_acc, j, _, starts, sizes, ends, rows, rmin = jax.lax.while_loop",
        ),
        (
            "    return samples, jnp.where(ok, y, jnp.inf), jnp.where(done | partial, n_acc, max_steps), n_att",
            "    return samples, rmin",
        ),
    ]
    for old, new in edits:
        assert old in src, old
        src = src.replace(old, new)
    ns = dict(S.__dict__, EARTH=EARTH)
    exec(src, ns)
    return ns["tracking"]


def _drift(ys):
    c = np.asarray(jaxff.jacobi_constant(ys, MU))
    return float(np.max(np.abs(c - c[0])))


def main(k_max):
    tracking = _tracking_copy()
    loop = {tol: jax.jit(lambda y0, tol=tol: tracking(jaxff.cr3bp_rhs, y0, TS, MU, tol, tol, 100000)) for tol in TOLS}
    ref = {
        tol: jax.jit(
            lambda y0, tol=tol: sampled_states(
                jaxff.cr3bp_rhs, y0[None], TS, MU, rtol=tol, atol=tol, max_steps=100000, backward=False
            )[0][0]
        )
        for tol in TOLS
    }

    @jax.jit
    def dfx(y0):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(jaxff.cr3bp_rhs),
            diffrax.Dopri8(),
            0.0,
            T,
            None,
            y0,
            jnp.asarray(MU),
            saveat=diffrax.SaveAt(ts=TS, steps=True),
            stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12),
            max_steps=200000,
        ).ys

    rows = []
    for k in range(k_max):
        x = X0.at[0].add(k * 2e-16)
        ys = np.asarray(dfx(x))
        at_ts, steps = ys[: len(TS)], ys[len(TS) :]
        steps = steps[np.isfinite(steps[:, 0])]
        row = [_drift(at_ts), float(np.min(np.linalg.norm(steps[:, :3] - np.asarray(EARTH), axis=1)))]
        for tol in TOLS:
            samples, rmin = loop[tol](x)
            assert np.array_equal(np.asarray(samples), np.asarray(ref[tol](x))), "the tracking copy differs"
            row += [_drift(samples), float(rmin)]
        rows.append(row)
        print(k, " ".join(f"{v:.2e}" for v in row), flush=True)
    rows = np.array(rows)
    for i, name in enumerate(["diffrax @ 1e-12"] + [f"loop @ {tol:g}" for tol in TOLS]):
        d, r = rows[:, 2 * i], rows[:, 2 * i + 1]
        outside = d[r > R_EARTH]
        print(
            f"{name}: drift median {np.median(d):.2e} max {d.max():.2e} (> 1e-11: {np.sum(d > 1e-11)}/{k_max}); "
            f"closest pass median {np.median(r) / R_EARTH:.2f} R_E, min {r.min() / R_EARTH:.3f} R_E; "
            f"max drift of the passes > 1 R_E {outside.max() if outside.size else np.nan:.2e}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
