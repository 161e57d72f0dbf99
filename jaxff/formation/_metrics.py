"""What a designed formation does over time (thesis 4.3): ρ(t) and its statistics,
inter-deputy distances (Fig. 4-14, 4-22, 4-48), the plane of the deputies (Fig. 4-15,
4-24) and the multi-period drift caused by the halo's unstable mode.

ρ(t) = |r_d(t) − r_c(t)|, synodic axes, sampled over one chief period (4 000 samples
≈ hourly for Sun–Earth, as the thesis's 1 h Simulink step). Statistics, in ρ's units
(`FormationStatistics`, the base of `FormationMetrics` and `FormationScan`):

- σ = std ρ(t) (the thesis's "sigma results STD");
- σ_req = RMS(ρ(t) − ρ_req) ("sigma to rhoReq");
- max_dev = max |ρ(t) − ρ_req| ("dA(rho − rhoReq)");
- ρ_min, ρ_max.

The sampled trajectories are integrated by an adaptive `Integrator` (the `integrator`
argument); the chief's own integrator (`Chief.integrator`) is for its one-period maps.
"""

import itertools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox import AbstractVar
from jaxtyping import Array, ArrayLike, Float

from .._aot import aot
from .._errors import JaxffInputError, check_state, check_x64
from .._propagate import Integrator, _solve, _ys
from ._optics import Chief, _monodromy

__all__ = [
    "FormationDrift",
    "FormationMetrics",
    "FormationPlane",
    "FormationStatistics",
    "formation_drift",
    "formation_metrics",
    "formation_plane",
    "pair_distances",
]

N_SAMPLES = 4000  # per period: ≈ hourly for the Sun–Earth halo (T ≈ 177.6 d ≈ 4 262 h)


#: The five ρ(t) statistics every `FormationStatistics` holds, in this order.
STATISTICS = ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max")


class FormationStatistics(eqx.Module):
    """The ρ(t) statistics of one or many deputies over one chief period, in ρ's units:
    the base of `FormationMetrics` (one design) and `FormationScan` (an α×β grid).

    **Fields:** `sigma` σ = std ρ(t); `sigma_req` σ_req = RMS(ρ(t) − ρ_req);
    `max_dev` max |ρ(t) − ρ_req|; `rho_min`, `rho_max` (thesis 4.3.2, Tables 4.8, 4.15).
    """

    sigma: AbstractVar[Array]
    sigma_req: AbstractVar[Array]
    max_dev: AbstractVar[Array]
    rho_min: AbstractVar[Array]
    rho_max: AbstractVar[Array]

    def statistic(self, name: str) -> Array:
        """One statistic by name (one of `STATISTICS`)."""
        if name not in STATISTICS:
            raise JaxffInputError(f"statistic must be one of {STATISTICS}; got {name!r}")
        return getattr(self, name)

    def statistics(self, scale: float = 1.0) -> dict[str, np.ndarray]:
        """The five statistics as NumPy arrays, multiplied by `scale` (e.g.
        `system.length_km` for km)."""
        return {k: np.asarray(getattr(self, k)) * scale for k in STATISTICS}


class FormationMetrics(FormationStatistics):
    """ρ(t) and its statistics for one or many deputies (units of the inputs).

    **Fields:** `ts` `(nt,)`; `relative` `(..., nt, 3)` r_d − r_c (synodic axes);
    `rho` `(..., nt)`; `sigma`, `sigma_req`, `max_dev`, `rho_min`, `rho_max` `(...)`
    (`FormationStatistics`).
    """

    ts: Array
    relative: Array
    rho: Array
    sigma: Array
    sigma_req: Array
    max_dev: Array
    rho_min: Array
    rho_max: Array


def _samples(chief, n_samples, n_periods=1):
    return jnp.linspace(chief.t0, chief.t0 + n_periods * chief.period, n_samples)


def _check_sampling(integrator, name="integrator"):
    """ρ(t) is sampled by an adaptive solve (diffrax's dense saves): refuse fixed steps."""
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"{name} must be a jaxff Integrator; got {type(integrator).__name__}")
    if integrator.steps is not None:
        raise JaxffInputError(
            f"{name}: ρ(t) is sampled by an adaptive solve; pass an Integrator without steps "
            f"(got steps={integrator.steps}; a chief's fixed steps go in Chief(integrator=...))"
        )
    return integrator


def _trajectory(chief, state0, ts, integrator, forward=False):
    # `forward`: diffrax's ForwardMode adjoint, so that jax.jvp/jacfwd go through the
    # sampled solve (the differentiable objective); otherwise the default adjoint. Never
    # raises: samples a failed solve did not reach are inf.
    sol = _solve(
        chief.vector_field,
        state0,
        ts[0],
        ts[-1],
        chief.args,
        ts,
        method=integrator.method,
        rtol=integrator.rtol,
        atol=integrator.atol,
        dt=None,
        max_steps=integrator.max_steps,
        dense=False,
        adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
        throw=False,
    )
    return _ys(sol)


def _stats(rho, rho_req):
    # (σ, σ_req, max_dev, min, max) of ρ(t) along the last axis, from four reductions in one
    # pass: with d = ρ − ρ_req, σ² = ⟨d²⟩ − ⟨d⟩² (shifted by ρ_req, so no cancellation for
    # ρ ≈ ρ_req), σ_req² = ⟨d²⟩, max_dev = max(max ρ − ρ_req, ρ_req − min ρ). Agrees with
    # the two-pass jnp.std to 1e-15 relative; 25 % faster on the 361 × 4 000 linear scan.
    # `rho_req` is constant along time: a scalar or shaped (..., 1).
    d = rho - rho_req
    m1, m2 = jnp.mean(d, axis=-1), jnp.mean(d * d, axis=-1)
    lo, hi = jnp.min(rho, axis=-1), jnp.max(rho, axis=-1)
    req = jnp.broadcast_to(rho_req, rho.shape)[..., 0]
    return jnp.sqrt(jnp.maximum(m2 - m1 * m1, 0.0)), jnp.sqrt(m2), jnp.maximum(hi - req, req - lo), lo, hi


@aot
@eqx.filter_jit
def _batch_relative(chief, states, ts, integrator):
    yc = _trajectory(chief, chief.state0, ts, integrator)
    yd = jax.vmap(lambda s: _trajectory(chief, s, ts, integrator))(states)
    return yd[..., :3] - yc[None, :, :3]


@aot
@eqx.filter_jit
def _batch_stats(chief, states, rho_req, ts, integrator):
    rho = jnp.linalg.norm(_batch_relative(chief, states, ts, integrator), axis=-1)
    return _stats(rho, rho_req)


def _as_chief(chief):
    return chief if isinstance(chief, Chief) else Chief.from_orbit(chief)


def formation_metrics(
    chief: Chief,
    deputy_state0: Float[Array, "... 6"],
    rho_req: ArrayLike,
    *,
    n_samples: int = N_SAMPLES,
    integrator: Integrator = Integrator(),
) -> FormationMetrics:
    """ρ(t) over one chief period for deputies `(6,)` or `(n, 6)`, and its statistics.

    **Arguments:** `chief`; `deputy_state0` (e.g. `optics(...).state0`, or
    `design_formation(...).state0`); `rho_req` the required distance, scalar or per
    deputy (same units as the offsets: nondimensional); `n_samples` per period
    (default 4 000 ≈ hourly for Sun–Earth); `integrator` of the sampled chief and
    deputy trajectories (adaptive; default Dopri8 at rtol = atol = 1e-13: at 1e-12 the
    difference of two absolute trajectories misses ρ(t) by ~1 % at 10 m for Sun–Earth). A failed
    integration gives non-finite statistics, never an exception.

    **Returns:** a `FormationMetrics`; all deputies are one `vmap` batch.
    """
    check_x64()
    chief = _as_chief(chief)
    integrator = _check_sampling(integrator)
    check_state(deputy_state0, None, "deputy_state0")
    single = jnp.ndim(deputy_state0) == 1
    states, req = jnp.asarray(deputy_state0, dtype=float), jnp.asarray(rho_req, dtype=float)
    return _metrics(chief, states, req, int(n_samples), integrator, single)


@aot
@eqx.filter_jit
def _metrics(chief, states, req, n_samples, integrator, single):
    # formation_metrics in one compiled program (its eager sampling grid, norm, statistics and
    # indexing were ~20 small programs, each traced, lowered and read from the compilation
    # cache in every fresh process).
    ts = _samples(chief, n_samples)
    rel = _batch_relative(chief, jnp.atleast_2d(states), ts, integrator)
    rho = jnp.linalg.norm(rel, axis=-1)
    out = (rel, rho) + _stats(rho, req[..., None] if req.ndim else req)
    return FormationMetrics(ts, *(tuple(o[0] for o in out) if single else out))


def pair_distances(relative: Float[Array, "n nt 3"], pairs=None) -> tuple[Array, list]:
    """Distances between deputies over time (Fig. 4-14, 4-22, 4-48, 4-52).

    **Arguments:** `relative` `(n, nt, 3)` deputy positions relative to the chief
    (`FormationMetrics.relative`); `pairs` a list of `(i, j)` (default every pair).

    **Returns:** `(distances (n_pairs, nt), pairs)`.
    """
    check_x64()
    rel = jnp.asarray(relative)
    if rel.ndim != 3 or rel.shape[-1] != 3:
        raise JaxffInputError(f"relative must be (n_deputies, nt, 3); got shape {rel.shape}")
    pairs = list(itertools.combinations(range(rel.shape[0]), 2)) if pairs is None else [tuple(p) for p in pairs]
    i, j = (jnp.array([p[k] for p in pairs], dtype=int) for k in (0, 1))
    return jnp.linalg.norm(rel[i] - rel[j], axis=-1), pairs


class FormationPlane(eqx.Module):
    """The plane of the deputies over time (Fig. 4-15, 4-24, 4-30, 4-45).

    **Fields:** `normal` `(nt, 3)` unit normal of the least-squares plane through the
    deputies (sign kept continuous in time); `inclination` `(nt,)` angle between the
    plane and the synodic x–y plane, radians; `area` `(nt,)` area of the polygon of
    the deputies taken in order (ρ² units); `rms_out_of_plane` `(nt,)` how far the
    deputies are from being coplanar (0 for three).
    """

    normal: Array
    inclination: Array
    area: Array
    rms_out_of_plane: Array


def formation_plane(relative: Float[Array, "n nt 3"]) -> FormationPlane:
    """Least-squares plane through n ≥ 3 deputies at each sample (SVD of the centred positions).

    **Arguments:** `relative` `(n, nt, 3)` positions relative to the chief, deputies in
    polygon order (e.g. the square's corners 1-2-3-4).

    **Returns:** a `FormationPlane`.
    """
    check_x64()
    rel = jnp.asarray(relative)
    if rel.ndim != 3 or rel.shape[0] < 3 or rel.shape[-1] != 3:
        raise JaxffInputError(f"relative must be (n >= 3 deputies, nt, 3); got shape {rel.shape}")
    pts = jnp.moveaxis(rel, 1, 0)  # (nt, n, 3)
    centred = pts - jnp.mean(pts, axis=1, keepdims=True)
    _, s, vt = jnp.linalg.svd(centred, full_matrices=False)
    normal = vt[:, -1, :]
    normal = normal * jnp.sign(jnp.sum(normal * normal[:1], axis=-1, keepdims=True))
    cross = jnp.sum(jnp.cross(pts, jnp.roll(pts, -1, axis=1)), axis=1)  # Σ r_i × r_{i+1}
    area = 0.5 * jnp.abs(jnp.sum(cross * normal, axis=-1))
    inclination = jnp.arccos(jnp.clip(jnp.abs(normal[:, 2]), 0.0, 1.0))
    return FormationPlane(normal, inclination, area, s[:, -1] / jnp.sqrt(pts.shape[1]))


class FormationDrift(eqx.Module):
    """A designed formation followed for several chief periods (issue: multi-period check).

    **Fields:** `ts`, `rho` `(n, nt)`; `exit_time` `(n,)` first time |ρ − ρ_req| >
    band·ρ_req (inf if never, nondimensional time since the chief's t0); `exit_period`
    the same in chief periods; `return_error` `(n, n_periods)` |ρ⃗(kT) − ρ⃗(0)|, how far
    the relative position is from repeating after k periods; `growth` `(n,)` its
    ratio between the last two periods; `lambda_max` the largest |eigenvalue| of the
    chief's monodromy matrix — the factor per period by which the unstable mode
    amplifies any error (the OPTICs tolerance, integration error); `band`.
    """

    ts: Array
    rho: Array
    exit_time: Array
    exit_period: Array
    return_error: Array
    growth: Array
    lambda_max: Array
    band: float = eqx.field(static=True)


def formation_drift(
    chief: Chief,
    deputy_state0: Float[Array, "n 6"],
    rho_req: ArrayLike,
    *,
    n_periods: int = 4,
    band: float = 0.2,
    samples_per_period: int = 1000,
    integrator: Integrator = Integrator(),
) -> FormationDrift:
    """Propagate deputies and chief for `n_periods` and report when ρ leaves ±`band`.

    OPTICs makes the relative position repeat after one period only to its tolerance
    ε (≈ 1e-13 ≈ 1.5 cm); the halo's unstable mode multiplies the error by λ_max
    (≈ 1.5e3 at L1) each period, so ε λ^k reaches the band within a few periods. The
    returned `growth` is measured; compare it with `lambda_max`.

    **Arguments:** `chief`; `deputy_state0` `(n, 6)`; `rho_req` (nondimensional);
    `n_periods` ≥ 2; `band` fraction (default 0.2 = ±20 %); `samples_per_period`;
    `integrator` of the sampled trajectories (adaptive, default rtol = atol = 1e-13).
    `lambda_max` comes from the chief's `stm` when it has one, else from its one-period
    map by the chief's integrator.

    **Returns:** a `FormationDrift`.
    """
    check_x64()
    chief = _as_chief(chief)
    integrator = _check_sampling(integrator)
    if int(n_periods) < 2:
        raise JaxffInputError(f"n_periods must be >= 2 to measure a growth; got {n_periods!r}")
    if not 0 < float(band) < 1:
        raise JaxffInputError(f"band must be a fraction in (0, 1); got {band!r}")
    states = jnp.atleast_2d(jnp.asarray(deputy_state0, dtype=float))
    n_periods = int(n_periods)
    ts = _samples(chief, n_periods * int(samples_per_period) + 1, n_periods)
    rel = np.asarray(_batch_relative(chief, states, ts, integrator))
    rho = np.linalg.norm(rel, axis=-1)
    req = float(np.asarray(rho_req))
    out = np.abs(rho - req) > band * req
    t = np.asarray(ts) - float(chief.t0)
    exit_time = np.where(out.any(axis=1), t[np.argmax(out, axis=1)], np.inf)
    idx = [k * int(samples_per_period) for k in range(1, n_periods + 1)]
    err = np.linalg.norm(rel[:, idx, :] - rel[:, :1, :], axis=-1)
    stm = chief.stm if chief.stm is not None else _monodromy(chief)
    lam = float(np.max(np.abs(np.linalg.eigvals(np.asarray(stm)))))
    return FormationDrift(
        ts=ts,
        rho=jnp.asarray(rho),
        exit_time=jnp.asarray(exit_time),
        exit_period=jnp.asarray(exit_time / float(chief.period)),
        return_error=jnp.asarray(err),
        growth=jnp.asarray(err[:, -1] / err[:, -2]),
        lambda_max=jnp.asarray(lam),
        band=float(band),
    )
