"""CCSDS OEM export (`jaxff.export_oem`, `jaxff.export_formation_oem`, `jaxff design --oem`).

Independent references: the `oem` package (PyPI) parses every file written here; astropy
formats the TDB calendar dates; `jplephem` (read directly, not through jaxff's JAX series)
and NumPy re-derive the CR3BP → ICRF map and the centre shifts; ERFA's `eraBp00` gives the
frame-bias matrix.
"""

import datetime as dt
import json
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import oem  # the dev extra's independent parser (a missing one fails here, not skips)
import pytest

import jaxff
from jaxff._oem import FRAME_BIAS, tdb_iso

SE = jaxff.SUN_EARTH_THESIS
EPOCH = 2461406.5  # 2027-01-01T00:00:00 TDB
TABLE_4_1 = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]
CREATED = dt.datetime(2026, 1, 2, 3, 4, 5)
N = 25  # samples of the CR3BP tests (one shape: one compilation of the propagation and the map)


@pytest.fixture(scope="module")
def halo():
    return jaxff.correct_halo(SE.mu, jnp.asarray(TABLE_4_1), 1.53, fix="z")


@pytest.fixture(scope="module")
def jpl():
    import de421
    from jplephem import Ephemeris

    return Ephemeris(de421)


def _read(path):
    o = oem.OrbitEphemerisMessage.open(str(path))
    (seg,) = o.segments
    states = list(seg.states)
    r = np.array([s.position for s in states])
    v = np.array([s.velocity for s in states])
    return o, seg, r, v, [s.epoch for s in states]


def _jpl_geocentric(jpl, body, jd, dt_days):
    """State of `body` relative to the Earth, km and km/s, straight from jplephem (two-part dates)."""
    f = 1.0 / (1.0 + vars(jpl)["EMRAT"])
    pv = {n: jpl.position_and_velocity(n, jd, dt_days) for n in ("sun", "earthmoon", "moon")}
    pos = {n: np.asarray(p).T for n, (p, _) in pv.items()}
    vel = {n: np.asarray(v).T / 86400.0 for n, (_, v) in pv.items()}
    earth_p, earth_v = pos["earthmoon"] - f * pos["moon"], vel["earthmoon"] - f * vel["moon"]
    if body == "moon":
        return np.hstack([pos["moon"], vel["moon"]])
    if body == "earthmoon":
        return np.hstack([f * pos["moon"], f * vel["moon"]])
    if body == "sun":
        return np.hstack([pos["sun"] - earth_p, vel["sun"] - earth_v])
    return np.hstack([-earth_p, -earth_v])  # ssb


# -- calendar -------------------------------------------------------------------------------


def test_tdb_calendar_dates_match_astropy():
    from astropy.time import Time, TimeDelta

    assert tdb_iso(2451545.0) == "2000-01-01T12:00:00.000000"  # J2000.0, by definition
    assert tdb_iso(2415020.5) == "1900-01-01T00:00:00.000000"
    assert tdb_iso(2451545.5, -4e-7) == "2000-01-02T00:00:00.000000"  # rounds up across midnight
    assert tdb_iso(2451545.5, -6e-7) == "2000-01-01T23:59:59.999999"
    assert tdb_iso(2451603.5) == "2000-02-29T00:00:00.000000"  # 2000 is a leap year, 1900 is not:
    assert tdb_iso(2415079.5) == "1900-03-01T00:00:00.000000"
    rng = np.random.default_rng(20)
    jds = rng.uniform(2415020.5, 2470172.5, 400)
    secs = rng.uniform(0.0, 3.0e7, 400)
    ours = [tdb_iso(j) for j in jds] + [tdb_iso(j, s) for j, s in zip(jds, secs)]
    ref = list(Time(jds, format="jd", scale="tdb", precision=6).isot)
    ref += list((Time(jds, format="jd", scale="tdb", precision=6) + TimeDelta(secs, format="sec")).isot)
    # astropy holds each date as two float64 (≈ 10 ps): the µs strings agree unless a value lies within
    # picoseconds of a half-µs tie (none among these 800).
    assert ours == ref


# -- the file, read back ------------------------------------------------------------------


def _pair(n=40):
    rng = np.random.default_rng(7)
    epochs = EPOCH + np.sort(rng.uniform(0.0, 200.0, n))
    r = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 8, (n, 1))
    v = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-9, 1, (n, 1))
    return epochs, np.hstack([r, v])


def test_round_trip_through_the_oem_package_bit_for_bit(tmp_path):
    epochs, states = _pair()
    p = jaxff.export_oem(
        (epochs, states), tmp_path / "a.oem", object_name="SAT A", object_id="2027-001A", creation_date=CREATED
    )
    o, seg, r, v, ep = _read(p)
    # 17 significant digits hold every float64: the parsed values are the same doubles.
    assert np.array_equal(np.hstack([r, v]), states)
    # Header and metadata (CCSDS 502.0-B-3 Tables 5-2, 5-3).
    assert o.header["CCSDS_OEM_VERS"] == "2.0"
    assert o.header["ORIGINATOR"] == "jaxff"
    assert o.header["CREATION_DATE"].isot.startswith("2026-01-02T03:04:05")
    md = seg.metadata
    assert (md["OBJECT_NAME"], md["OBJECT_ID"], md["CENTER_NAME"], md["REF_FRAME"], md["TIME_SYSTEM"]) == (
        "SAT A",
        "2027-001A",
        "EARTH",
        "ICRF",
        "TDB",
    )
    assert md["INTERPOLATION"] == "LAGRANGE" and int(md["INTERPOLATION_DEGREE"]) == 7
    # The epochs, as astropy TDB times: the float64 JD itself resolves 40 µs, the file 1 µs.
    t = np.array([(e.tdb.jd1 - EPOCH) + e.tdb.jd2 for e in ep])
    assert np.max(np.abs(t - (epochs - EPOCH))) * 86400 < 1e-6
    assert md["START_TIME"] == ep[0] and md["STOP_TIME"] == ep[-1]
    text = p.read_text()
    assert text.startswith("CCSDS_OEM_VERS = 2.0\n") and text.isascii()
    assert max(len(line) for line in text.splitlines()) <= 254  # the KVN line limit readers may apply


def test_fewer_digits_are_the_float64_rounded_to_them(tmp_path):
    epochs, states = _pair()
    _, _, r, v, _ = _read(jaxff.export_oem((epochs, states), tmp_path / "b.oem", digits=8))
    expect = np.vectorize(lambda x: float(f"{x:.8e}"))(states)
    assert np.array_equal(np.hstack([r, v]), expect)
    assert not np.array_equal(expect, states)  # 9 digits do lose information: the test can fail


# -- frames and centres ----------------------------------------------------------------------


def test_eme2000_is_the_erfa_frame_bias(tmp_path):
    import erfa

    rb = erfa.bp00(2451545.0, 0.0)[0]
    assert np.max(np.abs(FRAME_BIAS - rb)) < 1e-16  # the same rotation (elements ≤ 1, float64)
    epochs, states = _pair()
    _, _, r, v, _ = _read(jaxff.export_oem((epochs, states), tmp_path / "c.oem", frame="EME2000"))
    np.testing.assert_allclose(r, states[:, :3] @ rb.T, rtol=1e-14, atol=0)
    np.testing.assert_allclose(v, states[:, 3:] @ rb.T, rtol=1e-14, atol=0)


@pytest.mark.parametrize(
    "center, body",
    [("MOON", "moon"), ("EARTH BARYCENTER", "earthmoon"), ("SUN", "sun"), ("SOLAR SYSTEM BARYCENTER", "ssb")],
)
def test_centres_match_jplephem(tmp_path, jpl, center, body):
    epochs, states = _pair(12)
    _, seg, r, v, ep = _read(jaxff.export_oem((epochs, states), tmp_path / "d.oem", center=center))
    assert seg.metadata["CENTER_NAME"] == center
    ref = _jpl_geocentric(jpl, body, epochs, 0.0)
    # Same DE421 coefficients, summed by jplephem in NumPy: ~1e-16 of the Sun's 1.5e8 km
    # apart (measured 6e-8 km); velocities from the differentiated series (measured 2e-14 km/s).
    np.testing.assert_allclose(r + ref[:, :3], states[:, :3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(v + ref[:, 3:], states[:, 3:], rtol=0, atol=1e-12)


# -- CR3BP → ICRF ----------------------------------------------------------------------------


def _numpy_map(jpl, jd, dt_days, rho, system):
    """r = b + l Cᵀ ρ of the Sun–EMB rotating–pulsating frame, from jplephem and NumPy."""
    c = vars(jpl)
    mu = c["GMB"] / (c["GMS"] + c["GMB"])
    f = 1.0 / (1.0 + c["EMRAT"])
    out = []
    for s, p in zip(np.atleast_1d(dt_days), rho):
        (sun, vsun), (emb, vemb) = (
            (np.ravel(a) for a in jpl.position_and_velocity(n, jd, s)) for n in ("sun", "earthmoon")
        )
        moon = np.ravel(jpl.position("moon", jd, s))
        earth = emb - f * moon
        r21, v21 = emb - sun, vemb - vsun
        x = r21 / np.linalg.norm(r21)
        z = np.cross(r21, v21)
        z /= np.linalg.norm(z)
        C = np.stack([x, np.cross(z, x), z])
        out.append(sun + mu * r21 - earth + np.linalg.norm(r21) * C.T @ p)
    return np.array(out)


def test_cr3bp_trajectory_map_is_the_numpy_rederivation(tmp_path, jpl, halo):
    ts = jnp.linspace(0.0, float(halo.period), N)
    traj = jaxff.propagate(jaxff.cr3bp_rhs, halo.state0, 0.0, float(halo.period), halo.mu, ts=ts)
    p = jaxff.export_oem(traj, tmp_path / "h.oem", epoch=EPOCH, system=SE)
    _, seg, r, v, ep = _read(p)
    ys, t = np.asarray(traj.ys), np.asarray(ts)
    dt_days = t * SE.time_s / 86400.0
    ref = _numpy_map(jpl, EPOCH, dt_days, ys[:, :3], SE)
    # The same series summed two ways, with terms of 1.5e8 km (the barycentre from the
    # Earth): ~1e-16 of them apart, measured 1.0e-7 km.
    assert np.max(np.abs(r - ref)) < 1e-6
    # The velocity is the time derivative of the map along the state (ρ, ρ'): a central
    # difference of the NumPy map over ±30 s (truncation ~(30 s)²/6 · |d³b/dt³| ≈ 2e-10 km/s,
    # rounding 1.5e8 km · 1e-16 / 60 s ≈ 3e-10 km/s; measured 2.5e-9 km/s).
    h = 30.0
    fwd = _numpy_map(jpl, EPOCH, dt_days + h / 86400, ys[:, :3] + ys[:, 3:] * h / SE.time_s, SE)
    bwd = _numpy_map(jpl, EPOCH, dt_days - h / 86400, ys[:, :3] - ys[:, 3:] * h / SE.time_s, SE)
    assert np.max(np.abs(v - (fwd - bwd) / (2 * h))) < 1e-8
    # The dates: t = 0 at the epoch, then ts in the system's time unit.
    assert seg.metadata["START_TIME"].isot == "2027-01-01T00:00:00.000000"
    assert ep[-1].isot == tdb_iso(EPOCH, float(t[-1]) * SE.time_s)
    assert max(len(line) for line in p.read_text().splitlines()) <= 254  # long COMMENTs are wrapped
    # A Sun–Earth L1 halo: 1.2–1.8 million km from the Earth, all year.
    d = np.linalg.norm(r, axis=1)
    assert 1.2e6 < d.min() and d.max() < 1.8e6


def test_periodic_orbit_is_written_over_one_period(tmp_path, halo):
    _, _, r, _, ep = _read(jaxff.export_oem(halo, tmp_path / "p.oem", epoch=EPOCH, system=SE, samples=N))
    assert len(ep) == N
    span_s = (ep[-1] - ep[0]).sec
    assert abs(span_s - float(halo.period) * SE.time_s) < 1e-6


def test_formation_files_keep_the_designed_distances(tmp_path, halo):
    chief = jaxff.Chief.from_orbit(halo)
    offsets = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]) / SE.length_km  # 1 km, 2 km
    deps = np.asarray(halo.state0) + np.hstack([offsets, np.zeros((2, 3))])
    paths = jaxff.export_formation_oem(tmp_path, chief, deps, epoch=EPOCH, system=SE, samples=N)
    assert [p.name for p in paths] == ["chief.oem", "deputy_1.oem", "deputy_2.oem"]
    _, seg_c, rc, _, ep_c = _read(paths[0])
    ts = jnp.linspace(0.0, float(halo.period), N)
    tol = dict(ts=ts, rtol=1e-13, atol=1e-13)  # as export_formation_oem: the same trajectories
    syn_c = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, halo.state0, 0.0, float(halo.period), halo.mu, **tol).ys)
    for k, path in enumerate(paths[1:]):
        _, seg, rd, _, ep_d = _read(path)
        assert seg.metadata["OBJECT_NAME"] == f"DEPUTY {k + 1}"
        assert [e.isot for e in ep_d] == [e.isot for e in ep_c]
        syn_d = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, deps[k], 0.0, float(halo.period), halo.mu, **tol).ys)
        rho_km = np.linalg.norm(syn_d[:, :3] - syn_c[:, :3], axis=1) * SE.length_km
        # A rotation keeps the offset's length, up to rounding: the synodic states (~1, in
        # units of 1 AU) are quantised at 1.1e-16 AU = 1.7e-8 km, and each mapped position
        # sums terms of 1.5e8 km (the Sun–EMB barycentre from the Earth) to 1.5e-8 km.
        np.testing.assert_allclose(np.linalg.norm(rd - rc, axis=1), rho_km, rtol=0, atol=1e-7)
        assert abs(rho_km[0] - (k + 1)) < 1e-7


def test_ephemeris_orbit_is_written_from_its_own_samples(tmp_path, halo):
    """An EphemerisOrbit built from CR3BP patches mapped to the ICRF (its defects are not
    zero, but the export only samples it) rather than by `to_ephemeris` (~25 s)."""
    from jaxff.ephemeris import synodic_to_icrf

    L, T = SE.length_km, SE.time_s
    ts = np.linspace(0.0, 0.4, 5)  # 0.4 time units ≈ 23 d, 4 arcs
    ys = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, halo.state0, 0.0, 0.4, halo.mu, ts=jnp.asarray(ts)).ys)
    times_s = ts * T
    states = np.stack([np.asarray(synodic_to_icrf(EPOCH, y, SE, dt_days=s / 86400)) for y, s in zip(ys, times_s)])
    orbit = jaxff.EphemerisOrbit(
        epochs=jnp.asarray(EPOCH + times_s / 86400), states=jnp.asarray(states), defects=jnp.zeros((4, 2)),
        converged=jnp.asarray(True), iterations=jnp.asarray(0), residual=jnp.asarray(0.0),
        status=jnp.asarray(int(jaxff.Status.CONVERGED)), condition=jnp.asarray(1.0), times_s=jnp.asarray(times_s),
        epoch0=jnp.asarray(EPOCH), srp=None, mu=jnp.asarray(SE.mu), perigee_km=jnp.asarray(np.nan),
        perilune_km=jnp.asarray(np.nan), center="earth", bodies=("sun", "earth", "moon"), length_km=L, time_s=T,
        system_name=SE.name, patches_per_rev=4, n_revs=1,
    )  # fmt: skip
    p = jaxff.export_oem(orbit, tmp_path / "q.oem", samples=3)
    _, _, r, v, ep = _read(p)
    eps, st = orbit.sample(per_arc=3)
    assert np.array_equal(np.hstack([r, v]), np.asarray(st))  # the same samples, every digit
    got = np.array([(e.jd1 - EPOCH) + e.jd2 for e in ep])
    assert np.max(np.abs(got - (np.asarray(eps) - EPOCH))) * 86400 < 1e-4  # `sample`'s float64 JDs: 40 µs
    assert ep[3].isot == tdb_iso(EPOCH, float(times_s[1]))  # a patch, to the µs
    with pytest.raises(jaxff.JaxffInputError, match="own epochs"):
        jaxff.export_oem(orbit, tmp_path / "x.oem", epoch=EPOCH)
    bad = eqx.tree_at(lambda o: (o.converged, o.status), orbit, (jnp.asarray(False), jnp.asarray(1)))
    with pytest.warns(jaxff.JaxffWarning, match="did not converge"):
        jaxff.export_oem(bad, tmp_path / "y.oem", samples=3)


# -- refusals ------------------------------------------------------------------------------


def test_bad_input_is_refused(tmp_path, halo):
    epochs, states = _pair(5)
    f = tmp_path / "z.oem"
    E = jaxff.JaxffInputError
    nan = states.copy()
    nan[3, 4] = math.nan
    with pytest.raises(E, match="non-finite state.*row 3"):
        jaxff.export_oem((epochs, nan), f)
    with pytest.raises(E, match="increase strictly"):
        jaxff.export_oem((epochs[::-1], states), f)
    with pytest.raises(E, match="increase strictly"):  # 0.1 µs apart: one printed epoch
        jaxff.export_oem((np.array([EPOCH, EPOCH + 1e-7 / 86400 * 0.9]), states[:2]), f)
    with pytest.raises(E, match="frame must be one of"):
        jaxff.export_oem((epochs, states), f, frame="J2000X")
    with pytest.raises(E, match="center must be one of"):
        jaxff.export_oem((epochs, states), f, center="MARS")
    with pytest.raises(E, match="GCRF is geocentric"):
        jaxff.export_oem((epochs, states), f, frame="GCRF", center="MOON")
    with pytest.raises(E, match="needs epoch="):
        jaxff.export_oem(halo, f, system=SE)
    with pytest.raises(E, match="needs system="):
        jaxff.export_oem(halo, f, epoch=EPOCH)
    with pytest.raises(E, match="outside DE421"):
        jaxff.export_oem(halo, f, epoch=2480000.5, system=SE, samples=3)
    with pytest.raises(E, match="printable ASCII"):
        jaxff.export_oem((epochs, states), f, object_name="A\nB")
    with pytest.raises(E, match="digits must be <= 16"):
        jaxff.export_oem((epochs, states), f, digits=17)
    assert not f.exists()


@pytest.mark.ill_typed
def test_an_array_alone_is_refused(tmp_path):
    _, states = _pair(5)
    with pytest.raises(jaxff.JaxffInputError, match="must be a jaxff EphemerisOrbit"):
        jaxff.export_oem(states, tmp_path / "z.oem")


# -- the command -----------------------------------------------------------------------------


def test_cli_oem_needs_an_epoch_with_cr3bp(tmp_path, capsys):
    from jaxff._cli import main

    assert main(["design", "--oem", "--out", str(tmp_path / "o")]) == 2
    assert "--oem with --model cr3bp needs --epoch" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before any computation


@pytest.mark.slow
def test_cli_writes_one_oem_per_spacecraft(tmp_path):
    from jaxff._cli import main

    out = tmp_path / "d"
    args = ["design", "--oem", "--epoch", "2027-01-01", "--formation", "single", "--samples", "10", "--out", str(out)]
    assert main(args) == 0
    assert sorted(p.name for p in out.glob("*.oem")) == ["chief.oem", "deputy_1.oem"]
    _, seg, rc, _, _ = _read(out / "chief.oem")
    _, _, rd, _, _ = _read(out / "deputy_1.oem")
    # --epoch is UTC; the file is TDB = UTC + 69.184 s (TAI − UTC = 37 s in 2027, TT − TAI = 32.184 s).
    assert seg.metadata["START_TIME"].isot == "2027-01-01T00:01:09.184000"
    rho = np.linalg.norm(rd - rc, axis=1)
    band = json.loads((out / "results.json").read_text())["rho_band_km"]
    assert abs(rho[0] - 1.0) < 1e-9  # ρ = 1 km at t0, as designed
    # The file samples every ~4 h, the report's band 10 times a period: the file's band holds it.
    assert rho.min() <= band[0] + 1e-9 and rho.max() >= band[1] - 1e-9 and rho.max() < 1.01
    assert "chief.oem" in (out / "report.md").read_text()


def test_a_disturbed_chief_takes_its_model_epoch(tmp_path, halo):
    from jaxff.perturbations import DisturbedModel, disturbed_rhs

    dm = DisturbedModel(EPOCH + 0.25)
    chief = jaxff.Chief(halo.state0, halo.period, args=dm, vector_field=disturbed_rhs)
    paths = jaxff.export_formation_oem(tmp_path, chief, np.asarray(halo.state0)[None], system=SE, samples=N)
    _, seg, rc, _, ep = _read(paths[0])
    assert ep[0].isot == "2027-01-01T06:00:00.000000"  # t = 0 at the model's epoch_jd
    _, _, rd, _, _ = _read(paths[1])
    assert np.max(np.abs(rd - rc)) < 1e-7  # a deputy at the chief's state stays on it
    with pytest.raises(jaxff.JaxffInputError, match="needs system="):
        jaxff.export_formation_oem(tmp_path, chief, np.asarray(halo.state0)[None])
