"""Saving and loading results (issue 9): every savable type round-trips bit for bit, with
a version header; incompatible or foreign files are refused; writes are atomic."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import JaxffInputError, leo
from jaxff.formation import FormationDesign, FormationMetrics, FormationScan
from jaxff.formation._optimise import AlphaOptimisation
from jaxff.periodic import OrbitFamily, PeriodicOrbit

RNG = np.random.default_rng(7)


def _r(*shape):
    return jnp.asarray(RNG.standard_normal(shape))


# Persistence does not depend on how a result was computed: random float64 fields exercise
# every bit pattern class (signs, exponents, denormal-free); one real orbit is below.
SAMPLES = {
    "PeriodicOrbit": lambda: PeriodicOrbit(_r(6), _r(), _r(), jnp.asarray(True), jnp.asarray(7), _r(), "label", _r()),
    "OrbitFamily": lambda: OrbitFamily(_r(5, 6), _r(5), _r(), jnp.ones(5, bool), jnp.arange(5), _r(5), "natural"),
    "FormationDesign": lambda: FormationDesign(_r(4, 6), _r(4, 3), jnp.ones(4, bool), jnp.arange(4.0), _r(4)),
    "FormationScan": lambda: FormationScan(
        *(_r(3) if k < 2 else _r(2, 3) if k != 2 else _r() for k in range(10)), _r(2, 3, 6)
    ),
    "FormationMetrics": lambda: FormationMetrics(_r(5), _r(2, 5, 3), _r(2, 5), _r(2), _r(2), _r(2), _r(2), _r(2)),
    "AlphaOptimisation": lambda: AlphaOptimisation(
        1.8534, 0.0, 0.051, -1e-9, np.asarray(RNG.standard_normal((6, 3))), 6, True
    ),
    "LEODesign": lambda: leo.LEODesign(
        state0=_r(6),
        converged=jnp.asarray(True),
        iterations=jnp.asarray(2),
        residual=_r(),
        status=jnp.asarray(0, jnp.int32),
        condition=_r(),
        controllable_residual=_r(),
        singular_values=_r(3),
        rank=jnp.asarray(1),
    ),
    "RelativeTrajectory": lambda: leo.RelativeTrajectory(_r(9), _r(9, 6), _r(9, 6), "thesis"),
    "LEOKeepingResult": lambda: leo.LEOKeepingResult(_r(12), _r(12, 6), _r(3, 3), _r(3), _r()),
}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_round_trip_every_saved_type(name, tmp_path):
    obj = SAMPLES[name]()
    path = tmp_path / f"{name}.npz"
    jaxff.save(obj, path, model="test", mu=3.04e-6, tolerances=dict(rtol=1e-12))
    back = jaxff.load(path)
    assert type(back) is type(obj)
    for f in obj.__dataclass_fields__:
        a, b = getattr(obj, f), getattr(back, f)
        if isinstance(a, (str, bool, int, float)) or a is None:
            assert a == b, f
        else:
            a, b = np.asarray(a), np.asarray(b)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f  # bit for bit
    head = jaxff.load_metadata(path)
    assert head["jaxff_version"] == jaxff.__version__ and head["format_version"] == jaxff.FORMAT_VERSION
    assert head["metadata"] == dict(model="test", mu=3.04e-6, tolerances=dict(rtol=1e-12))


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
    with pytest.raises(JaxffInputError, match=r"file format 2 \(jaxff 9\.9\.9\); this jaxff reads format 1"):
        jaxff.load(tmp_path / "future.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(JaxffInputError, match="not a jaxff result file"):
        jaxff.load(tmp_path / "plain.npz")
    head["format_version"], head["type"] = jaxff.FORMAT_VERSION, "os.system"
    arrays["__jaxff__"] = np.array(json.dumps(head))
    np.savez(tmp_path / "evil.npz", **arrays)
    with pytest.raises(JaxffInputError, match="unknown result type"):
        jaxff.load(tmp_path / "evil.npz")
    with pytest.raises(JaxffInputError, match="cannot save"):
        jaxff.save(jaxff.SUN_EARTH_THESIS, tmp_path / "x.npz")
    with pytest.raises(JaxffInputError, match="JSON"):
        jaxff.save(SAMPLES["LEODesign"](), tmp_path / "y.npz", epoch=object())


def test_a_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    path = tmp_path / "r.npz"
    jaxff.save(SAMPLES["LEODesign"](), path)
    before = path.read_bytes()

    def boom(file, **arrays):
        with open(file, "wb") as f:
            f.write(b"half a file")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        jaxff.save(SAMPLES["LEODesign"](), path)
    assert path.read_bytes() == before  # the old result is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]  # no temporary left


_SCAN = """
import sys, jax; jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, jaxff
o = jaxff.correct_halo(jaxff.SUN_EARTH_THESIS.mu, jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0]), 1.53, fix="x")
s = jaxff.formation_scan(jaxff.Chief.from_orbit(o), 1.0 / 1.496e8, jnp.radians(jnp.arange(0., 181., 20.)), jnp.radians(jnp.arange(0., 181., 45.)),
                         chunk=1, n_samples=200, checkpoint=sys.argv[1], progress=False)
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
    )
    a = jaxff.load(out_a)
    for k in ("sigma", "sigma_req", "max_dev", "state0"):
        assert np.asarray(getattr(a, k)).tobytes() == np.asarray(getattr(b, k)).tobytes(), k
