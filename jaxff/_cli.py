"""The `jaxff` command: `jaxff design`, `jaxff scan`, `jaxff leo`.

Each command writes into its output folder (default `jaxff-out/design`, `jaxff-out/scan`,
`jaxff-out/leo`: one folder to ignore or delete): `results.json` (metadata and display
values rounded to 12 significant digits; `json_floats` names the exact ones), `arrays.npz`
(grids and trajectories, float64, loads back bit for bit), PNG figures and a short
Markdown `report.md`. Options come from the command line or a TOML file (`--config`:
top-level keys and a table named after the command; the command line wins); `--help`
shows each option's effective default, `jaxff --version` the version.

What the command guarantees (docs/reliability.md):

- Every option is checked before any computation: its type (a TOML string is not a
  boolean, 2.9 is not an integer), its range (NaN, inf, 0 and negative sizes), the output
  folder (an existing file, a non-empty folder that is not a jaxff output, an unwritable
  or too-long path) and the memory the run would need (refused beyond what is available,
  with the estimate named). A refusal is one line on stderr and exit status 2; a solver
  that does not converge exits with 1.
- The outputs are written into a staging folder beside `--out` (files created new, never
  through a symlink, fsync'd) and put in place by one rename (Linux: an atomic exchange),
  so `--out` holds either the previous complete output or the new one, never a mixture;
  a previous run's extra files go with it. A scan's `checkpoint/` is carried over.
- SIGINT (Ctrl-C) exits with 130 and SIGTERM with 143, each with one message; `--out` is
  left as it was (a scan keeps its finished chunks for a resume).
- A scan's `checkpoint/` holding a different scan is refused before the chief is computed,
  naming what differs, `--out` and `--fresh` (which discards it).
- Plausibility warnings (a `--rho-km` of 1 000 km or more, an angle in degrees that looks
  like radians, a design's ρ band beyond 2 ρ_req) and the library's `JaxffWarning`s are one
  `jaxff: WARNING: ...` line each on stderr, and listed in results.json's `warnings`.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import ctypes
import datetime as _dt
import errno
import gc
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from typing import Any

from ._io import _fsync_folder, _pid_alive

__all__ = ["main"]

# The thesis's chiefs (Table 4.1 at L1, Table 4.14 at L2), nondimensional synodic, and their
# half-period guesses; jaxff's chief is the CR3BP halo through them with the same z.
THESIS_CHIEFS = {
    1: ([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0], 1.53),
    2: ([1.011239967214, 0.0, -0.000850376654, 0.0, -0.009166722628, 0.0], 1.55),
}
#: The keeping modes of `jaxff design --keeping` (`jaxff.keep_formation`'s `method`).
KEEPING_HELP = {
    "none": "no burns (the deputies fly their design)",
    "optics": "the thesis's approach every period: re-solve OPTICs and fire the velocity difference (the baseline)",
    "optimised": "burns planned by gradients: least ΔV with ρ(t) in the one-period band",
}

#: The thesis's optimum elevations (5: 102.5° at L1, 110.5° at L2).
THESIS_OPTIMUM_DEG = {1: 102.5, 2: 110.5}

DESIGN_DEFAULTS = dict(
    point="L1",
    chief=None,
    amplitude_km=None,
    epoch=None,  # DEFAULT_EPOCH for cr3bp/disturbed; --model ephemeris requires one
    model="cr3bp",
    planets="complete",
    ephemeris="mean",
    revs=4,
    patches_per_rev=8,
    rev=0,
    formation="isf",
    rho_km=1.0,
    alpha_deg=None,
    beta_deg=0.0,
    samples=2000,
    html=False,
    out="jaxff-out/design",
    oem=False,
    periods=1,
    keeping="none",
    floquet=False,
    burns_per_period=1,
)
SCAN_DEFAULTS = dict(
    point="L1",
    chief=None,
    amplitude_km=None,
    epoch=None,  # DEFAULT_EPOCH for the disturbed model
    model="cr3bp",
    planets="complete",
    ephemeris="mean",
    rho_km=1.0,
    alpha_step_deg=10.0,
    beta_step_deg=10.0,
    chunk=64,
    samples=2000,
    method="auto",
    fresh=False,
    out="jaxff-out/scan",
)
#: The epoch of the cr3bp and disturbed models when none is given (UTC).
DEFAULT_EPOCH = "2018-06-01T12:00"
#: TDB − UTC (s) for the ephemeris model: TT − TAI = 32.184 s plus TAI − UTC = 37 s (the leap
#: seconds since 2017-01-01; none announced since); TDB − TT (< 1.7 ms, periodic) is ignored.
#: Epochs before 2017 are off by the leap seconds since then (≤ 27 s before 1972).
TDB_MINUS_UTC_S = 69.184
#: Fixed Dopri8 steps per revolution of the ephemeris chief for OPTICs (≈ 0.6 d each): the
#: adaptive solver's step sequences differ between the chief and a deputy, so their
#: difference (the relative return condition) carries ~0.5 m of noise and Newton stalls
#: there; fixed steps integrate both on the same grid (the Chief's `Integrator(steps=...)`).
EPHEMERIS_CHIEF_STEPS = 300

FAMILY_DEFAULTS = dict(
    system="earth-moon",
    mu=None,
    point=1,
    family="halo",
    branch=None,
    max_members=200,
    plotted=24,
    out="jaxff-out/family",
)

#: `jaxff family --system` names (jaxff.system_preset).
FAMILY_SYSTEMS = ("earth-moon", "sun-earth", "sun-mars", "jupiter-europa", "saturn-titan")

LEO_DEFAULTS = dict(
    a_km=7092.0,
    e=0.0,
    i_deg=70.0,
    raan_deg=45.0,
    argp_deg=0.0,
    m_deg=0.0,
    phase_deg=30.0,
    rho_km=1.0,
    orbits=30,
    j2=True,
    samples_per_orbit=60,
    out="jaxff-out/leo",
)


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not usage + message
        raise CLIError(message)


#: What the formation names of `jaxff design --formation` stand for (thesis 4.3, 4.4;
#: jaxff/formation/_formations.py): deputies at (ρ, α, β) from the chief.
FORMATION_HELP = {
    "isf": "inclined square: 4 deputies at ρ, a square in the plane tilted by α from the x–y plane (thesis Table 4.6)",
    "sf": "square: 4 deputies at ρ, a square in the y–z plane (Table 4.4)",
    "etf": "equilateral triangle: 3 deputies at ρ in the y–z plane (Table 4.2)",
    "uaf": "uniform aligned: 4 deputies on one line at ρ, 2ρ, 3ρ, 4ρ in the direction (α, β) (Table 4.10)",
    "single": "one deputy at ρ in the direction (α, β)",
}


def _plural(n: int, word: str, plural: str | None = None) -> str:
    """`1 deputy`, `4 deputies`: the count with the word's singular or plural."""
    if n == 1:
        return f"1 {word}"
    return f"{n} {plural or (word[:-1] + 'ies' if word.endswith('y') else word + 's')}"


def _show_default(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer():
        return f"{v:g}"
    return str(v)


def _add_defaults(sub: argparse.ArgumentParser, defaults: dict, shown: dict | None = None):
    """Append the effective default to every option's help: options default to None on the
    command line (so that a --config file can set them), so argparse's own
    `ArgumentDefaultsHelpFormatter` would show "None". `shown` overrides the text of a
    default (one that depends on other options)."""
    shown = shown or {}
    for action in sub._actions:
        key = action.dest
        if key not in defaults or action.help in (None, argparse.SUPPRESS):
            continue
        if key in shown:
            text = shown[key]
        elif defaults[key] is None:
            continue
        else:
            text = _show_default(defaults[key])
        action.help = f"{action.help} (default: {text})".replace("%", "%%")


def _parser():
    from . import __version__

    p = _Parser(
        prog="jaxff",
        description="Differentiable formation-flight design (halo orbits and LEO). "
        "Every option can also be set in a TOML file (--config); the command line wins.",
    )
    p.add_argument("--version", action="version", version=f"jaxff {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common_halo(s, table):
        s.add_argument("--config", help=f"TOML file; its top-level keys and [{table}] table set the options")
        s.add_argument("--point", choices=["L1", "L2"], default=None, help="Sun–Earth libration point")
        s.add_argument(
            "--chief", default=None, help="chief guess 'x,y,z,vx,vy,vz' (nondimensional synodic, y = 0: x–z plane)"
        )
        s.add_argument(
            "--amplitude-km", type=float, default=None, help="Richardson halo of this A_z (km) as the chief guess"
        )
        s.add_argument(
            "--epoch",
            default=None,
            help="UTC date YYYY-MM-DD[THH:MM[:SS]][Z|±HH:MM] (an offset is converted to UTC); --model disturbed: the "
            "planets' date, read as TDB (TDB − UTC ≈ 69 s, not applied)"
            + (
                "; --model ephemeris: the first patch's epoch (required; TDB = UTC + 69.184 s)"
                if table == "design"
                else ""
            )
            + "; refused with --model cr3bp (autonomous: it has no date)",
        )
        s.add_argument(
            "--model",
            choices=["cr3bp", "disturbed", "ephemeris"],  # ephemeris for a scan: refused with a message saying why
            default=None,
            help="dynamics: cr3bp; disturbed: CR3BP + SRP + planets at --epoch"
            + ("; ephemeris: the chief converged in DE421 (Sun, Earth, Moon)" if table == "design" else "")
            + ("" if table == "design" else " (ephemeris: `jaxff design` only)"),
        )
        s.add_argument(
            "--planets",
            choices=["direct", "complete", "none"],
            default=None,
            help="planet perturbation of --model disturbed: direct, complete (direct + indirect) or none",
        )
        s.add_argument(
            "--ephemeris",
            choices=["mean", "de421"],
            default=None,
            help="planet positions of --model disturbed: mean (thesis Table A.1, 1900–2100) or de421 (1900–2050)",
        )
        s.add_argument(
            "--rho-km", type=float, default=None, help="required deputy distance ρ from the chief (km, not m or AU)"
        )
        s.add_argument("--samples", type=int, default=None, help="ρ(t) samples per chief period (>= 10)")
        s.add_argument("--out", default=None, help="output folder (created; replaced as a whole on success)")

    d = sub.add_parser(
        "design",
        help="chief halo, deputies by OPTICs, ρ(t) statistics, figures",
        description="Correct the chief halo, design the formation's deputies by OPTICs (periodic relative orbits), "
        "and write their ρ(t) statistics and figures. Formations: "
        + "; ".join(f"{k}: {v}" for k, v in FORMATION_HELP.items())
        + ".",
    )
    common_halo(d, "design")
    d.add_argument(
        "--formation",
        choices=list(FORMATION_HELP),
        default=None,
        help="formation type: isf inclined square, sf square, etf equilateral triangle, uaf uniform aligned, "
        "single one deputy (see above)",
    )
    d.add_argument(
        "--alpha-deg", type=float, default=None, help="elevation α from the x–y plane (deg; isf, uaf, single)"
    )
    d.add_argument("--beta-deg", type=float, default=None, help="azimuth β from +x toward +y (deg; uaf, single)")
    d.add_argument("--revs", type=int, default=None, help="--model ephemeris: revolutions of the chief (>= 1)")
    d.add_argument(
        "--patches-per-rev",
        type=int,
        default=None,
        help="--model ephemeris: multiple-shooting patches per revolution (>= 3)",
    )
    d.add_argument(
        "--rev",
        type=int,
        default=None,
        help="--model ephemeris: the revolution the deputies are designed over (< --revs)",
    )
    d.add_argument(
        "--periods",
        type=int,
        default=None,
        help="fly the formation for this many chief periods (>= 1; --model ephemeris: revolutions, <= --revs)",
    )
    d.add_argument(
        "--keeping",
        choices=list(KEEPING_HELP),
        default=None,
        help="formation keeping over --periods: " + "; ".join(f"{k}: {v}" for k, v in KEEPING_HELP.items()),
    )
    d.add_argument(
        "--floquet",
        action="store_true",
        default=None,
        help="design the deputies by Floquet modes (no unstable component; jaxff.floquet_deputy) instead of OPTICs",
    )
    d.add_argument(
        "--burns-per-period", type=int, default=None, help="--keeping optics/optimised: burns per chief period (>= 1)"
    )
    d.add_argument("--oem", action="store_true", default=None, help=OEM_HELP)
    d.add_argument(
        "--html",
        action="store_true",
        default=None,
        help="also write report.html: the report with interactive 3-D orbits (offline; needs jaxff[report])",
    )

    s = sub.add_parser(
        "scan",
        help="α×β scan of one deputy, chunked and resumable",
        description="Scan one deputy's direction (α, β) over [0°, 180°]² and map its ρ(t) statistics. Finished "
        "chunks are kept in OUT/checkpoint/: rerun the same command to resume; a different scan into the same "
        "--out is refused before any computation (give another --out, or --fresh).",
    )
    common_halo(s, "scan")
    s.add_argument("--alpha-step-deg", type=float, default=None, help="α grid step over [0°, 180°] (deg)")
    s.add_argument("--beta-step-deg", type=float, default=None, help="β grid step over [0°, 180°] (deg)")
    s.add_argument("--chunk", type=int, default=None, help="grid points per compiled batch (memory ∝ chunk × samples)")
    s.add_argument(
        "--method",
        choices=["auto", "newton", "linear"],
        default=None,
        help="auto: linear, with Newton where the computed second-order error bound exceeds 1e-4 ρ (every point "
        "from ~1 000 km); newton: OPTICs + nonlinear ρ(t) per deputy; linear: about the chief's STM, ~100× faster",
    )
    s.add_argument(
        "--fresh",
        action="store_true",
        default=None,
        help="discard the checkpoint of a previous scan in --out (its finished chunks) instead of resuming it",
    )
    # Several processes (docs/distributed.md): the launch, not the scan, so command-line only (no TOML key).
    s.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="run as one of --num-processes processes on JAX's distributed runtime: process 0's address "
        "(a free port on its host); each process computes its share of the chunks, process 0 writes the outputs",
    )
    s.add_argument("--num-processes", type=int, metavar="P", help="the number of processes (with --coordinator)")
    s.add_argument("--process-id", type=int, metavar="K", help="this process's index, 0 … P−1 (with --coordinator)")
    s.add_argument(
        "--distributed",
        action="store_true",
        help="join JAX's distributed runtime with the cluster detected from the environment (SLURM srun, "
        "Open MPI): --coordinator, --num-processes and --process-id are then read from it",
    )

    le = sub.add_parser(
        "leo",
        help="LEO design and comparison: PCO, GROM, OPTICs",
        description="A LEO formation (thesis ch. 8): the PCO, GROM and OPTICs designs of one deputy, their ρ(t) "
        "over the flown orbits, and the energy-matching ΔV of formation keeping.",
    )
    le.add_argument("--config", help="TOML file; its top-level keys and [leo] table set the options")
    for name, what, unit in [
        ("a-km", "semi-major axis", "km"),
        ("e", "eccentricity", "-"),
        ("i-deg", "inclination", "deg"),
        ("raan-deg", "right ascension of the ascending node", "deg"),
        ("argp-deg", "argument of perigee", "deg"),
        ("m-deg", "mean anomaly", "deg"),
    ]:
        le.add_argument(f"--{name}", type=float, default=None, help=f"chief's {what} ({unit}; thesis Table 8.1)")
    le.add_argument("--phase-deg", type=float, default=None, help="PCO phase angle (deg)")
    le.add_argument("--rho-km", type=float, default=None, help="formation size ρ (km)")
    le.add_argument("--orbits", type=int, default=None, help="chief orbits to fly (>= 1)")
    le.add_argument("--no-j2", dest="j2", action="store_false", default=None, help="Keplerian dynamics (no J2)")
    le.add_argument(
        "--samples-per-orbit",
        type=int,
        default=None,
        help="ρ(t) samples per chief orbit (>= 2), and of each formation-keeping orbit",
    )
    le.add_argument("--out", default=None, help="output folder (created; replaced as a whole on success)")

    fa = sub.add_parser(
        "family",
        help="a periodic-orbit family of a system: seeded at its libration point, continued to its end",
        description="Compute one family of symmetric periodic orbits of a CR3BP system from its natural start "
        "(Lyapunov and vertical orbits from the linear modes at L1/L2/L3, halo and axial orbits from the "
        "Lyapunov family's bifurcations, butterflies from the halo family's period doubling, DROs/DPOs about the "
        "smaller primary) and continue it with an adaptive step until an event ends it (collision with a "
        "primary, escape, period bound, closed family, max members). Writes family.csv (one member a row, "
        "nondimensional), arrays.npz, results.json (stop_reason), report.md and figures.",
    )
    fa.add_argument("--config", help="TOML file; its top-level keys and [family] table set the options")
    fa.add_argument("--system", choices=FAMILY_SYSTEMS, default=None, help="the system preset (body radii included)")
    fa.add_argument(
        "--mu", type=float, default=None, help="a user-given mass ratio μ instead of the preset's (no collision radii)"
    )
    fa.add_argument("--point", type=int, choices=[1, 2, 3], default=None, help="collinear libration point")
    fa.add_argument(
        "--family",
        choices=["lyapunov", "vertical", "axial", "halo", "butterfly", "dro", "dpo"],
        default=None,
        help="the family (--point is ignored for dro and dpo)",
    )
    fa.add_argument(
        "--branch", choices=["north", "south"], default=None, help="halo and butterfly: the side of largest |z|"
    )
    fa.add_argument("--max-members", type=int, default=None, help="members at most (>= 2)")
    fa.add_argument("--plotted", type=int, default=None, help="members drawn in the 3-D family figure (>= 1)")
    fa.add_argument("--out", default=None, help="output folder (created; replaced as a whole on success)")
    # Last, so that every option added above (and any added to a command later) shows its default.
    _add_defaults(
        d,
        DESIGN_DEFAULTS,
        dict(
            alpha_deg="the thesis's optimum, 102.5 at L1, 110.5 at L2",
            epoch=f"{DEFAULT_EPOCH} for --model disturbed; required for --model ephemeris",
        ),
    )
    _add_defaults(s, SCAN_DEFAULTS, dict(epoch=f"{DEFAULT_EPOCH} for --model disturbed"))
    _add_defaults(le, LEO_DEFAULTS, dict(j2="J2 on"))
    _add_defaults(fa, FAMILY_DEFAULTS, dict(mu="the preset's", branch="north for halo and butterfly"))
    return p


#: The type of every option (a TOML value is checked against it; the command line's are
#: parsed by argparse): "number" (int or float, not bool), "int" (an integer, or a float
#: with an integral value), "str", "bool", "chief" (a string 'x,y,z,vx,vy,vz' or an array
#: of six numbers), "epoch" (an ISO 8601 string, or a TOML date / date-time).
OPTION_TYPES = dict(
    point="str",
    chief="chief",
    amplitude_km="number",
    epoch="epoch",
    model="str",
    planets="str",
    ephemeris="str",
    revs="int",
    patches_per_rev="int",
    rev="int",
    formation="str",
    rho_km="number",
    alpha_deg="number",
    beta_deg="number",
    samples="int",
    out="str",
    alpha_step_deg="number",
    beta_step_deg="number",
    chunk="int",
    method="str",
    a_km="number",
    e="number",
    i_deg="number",
    raan_deg="number",
    argp_deg="number",
    m_deg="number",
    phase_deg="number",
    orbits="int",
    j2="bool",
    samples_per_orbit="int",
    fresh="bool",
    oem="bool",
    html="bool",
    periods="int",
    keeping="str",
    floquet="bool",
    burns_per_period="int",
)
_TYPE_WORDS = dict(
    number="a number",
    int="an integer",
    str="a string",
    bool="true or false (a TOML boolean, unquoted)",
    chief="six numbers ('x,y,z,vx,vy,vz' or an array)",
    epoch="a date (YYYY-MM-DD[THH:MM[:SS]][Z|±HH:MM])",
)


def _toml_name(v) -> str:
    """The TOML kind of a loaded value, for messages."""
    kinds = [
        (bool, "boolean"),
        (int, "integer"),
        (float, "float"),
        (str, "string"),
        (list, "array"),
        (dict, "table"),
        (_dt.datetime, "date-time"),
        (_dt.date, "date"),
        (_dt.time, "time"),
    ]
    return next((name for t, name in kinds if isinstance(v, t)), type(v).__name__)


def _typed(key: str, v, where: str):
    """`v` (from a TOML file) checked against `OPTION_TYPES[key]`, and normalised: an
    integral float becomes an int, a TOML date a string. Raises CLIError naming the key."""
    kind = OPTION_TYPES[key]

    def bad():
        return CLIError(f"{key} in {where} must be {_TYPE_WORDS[kind]}; got {v!r} (a TOML {_toml_name(v)})")

    if kind == "bool":
        if not isinstance(v, bool):
            raise bad()
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise bad()
        return v
    if kind in ("number", "int"):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise bad()
        if kind == "int":
            if isinstance(v, float):
                if not (math.isfinite(v) and v.is_integer()):
                    raise bad()
                v = int(v)
        return v
    if kind == "chief":
        if isinstance(v, str):
            return v
        if isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            return [float(x) for x in v]
        raise bad()
    # epoch
    if isinstance(v, str):
        return v
    if isinstance(v, _dt.datetime):
        return v.isoformat()
    if isinstance(v, _dt.date):
        return v.isoformat()
    raise bad()


def _options(ns, defaults, table):
    """The command's options: its defaults, then the TOML file's top-level keys and its
    `[table]` (a key in both is refused: one would shadow the other), then the command
    line. Unknown keys and tables, and values of the wrong type, are refused."""
    opts = dict(defaults)
    if getattr(ns, "config", None):
        import tomllib

        try:
            with open(ns.config, "rb") as f:
                cfg = tomllib.load(f)
        except FileNotFoundError:
            raise CLIError(f"config file not found: {ns.config}") from None
        except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
            raise CLIError(f"config file {ns.config} cannot be read: {e}") from None
        except tomllib.TOMLDecodeError as e:
            raise CLIError(f"config file {ns.config} is not valid TOML: {e}") from None
        tables = {k: v for k, v in cfg.items() if isinstance(v, dict)}
        top = {k: v for k, v in cfg.items() if not isinstance(v, dict)}
        other = set(tables) - {"design", "scan", "leo", "family"}
        if other:
            raise CLIError(
                f"unknown table(s) in {ns.config}: {', '.join(f'[{t}]' for t in sorted(other))}; "
                "allowed: [design], [scan], [leo], [family]"
            )
        section = tables.get(table, {})
        for keys, where in ((top, "the top level"), (section, f"[{table}]")):
            unknown = set(keys) - set(defaults)
            if unknown:
                raise CLIError(
                    f"unknown key(s) in {where} of {ns.config}: {', '.join(sorted(unknown))}; "
                    f"allowed for {table}: {', '.join(sorted(defaults))}"
                )
        both = set(top) & set(section)
        if both:
            raise CLIError(
                f"key(s) {', '.join(sorted(both))} set both at the top level and in [{table}] of {ns.config}; keep one"
            )
        for keys, where in ((top, f"{ns.config}"), (section, f"[{table}] of {ns.config}")):
            for k, v in keys.items():
                opts[k] = _typed(k, v, where)
    for k in defaults:
        v = getattr(ns, k, None)
        if v is not None:
            opts[k] = v
    return opts


# ---------------------------------------------------------------------------------------
# helpers


def _utc(epoch) -> _dt.datetime:
    """The epoch as a naive UTC datetime: ISO 8601 `YYYY-MM-DD[THH:MM[:SS[.ffffff]]]`,
    optionally with `Z` or `±HH:MM` (converted to UTC); without an offset it is UTC."""
    try:
        t = _dt.datetime.fromisoformat(str(epoch).strip())
    except ValueError:
        raise CLIError(f"epoch {epoch!r} is not YYYY-MM-DD[THH:MM[:SS]][Z|±HH:MM]") from None
    if t.tzinfo is not None:
        try:
            t = t.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        except OverflowError:
            raise CLIError(f"epoch {epoch!r} is out of range once converted to UTC") from None
    return t


def _jd(epoch) -> float:
    """Julian date (days) of the epoch in UTC (`_utc`); jaxff's ephemerides read it as TDB
    (TDB − UTC ≈ 69 s in 2018 is not applied: 1e-3 of the Earth's orbital arc per day)."""
    from .ephemeris import julian_date

    t = _utc(epoch)
    seconds = t.second + t.microsecond * 1e-6
    return float(julian_date(t.year, t.month, t.day, t.hour, t.minute, seconds))


def _point(opts):
    p = str(opts["point"]).upper()
    if p not in ("L1", "L2"):
        raise CLIError(f"point must be L1 or L2; got {opts['point']!r}")
    return int(p[1])


def _finite(opts, key):
    v = opts[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CLIError(f"{key.replace('_', '-')} must be a number; got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise CLIError(f"{key.replace('_', '-')} must be finite; got {opts[key]!r}")
    return v


def _positive(opts, key):
    v = _finite(opts, key)
    if not v > 0:
        raise CLIError(f"{key.replace('_', '-')} must be > 0; got {opts[key]!r}")
    return v


def _at_least(opts, key, lo):
    v = opts[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise CLIError(f"{key.replace('_', '-')} must be an integer; got {v!r}")
    if v < lo:
        raise CLIError(f"{key.replace('_', '-')} must be >= {lo}; got {v}")
    return v


def _choice(opts, key, allowed):
    v = opts[key]
    if v not in allowed:
        raise CLIError(f"{key.replace('_', '-')} must be one of {', '.join(allowed)}; got {v!r}")
    return v


def _grid_count(step_deg: float) -> int:
    """Number of grid values in [0°, 180°] at `step_deg` (the scan's `np.arange(0, 180 + 1e-9, step)`),
    counted without building the grid."""
    return int(math.floor((180.0 + 1e-9) / step_deg)) + 1


def _memory_available() -> int:
    """Bytes of memory available to a new computation: Linux's MemAvailable (else the
    physical memory), or less where a cgroup v2 limit (a container's) leaves less."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 62
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            limit = f.read().strip()
        with open("/sys/fs/cgroup/memory.current") as f:
            used = int(f.read().strip())
        if limit != "max":
            avail = min(avail, max(int(limit) - used, 0))
    except (OSError, ValueError):
        pass
    return avail


def _fmt_bytes(b: int | float) -> str:
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 1024:.3g} KiB"


def _fmt_seconds(s: int | float) -> str:
    for unit, size in (("years", 3.156e7), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.2g} s"


#: Memory the process holds before a command's own arrays (JAX, XLA, matplotlib), bytes.
BASE_MEMORY = 1 << 30
#: Rough bytes per sample of a design's ρ(t): chief and each deputy (states, relative
#: positions, the figures' copies; measured 475 B for a 4-deputy ISF at 2e5 samples).
DESIGN_BYTES_PER_SAMPLE = 600
#: Rough bytes per scan point kept to the end (state, statistics, status; measured ~530 B
#: for the 3.2 M-point linear scan at 1.7 GB), and per deputy-sample of a chunk in flight.
SCAN_BYTES_PER_POINT = 600
SCAN_BYTES_PER_CHUNK_SAMPLE = 400
#: Rough scan rates, deputies per second on one CPU core (measured ~100 and ~1.6e5 at 2 000
#: samples): for the time estimate only.
SCAN_RATE = {"newton": 100.0, "linear": 1.6e5}
#: For the estimate of "auto": up to this ρ (km) its points stay linear (the second-order bound
#: is below 1e-4 ρ at L1 up to ~10 km), beyond it they are counted as Newton points.
AUTO_LINEAR_RHO_KM = 10.0
#: Rough bytes per LEO sample (four designs' states and ρ and the figures' copies) and
#: seconds per flown orbit (the four propagations and two formation-keeping runs;
#: measured 34 s for 300 orbits).
LEO_BYTES_PER_SAMPLE = 1500
LEO_SECONDS_PER_ORBIT = 0.05
LEO_SECONDS_PER_SAMPLE = 2e-6


def _check_size(what: str, need_bytes: int | float, seconds: int | float | None, hint: str):
    """Refuse (CLIError) a run whose estimated peak memory exceeds the memory available,
    naming both estimates; else return the estimate's text for the log."""
    avail = _memory_available()
    eta = "" if seconds is None else f", about {_fmt_seconds(seconds)}"
    text = f"estimated peak memory {_fmt_bytes(need_bytes)}{eta}"
    if need_bytes > avail:
        raise CLIError(f"{what} would need an {text}; only {_fmt_bytes(avail)} is available: {hint}")
    return text


#: An independent propagation of the corrected chief must return to its start within this
#: (km) after one period, or the command fails (exit 1). OPTICs' own tolerance is 1e-13
#: (1.5 cm); a second integration differs by its own integration error amplified ~1.5e3-fold
#: per period by the halo's unstable mode (at rtol 1e-13: ~1e-5 km; at 1e-12: up to ~1 m);
#: thesis Table 4.1's check is 0.21 m.
CHIEF_CLOSURE_KM = 1e-2
#: The tolerance of that second integration: 1e-13, the chief's own (at 1e-12 its error over one
#: period, ~3e-11 nondimensional from a 1e-15 solve for the Table 3.3 halo, put the miss anywhere
#: from 0.1 mm to 1 m depending on the step sequence).
CLOSURE_RTOL = 1e-13


#: Radii (km) inside which a chief guess is refused: the Sun's and the Earth's.
SUN_RADIUS_KM, EARTH_RADIUS_KM = 695_700.0, 6_378.137
#: A corrected chief that stays within this distance (km) of its libration point over one
#: period is a zero-amplitude (equilibrium) solution, not a halo: refused.
MIN_CHIEF_AMPLITUDE_KM = 1.0


def _e(v, digits=2) -> str:
    """`v` in e-notation, or "nan" for None (a non-finite value stored as JSON null)."""
    return "nan" if v is None else f"{v:.{digits}e}"


#: `--rho-km` at or above this (km) warns: a halo formation of the thesis is 1–4 km across
#: (LEO: 1 km); 1 000 "km" is more likely metres typed as km.
RHO_KM_PLAUSIBLE_BELOW = 1000.0
#: A design whose deputy strays from ρ_req by more than this multiple of ρ_req over one period
#: (ρ leaves (0, 2 ρ_req)) has an implausible ρ band: warned. Measured: at most 0.99 ρ_req (ρ ≤
#: 1.72 ρ_req) over the whole L1 α×β grid of one deputy at 5° steps (linear scan, ρ = 1 km);
#: 0.46 for the default ISF in the disturbed model; the disturbed chief corrected by symmetry
#: (before issue 16) gave 3 503 (ρ from 1 to 3 504 km).
RHO_BAND_MAX_DEV = 1.0


def _warn(message: str) -> None:
    """A plausibility warning of the command: a `JaxffWarning`, shown by `main` as one
    `jaxff: warning: ...` line on stderr and listed in results.json's `warnings`."""
    from ._errors import JaxffWarning

    warnings.warn(message, JaxffWarning, stacklevel=2)


def _check_rho_km(rho_km: float) -> None:
    if rho_km >= RHO_KM_PLAUSIBLE_BELOW:
        _warn(
            f"rho-km {rho_km:g} is {rho_km:g} km (--rho-km is in kilometres): did you give metres? "
            f"({rho_km:g} m is --rho-km {rho_km / 1e3:g})"
        )


def _check_degrees(opts, *keys) -> None:
    """Warn where an angle option (degrees) looks like radians: 0 < |v| ≤ 2π, not a multiple
    of 0.5, and its value read as radians within 0.05° of a multiple of 0.5° (1.789 is
    102.50° in radians; 0.1745 is 10.00°)."""
    for key in keys:
        v = opts.get(key)
        if v is None or isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            continue
        a, d = abs(float(v)), math.degrees(abs(float(v)))
        if 0 < a <= 2 * math.pi and (2 * a) % 1 != 0 and abs(d - round(2 * d) / 2) <= 0.05:
            _warn(
                f"{key.replace('_', '-')} {v:g} is in degrees ({v:g}°); if you meant {v:g} rad, give "
                f"--{key.replace('_', '-')} {math.copysign(round(2 * d) / 2, float(v)):g}"
            )


def _jd_utc_text(jd_tdb: float) -> str:
    """The UTC date-time (ISO, to the second) of a TDB Julian date (`TDB_MINUS_UTC_S`)."""
    t = _dt.datetime(2000, 1, 1, 12) + _dt.timedelta(days=jd_tdb - 2451545.0, seconds=0.5 - TDB_MINUS_UTC_S)
    return t.replace(microsecond=0).isoformat()  # to the nearest second


def _ephemeris_inputs(opts, epoch, jd_utc: float, half: float) -> dict:
    """Check --revs, --patches-per-rev, --rev and that the epochs stay inside DE421 (from the
    guess's period: before any integration; `to_ephemeris` checks it again with the
    corrected period)."""
    from .ephemeris._de421 import JD_MAX, JD_MIN

    revs = _at_least(opts, "revs", 1)
    ppr = _at_least(opts, "patches_per_rev", 3)
    rev = _at_least(opts, "rev", 0)
    if rev >= revs:
        raise CLIError(f"rev must be < revs ({revs}): the revolutions are numbered 0 to {revs - 1}; got {rev}")
    jd_tdb = jd_utc + TDB_MINUS_UTC_S / 86400.0
    import jaxff

    days = revs * 2.0 * half * jaxff.SUN_EARTH_THESIS.time_s / 86400.0
    if jd_tdb < JD_MIN or jd_tdb + days > JD_MAX:
        raise CLIError(
            f"--epoch {epoch} with {revs} revolution(s) of ~{days / revs:.0f} d spans {_jd_utc_text(jd_tdb)[:10]} to "
            f"{_jd_utc_text(jd_tdb + days)[:10]}, outside DE421's range in jaxff (1900-01-01 to 2050-12-31): "
            "give an earlier --epoch or fewer --revs"
        )
    return dict(revs=revs, patches_per_rev=ppr, rev=rev, jd_tdb=jd_tdb, days=days)


def _check_disturbed_epoch(epoch, jd: float, ephemeris: str):
    """Refuse (CLIError) a disturbed model's epoch outside its planet ephemeris's span, naming
    the date as typed and its UTC reading (not only the Julian date), before any integration."""
    from .ephemeris._de421 import JD_MAX, JD_MIN
    from .perturbations._disturbed import MEAN_ELEMENTS_JD_SPAN

    mean_lo, mean_hi = MEAN_ELEMENTS_JD_SPAN
    if ephemeris == "de421":
        lo, hi, what = JD_MIN, JD_MAX, "DE421's span in jaxff (1900-01-01 to 2050-12-31)"
        hint = "give an --epoch inside it" + (
            ", or --ephemeris mean (the thesis's mean elements, 1900-2100)" if mean_lo <= jd <= mean_hi else ""
        )
    else:
        lo, hi = mean_lo, mean_hi
        what = (
            "the span of the thesis's mean elements (--ephemeris mean, Table A.1: fitted 1950-2050, accepted 1900-2100)"
        )
        hint = "give an --epoch inside it"
    if not lo <= jd <= hi:
        typed = str(epoch).strip()
        utc = _utc(epoch).isoformat(sep=" ")
        shown = typed if utc.startswith(typed.replace("T", " ")) else f"{typed} ({utc} UTC)"
        raise CLIError(f"--epoch {shown} is outside {what}: {hint}")


def _chief_inputs(opts, models=("cr3bp", "disturbed")) -> dict:
    """Check the chief's options (no integration): the libration point, the model, the
    epoch, the guess (--chief, --amplitude-km or the thesis's), the model's planets and
    ephemeris (disturbed) or revolutions and patches (ephemeris, `models` of the design).
    Returns what `_chief` needs."""
    import numpy as np

    import jaxff

    sysm = jaxff.SUN_EARTH_THESIS
    point = _point(opts)
    if opts["model"] == "ephemeris" and "ephemeris" not in models:
        raise CLIError("--model ephemeris is for `jaxff design`; this command has --model cr3bp or disturbed")
    model = _choice(opts, "model", models)
    epoch = opts["epoch"]
    planets = _choice(opts, "planets", ("direct", "complete", "none"))
    ephemeris = _choice(opts, "ephemeris", ("mean", "de421"))
    if epoch is None:
        if model == "ephemeris":
            raise CLIError(
                "--model ephemeris needs --epoch YYYY-MM-DD[THH:MM] (UTC), the date of the chief's first patch "
                "(DE421: 1900-01-01 to 2050-12-31)"
            )
        epoch = None if model == "cr3bp" else DEFAULT_EPOCH
        jd = None if epoch is None else _jd(epoch)
    else:
        jd = _jd(epoch)  # its form is checked first
        if model == "cr3bp" and not opts.get("oem"):
            # Refused, not ignored: the CR3BP is autonomous, so a date typed with it would silently do nothing
            # (a warning would scroll past with the progress lines); the check costs no computation. With --oem
            # the date places the chief's t = 0 in the inertial frame of the exported files.
            raise CLIError(
                f"--epoch {epoch} has no effect with --model cr3bp (autonomous: no date); drop --epoch, or give "
                "--model disturbed (planets and SRP at that date)"
                + (" or --model ephemeris (DE421)" if "ephemeris" in models else "")
                + (", or --oem (the date of t = 0 in the exported OEM files)" if "oem" in opts else "")
            )
    if model == "disturbed":
        assert jd is not None
        _check_disturbed_epoch(epoch, jd, ephemeris)
    if opts["chief"] is not None and opts["amplitude_km"] is not None:
        raise CLIError("give either --chief or --amplitude-km, not both")
    if opts["amplitude_km"] is not None:
        az = _positive(opts, "amplitude_km")
        if az < MIN_CHIEF_AMPLITUDE_KM:
            raise CLIError(
                f"amplitude-km {az:g} is below {MIN_CHIEF_AMPLITUDE_KM:g} km: a zero-amplitude chief (the libration "
                "point itself) is not a halo"
            )
        state, period = jaxff.richardson_halo(sysm.mu, point, az / sysm.length_km)
        guess, half, source = np.asarray(state), float(period) / 2, f"Richardson A_z = {opts['amplitude_km']} km"
    elif opts["chief"] is not None:
        try:
            vals = (
                [float(v) for v in str(opts["chief"]).replace(" ", "").split(",")]
                if isinstance(opts["chief"], str)
                else [float(v) for v in opts["chief"]]
            )
        except (TypeError, ValueError):
            raise CLIError(f"chief must be six numbers 'x,y,z,vx,vy,vz'; got {opts['chief']!r}") from None
        if len(vals) != 6:
            raise CLIError(f"chief must be six numbers 'x,y,z,vx,vy,vz'; got {len(vals)}")
        if not all(math.isfinite(v) for v in vals):
            raise CLIError(f"chief must be six finite numbers; got {opts['chief']!r}")
        guess, half, source = np.asarray(vals), THESIS_CHIEFS[point][1], "user guess"
    else:
        guess, half, source = (
            np.asarray(THESIS_CHIEFS[point][0]),
            THESIS_CHIEFS[point][1],
            f"thesis Table {'4.1' if point == 1 else '4.14'} (same z)",
        )
    # The correction starts on the x–z plane (y = 0): a start inside a primary cannot be corrected.
    km = sysm.length_km
    r = np.array([guess[0], 0.0, guess[2]])
    for name, centre, radius in (
        ("the Sun", [-sysm.mu, 0, 0], SUN_RADIUS_KM),
        ("the Earth", [1 - sysm.mu, 0, 0], EARTH_RADIUS_KM),
    ):
        d = float(np.linalg.norm(r - np.asarray(centre))) * km
        if d < radius:
            raise CLIError(
                f"chief guess (x, z) = ({guess[0]:.6g}, {guess[2]:.6g}) is inside {name} ({d:.6g} km from its "
                f"centre, radius {radius:g} km); give a state near L{point} (x ≈ "
                f"{float(jaxff.libration_points(sysm.mu)[point - 1, 0]):.6f})"
            )
    ephemeris_inputs = None
    if model == "ephemeris":
        assert jd is not None  # --model ephemeris requires --epoch (above)
        ephemeris_inputs = _ephemeris_inputs(opts, epoch, jd, half)
    return dict(
        point=point,
        epoch=epoch,
        jd=jd,
        ephemeris_inputs=ephemeris_inputs,
        model=model,
        planets=planets,
        ephemeris=ephemeris,
        guess=guess,
        half=half,
        source=source,
    )


def _chief(inp, log) -> tuple[Any, dict[str, Any], Any]:
    """Correct the chief halo (CR3BP or disturbed), check it (not degenerate, of nonzero
    amplitude, closing after one period), and return (Chief, metadata, trajectory over one
    period). `inp` is `_chief_inputs`'s."""
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff.perturbations import SRP, DisturbedModel, disturbed_rhs

    sysm = jaxff.SUN_EARTH_THESIS
    km = sysm.length_km
    point, model, source = inp["point"], inp["model"], inp["source"]
    meta: dict[str, Any] = dict(point=f"L{point}", mu=sysm.mu, chief_source=source, model=model)
    # The CR3BP halo through the guess (symmetric half-period correction, thesis 3.2.2).
    orbit = jaxff.correct_halo(sysm.mu, jnp.asarray(inp["guess"]), inp["half"], fix="z", throw=False)
    status = jaxff.Status(int(orbit.status))
    if status == jaxff.Status.DEGENERATE:
        raise CLIError(
            f"the chief guess is degenerate: its correction ends on {status.message} "
            f"(status DEGENERATE after {int(orbit.iterations)} iterations, at state "
            f"{np.array2string(np.asarray(orbit.state0), precision=6, separator=',')}); a libration point is "
            "not a halo: give a guess with z ≠ 0, or --amplitude-km"
        )
    if status != jaxff.Status.CONVERGED:
        raise jaxff.ConvergenceError(
            f"correct_halo did not converge: {status.name}, {status.message}; residual = {float(orbit.residual):.3e} "
            f"after {int(orbit.iterations)} iterations"
        )
    if model == "ephemeris":
        return _ephemeris_chief(orbit, inp, meta, log)
    if model == "cr3bp":
        chief = jaxff.Chief.from_orbit(orbit)
        iterations, residual = int(orbit.iterations), float(orbit.residual)
        correction = "symmetric half-period correction (correct_halo, fix z), thesis 3.2.2"
    else:
        from jaxff.ephemeris import DE421

        eph = None if inp["ephemeris"] == "mean" else DE421()
        dm = DisturbedModel(inp["jd"], srp=SRP(), planet_form=inp["planets"], ephemeris=eph)
        # The disturbed model is not autonomous (the planets move with the date), so the
        # symmetric conditions do not make an orbit periodic there. The chief is corrected,
        # as in thesis Table 4.1, by OPTICs' position return r(t0 + T) = r(t0) from the CR3BP
        # halo (its velocity solved, T the halo's period); its velocity then does not repeat
        # (reported below as the full-state miss).
        first = jaxff.Chief(orbit.state0, orbit.period, args=dm, vector_field=disturbed_rhs)
        fix = jaxff.optics(first, jnp.zeros(3))
        chief = jaxff.Chief(fix.state0, orbit.period, args=dm, vector_field=disturbed_rhs)
        iterations, residual = int(fix.iterations), float(fix.residual)
        correction = (
            "OPTICs position return r(t0 + T) = r(t0) from the CR3BP halo (thesis Table 4.1), T the halo's period"
        )
        meta.update(
            epoch=str(inp["epoch"]),
            epoch_utc=_utc(inp["epoch"]).isoformat(),
            epoch_jd=inp["jd"],
            epoch_time_scale="UTC (read as TDB by the ephemeris; TDB − UTC ≈ 69 s not applied)",
            planets=inp["planets"],
            ephemeris=inp["ephemeris"],
        )
    closure, traj = _closure(chief, sysm)
    log(
        f"chief: L{point} halo ({source}), {model}, period {float(chief.period) * sysm.time_s / 86400:.4f} d, "
        f"{iterations} Newton iterations, residual {residual:.1e}; after one period |r(T) - r(0)| = "
        f"{_e(closure['position_km'])} km, |v(T) - v(0)| = {_e(closure['velocity_m_s'])} m/s"
    )
    lpt = np.asarray(jaxff.libration_points(sysm.mu))[point - 1]
    ys = np.asarray(traj.ys)
    amplitude_km = float(np.max(np.linalg.norm(ys[:, :3] - lpt, axis=1))) * km if np.all(np.isfinite(ys)) else None
    if amplitude_km is not None and amplitude_km < MIN_CHIEF_AMPLITUDE_KM:
        raise CLIError(
            f"the corrected chief is degenerate: it stays within {amplitude_km:.3g} km of L{point} over its period "
            f"(a zero-amplitude solution, not a halo; at least {MIN_CHIEF_AMPLITUDE_KM:g} km is required); give a "
            "guess farther from the point, or --amplitude-km"
        )
    if not closure["closes"]:
        raise jaxff.ConvergenceError(
            f"the corrected chief does not close: an independent propagation misses its start by "
            f"{_e(closure['position_km'], 3)} km after one period (tolerance {CHIEF_CLOSURE_KM:g} km)"
        )
    meta.update(
        chief_state0=[float(v) for v in np.asarray(chief.state0)],
        chief_period=float(chief.period),
        chief_period_days=float(chief.period) * sysm.time_s / 86400,
        chief_iterations=iterations,
        chief_residual=residual,
        chief_correction=correction,
        chief_closure=closure,
        chief_amplitude_km=amplitude_km,
    )
    return chief, meta, traj


def _ephemeris_chief(orbit, inp, meta, log):
    """The chief of `--model ephemeris`: `revs` revolutions of the CR3BP halo `orbit`
    converged in DE421 (Sun, Earth, Moon point masses) by `to_ephemeris` from the epoch
    (TDB), and revolution `rev` of it as a formation `Chief` in the thesis's rotating frame
    (`EphemerisOrbit.chief`, relative return condition, fixed Dopri8 steps). Refused
    (ConvergenceError, exit 1) unless every defect meets `to_ephemeris`'s tolerance and
    the orbit stays clear of the Earth and the Moon. Returns (Chief, metadata, samples):
    `samples.ys` the quasi-halo (20 samples per arc) in the synodic frame (nondimensional,
    barycentric), `samples.orbit` the `EphemerisOrbit`."""
    from types import SimpleNamespace

    import numpy as np

    import jaxff
    from jaxff.ephemeris import DEFAULT_TOL_KM, DEFAULT_TOL_KMS

    sysm = jaxff.SUN_EARTH_THESIS
    km, point = sysm.length_km, inp["point"]
    ei = inp["ephemeris_inputs"]
    revs, ppr, rev = ei["revs"], ei["patches_per_rev"], ei["rev"]
    t_start = time.perf_counter()
    e = jaxff.to_ephemeris(orbit, ei["jd_tdb"], revs, system=sysm, patches_per_rev=ppr, throw=False)
    d = np.asarray(e.defects)
    worst = int(np.argmax(np.maximum(d[:, 0] / DEFAULT_TOL_KM, d[:, 1] / DEFAULT_TOL_KMS)))
    epochs = np.asarray(e.epochs)
    status = jaxff.Status(int(e.status))
    log(
        f"chief: {revs} revolution(s) of the L{point} halo ({inp['source']}) in DE421 from {_jd_utc_text(float(epochs[0]))} "
        f"UTC: {status.name} after {int(e.iterations)} Newton iterations, {len(epochs)} patches, largest defect "
        f"|Δr| = {d[:, 0].max():.2e} km, |Δv| = {d[:, 1].max():.2e} km/s (worst patch {worst + 1})"
    )
    if not bool(e.converged):
        raise jaxff.ConvergenceError(
            f"to_ephemeris did not converge: {status.name}, {status.message}; largest defect at patch {worst + 1} "
            f"({_jd_utc_text(float(epochs[worst + 1]))} UTC): |Δr| = {d[worst, 0]:.3e} km, |Δv| = {d[worst, 1]:.3e} km/s "
            f"(tol {DEFAULT_TOL_KM:g} km, {DEFAULT_TOL_KMS:g} km/s) after {int(e.iterations)} iterations; "
            f"closest approach to the Earth {float(e.perigee_km):.0f} km"
        )
    ep_s, st_s = e.sample(per_arc=20)
    r_earth = np.linalg.norm(np.asarray(st_s)[:, :3], axis=1)  # as EphemerisOrbit.earth_distance, one sampling
    syn = np.asarray(e.to_synodic("thesis", st_s, ep_s))
    # Positions from the instantaneous libration point, km: the pulsating frame's (fixed L
    # point) scaled by the Sun–EMB distance d(t) (thesis = pulsating · d(t)/length_km; in the
    # thesis frame alone the point moves by ±1.7 % of 1 AU over the year, the Earth's eccentricity).
    puls = np.asarray(e.to_synodic("pulsating", st_s, ep_s))
    lpt = np.asarray(jaxff.libration_points(sysm.mu))[point - 1]
    d_au = np.linalg.norm(syn[:, :3], axis=1) / np.linalg.norm(puls[:, :3], axis=1)
    from_l_km = (puls[:, :3] - lpt) * d_au[:, None] * km
    amplitude_km = float(np.max(np.linalg.norm(from_l_km, axis=1)))
    if amplitude_km < MIN_CHIEF_AMPLITUDE_KM:
        raise CLIError(
            f"the corrected chief is degenerate: it stays within {amplitude_km:.3g} km of L{point} (a zero-amplitude "
            "solution, not a halo); give a guess farther from the point, or --amplitude-km"
        )
    integrator = jaxff.Integrator(steps=EPHEMERIS_CHIEF_STEPS)
    chief = e.chief(rev, integrator=integrator)
    k0, k1 = rev * ppr, (rev + 1) * ppr
    rev_days = float(chief.period) * sysm.time_s / 86400
    log(
        f"chief: Earth distance {r_earth.min():.4g} – {r_earth.max():.4g} km; deputies over revolution {rev} "
        f"({_jd_utc_text(float(epochs[k0]))[:10]} to {_jd_utc_text(float(epochs[k1]))[:10]}, {rev_days:.2f} d)"
    )
    meta.update(
        epoch=str(inp["epoch"]),
        epoch_utc=_utc(inp["epoch"]).isoformat(),
        epoch_jd=ei["jd_tdb"],
        epoch_jd_utc=inp["jd"],
        epoch_time_scale=f"TDB = UTC + {TDB_MINUS_UTC_S} s (TAI − UTC = 37 s since 2017-01-01; TDB − TT < 2 ms ignored)",
        ephemeris_chief=dict(
            ephemeris="de421",
            bodies=list(e.bodies),
            center=e.center,
            frame="Earth-centred ICRF (states); thesis rotating frame of the Sun–EMB line (chief, figures)",
            revs=revs,
            patches_per_rev=ppr,
            n_patches=len(epochs),
            converged=bool(e.converged),
            status=status.name,
            iterations=int(e.iterations),
            max_defect_km=float(d[:, 0].max()),
            max_defect_km_s=float(d[:, 1].max()),
            worst_patch=worst + 1,
            worst_patch_epoch_utc=_jd_utc_text(float(epochs[worst + 1])),
            worst_patch_defect=[float(d[worst, 0]), float(d[worst, 1])],
            tolerance_km=DEFAULT_TOL_KM,
            tolerance_km_s=DEFAULT_TOL_KMS,
            earth_distance_km=[float(r_earth.min()), float(r_earth.max())],
            perilune_km=float(e.perilune_km),
            epochs_tdb_jd=[float(epochs[0]), float(epochs[-1])],
            epochs_utc=[_jd_utc_text(float(epochs[0])), _jd_utc_text(float(epochs[-1]))],
            days=float(epochs[-1] - epochs[0]),
            rev=rev,
            rev_epochs_utc=[_jd_utc_text(float(epochs[k0])), _jd_utc_text(float(epochs[k1]))],
            rev_days=rev_days,
            chief_integrator=f"fixed Dopri8, {EPHEMERIS_CHIEF_STEPS} steps per revolution",
            runtime_s=time.perf_counter() - t_start,
            saved="chief_ephemeris.npz (jaxff.load)",
        ),
        chief_state0=[float(v) for v in np.asarray(chief.state0)],
        chief_t0=float(chief.t0),
        chief_period=float(chief.period),
        chief_period_days=rev_days,
        chief_cr3bp_period_days=float(orbit.period) * sysm.time_s / 86400,
        chief_iterations=int(e.iterations),
        chief_residual=float(e.residual),
        chief_correction=(
            "to_ephemeris: CR3BP halo revolutions mapped into DE421 at the epoch and converged by multiple "
            "shooting (free arc durations, first epoch fixed); OPTICs return relative to the chief over one revolution"
        ),
        chief_closure=None,
        chief_amplitude_km=amplitude_km,
    )
    return chief, meta, SimpleNamespace(ys=syn, epochs=np.asarray(ep_s), orbit=e, from_l_km=from_l_km)


def _closure(chief, sysm):
    """The chief over one period by an independent adaptive propagation (rtol = atol =
    `CLOSURE_RTOL`, 600 samples for the figure) and its closure: position miss |r(T) − r(0)| (km)
    and velocity miss |v(T) − v(0)| (m/s)."""
    import jax.numpy as jnp
    import numpy as np

    import jaxff

    traj = jaxff.propagate(
        chief.vector_field,
        chief.state0,
        chief.t0,
        chief.t0 + chief.period,
        chief.args,
        ts=jnp.linspace(chief.t0, chief.t0 + chief.period, 600),
        rtol=CLOSURE_RTOL,
        atol=CLOSURE_RTOL,
        throw=False,
    )
    miss = np.asarray(traj.ys[-1]) - np.asarray(chief.state0)
    pos_km = float(np.linalg.norm(miss[:3])) * sysm.length_km
    vel = float(np.linalg.norm(miss[3:])) * sysm.length_km / sysm.time_s * 1e3
    closes = bool(traj.successful) and pos_km <= CHIEF_CLOSURE_KM
    closure = dict(
        position_km=pos_km if math.isfinite(pos_km) else None,
        velocity_m_s=vel if math.isfinite(vel) else None,
        tolerance_km=CHIEF_CLOSURE_KM,
        closes=closes,
        check=f"independent adaptive Dopri8 propagation over one period, rtol = atol = {CLOSURE_RTOL:g}",
    )
    return closure, traj


#: results.json's floats are display values, rounded to this many significant digits (no
#: `29.999999999999996`), except `JSON_EXACT_KEYS` and Julian dates (keys with "jd"): those
#: load back bit for bit, as every array in arrays.npz does.
JSON_DIGITS = 12
JSON_EXACT_KEYS = ("options", "mu", "chief_state0", "chief_period", "chief_t0")


def _display_floats(v, key: str = ""):
    """`v` (a JSON-ready value) with its floats rounded to `JSON_DIGITS` significant digits,
    except under the keys of `JSON_EXACT_KEYS` and those holding "jd"."""
    if key in JSON_EXACT_KEYS or "jd" in key:
        return v
    if isinstance(v, float):
        return float(f"{v:.{JSON_DIGITS}g}") if math.isfinite(v) else v
    if isinstance(v, dict):
        return {k: _display_floats(x, str(k)) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_display_floats(x) for x in v]
    return v


def _write(output: _Output, results, arrays, report_lines, figures, html_figures=None):
    """Write results.json, arrays.npz, the figures and report.md into the staging folder of
    `output`, then put it in place (`_Output.commit`). `figures`: name → `(figure, caption)`
    (or a bare figure); report.md ends with a "Figures" section that embeds each PNG
    (`![caption](name.png)`). `html_figures` (plotly figures, `design --html`): also write
    the self-contained report.html (report.md's text, these interactive figures, the PNGs)."""
    from . import __version__

    results = _display_floats(
        dict(
            results,
            jaxff_version=__version__,
            created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            json_floats=(
                f"display values rounded to {JSON_DIGITS} significant digits; exact (load back bit for bit): "
                f"{', '.join(JSON_EXACT_KEYS)} and every key with 'jd' in its name; every array in arrays.npz is exact"
            ),
        )
    )
    output.write_text("results.json", json.dumps(results, indent=2))
    output.write_npz("arrays.npz", arrays)
    images, captions = {}, {}
    for name, item in list(figures.items()):
        fig, caption = item if isinstance(item, tuple) else (item, name)
        images[name] = output.write_figure(name, fig)
        captions[name] = caption
    report_lines = list(report_lines)
    if images:
        report_lines += ["", "## Figures", ""]
        for name in images:
            report_lines += [f"![{captions[name]}]({name})", ""]
    output.write_text("report.md", "\n".join(report_lines).rstrip("\n") + "\n")
    if html_figures is not None:
        from ._report import report_html

        title = report_lines[0].lstrip("# ").strip() if report_lines else "jaxff report"
        output.write_text("report.html", report_html(title, report_lines, images, html_figures))
    output.commit()


def _plotly_check():
    """CLIError unless plotly (the `[report]` extra, for report.html) can be imported."""
    try:
        from ._report import plotly

        plotly()
    except ImportError:
        raise CLIError('--html writes report.html with plotly: pip install "jaxff[report]"') from None


def _plt():
    try:
        import matplotlib
    except ImportError:
        raise CLIError('the jaxff command draws figures with matplotlib: pip install "jaxff[plot]"') from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------------------
# the output folder

#: Names a jaxff command writes into its output folder (and a scan's `checkpoint/`): a
#: folder holding anything else is not replaced.
OUTPUT_NAMES = (
    *("results.json", "arrays.npz", "report.md", "report.html", "checkpoint", "chief_ephemeris.npz"),
    "family.csv",
)
_STAGING, _OLD = ".jaxff-staging-", ".jaxff-old-"
_RENAME_EXCHANGE = 2  # linux/fs.h


def _path_limits(folder: str) -> tuple[int, int]:
    """(PATH_MAX, NAME_MAX) in bytes for the file system holding `folder` (4096, 255 if unknown)."""
    try:
        return os.pathconf(folder, "PC_PATH_MAX"), os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 4096, 255


def _exchange(a: str, b: str) -> bool:
    """Atomically swap the paths `a` and `b` (Linux renameat2 RENAME_EXCHANGE). False where
    the system or the file system does not offer it."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), b)


class _Output:
    """A command's output folder, checked before any computation and written at the end
    through a staging folder.

    `__init__` refuses (CLIError) an `--out` that is an existing file, a dangling symlink,
    a non-empty folder that is not a jaxff output of the same command (a readable
    results.json of that command, or for a scan a `checkpoint/` folder; and nothing but
    `OUTPUT_NAMES` and PNGs), a path over the file system's PATH_MAX/NAME_MAX, or one where
    no folder can be created or written (`--out` itself for a scan); it removes the
    staging folders that dead jaxff processes left beside it, and creates this run's
    staging folder (`.jaxff-staging-<pid>-…` beside `--out`). A scan's `--out` is created
    at once (its `checkpoint/` fills during the run).

    `write_*` create files in the staging folder (O_CREAT | O_EXCL: never through a
    symlink) and fsync them. `commit` swaps the staging folder with `--out` by one atomic
    rename (a previous output, with any stale files, goes as a whole; a scan's `checkpoint/`
    is carried over) with SIGINT/SIGTERM held off; `discard` removes the staging folder.
    """

    def __init__(self, out, command: str):
        if not isinstance(out, str) or not out.strip() or "\0" in out:
            raise CLIError(f"out must be a folder path; got {out!r}")
        path = os.path.abspath(out)
        self.command = command
        self.committed = False
        self.staging: str | None = None
        # The limits of the nearest existing ancestor's file system.
        anc = path
        while not os.path.isdir(anc) and os.path.dirname(anc) != anc:
            anc = os.path.dirname(anc)
        path_max, name_max = _path_limits(anc)
        # Room for the longest name written below --out (checkpoint/chunk_NNNNNN.npz and a temp suffix).
        margin = 64
        if len(os.fsencode(path)) + margin >= path_max:
            raise CLIError(
                f"--out path is {len(os.fsencode(path))} bytes long; this file system allows {path_max} "
                f"(less {margin} for the files written inside it)"
            )
        long = [c for c in path.split(os.sep) if len(os.fsencode(c)) > name_max]
        if long:
            raise CLIError(
                f"--out has a name of {len(os.fsencode(long[0]))} bytes ({long[0][:24]}…); this file system allows {name_max}"
            )
        if os.path.islink(path):
            if not os.path.isdir(path):
                raise CLIError(f"--out {out} is a symlink that does not lead to a folder")
            path = os.path.realpath(path)  # a folder the user linked: write there, not over the link
        if os.path.exists(path) and not os.path.isdir(path):
            raise CLIError(f"--out {out} exists and is not a folder")
        cwd = os.path.realpath(os.getcwd())
        if cwd == os.path.realpath(path) or cwd.startswith(os.path.realpath(path) + os.sep):
            # The folder is replaced as a whole: the process (and the shell) would be left in the old one.
            raise CLIError(
                f"--out {out} is the current folder or holds it; name a folder below it, or run from elsewhere"
            )
        if os.path.ismount(path):
            raise CLIError(f"--out {out} is a mount point, which cannot be replaced by a rename; name a folder in it")
        if os.path.isdir(path):
            self._check_previous(out, path)
        self.path = path
        self.parent = os.path.dirname(path)
        try:
            os.makedirs(self.parent, exist_ok=True)
            self._clean_stale()
            self.staging = tempfile.mkdtemp(prefix=f"{_STAGING}{os.getpid()}-", dir=self.parent)
            # mkdtemp's folder is private (0o700); the output gets the previous one's mode, or the umask's.
            if os.path.isdir(path):
                mode = os.stat(path).st_mode & 0o7777
            else:
                mask = os.umask(0o022)
                os.umask(mask)
                mode = 0o777 & ~mask
            os.chmod(self.staging, mode)
            if command == "scan":
                os.makedirs(path, exist_ok=True)
                fd, probe = tempfile.mkstemp(prefix=".jaxff-probe-", dir=path)
                os.close(fd)
                os.remove(probe)
        except OSError as e:
            self.discard()
            raise CLIError(f"--out {out}: cannot write there: {e.strerror or e}") from None
        except BaseException:  # Ctrl-C / SIGTERM before the caller holds this object
            self.discard()
            raise

    def _check_previous(self, out, path):
        try:
            names = sorted(os.listdir(path))
        except OSError as e:
            raise CLIError(f"--out {out}: cannot read the folder: {e.strerror or e}") from None
        if not names:
            return
        foreign = [
            n
            for n in names
            if n not in OUTPUT_NAMES and not n.endswith((".png", ".oem")) and not n.startswith(".jaxff-probe-")
        ]
        if foreign:
            raise CLIError(
                f"--out {out} is a non-empty folder that is not a jaxff output (it holds "
                f"{', '.join(foreign[:3])}{'…' if len(foreign) > 3 else ''}); choose a new or empty folder"
            )
        previous = None
        if "results.json" in names and not os.path.islink(os.path.join(path, "results.json")):
            with contextlib.suppress(OSError, ValueError):
                with open(os.path.join(path, "results.json")) as f:
                    previous = json.load(f)
        if isinstance(previous, dict) and "jaxff_version" in previous:
            if previous.get("command") != self.command:
                raise CLIError(
                    f"--out {out} holds the output of `jaxff {previous.get('command')}`, not of "
                    f"`jaxff {self.command}`; choose another folder"
                )
            return
        if self.command == "scan" and os.path.isdir(os.path.join(path, "checkpoint")):
            return  # an interrupted scan (or one whose results were removed): resumed from its checkpoint
        raise CLIError(
            f"--out {out} is a non-empty folder that is not a jaxff output (no readable results.json); "
            "choose a new or empty folder"
        )

    def _clean_stale(self):
        for name in os.listdir(self.parent):
            if not name.startswith((_STAGING, _OLD)):
                continue
            try:
                pid = int(name.split("-")[2])
            except (IndexError, ValueError):
                continue
            if pid != os.getpid() and not _pid_alive(pid):
                shutil.rmtree(os.path.join(self.parent, name), ignore_errors=True)

    # -- writing into the staging folder
    def _create(self, name: str, mode: str = "wb"):
        assert self.staging is not None
        if os.sep in name or name in ("", ".", ".."):
            raise ValueError(name)
        fd = os.open(
            os.path.join(self.staging, name), os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644
        )
        return os.fdopen(fd, mode)

    def _finish(self, f):
        f.flush()
        os.fsync(f.fileno())
        f.close()

    def write_text(self, name: str, text: str):
        f = self._create(name, "w")
        try:
            f.write(text)
        finally:
            self._finish(f)

    def write_npz(self, name: str, arrays: dict):
        import numpy as np

        f = self._create(name)
        try:
            named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
            np.savez(f, **named)
        finally:
            self._finish(f)

    def write_figure(self, name: str, fig) -> bytes:
        """Save `fig` as the PNG `name` (jaxff's style: `plotting.SAVE`, bbox_inches="tight")
        and close it; returns the PNG's bytes (report.html embeds them)."""
        import io

        import matplotlib.pyplot as plt

        from .plotting import SAVE

        try:
            buf = io.BytesIO()
            fig.savefig(buf, **SAVE)
        finally:
            plt.close(fig)  # a long-lived caller (main() in a notebook or tests) must not pile them up
        png = buf.getvalue()
        f = self._create(name)
        try:
            f.write(png)
        finally:
            self._finish(f)
        return png

    # -- putting it in place
    def commit(self):
        """Put the staging folder in place of `--out` (see the class docstring)."""
        assert self.staging is not None
        _fsync_folder(self.staging)
        held = {signal.SIGINT, signal.SIGTERM}
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            staging = self.staging
            if not os.path.lexists(self.path):
                os.rename(staging, self.path)
                old = None
            elif _exchange(staging, self.path):
                old = staging  # now holds the previous output
            else:
                old = os.path.join(tempfile.mkdtemp(prefix=f"{_OLD}{os.getpid()}-", dir=self.parent), "previous")
                os.rename(self.path, old)
                try:
                    os.rename(staging, self.path)
                except BaseException:
                    os.rename(old, self.path)  # the previous output back in place
                    os.rmdir(os.path.dirname(old))
                    raise
            self.staging = None  # in place: nothing to discard
            if old is not None and self.command == "scan":
                ck = os.path.join(old, "checkpoint")
                if os.path.lexists(ck):
                    os.rename(ck, os.path.join(self.path, "checkpoint"))
            _fsync_folder(self.parent)
            self.committed = True
            if old is not None:
                top = old if os.path.dirname(old) == self.parent else os.path.dirname(old)
                shutil.rmtree(top, ignore_errors=True)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def discard(self):
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None


# ---------------------------------------------------------------------------------------
# commands


def _design(opts, log, ctx):
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff import plotting

    # Every option, the memory estimate and the output folder are checked before any computation.
    rho_km = _positive(opts, "rho_km")
    samples = _at_least(opts, "samples", 10)
    kind = _choice(opts, "formation", ("isf", "sf", "etf", "uaf", "single"))
    for key, lo in (("revs", 1), ("patches_per_rev", 3), ("rev", 0)):  # used by --model ephemeris
        _at_least(opts, key, lo)
    inp = _chief_inputs(opts, models=("cr3bp", "disturbed", "ephemeris"))
    oem_epoch = _oem_epoch(opts, inp)  # --oem checked before any computation
    opts = dict(opts, epoch=inp["epoch"])  # the epoch used (the default one where none was given)
    ephemeris_model = inp["model"] == "ephemeris"
    point = inp["point"]
    alpha_deg = THESIS_OPTIMUM_DEG[point] if opts["alpha_deg"] is None else _finite(opts, "alpha_deg")
    beta_deg = _finite(opts, "beta_deg")
    _check_rho_km(rho_km)
    _check_degrees(opts, "alpha_deg", "beta_deg")
    periods = _at_least(opts, "periods", 1)
    burns_per_period = _at_least(opts, "burns_per_period", 1)
    keeping = _choice(opts, "keeping", tuple(KEEPING_HELP))
    if not isinstance(opts["floquet"], bool):
        raise CLIError(f"floquet must be true or false; got {opts['floquet']!r}")
    horizon = periods > 1 or keeping != "none"
    if horizon and ephemeris_model:
        ei = inp["ephemeris_inputs"]
        if ei["rev"] != 0:
            raise CLIError(f"--periods/--keeping with --model ephemeris fly from revolution 0; got --rev {ei['rev']}")
        if periods > ei["revs"]:
            raise CLIError(f"--periods {periods} needs --revs >= {periods}: the chief has {ei['revs']} revolutions")
    n_dep = {"single": 1, "etf": 3}.get(kind, 4)
    estimate = _check_size(
        f"a design of {_plural(n_dep, 'deputy')} at {samples} samples",
        BASE_MEMORY + (n_dep + 1) * samples * DESIGN_BYTES_PER_SAMPLE,
        None,
        "lower --samples",
    )
    plt = _plt()
    if not isinstance(opts["html"], bool):
        raise CLIError(f"html must be true or false; got {opts['html']!r}")
    if opts["html"]:
        _plotly_check()
    output = ctx["output"] = _Output(opts["out"], "design")
    log(f"design: {_plural(n_dep, 'deputy')}, {samples} samples per period, {estimate}")
    t_start = time.perf_counter()
    chief, meta, traj = _chief(inp, log)
    sysm = jaxff.SUN_EARTH_THESIS
    km = sysm.length_km
    rho = rho_km / km
    alpha, beta = math.radians(alpha_deg), math.radians(beta_deg)
    forms = {
        "isf": lambda: jaxff.inclined_square(rho, alpha),
        "sf": lambda: jaxff.square(rho),
        "etf": lambda: jaxff.equilateral_triangle(rho),
        "uaf": lambda: jaxff.uniform_aligned(np.arange(1, 5) * rho, alpha, beta),
        "single": lambda: jaxff.Formation([rho], [alpha], [beta], name="single"),
    }
    form = forms[kind]()
    if opts["floquet"]:
        design = jaxff.floquet_deputy(chief, form.offsets())
        log(
            f"Floquet: {_plural(len(form), 'deputy')} designed with no unstable component, "
            f"largest residual {float(jnp.max(design.residual)):.2e}"
        )
    else:
        design = jaxff.design_formation(chief, form)
        log(
            f"OPTICs: {_plural(len(form), 'deputy')} designed, iterations {np.asarray(design.iterations).astype(int).tolist()}, "
            f"worst residual {float(jnp.max(design.residual)) * km * 1e3:.2e} m"
        )
    rho_req = np.asarray(form.rho)
    m = jaxff.formation_metrics(chief, design.state0, jnp.asarray(rho_req), n_samples=samples)
    rel = np.asarray(m.relative)
    days = sysm.time_s / 86400
    dist, pairs = _pair_distances(rel)
    plane = len(form) >= 3  # the figure fits the deputies' plane itself (plot_formation_planes)

    figures = {}
    with plotting.style():
        if ephemeris_model:
            # Drawn about the libration point's CR3BP place, its offsets from the instantaneous point
            # (the thesis frame's fixed unit would smear it by the Earth's eccentricity, ±2.5e6 km in x).
            lpt = np.asarray(jaxff.libration_points(sysm.mu))[point - 1]
            chief_ys = lpt + traj.from_l_km / km
            ec = meta["ephemeris_chief"]
            chief_title = (
                f"Chief quasi-halo at {meta['point']} (DE421, {_plural(ec['revs'], 'revolution')} from {ec['epochs_utc'][0][:10]}), "
                f"offsets from the instantaneous {meta['point']}; the Earth and the other point at their CR3BP places"
            )
            figures["quasi_halo.png"] = (
                _quasi_halo_figure(plt, traj, meta),
                f"Quasi-halo in DE421, revolution {ec['rev']} (the deputies' one) drawn thicker",
            )
        else:
            chief_ys = np.asarray(traj.ys)
            chief_title = (
                f"Chief halo orbit at {meta['point']} ({meta['model']} model, period "
                f"{meta['chief_period_days']:.2f} d), synodic frame"
            )
        fig = plotting.plot_chief_orbit(chief_ys, sysm, point, title=chief_title)
        figures["chief_orbit.png"] = (fig, f"Chief orbit about {meta['point']}, 10³ km from the libration point")
        what = f"{len(form)} deputies" if len(form) > 1 else "the deputy"
        ax = plotting.plot_relative_3d(rel, scale=km)
        if len(form) > 1:
            ax.set_title(f"{form.name.upper()}: {what} relative to the chief (synodic axes)")
        else:
            ax.set_title(
                f"One deputy (α = {math.degrees(float(form.alpha[0])):.1f}°, β = {math.degrees(float(form.beta[0])):.1f}°) "
                "relative to the chief (synodic axes)"
            )
        figures["relative_3d.png"] = (ax.figure, f"Relative motion of {what} about the chief over one period [km]")
        rev = f" (revolution {inp['ephemeris_inputs']['rev']})" if ephemeris_model else ""
        ax = plotting.plot_rho(
            np.asarray(m.ts),
            rel,
            rho_req,
            scale=km,
            time_scale=days,
            time_unit="[d]",
            title=f"ρ(t) of {'each deputy' if len(form) > 1 else 'the deputy'} over one chief period{rev}, "
            f"ρ$_{{req}}$ = {_km_text(rho_req * km)}",
        )
        figures["rho.png"] = (ax.figure, "Distance ρ(t) of each deputy from the chief, with the required ρ_req")
        if len(form) >= 2:
            ax = plotting.plot_pair_distances(
                np.asarray(m.ts),
                np.asarray(dist),
                pairs,
                scale=km,
                time_scale=days,
                time_unit="[d]",
                relative=rel,
                title=f"Distances between the deputies over one chief period{rev}",
            )
            figures["pair_distances.png"] = (ax.figure, "Distances between each pair of deputies")
        if plane:
            ax = plotting.plot_formation_planes(
                rel,
                scale=km,
                ts=np.asarray(m.ts),
                time_scale=days,
                time_unit="[d]",
                title=f"{form.name.upper()} formation plane at 12 times over one period{rev}"
                + ("\n(aligned deputies: the polygon is a segment)" if kind == "uaf" else ""),
            )
            figures["formation_planes.png"] = (ax.figure, "The deputies' polygon at 12 times, coloured by time")

    keep = None
    if horizon:
        keep = _keeping(
            traj.orbit if ephemeris_model else chief, design, periods, burns_per_period, keeping, km, days, log
        )
        figures.update(keep[3])
    stats = {k: v.tolist() for k, v in m.statistics(km).items()}
    band = [float(np.nanmin(stats["rho_min"])), float(np.nanmax(stats["rho_max"]))]
    band_check = _band_check(stats, rho_req * km, band)
    log(
        f"ρ(t) band over one period {band[0]:.4f} – {band[1]:.4f} km (ρ_req {', '.join(dict.fromkeys(f'{r:.3g}' for r in rho_req * km))}"
        f" km), largest max|ρ − ρ_req| / ρ_req = {_e(band_check['worst_max_dev_over_rho_req'])}"
    )
    if not band_check["plausible"]:
        _warn(band_check["warning"])
    results: dict[str, Any] = dict(
        command="design",
        warnings=ctx["warnings"],
        options=opts,
        **meta,
        formation=dict(
            kind=form.name,
            n_deputies=len(form),
            rho_km=(rho_req * km).tolist(),
            alpha_deg=np.degrees(np.asarray(form.alpha)).tolist(),
            beta_deg=np.degrees(np.asarray(form.beta)).tolist(),
        ),
        deputies=dict(
            converged=np.asarray(design.converged).tolist(),
            status=[jaxff.Status(int(c)).name for c in np.atleast_1d(np.asarray(design.status))],
            iterations=np.asarray(design.iterations).astype(int).tolist(),
            residual_m=(np.asarray(design.residual) * km * 1e3).tolist(),
        ),
        statistics_km=stats,
        rho_band_km=band,
        rho_band_check=band_check,
        n_samples=samples,
        tolerances=dict(
            optics_tol=1e-13,
            optics_integrator=dict(rtol=chief.integrator.rtol, atol=chief.integrator.atol),
            metrics_integrator=dict(rtol=1e-13, atol=1e-13),
        ),
        runtime_s=time.perf_counter() - t_start,
    )
    if keep is not None:
        results["keeping"] = keep[0]
        results["deputies"]["design"] = "floquet" if opts["floquet"] else "optics"
    arrays = dict(
        chief_state0=np.asarray(chief.state0),
        chief_period=np.asarray(float(chief.period)),
        deputy_state0=np.asarray(design.state0),
        ts=np.asarray(m.ts),
        relative=rel,
        rho=np.linalg.norm(rel, axis=-1),
        pair_distances=np.asarray(dist),
        pairs=np.asarray(pairs),
    )
    if ephemeris_model:
        e = traj.orbit
        arrays.update(
            ephemeris_epochs=np.asarray(e.epochs),
            ephemeris_states=np.asarray(e.states),
            ephemeris_defects=np.asarray(e.defects),
            quasi_halo_epochs=np.asarray(traj.epochs),
            quasi_halo_synodic=np.asarray(traj.ys),
            quasi_halo_km_from_l=traj.from_l_km,
        )
        # Written by jaxff.save (atomic, fsync'd) into the staging folder: it goes in place with the rest.
        assert output.staging is not None
        jaxff.save(e, os.path.join(output.staging, "chief_ephemeris.npz"), epoch_utc=meta["epoch_utc"])
        chief_lines = _ephemeris_report_lines(meta)
    else:
        chief_lines = [
            f"- chief: {meta['chief_source']}, model {meta['model']}, period {meta['chief_period_days']:.4f} d, "
            f"corrected by {meta['chief_correction']}",
            f"- chief closure after one period ({meta['chief_closure']['check']}): |r(T) − r(0)| = "
            f"{meta['chief_closure']['position_km']:.2e} km (tolerance {CHIEF_CLOSURE_KM:g} km), "
            f"|v(T) − v(0)| = {meta['chief_closure']['velocity_m_s']:.2e} m/s",
        ]
    report = [
        f"# jaxff design — {form.name} formation at {meta['point']}",
        "",
        *chief_lines,
        f"- formation: {_plural(len(form), 'deputy')}, ρ = {', '.join(f'{r:.3g}' for r in rho_req * km)} km, α = "
        f"{', '.join(f'{a:.2f}' for a in np.degrees(np.asarray(form.alpha)))}°, β = {', '.join(f'{b:.2f}' for b in np.degrees(np.asarray(form.beta)))}°",
        f"- OPTICs: all converged = {bool(np.all(np.asarray(design.converged)))}, worst return residual "
        f"{float(np.max(np.asarray(design.residual))) * km * 1e3:.2e} m",
        *[f"- **WARNING: {w}**" for w in ctx["warnings"]],  # the band's, and the plausibility checks
        f"- ρ(t) band over one period: {results['rho_band_km'][0]:.4f} – {results['rho_band_km'][1]:.4f} km "
        f"({'plausible' if band_check['plausible'] else 'IMPLAUSIBLE'}: {band_check['rule']})",
        "",
        "| deputy | ρ min [km] | ρ max [km] | σ [km] | σ_req [km] | max dev [km] |",
        "|---|---|---|---|---|---|",
    ]
    for k in range(len(form)):
        report.append(
            f"| {k + 1} | {stats['rho_min'][k]:.4f} | {stats['rho_max'][k]:.4f} | {stats['sigma'][k]:.4f} | "
            f"{stats['sigma_req'][k]:.4f} | {stats['max_dev'][k]:.4f} |"
        )
    if keep is not None:
        arrays.update(keep[1])
        report += ["", *keep[2]]
    report += [
        "",
        f"Arrays: arrays.npz ({', '.join(arrays)})"
        + ("; the chief: chief_ephemeris.npz (jaxff.load)" if ephemeris_model else "")
        + f". Runtime {results['runtime_s']:.1f} s.",
    ]
    if oem_epoch is not None:
        report[-1] += " OEM (CCSDS 502.0-B-3, TDB, ICRF, Earth-centred): " + ", ".join(
            _write_oem(output, chief, design, traj, oem_epoch)
        )
    html_figures = None
    if opts["html"]:
        from ._report import chief_figure, relative_figure

        c = np.asarray(jaxff.libration_points(sysm.mu))[point - 1]
        earth = (1 - sysm.mu - c[0]) * km / 1e3
        html_figures = [
            chief_figure(
                (chief_ys[:, :3] - c) * km / 1e3,
                meta["point"],
                {meta["point"]: np.zeros(3)},
                f"{chief_title}<br>10³ km from {meta['point']}; the Earth at x − x_{meta['point']} = {earth:+.0f}",
            ),
            relative_figure(
                rel * km, f"{_plural(len(form), 'deputy')} relative to the chief over one period{rev} [km]"
            ),
        ]
    _write(output, results, arrays, report, figures, html_figures)
    log(
        f"wrote {opts['out']}/ (results.json, arrays.npz, report.md{', report.html' if opts['html'] else ''}, "
        f"{len(figures)} figures) in {results['runtime_s']:.1f} s"
    )


def _keeping(chief, design, periods, burns_per_period, mode, km, days, log) -> tuple[dict, dict, list, dict]:
    """`jaxff design --periods/--keeping`: fly the designed deputies for `periods` chief periods
    with `jaxff.keep_formation` (`mode` its `method`); with "optimised" the "optics" baseline is
    planned in the same run beside it (the issue's comparison). Returns the results.json part,
    the arrays, the report's lines and the figures (ρ(t) band over the horizon, pair distances,
    burn timeline), in that order."""
    import numpy as np

    import jaxff
    from jaxff import plotting

    vms = km / jaxff.SUN_EARTH_THESIS.time_s * 1e3  # m/s per nondimensional velocity
    modes = [mode] + (["optics"] if mode == "optimised" else [])
    plans = {}
    for name in modes:
        t = time.perf_counter()
        plans[name] = jaxff.keep_formation(
            chief, design, periods, burns_per_period=burns_per_period, method=name, throw=False
        )
        log(
            f"keeping ({name}): {periods} periods, ΔV per deputy "
            f"{', '.join(f'{v:.3e}' for v in np.asarray(plans[name].dv_total) * vms)} m/s, "
            f"{time.perf_counter() - t:.1f} s"
        )
    k = plans[mode]
    ts = np.asarray(k.ts)
    years = (ts[-1] - ts[0]) * days / 365.25
    rho = np.asarray(k.rho)
    band = np.asarray(k.band)
    inside = np.all((rho >= band[:, :1]) & (rho <= band[:, 1:]), axis=1)
    dv = np.asarray(k.dv_total) * vms
    table = {name: np.asarray(p.dv_total) * vms / years for name, p in plans.items()}
    res = dict(
        method=mode,
        periods=periods,
        burns_per_period=burns_per_period,
        horizon_days=float((ts[-1] - ts[0]) * days),
        converged=bool(np.all(np.asarray(k.converged))),
        status=[jaxff.Status(int(c)).name for c in np.atleast_1d(np.asarray(k.status))],
        dv_total_m_s=dv.tolist(),
        dv_per_year_m_s=(dv / years).tolist(),
        band_km=(band * km).tolist(),
        rho_min_km=(rho.min(axis=1) * km).tolist(),
        rho_max_km=(rho.max(axis=1) * km).tolist(),
        within_band=inside.tolist(),
        n_burns=int(np.asarray(k.burn_times).shape[0]),
    )
    if "optics" in plans and mode != "optics":
        base = np.asarray(plans["optics"].dv_total) * vms
        res["baseline_optics_dv_total_m_s"] = base.tolist()
        res["total_over_baseline"] = float(dv.sum() / base.sum()) if base.sum() > 0 else None
    arrays = dict(
        keeping_ts=ts,
        keeping_rho=rho,
        keeping_band=band,
        burn_times=np.asarray(k.burn_times),
        burn_states=np.asarray(k.burn_states),
        burn_dv=np.asarray(k.burn_dv),
    )
    report = [
        f"## Formation keeping over {_plural(periods, 'period')} ({mode}; {res['horizon_days']:.1f} d, "
        f"{_plural(res['n_burns'], 'burn time')})",
        "",
        f"- converged: {res['converged']}; every deputy's ρ(t) in its band at every sample: {bool(np.all(inside))}",
        "",
        "| deputy | ΔV total [m/s] | ΔV per year [m/s] | band [km] | ρ over the horizon [km] | in band |"
        + (" baseline ΔV [m/s] |" if "baseline_optics_dv_total_m_s" in res else ""),
        "|---|---|---|---|---|---|" + ("---|" if "baseline_optics_dv_total_m_s" in res else ""),
    ]
    for i in range(rho.shape[0]):
        row = (
            f"| {i + 1} | {dv[i]:.3e} | {dv[i] / years:.3e} | {band[i, 0] * km:.4f} – {band[i, 1] * km:.4f} | "
            f"{rho[i].min() * km:.4f} – {rho[i].max() * km:.4f} | {'yes' if inside[i] else 'NO'} |"
        )
        if "baseline_optics_dv_total_m_s" in res:
            row += f" {res['baseline_optics_dv_total_m_s'][i]:.3e} |"
        report.append(row)
    if res.get("total_over_baseline") is not None:
        report += ["", f"Formation total over the baseline's (same run): {res['total_over_baseline']:.3g}."]
    figures = {}
    with plotting.style():
        ax = plotting.plot_rho_band(
            ts,
            rho,
            band,
            scale=km,
            time_scale=days,
            time_unit="[d]",
            period=float(np.asarray(k.burn_times)[burns_per_period] - np.asarray(k.burn_times)[0])
            if res["n_burns"] > burns_per_period
            else None,
            title=f"ρ(t) over {_plural(periods, 'chief period')} ({mode} keeping), each deputy's band shaded",
        )
        figures["rho_horizon.png"] = (ax.figure, "ρ(t) of each deputy over the whole horizon with its band")
        if rho.shape[0] >= 2:
            dist, pairs = _pair_distances(np.asarray(k.rel_states)[..., :3])
            ax = plotting.plot_pair_distances(
                ts,
                np.asarray(dist),
                pairs,
                scale=km,
                time_scale=days,
                time_unit="[d]",
                title=f"Distances between the deputies over {_plural(periods, 'chief period')}",
            )
            figures["pair_distances_horizon.png"] = (
                ax.figure,
                "Distances between each pair of deputies, whole horizon",
            )
            arrays["keeping_pair_distances"] = np.asarray(dist)
        if mode != "none":
            ax = plotting.plot_burns(
                np.asarray(k.burn_times),
                np.asarray(k.burn_dv),
                dv_scale=vms,
                time_scale=days,
                time_unit="[d]",
                title=f"Burn timeline ({mode} keeping): |ΔV| of each burn",
            )
            figures["burn_timeline.png"] = (ax.figure, "|ΔV| of every burn of every deputy")
        if len(plans) > 1:
            ax = plotting.plot_keeping_dv(table, title="Keeping ΔV per deputy per year, this run")
            figures["keeping_dv.png"] = (ax.figure, "ΔV per deputy per year of each keeping mode")
    return res, arrays, report, figures


def _pair_distances(rel):
    """`jaxff.pair_distances` as one compiled program (eagerly it is ~6 small ones: each a
    trace, a lowering and a cache read in every fresh process); its pairs, every (i, j)."""
    import itertools

    import jax

    import jaxff

    pairs = list(itertools.combinations(range(rel.shape[0]), 2))
    return jax.jit(lambda r: jaxff.pair_distances(r, pairs)[0])(rel), pairs


def _band_check(stats, rho_req_km, band) -> dict[str, Any]:
    """Is the design's ρ(t) band plausible? Each deputy's max|ρ − ρ_req| over one period is
    compared with its ρ_req: beyond `RHO_BAND_MAX_DEV` × ρ_req (ρ outside (0, 2 ρ_req)) the
    band is implausible — a chief that does not close, a wrong unit — and `warning` says so.
    Deputies whose statistics are NaN (not converged) are not judged here."""
    import numpy as np

    ratio = np.asarray(stats["max_dev"], dtype=float) / np.asarray(rho_req_km, dtype=float)
    finite = np.isfinite(ratio)
    worst = int(np.argmax(np.where(finite, ratio, -np.inf))) if finite.any() else None
    bad = [int(k) for k in np.flatnonzero(finite & (ratio > RHO_BAND_MAX_DEV))]
    rule = f"max|ρ − ρ_req| ≤ {RHO_BAND_MAX_DEV:g} ρ_req for every deputy"
    warning = None
    if bad:
        k = int(bad[int(np.argmax(ratio[bad]))])
        warning = (
            f"implausible ρ band {band[0]:.4g} – {band[1]:.4g} km: deputy {k + 1} strays max|ρ − ρ_req| = "
            f"{stats['max_dev'][k]:.4g} km from ρ_req = {rho_req_km[k]:.4g} km ({ratio[k]:.3g} ρ_req; a sound design "
            f"keeps it within {RHO_BAND_MAX_DEV:g} ρ_req, at most 0.99 over the L1 α×β grid); check the chief's "
            "closure and the units"
        )
    return dict(
        plausible=not bad,
        rule=rule,
        threshold_over_rho_req=RHO_BAND_MAX_DEV,
        max_dev_over_rho_req=[float(r) if math.isfinite(r) else None for r in ratio],
        worst_max_dev_over_rho_req=None if worst is None else float(ratio[worst]),
        implausible_deputies=[k + 1 for k in bad],
        warning=warning,
    )


OEM_HELP = (
    "also write one CCSDS OEM 2.0 file per spacecraft (chief.oem, deputy_1.oem, ...; Earth-centred ICRF, TDB) over "
    "the deputies' period; --model cr3bp needs --epoch (the date of t = 0), ephemeris adds chief_quasi_halo.oem"
)


def _oem_epoch(opts, inp) -> tuple[float, float] | None:
    """The TDB date of t = 0 for --oem (None without --oem), as (Julian date, seconds): the
    --epoch date (UTC) and `TDB_MINUS_UTC_S` (kept apart: a float64 JD resolves only 40 µs). A CR3BP design has no date of its own, so --oem needs --epoch there
    (exit 2 before any computation); the disturbed model uses its own (default) epoch."""
    if not opts.get("oem"):
        return None
    if inp["model"] == "cr3bp" and opts["epoch"] is None:
        raise CLIError(
            "--oem with --model cr3bp needs --epoch YYYY-MM-DD[THH:MM] (UTC): the date the CR3BP chief's t = 0 is "
            "placed at in the inertial frame (DE421: 1900-01-01 to 2050-12-31)"
        )
    return inp["jd"], TDB_MINUS_UTC_S


def _write_oem(output, chief, design, traj, epoch_tdb: tuple[float, float]) -> list[str]:
    """`jaxff.export_formation_oem` into the staging folder: chief.oem and deputy_k.oem over
    the deputies' period (samples every ~4 h), and for --model ephemeris the whole quasi-halo
    (chief_quasi_halo.oem, 20 samples per arc). Returns the file names."""
    import jaxff

    assert output.staging is not None
    orbit = getattr(traj, "orbit", None)
    if orbit is None:  # CR3BP or disturbed: placed at the epoch in DE421's Sun–EMB frame
        paths = jaxff.export_formation_oem(
            output.staging, chief, design, epoch=epoch_tdb, system=jaxff.SUN_EARTH_THESIS
        )
    else:
        paths = jaxff.export_formation_oem(output.staging, chief, design)
        paths.append(
            jaxff.export_oem(
                orbit,
                os.path.join(output.staging, "chief_quasi_halo.oem"),
                object_name="CHIEF",
                object_id="JAXFF-CHIEF",
            )
        )
    return [os.path.basename(p) for p in paths]


def _ephemeris_report_lines(meta) -> list[str]:
    """report.md's lines on the ephemeris chief (`_ephemeris_chief`'s metadata)."""
    ec = meta["ephemeris_chief"]
    return [
        f"- chief: {meta['chief_source']} → {ec['revs']} revolution(s) in the DE421 model "
        f"({', '.join(ec['bodies'])}; centre {ec['center']}), {ec['patches_per_rev']} patches per revolution "
        f"({ec['n_patches']} in all); CR3BP period {meta['chief_cr3bp_period_days']:.4f} d",
        f"- epochs: {ec['epochs_utc'][0]} to {ec['epochs_utc'][1]} UTC ({ec['days']:.1f} d; TDB JD "
        f"{ec['epochs_tdb_jd'][0]:.5f} to {ec['epochs_tdb_jd'][1]:.5f}; {meta['epoch_time_scale']})",
        f"- multiple shooting: converged = {ec['converged']} ({ec['status']}), {ec['iterations']} Newton "
        f"iterations; max |Δr| = {ec['max_defect_km']:.2e} km, max |Δv| = {ec['max_defect_km_s']:.2e} km/s "
        f"(tolerance {ec['tolerance_km']:g} km, {ec['tolerance_km_s']:g} km/s); worst patch {ec['worst_patch']} "
        f"({ec['worst_patch_epoch_utc']} UTC)",
        f"- distance from the Earth: {ec['earth_distance_km'][0]:.4g} – {ec['earth_distance_km'][1]:.4g} km; "
        f"largest distance from the instantaneous {meta['point']} {meta['chief_amplitude_km']:.4g} km",
        f"- deputies over revolution {ec['rev']}: {ec['rev_epochs_utc'][0]} to {ec['rev_epochs_utc'][1]} UTC "
        f"({ec['rev_days']:.3f} d); OPTICs return relative to the chief, {ec['chief_integrator']}",
    ]


def _km_text(values) -> str:
    """Distinct values in km for a title: "1 km", "1, 2, 3, 4 km"."""
    import numpy as np

    v = np.unique(np.round(np.atleast_1d(np.asarray(values, dtype=float)), 9))
    return ", ".join(f"{x:.4g}" for x in v) + " km"


def _quasi_halo_figure(plt, traj, meta):
    """The quasi-halo in the rotating frame, 10³ km from the instantaneous libration point:
    the x–y, x–z and y–z projections on equal axes, the deputies' revolution drawn thicker,
    one legend under the panels."""
    from matplotlib.ticker import MaxNLocator

    ec = meta["ephemeris_chief"]
    rel = traj.from_l_km / 1e3
    per_rev = ec["patches_per_rev"] * 20  # samples per revolution (20 per arc)
    sel = slice(ec["rev"] * per_rev, (ec["rev"] + 1) * per_rev + 1)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.8))
    p = meta["point"]
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2))):
        ax.plot(
            rel[:, i], rel[:, j], lw=0.8, label="the revolution" if ec["revs"] == 1 else f"all {ec['revs']} revolutions"
        )
        ax.plot(rel[sel, i], rel[sel, j], lw=2.0, label=f"revolution {ec['rev']} (the deputies')")
        ax.plot(rel[sel][:1, i], rel[sel][:1, j], "ko", ms=5, label=f"start of revolution {ec['rev']}")
        ax.plot([0], [0], "k+", ms=10, mew=1.6, label=p)
        ax.set_xlabel(f"x − x$_{{{p}}}$ [10³ km]" if i == 0 else f"{'xyz'[i]} [10³ km]")
        ax.set_ylabel(f"{'xyz'[j]} [10³ km]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.yaxis.set_major_locator(MaxNLocator(6))
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=len(h), bbox_to_anchor=(0.5, -0.04), frameon=False)
    fig.suptitle(
        f"Quasi-halo at {p} in DE421, Sun–EMB rotating frame, 10³ km from the instantaneous {p}: "
        f"{ec['epochs_utc'][0][:10]} to {ec['epochs_utc'][1][:10]}"
    )
    fig.tight_layout()
    return fig


def _launch(ns) -> dict | None:
    """The scan's distributed launch (`--coordinator`, `--num-processes`, `--process-id`,
    `--distributed`), checked; None for a one-process run."""
    given = {k: getattr(ns, k, None) for k in ("coordinator", "num_processes", "process_id")}
    if not getattr(ns, "distributed", False) and all(v is None for v in given.values()):
        return None
    c, n, k = given["coordinator"], given["num_processes"], given["process_id"]
    if c is not None and (n is None or k is None):
        raise CLIError("--coordinator needs --num-processes and --process-id (each process its own id)")
    if c is not None and (":" not in c or not c.rsplit(":", 1)[1].isdigit()):
        raise CLIError(f"--coordinator must be HOST:PORT; got {c!r}")
    if n is not None and n < 1:
        raise CLIError(f"--num-processes must be >= 1; got {n}")
    if k is not None and n is not None and not 0 <= k < n:
        raise CLIError(f"--process-id must be in 0 … {n - 1}; got {k}")
    return given


def _join(launch, log) -> tuple[int, int]:
    """Join JAX's distributed runtime (before any JAX computation); (process index, count)."""
    from jaxff.formation._distributed import initialize_distributed

    try:
        k, n = initialize_distributed(launch["coordinator"], launch["num_processes"], launch["process_id"])
    except (RuntimeError, ValueError) as e:
        raise CLIError(f"cannot join the distributed runtime: {str(e).splitlines()[0]}") from None
    log(f"scan: process {k} of {n} (JAX distributed runtime, gloo CPU collectives)")
    return k, n


def _scan(opts, log, ctx, launch=None):
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff import plotting

    # Every option, the size of the grid and the output folder are checked before any computation.
    rho_km = _positive(opts, "rho_km")
    da, db = _positive(opts, "alpha_step_deg"), _positive(opts, "beta_step_deg")
    chunk = _at_least(opts, "chunk", 1)
    samples = _at_least(opts, "samples", 10)
    method = _choice(opts, "method", ("auto", "newton", "linear"))
    inp = _chief_inputs(opts)
    na, nb = _grid_count(da), _grid_count(db)
    n = na * nb
    chunk = min(chunk, n)  # a batch larger than the grid would only be padded
    need = (
        BASE_MEMORY
        + n * SCAN_BYTES_PER_POINT
        + chunk * samples * SCAN_BYTES_PER_CHUNK_SAMPLE
        + (samples * 36 * 8 * 3 if method != "newton" else 0)  # the chief's sampled STM
    )
    if method == "auto":
        rate = SCAN_RATE["linear" if rho_km <= AUTO_LINEAR_RHO_KM else "newton"]
    else:
        rate = SCAN_RATE[method]
    estimate = _check_size(
        f"a scan of {nb}×{na} = {n} deputies (chunks of {chunk}, {samples} samples)",
        need,
        n / rate * max(1.0, samples / 2000),
        "use larger --alpha-step-deg/--beta-step-deg, a smaller --chunk or fewer --samples",
    )
    if not isinstance(opts["fresh"], bool):
        raise CLIError(f"fresh must be true or false; got {opts['fresh']!r}")
    _check_rho_km(rho_km)
    _check_degrees(opts, "alpha_step_deg", "beta_step_deg")
    proc, n_proc = (0, 1) if launch is None else _join(launch, log)
    plt = _plt()
    if proc == 0:
        try:
            output = ctx["output"] = _Output(opts["out"], "scan")
        except BaseException:
            _agree(n_proc, False)
            raise
    sysm = jaxff.SUN_EARTH_THESIS
    km = sysm.length_km
    alphas = np.arange(0.0, 180.0 + 1e-9, da)
    betas = np.arange(0.0, 180.0 + 1e-9, db)
    alphas_rad, betas_rad = np.asarray(jnp.radians(alphas)), np.asarray(jnp.radians(betas))
    # The checkpoint of a previous scan in --out is checked before the chief is computed (seconds),
    # by process 0 alone (--fresh discards it); the others wait for its answer.
    cli_key = _scan_cli_key(inp, opts, chunk)
    if proc == 0:
        ckpt = os.path.join(output.path, "checkpoint")
        try:
            grid_key = _scan_grid_key(inp, rho_km / km, alphas_rad, betas_rad, samples, chunk, method)
            _check_checkpoint(opts["out"], ckpt, cli_key, grid_key, opts["fresh"], log)
        except BaseException:
            _agree(n_proc, False)
            raise
        _agree(n_proc, True)
    else:
        _agree(n_proc, True)
        out_path = os.path.abspath(opts["out"])
        ckpt = os.path.join(os.path.realpath(out_path) if os.path.islink(out_path) else out_path, "checkpoint")
    t_start = time.perf_counter()
    chief, meta, _ = _chief(inp, log)
    log(f"scan: {len(betas)}×{len(alphas)} = {n} deputies, chunks of {chunk}, checkpoint {ckpt}/, {estimate}")
    from ._io import atomic_write_bytes

    os.makedirs(ckpt, exist_ok=True)
    if proc == 0:
        atomic_write_bytes(os.path.join(ckpt, CLI_CHECKPOINT_KEY), (json.dumps(cli_key, indent=1) + "\n").encode())
    try:
        scan = jaxff.formation_scan(
            chief,
            rho_km / km,
            alphas_rad,
            betas_rad,
            chunk=chunk,
            n_samples=samples,
            checkpoint=ckpt,
            progress=True,
            method=method,
        )
    except jaxff.JaxffInputError as e:
        if "holds a different scan" not in str(e):
            raise
        raise CLIError(f"{e}; --out {opts['out']}: give another --out, or --fresh to discard its checkpoint") from None
    if proc != 0:  # every process holds the whole scan; process 0 writes it
        log(f"scan: process {proc} of {n_proc} done in {time.perf_counter() - t_start:.1f} s; process 0 writes --out")
        del plt
        return
    figures = {}
    with plotting.style():
        for stat in ("sigma", "sigma_req", "max_dev"):
            name = plotting.STATISTIC_NAMES[stat]
            ax = plotting.plot_scan_heatmap(
                scan,
                stat,
                scale=km,
                title=f"{name}: one deputy at {meta['point']}, ρ = {rho_km:g} km, method {method}\n"
                f"{meta['model']} chief, {len(betas)}×{len(alphas)} grid, {int(opts['samples'])} samples per period",
            )
            figures[f"heatmap_{stat}.png"] = (
                ax.figure,
                f"{name} over the α×β grid; open circles: the best α for each β",
            )
    best = {stat: np.degrees(np.asarray(scan.best_alpha(stat))).tolist() for stat in ("sigma", "sigma_req", "max_dev")}
    arrays = dict(alphas=np.asarray(scan.alphas), betas=np.asarray(scan.betas), **scan.statistics())
    arrays["converged"] = np.asarray(scan.converged)
    arrays["status"] = np.asarray(scan.status)
    arrays["refined"] = np.asarray(scan.refined)
    if scan.error_bound is not None:
        arrays["error_bound_km"] = np.asarray(scan.error_bound) * km
    n_refined = int(arrays["refined"].sum())
    results = dict(
        command="scan",
        warnings=ctx["warnings"],
        options=opts,
        **meta,
        rho_km=rho_km,
        n_points=int(arrays["sigma"].size),
        n_failed=int(scan.n_failed),
        n_refined=n_refined,
        best_alpha_deg_per_beta=best,
        n_samples=int(opts["samples"]),
        runtime_s=time.perf_counter() - t_start,
    )
    i, j = np.unravel_index(np.nanargmin(arrays["sigma_req"]), arrays["sigma_req"].shape)
    report = [
        f"# jaxff scan — one deputy at {meta['point']}, ρ = {rho_km} km",
        "",
        f"- chief: {meta['chief_source']}, model {meta['model']}, corrected by {meta['chief_correction']}; "
        f"after one period |r(T) − r(0)| = {meta['chief_closure']['position_km']:.2e} km, "
        f"|v(T) − v(0)| = {meta['chief_closure']['velocity_m_s']:.2e} m/s",
        *[f"- **WARNING: {w}**" for w in ctx["warnings"]],
        f"- grid: α 0–180° step {da}°, β 0–180° step {db}° ({arrays['sigma'].size} points, {results['n_failed']} failed), method {method}"
        + (
            f" ({n_refined} of {arrays['sigma'].size} points refined by Newton: second-order error bound > 1e-4 ρ)"
            if method == "auto"
            else ""
        ),
        f"- minimum σ_req = {arrays['sigma_req'][i, j] * km:.4f} km at α = {alphas[j]:.1f}°, β = {betas[i]:.1f}°",
        "",
        "| β [deg] | best α for σ | best α for σ_req | best α for max dev |",
        "|---|---|---|---|",
    ] + [
        f"| {b:.1f} | {s:.1f} | {r:.1f} | {m:.1f} |"
        for b, s, r, m in zip(betas, best["sigma"], best["sigma_req"], best["max_dev"])
    ]
    report += ["", f"Runtime {results['runtime_s']:.1f} s (figures below)."]
    _write(output, results, arrays, report, figures)
    log(f"wrote {opts['out']}/ in {results['runtime_s']:.1f} s")
    del plt


def _agree(n_proc: int, ok: bool) -> None:
    """A distributed scan's start: process 0 says whether its checks of --out passed (the
    others wait here for it); a process other than 0 raises CLIError where they failed."""
    if n_proc == 1:
        return
    import numpy as np

    from jaxff.formation._distributed import _from_process_0

    if not bool(_from_process_0(np.array(ok))) and ok:
        raise CLIError("process 0 refused the scan (its message says why)")


#: The command's own key of a scan's checkpoint (in OUT/checkpoint/ beside the library's
#: key.json): the options that make the scan, compared before the chief is computed.
CLI_CHECKPOINT_KEY = "cli.json"
#: The fields of `formation_scan`'s checkpoint key that do not depend on the chief: compared
#: before it is computed where a checkpoint has no cli.json (one written by a library call).
_GRID_KEY_FIELDS = (
    "checkpoint_version",
    "jaxff_version",
    "method",
    "rho",
    "tol",
    "max_iter",
    "n_samples",
    "chunk",
    "grid",
    "alphas",
    "betas",
    "integrator",
)


def _scan_cli_key(inp, opts, chunk: int) -> dict:
    """The options that determine a `jaxff scan`'s chunks, as they read back from JSON."""
    from . import __version__

    disturbed = inp["model"] == "disturbed"
    key = {
        "jaxff_version": __version__,
        "point": f"L{inp['point']}",
        "chief guess": [float(v) for v in inp["guess"]],
        "model": inp["model"],
        "epoch": _utc(inp["epoch"]).isoformat() if disturbed else None,
        "planets": inp["planets"] if disturbed else None,
        "ephemeris": inp["ephemeris"] if disturbed else None,
        "rho-km": float(opts["rho_km"]),
        "alpha-step-deg": float(opts["alpha_step_deg"]),
        "beta-step-deg": float(opts["beta_step_deg"]),
        "samples": int(opts["samples"]),
        "chunk": int(chunk),
        "method": opts["method"],
    }
    return json.loads(json.dumps(key))


def _scan_grid_key(inp, rho, alphas, betas, samples, chunk, method) -> dict:
    """`formation_scan`'s checkpoint key, but for `_GRID_KEY_FIELDS` only (a placeholder
    chief: those fields do not depend on it)."""
    import jax
    import jax.numpy as jnp

    import jaxff
    from jaxff.formation._scan import checkpoint_key

    n_dev = max(1, len(jax.local_devices()))
    placeholder = jaxff.Chief(jnp.asarray(inp["guess"]), 2.0 * inp["half"])
    key = checkpoint_key(
        placeholder, rho, alphas, betas, samples, -(-chunk // n_dev) * n_dev, 1e-13, 30, jaxff.Integrator(), method
    )
    return json.loads(json.dumps({k: key[k] for k in _GRID_KEY_FIELDS}))


_PROCESS_FOLDER = re.compile(r"p\d+")


def _chunk_names(ckpt: str, sub: str) -> list[str]:
    try:
        return [c for c in os.listdir(os.path.join(ckpt, sub)) if c.startswith("chunk_") and c.endswith(".npz")]
    except OSError:
        return []


def _check_checkpoint(out, ckpt: str, cli_key: dict, grid_key: dict, fresh: bool, log) -> None:
    """A previous scan's checkpoint in `ckpt` (OUT/checkpoint/), before any computation:
    with `fresh`, discarded (under the folder's lock: not while another scan uses it);
    without finished chunks, its key files are removed (nothing to resume); else it must be
    this scan's (its cli.json, or where there is none the chief-independent fields of its
    key.json), or CLIError names what differs, `--out` and `--fresh`."""
    from ._io import folder_lock

    if not os.path.isdir(ckpt):
        return
    names = [n for n in os.listdir(ckpt) if n != "jaxff.lock"]
    chunks = [n for n in names if n.startswith("chunk_") and n.endswith(".npz")]
    # A distributed scan's chunks are in one folder per process (checkpoint/p<k>/).
    chunks += [os.path.join(n, c) for n in names if _PROCESS_FOLDER.fullmatch(n) for c in _chunk_names(ckpt, n)]
    if not names:
        return
    if fresh or not chunks:
        with folder_lock(ckpt, "checkpoint folder"):
            for n in names:
                p = os.path.join(ckpt, n)
                if os.path.isdir(p) and not os.path.islink(p):
                    shutil.rmtree(p)
                else:
                    os.remove(p)
        if fresh:
            log(f"--fresh: discarded the previous checkpoint in {ckpt}/ ({_plural(len(chunks), 'finished chunk')})")
        return
    diffs = None
    for name, ours in (
        (CLI_CHECKPOINT_KEY, cli_key),
        ("key.json", grid_key),
        (os.path.join("p0", "key.json"), grid_key),
    ):
        try:
            with open(os.path.join(ckpt, name)) as f:
                theirs = json.load(f)
        except (OSError, ValueError):
            continue
        if not isinstance(theirs, dict):
            continue
        diffs = [
            f"{k} {theirs.get(k)!r} there, {ours[k]!r} here" if k not in ("alphas", "betas") else k
            for k in ours
            if theirs.get(k) != ours[k]
        ]
        break
    if diffs:
        raise CLIError(
            f"--out {out} holds the checkpoint of a different scan ({'; '.join(diffs)}; "
            f"{_plural(len(chunks), 'finished chunk')} in {ckpt}/): give another --out, or add --fresh to discard it"
        )


def _leo(opts, log, ctx):
    import jax.numpy as jnp
    import numpy as np

    from jaxff import leo, plotting

    # Every option, the memory estimate and the output folder are checked before any computation.
    elements = [_finite(opts, k) for k in ("a_km", "e", "i_deg", "raan_deg", "argp_deg", "m_deg")]
    phase_deg = _finite(opts, "phase_deg")
    rho = _positive(opts, "rho_km")
    orbits = _at_least(opts, "orbits", 1)
    spo = _at_least(opts, "samples_per_orbit", 2)
    if not isinstance(opts["j2"], bool):
        raise CLIError(f"j2 must be true or false; got {opts['j2']!r}")
    j2 = opts["j2"]
    chief = leo.ChiefOrbit.from_degrees(*elements)
    _check_rho_km(rho)
    _check_degrees(opts, "phase_deg")
    n_samples = orbits * spo + 1
    estimate = _check_size(
        f"{_plural(orbits, 'orbit')} at {spo} samples per orbit",
        BASE_MEMORY + n_samples * LEO_BYTES_PER_SAMPLE,
        orbits * LEO_SECONDS_PER_ORBIT + n_samples * LEO_SECONDS_PER_SAMPLE,
        "fly fewer --orbits or lower --samples-per-orbit",
    )
    plt = _plt()
    output = ctx["output"] = _Output(opts["out"], "leo")
    log(f"leo: {_plural(orbits, 'orbit')}, {n_samples} samples, {estimate}")
    t_start = time.perf_counter()
    phase = math.radians(phase_deg)
    T = float(chief.period)
    pco = leo.pco_initial_conditions(chief, rho, phase, j2=j2)
    grom = leo.grom_initial_conditions(chief, rho * math.cos(phase), rho, -phase, j2=j2)  # y0, z0 of the PCO
    pure = leo.optics(chief, pco[:3], j2=j2, velocity_guess=jnp.zeros(3))
    # OPTICs XZ: x0 = 0 and y0 = 2 z0 centre the CW along-track oscillation (the thesis's 30° and
    # 0° positions, Tables 8.4/8.5, follow this rule); |ρ0| = ρ.
    xz_pos = jnp.array([0.0, 2 * rho / math.sqrt(5), rho / math.sqrt(5)])
    xz = leo.optics(chief, xz_pos, j2=j2, velocity_guess=leo.cw_velocity_guess(chief, xz_pos, "xz"))
    designs = {"PCO": pco, "GROM": grom, "OPTICs pure": pure.state0, "OPTICs XZ": xz.state0}
    log(
        f"designs: PCO, GROM, OPTICs pure ({int(pure.iterations)} iterations), OPTICs XZ "
        f"({int(xz.iterations)} iterations), T = {T / 60:.2f} min, in {time.perf_counter() - t_start:.1f} s"
    )
    ts = jnp.linspace(0.0, orbits * T, orbits * spo + 1)
    runs = {}
    for k, s0 in designs.items():
        runs[k] = leo.propagate_relative(chief, s0, orbits, j2=j2, ts=ts)
        r = np.asarray(runs[k].rho)
        log(f"{k}: flown {_plural(orbits, 'orbit')}, ρ {r.min():.3f} – {r.max():.3f} km")
    keep = {}
    for k in ("PCO", "OPTICs XZ"):
        keep[k] = leo.formation_keeping(chief, designs[k], orbits, j2=j2, samples_per_orbit=spo)
        log(
            f"{k}: formation keeping, {_plural(orbits, 'firing')}, total ΔV {float(keep[k].total_dv) * 1e3:.3e} m/s "
            f"over {_plural(orbits, 'orbit')}"
        )
    summary = {}
    for k, tr in runs.items():
        r = np.asarray(tr.rho)
        summary[k] = dict(
            state0_m=(np.asarray(designs[k]) * 1e3).tolist(),
            rho_min_km=float(r.min()),
            rho_max_km=float(r.max()),
            drift_km=float(r[-spo - 1 :].max() - r[: spo + 1].max()),
        )
    for k, kr in keep.items():
        summary[k]["keeping_total_dv_m_s"] = float(kr.total_dv) * 1e3
        summary[k]["keeping_max_dv_m_s"] = float(kr.dv_norm.max()) * 1e3
        summary[k]["keeping_orbits"] = orbits  # the total is over this many orbits (one firing at the end of each)
    figures = {}
    with plotting.style():
        fig, ax = plt.subplots(figsize=(9, 4))
        plotting.plot_leo_rho(
            list(runs.items()),
            ax=ax,
            period=T,
            rho_req=rho,
            legend_outside=True,
            title=f"ρ(t) of the four designs, phase {opts['phase_deg']:g}°, ρ = {rho:g} km, J2 {'on' if j2 else 'off'}",
        )
        figures["rho.png"] = (fig, "Distance ρ(t) from the chief of the four designs, no control")
        shown = ("PCO", "OPTICs XZ")
        figures["projections.png"] = (
            plotting.plot_leo_projections(
                [(k, runs[k]) for k in shown],
                title=f"LVLH relative orbits of {shown[0]} and {shown[1]} over {_plural(orbits, 'orbit')}, no control\n"
                "(the two designs that are flown with formation keeping in dv.png; all four designs in rho.png)",
            ),
            f"LVLH projections of {shown[0]} and {shown[1]} (the designs with formation keeping)",
        )
        ax = plotting.plot_leo_keeping_dv(
            list(keep.items()),
            title=f"Energy-matching ΔV of each firing, one at the end of {'the orbit' if orbits == 1 else f'each of the {orbits} orbits'} (App F)",
        )
        figures["dv.png"] = (
            ax.figure,
            f"ΔV of each formation-keeping firing; totals over the {_plural(orbits, 'orbit')} in the legend",
        )
    results = dict(
        command="leo",
        warnings=ctx["warnings"],
        options=opts,
        chief_elements_deg=dict(
            a_km=opts["a_km"],
            e=opts["e"],
            i=opts["i_deg"],
            raan=opts["raan_deg"],
            argp=opts["argp_deg"],
            m=opts["m_deg"],
        ),
        period_s=T,
        j2=j2,
        designs=summary,
        optics_singular_values_s=np.asarray(xz.singular_values).tolist(),
        runtime_s=time.perf_counter() - t_start,
    )
    arrays = dict(
        ts=np.asarray(ts),
        **{f"states_{k.replace(' ', '_')}": np.asarray(tr.states) for k, tr in runs.items()},
        **{f"dv_{k.replace(' ', '_')}": np.asarray(kr.dv) for k, kr in keep.items()},
    )
    report = [
        f"# jaxff leo — phase {opts['phase_deg']}°, ρ = {rho} km, {_plural(orbits, 'orbit')}, J2 = {j2}",
        "",
        f"Chief: a = {opts['a_km']} km, e = {opts['e']}, i = {opts['i_deg']}°, Ω = {opts['raan_deg']}°, T = {T / 60:.2f} min.",
        "",
        *[f"**WARNING: {w}**\n" for w in ctx["warnings"]],
        f"| design | x0, y0, z0 [m] | ẋ0, ẏ0, ż0 [m/s] | ρ range [km] | drift [km] | keeping ΔV, total over "
        f"{_plural(orbits, 'orbit')} [m/s] |",
        "|---|---|---|---|---|---|",
    ]
    for k, s in summary.items():
        p, v = s["state0_m"][:3], s["state0_m"][3:]
        dv = f"{s['keeping_total_dv_m_s']:.2e}" if "keeping_total_dv_m_s" in s else "—"
        report.append(
            f"| {k} | {p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f} | {v[0]:.5f}, {v[1]:.5f}, {v[2]:.5f} | "
            f"{s['rho_min_km']:.3f}–{s['rho_max_km']:.3f} | {s['drift_km']:+.3f} | {dv} |"
        )
    report += [
        "",
        f"Drift = max ρ in the last orbit − in the first. Keeping ΔV = the total over the {_plural(orbits, 'orbit')} "
        "flown: the sum of the energy-matching firings' |ΔV|, one at the end of each orbit (App. F); — : not flown "
        "with formation keeping. Dynamics: two-body + J2 in ECI, differenced in the chief's LVLH frame.",
        f"Runtime {results['runtime_s']:.1f} s (figures below).",
    ]
    _write(output, results, arrays, report, figures)
    log(f"wrote {opts['out']}/ in {results['runtime_s']:.1f} s")


def _family(opts, log, ctx):
    """`jaxff family`: `jaxff.catalogue_family` of the preset (or `--mu`), written as
    family.csv (the catalogue's columns, nondimensional, one member a row in continuation
    order; then the period in days and the closest approach to each primary in km),
    arrays.npz, results.json (`stop_reason`), report.md and three figures."""
    import numpy as np

    from jaxff import cr3bp_rhs, plotting, propagate
    from jaxff._systems import CR3BP, system_preset
    from jaxff.periodic import catalogue_family

    system = system_preset(str(opts["system"]))
    if opts["mu"] is not None:
        mu = _finite(opts, "mu")
        if not 0.0 < mu <= 0.5:
            raise CLIError(f"mu must be in (0, 0.5]; got {mu!r}")
        system = CR3BP(mu=mu, length_km=1.0, time_s=1.0, name=f"mu = {mu:g}")
    family = str(opts["family"])
    point = int(opts["point"])
    branch = opts["branch"]
    if branch is not None and family not in ("halo", "butterfly"):
        raise CLIError(f"--branch applies to the halo and butterfly families, not {family}")
    if family in ("halo", "butterfly") and branch is None:
        branch = "north"
    n = _at_least(opts, "max_members", 2)
    plotted = _at_least(opts, "plotted", 1)
    _plt()  # matplotlib present (jaxff[plot]) before any computation
    output = ctx["output"] = _Output(opts["out"], "family")
    where = "the smaller primary" if family in ("dro", "dpo") else f"L{point}"
    log(f"family: {family}{f' ({branch})' if branch else ''} at {where} of {system.name or 'mu'}, up to {n} members")
    t_start = time.perf_counter()
    fam = catalogue_family(system, family, point=point, branch=branch, max_members=n, progress=log)
    m = len(fam)
    states = np.asarray(fam.state0)
    period = np.asarray(fam.period)
    jacobi = np.asarray(fam.jacobi)
    nu = np.asarray(fam.stability_index)
    closest_km = np.asarray(fam.closest_approach_km)
    days = period * float(system.time_s) / 86400.0
    if opts["mu"] is not None:  # a user's μ has no units: no days, no km (NaN in the CSV, null in results.json)
        days = np.full_like(period, np.nan)
        closest_km = np.full_like(np.asarray(fam.closest_approach), np.nan)
    header = "x0,y0,z0,vx0,vy0,vz0,period,jacobi,stability_index,period_days,closest_primary1_km,closest_primary2_km"
    rows = [header]
    for k in range(m):
        vals = [*states[k], period[k], jacobi[k], nu[k], days[k], *closest_km[k]]
        rows.append(",".join(repr(float(v)) for v in vals))
    output.write_text("family.csv", "\n".join(rows) + "\n")
    pick = np.unique(np.linspace(0, m - 1, min(plotted, m)).round().astype(int))
    trajs = []
    for k in pick:
        ts = np.linspace(0.0, period[k], 400)
        trajs.append(np.asarray(propagate(cr3bp_rhs, states[k], 0.0, float(ts[-1]), float(system.mu), ts=ts).ys))
    figures = {}
    with plotting.style():
        figures["period_jacobi.png"] = (
            plotting.plot_family_curves(fam, system=system, which="period").figure,
            "Period against the Jacobi constant, one point a member",
        )
        figures["stability_jacobi.png"] = (
            plotting.plot_family_curves(fam, system=system, which="stability").figure,
            "Stability index ½(|λ_max| + 1/|λ_max|) against the Jacobi constant (1: linearly stable)",
        )
        ax = plotting.plot_family_3d(np.stack(trajs), system=system if opts["mu"] is None else None)
        ax.set_title(f"{family} family at {where}: {len(pick)} of {m} members")
        figures["family_3d.png"] = (ax.figure, f"{len(pick)} of the {m} members over one period")
    crossings = [(int(i), int(j)) for i, j in np.asarray(fam.stability_changes)]
    changes = [dict(member=i, pair=j, jacobi=[float(jacobi[i]), float(jacobi[i + 1])]) for i, j in crossings]
    results = dict(
        command="family",
        warnings=ctx["warnings"],
        options=opts,
        system=system.name,
        mu=float(system.mu),
        length_km=float(system.length_km),
        time_s=float(system.time_s),
        family=family,
        point=None if family in ("dro", "dpo") else point,
        branch=branch,
        members=m,
        stop_reason=fam.stop_reason,
        rejected_trials=int(np.asarray(fam.rejected)),
        period_range=[float(period.min()), float(period.max())],
        period_days_range=None if opts["mu"] is not None else [float(days.min()), float(days.max())],
        jacobi_range=[float(jacobi.min()), float(jacobi.max())],
        closest_primary2_km_min=None if opts["mu"] is not None else float(np.nanmin(closest_km[:, 1])),
        max_closure=float(np.nanmax(np.asarray(fam.closure))),
        # ν of a non-trivial pair crossing +1 (tangent) or −1 (period doubling) between members i, i + 1.
        stability_changes=changes,
        runtime_s=time.perf_counter() - t_start,
    )
    arrays = dict(
        state0=states,
        period=period,
        jacobi=jacobi,
        stability=np.asarray(fam.stability),
        closest_approach=np.asarray(fam.closest_approach),
        closure=np.asarray(fam.closure),
        steps=np.asarray(fam.steps),
    )
    report = [
        f"# jaxff family — {family}{f' ({branch})' if branch else ''} at {where}, {system.name or 'user μ'}",
        "",
        f"μ = {float(system.mu)!r}. {m} members, ended by **{fam.stop_reason}** "
        f"({int(np.asarray(fam.rejected))} rejected trial steps on the way).",
        "",
        *[f"**WARNING: {w}**\n" for w in ctx["warnings"]],
        "| | first member | last member |",
        "|---|---|---|",
        f"| period [-] | {period[0]:.6f} | {period[-1]:.6f} |",
        *([] if opts["mu"] is not None else [f"| period [d] | {days[0]:.4f} | {days[-1]:.4f} |"]),
        f"| Jacobi constant | {jacobi[0]:.6f} | {jacobi[-1]:.6f} |",
        f"| stability index | {nu[0]:.4g} | {nu[-1]:.4g} |",
        f"| closest approach to primary 2 [-] | {float(fam.closest_approach[0, 1]):.6g} | "
        f"{float(fam.closest_approach[-1, 1]):.6g} |",
        *(
            []
            if opts["mu"] is not None
            else [f"| closest approach to primary 2 [km] | {closest_km[0, 1]:.1f} | {closest_km[-1, 1]:.1f} |"]
        ),
        "",
        "Stability changes (a non-trivial ν crossing ±1 between members i and i + 1): "
        + (", ".join(f"members {i}–{i + 1} (C ≈ {float(jacobi[i]):.5f})" for i, _ in crossings) or "none")
        + ".",
        "",
        "family.csv: one member a row, nondimensional synodic state at the symmetric crossing, full period, "
        "C (thesis eq. 2-67), the stability index of JPL's catalogue, then the period in days and the closest "
        "approach to each primary in km. Every member converged and closed over its period "
        f"(largest closure {results['max_closure']:.1e}).",
        f"Runtime {results['runtime_s']:.1f} s.",
    ]
    _write(output, results, arrays, report, figures)
    log(f"wrote {opts['out']}/: {m} members, stop_reason {fam.stop_reason}, in {results['runtime_s']:.1f} s")


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like SIGINT's KeyboardInterrupt, so that the same
    clean-up runs (the staging folder removed, a scan's finished chunks kept)."""


def _in_swallowing_frame(frame) -> bool:
    # A signal handler runs in whatever Python frame is executing; an exception raised inside
    # a gc callback (JAX's `_xla_gc_callback`) or a `__del__` is printed as "Exception
    # ignored" and lost, and the command would run on after a SIGTERM.
    codes = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None:
        if frame.f_code in codes or frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _raising(exc):
    # A signal handler raising `exc` in the main thread, unless the interrupted frame is one
    # that would swallow it: then the signal is delivered again 10 ms later, from a timer
    # thread, by when the callback has returned (if not, the same again). Re-delivering it at
    # once (`_thread.interrupt_main` from here) runs this handler again inside the same
    # callback: a recursion to RecursionError, itself swallowed, and the command ran on.
    def handler(signum, frame):
        if _in_swallowing_frame(frame):
            timer = threading.Timer(0.01, _thread.interrupt_main, (signum,))
            timer.daemon = True
            timer.start()
            return
        raise exc()

    return handler


_on_sigterm = _raising(_Terminated)
_on_sigint = _raising(KeyboardInterrupt)  # Python's own SIGINT behaviour (Ctrl-C), with the guard


def _interrupted_message(how: str, command: str | None, output: _Output | None) -> str:
    if output is not None and output.committed:
        return f"jaxff: {how} after the output was complete and in place ({output.path})"
    if command == "scan":
        return (  # on a line of its own: the scan's progress line ends with no newline
            f"\njaxff: {how}; finished chunks are kept in the output's checkpoint/ folder — "
            "rerun the same command to resume"
        )
    return f"jaxff: {how}; --out was left as it was (nothing half-written)"


def main(argv=None) -> int:
    """Entry point of the `jaxff` console script. Returns the exit status: 0 done, 1 not
    converged or an output that could not be written, 2 a refused input, 130 SIGINT,
    143 SIGTERM."""
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI, like the tests, runs in float64
    # Before anything is compiled: programs compiled by an earlier run are read back from
    # the persistent cache (JAXFF_CACHE_DIR, else $XDG_CACHE_HOME/jaxff or ~/.cache/jaxff).
    from ._cache import enable_compilation_cache

    enable_compilation_cache()
    from ._errors import ConvergenceError, JaxffInputError, JaxffWarning

    def log(msg):
        # One write of the whole line: a signal handled between print's pieces would leave
        # the line without its newline.
        sys.stderr.write(f"jaxff: {msg}\n")
        sys.stderr.flush()

    ctx: dict[str, Any] = dict(warnings=[])
    command = None
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    previous_int = signal.signal(signal.SIGINT, _on_sigint) if in_main else None

    def show(message, category, filename, lineno, file=None, line=None):
        # A warning (the command's plausibility checks, the library's JaxffWarnings) as one
        # line on stderr, and in results.json's `warnings`; others as Python shows them.
        if not issubclass(category, JaxffWarning):
            return default_show(message, category, filename, lineno, file, line)
        text = " ".join(str(message).split())
        ctx["warnings"].append(text)
        log(f"WARNING: {text}")

    default_show = warnings.showwarning
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", JaxffWarning)
            # The library's "did you pass km?" (ρ ≥ 1e-3 nondimensional) is about its own unit; the
            # command takes --rho-km in km and warns in its own words (RHO_KM_PLAUSIBLE_BELOW).
            warnings.filterwarnings("ignore", message=r"(rho|\|offset\|) = .*did you pass km", category=JaxffWarning)
            warnings.showwarning = show
            ns = _parser().parse_args(argv)
            command = ns.command
            if ns.command == "design":
                _design(_options(ns, DESIGN_DEFAULTS, "design"), log, ctx)
            elif ns.command == "scan":
                _scan(_options(ns, SCAN_DEFAULTS, "scan"), log, ctx, _launch(ns))
            elif ns.command == "family":
                _family(_options(ns, FAMILY_DEFAULTS, "family"), log, ctx)
            else:
                _leo(_options(ns, LEO_DEFAULTS, "leo"), log, ctx)
    except (CLIError, JaxffInputError) as e:
        print(f"jaxff: error: {str(e).splitlines()[0]}", file=sys.stderr)
        return 2
    except ConvergenceError as e:
        print(f"jaxff: not converged: {str(e).splitlines()[0]}", file=sys.stderr)
        return 1
    except OSError as e:  # a file that cannot be read or written (a full disk, an I/O error)
        where = f" {e.filename}:" if e.filename else ""
        output = ctx.get("output")
        kept = "; --out was left as it was" if output is not None and not output.committed else ""
        print(f"jaxff: error: a file operation failed:{where} {e.strerror or e}{kept}", file=sys.stderr)
        return 1
    except _Terminated:
        print(_interrupted_message("terminated (SIGTERM)", command, ctx.get("output")), file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(_interrupted_message("interrupted (SIGINT)", command, ctx.get("output")), file=sys.stderr)
        return 130
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)
        output = ctx.get("output")
        if output is not None:
            output.discard()
    return 0


def entry() -> None:
    """The `jaxff` console script and `python -m jaxff`: `main()`, then the process ends
    at once with its exit status.

    Once `main` has returned, its output folder is committed and fsynced; what is left
    is the interpreter's teardown, which for a process that loaded jaxff's programs
    (every XLA:CPU executable, its LLVM objects, the PjRt client's thread pools) took
    0.5–1.2 s of a `jaxff design`'s wall time (measured 24 Dec 2026 on 2 cores with
    other work running; docs/performance.md has the quiet figure). So `entry` runs the `atexit` handlers (JAX's own among them:
    the distributed runtime's shutdown), then flushes `sys.stdout` and `sys.stderr`, and
    ends with `os._exit`. An exception that escapes `main` (a bug, not a refused input)
    is raised as usual, with the ordinary teardown. Calling `main()` from
    Python (tests, notebooks) returns the status and ends nothing."""
    import atexit

    status = main()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):  # after the handlers, which may print
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said on it
            pass
    os._exit(status)


if __name__ == "__main__":
    entry()
