"""Matplotlib figures in the thesis's style (optional dependency: `pip install jaxff[plot]`).

Every function takes an optional `ax` and returns it, so figures compose.
Axes are labelled with units: nondimensional CR3BP lengths are "[-]" (units of the
primaries' distance) unless a `CR3BP` system is passed to convert to km.

Functions with a `legend_outside` keyword put the legend to the right of the axes, off the
curves, by default where they made the figure themselves, and inside an `ax` that was passed
(a neighbouring panel may sit to its right).

`style()` is the one style of jaxff's figures (a matplotlib `rc_context`; build a figure
inside it), `SAVE` the keywords of `savefig` the `jaxff` command uses (`bbox_inches="tight"`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from ._style import SAVE, style

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d import Axes3D


__all__ = [
    "COINCIDE_RTOL",
    "SAVE",
    "STATISTIC_NAMES",
    "plot_bodies",
    "plot_burns",
    "plot_chief_orbit",
    "plot_eigenvalue_moduli",
    "plot_family_3d",
    "plot_force_map",
    "plot_formation_planes",
    "plot_integrals",
    "plot_keeping_dv",
    "plot_leo_keeping_dv",
    "plot_leo_projections",
    "plot_leo_rho",
    "plot_manifold",
    "plot_orbit_3d",
    "plot_pair_distances",
    "plot_poincare",
    "plot_projections",
    "plot_relative_3d",
    "plot_relative_components",
    "plot_rho",
    "plot_rho_band",
    "plot_scan_heatmap",
    "plot_zero_velocity",
    "style",
]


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


def plot_family_curves(family, *, ax=None, system=None, which="period"):
    """One family's members against their Jacobi constant C (thesis eq. 2-67): `which =
    "period"`, the period (days with a `CR3BP` `system` whose time unit is not 1, else
    nondimensional), or `"stability"`, the stability index ½(|λ_max| + 1/|λ_max|) on a log
    scale (1: linearly stable; JPL's periodic-orbit catalogue plots the same). `family`: a
    `FamilyContinuation` (`jacobi`, `period`, `stability_index`)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.2))
    c = np.asarray(family.jacobi)
    if which == "period":
        unit_s = 1.0 if system is None else float(system.time_s)
        days = unit_s != 1.0
        y = np.asarray(family.period) * (unit_s / 86400.0 if days else 1.0)
        ax.plot(c, y, ".-", lw=0.8, ms=3)
        ax.set_ylabel("period [d]" if days else "period [-]")
    elif which == "stability":
        ax.semilogy(c, np.maximum(np.asarray(family.stability_index), 1e-3), ".-", lw=0.8, ms=3)
        ax.axhline(1.0, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel("stability index [-]")
    else:
        raise ValueError(f"which must be 'period' or 'stability'; got {which!r}")
    ax.set_xlabel("Jacobi constant C [-]")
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


# --- shared helpers ------------------------------------------------------------------------


def _locators(ax, nbins=5, axes="xy"):
    from matplotlib.ticker import MaxNLocator

    for a in axes:
        getattr(ax, f"{a}axis").set_major_locator(MaxNLocator(nbins))


def _equal_3d(ax, points, nbins=5, pad=0.06):
    """Equal scale on the three axes of a 3-D `ax`: a cube around `points` `(..., 3)`, at
    most `nbins` ticks an axis (so that the labels do not run into each other)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    lo, hi = p.min(axis=0), p.max(axis=0)
    mid = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2, 1e-12) * (1 + pad)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    _locators(ax, nbins, "xyz")


def _legend_outside(ax, outside=True, **kw):
    """A legend to the right of `ax`, off the curves; inside (matplotlib's "best" place) where
    `outside` is False: in an axes the caller made, a neighbouring panel may sit there."""
    if not outside:
        return ax.legend(loc="best", fontsize=8, **kw)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def _caption(ax, text, offset=-34):
    """A note under `ax` (below the x label), drawn into the figure (kept by bbox_inches="tight")."""
    return ax.annotate(
        text,
        xy=(0, 0),
        xycoords="axes fraction",
        xytext=(0, offset),
        textcoords="offset points",
        va="top",
        ha="left",
        fontsize=8.5,
        color="0.25",
    )


def _antipodes(relative, rtol=1e-6) -> list[tuple[int, int]]:
    """Deputy pairs (i, j), i < j, that start opposite each other: ρ⃗_j(0) = −ρ⃗_i(0)."""
    r0 = np.asarray(relative)[:, 0, :3]
    out = []
    for i in range(len(r0)):
        for j in range(i + 1, len(r0)):
            if np.linalg.norm(r0[i] + r0[j]) <= rtol * max(np.linalg.norm(r0[i]), 1e-300):
                out.append((i, j))
    return out


def _sub(n: int) -> str:
    return str(n).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def _opposite_text(pairs) -> str:
    """ "Deputies 3 and 4 start opposite 1 and 2 (ρ⃗₃(0) = −ρ⃗₁(0), ρ⃗₄(0) = −ρ⃗₂(0))"."""
    pairs = [(int(p[0]) + 1, int(p[1]) + 1) for p in pairs]
    later, earlier = [str(j) for _, j in pairs], [str(i) for i, _ in pairs]
    eqs = ", ".join(f"ρ⃗{_sub(j)}(0) = −ρ⃗{_sub(i)}(0)" for i, j in pairs)
    who = "Deputy" if len(pairs) == 1 else "Deputies"
    return f"{who} {_and(later)} start{'s' if len(pairs) == 1 else ''} opposite {_and(earlier)} ({eqs})"


def _and(items) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


# --- the chief's orbit ------------------------------------------------------------------------


def plot_chief_orbit(ys, system, point, *, fig=None, label="chief", title=None):
    """A chief orbit about its libration point, in three panels on one scale: a 3-D view, the
    x–y projection with L1, L2 and the Earth marked, and the y–z projection (the orbit as
    seen along the Sun–Earth line). Axes in 10³ km, synodic, relative to L`point`.

    **Arguments:** `ys` `(n, ≥3)` synodic nondimensional states (positions used); `system` a
    `CR3BP` (μ, length unit); `point` 1 or 2. **Returns:** the figure.
    """
    from ._libration import libration_points
    from ._style import COLORS

    plt = _plt()
    if point not in (1, 2):
        from ._errors import JaxffInputError

        raise JaxffInputError(f"point must be 1 or 2; got {point!r}")
    L = np.asarray(libration_points(system.mu))[:2]
    c = L[point - 1]
    s = system.length_km / 1e3
    r = (np.asarray(ys)[:, :3] - c) * s
    marks = [
        ("L1", (L[0] - c) * s, dict(marker="+", color="k", s=70, linewidths=1.6)),
        ("L2", (L[1] - c) * s, dict(marker="x", color="k", s=45, linewidths=1.4)),
        ("Earth", np.array([1 - system.mu - c[0], 0.0, 0.0]) * s, dict(marker="o", color="#0072B2", s=40)),
    ]
    own = marks[point - 1]
    unit = "[10³ km]"
    fig = plt.figure(figsize=(14, 4.8)) if fig is None else fig
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    ax3.plot(r[:, 0], r[:, 1], r[:, 2], color=COLORS[1], lw=1.5, label=label)
    ax3.scatter([0.0], [0.0], 0, **own[2])
    _equal_3d(ax3, np.vstack([r, np.zeros((1, 3))]), nbins=5)
    ax3.set_xlabel(f"x − x$_{{L{point}}}$ {unit}", labelpad=6)
    ax3.set_ylabel(f"y {unit}", labelpad=6)
    ax3.set_zlabel(f"z {unit}", labelpad=6)
    ax3.set_title(f"3-D, about L{point}")
    panels = [(0, 1, marks, "x–y: L1, L2 and the Earth"), (1, 2, [own], "y–z: seen along the Sun–Earth line")]
    handles = None
    for k, (i, j, shown, name) in enumerate(panels):
        ax = fig.add_subplot(1, 3, 2 + k)
        ax.plot(r[:, i], r[:, j], color=COLORS[1], lw=1.5, label=label)
        for m, p, kw in shown:
            ax.scatter([p[i]], [p[j]], label=m, zorder=3, **kw)
        ax.set_aspect("equal", adjustable="datalim")
        _locators(ax, 6)
        ax.set_xlabel(f"x − x$_{{L{point}}}$ {unit}" if i == 0 else f"{'xyz'[i]} {unit}")
        ax.set_ylabel(f"{'xyz'[j]} {unit}")
        ax.set_title(name)
        if k == 0:
            handles = ax.get_legend_handles_labels()
    assert handles is not None
    fig.legend(*handles, loc="lower center", ncol=len(handles[0]), bbox_to_anchor=(0.5, -0.04), frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


# --- formation figures (thesis ch 4) -------------------------------------------------------


def plot_relative_3d(relative, *, ax=None, scale=1.0, unit="[km]", labels=None, legend=True, legend_outside=None):
    """Deputy trajectories relative to the chief, `(n, nt, 3)` (Fig. 4-4, 4-10, 4-17), on equal
    axes; multiply by `scale` (e.g. the system's length in km). Each deputy's start is an open
    circle of its colour, the chief the black star at the origin; `legend` names them."""
    from matplotlib.lines import Line2D

    from ._style import COLORS

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax3d(ax)
    rel = np.asarray(relative).reshape(-1, *np.shape(relative)[-2:]) * scale
    for k, r in enumerate(rel):
        lab = f"deputy {k + 1}" if labels is None else labels[k]
        col = COLORS[k % len(COLORS)]
        ax.plot(r[:, 0], r[:, 1], r[:, 2], lw=1.2, color=col, label=lab)
        ax.scatter(*r[0], s=30, facecolors="white", edgecolors=col, linewidths=1.4, depthshade=False)
    ax.scatter([0], [0], 0, c="k", marker="*", s=80, depthshade=False)
    _equal_3d(ax, np.vstack([rel.reshape(-1, 3), np.zeros((1, 3))]), nbins=5)
    for f, a in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), "xyz"):
        f(f"ρ{a} {unit}")
    if legend:
        h, lab = ax.get_legend_handles_labels()
        h += [
            Line2D([], [], ls="", marker="o", mfc="white", mec="0.2", label="start (t = 0)"),
            Line2D([], [], ls="", marker="*", color="k", ms=9, label="chief"),
        ]
        if outside:
            ax.legend(handles=h, loc="upper left", bbox_to_anchor=(1.08, 1.0), borderaxespad=0.0)
        else:
            ax.legend(handles=h, loc="upper left", fontsize=7)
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


#: Curves closer than this fraction of the largest value are "coinciding" on a figure (a line
#: width is about 1/300 of the axes' height).
COINCIDE_RTOL = 2e-3


def plot_rho(
    ts,
    relative,
    rho_req=None,
    *,
    ax=None,
    scale=1.0,
    unit="[km]",
    time_scale=1.0,
    time_unit="[-]",
    labels=None,
    title="ρ(t) = |ρ⃗(t)| of each deputy",
    note=True,
    legend_outside=None,
):
    """ρ(t) = |ρ⃗(t)| of each deputy, `relative` `(n, nt, 3)`, with the required distance
    `rho_req` (scalar or `(n,)`, same unit as `relative`) as dotted lines. Curves that coincide
    (within `COINCIDE_RTOL` of the largest ρ) are drawn dashed with markers over each other,
    and `note` explains them under the axes (opposite deputies: ρ⃗_j(0) = −ρ⃗_i(0))."""
    from ._style import coincident_groups, series_styles

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax(ax) if ax is not None else _plt().subplots(figsize=(8.5, 4))[1]
    rel = np.asarray(relative)
    r = np.linalg.norm(rel, axis=-1) * scale
    t = np.asarray(ts) * time_scale
    groups = coincident_groups(r, COINCIDE_RTOL)
    for k, kw in enumerate(series_styles(len(r), groups, r.shape[1])):
        ax.plot(t, r[k], label=f"deputy {k + 1}" if labels is None else labels[k], **kw)
    if rho_req is not None:
        for n, v in enumerate(np.unique(np.round(np.atleast_1d(np.asarray(rho_req, dtype=float)) * scale, 12))):
            ax.axhline(v, color="k", lw=1.0, ls=":", label="ρ$_{req}$" if n == 0 else None, zorder=1)
    ax.set_xlabel(f"t {time_unit}")
    ax.set_ylabel(f"ρ {unit}")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    if note and groups:
        anti = set(_antipodes(rel))
        worst = max(float(np.max(np.abs(r[g[0]] - r[j]))) for g in groups for j in g[1:])
        text = (
            f"Deputies {_and([' = '.join(str(j + 1) for j in g) for g in groups])} coincide "
            f"(max difference {worst:.1e} {unit.strip('[]')}); the later ones are drawn dashed with markers."
        )
        if all(all((g[0], j) in anti for j in g[1:]) for g in groups):
            text += "\n" + _opposite_text(groups) + ": to first order in ρ they stay opposite, so their |ρ⃗| agree."
        _caption(ax, text)
    return ax


def plot_pair_distances(
    ts,
    distances,
    pairs,
    *,
    ax=None,
    scale=1.0,
    unit="[km]",
    time_scale=1.0,
    time_unit="[-]",
    relative=None,
    title="Distances between deputies",
    note=True,
    legend_outside=None,
):
    """Distances between deputies over time (Fig. 4-14, 4-22, 4-48); deputies numbered from 1.
    Coinciding curves are dashed over each other and named in a note under the axes; with
    `relative` `(n, nt, 3)` the note says which deputies start opposite each other."""
    from ._style import coincident_groups, series_styles

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax(ax) if ax is not None else _plt().subplots(figsize=(8.5, 4))[1]
    t = np.asarray(ts) * time_scale
    d = np.asarray(distances) * scale
    names = [f"{i + 1}–{j + 1}" for i, j in np.asarray(pairs)]
    groups = coincident_groups(d, COINCIDE_RTOL)
    for k, kw in enumerate(series_styles(len(d), groups, d.shape[1])):
        ax.plot(t, d[k], label=f"deputies {names[k]}", **kw)
    ax.set_xlabel(f"t {time_unit}")
    ax.set_ylabel(f"distance {unit}")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    if note and groups:
        worst = max(float(np.max(np.abs(d[g[0]] - d[j]))) for g in groups for j in g[1:])
        text = (
            f"Pairs {_and([' = '.join(names[j] for j in g) for g in groups])} coincide "
            f"(max difference {worst:.1e} {unit.strip('[]')}); the later ones are drawn dashed with markers."
        )
        if relative is not None:
            anti = _antipodes(relative)
            if anti:
                text += f"\n{_opposite_text(anti)}: the formation is symmetric about the chief."
        _caption(ax, text)
    return ax


def plot_formation_planes(
    relative,
    *,
    ax=None,
    n_planes=12,
    scale=1.0,
    unit="[km]",
    ts=None,
    time_scale=1.0,
    time_unit="[-]",
    title="Formation plane over one period",
    colorbar=True,
):
    """The polygon of the deputies at `n_planes` times spread over the period (its end, equal
    to the start for a periodic formation, left out), coloured by time, green (start) to blue,
    as in Fig. 4-15, 4-24, 4-45; the first plane drawn bold. `relative` `(n ≥ 3, nt, 3)`,
    deputies in polygon order; `ts` `(nt,)` (times of the samples, scaled by `time_scale`)
    labels the colour bar with each plane's time (sample index without `ts`)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, LinearSegmentedColormap
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax = _ax3d(ax)
    rel = np.asarray(relative) * scale
    nt = rel.shape[1]
    idx = np.unique(np.linspace(0, nt - 1, n_planes + 1)[:-1].astype(int))
    times = idx.astype(float) if ts is None else np.asarray(ts)[idx] * time_scale
    cmap = LinearSegmentedColormap.from_list(
        "jaxff_planes", [(0.0, 0.75, 0.35), (0.05, 0.45, 0.75), (0.1, 0.1, 0.6)], N=len(idx)
    )
    colors = cmap(np.arange(len(idx)))
    for k, i in enumerate(idx):
        bold = k == 0
        ax.add_collection3d(
            Poly3DCollection(
                [rel[:, i, :]],
                facecolor=(*colors[k][:3], 0.45 if bold else 0.1),
                edgecolor=(
                    *colors[k][:3],
                    1.0 if bold else 0.55,
                ),  # edges stay visible (an aligned formation's segment)
                linewidths=2.2 if bold else 1.0,
            )
        )
    ax.scatter([0], [0], 0, c="k", marker="*", s=60, depthshade=False)
    _equal_3d(ax, np.vstack([rel.reshape(-1, 3), np.zeros((1, 3))]), nbins=5)
    for f, a in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), "xyz"):
        f(f"ρ{a} {unit}")
    if title:
        ax.set_title(title)
    if colorbar:
        step = times[1] - times[0] if len(times) > 1 else 1.0
        bounds = np.r_[times - step / 2, times[-1] + step / 2]
        sm = ScalarMappable(norm=BoundaryNorm(bounds, len(idx)), cmap=cmap)
        cb = ax.figure.colorbar(sm, ax=ax, ticks=times, shrink=0.75, pad=0.12)
        cb.ax.set_yticklabels([f"{v:.0f}" if abs(step) >= 5 else f"{v:.3g}" for v in times])
        cb.set_label(f"time of the plane {time_unit}" if ts is not None else "sample of the plane")
    return ax


#: Readable names of the scan statistics (colour bars, titles).
STATISTIC_NAMES = {
    "sigma": "σ = std ρ(t)",
    "sigma_req": "σ$_{req}$ = rms(ρ(t) − ρ$_{req}$)",
    "max_dev": "max |ρ(t) − ρ$_{req}$|",
    "rho_min": "min ρ(t)",
    "rho_max": "max ρ(t)",
}


def plot_scan_heatmap(scan, statistic="sigma_req", *, ax=None, scale=1.0, unit="[km]", mark_best=True, title=None):
    """An α×β scan statistic as a heat map (degrees), the best α per β marked by open circles
    (Tables 4.8, 4.15); the colour bar names the statistic (`STATISTIC_NAMES`), the legend
    sits under the axes, off the cells."""
    plt = _plt()
    ax = _ax(ax) if ax is not None else plt.subplots(figsize=(7, 5.2))[1]
    a, b = np.degrees(np.asarray(scan.alphas)), np.degrees(np.asarray(scan.betas))
    z = np.asarray(getattr(scan, statistic)) * scale
    im = ax.pcolormesh(a, b, z, shading="nearest", cmap="viridis")
    plt.colorbar(im, ax=ax, label=f"{STATISTIC_NAMES.get(statistic, statistic)} {unit}")
    ax.grid(False)
    if mark_best:
        ax.plot(
            np.degrees(np.asarray(scan.best_alpha(statistic))),
            b,
            ls="",
            marker="o",
            ms=7,
            mfc="none",
            mec="red",
            mew=1.5,
            label="best α for each β",
        )
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    from matplotlib.ticker import MultipleLocator

    for axis, g in ((ax.xaxis, a), (ax.yaxis, b)):
        if 1 < len(g) <= 13:  # a coarse grid: one tick per cell
            axis.set_major_locator(MultipleLocator(float(np.round(g[1] - g[0], 9))))
    ax.set_xlabel("elevation α [deg]")
    ax.set_ylabel("azimuth β [deg]")
    if title:
        ax.set_title(title)
    return ax


def plot_leo_rho(runs, *, ax=None, period=None, rho_req=1.0, title=None, legend_outside=None):
    """Relative distance ρ(t) [km] of LEO deputies against chief orbits (Fig. 8-1, 8-9, 8-24).

    `runs`: `(label, RelativeTrajectory)` pairs (or `leo.LEOKeepingResult`); `period` (s) scales the
    time axis to orbits (default: seconds); `rho_req` draws the required distance. The legend sits
    to the right of the axes.
    """
    from ._style import COLORS

    plt = _plt()
    outside = ax is None if legend_outside is None else legend_outside
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.5))
    scale, unit = (1.0, "t [s]") if period is None else (1.0 / float(period), "chief orbits")
    for k, (label, tr) in enumerate(runs):
        ax.plot(np.asarray(tr.ts) * scale, np.asarray(tr.rho), lw=1.2, color=COLORS[k % len(COLORS)], label=label)
    if rho_req is not None:
        ax.axhline(rho_req, color="k", lw=1.0, ls=":", label="ρ$_{req}$")
    ax.set_xlabel(unit)
    ax.set_ylabel("ρ [km]")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    ax.grid(alpha=0.3)
    return ax


def plot_leo_projections(runs, *, fig=None, title=None):
    """LVLH projections x–y, y–z, x–z and the 3-D relative orbit [km] (Fig. 8-2, 8-10):
    x radial, y along-track, z cross-track. `runs`: `(label, RelativeTrajectory)` pairs; one
    legend under the panels, the chief (origin) a black star."""
    from ._style import COLORS

    plt = _plt()
    if fig is None:
        fig = plt.figure(figsize=(10, 8.5))
    names = {"x": "x radial", "y": "y along-track", "z": "z cross-track"}
    for k, (i, j, a, b) in enumerate([(0, 1, "x", "y"), (1, 2, "y", "z"), (0, 2, "x", "z")]):
        ax = fig.add_subplot(2, 2, k + 1)
        for n, (label, tr) in enumerate(runs):
            s = np.asarray(tr.states)
            ax.plot(s[:, i], s[:, j], lw=0.8, color=COLORS[n % len(COLORS)], label=label)
        ax.plot([0], [0], "k*", ms=8, label="chief")
        ax.set_xlabel(f"{names[a]} [km]")
        ax.set_ylabel(f"{names[b]} [km]")
        ax.set_aspect("equal", "datalim")
        _locators(ax, 6)
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    pts = [np.zeros((1, 3))]
    for n, (label, tr) in enumerate(runs):
        s = np.asarray(tr.states)
        ax.plot(s[:, 0], s[:, 1], s[:, 2], lw=0.8, color=COLORS[n % len(COLORS)], label=label)
        pts.append(s[:, :3])
    ax.scatter([0], [0], 0, c="k", marker="*", s=60, depthshade=False)
    _equal_3d(ax, np.vstack(pts), nbins=5)
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.set_zlabel("z [km]")
    h, lab = fig.axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=len(h), bbox_to_anchor=(0.5, -0.01), frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def plot_leo_keeping_dv(
    keeping, *, ax=None, title="Energy-matching ΔV at the end of each orbit (App F)", legend_outside=None
):
    """|ΔV| [m/s] of each formation-keeping firing (one at the end of each chief orbit),
    log scale, integer orbit ticks; `keeping`: `(label, LEOKeepingResult)` pairs (`dv_norm` in km/s)."""
    from matplotlib.ticker import MaxNLocator

    from ._style import COLORS, MARKERS

    plt = _plt()
    outside = ax is None if legend_outside is None else legend_outside
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.8))
    for n, (label, kr) in enumerate(keeping):
        dv = np.asarray(kr.dv_norm) * 1e3
        total = float(np.sum(dv))
        ax.semilogy(
            np.arange(1, len(dv) + 1),
            dv,
            marker=MARKERS[1 + n % (len(MARKERS) - 1)],
            ms=4,
            color=COLORS[n % len(COLORS)],
            label=f"{label} (total {total:.2e} m/s)",
        )
    n = max((len(np.asarray(kr.dv_norm)) for _, kr in keeping), default=1)
    ax.set_xlim(0.5, n + 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
    ax.set_xlabel("firing at the end of orbit")
    ax.set_ylabel("|ΔV| [m/s]")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    return ax


def plot_rho_band(
    ts,
    rho,
    band,
    *,
    ax=None,
    scale=1.0,
    unit="[km]",
    time_scale=1.0,
    time_unit="[-]",
    period=None,
    labels=None,
    title="ρ(t) of each deputy over the horizon, with its band",
    legend_outside=None,
):
    """ρ(t) `(n_dep, nt)` of each deputy over a multi-period horizon (`keep_formation`'s `ts`,
    `rho`) with its band `(n_dep, 2)` (lower, upper; same unit as `rho`) as a shaded strip of
    the deputy's colour; `period` (in the unit of `ts`) marks the chief's period boundaries.
    A sample outside its band is marked with a cross."""
    from ._style import COLORS

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax(ax) if ax is not None else _plt().subplots(figsize=(9, 4))[1]
    t = np.asarray(ts) * time_scale
    r = np.atleast_2d(np.asarray(rho)) * scale
    b = np.atleast_2d(np.asarray(band)) * scale
    for k in range(r.shape[0]):
        c = COLORS[k % len(COLORS)]
        ax.axhspan(b[k, 0], b[k, 1], color=c, alpha=0.08, lw=0)
        for v in b[k]:
            ax.axhline(v, color=c, lw=0.8, ls="--", alpha=0.7)
        ax.plot(t, r[k], color=c, lw=1.2, label=f"deputy {k + 1}" if labels is None else labels[k])
        out = (r[k] < b[k, 0]) | (r[k] > b[k, 1])
        if np.any(out):
            ax.plot(t[out], r[k][out], "x", color=c, ms=4, label=f"deputy {k + 1} outside its band")
    if period is not None and len(t):
        for x in np.arange(t[0], t[-1] + 1e-9 * abs(t[-1]), period * time_scale)[1:]:
            ax.axvline(x, color="0.6", lw=0.6, ls=":", zorder=0)
    ax.set_xlabel(f"t {time_unit}")
    ax.set_ylabel(f"ρ {unit}")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    return ax


def plot_burns(
    burn_times,
    burn_dv,
    *,
    ax=None,
    dv_scale=1.0,
    dv_unit="[m/s]",
    time_scale=1.0,
    time_unit="[-]",
    labels=None,
    title="Burn timeline: |ΔV| of each burn",
    legend_outside=None,
):
    """The burn timeline of a keeping plan: |ΔV| of every burn `burn_dv` `(n_dep, k, 3)` at
    `burn_times` `(k,)` as stems on a log scale, one marker and colour per deputy, each with
    its total in the legend. Zero burns are left out (a log axis has no zero)."""
    from ._style import COLORS, MARKERS

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax(ax) if ax is not None else _plt().subplots(figsize=(9, 3.8))[1]
    t = np.asarray(burn_times) * time_scale
    dv = np.linalg.norm(np.asarray(burn_dv), axis=-1) * dv_scale
    n = dv.shape[0]
    width = (t[-1] - t[0]) / max(len(t), 1) * 0.12 if len(t) > 1 else 0.0
    for k in range(n):
        c = COLORS[k % len(COLORS)]
        x = t + (k - (n - 1) / 2) * width  # side by side, not on top of each other
        keep = dv[k] > 0
        ax.vlines(x[keep], np.min(dv[dv > 0]) / 10 if np.any(dv > 0) else 1e-12, dv[k][keep], color=c, lw=1.0)
        ax.plot(
            x[keep],
            dv[k][keep],
            marker=MARKERS[1 + k % (len(MARKERS) - 1)],
            color=c,
            ms=5,
            ls="none",
            label=(f"deputy {k + 1}" if labels is None else labels[k]) + f" (total {float(np.sum(dv[k])):.2e})",
        )
    if np.any(dv > 0):
        ax.set_yscale("log")
    ax.set_xlabel(f"t {time_unit}")
    ax.set_ylabel(f"|ΔV| {dv_unit}")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    return ax


def plot_keeping_dv(table, *, ax=None, unit="[m/s per year]", title="Keeping ΔV per deputy", legend_outside=None):
    """Grouped bars, log scale: `table` maps a keeping mode's name to its ΔV per deputy
    `(n_dep,)` (e.g. `{"optics": ..., "optimised": ...}`, in `unit`). Modes whose ΔV is all
    zero ("none") get no bars and say so in the legend."""
    from ._style import COLORS

    outside = ax is None if legend_outside is None else legend_outside
    ax = _ax(ax) if ax is not None else _plt().subplots(figsize=(8, 3.8))[1]
    names = list(table)
    n_dep = max(len(np.atleast_1d(np.asarray(v))) for v in table.values())
    w = 0.8 / max(len(names), 1)
    any_bar = False
    for m, name in enumerate(names):
        v = np.atleast_1d(np.asarray(table[name], dtype=float))
        x = np.arange(1, len(v) + 1) + (m - (len(names) - 1) / 2) * w
        if np.all(v == 0):
            ax.bar([], [], color=COLORS[m % len(COLORS)], label=f"{name} (no burns)")
            continue
        any_bar = True
        ax.bar(x, np.where(v > 0, v, np.nan), width=w, color=COLORS[m % len(COLORS)], label=name)
    if any_bar:
        ax.set_yscale("log")
    ax.set_xticks(np.arange(1, n_dep + 1), [f"deputy {k}" for k in range(1, n_dep + 1)])
    ax.set_ylabel(f"ΔV {unit}")
    if title:
        ax.set_title(title)
    _legend_outside(ax, outside)
    return ax
