"""Checkpoints of `formation_scan` (issue 22, items 1, 12, 13 last bullet, 14, 18): a
resume reuses only chunks of the same scan (the full key, per chunk), one writer at a
time (a lock, tried from a second process), damaged files are named and recomputed,
leftover temporaries are removed, symlinks are replaced, never written through.

The scans are linear (`method="linear"`: one compiled chunk, fast) on a small grid; the
checkpoint logic does not depend on the method, which is itself part of the key."""

import os
import shutil
import signal
import subprocess
import sys
import threading

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff
from jaxff import JaxffInputError, JaxffWarning

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

RHO = 1.0 / jaxff.SUN_EARTH_THESIS.length_km  # 1 km
ALPHAS, BETAS = np.radians([0.0, 60.0, 120.0, 180.0]), np.radians([0.0, 90.0])
KW = dict(chunk=3, n_samples=60, progress=False, method="linear")  # 8 points: chunks of 3, 3, 2
FIELDS = ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "state0", "residual", "status")


@pytest.fixture(scope="module")
def chief():
    guess = jnp.array([0.991841763696132, 0, -0.001871684394736, 0, -0.011750780966904, 0])
    return jaxff.Chief.from_orbit(jaxff.correct_halo(MU, guess, 1.53, fix="x"))


@pytest.fixture(scope="module")
def reference(chief):
    return jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, **KW)  # no checkpoint


def _key_file(folder):
    # The folder's key file: key.json (grid.npy before issue 22, so that the tests can
    # be run against that code to show its failures).
    return (
        folder / "key.json"
        if (folder / "key.json").exists() or not (folder / "grid.npy").exists()
        else folder / "grid.npy"
    )


def _same(a, b):
    for k in FIELDS:
        assert np.asarray(getattr(a, k)).tobytes() == np.asarray(getattr(b, k)).tobytes(), k


def _cr3bp_again(t, y, mu):
    # The same dynamics under another name: a different vector field to the key.
    return jaxff.cr3bp_rhs(t, y, mu)


# ------------------------------------------------------------------- item 1: the key


def test_resume_after_the_key_file_is_lost_refuses_another_rho(chief, reference, tmp_path):
    # Issue repro: scan A at ρ = 1 km, copy it, delete the folder's key file, resume at
    # ρ = 2 km. Before: every statistic was the ρ = 1 scan's, bit for bit.
    a, g = tmp_path / "A", tmp_path / "G"
    _same(jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=a, **KW), reference)
    shutil.copytree(a, g)
    for name in ("key.json", "grid.npy"):  # grid.npy: the key file of jaxff before issue 22
        (g / name).unlink(missing_ok=True)
    with pytest.raises(JaxffInputError, match=r"holds a different scan: chunk_000000\.npz differs in .*rho"):
        jaxff.formation_scan(chief, 2 * RHO, ALPHAS, BETAS, checkpoint=g, **KW)
    # With the key file kept, the folder's key refuses it first.
    with pytest.raises(JaxffInputError, match=r"key\.json differs in .*rho"):
        jaxff.formation_scan(chief, 2 * RHO, ALPHAS, BETAS, checkpoint=a, **KW)


def test_one_copied_chunk_of_another_scan_is_refused(chief, tmp_path):
    # Before: a single copied chunk mixed 3 of the 8 points silently.
    a, b = tmp_path / "a", tmp_path / "b"
    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=a, **KW)
    jaxff.formation_scan(chief, 2 * RHO, ALPHAS, BETAS, checkpoint=b, **KW)
    shutil.copy(a / "chunk_000001.npz", b / "chunk_000001.npz")
    with pytest.raises(JaxffInputError, match=r"chunk_000001\.npz differs in .*rho"):
        jaxff.formation_scan(chief, 2 * RHO, ALPHAS, BETAS, checkpoint=b, **KW)
    # A chunk of this scan renamed to another index is refused too.
    shutil.copy(a / "chunk_000000.npz", a / "chunk_000002.npz")
    with pytest.raises(JaxffInputError, match="is chunk 0 of this scan, stored as chunk 2"):
        jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=a, **KW)


def test_another_model_resumed_on_a_cr3bp_folder_is_refused(chief, tmp_path):
    # Issue repro through the API: a disturbed-model scan resumed on a CR3BP scan's folder
    # returned the CR3BP result (the key left out the vector field and its arguments).
    from jaxff.perturbations import DisturbedModel, disturbed_rhs

    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    disturbed = jaxff.Chief(chief.state0, chief.period, args=DisturbedModel(2458271.0), vector_field=disturbed_rhs)
    with pytest.raises(
        JaxffInputError,
        match=r"differs in args, vector_field \('jaxff\._cr3bp\.cr3bp_rhs' there, "
        r"'jaxff\.perturbations\._disturbed\.disturbed_rhs' here\), vector_field_code;",
    ):
        jaxff.formation_scan(disturbed, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    same_dynamics = jaxff.Chief(chief.state0, chief.period, args=chief.args, vector_field=_cr3bp_again)
    with pytest.raises(JaxffInputError, match=r"differs in vector_field \(.*'test_checkpoint\._cr3bp_again' here\)"):
        jaxff.formation_scan(same_dynamics, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    with pytest.raises(JaxffInputError, match=r"differs in integrator\.rtol \(1e-13 there, 1e-12 here\)"):
        jaxff.formation_scan(
            chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, integrator=jaxff.Integrator(rtol=1e-12), **KW
        )


def _variants(chief):
    base = dict(
        chief=chief,
        rho=RHO,
        alphas=ALPHAS,
        betas=BETAS,
        n_samples=60,
        chunk=3,
        tol=1e-13,
        max_iter=30,
        integrator=jaxff.Integrator(),
        method="linear",
    )
    ulp = lambda x: np.nextafter(x, np.inf)  # noqa: E731  one ulp up
    ch = lambda **kw: jaxff.Chief(  # noqa: E731
        kw.get("state0", chief.state0),
        kw.get("period", chief.period),
        args=kw.get("args", chief.args),
        vector_field=kw.get("vector_field", chief.vector_field),
        integrator=kw.get("integrator", chief.integrator),
    )
    return (
        base,
        {
            "rho": dict(rho=ulp(RHO)),
            "alphas": dict(alphas=np.concatenate([ALPHAS[:-1], ulp(ALPHAS[-1:])])),
            "betas": dict(betas=BETAS[::-1]),
            "n_samples": dict(n_samples=61),
            "chunk": dict(chunk=4),
            "tol": dict(tol=1e-12),
            "max_iter": dict(max_iter=31),
            "integrator": dict(integrator=jaxff.Integrator(max_steps=1000)),
            "method": dict(method="newton"),
            "chief": dict(chief=ch(state0=chief.state0.at[0].set(ulp(float(chief.state0[0]))))),
            "chief_integrator": dict(chief=ch(integrator=jaxff.Integrator(steps=120))),
            "args": dict(chief=ch(args=jnp.asarray(ulp(MU)))),
            "vector_field": dict(chief=ch(vector_field=_cr3bp_again)),
        },
        ch,
    )


def _scaled(e):
    return lambda t, y, a: jaxff.cr3bp_rhs(t, y, a) * e  # a closure: `e` is captured


def test_the_key_holds_every_setting_of_the_scan(chief, monkeypatch):
    from jaxff.formation._scan import checkpoint_key

    base, variants, ch = _variants(chief)
    key = checkpoint_key(**base)
    assert key == checkpoint_key(**base)  # deterministic
    for name, change in variants.items():
        other = checkpoint_key(**dict(base, **change))
        changed = sorted(k for k in key if key[k] != other[k])
        assert changed == ([name, "vector_field_code"] if name == "vector_field" else [name]), name
    # Two closures that differ only in a captured constant; equal ones give equal keys.
    one, two = (checkpoint_key(**dict(base, chief=ch(vector_field=_scaled(e)))) for e in (1.0, 1.0 + 1e-15))
    assert one == checkpoint_key(**dict(base, chief=ch(vector_field=_scaled(1.0))))
    assert sorted(k for k in one if one[k] != two[k]) == ["vector_field_code"]
    monkeypatch.setattr(jaxff, "__version__", "9.9.9")
    assert checkpoint_key(**base)["jaxff_version"] == "9.9.9" != key["jaxff_version"]


def test_an_older_jaxff_checkpoint_is_refused(chief, tmp_path):
    # A chunk without a key (jaxff before issue 22) cannot be trusted: refused.
    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    with np.load(tmp_path / "chunk_000000.npz") as d:
        old = {k: d[k] for k in d.files if k != "__key__"}
    np.savez(tmp_path / "chunk_000000.npz", **old)
    with pytest.raises(JaxffInputError, match="has no checkpoint key"):
        jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)


# ------------------------------------------------------------------- item 12: the lock

_HOLD = """
import sys, time
from jaxff._io import folder_lock

with folder_lock(sys.argv[1], "checkpoint folder"):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_a_second_writer_is_refused_and_a_dead_holders_lock_is_taken_over(chief, reference, tmp_path):
    # Before: two scans on one folder both passed the key check and mixed their chunks.
    # Another process holds the folder (as a scan does, for its whole run) ...
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(ckpt)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        with pytest.raises(JaxffInputError, match=rf"checkpoint folder .* is in use by process {proc.pid} on "):
            jaxff.formation_scan(chief, 2 * RHO, ALPHAS, BETAS, checkpoint=ckpt, **KW)
        assert not list(ckpt.glob("chunk_*"))  # refused before any chunk was written
        # ... and dies without any clean-up: its lock file stays, naming a dead PID.
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert (ckpt / "jaxff.lock").read_text().split()[0] == str(proc.pid)
    _same(jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=ckpt, **KW), reference)
    assert (ckpt / "jaxff.lock").read_text().split()[0] == str(os.getpid())


def test_the_lock_refuses_a_second_thread_and_a_symlink(tmp_path):
    from jaxff._io import folder_lock

    held, refused = threading.Event(), []

    def second():
        held.wait(10)
        try:
            with folder_lock(tmp_path):
                pass
        except JaxffInputError as e:
            refused.append(str(e))

    t = threading.Thread(target=second)
    t.start()
    with folder_lock(tmp_path):
        held.set()
        t.join(10)
    assert len(refused) == 1 and f"in use by process {os.getpid()}" in refused[0]
    with folder_lock(tmp_path):  # released on exit
        pass
    (tmp_path / "jaxff.lock").unlink()
    notes = tmp_path / "notes.md"
    notes.write_text("mine")
    (tmp_path / "jaxff.lock").symlink_to(notes)
    with pytest.raises(JaxffInputError, match="is a symlink"):
        with folder_lock(tmp_path):
            pass
    assert notes.read_text() == "mine"


# ------------------------------------------- items 18, 13 (last bullet), 14: damaged files


def _flip_a_data_byte(path, array):
    # One byte of `array`'s stored data flipped: the zip member's CRC no longer matches.
    raw = bytearray(path.read_bytes())
    at = bytes(raw).index(np.ascontiguousarray(array).tobytes()) + 3
    raw[at] ^= 0xFF
    path.write_bytes(bytes(raw))


def test_damaged_chunks_and_key_file_are_named_and_recomputed(chief, reference, tmp_path):
    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    c0, c1, c2 = (tmp_path / f"chunk_00000{j}.npz" for j in range(3))
    c0.write_bytes(c0.read_bytes()[: len(c0.read_bytes()) // 2])  # truncated (a full disk)
    with np.load(c1) as d:
        sigma = d["sigma"]
    _flip_a_data_byte(c1, sigma)  # bad CRC
    key = _key_file(tmp_path)
    key.write_bytes(key.read_bytes()[:40])  # truncated
    leftover = tmp_path / "chunk_000002.npz.tmp-k3j2h1g0.npz"  # a killed writer's temporary
    leftover.write_bytes(b"half")
    with pytest.warns(JaxffWarning) as record:
        again = jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    messages = [str(w.message) for w in record]
    assert any(f"{key} is damaged" in m for m in messages), messages
    assert any(f"{c0} is damaged" in m and "recomputing" in m for m in messages), messages
    assert any(f"{c1} is damaged" in m and "CRC" in m for m in messages), messages
    assert not any(str(c2) in m for m in messages)  # the intact chunk is reused silently
    _same(again, reference)
    assert not leftover.exists() and not list(tmp_path.glob("*.tmp-*"))
    with np.load(c0) as d, np.load(c1) as e:  # rewritten whole
        assert d["sigma"].shape == (3,) and e["sigma"].tobytes() == sigma.tobytes()


def test_a_chunk_with_wrong_shapes_or_dtypes_is_recomputed(chief, reference, tmp_path):
    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW)
    c = tmp_path / "chunk_000002.npz"
    with np.load(c) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["state0"] = arrays["state0"].astype(np.float32)
    np.savez(c, **arrays)
    with pytest.warns(JaxffWarning, match=r"chunk_000002\.npz is damaged .*state0 is float32"):
        _same(jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path, **KW), reference)


def test_a_symlinked_chunk_is_replaced_not_written_through(chief, reference, tmp_path):
    ckpt = tmp_path / "ckpt"
    jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=ckpt, **KW)
    notes = tmp_path / "notes.md"
    notes.write_text("my notes\n")
    (ckpt / "chunk_000001.npz").unlink()
    (ckpt / "chunk_000001.npz").symlink_to(notes)
    key = _key_file(ckpt)
    key.unlink()
    key.symlink_to(notes)
    with pytest.warns(JaxffWarning, match="damaged"):
        _same(jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=ckpt, **KW), reference)
    assert notes.read_text() == "my notes\n"
    assert not (ckpt / "chunk_000001.npz").is_symlink() and not key.is_symlink()


def test_a_checkpoint_that_is_a_file_is_refused(chief, tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(JaxffInputError, match="is a file, not a folder"):
        jaxff.formation_scan(chief, RHO, ALPHAS, BETAS, checkpoint=tmp_path / "f", **KW)


def test_cli_resume_on_another_scans_folder_exits_2(tmp_path, capsys):
    # The command-line repro (linear method for speed): exit 2, one line, and
    # no results written for the refused run.
    from jaxff._cli import main

    args = ["scan", "--alpha-step-deg", "60", "--beta-step-deg", "90", "--samples", "60", "--chunk", "4"]
    args += ["--method", "linear"]
    a, g = tmp_path / "A", tmp_path / "G"
    assert main(args + ["--rho-km", "1", "--out", str(a)]) == 0
    shutil.copytree(a, g)
    _key_file(g / "checkpoint").unlink()
    (g / "results.json").unlink()
    capsys.readouterr()
    # The command's own record of the options (checkpoint/cli.json) refuses first, before the chief
    # (tests/test_cli_front.py), naming the option and the way out …
    assert main(args + ["--rho-km", "2", "--out", str(g)]) == 2
    err = capsys.readouterr().err
    assert "different scan (rho-km 1.0 there, 2.0 here" in err and "--fresh" in err and "Traceback" not in err, err
    # … and without it the chunks' own keys do, after the chief.
    (g / "checkpoint" / "cli.json").unlink()
    assert main(args + ["--rho-km", "2", "--out", str(g)]) == 2
    err = capsys.readouterr().err
    assert "holds a different scan" in err and "rho (6.68" in err and "Traceback" not in err, err
    assert not (g / "results.json").exists()
