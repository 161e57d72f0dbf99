"""Matplotlib figures in the thesis's style (optional dependency: `pip install jaxff[plot]`).

Every function takes an optional `ax` and returns it, so figures compose.
Axes are labelled with units: nondimensional CR3BP lengths are "[-]" (units of the
primaries' distance) unless a `CR3BP` system is passed to convert to km.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d import Axes3D


def _plt():
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - exercised only without matplotlib
        raise ImportError("jaxff.plotting needs matplotlib: pip install 'jaxff[plot]'") from e
    return plt


def _ax(ax, projection=None):
    plt = _plt()
    if ax is None:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(111, projection=projection)
    return ax


def _ax3d(ax) -> Axes3D:
    return cast("Axes3D", _ax(ax, projection="3d"))


def plot_zero_velocity(mu, C, x, y, *, ax=None, mark_points=True, title=None):
    """Hill region (allowed motion shaded white, forbidden grey) and the zero-velocity
    curve 2U(x, y) = C in the plane z = 0 (thesis Fig. 2-21 to 2-26).

    **Arguments:** `mu`; Jacobi constant `C`; 1-D grids `x`, `y` (nondimensional).
    """
    from ._cr3bp import zero_velocity_function
    from ._libration import libration_points

    ax = _ax(ax)
    xx, yy = np.meshgrid(np.asarray(x), np.asarray(y))
    two_u = np.asarray(zero_velocity_function(xx, yy, mu))
    ax.contourf(xx, yy, (two_u < C).astype(float), levels=[0.5, 1.5], colors=["0.75"])
    ax.contour(xx, yy, two_u, levels=[C], colors="k", linewidths=1.0)
    if mark_points:
        L = np.asarray(libration_points(mu))
        for i, p in enumerate(L):
            if x[0] <= p[0] <= x[-1] and y[0] <= p[1] <= y[-1]:
                ax.plot([p[0]], [p[1]], "r+", ms=8)
                ax.annotate(f"L{i + 1}", p[:2], textcoords="offset points", xytext=(4, 4), color="r")
        for px in (-mu, 1 - mu):
            if x[0] <= px <= x[-1]:
                ax.plot([px], [0.0], "bo", ms=4)
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_xlabel("x [-]")
    ax.set_ylabel("y [-]")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title or f"Zero-velocity curve, C = {C:.9f}")
    return ax


def plot_force_map(mu, x, y, *, ax=None, title="log10 |F| (net force per unit mass) [-]"):
    """Planar force map log10|∇U| (thesis Fig. 2-20); minima are the libration points."""
    from ._cr3bp import force_map
    from ._libration import libration_points

    ax = _ax(ax)
    f = np.asarray(force_map(mu, np.asarray(x), np.asarray(y)))
    cs = ax.pcolormesh(x, y, np.log10(f), shading="auto", cmap="viridis")
    ax.figure.colorbar(cs, ax=ax)
    L = np.asarray(libration_points(mu))
    ax.plot(L[:, 0], L[:, 1], "w+", ms=9)
    ax.set_xlabel("x [-]")
    ax.set_ylabel("y [-]")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title)
    return ax


def plot_bodies(ys, *, ax=None, labels=("body 1", "body 2", "body 3"), title=None, dims=(0, 1)):
    """Trajectories of a three-body solution `ys` `(n, 3, 6)` (thesis Fig. 2-2 to 2-6)."""
    ax = _ax(ax)
    ys = np.asarray(ys)
    for k in range(ys.shape[1]):
        ax.plot(ys[:, k, dims[0]], ys[:, k, dims[1]], label=labels[k], lw=0.8)
        ax.plot(ys[0, k, dims[0]], ys[0, k, dims[1]], "ko", ms=3)
    names = "xyz"
    ax.set_xlabel(f"{names[dims[0]]} [-]")
    ax.set_ylabel(f"{names[dims[1]]} [-]")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return ax


def plot_integrals(ts, integrals, *, axes=None, period=2 * np.pi):
    """Drift of the ten integrals of motion from their initial values (Fig. 2-7 to 2-10).

    `integrals` is `(n, 10)` from `ThreeBodyIntegrals.as_array`; time in periods.
    """
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    axes = np.asarray(axes).ravel()
    ts = np.asarray(ts) / period
    d = np.asarray(integrals) - np.asarray(integrals)[0]
    groups = (
        ("c1: CoM velocity", slice(0, 3)),
        ("c2: CoM position at t=0", slice(3, 6)),
        ("c3: angular momentum", slice(6, 9)),
        ("c4: energy", slice(9, 10)),
    )
    for ax, (name, sl) in zip(axes, groups):
        for j, comp in enumerate(d[:, sl].T):
            ax.plot(ts, comp, lw=0.8, label="xyz"[j] if sl.stop - sl.start > 1 else None)
        ax.set_title(f"{name} − initial [-]")
        ax.set_xlabel("time [periods]")
        if sl.stop - sl.start > 1:
            ax.legend(fontsize=7)
    return axes


def _mark_bodies(ax, system, mu, mark_points, mark_earth, scale):
    mu = system.mu if (mu is None and system is not None) else mu
    if mu is None:
        return
    if mark_points:
        from ._libration import libration_points

        L = np.asarray(libration_points(mu))[[p - 1 for p in mark_points]] * scale
        ax.scatter(
            L[:, 0], L[:, 1], L[:, 2], c="r", marker="+", s=60, label="L" + ",L".join(str(p) for p in mark_points)
        )
    if mark_earth:
        ax.scatter([(1 - mu) * scale], [0.0], [0.0], c="tab:blue", marker="o", s=40, label="Earth")


def plot_orbit_3d(ys, *, ax=None, system=None, label=None, mark_points=None, mu=None, mark_earth=False):
    """3-D synodic trajectory `ys` `(n, 6)`; in km if a `CR3BP` `system` is given.
    `mark_points` (e.g. `(1,)`) marks libration points and `mark_earth` the secondary at
    x = 1 − μ (μ from `system` or `mu`)."""
    ax = _ax3d(ax)
    ys = np.asarray(ys)
    scale = 1.0 if system is None else system.length_km
    unit = "[-]" if system is None else "[km]"
    ax.plot(ys[:, 0] * scale, ys[:, 1] * scale, ys[:, 2] * scale, lw=0.8, label=label)
    _mark_bodies(ax, system, mu, mark_points, mark_earth, scale)
    ax.set_xlabel(f"x {unit}")
    ax.set_ylabel(f"y {unit}")
    ax.set_zlabel(f"z {unit}")
    return ax


def plot_family_3d(trajectories, *, ax=None, system=None, mark_points=None, mark_earth=False, cmap="viridis", every=1):
    """A family of orbits `(m, n, 6)` in 3-D, coloured by member (thesis Fig. 3-8, 3-11);
    km with a `CR3BP` `system`; libration points / Earth marked as in `plot_orbit_3d`."""
    plt = _plt()
    ax = _ax3d(ax)
    trajectories = np.asarray(trajectories)[::every]
    scale = 1.0 if system is None else system.length_km
    unit = "[-]" if system is None else "[km]"
    colors = plt.get_cmap(cmap)(np.linspace(0, 1, len(trajectories)))
    for ys, c in zip(trajectories, colors):
        ax.plot(ys[:, 0] * scale, ys[:, 1] * scale, ys[:, 2] * scale, lw=0.6, color=c)
    _mark_bodies(ax, system, None, mark_points, mark_earth, scale)
    ax.set_xlabel(f"x {unit}")
    ax.set_ylabel(f"y {unit}")
    ax.set_zlabel(f"z {unit}")
    return ax


def plot_projections(ys, *, axes=None, system=None, label=None, **kw):
    """x–y, x–z and y–z projections of a synodic trajectory `(n, 6)` (km with `system`)."""
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    ys = np.asarray(ys)
    scale = 1.0 if system is None else system.length_km
    unit = "[-]" if system is None else "[km]"
    for ax, (i, j) in zip(axes, [(0, 1), (0, 2), (1, 2)]):
        ax.plot(ys[:, i] * scale, ys[:, j] * scale, lw=0.8, label=label, **kw)
        ax.set_xlabel(f"{'xyz'[i]} {unit}")
        ax.set_ylabel(f"{'xyz'[j]} {unit}")
    return axes


def plot_eigenvalue_moduli(param, props, *, axes=None, xlabel="x [-]"):
    """Moduli |λ| of the six monodromy eigenvalues along a family (thesis Fig. 3-9, 3-10):
    log scale for the unstable pair, linear zoom for the four on the unit circle."""
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    m = np.asarray(props.moduli)
    for k in range(6):
        axes[0].semilogy(param, m[:, k], ".-", lw=0.8, label=f"|λ{k + 1}|")
    axes[0].set_title("moduli of the monodromy eigenvalues")
    for k in range(2, 6):
        axes[1].plot(param, m[:, k] - 1.0, ".-", lw=0.8, label=f"|λ{k + 1}| − 1")
    axes[1].set_title("the four near the unit circle (|λ| − 1)")
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.legend(fontsize=7)
    return axes


def plot_manifold(manifold, *, ax=None, dims=(0, 1), system=None, color=None, alpha=0.6):
    """Trajectories of a `Manifold` projected on two axes (thesis Fig. 3-7)."""
    ax = _ax(ax)
    scale = 1.0 if system is None else system.length_km
    ys = np.asarray(manifold.ys)
    c = color or ("tab:red" if manifold.kind == "unstable" else "tab:green")
    for y in ys:
        ax.plot(y[:, dims[0]] * scale, y[:, dims[1]] * scale, color=c, lw=0.4, alpha=alpha)
    return ax


def plot_poincare(crossings, *, ax=None, dims=(0, 3), s=2, title="Poincaré map"):
    """Section points of `poincare_map` (e.g. x against ẋ on y = 0; thesis App G)."""
    ax = _ax(ax)
    st = np.asarray(crossings.states).reshape(-1, np.asarray(crossings.states).shape[-1])
    ok = np.isfinite(st[:, dims[0]])
    ax.scatter(st[ok, dims[0]], st[ok, dims[1]], s=s)
    names = ["x", "y", "z", "ẋ", "ẏ", "ż"]
    ax.set_xlabel(f"{names[dims[0]]} [-]")
    ax.set_ylabel(f"{names[dims[1]]} [-]")
    ax.set_title(title)
    return ax


# --- formation figures (thesis ch 4) -------------------------------------------------------


def plot_relative_3d(relative, *, ax=None, scale=1.0, unit="[km]", labels=None):
    """Deputy trajectories relative to the chief, `(n, nt, 3)` (Fig. 4-4, 4-10, 4-17);
    multiply by `scale` (e.g. the system's length in km). The chief is the black dot."""
    ax = _ax3d(ax)
    rel = np.asarray(relative).reshape(-1, *np.shape(relative)[-2:]) * scale
    for k, r in enumerate(rel):
        lab = None if labels is None else labels[k]
        ax.plot(r[:, 0], r[:, 1], r[:, 2], lw=0.9, label=lab)
        ax.scatter(*r[0], s=12)
    ax.scatter([0], [0], 0, c="k", s=20)
    for f, a in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), "xyz"):
        f(f"ρ{a} {unit}")
    return ax


def plot_relative_components(
    ts, relative, *, axes=None, scale=1.0, unit="[km]", time_scale=1.0, time_unit="[-]", label=None
):
    """ρx, ρy, ρz and ρ = |ρ⃗| against time for one deputy `(nt, 3)` (Fig. 4-8, 4-11)."""
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    r = np.asarray(relative) * scale
    t = np.asarray(ts) * time_scale
    for ax, y, name in zip(axes, [r[:, 0], r[:, 1], r[:, 2], np.linalg.norm(r, axis=1)], ["ρx", "ρy", "ρz", "ρ"]):
        ax.plot(t, y, lw=0.9, label=label)
        ax.set_ylabel(f"{name} {unit}")
    axes[-1].set_xlabel(f"t {time_unit}")
    return axes


def plot_pair_distances(ts, distances, pairs, *, ax=None, scale=1.0, unit="[km]", time_scale=1.0, time_unit="[-]"):
    """Distances between deputies over time (Fig. 4-14, 4-22, 4-48); deputies numbered from 1."""
    ax = _ax(ax)
    t = np.asarray(ts) * time_scale
    for d, (i, j) in zip(np.asarray(distances) * scale, pairs):
        ax.plot(t, d, lw=0.9, label=f"{i + 1}–{j + 1}")
    ax.set_xlabel(f"t {time_unit}")
    ax.set_ylabel(f"distance {unit}")
    ax.legend(fontsize=7, ncol=2)
    return ax


def plot_formation_planes(relative, *, ax=None, n_planes=12, scale=1.0, unit="[km]"):
    """The polygon of the deputies at `n_planes` times, green (start) to blue (end) as in
    Fig. 4-15, 4-24, 4-45; `relative` `(n ≥ 3, nt, 3)`, deputies in polygon order."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax = _ax3d(ax)
    rel = np.asarray(relative) * scale
    idx = np.linspace(0, rel.shape[1] - 1, n_planes).astype(int)
    for k, i in enumerate(idx):
        c = (0.0, 0.6 * (1 - k / max(n_planes - 1, 1)) + 0.2, 0.3 + 0.7 * k / max(n_planes - 1, 1))
        bold = k in (0, n_planes - 1)
        ax.add_collection3d(
            Poly3DCollection(
                [rel[:, i, :]], facecolor=c, alpha=0.5 if bold else 0.15, edgecolor=c, linewidths=2.0 if bold else 0.5
            )
        )
    lim = np.max(np.abs(rel)) * 1.05
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    for f, a in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), "xyz"):
        f(f"ρ{a} {unit}")
    return ax


def plot_scan_heatmap(scan, statistic="sigma_req", *, ax=None, scale=1.0, unit="[km]", mark_best=True):
    """An α×β scan statistic as a heat map (degrees), the best α per β marked (Tables 4.8, 4.15)."""
    plt = _plt()
    ax = _ax(ax)
    a, b = np.degrees(np.asarray(scan.alphas)), np.degrees(np.asarray(scan.betas))
    z = np.asarray(getattr(scan, statistic)) * scale
    im = ax.pcolormesh(a, b, z, shading="nearest", cmap="viridis")
    plt.colorbar(im, ax=ax, label=f"{statistic} {unit}")
    if mark_best:
        ax.plot(np.degrees(np.asarray(scan.best_alpha(statistic))), b, "r.", ms=6, label="best α per β")
        ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("elevation α [deg]")
    ax.set_ylabel("azimuth β [deg]")
    return ax


def plot_leo_rho(runs, *, ax=None, period=None, rho_req=1.0, title=None):
    """Relative distance ρ(t) [km] of LEO deputies against chief orbits (Fig. 8-1, 8-9, 8-24).

    `runs`: `(label, RelativeTrajectory)` pairs (or `leo.LEOKeepingResult`); `period` (s) scales the
    time axis to orbits (default: seconds); `rho_req` draws the required distance.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.5))
    scale, unit = (1.0, "t [s]") if period is None else (1.0 / float(period), "chief orbits")
    for label, tr in runs:
        ax.plot(np.asarray(tr.ts) * scale, np.asarray(tr.rho), lw=1, label=label)
    if rho_req is not None:
        ax.axhline(rho_req, color="k", lw=0.5, ls=":")
    ax.set_xlabel(unit)
    ax.set_ylabel("ρ [km]")
    if title:
        ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return ax


def plot_leo_projections(runs, *, fig=None, title=None):
    """LVLH projections x–y, y–z, x–z and the 3-D relative orbit [km] (Fig. 8-2, 8-10):
    x radial, y along-track, z cross-track. `runs`: `(label, RelativeTrajectory)` pairs."""
    plt = _plt()
    if fig is None:
        fig = plt.figure(figsize=(10, 8))
    for k, (i, j, a, b) in enumerate([(0, 1, "x", "y"), (1, 2, "y", "z"), (0, 2, "x", "z")]):
        ax = fig.add_subplot(2, 2, k + 1)
        for label, tr in runs:
            s = np.asarray(tr.states)
            ax.plot(s[:, i], s[:, j], lw=0.6, label=label)
        ax.set_xlabel(f"{a} [km]")
        ax.set_ylabel(f"{b} [km]")
        ax.set_aspect("equal", "datalim")
        ax.grid(alpha=0.3)
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    for label, tr in runs:
        s = np.asarray(tr.states)
        ax.plot(s[:, 0], s[:, 1], s[:, 2], lw=0.6, label=label)
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.set_zlabel("z [km]")
    ax.legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
