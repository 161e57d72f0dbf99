"""Solver status as data (the codes every solver result reports through `.status`)."""

from __future__ import annotations

import enum

import jax.numpy as jnp

__all__ = ["Status", "solver_status", "ILL_CONDITIONED_ABOVE"]

#: A Newton Jacobian whose 2-norm condition number exceeds this is reported as ill-conditioned:
#: the step then loses ~cond·1e-16 of relative accuracy (1e-4 at 1e12).
ILL_CONDITIONED_ABOVE = 1e12


class Status(enum.IntEnum):
    """Outcome of a Newton or continuation solve.

    - `CONVERGED` (0): residual ≤ tol.
    - `MAX_ITERATIONS` (1): the iteration limit was reached first.
    - `NONFINITE` (2): the residual became NaN/inf (e.g. the integration failed or left
      the domain: a collision, max steps reached).
    - `ILL_CONDITIONED` (3): converged or not, the Jacobian at the last iterate has a
      condition number above `ILL_CONDITIONED_ABOVE`: the answer is not trustworthy.
    """

    CONVERGED = 0
    MAX_ITERATIONS = 1
    NONFINITE = 2
    ILL_CONDITIONED = 3


def solver_status(converged, residual, condition=None):
    """`Status` codes (int array, jit/vmap-able) from a result's fields."""
    converged, residual = jnp.asarray(converged), jnp.asarray(residual)
    code = jnp.where(converged, int(Status.CONVERGED), int(Status.MAX_ITERATIONS))
    code = jnp.where(jnp.isfinite(residual), code, int(Status.NONFINITE))
    if condition is not None:
        condition = jnp.asarray(condition)
        code = jnp.where(
            jnp.isfinite(residual) & ~(condition <= ILL_CONDITIONED_ABOVE), int(Status.ILL_CONDITIONED), code
        )
    return code
