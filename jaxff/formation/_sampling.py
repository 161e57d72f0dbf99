"""The scans' sampler: `jaxff._sampling.dopri8_sampled` (moved there for `propagate` and
`manifold`, issue 19), with this module's step-buffer size `_MAX_ROWS` (tests shrink it to
force the diffrax fallback)."""

from __future__ import annotations

from .._sampling import _DENSE
from .._sampling import dopri8_sampled as _dopri8_sampled

__all__ = ["dopri8_sampled", "_DENSE", "_MAX_ROWS"]

#: Stored steps per batch (rows of the dense-output buffer): a batch whose integration needs
#: more sample-holding steps than this falls back to diffrax's `SaveAt(ts)` (a Sun–Earth
#: halo period takes 36 steps).
_MAX_ROWS = 1024


def dopri8_sampled(vector_field, y0s, ts, args, rtol, atol, max_steps, keep: int | None = None):
    """`jaxff._sampling.dopri8_sampled` with at most `_MAX_ROWS` stored steps:
    `(samples (B, n, keep), y1 (B, d), accepted steps (B,), overflow)`."""
    return _dopri8_sampled(vector_field, y0s, ts, args, rtol, atol, max_steps, keep, max_rows=_MAX_ROWS)
