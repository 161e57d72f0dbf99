"""The one figure style of jaxff (`jaxff.plotting` and the `jaxff` command's PNGs).

`style()` is a matplotlib `rc_context` with `RC`: figures made inside it share fonts, line
widths, grid and colour cycle (rcParams are read when an artist is created, so the figure
is built inside the context, not only saved there). `SAVE` holds the savefig keywords
(`bbox_inches="tight"`: nothing cut off at the edge). `series_styles` gives curves that may
coincide distinct dashes, widths and markers, so that every curve stays visible.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

#: Colour-blind-safe cycle (Okabe & Ito 2008), in the order the curves are drawn.
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")

#: rcParams of every jaxff figure.
RC = {
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "axes.prop_cycle": None,  # filled in below (needs matplotlib's cycler)
    "legend.framealpha": 0.9,
    "image.cmap": "viridis",
    "mathtext.default": "regular",
}

#: Keywords of every `savefig` (tight bounding box; the DPI of `RC`).
SAVE = dict(format="png", dpi=150, bbox_inches="tight", pad_inches=0.08)

#: Dash patterns and markers for the 1st, 2nd, 3rd ... curve of a group of coinciding curves.
DASHES = ("-", (0, (5, 3)), (0, (1.5, 2)), (0, (6, 2, 1.5, 2)))
MARKERS = (None, "o", "s", "^", "v", "D")


def _rc() -> dict[Any, Any]:
    from cycler import cycler

    return dict(RC, **{"axes.prop_cycle": cycler(color=list(COLORS))})


@contextlib.contextmanager
def style():
    """A context in which figures get jaxff's style (`RC`)."""
    import matplotlib

    with matplotlib.rc_context(_rc()):
        yield


def coincident_groups(curves, rtol: float = 1e-6) -> list[list[int]]:
    """Indices of curves that coincide: `curves` `(n, nt)`; curves i and j coincide where
    max |c_i − c_j| <= rtol · max |c| (the whole set's scale). Groups of one are left out."""
    c = np.asarray(curves, dtype=float)
    scale = float(np.nanmax(np.abs(c))) if c.size else 0.0
    groups: list[list[int]] = []
    seen: set[int] = set()
    for i in range(len(c)):
        if i in seen:
            continue
        g = [i] + [j for j in range(i + 1, len(c)) if j not in seen and np.nanmax(np.abs(c[i] - c[j])) <= rtol * scale]
        seen.update(g)
        if len(g) > 1:
            groups.append(g)
    return groups


def series_styles(n: int, groups=(), n_points: int = 100) -> list[dict]:
    """Line keywords for `n` curves, the k-th member of a coinciding group (`groups` from
    `coincident_groups`) drawn thinner, dashed and with markers (staggered along the curve)
    over the earlier ones, so that each of them shows. `n_points`: samples per curve."""
    rank = {j: r for g in groups for r, j in enumerate(g)}
    out = []
    for k in range(n):
        r = rank.get(k, 0)
        kw: dict = dict(color=COLORS[k % len(COLORS)], lw=max(2.6 - 0.8 * r, 1.0), ls=DASHES[r % len(DASHES)])
        if r:
            every = max(n_points // 12, 1)
            kw.update(
                marker=MARKERS[r % len(MARKERS)],
                ms=4.5,
                markevery=(every * r // (len(DASHES) + 1), every),
                mfc="white",
            )
        out.append(kw)
    return out
