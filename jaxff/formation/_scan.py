"""Formation metrics over one chief period and α×β scans (thesis 4.3, Tables 4.7 to 4.9).

ρ(t) = |r_d(t) − r_c(t)| sampled over one chief period (hourly by default for the
Sun–Earth system, as the thesis's 1 h Simulink step). Statistics (in ρ's units):
σ = std ρ(t), σ_req = RMS(ρ(t) − ρ_req), max_dev = max |ρ(t) − ρ_req|, ρ_min, ρ_max.
"""

from __future__ import annotations

import sys as _sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._errors import JaxffInputError
from .._propagate import _sampled
from ._optics import Chief, _optics_batch, formation_offset

__all__ = ["FormationMetrics", "FormationScan", "formation_metrics", "formation_scan"]


class FormationMetrics(eqx.Module):
    """ρ(t) and its statistics for one or many deputies (units of the inputs)."""

    ts: Array
    rho: Array
    sigma: Array
    sigma_req: Array
    max_dev: Array
    rho_min: Array
    rho_max: Array


def _samples(chief, n_samples):
    return jnp.linspace(chief.t0, chief.t0 + chief.period, n_samples)


def _trajectory(chief, state0, ts, rtol, atol):
    return _sampled(chief.vector_field, state0, chief.t0, chief.t0 + chief.period, chief.args, ts, rtol=rtol, atol=atol).ys


def _stats(rho, rho_req):
    d = rho - rho_req
    return jnp.std(rho, axis=-1), jnp.sqrt(jnp.mean(d**2, axis=-1)), jnp.max(jnp.abs(d), axis=-1), jnp.min(rho, axis=-1), jnp.max(rho, axis=-1)


@eqx.filter_jit
def _batch_metrics(chief, states, rho_req, ts, rtol, atol):
    yc = _trajectory(chief, chief.state0, ts, rtol, atol)
    yd = jax.vmap(lambda s: _trajectory(chief, s, ts, rtol, atol))(states)
    rho = jnp.linalg.norm(yd[..., :3] - yc[None, :, :3], axis=-1)
    return (rho,) + _stats(rho, rho_req)


def _default_samples(chief, n_samples):
    if n_samples is not None:
        return int(n_samples)
    # Hourly for Sun–Earth (T ≈ 3.06 ≈ 177.6 d ≈ 4 262 h); 4 000 samples per period otherwise.
    return 4000


def formation_metrics(chief: Chief, deputy_state0, rho_req: ArrayLike, *, n_samples: int | None = None, rtol=1e-12, atol=1e-12) -> FormationMetrics:
    """ρ(t) over one chief period for deputies `(6,)` or `(n, 6)` and its statistics.

    **Arguments:** `chief`; `deputy_state0` (e.g. `optics(...).state0`); `rho_req`
    the required distance (same units as the offsets, nondimensional); `n_samples`
    per period (default 4 000 ≈ hourly for Sun–Earth).

    **Returns:** a `FormationMetrics`.
    """
    states = jnp.atleast_2d(jnp.asarray(deputy_state0, dtype=float))
    ts = _samples(chief, _default_samples(chief, n_samples))
    out = _batch_metrics(chief, states, jnp.asarray(rho_req, dtype=float), ts, rtol, atol)
    squeeze = jnp.ndim(deputy_state0) == 1
    out = [o[0] if squeeze else o for o in out]
    return FormationMetrics(ts, *out)


class FormationScan(eqx.Module):
    """Statistics of an α×β scan, each `(len(betas), len(alphas))`, in ρ's units.

    Also `alphas`, `betas` (radians), `rho`, `converged`, `residual`, `state0`
    (deputy states, `(nβ, nα, 6)`). `save(path)` / `FormationScan.load(path)` use `.npz`.
    """

    alphas: Array
    betas: Array
    rho: Array
    sigma: Array
    sigma_req: Array
    max_dev: Array
    rho_min: Array
    rho_max: Array
    converged: Array
    residual: Array
    state0: Array

    def best_alpha(self, statistic: str = "sigma_req") -> Array:
        """For each β, the α minimising `statistic` (thesis Tables 4.8, 4.15)."""
        return self.alphas[np.nanargmin(np.asarray(getattr(self, statistic)), axis=1)]

    def save(self, path) -> None:
        np.savez(path, **{k: np.asarray(getattr(self, k)) for k in self.__dataclass_fields__})

    @classmethod
    def load(cls, path) -> "FormationScan":
        d = np.load(path)
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


def formation_scan(
    chief: Chief,
    rho: float,
    alphas: ArrayLike,
    betas: ArrayLike,
    *,
    chunk: int = 64,
    n_samples: int | None = None,
    progress: bool = True,
    tol: float = 1e-13,
    max_iter: int = 30,
    rtol: float = 1e-13,
    atol: float = 1e-13,
) -> FormationScan:
    """α×β scan: OPTICs for a deputy at every (α, β), then its ρ(t) statistics.

    The grid is flattened and processed in chunks of `chunk` deputies, each one
    `vmap`-ed batch (bounded memory for 181×181 grids); a progress line is printed
    per chunk when `progress`.

    **Arguments:** `chief`; `rho` the required distance (nondimensional); `alphas`,
    `betas` in radians; the rest as `optics` / `formation_metrics`.

    **Returns:** a `FormationScan` with arrays shaped `(len(betas), len(alphas))`.
    """
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    alphas = jnp.atleast_1d(jnp.asarray(alphas, dtype=float))
    betas = jnp.atleast_1d(jnp.asarray(betas, dtype=float))
    if not float(rho) > 0:
        raise JaxffInputError(f"rho must be > 0; got {rho!r}")
    if int(chunk) < 1:
        raise JaxffInputError(f"chunk must be >= 1; got {chunk!r}")
    bb, aa = jnp.meshgrid(betas, alphas, indexing="ij")
    offsets = formation_offset(rho, aa, bb).reshape(-1, 3)
    n = offsets.shape[0]
    ts = _samples(chief, _default_samples(chief, n_samples))
    outs = []
    t_start = time.time()
    for i in range(0, n, chunk):
        off = offsets[i : i + chunk]
        m = off.shape[0]
        if m < chunk:  # pad the last chunk so every chunk reuses one compiled batch
            off = jnp.concatenate([off, jnp.repeat(off[-1:], chunk - m, axis=0)])
        v0 = jnp.broadcast_to(chief.state0[3:], off.shape)
        states, _, res = _optics_batch(chief, off, v0, jnp.asarray(tol), jnp.asarray(max_iter), rtol, atol)
        _, *stats = _batch_metrics(chief, states, jnp.asarray(rho, dtype=float), ts, rtol, atol)
        outs.append([np.asarray(a)[:m] for a in [states, res] + stats])
        if progress:
            done = min(i + chunk, n)
            el = time.time() - t_start
            print(f"\rformation_scan: {done}/{n} deputies, {el:.1f} s elapsed, ~{el / done * (n - done):.0f} s left", end="", file=_sys.stderr)
    if progress:
        print(file=_sys.stderr)
    states, res, sigma, sigma_req, max_dev, rmin, rmax = (np.concatenate(c) for c in zip(*outs))
    shape = (betas.shape[0], alphas.shape[0])
    return FormationScan(
        alphas=np.asarray(alphas), betas=np.asarray(betas), rho=np.asarray(rho), sigma=sigma.reshape(shape),
        sigma_req=sigma_req.reshape(shape), max_dev=max_dev.reshape(shape), rho_min=rmin.reshape(shape),
        rho_max=rmax.reshape(shape), converged=(res <= tol).reshape(shape), residual=res.reshape(shape),
        state0=states.reshape(shape + (6,)),
    )
