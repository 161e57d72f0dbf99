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
    assert labels == [("x [km]", "y [km]"), ("y [km]", "z [km]"), ("x [km]", "z [km]")]
    matplotlib.pyplot.close("all")
