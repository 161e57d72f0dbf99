"""Writes notebooks/02_three_body.ipynb (kept as a script so the notebook's source is
reviewable as Python). Run: python tools/make_notebook_02.py"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md("""# Chapter 2 — the three-body problem, the CR3BP and the libration points

Reproduces the figures and tables of thesis chapter 2 with jaxff:

* 2.1.4 the two three-body case studies (Fig. 2-2 to 2-18) and the ten integrals of motion;
* 2.3 libration points (Table 2.2), their eigenvalues (Tables 2.3, 2.4 — with the erratum) and Jacobi constants (Table 2.5);
* the planar force map (Fig. 2-20) and the zero-velocity curves at C_L1, C_L2, C_L3, C_L4 and 0.999998·C_L1 (Fig. 2-21 to 2-26);
* the trajectories of Fig. 2-27 to 2-30.

Set the environment variable `JAXFF_FAST=1` to run at reduced size (CI does).""")

code("""%matplotlib inline
import os
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff import plotting

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
N_GRID = 150 if FAST else 600        # zero-velocity / force-map grid size
N_PERIODS = 4 if FAST else 10        # three-body horizon in revolutions
sys = jaxff.SUN_EARTH_THESIS
mu = sys.mu
HOUR = sys.from_seconds(3600.0)""")

md("## 2.1.4.1 Case study I: equal masses on an equilateral triangle")
code("""case = jaxff.equal_masses_case(rounded=True)          # the thesis's printed 4-digit start
args = (case.G, case.masses)
ts = jnp.linspace(0.0, N_PERIODS * case.period, 200 * N_PERIODS)
rk4 = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, ts[-1], args, ts=ts, method="rk4", dt=2 * np.pi / 8766)
ada = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, ts[-1], args, ts=ts)

fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
short = ts <= 1.0 * case.period
plotting.plot_bodies(rk4.ys[short], ax=axes[0], title="Fig. 2-2: inertial frame, first revolution")
com_frame = jaxff.to_center_of_mass_frame(rk4.ys, case.masses)
plotting.plot_bodies(com_frame[short], ax=axes[1], title="Fig. 2-3: non-rotating CoM frame")
rot = jax.vmap(lambda y, t: jaxff.inertial_to_rotating(y, t, case.omega))(com_frame, ts)
plotting.plot_bodies(rot, ax=axes[2], title=f"rotating CoM frame, {N_PERIODS} revolutions")
plt.tight_layout()""")

code("""integ = lambda tr: np.asarray(jax.vmap(lambda t, y: jaxff.integrals_of_motion(t, y, case.G, case.masses).as_array())(ts, tr.ys))
I_rk4, I_ada = integ(rk4), integ(ada)
plotting.plot_integrals(ts, I_rk4)
plt.suptitle("Fig. 2-7 to 2-10: integrals of motion, RK4 dt = 1 h"); plt.tight_layout()
print("max drift, RK4 dt=1h :", np.abs(I_rk4 - I_rk4[0]).max())
print("max drift, Dopri8 1e-12:", np.abs(I_ada - I_ada[0]).max())""")

md("""The rounded start is slightly off the (unstable) Lagrange equilateral solution; after about
two to three revolutions the configuration breaks up into close encounters, and only then do
the RK4 integrals drift. The step-size study of Fig. 2-11 to 2-14 (dt = 5 h, 1 h, 6 min):""")
code("""fig, ax = plt.subplots(figsize=(7, 4))
for label, dt in (("5 h", 5 * 2 * np.pi / 8766), ("1 h", 2 * np.pi / 8766), ("6 min", 0.1 * 2 * np.pi / 8766)):
    tr = jaxff.propagate(jaxff.three_body_rhs, case.y0, 0.0, ts[-1], args, ts=ts, method="rk4", dt=dt)
    I = integ(tr)
    ax.semilogy(ts / case.period, np.abs(I[:, 3:6] - I[0, 3:6]).max(axis=1) + 1e-17, label=f"RK4 dt = {label}")
ax.semilogy(ts / case.period, np.abs(I_ada[:, 3:6] - I_ada[0, 3:6]).max(axis=1) + 1e-17, "k--", label="Dopri8, rtol 1e-12")
ax.set_xlabel("time [revolutions]"); ax.set_ylabel("|c2(t) − c2(0)| [-]"); ax.legend(); ax.set_title("Fig. 2-12/2-14: second linear-momentum integral")""")

md("## 2.1.4.2 Case study II: Sun – Earth/Moon barycentre – satellite")
code("""case2 = jaxff.sun_bary_satellite_case()
ts2 = jnp.linspace(0.0, case2.period, 2000)
tr2 = jaxff.propagate(jaxff.three_body_rhs, case2.y0, 0.0, case2.period, (case2.G, case2.masses), ts=ts2)
fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
plotting.plot_bodies(tr2.ys[:, :2], ax=axes[0], labels=("Sun", "Bary"), title="Fig. 2-15: Sun and Bary about the CoM")
axes[1].plot(tr2.ys[:, 0, 0], tr2.ys[:, 0, 1]); axes[1].set_title("Fig. 2-16: the Sun about the CoM"); axes[1].set_xlabel("x [-]"); axes[1].set_ylabel("y [-]")
sat_rot = jax.vmap(jaxff.inertial_to_rotating)(tr2.ys[:, 2], ts2)
bary_rot = jax.vmap(jaxff.inertial_to_rotating)(tr2.ys[:, 1], ts2)
rel = np.asarray(sat_rot - bary_rot) * sys.length_km
axes[2].plot(rel[:, 0], rel[:, 1]); axes[2].plot([0], [0], "bo"); axes[2].set_title("Fig. 2-17: satellite relative to the Bary (rotating)")
axes[2].set_xlabel("x [km]"); axes[2].set_ylabel("y [km]")
plt.tight_layout()
I2 = np.asarray(jax.vmap(lambda t, y: jaxff.integrals_of_motion(t, y, case2.G, case2.masses).as_array())(ts2, tr2.ys))
plotting.plot_integrals(ts2, I2); plt.suptitle("Fig. 2-18: integrals of motion"); plt.tight_layout()""")

md("## 2.3 Libration points — Table 2.2, Table 2.3 (corrected), Table 2.4, Table 2.5")
code("""L = np.asarray(jaxff.libration_points(mu))
thesis_x = [0.98998643221187, 1.01007474491390, -1.00000126667188, 0.499996959987480, 0.499996959987480]
print(f"{'pt':3} {'x (jaxff)':>20} {'x (Table 2.2)':>20} {'diff':>9} {'y':>18} {'C (jaxff)':>18}")
C = []
for i in range(5):
    c = float(jaxff.jacobi_constant(np.concatenate([L[i], np.zeros(3)]), mu)); C.append(c)
    print(f"L{i+1}  {L[i,0]:20.14f} {thesis_x[i]:20.14f} {L[i,0]-thesis_x[i]:9.1e} {L[i,1]:18.14f} {c:18.15f}")
print()
for p in range(1, 6):
    st = jaxff.libration_stability(mu, p)
    print(f"L{p}: eigenvalues", np.array2string(np.asarray(st.eigenvalues), precision=5), "->", st.kind, "(stable)" if st.stable else "(unstable)")
for p in (1, 2, 3):
    print(f"gamma(L{p}) = {float(jaxff.collinear_gamma(mu, p)):.6f}")""")

md("""**Erratum (Table 2.3).** The thesis prints γ = −1.9998 and eigenvalues ±1.4141, ±1.2670, ±2.3675i at L1
and γ = −1, ±1, ±0.7494, ±1.8872i at L3. The cubes in γ must be of the *distances* |x+μ|, |x−1+μ|;
with them L1 has γ = 4.0611 and ±2.5327, ±2.0865i, ±2.0152i, and L3 has a weak saddle ±0.00282 and
two frequencies ≈ 1. L2 (where the signed and absolute cubes agree) matches the thesis. See `docs/errata.md`.""")

md("## 2.3.1 Force map (Fig. 2-20)")
code("""x = np.linspace(-1.5, 1.5, N_GRID); y = np.linspace(-1.5, 1.5, N_GRID)
plotting.plot_force_map(mu, x, y)""")

md("## 2.4 Zero-velocity curves (Fig. 2-21 to 2-26)")
code("""fig, axes = plt.subplots(1, 2, figsize=(13, 5))
xg = np.linspace(-1.6, 1.6, N_GRID); yg = np.linspace(-1.6, 1.6, N_GRID)
plotting.plot_zero_velocity(mu, C[0], xg, yg, ax=axes[0], title="Fig. 2-21: C = C_L1, whole plane")
xz = np.linspace(0.985, 1.015, N_GRID); yz = np.linspace(-0.012, 0.012, N_GRID)
plotting.plot_zero_velocity(mu, C[0], xz, yz, ax=axes[1], title="Fig. 2-22: C = C_L1 near L1, Earth, L2")
plt.tight_layout()
fig, axes = plt.subplots(2, 2, figsize=(13, 10))
for ax, (c, name) in zip(axes.ravel(), ((C[1], "Fig. 2-23: C = C_L2"), (C[2], "Fig. 2-24: C = C_L3"),
                                        (C[3], "Fig. 2-25: C = C_L4"), (0.999998 * C[0], "Fig. 2-26: C = 0.999998 C_L1"))):
    grid = (xz, yz) if c > 3.0001 else (xg, yg)
    plotting.plot_zero_velocity(mu, c, *grid, ax=ax, title=name)
plt.tight_layout()""")

md("## Trajectories at chosen energies (Fig. 2-27 to 2-30)")
code("""ics = {
    "Fig. 2-27/28: C = C_L1, x0 = 0.985": [0.985, 0, 0, 0, 0.013302997062443, 0],
    "Fig. 2-29: C = C_L1, x0 = 0.992": [0.992, 0, 0, 0, 0.006569304054335, 0],
    "Fig. 2-30: C between C_L2 and C_L1": [0.991975555663567, 0, -0.001885662044598, 0, -0.010971356910053, 0],
}
fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
T_end = sys.from_days(365.25 if FAST else 3 * 365.25)
for ax, (name, ic) in zip(axes, ics.items()):
    ic = jnp.array(ic)
    tr = jaxff.propagate(jaxff.cr3bp_rhs, ic, 0.0, T_end, mu, ts=jnp.linspace(0, T_end, 3000), throw=False)
    ok = np.all(np.isfinite(np.asarray(tr.ys)), axis=1)
    plotting.plot_zero_velocity(mu, float(jaxff.jacobi_constant(ic, mu)), xz, yz, ax=ax, title=name)
    ax.plot(np.asarray(tr.ys)[ok, 0], np.asarray(tr.ys)[ok, 1], lw=0.7)
    ax.set_xlim(min(xz[0], np.asarray(tr.ys)[ok, 0].min()), max(xz[-1], np.asarray(tr.ys)[ok, 0].max()))
    ax.set_ylim(min(yz[0], np.asarray(tr.ys)[ok, 1].min()), max(yz[-1], np.asarray(tr.ys)[ok, 1].max()))
    print(name, " C =", float(jaxff.jacobi_constant(ic, mu)))
plt.tight_layout()""")

nb = nbf.v4.new_notebook(
    cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}}
)
nbf.write(nb, "notebooks/02_three_body.ipynb")
