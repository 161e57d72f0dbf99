"""Multi-process scans (issue 19, item 3): two local processes on JAX's distributed runtime
(gloo CPU collectives, a free port on localhost) run `formation_scan`, `formation_sweep`
and `jaxff scan`, and every field of what they return is bit for bit (np.array_equal on
the bytes) the one-process result computed here: the chunk → result map does not depend
on the process count, and the gather moves bytes. A rerun resumes from the per-process
checkpoints (`checkpoint/p<k>/`) without recomputing a chunk.

Each process has one CPU device (XLA_FLAGS removed), and the reference here runs on one
device, so both cut and compile the chunks alike."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KM = 1.0 / jaxff.SUN_EARTH_THESIS.length_km
GUESSES = (
    [0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0],
    [0.991841763696132, 0, -0.0015, 0, -0.0105, 0],
)
GRID = np.radians(np.linspace(0.0, 180.0, 7))  # 7 × 7 = 49 deputies
SCAN = dict(chunk=8, n_samples=50, method="linear")  # 7 chunks: 4 on process 0, 3 on process 1
SWEEP = dict(chunk=16, n_samples=40)  # per chief 3 ρ × 49 = 147 designs: 10 chunks, 20 in all
RHOS = np.array([1.0, 10.0, 100.0]) * KM
SCAN_FIELDS = ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "converged", "residual", "status", "state0")
SCAN_FIELDS += ("refined", "error_bound")
SWEEP_FIELDS = ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "converged", "residual", "status", "rhos")

WORKER = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jaxff
    a = json.loads(sys.argv[1])
    if a["P"] > 1:
        assert jaxff.initialize_distributed(a["coordinator"], a["P"], a["k"]) == (a["k"], a["P"])
    import jax.numpy as jnp, numpy as np
    # The test's chiefs, exactly (JSON floats round-trip), as Chief.from_orbit makes them.
    chiefs = [jaxff.Chief(jnp.array(s), jnp.array(p), args=jnp.array(mu)) for s, p, mu in a["chiefs"]]
    grid = np.array(a["grid"])
    scan = jaxff.formation_scan(chiefs[0], a["rho"], grid, grid, checkpoint=a["out"] + "/scan", **a["scan"])
    scan.save(a["out"] + f"/scan_{a['k']}.npz")
    if "sweep" in a:
        sweep = jaxff.formation_sweep(chiefs, a["rhos"], grid, grid, checkpoint=a["out"] + "/sweep", **a["sweep"])
        sweep.save(a["out"] + f"/sweep_{a['k']}.npz")
    """
)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _env():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # one CPU device per process
    env.update(PYTHONPATH=ROOT)
    if os.environ.get("JAXFF_TEST_CACHE"):  # the suite's cache, where it has one (tests/conftest.py)
        env.update(JAX_COMPILATION_CACHE_DIR=os.environ["JAXFF_TEST_CACHE"])
    return env


def _launch(commands, timeout=240):
    # Start every process, then wait for all (a process blocks in the gather until the others arrive).
    procs = [
        subprocess.Popen(c, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands
    ]
    try:
        outs = [p.communicate(timeout=timeout) for p in procs]
    finally:  # a process that failed leaves the others waiting in the gather
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    return [err for _, err in outs]


def _as_json(chiefs):
    return [[np.asarray(c.state0).tolist(), float(c.period), float(c.args)] for c in chiefs]


def _workers(tmp_path, chiefs, n_proc=2, grid=GRID, **task):
    script = tmp_path / "worker.py"
    script.write_text(WORKER)
    coordinator = f"localhost:{_port()}"
    args = dict(chiefs=_as_json(chiefs), grid=grid.tolist(), out=str(tmp_path), P=n_proc, coordinator=coordinator)
    args.update(task)
    return _launch([[sys.executable, str(script), json.dumps(dict(args, k=k))] for k in range(n_proc)])


def _equal(a, b, fields):
    for k in fields:
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None) == (y is None), k
        if x is not None:
            x, y = np.asarray(x), np.asarray(y)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k  # bit for bit


@pytest.fixture(scope="module")
def chiefs():
    return [jaxff.Chief.from_orbit(jaxff.correct_halo(MU, jnp.array(g), 1.53, fix="x")) for g in GUESSES]


def _chunk_files(folder):
    return {p.relative_to(folder).as_posix(): p.stat().st_mtime_ns for p in folder.rglob("chunk_*.npz")}


def test_importing_jaxff_starts_no_jax_backend():
    # jax.distributed.initialize must come before the backend starts: `import jaxff` (and its
    # command's module) may not start it, or initialize_distributed could not follow the import.
    code = "import jaxff, jaxff._cli; from jax._src import xla_bridge as xb; print(xb.backends_are_initialized())"
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr[-2000:]


def test_two_processes_scan_and_sweep_bit_for_bit_and_resume(tmp_path, chiefs):
    one = jax.local_devices()[:1]
    ref = jaxff.formation_scan(chiefs[0], KM, GRID, GRID, devices=one, **SCAN)
    ref_sweep = jaxff.formation_sweep(chiefs, RHOS, GRID, GRID, devices=one, **SWEEP)
    task = dict(rho=KM, scan=SCAN, rhos=RHOS.tolist(), sweep=SWEEP)
    _workers(tmp_path, chiefs, **task)
    for k in (0, 1):  # every process returns the whole scan and sweep
        _equal(jaxff.load(tmp_path / f"scan_{k}.npz"), ref, SCAN_FIELDS)
        _equal(jaxff.load(tmp_path / f"sweep_{k}.npz"), ref_sweep, SWEEP_FIELDS)
    # The sweep's entry [c, r] is the linear scan of chief c at ρ_r, bit for bit.
    other = jaxff.formation_scan(chiefs[1], RHOS[2], GRID, GRID, devices=one, **dict(SCAN, n_samples=40))
    for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "residual", "status"):
        assert np.asarray(getattr(other, k)).tobytes() == np.asarray(getattr(ref_sweep, k))[1, 2].tobytes(), k

    # Per-process checkpoints: chunk j in p<j mod 2>/, each folder its own key and lock.
    scan_files = _chunk_files(tmp_path / "scan")
    assert sorted(scan_files) == sorted(f"p{j % 2}/chunk_{j:06d}.npz" for j in range(7))
    assert (tmp_path / "scan" / "p0" / "key.json").exists() and (tmp_path / "scan" / "p1" / "key.json").exists()
    sweep_files = _chunk_files(tmp_path / "sweep")
    assert sorted(sweep_files) == sorted(f"p{g % 2}/chunk_{g:06d}.npz" for g in range(20))

    # A rerun resumes: nothing recomputed but the one chunk removed (by its owner, process 1).
    (tmp_path / "scan" / "p1" / "chunk_000003.npz").unlink()
    _workers(tmp_path, chiefs, **task)
    after = _chunk_files(tmp_path / "scan")
    assert sorted(after) == sorted(scan_files)
    assert [f for f in after if after[f] != scan_files[f]] == ["p1/chunk_000003.npz"]
    assert _chunk_files(tmp_path / "sweep") == sweep_files
    for k in (0, 1):
        _equal(jaxff.load(tmp_path / f"scan_{k}.npz"), ref, SCAN_FIELDS)
        _equal(jaxff.load(tmp_path / f"sweep_{k}.npz"), ref_sweep, SWEEP_FIELDS)


def test_jaxff_scan_on_two_processes_equals_one(tmp_path):
    from jaxff._cli import main

    args = ["scan", "--alpha-step-deg", "30", "--beta-step-deg", "45", "--samples", "100", "--chunk", "8"]
    args += ["--method", "linear"]
    assert main(args + ["--out", str(tmp_path / "one")]) == 0
    coordinator = f"localhost:{_port()}"
    launch = ["--coordinator", coordinator, "--num-processes", "2", "--out", str(tmp_path / "two")]
    errs = _launch([[sys.executable, "-m", "jaxff", *args, *launch, "--process-id", str(k)] for k in (0, 1)])
    assert "process 1 of 2 done" in errs[1] and "process 0 writes --out" in errs[1]
    a, b = np.load(tmp_path / "one" / "arrays.npz"), np.load(tmp_path / "two" / "arrays.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k
    assert sorted(os.listdir(tmp_path / "two" / "checkpoint")) == ["cli.json", "p0", "p1"]
    assert json.loads((tmp_path / "two" / "results.json").read_text())["n_points"] == 7 * 5


MISMATCH = textwrap.dedent(
    """
    import sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxff
    k = int(sys.argv[1])
    jaxff.initialize_distributed(sys.argv[2], 2, k)
    chief = jaxff.Chief(np.array([0.988863916985417, 0, 0.002283164826074, 0, 0.009797574474637, 0]), 3.06)
    try:  # process 1 asks for another ρ: refused in both, before anything is computed
        jaxff.formation_scan(chief, (1.0 + k) * 6.7e-9, [0.0], [0.0], method="linear", n_samples=20)
    except jaxff.JaxffInputError as e:
        print(e)
    """
)


def test_processes_given_different_scans_are_refused(tmp_path):
    script = tmp_path / "mismatch.py"
    script.write_text(MISMATCH)
    coordinator = f"localhost:{_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(k), coordinator], env=_env(), stdout=subprocess.PIPE, text=True
        )
        for k in (0, 1)
    ]
    try:
        outs = [p.communicate(timeout=240)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for out in outs:
        assert "process 1 was called with a different formation_scan than process 0" in out, out


def test_launch_flags_are_checked():
    from jaxff._cli import main

    base = ["scan", "--out", "/nonexistent/never-written"]
    assert main(base + ["--coordinator", "localhost:1234"]) == 2  # no --num-processes / --process-id
    assert main(base + ["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"]) == 2
    assert main(base + ["--coordinator", "localhost:1", "--num-processes", "2", "--process-id", "2"]) == 2
    with pytest.raises(jaxff.JaxffInputError, match="host:port"):
        jaxff.initialize_distributed("localhost", 2, 0)


@pytest.mark.slow  # ~45 s on 2 loaded cores: two Newton compilations
def test_two_processes_auto_scan_bit_for_bit(tmp_path, chiefs):
    # "auto" at 1 000 km refines every point: the Newton chunks are split over the processes,
    # the linear pass (its bound and seeds) is process 0's in both.
    kw = dict(chunk=4, n_samples=50, method="auto")
    grid = GRID[::2][:3]
    ref = jaxff.formation_scan(chiefs[0], 1000 * KM, grid, grid, devices=jax.local_devices()[:1], **kw)
    assert np.asarray(ref.refined).all()
    _workers(tmp_path, chiefs, grid=grid, rho=1000 * KM, scan=kw)
    for k in (0, 1):
        _equal(jaxff.load(tmp_path / f"scan_{k}.npz"), ref, SCAN_FIELDS)
