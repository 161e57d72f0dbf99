"""Saving and loading results (issue 9): every savable type round-trips bit for bit, with
a version header; incompatible or foreign files are refused; writes are atomic."""

import dataclasses
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import JaxffInputError, leo
from jaxff._io import register_result, registered_results
from jaxff.formation import FormationDesign, FormationMetrics, FormationScan, FormationSweep
from jaxff.formation._optimise import AlphaOptimisation
from jaxff.periodic import OrbitFamily, PeriodicOrbit

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

RNG = np.random.default_rng(7)


def _r(*shape):
    return jnp.asarray(RNG.standard_normal(shape))


def _i(*shape):
    return jnp.asarray(RNG.integers(0, 6, shape), jnp.int32)  # status codes are int32


def _make(cls, **given):
    """`cls(**given)`, dropping names the class does not have and filling its other
    fields: defaults where it has them, else a random float64 scalar (the result types
    gain and lose fields; persistence must not depend on which)."""
    kw = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name in given:
            kw[f.name] = given[f.name]
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            kw[f.name] = _i() if f.name in ("status", "iterations", "rank") else _r()
    return cls(**kw)


# Persistence does not depend on how a result was computed: random float64 fields exercise
# every bit pattern class (signs, exponents, denormal-free); one real orbit is below.
SAMPLES = {
    "PeriodicOrbit": lambda: _make(
        PeriodicOrbit,
        state0=_r(6),
        period=_r(),
        mu=_r(),
        converged=jnp.asarray(True),
        iterations=jnp.asarray(7),
        residual=_r(),
        status=_i(),
        condition=_r(),
        closure=_r(),
    ),
    "OrbitFamily": lambda: _make(
        OrbitFamily,
        state0=_r(5, 6),
        period=_r(5),
        mu=_r(),
        converged=jnp.ones(5, bool),
        iterations=jnp.arange(5),
        residual=_r(5),
        status=_i(5),
        condition=_r(5),
        closure=_r(5),
        method="natural",
    ),
    "FamilyContinuation": lambda: _make(
        jaxff.FamilyContinuation,
        state0=_r(5, 6),
        period=_r(5),
        mu=_r(),
        converged=jnp.ones(5, bool),
        iterations=jnp.arange(5),
        residual=_r(5),
        status=_i(5),
        condition=_r(5),
        closure=_r(5),
        jacobi=_r(5),
        stability=_r(5, 3) + 1j * _r(5, 3),
        closest_approach=_r(5, 2),
        closest_approach_km=_r(5, 2),
        steps=_r(5),
        rejected=jnp.asarray(3),
        stop_reason="collision",
        kind="halo-free",
        parameter="arclength",
    ),
    "FormationDesign": lambda: _make(
        FormationDesign,
        state0=_r(4, 6),
        offset=_r(4, 3),
        converged=jnp.ones(4, bool),
        iterations=jnp.arange(4.0),
        residual=_r(4),
        status=_i(4),
        condition=_r(4),
    ),
    "FormationScan": lambda: _make(
        FormationScan,
        alphas=_r(3),
        betas=_r(2),
        rho=_r(),
        **{k: _r(2, 3) for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "residual", "condition")},
        converged=jnp.ones((2, 3), bool),
        status=_i(2, 3),
        state0=_r(2, 3, 6),
    ),
    "FormationSweep": lambda: _make(
        FormationSweep,
        rhos=_r(2),
        alphas=_r(3),
        betas=_r(2),
        **{k: _r(1, 2, 2, 3) for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "residual")},
        converged=jnp.ones((1, 2, 2, 3), bool),
        status=_i(1, 2, 2, 3),
    ),
    "FormationMetrics": lambda: _make(
        FormationMetrics,
        ts=_r(5),
        relative=_r(2, 5, 3),
        rho=_r(2, 5),
        **{k: _r(2) for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max")},
    ),
    "AlphaOptimisation": lambda: _make(
        AlphaOptimisation,
        alpha=1.8534,
        beta=0.0,
        value=0.051,
        gradient=-1e-9,
        history=np.asarray(RNG.standard_normal((6, 3))),
        steps=6,
        converged=True,
    ),
    "LEODesign": lambda: _make(
        leo.LEODesign,
        state0=_r(6),
        converged=jnp.asarray(True),
        iterations=jnp.asarray(2),
        residual=_r(),
        controllable_residual=_r(),
        singular_values=_r(3),
        rank=jnp.asarray(1),
        status=_i(),
        condition=_r(),
    ),
    "RelativeTrajectory": lambda: _make(
        leo.RelativeTrajectory, ts=_r(9), states=_r(9, 6), chief=_r(9, 6), model="thesis"
    ),
    "LEOKeepingResult": lambda: _make(
        leo.LEOKeepingResult, ts=_r(12), states=_r(12, 6), dv=_r(3, 3), dv_norm=_r(3), total_dv=_r()
    ),
    "HaloKeepingResult": lambda: _make(
        jaxff.perturbations.HaloKeepingResult,
        times=_r(3),
        dv=_r(3, 3),
        dv_ms=_r(3),
        states=_r(3, 6),
        crossing_times=_r(3),
        ts=_r(20),
        ys=_r(20, 6),
        converged=jnp.ones(3, bool),
        iterations=_i(3),
        residual=_r(3),
        status=_i(3),
        condition=_r(3),
    ),
    "ShootingSolution": lambda: _make(
        jaxff.ShootingSolution,
        states=_r(4, 6),
        times=_r(4),
        defects=_r(3, 2),
        defect_vectors=_r(3, 6),
        worst_arc=_i(),
        periodicity=_r(6),
        converged=jnp.asarray(False),
    ),
    "EphemerisOrbit": lambda: _make(
        jaxff.EphemerisOrbit,
        epochs=_r(4),
        states=_r(4, 6),
        defects=_r(3, 2),
        converged=jnp.asarray(False),
        times_s=_r(4),
        epoch0=_r(),
        srp=jaxff.perturbations.SRP(area_m2=_r() ** 2 + 1.0),
        mu=_r(),
        perigee_km=_r(),
        perilune_km=_r(),
        center="moon",
        bodies=("sun", "earth", "moon", "jupiter"),
        length_km=1.5e8,
        time_s=5e6,
        system_name="test",
        patches_per_rev=8,
        n_revs=3,
        solves=("direct: sun+earth+moon: CONVERGED after 3 iterations",),
    ),
    "StationKeepingMC": lambda: _make(
        jaxff.StationKeepingMC,
        burn_times=_r(4),
        dv=_r(2, 4, 3),
        dv_commanded=_r(2, 4, 3),
        dv_total=_r(2),
        dv_per_year=_r(2),
        check_times=_r(5),
        deviation=_r(2, 5),
        max_deviation=_r(2),
        bound_km=_r(),
        initial_states=_r(2, 6),
        states=_r(2, 4, 6),
        converged=jnp.ones(2, bool),
        iterations=_i(2),
        residual=_r(2),
        status=_i(2),
        condition=_r(2),
    ),
    "QuasiHaloTorus": lambda: _make(
        jaxff.QuasiHaloTorus,
        circle=_r(7, 6),
        relative=_r(7, 6),
        theta=_r(7),
        chief_state=_r(6),
        converged=jnp.asarray(True),
        iterations=jnp.asarray(2),
        status=_i(),
    ),
    "FormationKeeping": lambda: _make(
        jaxff.FormationKeeping,
        burn_states=_r(2, 3, 6),
        burn_dv=_r(2, 3, 3),
        converged=jnp.ones(2, bool),
        held=jnp.ones(2, bool),
        status=_i(2),
    ),
    "SRP": lambda: jaxff.perturbations.SRP(area_m2=jnp.asarray(12.5), mass_kg=jnp.asarray(900.0)),
}


def test_every_registered_type_is_sampled():
    # A newly registered result type must get a round-trip sample here.
    assert sorted(n.rsplit(".", 1)[1] for n in registered_results() if n.startswith("jaxff.")) == sorted(SAMPLES)


def _same(a, b, name):
    if isinstance(a, (str, bool, int, float, tuple)) or a is None:
        assert type(a) is type(b) and a == b, name
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), name
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{name}.{f.name}")
    else:
        assert isinstance(b, jax.Array), f"{name}: {type(b).__name__} after load, not a jax Array"
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name  # bit for bit


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_round_trip_every_saved_type(name, tmp_path):
    obj = SAMPLES[name]()
    path = tmp_path / f"{name}.npz"
    jaxff.save(obj, path, model="test", mu=3.04e-6, tolerances=dict(rtol=1e-12))
    back = jaxff.load(path)
    assert type(back) is type(obj)
    _same(obj, back, name)
    head = jaxff.load_metadata(path)
    assert head["jaxff_version"] == jaxff.__version__ and head["format_version"] == jaxff.FORMAT_VERSION
    assert head["metadata"] == dict(model="test", mu=3.04e-6, tolerances=dict(rtol=1e-12))


class _Unregistered(eqx.Module):
    x: jax.Array


class _Nested(eqx.Module):
    orbit: PeriodicOrbit
    design: leo.LEODesign | None
    label: str = eqx.field(static=True, default="n")


@pytest.fixture
def nested_registered():
    # Registered for the tests that need it only: the registry is process-wide, and the
    # savable-types list in jaxff's messages (docs/invalid_inputs.md) must not see it.
    import jaxff._io as io

    register_result(_Nested)
    yield
    io._REGISTRY.pop(io.result_name(_Nested))


def test_nested_results_round_trip_and_stack(tmp_path, nested_registered):
    # A result holding registered results (e.g. a design holding its chief orbit), and a
    # stacked (vmapped) result with int32 status arrays: both come back bit for bit.
    nested = _Nested(SAMPLES["PeriodicOrbit"](), None)
    jaxff.save(nested, tmp_path / "n.npz")
    _same(nested, jaxff.load(tmp_path / "n.npz"), "nested")
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *(SAMPLES["PeriodicOrbit"]() for _ in range(3)))
    jaxff.save(stacked, tmp_path / "s.npz")
    back = jaxff.load(tmp_path / "s.npz")
    _same(stacked, back, "stacked")
    assert back.status.dtype == jnp.int32 and back.status.shape == (3,)


def test_unregistered_types_are_refused_with_the_savable_list(tmp_path, nested_registered):
    with pytest.raises(JaxffInputError, match=r"_Unregistered: it is not a registered result type.*PeriodicOrbit"):
        jaxff.save(_Unregistered(jnp.zeros(2)), tmp_path / "u.npz")
    with pytest.raises(JaxffInputError, match=r"field 'orbit' holding a _Unregistered"):
        jaxff.save(_Nested(_Unregistered(jnp.zeros(2)), None), tmp_path / "u.npz")
    with pytest.raises(JaxffInputError, match="cannot save field 'design' of type list"):
        jaxff.save(_Nested(SAMPLES["PeriodicOrbit"](), [1.0]), tmp_path / "u.npz")
    with pytest.raises(JaxffInputError, match="already registered"):
        register_result(type("PeriodicOrbit", (eqx.Module,), {"__module__": "jaxff.periodic._x"}))
    assert not list(tmp_path.iterdir())


def test_real_orbit_round_trip_keeps_status_and_condition(tmp_path):
    guess = jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])
    o = jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, guess, 1.53, fix="x")
    jaxff.save(o, tmp_path / "o.npz", model="cr3bp", mu=float(o.mu))
    back = jaxff.load(tmp_path / "o.npz")
    assert np.asarray(back.state0).tobytes() == np.asarray(o.state0).tobytes()
    assert int(back.status) == int(o.status) == jaxff.Status.CONVERGED and float(back.condition) == float(o.condition)
    scan_path = tmp_path / "scan.npz"
    SAMPLES["FormationScan"]().save(scan_path)
    assert isinstance(FormationScan.load(scan_path), FormationScan)
    with pytest.raises(JaxffInputError, match="not a FormationScan"):
        FormationScan.load(tmp_path / "o.npz")


def test_incompatible_or_foreign_files_are_refused(tmp_path):
    path = tmp_path / "d.npz"
    jaxff.save(SAMPLES["LEODesign"](), path)
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    head = json.loads(str(arrays["__jaxff__"]))
    head["format_version"] = jaxff.FORMAT_VERSION + 1
    head["jaxff_version"] = "9.9.9"
    arrays["__jaxff__"] = np.array(json.dumps(head))
    np.savez(tmp_path / "future.npz", **arrays)
    v = jaxff.FORMAT_VERSION
    with pytest.raises(
        JaxffInputError, match=rf"file format {v + 1} \(jaxff 9\.9\.9\); this jaxff reads format {v} only"
    ):
        jaxff.load(tmp_path / "future.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(JaxffInputError, match="not a jaxff result file"):
        jaxff.load(tmp_path / "plain.npz")
    head["format_version"], head["type"] = jaxff.FORMAT_VERSION, "os.system"
    arrays["__jaxff__"] = np.array(json.dumps(head))
    np.savez(tmp_path / "evil.npz", **arrays)
    with pytest.raises(JaxffInputError, match="unknown result type 'os.system' \\(not registered\\)"):
        jaxff.load(tmp_path / "evil.npz")
    head["type"] = "jaxff.leo.LEODesign"
    arrays["__jaxff__"], arrays["extra"] = np.array(json.dumps(head)), np.zeros(2)
    np.savez(tmp_path / "extra.npz", **arrays)
    with pytest.raises(JaxffInputError, match=r"holds fields \['extra'\] that LEODesign does not have"):
        jaxff.load(tmp_path / "extra.npz")
    del arrays["extra"], arrays["state0"]
    np.savez(tmp_path / "short.npz", **arrays)
    with pytest.raises(JaxffInputError, match="lacks the field 'state0' of LEODesign"):
        jaxff.load(tmp_path / "short.npz")
    with pytest.raises(JaxffInputError, match="cannot save"):
        jaxff.save(jaxff.SUN_EARTH_THESIS, tmp_path / "x.npz")
    with pytest.raises(JaxffInputError, match="JSON"):
        jaxff.save(SAMPLES["LEODesign"](), tmp_path / "y.npz", epoch=object())


def test_a_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    # A full disk part-way through the write (os.write fails after the first bytes).
    import errno
    import os

    path = tmp_path / "r.npz"
    jaxff.save(SAMPLES["LEODesign"](), path)
    before = path.read_bytes()
    real_write, calls = os.write, []

    def full_disk(fd, data):
        calls.append(len(data))
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", full_disk)
    with pytest.raises(OSError, match="No space left"):
        jaxff.save(SAMPLES["LEODesign"](), path)
    assert len(calls) >= 3  # it failed part-way, after bytes were written
    assert path.read_bytes() == before  # the old result is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]  # no temporary left


_SCAN = """
import sys, jax; jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, jaxff
o = jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]), 1.53, fix="x")
s = jaxff.formation_scan(jaxff.Chief.from_orbit(o), 1.0 / 1.496e8, jnp.radians(jnp.arange(0., 181., 20.)), jnp.radians(jnp.arange(0., 181., 45.)),
                         chunk=1, n_samples=200, checkpoint=sys.argv[1], progress=False, method="newton")
jaxff.save(s, sys.argv[2])
"""


def test_scan_killed_with_sigkill_loses_no_finished_chunk(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    ckpt, out_a = tmp_path / "ckpt", tmp_path / "a.npz"
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCAN, str(ckpt), str(out_a)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if ckpt.is_dir() and len(list(ckpt.glob("chunk_??????.npz"))) >= 4:
            proc.send_signal(signal.SIGKILL)  # no clean-up of any kind
            break
        time.sleep(0.005)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()[-2000:]
    done = sorted(ckpt.glob("chunk_??????.npz"))
    assert 4 <= len(done) < 50 and not out_a.exists()
    for p in done:  # every chunk on disk is complete and readable
        with np.load(p) as d:
            assert d["sigma"].shape == (1,)
    r = subprocess.run(
        [sys.executable, "-c", _SCAN, str(ckpt), str(out_a)], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-2000:]
    # The uninterrupted reference, computed in this process by the same code.
    o = jaxff.correct_halo(
        jaxff.SUN_EARTH_THESIS.mu,
        jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]),
        1.53,
        fix="x",
    )
    b = jaxff.formation_scan(
        jaxff.Chief.from_orbit(o),
        1.0 / 1.496e8,
        jnp.radians(jnp.arange(0.0, 181.0, 20.0)),
        jnp.radians(jnp.arange(0.0, 181.0, 45.0)),
        chunk=1,
        n_samples=200,
        progress=False,
        method="newton",
    )
    a = jaxff.load(out_a)
    for k in ("sigma", "sigma_req", "max_dev", "state0"):
        assert np.asarray(getattr(a, k)).tobytes() == np.asarray(getattr(b, k)).tobytes(), k


# ----------------------------------------------------------- issue 22: items 11, 14, 18, 19


def _round_trips(path, objs):
    back = jaxff.load(path)
    assert any(np.asarray(back.ys).tobytes() == np.asarray(o.ys).tobytes() for o in objs)


def test_two_threads_saving_one_path_never_leave_an_unreadable_file(tmp_path):
    # Before: the temporary name was unique per PID only, so two threads shared it and
    # left an unreadable file (or lost the rename) in about half the rounds.
    import threading

    path = tmp_path / "r.npz"
    objs = [SAMPLES["HaloKeepingResult"]() for _ in range(2)]
    errors = []
    for _ in range(15):
        barrier = threading.Barrier(2)

        def work(o):
            try:
                barrier.wait(5)
                for _ in range(3):
                    jaxff.save(o, path)
            except Exception as e:  # noqa: BLE001  reported below
                errors.append(repr(e))

        threads = [threading.Thread(target=work, args=(o,)) for o in objs]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert not errors, errors
        _round_trips(path, objs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]  # no temporaries left


_SAVER = """
import sys, jax
jax.config.update("jax_enable_x64", True)
import numpy as np, jaxff

o = jaxff.periodic.PeriodicOrbit.__new__(jaxff.periodic.PeriodicOrbit)
value = float(sys.argv[2])
for f in ("state0", "period", "mu", "residual", "condition", "closure"):
    object.__setattr__(o, f, np.full((6,) if f == "state0" else (), value))
for f in ("converged", "iterations", "status"):
    object.__setattr__(o, f, np.asarray(0, np.int32) if f != "converged" else np.asarray(True))
print("ready", flush=True)
sys.stdin.readline()
for _ in range(40):
    jaxff.save(o, sys.argv[1])
"""


def test_two_processes_saving_one_path_while_a_third_reads(tmp_path):
    # Two processes save different results to one path while this one reads it: every
    # read gets one of them whole (a rename is atomic), never a mixture.
    import os
    import subprocess
    import sys

    path = tmp_path / "r.npz"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _SAVER, str(path), v],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        for v in ("1.5", "2.5")
    ]
    for p in procs:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    reads = 0
    while any(p.poll() is None for p in procs):
        if path.exists():
            back = jaxff.load(path)
            assert float(back.state0[0]) in (1.5, 2.5) and float(back.period) == float(back.state0[0])
            reads += 1
    assert all(p.wait(60) == 0 for p in procs)
    assert float(jaxff.load(path).state0[0]) in (1.5, 2.5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]


def test_saves_are_durable_and_a_failed_rename_keeps_the_old_file(tmp_path, monkeypatch):
    import os

    path = tmp_path / "r.npz"
    real_fsync, synced = os.fsync, []
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd))[1])
    jaxff.save(SAMPLES["LEODesign"](), path)
    assert len(synced) >= 2  # the file, then its folder (so the rename survives a power loss)
    assert (path.stat().st_mode & 0o777) == 0o666 & ~_umask()  # not mkstemp's 0o600
    before = path.read_bytes()

    def no_rename(src, dst):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "replace", no_rename)
    with pytest.raises(OSError, match="Input/output error"):
        jaxff.save(SAMPLES["LEODesign"](), path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]


def _umask():
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_save_never_writes_through_a_symlink(tmp_path):
    notes = tmp_path / "notes.md"
    notes.write_text("my notes\n")
    link, dangling = tmp_path / "r.npz", tmp_path / "d.npz"
    link.symlink_to(notes)
    dangling.symlink_to(tmp_path / "nowhere" / "x")
    for p in (link, dangling):
        jaxff.save(SAMPLES["LEODesign"](), p)
        assert not p.is_symlink() and isinstance(jaxff.load(p), leo.LEODesign)
    assert notes.read_text() == "my notes\n" and not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize("n_bytes", [244, 250, 255])
def test_save_to_a_name_at_the_name_limit(tmp_path, n_bytes):
    # Before: the temporary's suffix (.tmp-<pid>.npz) pushed a 244–255-byte name past
    # NAME_MAX: "File name too long". Multi-byte characters are cut whole.
    for stem in ("r" * (n_bytes - 4), "é" * ((n_bytes - 4) // 2) + "r" * ((n_bytes - 4) % 2)):
        path = tmp_path / f"{stem}.npz"
        assert len(path.name.encode()) == n_bytes
        obj = SAMPLES["OrbitFamily"]()
        jaxff.save(obj, path)
        _same(obj, jaxff.load(path), "long name")
    with pytest.raises(JaxffInputError, match="its name is 256 bytes, the file system allows 255"):
        jaxff.save(SAMPLES["OrbitFamily"](), tmp_path / ("r" * 252 + ".npz"))
    with pytest.raises(JaxffInputError, match="does not exist"):
        jaxff.save(SAMPLES["OrbitFamily"](), tmp_path / "no" / "r.npz")
    with pytest.raises(JaxffInputError, match="it is a folder"):
        jaxff.save(SAMPLES["OrbitFamily"](), tmp_path)


def _arrays(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def test_load_of_a_damaged_file_is_a_clear_error(tmp_path):
    # Before: BadZipFile, EOFError, KeyError, AttributeError, … from deep inside NumPy.
    good = tmp_path / "good.npz"
    jaxff.save(SAMPLES["PeriodicOrbit"](), good)
    raw = good.read_bytes()
    cases = {}
    for frac in (0.0, 0.1, 0.5, 0.9, 0.999):  # truncated: a full disk, a copy cut short
        cases[f"cut{frac}"] = raw[: int(len(raw) * frac)]
    data = bytearray(raw)  # one byte of state0 flipped: bad CRC
    at = raw.index(np.asarray(_arrays(good)["state0"]).tobytes()) + 5
    data[at] ^= 0x01
    cases["crc"] = bytes(data)
    for name, content in cases.items():
        (tmp_path / f"{name}.npz").write_bytes(content)
    head = json.loads(str(_arrays(good)["__jaxff__"]))
    for name, header in {
        "not_json": np.array("{not json"),
        "list": np.array(json.dumps([1, 2])),
        "number": np.array(3.0),
        "static_list": np.array(json.dumps(dict(head, static=[1]))),
        "no_modules": np.array(json.dumps({k: v for k, v in head.items() if k != "modules"})),
        "bad_module": np.array(json.dumps(dict(head, modules={"x": [1]}))),
    }.items():
        np.savez(tmp_path / f"{name}.npz", **dict(_arrays(good), __jaxff__=header))
    np.save(tmp_path / "single.npy", np.zeros(3))
    for p in sorted(tmp_path.iterdir()):
        if p.name == "good.npz":
            continue
        with pytest.raises(JaxffInputError, match=r"cannot read|malformed|not a jaxff|holds fields|unknown result"):
            jaxff.load(p)
        if p.suffix == ".npz" and not p.name.startswith(("cut", "crc")):
            continue
        with pytest.raises(JaxffInputError):
            jaxff.load_metadata(p) if p.name != "crc.npz" else jaxff.load(p)
    with pytest.raises(JaxffInputError, match="cannot read"):
        jaxff.load(tmp_path / "missing.npz")
    with pytest.raises(JaxffInputError, match="cannot read"):
        jaxff.load(tmp_path)


def test_load_checks_dtypes_and_shapes_against_the_type(tmp_path):
    def edited(name, obj, **change):
        path = tmp_path / f"{name}.npz"
        jaxff.save(obj, path)
        arrays = _arrays(path)
        head = json.loads(str(arrays["__jaxff__"]))
        for k, v in change.items():
            if k == "type":
                head["type"] = v
            else:
                arrays[k] = v
        arrays["__jaxff__"] = np.array(json.dumps(head))
        np.savez(path, **arrays)
        return path

    orbit, family, design = SAMPLES["PeriodicOrbit"](), SAMPLES["OrbitFamily"](), SAMPLES["LEODesign"]()
    bad = {
        "float32 state0": (edited("a", orbit, state0=np.asarray(orbit.state0, np.float32)), "'state0' is float32"),
        "float16 residual": (edited("b", design, residual=np.float16(1)), "'residual' is float16"),
        "state0 (5,)": (
            edited("c", design, state0=np.zeros(5)),
            r"'state0' has shape \(5,\), its type says \(\*batch 6\)",
        ),
        "status as float": (edited("d", family, status=np.zeros(5)), "'status' is float64, its type says Int"),
        "n mismatch": (edited("e", family, period=np.zeros(4)), "n = 4, another field has n = 5"),
        "batch mismatch": (
            edited("f", design, residual=np.zeros(2)),
            r"batch = \(2,\), another field has batch = \(\)",
        ),
        "type changed": (
            edited("g", orbit, type="jaxff.periodic.OrbitFamily"),
            r"'state0' has shape \(6,\), its type says \(n 6\)",
        ),
        "another type's fields": (edited("h", design, type="jaxff.periodic.PeriodicOrbit"), "lacks the field 'period'"),
    }
    for what, (path, message) in bad.items():
        with pytest.raises(JaxffInputError, match=message):
            jaxff.load(path)
            pytest.fail(f"{what}: loaded")
    # Stacked (vmapped) results keep loading: leading dimensions are a batch.
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *(SAMPLES["LEODesign"]() for _ in range(2)))
    jaxff.save(stacked, tmp_path / "s.npz")
    _same(stacked, jaxff.load(tmp_path / "s.npz"), "stacked")


class _UserResult(eqx.Module):
    x: jax.Array  # a user's own type may hold float32


def test_save_refuses_what_load_would_refuse(tmp_path):
    import jaxff._io as io

    orbit = SAMPLES["PeriodicOrbit"]()
    narrow = eqx.tree_at(lambda o: o.state0, orbit, jnp.asarray(orbit.state0, jnp.float32))  # no __init__
    with pytest.raises(JaxffInputError, match="cannot save: field 'state0' is float32; jaxff results are float64"):
        jaxff.save(narrow, tmp_path / "n.npz")
    design = SAMPLES["LEODesign"]()
    with pytest.raises(JaxffInputError, match=r"'singular_values' has shape \(2,\), its type says \(\*batch 3\)"):
        jaxff.save(eqx.tree_at(lambda o: o.singular_values, design, jnp.zeros(2)), tmp_path / "n.npz")
    assert not list(tmp_path.iterdir())
    register_result(_UserResult)
    try:
        jaxff.save(_UserResult(np.arange(3, dtype=np.float32)), tmp_path / "u.npz")
        assert jaxff.load(tmp_path / "u.npz").x.dtype == jnp.float32
    finally:
        io._REGISTRY.pop(io.result_name(_UserResult))
