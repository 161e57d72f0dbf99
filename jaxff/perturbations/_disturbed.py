"""The disturbed CR3BP of thesis 3.3.2 (eq. 3-32, 3-33): CR3BP + SRP + planets, at an epoch.

Nondimensional, barycentric synodic frame, time t in CR3BP units since `epoch_jd`:

    ẍ = [CR3BP, eq. 2-58] + a_SRP + a_planets

- SRP along the Sun→spacecraft line, α̃ r̄₁/(ω²R r̄₁) (eq. 3-33; `SRP`);
- planets (the thesis's seven, Earth excluded), with R̄_P the planet relative to the
  Sun in synodic axes at JD = epoch + t·T_unit and r̄ = (x + μ, y, z):

  * `"direct"`: Σ μ_P (R̄_P − r̄)/|R̄_P − r̄|³, the attraction of eq. 3-31, μ_P = Gm_P/(G M_total);
  * `"complete"`: direct minus the acceleration of the frame's origin (the Sun–Bary
    centre of mass), (1−μ) Σ μ_P R̄_P/|R̄_P|³ + μ Σ μ_P (R̄_P − x̂)/|R̄_P − x̂|³ —
    the tidal form, as in any accelerated frame (e.g. Montenbruck & Gill §3.3);
  * `"none"`.

  Eq. 3-32/3-33 print the planetary sum with a minus sign (repulsion); eq. 3-31 and
  physics have plus (erratum E10). `printed_sign=True` reproduces the printed form.

The frame's rotation is the CR3BP's uniform one; the ephemeris only orients the planets
(synodic x axis through the real EMB at each date), so the EMB's eccentricity (~1.7 %)
is not in the model — as in the thesis (3.3.1, "taken as negligible").
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._cr3bp import cr3bp_rhs
from .._errors import JaxffInputError, check_x64, is_concrete
from .._systems import CR3BP, SUN_EARTH_THESIS
from ..ephemeris._de421 import DE421
from ..ephemeris._mean_elements import MeanElementEphemeris
from ..ephemeris._synodic import synodic_axes
from ._srp import SRP, srp_acceleration

__all__ = ["THESIS_PLANETS", "DisturbedModel", "disturbance_accelerations", "disturbed_rhs", "planet_accelerations"]

THESIS_PLANETS = ("mercury", "venus", "mars", "jupiter", "saturn", "uranus", "neptune")
_FORMS = ("direct", "complete", "none")


class DisturbedModel(eqx.Module):
    """Everything `disturbed_rhs` needs, as one PyTree (pass it as `args`).

    **Fields:**

    - `system`: the `CR3BP` (μ, length and time units; default `SUN_EARTH_THESIS`).
    - `epoch_jd`: Julian date (TDB) of t = 0.
    - `ephemeris`: `MeanElementEphemeris()` (the thesis's) or `DE421()`.
    - `srp`: an `SRP` or `None`.
    - `planets`: names of the perturbing planets (static; default the thesis's seven).
    - `planet_form`: `"direct"`, `"complete"` or `"none"` (static).
    - `printed_sign`: use eq. 3-33's sign for the planet term (default False); stored
      as `planet_sign` = ±1, an array, so switching it does not recompile.
    - `gm_km3_s2`: `(n_planets,)` G·m of the planets; default from the ephemeris
      (Table A.2 masses × G for the mean elements, DE421's constants for DE421).
    """

    system: CR3BP
    epoch_jd: Array
    ephemeris: MeanElementEphemeris | DE421
    srp: SRP | None
    gm_km3_s2: Array
    planets: tuple = eqx.field(static=True, default=THESIS_PLANETS)
    planet_sign: Array = eqx.field(default=None)  # +1 physical, −1 as printed (data: no recompile)
    planet_form: str = eqx.field(static=True, default="direct")

    def __init__(
        self,
        epoch_jd: ArrayLike,
        *,
        system: CR3BP = SUN_EARTH_THESIS,
        ephemeris=None,
        srp: SRP | None = SRP(),
        planets: tuple = THESIS_PLANETS,
        planet_form: str = "direct",
        printed_sign: bool = False,
        gm_km3_s2=None,
    ):
        check_x64()
        if planet_form not in _FORMS:
            raise JaxffInputError(f"planet_form must be one of {_FORMS}; got {planet_form!r}")
        self.system = system
        self.ephemeris = MeanElementEphemeris() if ephemeris is None else ephemeris
        _check_epoch(epoch_jd, self.ephemeris)
        self.epoch_jd = jnp.asarray(epoch_jd, dtype=float)
        self.srp = srp
        self.planets = tuple(planets)
        self.planet_form = planet_form
        self.planet_sign = jnp.asarray(-1.0 if printed_sign else 1.0)
        if gm_km3_s2 is None:
            gm_km3_s2 = [self.ephemeris.gm(p) for p in self.planets]
        self.gm_km3_s2 = jnp.asarray(gm_km3_s2, dtype=float)

    def jd(self, t: ArrayLike) -> Array:
        """Julian date at nondimensional time t after the epoch."""
        return self.epoch_jd + jnp.asarray(t, dtype=float) * self.system.time_s / 86400.0

    def planet_positions(self, t: ArrayLike) -> Float[Array, "n 3"]:
        """R̄_P of every planet (heliocentric synodic, nondimensional) at time t."""
        jd = self.jd(t)
        axes = synodic_axes(self.ephemeris, jd)
        r = jnp.stack([self.ephemeris.heliocentric(p, jd) for p in self.planets])
        return (r @ axes.T) / self.system.length_km


#: Table A.1's polynomials are fitted for 1950–2050 (the thesis's Ref. [88]); 1900–2100 is accepted.
MEAN_ELEMENTS_JD_SPAN = (2415020.5, 2488069.5)


def _check_epoch(epoch_jd, ephemeris):
    if not is_concrete(epoch_jd):
        return
    from ..ephemeris._de421 import DE421, JD_MAX, JD_MIN

    jd = np.asarray(epoch_jd, dtype=float)
    lo, hi, what = (
        (JD_MIN, JD_MAX, "DE421 (1900-01-01 to 2050-12-31)")
        if isinstance(ephemeris, DE421)
        else (*MEAN_ELEMENTS_JD_SPAN, "the thesis's mean elements (Table A.1, fitted 1950-2050; accepted 1900-2100)")
    )
    if not np.all(np.isfinite(jd)) or np.any(jd < lo) or np.any(jd > hi):
        raise JaxffInputError(f"epoch JD {jd.tolist()!r} is outside the span of {what}: JD {lo} to {hi}")


def _gm_unit(system):
    # G·M_total in km³/s² implied by the units: L³/T² (T = 1/ω).
    return system.length_km**3 / system.time_s**2


def _attractions(mup, sources, point):
    # μ_P (R_P − point)/|R_P − point|³ per source: eq. 3-31's term, one row per planet.
    d = sources - point
    return mup[:, None] * d / jnp.linalg.norm(d, axis=1, keepdims=True) ** 3


def disturbance_accelerations(t: ArrayLike, state: Float[Array, "6"], model: DisturbedModel) -> tuple[Array, Array]:
    """(a_SRP, a_planets): the two disturbance terms, nondimensional, each `(3,)`.

    Per planet: `planet_accelerations`.
    """
    check_x64()
    mu = model.system.mu
    r = state[:3] + jnp.array([mu, 0.0, 0.0])  # Sun→spacecraft, nondimensional
    acc_unit = model.system.length_km * 1e3 / model.system.time_s**2  # m/s² per unit
    a_srp = jnp.zeros(3)
    if model.srp is not None:
        a_srp = srp_acceleration(r * model.system.length_km * 1e3, model.srp) / acc_unit
    a_pl = jnp.zeros(3)
    if model.planet_form != "none" and len(model.planets) > 0:
        rp = model.planet_positions(t)
        mup = model.gm_km3_s2 / _gm_unit(model.system)
        direct = model.planet_sign * jnp.sum(_attractions(mup, rp, r), axis=0)
        a_pl = direct
        if model.planet_form == "complete":
            on_sun = jnp.sum(_attractions(mup, rp, jnp.zeros(3)), axis=0)
            on_bary = jnp.sum(_attractions(mup, rp, jnp.array([1.0, 0.0, 0.0])), axis=0)
            a_pl = direct - ((1.0 - mu) * on_sun + mu * on_bary)
    return a_srp, a_pl


def planet_accelerations(t: ArrayLike, state: Float[Array, "6"], model: DisturbedModel) -> Float[Array, "n 3"]:
    """Direct attraction of each planet of `model.planets` separately, `(n, 3)`,
    nondimensional (eq. 3-31 with the model's sign; thesis Fig. 3-30 to 3-36)."""
    check_x64()
    r = state[:3] + jnp.array([model.system.mu, 0.0, 0.0])
    mup = model.gm_km3_s2 / _gm_unit(model.system)
    return model.planet_sign * _attractions(mup, model.planet_positions(t), r)


def disturbed_rhs(t: ArrayLike, state: Float[Array, "6"], model: DisturbedModel) -> Float[Array, "6"]:
    """Disturbed CR3BP vector field f(t, y, args=model), nondimensional (thesis eq. 3-33)."""
    check_x64()
    a_srp, a_pl = disturbance_accelerations(t, state, model)
    f = cr3bp_rhs(t, state, model.system.mu)
    return f.at[3:].add(a_srp + a_pl)
