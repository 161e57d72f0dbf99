"""The x–z-plane mirror symmetry of the CR3BP (thesis 3.2.1, eq. 3-7).

If X(t) solves the CR3BP, so does S X(−t), with S = diag(1, −1, 1, −1, 1, −1).
A state on the x–z plane crossing it perpendicularly (y = ẋ = ż = 0) is its own
mirror image, so its forward and backward trajectories are mirror images:
X(−t) = S X(t). Symmetric periodic (halo, Lyapunov) orbits rest on this.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._cr3bp import cr3bp_rhs
from ._errors import check_x64
from ._propagate import propagate

__all__ = ["mirror_state", "symmetric_pair"]

_S = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])  # NumPy: no JAX backend started on import


def mirror_state(state: Float[ArrayLike, "... 6"]) -> Float[Array, "... 6"]:
    """S X = (x, −y, z, −ẋ, ẏ, −ż): the mirror image in the x–z plane (eq. 3-7)."""
    check_x64()
    return jnp.asarray(state) * _S


def symmetric_pair(
    state0: Float[ArrayLike, "6"], t: ArrayLike, mu: ArrayLike, **kwargs
) -> tuple[Float[Array, "6"], Float[Array, "6"]]:
    """Propagate `state0` forward to `t` and backward to `−t` (thesis Table 3.1).

    **Returns:** `(X(t), X(−t))`. For a state with y = ẋ = ż = 0 the second is the
    mirror of the first, `X(−t) = mirror_state(X(t))`, to integrator tolerance.
    """
    fwd = propagate(cr3bp_rhs, state0, 0.0, t, mu, **kwargs).ys[-1]
    bwd = propagate(cr3bp_rhs, state0, 0.0, -jnp.asarray(t), mu, **kwargs).ys[-1]
    return fwd, bwd
