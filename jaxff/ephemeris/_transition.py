"""CR3BP → ephemeris transition: `to_ephemeris` stacks revolutions of a CR3BP periodic
orbit, maps the patch points into the DE421 model at an epoch and converges them by
multiple shooting into a quasi-periodic orbit of the real solar system.

The standard procedure (Howell & Pernicka 1988; Pavlak 2013, §4; Zimovan-Spreen et al.
2020 for NRHOs):

1. sample `n_revs` revolutions of the CR3BP orbit at `patches_per_rev` equal time steps;
2. map each patch from the CR3BP's synodic frame to the central body's ICRF frame by the
   instantaneous rotating–pulsating frame of the primaries at its date (τ in the
   system's time unit after `epoch`: jd = epoch + τ·time_s/86400);
3. converge the patches in the DE421 point-mass model (`ephemeris_rhs`, in the system's
   units, so the Newton problem is well scaled) by `multiple_shooting` with free arc
   durations, the first epoch fixed: minimum-norm Newton steps;
4. where one jump does not converge: converge with the Sun, Earth and Moon first, then
   with the planets, then with SRP switched on in steps of its area (continuation).

The defects of the answer are the position and velocity mismatches at the patches,
reported in km and km/s; `converged` holds only when all of them meet the tolerance.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._aot import aot
from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError, check_x64, is_concrete
from .._io import register_result
from .._propagate import Integrator, propagate
from .._shooting import multiple_shooting
from .._solution import SolverResult
from .._status import Status, combine_status, raise_if_failed
from .._systems import CR3BP
from ..perturbations._srp import SRP
from ._model import (
    SECONDS_PER_DAY,
    EphemerisModel,
    _check_epoch,
    _series,
    _state_to_icrf,
    _state_to_synodic,
    ephemeris_rhs,
    frame_primaries,
    shared_de421,
)

__all__ = ["EphemerisOrbit", "to_ephemeris", "DEFAULT_TOL_KM", "DEFAULT_TOL_KMS", "EARTH_RADIUS_KM", "MOON_RADIUS_KM"]

#: The default `Integrator` of `EphemerisOrbit.chief` (see there).
CHIEF_INTEGRATOR = Integrator(steps=300)

#: Body radii for the collision check: the Earth's equatorial radius (IERS 2010 conventions,
#: 6 378.1366 km) and the Moon's mean radius (IAU WGCCRE 2015, 1 737.4 km).
EARTH_RADIUS_KM = 6378.1366
MOON_RADIUS_KM = 1737.4

#: Default defect tolerances of `to_ephemeris`: 1 cm and 1 µm/s (the issue's acceptance is
#: 1 m and 1 mm/s; the integration error of an arc at rtol = 1e-13 is ~0.1 mm).
DEFAULT_TOL_KM = 1e-5
DEFAULT_TOL_KMS = 1e-9


class EphemerisOrbit(SolverResult):
    """A multi-revolution orbit converged in the DE421 model (`to_ephemeris`).

    **Fields:**

    - `epochs` `(N,)`: TDB Julian dates of the patch points.
    - `states` `(N, 6)`: Earth-centred ICRF states at `epochs`, km and km/s.
    - `defects` `(N − 1, 2)`: per patch after the solve, |Δr| (km) and |Δv| (km/s) between
      the arc arriving there and the patch state.
    - `converged`, `iterations`, `residual` (the shooting merit in the model's scaled
      units), `status`, `condition`: as every `SolverResult`.
    - `times_s` `(N,)`: patch times in seconds after `epoch0` (the integration's own clock).
    - `epoch0`: TDB Julian date of the first patch (the `epoch` argument).
    - `center`: the body the model was integrated about ("earth" or "moon").
    - `bodies`: the model's point masses; `srp`: its `SRP` or None.
    - `mu`, `length_km`, `time_s`, `system_name`: the CR3BP system whose units and frame
      were used (rebuilt by `system()`).
    - `patches_per_rev`, `n_revs`: the patch layout.
    - `solves`: one line per multiple-shooting solve run (the direct one, then the
      continuation stages), with the model and the outcome.
    - `perigee_km`, `perilune_km`: the closest approaches to the Earth's and the Moon's
      centres over dense samples of the answer (20 per arc). Below `EARTH_RADIUS_KM` or
      `MOON_RADIUS_KM` the orbit is not flyable: `status` COLLISION, not converged.
    """

    epochs: Float[Array, " N"]
    states: Float[Array, "N 6"]
    defects: Float[Array, "M 2"]
    converged: Array
    iterations: Array
    residual: Array
    status: Array
    condition: Array
    times_s: Float[Array, " N"]
    epoch0: Array
    srp: SRP | None
    mu: Array
    perigee_km: Array
    perilune_km: Array
    center: str = eqx.field(static=True)
    bodies: tuple = eqx.field(static=True, converter=tuple)
    length_km: float = eqx.field(static=True)
    time_s: float = eqx.field(static=True)
    system_name: str = eqx.field(static=True)
    patches_per_rev: int = eqx.field(static=True)
    n_revs: int = eqx.field(static=True)
    solves: tuple = eqx.field(static=True, default=(), converter=tuple)

    def system(self) -> CR3BP:
        """The CR3BP system whose units and rotating frame the transition used."""
        return CR3BP(mu=float(self.mu), length_km=self.length_km, time_s=self.time_s, name=self.system_name)

    def model(self) -> EphemerisModel:
        """The `EphemerisModel` the orbit was converged in (the system's units, t = 0 at
        `epoch0`)."""
        return EphemerisModel(
            float(self.epoch0),
            center=self.center,
            bodies=self.bodies,
            srp=self.srp,
            length_km=self.length_km,
            time_s=self.time_s,
        )

    @property
    def max_defect(self) -> tuple[float, float]:
        """(largest |Δr| in km, largest |Δv| in km/s) over the patches."""
        d = np.asarray(self.defects)
        return float(d[:, 0].max()), float(d[:, 1].max())

    def sample(self, per_arc: int = 20, integrator: Integrator = Integrator()) -> tuple[Array, Array]:
        """Dense samples between the patches: `per_arc` equal steps on each arc, each
        integrated from its patch in the model. **Returns** `(epochs (M,), states (M, 6))`,
        TDB JD and Earth-centred ICRF km, km/s, M = (N − 1)·per_arc + 1."""
        check_x64()
        if isinstance(per_arc, bool) or int(per_arc) != per_arc or per_arc < 1:
            raise JaxffInputError(f"per_arc must be an integer >= 1; got {per_arc!r}")
        return _sample(self, int(per_arc), integrator)

    def earth_distance(self, per_arc: int = 20) -> tuple[float, float]:
        """(min, max) distance from the Earth's centre over the dense samples, km."""
        _, s = self.sample(per_arc)
        r = np.linalg.norm(np.asarray(s)[:, :3], axis=1)
        return float(r.min()), float(r.max())

    def chief(self, rev: int = 0, *, frame: str = "thesis", integrator: Integrator = CHIEF_INTEGRATOR):
        """A formation `Chief` flying revolution `rev` of this orbit in the real model.

        Its dynamics are the DE421 model seen in the system's rotating frame
        (`ephemeris_synodic_rhs`; `frame="thesis"`: fixed length unit, so an OPTICs offset
        of ρ/length_km is ρ km at every instant; `"pulsating"`: lengths in the primaries'
        instantaneous distance). `state0` is patch `rev·patches_per_rev` in that frame, `t0`
        its time since `epoch0` and `period` the time to the patch one revolution later
        (system time units); the chief is `relative`, so `optics(chief, offset)` returns the
        deputies' positions relative to the chief after one revolution of the quasi-halo."""
        from ..formation._optics import Chief
        from ._model import SynodicEphemerisModel, ephemeris_synodic_rhs

        check_x64()
        if isinstance(rev, bool) or int(rev) != rev or not 0 <= rev < self.n_revs:
            raise JaxffInputError(f"rev must be an integer in [0, {self.n_revs}); got {rev!r}")
        k0, k1 = int(rev) * self.patches_per_rev, (int(rev) + 1) * self.patches_per_rev
        syn = self.to_synodic(frame)
        t = np.asarray(self.times_s) / self.time_s
        args = SynodicEphemerisModel(self.model(), self.system(), frame=frame)
        return Chief(
            syn[k0],
            t[k1] - t[k0],
            t0=t[k0],
            args=args,
            vector_field=ephemeris_synodic_rhs,
            integrator=integrator,
            relative=True,
        )

    def to_synodic(self, frame: str = "pulsating", states=None, epochs=None) -> Array:
        """The patch states (or given Earth-centred `states` at `epochs`, TDB JD) in the
        system's rotating frame: `"pulsating"` (lengths in the instantaneous distance of the
        primaries) or `"thesis"` (in `length_km`), barycentric, nondimensional (ρ, dρ/dτ)."""
        check_x64()
        if frame not in ("pulsating", "thesis"):
            raise JaxffInputError(f"frame must be 'pulsating' or 'thesis'; got {frame!r}")
        if states is None:
            states, dt_s = self.states, self.times_s
        else:
            if epochs is None:
                raise JaxffInputError("pass epochs (TDB JD) with states")
            dt_s = (jnp.asarray(epochs, dtype=float) - self.epoch0) * SECONDS_PER_DAY
        prim = frame_primaries(self.system())
        return _to_frame(self, jnp.asarray(states, dtype=float), jnp.asarray(dt_s, dtype=float), frame, prim)


# Savable with jaxff.save / jaxff.load (an orbit with SRP stores its SRP as a nested result).
register_result(EphemerisOrbit)
register_result(SRP)


def _center_state(eph, e0, dt_s, center):
    """The center's state relative to the Earth [km, km/s] (zero for the Earth)."""
    if center == "earth":
        return jnp.zeros(6)
    r, v = jax.jvp(lambda s: _series(eph, "moon", e0, s / SECONDS_PER_DAY), (dt_s,), (jnp.ones_like(dt_s),))
    return jnp.concatenate([r, v])


@aot
@eqx.filter_jit
def _to_frame(orbit, states, dt_s, frame, prim):
    eph = shared_de421()
    e0 = jnp.asarray(orbit.epoch0, dtype=float) - eph.jalpha

    def one(y, s):
        yc = y - _center_state(eph, e0, s, orbit.center)
        return _state_to_synodic(eph, e0, s, yc, prim, orbit.center, frame, orbit.length_km, orbit.time_s)

    return jax.vmap(one)(states, dt_s)


@aot
@eqx.filter_jit
def _sample_jit(model, states_c, times, per_arc, integrator):
    frac = jnp.arange(per_arc) / per_arc

    def arc(x, ta, tb):
        ts = ta + frac * (tb - ta)
        return jax.vmap(lambda t: integrator.flow(ephemeris_rhs, x, ta, t, model))(ts), ts

    ys, ts = jax.vmap(arc)(states_c[:-1], times[:-1], times[1:])
    ys = jnp.concatenate([ys.reshape(-1, 6), states_c[-1:]])
    ts = jnp.concatenate([ts.reshape(-1), times[-1:]])
    return ys, ts


def _sample(orbit: EphemerisOrbit, per_arc, integrator):
    dt_s, ys = _sample_offsets(orbit, per_arc, integrator)
    return orbit.epoch0 + dt_s / SECONDS_PER_DAY, ys


def _sample_offsets(orbit: EphemerisOrbit, per_arc, integrator):
    """`_sample` with the dates as seconds after `epoch0` (exact to the integration's own
    clock, unlike a float64 Julian date; `jaxff.export_oem` prints them)."""
    model = orbit.model()
    eph = model.ephemeris
    e0 = jnp.asarray(orbit.epoch0, dtype=float) - eph.jalpha
    L, T = orbit.length_km, orbit.time_s
    scale = jnp.concatenate([jnp.full(3, L), jnp.full(3, L / T)])
    cs = jax.vmap(lambda s: _center_state(eph, e0, s, orbit.center))(orbit.times_s)
    states_c = (orbit.states - cs) / scale
    ys, ts = _sample_jit(model, states_c, orbit.times_s / T, per_arc, integrator)
    dt_s = ts * T
    ys = ys * scale + jax.vmap(lambda s: _center_state(eph, e0, s, orbit.center))(dt_s)
    return dt_s, ys


#: Patches are shifted off a close approach when the orbit's nearest distance to the
#: secondary is below this fraction of its farthest (an NRHO: 0.04; a Sun–Earth halo: 0.7).
CLOSE_APPROACH_RATIO = 0.25


def _patches(orbit, n_revs, per_rev, mu):
    """CR3BP patch states and nondimensional times over n_revs revolutions.

    The patches are spaced T/per_rev apart from the orbit's `state0` (for a halo its x–z
    plane crossing, where a formation's chief starts). For an orbit with a close approach to
    the secondary (nearest < `CLOSE_APPROACH_RATIO` × farthest distance: an NRHO's perilune)
    they are shifted along the orbit so that the closest approach falls mid-arc: a patch at
    perilune sits where the flow is fastest and most sensitive, and there the shooter can
    converge to a different trajectory (one passing under the Moon's surface, measured with
    the scipy reference in benchmarks/scipy_ephemeris.py). Returns (states, times, start):
    times counted from the first patch, `start` its time on the CR3BP orbit."""
    T = float(orbit.period)
    f, x0 = cr3bp_rhs, jnp.asarray(orbit.state0)
    fine = np.linspace(0.0, T, 2001)
    ys = np.asarray(propagate(f, x0, 0.0, T, mu, ts=fine, rtol=1e-12, atol=1e-12).ys)
    dist = np.linalg.norm(ys[:, :3] - np.array([1.0 - mu, 0.0, 0.0]), axis=1)
    spacing = T / per_rev
    start = 0.0
    if dist.min() < CLOSE_APPROACH_RATIO * dist.max():
        start = float(np.mod(fine[int(np.argmin(dist))] + 0.5 * spacing, spacing))
    ts = start + np.arange(per_rev + 1) * spacing
    one = np.array(propagate(f, x0, 0.0, ts[-1], mu, ts=ts, rtol=1e-13, atol=1e-13).ys)
    if start == 0.0:
        one[0] = np.asarray(orbit.state0)
    states = np.concatenate([one[:-1]] * n_revs + [one[:1]])
    return states, np.arange(n_revs * per_rev + 1) * spacing, start


@eqx.filter_jit
def _patches_to_icrf(eph, x_syn, dt_s, e0, prim, center, L, T):
    """The CR3BP patches (pulsating frame) → the center's ICRF frame, jitted once per layout
    (a `jax.jit` of a fresh lambda recompiled on every `to_ephemeris` call: ~0.4–1 s)."""
    return jax.vmap(lambda y, s: _state_to_icrf(eph, e0, s, y, prim, center, "pulsating", L, T))(x_syn, dt_s)


def _check(orbit, epoch, n_revs, system, patches_per_rev, tol):
    check_x64()
    if not isinstance(system, CR3BP):
        raise JaxffInputError(f"system must be a CR3BP preset (e.g. SUN_EARTH_THESIS, EARTH_MOON); got {system!r}")
    for name in ("state0", "period"):
        if not hasattr(orbit, name):
            raise JaxffInputError(f"orbit must be a PeriodicOrbit (state0, period); it has no {name!r}")
    if is_concrete(orbit.period) and not (np.isfinite(float(orbit.period)) and float(orbit.period) > 0):
        raise JaxffInputError(f"orbit.period must be finite and > 0; got {float(orbit.period)!r}")
    if is_concrete(orbit.state0) and not np.all(np.isfinite(np.asarray(orbit.state0))):
        raise JaxffInputError("orbit.state0 must be finite")
    if hasattr(orbit, "converged") and is_concrete(orbit.converged) and not bool(np.all(orbit.converged)):
        raise JaxffInputError("orbit is not converged in the CR3BP; correct it first (status as data: throw=False)")
    if hasattr(orbit, "mu") and is_concrete(orbit.mu) and abs(float(orbit.mu) - float(system.mu)) > 1e-9:
        raise JaxffInputError(
            f"orbit.mu = {float(orbit.mu)!r} is not the system's μ = {float(system.mu)!r}: pass the system it was corrected in"
        )
    _check_epoch(epoch)
    for name, v, lo in (("n_revs", n_revs, 1), ("patches_per_rev", patches_per_rev, 3)):
        if isinstance(v, bool) or int(v) != v or v < lo:
            raise JaxffInputError(f"{name} must be an integer >= {lo}; got {v!r}")
    tols = np.atleast_1d(np.asarray(tol, dtype=float))
    if tols.size != 2 or not np.all(np.isfinite(tols)) or not np.all(tols > 0):
        raise JaxffInputError(f"tol must be a (km, km/s) pair of floats > 0; got {tol!r}")
    days = float(orbit.period) * n_revs * system.time_s / SECONDS_PER_DAY
    end = float(epoch) + days
    from ._de421 import JD_MAX

    if end > JD_MAX:
        raise JaxffInputError(
            f"{n_revs} revolutions from JD {float(epoch)} end at JD {end:.1f}, after DE421's range in jaxff (JD {JD_MAX})"
        )
    return float(tols[0]), float(tols[1])


def to_ephemeris(
    orbit: Any,
    epoch: ArrayLike,
    n_revs: int,
    *,
    system: CR3BP,
    patches_per_rev: int = 8,
    bodies: tuple = ("sun", "earth", "moon"),
    srp: SRP | None = None,
    center: str | None = None,
    tol: tuple[float, float] = (DEFAULT_TOL_KM, DEFAULT_TOL_KMS),
    max_iter: int = 30,
    integrator: Integrator = Integrator(),
    continuation: bool | str = True,
    srp_steps: int = 4,
    throw: bool = True,
) -> EphemerisOrbit:
    """Converge `n_revs` revolutions of a CR3BP periodic orbit in the DE421 model.

    **Arguments:**

    - `orbit`: a converged `PeriodicOrbit` of `system` (nondimensional `state0`, `period`).
    - `epoch`: TDB Julian date of the first patch (e.g. `julian_date(2027, 1, 1)`; UTC + 69.184 s
      is TDB to within 2 ms in this century).
    - `n_revs`: revolutions to stack (≥ 1).
    - `system`: the `CR3BP` preset the orbit belongs to (`SUN_EARTH_THESIS`: Sun–EMB frame;
      `EARTH_MOON`: Earth–Moon frame); its units scale the problem.
    - `patches_per_rev`: patch points per revolution (≥ 3; default 8, one every ~22 d for a
      Sun–Earth halo; use ≥ 10 for an NRHO so no arc spans a perilune and most of the orbit).
    - `bodies`: point masses (default Sun, Earth, Moon; planets by DE421 names).
    - `srp`: an `SRP` (cannonball) or None.
    - `center`: the integration's central body: default "earth" for Sun–Earth systems and
      "moon" for Earth–Moon (an NRHO's perilune is 3 000 km above the Moon). The result's
      `states` are Earth-centred either way.
    - `tol`: `(km, km/s)` defect tolerances (default 1 cm, 1 µm/s), met by every component of
      every defect (so the 2-norms in `defects` are at most √3 times them).
    - `max_iter`, `integrator`: the multiple shooter's Newton limit and arc integrator.
    - `continuation`: when the direct solve fails, converge with Sun, Earth, Moon first,
      then add the planets, then SRP in `srp_steps` equal steps of its area, each stage
      starting from the last one's answer; `"always"` runs the stages without trying the
      direct solve; False only the direct one. `EphemerisOrbit.solves` lists what ran.
    - `throw`: raise `ConvergenceError` (with the largest defect and its patch) when not
      converged; `throw=False` returns it as data.

    **Returns:** an `EphemerisOrbit`.
    """
    if center is None:
        center = "moon" if frame_primaries(system) == ("earth", "moon") else "earth"
    bodies = tuple(bodies)
    tol_km, tol_kms = _check(orbit, epoch, n_revs, system, patches_per_rev, tol)
    if continuation not in (True, False, "always"):
        raise JaxffInputError(f"continuation must be True, False or 'always'; got {continuation!r}")
    if isinstance(srp_steps, bool) or int(srp_steps) != srp_steps or srp_steps < 1:
        raise JaxffInputError(f"srp_steps must be an integer >= 1; got {srp_steps!r}")
    n_revs, ppr = int(n_revs), int(patches_per_rev)
    epoch_f = float(np.asarray(epoch))
    L, T = float(system.length_km), float(system.time_s)

    def model_with(bodies_k, srp_k):  # the model's constructor checks the bodies, the center and the SRP
        return EphemerisModel(epoch_f, center=center, bodies=bodies_k, srp=srp_k, length_km=L, time_s=T)

    full = model_with(bodies, srp)  # before any integration: bad bodies are refused up front
    x_syn, tau, _ = _patches(orbit, n_revs, ppr, float(system.mu))
    eph = shared_de421()
    e0 = jnp.asarray(epoch_f) - eph.jalpha
    prim = frame_primaries(system)
    x_icrf = _patches_to_icrf(eph, jnp.asarray(x_syn), jnp.asarray(tau) * T, e0, prim, center, L, T)
    scale = np.concatenate([np.full(3, L), np.full(3, L / T)])
    guess = np.asarray(x_icrf) / scale
    stol = (tol_km / L, tol_kms / (L / T))

    def solve(model, states, times):
        return multiple_shooting(
            ephemeris_rhs, states, times, model, tol=stol, max_iter=max_iter, integrator=integrator, throw=False
        )

    sol = None if continuation == "always" else solve(full, guess, tau)
    log = [] if sol is None else [f"direct: {_stage_name(bodies, srp, 1.0)}: {_outcome(sol)}"]
    if continuation and (sol is None or not bool(sol.converged)):
        base = tuple(b for b in ("sun", "earth", "moon") if b in bodies or b == center)
        stages = [(base, None)]
        if set(bodies) != set(base):
            stages.append((bodies, None))
        if srp is not None:
            for k in range(1, srp_steps + 1):
                stages.append((bodies, eqx.tree_at(lambda s: s.area_m2, srp, np.asarray(srp.area_m2) * k / srp_steps)))
        states, times = guess, tau
        for bodies_k, srp_k in stages:
            sol = solve(model_with(bodies_k, srp_k), states, times)
            frac = 0.0 if srp_k is None else float(np.asarray(srp_k.area_m2) / np.asarray(srp.area_m2))  # pyright: ignore
            log.append(f"stage: {_stage_name(bodies_k, srp_k, frac)}: {_outcome(sol)}")
            if not bool(sol.converged):
                break
            states, times = np.asarray(sol.states), np.asarray(sol.times)
    assert sol is not None
    result = _result(sol, epoch_f, center, bodies, srp, system, ppr, n_revs, scale, tuple(log))
    result = _with_closest_approach(result)
    return raise_if_failed(result, throw, "to_ephemeris", lambda: _detail(result, tol_km, tol_kms), max_iter)


def _stage_name(bodies, srp, fraction):
    return "+".join(bodies) + ("" if srp is None else f" + SRP×{fraction:.2f}")


def _outcome(sol) -> str:
    return f"{Status(int(sol.status)).name} after {int(sol.iterations)} iterations"


def _result(sol, epoch, center, bodies, srp, system, ppr, n_revs, scale, log=()):
    eph = shared_de421()
    e0 = jnp.asarray(epoch) - eph.jalpha
    T = float(system.time_s)
    times_s = sol.times * T
    cs = jax.vmap(lambda s: _center_state(eph, e0, s, center))(times_s)
    states = sol.states * jnp.asarray(scale) + cs
    defects = sol.defects * jnp.asarray([scale[0], scale[3]])
    return EphemerisOrbit(
        epochs=epoch + times_s / SECONDS_PER_DAY,
        states=states,
        defects=defects,
        converged=sol.converged,
        iterations=sol.iterations,
        residual=sol.residual,
        status=sol.status,
        condition=sol.condition,
        times_s=times_s,
        epoch0=jnp.asarray(epoch),
        srp=srp,
        mu=jnp.asarray(float(system.mu)),
        perigee_km=jnp.asarray(jnp.nan),
        perilune_km=jnp.asarray(jnp.nan),
        center=center,
        bodies=tuple(bodies),
        length_km=float(system.length_km),
        time_s=T,
        system_name=str(system.name),
        patches_per_rev=ppr,
        n_revs=n_revs,
        solves=log,
    )


def _with_closest_approach(result: EphemerisOrbit) -> EphemerisOrbit:
    """Closest approaches to the Earth and the Moon over 20 samples per arc; COLLISION
    below a radius (the equations have roots under the surface: see `_patches`)."""
    epochs, states = result.sample(per_arc=20)
    eph = shared_de421()
    e0 = jnp.asarray(result.epoch0) - eph.jalpha
    moon = jax.vmap(lambda s: _series(eph, "moon", e0, s / SECONDS_PER_DAY))((epochs - result.epoch0) * SECONDS_PER_DAY)
    perigee = jnp.min(jnp.linalg.norm(states[:, :3], axis=1))
    perilune = jnp.min(jnp.linalg.norm(states[:, :3] - moon, axis=1))
    hit = (perigee < EARTH_RADIUS_KM) | (perilune < MOON_RADIUS_KM)
    status = combine_status(result.status, hit, Status.COLLISION)
    return eqx.tree_at(
        lambda r: (r.perigee_km, r.perilune_km, r.status, r.converged),
        result,
        (perigee, perilune, status, status == int(Status.CONVERGED)),
    )


def _detail(result: EphemerisOrbit, tol_km, tol_kms) -> str:
    d = np.asarray(result.defects)
    k = int(np.argmax(np.maximum(d[:, 0] / tol_km, d[:, 1] / tol_kms)))
    return (
        f"largest defect at patch {k + 1} (JD {float(result.epochs[k + 1]):.4f}): |Δr| = {d[k, 0]:.3e} km, "
        f"|Δv| = {d[k, 1]:.3e} km/s (tol {tol_km:.1e} km, {tol_kms:.1e} km/s); closest approach to the Earth "
        f"{float(result.perigee_km):.1f} km, to the Moon {float(result.perilune_km):.1f} km"
    )
