"""Stability of periodic orbits: monodromy matrix, eigenvalues in reciprocal pairs,
stability indices ν = ½(λ + 1/λ) (thesis 3.2.3.2; Howell 1984, Zagouras & Markellos 1985)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError
from .._propagate import Integrator

__all__ = ["monodromy", "monodromy_eigenvalues", "stability_indices"]


@eqx.filter_jit
def _monodromy(mu, state0, period, integrator):
    # Φ(T, 0) = ∂X(T)/∂X(0): jacfwd through one integration (the 6 tangents ride on it).
    return jax.jacfwd(lambda s: integrator.flow(cr3bp_rhs, s, 0.0, period, mu))(state0)


def monodromy(orbit, *, integrator: Integrator = Integrator()) -> Float[Array, "6 6"]:
    """Monodromy matrix M = Φ(T, 0) of a `PeriodicOrbit` (thesis 3.2.3.2): `jax.jacfwd` of
    the full-period flow through diffrax (forward mode).

    **Arguments:**

    - `orbit`: a `PeriodicOrbit` (`state0`, `period`, `mu`; CR3BP, nondimensional).
    - `integrator`: the `Integrator` (default adaptive Dopri8 at rtol = atol = 1e-13).

    **Returns:** `(6, 6)` M; non-finite where the integration failed (never raises, also
    under `jit`/`vmap`).
    """
    return _monodromy(
        jnp.asarray(orbit.mu, dtype=float),
        jnp.asarray(orbit.state0, dtype=float),
        jnp.asarray(orbit.period, dtype=float),
        integrator,
    )


def _pair(eigs: np.ndarray) -> np.ndarray:
    # Greedy reciprocal pairing: take the largest-modulus remaining λ, match it with
    # the remaining eigenvalue closest to 1/λ. Returns [λ1, 1/λ1, λ2, 1/λ2, λ3, 1/λ3].
    rest = list(eigs)
    out = []
    while rest:
        rest.sort(key=lambda e: -abs(e))
        lam = rest.pop(0)
        k = int(np.argmin([abs(e - 1.0 / lam) for e in rest]))
        out += [lam, rest.pop(k)]
    return np.array(out)


def monodromy_eigenvalues(orbit, **kwargs) -> Complex[Array, "6"]:
    """Eigenvalues of the monodromy matrix sorted into reciprocal pairs (λ, 1/λ).

    Pairs are ordered by decreasing |λ|: for an unstable halo the (λ_u, 1/λ_u)
    pair first, then the trivial unit pair and the center pair (in order of modulus).
    Keyword arguments (`integrator`) go to `monodromy`.
    """
    m = np.asarray(monodromy(orbit, **kwargs))
    if not np.all(np.isfinite(m)):
        raise JaxffInputError(
            "the monodromy matrix is not finite: the full-period integration of the orbit failed "
            "(is it a converged orbit? see orbit.status)"
        )
    return jnp.asarray(_pair(np.linalg.eigvals(m)))


def stability_indices(orbit, **kwargs) -> Complex[Array, "3"]:
    """Stability indices ν = ½(λ + 1/λ), one per reciprocal pair (thesis 3.2.3.2).

    The orbit is linearly stable iff every |ν| ≤ 1 with ν real; for halo orbits one
    ν is ≈ 1 (the trivial pair). Returned complex to keep complex quartets exact.
    """
    eigs = np.asarray(monodromy_eigenvalues(orbit, **kwargs))
    lam = eigs[0::2]
    return jnp.asarray(0.5 * (lam + 1.0 / lam))
