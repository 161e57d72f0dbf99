"""The one timing rule of the benchmarks (no jax import: `hiten_peer.py` runs hiten without it).

`timeit(fn, repeats)` calls `fn` once (the first call: compilation or JIT included), then
`repeats` more times, and returns `(median of the repeats, first-call time, the repeat times,
the last output)`, seconds of wall time (`time.perf_counter`).
"""

from __future__ import annotations

import statistics
import time


def timeit(fn, repeats: int):
    t = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t
    times = []
    for _ in range(max(1, int(repeats))):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), first, times, out
