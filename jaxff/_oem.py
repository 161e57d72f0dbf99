"""CCSDS Orbit Ephemeris Message export: `export_oem` and `export_formation_oem`.

The file is an OEM 2.0 in keyword = value notation (KVN), CCSDS 502.0-B-3 (*Orbit Data
Messages*, Blue Book, 2023), §5 and §7: a header (`CCSDS_OEM_VERS = 2.0`,
`CREATION_DATE` in UTC, `ORIGINATOR`), one segment with its metadata block
(`META_START` … `META_STOP`: `OBJECT_NAME`, `OBJECT_ID`, `CENTER_NAME`, `REF_FRAME`,
`TIME_SYSTEM`, `START_TIME`, `STOP_TIME` and the optional `INTERPOLATION`,
`INTERPOLATION_DEGREE`), then one data line per epoch, ``epoch x y z vx vy vz``, in km and
km/s. Epochs are TDB calendar dates ``YYYY-MM-DDThh:mm:ss.ffffff``, strictly increasing.

Every input is first brought to Earth-centred ICRF states (km, km/s) at TDB dates carried
as (Julian date, seconds after it), then moved to the requested `center` (DE421's
geocentric Moon, Earth–Moon barycentre, Sun or solar-system barycentre) and rotated to
the requested axes ("ICRF"; "GCRF", the same axes about the Earth; "EME2000", the ICRF
rotated by the IAU 2000 frame bias). Calendar dates are computed with exact rational
arithmetic from the float64 values (`fractions.Fraction`), then rounded once to 1 µs.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import pathlib
import textwrap
import warnings
from collections.abc import Sequence
from fractions import Fraction

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from ._cr3bp import cr3bp_rhs
from ._errors import JaxffInputError, JaxffWarning, check_x64
from ._propagate import Integrator, Trajectory, propagate
from ._status import Status
from ._systems import CR3BP
from .ephemeris._model import SynodicEphemerisModel, _series, _state_to_icrf, frame_primaries, shared_de421
from .ephemeris._transition import EphemerisOrbit, _sample_offsets
from .formation._optics import Chief, FormationDesign
from .periodic import PeriodicOrbit

__all__ = ["export_oem", "export_formation_oem", "OEM_FRAMES", "OEM_CENTERS"]

#: The `frame` values `export_oem` writes (CCSDS `REF_FRAME`, SANA registry names).
OEM_FRAMES = ("ICRF", "GCRF", "EME2000")
#: The `center` values `export_oem` writes (CCSDS `CENTER_NAME`).
OEM_CENTERS = ("EARTH", "MOON", "EARTH BARYCENTER", "SUN", "SOLAR SYSTEM BARYCENTER")
_SYNODIC_FRAMES = ("pulsating", "thesis")

SECONDS_PER_DAY = 86400
#: TDB Julian date of 2000-01-01T00:00:00 TDB (the calendar's reference day).
_JD_2000 = Fraction(2451544.5)
_DATE_2000 = _dt.date(2000, 1, 1)
#: Printed digits of the epochs' seconds (1 µs).
TIME_DIGITS = 6

# IAU 2000 frame bias (IERS Conventions 2010, eq. 5.21 and Table 5.1; ERFA `eraBi00`,
# `eraBp00`): offsets of the J2000 mean pole and equinox from the ICRF, in arcseconds.
_ARCSEC = math.pi / (180.0 * 3600.0)
_DPSI_BIAS = -0.041775 * _ARCSEC
_DEPS_BIAS = -0.0068192 * _ARCSEC
_DRA0 = -0.0146 * _ARCSEC
_EPS0 = 84381.448 * _ARCSEC


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


#: ICRF → EME2000 (mean equator and equinox of J2000.0): r_EME2000 = B r_ICRF with
#: B = R1(−η₀) R2(ξ₀) R3(dα₀), ξ₀ = dψ_bias sin ε₀, η₀ = dε_bias (passive rotations;
#: ERFA's `rb` of `eraBp00`). The rotation is 2.3e-8 rad ≈ 35 km at 1.5e6 km.
FRAME_BIAS = _rx(-_DEPS_BIAS) @ _ry(_DPSI_BIAS * math.sin(_EPS0)) @ _rz(_DRA0)


# -- calendar -----------------------------------------------------------------------------


def _total_microseconds(jd, dt_s) -> list[int]:
    """Microseconds after 2000-01-01T00:00:00 TDB of each date jd + dt_s (float64 values
    taken exactly as rationals, then rounded once, half to even)."""
    out = []
    for j, s in zip(np.asarray(jd, dtype=float).ravel(), np.asarray(dt_s, dtype=float).ravel()):
        seconds = (Fraction(float(j)) - _JD_2000) * SECONDS_PER_DAY + Fraction(float(s))
        out.append(round(seconds * 10**TIME_DIGITS))
    return out


def _iso(us: int) -> str:
    """`YYYY-MM-DDThh:mm:ss.ffffff` of a count of µs after 2000-01-01T00:00:00 TDB (TDB has
    no leap seconds: every day is 86 400 s; proleptic Gregorian calendar)."""
    days, rem = divmod(us, SECONDS_PER_DAY * 10**TIME_DIGITS)
    date = _DATE_2000 + _dt.timedelta(days=days)
    sec, frac = divmod(rem, 10**TIME_DIGITS)
    hh, rest = divmod(sec, 3600)
    mm, ss = divmod(rest, 60)
    return f"{date.isoformat()}T{hh:02d}:{mm:02d}:{ss:02d}.{frac:0{TIME_DIGITS}d}"


def tdb_iso(jd: float, seconds: float = 0.0) -> str:
    """The TDB calendar date `YYYY-MM-DDThh:mm:ss.ffffff` of TDB Julian date `jd` plus
    `seconds`, exact to the float64 inputs and rounded once to 1 µs (half to even)."""
    return _iso(_total_microseconds([jd], [seconds])[0])


# -- DE421 geometry -----------------------------------------------------------------------


def _body_state(eph, body, e0, dt_s):
    """State of `body` relative to the Earth [km, km/s, ICRF] at dt_s s after jalpha + e0,
    from DE421's series ("earthmoon": the EMB, "ssb": the solar-system barycentre)."""
    f = 1.0 / (1.0 + eph.emrat)

    def position(s):
        days = s / SECONDS_PER_DAY
        moon = _series(eph, "moon", e0, days)
        if body == "moon":
            return moon
        if body == "earthmoon":
            return f * moon
        earth_ssb = _series(eph, "earthmoon", e0, days) - f * moon
        if body == "sun":
            return _series(eph, "sun", e0, days) - earth_ssb
        return -earth_ssb  # ssb

    r, v = jax.jvp(position, (dt_s,), (jnp.ones_like(dt_s),))
    return jnp.concatenate([r, v])


_CENTER_BODY = {"MOON": "moon", "EARTH BARYCENTER": "earthmoon", "SUN": "sun", "SOLAR SYSTEM BARYCENTER": "ssb"}


@eqx.filter_jit
def _center_states(eph, e0, dt_s, body):
    return jax.vmap(lambda e, s: _body_state(eph, body, e, s))(e0, dt_s)


@eqx.filter_jit
def _synodic_states(eph, e0, dt_s, ys, prim, frame, length_km, time_s):
    return jax.vmap(lambda e, s, y: _state_to_icrf(eph, e, s, y, prim, "earth", frame, length_km, time_s))(e0, dt_s, ys)


def _check_dates(jd, dt_s):
    from .ephemeris._de421 import JD_MAX, JD_MIN

    days = np.asarray(jd, dtype=float) + np.asarray(dt_s, dtype=float) / SECONDS_PER_DAY
    if not (np.all(days >= JD_MIN) and np.all(days <= JD_MAX)):
        raise JaxffInputError(
            f"the dates span TDB JD {days.min():.6f} to {days.max():.6f}, outside DE421's range in jaxff "
            f"({JD_MIN}, 1900-01-01, to {JD_MAX}, 2050-12-31)"
        )


def _cr3bp_to_icrf(ts, ys, epoch, system, synodic_frame):
    """Synodic nondimensional states at times ts (system units after `epoch`, TDB JD) →
    Earth-centred ICRF (`synodic_to_icrf`'s map, vectorised). Returns (jd, dt_s, states)."""
    epoch, offset_s = _check_cr3bp_args(epoch, system, synodic_frame)
    ts, ys = np.asarray(ts, dtype=float), np.asarray(ys, dtype=float)
    if ys.ndim != 2 or ys.shape[1] != 6 or ts.shape != (ys.shape[0],):
        raise JaxffInputError(f"the trajectory must be ts (n,) and ys (n, 6); got {ts.shape} and {ys.shape}")
    _check_finite(ts[:, None], None, "time")
    _check_finite(ys, ts, "synodic state")
    dt_s = offset_s + ts * system.time_s
    jd = np.full(ts.shape, epoch)
    _check_dates(jd, dt_s)
    eph = shared_de421()
    prim = frame_primaries(system)
    states = _synodic_states(
        eph, jnp.asarray(jd - eph.jalpha), jnp.asarray(dt_s), jnp.asarray(ys), prim, synodic_frame, system.length_km,
        system.time_s,
    )  # fmt: skip
    return jd, dt_s, np.asarray(states)


def _check_cr3bp_args(epoch, system, synodic_frame) -> tuple[float, float]:
    epoch_s = _check_epoch_arg(epoch)
    if not isinstance(system, CR3BP):
        raise JaxffInputError(
            "a CR3BP trajectory needs system= (the CR3BP preset it was computed in, e.g. jaxff.SUN_EARTH_THESIS); "
            f"got {type(system).__name__}"
        )
    if synodic_frame not in _SYNODIC_FRAMES:
        raise JaxffInputError(f"synodic_frame must be one of {_SYNODIC_FRAMES}; got {synodic_frame!r}")
    from .ephemeris._de421 import JD_MAX, JD_MIN

    if not JD_MIN <= epoch_s[0] + epoch_s[1] / SECONDS_PER_DAY <= JD_MAX:
        raise JaxffInputError(
            f"epoch {epoch!r} is outside DE421's range in jaxff ({JD_MIN}, 1900-01-01, to {JD_MAX}, 2050-12-31)"
        )
    return epoch_s


def _check_epoch_arg(epoch) -> tuple[float, float]:
    """`epoch` (a TDB JD, or a pair (TDB JD, seconds after it)) → (jd, seconds)."""
    if epoch is None:
        raise JaxffInputError(
            "a CR3BP trajectory needs epoch= (the TDB Julian date of t = 0, e.g. jaxff.ephemeris.julian_date(2027, 1, 1)) "
            "to place it in an inertial frame"
        )
    parts = tuple(epoch) if isinstance(epoch, (tuple, list)) else (epoch, 0.0)
    if len(parts) != 2 or any(isinstance(p, bool) or np.ndim(p) != 0 for p in parts):
        raise JaxffInputError(f"epoch must be a scalar TDB Julian date or a pair (TDB JD, seconds); got {epoch!r}")
    e, s = (float(np.asarray(p)) for p in parts)
    if not (math.isfinite(e) and math.isfinite(s)):
        raise JaxffInputError(f"epoch must be finite; got {epoch!r}")
    return e, s


def _check_finite(states, ts, what):
    bad = ~np.all(np.isfinite(states), axis=1)
    if np.any(bad):
        k = int(np.argmax(bad))
        at = "" if ts is None else f" (t = {ts[k]!r})"
        raise JaxffInputError(
            f"{int(bad.sum())} non-finite {what}(s) in the trajectory, the first at row {k}{at}: "
            f"{np.array2string(states[k], precision=6)}; an OEM holds finite states only"
        )


# -- inputs ---------------------------------------------------------------------------------


def _resolve(trajectory, epoch, system, samples, synodic_frame):
    """Any accepted input → (jd (N,), dt_s (N,), Earth-centred ICRF states (N, 6), comments)."""
    if isinstance(trajectory, EphemerisOrbit):
        if epoch is not None or system is not None:
            raise JaxffInputError(
                "an EphemerisOrbit carries its own epochs and frame: do not pass epoch= or system= with it"
            )
        per_arc = 20 if samples is None else _count(samples, "samples (per arc)", 1)
        if not bool(np.asarray(trajectory.converged)):
            dr, dv = trajectory.max_defect
            warnings.warn(
                f"the EphemerisOrbit did not converge ({Status(int(trajectory.status)).name}): its arcs miss the next "
                f"patch by up to {dr:.3g} km and {dv:.3g} km/s, so the exported trajectory jumps there",
                JaxffWarning,
                stacklevel=3,
            )
        dt_s, states = _sample_offsets(trajectory, per_arc, Integrator())
        dt_s, states = np.asarray(dt_s), np.asarray(states)
        _check_finite(states, dt_s, "state")
        jd = np.full(dt_s.shape, float(trajectory.epoch0))
        bodies = ", ".join(trajectory.bodies) + (" + SRP" if trajectory.srp is not None else "")
        comments = [
            f"jaxff EphemerisOrbit: {trajectory.n_revs} revolution(s) "
            f"{'converged' if bool(np.asarray(trajectory.converged)) else 'NOT converged'} in the DE421 point-mass model "
            f"({bodies}) by to_ephemeris; {per_arc} samples per arc, each integrated from its patch"
        ]
        return jd, dt_s, states, comments
    if isinstance(trajectory, (PeriodicOrbit, Trajectory)):  # refused before any integration
        _check_cr3bp_args(epoch, system, synodic_frame)
    if isinstance(trajectory, PeriodicOrbit):
        n = 1000 if samples is None else _count(samples, "samples", 2)
        if isinstance(system, CR3BP) and not math.isclose(system.mu, float(trajectory.mu), rel_tol=1e-12):
            raise JaxffInputError(f"system.mu = {system.mu!r} is not the orbit's mu = {float(trajectory.mu)!r}")
        period = float(trajectory.period)
        ts = np.linspace(0.0, period, n)
        traj = propagate(cr3bp_rhs, trajectory.state0, 0.0, period, trajectory.mu, ts=jnp.asarray(ts), rtol=1e-13,
                         atol=1e-13)  # fmt: skip
        if not bool(traj.successful):
            raise JaxffInputError("the PeriodicOrbit's propagation over one period stopped early: nothing to export")
        ys = np.asarray(traj.ys)
        what = f"jaxff PeriodicOrbit (CR3BP, mu = {float(trajectory.mu)!r}): one period, {n} samples"
    elif isinstance(trajectory, Trajectory):
        if samples is not None:
            raise JaxffInputError(
                "samples= is for a PeriodicOrbit or an EphemerisOrbit; a Trajectory is written at its ts"
            )
        if not bool(np.all(np.asarray(trajectory.successful))):
            raise JaxffInputError("the Trajectory's integration stopped early (successful is False): nothing to export")
        ts, ys = np.asarray(trajectory.ts), np.asarray(trajectory.ys)
        what = f"jaxff Trajectory (synodic, nondimensional), {ys.shape[0] if ys.ndim else 0} samples"
    elif isinstance(trajectory, (tuple, list)) and len(trajectory) == 2:
        if system is not None or samples is not None:
            raise JaxffInputError("(epochs, states) are written as they are: do not pass system= or samples= with them")
        jd = np.asarray(trajectory[0], dtype=float)
        states = np.asarray(trajectory[1], dtype=float)
        if jd.ndim != 1 or states.shape != (jd.shape[0], 6):
            raise JaxffInputError(f"(epochs, states) must be (N,) and (N, 6); got {jd.shape} and {states.shape}")
        if epoch is not None:
            e, s = _check_epoch_arg(epoch)
            dt_s, jd = s + jd, np.full(jd.shape, e)
        else:
            dt_s = np.zeros(jd.shape)
        _check_finite(np.stack([jd, dt_s], axis=1), None, "epoch")
        _check_finite(states, None, "state")
        return jd, dt_s, states, []
    else:
        raise JaxffInputError(
            "trajectory must be a jaxff EphemerisOrbit, PeriodicOrbit or Trajectory, or a pair (epochs, states); "
            f"got {type(trajectory).__name__}"
        )
    jd, dt_s, states = _cr3bp_to_icrf(ts, ys, epoch, system, synodic_frame)
    comments = [
        what,
        f"mapped from the {system.name or 'CR3BP'} synodic frame to Earth-centred ICRF by the DE421 rotating"
        f"{'-pulsating' if synodic_frame == 'pulsating' else ''} frame of the primaries at each epoch "
        f"(jaxff.ephemeris.synodic_to_icrf, frame={synodic_frame!r}); t = 0 at {tdb_iso(*_check_epoch_arg(epoch))} TDB",
    ]
    return jd, dt_s, states, comments


def _count(value, name, lo):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise JaxffInputError(f"{name} must be an integer >= {lo}; got {value!r}")
    return int(value)


def _text(value, name, *, empty=False):
    if not isinstance(value, str):
        raise JaxffInputError(f"{name} must be a string; got {type(value).__name__}")
    if (not empty and not value.strip()) or any(not (32 <= ord(c) < 127) for c in value):
        raise JaxffInputError(
            f"{name} must be {'' if empty else 'non-empty '}printable ASCII on one line; got {value!r}"
        )
    return value.strip()


def _to_frame(jd, dt_s, states, frame, center):
    """Earth-centred ICRF → `center`-relative, `frame` axes."""
    if center != "EARTH":
        _check_dates(jd, dt_s)
        eph = shared_de421()
        c = _center_states(eph, jnp.asarray(jd - eph.jalpha), jnp.asarray(dt_s), _CENTER_BODY[center])
        states = states - np.asarray(c)
    if frame == "EME2000":
        states = np.concatenate([states[:, :3] @ FRAME_BIAS.T, states[:, 3:] @ FRAME_BIAS.T], axis=1)
    return states


# -- writer -----------------------------------------------------------------------------------


def _write(path, jd, dt_s, states, *, frame, center, object_name, object_id, originator, comments, digits,
           interpolation, interpolation_degree, creation_date):  # fmt: skip
    us = _total_microseconds(jd, dt_s)
    steps = np.diff(np.asarray(us, dtype=object)) if len(us) > 1 else np.array([])
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise JaxffInputError(
            f"the epochs must increase strictly (to the printed 1 µs): row {k + 1} ({_iso(us[k + 1])}) does not "
            f"follow row {k} ({_iso(us[k])})"
        )
    epochs = [_iso(u) for u in us]
    if creation_date is None:
        creation_date = _dt.datetime.now(_dt.timezone.utc)
    if not isinstance(creation_date, _dt.datetime):
        raise JaxffInputError(f"creation_date must be a datetime; got {type(creation_date).__name__}")
    if creation_date.tzinfo is not None:
        creation_date = creation_date.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    lines = [
        "CCSDS_OEM_VERS = 2.0",
        f"CREATION_DATE = {creation_date.replace(microsecond=0).isoformat()}",
        f"ORIGINATOR = {originator}",
        "",
        "META_START",
        *(f"COMMENT {line}" for c in comments for line in (textwrap.wrap(c, 100) or [""])),
        f"OBJECT_NAME = {object_name}",
        f"OBJECT_ID = {object_id}",
        f"CENTER_NAME = {center}",
        f"REF_FRAME = {frame}",
        "TIME_SYSTEM = TDB",
        f"START_TIME = {epochs[0]}",
        f"STOP_TIME = {epochs[-1]}",
    ]
    if interpolation is not None:
        lines += [f"INTERPOLATION = {interpolation}", f"INTERPOLATION_DEGREE = {interpolation_degree}"]
    lines += ["META_STOP", "", "COMMENT epoch (TDB) x y z [km] vx vy vz [km/s]"]
    lines += [e + "".join(f" {v: .{digits}e}" for v in row) for e, row in zip(epochs, states.tolist())]
    text = "\n".join(lines) + "\n"
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="ascii", newline="\n") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def export_oem(
    trajectory: EphemerisOrbit | PeriodicOrbit | Trajectory | tuple | list,
    path: str | os.PathLike,
    *,
    frame: str = "ICRF",
    center: str = "EARTH",
    epoch: float | tuple[float, float] | None = None,
    system: CR3BP | None = None,
    object_name: str = "JAXFF SPACECRAFT",
    object_id: str = "JAXFF-1",
    originator: str = "jaxff",
    samples: int | None = None,
    synodic_frame: str = "pulsating",
    digits: int = 16,
    interpolation: str | None = "LAGRANGE",
    interpolation_degree: int = 7,
    comments: Sequence[str] = (),
    creation_date: _dt.datetime | None = None,
) -> pathlib.Path:
    """Write `trajectory` as a CCSDS OEM 2.0 KVN file (CCSDS 502.0-B-3) at `path`.

    **Arguments:**

    - `trajectory`, one of:
        - an `EphemerisOrbit` (`jaxff.to_ephemeris`): its states are already Earth-centred
          ICRF at TDB epochs; written at `samples` (default 20) equal steps per arc, each
          integrated in its DE421 model from its patch (`EphemerisOrbit.sample`), the dates
          as `epoch0` + seconds (no float64-JD rounding). Pass no `epoch`/`system`.
        - a CR3BP `Trajectory` (`jaxff.propagate` of `cr3bp_rhs`): `ts` nondimensional
          time after `epoch`, `ys` `(n, 6)` synodic, nondimensional, barycentric.
        - a CR3BP `PeriodicOrbit`: one period at `samples` (default 1000) equal steps,
          propagated here (Dopri8, rtol = atol = 1e-13), t = 0 at `epoch`.
        - a pair `(epochs, states)`: TDB Julian dates `(N,)` (or, with `epoch`, seconds
          after it) and Earth-centred ICRF states `(N, 6)`, km and km/s.
    - `path`: the file to write (replaced atomically).
    - `frame`: `REF_FRAME`, one of `OEM_FRAMES`: "ICRF" (DE421's axes), "GCRF" (the same
      axes, for `center="EARTH"` only) or "EME2000" (mean equator and equinox of J2000:
      the ICRF rotated by the IAU 2000 frame bias, `FRAME_BIAS`, ≈ 23 mas).
    - `center`: `CENTER_NAME`, one of `OEM_CENTERS` (DE421 gives the other bodies'
      geocentric states; "EARTH BARYCENTER" is the Earth–Moon barycentre).
    - `epoch`: TDB Julian date of t = 0 of a CR3BP input (required there), or a pair
      (TDB JD, seconds after it) for a date finer than a float64 JD's 40 µs.
    - `system`: the `CR3BP` of a CR3BP input (e.g. `SUN_EARTH_THESIS`; required there).
    - `synodic_frame`: the map of a CR3BP input to the ICRF, at each epoch, by the
      instantaneous frame of the DE421 primaries (Sun–EMB for a Sun–Earth system, Earth–Moon
      for `EARTH_MOON`; `jaxff.ephemeris.synodic_to_icrf`): origin their barycentre, x̂ along
      P₁ → P₂, ẑ along their angular momentum, r = b + l Cᵀρ and v its exact time
      derivative. "pulsating" (default): l the primaries' instantaneous distance, so the
      libration points and the primaries sit where they are on that date (the map
      `to_ephemeris` uses for its first guess; distances scale by l(t)/length_km, ±1.7 %
      over a year for Sun–EMB). "thesis": l = `system.length_km`, distances kept in km but
      the orbit displaced from the real libration point by the primaries' eccentricity.
    - `object_name`, `object_id`, `originator`, `comments` (COMMENT lines): printable ASCII.
    - `digits`: mantissa digits after the point of the states (`%.{digits}e`; 16 gives
      17 significant digits: every float64 is read back exactly).
    - `interpolation`, `interpolation_degree`: the optional metadata keywords (None omits
      them).
    - `creation_date`: the header's CREATION_DATE (UTC; default now).

    **Returns:** the `pathlib.Path` written. Epochs are TDB (TIME_SYSTEM = TDB), printed to
    1 µs, computed exactly from the float64 dates (`tdb_iso`).

    Raises `JaxffInputError` for an unknown frame or center, non-finite states or dates,
    epochs that do not increase strictly (to 1 µs), a CR3BP input without `epoch` or
    `system`, or dates outside DE421 (1900–2050) where it is needed.
    """
    check_x64()
    frame_u = _text(frame, "frame").upper()
    center_u = " ".join(_text(center, "center").upper().split())
    if frame_u not in OEM_FRAMES:
        raise JaxffInputError(f"frame must be one of {OEM_FRAMES}; got {frame!r}")
    if center_u not in OEM_CENTERS:
        raise JaxffInputError(f"center must be one of {OEM_CENTERS}; got {center!r}")
    if frame_u == "GCRF" and center_u != "EARTH":
        raise JaxffInputError(f"GCRF is geocentric: use center='EARTH' with it (or frame='ICRF'); got {center!r}")
    names = dict(
        object_name=_text(object_name, "object_name"),
        object_id=_text(object_id, "object_id"),
        originator=_text(originator, "originator"),
    )
    if isinstance(comments, str):
        comments = [comments]
    comments = [_text(c, "comment", empty=True) for c in comments]
    digits = _count(digits, "digits", 1)
    if digits > 16:
        raise JaxffInputError(f"digits must be <= 16 (17 significant digits hold every float64); got {digits}")
    if interpolation is not None:
        interpolation = _text(interpolation, "interpolation").upper()
        interpolation_degree = _count(interpolation_degree, "interpolation_degree", 1)
    jd, dt_s, states, what = _resolve(trajectory, epoch, system, samples, synodic_frame)
    if states.shape[0] < 1:
        raise JaxffInputError("the trajectory has no states")
    out = _to_frame(jd, dt_s, states, frame_u, center_u)
    return _write(
        path, jd, dt_s, out, frame=frame_u, center=center_u, comments=[*what, *comments], digits=digits,
        interpolation=interpolation, interpolation_degree=interpolation_degree, creation_date=creation_date, **names,
    )  # fmt: skip


def export_formation_oem(
    folder: str | os.PathLike,
    chief: Chief,
    deputy_state0: Float[ArrayLike, "n 6"] | FormationDesign,
    *,
    epoch: float | tuple[float, float] | None = None,
    system: CR3BP | None = None,
    samples: int = 1000,
    frame: str = "ICRF",
    center: str = "EARTH",
    synodic_frame: str = "pulsating",
    object_prefix: str = "JAXFF",
    **kwargs,
) -> list[pathlib.Path]:
    """One OEM per spacecraft of a formation: `folder/chief.oem`, `folder/deputy_1.oem`, …

    **Arguments:** `chief` a formation `Chief` (`Chief.from_orbit`, a disturbed chief, or
    `EphemerisOrbit.chief`); `folder` (created if missing); `deputy_state0` `(n, 6)` the deputies' synodic states at
    `chief.t0` (`design_formation(...).state0` or a `FormationDesign`); `samples` equal
    steps over one chief period from `chief.t0` (each spacecraft integrated with the
    chief's field and args, Dopri8 at rtol = atol = 1e-13); `frame`, `center` and `**kwargs`
    as `export_oem`; `object_prefix` starts each OBJECT_ID ("JAXFF-CHIEF", "JAXFF-DEPUTY-1").

    **The map to the ICRF.**

    - A chief of the DE421 model (`args` a `SynodicEphemerisModel`): every spacecraft by the
      model's own map (`SynodicEphemerisModel.to_icrf`), exact; dates from the model's
      epoch (pass no `epoch`/`system`).
    - Any other chief (CR3BP, disturbed): `epoch` (TDB JD of t = 0; default a disturbed
      model's `epoch_jd`) and `system` are required. The chief is mapped as by
      `export_oem` (`synodic_frame`); each deputy is the mapped chief plus its offset from
      the chief in the fixed-unit ("thesis") frame, r_d = r_c + L Cᵀ(ρ_d − ρ_c) and its
      exact derivative, so the designed distances to the chief are kept in km (the
      pulsating scale would change a 1 km formation by up to ±17 m).

    **Returns:** the paths written, chief first.
    """
    check_x64()
    if not isinstance(chief, Chief):
        raise JaxffInputError(f"chief must be a jaxff Chief; got {type(chief).__name__}")
    if isinstance(deputy_state0, FormationDesign):
        deputy_state0 = deputy_state0.state0
    deps = np.atleast_2d(np.asarray(deputy_state0, dtype=float))
    if deps.ndim != 2 or deps.shape[1] != 6:
        raise JaxffInputError(f"deputy_state0 must be (n, 6); got {np.shape(deputy_state0)}")
    _check_finite(deps, None, "deputy state")
    n = _count(samples, "samples", 2)
    prefix = _text(object_prefix, "object_prefix")
    folder = pathlib.Path(folder)
    if folder.exists() and not folder.is_dir():
        raise JaxffInputError(f"folder {str(folder)!r} exists and is not a directory")
    args = chief.args
    if isinstance(args, SynodicEphemerisModel):
        if epoch is not None or system is not None:
            raise JaxffInputError("a DE421-model chief carries its epoch and frame: do not pass epoch= or system=")
    else:  # checked before any integration
        if epoch is None and hasattr(args, "epoch_jd"):
            epoch = float(np.asarray(getattr(args, "epoch_jd")))
        _check_cr3bp_args(epoch, system, synodic_frame)
    t0, period = float(chief.t0), float(chief.period)
    ts = np.linspace(t0, t0 + period, n)
    states0 = np.concatenate([np.asarray(chief.state0)[None], deps])
    syn = []
    for y0 in states0:
        tr = propagate(chief.vector_field, jnp.asarray(y0), t0, t0 + period, chief.args, ts=jnp.asarray(ts),
                       rtol=1e-13, atol=1e-13)  # fmt: skip
        if not bool(tr.successful):
            raise JaxffInputError("a spacecraft's integration over the chief period stopped early: nothing to export")
        syn.append(np.asarray(tr.ys))
    syn = np.stack(syn)  # (n_sc, n, 6)
    if isinstance(args, SynodicEphemerisModel):
        m, s = args.model, args.system
        to_icrf = jax.jit(jax.vmap(args.to_icrf))
        icrf = np.stack([np.asarray(to_icrf(jnp.asarray(ts), jnp.asarray(y))) for y in syn])
        jd = np.full(ts.shape, float(np.asarray(m.epoch)))
        dt_s = ts * s.time_s
        if m.center == "moon":  # the model's states are Moon-centred: back to the Earth
            eph = shared_de421()
            icrf = icrf + np.asarray(_center_states(eph, jnp.asarray(jd - eph.jalpha), jnp.asarray(dt_s), "moon"))
        how = f"mapped by the DE421 model's own frame map (SynodicEphemerisModel.to_icrf, frame={args.frame!r})"
    else:
        assert system is not None
        jd, dt_s, chief_icrf = _cr3bp_to_icrf(ts, syn[0], epoch, system, synodic_frame)
        eph = shared_de421()
        prim = frame_primaries(system)
        e0 = jnp.asarray(jd - eph.jalpha)

        def thesis(y):
            return np.asarray(_synodic_states(eph, e0, jnp.asarray(dt_s), jnp.asarray(y), prim, "thesis",
                                              system.length_km, system.time_s))  # fmt: skip

        chief_thesis = thesis(syn[0])
        icrf = np.stack([chief_icrf] + [chief_icrf + (thesis(y) - chief_thesis) for y in syn[1:]])
        how = (
            f"chief mapped by the DE421 rotating{'-pulsating' if synodic_frame == 'pulsating' else ''} frame "
            f"(synodic_to_icrf, frame={synodic_frame!r}); deputies = chief + their offsets in the fixed-unit frame"
        )
    extra = list(kwargs.pop("comments", ()))
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(len(icrf)):
        if k == 0:
            name, oid, file = "CHIEF", f"{prefix}-CHIEF", "chief.oem"
        else:
            name, oid, file = f"DEPUTY {k}", f"{prefix}-DEPUTY-{k}", f"deputy_{k}.oem"
        comments = [f"jaxff formation: {name.lower()}, one chief period from t0 = {t0!r}, {n} samples; {how}", *extra]
        paths.append(
            export_oem(
                (dt_s, icrf[k]), folder / file, epoch=float(jd[0]), frame=frame, center=center, object_name=name,
                object_id=oid, comments=comments, **kwargs,
            )
        )  # fmt: skip
    return paths
