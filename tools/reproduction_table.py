"""Generate docs/reproduction.md: thesis numbers beside jaxff's, computed now.

    python tools/reproduction_table.py          # rewrite docs/reproduction.md
    python tools/reproduction_table.py --check  # recompute; exit 1 if the file is stale

Every jaxff number below is computed by this script from the library (nothing typed in
but the thesis's printed values). Values are rounded to the digits shown, so that the
file is stable across machines; the tests run `--check`.
"""

from __future__ import annotations

import math
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import leo  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent.parent / "docs" / "reproduction.md"


def rows():
    sysm = jaxff.SUN_EARTH_THESIS
    mu, km = sysm.mu, sysm.length_km
    day = sysm.time_s / 86400
    vel_mm = km / sysm.time_s * 1e6
    out = []

    def add(where, what, thesis, ours, fmt, unit="", note=""):
        t = thesis if isinstance(thesis, str) else format(thesis, fmt)
        j = format(float(ours), fmt)
        diff = "" if isinstance(thesis, str) else format(float(j) - float(t), ".2e")  # of the shown digits
        out.append((where, what, t, j, diff, unit, note))

    # Chapter 2
    L = np.asarray(jaxff.libration_points(mu))
    add("Table 2.2", "L1 x", 0.98998643221187, L[0, 0], ".14f", "-")
    add("Table 2.2", "L2 x", 1.01007474491390, L[1, 0], ".14f", "-")
    eig = np.asarray(jaxff.libration_eigenvalues(mu, 1))
    add(
        "Table 2.3",
        "L1 real eigenvalue",
        1.4141,
        float(np.max(eig.real)),
        ".4f",
        "-",
        "E1: thesis wrong (signed cubes)",
    )
    # Chapter 3
    guess = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
    o = jaxff.correct_halo(mu, guess, 1.53, fix="x")
    add("Table 3.3", "L1 halo z0", -0.001543996135220, o.state0[2], ".14f", "-")
    add("Table 3.3", "L1 halo ẏ0", -0.010527737547337, o.state0[4], ".14f", "-")
    lam = np.asarray(jaxff.monodromy_eigenvalues(o))
    add("Table 3.4", "largest monodromy eigenvalue", 1593.639, float(np.max(np.abs(lam))), ".3f", "-")
    # Chapter 4
    chief_guess = jnp.array([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0])
    orbit = jaxff.correct_halo(mu, chief_guess, 1.53, fix="z")
    chief = jaxff.Chief.from_orbit(orbit)
    add(
        "Table 4.1",
        "chief period",
        177.5833,
        float(orbit.period) * day,
        ".4f",
        "d",
        "CR3BP chief through the thesis's z",
    )
    dep = jaxff.optics(chief, jaxff.formation_offset(1.0 / km, math.radians(-30.0), math.radians(90.0)))
    dv = np.asarray(dep.state0[3:] - chief.state0[3:]) * vel_mm
    thesis_dv = (
        np.array([0.000079287255726, 0.009561447356541, -0.000003817998113])
        - np.array([0.000079282180680, 0.009561450590853, -0.000003813751236])
    ) * vel_mm
    for k, c in enumerate("xyz"):
        add(
            "Table 4.1",
            f"deputy − chief v{c} (ρ 1 km, α −30°, β 90°)",
            round(float(thesis_dv[k]), 4),
            dv[k],
            ".4f",
            "mm/s",
            "CR3BP",
        )
    add(
        "4.3.3",
        "quasi-plane inclination",
        126.7775,
        float(np.degrees(jaxff.quasi_plane_inclination(chief))),
        ".4f",
        "deg",
    )
    # Chapter 8
    c = leo.ChiefOrbit.from_degrees(7092.0, 0.0, 70.0, 45.0, 0.0, 0.0)
    p90 = np.asarray(leo.pco_initial_conditions(c, 1.0, math.radians(90.0))) * 1e3
    add("Table 8.2", "PCO x0", -500.0705, p90[0], ".4f", "m")
    add("Table 8.2", "PCO ẏ0", 1.0567, p90[4], ".5f", "m/s")
    yz = leo.optics(c, jnp.array([-0.5, 0.0, 1.0]), j2=False)
    add("Table 8.2", "OPTICs YZ ẏ0 (no J2)", 1.057, float(yz.state0[4]) * 1e3, ".5f", "m/s")
    yz2 = leo.optics(c, jnp.array([-0.5, 0.0, 1.0]))
    add("Table 8.2", "OPTICs YZ ẏ0 (J2)", 1.057, float(yz2.state0[4]) * 1e3, ".5f", "m/s")
    for ph, thesis_x, thesis_vy in ((60, -434.7454, 0.91622), (30, -252.9385, 0.53016)):
        s0 = np.asarray(leo.pco_initial_conditions(c, 1.0, math.radians(ph))) * 1e3
        da = -(16 / 3) * float(c.j2 * c.r_earth / c.a) * math.sin(2 * float(c.i)) * math.cos(math.radians(ph))
        s1 = np.asarray(leo.pco_initial_conditions(c, 1.0, math.radians(ph), delta_a=da)) * 1e3
        tab = "8.3" if ph == 60 else "8.4"
        add(f"Table {tab}", "PCO x0 (δa = 0)", thesis_x, s0[0], ".4f", "m", "E17")
        add(f"Table {tab}", "PCO x0 (E17 δa)", thesis_x, s1[0], ".4f", "m", "E17 empirical δa")
        add(f"Table {tab}", "PCO ẏ0 (E17 δa)", thesis_vy, s1[4], ".5f", "m/s", "E17 empirical δa")
    pco = leo.pco_initial_conditions(c, 1.0, math.radians(30.0))
    pos = jnp.array([0.0, 0.8660254, 0.4330127])
    xz = leo.optics(c, pos, velocity_guess=leo.cw_velocity_guess(c, pos, "xz"))
    kp, kx = (
        leo.formation_keeping(c, pco, 30, samples_per_orbit=20),
        leo.formation_keeping(c, xz.state0, 30, samples_per_orbit=20),
    )
    add("8.6", "30-orbit ΔV, PCO", 0.0402, float(kp.total_dv) * 1e3, ".4f", "m/s", "different ΔV model, docs/leo.md")
    add("8.6", "30-orbit ΔV, OPTICs XZ", 0.02465, float(kx.total_dv) * 1e3, ".5f", "m/s")
    add("8.6", "ΔV ratio OPTICs XZ / PCO", 0.613, float(kx.total_dv / kp.total_dv), ".3f", "-")
    return out


def render(table):
    lines = [
        "# Reproduction table",
        "",
        "Thesis values beside jaxff's, **generated** by `tools/reproduction_table.py` (the tests run",
        "`--check`, so this file cannot go stale). Δ = jaxff − thesis. Notes name the erratum",
        "(docs/errata.md) or model where they differ on purpose.",
        "",
        "| where | quantity | thesis | jaxff | Δ | unit | note |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [f"| {w} | {q} | {t} | {j} | {d} | {u} | {n} |" for w, q, t, j, d, u, n in table]
    return "\n".join(lines) + "\n"


def _cells(text):
    return [
        [c.strip() for c in line.strip("|").split("|")]
        for line in text.splitlines()
        if line.startswith("| ") and "---" not in line
    ]


def _same(old, new):
    # Equal text, except that a jaxff value may move by one unit in its last shown digit
    # (another CPU's floating-point rounding) and Δ with it.
    a, b = _cells(old), _cells(new)
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b):
        if len(ra) != len(rb) or ra[:3] != rb[:3] or ra[5:] != rb[5:]:
            return False
        if ra[3] != rb[3]:
            try:
                decimals = len(ra[3].split(".")[1]) if "." in ra[3] else 0
                if abs(float(ra[3]) - float(rb[3])) > 1.01 * 10.0**-decimals:
                    return False
            except ValueError:
                return False
    return True


def main(argv):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    from _generated import write_or_check

    text = render(rows())
    return write_or_check(OUT, text, argv, same=_same)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
