"""Generate docs/invalid_inputs.md: the invalid inputs jaxff is tested with, and the error each gives.

    python tools/invalid_inputs_table.py          # rewrite docs/invalid_inputs.md
    python tools/invalid_inputs_table.py --check  # exit 1 if the file is stale

tests/test_invalid_inputs.py runs every case (each must raise exactly the exception type
listed with a message matching its pattern, never return a NaN result) and the --check.
"""

from __future__ import annotations

import pathlib
import subprocess
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import leo  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent.parent / "docs" / "invalid_inputs.md"
MU = jaxff.SUN_EARTH_THESIS.mu
HALO_GUESS = jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])
CHIEF = leo.ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)


def _x64_disabled():
    code = "import jaxff, jax.numpy as jnp\njaxff.propagate(jaxff.cr3bp_rhs, jnp.ones(6), 0.0, 1.0, 0.01)\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    line = next(ln for ln in r.stderr.splitlines() if ln.startswith("RuntimeError:"))
    raise RuntimeError(line.removeprefix("RuntimeError: "))


def _scan_stub():
    from jaxff.formation import FormationScan

    z = jnp.zeros((1, 1))
    stats = {k: z for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "residual")}
    return FormationScan(
        alphas=jnp.zeros(1),
        betas=jnp.zeros(1),
        rho=jnp.asarray(1.0),
        converged=jnp.ones((1, 1), bool),
        status=jnp.zeros((1, 1), jnp.int32),
        state0=jnp.zeros((1, 1, 6)),
        **stats,
    )


def _foreign_file():
    path = pathlib.Path("/tmp/jaxff_invalid_inputs_plain.npz")
    np.savez(path, x=np.zeros(3))
    return jaxff.load(path)


# (area, input tried, call, the exception type it must raise, a regex its message must match)
E = jaxff.JaxffInputError
C = jaxff.ConvergenceError


def _plain_chief():
    # A chief from the Table 3.3 guess (not corrected: the checks answer before any integration
    # but floquet_deputy's, whose refusal comes after its monodromy).
    return jaxff.Chief(HALO_GUESS, 3.06, args=MU)


CASES = [
    (
        "CR3BP",
        "μ = 0",
        lambda: jaxff.correct_halo(0.0, HALO_GUESS, 1.53),
        E,
        r"invalid mass ratio mu=0\.0: .* \(0, 0\.5\]",
    ),
    ("CR3BP", "μ = 0.7 (> 0.5)", lambda: jaxff.libration_points(0.7), E, r"invalid mass ratio mu=0\.7"),
    (
        "CR3BP",
        "libration point 6",
        lambda: jaxff.libration_eigenvalues(MU, 6),
        E,
        r"unknown libration point 6: use an integer 1\.\.5",
    ),
    ("CR3BP", "libration point 1.5", lambda: jaxff.libration_eigenvalues(MU, 1.5), E, r"unknown libration point 1\.5"),
    (
        "propagation",
        "state with a NaN",
        lambda: jaxff.propagate(jaxff.cr3bp_rhs, jnp.array([np.nan, 0, 0, 0, 0, 0.0]), 0.0, 1.0, MU),
        E,
        r"state0 contains non-finite values",
    ),
    (
        "propagation",
        "state of shape (5,)",
        lambda: jaxff.correct_halo(MU, jnp.ones(5), 1.53),
        E,
        r"must have shape \(\.\.\., 6\).*got shape \(5,\)",
    ),
    (
        "propagation",
        "float32 state",
        lambda: jaxff.propagate(jaxff.cr3bp_rhs, np.ones(6, np.float32), 0.0, 1.0, MU),
        E,
        r"state0 was given as float32; jaxff works in float64",
    ),
    ("propagation", "x64 disabled", _x64_disabled, RuntimeError, r"jaxff needs 64-bit floats"),
    (
        "propagation",
        "method 'rk45'",
        lambda: jaxff.propagate(jaxff.cr3bp_rhs, HALO_GUESS, 0.0, 1.0, MU, method="rk45"),
        E,
        r"unknown method 'rk45'",
    ),
    (
        "propagation",
        "method 'rk4' without dt",
        lambda: jaxff.propagate(jaxff.cr3bp_rhs, HALO_GUESS, 0.0, 1.0, MU, method="rk4"),
        E,
        r"method='rk4' needs a fixed step dt > 0",
    ),
    (
        "propagation",
        "t1 = inf",
        lambda: jaxff.propagate(jaxff.cr3bp_rhs, HALO_GUESS, 0.0, np.inf, MU),
        E,
        r"t1 must be finite",
    ),
    ("periodic orbits", "tol = 0", lambda: jaxff.correct_halo(MU, HALO_GUESS, 1.53, tol=0.0), E, r"tol must be > 0"),
    (
        "periodic orbits",
        "Newton not converging (max_iter = 1)",
        lambda: jaxff.correct_halo(MU, HALO_GUESS, 1.53, max_iter=1),
        C,
        r"correct_halo did not converge: MAX_ITERATIONS.*residual = .* after 1 of 1 iterations",
    ),
    ("formation", "ρ = 0 in formation_offset", lambda: jaxff.formation_offset(0.0, 0.1, 0.2), E, r"rho must be > 0"),
    (
        "formation",
        "ρ < 0 in a Formation",
        lambda: jaxff.Formation([-1.0], [0.0], [0.0]),
        E,
        r"every deputy needs rho > 0",
    ),
    ("formation", "scan statistic 'mean'", lambda: _scan_stub().best_alpha("mean"), E, r"statistic must be one of"),
    (
        "formation",
        "keep_formation over 0 periods",
        lambda: jaxff.keep_formation(_plain_chief(), np.zeros((1, 6)), 0),
        E,
        r"n_periods must be an integer >= 1",
    ),
    (
        "formation",
        "quasi_halo_torus of size −1",
        lambda: jaxff.quasi_halo_torus(_plain_chief(), -1.0),
        E,
        r"size must be finite and > 0",
    ),
    (
        "formation",
        "floquet_deputy at a zero offset",
        lambda: jaxff.floquet_deputy(_plain_chief(), np.zeros(3)),
        E,
        r"every offset must be nonzero",
    ),
    (
        "ephemeris",
        "epoch JD 2 600 000 (year 2406) with DE421",
        lambda: jaxff.perturbations.DisturbedModel(2.6e6, ephemeris=jaxff.ephemeris.DE421()),
        E,
        r"epoch JD 2600000\.0 is outside the span of DE421",
    ),
    (
        "ephemeris",
        "epoch JD 2 000 000 with the mean elements",
        lambda: jaxff.perturbations.DisturbedModel(2.0e6),
        E,
        r"epoch JD 2000000\.0 is outside the span of the thesis's mean elements",
    ),
    (
        "ephemeris",
        "planet_form 'indirect'",
        lambda: jaxff.perturbations.DisturbedModel(2458271.0, planet_form="indirect"),
        E,
        r"planet_form must be one of",
    ),
    (
        "LEO",
        "inclination 70 (degrees given as radians)",
        lambda: leo.ChiefOrbit(7092, 0, 70, 0.7, 0, 0),
        E,
        r"inclination i=70 is outside \[0, pi\] rad: angles are radians",
    ),
    (
        "LEO",
        "eccentricity 1",
        lambda: leo.ChiefOrbit(7092, 1.0, 1.2, 0, 0, 0),
        E,
        r"eccentricity must satisfy 0 <= e < 1",
    ),
    (
        "LEO",
        "a = 6000 km (below the surface)",
        lambda: leo.ChiefOrbit(6000, 0, 1.2, 0, 0, 0),
        E,
        r"a\(1-e\) = 6000 km is inside the Earth",
    ),
    (
        "LEO",
        "a = 7.092 (Earth radii or Mm, not km)",
        lambda: leo.ChiefOrbit(7.092, 0, 1.2, 0, 0, 0),
        E,
        r"a is in km, not in Earth radii or metres",
    ),
    ("LEO", "PCO ρ = 0", lambda: leo.pco_initial_conditions(CHIEF, 0.0, 0.3), E, r"rho must be finite and > 0 \(km\)"),
    (
        "LEO",
        "OPTICs at the chief (ρ = 0)",
        lambda: leo.optics(CHIEF, jnp.zeros(3)),
        E,
        r"position must not be the chief itself",
    ),
    (
        "LEO",
        "OPTICs model 'cw'",
        lambda: leo.optics(CHIEF, jnp.array([0.1, 0, 0]), model="cw"),
        E,
        r"unknown model 'cw'",
    ),
    (
        "LEO",
        "OPTICs with 3 fixed steps over the period",
        lambda: leo.optics(CHIEF, jnp.array([0.1, 0, 0]), integrator=jaxff.Integrator(steps=3)),
        E,
        r"fixed steps over the period must be >= 8",
    ),
    (
        "LEO",
        "OPTICs rcond = 1",
        lambda: leo.optics(CHIEF, jnp.array([0.1, 0, 0]), rcond=1.0),
        E,
        r"rcond must satisfy 0 <= rcond < 1",
    ),
    (
        "LEO",
        "energy matching for 'w'",
        lambda: leo.energy_matching(CHIEF, jnp.zeros(6), "w"),
        E,
        r"solve_for must be one of",
    ),
    (
        "LEO",
        "propagate_relative for −1 orbits",
        lambda: leo.propagate_relative(CHIEF, jnp.zeros(6).at[0].set(0.1), -1),
        E,
        r"n_orbits must be a finite number > 0",
    ),
    (
        "LEO",
        "propagate_relative, 10 fixed steps for 2 orbits",
        lambda: leo.propagate_relative(CHIEF, jnp.zeros(6).at[0].set(0.1), 2, integrator=jaxff.Integrator(steps=10)),
        E,
        r"below 8 steps per orbit",
    ),
    (
        "LEO",
        "propagate_relative with stepping 'fixed'",
        lambda: leo.propagate_relative(CHIEF, jnp.zeros(6).at[0].set(0.1), 2, stepping="fixed"),
        E,
        r"unknown stepping 'fixed'",
    ),
    (
        "disturbed model",
        "keep_halo scheme 'position'",
        lambda: jaxff.perturbations.keep_halo(None, HALO_GUESS, 3.06, scheme="position"),
        E,
        r"scheme must be 'velocity' or 'thesis'",
    ),
    ("persistence", "load a non-jaxff .npz", _foreign_file, E, r"is not a jaxff result file"),
    (
        "persistence",
        "save a CR3BP system",
        lambda: jaxff.save(jaxff.SUN_EARTH_THESIS, "/tmp/x.npz"),
        E,
        r"cannot save a CR3BP",
    ),
]


def run_case(call):
    """(error type, first line of its message); raises AssertionError if nothing is raised."""
    try:
        call()
    except Exception as e:  # noqa: BLE001 — recording what the library raises is the point
        return type(e).__name__, str(e).strip().splitlines()[0]
    raise AssertionError("no error raised")


def render():
    lines = [
        "# Invalid inputs and the errors they give",
        "",
        "Generated by `tools/invalid_inputs_table.py` from the cases `tests/test_invalid_inputs.py` runs",
        "(every one must raise; none may return a NaN orbit). `JaxffInputError` is a `ValueError`;",
        "`ConvergenceError` a `RuntimeError` naming the residual and the iterations. Checks run on",
        "concrete values before tracing; inside `jit`/`vmap` the solvers report `converged`,",
        "`iterations`, `residual` and `status` (`jaxff.Status`) as data instead.",
        "",
        "Angles: jaxff takes radians everywhere. Only the inclination of a LEO `ChiefOrbit` has a",
        "range that exposes degrees (outside [0, π]); α, β, Ω, ω, M accept any real number, so a",
        "value in degrees there is not detected — use `np.radians` or `ChiefOrbit.from_degrees`.",
        "",
        "| area | input | error | message |",
        "|---|---|---|---|",
    ]
    for area, what, call, _, _ in CASES:
        kind, msg = run_case(call)
        msg = msg.replace("|", "\\|")
        lines.append(f"| {area} | {what} | `{kind}` | {msg} |")
    return "\n".join(lines) + "\n"


def main(argv):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    from _generated import write_or_check

    text = render()
    return write_or_check(OUT, text, argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
