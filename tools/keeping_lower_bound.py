"""How little ΔV can keep the optimum ISF's deputy 2 in its band for ten periods? (issue 18)

The linear relative motion about the thesis's L1 chief (Table 4.1 z; Φ(t) by `jax.jacfwd` through
1 600 fixed Dopri8 steps per period, 400 samples per period), deputy 2 of the optimum ISF (ρ = 1 km,
α = 102.5°, β = 90°) from its OPTICs state, impulsive burns at t₀ + k T/b. Each burn is
Δv_k = −(w(t_k)·δx_k⁻)/|w_v|² w_v + [N_k, ŵ_v] a_k, a_k ∈ R³ (full freedom; the first term removes the
unstable component that arrived, so the map a → ρ(t) stays well conditioned over ten periods).

Two problems, both solved by the augmented Lagrangian (Powell–Hestenes–Rockafellar multipliers,
optimistix BFGS inside; the same method as `keep_formation`) on the exact affine model:

1. the keeping problem: min Σ|Δv_k| s.t. 0.95 ρ_min ≤ ρ(t) ≤ 1.05 ρ_max at every sample;
2. its convex relaxation: the upper bound only. ρ(t) is affine in a and |·| ≤ c is a second-order cone,
   the smoothed Σ|Δv_k| is convex: any local minimum is global, so its value is a LOWER BOUND on the
   ΔV of every plan with these burn epochs, whatever the optimiser.

Run: python tools/keeping_lower_bound.py (≈ 1 min on 2 cores). Measured 2026-12-24 (AMD EPYC, 2 cores):
problem 1, b = 1: 3.90e-4 m/s (SLSQP on the same model, 0.2 % inside the band: 3.94e-4); relaxation,
rigorous bound f_ε(z*) − nε: 1.49e-4 (b = 1), 1.37e-4 (b = 2), 1.37e-4 (b = 4), 1.36e-4 (b = 8) m/s, each
above the goal's 1e-4 m/s: no impulsive plan with these burn epochs meets it, in the linear model.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import jaxff
from jaxff._propagate import _rk8_fixed

jax.config.update("jax_enable_x64", True)

SE = jaxff.SUN_EARTH_THESIS
KM, VMS = SE.length_km, SE.length_km / SE.time_s * 1e3
NS, NP, DEPUTY = 400, 10, 1

orbit = jaxff.correct_halo(
    SE.mu, jnp.array([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]), 1.53, fix="z"
)
chief = jaxff.Chief.from_orbit(orbit)
T = float(chief.period)
modes = jaxff.floquet_modes(chief)
design = jaxff.design_formation(chief, jaxff.inclined_square(1 / KM, np.radians(102.5)))
x0 = np.asarray(design.state0)[DEPUTY] - np.asarray(chief.state0)
phi = np.asarray(
    jax.jacfwd(lambda s: _rk8_fixed(jaxff.cr3bp_rhs, s, 0.0, T / 1600, 1600, SE.mu, save=True)[::4])(chief.state0)
)
wu = np.asarray(modes.unstable_left)


def fly(a, b):
    """Relative positions at every sample of NP periods and the burns, for parameters a (NP b, 3)."""
    step = NS // b
    x, pos, dvs = x0.copy(), [], []
    for k in range(NP * b):
        s = (k % b) * step
        inv = np.linalg.inv(phi[s])
        w = wu @ inv
        wv = w[3:]
        null = np.linalg.svd(wv[None])[2][1:].T
        basis = np.concatenate([null, (wv / np.linalg.norm(wv))[:, None]], axis=1)
        dv = -(w @ x) / (wv @ wv) * wv + basis @ a[k]
        x = x.copy()
        x[3:] += dv
        dvs.append(dv)
        seg = phi[s : s + step + 1] @ inv @ x
        pos.append(seg[:-1, :3])
        x = seg[-1]
    pos.append(x[None, :3])
    return np.concatenate(pos), np.array(dvs)


def affine(b, na):
    """The exact affine model: positions and burns at a = 0 and their Jacobians (na free
    components per burn: 2, the plane that adds no unstable component, as `keep_formation`; 3, all)."""
    n = NP * b
    p0, d0 = fly(np.zeros((n, 3)), b)
    cols = [fly(np.pad(np.eye(na * n)[i].reshape(n, na), ((0, 0), (0, 3 - na))), b) for i in range(na * n)]
    jp = np.stack([c[0] - p0 for c in cols], -1)
    jd = np.stack([c[1] - d0 for c in cols], -1)
    return p0, d0, jp, jd


def solve(p0, d0, jp, jd, lo2, hi2, upper_only, eps=1e-3, outer=60):
    du = 1e-4 / VMS  # variables in units of 1e-4 m/s
    jp, jd, p0, d0 = jnp.asarray(jp * du), jnp.asarray(jd), jnp.asarray(p0), jnp.asarray(d0 / du)

    def f(z):
        v = d0 + jd @ z
        return jnp.sum(jnp.sqrt(jnp.sum(v * v, 1) + eps**2))

    def cons(z):  # ≥ 0
        r2 = jnp.sum((p0 + jp @ z) ** 2, 1)
        up = (hi2 - r2) / lo2
        return up if upper_only else jnp.concatenate([(r2 - lo2) / lo2, up])

    def lagrangian(z, a):
        lam, mu = a
        return f(z) + jnp.sum(jnp.maximum(0.0, lam - mu * cons(z)) ** 2 - lam**2) / (2 * mu)

    solver = optx.BFGS(rtol=1e-10, atol=1e-10)

    def body(c):
        k, z, lam, mu, viol_prev = c
        z = optx.minimise(lagrangian, solver, z, args=(lam, mu), max_steps=2000, throw=False).value
        g = cons(z)
        viol = jnp.max(jnp.maximum(-g, 0.0))
        return k + 1, z, jnp.maximum(0.0, lam - mu * g), jnp.where(viol > 0.25 * viol_prev, 10 * mu, mu), viol

    def cond(c):
        k, z, lam, _, viol = c
        return (k < outer) & ((viol > 1e-9) | (jnp.max(jnp.abs(jnp.minimum(lam, cons(z)))) > 1e-7) | (k < 2))

    z0 = jnp.zeros(jd.shape[-1])
    k, z, *_, viol = jax.jit(
        lambda: jax.lax.while_loop(cond, body, (0, z0, jnp.zeros(cons(z0).shape), 10.0, jnp.inf))
    )()
    dv = np.asarray(d0 + jd @ z) * du
    # min Σ|Δv| ≥ f_ε(z*) − n ε (f_ε ≥ Σ|Δv| − n ε everywhere, z* its global minimum on the convex relaxation)
    bound = (float(f(z)) - eps * d0.shape[0]) * 1e-4
    return float(np.sum(np.linalg.norm(dv, axis=1))) * VMS, bound, int(k), float(viol)


r1 = np.linalg.norm((phi @ x0)[:, :3], axis=1)
lo, hi = 0.95 * r1.min(), 1.05 * r1.max()
print(
    f"deputy {DEPUTY + 1}: one-period band {r1.min() * KM:.4f}–{r1.max() * KM:.4f} km, kept in {lo * KM:.4f}–{hi * KM:.4f} km"
)
for b, both in ((1, True), (1, False), (2, False), (4, False), (8, False)):
    t0 = time.perf_counter()
    model = affine(b, 2 if both else 3)
    dv, bound, k, viol = solve(*model, lo**2, hi**2, upper_only=not both)
    what = (
        "keeping problem (both bounds, 2 free components a burn):"
        if both
        else f"convex relaxation (upper bound only, all 3 components): every plan needs >= {bound:.3e} m/s;"
    )
    print(
        f"b = {b}: {what} ΔV {dv:.3e} m/s over {NP} periods ({k} multiplier updates, violation {viol:.1e}; "
        f"{time.perf_counter() - t0:.0f} s)"
    )
