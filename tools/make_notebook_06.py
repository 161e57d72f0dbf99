"""Writes notebooks/06_formations_that_hold.ipynb (kept as a script so the notebook's source is
reviewable as Python). Run: python tools/make_notebook_06.py, then execute it:
python tools/run_notebook.py notebooks/06_formations_that_hold.ipynb (JAXFF_FAST=1 for the reduced size)"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md(r"""# Formations that hold for years (issue 18)

The thesis's formations hold for one chief period: OPTICs makes each deputy's *position* return after one period, but the
chief's unstable Floquet mode (λ_u ≈ 1 535 per period at L1) multiplies what is left, and ρ(t) leaves ±20 % after
1.12 periods (docs/formation.md, "Beyond one period"). This notebook follows a formation beyond that:

1. **Floquet design** (`jaxff.floquet_modes`, `jaxff.floquet_deputy`, `jaxff.floquet_motion`): deputies with no unstable
   component, their remaining freedom chosen for a steady ρ(t) over many periods (Barden & Howell 1998; Howell &
   Marchand 2005);
2. **quasi-halo tori** (`jaxff.quasi_halo_torus`, `jaxff.torus_states`): the invariant circles of the chief's
   stroboscopic map on which natural formations live (Gómez & Mondelo 2001; Olikara & Scheeres 2012);
3. **formation keeping** (`jaxff.keep_formation`): burns planned by gradients that keep every deputy's ρ(t) in its
   one-period band for ten periods (≈ 4.9 years), beside the thesis's approach repeated every period (the baseline),
   in the CR3BP and with a DE421 ephemeris chief.

Set `JAXFF_FAST=1` to run at reduced size (CI does): fewer periods and revolutions.""")

code(r"""%matplotlib inline
import os, time
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff import plotting

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
N_PERIODS = 2 if FAST else 10          # CR3BP keeping horizon (chief periods)
N_REVS = 2 if FAST else 6              # ephemeris keeping horizon (revolutions)
LONG = 10 if FAST else 40              # linear-model horizon (periods)

SE = jaxff.SUN_EARTH_THESIS
KM, DAYS = SE.length_km, SE.time_s / 86400
VMS = KM / SE.time_s * 1e3             # m/s per nondimensional velocity
TABLE_4_1_CHIEF = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
orbit = jaxff.correct_halo(SE.mu, np.array(TABLE_4_1_CHIEF), 1.53, fix="z")   # the thesis's L1 chief (Table 4.1 z)
chief = jaxff.Chief.from_orbit(orbit)
T_DAYS = float(chief.period) * DAYS
isf = jaxff.inclined_square(1.0 / KM, np.radians(102.5))                      # the optimum ISF, ρ = 1 km (ch 5)
optics = jaxff.design_formation(chief, isf)
print(f"chief period {T_DAYS:.2f} d; OPTICs converged {np.asarray(optics.converged).tolist()}")""")

md(r"""## The chief's Floquet modes

In the real basis B = [e_u, e_s, e_f, g, Re v_c, Im v_c] the monodromy matrix is block diagonal: the hyperbolic pair,
the periodic pair's Jordan block (the flow direction and a neighbouring orbit of another period, which drifts along
track), and the centre pair's rotation by ν per period. `dual @ δx` gives a relative state's modal coordinates.""")

code(r"""modes = jaxff.floquet_modes(chief)
lam = np.asarray(modes.eigenvalues)
print("eigenvalues:", ", ".join(f"{v:.6g}" for v in lam))
print(f"unstable growth per period λ_u = {float(modes.unstable_growth):.1f}; centre rotation ν = {np.degrees(float(modes.rotation)):.3f}°/period")
np.set_printoptions(precision=3, suppress=True, linewidth=120)
print("B⁻¹ M B =\n", np.asarray(modes.block))
rel_optics = np.asarray(optics.state0) - np.asarray(chief.state0)
print("OPTICs deputies' modal coordinates [km-equivalent: × length_km]:")
for k, c in enumerate(np.asarray(modes.coordinates(rel_optics)) * KM):
    print(f"  deputy {k + 1}: " + "  ".join(f"{n} {v:+.2e}" for n, v in zip(jaxff.formation._floquet.MODE_NAMES, c)))""")

md(r"""Deputies 1 and 3 (β = 0°, 180°) are almost pure flow-direction displacements: a time shift along the chief's own
orbit, so their ρ(t) repeats. Deputies 2 and 4 carry stable, Jordan and centre components: their OPTICs states return in
position after one period but not in velocity (1.6e-4 m/s).

## Three designs over one period

* **OPTICs** (thesis 4.3): position return after one period;
* **Floquet** (`floquet_deputy`): no unstable component, the two free velocity components minimising the rms of
  ρ(t) − |offset| over 10 periods (default), or `bounded=True`: no Jordan drift either, σ of ρ minimised over 26
  periods (one turn of the centre rotation);
* **torus**: four deputies on the 1 km quasi-halo torus's invariant circle, a quarter turn apart.""")

code(r"""offsets = isf.offsets()
floquet = jaxff.floquet_deputy(chief, offsets, modes=modes)
bounded = jaxff.floquet_deputy(chief, offsets, modes=modes, bounded=True, objective="std", n_periods=26)
t0 = time.perf_counter()
torus1 = jaxff.quasi_halo_torus(chief, 1.0 / KM)
print(f"1 km torus: rotation {np.degrees(float(torus1.rotation)):.4f}°/period, invariance error {float(torus1.invariance_error):.1e}, "
      f"{int(torus1.iterations)} Newton steps, {time.perf_counter() - t0:.1f} s")
on_torus = np.asarray(jaxff.torus_states(torus1, np.arange(4) * np.pi / 2, relative=True))
designs = {
    "OPTICs": rel_optics,
    "Floquet": np.asarray(floquet.state0) - np.asarray(chief.state0),
    "Floquet, bounded": np.asarray(bounded.state0) - np.asarray(chief.state0),
    "torus (1 km)": on_torus,
}
fig, axes = plt.subplots(1, 4, figsize=(16, 3.4), sharey=True)
with plotting.style():
    for ax, (name, rel) in zip(axes, designs.items()):
        ts, xs = jaxff.floquet_motion(chief, rel, 1, 400, modes=modes, nonlinear=True)
        plotting.plot_rho(np.asarray(ts), np.asarray(xs)[..., :3], 1.0 / KM, ax=ax, scale=KM, time_scale=DAYS,
                          time_unit="[d]", title=name, note=False, legend_outside=False)
        print(f"{name:17s} one-period ρ band {np.linalg.norm(np.asarray(xs)[..., :3], axis=-1).min() * KM:.3f}"
              f" – {np.linalg.norm(np.asarray(xs)[..., :3], axis=-1).max() * KM:.3f} km")
fig.suptitle("ρ(t) over one chief period, flown in the CR3BP (Encke form)")
plt.show()""")

md(r"""## ρ(t) over many periods, linear model

`floquet_motion` propagates the linear relative motion in modal coordinates (never Φ(t)·Mᵏ: rounding in the unstable
direction would grow ×1 535 per period), the unstable coordinate held at zero. OPTICs' deputies 2 and 4 drift (the
Jordan coordinate) while the centre rotates; the bounded Floquet design does not drift at all.""")

code(r"""fig, axes = plt.subplots(2, 2, figsize=(14, 7), sharex=True)
with plotting.style():
    for ax, (name, rel) in zip(axes.ravel(), designs.items()):
        ts, xs = jaxff.floquet_motion(chief, rel, LONG, 100, modes=modes)
        plotting.plot_rho(np.asarray(ts), np.asarray(xs)[..., :3], 1.0 / KM, ax=ax, scale=KM, time_scale=DAYS / 365.25,
                          time_unit="[years]", title=f"{name}: {LONG} periods, linear, no unstable component", note=False,
                          legend_outside=False)
plt.tight_layout(); plt.show()""")

md(r"""## ... and flown in the full CR3BP

The same states flown in the nonlinear model (`floquet_motion(..., nonlinear=True)`, chief and offset together by
`encke_rhs`). The second-order terms and rounding put an unstable component back in, and it grows ×1 535 per period:
without keeping, every design leaves within a few periods. The nonlinear remainder over the first period grows in
proportion to ρ.""")

code(r"""def departure(rel, n=6):
    ts, xs = jaxff.floquet_motion(chief, rel, n, 100, modes=modes, nonlinear=True)
    r = np.linalg.norm(np.asarray(xs)[..., :3], axis=-1)
    out = np.argmax(r > 3 * r[..., :1], axis=-1)
    return [float(np.asarray(ts)[k] / float(chief.period)) if k else np.inf for k in np.atleast_1d(out)]

for name, rel in designs.items():
    print(f"{name:17s} ρ passes 3 ρ₀ after " + ", ".join(f"{p:.2f}" for p in departure(rel)) + " periods")

print("\nnonlinear remainder of the Floquet design over the first period, max|δr_nl − δr_lin| / ρ:")
for rho_km in (1.0, 10.0) if FAST else (1.0, 10.0, 100.0):
    d = jaxff.floquet_deputy(chief, jaxff.inclined_square(rho_km / KM, np.radians(102.5)).offsets(), modes=modes)
    rel = np.asarray(d.state0) - np.asarray(chief.state0)
    _, lin = jaxff.floquet_motion(chief, rel, 1, 200, modes=modes)
    _, nl = jaxff.floquet_motion(chief, rel, 1, 200, modes=modes, nonlinear=True)
    rem = np.max(np.linalg.norm(np.asarray(nl)[..., :3] - np.asarray(lin)[..., :3], axis=-1), axis=-1) / (rho_km / KM)
    print(f"  ρ = {rho_km:5.0f} km: " + ", ".join(f"{v:.2e}" for v in rem))""")

md(r"""## Quasi-halo tori

The invariant circle of the stroboscopic map at the chief's period, N = 11 points, Fourier rotation, two shooting arcs
per period, computed relative to the chief (a 1 km torus is 7e-9 nondimensional). `invariance_error` is an independent
check: the circle's points and the midpoints between them, flown one period, against the rotated circle.""")

code(r"""sizes_km = np.array([1.0, 100.0] if FAST else [1.0, 10.0, 100.0, 1000.0, 3000.0, 10000.0])
t0 = time.perf_counter()
family = jaxff.torus_family(chief, sizes_km / KM)
print(f"torus_family of {len(sizes_km)} sizes: {time.perf_counter() - t0:.1f} s")
for s, rot, err, it in zip(sizes_km, np.asarray(family.rotation), np.asarray(family.invariance_error), np.asarray(family.iterations)):
    print(f"  {s:8.0f} km: rotation {np.degrees(rot):.6f}°/period, invariance error {err:.1e} of the size, {int(it)} Newton steps")
print(f"linear centre angle ν = {np.degrees(float(modes.rotation)):.6f}°")
fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
with plotting.style():
    for i, s in enumerate(sizes_km):
        t = jax.tree_util.tree_map(lambda x: x[i], family)
        u = np.asarray(jaxff.torus_states(t, np.linspace(0, 2 * np.pi, 200), relative=True))[:, :3] / float(t.size)
        axes[0].plot(u[:, 0], u[:, 2], label=f"{s:.0f} km")
        axes[1].plot(u[:, 1], u[:, 2], label=f"{s:.0f} km")
    for ax, (a, b) in zip(axes, ("xz", "yz")):
        ax.set_xlabel(f"{a} / size"); ax.set_ylabel(f"{b} / size"); ax.set_aspect("equal")
    axes[0].legend(); fig.suptitle("Invariant circles relative to the chief at t₀, scaled by their size")
plt.show()""")

md(r"""## Formation keeping over ten periods

`keep_formation` flies each deputy beside the chief (Encke form, fixed Dopri8 steps) and plans burns at the start of
every period:

* `"none"`: no burns;
* `"optics"`, the baseline: the thesis's approach repeated, OPTICs re-solved each period from the arriving position and
  the velocity difference fired;
* `"optimised"`: every burn removes the unstable component that arrived (feedback-stabilised parametrisation), and the
  two free components of every burn minimise the total ΔV subject to ρ(t) in the band [0.95 ρ_min, 1.05 ρ_max] of the
  deputy's one-period OPTICs motion, at every sample (≤ hourly).""")

code(r"""plans = {}
for method in ("none", "optics", "optimised"):
    t0 = time.perf_counter()
    plans[method] = jaxff.keep_formation(chief, optics, N_PERIODS, method=method, throw=False)
    print(f"{method:9s}: {time.perf_counter() - t0:5.1f} s, held {np.asarray(plans[method].held).tolist()}")
years = N_PERIODS * T_DAYS / 365.25
print(f"\nΔV over {N_PERIODS} periods ({years:.2f} years) [m/s]:")
print("deputy | " + " | ".join(f"{m:>10s}" for m in plans))
for k in range(4):
    print(f"  {k + 1}    | " + " | ".join(f"{float(p.dv_total[k]) * VMS:10.3e}" for p in plans.values()))
tot = {m: float(np.sum(p.dv_total)) * VMS for m, p in plans.items()}
print(f"formation total: optimised {tot['optimised']:.3e} m/s, baseline {tot['optics']:.3e} m/s, ratio {tot['optimised'] / tot['optics']:.3f}")
k = plans["optimised"]
with plotting.style():
    plotting.plot_rho_band(np.asarray(k.ts), np.asarray(k.rho), np.asarray(k.band), scale=KM, time_scale=DAYS,
                           time_unit="[d]", period=float(chief.period),
                           title=f"Optimised keeping: ρ(t) over {N_PERIODS} periods, each deputy's band shaded")
    plotting.plot_burns(np.asarray(k.burn_times), np.asarray(k.burn_dv), dv_scale=VMS, time_scale=DAYS, time_unit="[d]")
    plotting.plot_keeping_dv({m: np.asarray(p.dv_total) * VMS / years for m, p in plans.items()},
                             title="Keeping ΔV per deputy per year (CR3BP)")
plt.show()""")

md(r"""Deputies 1 and 3 need only the removal of their unstable component (~1e-10 m/s). Deputies 2 and 4 need about
4e-4 m/s over ten periods: the band forces a correction every period (the centre rotation and the Jordan drift change
ρ(t)'s shape). The issue's goal of ≤ 1e-4 m/s per deputy is not reachable with impulsive burns in this band: even the
convex relaxation that keeps only the upper bound ρ ≤ 1.05 ρ_max needs ≥ 1.4e-4 m/s in the linear model
(docs/keeping.md, tools/keeping_lower_bound.py). The plan's total is well below half of the baseline's.

## With a DE421 ephemeris chief

The chief converged in the real solar system by multiple shooting (`to_ephemeris`: Sun, Earth, Moon from DE421),
the deputies designed by OPTICs over its first revolution (relative return), and the formation kept revolution by
revolution.""")

code(r"""epoch = jaxff.ephemeris.julian_date(2027, 1, 1)
t0 = time.perf_counter()
eorbit = jaxff.to_ephemeris(orbit, epoch, N_REVS, system=SE)
print(f"to_ephemeris: {N_REVS} revolutions, converged {bool(eorbit.converged)}, {time.perf_counter() - t0:.1f} s")
echief = eorbit.chief(0)
edesign = jaxff.optics(echief, offsets)
# At reduced size (CI) the keeping itself is left out: its programs through the DE421 field compile for ~2
# minutes (tests/test_keeping.py's slow test flies them; the stored outputs are the full run's).
methods = () if FAST else ("optics", "optimised")
eplans = {m: jaxff.keep_formation(eorbit, edesign, N_REVS, method=m, band_margin=0.10, throw=False) for m in methods}
if eplans:
    span_years = float(np.asarray(eplans["optics"].ts)[-1] - np.asarray(eplans["optics"].ts)[0]) * DAYS / 365.25
    print(f"ΔV per deputy per year over {N_REVS} revolutions ({span_years:.2f} years), band +10 %:")
    for m, p in eplans.items():
        print(f"  {m:9s}: " + ", ".join(f"{float(v) * VMS / span_years:.3e}" for v in p.dv_total) + f" m/s/yr; held {np.asarray(p.held).tolist()}")
    k = eplans["optimised"]
    with plotting.style():
        plotting.plot_rho_band(np.asarray(k.ts), np.asarray(k.rho), np.asarray(k.band), scale=KM, time_scale=DAYS,
                               time_unit="[d]", title=f"Ephemeris chief: optimised keeping over {N_REVS} revolutions")
    plt.show()""")

nb = nbf.v4.new_notebook()
nb["cells"] = cells
nb["metadata"]["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
nbf.write(nb, "notebooks/06_formations_that_hold.ipynb")
print("wrote notebooks/06_formations_that_hold.ipynb")
