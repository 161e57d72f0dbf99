"""Writes notebooks/03b_disturbances.ipynb. Run: python tools/make_notebook_03b.py, then
python tools/run_notebook.py notebooks/03b_disturbances.ipynb"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md("""# Chapter 3.3 — disturbances: ephemerides, SRP, planets, disturbed halos, orbit keeping

Reproduces thesis 3.3 and App H (Fig. 3-27 to 3-47, Tables 3.7 to 3.9):

* Julian dates and the thesis's mean-element ephemeris (Table A.1) against JPL DE421 evaluated in JAX;
* SRP along L1 and L2 halos (Fig. 3-27, 3-28) and the planets' pulls at L1 over 12 years from 1 June 2012 (Fig. 3-30 to 3-36);
* halos designed with and without disturbances (Fig. 3-37 to 3-42, Tables 3.7 and 3.8 — 3.8's withheld column computed);
* the Jacobi-energy trigger and the manoeuvre scheme (Fig. 3-43 to 3-47, Table 3.9).

**Finding (erratum E10).** The thesis's Tables 3.7 and 3.8 are reproduced — to a few km and mm/s — only with the planet
term of eq. 3-33 as *printed*, with a minus sign, i.e. planets that repel. The physical sign moves the orbit the other way.
Both are shown. Set `JAXFF_FAST=1` to run at reduced size.""")

code("""%matplotlib inline
import os
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff.ephemeris import DE421, MeanElementEphemeris, julian_date, heliocentric_synodic
from jaxff.perturbations import (SRP, THESIS_P_L1, THESIS_P_L2, DisturbedModel, disturbed_rhs,
                                 disturbance_accelerations, planet_accelerations, srp_acceleration, thesis_cr, keep_halo,
                                 jacobi_band_exit, THESIS_PLANETS)

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
sys = jaxff.SUN_EARTH_THESIS
mu = sys.mu
KM, DAY, HOUR = sys.length_km, sys.time_s / 86400.0, sys.time_s / 3600.0
ACC = sys.length_km * 1e3 / sys.time_s**2      # m/s² per nondimensional unit
VEL = sys.length_km * 1e3 / sys.time_s         # m/s per nondimensional unit
N_S = 200 if FAST else 800

def states(vf, x0, t1, args, n=N_S, t0=0.0):
    ts = jnp.linspace(t0, t1, n)
    return np.asarray(ts), np.asarray(jaxff.propagate(vf, x0, t0, t1, args, ts=ts).ys)""")

md("""## App H — Julian dates and the two ephemerides

`julian_date` is App H's formula (Gregorian bias); the tests check it against astropy over 1900–2050 to 1e-8 d.
The mean elements of Table A.1 (Meeus 1979) against DE421, in each ephemeris's own Sun–EMB synodic frame, 2012–2024:""")
code("""print("JD(1 June 2012) =", float(julian_date(2012, 6, 1)), "; JD(1 June 2018 12:00) =", float(julian_date(2018, 6, 1, 12)))
me, de = MeanElementEphemeris(), DE421()
jd = jnp.linspace(julian_date(2012, 1, 1), julian_date(2024, 12, 31), 60 if FAST else 400)
print("planet     max angle [deg]   max position error [km]")
for body in THESIS_PLANETS:
    a = jax.vmap(lambda j: heliocentric_synodic(me, body, j, 1.0))(jd)
    b = jax.vmap(lambda j: heliocentric_synodic(de, body, j, 1.0))(jd)
    ang = np.degrees(np.arccos(np.clip(np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1), -1, 1)))
    print(f"{body:9s}  {ang.max():10.3f}        {np.linalg.norm(a - b, axis=1).max():14.4g}")""")

md("""## 3.3.1.1 Solar radiation pressure (Fig. 3-27, 3-28)

S = 30 m², m = 1800 kg. The thesis's mean a_x = 7.5996e-8 m/s² with its P at L1 implies C_R = 0.98426; jaxff's default is
C_R = 1 with P = L/(4πr²c) at the actual distance.""")
code("""print("C_R implied by the thesis: %.5f" % thesis_cr())
guess_l1 = jnp.array([0.9919754554386, 0, -0.001885431277, 0, -0.01097102715, 0])
halo1 = jaxff.correct_halo(mu, guess_l1, 1.53)
guess_l2 = jnp.array([1.00842815565444, 0.0, 0.002, 0.0, 0.009810393065200, 0.0])
halo2 = jaxff.correct_halo(mu, guess_l2, 1.5, fix="z")
fig, ax = plt.subplots(1, 2, figsize=(14, 4))
for a, h, name in [(ax[0], halo1, "Fig. 3-27: L1"), (ax[1], halo2, "Fig. 3-28: L2")]:
    ts, ys = states(jaxff.cr3bp_rhs, h.state0, h.period, mu)
    r = (ys[:, :3] + np.array([mu, 0, 0])) * KM * 1e3
    acc = np.asarray(srp_acceleration(jnp.asarray(r), SRP(cr=thesis_cr(), pressure_n_m2=THESIS_P_L1 if h is halo1 else THESIS_P_L2)))
    for k in range(3):
        a.plot(ts * DAY, acc[:, k], label="xyz"[k])
    a.set_yscale("symlog", linthresh=1e-10); a.set_xlabel("t [days]"); a.set_ylabel("a_SRP [m/s²]"); a.legend(); a.set_title(name)
    print(name, "mean a_x = %.5g m/s², max |a_y| = %.2g, max |a_z| = %.2g" % (acc[:, 0].mean(), np.abs(acc[:, 1]).max(), np.abs(acc[:, 2]).max()))
plt.tight_layout()""")

md("""## 3.3.1.2 The planets' pull at L1, 12 years from 1 June 2012 (Fig. 3-30 to 3-36)

Direct attraction (eq. 3-31) on a spacecraft at L1, thesis ephemeris (Table A.1) and masses (Table A.2).""")
code("""l1 = jnp.concatenate([jaxff.libration_points(mu)[0], jnp.zeros(3)])
ts = jnp.linspace(0.0, 12 * 2 * np.pi, 300 if FAST else 3000)
years = 2012 + 5 / 12 + np.asarray(ts) / (2 * np.pi)
m = DisturbedModel(julian_date(2012, 6, 1), srp=None)
acc_all = np.asarray(jax.vmap(lambda t: planet_accelerations(t, l1, m))(ts)) * ACC   # (time, planet, 3)
fig, axes = plt.subplots(2, 4, figsize=(18, 7)); axes = axes.ravel()
for j, (a, planet) in enumerate(zip(axes, THESIS_PLANETS)):
    acc = acc_all[:, j]
    for k in range(3):
        a.plot(years, acc[:, k], lw=0.7, label="xyz"[k])
    a.set_title(f"{planet}: max |a| = {np.linalg.norm(acc, axis=1).max():.2g} m/s²"); a.legend(fontsize=7)
axes[-1].axis("off"); plt.suptitle("Fig. 3-30 to 3-36: planetary accelerations at L1 (synodic axes)"); plt.tight_layout()""")

md("""## 3.3.3 Undisturbed orbits in the disturbed model (Fig. 3-37, 3-38)

Epoch 1 June 2018 12:00 (Table 3.7). `thesis_l1`/`thesis_l2` are the thesis's model as it computed its tables: mean
elements, fixed P at L1/L2, the planet term with eq. 3-33's printed sign. `physical` uses the attraction's true sign, P(r), C_R = 1.""")
code("""epoch = julian_date(2018, 6, 1, 12)
thesis_l1 = DisturbedModel(epoch, srp=SRP(pressure_n_m2=THESIS_P_L1), printed_sign=True)
thesis_l2 = DisturbedModel(epoch, srp=SRP(pressure_n_m2=THESIS_P_L2), printed_sign=True)
physical = DisturbedModel(epoch)
fig, ax = plt.subplots(1, 2, figsize=(14, 5))
for h, model, c_u, c_d in [(halo1, thesis_l1, "c", "b"), (halo2, thesis_l2, "m", "r")]:
    _, yu = states(jaxff.cr3bp_rhs, h.state0, 2 * h.period, mu)
    _, yd = states(disturbed_rhs, h.state0, 2 * h.period, model)
    for a, (i, j) in zip(ax, [(0, 1), (0, 2)]):
        a.plot(yu[:, i] * KM, yu[:, j] * KM, c_u, lw=0.8); a.plot(yd[:, i] * KM, yd[:, j] * KM, c_d, lw=0.8)
for a, lab in zip(ax, ["y", "z"]):
    a.set_xlabel("x [km]"); a.set_ylabel(lab + " [km]")
ax[0].set_title("Fig. 3-37/3-38: undisturbed ICs, undisturbed (cyan/magenta) and disturbed (blue/red) runs, 2 periods")
plt.tight_layout()""")

md("""## 3.3.3.1 Halos designed in the disturbed model (Fig. 3-39, 3-40; Tables 3.7, 3.8)

The thesis designs these with the symmetric half-period correction, (y, ẋ, ż)(T/2) = 0. That condition makes an orbit
periodic only in a time-invariant field (the mirror image of the first half is then the second half). The disturbed model
is not time-invariant — the planets move with the Julian date — so the residual is met to 1e-13 while one full period
misses its start by thousands of km. `correct_halo` therefore reports `status = NOT_CLOSED` with the measured `closure`
(max |X(T) − X₀| of an independent full-period propagation) and would raise with `throw=True`; it is called with
`throw=False` to reproduce the thesis's printed numbers. (With SRP alone the field is autonomous and the same correction closes.)""")
code("""def report(name, u, d, model):
    dx = np.asarray(d.state0 - u.state0)
    print(f"{name}: undisturbed x={float(u.state0[0]):.13f} z={float(u.state0[2]):.12f} ydot={float(u.state0[4]):.11f} T={float(u.period)/(2*np.pi):.13f} yr")
    print(f"{' ' * len(name)}  disturbed   x={float(d.state0[0]):.13f} z={float(d.state0[2]):.12f} ydot={float(d.state0[4]):.11f} T={float(d.period)/(2*np.pi):.13f} yr")
    print(f"{' ' * len(name)}  differences dx={dx[0]*KM:.1f} km dz={dx[2]*KM:.1f} km dydot={dx[4]*VEL:.2f} m/s dT={float(d.period-u.period)*HOUR:.2f} h")
    miss_km = float(jnp.linalg.norm(jaxff.flow(disturbed_rhs, d.state0, 0.0, d.period, model)[:3] - d.state0[:3])) * KM
    print(f"{' ' * len(name)}  status {jaxff.Status(int(d.status)).name} (residual {float(d.residual):.1e}); closure max|X(T) - X0| = "
          f"{float(d.closure):.2e} (nondimensional), the position misses its start by {miss_km:.0f} km after one period")

d1 = jaxff.correct_halo(mu, halo1.state0, halo1.period / 2, vector_field=disturbed_rhs, args=thesis_l1, throw=False)
d2 = jaxff.correct_halo(mu, halo2.state0, halo2.period / 2, fix="z", vector_field=disturbed_rhs, args=thesis_l2, throw=False)
report("L1 (thesis model)", halo1, d1, thesis_l1)
print("   Table 3.7:  undisturbed z=-0.001885431277 ydot=-0.01097102715 T=0.4863107460643; disturbed z=-0.001782835456 ydot=-0.01106286967 T=0.4859685147159; dz=15348.1 km, dydot=-2.73 m/s, -3 h")
report("L2 (thesis model)", halo2, d2, thesis_l2)
print("   Table 3.8:  disturbed x=1.008007907715 ydot=0.01104182302 T=0.4932694501483 (undisturbed T=0.4926990645676); +6850 km, +5 h")
if not FAST:   # the physical-sign design (a third compiled model; tests/test_perturbations.py checks it)
    p1 = jaxff.correct_halo(mu, halo1.state0, halo1.period / 2, vector_field=disturbed_rhs, args=physical, throw=False)
    report("L1 (physical sign)", halo1, p1, physical)
fig, ax = plt.subplots(1, 2, figsize=(14, 5))
for u, d, cu, cd in [(halo1, d1, "c", "b"), (halo2, d2, "m", "r")]:
    _, yu = states(jaxff.cr3bp_rhs, u.state0, u.period, mu)
    _, yd = states(disturbed_rhs, d.state0, d.period, thesis_l1 if d is d1 else thesis_l2)
    for a, (i, j) in zip(ax, [(0, 1), (0, 2)]):
        a.plot(yu[:, i] * KM, yu[:, j] * KM, cu); a.plot(yd[:, i] * KM, yd[:, j] * KM, cd)
ax[0].set_title("Fig. 3-39/3-40: orbits designed without (cyan, magenta) and with (blue, red) disturbances"); plt.tight_layout()""")

code("""fig, ax = plt.subplots(1, 2, figsize=(14, 4))
for a, (u, d, model, name) in zip(ax, [(halo1, d1, thesis_l1, "L1"), (halo2, d2, thesis_l2, "L2")]):
    tu, yu = states(jaxff.cr3bp_rhs, u.state0, u.period, mu)
    td, yd = states(disturbed_rhs, d.state0, d.period, model)
    ayz_u = np.hypot(yu[:, 1], yu[:, 2]) * KM; ayz_d = np.hypot(yd[:, 1], yd[:, 2]) * KM
    a.plot(tu / u.period, ayz_u, label="undisturbed"); a.plot(td / d.period, ayz_d, label="disturbed")
    a.plot(tu / u.period, ayz_d - ayz_u, label="Δ A_YZ"); a.set_xlabel("t / T"); a.set_ylabel("A_YZ [km]"); a.legend(); a.set_title(f"Fig. 3-41/3-42: {name}")
    print(name, "initial Δ A_YZ = %.0f km" % (ayz_d[0] - ayz_u[0]))
plt.tight_layout()""")

md("""## 3.3.3.2 Orbit keeping (Fig. 3-43 to 3-47, Table 3.9)

The disturbed-designed L1 orbit propagated in the disturbed model drifts within one period (Fig. 3-43). The Jacobi
trigger (Fig. 3-44): the band [C_low, C_up] from the extrema of C over the first quarter period; the critical time is
when C leaves it. Manoeuvres: the first at T/2, then every T. Two retargeting schemes (see `keep_halo`): `"thesis"` keeps the position and finds the velocity that returns to it after T
(the chief "after Newton iteration" of Table 4.1), `"velocity"` the minimum-norm Δv making the next x–z crossing perpendicular.""")
code("""n_per = 2 if FAST else 3
td, yd = states(disturbed_rhs, d1.state0, n_per * d1.period, thesis_l1, n=N_S * n_per)
C = np.asarray(jax.vmap(lambda y: jaxff.jacobi_constant(y, mu))(jnp.asarray(yd)))
t_exit, c_lo, c_up = jacobi_band_exit(td, C, float(d1.period) / 4)
fig, ax = plt.subplots(1, 2, figsize=(14, 4.5))
ax[0].plot(yd[:, 0] * KM, yd[:, 1] * KM, lw=0.7); ax[0].plot(yd[0, 0] * KM, yd[0, 1] * KM, "go"); ax[0].plot(yd[-1, 0] * KM, yd[-1, 1] * KM, "rs")
ax[0].set_title("Fig. 3-43: initial (green) and final (red) positions"); ax[0].set_xlabel("x [km]"); ax[0].set_ylabel("y [km]")
ax[1].plot(td / float(d1.period), (C - 3) * 1e6); ax[1].axhline((C[0] - 3) * 1e6, color="r")
for c in (c_lo, c_up): ax[1].axhline((c - 3) * 1e6, color="k", lw=0.5)
ax[1].axvline(t_exit / float(d1.period), ls="--", color="k"); ax[1].set_xlabel("t / T"); ax[1].set_ylabel("Cn = (C − 3)·1e6")
ax[1].set_title("Fig. 3-44: Jacobi energy and the critical time"); plt.tight_layout()
print("critical time t/T = %.3f (thesis: about one half)" % (t_exit / float(d1.period)))""")

code("""n_man = 2 if FAST else 4
schemes = ["thesis"] if FAST else ["thesis", "velocity"]
fig = plt.figure(figsize=(15, 4.5))
a3 = fig.add_subplot(131, projection="3d"); a2 = fig.add_subplot(132); a1 = fig.add_subplot(133)
for scheme in schemes:
    r = keep_halo(thesis_l1, d1.state0, float(d1.period), n_manoeuvres=n_man, scheme=scheme, n_samples=N_S // 2)
    print(f"scheme {scheme!r}: |ΔV| = {np.round(np.asarray(r.dv_ms), 3)} m/s at t/T = {np.round(np.asarray(r.times) / float(d1.period), 2)}, "
          f"retargeting {[jaxff.Status(int(c)).name for c in r.status]}")
    a3.plot(r.ys[:, 0] * KM, r.ys[:, 1] * KM, r.ys[:, 2] * KM, lw=0.6, label=scheme)
    a2.plot(r.ts / float(d1.period), (np.asarray(jax.vmap(lambda y: jaxff.jacobi_constant(y, mu))(jnp.asarray(r.ys))) - 3) * 1e6, label=scheme)
    a1.bar(np.arange(n_man) + (-0.2 if scheme == "thesis" else 0.2), r.dv_ms, width=0.4, label=scheme)
print("Table 3.9 (thesis): ΔV1 ≈ 8.3124 m/s, ΔV2 ≈ 5.21596 m/s")
a3.set_title("Fig. 3-45/3-46: with manoeuvres"); a2.set_title("energy with manoeuvres"); a2.set_xlabel("t / T"); a2.legend()
a1.set_title("Fig. 3-47: |ΔV| per manoeuvre [m/s]"); a1.legend(); plt.tight_layout()""")

md("""The same keeping with the physically complete model (attraction sign, planets' pull on the Sun–Bary centre of mass
subtracted, P(r), C_R = 1): the halo is re-designed in that model first.""")
code("""if not FAST:   # (compiles two more models: skipped at reduced size)
    complete = DisturbedModel(epoch, planet_form="complete")
    dc = jaxff.correct_halo(mu, halo1.state0, halo1.period / 2, vector_field=disturbed_rhs, args=complete, throw=False)
    rc = keep_halo(complete, dc.state0, float(dc.period), n_manoeuvres=4, n_samples=N_S // 2)
    print("complete model: designed z0 = %.12f (undisturbed %.12f), %s with closure %.1e; |ΔV| = %s m/s, manoeuvres %s"
          % (dc.state0[2], halo1.state0[2], jaxff.Status(int(dc.status)).name, float(dc.closure), np.round(np.asarray(rc.dv_ms), 3),
             [jaxff.Status(int(c)).name for c in rc.status]))""")

md("""## Summary

* DE421 is evaluated in JAX (jplephem's series, < 2e-6 km from jplephem; d/dJD by autodiff = the ephemeris velocity).
* Table 3.7 and the withheld Table 3.8 column are computed above. Both match the thesis only with eq. 3-33's printed
  (repulsive) planet sign — erratum E10; the physical model moves the L1 orbit by about −15 500 km in z instead of +15 350 km.
* None of these disturbed "halos" is periodic: the symmetric correction the thesis uses meets its residual, but in the
  time-dependent field one period misses the start (the L1 design's position by ~25 000 km; `status = NOT_CLOSED`, `closure` above). A chief
  that closes in such a model needs a full-period or position-return condition (thesis Table 4.1; `jaxff.optics` on the chief).
* The manoeuvre ΔVs are of the thesis's m/s order; the thesis's own retargeting is not fully specified, so Table 3.9 is matched
  in magnitude only (see `docs/perturbations.md`).""")

nb = nbf.v4.new_notebook()
nb["cells"] = cells
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "notebooks/03b_disturbances.ipynb")
print("wrote notebooks/03b_disturbances.ipynb")
