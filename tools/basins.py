"""Measure the basins of convergence of `correct_halo` (issue 16) and write docs/basins.md.

    PYTHONPATH=. python tools/basins.py                  # default: 64 samples per cell, seed 0
    PYTHONPATH=. python tools/basins.py --samples 100 --seed 1 --out /tmp/basins.md
    PYTHONPATH=. python tools/basins.py --x-scale barycentric   # x errors relative to x itself

For each system (Sun–Earth L1, Earth–Moon L2), each corrected coordinate (`fix="x"`,
`fix="z"`) and each error size ε (1 %, 5 %, 10 %), a reference halo is perturbed at random
and corrected again, all guesses of a cell in one `jax.vmap` under `jax.jit` with
`throw=False`. Each outcome is counted as

- **right orbit**: `converged` and max|state0 − reference| ≤ 1e-8 and |T − T_ref| ≤ 1e-8
  (nondimensional; the corrections themselves agree to ~1e-12);
- **other orbit**: `converged` (residual, non-degenerate period and full-period closure
  all passed) but another periodic orbit: split into *planar* (|z₀| < 1e-9, a Lyapunov
  orbit), *mirror* (the reference reflected in z, the other class of halo) and *else*
  (another member or family, e.g. one with a period 2–3 times the reference's);
- **failed**, by status: MAX_ITERATIONS, NONFINITE, ILL_CONDITIONED, DEGENERATE, NOT_CLOSED.

The perturbation: the held coordinate (x or z) stays at the reference's value and the
free unknowns and the half period τ get independent relative Gaussian errors,
u ← u + ε·s·g, g ~ N(0, 1), with s = |u| for z, ẏ and τ, and for x its distance from the
libration point, |x − x_L| (`--x-scale orbit`, default; a relative error of the
barycentric x, `--x-scale barycentric`, moves a Sun–Earth guess by 1 % of 0.99 ≈ 1.5e6 km,
five times the orbit's offset from L1, |x₀ − x_L1| ≈ 2.8e5 km, even at ε = 1 %; such guesses
pass near the Earth, where adaptive integrations take up to `max_steps` steps, and under `vmap`
every lane waits for them: run that mode with `--chunk 1`).
"""

from __future__ import annotations

import argparse
import datetime
import functools
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import Status  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent.parent / "docs" / "basins.md"

#: Thesis Table 3.3 computed halo initial state (Sun–Earth L1, x fixed), T/2 ≈ 1.53
#: (tests/conftest.py HALO_L1_TABLE_3_3).
HALO_L1_TABLE_3_3 = [0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0]
MU_EARTH_MOON = 1.215058560962404e-02
ERRORS = (0.01, 0.05, 0.10)
FIXES = ("x", "z")
#: "Right orbit" tolerance on state0 and T (nondimensional).
MATCH_TOL = 1e-8
FAILURES = (Status.MAX_ITERATIONS, Status.NONFINITE, Status.ILL_CONDITIONED, Status.DEGENERATE, Status.NOT_CLOSED)
#: Unknowns besides τ, by fix (state indices).
FREE = {"x": (2, 4), "z": (0, 4)}


def references():
    """(name, mu, libration-point x, reference PeriodicOrbit) of each system."""
    se_mu = jaxff.SUN_EARTH_THESIS.mu
    se = jaxff.correct_halo(se_mu, jnp.asarray(HALO_L1_TABLE_3_3), 1.53, fix="x")
    s0, t = jaxff.richardson_halo(MU_EARTH_MOON, 2, 0.05)
    em = jaxff.correct_halo(MU_EARTH_MOON, s0, t / 2, fix="x")
    return [
        ("Sun–Earth L1 halo (Table 3.3)", se_mu, float(jaxff.libration_points(se_mu)[0, 0]), se),
        ("Earth–Moon L2 halo (A_z = 0.05)", MU_EARTH_MOON, float(jaxff.libration_points(MU_EARTH_MOON)[1, 0]), em),
    ]


@functools.partial(jax.jit, static_argnames=("fix", "integrator"))
def _batch(mu, guesses, taus, *, fix, integrator):
    one = lambda g, t: jaxff.correct_halo(mu, g, t, fix=fix, integrator=integrator, throw=False)  # noqa: E731
    return jax.vmap(one)(guesses, taus)


def correct_all(mu, guesses, taus, fix, chunk, integrator):
    """`_batch` over chunks of `chunk` guesses: under `vmap` every lane waits for the
    slowest (Newton iterations and adaptive steps run in lockstep), so smaller chunks
    waste less on a CPU; all chunks share one compilation (the last is padded)."""
    n = len(taus)
    pad = -n % chunk
    guesses = np.concatenate([guesses, np.repeat(guesses[:1], pad, axis=0)])
    taus = np.concatenate([taus, np.repeat(taus[:1], pad)])
    outs = [
        _batch(
            jnp.asarray(mu),
            jnp.asarray(guesses[i : i + chunk]),
            jnp.asarray(taus[i : i + chunk]),
            fix=fix,
            integrator=integrator,
        )
        for i in range(0, n + pad, chunk)
    ]
    out = jax.tree_util.tree_map(lambda *a: np.concatenate(a)[:n], *outs)
    return jax.block_until_ready(out)


def perturbed(ref, x_l, fix, eps, n, rng, x_scale):
    """`n` guesses: the reference with relative Gaussian errors of size `eps` on the free
    unknowns and on τ (see the module docstring)."""
    s0 = np.asarray(ref.state0, dtype=float)
    tau = 0.5 * float(ref.period)
    g = rng.standard_normal((n, 3))
    guesses = np.tile(s0, (n, 1))
    for j, i in enumerate(FREE[fix]):
        scale = abs(s0[i] - x_l) if (i == 0 and x_scale == "orbit") else abs(s0[i])
        guesses[:, i] += eps * scale * g[:, j]
    taus = tau * (1.0 + eps * g[:, 2])
    # A guess with τ ≤ 0 is invalid input (correct_halo rejects it eagerly); at ε ≤ 10 %
    # it has probability ~1e-23, so it never happens here.
    assert np.all(taus > 0)
    return guesses, taus


def classify(ref, out):
    status = np.asarray(out.status)
    conv = status == int(Status.CONVERGED)
    d_state = np.max(np.abs(np.asarray(out.state0) - np.asarray(ref.state0)), axis=1)
    d_period = np.abs(np.asarray(out.period) - float(ref.period))
    right = conv & (d_state <= MATCH_TOL) & (d_period <= MATCH_TOL)
    other = conv & ~right
    planar = other & (np.abs(np.asarray(out.state0)[:, 2]) < 1e-9)
    mirrored = np.asarray(ref.state0) * np.array([1, 1, -1, 1, 1, 1])
    mirror = other & (np.max(np.abs(np.asarray(out.state0) - mirrored), axis=1) <= MATCH_TOL) & (d_period <= MATCH_TOL)
    counts = {
        "right": int(right.sum()),
        "other": int(other.sum()),
        "planar": int(planar.sum()),
        "mirror": int(mirror.sum()),
        "else": int((other & ~planar & ~mirror).sum()),
    }
    for s in FAILURES:
        counts[s.name] = int((status == int(s)).sum())
    counts["iterations"] = float(np.median(np.asarray(out.iterations)[right])) if right.any() else float("nan")
    return counts


def measure(n, seed, x_scale, chunk=16, integrator=jaxff.Integrator(), progress=True):
    rows = []
    for name, mu, x_l, ref in references():
        for fix in FIXES:
            for k, eps in enumerate(ERRORS):
                rng = np.random.default_rng([seed, FIXES.index(fix), k])
                guesses, taus = perturbed(ref, x_l, fix, eps, n, rng, x_scale)
                t0 = time.perf_counter()
                out = correct_all(mu, guesses, taus, fix, chunk, integrator)
                dt = time.perf_counter() - t0
                c = classify(ref, out)
                rows.append((name, fix, eps, n, c, dt))
                if progress:
                    print(f"{name:34s} fix={fix} eps={eps:4.0%}: {c} ({dt:.1f} s)", file=sys.stderr)
    return rows


def table(rows):
    head = (
        "| system | fix | error | right orbit | other orbit (planar / mirror / else) | "
        + " | ".join(s.name for s in FAILURES)
        + " | median iterations (right) |\n"
    )
    head += "|" + "---|" * (6 + len(FAILURES)) + "\n"
    lines = []
    for name, fix, eps, n, c, _ in rows:
        pct = lambda k: f"{100.0 * c[k] / n:.0f} %"  # noqa: E731
        it = "—" if np.isnan(c["iterations"]) else f"{c['iterations']:.0f}"
        other = f"{pct('other')} ({c['planar']} / {c['mirror']} / {c['else']})"
        lines.append(
            f"| {name} | {fix} | {eps:.0%} | {pct('right')} | {other} | "
            + " | ".join(pct(s.name) for s in FAILURES)
            + f" | {it} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=64, help="guesses per cell (default 64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--x-scale", choices=("orbit", "barycentric"), default="orbit")
    p.add_argument("--chunk", type=int, default=16, help="guesses per vmap batch (default 16)")
    p.add_argument("--max-steps", type=int, default=None, help="Integrator(max_steps=...) of the corrections")
    p.add_argument("--out", default=str(OUT), help="Markdown file to write (default docs/basins.md)")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    integrator = jaxff.Integrator() if a.max_steps is None else jaxff.Integrator(max_steps=a.max_steps)
    rows = measure(a.samples, a.seed, a.x_scale, a.chunk, integrator)
    total = time.perf_counter() - t0
    shown = [x for i, x in enumerate(argv) if not (x.startswith("--out") or (i and argv[i - 1] == "--out"))]
    cmd = " ".join(["PYTHONPATH=. python tools/basins.py", *shown])
    text = (
        "# Basins of convergence of `correct_halo`\n\n"
        f"Generated by `{cmd}` on {datetime.date.today().isoformat()} "
        f"(jaxff {jaxff.__version__}, {total:.0f} s on {jax.devices()[0].platform}); do not edit by hand.\n\n"
        + __doc__.split("\n\n", 2)[2].replace(
            "The perturbation:",
            f"Samples per cell: {a.samples}, seed {a.seed}, x scale `{a.x_scale}`, `{integrator}`.\nThe perturbation:",
        )
        + "\n"
        + table(rows)
        + "\nPercentages are of the samples of each row; the planar / mirror / else split of the other\n"
        "orbits is in counts. Every guess counted under a failure status was reported with that\n"
        "status (`throw=False`); none raised.\n"
    )
    pathlib.Path(a.out).write_text(text)
    print(table(rows))
    print(f"wrote {a.out} ({total:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
