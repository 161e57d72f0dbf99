"""The thesis's formation types near L1/L2 (4.3.1, 4.3.2, 4.4): deputies at (ρ, α, β)
offsets from the chief, designed together as one OPTICs batch.

Angles follow eq. 4-20: elevation α from the synodic x–y plane, azimuth β from +x
toward +y; offset = ρ (cos α cos β, cos α sin β, sin α). Deputies are numbered as in
the thesis's tables.

| formation | thesis table | deputies (β, α) |
|---|---|---|
| `equilateral_triangle` (ETF) | 4.2, 4.11 | (90°, 90°), (90°, 210°), (90°, −30°) |
| `square` (SF) | 4.4, 4.13 | (90°, 0), (0, 90°), (−90°, 0), (0, −90°) |
| `inclined_square` (ISF) | 4.6 | (90°, 0), (0, i), (−90°, 0), (0, i − 180°) |
| `uniform_aligned` (UAF) | 4.10, 4.17 | ρ = 1, 2, 3, 4 km at (0, α_opt) |
| `successive_pairs` | 4.3.2.2 | ρ_k at (0, α_opt) and at (0, α_opt − 180°) |

ISF's i is the chief's quasi-plane inclination (`quasi_plane_inclination`, 126.7775° in
the thesis) or, for the "optimum ISF", the best elevation from a scan (102.5° at L1,
110.5° at L2).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._errors import JaxffInputError, check_x64
from .._propagate import Integrator
from .._typing import RealScalarLike
from ._optics import Chief, FormationDesign, _offset, optics

__all__ = [
    "Formation",
    "design_formation",
    "equilateral_triangle",
    "inclined_square",
    "quasi_plane_inclination",
    "square",
    "successive_pairs",
    "uniform_aligned",
]


class Formation(eqx.Module):
    """A set of deputy offsets (ρ, α, β) around the chief.

    **Fields:** `name` (static); `rho` `(n,)` (nondimensional, or any length unit the
    caller keeps consistent); `alpha`, `beta` `(n,)` radians. `offsets()` gives the
    `(n, 3)` synodic offsets of eq. 4-20.
    """

    rho: Array
    alpha: Array
    beta: Array
    name: str = eqx.field(static=True, default="custom")

    def __init__(self, rho, alpha, beta, name: str = "custom"):
        check_x64()
        rho, alpha, beta = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (rho, alpha, beta)))
        if rho.ndim != 1:
            raise JaxffInputError(f"a formation needs 1-D rho/alpha/beta; got shape {rho.shape}")
        if np.any(~np.isfinite(rho)) or np.any(rho <= 0):
            raise JaxffInputError(f"every deputy needs rho > 0; got {rho}")
        self.rho, self.alpha, self.beta = (jnp.asarray(v) for v in (rho, alpha, beta))
        self.name = name

    def __len__(self) -> int:
        return int(self.rho.shape[0])

    def offsets(self) -> Array:
        """`(n, 3)` offsets (eq. 4-20), in the units of `rho` (`optics` checks that they
        are plausible nondimensional lengths)."""
        return _offset(self.rho, self.alpha, self.beta)


def _deg(*v):
    return np.radians(np.asarray(v, dtype=float))


def equilateral_triangle(rho: float) -> Formation:
    """ETF (Tables 4.2, 4.11): three deputies on a circle of radius ρ in the y–z plane, 120° apart."""
    return Formation(rho, _deg(90.0, 210.0, -30.0), _deg(90.0, 90.0, 90.0), "ETF")


def square(rho: float) -> Formation:
    """SF (Tables 4.4, 4.13): deputies at ±y and ±z, distance ρ."""
    return Formation(rho, _deg(0.0, 90.0, 0.0, -90.0), _deg(90.0, 0.0, -90.0, 0.0), "SF")


def inclined_square(rho: float, inclination: RealScalarLike) -> Formation:
    """ISF (Table 4.6): the square with its z pair tilted to elevation `inclination` (radians)
    and `inclination − π` in the x–z plane (126.7775° and −53.2225° in the thesis)."""
    i = float(inclination)
    return Formation(rho, np.array([0.0, i, 0.0, i - np.pi]), _deg(90.0, 0.0, -90.0, 0.0), "ISF")


def uniform_aligned(rhos: ArrayLike | Sequence[ArrayLike], alpha: float, beta: float = 0.0) -> Formation:
    """UAF (Tables 4.10, 4.17): deputies on one line at elevation α (radians), ρ = `rhos`."""
    rhos = np.asarray(rhos, dtype=float)
    return Formation(rhos, np.full(rhos.shape, float(alpha)), np.full(rhos.shape, float(beta)), "UAF")


def successive_pairs(rhos: ArrayLike | Sequence[ArrayLike], alpha: float, beta: float = 0.0) -> Formation:
    """Formation with successive pairs (4.3.2.2, Fig. 4-54): `rhos` at elevation α and the
    same at α − π (the opposite side of the chief)."""
    rhos = np.asarray(rhos, dtype=float)
    a = np.concatenate([np.full(rhos.shape, float(alpha)), np.full(rhos.shape, float(alpha) - np.pi)])
    return Formation(np.concatenate([rhos, rhos]), a, np.full(a.shape, float(beta)), "successive pairs")


def quasi_plane_inclination(chief: Chief, *, integrator: Integrator = Integrator(rtol=1e-12, atol=1e-12)) -> Array:
    """Inclination of the chief's quasi-plane to the x–y plane (4.3.1.3, Fig. 4-26), radians.

    The thesis takes the line from the chief's half-period position (its "2nd point")
    to its initial position (the "1st point") in the x–z projection:
    i = atan2(z₁ − z₂, x₁ − x₂), in (0, π) — 126.7775° for its L1 chief.

    **Arguments:** `chief`; `integrator` of the half-period propagation (default
    adaptive Dopri8 at rtol = atol = 1e-12).

    **Returns:** i in radians (NaN if the propagation fails).
    """
    check_x64()
    chief = chief if isinstance(chief, Chief) else Chief.from_orbit(chief)
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    r1 = chief.state0[:3]
    r2 = integrator.flow(chief.vector_field, chief.state0, chief.t0, chief.t0 + 0.5 * chief.period, chief.args)[:3]
    i = jnp.arctan2(r1[2] - r2[2], r1[0] - r2[0])
    return jnp.where(i < 0, i + jnp.pi, i)


def design_formation(chief: Chief, formation: Formation, **optics_kwargs) -> FormationDesign:
    """OPTICs for every deputy of `formation` as one `vmap` batch (thesis Tables 4.3, 4.5, 4.7).

    **Arguments:** `chief`; `formation` with `rho` in the chief's (nondimensional)
    length unit; keyword arguments go to `optics` (tolerances, `throw`).

    **Returns:** a `FormationDesign` with `(n, …)` fields, deputies in table order.
    """
    check_x64()
    if not isinstance(formation, Formation):
        raise JaxffInputError(f"formation must be a Formation; got {type(formation).__name__}")
    return optics(chief, formation.offsets(), **optics_kwargs)
