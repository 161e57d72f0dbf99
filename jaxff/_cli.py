"""The `jaxff` command: `jaxff design`, `jaxff scan`, `jaxff leo`.

Each command writes into its output folder: `results.json` (scalars and metadata),
`arrays.npz` (grids and trajectories, float64, loads back bit for bit), PNG figures and a
short Markdown `report.md`. Options come from the command line or a TOML file
(`--config`, a table named after the command; the command line wins). Bad arguments end
with one line on stderr and exit status 2; a solver that does not converge exits with 1.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import sys
import time
from typing import Any

__all__ = ["main"]

# The thesis's chiefs (Table 4.1 at L1, Table 4.14 at L2), nondimensional synodic, and their
# half-period guesses; jaxff's chief is the CR3BP halo through them with the same z.
THESIS_CHIEFS = {
    1: ([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0], 1.53),
    2: ([1.011239967214, 0.0, -0.000850376654, 0.0, -0.009166722628, 0.0], 1.55),
}
#: The thesis's optimum elevations (5: 102.5° at L1, 110.5° at L2).
THESIS_OPTIMUM_DEG = {1: 102.5, 2: 110.5}

DESIGN_DEFAULTS = dict(
    point="L1",
    chief=None,
    amplitude_km=None,
    epoch="2018-06-01T12:00",
    model="cr3bp",
    planets="complete",
    ephemeris="mean",
    formation="isf",
    rho_km=1.0,
    alpha_deg=None,
    beta_deg=0.0,
    samples=2000,
    out="jaxff-design",
)
SCAN_DEFAULTS = dict(
    point="L1",
    chief=None,
    amplitude_km=None,
    epoch="2018-06-01T12:00",
    model="cr3bp",
    planets="complete",
    ephemeris="mean",
    rho_km=1.0,
    alpha_step_deg=10.0,
    beta_step_deg=10.0,
    chunk=64,
    samples=2000,
    method="newton",
    out="jaxff-scan",
)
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
    out="jaxff-leo",
)


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not usage + message
        raise CLIError(message)


def _parser():
    p = _Parser(prog="jaxff", description="Differentiable formation-flight design (halo orbits and LEO).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common_halo(s):
        s.add_argument("--config", help="TOML file; its [design]/[scan] table sets defaults")
        s.add_argument("--point", choices=["L1", "L2"], default=None, help="libration point (default L1)")
        s.add_argument("--chief", default=None, help="chief guess 'x,y,z,vx,vy,vz' (nondimensional, x-z plane)")
        s.add_argument(
            "--amplitude-km", type=float, default=None, help="Richardson halo of this A_z (km) as the chief guess"
        )
        s.add_argument(
            "--epoch", default=None, help="epoch of a disturbed model, YYYY-MM-DD[THH:MM] (default 2018-06-01T12:00)"
        )
        s.add_argument("--model", choices=["cr3bp", "disturbed"], default=None, help="dynamics (default cr3bp)")
        s.add_argument(
            "--planets", choices=["direct", "complete", "none"], default=None, help="planet model (disturbed)"
        )
        s.add_argument("--ephemeris", choices=["mean", "de421"], default=None, help="planet ephemeris (disturbed)")
        s.add_argument("--rho-km", type=float, default=None, help="deputy distance ρ (km, default 1)")
        s.add_argument("--samples", type=int, default=None, help="ρ(t) samples per period (default 2000)")
        s.add_argument("--out", default=None, help="output folder")

    d = sub.add_parser("design", help="chief halo, deputies by OPTICs, ρ(t) statistics, figures")
    common_halo(d)
    d.add_argument(
        "--formation",
        choices=["isf", "sf", "etf", "uaf", "single"],
        default=None,
        help="formation type (default isf: the thesis's optimum inclined square)",
    )
    d.add_argument("--alpha-deg", type=float, default=None, help="elevation α (deg); default the thesis's optimum")
    d.add_argument("--beta-deg", type=float, default=None, help="azimuth β (deg, single/uaf)")

    s = sub.add_parser("scan", help="α×β scan of one deputy, chunked and resumable")
    common_halo(s)
    s.add_argument("--alpha-step-deg", type=float, default=None, help="α grid step over [0°, 180°] (default 10)")
    s.add_argument("--beta-step-deg", type=float, default=None, help="β grid step over [0°, 180°] (default 10)")
    s.add_argument("--chunk", type=int, default=None, help="grid points per batch (default 64)")
    s.add_argument(
        "--method",
        choices=["newton", "linear"],
        default=None,
        help="newton: OPTICs + nonlinear ρ(t) per deputy (default); linear: about the chief's STM, ~50× faster",
    )

    le = sub.add_parser("leo", help="LEO design and comparison: PCO, GROM, OPTICs")
    le.add_argument("--config", help="TOML file; its [leo] table sets defaults")
    for name, unit in [
        ("a-km", "km"),
        ("e", "-"),
        ("i-deg", "deg"),
        ("raan-deg", "deg"),
        ("argp-deg", "deg"),
        ("m-deg", "deg"),
    ]:
        le.add_argument(f"--{name}", type=float, default=None, help=f"chief element ({unit}); default Table 8.1")
    le.add_argument("--phase-deg", type=float, default=None, help="PCO phase angle (deg, default 30)")
    le.add_argument("--rho-km", type=float, default=None, help="formation size (km, default 1)")
    le.add_argument("--orbits", type=int, default=None, help="chief orbits to fly (default 30)")
    le.add_argument("--no-j2", dest="j2", action="store_false", default=None, help="Keplerian dynamics")
    le.add_argument("--samples-per-orbit", type=int, default=None)
    le.add_argument("--out", default=None, help="output folder")
    return p


def _options(ns, defaults, table):
    opts = dict(defaults)
    if getattr(ns, "config", None):
        import tomllib

        try:
            with open(ns.config, "rb") as f:
                cfg = tomllib.load(f)
        except FileNotFoundError:
            raise CLIError(f"config file not found: {ns.config}") from None
        except tomllib.TOMLDecodeError as e:
            raise CLIError(f"config file {ns.config} is not valid TOML: {e}") from None
        section = cfg.get(table, cfg)
        unknown = set(section) - set(defaults)
        if unknown:
            raise CLIError(
                f"unknown key(s) in [{table}] of {ns.config}: {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(defaults))}"
            )
        opts.update(section)
    for k in defaults:
        v = getattr(ns, k, None)
        if v is not None:
            opts[k] = v
    return opts


# ---------------------------------------------------------------------------------------
# helpers


def _jd(epoch: str):
    from .ephemeris import julian_date

    try:
        t = _dt.datetime.fromisoformat(str(epoch))
    except ValueError:
        raise CLIError(f"epoch {epoch!r} is not YYYY-MM-DD[THH:MM[:SS]]") from None
    return float(julian_date(t.year, t.month, t.day, t.hour, t.minute, t.second))


def _point(opts):
    p = str(opts["point"]).upper()
    if p not in ("L1", "L2"):
        raise CLIError(f"point must be L1 or L2; got {opts['point']!r}")
    return int(p[1])


def _positive(opts, key):
    v = float(opts[key])
    if not (math.isfinite(v) and v > 0):
        raise CLIError(f"{key.replace('_', '-')} must be > 0; got {opts[key]!r}")
    return v


def _at_least(opts, key, lo):
    try:
        v = int(opts[key])
    except (TypeError, ValueError):
        raise CLIError(f"{key.replace('_', '-')} must be an integer; got {opts[key]!r}") from None
    if v < lo:
        raise CLIError(f"{key.replace('_', '-')} must be >= {lo}; got {v}")
    return v


#: An independent propagation of the corrected chief must return to its start within this
#: (km) after one period, or the command fails (exit 1). OPTICs' own tolerance is 1e-13
#: (1.5 cm); a second integration at rtol 1e-12 differs by centimetres to decimetres (the
#: halo's unstable mode amplifies integration error ~1.5e3-fold per period); thesis
#: Table 4.1's check is 0.21 m.
CHIEF_CLOSURE_KM = 1e-2


def _chief(opts, log):
    """Correct the chief halo (CR3BP or disturbed), check its closure, and return
    (Chief, metadata, trajectory over one period)."""
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff.perturbations import SRP, DisturbedModel, disturbed_rhs

    sysm = jaxff.SUN_EARTH_THESIS
    point = _point(opts)
    jd = _jd(opts["epoch"])  # validated even when the model does not use it
    if opts["chief"] is not None and opts["amplitude_km"] is not None:
        raise CLIError("give either --chief or --amplitude-km, not both")
    if opts["amplitude_km"] is not None:
        state, period = jaxff.richardson_halo(sysm.mu, point, _positive(opts, "amplitude_km") / sysm.length_km)
        guess, half, source = jnp.asarray(state), float(period) / 2, f"Richardson A_z = {opts['amplitude_km']} km"
    elif opts["chief"] is not None:
        try:
            vals = (
                [float(v) for v in str(opts["chief"]).replace(" ", "").split(",")]
                if isinstance(opts["chief"], str)
                else [float(v) for v in opts["chief"]]
            )
        except ValueError:
            raise CLIError(f"chief must be six numbers 'x,y,z,vx,vy,vz'; got {opts['chief']!r}") from None
        if len(vals) != 6:
            raise CLIError(f"chief must be six numbers 'x,y,z,vx,vy,vz'; got {len(vals)}")
        guess, half, source = jnp.asarray(vals), THESIS_CHIEFS[point][1], "user guess"
    else:
        guess, half, source = (
            jnp.asarray(THESIS_CHIEFS[point][0]),
            THESIS_CHIEFS[point][1],
            f"thesis Table {'4.1' if point == 1 else '4.14'} (same z)",
        )
    model = str(opts["model"])
    meta: dict[str, Any] = dict(point=f"L{point}", mu=sysm.mu, chief_source=source, model=model)
    if model not in ("cr3bp", "disturbed"):
        raise CLIError(f"model must be cr3bp or disturbed; got {model!r}")
    # The CR3BP halo through the guess (symmetric half-period correction, thesis 3.2.2).
    orbit = jaxff.correct_halo(sysm.mu, guess, half, fix="z")
    if model == "cr3bp":
        chief = jaxff.Chief.from_orbit(orbit)
        iterations, residual = int(orbit.iterations), float(orbit.residual)
        correction = "symmetric half-period correction (correct_halo, fix z), thesis 3.2.2"
    else:
        from jaxff.ephemeris import DE421

        eph = None if opts["ephemeris"] == "mean" else DE421()
        dm = DisturbedModel(jd, srp=SRP(), planet_form=str(opts["planets"]), ephemeris=eph)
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
            epoch=str(opts["epoch"]), epoch_jd=jd, planets=str(opts["planets"]), ephemeris=str(opts["ephemeris"])
        )
    closure, traj = _closure(chief, sysm)
    log(
        f"chief: L{point} halo ({source}), {model}, period {float(chief.period) * sysm.time_s / 86400:.4f} d, "
        f"{iterations} Newton iterations, residual {residual:.1e}; after one period |r(T) - r(0)| = "
        f"{closure['position_km']:.2e} km, |v(T) - v(0)| = {closure['velocity_m_s']:.2e} m/s"
    )
    if not closure["closes"]:
        raise jaxff.ConvergenceError(
            f"the corrected chief does not close: an independent propagation misses its start by "
            f"{closure['position_km']:.3e} km after one period (tolerance {CHIEF_CLOSURE_KM:g} km)"
        )
    meta.update(
        chief_state0=[float(v) for v in np.asarray(chief.state0)],
        chief_period=float(chief.period),
        chief_period_days=float(chief.period) * sysm.time_s / 86400,
        chief_iterations=iterations,
        chief_residual=residual,
        chief_correction=correction,
        chief_closure=closure,
    )
    return chief, meta, traj


def _closure(chief, sysm):
    """The chief over one period by an independent adaptive propagation (rtol = atol =
    1e-12, 600 samples for the figure) and its closure: position miss |r(T) − r(0)| (km)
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
        check="independent adaptive Dopri8 propagation over one period, rtol = atol = 1e-12",
    )
    return closure, traj


def _write(out, results, arrays, report_lines, figures):
    import numpy as np

    from . import __version__
    from ._io import atomic_savez, atomic_write

    os.makedirs(out, exist_ok=True)
    results = dict(
        results, jaxff_version=__version__, created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    )

    def write_json(tmp):
        with open(tmp, "w") as f:
            json.dump(results, f, indent=2)

    atomic_write(os.path.join(out, "results.json"), write_json)
    atomic_savez(os.path.join(out, "arrays.npz"), **{k: np.asarray(v) for k, v in arrays.items()})
    import matplotlib.pyplot as plt

    for name, fig in figures.items():
        fig.savefig(os.path.join(out, name), dpi=110)
        plt.close(fig)  # a long-lived caller (main() in a notebook or tests) must not pile them up
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write("\n".join(report_lines) + "\n")


def _plt():
    try:
        import matplotlib
    except ImportError:
        raise CLIError('the jaxff command draws figures with matplotlib: pip install "jaxff[plot]"') from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------------------
# commands


def _design(opts, log):
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff import plotting

    plt = _plt()
    t_start = time.perf_counter()
    rho_km = _positive(opts, "rho_km")
    samples = _at_least(opts, "samples", 10)
    chief, meta, traj = _chief(opts, log)
    sysm = jaxff.SUN_EARTH_THESIS
    km = sysm.length_km
    rho = rho_km / km
    point = _point(opts)
    alpha_deg = THESIS_OPTIMUM_DEG[point] if opts["alpha_deg"] is None else float(opts["alpha_deg"])
    alpha, beta = math.radians(alpha_deg), math.radians(float(opts["beta_deg"]))
    kind = str(opts["formation"])
    forms = {
        "isf": lambda: jaxff.inclined_square(rho, alpha),
        "sf": lambda: jaxff.square(rho),
        "etf": lambda: jaxff.equilateral_triangle(rho),
        "uaf": lambda: jaxff.uniform_aligned(np.arange(1, 5) * rho, alpha, beta),
        "single": lambda: jaxff.Formation([rho], [alpha], [beta], name="single"),
    }
    if kind not in forms:
        raise CLIError(f"formation must be one of {', '.join(forms)}; got {kind!r}")
    form = forms[kind]()
    design = jaxff.design_formation(chief, form)
    log(
        f"deputies: {len(form)} by OPTICs, iterations {np.asarray(design.iterations).astype(int).tolist()}, "
        f"worst residual {float(jnp.max(design.residual)) * km * 1e3:.2e} m"
    )
    rho_req = np.asarray(form.rho)
    m = jaxff.formation_metrics(chief, design.state0, jnp.asarray(rho_req), n_samples=samples)
    rel = np.asarray(m.relative)
    days = sysm.time_s / 86400
    ts_d = np.asarray(m.ts) * days
    dist, pairs = jaxff.pair_distances(jnp.asarray(rel))
    plane = jaxff.formation_plane(jnp.asarray(rel)) if len(form) >= 3 else None

    figures = {}
    ax = plotting.plot_orbit_3d(np.asarray(traj.ys), system=sysm, label="chief", mark_points=(point,))
    ax.set_title(f"Chief halo orbit ({meta['point']}, {meta['model']})")
    figures["chief_orbit.png"] = ax.figure
    ax = plotting.plot_relative_3d(rel, scale=km, labels=[f"deputy {k + 1}" for k in range(len(form))])
    ax.set_title("Deputies relative to the chief (synodic axes)")
    figures["relative_3d.png"] = ax.figure
    fig, ax = plt.subplots(figsize=(8, 4))
    for k in range(len(form)):
        ax.plot(ts_d, np.linalg.norm(rel[k], axis=1) * km, label=f"deputy {k + 1}")
    ax.set_xlabel("t [d]")
    ax.set_ylabel("ρ [km]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("ρ(t) over one chief period")
    figures["rho.png"] = fig
    if len(form) >= 2:
        ax = plotting.plot_pair_distances(
            np.asarray(m.ts), np.asarray(dist), pairs, scale=km, time_scale=days, time_unit="[d]"
        )
        figures["pair_distances.png"] = ax.figure
    if plane is not None:
        ax = plotting.plot_formation_planes(rel, scale=km)
        figures["formation_planes.png"] = ax.figure

    stats = {k: v.tolist() for k, v in m.statistics(km).items()}
    results: dict[str, Any] = dict(
        command="design",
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
        rho_band_km=[float(np.min(stats["rho_min"])), float(np.max(stats["rho_max"]))],
        n_samples=samples,
        tolerances=dict(
            optics_tol=1e-13,
            optics_integrator=dict(rtol=chief.integrator.rtol, atol=chief.integrator.atol),
            metrics_integrator=dict(rtol=1e-12, atol=1e-12),
        ),
        runtime_s=time.perf_counter() - t_start,
    )
    arrays = dict(
        chief_state0=np.asarray(chief.state0),
        deputy_state0=np.asarray(design.state0),
        ts=np.asarray(m.ts),
        relative=rel,
        rho=np.linalg.norm(rel, axis=-1),
        pair_distances=np.asarray(dist),
        pairs=np.asarray(pairs),
    )
    report = [
        f"# jaxff design — {form.name} formation at {meta['point']}",
        "",
        f"- chief: {meta['chief_source']}, model {meta['model']}, period {meta['chief_period_days']:.4f} d, "
        f"corrected by {meta['chief_correction']}",
        f"- chief closure after one period ({meta['chief_closure']['check']}): |r(T) − r(0)| = "
        f"{meta['chief_closure']['position_km']:.2e} km (tolerance {CHIEF_CLOSURE_KM:g} km), "
        f"|v(T) − v(0)| = {meta['chief_closure']['velocity_m_s']:.2e} m/s",
        f"- formation: {len(form)} deputies, ρ = {', '.join(f'{r:.3g}' for r in rho_req * km)} km, α = "
        f"{', '.join(f'{a:.2f}' for a in np.degrees(np.asarray(form.alpha)))}°, β = {', '.join(f'{b:.2f}' for b in np.degrees(np.asarray(form.beta)))}°",
        f"- OPTICs: all converged = {bool(np.all(np.asarray(design.converged)))}, worst return residual "
        f"{float(np.max(np.asarray(design.residual))) * km * 1e3:.2e} m",
        f"- ρ(t) band over one period: {results['rho_band_km'][0]:.4f} – {results['rho_band_km'][1]:.4f} km",
        "",
        "| deputy | ρ min [km] | ρ max [km] | σ [km] | σ_req [km] | max dev [km] |",
        "|---|---|---|---|---|---|",
    ]
    for k in range(len(form)):
        report.append(
            f"| {k + 1} | {stats['rho_min'][k]:.4f} | {stats['rho_max'][k]:.4f} | {stats['sigma'][k]:.4f} | "
            f"{stats['sigma_req'][k]:.4f} | {stats['max_dev'][k]:.4f} |"
        )
    report += [
        "",
        f"Figures: {', '.join(figures)}. Arrays: arrays.npz ({', '.join(arrays)}). Runtime {results['runtime_s']:.1f} s.",
    ]
    _write(opts["out"], results, arrays, report, figures)
    log(
        f"wrote {opts['out']}/ (results.json, arrays.npz, report.md, {len(figures)} figures) in {results['runtime_s']:.1f} s"
    )


def _scan(opts, log):
    import jax.numpy as jnp
    import numpy as np

    import jaxff
    from jaxff import plotting

    plt = _plt()
    t_start = time.perf_counter()
    rho_km = _positive(opts, "rho_km")
    da, db = _positive(opts, "alpha_step_deg"), _positive(opts, "beta_step_deg")
    chunk = _at_least(opts, "chunk", 1)
    samples = _at_least(opts, "samples", 10)
    chief, meta, _ = _chief(opts, log)
    sysm = jaxff.SUN_EARTH_THESIS
    km = sysm.length_km
    alphas = np.arange(0.0, 180.0 + 1e-9, da)
    betas = np.arange(0.0, 180.0 + 1e-9, db)
    ckpt = os.path.join(opts["out"], "checkpoint")
    log(
        f"scan: {len(betas)}×{len(alphas)} = {len(alphas) * len(betas)} deputies, chunks of {chunk}, checkpoint {ckpt}/"
    )
    method = str(opts["method"])
    if method not in ("newton", "linear"):
        raise CLIError(f"method must be newton or linear; got {method!r}")
    scan = jaxff.formation_scan(
        chief,
        rho_km / km,
        jnp.radians(alphas),
        jnp.radians(betas),
        chunk=chunk,
        n_samples=samples,
        checkpoint=ckpt,
        progress=True,
        method=method,
    )
    figures = {}
    for stat in ("sigma", "sigma_req", "max_dev"):
        ax = plotting.plot_scan_heatmap(scan, stat, scale=km)
        figures[f"heatmap_{stat}.png"] = ax.figure
    best = {stat: np.degrees(np.asarray(scan.best_alpha(stat))).tolist() for stat in ("sigma", "sigma_req", "max_dev")}
    arrays = dict(alphas=np.asarray(scan.alphas), betas=np.asarray(scan.betas), **scan.statistics())
    arrays["converged"] = np.asarray(scan.converged)
    arrays["status"] = np.asarray(scan.status)
    results = dict(
        command="scan",
        options=opts,
        **meta,
        rho_km=rho_km,
        n_points=int(arrays["sigma"].size),
        n_failed=int(scan.n_failed),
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
        f"- grid: α 0–180° step {da}°, β 0–180° step {db}° ({arrays['sigma'].size} points, {results['n_failed']} failed), method {method}",
        f"- minimum σ_req = {arrays['sigma_req'][i, j] * km:.4f} km at α = {alphas[j]:.1f}°, β = {betas[i]:.1f}°",
        "",
        "| β [deg] | best α for σ | best α for σ_req | best α for max dev |",
        "|---|---|---|---|",
    ] + [
        f"| {b:.1f} | {s:.1f} | {r:.1f} | {m:.1f} |"
        for b, s, r, m in zip(betas, best["sigma"], best["sigma_req"], best["max_dev"])
    ]
    report += ["", f"Figures: {', '.join(figures)}. Runtime {results['runtime_s']:.1f} s."]
    _write(opts["out"], results, arrays, report, figures)
    log(f"wrote {opts['out']}/ in {results['runtime_s']:.1f} s")
    del plt


def _leo(opts, log):
    import jax.numpy as jnp
    import numpy as np

    from jaxff import leo, plotting

    plt = _plt()
    t_start = time.perf_counter()
    chief = leo.ChiefOrbit.from_degrees(
        float(opts["a_km"]),
        float(opts["e"]),
        float(opts["i_deg"]),
        float(opts["raan_deg"]),
        float(opts["argp_deg"]),
        float(opts["m_deg"]),
    )
    rho = _positive(opts, "rho_km")
    orbits = _at_least(opts, "orbits", 1)
    spo = _at_least(opts, "samples_per_orbit", 2)
    j2 = bool(opts["j2"])
    phase = math.radians(float(opts["phase_deg"]))
    T = float(chief.period)
    pco = leo.pco_initial_conditions(chief, rho, phase, j2=j2)
    grom = leo.grom_initial_conditions(chief, rho * math.cos(phase), rho, -phase, j2=j2)  # y0, z0 of the PCO
    pure = leo.optics(chief, pco[:3], j2=j2, velocity_guess=jnp.zeros(3))
    # OPTICs XZ: x0 = 0 and y0 = 2 z0 centre the CW along-track oscillation (the thesis's 30° and
    # 0° positions, Tables 8.4/8.5, follow this rule); |ρ0| = ρ.
    xz_pos = jnp.array([0.0, 2 * rho / math.sqrt(5), rho / math.sqrt(5)])
    xz = leo.optics(chief, xz_pos, j2=j2, velocity_guess=leo.cw_velocity_guess(chief, xz_pos, "xz"))
    designs = {"PCO": pco, "GROM": grom, "OPTICs pure": pure.state0, "OPTICs XZ": xz.state0}
    ts = jnp.linspace(0.0, orbits * T, orbits * spo + 1)
    runs = {k: leo.propagate_relative(chief, s0, orbits, j2=j2, ts=ts) for k, s0 in designs.items()}
    keep = {
        k: leo.formation_keeping(chief, designs[k], orbits, j2=j2, samples_per_orbit=spo) for k in ("PCO", "OPTICs XZ")
    }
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
    figures = {}
    fig, ax = plt.subplots(figsize=(9, 4))
    plotting.plot_leo_rho(
        list(runs.items()), ax=ax, period=T, rho_req=rho, title=f"ρ(t), phase {opts['phase_deg']}°, J2={j2}"
    )
    figures["rho.png"] = fig
    figures["projections.png"] = plotting.plot_leo_projections(
        [(k, runs[k]) for k in ("PCO", "OPTICs XZ")], title="LVLH projections"
    )
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k, kr in keep.items():
        ax.semilogy(np.arange(1, orbits + 1), np.asarray(kr.dv_norm) * 1e3, "o-", ms=3, label=k)
    ax.set_xlabel("firing (end of orbit)")
    ax.set_ylabel("|ΔV| [m/s]")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title("Energy-matching ΔV (App F)")
    figures["dv.png"] = fig
    results = dict(
        command="leo",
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
        f"# jaxff leo — phase {opts['phase_deg']}°, ρ = {rho} km, {orbits} orbits, J2 = {j2}",
        "",
        f"Chief: a = {opts['a_km']} km, e = {opts['e']}, i = {opts['i_deg']}°, Ω = {opts['raan_deg']}°, T = {T / 60:.2f} min.",
        "",
        "| design | x0, y0, z0 [m] | ẋ0, ẏ0, ż0 [m/s] | ρ range [km] | drift [km] | keeping ΔV [m/s] |",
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
        "Drift = max ρ in the last orbit − in the first. Dynamics: two-body + J2 in ECI, differenced in the chief's LVLH frame.",
        f"Figures: {', '.join(figures)}. Runtime {results['runtime_s']:.1f} s.",
    ]
    _write(opts["out"], results, arrays, report, figures)
    log(f"wrote {opts['out']}/ in {results['runtime_s']:.1f} s")


def main(argv=None) -> int:
    """Entry point of the `jaxff` console script. Returns the exit status."""
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI, like the tests, runs in float64
    from ._errors import ConvergenceError, JaxffInputError

    def log(msg):
        print(f"jaxff: {msg}", file=sys.stderr, flush=True)

    try:
        ns = _parser().parse_args(argv)
        if ns.command == "design":
            _design(_options(ns, DESIGN_DEFAULTS, "design"), log)
        elif ns.command == "scan":
            _scan(_options(ns, SCAN_DEFAULTS, "scan"), log)
        else:
            _leo(_options(ns, LEO_DEFAULTS, "leo"), log)
    except (CLIError, JaxffInputError) as e:
        print(f"jaxff: error: {str(e).splitlines()[0]}", file=sys.stderr)
        return 2
    except ConvergenceError as e:
        print(f"jaxff: not converged: {str(e).splitlines()[0]}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(
            "jaxff: interrupted; finished chunks are kept in the output's checkpoint/ folder — rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
