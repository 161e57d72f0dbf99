"""Writes notebooks/04_formation_L1.ipynb and notebooks/04b_formation_L2.ipynb (thesis ch 4).
Run: python tools/make_notebook_04.py, then python tools/run_notebook.py notebooks/04_formation_L1.ipynb
(and 04b)."""

import nbformat as nbf

POINTS = {
    "L1": dict(
        file="notebooks/04_formation_L1.ipynb",
        sec="4.3",
        chief="[0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]",
        table_chief="4.1",
        t_chief="177.5833",
        opt="102.5",
        fine="np.arange(100.0, 111.0)",
        stat="sigma_req",
        table="4.8",
        fine_table="4.9",
        printed="""dict(
    sigma=[100, 100, 100, 100, 110, 110, 110, 110, 110, 90, 70, 70, 70, 70, 70, 80, 80, 80, 80],
    sigma_req=[110, 110, 110, 110, 110, 110, 120, 120, 130, 50, 50, 60, 60, 70, 70, 70, 70, 70, 70],
    max_dev=[110, 110, 110, 110, 110, 110, 120, 120, 120, 90, 60, 60, 60, 70, 70, 70, 70, 70, 70])""",
        figs="Fig. 4-4 to 4-56",
        tables="Tables 4.1 to 4.10",
    ),
    "L2": dict(
        file="notebooks/04b_formation_L2.ipynb",
        sec="4.4",
        chief="[1.011239967214, 0.0, -0.000850376654, 0.0, -0.009166722628, 0.0]",
        table_chief="4.14",
        t_chief="180.5",
        opt="110.5",
        fine="np.arange(105.0, 121.0)",
        stat="sigma",
        table="4.15",
        fine_table="4.16",
        printed="""dict(
    sigma=[110, 110, 110, 110, 110, 120, 120, 120, 130, 140, 50, 60, 60, 60, 70, 70, 70, 70, 70],
    sigma_req=[50, 50, 120, 120, 120, 130, 130, 140, 150, 180, 30, 40, 50, 50, 60, 60, 60, 130, 130],
    max_dev=[120, 120, 120, 120, 130, 130, 130, 140, 150, 0, 30, 40, 50, 50, 50, 60, 60, 60, 60])""",
        figs="Fig. 4-57 to 4-98",
        tables="Tables 4.11 to 4.17",
    ),
}


def build(point, p):
    cells = []
    md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
    code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731
    md(f"""# Chapter {p["sec"]} — formation flight near {point}

Reproduces thesis {p["sec"]} ({p["figs"]}, {p["tables"]}) with jaxff, and goes beyond it with gradients:

1. the chief: the CR3BP halo through the thesis's chief (Table {p["table_chief"]}: same z, x and ẏ corrected);
2. one deputy by OPTICs (eq. 4-18 to 4-23) and its relative motion;
3. the thesis's formations — ETF, SF, ISF, optimum ISF, UAF, successive pairs — designed as **one** `vmap` batch,
   with ρ(t), inter-deputy distances and the formation plane;
4. the 10° α×β scan and Table {p["table"]}, the 1° scan of Table {p["fine_table"]};
5. the β = 0 optimum by gradient descent (optax L-BFGS through OPTICs by implicit differentiation);
6. the multi-period drift: why the formation holds for one period only.

Lengths in km, times in days (nondimensional inside jaxff). Set `JAXFF_FAST=1` to run at reduced size (CI).""")
    code(f"""%matplotlib inline
import os, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff import plotting

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
sys = jaxff.SUN_EARTH_THESIS
mu, KM, DAY = sys.mu, sys.length_km, sys.time_s / 86400.0
VEL_MM = KM / sys.time_s * 1e6           # mm/s per nondimensional velocity
RHO = 1.0 / KM                           # ρ = 1 km, nondimensional
N = 400 if FAST else 4000                # ρ(t) samples per period (4 000 ≈ hourly)
CHUNK = 64 if FAST else 361              # scan batch (one compilation for every scan below)
THESIS_CHIEF = jnp.array({p["chief"]})""")
    md(f"""## 1. The chief

The thesis's chief (Table {p["table_chief"]}) is the half-period point of its disturbed halo. jaxff's chief is the CR3BP halo
whose x–z-plane crossing has the same z, found by `correct_halo(fix="z")`; x and ẏ move by a few thousand km and m/s
(the disturbances). Its monodromy's largest eigenvalue λ₁ is what ends every formation after about one period (section 6).""")
    code(f"""orbit = jaxff.correct_halo(mu, THESIS_CHIEF, 1.53, fix="z")
chief = jaxff.Chief.from_orbit(orbit)
lam = np.abs(np.asarray(jaxff.monodromy_eigenvalues(orbit)))
print(f"chief state0 = {{np.asarray(orbit.state0)}}")
print(f"Δx from the thesis's chief = {{float(orbit.state0[0] - THESIS_CHIEF[0]) * KM:+.0f}} km, Δẏ = {{float(orbit.state0[4] - THESIS_CHIEF[4]) * KM / sys.time_s * 1e3:+.2f}} m/s")
print(f"period = {{float(orbit.period) * DAY:.4f}} d (thesis {p["t_chief"]} d);  |λ|max = {{lam.max():.1f}}")
ts = jnp.linspace(0.0, orbit.period, 600)
ys = jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, orbit.period, mu, ts=ts).ys
ax = plotting.plot_orbit_3d(ys, system=sys, label="chief")
ax.scatter(*(np.asarray(ys[0, :3]) * KM), c="g", label="t = 0"); ax.legend(); ax.set_title("Chief's halo orbit around {point}");""")
    md("""## 2. One deputy by OPTICs

The deputy starts at the chief's position plus ρ(cos α cos β, cos α sin β, sin α) (eq. 4-20; ρ = 1 km, α = −30°, β = 90°
as Table 4.1); Newton on its velocity makes its position repeat after one chief period. The Jacobian Φ_rv is `jax.jacfwd`
through the integrator; the chief's velocity is the first guess. Applied to ρ = 0 it returns the chief's own velocity.""")
    code("""offset = jaxff.formation_offset(RHO, np.radians(-30.0), np.radians(90.0))
t = time.perf_counter(); dep = jaxff.optics(chief, offset); t_first = time.perf_counter() - t
t = time.perf_counter(); dep = jaxff.optics(chief, offset); t_warm = time.perf_counter() - t
xf = jaxff.flow(jaxff.cr3bp_rhs, dep.state0, 0.0, orbit.period, mu, rtol=1e-13, atol=1e-13)
print(f"iterations {int(dep.iterations)}, residual {float(dep.residual) * KM * 1e3:.3f} m; warm solve {t_warm * 1e3:.1f} ms (first call {t_first:.1f} s, compile)")
print(f"periodicity check by an independent propagation: {float(jnp.linalg.norm(xf[:3] - dep.state0[:3])) * KM * 1e3:.3f} m")
print("deputy − chief velocity [mm/s]:", np.round(np.asarray(dep.state0[3:] - chief.state0[3:]) * VEL_MM, 4))
if THESIS_CHIEF[0] < 1:
    thesis = (np.array([0.000079287255726, 0.009561447356541, -0.000003817998113]) - np.array([0.000079282180680, 0.009561450590853, -0.000003813751236])) * VEL_MM
    print("thesis Table 4.1 (after Newton, deputy − chief) [mm/s]:", np.round(thesis, 4))
m1 = jaxff.formation_metrics(chief, dep.state0, RHO, n_samples=N)
fig = plt.figure(figsize=(13, 4.5))
plotting.plot_relative_3d(m1.relative[None], ax=fig.add_subplot(1, 2, 1, projection="3d"), scale=KM)
axs = [fig.add_subplot(4, 2, 2 * k + 2) for k in range(4)]
plotting.plot_relative_components(m1.ts, m1.relative, axes=axs, scale=KM, time_scale=DAY, time_unit="[d]")
fig.suptitle("Relative trajectory and ρ(t) of the α = −30°, β = 90° deputy (Fig. 4-4 to 4-8)"); plt.tight_layout()
plotting.plot_projections(np.concatenate([np.asarray(m1.relative), np.zeros_like(m1.relative)], axis=1), system=sys);""")
    md("""## 3. The thesis's formations, designed as one batch

ETF (three deputies 120° apart in the y–z plane), SF (±y, ±z), ISF (the z pair tilted to the chief's quasi-plane
inclination, 126.7775° in the thesis), the optimum ISF (tilted to the scan's best elevation), UAF (ρ = 1…4 km on the
optimum line) and successive pairs (three each side): 25 deputies, one `optics` call, one `formation_metrics` call.""")
    code(f"""incl = jaxff.quasi_plane_inclination(chief)
print(f"quasi-plane inclination: {{np.degrees(float(incl)):.4f}} deg" + (" (thesis: 126.7775 deg)" if THESIS_CHIEF[0] < 1 else " (the thesis builds no ISF at L2)"))
A_OPT = np.radians({p["opt"]})                       # the thesis's chosen optimum elevation
forms = [jaxff.equilateral_triangle(RHO), jaxff.square(RHO), jaxff.inclined_square(RHO, incl),
         jaxff.inclined_square(RHO, A_OPT), jaxff.uniform_aligned(np.arange(1, 5) * RHO, A_OPT),
         jaxff.successive_pairs(np.arange(1, 4) * RHO, A_OPT)]
names = ["ETF", "SF", "ISF", "optimum ISF", "UAF", "successive pairs"]
allf = jaxff.Formation(np.concatenate([f.rho for f in forms]), np.concatenate([f.alpha for f in forms]), np.concatenate([f.beta for f in forms]))
t = time.perf_counter()
design = jaxff.design_formation(chief, allf)
metrics = jaxff.formation_metrics(chief, design.state0, allf.rho, n_samples=N)
print(f"{{len(allf)}} deputies designed and propagated in {{time.perf_counter() - t:.2f}} s (incl. compilation); all converged: {{bool(jnp.all(design.converged))}}")
edges = np.cumsum([0] + [len(f) for f in forms])
parts = {{n: slice(a, b) for n, a, b in zip(names, edges[:-1], edges[1:])}}
for n in names:
    s = parts[n]
    print(f"{{n:17s}} ρ_min/ρ_req {{np.round(np.asarray(metrics.rho_min[s] / allf.rho[s]), 3)}}  ρ_max/ρ_req {{np.round(np.asarray(metrics.rho_max[s] / allf.rho[s]), 3)}}")""")
    code("""def show(name, pairs=None, plane=True):
    s = parts[name]
    rel = metrics.relative[s]
    fig = plt.figure(figsize=(15, 4.2))
    plotting.plot_relative_3d(rel, ax=fig.add_subplot(1, 3, 1, projection="3d"), scale=KM, labels=[f"deputy {k + 1}" for k in range(rel.shape[0])])
    d, pr = jaxff.pair_distances(rel, pairs)
    plotting.plot_pair_distances(metrics.ts, d, pr, ax=fig.add_subplot(1, 3, 2), scale=KM, time_scale=DAY, time_unit="[d]")
    if plane:
        plotting.plot_formation_planes(rel, ax=fig.add_subplot(1, 3, 3, projection="3d"), scale=KM)
    fig.suptitle(f"{name}: relative trajectories, inter-deputy distances, the plane of the deputies"); plt.tight_layout()

show("ETF")
show("SF", pairs=[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])
show("ISF", pairs=[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])
show("optimum ISF", pairs=[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])
show("UAF", pairs=[(0, 1), (1, 2), (2, 3)], plane=False)
show("successive pairs", pairs=[(0, 1), (1, 2), (3, 4), (4, 5), (0, 3)], plane=False)
pl = jaxff.formation_plane(metrics.relative[parts["SF"]])
print("SF plane inclination to x-y [deg] at 0, T/4, T/2, 3T/4:", np.round(np.degrees(np.asarray(pl.inclination[np.linspace(0, N - 1, 5).astype(int)[:-1]])), 1))""")
    md(f"""## 4. The α×β scans and Table {p["table"]}

A deputy at every (α, β) of the 10° grid (19 × 19 = 361 OPTICs solves and sampled propagations, chunked and
sharded over every local device), then σ, σ_req and max|ρ − ρ_req| over one period. The printed table is the thesis's;
at β = 90° the deputies at α and 180° − α are mirror images under the CR3BP symmetry about the chief's x–z-plane start,
so their statistics tie exactly and either choice is right.""")
    code(f"""PRINTED = {p["printed"]}
grid = np.radians(np.arange(0.0, 181.0, 10.0))
t = time.perf_counter()
scan = jaxff.formation_scan(chief, RHO, grid, grid, chunk=CHUNK, n_samples=N, progress=False)
print(f"19x19 scan: {{time.perf_counter() - t:.1f}} s incl. compilation on {{len(jax.local_devices())}} device(s); failed points: {{scan.n_failed}}")
print("beta:            ", " ".join(f"{{b:4d}}" for b in range(0, 181, 10)))
for stat, row in PRINTED.items():
    ours = np.rint(np.degrees(scan.best_alpha(stat))).astype(int)
    print(f"{{stat:9s}} jaxff  ", " ".join(f"{{a:4d}}" for a in ours))
    print(f"{{'':9s}} thesis ", " ".join(f"{{a:4d}}" for a in row), f"  ({{int(np.sum(ours == np.array(row)))}}/19 equal)")
fig, axs = plt.subplots(1, 3, figsize=(16, 4.2))
for ax, stat in zip(axs, ["sigma", "sigma_req", "max_dev"]):
    plotting.plot_scan_heatmap(scan, stat, ax=ax, scale=KM); ax.set_title(stat)
plt.tight_layout()
fig, ax = plt.subplots(figsize=(7, 4))
for stat in ["sigma", "sigma_req", "max_dev"]:
    ax.plot(np.degrees(grid), np.nanmin(getattr(scan, stat), axis=1) * KM, "o-", label=stat)
ax.set_xlabel("β [deg]"); ax.set_ylabel("minimum over α [km]"); ax.legend(); ax.set_title("Minimum deviation per β (Fig. 4-32 / 4-74)");""")
    code(f"""# ρ(t) for every α at β = 0 (Fig. 4-39 / 4-81): the relative distances of the scan's first row
row = jaxff.optics(chief, jaxff.formation_offset(RHO, grid, 0.0))
mrow = jaxff.formation_metrics(chief, row.state0, RHO, n_samples=N)
fig, ax = plt.subplots(figsize=(8, 4.5))
for k, a in enumerate(np.degrees(grid)):
    ax.plot(np.asarray(mrow.ts) * DAY, np.asarray(mrow.rho[k]) * KM, lw=2.5 if abs(a - round({p["opt"]}, -1)) < 1 else 0.7, label=f"{{a:.0f}}°" if k % 3 == 0 else None)
ax.set_xlabel("t [d]"); ax.set_ylabel("ρ [km]"); ax.legend(fontsize=7, ncol=4); ax.set_title("ρ(t) for α = 0…180°, β = 0");""")
    md(f"""### The 1° scan (Table {p["fine_table"]}, case 1)""")
    code(f"""fine_a = np.radians({p["fine"]})
fine_b = np.radians(np.arange(0.0, 11.0, 5.0 if FAST else 1.0))
fine = jaxff.formation_scan(chief, RHO, fine_a, fine_b, chunk=CHUNK, n_samples=N, progress=False)
for stat in ["sigma", "sigma_req", "max_dev"]:
    print(f"{{stat:9s}} best α per β [deg]:", np.rint(np.degrees(fine.best_alpha(stat))).astype(int), f" β = 0 refined: {{np.degrees(fine.refined_alpha(stat)):.2f}}")
i = int(np.argmin(fine.sigma_req[0]))
print(f"at the β = 0 σ_req optimum ρ stays within {{fine.rho_min[0, i] * KM:.3f}} – {{fine.rho_max[0, i] * KM:.3f}} km")
plotting.plot_scan_heatmap(fine, "sigma_req", scale=KM).set_title("σ_req, 1° grid");""")
    md(f"""## 5. The optimum by gradient descent

J(α) = {p["stat"]}/ρ_req at β = 0, differentiated through OPTICs by the implicit function theorem (one 3×3 solve with Φ_rv
at the converged deputy, not a derivative of the Newton iterations) and through the sampled propagation in forward mode.
optax's L-BFGS from α = 90°, compared with the 1° grid (thesis: {"α = 102–104°, 102.5° chosen" if point == "L1" else "α = 110–112°, 110.5° chosen"}).""")
    code(f"""STAT = "{p["stat"]}"
t = time.perf_counter()
opt = jaxff.optimise_alpha(chief, RHO, np.radians(90.0), 0.0, statistic=STAT, n_samples=N)
print(f"{{opt.steps}} steps, {{time.perf_counter() - t:.1f}} s incl. compilation: α* = {{np.degrees(opt.alpha):.3f}} deg, {{STAT}} = {{opt.value * 1e3:.2f}} m per km")
print(f"1° grid, parabola-refined: {{np.degrees(fine.refined_alpha(STAT)):.3f}} deg")
for a, j, g in opt.history:
    print(f"   α = {{np.degrees(a):8.3f}} deg   J = {{j:.6f}}   dJ/dα = {{g:+.4f}} /rad")
a0 = np.radians(95.0); h = 1e-3
j0, g0 = jaxff.formation_gradient(chief, RHO, a0, 0.0, statistic=STAT, n_samples=N)
fd = (float(jaxff.formation_gradient(chief, RHO, a0 + h, 0.0, statistic=STAT, n_samples=N)[0]) - float(jaxff.formation_gradient(chief, RHO, a0 - h, 0.0, statistic=STAT, n_samples=N)[0])) / (2 * h)
print(f"gradient check at 95°: implicit {{float(g0[0]):.6f}}, central difference {{fd:.6f}}")
fig, ax = plt.subplots(figsize=(7, 4))
ax.plot(np.degrees(fine.alphas), getattr(fine, STAT)[0] * KM, "o-", label="1° grid, β = 0")
ax.plot(np.degrees(opt.history[:, 0]), opt.history[:, 1], "rx--", label="L-BFGS iterates")
ax.set_xlabel("α [deg]"); ax.set_ylabel(f"{{STAT}} [km]"); ax.legend();""")
    md("""## 6. Beyond one period

OPTICs makes the relative position repeat after one period to its tolerance (1e-13 ≈ 1.5 cm). The halo's unstable
mode multiplies any error by |λ|max per period, so the formation leaves a ±20 % band within a few periods —
formation keeping is needed (the thesis designs for one period).""")
    code("""dd = jaxff.optics(chief, jaxff.formation_offset(RHO, jnp.asarray([opt.alpha]), 0.0))
drift = jaxff.formation_drift(chief, dd.state0, RHO, n_periods=3, samples_per_period=300 if FAST else 2000)
print(f"|λ|max = {drift.lambda_max:.1f}; return error after 1, 2, 3 periods: {np.round(drift.return_error[0] * KM * 1e3, 4)} m; growth {float(drift.growth[0]):.0f} per period")
print(f"ρ leaves ±20 % after {float(drift.exit_period[0]):.2f} periods ({float(drift.exit_time[0]) * DAY:.0f} d)")
fig, ax = plt.subplots(figsize=(8, 4))
ax.plot(np.asarray(drift.ts) * DAY, drift.rho[0] * KM); ax.axhspan(0.8, 1.2, color="g", alpha=0.1, label="±20 %")
ax.set_ylim(0, 3); ax.set_xlabel("t [d]"); ax.set_ylabel("ρ [km]"); ax.legend(); ax.set_title("Optimum deputy over three periods");""")
    nb = nbf.v4.new_notebook()
    nb.cells = cells
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbf.write(nb, p["file"])


for point, p in POINTS.items():
    build(point, p)
