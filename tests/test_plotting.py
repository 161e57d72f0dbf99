"""Figures (issue 8): units on the axes, bodies marked where they are."""

import matplotlib

matplotlib.use("Agg")
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot  # noqa: E402
import numpy as np  # noqa: E402

import jaxff  # noqa: E402
from jaxff import leo, plotting  # noqa: E402

SYS = jaxff.SUN_EARTH_THESIS


def test_family_and_orbit_mark_the_libration_point_and_earth():
    L1 = np.asarray(jaxff.libration_points(SYS.mu))[0]
    ring = np.stack(
        [
            np.c_[L1[0] + 1e-3 * np.cos(t), 1e-3 * np.sin(t), 0 * t, 0 * t, 0 * t, 0 * t]
            for t in [np.linspace(0, 6.3, 50)] * 3
        ]
    )
    ring[1, :, 2] += 1e-4
    ax = plotting.plot_family_3d(ring, system=SYS, mark_points=(1,), mark_earth=True)
    assert ax.get_xlabel() == "x [km]" and ax.get_zlabel() == "z [km]"
    pts = [np.asarray(c._offsets3d)[:, 0] for c in ax.collections]
    np.testing.assert_allclose(pts[0][:1], L1[0] * SYS.length_km, rtol=1e-12)  # L1 marker in km
    np.testing.assert_allclose(pts[1][:1], (1 - SYS.mu) * SYS.length_km, rtol=1e-12)  # Earth
    assert len(ax.lines) == 3
    matplotlib.pyplot.close(ax.figure)


def test_leo_figures_have_units():
    c = leo.ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)
    tr = leo.propagate_relative(c, leo.pco_initial_conditions(c, 1.0, 0.5), 1, ts=jnp.linspace(0, float(c.period), 30))
    ax = plotting.plot_leo_rho([("PCO", tr)], period=c.period)
    assert ax.get_xlabel() == "chief orbits" and ax.get_ylabel() == "ρ [km]"
    np.testing.assert_allclose(ax.lines[0].get_xdata()[-1], 1.0, rtol=1e-12)
    fig = plotting.plot_leo_projections([("PCO", tr)])
    labels = [(a.get_xlabel(), a.get_ylabel()) for a in fig.axes[:3]]
    assert labels == [
        ("x radial [km]", "y along-track [km]"),
        ("y along-track [km]", "z cross-track [km]"),
        ("x radial [km]", "z cross-track [km]"),
    ]
    matplotlib.pyplot.close("all")


# --- issue 20: figures a researcher would put in a paper -------------------------------------

from types import SimpleNamespace  # noqa: E402

import pytest  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from jaxff._style import coincident_groups  # noqa: E402


def _l1_x(mu):
    """L1's x from dΩ/dx = 0 on the x axis (independent of jaxff.libration_points)."""

    def dUdx(x):
        return x - (1 - mu) * (x + mu) / abs(x + mu) ** 3 - mu * (x - 1 + mu) / abs(x - 1 + mu) ** 3

    return brentq(dUdx, 0.5, 1 - mu - 1e-6, xtol=1e-15)


def _overlaps(texts, renderer):
    """Pairs of visible, non-empty tick labels whose drawn boxes overlap."""
    boxes = [t.get_window_extent(renderer) for t in texts if t.get_visible() and t.get_text()]
    return [(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1 :] if a.overlaps(b)]


def test_chief_orbit_in_thousand_km_from_the_point_with_bodies_and_equal_axes():
    xl1 = _l1_x(SYS.mu)
    th = np.linspace(0, 2 * np.pi, 200)
    ys = np.c_[xl1 + 1.6e-3 * np.cos(th), 5e-3 * np.sin(th), 2e-3 * np.cos(th), 0 * th, 0 * th, 0 * th]
    with plotting.style():
        fig = plotting.plot_chief_orbit(ys, SYS, 1, title="t")
    ax3, axy, ayz = fig.axes[:3]
    s = SYS.length_km / 1e3
    # the orbit relative to L1 in 10³ km; 1e-9 kkm = 1 mm, far below any drawn difference
    np.testing.assert_allclose(axy.lines[0].get_xdata(), (ys[:, 0] - xl1) * s, atol=1e-6)
    np.testing.assert_allclose(ayz.lines[0].get_ydata(), ys[:, 2] * s, atol=1e-9)
    assert "10³ km" in axy.get_xlabel() and "L" in axy.get_xlabel()
    labels = fig.legends[0].get_texts()
    assert [t.get_text() for t in labels] == ["chief", "L1", "L2", "Earth"]
    earth = axy.collections[2].get_offsets()[0]
    np.testing.assert_allclose(earth[0], (1 - SYS.mu - xl1) * s, rtol=1e-9)  # the Earth, ≈ 1.5e3 kkm sunward
    assert axy.get_aspect() == 1.0 and ayz.get_aspect() == 1.0
    spans = [np.ptp(lim) for lim in (ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)  # a cube: equal scale in 3-D
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in (axy, ayz):
        assert not _overlaps(ax.get_xticklabels(), r) and not _overlaps(ax.get_yticklabels(), r)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        assert not _overlaps(axis.get_ticklabels(), r)
    matplotlib.pyplot.close(fig)
    # the check sees collisions: 40 long labels on one small axis
    fig, ax = matplotlib.pyplot.subplots(figsize=(3, 2))
    ax.set_xticks(np.arange(40), [f"{1.48e8 + k:.0f}" for k in range(40)])
    fig.canvas.draw()
    assert _overlaps(ax.get_xticklabels(), fig.canvas.get_renderer())
    matplotlib.pyplot.close(fig)


def test_coincident_groups_finds_equal_curves_only():
    t = np.linspace(0, 1, 50)
    c = np.stack([np.sin(t), np.cos(t), np.sin(t) * (1 + 1e-4), np.cos(t) + 0.1])
    assert coincident_groups(c, 2e-3) == [[0, 2]]
    assert coincident_groups(c, 1e-6) == []  # 1e-4 apart: not equal at 1e-6


def _symmetric_relative(nt=200):
    t = np.linspace(0, 2 * np.pi, nt)
    d1 = np.c_[np.cos(t), 0.5 * np.sin(t), 0.2 * np.sin(2 * t)]
    d2 = np.c_[-0.3 * np.sin(t), np.cos(t) * 0.8, 0.6 * np.cos(t)]
    return t, np.stack([d1, d2, -d1, -d2])


def test_rho_draws_coinciding_deputies_distinctly_and_explains_them():
    t, rel = _symmetric_relative()
    with plotting.style():
        ax = plotting.plot_rho(t, rel, 1.0, scale=2.0, time_unit="[d]")
    lines = ax.lines[:4]
    np.testing.assert_allclose(lines[2].get_ydata(), 2 * np.linalg.norm(rel[2], axis=1), rtol=1e-12)
    # deputy 3 lies on deputy 1: it must differ in dash and carry markers to be seen
    assert lines[0].get_linestyle() == "-" and lines[2].get_linestyle() != "-"
    assert lines[2].get_marker() not in (None, "None", "") and lines[0].get_linewidth() > lines[2].get_linewidth()
    req = [ln for ln in ax.lines if ln.get_label().startswith("ρ")]
    assert len(req) == 1 and np.allclose(req[0].get_ydata(), 2.0)
    note = " ".join(tx.get_text() for tx in ax.texts)
    assert "1 = 3" in note and "2 = 4" in note and "opposite" in note
    fig = ax.figure
    fig.canvas.draw()
    leg = ax.get_legend().get_window_extent()
    assert leg.x0 >= ax.get_window_extent().x1  # the legend is off the curves
    matplotlib.pyplot.close(fig)
    # in a panel the caller made, the legend stays inside (a neighbouring panel may sit to its right)
    fig, (a1, _) = matplotlib.pyplot.subplots(1, 2)
    plotting.plot_rho(t, rel, 1.0, ax=a1)
    fig.canvas.draw()
    box, leg = a1.get_window_extent(), a1.get_legend().get_window_extent()
    assert box.x0 <= leg.x0 and leg.x1 <= box.x1
    matplotlib.pyplot.close(fig)
    # no coincidence, no note
    rel2 = rel.copy()
    rel2[2] *= 1.3
    rel2[3] *= 0.7
    ax = plotting.plot_rho(t, rel2, 1.0)
    assert not ax.texts
    matplotlib.pyplot.close(ax.figure)


def test_pair_distances_note_names_the_equal_pairs():
    t, rel = _symmetric_relative()
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    d = np.stack([np.linalg.norm(rel[i] - rel[j], axis=1) for i, j in pairs])
    ax = plotting.plot_pair_distances(t, d, pairs, relative=rel)
    note = ax.texts[0].get_text()
    assert "1–2 = 3–4" in note and "1–4 = 2–3" in note and "symmetric" in note
    assert ax.get_title()
    matplotlib.pyplot.close(ax.figure)


def test_formation_planes_have_a_time_colour_bar_and_title():
    t, rel = _symmetric_relative(121)
    ax = plotting.plot_formation_planes(rel, ts=t, time_scale=10.0, time_unit="[d]", n_planes=6)
    fig = ax.figure
    cb = fig.axes[-1]
    times = 10.0 * t[np.linspace(0, 120, 7)[:-1].astype(int)]  # 6 planes over [0, T), the end left out
    np.testing.assert_allclose(cb.get_yticks(), times, rtol=1e-12)
    assert "[d]" in cb.get_ylabel() and ax.get_title()
    assert len(ax.collections) == 6 + 1  # the planes and the chief
    matplotlib.pyplot.close(fig)


def test_scan_heatmap_names_the_statistic_and_keeps_the_legend_off_the_cells():
    a, b = np.radians(np.arange(0, 181, 30.0)), np.radians(np.arange(0, 181, 30.0))
    z = np.add.outer(np.cos(b), np.sin(a)) ** 2
    scan = SimpleNamespace(alphas=a, betas=b, sigma_req=z, best_alpha=lambda s: a[np.argmin(z, axis=1)])
    ax = plotting.plot_scan_heatmap(scan, "sigma_req", title="σ_req at L1")
    fig = ax.figure
    assert fig.axes[-1].get_ylabel().startswith("σ$_{req}$")
    fig.canvas.draw()
    assert ax.get_legend().get_window_extent().y1 <= ax.get_window_extent().y0  # under the axes
    np.testing.assert_allclose(ax.get_xticks()[(ax.get_xticks() >= 0) & (ax.get_xticks() <= 180)], np.degrees(a))
    matplotlib.pyplot.close(fig)


def test_leo_dv_integer_ticks_and_label_inside_the_saved_figure(tmp_path):
    kr = SimpleNamespace(dv_norm=np.array([3e-6, 2e-8, 1.9e-8, 2e-8, 2.1e-8]))
    with plotting.style():
        ax = plotting.plot_leo_keeping_dv([("PCO", kr)])
    fig = ax.figure
    fig.canvas.draw()
    ticks = [x for x in ax.get_xticks() if ax.get_xlim()[0] <= x <= ax.get_xlim()[1]]
    np.testing.assert_array_equal(ticks, np.round(ticks))
    assert "total" in ax.get_legend().get_texts()[0].get_text()
    tight = fig.get_tightbbox(fig.canvas.get_renderer())
    lab = ax.xaxis.label.get_window_extent().transformed(fig.dpi_scale_trans.inverted())
    assert tight.y0 <= lab.y0 and lab.y1 <= tight.y1  # bbox_inches="tight" keeps the x label
    fig.savefig(tmp_path / "dv.png", **plotting.SAVE)
    matplotlib.pyplot.close(fig)


@pytest.mark.parametrize("n", [1, 3])
def test_relative_3d_legend_names_starts_and_chief(n):
    _, rel = _symmetric_relative(50)
    ax = plotting.plot_relative_3d(rel[:n])
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert names == [f"deputy {k + 1}" for k in range(n)] + ["start (t = 0)", "chief"]
    matplotlib.pyplot.close(ax.figure)
