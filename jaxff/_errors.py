"""Errors and input checks shared by every public entry point.

The checks run *outside* `jit` on concrete values; on tracers they are skipped
(inside a transformed function the caller is responsible, and solver status is
returned as data instead).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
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


def dynamic(value, dtype=float):
    """A jitted solver's numeric argument as an array, so that changing it reuses the
    compiled solver instead of recompiling (`eqx.filter_jit` treats Python numbers as
    static). NumPy where concrete: it is traced like a JAX array, without the ~0.1 ms an
    eager `jnp.asarray` dispatch costs per argument."""
    if is_concrete(value):
        return np.asarray(value, dtype=dtype)
    return jnp.asarray(value, dtype=dtype)


def check_x64() -> None:
    """Raise `RuntimeError` with the one line to add when x64 is disabled."""
    if not jax.config.read("jax_enable_x64"):
        raise RuntimeError(_X64_HINT)


def _dtype_of(x):
    """The dtype of an array, tracer or NumPy scalar; None for anything else (Python numbers,
    which jaxff converts to float64, callables, strings)."""
    dtype = getattr(x, "dtype", None)
    if dtype is None:
        return None
    try:
        return np.dtype(dtype)
    except TypeError:
        return None


def low_precision(x) -> bool:
    """True when `x` (array, tracer or NumPy scalar) is a float or complex type of fewer than
    64 bits per real component: float32, float16, bfloat16, the float8 types, complex64."""
    dtype = _dtype_of(x)
    if dtype is None:
        return False
    if np.issubdtype(dtype, np.complexfloating):
        return dtype.itemsize < 16
    try:  # jnp.finfo knows the ml_dtypes floats (bfloat16, float8_*), which NumPy's issubdtype does not
        return bool(jnp.issubdtype(dtype, jnp.floating)) and jnp.finfo(dtype).bits < 64
    except (TypeError, ValueError):
        return False


def _reject_low_precision(arr, name: str) -> None:
    if low_precision(arr):
        dt = np.dtype(arr.dtype).name
        digits = jnp.finfo(arr.dtype).precision
        hint = "" if jax.config.read("jax_enable_x64") else " " + _X64_HINT
        raise JaxffInputError(
            f"{name} was given as {dt}; jaxff works in float64 ({dt} keeps about {digits} significant "
            "digits: a state near L1/L2 ends up 10^4-10^6 km off after one orbit). Convert it with "
            f"jnp.asarray(x, dtype=jnp.float64).{hint}"
        )


def check_precision(tree, name: str = "args") -> None:
    """Refuse any float/complex leaf of `tree` below 64 bits (float32, float16, bfloat16,
    complex64) with one `JaxffInputError` naming the leaf's path, e.g. `args[0]` or
    `args.mu`. Works on tracers too (the dtype is known at trace time); leaves that are
    not arrays (callables, strings, static settings) are skipped.

    The parameters in `args` travel into the vector field unchanged: a float32 μ there
    carries float32 rounding into every acceleration (μ rounded to float32 alone moves the
    Table 3.3 halo ~30 km in one period), even though the state is float64."""
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    for path, leaf in leaves:
        if low_precision(leaf):
            where = name + jax.tree_util.keystr(path)
            _reject_low_precision(leaf, where)


def check_mu(mu) -> None:
    """Check the CR3BP mass ratio μ = m₂/(m₁+m₂) lies in (0, 0.5] and is float64 (the
    dtype is checked on tracers too; the value only on concrete input)."""
    check_precision(mu, "mu")
    if not is_concrete(mu):
        return
    arr = np.asarray(mu)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > 0.5):
        raise JaxffInputError(
            f"invalid mass ratio mu={mu!r}: mu = m2/(m1+m2) must lie in (0, 0.5] (m2 is the smaller primary)."
        )


def check_point(point) -> int:
    """Check a libration point index is one of 1..5 and return it as `int`.

    The index selects code paths, so it must be a Python int, also under `jit`
    (`jax.jit(f, static_argnums=...)` or a closure), never a traced array."""
    if isinstance(point, Tracer):
        raise JaxffInputError(
            "the libration point index is traced (passed through jit/vmap as an array); it selects code "
            "paths and must be a Python int 1..5: mark it static, e.g. jax.jit(libration_eigenvalues, "
            "static_argnums=1), or close over it (jax.jit(lambda mu: libration_eigenvalues(mu, 1)))."
        )
    try:
        p = int(point)
    except (TypeError, ValueError):
        raise JaxffInputError(f"unknown libration point {point!r}: use an integer 1..5 (L1..L5).") from None
    if p != point or p not in (1, 2, 3, 4, 5):
        raise JaxffInputError(f"unknown libration point {point!r}: use an integer 1..5 (L1..L5).")
    return p


def check_state(state, size: int | None = 6, name: str = "state") -> None:
    """Check a state array is finite, float64 and has trailing dimension `size` (the dtype is
    checked on tracers too; the values and shape only on concrete input)."""
    check_precision(state, name)
    if not is_concrete(state):
        return
    arr = np.asarray(state)
    if size is not None and (arr.ndim == 0 or arr.shape[-1] != size):
        raise JaxffInputError(f"{name} must have shape (..., {size}) [x, y, z, vx, vy, vz]; got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise JaxffInputError(f"{name} contains non-finite values: {arr!r}.")


def check_finite_scalar(value, name: str) -> None:
    """Check a scalar argument (a time, a step) is finite and not below float64 (a float32
    time 3.06 is 3.0599999 and a float32 Julian date resolves only ~4 minutes)."""
    check_precision(value, name)
    if not is_concrete(value):
        return
    arr = np.asarray(value)
    if not np.all(np.isfinite(arr)):
        raise JaxffInputError(f"{name} must be finite; got {value!r}.")
