"""jaxff side by side with scipy and heyoka, same run, same machine (issue 7).

    pip install -e ".[bench]"
    python benchmarks/run.py                 # all default cases, a table on stdout
    python benchmarks/run.py --json out.json --cases halo,optics,scan19

Each case: the median of repeated warm runs (JIT compiled beforehand; the first call's
time, i.e. the compile, is reported separately), the ratio against each peer measured in
this run, and each implementation's residual, so that the comparison is at equal accuracy.
Peers: scipy `solve_ivp` DOP853 with the 42 variational equations; heyoka.py Taylor
integration with `var_ode_sys` (tolerance 1e-15, its default), one Python-driven Newton
loop as for scipy. The thesis's published times (Appendix I, Matlab 2012a) are quoted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import leo  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _timing import timeit  # noqa: E402

MU = jaxff.SUN_EARTH_THESIS.mu
KM = jaxff.SUN_EARTH_THESIS.length_km
GUESS = np.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])  # Table 3.3 guess
CHIEF_L1 = np.array([0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0])  # Table 4.1
THESIS_TIMES = {  # Appendix I (Matlab 2012a), as published
    "halo": "Table A.4: 4 Newton iterations at 4.8 s/iteration (dt = 1 h over one period)",
    "leo": "Table A.6: 47.5 s (6 Newton iterations, 7.9 s/iteration, dt = 1 s over 99 min)",
}


def _timeit(fn, repeats):
    median, first, _, out = timeit(fn, repeats)
    return median, first, out


# --------------------------------------------------------------------------------------
# peers: the CR3BP with its variational equations


def _cr3bp_np(s):
    x, y, z, vx, vy, vz = s
    r1 = math.sqrt((x + MU) ** 2 + y * y + z * z)
    r2 = math.sqrt((x - 1 + MU) ** 2 + y * y + z * z)
    a = (1 - MU) / r1**3
    b = MU / r2**3
    return np.array(
        [vx, vy, vz, 2 * vy + x - a * (x + MU) - b * (x - 1 + MU), -2 * vx + y - a * y - b * y, -a * z - b * z]
    ), (a, b, r1, r2)


def _scipy_var_rhs(t, y):
    s = y[:6]
    f, (a, b, r1, r2) = _cr3bp_np(s)
    x, yy, z = s[:3]
    d1 = np.array([x + MU, yy, z])
    d2 = np.array([x - 1 + MU, yy, z])
    uxx = np.eye(3) * (1 - a - b)
    uxx[2, 2] = -a - b
    uxx += 3 * (1 - MU) * np.outer(d1, d1) / r1**5 + 3 * MU * np.outer(d2, d2) / r2**5
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = uxx
    A[3, 4], A[4, 3] = 2.0, -2.0
    phi = y[6:].reshape(6, 6)
    return np.concatenate([f, (A @ phi).ravel()])


def _scipy_flow_stm(s0, t1, tol):
    from scipy.integrate import solve_ivp

    sol = solve_ivp(
        _scipy_var_rhs, (0.0, t1), np.concatenate([s0, np.eye(6).ravel()]), method="DOP853", rtol=tol, atol=tol
    )
    y = sol.y[:, -1]
    return y[:6], y[6:].reshape(6, 6)


_HY = {}


def _heyoka_cr3bp():
    import heyoka as hy

    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    mu = hy.par[0]
    r1 = hy.sqrt((x + mu) ** 2 + y**2 + z**2)
    r2 = hy.sqrt((x - 1 + mu) ** 2 + y**2 + z**2)
    return [
        (x, vx),
        (y, vy),
        (z, vz),
        (vx, 2 * vy + x - (1 - mu) * (x + mu) / r1**3 - mu * (x - 1 + mu) / r2**3),
        (vy, -2 * vx + y - (1 - mu) * y / r1**3 - mu * y / r2**3),
        (vz, -(1 - mu) * z / r1**3 - mu * z / r2**3),
    ]


def _heyoka_integrator():
    if "ta" not in _HY:
        import heyoka as hy

        sys_ = _heyoka_cr3bp()
        t = time.perf_counter()
        _HY["ta"] = hy.taylor_adaptive(
            hy.var_ode_sys(sys_, hy.var_args.vars, order=1), list(GUESS), pars=[MU], compact_mode=True
        )
        _HY["build_s"] = time.perf_counter() - t
    return _HY["ta"]


def _heyoka_flow_stm(s0, t1):
    ta = _heyoka_integrator()
    ta.time = 0.0
    ta.state[:6] = s0
    ta.state[6:] = np.eye(6).ravel()
    ta.propagate_until(t1)
    return ta.state[:6].copy(), ta.state[6:].reshape(6, 6).copy()


def _newton_halo(flow_stm, tol=1e-12, max_iter=30):
    # Thesis 3.2.2 method 1 (x fixed): unknowns (z, ẏ, τ), residual (ẋ, ż, y)(τ).
    u = np.array([GUESS[2], GUESS[4], 1.53])
    for k in range(max_iter):
        s0 = np.array([GUESS[0], 0, u[0], 0, u[1], 0])
        xf, phi = flow_stm(s0, u[2])
        f = xf[[3, 5, 1]]
        res = np.max(np.abs(f))
        if res <= tol:
            return u, k, res
        fdot, _ = _cr3bp_np(xf)
        jac = np.column_stack([phi[[3, 5, 1]][:, [2, 4]], fdot[[3, 5, 1]]])
        u = u - np.linalg.solve(jac, f)
    return u, max_iter, res


def _newton_optics(flow_stm, chief_state, period, offset, tol=1e-13, max_iter=30, chief_stm=None):
    # With the chief's monodromy, every implementation starts from the same linear seed.
    r0 = chief_state[:3] + offset
    v = chief_state[3:].copy()
    if chief_stm is not None:
        v = v + np.linalg.solve(chief_stm[:3, 3:], (np.eye(3) - chief_stm[:3, :3]) @ offset)
    for k in range(max_iter):
        xf, phi = flow_stm(np.concatenate([r0, v]), period)
        f = xf[:3] - r0
        res = np.max(np.abs(f))
        if res <= tol:
            return v, k, res
        v = v - np.linalg.solve(phi[:3, 3:], f)
    return v, max_iter, res


# --------------------------------------------------------------------------------------
# cases


def _halo_peers(row, repeats):
    for name, fs in (("scipy", lambda s, t: _scipy_flow_stm(s, t, 1e-12)), ("heyoka", _heyoka_flow_stm)):
        try:
            pm, _, (u, k, res) = _timeit(lambda: _newton_halo(fs), max(1, repeats // 3))
            row[f"{name}_s"], row[f"{name}_residual"] = pm, float(res)
        except ImportError:
            row[f"{name}_s"] = None
    if row.get("heyoka_s"):
        row["met"] = row["jaxff_s"] <= row["heyoka_s"]
    return row


def case_halo(repeats):
    """The default call (`fixed_start=True`: an adaptive pass sizes the uniform steps, Newton on
    them, coarse then fine, jacfwd Jacobians through them, the adaptive residual and closure
    of the answer), beside the previous default as an opt-in (`fixed_start=False`: adaptive
    Newton throughout)."""
    g = jnp.asarray(GUESS)
    med, first, o = _timeit(lambda: jax.block_until_ready(jaxff.correct_halo(MU, g, 1.53, fix="x")), repeats)
    am, af, ao = _timeit(
        lambda: jax.block_until_ready(jaxff.correct_halo(MU, g, 1.53, fix="x", fixed_start=False)), repeats
    )
    row = dict(
        case="halo correction, Table 3.3 guess -> residual <= 1e-12 (default)",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_residual=float(o.residual),
        adaptive_s=am,
        adaptive_first_s=af,
        default_vs_adaptive_state=float(jnp.max(jnp.abs(o.state0 - ao.state0))),
        default_vs_adaptive_period=float(abs(o.period - ao.period)),
        goal="<= 1.0x heyoka",
        thesis=THESIS_TIMES["halo"],
    )
    row = _halo_peers(row, repeats)
    if row.get("heyoka_s"):
        row["adaptive_met"] = am <= row["heyoka_s"]
    row["rows"] = [
        dict(
            case="same, opt-in fixed_start=False (the previous default: adaptive Newton throughout)",
            jaxff_s=am,
            jaxff_first_s=af,
            heyoka_s=row.get("heyoka_s"),
            goal="<= 1.0x heyoka",
            met=row.get("adaptive_met", False),
        )
    ]
    return row


def case_halo_fixed(repeats):
    """Opt-in: `Integrator(steps=40)` (40 fixed Dopri8 steps per half period, no adaptive check)."""
    g = jnp.asarray(GUESS)
    ao = jaxff.correct_halo(MU, g, 1.53, fix="x", fixed_start=False)  # adaptive Newton throughout
    fast = jaxff.Integrator(steps=40)
    med, first, o = _timeit(
        lambda: jax.block_until_ready(jaxff.correct_halo(MU, g, 1.53, fix="x", integrator=fast)), repeats
    )
    row = dict(
        case="halo correction, Table 3.3 guess -> residual <= 1e-12 (opt-in: 40 fixed steps)",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_residual=float(o.residual),
        fixed_vs_adaptive_z0=float(abs(o.state0[2] - ao.state0[2])),
        goal="<= 1.0x heyoka",
        thesis=THESIS_TIMES["halo"],
    )
    return _halo_peers(row, repeats)


def _chief():
    orbit = jaxff.correct_halo(MU, jnp.asarray(CHIEF_L1), 1.53, fix="z")
    return jaxff.Chief.from_orbit(orbit), orbit


def case_optics(repeats):
    """The default call `optics(Chief.from_orbit(orbit), offset)` (chord steps with one autodiff
    Jacobian, adaptive Dopri8), beside the previous default (`method="newton"`) and the opt-in
    STM seed + `Integrator(steps=120)`, in the same run."""
    plain, orbit = _chief()
    off = jaxff.formation_offset(1.0 / KM, math.radians(-30.0), math.radians(90.0))
    med, first, d = _timeit(lambda: jax.block_until_ready(jaxff.optics(plain, off)), repeats)
    nm, _, nd = _timeit(lambda: jax.block_until_ready(jaxff.optics(plain, off, method="newton")), repeats)
    # The chief's monodromy (once per chief) seeds Newton; 120 fixed Dopri8 steps per period.
    chief = jaxff.Chief(plain.state0, plain.period, args=plain.args, integrator=jaxff.Integrator(steps=120)).with_stm()
    fm, _, fd = _timeit(lambda: jax.block_until_ready(jaxff.optics(chief, off)), repeats)
    row = dict(
        case="one deputy OPTICs (Table 4.1, 1 km), default",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_residual=float(d.residual),
        jaxff_iterations=int(d.iterations),
        previous_default_s=nm,
        default_vs_previous_v=float(jnp.max(jnp.abs(d.state0 - nd.state0))),
        stm_fixed120_s=fm,
        stm_fixed120_vs_default_v=float(jnp.max(jnp.abs(fd.state0 - d.state0))),
        goal="<= 5 ms",
        met=med <= 5e-3,
    )
    s0, T, o, phi = np.asarray(orbit.state0), float(orbit.period), np.asarray(off), np.asarray(chief.stm)
    for name, fs in (("scipy", lambda s, t: _scipy_flow_stm(s, t, 1e-13)), ("heyoka", _heyoka_flow_stm)):
        try:
            pm, _, (v, k, res) = _timeit(lambda: _newton_optics(fs, s0, T, o, chief_stm=phi), max(1, repeats // 3))
            row[f"{name}_s"], row[f"{name}_residual"] = pm, float(res)
        except ImportError:
            row[f"{name}_s"] = None
    return row


def _np_stats(rho, rho_req, axis):
    # The five statistics of formation_scan (σ, σ_req, max_dev, min, max), as jaxff's
    # _stats computes them (one pass of four reductions): the peers do the same work.
    d = rho - rho_req
    m1, m2 = d.mean(axis=axis), np.mean(d * d, axis=axis)
    lo, hi = rho.min(axis=axis), rho.max(axis=axis)
    return np.sqrt(np.maximum(m2 - m1 * m1, 0.0)), np.sqrt(m2), np.maximum(hi - rho_req, rho_req - lo), lo, hi


def _heyoka_scan(chief_state, period, offsets, n_samples):
    # The same scan with heyoka: OPTICs by the Newton loop above, then ρ(t) on a grid
    # (propagate_grid on the state part of a plain integrator).
    import heyoka as hy

    if "plain" not in _HY:
        sys_ = _heyoka_cr3bp()
        _HY["plain"] = hy.taylor_adaptive(sys_, list(GUESS), pars=[MU], compact_mode=True)
    ta = _HY["plain"]
    grid = np.linspace(0.0, period, n_samples)
    ta.time = 0.0
    ta.state[:] = chief_state
    chief = ta.propagate_grid(grid)[-1][:, :3]
    out = []
    for off in offsets:
        v, _, _ = _newton_optics(_heyoka_flow_stm, chief_state, period, off)
        ta.time = 0.0
        ta.state[:] = np.concatenate([chief_state[:3] + off, v])
        rho = np.linalg.norm(ta.propagate_grid(grid)[-1][:, :3] - chief, axis=1)
        out.append(_np_stats(rho, np.linalg.norm(off), 0)[0])
    return np.array(out)


def _heyoka_batch(var):
    # SIMD batch integrators (heyoka's batch mode, recommended_simd_size lanes).
    import heyoka as hy

    key = "batch_var" if var else "batch_plain"
    if key not in _HY:
        bs = hy.recommended_simd_size()
        sys_ = _heyoka_cr3bp()
        if var:
            sys_ = hy.var_ode_sys(sys_, hy.var_args.vars, order=1)
        _HY[key] = hy.taylor_adaptive_batch(
            sys_, np.zeros((42 if var else 6, bs)), pars=np.full((1, bs), MU), compact_mode=True
        )
    return _HY[key]


def _heyoka_scan_batch(chief_state, period, offsets, n_samples, tol=1e-13, max_iter=30):
    # The Newton scan in heyoka's batch mode: one lane per deputy, Newton on all lanes
    # together (a converged lane is frozen), then ρ(t) by a batch propagate_grid.
    tv, tp = _heyoka_batch(True), _heyoka_batch(False)
    bs = tv.batch_size
    grid = np.repeat(np.linspace(0.0, period, n_samples)[:, None], bs, axis=1)
    tp.set_time(0.0)
    tp.state[:] = chief_state[:, None]
    chief = tp.propagate_grid(grid)[-1][:, :3, :1]
    eye = np.eye(6).ravel()[:, None]
    out = np.empty(len(offsets))
    for i0 in range(0, len(offsets), bs):
        o = offsets[i0 : i0 + bs]
        m = len(o)
        r0 = chief_state[:3, None] + np.vstack([o, np.repeat(o[-1:], bs - m, axis=0)]).T
        v = np.repeat(chief_state[3:, None], bs, axis=1)
        done = np.zeros(bs, bool)
        for _ in range(max_iter):
            tv.set_time(0.0)
            tv.state[:6] = np.vstack([r0, v])
            tv.state[6:] = eye
            tv.propagate_until(period)
            f = tv.state[:3] - r0
            done |= np.max(np.abs(f), axis=0) <= tol
            if done.all():
                break
            phi = tv.state[6:].reshape(6, 6, bs)
            for j in np.flatnonzero(~done):
                v[:, j] -= np.linalg.solve(phi[:3, 3:, j], f[:, j])
        tp.set_time(0.0)
        tp.state[:] = np.vstack([r0, v])
        ys = tp.propagate_grid(grid)[-1]  # (n, 6, bs)
        rho = np.linalg.norm(ys[:, :3] - chief, axis=1)  # (n, bs)
        out[i0 : i0 + m] = _np_stats(rho, np.linalg.norm(r0 - chief_state[:3, None], axis=0), 0)[0][:m]
    return out


def _heyoka_scan_linear(chief_state, period, offsets, n_samples):
    # jaxff's method="linear" with heyoka and NumPy, same algorithm: the chief's STM on the
    # sample grid (one variational propagate_grid), δv = K δr, ρ(t)² = δrᵀ H(t) δr with
    # H = AᵀA, A(t) = Φ_rr(t) + Φ_rv(t) K, evaluated as one BLAS product (t, 6) @ (6, m).
    ta = _heyoka_integrator()
    ta.time = 0.0
    ta.state[:6] = chief_state
    ta.state[6:] = np.eye(6).ravel()
    phi = ta.propagate_grid(np.linspace(0.0, period, n_samples))[-1][:, 6:].reshape(n_samples, 6, 6)
    m = phi[-1]
    k = np.linalg.solve(m[:3, 3:], np.eye(3) - m[:3, :3])
    a = phi[:, :3, :3] + phi[:, :3, 3:] @ k
    h = np.einsum("tki,tkj->tij", a, a)
    hh = np.stack([h[:, 0, 0], h[:, 1, 1], h[:, 2, 2], 2 * h[:, 0, 1], 2 * h[:, 0, 2], 2 * h[:, 1, 2]], axis=1)
    o = offsets.T
    oo = np.stack([o[0] ** 2, o[1] ** 2, o[2] ** 2, o[0] * o[1], o[0] * o[2], o[1] * o[2]])
    return _np_stats(np.sqrt(hh @ oo), np.linalg.norm(offsets, axis=1), 0)[0]


def case_scan19(repeats):
    chief, orbit = _chief()
    grid = jnp.radians(jnp.arange(0.0, 181.0, 10.0))
    n = 4000
    # The linear scan with the fixed-step chief: Φ(t) by 129 Dopri8 steps and their dense output.
    fixed_chief = jaxff.Chief(chief.state0, chief.period, args=chief.args, integrator=jaxff.Integrator(steps=120))

    def lin():
        return jax.block_until_ready(
            jaxff.formation_scan(
                fixed_chief, 1.0 / KM, grid, grid, chunk=361, n_samples=n, progress=False, method="linear"
            ).sigma
        )

    def lin_adaptive():
        return jax.block_until_ready(
            jaxff.formation_scan(
                chief, 1.0 / KM, grid, grid, chunk=361, n_samples=n, progress=False, method="linear"
            ).sigma
        )

    def new():
        return jax.block_until_ready(
            jaxff.formation_scan(
                chief, 1.0 / KM, grid, grid, chunk=64, n_samples=n, progress=False, method="newton"
            ).sigma
        )

    def auto(rho_km):  # the default: linear + second-order bound + Newton where it exceeds 1e-4 ρ
        return lambda: jax.block_until_ready(
            jaxff.formation_scan(chief, rho_km / KM, grid, grid, chunk=64, n_samples=n, progress=False)
        )

    med, first, sig_lin = _timeit(lin, repeats)
    lam, _, sig_la = _timeit(lin_adaptive, repeats)
    nm, nf, sig = _timeit(new, 1)
    fast_chief = jaxff.Chief(
        chief.state0, chief.period, args=chief.args, integrator=jaxff.Integrator(steps=120)
    ).with_stm()  # seed + fixed steps

    def fast():
        return jax.block_until_ready(
            jaxff.formation_scan(
                fast_chief, 1.0 / KM, grid, grid, chunk=64, n_samples=n, progress=False, method="newton"
            ).sigma
        )

    fm, _, sig_fast = _timeit(fast, 1)
    # The previous Newton refinement (every lane in one vmapped Newton, rho(t) by diffrax's
    # SaveAt(ts)), same scan, for the same-run ratio.
    from jaxff.formation import _scan as _scan_mod

    current = _scan_mod._refine_chunk
    _scan_mod._refine_chunk = _scan_mod._refine_chunk_vmapped
    try:
        pm, _, sig_prev = _timeit(new, 1)
    finally:
        _scan_mod._refine_chunk = current
    am1, af1, auto1 = _timeit(auto(1.0), repeats)
    am1000, af1000, auto1000 = _timeit(auto(1000.0), 1)
    row = dict(
        case="19x19 alpha-beta scan, rho(t) ~hourly (4000 samples), L1 chief, linear, Integrator(steps=120)",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_method="linear (chief STM, Chief(integrator=Integrator(steps=120)))",
        linear_adaptive_s=lam,
        linear_fixed_vs_adaptive_sigma_max_rel=float(
            np.nanmax(np.abs(np.asarray(sig_lin) - np.asarray(sig_la)) / np.asarray(sig_la))
        ),
        newton_s=nm,
        newton_first_s=nf,
        auto_1km_s=am1,
        auto_1km_first_s=af1,
        auto_1km_refined=int(np.sum(np.asarray(auto1.refined))),
        auto_1km_vs_newton_sigma_max_rel=float(
            np.nanmax(np.abs(np.asarray(auto1.sigma) - np.asarray(sig)) / np.asarray(sig))
        ),
        auto_1000km_s=am1000,
        auto_1000km_first_s=af1000,
        auto_1000km_refined=int(np.sum(np.asarray(auto1000.refined))),
        auto_1000km_failed=int(auto1000.n_failed),
        auto_1000km_sigma_req_max_km=float(np.nanmax(np.asarray(auto1000.sigma_req)) * KM),
        newton_previous_s=pm,
        newton_vs_previous_sigma_max_rel=float(
            np.nanmax(np.abs(np.asarray(sig) - np.asarray(sig_prev)) / np.asarray(sig_prev))
        ),
        newton_fast_s=fm,
        newton_fast_vs_newton_sigma_max_rel=float(
            np.nanmax(np.abs(np.asarray(sig_fast) - np.asarray(sig)) / np.asarray(sig))
        ),
        linear_vs_newton_sigma_max_rel=float(
            np.nanmax(np.abs(np.asarray(sig_lin) - np.asarray(sig)) / np.asarray(sig))
        ),
        goal="<= 0.25 s warm, >= 2x faster than heyoka",
        n_samples=n,
    )
    try:
        a, b = np.meshgrid(np.asarray(grid), np.asarray(grid))
        offs = np.asarray(jaxff.formation_offset(1.0 / KM, a.ravel(), b.ravel()))
        s0, T = np.asarray(orbit.state0), float(orbit.period)
        sig_n, sig_l = np.asarray(sig).ravel(), np.asarray(sig_lin).ravel()
        t = time.perf_counter()
        hs = _heyoka_scan(s0, T, offs, n)
        row["heyoka_serial_s"] = time.perf_counter() - t
        _heyoka_scan_batch(s0, T, offs[:4], n)  # builds the batch integrators (LLVM compile) before timing
        row["heyoka_batch_s"], _, hb = _timeit(lambda: _heyoka_scan_batch(s0, T, offs, n), 1)
        row["heyoka_linear_s"], _, hl = _timeit(lambda: _heyoka_scan_linear(s0, T, offs, n), repeats)
        offs1000 = np.asarray(jaxff.formation_offset(1000.0 / KM, a.ravel(), b.ravel()))
        row["heyoka_batch_1000km_s"], _, _ = _timeit(lambda: _heyoka_scan_batch(s0, T, offs1000, n), 1)
        row["auto_1km_vs_heyoka_newton"] = am1 / min(row["heyoka_serial_s"], row["heyoka_batch_s"])
        row["newton_vs_heyoka_batch"] = nm / row["heyoka_batch_s"]  # goal <= 1 (issue 19)
        row["auto_1000km_vs_heyoka_batch_1000km"] = am1000 / row["heyoka_batch_1000km_s"]
        row["heyoka_vs_jaxff_sigma_max_rel"] = float(np.nanmax(np.abs(hs - sig_n) / sig_n))
        row["heyoka_batch_vs_serial_sigma_max_rel"] = float(np.nanmax(np.abs(hb - hs) / hs))
        row["heyoka_linear_vs_jaxff_linear_sigma_max_rel"] = float(np.nanmax(np.abs(hl - sig_l) / sig_l))
        # "the best heyoka implementation of the same scan": the fastest of the three.
        row["heyoka_s"] = min(row["heyoka_serial_s"], row["heyoka_batch_s"], row["heyoka_linear_s"])
        row["met"] = med <= 0.25 and 2 * med <= row["heyoka_s"]
    except ImportError:
        row["heyoka_s"] = None
        row["met"] = med <= 0.25
    hb, hb1000 = row.get("heyoka_batch_s"), row.get("heyoka_batch_1000km_s")
    best_newton = min(row["heyoka_serial_s"], hb) if hb else None
    row["rows"] = [
        dict(case="same, linear, adaptive chief", jaxff_s=lam),
        dict(
            case=f"same scan, default (method='auto'), 1 km: {row['auto_1km_refined']} of 361 refined; heyoka: its best Newton scan",
            jaxff_s=am1,
            jaxff_first_s=af1,
            heyoka_s=best_newton,
            goal="<= 0.5x heyoka's Newton",
            **({"met": am1 <= 0.5 * best_newton} if best_newton else {}),
        ),
        dict(
            case=f"same scan, default (method='auto'), 1 000 km: {row['auto_1000km_refined']} of 361 refined; heyoka: batch Newton",
            jaxff_s=am1000,
            jaxff_first_s=af1000,
            heyoka_s=hb1000,
            goal="<= 0.5x heyoka's Newton",
            **({"met": am1000 <= 0.5 * hb1000} if hb1000 else {}),
        ),
        dict(
            case="same scan, method='newton', 1 km; heyoka: batch-mode Newton",
            jaxff_s=nm,
            jaxff_first_s=nf,
            heyoka_s=hb,
            goal="<= 1.0x heyoka batch",
            **({"met": nm <= hb} if hb else {}),
        ),
    ]
    return row


def case_scan181(repeats):
    import resource

    chief, _ = _chief()
    grid = jnp.radians(jnp.arange(0.0, 181.0, 1.0))

    def run():
        return jax.block_until_ready(
            jaxff.formation_scan(
                chief, 1.0 / KM, grid, grid, chunk=1024, n_samples=4000, progress=False, method="linear"
            ).sigma
        )

    med, first, _ = _timeit(run, max(1, repeats // 5))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # GiB (ru_maxrss is KiB on Linux)
    return dict(
        case="181x181 (1 deg) scan, linear, 4000 samples",
        jaxff_s=med,
        jaxff_first_s=first,
        peak_rss_gib=peak,
        goal="<= 20 s, peak memory <= 4 GiB",
        met=med <= 20 and peak <= 4,
    )


_SWEEP_CHILD = """
import json, resource, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import jaxff
k, n_proc, coordinator, n_chief, n_samples = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
if n_proc > 1:
    jaxff.initialize_distributed(coordinator, n_proc, k)
guess = np.array(%r)
chiefs = []
for s in np.linspace(0.9, 1.1, n_chief):  # chief amplitudes: z of the Table 3.3 guess scaled, then corrected
    chiefs.append(jaxff.Chief.from_orbit(jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, jnp.array(guess * [1, 1, s, 1, 1, 1]), 1.53, fix="x")))
rhos = np.geomspace(1.0, 1000.0, 10) / jaxff.SUN_EARTH_THESIS.length_km
grid = np.radians(np.linspace(0.0, 180.0, 100))
kw = dict(chunk=4096, n_samples=n_samples)
jaxff.formation_sweep(chiefs[:1], rhos[:1], grid[:2], grid[:2], **kw)  # compiled: the chunk shape is the same
t = time.perf_counter()
sweep = jaxff.formation_sweep(chiefs, rhos, grid, grid, **kw)
jax.block_until_ready(sweep.sigma)
dt = time.perf_counter() - t
# the peak RSS of this process's own memory (VmHWM: ru_maxrss would carry the parent's peak over the fork)
hwm = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")]
print(json.dumps(dict(seconds=dt, designs=int(sweep.sigma.size), failed=sweep.n_failed,
                      maxrss_gib=(hwm[0] if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 2**20)))
"""


def _sweep_run(n_proc, n_chief, n_samples):
    # One sweep by `n_proc` fresh processes on this host (jax.distributed, gloo): each one's JSON line.
    import socket
    import subprocess

    with socket.socket() as s:
        s.bind(("localhost", 0))
        coordinator = f"localhost:{s.getsockname()[1]}"
    code = _SWEEP_CHILD % (GUESS.tolist(),)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # one CPU device per process
    args = [str(n_proc), coordinator, str(n_chief), str(n_samples)]
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(k), *args], env=env, stdout=subprocess.PIPE, text=True)
        for k in range(n_proc)
    ]
    return [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]


def case_sweep(repeats, n_chief=10, n_samples=4000):
    # 10 chiefs × 10 ρ × 100 β × 100 α = 10⁶ designs, linear, one process and two processes
    # (fresh processes; the sweep timed after a small warm-up sweep compiled its chunk).
    one = _sweep_run(1, n_chief, n_samples)[0]
    two = _sweep_run(2, n_chief, n_samples)
    n = one["designs"]
    t2 = max(r["seconds"] for r in two)
    return dict(
        case=f"{n_chief} chiefs x 10 rho x 100 x 100 sweep ({n:.0e} designs), linear, {n_samples} samples",
        jaxff_s=one["seconds"],
        jaxff_first_s=None,
        two_process_s=t2,
        us_per_design_1p=one["seconds"] / n * 1e6,
        us_per_design_2p=t2 / n * 1e6,
        speedup_2p=one["seconds"] / t2,
        peak_rss_gib_1p=one["maxrss_gib"],
        peak_rss_gib_2p=[r["maxrss_gib"] for r in two],
        failed=one["failed"],
        load_1min=_load(),
        # The issue's item: measure the time per design and the memory of a >= 1e6-design
        # linear sweep (it sets no speed goal for two processes). On this 2-core host one
        # process's XLA threads already use both cores, so two processes share the same two
        # cores: `speedup_2p` is reported, not judged (docs/distributed.md, "Measured").
        goal="1e6 designs, all converged, peak memory per process <= 4 GiB (time per design reported)",
        met=n >= 1e6 and one["failed"] == 0 and max(r["maxrss_gib"] for r in two + [one]) <= 4,
    )


def case_family(repeats):
    azs = jnp.linspace(1.0e5, 8.0e5, 400) / KM
    run = lambda: jax.block_until_ready(jaxff.halo_family_richardson(MU, 1, azs).state0)  # noqa: E731
    med, first, _ = _timeit(run, max(1, repeats // 3))
    fam = jaxff.halo_family_richardson(MU, 1, azs)
    # The same family with 30 fixed Dopri8 steps per half period.
    steps30 = jaxff.Integrator(steps=30)
    fixed = lambda: jax.block_until_ready(jaxff.halo_family_richardson(MU, 1, azs, integrator=steps30).state0)  # noqa: E731
    fm, ff, fs = _timeit(fixed, max(1, repeats // 3))
    return dict(
        case="L1 halo family, 400 members (Richardson guesses, one vmap)",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_residual=float(jnp.max(fam.residual)),
        converged=int(jnp.sum(fam.converged)),
        fixed_s=fm,
        fixed_first_s=ff,
        fixed_vs_adaptive_state=float(jnp.max(jnp.abs(fs - fam.state0))),
        goal="<= 2 s",
        met=med <= 2.0,
    )


FAMILY500_STEP = 1.5e-3  # tools/bench_continuation.py's fixed step: step = step_max never grows


def case_family500(repeats):
    """Issue 21's speed goal: a 500-member Earth–Moon L1 halo family, ≤ 5 s warm. The default
    row is `continue_family` from the corrected Richardson A_z = 0.01 orbit along +period with
    a fixed arclength step 1.5e-3 (step = step_max: it never grows, shrinks only on a
    rejection), as tools/bench_continuation.py runs it. Beside it: `halo_family_richardson`
    over 500 A_z = 0.01 … 0.05 (one vmapped correction, no continuation: the one-vmap path
    where it applies) and `catalogue_family` as `jaxff family --system earth-moon --point 2
    --family halo --branch south` runs it (its 200-member default; the warm call, the
    command's files not written). Each: the median of `repeats // 3` (≥ 2) warm calls and the
    first call of this process."""
    em = jaxff.EARTH_MOON
    s0, t0 = jaxff.richardson_halo(em.mu, 1, 0.01)
    start = jaxff.correct_halo(em.mu, s0, 0.5 * t0, fix="z")
    reps = max(2, repeats // 3)

    def cont():
        return jaxff.continue_family(
            start,
            direction="+period",
            system=em,
            step=FAMILY500_STEP,
            step_max=FAMILY500_STEP,
            max_members=500,
        )

    med, first, fam = _timeit(cont, reps)
    azs = jnp.linspace(0.01, 0.05, 500)
    rich = lambda: jax.block_until_ready(jaxff.halo_family_richardson(em.mu, 1, azs))  # noqa: E731
    rm, rf, rfam = _timeit(rich, reps)
    from jaxff.periodic import catalogue_family

    preset = jaxff.system_preset("earth-moon")
    cat = lambda: catalogue_family(preset, "halo", point=2, branch="south")  # noqa: E731
    cm, cf, cfam = _timeit(cat, reps)
    days = em.to_days
    return dict(
        case="continue_family, 500-member Earth–Moon L1 halo family (+period, fixed step 1.5e-3)",
        jaxff_s=med,
        jaxff_first_s=first,
        members=len(fam),
        converged=int(np.sum(np.asarray(fam.converged))),
        stop_reason=str(fam.stop_reason),
        rejected=int(fam.rejected),
        jaxff_residual=float(np.max(np.asarray(fam.residual))),
        period_days=[days(float(fam.period[0])), days(float(fam.period[-1]))],
        richardson500_converged=int(jnp.sum(rfam.converged)),
        richardson500_residual=float(jnp.max(rfam.residual)),
        catalogue_members=len(cfam),
        catalogue_converged=int(np.sum(np.asarray(cfam.converged))),
        catalogue_stop_reason=str(cfam.stop_reason),
        load_1min=_load(),
        goal="<= 5 s warm",
        met=med <= 5.0,
        rows=[
            dict(
                case="halo_family_richardson, 500 A_z = 0.01 … 0.05 (one vmap, no continuation)",
                jaxff_s=rm,
                jaxff_first_s=rf,
            ),
            dict(
                case=f"catalogue_family = `jaxff family --point 2 --family halo --branch south` ({len(cfam)} members)",
                jaxff_s=cm,
                jaxff_first_s=cf,
            ),
        ],
    )


def case_leo(repeats):
    c = leo.ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)
    pos = jnp.array([0.0, 0.8660254, 0.4330127])
    guess = leo.cw_velocity_guess(c, pos, "xz")

    def default():  # the default: OPTICs adaptive; 90 orbits on error-checked uniform steps, 100 samples/orbit
        d = leo.optics(c, pos, velocity_guess=guess)
        return jax.block_until_ready(leo.propagate_relative(c, d.state0, 90).states)

    def adaptive():  # the previous default: the 90 orbits by the adaptive Dopri8 solve (rtol 1e-12)
        d = leo.optics(c, pos, velocity_guess=guess)
        return jax.block_until_ready(leo.propagate_relative(c, d.state0, 90, stepping="adaptive").states)

    def fixed():  # 50 fixed Dopri8 steps per orbit in a lax.scan (OPTICs and propagation), no error control
        d = leo.optics(c, pos, velocity_guess=guess, integrator=jaxff.Integrator(steps=50))
        return jax.block_until_ready(
            leo.propagate_relative(c, d.state0, 90, integrator=jaxff.Integrator(steps=50 * 90)).states
        )

    dm, df, new = _timeit(default, repeats)  # first: the first call of the process (OPTICs compiles here)
    am, af, ref = _timeit(adaptive, repeats)
    med, ff, fx = _timeit(fixed, repeats)
    return dict(
        case="LEO OPTICs + 90-orbit J2 relative propagation (default: error-checked uniform Dopri8)",
        jaxff_s=dm,
        jaxff_first_s=df,
        adaptive_s=am,
        adaptive_first_s=af,
        fixed50_s=med,
        fixed50_first_s=ff,
        default_vs_adaptive_max_km=float(jnp.max(jnp.abs(new[:, :3] - ref[:, :3]))),
        default_vs_adaptive_max_km_s=float(jnp.max(jnp.abs(new[:, 3:] - ref[:, 3:]))),
        fixed_vs_adaptive_max_km=float(jnp.max(jnp.abs(fx[:, :3] - ref[::2, :3]))),
        goal="<= 50 ms",
        met=dm <= 0.05,
        thesis=THESIS_TIMES["leo"],
        rows=[
            dict(
                case="same, previous default (adaptive Dopri8 rtol 1e-12, stepping='adaptive')",
                jaxff_s=am,
                jaxff_first_s=af,
            ),
            dict(case="same, opt-in Integrator(steps=50) per orbit, no error control", jaxff_s=med, jaxff_first_s=ff),
        ],
    )


def case_gradient(repeats):
    chief, _ = _chief()
    a, b = jnp.asarray(math.radians(100.0)), jnp.asarray(0.0)
    f = lambda: jax.block_until_ready(jaxff.formation_objective(chief, 1.0 / KM, a, b))  # noqa: E731
    g = lambda: jax.block_until_ready(jaxff.formation_gradient(chief, 1.0 / KM, a, b))  # noqa: E731
    fm, ff, _ = _timeit(f, repeats)
    gm, gf, _ = _timeit(g, repeats)
    return dict(
        case="gradient of sigma_req w.r.t. (alpha, beta) through OPTICs",
        jaxff_s=gm,
        jaxff_first_s=gf,
        forward_s=fm,
        forward_first_s=ff,
        ratio_to_forward=gm / fm,
        goal="<= 3x one forward solve",
        met=gm / fm <= 3,
    )


# --------------------------------------------------------------------------------------
# issue 17: the real solar system (DE421)

SE = jaxff.SUN_EARTH_THESIS
HALO_L1_33 = np.array([0.991841763696132, 0, -0.001543996135220, 0, -0.010527737547337, 0])  # Table 3.3
EPOCH_2027 = 2461406.5  # 2027-01-01 TDB
EPH_REVS = 10

# Runs in a fresh interpreter: the first call of to_ephemeris with nothing compiled.
_FRESH_EPHEMERIS = """
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
cache = jax.config.jax_compilation_cache_dir
if not cache:
    jax.config.update("jax_enable_compilation_cache", False)
else:
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
import numpy as np
import jaxff
if cache:  # as a user turns jaxff's caches on: the compilation cache and the exported programs
    jaxff.enable_compilation_cache()
t0 = time.perf_counter()
orbit = jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, np.array(%r), 3.06 / 2)
t1 = time.perf_counter()
e = jaxff.to_ephemeris(orbit, %r, %d, system=jaxff.SUN_EARTH_THESIS)
t2 = time.perf_counter()
print(json.dumps(dict(first_s=t2 - t1, halo_first_s=t1 - t0, import_to_result_s=t2 - t0, cache=cache,
                      max_defect=e.max_defect, converged=bool(e.converged))))
"""


def _fresh_first_call(n_revs, cache_dir=None):
    """to_ephemeris's first call in a new Python process (no persistent compilation cache
    unless `cache_dir`, then with that one)."""
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    if cache_dir is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = cache_dir
    code = _FRESH_EPHEMERIS % (HALO_L1_33.tolist(), EPOCH_2027, n_revs)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _load():
    return os.getloadavg()[0]


def _timeit_cpu(fn, repeats):
    """As `_timeit`, plus the median process CPU time (all threads) of the warm runs: on
    the shared 2-core VM the wall time of a multi-threaded XLA program swings with the
    load far more than its CPU time."""
    t = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu), first, out, wall


def _halo_l1():
    return jaxff.correct_halo(SE.mu, jnp.asarray(HALO_L1_33), 3.06 / 2)


def _ephemeris_guess(orbit, epoch, n_revs, ppr=8):
    """jaxff's own initial guess of to_ephemeris (the same patches and frame map): patch
    times (s after epoch) and Earth-centred ICRF states (km, km/s)."""
    from jaxff.ephemeris import _transition as tr
    from jaxff.ephemeris._model import frame_primaries, shared_de421

    L, T = float(SE.length_km), float(SE.time_s)
    x_syn, tau, _ = tr._patches(orbit, n_revs, ppr, float(SE.mu))
    eph = shared_de421()
    e0 = jnp.asarray(float(epoch)) - eph.jalpha
    prim = frame_primaries(SE)
    times_s = np.asarray(tau) * T
    x_icrf = tr._patches_to_icrf(eph, jnp.asarray(x_syn), jnp.asarray(times_s), e0, prim, "earth", L, T)
    return times_s, np.asarray(x_icrf)


def case_ephemeris(repeats):
    revs = int(os.environ.get("JAXFF_BENCH_EPH_REVS", EPH_REVS))
    load0 = _load()
    fresh = _fresh_first_call(revs)
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        _fresh_first_call(revs, cache)  # fills the persistent cache
        cached = _fresh_first_call(revs, cache)
    orbit = _halo_l1()
    run = lambda: jax.block_until_ready(jaxff.to_ephemeris(orbit, EPOCH_2027, revs, system=SE))  # noqa: E731
    load1 = _load()
    med, cpu, first_here, e, walls = _timeit_cpu(run, max(3, repeats // 3))
    load2 = _load()
    row = dict(
        case=f"to_ephemeris: {revs} revs of the Table 3.3 L1 halo at 2027-01-01 (DE421, Sun+Earth+Moon)",
        jaxff_s=med,
        jaxff_cpu_s=cpu,
        jaxff_warm_runs_s=walls,
        jaxff_first_s=fresh["first_s"],
        jaxff_first_in_run_s=first_here,
        jaxff_first_persistent_cache_s=cached["first_s"],
        jaxff_iterations=int(e.iterations),
        patches=int(e.states.shape[0]),
        jaxff_max_defect_km_kms=list(e.max_defect),
        converged=bool(e.converged),
        goal="<= 10 s warm, <= 30 s first call, >= 10x scipy (same algorithm)",
        compilation_cache_in_run=jax.config.jax_compilation_cache_dir,
    )
    # The peer: scipy DOP853 + 36 variational equations, the same minimum-norm Newton with
    # free patch times, from jaxff's own initial guess, run to equal defects: its stopping
    # tolerance is the largest |Δr| (km) and |Δv| (km/s) of jaxff's answer (jaxff stops on
    # the ∞-norm of each defect ≤ 1 cm, 1 µm/s, scipy_ephemeris on the 2-norm). Serial: one
    # arc after another, one core.
    try:
        import scipy_ephemeris as se
    except ImportError:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import scipy_ephemeris as se
    times_s, states = _ephemeris_guess(orbit, EPOCH_2027, revs)
    tol_r, tol_v = (max(a, b) for a, b in zip(e.max_defect, (1e-5, 1e-9)))
    t, c = time.perf_counter(), time.process_time()
    ref = se.multiple_shooting_scipy(EPOCH_2027, times_s, states, tol_pos_km=tol_r, tol_vel_kms=tol_v, max_iter=30)
    row["scipy_s"] = time.perf_counter() - t
    row["scipy_cpu_s"] = time.process_time() - c
    row["ratio_scipy_over_jaxff_cpu"] = row["scipy_cpu_s"] / cpu
    row["scipy_tol_km_kms"] = [tol_r, tol_v]
    row["scipy_history_km_kms"] = ref.history
    load3 = _load()
    row["scipy_iterations"] = ref.iterations
    row["scipy_converged"] = bool(ref.converged)
    row["scipy_max_defect_km_kms"] = [float(ref.defects[:, 0].max()), float(ref.defects[:, 1].max())]
    row["scipy_vs_jaxff_state_km"] = float(np.max(np.abs(ref.states[:, :3] - np.asarray(e.states)[:, :3])))
    row["scipy_nfev"] = int(ref.nfev)
    row["ratio_scipy_over_jaxff"] = row["scipy_s"] / med
    row["load_1min"] = [load0, load1, load2, load3]
    row["met"] = med <= 10 and fresh["first_s"] <= 30 and row["ratio_scipy_over_jaxff"] >= 10
    return row


def case_keeping(repeats):
    """`keep_formation`: the optimum inclined square (4 deputies, 1 km, α = 102.5°) kept 10
    periods of the Table 4.1 chief (≈ 4.9 years), one burn per period, the default band (the
    one-period band ±5 %), beside the "optics" baseline flown the same way in the same run."""
    chief, _ = _chief()
    design = jaxff.design_formation(chief, jaxff.inclined_square(1.0 / KM, math.radians(102.5)))
    vms = KM / float(jaxff.SUN_EARTH_THESIS.time_s) * 1e3
    load0 = _load()
    med, first, r = _timeit(
        lambda: jax.block_until_ready(jaxff.keep_formation(chief, design, 10)), max(1, repeats // 3)
    )
    bm, bfirst, b = _timeit(
        lambda: jax.block_until_ready(jaxff.keep_formation(chief, design, 10, method="optics")), max(1, repeats // 3)
    )
    dv, dvb = np.asarray(r.dv_total) * vms, np.asarray(b.dv_total) * vms
    # Peers: the integration work of ONE linearisation of the plan in scipy and heyoka — every
    # deputy's 10 one-period arcs with their STMs (jaxff's plan: one linearisation, 2-3 re-flights
    # and the optimiser) — a lower bound of a Python planner of the same kind.
    starts = (
        np.asarray(chief.state0) + np.asarray(r.burn_states) + np.pad(np.asarray(r.burn_dv), ((0, 0), (0, 0), (3, 0)))
    ).reshape(-1, 6)
    peers = {}
    for name, fs in (("scipy", lambda x, t: _scipy_flow_stm(x, t, 1e-13)), ("heyoka", _heyoka_flow_stm)):
        try:
            peers[f"{name}_s"] = _timeit(lambda fs=fs: [fs(x, float(chief.period)) for x in starts], 1)[0]
        except ImportError:
            peers[f"{name}_s"] = None
    return dict(
        case="keep_formation: optimum ISF, 4 deputies x 10 periods, 1 burn/period (optimised)",
        **peers,
        peer_arcs=int(starts.shape[0]),
        jaxff_s=med,
        jaxff_first_s=first,
        optics_s=bm,
        optics_first_s=bfirst,
        dv_optimised_ms=dv.tolist(),
        dv_optics_ms=dvb.tolist(),
        total_ratio=float(dv.sum() / dvb.sum()),
        converged=np.asarray(r.converged).tolist(),
        load_1min=[load0, _load()],
        goal="<= 10 s warm",
        met=med <= 10,
    )


def case_station_keeping(repeats):
    from jaxff.ephemeris import ephemeris_rhs

    orbit = _halo_l1()
    e = jaxff.to_ephemeris(orbit, EPOCH_2027, EPH_REVS, system=SE)
    L, T = float(SE.length_km), float(SE.time_s)
    scale = np.array([L, L, L, L / T, L / T, L / T])
    model = e.model()
    ref_t = jnp.asarray(e.times_s) / T
    ref_x = jnp.asarray(e.states) / scale

    def run():
        r = jaxff.station_keeping_mc(
            ephemeris_rhs,
            model,
            ref_t,
            ref_x,
            key=jax.random.PRNGKey(0),
            n_samples=1000,
            length_km=L,
            time_s=T,
            duration_days=730.5,
        )
        return jax.block_until_ready(r)

    load0 = _load()
    med, cpu, first, r, walls = _timeit_cpu(run, max(1, repeats // 4))
    s = r.summary()
    return dict(
        case="station_keeping_mc: 1000 samples x 2 years on the 2027 quasi-halo (DE421), default strategy/errors",
        jaxff_s=med,
        jaxff_cpu_s=cpu,
        jaxff_warm_runs_s=walls,
        jaxff_first_s=first,
        burns=int(r.burn_times.shape[0]),
        summary=s,
        load_1min=[load0, _load()],
        goal="<= 60 s",
        met=med <= 60 and first <= 60,
    )


# --------------------------------------------------------------------------------------
# hiten (issue 19 item 4): each library in its own process (benchmarks/hiten_peer.py)

HITEN_ROWS = (
    ("own", "own analytic guess + correction"),
    ("same", "correction, same guess (hiten's)"),
    ("family", "100-member halo family"),
    ("family500", "500-member halo family (continuation)"),
    ("manifold", "manifold, 100 trajectories (each library's default samples)"),
    ("manifold_equal", "manifold, 100 trajectories × 4 713 samples (hiten's output)"),
    ("manifold_loose", "same, opt-in Integrator(rtol=1e-9, atol=1e-9)"),
    ("dense", "10 periods, 10 000 samples"),
    ("dense_loose", "same, opt-in rtol = atol = 1e-9"),
)
_HITEN_SAME_AS = dict(manifold_equal="manifold", manifold_loose="manifold", dense_loose="dense")


def _peer(args):
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(here), os.environ.get("PYTHONPATH", "")]))
    p = subprocess.run(
        [sys.executable, os.path.join(here, "hiten_peer.py"), *args], capture_output=True, text=True, env=env
    )
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("JSON:")]
    if p.returncode or not lines:
        raise RuntimeError(f"hiten_peer.py {args[0]} failed:\n{p.stderr[-3000:]}")
    return json.loads(lines[-1][5:])


def _closure_scipy(mu, state0, period, tol=1e-13):
    """max|X(T) − X(0)| of an independent scipy DOP853 propagation at rtol = atol = `tol`."""
    from scipy.integrate import solve_ivp

    s0 = np.asarray(state0, dtype=float)
    sol = solve_ivp(lambda t, s: _cr3bp_np_mu(s, mu), (0.0, period), s0, method="DOP853", rtol=tol, atol=tol)
    return float(np.max(np.abs(sol.y[:, -1] - s0)))


def _cr3bp_np_mu(s, mu):
    x, y, z, vx, vy, vz = s
    r1 = math.sqrt((x + mu) ** 2 + y * y + z * z)
    r2 = math.sqrt((x - 1 + mu) ** 2 + y * y + z * z)
    a, b = (1 - mu) / r1**3, mu / r2**3
    return [vx, vy, vz, 2 * vy + x - a * (x + mu) - b * (x - 1 + mu), -2 * vx + y - a * y - b * y, -a * z - b * z]


def case_design(repeats):
    """The `jaxff design` command (its defaults: the Table 4.1 L1 chief, the ISF formation,
    five figures) as a user runs it: a fresh process each time, first with an empty
    compilation cache (cold), then `repeats // 3` (≥ 2) times with the cache that run filled
    (warm, the median). Beside it: the process that only imports the command (jax, diffrax,
    equinox, jaxff), the floor of any run."""
    import subprocess
    import tempfile

    def run(args, env):
        t = time.perf_counter()
        subprocess.run(args, env=env, check=True, capture_output=True, text=True)
        return time.perf_counter() - t

    with tempfile.TemporaryDirectory(prefix="jaxff-design-") as tmp:
        env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION", "JAX_PERSISTENT"))}
        env["JAXFF_CACHE_DIR"] = os.path.join(tmp, "cache")
        cmd = [sys.executable, "-m", "jaxff._cli", "design", "--out", os.path.join(tmp, "out")]
        cold = run(cmd, env)
        warm = [run(cmd, env) for _ in range(max(2, repeats // 3))]
        imp = [run([sys.executable, "-c", "import jaxff._cli"], env) for _ in range(3)]
    med = statistics.median(warm)
    return dict(
        case="`jaxff design` (defaults), fresh process, warm compilation cache",
        jaxff_s=med,
        jaxff_first_s=cold,
        jaxff_warm_runs_s=warm,
        import_s=statistics.median(imp),
        load_1min=_load(),
        goal="<= 5 s warm",
        met=med <= 5.0,
    )


def case_hiten(repeats):
    """jaxff (default calls) against hiten 0.5.4 (its defaults), Earth–Moon L1 halo, A_z = 0.05."""
    import importlib.util

    if importlib.util.find_spec("hiten") is None:
        return dict(
            case="hiten peer (hiten not installed: pip install -e '.[bench]')",
            jaxff_s=None,
            jaxff_first_s=None,
            goal="jaxff >= 3x faster than hiten on every row",
            met=False,
        )
    hi = _peer(["hiten", "--repeats", str(repeats)])
    mu = hi["mu"]
    jx = _peer(
        [
            "jaxff",
            *("--repeats", str(repeats), "--mu", repr(mu), "--guess", json.dumps(hi["guess"])),
            *("--family500-seed", json.dumps(hi["family500_seed"])),
        ]
    )
    rows = {}
    for key, label in HITEN_ROWS:
        r = dict(case=label)
        for lib, out in (("jaxff", jx), ("hiten", hi)):
            d = out[_HITEN_SAME_AS.get(key, key) if lib == "hiten" else key]
            r[f"{lib}_s"], r[f"{lib}_first_s"] = d["warm_s"], d["first_s"]
            if key in ("own", "same"):  # accuracy: closure by scipy DOP853 at 1e-13
                r[f"{lib}_closure"] = _closure_scipy(mu, d["state0"], d["period"])
            elif key in ("family", "family500"):  # the largest member's closure
                r[f"{lib}_members"] = d["members"]
                r[f"{lib}_closure"] = _closure_scipy(mu, d["last_state0"], d["last_period"])
            else:  # manifold, dense: drift of the Jacobi constant along the samples
                r[f"{lib}_samples"] = d.get("samples")
                r[f"{lib}_jacobi_drift"] = d["jacobi_drift"]
                if "trajectories" in d:
                    r[f"{lib}_trajectories"] = d["trajectories"]
        r["hiten_over_jaxff"] = r["hiten_s"] / r["jaxff_s"]
        rows[key] = r
    print(
        "\n| case | jaxff | hiten | jaxff is faster by | jaxff first | hiten first | accuracy jaxff | accuracy hiten |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for key, r in rows.items():
        acc = "closure" if key in ("own", "same", "family", "family500") else "jacobi_drift"
        print(
            f"| {r['case']} | {_fmt(r['jaxff_s'])} | {_fmt(r['hiten_s'])} | {r['hiten_over_jaxff']:.1f}× | "
            f"{_fmt(r['jaxff_first_s'])} | {_fmt(r['hiten_first_s'])} | {acc} {r['jaxff_' + acc]:.1e} | "
            f"{r['hiten_' + acc]:.1e} |"
        )
    f5 = rows["family500"]
    print(
        f"500-member continuation: jaxff {f5['jaxff_members']} members to z0 {jx['family500']['last_state0'][2]:.6f} "
        f"(stop_reason {jx['family500']['stop_reason']}), hiten {f5['hiten_members']} members to z0 "
        f"{hi['family500']['last_state0'][2]:.6f}; z range {hi['family500_seed']['state0'][2]:.6f} … "
        f"{hi['family500_seed']['z1']:.6f}, step dz {hi['family500_seed']['dz']:.3e}"
    )
    print(f"imports: jaxff {jx['import_s']:.1f} s, hiten {hi['import_s']:.1f} s; load {_load()}\n")
    # The goal (issue 19) is on its default calls (the opt-in rows are shown beside them);
    # issue 21's 500-member continuation row sets no ratio goal ("compare with hiten's
    # continuation in the same run"): reported as `family500_speedup`, not judged here.
    worst = min(r["hiten_over_jaxff"] for k, r in rows.items() if not k.endswith("_loose") and k != "family500")
    return dict(
        case="hiten peer: Earth–Moon L1 halo A_z = 0.05, worst issue-19 row (jaxff/hiten time)",
        jaxff_s=rows["own"]["jaxff_s"],
        jaxff_first_s=rows["own"]["jaxff_first_s"],
        hiten_rows=rows,
        hiten_import_s=hi["import_s"],
        jaxff_import_s=jx["import_s"],
        worst_speedup=worst,
        family500_speedup=rows["family500"]["hiten_over_jaxff"],
        load_1min=_load(),
        goal="jaxff >= 3x faster than hiten on every issue-19 row",
        met=worst >= 3.0,
    )


def case_torus(repeats):
    """`quasi_halo_torus(chief, size)` (defaults: 11 points, 2 arcs, the chief's adaptive Dopri8)
    around the Table 4.1 chief at 1 km (the default row: first call and warm median), 100 km
    and 1 000 km (warm), and with `Integrator(steps=60)` (60 fixed Dopri8 steps per arc).
    Peers: the integration work alone of the same solve in scipy and heyoka — as many
    Newton iterations (+1 evaluation) of N·arcs arcs with their STMs (Encke's relative form and
    an absolute deputy are the same work) — a lower bound of a Python GMOS solve."""
    plain, _ = _chief()
    fast = jaxff.Chief(plain.state0, plain.period, args=plain.args, integrator=jaxff.Integrator(steps=60))
    med, first, times, t1 = timeit(lambda: jax.block_until_ready(jaxff.quasi_halo_torus(plain, 1.0 / KM)), repeats)
    rows, km_rows = [], {}
    for km in (100.0, 1000.0):
        m, _, t = _timeit(lambda km=km: jax.block_until_ready(jaxff.quasi_halo_torus(plain, km / KM)), repeats)
        km_rows[km] = (m, t)
    fm, ffirst, tf = _timeit(lambda: jax.block_until_ready(jaxff.quasi_halo_torus(fast, 1.0 / KM)), repeats)
    for label, (m, t) in (("100 km", km_rows[100.0]), ("1 000 km", km_rows[1000.0]), ("1 km, steps=60", (fm, tf))):
        rows.append(
            dict(
                case=f"quasi-halo torus {label}",
                jaxff_s=m,
                jaxff_iterations=int(t.iterations),
                rotation=float(t.rotation),
                invariance_error=float(t.invariance_error),
            )
        )
    rows[-1]["jaxff_first_s"] = ffirst
    row = dict(
        case="quasi-halo torus, 1 km (Table 4.1 chief, 11 points, 2 arcs)",
        jaxff_s=med,
        jaxff_first_s=first,
        jaxff_min_s=min(times),
        load_1min=_load(),
        jaxff_iterations=int(t1.iterations),
        rotation=float(t1.rotation),
        invariance_error=float(t1.invariance_error),
        condition=float(t1.condition),
        goal="<= 5 s warm",
        met=med <= 5.0,
        rows=rows,
    )
    # The peers' integrations: (iterations + 1) × N × arcs arcs of T/arcs with STMs.
    n, arcs, span = t1.relative.shape[0], 2, float(plain.period) / 2
    starts = np.asarray(t1.circle)
    work = (int(t1.iterations) + 1) * arcs
    for name, fs in (("scipy", lambda s, t: _scipy_flow_stm(s, t, 1e-13)), ("heyoka", _heyoka_flow_stm)):
        try:
            pm, _, _ = _timeit(lambda fs=fs: [fs(x, span) for _ in range(work) for x in starts], max(1, repeats // 3))
            row[f"{name}_s"] = pm
        except ImportError:
            row[f"{name}_s"] = None
    row["peer_arcs"] = work * n
    return row


CASES = dict(
    halo=case_halo,
    halo_fixed=case_halo_fixed,
    optics=case_optics,
    scan19=case_scan19,
    scan181=case_scan181,
    sweep=case_sweep,
    family=case_family,
    family500=case_family500,
    leo=case_leo,
    gradient=case_gradient,
    ephemeris=case_ephemeris,
    station_keeping=case_station_keeping,
    keeping=case_keeping,
    design=case_design,
    hiten=case_hiten,
    torus=case_torus,
)


def _fmt(v, unit="s"):
    if v is None:
        return "—"
    return f"{v * 1e3:.1f} ms" if v < 1 else f"{v:.2f} s"


_COLD_WARM_CHILD = """
import json, sys, time
t0 = time.perf_counter()
sys.modules["heyoka"] = None  # the heyoka peers' imports fail: skipped (the ephemeris case's scipy peer runs)
sys.path.insert(0, %r)
import jaxff, run
def _skip(*a, **k):
    raise ImportError("peer skipped")
run._scipy_flow_stm = _skip  # the scipy peer (scipy itself stays: jax.scipy imports it)
folder = jaxff.enable_compilation_cache()
from jax import monitoring
events = {}
def count(event, **kw):
    events[event.rsplit("/", 1)[-1]] = events.get(event.rsplit("/", 1)[-1], 0) + 1
monitoring.register_event_listener(count)
t1 = time.perf_counter()
row = run.CASES[%r](1)
t2 = time.perf_counter()
print(json.dumps(dict(first_s=row.get("jaxff_first_s"), warm_s=row.get("jaxff_s"),
                      first_cached_s=row.get("jaxff_first_persistent_cache_s"), import_s=t1 - t0,
                      case_s=t2 - t1, cache=folder,
                      requests=events.get("compile_requests_use_cache", 0), hits=events.get("cache_hits", 0))))
"""

#: Cases whose first call is measured in processes of their own, with their own caches: the
#: 10⁶-design sweep (no first-call goal), `jaxff design` (its row is its own cold/warm pair)
#: and hiten (its peer processes). `--cold-warm` leaves them out.
_OWN_PROCESS_CASES = ("sweep", "design", "hiten")


def _cold_warm_verdict(row):
    """(warm first call, its overhead over the warm call, met) of a `cold_warm` row. The goal
    (issue 19: "every solver's first call in a process with a warm cache is ≤ 1 s") is
    judged on what compilation adds: first call − warm call ≤ 1 s; for the cases whose warm
    call is well under 1 s that is the first call ≤ 1 s, and `station_keeping_mc`'s
    1 000-sample run alone takes ~6 s. The ephemeris case times its first call in fresh
    processes of its own: without a cache (its ≤ 30 s goal, the cold column) and with a
    warm cache folder and `enable_compilation_cache()` (`first_cached_s`, the warm one)."""
    w = row.get("warm", {})
    first = w.get("first_cached_s") if w.get("first_cached_s") is not None else w.get("first_s")
    if first is None or w.get("warm_s") is None:
        return first, None, False
    over = max(first - w["warm_s"], 0.0)
    return first, over, over <= 1.0


def cold_warm(names):
    """Each case's first jaxff call in a fresh process, twice: with an empty compilation
    cache (cold), then with the cache that run filled (warm). Peers are skipped (heyoka and
    the CR3BP scipy propagations fail in the child as if not installed; the ephemeris case's
    scipy peer, a separate module, still runs); `case_s` is the whole
    case (every jaxff call in it, one warm repeat), `first_s` its own `jaxff_first_s`;
    `requests`/`hits` JAX's compile requests with the cache on and the ones read from it
    (jax.monitoring: a warm run with hits < requests compiled a program the cache did not
    keep, e.g. one with a host callback).
    Each row is printed as soon as it is measured."""
    import subprocess
    import tempfile

    here = os.path.dirname(os.path.abspath(__file__))
    rows = []
    print(f"\ncold vs warm compilation cache, fresh process per run, load {_load():.2f} at the start\n")
    print(
        "| case | first call, cold | first call, warm | warm call | overhead, warm | whole case, cold "
        "| whole case, warm | process, warm | warm hits / requests | goal | met |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory(prefix="jaxff-cold-warm-") as tmp:
        for name in names:
            if name in _OWN_PROCESS_CASES:
                continue
            folder = os.path.join(tmp, name)
            env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION", "JAX_PERSISTENT"))}
            env["JAXFF_CACHE_DIR"] = folder
            row: dict = dict(name=name)
            for label in ("cold", "warm"):
                print(f"cold-warm {name} {label} ...", file=sys.stderr, flush=True)
                t = time.perf_counter()
                out = subprocess.run(
                    [sys.executable, "-c", _COLD_WARM_CHILD % (here, name)], env=env, capture_output=True, text=True
                )
                wall = time.perf_counter() - t
                if out.returncode != 0:
                    row[label] = dict(error=(out.stderr.strip().splitlines() or ["?"])[-1], wall_s=wall)
                    continue
                row[label] = dict(json.loads(out.stdout.strip().splitlines()[-1]), wall_s=wall)
            row["entries"] = len(os.listdir(folder)) if os.path.isdir(folder) else 0
            row["load_1min"] = _load()
            rows.append(row)
            c, w = row.get("cold", {}), row.get("warm", {})
            first, over, met = _cold_warm_verdict(row)
            row.update(first_warm_s=first, overhead_warm_s=over, met=met)
            print(
                f"| {name} | {_fmt(c.get('first_s'))} | {_fmt(first)} | {_fmt(w.get('warm_s'))} | {_fmt(over)} | "
                f"{_fmt(c.get('case_s'))} | {_fmt(w.get('case_s'))} | {_fmt(w.get('wall_s'))} | "
                f"{w.get('hits', '—')} / {w.get('requests', '—')} | first call − warm call <= 1 s (warm cache) "
                f"| {'yes' if met else 'no'} |",
                flush=True,
            )
            for label in ("cold", "warm"):
                if "error" in row.get(label, {}):
                    print(f"  {name} {label}: {row[label]['error']}", flush=True)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(CASES))
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--json")
    p.add_argument("--cold-warm", action="store_true", help="each case's first call, empty then warm cache")
    ns = p.parse_args(argv)
    if ns.cold_warm:
        rows = cold_warm(ns.cases.split(","))
        if ns.json:
            with open(ns.json, "w") as f:
                json.dump(dict(cold_warm=rows, load_1min=_load()), f, indent=2)
        return 0
    model = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")]
    machine = dict(
        cpu_model=model[0] if model else platform.processor(),
        python=platform.python_version(),
        jax=jax.__version__,
        jaxff=jaxff.__version__,
        cpu=platform.processor() or platform.machine(),
        cores=os.cpu_count(),
        devices=[str(d) for d in jax.devices()],
    )
    try:
        import heyoka

        machine["heyoka"] = heyoka.__version__
    except ImportError:
        machine["heyoka"] = None
    rows = []
    for name in ns.cases.split(","):
        print(f"running {name} ...", file=sys.stderr, flush=True)
        rows.append(dict(name=name, **CASES[name](ns.repeats)))
    if "build_s" in _HY:
        machine["heyoka_integrator_build_s"] = _HY["build_s"]
    print(f"\njaxff {machine['jaxff']}, jax {machine['jax']}, heyoka {machine['heyoka']}, {machine['cores']} cores\n")
    print("| case | jaxff (warm) | first call | scipy | heyoka | jaxff/heyoka | goal | met |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        for k, sub in enumerate([r, *r.get("rows", ())]):  # a case's default row, then its other rows
            ratio = f"{sub['jaxff_s'] / sub['heyoka_s']:.2f}" if sub.get("heyoka_s") and sub.get("jaxff_s") else "—"
            met = "yes" if sub.get("met") else ("no" if "met" in sub else "")
            print(
                f"| {'↳ ' if k else ''}{sub['case']} | {_fmt(sub.get('jaxff_s'))} | {_fmt(sub.get('jaxff_first_s'))} | "
                f"{_fmt(sub.get('scipy_s'))} | {_fmt(sub.get('heyoka_s'))} | {ratio} | {sub.get('goal', '')} | {met} |"
            )
    for r in rows:
        keys = (
            "adaptive_s",
            "adaptive_first_s",
            "default_vs_adaptive_state",
            "default_vs_adaptive_period",
            "fixed_s",
            "fixed_first_s",
            "fixed_vs_adaptive_state",
            "fixed_vs_adaptive_max_km",
            "fixed_vs_adaptive_z0",
            "fixed_vs_adaptive_v",
            "jaxff_iterations",
            "ratio_to_forward",
            "heyoka_vs_jaxff_sigma_max_rel",
            "linear_vs_newton_sigma_max_rel",
            "heyoka_serial_s",
            "heyoka_batch_s",
            "heyoka_linear_s",
            "linear_adaptive_s",
            "linear_fixed_vs_adaptive_sigma_max_rel",
            "newton_fast_s",
            "newton_fast_vs_newton_sigma_max_rel",
            "heyoka_batch_vs_serial_sigma_max_rel",
            "heyoka_linear_vs_jaxff_linear_sigma_max_rel",
            "newton_s",
            "thesis",
            "converged",
            "peak_rss_gib",
            *(
                "two_process_s",
                "us_per_design_1p",
                "us_per_design_2p",
                "speedup_2p",
                "peak_rss_gib_1p",
                "peak_rss_gib_2p",
            ),
            "forward_s",
            "ratio_scipy_over_jaxff",
            "ratio_scipy_over_jaxff_cpu",
            "jaxff_cpu_s",
            "scipy_cpu_s",
            "jaxff_warm_runs_s",
            "import_s",
            "jaxff_first_in_run_s",
            "jaxff_first_persistent_cache_s",
            "jaxff_max_defect_km_kms",
            "scipy_max_defect_km_kms",
            "scipy_iterations",
            "scipy_tol_km_kms",
            "scipy_history_km_kms",
            "scipy_vs_jaxff_state_km",
            "patches",
            "burns",
            "summary",
            "members",
            "stop_reason",
            "rejected",
            "period_days",
            "richardson500_converged",
            "catalogue_members",
            "catalogue_converged",
            "catalogue_stop_reason",
            "worst_speedup",
            "family500_speedup",
            "load_1min",
        )
        extra = {k: v for k, v in r.items() if "residual" in k or k in keys}
        if extra:
            print(f"  {r['name']}: {extra}")
    if ns.json:
        with open(ns.json, "w") as f:
            json.dump(dict(machine=machine, cases=rows), f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
