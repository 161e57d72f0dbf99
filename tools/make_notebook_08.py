"""Writes notebooks/08_leo_formation.ipynb (thesis ch 6-8, App C, E, F).
Run: python tools/make_notebook_08.py, then python tools/run_notebook.py notebooks/08_leo_formation.ipynb"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md("""# Chapter 8 — LEO formation flight: PCO, GROM and OPTICs

Reproduces thesis chapter 8 (Tables 8.2 to 8.5, Figures 8-1 to 8-42) with `jaxff.leo`:

1. the chief of Table 8.1 and the **rank problem** of the one-period return (why plain Newton is ill-posed);
2. phase 90° (8.1): PCO, GROM and OPTICs YZ / XZ, with and without J2 — Table 8.2;
3. phases 60°, 30°, 0° (8.2 to 8.4): Tables 8.3 to 8.5 with the OPTICs velocities the shared thesis withholds,
   30- and 90-orbit flights;
4. an arbitrary phase over 150 orbits (8.5);
5. formation keeping by energy matching (8.6, App F): ΔV per orbit and totals;
6. how good the thesis's J2 relative model (App E) is against two absolute J2 orbits.

Relative states are LVLH (x radial, y along-track, z cross-track); tables in m and m/s, figures in km.
The reference dynamics (`model="nonlinear"`) integrates chief and deputy in ECI with two-body + J2 gravity.
Set `JAXFF_FAST=1` for reduced size (CI).""")

code("""%matplotlib inline
import os, time, math
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib.pyplot as plt
from jaxff import leo, plotting
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
SPO = 20 if FAST else 60                       # samples per orbit
ORB30, ORB90, ORB150 = (6, 12, 12) if FAST else (30, 90, 150)

chief = leo.ChiefOrbit.from_degrees(7092.0, 0.0, 70.0, 45.0, 0.0, 0.0)   # Table 8.1
T, n = float(chief.period), float(chief.n)
print(f"Table 8.1 chief: altitude {7092 - 6378.137:.3f} km, T = {T / 60:.2f} min, n = {n:.6e} rad/s")

def fly(s0, orbits, j2=True, model="nonlinear"):
    ts = jnp.linspace(0.0, orbits * T, orbits * SPO + 1)
    return leo.propagate_relative(chief, s0, orbits, j2=j2, ts=ts, model=model)

def rho_plot(ax, runs, title):
    plotting.plot_leo_rho(runs, ax=ax, period=T, title=title)

def projections(runs, title):
    plotting.plot_leo_projections(runs, title=title); plt.show()

def drift(tr):
    r = np.asarray(tr.rho)
    return r[-SPO - 1:].max() - r[:SPO + 1].max()

M, MS = 1e3, 1e3   # km -> m, km/s -> m/s""")

md("""## The rank problem

In Clohessy–Wiltshire motion, after exactly one period x and z return whatever the initial velocity, and
y(T) − y₀ = −(6n x₀ + 3ẏ₀)T: the Jacobian Φ_rv(T) = ∂ρ(T)/∂ρ̇₀ has rank one, with the single singular value 3T.
Nonlinearity and J2 lift the two zero singular values only slightly. A plain Newton step (the thesis's eq. 7-24) then spends
large velocity changes on the tiny, physically meaningless part of the return error. `leo.optics` takes minimum-norm steps
(truncated SVD, `rcond=1e-2`): it solves the well-determined direction and keeps the rest at the CW guess.""")

code("""pos = jnp.array([-0.5, 0.0, 1.0])
print(f"3T = {3 * T:.1f} s")
for j2 in (False, True):
    d = leo.optics(chief, pos, j2=j2)
    full = leo.optics(chief, pos, j2=j2, rcond=0.0, throw=False)
    print(f"J2={j2!s:5}: singular values {np.asarray(d.singular_values)} s, rank solved {int(d.rank)}, "
          f"ẏ0 = {float(d.state0[4]) * MS:.6f} m/s, return error {float(d.residual) * M:.2e} m "
          f"(controllable {float(d.controllable_residual) * M:.1e} m), {int(d.iterations)} iterations")
    print(f"           full Newton (rcond=0): velocity {np.asarray(full.state0[3:]) * MS} m/s, return error {float(full.residual) * M:.1e} m")""")

md("""## 8.1 Phase 90°

PCO by eq. 7-14 to 7-21: the deputy's mean elements, both satellites on the mean-element J2 propagator (App D), the relative
state by eq. 6-10. GROM by eq. 7-28 to 7-30 (A_y = 0, A_z = ρ, ψ chosen so that z₀ = ρ). OPTICs YZ at (−500, 0, 1000) m from the
CW guess ẋ₀ = ż₀ = 0; OPTICs XZ at (0, 0, 1000) m from ẋ₀ = n z₀.""")

code("""PHI = math.radians(90)
pco90 = leo.pco_initial_conditions(chief, 1.0, PHI)
grom90 = leo.grom_initial_conditions(chief, 0.0, 1.0, -PHI)
yz90 = leo.optics(chief, jnp.array([-0.5, 0.0, 1.0]))
xz_pos = jnp.array([0.0, 0.0, 1.0])
xz90 = leo.optics(chief, xz_pos, velocity_guess=leo.cw_velocity_guess(chief, xz_pos, "xz"))
thesis_82 = dict(PCO=[-500.0705, -0.021394, 999.9611, 8.38e-06, 1.0567, -4.38e-05], OPTICS_YZ=[-499.9978, 0, 1000, 0, 1.057, 0])
rows = ["x0 [m]", "y0 [m]", "z0 [m]", "ẋ0 [m/s]", "ẏ0 [m/s]", "ż0 [m/s]"]
print("Table 8.2 (phase 90°)      thesis PCO     jaxff PCO   thesis OPTICs-YZ  jaxff OPTICs-YZ  jaxff OPTICs-XZ")
for k, name in enumerate(rows):
    print(f"{name:10} {thesis_82['PCO'][k]:>20.6g} {float(pco90[k]) * M:>13.6g} {thesis_82['OPTICS_YZ'][k]:>17.6g} "
          f"{float(yz90.state0[k]) * M:>16.6g} {float(xz90.state0[k]) * M:>16.6g}")""")

code("""fig, axs = plt.subplots(2, 2, figsize=(12, 8))
rho_plot(axs[0, 0], [("PCO", fly(pco90, ORB30, j2=False)), ("GROM", fly(grom90, ORB30, j2=False))], "Fig. 8-1/8-5: no J2")
rho_plot(axs[0, 1], [("PCO", fly(pco90, ORB30)), ("GROM", fly(grom90, ORB30))], "Fig. 8-3/8-7: with J2")
rho_plot(axs[1, 0], [("PCO", fly(pco90, ORB30)), ("OPTICs YZ", fly(yz90.state0, ORB30))], "Fig. 8-9: PCO vs OPTICs YZ, J2")
rho_plot(axs[1, 1], [("PCO", fly(pco90, ORB30)), ("OPTICs XZ", fly(xz90.state0, ORB30))], "Fig. 8-11: PCO vs OPTICs XZ, J2")
fig.tight_layout(); plt.show()
projections([("PCO", fly(pco90, ORB30)), ("OPTICs YZ", fly(yz90.state0, ORB30)), ("OPTICs XZ", fly(xz90.state0, ORB30))],
            "Fig. 8-4/8-10/8-12: projections, phase 90°, J2")""")

md("""## 8.2 to 8.4 Phases 60°, 30° and 0°

The OPTICs positions are the thesis's (Tables 8.3 to 8.5); their velocities are computed here (the shared thesis withholds them).
"Pure" OPTICs takes the PCO position unchanged.""")

code("""CASES = {
    60: dict(thesis_pco=[-434.7454, -500.0303, 865.9962, -0.26419, 0.91622, 0.5276],
             yz=[-0.4330108, -0.5, 0.8660254], xz=[0.0, 0.4330127, 0.8660254]),
    30: dict(thesis_pco=[-252.9385, -866.0593, 499.9394, -0.45757, 0.53016, 0.91382],
             yz=[0.2165054, 0.8660254, 0.4330127], xz=[0.0, 0.8660254, 0.4330127]),
    0: dict(thesis_pco=[0.0, 1000.0, 0.0, 0.52832, 0.0, 1.0551], yz=[0.25, 1.0, 0.5], xz=[0.0, 1.0, 0.5]),
}
def thesis_da(phase):   # erratum E17: the δa that Tables 8.3/8.4 contain (empirical fit)
    return -(16 / 3) * float(chief.j2 * chief.r_earth / chief.a) * math.sin(2 * float(chief.i)) * math.cos(math.radians(phase))

designs = {}
for phase, c in CASES.items():
    pco = leo.pco_initial_conditions(chief, 1.0, math.radians(phase))
    pco_fit = leo.pco_initial_conditions(chief, 1.0, math.radians(phase), delta_a=thesis_da(phase))
    pure = leo.optics(chief, pco[:3], velocity_guess=jnp.zeros(3))
    yz = leo.optics(chief, jnp.array(c["yz"]))
    xzp = jnp.array(c["xz"])
    xz = leo.optics(chief, xzp, velocity_guess=leo.cw_velocity_guess(chief, xzp, "xz"))
    designs[phase] = dict(pco=pco, pure=pure.state0, yz=yz.state0, xz=xz.state0)
    print(f"Table 8.{ {60: 3, 30: 4, 0: 5}[phase] } (phase {phase}°)  thesis PCO   jaxff PCO  PCO δa(E17)   jaxff pure   jaxff OPTICs-YZ   jaxff OPTICs-XZ")
    for k, name in enumerate(rows):
        print(f"  {name:10} {c['thesis_pco'][k]:>12.6g} {float(pco[k]) * M:>11.6g} {float(pco_fit[k]) * M:>12.6g} {float(pure.state0[k]) * M:>12.6g} "
              f"{float(yz.state0[k]) * M:>16.6g} {float(xz.state0[k]) * M:>16.6g}")
    print(f"  OPTICs residuals [m]: pure {float(pure.residual) * M:.2e}, YZ {float(yz.residual) * M:.2e}, XZ {float(xz.residual) * M:.2e}")""")

md("""Compared with the thesis's PCO columns: y₀ and z₀ agree to ≤ 0.07 m, ẋ₀ and ż₀ to ≤ 2e-5 m/s at every phase, and at 90° x₀ and
ẏ₀ agree too. At 60° and 30°, x₀ and ẏ₀ differ by an offset that is exactly a semi-major-axis difference of the thesis's
deputy (δa ≈ −3.33 cos α m, with ẏ₀ shifted by −(3/2) n δa) that eq. 7-16 to 7-21 do not contain. With the empirical
δa = −(16/3) J2 (R/a) sin 2i ρ cos α (column "PCO δa(E17)") every component agrees to ≤ 0.073 m and ≤ 4.2e-5 m/s.
Table 8.5's PCO column is the mirror in-plane sense, and does not carry that δa (docs/errata.md E17).""")

code("""for phase in (60, 30, 0):
    d = designs[phase]
    fig, axs = plt.subplots(1, 3, figsize=(15, 3.8))
    rho_plot(axs[0], [("PCO", fly(d["pco"], ORB30, j2=False)), ("OPTICs YZ", fly(d["yz"], ORB30, j2=False))], f"{phase}°: PCO/OPTICs YZ, no J2")
    rho_plot(axs[1], [("PCO", fly(d["pco"], ORB30)), ("pure", fly(d["pure"], ORB30)), ("OPTICs YZ", fly(d["yz"], ORB30))], f"{phase}°: with J2")
    rho_plot(axs[2], [("PCO", fly(d["pco"], ORB30)), ("OPTICs XZ", fly(d["xz"], ORB30))], f"{phase}°: PCO/OPTICs XZ, J2")
    fig.tight_layout(); plt.show()
projections([("PCO", fly(designs[30]["pco"], ORB30)), ("OPTICs XZ", fly(designs[30]["xz"], ORB30))], "Fig. 8-23: projections, phase 30°, J2")""")

md("""### Long-term flights (Figures 8-17, 8-24, 8-29): 90 orbits with J2

Drift = max ρ over the last orbit − max ρ over the first.""")

code("""fig, axs = plt.subplots(1, 3, figsize=(15, 3.8))
for ax, (phase, key) in zip(axs, [(60, "yz"), (30, "xz"), (0, "xz")]):
    d = designs[phase]
    a, b = fly(d["pco"], ORB90), fly(d[key], ORB90)
    rho_plot(ax, [("PCO", a), (f"OPTICs {key.upper()}", b)], f"{phase}°, {ORB90} orbits, J2")
    print(f"phase {phase}°: drift over {ORB90} orbits — PCO {drift(a):+.3f} km, OPTICs {key.upper()} {drift(b):+.3f} km; "
          f"OPTICs ρ range {float(b.rho.min()):.3f}–{float(b.rho.max()):.3f} km")
fig.tight_layout(); plt.show()""")

md("""## 8.5 An arbitrary phase (75°) over 150 orbits

Table 8.6 is empty in the thesis. Here: PCO, pure OPTICs (the PCO position) and OPTICs XZ (x₀ = 0) at 75°.""")

code("""ph = math.radians(75)
pco75 = leo.pco_initial_conditions(chief, 1.0, ph)
pure75 = leo.optics(chief, pco75[:3], velocity_guess=jnp.zeros(3))
p = jnp.array([0.0, -math.cos(ph), math.sin(ph)])
xz75 = leo.optics(chief, p, velocity_guess=leo.cw_velocity_guess(chief, p, "xz"))
runs = [("PCO", fly(pco75, ORB150)), ("pure OPTICs", fly(pure75.state0, ORB150)), ("OPTICs XZ", fly(xz75.state0, ORB150))]
fig, ax = plt.subplots(figsize=(10, 4)); rho_plot(ax, runs, f"Fig. 8-34: {ORB150} orbits, 75°, J2"); plt.show()
for label, tr in runs:
    print(f"{label:12}: drift {drift(tr):+.3f} km, ρ {float(tr.rho.min()):.3f}–{float(tr.rho.max()):.3f} km")""")

md("""## 8.6 Formation keeping and ΔV budgets (App F)

Once per orbit the deputy's inertial velocity is rescaled so that its Keplerian energy equals the chief's (eq. A-69 to A-71,
the + root). Phase 30°, PCO vs OPTICs XZ, 30 orbits. Thesis: 0.0402 m/s (PCO) and 0.02465 m/s (OPTICs XZ) in total,
OPTICs/PCO ≈ 0.6; peak per-firing ratio PCO/OPTICs ≈ 5 to 10.""")

code("""keep = {}
for label, s0 in (("PCO", designs[30]["pco"]), ("OPTICs XZ", designs[30]["xz"])):
    on = leo.formation_keeping(chief, s0, ORB30, samples_per_orbit=SPO)
    off = leo.formation_keeping(chief, s0, ORB30, samples_per_orbit=SPO, correct=False)
    keep[label] = (on, off)
    print(f"{label:10}: total ΔV {float(on.total_dv) * MS:.5f} m/s, max {float(on.dv_norm.max()) * MS:.2e} m/s, "
          f"median {float(jnp.median(on.dv_norm)) * MS:.2e} m/s; ρ corrected {float(on.rho.min()):.3f}–{float(on.rho.max()):.3f} km, "
          f"uncorrected {float(off.rho.min()):.3f}–{float(off.rho.max()):.3f} km")
ratio = float(keep["OPTICs XZ"][0].total_dv / keep["PCO"][0].total_dv)
peak = float(keep["PCO"][0].dv_norm.max() / keep["OPTICs XZ"][0].dv_norm.max())
print(f"total ΔV ratio OPTICs/PCO = {ratio:.3f} (thesis 0.02465/0.0402 = {0.02465 / 0.0402:.3f}); peak ratio PCO/OPTICs = {peak:.1f} (thesis 5-10)")

fig, axs = plt.subplots(1, 3, figsize=(15, 3.8))
k = np.arange(1, ORB30 + 1)
for label, (on, off) in keep.items():
    axs[0].semilogy(k, np.asarray(on.dv_norm) * MS, "o-", ms=3, label=label)
axs[0].set_xlabel("firing (end of orbit)"); axs[0].set_ylabel("|ΔV| [m/s]"); axs[0].set_title("Fig. 8-35/8-36: ΔV per orbit"); axs[0].legend(); axs[0].grid(alpha=0.3)
for ax, label in zip(axs[1:], keep):
    on, off = keep[label]
    ax.plot(np.asarray(off.ts) / T, np.asarray(off.rho), lw=1, label="uncorrected")
    ax.plot(np.asarray(on.ts) / T, np.asarray(on.rho), lw=1, label="corrected every orbit")
    ax.set_xlabel("chief orbits"); ax.set_ylabel("ρ [km]"); ax.set_title(f"Fig. 8-37/8-40: {label}"); ax.legend(); ax.grid(alpha=0.3)
fig.tight_layout(); plt.show()""")

md("""## The thesis's J2 relative model (App E) against the reference

The thesis integrates eq. A-62 (eq. 6-9 with the Ω̇ frame terms) plus the linearised differential J2 acceleration of eq. A-66,
with the chief on its mean-element orbit. Without J2 that model is exact. With J2 it is **linearly unstable**: the
mean-element chief (θ̇ and Ω̇ with the J2 secular rates) is not a solution of the Keplerian gravity difference it is paired
with, and the error grows by e every few orbits. Keeping the chief Keplerian and adding only eq. A-66 (`model="linear_j2"`)
stays bounded.""")

code("""s0 = designs[30]["xz"]
ref, th, lj = fly(s0, ORB30), fly(s0, ORB30, model="thesis"), fly(s0, ORB30, model="linear_j2")
nj_ref, nj_th = fly(s0, ORB30, j2=False), fly(s0, ORB30, j2=False, model="thesis")
dist = lambda a, b: np.linalg.norm(np.asarray(a.states[:, :3] - b.states[:, :3]), axis=1)
err, err_lin, err0 = dist(ref, th), dist(ref, lj), dist(nj_ref, nj_th)
fig, ax = plt.subplots(figsize=(9, 3.5))
for e, label in ((err, "thesis model (A-62 + A-66), J2"), (err_lin, "Keplerian chief + A-66, J2"), (err0, "eq. 6-9, no J2")):
    ax.semilogy(np.asarray(ref.ts) / T, e * M + 1e-9, label=label)
ax.set_xlabel("chief orbits"); ax.set_ylabel("|Δρ| model − reference [m]"); ax.legend(); ax.grid(alpha=0.3); plt.show()
print(f"after {ORB30} orbits: thesis model {err[-1] * M:.3g} m, Keplerian chief + A-66 {err_lin.max() * M:.3g} m (max), "
      f"no J2 {err0[-1] * M:.2e} m")""")

md("""## Summary

| quantity | thesis | jaxff |
|---|---|---|
| Table 8.2 PCO x₀, y₀, z₀ [m] | −500.0705, −0.0214, 999.9611 | printed above (−500.0705, 0.051, 999.930) |
| Table 8.2 PCO ẏ₀ [m/s] | 1.0567 | 1.05674 |
| OPTICs YZ ẏ₀ at (−500, 0, 1000) m [m/s] | 1.057 | 1.05704 without J2, 1.05820 with J2 |
| σ₁ of Φ_rv(T), CW prediction 3T | — | 3T to 1e-4; σ₂/σ₁ ≈ 4e-4 with J2, 1e-13 without |
| 90-orbit drift at 30°, PCO vs OPTICs XZ | PCO diverges, OPTICs XZ bounded 0.5–1 km | printed above |
| 30-orbit ΔV ratio OPTICs/PCO | ≈ 0.6 | printed above |

The velocities of Tables 8.3 to 8.5 withheld in the shared thesis are the jaxff columns above.""")

nb = nbf.v4.new_notebook()
nb["cells"] = cells
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "notebooks/08_leo_formation.ipynb")
print("wrote notebooks/08_leo_formation.ipynb")
