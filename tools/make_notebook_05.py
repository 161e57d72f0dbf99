"""Writes notebooks/05_ephemeris.ipynb (kept as a script so the notebook's source is
reviewable as Python). Run: python tools/make_notebook_05.py, then execute it:
python tools/run_notebook.py notebooks/05_ephemeris.ipynb (JAXFF_FAST=1 for the reduced size)"""

import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s))  # noqa: E731
code = lambda s: cells.append(nbf.v4.new_code_cell(s))  # noqa: E731

md(r"""# Orbits in the real solar system — the CR3BP halo in the DE421 ephemeris model

The thesis designs everything in the circular restricted three-body problem (CR3BP). Here the same orbits are
flown in the **real solar system**: JPL's DE421 ephemeris, point masses of the Sun, the Earth and the Moon
(optionally the planets and solar radiation pressure), `jaxff.to_ephemeris` (docs/ephemeris_model.md):

1. the Sun–Earth L1 halo of thesis Table 3.3 beside its ephemeris **quasi-halo** for four epochs of 2027, and the
   Earth–Moon L2 9:2 NRHO in the same model (Moon-centred view, perilune);
2. the continuation: Sun + Earth + Moon first, then the planets, then SRP switched on in steps of its area, solved
   stage by stage with `jaxff.multiple_shooting`;
3. the station-keeping ΔV of the 2027 quasi-halo in Monte Carlo (`jaxff.station_keeping_mc`) beside the published
   budgets;
4. the formation flown in the real model: OPTICs deputies at 1 km about one revolution of the quasi-halo.

The procedure of `to_ephemeris` is the standard one (Howell & Pernicka 1988; Pavlak 2013, §4; Zimovan-Spreen et al.
2020 for NRHOs): stack revolutions of the CR3BP orbit, sample patch points (8 per revolution), map them into the
ICRF by the instantaneous rotating–pulsating frame of the primaries at each date, and converge the patches by
multiple shooting (minimum-norm Newton steps, free arc durations, first epoch fixed). Epochs are TDB Julian dates.

Set `JAXFF_FAST=1` to run at reduced size (CI does): fewer revolutions, epochs, samples and Monte Carlo runs.""")

code(r"""%matplotlib inline
import os, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import matplotlib.pyplot as plt
import jaxff
jaxff.enable_compilation_cache()  # compiled programs kept in ~/.cache/jaxff (JAXFF_CACHE_DIR)
from jaxff import plotting
from jaxff.ephemeris import EphemerisModel, ephemeris_rhs, julian_date, shared_de421

FAST = os.environ.get("JAXFF_FAST", "0") == "1"
N_REVS = 2 if FAST else 6                                  # revolutions of the quasi-halo (~178 d each)
EPOCHS = [(2027, 1, 1), (2027, 7, 1)] if FAST else [(2027, 1, 1), (2027, 4, 1), (2027, 7, 1), (2027, 10, 1)]
PER_ARC = 8 if FAST else 20                                # dense samples per patch arc (plots)
NRHO_REVS = 2 if FAST else 10                              # NRHO revolutions (~6.6 d each)
N_MC = 40 if FAST else 500                                 # station-keeping Monte Carlo samples
SK_DAYS = 240.0 if FAST else 730.5                         # station-keeping span, days
N_T = 300 if FAST else 2000                                # formation samples per revolution

sys = jaxff.SUN_EARTH_THESIS
mu = sys.mu
KM, TS = sys.length_km, sys.time_s                        # length unit [km], time unit [s]
DAY = TS / 86400.0
SCALE = np.array([KM, KM, KM, KM / TS, KM / TS, KM / TS])  # nondimensional state → km, km/s
XL1 = float(jaxff.libration_points(mu)[0, 0])
SEM = ("sun", "earth", "moon")
PLANETS = tuple(b for b in jaxff.ephemeris.MODEL_BODIES if b not in SEM)
EPOCH = julian_date(2027, 1, 1)                           # 2027-01-01 TDB = JD 2461406.5
print("planets:", PLANETS, "  epoch JD", EPOCH)""")

md(r"""## 1. The CR3BP halo and its ephemeris quasi-halos

The L1 halo of thesis Table 3.3 (x₀ fixed, z₀ and ẏ₀ corrected, T = 3.06 ≈ 178 days), then `N_REVS` revolutions of
it converged in DE421 (Sun, Earth, Moon) from each epoch. The defects are the position and velocity mismatches at
the patch points after the solve (tolerance 1 cm and 1 µm/s; the issue asks for 1 m and 1 mm/s). Stage 0 is the CR3BP
patches mapped into the ICRF without any Newton step (`max_iter=0`): what the real model does to the CR3BP orbit.""")

code(r"""orbit = jaxff.correct_halo(mu, np.array([0.991841763696132, 0, -0.001543996135220, 0, -0.010527737547337, 0]), 3.06 / 2)
print(f"CR3BP halo: T = {float(orbit.period) * DAY:.2f} d, state0 = {np.asarray(orbit.state0)}")
ts_cr = jnp.linspace(0.0, orbit.period, 600)
cr = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, orbit.state0, 0.0, orbit.period, mu, ts=ts_cr).ys)

t = time.perf_counter()
mapped = jaxff.to_ephemeris(orbit, EPOCH, N_REVS, system=sys, max_iter=0, continuation=False, throw=False)
t_mapped = time.perf_counter() - t
print(f"CR3BP patches mapped into DE421 at 2027-01-01, before Newton: max |Δr| = {mapped.max_defect[0]:.0f} km, "
      f"max |Δv| = {mapped.max_defect[1] * 1e3:.2f} m/s")

de = shared_de421()
runs = {}
for ymd in EPOCHS:
    t = time.perf_counter()
    e = jaxff.to_ephemeris(orbit, julian_date(*ymd), N_REVS, system=sys)
    dt = time.perf_counter() - t
    ep, st = e.sample(per_arc=PER_ARC)
    syn = np.asarray(e.to_synodic("thesis", states=st, epochs=ep))   # barycentric rotating, in KM units
    l_se = np.linalg.norm(np.asarray(de.position("earthmoon", ep) - de.position("sun", ep)), axis=1)   # Sun–EMB [km]
    rel = syn[:, :3] * KM - np.outer(XL1 * l_se, [1.0, 0.0, 0.0])     # km from the instantaneous L1
    runs[ymd] = dict(e=e, syn=syn, rel=rel, l=l_se, seconds=dt)
print(f"\n{'epoch':11s} {'patches':>7s} {'Newton':>6s} {'max|Δr| [m]':>12s} {'max|Δv| [mm/s]':>15s} {'|y| max [km]':>13s} {'|z| max [km]':>13s} {'days':>7s} {'time [s]':>8s}")
print(f"{'CR3BP':11s} {'':7s} {'':6s} {'':12s} {'':15s} {np.abs(cr[:, 1]).max() * KM:13.0f} {np.abs(cr[:, 2]).max() * KM:13.0f} {float(orbit.period) * DAY:7.1f}")
for ymd, r in runs.items():
    e, syn = r["e"], r["syn"]
    dr, dv = e.max_defect
    days = float(e.epochs[-1] - e.epochs[0])
    print(f"{'%d-%02d-%02d' % ymd:11s} {len(e.epochs):7d} {int(e.iterations):6d} {dr * 1e3:12.2e} {dv * 1e6:15.2e} "
          f"{np.abs(syn[:, 1]).max() * KM:13.0f} {np.abs(syn[:, 2]).max() * KM:13.0f} {days:7.1f} {r['seconds']:8.1f}")
r0 = runs[EPOCHS[0]]
print(f"in the fixed-length frame the instantaneous L1 moves by {(r0['l'].max() - r0['l'].min()) * XL1:.3g} km in x over the span "
      "(the Sun–Earth distance); the plots below are relative to it")
print(f"(the max_iter=0 call above compiled the solve, {t_mapped:.1f} s; every epoch reuses it: max_iter and the epoch are data)")""")

code(r"""fig, axs = plt.subplots(1, 3, figsize=(16, 5))
cr_rel = (cr[:, :3] - [XL1, 0.0, 0.0]) * KM
for ax, (i, j) in zip(axs, [(0, 1), (0, 2), (1, 2)]):
    for ymd, r in runs.items():
        ax.plot(r["rel"][:, i] / 1e3, r["rel"][:, j] / 1e3, lw=0.6, label="DE421 from %d-%02d-%02d" % ymd)
    ax.plot(cr_rel[:, i] / 1e3, cr_rel[:, j] / 1e3, "k--", lw=1.2, label="CR3BP halo (Table 3.3)")
    ax.plot([0], [0], "k+", ms=10)
    ax.set_xlabel(f"{'xyz'[i]} − x_L1 [10³ km]" if i == 0 else f"{'xyz'[i]} [10³ km]")
    ax.set_ylabel(f"{'xyz'[j]} [10³ km]")
    ax.set_aspect("equal", adjustable="datalim")
axs[0].legend(fontsize=7)
fig.suptitle(f"Sun–Earth L1: the CR3BP halo and {N_REVS} revolutions of its quasi-halo in DE421 (Sun–EMB rotating frame, "
             "from the instantaneous L1; the Earth is at +1.5·10⁶ km in x)")
plt.tight_layout()""")

md(r"""In the thesis's fixed-length rotating frame (`to_synodic("thesis")`) the whole quasi-halo follows L1 as the Sun–Earth
distance changes with the Earth's eccentricity (0.0167: L1 moves by ±2.5·10⁶ km in x over a year, far more than
the halo's own x extent); relative to the instantaneous L1, x_L1·l(t) with l(t) the Sun–EMB distance from DE421,
the quasi-halos lie on the CR3BP halo to within a few thousand km. The Moon and the eccentricity make the real orbit
breathe from one revolution to the next, and each epoch gives a different member of the quasi-periodic family.

### The Earth–Moon L2 9:2 NRHO in the ephemeris model

Spreen's 2021 seed (x₀ = 1.02134, z₀ = −0.18162, ẏ₀ = −0.10176, T = 1.50206 ≈ 6.6 days) corrected in jaxff's
`EARTH_MOON`, then converged in DE421 (integrated about the Moon: the perilune is ~3 000 km from its centre).
The view is Moon-centred in the Earth–Moon rotating frame, in km: the pulsating frame's ρ − (1 − μ, 0, 0) times the
instantaneous Earth–Moon distance l(t) from DE421 (exact: r − b = l Cᵀρ). Ten revolutions are Artemis-like 65 days.""")

code(r"""em = jaxff.EARTH_MOON
nrho = jaxff.correct_halo(em.mu, np.array([1.02134, 0, -0.18162, 0, -0.10176, 0]), 1.50206 / 2)
t = time.perf_counter()
en = jaxff.to_ephemeris(nrho, EPOCH, NRHO_REVS, system=em)
t_nrho = time.perf_counter() - t
ep_n, st_n = en.sample(per_arc=4 * PER_ARC)
syn_n = np.asarray(en.to_synodic("pulsating", states=st_n, epochs=ep_n))
l_em = np.linalg.norm(np.asarray(shared_de421().position("moon", ep_n)), axis=1)     # Earth–Moon distance [km]
moon_c = (syn_n[:, :3] - np.array([1 - em.mu, 0, 0])) * l_em[:, None]
ys_nc = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, nrho.state0, 0.0, nrho.period, em.mu, ts=jnp.linspace(0, nrho.period, 2000)).ys)
cr_moon = (ys_nc[:, :3] - np.array([1 - em.mu, 0, 0])) * em.length_km
dr, dv = en.max_defect
print(f"NRHO: {NRHO_REVS} revolutions, {len(en.epochs)} patches, {int(en.iterations)} Newton iterations, max |Δr| = {dr * 1e3:.1e} m, "
      f"max |Δv| = {dv * 1e6:.1e} mm/s, {t_nrho:.1f} s (incl. compilation)")
print(f"perilune (from the Moon's centre): DE421 {float(en.perilune_km):.0f} km (altitude {float(en.perilune_km) - jaxff.ephemeris.MOON_RADIUS_KM:.0f} km);"
      f" CR3BP {np.linalg.norm(cr_moon, axis=1).min():.0f} km;  apolune DE421 {np.linalg.norm(moon_c, axis=1).max():.0f} km")
fig, axs = plt.subplots(1, 3, figsize=(16, 5.5))
for ax, (i, j) in zip(axs, [(0, 1), (0, 2), (1, 2)]):
    ax.plot(moon_c[:, i], moon_c[:, j], lw=0.5, label=f"DE421, {NRHO_REVS} revolutions from 2027-01-01")
    ax.plot(cr_moon[:, i], cr_moon[:, j], "k--", lw=1.0, label="CR3BP NRHO")
    ax.add_patch(plt.Circle((0, 0), jaxff.ephemeris.MOON_RADIUS_KM, color="grey"))
    ax.set_xlabel(f"{'xyz'[i]} [km]"); ax.set_ylabel(f"{'xyz'[j]} [km]"); ax.set_aspect("equal", adjustable="datalim")
axs[0].legend(fontsize=7, loc="upper left")
fig.suptitle("Earth–Moon L2 9:2 NRHO in DE421: Moon-centred, Earth–Moon rotating axes (the Earth is at −3.8e5 km in x)")
plt.tight_layout()""")

md(r"""## 2. The continuation: Sun + Earth + Moon → + planets → + SRP in steps

When one jump from the CR3BP guess does not converge, `to_ephemeris` converges the patches with the Sun, Earth and
Moon first, then adds the planets, then solar radiation pressure (cannonball, `jaxff.perturbations.SRP()`:
30 m², 1 800 kg, C_R = 1, i.e. 0.017 m²/kg) in `srp_steps = 4` equal steps of its area, each stage starting from
the previous one's patches. First the one call with everything:""")

code(r"""srp = jaxff.perturbations.SRP()
t = time.perf_counter()
full = jaxff.to_ephemeris(orbit, EPOCH, N_REVS, system=sys, bodies=SEM + PLANETS, srp=srp)
t_full = time.perf_counter() - t
print(f"to_ephemeris(bodies = Sun, Earth, Moon + {len(PLANETS)} planets, srp = SRP()): converged {bool(full.converged)}, "
      f"{int(full.iterations)} iterations, max defects {full.max_defect[0] * 1e3:.1e} m, {full.max_defect[1] * 1e6:.1e} mm/s, {t_full:.1f} s")""")

md(r"""For this halo the direct solve converges (so the call above did not need its continuation). To show the stages, they
are solved here one by one with `jaxff.multiple_shooting` in the model's units (the same solve `to_ephemeris` makes),
each from the previous stage's converged patches. "moved" is the largest patch displacement from the previous stage:
what each added force does to the orbit.""")

code(r"""tol = (jaxff.ephemeris.DEFAULT_TOL_KM / KM, jaxff.ephemeris.DEFAULT_TOL_KMS / (KM / TS))   # 1 cm, 1 µm/s
stages = [("Sun, Earth, Moon", SEM, None), ("+ planets", SEM + PLANETS, None)]
stages += [(f"+ SRP {k}/4 area ({30 * k / 4:.1f} m²)", SEM + PLANETS, jaxff.perturbations.SRP(area_m2=30.0 * k / 4)) for k in range(1, 5)]
prev_x, prev_t = np.asarray(mapped.states) / SCALE, np.asarray(mapped.times_s) / TS       # the mapped CR3BP patches
print(f"{'stage':26s} {'Newton':>6s} {'max|Δr| [m]':>12s} {'max|Δv| [mm/s]':>15s} {'moved [km]':>11s} {'Δt shift [s]':>12s} {'time [s]':>8s}")
table = []
for name, bodies, srp_k in stages:
    model = EphemerisModel(EPOCH, bodies=bodies, srp=srp_k, length_km=KM, time_s=TS)
    t = time.perf_counter()
    sol = jaxff.multiple_shooting(ephemeris_rhs, prev_x, prev_t, model, tol=tol, throw=False)
    dt = time.perf_counter() - t
    x, tt = np.asarray(sol.states), np.asarray(sol.times)
    moved = np.linalg.norm((x - prev_x)[:, :3], axis=1).max() * KM
    shift = np.abs(tt - prev_t).max() * TS
    d = np.asarray(sol.defects) * [KM, KM / TS]
    table.append((name, int(sol.iterations), d[:, 0].max(), d[:, 1].max(), moved, shift))
    print(f"{name:26s} {int(sol.iterations):6d} {d[:, 0].max() * 1e3:12.2e} {d[:, 1].max() * 1e6:15.2e} {moved:11.3f} {shift:12.2f} {dt:8.1f}"
          + ("" if bool(sol.converged) else "  NOT CONVERGED"))
    prev_x, prev_t = x, tt
diff = np.linalg.norm(prev_x[:, :3] * KM - np.asarray(full.states)[:, :3], axis=1).max()
print(f"\nthe last stage against the one-call answer: patches within {diff:.2f} km "
      "(minimum-norm Newton steps from different starts land on nearby members of the quasi-halo family)")""")

code(r"""fig, ax = plt.subplots(figsize=(8, 3.8))
ax.semilogy(range(1, len(table)), [r[4] for r in table[1:]], "o-")
ax.set_xticks(range(1, len(table))); ax.set_xticklabels([r[0] for r in table[1:]], rotation=20, fontsize=8)
ax.set_ylabel("largest patch displacement [km]"); ax.set_title("How far each stage moves the patches (first stage: from the mapped CR3BP patches, "
                                                             f"{table[0][4]:.0f} km)", fontsize=9)
plt.tight_layout()""")

md(r"""## 3. Station keeping of the 2027 quasi-halo in Monte Carlo

`jaxff.station_keeping_mc` (docs/station_keeping.md): the target-point method of Howell & Pernicka (1993), a burn
every 30 days aiming the position 60 days ahead back onto the reference, with 1-σ navigation errors of 1 km and
1 mm/s, 1 % magnitude and 1° pointing execution errors, injection 1 km and 1 mm/s. Truth and controller share the
DE421 model (Sun, Earth, Moon) — no model error, no SRP mismodelling, no momentum unloading. The reference is the
2027-01-01 quasi-halo of section 1, in the model's units (Earth-centred; times since the epoch).""")

code(r"""e = runs[(2027, 1, 1)]["e"]
t = time.perf_counter()
sk = jaxff.station_keeping_mc(ephemeris_rhs, e.model(), e.times_s / TS, e.states / SCALE, key=jax.random.PRNGKey(0),
                              n_samples=N_MC, length_km=KM, time_s=TS, interval_days=30.0, duration_days=SK_DAYS)
t_sk = time.perf_counter() - t
s = sk.summary()
print(f"{s['n_converged']}/{s['n_samples']} samples kept, {SK_DAYS:.0f} days, {len(sk.burn_times)} manoeuvres each, {t_sk:.1f} s (incl. compilation)")
print(f"ΔV per year: median {s['dv_per_year_median']:.3f} m/s/yr, p95 {s['dv_per_year_p95']:.3f}, max {s['dv_per_year_max']:.3f};"
      f" max deviation median {s['max_deviation_median_km']:.1f} km, p95 {s['max_deviation_p95_km']:.1f} km")
ok = np.asarray(sk.converged)
fig, axs = plt.subplots(1, 2, figsize=(13, 4.2))
axs[0].hist(np.asarray(sk.dv_per_year)[ok], bins=30 if not FAST else 12, color="C0", alpha=0.8)
for v, lab, c in [(s["dv_per_year_median"], "median", "k"), (s["dv_per_year_p95"], "p95", "r")]:
    axs[0].axvline(v, color=c, lw=1.2, label=f"{lab} {v:.3f} m/s/yr")
axs[0].set_xlabel("station-keeping ΔV [m/s per year]"); axs[0].set_ylabel("samples"); axs[0].legend()
axs[0].set_title(f"{N_MC} Monte Carlo samples, DE421 quasi-halo from 2027-01-01")
axs[1].plot(np.asarray(sk.check_times), np.asarray(sk.deviation)[ok][:20].T, lw=0.6)
axs[1].set_xlabel("t [days]"); axs[1].set_ylabel("deviation from the reference [km]"); axs[1].set_title("20 samples")
plt.tight_layout()""")

md(r"""Published station-keeping budgets for Sun–Earth L1/L2 missions, quoted from docs/station_keeping.md (see there for the
sources and what was and was not read):

| mission | orbit | ΔV for station keeping | source |
|---|---|---|---|
| SOHO | L1 halo (large) | "just over 2 m/s per year", manoeuvres about four times a year | Dunham & Roberts, *J. Astronautical Sciences* 49(1), 2001 |
| ISEE-3 | L1 halo | almost four times SOHO's (tight control) | same |
| ACE | L1 Lissajous | no m/s-per-year figure found; ~0.3 kg/year of hydrazine for ~613 kg (≈ 1 m/s/yr at Isp ≈ 220 s — the doc's conversion) | ACE weekly reports, 2012–2013 |
| JWST | L2 quasi-halo | no number read (station keeping every 21 days; a secondary source quotes 2–4 m/s/yr for SOHO and JWST) | Dichmann, Alberding & Yu, NASA GSFC, 2014 |
| Gaia | L2 Lissajous | no number found; maintenance about once a month | ESA Gaia mission operations pages |
| jaxff, CR3BP | L1 halo, thesis Table 3.3 | 0.067 m/s/yr median, 0.114 p95 (same errors and strategy) | docs/station_keeping.md |

The jaxff figures (CR3BP above, DE421 printed above the histogram) are ~30× below the flown budgets: no SRP or
attitude mismodelling, no momentum unloading, no model error between controller and truth, and navigation errors
likely better than flown — a lower bound of the strategy's cost, not a mission budget (docs/station_keeping.md:
a fully unmodelled SRP alone gives ~2.7 m/s/yr, SOHO's order).""")

md(r"""## 4. The formation flown in the real model

`e.chief(0)` is revolution 0 of the 2027 quasi-halo as a formation chief: the DE421 model seen in the Sun–EMB rotating
frame with the thesis's fixed length unit (`ephemeris_synodic_rhs`), so an OPTICs offset of ρ/`length_km` is ρ km at
every instant. The quasi-halo is not periodic, so the chief is `relative`: OPTICs makes the deputy's position
**relative to the chief** repeat after the revolution (~178 days). The deputies: the thesis's equilateral triangle
(ETF, 120° apart in the y–z plane) and square (SF, ±y, ±z) at ρ = 1 km (thesis Tables 4.2, 4.4), seven deputies in
one batch. SF 2 is the ETF's +z deputy again and SF 4 its mirror image: the relative motion at 1 km is linear, so ±δ
give ρ(t) curves that coincide (as do SF 1 and SF 3).

The chief integrates with 200 fixed Dopri8 steps per revolution (0.9 d): chief and deputy then share the step grid and
their integration errors cancel in the 1 km difference of two ~1.5·10⁸ km positions (barycentric, rotating). With the
adaptive integrator (rtol = 1e-13) the Newton iteration stalls at ~0.1 m, and OPTICs's default tolerance 1e-13
(≈ 1.5 cm) is below that floor, so 1e-12 (≈ 15 cm) is used. The flights are then propagated twice: with
`jaxff.propagate` (adaptive, 1e-13; each craft its own steps) and on a fixed step grid shared by all craft.""")

code(r"""STEPS = jaxff.Integrator(steps=200)
chief = e.chief(0, integrator=STEPS)
RHO = 1.0 / KM                                            # 1 km, nondimensional
forms = [jaxff.equilateral_triangle(RHO), jaxff.square(RHO)]
names = [f"ETF {k + 1}" for k in range(3)] + [f"SF {k + 1}" for k in range(4)]
offsets = jnp.concatenate([f.offsets() for f in forms])
t = time.perf_counter()
dep = jaxff.optics(chief, offsets, tol=1e-12)
print(f"OPTICs, {len(names)} deputies: iterations {np.asarray(dep.iterations)}, residual {np.round(np.asarray(dep.residual) * KM * 1e3, 3)} m, "
      f"{time.perf_counter() - t:.1f} s (incl. compilation)")
print(f"chief: revolution 0 from JD {EPOCH + float(chief.t0) * DAY:.1f}, {float(chief.period) * DAY:.2f} days")

t0, t1 = chief.t0, chief.t0 + chief.period
ts = jnp.linspace(t0, t1, N_T)
t = time.perf_counter()
fly = lambda x0: np.asarray(jaxff.propagate(chief.vector_field, x0, t0, t1, chief.args, ts=ts, rtol=1e-13, atol=1e-13).ys)
yc = fly(chief.state0)
rel = np.stack([fly(x0)[:, :3] - yc[:, :3] for x0 in dep.state0])          # (n, N_T, 3) nondimensional
rho = np.linalg.norm(rel, axis=-1) * KM
print(f"propagated chief + {len(names)} deputies (adaptive Dopri8, 1e-13) in {time.perf_counter() - t:.1f} s; "
      f"return error |ρ⃗(T) − ρ⃗(0)| = {np.round(np.linalg.norm(rel[:, -1] - rel[:, 0], axis=1) * KM * 1e3, 1)} m")

# The same flights on the fixed step grid of OPTICs (one Dopri8 step per sample interval; every craft the same steps).
seg = jaxff.Integrator(steps=1)
def grid_flights(x0s, ts_):
    step = lambda x, ab: (lambda y: (y, y))(seg.flow(chief.vector_field, x, ab[0], ab[1], chief.args))
    one = lambda x0: jnp.concatenate([x0[None], jax.lax.scan(step, x0, (ts_[:-1], ts_[1:]))[1]])
    return np.asarray(jax.jit(jax.vmap(one))(x0s))
x0s = jnp.concatenate([chief.state0[None], dep.state0])
yg = grid_flights(x0s, ts)
rel_g = yg[1:, :, :3] - yg[:1, :, :3]
print(f"fixed-step grid ({N_T - 1} steps): return error {np.round(np.linalg.norm(rel_g[:, -1] - rel_g[:, 0], axis=1) * KM * 1e3, 3)} m; "
      f"largest difference to the adaptive ρ⃗(t) {np.abs(rel_g - rel).max() * KM * 1e3:.1f} m")
if not FAST:   # the grid's own convergence: twice the steps
    y2 = grid_flights(x0s, jnp.linspace(t0, t1, 2 * N_T - 1))[:, ::2]
    print(f"grid with twice the steps: ρ⃗(t) changes by at most {np.abs(y2[1:, :, :3] - y2[:1, :, :3] - rel_g).max() * KM * 1e3:.2g} m")
for n, r in zip(names, np.linalg.norm(rel_g, axis=-1) * KM):
    print(f"  {n}: ρ from {r.min():.3f} to {r.max():.3f} km")""")

code(r"""days = (np.asarray(ts) - float(t0)) * DAY
fig = plt.figure(figsize=(16, 5))
ax = fig.add_subplot(1, 3, 1)
rho_g = np.linalg.norm(rel_g, axis=-1) * KM
for k, (n, r) in enumerate(zip(names, rho_g)):
    ax.plot(days, r, lw=0.9, color=f"C{k}", label=n)
    ax.plot(days, rho[k], ":", lw=1.2, color=f"C{k}")
ax.axhline(1.0, color="k", lw=0.5); ax.set_xlabel("t [days since 2027-01-01]"); ax.set_ylabel("ρ = |deputy − chief| [km]")
ax.legend(fontsize=7, ncol=2); ax.set_title("ρ(t) over one revolution (solid: shared grid, dotted: adaptive)", fontsize=10)
plotting.plot_relative_3d(rel_g[:3], ax=fig.add_subplot(1, 3, 2, projection="3d"), scale=KM, labels=names[:3]).set_title("ETF, relative motion")
plotting.plot_relative_3d(rel_g[3:], ax=fig.add_subplot(1, 3, 3, projection="3d"), scale=KM, labels=names[3:]).set_title("SF, relative motion")
fig.suptitle("Formation at 1 km in the DE421 model (Sun–EMB rotating axes, chief at the origin)")
plt.tight_layout()""")

md(r"""## What this shows, and its limits

* The CR3BP patches mapped into DE421 miss continuity by ~9 000 km and ~9.5 m/s; three Newton steps of the multiple
  shooter close every defect to below a millimetre (for every epoch; the patches move by ~40 000 km on the way), and
  the quasi-halo stays on the CR3BP halo to within a few thousand km of the instantaneous L1.
* The NRHO converges too (Moon-centred, 4–6 Newton steps) with a perilune within a few hundred km of the CR3BP one.
* The planets move the Sun–Earth patches by tens of km and SRP at 0.017 m²/kg by hundreds (the same amount per
  quarter of the area: the response is linear). The direct solve converges here, so the continuation is insurance
  for harder orbits and larger area-to-mass ratios; the staged and the direct answers differ by a few km (the
  minimum-norm Newton steps pick one member of a continuum of quasi-halos, which depends on the path).
* The station-keeping ΔV is the strategy's floor under perfect modelling (~0.07 m/s/yr median at full size against
  SOHO's ~2 m/s/yr): see the budgets table.
* A 1 km formation's relative motion is the difference of two ~1.5·10⁸ km positions: on a shared fixed step grid its
  return condition holds to centimetres and doubling the steps changes ρ⃗(t) by decimetres (full size), whereas
  separate adaptive integrations at 1e-13 scatter it by up to ~50 m (5 % of ρ). ρ(t) varies between ~0.1 and
  ~1.3 km over the revolution: OPTICs fixes the return, not the shape (as in thesis chapter 4).""")


nb = nbf.v4.new_notebook()
nb.cells = cells
nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "notebooks/05_ephemeris.ipynb")
