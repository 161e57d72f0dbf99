"""Errors and input checks shared by every public entry point.

The checks run *outside* `jit` on concrete values; on tracers they are skipped
(inside a transformed function the caller is responsible, and solver status is
returned as data instead).
"""

from __future__ import annotations

import jax
import numpy as np
from jax.core import Tracer

__all__ = ["ConvergenceError", "JaxffInputError", "JaxffWarning"]

_X64_HINT = (
    "jaxff needs 64-bit floats (orbits near L1/L2 lose all accuracy in float32). "
    "Add this line before any JAX computation:\n\n"
    "    jax.config.update('jax_enable_x64', True)\n"
)


class JaxffInputError(ValueError):
    """Raised for invalid input (bad μ, unknown libration point, non-finite state...)."""


class JaxffWarning(UserWarning):
    """Warned for input that is legal but almost surely a mistake (a length in km where
    the unit is nondimensional, angles in degrees, a full period where half is expected)."""


class ConvergenceError(RuntimeError):
    """Raised by a solver called with `throw=True` that did not converge.

    The message names the residual and the number of iterations reached.
    """


def is_concrete(x) -> bool:
    """True when `x` holds a concrete value (not a JAX tracer)."""
    leaves = jax.tree_util.tree_leaves(x)
    return not any(isinstance(leaf, Tracer) for leaf in leaves)


def check_x64() -> None:
    """Raise `RuntimeError` with the one line to add when x64 is disabled."""
    if not jax.config.read("jax_enable_x64"):
        raise RuntimeError(_X64_HINT)


def _reject_low_precision(arr: np.ndarray, name: str) -> None:
    if arr.dtype in (np.float32, np.float16):
        raise JaxffInputError(f"{name} was given as {arr.dtype}; jaxff works in float64. " + _X64_HINT)


def check_mu(mu) -> None:
    """Check the CR3BP mass ratio μ = m₂/(m₁+m₂) lies in (0, 0.5]."""
    if not is_concrete(mu):
        return
    arr = np.asarray(mu)
    _reject_low_precision(arr, "mu")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > 0.5):
        raise JaxffInputError(
            f"invalid mass ratio mu={mu!r}: mu = m2/(m1+m2) must lie in (0, 0.5] (m2 is the smaller primary)."
        )


def check_point(point) -> int:
    """Check a libration point index is one of 1..5 and return it as `int`."""
    try:
        p = int(point)
    except (TypeError, ValueError):
        raise JaxffInputError(f"unknown libration point {point!r}: use an integer 1..5 (L1..L5).") from None
    if p != point or p not in (1, 2, 3, 4, 5):
        raise JaxffInputError(f"unknown libration point {point!r}: use an integer 1..5 (L1..L5).")
    return p


def check_state(state, size: int | None = 6, name: str = "state") -> None:
    """Check a state array is finite, float64 and has trailing dimension `size`."""
    if not is_concrete(state):
        return
    arr = np.asarray(state)
    _reject_low_precision(arr, name)
    if size is not None and (arr.ndim == 0 or arr.shape[-1] != size):
        raise JaxffInputError(f"{name} must have shape (..., {size}) [x, y, z, vx, vy, vz]; got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise JaxffInputError(f"{name} contains non-finite values: {arr!r}.")


def check_finite_scalar(value, name: str) -> None:
    """Check a scalar argument (a time, a step) is finite."""
    if not is_concrete(value):
        return
    arr = np.asarray(value)
    if not np.all(np.isfinite(arr)):
        raise JaxffInputError(f"{name} must be finite; got {value!r}.")
