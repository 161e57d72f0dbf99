"""Writes notebooks/03_halo_orbits.ipynb (kept as a script so the notebook's source is
reviewable as Python). Run: python tools/make_notebook_03.py, then execute it:
jupyter nbconvert --to notebook --execute --inplace notebooks/03_halo_orbits.ipynb"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md("""# Chapter 3.2 — halo and Lyapunov orbits: correction, stability, families, manifolds

Reproduces thesis 3.2 (Fig. 3-4 to 3-26, Tables 3.3 to 3.5) and App G with jaxff:

* the symmetric correction of 3.2.2 (method 1, x or z fixed; method 2, first y = 0 crossing) at L1 and L2;
* the divergence after ~2.5 periods (Fig. 3-6, 3-18) and the monodromy eigenvalues (Table 3.4, and the withheld L2 values of 3.2.4.1);
* stable and unstable manifolds (Fig. 3-7);
* the L1 family towards the Earth (Fig. 3-8 to 3-11), the Lyapunov family and its halo bifurcation (Fig. 3-12 to 3-14);
* the L2 families in z (Fig. 3-19 to 3-26);
* Richardson's third-order halo as a first guess (with his A_z = 110 000 km example) and a Poincaré map (App G).

Set `JAXFF_FAST=1` to run at reduced size (CI does).""")

code("""%matplotlib inline
import os
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff import plotting

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
N_FAM = 8 if FAST else 40            # members per family
N_S = 300 if FAST else 1000          # samples per plotted orbit
sys = jaxff.SUN_EARTH_THESIS
mu = sys.mu
KM, DAY = sys.length_km, sys.time_s / 86400.0
KMS = sys.length_km / sys.time_s     # nondimensional velocity → km/s
L = np.asarray(jaxff.libration_points(mu))

def orbit_states(state0, t1, n=N_S):
    ts = jnp.linspace(0.0, t1, n)
    return np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, state0, 0.0, t1, mu, ts=ts).ys)""")

md("""## 3.2.3.1 Halo orbit near L1 — Newton iterations (Fig. 3-4, 3-5, Table 3.3)

The thesis's guess (from a Poincaré-map fixed point) with x fixed; unknowns (z, ẏ, τ), residual (ẋ, ż, y) at τ.
The Jacobian D_f is `jax.jacfwd` of the residual through the diffrax solve. Each iterate is re-run with
`max_iter = k` to draw it (the solver is compiled once: `max_iter` is data).""")
code("""guess_l1 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
halo = jaxff.correct_halo(mu, guess_l1, 1.53, fix="x")
iterates = [jaxff.correct_halo(mu, guess_l1, 1.53, fix="x", max_iter=k, throw=False) for k in range(int(halo.iterations) + 1)]

fig, ax = plt.subplots(1, 2, figsize=(13, 4.5))
for k, it in enumerate(iterates):
    ys = orbit_states(it.state0, it.period / 2, 200)
    ax[0].plot(ys[:, 0] * KM, ys[:, 1] * KM, lw=0.8, label=f"step {k}")
    ax[1].semilogy(k, max(float(it.residual), 1e-17), "ko")
ax[0].axhline(0, color="k", lw=0.5); ax[0].legend(fontsize=7); ax[0].set_xlabel("x [km]"); ax[0].set_ylabel("y [km]")
ax[0].set_title("Fig. 3-4: half-period arcs at each Newton step")
ax[1].set_xlabel("Newton step"); ax[1].set_ylabel("max |(ẋ, ż, y)(τ)|"); ax[1].set_title("quadratic convergence")
plt.tight_layout()

print(f"converged in {int(halo.iterations)} iterations (thesis: 8), residual {float(halo.residual):.1e}")
print("Table 3.3          thesis                 jaxff                   diff")
for name, i, th in [("z0", 2, -0.001543996135220), ("ydot0", 4, -0.010527737547337)]:
    print(f"  {name:6s} {th: .15f}  {float(halo.state0[i]): .15f}  {float(halo.state0[i]) - th: .1e}")
print(f"  T = {float(halo.period):.10f} = {float(halo.period) * DAY:.2f} days")""")

code("""axes = plotting.plot_projections(orbit_states(guess_l1, 2 * 1.53), system=sys, label="1st trajectory (guess)")
plotting.plot_projections(orbit_states(halo.state0, halo.period), axes=axes, system=sys, label="2nd trajectory (corrected)")
axes[0].legend(); plt.suptitle("Fig. 3-5: trajectories from the guessed and the corrected X0"); plt.tight_layout()""")

md("""### Method 2 — first y = 0 crossing, minimum-norm update (eq. 3-24)

No period guess: the crossing time is located on the trajectory and differentiated as an implicit
function. With Q⁻¹ = diag(0, 1, 1) (x frozen) it lands on the method-1 orbit; with Q = I it takes the
minimum-norm step to a neighbouring member.""")
code("""m2_frozen = jaxff.correct_halo_crossing(mu, guess_l1, weights=jnp.array([0.0, 1.0, 1.0]))
m2 = jaxff.correct_halo_crossing(mu, guess_l1)
print("method 2, x frozen:", np.asarray(m2_frozen.state0)[[0, 2, 4]], " |diff to method 1| =",
      float(jnp.max(jnp.abs(m2_frozen.state0 - halo.state0))))
print("method 2, Q = I   :", np.asarray(m2.state0)[[0, 2, 4]], f" T = {float(m2.period):.8f}, {int(m2.iterations)} iterations")""")

md("""## Divergence after ~2.5 periods (Fig. 3-6)

The orbit is periodic to ~1e-13, but its unstable eigenvalue is ≈ 1594 per period, so any error grows by
that factor every ~177 days. The deviation from the periodic orbit (compared with itself shifted by one
period) crosses 1 000 km around 2.5 periods, as the thesis observes.""")
code("""n_per = 3
ys3 = orbit_states(halo.state0, n_per * halo.period, 3 * N_S)
ts3 = np.linspace(0, n_per * float(halo.period), 3 * N_S)
one = orbit_states(halo.state0, halo.period, N_S)
# deviation from the first period, sampled at the same phase
phase = np.mod(ts3, float(halo.period))
ref = np.stack([np.interp(phase, np.linspace(0, float(halo.period), N_S), one[:, i]) for i in range(3)], 1)
dev = np.linalg.norm(ys3[:, :3] - ref, axis=1) * KM
fig, ax = plt.subplots(1, 2, figsize=(13, 4.5))
ax[0].plot(ys3[:, 0] * KM, ys3[:, 1] * KM, lw=0.6); ax[0].set_title("Fig. 3-6: three periods, undisturbed")
ax[0].set_xlabel("x [km]"); ax[0].set_ylabel("y [km]")
ax[1].semilogy(ts3 / float(halo.period), np.maximum(dev, 1e-6)); ax[1].set_xlabel("t / T"); ax[1].set_ylabel("deviation [km]")
ax[1].axhline(1000, color="r", lw=0.5)
plt.tight_layout()
print("deviation first exceeds 1000 km at t/T =", ts3[np.argmax(dev > 1000)] / float(halo.period))""")

md("## 3.2.3.2 Stability — monodromy eigenvalues (Table 3.4)")
code("""eig = np.asarray(jaxff.monodromy_eigenvalues(halo))
nu = np.asarray(jaxff.stability_indices(halo))
M = np.asarray(jaxff.monodromy(halo))
print("eigenvalues (reciprocal pairs):"); [print("  ", e) for e in eig]
print("thesis: 1593.639, 0.000627494557, 0.980248301428 ± 0.197770744924i, 1, 1")
print("|ν| =", np.abs(nu), " (thesis 796.82, 1, 0.980248)")
print("det M − 1 =", np.linalg.det(M) - 1, ";  λ1·λ2 − 1 =", (eig[0] * eig[1]).real - 1)""")

md("""## Stable and unstable manifolds (Fig. 3-7)

Seeds at N points of the orbit, offset by ε = 1e-6 (150 km) along Φ(tᵢ, 0)v, integrated forward
(unstable) and backward (stable) as one `vmap` batch.""")
code("""n_pts = 16 if FAST else 60
wu = jaxff.manifold(halo, kind="unstable", n_points=n_pts, eps=1e-6, t_final=6.0, n_samples=300)
ws = jaxff.manifold(halo, kind="stable", n_points=n_pts, eps=1e-6, t_final=6.0, n_samples=300)
fig, ax = plt.subplots(1, 2, figsize=(13, 5))
for a, dims in zip(ax, [(0, 1), (0, 2)]):
    plotting.plot_manifold(wu, ax=a, dims=dims, system=sys)
    plotting.plot_manifold(ws, ax=a, dims=dims, system=sys)
    a.plot(one[:, dims[0]] * KM, one[:, dims[1]] * KM, "k", lw=1.5)
    a.plot([(1 - mu) * KM], [0], "bo")
    a.set_xlabel("xyz"[dims[0]] + " [km]"); a.set_ylabel("xyz"[dims[1]] + " [km]")
ax[0].set_title("Fig. 3-7: unstable (red) and stable (green) manifolds, L1 halo")
plt.tight_layout()""")

md("""## 3.2.3.3 The L1 family towards the Earth (Fig. 3-8 to 3-11)

Natural-parameter continuation, x stepped by 2e-5 (≈ 2 992 km), each member corrected from the previous one;
all members in one compiled `lax.scan`. Properties of all members are computed batched.""")
code("""fam = jaxff.continue_natural(halo, parameter="x", step=2e-5, n_members=N_FAM)
pr = jaxff.family_properties(fam)
print("all converged:", bool(jnp.all(fam.converged)), "; iterations per member:", np.asarray(fam.iterations))
ax = plotting.plot_orbit_3d(orbit_states(fam.state0[0], fam.period[0]), system=sys)
for i in range(1, len(fam), max(1, len(fam) // 10)):
    plotting.plot_orbit_3d(orbit_states(fam.state0[i], fam.period[i]), ax=ax, system=sys)
ax.set_title("Fig. 3-8: halo family of L1 (x towards the Earth)")
x_km = np.asarray(fam.state0[:, 0]) * KM
plotting.plot_eigenvalue_moduli(x_km, pr, xlabel="x0 [km]")
plt.suptitle("Fig. 3-9 / 3-10: eigenvalue moduli along the family"); plt.tight_layout()
fig, ax = plt.subplots(1, 2, figsize=(13, 4))
ax[0].plot(x_km, np.abs(np.asarray(fam.state0[:, 4])) * KMS, ".-"); ax[0].set_ylabel("|ẏ0| [km/s]")
ax[1].plot(x_km, pr.period * DAY, ".-"); ax[1].set_ylabel("period [days]")
for a in ax: a.set_xlabel("x0 [km]")
plt.suptitle("Fig. 3-11: velocity and period along the family"); plt.tight_layout()""")

md("""### Larger steps, and the Lyapunov → halo switch (Fig. 3-12 to 3-14)

The thesis steps x by 1e-4 and loses the halo after 10 steps: its Newton lands on planar Lyapunov orbits.
jaxff's Newton (with step halving when a step does not reduce the residual) keeps the halo family at this
step. The halo/Lyapunov relation the thesis saw is the **bifurcation**: along the planar Lyapunov family
a vertical stability index crosses +1 at A_x ≈ 208 000 km, and the halo family branches off there.
`family_properties` flags it; a small z at the flagged member, corrected with z fixed, is a halo.""")
code("""big = jaxff.continue_natural(halo, parameter="x", step=1e-4, n_members=N_FAM if FAST else 12)
print("step 1e-4 — all converged:", bool(jnp.all(big.converged)), "; min |z0| =", float(jnp.min(jnp.abs(big.state0[:, 2]))))
s0, T0 = jaxff.richardson_lyapunov(mu, 1, 1.15e-3 if FAST else 1.0e-3)
lyap0 = jaxff.correct_lyapunov(mu, s0, T0 / 2)
lyap = jaxff.continue_natural(lyap0, step=-5e-5, n_members=N_FAM if FAST else 30, predictor="secant")
lp = jaxff.family_properties(lyap)
print("bifurcations (member, pair):", lp.bifurcations.tolist())
ib = int(lp.bifurcations[0, 0]) + 1
branch = jaxff.continue_natural(
    jaxff.correct_halo(mu, lyap.state0[ib].at[2].set(2e-4), lyap.period[ib] / 2, fix="z"), parameter="z", step=2e-4,
    n_members=N_FAM if FAST else 12)
bp = jaxff.family_properties(branch)
fig, ax = plt.subplots(1, 3, figsize=(16, 4.5))
for i in range(0, len(lyap), 2):
    y = orbit_states(lyap.state0[i], lyap.period[i], 300); ax[0].plot(y[:, 0] * KM, y[:, 1] * KM, "b", lw=0.5)
for i in range(len(branch)):
    y = orbit_states(branch.state0[i], branch.period[i], 300); ax[0].plot(y[:, 0] * KM, y[:, 1] * KM, "r", lw=0.5)
ax[0].set_title("Fig. 3-12: Lyapunov (blue) and branching halo (red) orbits"); ax[0].set_xlabel("x [km]"); ax[0].set_ylabel("y [km]")
nus = np.sort(lp.stability_indices.real, axis=1)
ax[1].plot(lp.ax * KM, nus[:, 0], "b.-", label="vertical ν (Lyapunov)"); ax[1].axhline(1, color="k", lw=0.5)
ax[1].set_xlabel("A_x [km]"); ax[1].set_ylabel("ν"); ax[1].legend(); ax[1].set_title("Fig. 3-13: the index that crosses +1")
ax[2].plot(lp.ax * KM, lp.period * DAY, "b.-", label="Lyapunov"); ax[2].plot(bp.ax * KM, bp.period * DAY, "r.-", label="halo")
ax[2].set_xlabel("A_x [km]"); ax[2].set_ylabel("period [days]"); ax[2].legend(); ax[2].set_title("Fig. 3-13/3-14: period, amplitude")
plt.tight_layout()
print(f"bifurcation between A_x = {lp.ax[ib - 1] * KM:.0f} and {lp.ax[ib] * KM:.0f} km")""")

md("""## 3.2.4.1 Halo orbit near L2 (Fig. 3-15 to 3-18, Table 3.5)

With x fixed, the thesis's L2 guess converges to a planar **Lyapunov** orbit (Fig. 3-16, z → 0). With z fixed
at 0.002 (eq. 3-27) it converges to the halo; the thesis withholds the numbers of Table 3.5 — here they are.""")
code("""guess_l2 = jnp.array([1.00842815565444, 0.0, 0.002, 0.0, 0.009810393065200, 0.0])
x_fixed = jaxff.correct_halo(mu, guess_l2, 1.5, fix="x")
print("x fixed → z0 =", float(x_fixed.state0[2]), "(a Lyapunov orbit)")
halo2 = jaxff.correct_halo(mu, guess_l2, 1.5, fix="z")
it2 = [jaxff.correct_halo(mu, guess_l2, 1.5, fix="z", max_iter=k, throw=False) for k in range(int(halo2.iterations) + 1)]
fig, ax = plt.subplots(1, 2, figsize=(13, 4.5))
for k, it in enumerate(it2):
    y = orbit_states(it.state0, it.period / 2, 200); ax[0].plot(y[:, 0] * KM, y[:, 1] * KM, lw=0.8, label=f"step {k}")
ax[0].legend(fontsize=7); ax[0].set_title("Fig. 3-15: L2 iterations (z fixed)"); ax[0].set_xlabel("x [km]"); ax[0].set_ylabel("y [km]")
y1 = orbit_states(guess_l2, 3.0); y2 = orbit_states(halo2.state0, halo2.period); yl = orbit_states(x_fixed.state0, x_fixed.period)
ax[1].plot(y1[:, 0] * KM, y1[:, 2] * KM, label="guess"); ax[1].plot(y2[:, 0] * KM, y2[:, 2] * KM, label="halo (z fixed)")
ax[1].plot(yl[:, 0] * KM, yl[:, 2] * KM, label="Lyapunov (x fixed)"); ax[1].legend(); ax[1].set_xlabel("x [km]"); ax[1].set_ylabel("z [km]")
ax[1].set_title("Fig. 3-16 / 3-17"); plt.tight_layout()

d = np.asarray(halo2.state0 - guess_l2)
print("Table 3.5 (computed): x0 = %.15f, z0 = %.3f (fixed), ydot0 = %.15f" % (halo2.state0[0], halo2.state0[2], halo2.state0[4]))
print("   difference: dx = %.0f km, dydot = %+.2f m/s;  T = %.12f = %.2f days, %d iterations"
      % (d[0] * KM, d[4] * KMS * 1e3, halo2.period, float(halo2.period) * DAY, int(halo2.iterations)))
eig2 = np.asarray(jaxff.monodromy_eigenvalues(halo2)); nu2 = np.asarray(jaxff.stability_indices(halo2))
print("eigenvalues:", np.array2string(eig2, precision=10))
print("λ1·λ2 =", (eig2[0] * eig2[1]).real, ";  |ν| =", np.abs(nu2))""")

code("""y3 = orbit_states(halo2.state0, 3 * halo2.period, 3 * N_S)
axes = plotting.plot_projections(y3, system=sys); plt.suptitle("Fig. 3-18: three periods at L2 — divergence near 2.5 T"); plt.tight_layout()""")

md("""## 3.2.4.2 L2 families (Fig. 3-19 to 3-26)

Stepping x gives planar Lyapunov orbits (Fig. 3-19); stepping z (z fixed in the correction) gives the halo family.
Decreasing z through 0 (Fig. 3-20 to 3-22) passes from northern to southern halos through the bifurcating Lyapunov
orbit, and the unstable eigenvalue rises then falls symmetrically, as the thesis reports. Increasing z
(Fig. 3-23 to 3-26) moves the orbits towards the Earth and the instability weakens.""")
code("""ly2 = jaxff.continue_natural(x_fixed, parameter="x", step=-2e-5, n_members=N_FAM)
nz = N_FAM if FAST else 201
down = jaxff.continue_natural(halo2, parameter="z", step=-4e-3 / (nz - 1), n_members=nz)
up = jaxff.continue_natural(halo2, parameter="z", step=2e-4 if FAST else 1e-4, n_members=8 if FAST else 29)
pd, pu = jaxff.family_properties(down), jaxff.family_properties(up)
print("converged:", bool(jnp.all(ly2.converged)), bool(jnp.all(down.converged)), bool(jnp.all(up.converged)))
fig = plt.figure(figsize=(16, 4.5))
a0 = fig.add_subplot(131)
for i in range(len(ly2)):
    y = orbit_states(ly2.state0[i], ly2.period[i], 300); a0.plot(y[:, 0] * KM, y[:, 1] * KM, lw=0.5)
a0.set_title("Fig. 3-19: Lyapunov family of L2"); a0.set_xlabel("x [km]"); a0.set_ylabel("y [km]")
a1 = fig.add_subplot(132, projection="3d")
for i in range(0, len(down), max(1, len(down) // 10)):
    plotting.plot_orbit_3d(orbit_states(down.state0[i], down.period[i], 300), ax=a1, system=sys)
a1.set_title("Fig. 3-20: L2 halos, z0 from 0.002 to −0.002")
a2 = fig.add_subplot(133)
z_km = np.asarray(down.state0[:, 2]) * KM
a2.semilogy(z_km, pd.moduli[:, 0], ".-"); a2.set_xlabel("z0 [km]"); a2.set_ylabel("|λ1|"); a2.set_title("Fig. 3-21: unstable eigenvalue")
plt.tight_layout()
fig, ax = plt.subplots(1, 2, figsize=(13, 4))
ax[0].plot(z_km, pd.ay * KM, label="A_y"); ax[0].plot(z_km, pd.az * KM, label="A_z"); ax[0].legend(); ax[0].set_xlabel("z0 [km]")
ax[0].set_ylabel("[km]"); ax[0].set_title("Fig. 3-22: amplitudes, L2 family in z")
ax[1].plot(np.asarray(down.state0[:, 0]) * KM, z_km, ".-"); ax[1].set_xlabel("x0 [km]"); ax[1].set_ylabel("z0 [km]")
ax[1].set_title("x0 rises towards L2, then returns"); plt.tight_layout()""")

md("""Increasing z (Fig. 3-23 to 3-26). Natural continuation in z stops at z₀ ≈ 0.00502 (≈ 751 000 km): the family
has a **fold** there — z₀ reaches a maximum and turns back while the orbits keep moving towards the Earth. The
thesis's method cannot pass it; pseudo-arclength continuation (`continue_arclength`) does, and follows the family
to near-rectilinear orbits close to the Earth, where the instability weakens (|λ₁| from 1423 to ~20).""")
code("""arc = jaxff.continue_arclength(halo2, step=2e-3, n_members=N_FAM if FAST else 120, direction="+z")
pa = jaxff.family_properties(arc)
print("natural in z: all converged =", bool(jnp.all(up.converged)), "up to z0 =", float(up.state0[-1, 2]))
print("arclength: all converged =", bool(jnp.all(arc.converged)), "; max z0 =", float(jnp.max(arc.state0[:, 2])),
      "; last x0 =", float(arc.state0[-1, 0]), "; |λ1| from %.1f to %.1f" % (pa.moduli[0, 0], pa.moduli[-1, 0]))
zu, za = np.asarray(up.state0[:, 2]) * KM, np.asarray(arc.state0[:, 2]) * KM
xa = np.asarray(arc.state0[:, 0]) * KM
fig = plt.figure(figsize=(17, 4.5))
a = fig.add_subplot(141, projection="3d")
for i in range(0, len(arc), max(1, len(arc) // 12)):
    plotting.plot_orbit_3d(orbit_states(arc.state0[i], arc.period[i], 300), ax=a, system=sys)
a.set_title("Fig. 3-23: L2 halos, z increasing (arclength)")
a = fig.add_subplot(142); a.semilogy(xa, pa.moduli[:, 0], ".-", label="arclength"); a.semilogy(np.asarray(up.state0[:, 0]) * KM, pu.moduli[:, 0], "x", label="natural in z")
a.set_xlabel("x0 [km]"); a.set_title("Fig. 3-24: |λ1|"); a.legend()
a = fig.add_subplot(143); a.plot(xa, pa.ay * KM, label="A_y"); a.plot(xa, pa.az * KM, label="A_z"); a.plot(xa, za, "--", label="z0"); a.legend(); a.set_xlabel("x0 [km]")
a.set_title("Fig. 3-25: amplitudes (z0 folds back)")
a = fig.add_subplot(144); a.plot(xa, np.abs(np.asarray(arc.state0[:, 4])) * KMS, ".-"); a.set_ylabel("|ẏ0| [km/s]")
a2 = a.twinx(); a2.plot(xa, pa.period * DAY, "r.-"); a2.set_ylabel("period [days]", color="r"); a.set_xlabel("x0 [km]")
a.set_title("Fig. 3-26: velocity and period"); plt.tight_layout()""")

md("""## Richardson's third-order halo as a first guess

`richardson_halo(mu, point, az)` replaces the thesis's Poincaré-map guess. Richardson's (1980) example:
Sun–Earth L1, A_z = 110 000 km ⇒ A_x ≈ 206 000 km, A_y ≈ 665 000 km, T ≈ 177.7 d. The coefficient a31 uses
3·c₃ (derivation in `docs/periodic.md`, re-derived by harmonic balance in `tests/test_richardson.py`).""")
code("""s_r, T_r = jaxff.richardson_halo(mu, 1, 110000.0 / KM)
h_r = jaxff.correct_halo(mu, s_r, T_r / 2, fix="z")
yr = np.asarray(jaxff.richardson_orbit(mu, 1, 110000.0 / KM, jnp.linspace(0, float(T_r), N_S)))
yc = orbit_states(h_r.state0, h_r.period)
amp = lambda y: (0.5 * np.ptp(y[:, 0]) * KM, np.abs(y[:, 1]).max() * KM, np.abs(y[:, 2]).max() * KM)
print("               A_x [km]   A_y [km]   max|z| [km]   T [d]")
co = jaxff.richardson_coefficients(mu, 1)
ax_param = float(jnp.sqrt(-(co.l2 * (110000.0 / KM / co.gamma) ** 2 + co.delta) / co.l1) * co.gamma) * KM
print("Richardson     206000     665000       —           177.7   (published)")
print("A_x parameter %7.0f    %7.0f (= k·A_x)" % (ax_param, float(co.k) * ax_param))
print("third order   %7.0f    %7.0f     %7.0f     %6.2f" % (*amp(yr), float(T_r) * DAY))
print("corrected     %7.0f    %7.0f     %7.0f     %6.2f   (%d iterations)" % (*amp(yc), float(h_r.period) * DAY, int(h_r.iterations)))
axes = plotting.plot_projections(yr, system=sys, label="Richardson 3rd order")
plotting.plot_projections(yc, axes=axes, system=sys, label="corrected"); axes[0].legend(); plt.tight_layout()
azs = jnp.linspace(50e3, 600e3, 6 if FAST else 24) / KM
rf = jaxff.halo_family_richardson(mu, 1, azs)
print("Richardson guesses corrected under vmap:", int(jnp.sum(rf.converged)), "of", len(rf), "converged; iterations", np.asarray(rf.iterations))""")

md("""## Poincaré map (App G, Fig. A.14 to A.16)

Planar states on the x axis between L1 and the Earth, at a Jacobi constant just above C_L1 (Table 2.5) so the
Hill region around the Earth is closed and the motion stays bounded. All states are integrated as one `vmap` batch;
every upward crossing of y = 0 is marked in the (x, ẋ) plane. Closed curves are quasi-periodic motion, scattered
points chaotic motion, and a fixed point a periodic orbit — the thesis's source of first guesses.""")
code("""c_map = 3.0009                                     # C_L1 = 3.000897861 (Table 2.5)
xs = jnp.linspace(0.9905, 0.9985, 10 if FAST else 48)
u = jax.vmap(lambda x: jaxff.effective_potential(jnp.array([x, 0.0, 0.0]), mu))(xs)
ok = np.asarray(2 * u - c_map > 0)
xs = xs[ok]; vy = jnp.sqrt(2 * u[ok] - c_map)
states = jnp.zeros((xs.shape[0], 6)).at[:, 0].set(xs).at[:, 4].set(vy)
pm = jaxff.poincare_map(jaxff.cr3bp_rhs, states, mu, t_max=30.0 if FAST else 150.0,
                        max_crossings=40 if FAST else 200, n_grid=6000 if FAST else 30000)
fig, ax = plt.subplots(figsize=(8, 6))
plotting.plot_poincare(pm, ax=ax, s=1, title="Poincaré map y = 0, ẏ > 0, C = %.4f (Sun–Earth)" % c_map)
ax.axvline(1 - mu, color="b", lw=0.5); ax.axvline(L[0, 0], color="r", lw=0.5)
print("crossings per trajectory:", np.asarray(pm.count))""")

md("""## Summary

* Table 3.3 and Table 3.4 reproduce to ≤ 1e-10 and 7 significant digits with an adaptive Dopri8 integrator.
* Table 3.5 (withheld in the thesis) is computed above: the L2 halo with z0 = 0.002.
* The L2 family in z has a fold at z0 ≈ 0.00502; natural continuation stops there, pseudo-arclength passes it.\n* The thesis's loss of the halo at step 1e-4 (Fig. 3-12) is a property of its Newton iteration, not of the family; the
  halo/Lyapunov connection is the vertical bifurcation flagged above.
* Errata found in this chapter are listed in `docs/errata.md` (method-2 tangent sign, Adams–Bashforth coefficient, eq. 3-25).""")

nb = nbf.v4.new_notebook()
nb["cells"] = cells
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "notebooks/03_halo_orbits.ipynb")
print("wrote notebooks/03_halo_orbits.ipynb")
