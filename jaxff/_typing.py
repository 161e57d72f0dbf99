"""Annotation aliases for what jaxff's functions accept.

The test suite checks every annotation at call time (jaxtyping + beartype, pyproject
`addopts`), so an annotation must admit everything a function accepts. Arrays are
`jaxtyping.Float[ArrayLike, "... 6"]` (JAX or NumPy, with their batch dimensions);
scalars are the aliases here. beartype does not apply PEP 484's int → float promotion,
so `x: float` would reject `1`, and it would reject a JAX scalar such as
`jnp.radians(102.5)`.
"""

from __future__ import annotations

import jax
import numpy as np

__all__ = ["RealScalarLike"]

#: A real number: a Python `float` or `int`, a NumPy scalar, or a 0-d JAX or NumPy array
#: (the shape is not checked here; the function's own checks say what it needs).
RealScalarLike = float | int | np.floating | np.integer | jax.Array | np.ndarray
