"""Chief and relative dynamics around the Earth (thesis ch 6, App D, E).

Three models of the deputy's motion relative to the chief, from most to least exact:

- `"nonlinear"` (the reference): chief and deputy both integrated in ECI with two-body
  + full J2 gravity (`eci_rhs`); the deputy is carried as its ECI offset from the chief
  (12 states, no cancellation of 7000-km positions) and rotated into the chief's LVLH
  frame afterwards (`eci_to_lvlh`, with the frame rate from the chief's true
  acceleration).
- `"thesis"`: the thesis's relative EOM, eq. 6-9 with the frame terms of eq. A-62 to
  A-65 and the linearised differential J2 acceleration of eq. A-66 (App E), driven by
  the chief's mean-element (Keplerian + J2 secular rates) motion.
- the Clohessy–Wiltshire closed form (`jaxff.leo.cw_propagate`).

The chief's analytic propagator (App D) advances mean elements at the J2 secular rates
(eq. A-55 to A-57, optionally Sun/Moon eq. A-58 to A-61) and solves Kepler's equation.
Units: km, km/s, s, radians.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._aot import aot
from .._errors import JaxffInputError, check_state, check_x64, is_concrete
from .._propagate import Integrator, _check_ts, _dopri8_uniform_sampled, _rk8_fixed, _solve, _ys, propagate
from .._typing import RealScalarLike
from ._elements import ChiefOrbit, eci_to_lvlh, elements_to_state, kepler_eccentric_anomaly, lvlh_to_eci

__all__ = [
    "LEO_INTEGRATOR",
    "j2_acceleration",
    "eci_rhs",
    "relative_eci_rhs",
    "mean_element_rates",
    "mean_elements",
    "mean_state",
    "j2_gradient_lvlh",
    "thesis_relative_rhs",
    "RelativeTrajectory",
    "propagate_chief",
    "propagate_relative",
]


#: The default `Integrator` of `jaxff.leo` (`optics`, `propagate_relative`,
#: `formation_keeping`): Dopri8 at rtol 1e-12, atol 1e-13 (km and km/s on the deputy's ECI
#: offset from the chief and the chief's state, or on the LVLH state of the thesis's EOM);
#: adaptive, except `propagate_relative`'s default `stepping="uniform"` (equal steps, each
#: passing the adaptive controller's error test at these tolerances, else adaptive).
LEO_INTEGRATOR = Integrator(rtol=1e-12, atol=1e-13)


def _adaptive_only(integrator, name):
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"{name}: integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    if integrator.steps is not None:
        raise JaxffInputError(
            f"{name} samples its trajectory with the adaptive solver's dense output; "
            f"use an adaptive Integrator (steps=None), got steps={integrator.steps}"
        )


def j2_acceleration(r: Float[Array, "3"], mu, r_earth, j2) -> Float[Array, "3"]:
    """J2 part of the Earth's gravity in ECI (km/s²), thesis eq. A-68 (Vallado eq. 8-30):

    a = −(3/2) J2 μ R²/r⁵ · (x(1 − 5z²/r²), y(1 − 5z²/r²), z(3 − 5z²/r²)).
    """
    r2 = jnp.dot(r, r)
    k = -1.5 * j2 * mu * r_earth**2 / r2**2.5
    s = 5.0 * r[2] ** 2 / r2
    return k * r * jnp.stack([1.0 - s, 1.0 - s, 3.0 - s])


def _gravity(r, mu, r_earth, j2):
    # Two-body + J2 (eq. 6-3 + A-68) for r of shape (..., 3), factored to one division and
    # one square root: −μ r/r³ · (1 + (3/2) J2 (R/r)² (1 − s, 1 − s, 3 − s)), s = 5 z²/r²
    # (`j2_acceleration`'s r2**2.5 is a power, exp and log on CPU: the field cost 25 % more).
    r2 = jnp.sum(r * r, axis=-1, keepdims=True)
    inv_r2 = 1.0 / r2
    s = 5.0 * r[..., 2:3] ** 2 * inv_r2
    q = 1.5 * j2 * r_earth**2 * inv_r2
    return (-mu * jnp.sqrt(inv_r2) * inv_r2) * r * (1.0 + q * jnp.concatenate([1.0 - s, 1.0 - s, 3.0 - s], axis=-1))


def eci_rhs(t, y: Float[Array, "6"], args) -> Float[Array, "6"]:
    """Two-body + J2 vector field in ECI, f(t, y, args) with args = (μ, R, J2) (km, s).
    J2 = 0 gives Kepler's problem (eq. 6-3)."""
    del t
    mu, r_earth, j2 = args
    return jnp.concatenate([y[3:], _gravity(y[:3], mu, r_earth, j2)])


def relative_eci_rhs(t, y: Float[Array, "12"], args) -> Float[Array, "12"]:
    """Chief (6) and deputy-minus-chief offset (6) in ECI, args = (μ, R, J2): eq. 6-6,
    δr̈ = g(r_c + δr) − g(r_c), with g the two-body + J2 gravity."""
    del t
    mu, r_earth, j2 = args
    rc = y[:3]
    g = _gravity(jnp.stack([rc, rc + y[6:9]]), mu, r_earth, j2)  # chief and deputy as one (2, 3) batch
    return jnp.concatenate([y[3:6], g[0], y[9:12], g[1] - g[0]])


# ---------------------------------------------------------------------------------------
# Mean elements (App D)


def mean_element_rates(chief: ChiefOrbit, *, j2: bool = True, third_body: bool = False) -> Float[Array, "3"]:
    """Secular rates (Ω̇, ω̇, Ṁ) in rad/s of the analytic propagator (App D).

    J2 (eq. A-55 to A-57, Vallado eq. 9-41), with p = a(1 − e²), η = √(1 − e²):
    Ω̇ = −(3/2) n J2 (R/p)² cos i, ω̇ = (3/4) n J2 (R/p)² (5 cos² i − 1),
    Ṁ = n [1 + (3/4) J2 (R/p)² η (2 − 3 sin² i)] — the thesis's eq. A-57 prints the
    first power of R/p (erratum E13). Sun and Moon (eq. A-58 to A-61, Wertz & Larson
    1999 for near-circular orbits): Ω̇ = −(0.00154 + 0.00338) cos i / n_rev,
    ω̇ = (0.00077 + 0.00169)(5 cos² i − 1)/n_rev in deg/day, n_rev in rev/day.
    """
    return _rates(chief.a, chief.e, chief.i, chief, j2, third_body)


def _rates(a, e, i, earth, j2, third_body):
    n = jnp.sqrt(earth.mu / a**3)
    p = a * (1 - e**2)
    eta = jnp.sqrt(1 - e**2)
    ci, si = jnp.cos(i), jnp.sin(i)
    k = earth.j2 * (earth.r_earth / p) ** 2 if j2 else 0.0
    raan_dot = -1.5 * n * k * ci
    argp_dot = 0.75 * n * k * (5 * ci**2 - 1)
    m_dot = n * (1 + 0.75 * k * eta * (2 - 3 * si**2))
    if third_body:
        n_rev = n * 86400.0 / (2 * jnp.pi)
        deg_day = jnp.pi / 180.0 / 86400.0
        raan_dot = raan_dot - (0.00154 + 0.00338) * ci / n_rev * deg_day
        argp_dot = argp_dot + (0.00077 + 0.00169) * (5 * ci**2 - 1) / n_rev * deg_day
    return jnp.stack([raan_dot, argp_dot, m_dot])


def mean_elements(
    chief: ChiefOrbit, t, *, j2: bool = True, third_body: bool = False, elements=None
) -> Float[Array, "6"]:
    """Mean elements at time t (s): Ω, ω, M advance at `mean_element_rates`; a, e, i fixed.

    `elements` (a, e, i, Ω, ω, M) overrides the chief's own (e.g. a deputy's mean
    elements, propagated with *its* rates in the chief's Earth model).
    """
    el = chief.elements if elements is None else jnp.asarray(elements, dtype=float)
    rates = _rates(el[0], el[1], el[2], chief, j2, third_body)
    return el.at[3:].add(rates * t)


def mean_state(chief: ChiefOrbit, t, *, j2: bool = True, third_body: bool = False, elements=None) -> Float[Array, "6"]:
    """ECI state of the analytic (mean-element) propagator at t (s): position from Kepler's
    equation with the elements of `mean_elements`, velocity its exact time derivative
    (Keplerian motion plus the secular rotation of the orbit)."""
    t = jnp.asarray(t, dtype=float)

    def pos(s):
        return elements_to_state(mean_elements(chief, s, j2=j2, third_body=third_body, elements=elements), chief.mu)[:3]

    r, v = jax.jvp(pos, (t,), (jnp.ones_like(t),))
    return jnp.concatenate([r, v])


# ---------------------------------------------------------------------------------------
# The thesis's relative EOM (eq. 6-9, App E)


def j2_gradient_lvlh(r_chief, inclination, arg_latitude, mu, r_earth, j2) -> Float[Array, "3 3"]:
    """Linearised differential J2 acceleration matrix of thesis eq. A-66 (App E):
    δa_J2 ≈ 6Γ M(i, θ) ρ with Γ = J2 μ R²/r⁵ (eq. A-67), in LVLH components.

    Evaluated as printed except the (2,3)/(3,2) entries, which the thesis prints as
    −¼ sin 2i sin θ; the gradient of eq. A-68 gives −¼ sin 2i cos θ (erratum E16,
    checked against `jax.jacfwd` of `j2_acceleration` in tests/test_leo.py).
    """
    g = j2 * mu * r_earth**2 / r_chief**5
    si, s2i = jnp.sin(inclination), jnp.sin(2 * inclination)
    st, s2t, ct = jnp.sin(arg_latitude), jnp.sin(2 * arg_latitude), jnp.cos(arg_latitude)
    m = jnp.array(
        [
            [1 - 3 * si**2 * st**2, si**2 * s2t, s2i * st],
            [si**2 * s2t, si**2 * (1.75 * st**2 - 0.5) - 0.25, -0.25 * s2i * ct],
            [s2i * st, -0.25 * s2i * ct, si**2 * (1.25 * st**2 + 0.5) - 0.75],
        ]
    )
    return 6 * g * m


def _chief_polar(chief, t, j2):
    # r, θ (argument of latitude) and their rates of the mean-element chief; Ω̇ too.
    el = mean_elements(chief, t, j2=j2)
    a, e, i, _, w, m = el
    rates = mean_element_rates(chief, j2=j2)
    E = kepler_eccentric_anomaly(m, e)
    nu = 2 * jnp.arctan2(jnp.sqrt(1 + e) * jnp.sin(E / 2), jnp.sqrt(1 - e) * jnp.cos(E / 2))
    r = a * (1 - e * jnp.cos(E))
    # dν/dM = (a/r)² η; the chief's rates: Ṁ and ω̇ from the mean-element propagator.
    eta = jnp.sqrt(1 - e**2)
    nu_dot = rates[2] * (a / r) ** 2 * eta
    r_dot = rates[2] * a * e * jnp.sin(E) / (1 - e * jnp.cos(E))
    theta_dot = nu_dot + rates[1]
    theta_ddot = -2 * r_dot * nu_dot / r
    return r, w + nu, theta_dot, theta_ddot, i, rates[0]


def thesis_relative_rhs(t, y: Float[Array, "6"], args) -> Float[Array, "6"]:
    """The thesis's LVLH relative EOM, f(t, y, args) with args = (chief, j2: bool[, secular: bool]).

    Eq. A-62: ρ̈ = Cᵀ[−μ(r_c + ρ)/|r_c + ρ|³ + μ r_c/r_c³] − (2ω×ρ̇ + ω̇×ρ + ω×(ω×ρ))
    + Acc_J2, with the chief on its mean-element orbit (App D), ω = (Ω̇ sin i sin θ, 0,
    Ω̇ cos i + θ̇) (eq. A-63 to A-65; θ the argument of latitude) and Acc_J2 of eq. A-66
    (`j2_gradient_lvlh`). With j2 = False it is eq. 6-9 exactly (Ω̇ = 0, no J2 term).

    `secular=False` (model "linear_j2" of `propagate_relative`) keeps the chief Keplerian
    (θ̇ = h/r², Ω̇ = 0) and adds only eq. A-66: the thesis's reading with the secular
    chief (default) is linearly unstable over tens of orbits (docs/leo.md).
    """
    chief, j2 = args[:2]
    secular = args[2] if len(args) > 2 else True
    rho, drho = y[:3], y[3:]
    r, theta, theta_dot, theta_ddot, inc, raan_dot = _chief_polar(chief, t, j2 and secular)
    w = jnp.stack([raan_dot * jnp.sin(inc) * jnp.sin(theta), 0.0 * theta, raan_dot * jnp.cos(inc) + theta_dot])
    w_dot = jnp.stack([raan_dot * jnp.sin(inc) * jnp.cos(theta) * theta_dot, 0.0 * theta, theta_ddot])
    rd = jnp.array([1.0, 0.0, 0.0]) * r + rho
    grav = -chief.mu * rd / jnp.linalg.norm(rd) ** 3 + jnp.array([chief.mu / r**2, 0.0, 0.0])
    acc = grav - (2 * jnp.cross(w, drho) + jnp.cross(w_dot, rho) + jnp.cross(w, jnp.cross(w, rho)))
    if j2:
        acc = acc + j2_gradient_lvlh(r, inc, theta, chief.mu, chief.r_earth, chief.j2) @ rho
    return jnp.concatenate([drho, acc])


# ---------------------------------------------------------------------------------------
# Propagation


class RelativeTrajectory(eqx.Module):
    """A deputy's motion relative to the chief.

    **Fields:** `ts` `(n,)` s; `states` `(n, 6)` LVLH relative states (km, km/s);
    `chief` `(n, 6)` the chief's ECI states (km, km/s); `model` (static).
    `rho` is the relative distance |ρ(t)| (km).
    """

    ts: Array
    states: Array
    chief: Array
    model: str = eqx.field(static=True, default="nonlinear")

    @property
    def rho(self) -> Array:
        return jnp.linalg.norm(self.states[:, :3], axis=-1)


def _earth_args(chief, j2):
    return (chief.mu, chief.r_earth, chief.j2 if j2 else jnp.zeros_like(chief.j2))


def _chief_accel(chief_state, args):
    return _gravity(chief_state[:3], *args)


def _to_lvlh_many(chief_states, offsets, args):
    def one(c, d):
        return eci_to_lvlh(c, c + d, _chief_accel(c, args))

    return jax.vmap(one)(chief_states, offsets)


def initial_joint_state(chief: ChiefOrbit, relative_state, j2: bool):
    """(chief ECI state, deputy − chief ECI offset) at t = 0 from an LVLH relative state."""
    args = _earth_args(chief, j2)
    c0 = chief.state()
    d0 = lvlh_to_eci(c0, relative_state, _chief_accel(c0, args)) - c0
    return jnp.concatenate([c0, d0]), args


def _period(chief) -> float:
    # `chief.period` in NumPy (a concrete chief): under a user's jit `chief.period` is a jnp
    # expression, so a tracer even of concrete leaves.
    a, mu = np.asarray(chief.a, dtype=float), np.asarray(chief.mu, dtype=float)
    return float(2 * np.pi / np.sqrt(mu / (a * a * a)))


def _times(chief, n_orbits, ts, per_orbit=100):
    # NumPy where the inputs are concrete, also under a user's jit (a jnp array built there
    # would be a tracer, and the uniform stepping needs the span as a number).
    if ts is None:
        n = int(round(per_orbit * n_orbits)) + 1
        if is_concrete((chief, n_orbits)):
            return np.linspace(0.0, float(n_orbits) * _period(chief), n)
        return jnp.linspace(0.0, n_orbits * chief.period, n)
    if is_concrete(ts):
        return np.asarray(ts, dtype=float)
    return jnp.asarray(ts, dtype=float)


def propagate_chief(
    chief: ChiefOrbit,
    ts,
    *,
    j2: bool = True,
    numerical: bool = True,
    integrator: Integrator = Integrator(rtol=1e-12, atol=1e-12),
) -> Float[Array, "n 6"]:
    """The chief's ECI states at times `ts` (s): numerical two-body + J2 (`eci_rhs`,
    osculating elements at t = 0) or, with `numerical=False`, the analytic mean-element
    propagator (`mean_state`). `integrator`: the adaptive `Integrator` of the numerical
    solve (default rtol = atol = 1e-12; km, km/s)."""
    check_x64()
    _adaptive_only(integrator, "propagate_chief")
    ts = jnp.asarray(ts, dtype=float)
    if not numerical:
        return jax.vmap(lambda t: mean_state(chief, t, j2=j2))(ts)
    traj = propagate(
        eci_rhs,
        chief.state(),
        ts[0],
        ts[-1],
        _earth_args(chief, j2),
        ts=ts,
        method=integrator.method,
        rtol=integrator.rtol,
        atol=integrator.atol,
        max_steps=integrator.max_steps,
    )
    return traj.ys


_MODELS = ("nonlinear", "thesis", "linear_j2")
_STEPPINGS = ("uniform", "adaptive")

#: Uniform Dopri8 steps per Keplerian chief period of `stepping="uniform"` at rtol 1e-12,
#: scaled by (1e-12/rtol)^(1/8) (the local error is O(h⁸)) and (1 − e)^(−3) (fitted: e = 0.05
#: and 0.1 need (1 − e)^(−2.65) for the same largest step error). Largest step error of the
#: adaptive controller's test (≤ 1 passes), measured: Table 8.1 chief (7092 km, i = 70°) over
#: 90 orbits 1.97 at 50 steps, 0.83 at 55, 0.70 at 56; 6700 km equatorial 0.87 at 56. 60
#: leaves a margin (≈ 0.5 there) for 7 % more steps; a miss costs the adaptive solve on top.
_UNIFORM_PER_ORBIT = 60

#: Above this eccentricity uniform time steps waste work at apogee ((1 − e)^(−3)·60 = 117
#: steps per orbit at e = 0.2, about twice the adaptive count, where a uniform step is ~2.5×
#: cheaper), so `stepping="uniform"` integrates adaptively.
_UNIFORM_MAX_ECCENTRICITY = 0.2


def propagate_relative(
    chief: ChiefOrbit,
    rel_state0: Float[ArrayLike, "6"],
    n_orbits: RealScalarLike,
    *,
    j2: bool = True,
    ts: Float[ArrayLike, " n"] | None = None,
    model: str = "nonlinear",
    integrator: Integrator = LEO_INTEGRATOR,
    stepping: str = "uniform",
) -> RelativeTrajectory:
    """Propagate a deputy's LVLH relative state for `n_orbits` chief periods.

    **Arguments:**

    - `chief`: a `ChiefOrbit` (its elements are osculating at t = 0 for the numerical
      model, mean for the thesis model).
    - `rel_state0`: `(6,)` LVLH relative state (km, km/s) at t = 0.
    - `n_orbits`: duration in Keplerian chief periods (`chief.period`).
    - `j2`: include the J2 perturbation.
    - `ts`: sample times (s); default 100 per orbit.
    - `model`: `"nonlinear"` (two absolute ECI propagations differenced and rotated to
      LVLH — the reference), `"thesis"` (eq. 6-9 / A-62 with the mean-element chief +
      the linearised J2 of A-66), or `"linear_j2"` (eq. 6-9 with a Keplerian chief +
      A-66; bounded where "thesis" is not).
    - `integrator`: an `Integrator`. Default `LEO_INTEGRATOR`: Dopri8 at rtol 1e-12,
      atol 1e-13 (km, km/s on the deputy's ECI offset and the chief's state), sampled at
      `ts`; how its steps are laid out is `stepping`'s.
      `Integrator(steps=N)` takes N fixed steps of the 8th-order Dormand–Prince tableau
      (no error control) in a compiled `lax.scan` over the *whole* span [0, n_orbits·T]
      — as everywhere in jaxff, `steps` counts the steps over the interval integrated,
      not per orbit — and samples the trajectory at every step (`ts` must then be None;
      "nonlinear" model only; at least 8 steps per orbit). 50 steps per orbit, i.e.
      `Integrator(steps=50 * n_orbits)`, are 2.4e-8 km from the adaptive 1e-12 solve and
      4.5e-8 km from an rtol-1e-14 one over 90 orbits (the two absolute states are
      differenced: roundoff of 7 000-km positions), ~2× faster than the default and
      unchecked.

    - `stepping` (adaptive `integrator`, "nonlinear" model): `"uniform"` (default) takes
      equal Dopri8 steps over [ts[0], ts[-1]], 60 per chief period at rtol 1e-12 (scaled by
      (1e-12/rtol)^(1/8) and (1 − e)^(−3)), samples them by dense output, and computes
      at every step the embedded error estimate that the adaptive controller accepts a
      step by (RMS of err/(atol + rtol·|y|) < 1, same state and tolerances). If any step
      fails that test, the adaptive solve runs instead (eagerly: only then; under
      `jit`/`vmap`: a `lax.cond`, both branches under `vmap`), so every answer meets the
      adaptive solve's local error test. Over 90 orbits of the Table 8.1 chief the two
      agree to ~1e-8 km and ~1e-11 km/s (tests/test_leo.py) and uniform runs ~3× faster.
      A traced chief or `ts`, e > 0.2, a method other than Dopri8 or more uniform steps
      than `integrator.max_steps` integrate adaptively.
      `"adaptive"`: the adaptive solve (the previous default).

    **Returns:** a `RelativeTrajectory`.
    """
    check_x64()
    check_state(rel_state0, 6, "rel_state0")
    if model not in _MODELS:
        raise JaxffInputError(f"unknown model {model!r}; choose one of {_MODELS}")
    if is_concrete(n_orbits) and not (np.isfinite(n_orbits) and float(n_orbits) > 0):
        raise JaxffInputError(f"n_orbits must be a finite number > 0; got {n_orbits!r}")
    if not isinstance(integrator, Integrator):
        raise JaxffInputError(f"integrator must be a jaxff Integrator; got {type(integrator).__name__}")
    if stepping not in _STEPPINGS:
        raise JaxffInputError(f"unknown stepping {stepping!r}; choose one of {_STEPPINGS}")
    rel_state0 = jnp.asarray(rel_state0, dtype=float)
    if integrator.steps is not None:
        if ts is not None or model != "nonlinear":
            raise JaxffInputError(
                "fixed steps (Integrator(steps=...)) need ts=None and model='nonlinear' (samples are the fixed steps)"
            )
        n_steps = int(integrator.steps)
        if n_steps < 8 * float(n_orbits):
            raise JaxffInputError(
                f"Integrator(steps={n_steps}) over {n_orbits} orbits is below 8 steps per orbit; steps counts the "
                f"fixed steps over the whole span (e.g. Integrator(steps=50 * n_orbits) for 50 per orbit)"
            )
        h = float(n_orbits) * chief.period / n_steps
        states, chief_states = _reference_fixed(chief, rel_state0, h, n_steps, bool(j2))
        return RelativeTrajectory(ts=jnp.arange(n_steps + 1) * h, states=states, chief=chief_states, model=model)
    ts = _times(chief, n_orbits, ts)
    if model in ("thesis", "linear_j2"):
        traj = propagate(
            thesis_relative_rhs,
            rel_state0,
            ts[0],
            ts[-1],
            (chief, bool(j2), model == "thesis"),
            ts=ts,
            method=integrator.method,
            rtol=integrator.rtol,
            atol=integrator.atol,
            max_steps=integrator.max_steps,
        )
        chief_states = jax.vmap(lambda t: mean_state(chief, t, j2=j2))(ts)
        return RelativeTrajectory(ts=jnp.asarray(ts), states=traj.ys, chief=chief_states, model=model)
    check_state(ts, None, "ts")
    if is_concrete(ts):
        _check_ts(ts, ts[0], ts[-1])
    n_uniform = _uniform_count(chief, ts, integrator) if stepping == "uniform" else None
    if n_uniform is None:
        states, chief_states, ok = _reference(chief, rel_state0, ts, bool(j2), integrator)
    elif is_concrete(rel_state0):
        # Eager: the uniform program alone; the adaptive one is compiled only if its check fails.
        states, chief_states, e_max = _reference_uniform(chief, rel_state0, ts, bool(j2), integrator, n_uniform)
        ok = True
        if not bool(e_max <= 1.0):
            states, chief_states, ok = _reference(chief, rel_state0, ts, bool(j2), integrator)
    else:  # under a user's jit/vmap: both in the program, the adaptive one where the check fails
        states, chief_states, ok = _reference_checked(chief, rel_state0, ts, bool(j2), integrator, n_uniform)
    if is_concrete(ok) and not bool(ok):
        raise JaxffInputError(
            "propagate_relative: the integration stopped early (max_steps reached or step collapse); "
            "raise the Integrator's max_steps or check the initial state"
        )
    return RelativeTrajectory(ts=jnp.asarray(ts), states=states, chief=chief_states, model=model)


@aot
@eqx.filter_jit
def _reference_fixed(chief, rel_state0, h, n_steps, j2):
    # Chief and deputy as a batch of two absolute J2 orbits on the same step grid (one
    # 6-state field in the compiled graph, half the compile time of the 12-state offset
    # form); differencing the absolute states costs ~1e-16 × 7 000 km ≈ 1e-12 km.
    y0, args = initial_joint_state(chief, rel_state0, j2)
    both = jnp.stack([y0[:6], y0[:6] + y0[6:]])
    ys = jax.vmap(lambda s: _rk8_fixed(eci_rhs, s, 0.0, h, n_steps, args, save=True))(both)
    return _to_lvlh_many(ys[0], ys[1] - ys[0], args), ys[0]


@aot
@eqx.filter_jit
def _reference(chief, rel_state0, ts, j2, integrator):
    # One compiled function: LVLH -> ECI, the 12-state solve, ECI -> LVLH at every sample
    # (op-by-op dispatch of the conversions cost more than the integration itself).
    y0, args = initial_joint_state(chief, rel_state0, j2)
    sol = _solve(
        relative_eci_rhs,
        y0,
        ts[0],
        ts[-1],
        args,
        ts,
        method=integrator.method,
        rtol=integrator.rtol,
        atol=integrator.atol,
        dt=None,
        max_steps=integrator.max_steps,
        dense=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint(),
        throw=False,
    )
    ys = _ys(sol)
    return _to_lvlh_many(ys[:, :6], ys[:, 6:], args), ys[:, :6], sol.result == diffrax.RESULTS.successful


def _uniform_count(chief, ts, integrator):
    """The number of uniform steps of `stepping="uniform"` over [ts[0], ts[-1]], or None
    where that path does not apply (then the adaptive solve runs): a traced chief or `ts`
    (the count is static), an empty span, a method other than Dopri8, e above
    `_UNIFORM_MAX_ECCENTRICITY`, or more steps than the integrator's `max_steps`."""
    if integrator.method != "dopri8" or not is_concrete((chief, ts)):
        return None
    e = float(chief.e)
    span = float(ts[-1]) - float(ts[0])
    if not (e <= _UNIFORM_MAX_ECCENTRICITY) or not (span > 0):
        return None
    per_orbit = _UNIFORM_PER_ORBIT * (1e-12 / integrator.rtol) ** 0.125 / (1.0 - e) ** 3
    n = max(8, math.ceil(per_orbit * span / _period(chief)))
    return n if n <= integrator.max_steps else None  # the step limit holds (the adaptive solve reports it)


@aot
@eqx.filter_jit
def _reference_uniform(chief, rel_state0, ts, j2, integrator, n_steps):
    # The 12-state offset form of `_reference` on `n_steps` uniform Dopri8 steps, sampled at
    # ts by dense output, with the adaptive controller's error test on every step (the same
    # state, norm and tolerances as `_reference`): returns (states, chief states, e_max).
    y0, args = initial_joint_state(chief, rel_state0, j2)
    ys, e_max = _dopri8_uniform_sampled(relative_eci_rhs, y0, ts, n_steps, args, integrator.rtol, integrator.atol)
    return _to_lvlh_many(ys[:, :6], ys[:, 6:], args), ys[:, :6], e_max


@aot
@eqx.filter_jit
def _reference_checked(chief, rel_state0, ts, j2, integrator, n_steps):
    # Traced callers (jit/vmap): the uniform answer where its check passes, else the adaptive
    # one (`lax.cond`; under vmap both run, as a select).
    states, chief_states, e_max = _reference_uniform(chief, rel_state0, ts, j2, integrator, n_steps)
    return jax.lax.cond(
        e_max <= 1.0,
        lambda: (states, chief_states, jnp.asarray(True)),
        lambda: _reference(chief, rel_state0, ts, j2, integrator),
    )
