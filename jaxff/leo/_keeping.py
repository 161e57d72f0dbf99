"""Formation keeping by energy matching (thesis 8.6, App F).

Once per chief orbit the deputy's inertial velocity is rescaled along itself so that
its Keplerian energy equals the chief's (App F): with v the deputy's inertial velocity,

    Δv = Γ v,   Γ = −1 ± √(μ(2a_c − r_d)/(a_c r_d)) / |v|      (eq. A-71)

(vis-viva for a_d = a_c). The + root keeps the direction of motion (|Δv| ≪ |v|); the −
root reverses it (|Δv| ≈ 2|v|) and is never physical. a_c is the chief's osculating
semi-major axis at the firing time. Units: km, km/s, s.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._errors import JaxffInputError, check_state, check_x64, is_concrete
from .._propagate import Integrator, propagate
from ._dynamics import LEO_INTEGRATOR, _adaptive_only, _to_lvlh_many, initial_joint_state, relative_eci_rhs
from ._elements import ChiefOrbit, lvlh_frame

__all__ = ["energy_matching_dv", "LEOKeepingResult", "formation_keeping"]


def energy_matching_dv(
    r_deputy: Float[Array, "3"], v_deputy: Float[Array, "3"], a_chief, mu, *, root: int = 1
) -> Float[Array, "3"]:
    """App F's impulse Δv = Γ v (eq. A-69 to A-71) that gives the deputy at r with
    inertial velocity v (ECI, km, km/s) the Keplerian energy of semi-major axis `a_chief`.
    `root=+1` (default, physical) or −1 (the reversing root)."""
    rn = jnp.linalg.norm(r_deputy)
    vn = jnp.linalg.norm(v_deputy)
    target = jnp.sqrt(mu * (2 * a_chief - rn) / (a_chief * rn))
    return (-1.0 + root * target / vn) * v_deputy


class LEOKeepingResult(eqx.Module):
    """Relative motion of a LEO deputy with (or without) App F's energy-matching impulse
    at the end of every chief orbit (`formation_keeping`). The impulses are closed-form
    (eq. A-71), not a solve, so this is not a `SolverResult`.

    **Fields:** `ts` `(m,)` s; `states` `(m, 6)` LVLH (km, km/s), sampled before each
    firing; `dv` `(n_orbits, 3)` impulses in LVLH axes (km/s), at t = T, 2T, …;
    `dv_norm` `(n_orbits,)`; `total_dv` Σ|Δv| (km/s).
    """

    ts: Array
    states: Array
    dv: Array
    dv_norm: Array
    total_dv: Array

    @property
    def rho(self) -> Array:
        return jnp.linalg.norm(self.states[:, :3], axis=-1)


@eqx.filter_jit
def _keep(y0, args, period, n_orbits, per_orbit, correct, integrator):
    mu = args[0]
    ts_orbit = jnp.linspace(0.0, period, per_orbit + 1)

    def one(y, k):
        t0 = k * period
        traj = propagate(
            relative_eci_rhs,
            y,
            t0,
            t0 + period,
            args,
            ts=t0 + ts_orbit,
            method=integrator.method,
            rtol=integrator.rtol,
            atol=integrator.atol,
            max_steps=integrator.max_steps,
        )
        ys = traj.ys
        yf = ys[-1]
        rc, vc = yf[:3], yf[3:6]
        a_c = 1.0 / (2.0 / jnp.linalg.norm(rc) - jnp.dot(vc, vc) / mu)
        rd, vd = rc + yf[6:9], vc + yf[9:12]
        dv = jnp.where(correct, energy_matching_dv(rd, vd, a_c, mu), jnp.zeros(3))
        return yf.at[9:12].add(dv), (ys[:-1], lvlh_frame(rc, vc).T @ dv)

    _, (ys, dvs) = jax.lax.scan(one, y0, jnp.arange(n_orbits, dtype=float))
    return ys.reshape(-1, 12), dvs


def formation_keeping(
    chief: ChiefOrbit,
    rel_state0: Float[Array, "6"],
    n_orbits: int,
    *,
    j2: bool = True,
    correct: bool = True,
    samples_per_orbit: int = 100,
    integrator: Integrator = LEO_INTEGRATOR,
) -> LEOKeepingResult:
    """Fly a deputy for `n_orbits` chief periods, firing App F's energy-matching impulse
    at the end of every orbit (thesis 8.6; `correct=False` flies it uncorrected).

    Dynamics: the reference model (two-body + J2 in ECI, `propagate_relative`'s
    "nonlinear"), integrated orbit by orbit with the adaptive `integrator` (default
    `LEO_INTEGRATOR`, rtol 1e-12, atol 1e-13) and sampled `samples_per_orbit` times per
    orbit. Thesis values at 30° phase over 30 orbits: total 0.0402 m/s (PCO),
    0.02465 m/s (OPTICs XZ).

    **Returns:** a `LEOKeepingResult`.
    """
    check_x64()
    _adaptive_only(integrator, "formation_keeping")
    check_state(rel_state0, 6, "rel_state0")
    if is_concrete(n_orbits) and (int(n_orbits) != n_orbits or int(n_orbits) < 1):
        raise JaxffInputError(f"n_orbits must be a positive integer; got {n_orbits!r}")
    y0, args = initial_joint_state(chief, jnp.asarray(rel_state0, dtype=float), j2)
    ys, dvs = _keep(y0, args, chief.period, int(n_orbits), int(samples_per_orbit), bool(correct), integrator)
    m = ys.shape[0]
    ts = jnp.arange(m) * (chief.period / samples_per_orbit)
    states = _to_lvlh_many(ys[:, :6], ys[:, 6:], args)
    norms = jnp.linalg.norm(dvs, axis=-1)
    return LEOKeepingResult(ts=ts, states=states, dv=dvs, dv_norm=norms, total_dv=jnp.sum(norms))
