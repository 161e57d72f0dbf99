"""The `jaxff` command's reliability (issue 22, items 3, 4, 7, 13–17): options checked for
type and range before any computation, epoch offsets, degenerate chiefs, the output folder
(checked first, written through a staging folder, never through a symlink), SIGTERM, and
sizes bounded up front. Each test fails on the code before the fix."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import jaxff
import jaxff.leo
from jaxff._cli import _jd, _options, _parser, main

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot


@pytest.fixture
def no_compute(monkeypatch):
    """Fails the test if a command starts computing (the chief correction or the LEO
    design): a refusal must come first."""

    def boom(*a, **k):
        raise AssertionError("the command started computing before refusing its input")

    monkeypatch.setattr(jaxff, "correct_halo", boom)
    monkeypatch.setattr(jaxff.leo, "pco_initial_conditions", boom)


def _one_error_line(capsys, needle):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxff: error:") and needle in err[0], err
    return err[0]


def _no_staging_left(folder):
    assert not [p for p in os.listdir(folder) if p.startswith(".jaxff-")], os.listdir(folder)


# --- item 3: config keys: types, ranges, top level vs table, unknown keys -----------------


@pytest.mark.parametrize(
    "command, toml, needle",
    [
        # bool("false") was True: J2 silently on.
        ("leo", '[leo]\nj2 = "false"\n', "j2 in [leo]"),
        # int(2.9) was 2, int(200.9) 200.
        ("leo", "[leo]\norbits = 2.9\n", "orbits in [leo]"),
        ("design", "[design]\nsamples = 200.9\n", "samples in [design]"),
        # A top-level key beside a table was ignored; now it is used (here: refused as out of range) ...
        ("design", "rho_km = -1\n[design]\nsamples = 400\n", "rho-km must be > 0"),
        # ... and one set in both places is refused.
        ("design", "samples = 300\n[design]\nsamples = 400\n", "set both at the top level and in [design]"),
        ("design", "rho = 2\n", "unknown key(s) in the top level"),
        ("design", "[desing]\nsamples = 400\n", "unknown table(s)"),
        # Item 15: TOML type errors (were tracebacks after the computation).
        ("design", "[design]\nout = 5\n", "out in [design]"),
        ("design", "[design]\nsamples = [1, 2]\n", "samples in [design]"),
        ("design", '[design]\nrho_km = "1"\n', "rho_km in [design]"),
        ("design", "[design]\nepoch = 12:00:00\n", "epoch in [design]"),
        ("design", '[design]\nchief = [1, 2, "x"]\n', "chief in [design]"),
        ("scan", "[scan]\nchunk = true\n", "chunk in [scan]"),
        ("scan", "[scan]\nalpha_step_deg = nan\n", "alpha-step-deg must be finite"),
    ],
)
def test_config_values_are_checked_not_coerced(command, toml, needle, tmp_path, capsys, no_compute):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    assert main([command, "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_config_values_that_are_valid_are_used(tmp_path):
    cfg = tmp_path / "c.toml"
    # An integral float is an integer; an unquoted TOML date-time is an epoch; a top-level
    # key applies together with the table's.
    cfg.write_text("out = 'x'\n[leo]\norbits = 3.0\nj2 = false\n")
    ns = _parser().parse_args(["leo", "--config", str(cfg)])
    from jaxff._cli import LEO_DEFAULTS

    opts = _options(ns, LEO_DEFAULTS, "leo")
    assert opts["orbits"] == 3 and type(opts["orbits"]) is int and opts["j2"] is False and opts["out"] == "x"
    cfg.write_text("[design]\nepoch = 2018-06-01T12:00:00+05:00\n")
    from jaxff._cli import DESIGN_DEFAULTS

    opts = _options(_parser().parse_args(["design", "--config", str(cfg)]), DESIGN_DEFAULTS, "design")
    assert _jd(opts["epoch"]) == _jd("2018-06-01T07:00")


# --- item 4: epoch offsets converted to UTC ----------------------------------------------


def test_epoch_offsets_are_converted_to_utc():
    base = _jd("2018-06-01T12:00")
    # These all gave the same JD as T12:00 (the offset was dropped).
    assert _jd("2018-06-01T12:00Z") == base
    assert _jd("2018-06-01T17:00+05:00") == base
    assert _jd("2018-06-01T08:30-03:30") == base
    assert _jd("2018-06-01T12:00+05:00") == pytest.approx(base - 5 / 24, abs=1e-9)
    assert _jd("2018-06-01T02:00+05:00") == _jd("2018-05-31T21:00")  # across midnight and the month
    assert _jd("2018-06-01T12:00:30.5") == pytest.approx(base + 30.5 / 86400, abs=1e-9)
    helptext = _parser()._subparsers._group_actions[0].choices["design"].format_help()  # type: ignore[union-attr]
    assert "UTC" in helptext and "TDB" in helptext


# --- items 7, 17: degenerate chiefs and raw exceptions -------------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["leo", "--phase-deg", "inf"], "phase-deg must be finite"),  # was `math domain error`
        (["leo", "--phase-deg", "nan"], "phase-deg must be finite"),
        (["leo", "--e", "nan"], "e must be finite"),
        (["design", "--chief", "0,0,0,0,0,0"], "inside the Sun"),  # was EquinoxRuntimeError
        (["design", "--chief", "1,0,0,0,0,0"], "inside the Earth"),
        (["design", "--chief", "0.99,0,nan,0,0.01,0"], "six finite numbers"),
        (["design", "--alpha-deg", "inf"], "alpha-deg must be finite"),
        (["design", "--beta-deg", "nan"], "beta-deg must be finite"),
        (["design", "--epoch", "2018-06-01T12:00+25:00"], "epoch"),
        (["design", "--amplitude-km", "1e-9"], "zero-amplitude chief"),  # was ILL_CONDITIONED, exit 1
    ],
)
def test_raw_exceptions_become_one_line(argv, needle, tmp_path, capsys, no_compute):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, needle)


def test_degenerate_chief_is_refused(tmp_path, capsys):
    mu = jaxff.SUN_EARTH_THESIS.mu
    l1 = float(jaxff.libration_points(mu)[0, 0])
    base = ["design", "--formation", "single", "--samples", "20"]
    # The L1 point itself "designed" a formation about the equilibrium (177.88 d, 0 iterations);
    # the core now reports DEGENERATE, and the CLI refuses it as an input.
    assert main(base + ["--chief", f"{l1!r},0,0,0,0,0", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("jaxff: error: the chief guess is degenerate") and "DEGENERATE" in err[-1], err
    # 150 m off the point the correction converges (a tiny vertical oscillation): zero amplitude, refused.
    assert main(base + ["--chief", f"{l1!r},0,1e-9,0,0,0", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("jaxff: error: the corrected chief is degenerate") and "zero-amplitude" in err[-1]
    assert not any("Traceback" in line for line in err)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    _no_staging_left(tmp_path)


# --- item 15: output paths checked first ----------------------------------------------------


def test_output_paths_are_checked_before_computing(tmp_path, capsys, no_compute):
    f = tmp_path / "file"
    f.write_text("not a folder")
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("mine")
    other = tmp_path / "scanout"
    other.mkdir()
    (other / "results.json").write_text(json.dumps({"command": "scan", "jaxff_version": "0"}))
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    pictures = tmp_path / "pictures"  # only PNGs, but no results.json: not replaced
    pictures.mkdir()
    (pictures / "holiday.png").write_bytes(b"mine")
    cases = [
        (str(f), "exists and is not a folder"),
        (str(f / "sub"), "cannot write there"),
        (str(notes), "not a jaxff output"),
        (str(other), "holds the output of `jaxff scan`"),
        (str(pictures), "no readable results.json"),
        (str(tmp_path / ("x" * 300)), "name of 300 bytes"),
        (str(tmp_path / "/".join(["d" * 200] * 25)), "bytes long"),
        (str(tmp_path / "dangling"), "symlink that does not lead to a folder"),
        ("/proc/jaxff-cannot-be-here/out", "cannot write there"),
        ("/proc", "mount point"),
    ]
    for out, needle in cases:
        assert main(["design", "--out", out]) == 2, out
        _one_error_line(capsys, needle)
    assert (notes / "todo.txt").read_text() == "mine" and f.read_text() == "not a folder"
    assert (pictures / "holiday.png").read_bytes() == b"mine"
    _no_staging_left(tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_output_folder_is_refused_first(tmp_path, capsys, no_compute):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["design", "--out", str(ro / "out")]) == 2
        _one_error_line(capsys, "cannot write there")
    finally:
        ro.chmod(0o755)


# --- item 16: sizes bounded up front ------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["scan", "--alpha-step-deg", "1e-4", "--beta-step-deg", "1e-4"],  # was a 23.6 TiB MemoryError
        ["scan", "--samples", "100000000"],
        ["design", "--samples", "100000000"],
        ["leo", "--orbits", "100000000"],  # was an OOM / core dump
    ],
)
def test_sizes_are_refused_before_starting_with_the_estimate(argv, tmp_path, capsys, no_compute):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys, "would need an estimated peak memory")
    assert "TiB" in line or "GiB" in line
    assert not (tmp_path / "o").exists()


# --- "already held up": kept ---------------------------------------------------------------


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "0", "-1"])
@pytest.mark.parametrize(
    "command, option",
    [
        ("design", "--rho-km"),
        ("design", "--amplitude-km"),
        ("scan", "--alpha-step-deg"),
        ("scan", "--beta-step-deg"),
        ("leo", "--rho-km"),
        ("leo", "--a-km"),
    ],
)
def test_bad_numeric_options_give_one_line(command, option, value, tmp_path, capsys, no_compute):
    assert main([command, option, value, "--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, "")


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "--samples", "0"],
        ["scan", "--chunk", "-1"],
        ["leo", "--orbits", "0"],
        ["leo", "--samples-per-orbit", "1"],
        ["leo", "--orbits", "2.9"],
        ["design", "--samples", "1e9"],
    ],
)
def test_bad_integer_options_give_one_line(argv, tmp_path, capsys, no_compute):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, "")


# --- items 13, 14: the output folder written through staging, never through a symlink ---------


def _snapshot(folder):
    return {p.name: (os.readlink(p) if p.is_symlink() else p.read_bytes()) for p in sorted(folder.iterdir())}


def _previous_design_output(out, tmp_path):
    """A previous `jaxff design` output in `out`: results.json, a figure this run will not
    draw, and report.md / rho.png as symlinks to files outside the folder."""
    out.mkdir(parents=True)
    (out / "results.json").write_text(json.dumps({"command": "design", "jaxff_version": "0"}))
    (out / "formation_planes.png").write_bytes(b"stale figure of the previous run")
    notes, img = tmp_path / "notes.md", tmp_path / "keep.png"
    notes.write_text("my notes")
    img.write_bytes(b"my picture")
    (out / "report.md").symlink_to(notes)
    (out / "rho.png").symlink_to(img)
    return notes, img


class _TestSigterm(Exception):
    pass


def test_design_output_is_swapped_in_whole(tmp_path, capsys, monkeypatch):
    parent = tmp_path / "résultats ü"  # a Unicode path (already held up)
    out = parent / "désign"
    notes, img = _previous_design_output(out, tmp_path)
    argv = ["design", "--formation", "single", "--samples", "20", "--out", str(out)]

    # A SIGTERM while the figures are written (a real signal to this process): exit 143, one
    # message, --out exactly as before (it got new results.json/arrays.npz beside the old
    # report, or was killed). The test's own handler only catches a CLI that installs none.
    def raise_in_test(signum, frame):
        raise _TestSigterm()

    import matplotlib.figure

    savefig = matplotlib.figure.Figure.savefig

    def savefig_then_sigterm(self, *a, **k):
        savefig(self, *a, **k)
        os.kill(os.getpid(), signal.SIGTERM)

    before = _snapshot(out)
    previous = signal.signal(signal.SIGTERM, raise_in_test)
    try:
        with monkeypatch.context() as m:
            m.setattr(matplotlib.figure.Figure, "savefig", savefig_then_sigterm)
            assert main(argv) == 143
    finally:
        signal.signal(signal.SIGTERM, previous)
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "jaxff: terminated (SIGTERM); --out was left as it was (nothing half-written)", err
    assert _snapshot(out) == before
    _no_staging_left(parent)

    # A write error (a full disk, injected into fsync): exit 1, one line, --out as before.
    real_fsync, calls = os.fsync, []

    def fsync_disk_full(fd):
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    with monkeypatch.context() as m:
        m.setattr(os, "fsync", fsync_disk_full)
        assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "No space left on device" in err[-1] and "left as it was" in err[-1], err
    assert _snapshot(out) == before
    _no_staging_left(parent)

    # The run completes: the previous output goes as a whole (its stale figure too), and the
    # symlinks are replaced, not written through.
    assert main(argv) == 0
    assert notes.read_text() == "my notes" and img.read_bytes() == b"my picture"
    assert sorted(os.listdir(out)) == [
        "arrays.npz",
        "chief_orbit.png",
        "relative_3d.png",
        "report.md",
        "results.json",
        "rho.png",
    ]
    assert not (out / "report.md").is_symlink() and "# jaxff design" in (out / "report.md").read_text()
    assert not (out / "rho.png").is_symlink() and (out / "rho.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "results.json").read_text())["command"] == "design"
    assert out.stat().st_mode & 0o777 != 0o700  # not mkdtemp's private mode
    _no_staging_left(parent)


def test_sigterm_exits_143_with_a_message(tmp_path):
    # A real `jaxff` process, SIGTERM'd once it has checked its inputs (its staging folder
    # exists): it used to die by the signal (status -15) with nothing said.
    out = tmp_path / "out"
    notes, img = _previous_design_output(out, tmp_path)
    before = _snapshot(out)
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxff", "design", "--formation", "single", "--samples", "20", "--out", str(out)],
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if any(p.startswith(".jaxff-staging-") for p in os.listdir(tmp_path)):
            proc.send_signal(signal.SIGTERM)
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("jaxff: terminated (SIGTERM)") and "Traceback" not in err
    assert _snapshot(out) == before and notes.read_text() == "my notes"
    _no_staging_left(tmp_path)


def test_scan_output_keeps_its_checkpoint_and_bounds_the_chunk(tmp_path):
    # --chunk 1e9 was padded to 1e9 deputies (OOM); it is bounded by the grid (12 points).
    out = tmp_path / "scan"
    args = ["scan", "--method", "linear", "--alpha-step-deg", "60", "--beta-step-deg", "90", "--samples", "50"]
    assert main(args + ["--chunk", "1000000000", "--out", str(out)]) == 0
    chunks = sorted((out / "checkpoint").glob("chunk_*.npz"))
    assert [c.name for c in chunks] == ["chunk_000000.npz"]
    first = np.load(out / "arrays.npz")["sigma"]
    stamp = chunks[0].stat().st_mtime_ns
    (out / "heatmap_of_an_older_run.png").write_bytes(b"stale")
    # A rerun swaps in a new output: the checkpoint comes with it (its chunk reused, not
    # recomputed), a stale figure does not.
    assert main(args + ["--chunk", "1000000000", "--out", str(out)]) == 0
    assert (out / "checkpoint" / "chunk_000000.npz").stat().st_mtime_ns == stamp
    assert not (out / "heatmap_of_an_older_run.png").exists()
    assert np.array_equal(np.load(out / "arrays.npz")["sigma"], first, equal_nan=True)
    _no_staging_left(tmp_path)


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2-exchange", "two-renames"])
@pytest.mark.parametrize("command", ["design", "scan"])
def test_output_folder_commit(command, exchange, tmp_path, monkeypatch):
    # The staging folder put in place, with and without Linux's atomic exchange: the previous
    # output goes as a whole, a scan's checkpoint/ comes with the new one, nothing is left beside.
    from jaxff import _cli

    used = []
    real_exchange = _cli._exchange
    monkeypatch.setattr(_cli, "_exchange", lambda a, b: used.append(exchange and real_exchange(a, b)) or used[-1])
    target = tmp_path / "real"
    target.mkdir()
    (target / "results.json").write_text(json.dumps({"command": command, "jaxff_version": "0"}))
    (target / "stale.png").write_bytes(b"old")
    (target / "checkpoint").mkdir()
    (target / "checkpoint" / "chunk_000000.npz").write_bytes(b"chunk")
    link = tmp_path / "link"
    link.symlink_to(target)  # a symlinked --out folder: written in its target, the link kept
    output = _cli._Output(str(link), command)
    output.write_text("results.json", json.dumps({"command": command, "jaxff_version": "1"}))
    output.write_npz("arrays.npz", {"a": np.arange(3.0)})
    with pytest.raises(FileExistsError):  # O_EXCL: a name is never written twice, nor through a link
        output.write_text("results.json", "again")
    output.commit()
    output.discard()
    assert used == [exchange]  # the exchange was offered (ext4/tmpfs) or refused
    assert link.is_symlink() and os.readlink(link) == str(target)
    names = sorted(os.listdir(target))
    assert names == (
        ["arrays.npz", "checkpoint", "results.json"] if command == "scan" else ["arrays.npz", "results.json"]
    )
    assert json.loads((target / "results.json").read_text())["jaxff_version"] == "1"
    if command == "scan":
        assert (target / "checkpoint" / "chunk_000000.npz").read_bytes() == b"chunk"
    _no_staging_left(tmp_path)


def test_output_that_holds_the_current_folder_is_refused(tmp_path, monkeypatch, capsys, no_compute):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text(json.dumps({"command": "design", "jaxff_version": "0"}))
    monkeypatch.chdir(out)
    assert main(["design", "--out", "."]) == 2
    _one_error_line(capsys, "is the current folder")


def test_stale_staging_of_a_dead_process_is_removed(tmp_path, no_compute, capsys):
    # A jaxff killed by SIGKILL leaves its staging folder; the next run beside it removes it
    # (its PID is dead), and leaves a live process's alone.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".jaxff-staging-{pid}-abc123"
    stale.mkdir()
    (stale / "results.json").write_text("{}")
    live = tmp_path / f".jaxff-staging-{os.getppid()}-def456"
    live.mkdir()
    from jaxff import _cli

    _cli._Output(str(tmp_path / "out"), "design").discard()
    assert not stale.exists() and live.exists()


def test_scan_sigterm_keeps_finished_chunks_and_resumes(tmp_path, capsys, monkeypatch):
    # SIGTERM (a real signal to this process, sent once the second chunk is saved) is handled
    # like Ctrl-C: exit 143, the resume message, finished chunks kept, no results written.
    import jaxff.formation._scan as scan_module

    # The scan's chunk writer (named atomic_savez, or atomic_savez_arrays since issue 22's persist work).
    name = "atomic_savez_arrays" if hasattr(scan_module, "atomic_savez_arrays") else "atomic_savez"
    real_savez, saved = getattr(scan_module, name), []

    def savez_then_sigterm(*a, **k):
        real_savez(*a, **k)
        saved.append(a)
        if len(saved) == 2:
            os.kill(os.getpid(), signal.SIGTERM)

    def raise_in_test(signum, frame):
        raise _TestSigterm()

    out = tmp_path / "scan"
    args = ["scan", "--method", "linear", "--alpha-step-deg", "60", "--beta-step-deg", "90", "--samples", "50"]
    args += ["--chunk", "1", "--out", str(out)]
    previous = signal.signal(signal.SIGTERM, raise_in_test)
    try:
        with monkeypatch.context() as m:
            m.setattr(scan_module, name, savez_then_sigterm)
            assert main(args) == 143
    finally:
        signal.signal(signal.SIGTERM, previous)
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("jaxff: terminated (SIGTERM); finished chunks are kept"), err
    assert "rerun the same command to resume" in err[-1]
    done = sorted((out / "checkpoint").glob("chunk_*.npz"))
    assert 1 <= len(done) < 12 and not list((out / "checkpoint").glob("*.tmp*"))
    assert not (out / "results.json").exists()
    _no_staging_left(tmp_path)
    assert main(args) == 0  # resumed
    assert json.loads((out / "results.json").read_text())["n_points"] == 12


def test_output_commit_that_fails_puts_the_previous_output_back(tmp_path, monkeypatch):
    # Without the atomic exchange, --out is moved aside and the staging folder renamed into
    # place; if that rename fails (injected), the previous output is put back.
    from jaxff import _cli

    monkeypatch.setattr(_cli, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text(json.dumps({"command": "design", "jaxff_version": "0"}))
    (out / "report.md").write_text("previous report")
    before = _snapshot(out)
    output = _cli._Output(str(out), "design")
    output.write_text("results.json", "{}")
    real_rename = os.rename

    def rename(a, b):
        if a == output.staging:
            raise OSError(28, "No space left on device")
        real_rename(a, b)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError):
        output.commit()
    output.discard()
    assert _snapshot(out) == before and not output.committed
    _no_staging_left(tmp_path)


_SWALLOWED_SIGNAL = r"""
import gc, signal, sys, time
from jaxff._cli import _raising

class Stop(Exception):
    pass

signal.signal(signal.SIGUSR1, _raising(Stop))

class Dying:
    def __del__(self):  # an exception raised in here would be "ignored" and lost
        signal.raise_signal(signal.SIGUSR1)

try:
    d = Dying()
    del d
    gc.collect()
    t = time.time()
    while time.time() - t < 5:
        time.sleep(0.01)
    print("ran on")
except Stop:
    print("stopped")
"""


def test_a_signal_in_a_swallowing_frame_is_delivered_again_outside_it():
    # A SIGTERM landing inside a `__del__` (or a gc callback) must still stop the command: the
    # handler re-delivers it once the frame has returned. Delivering it again from inside the
    # frame re-entered the handler there until RecursionError (itself swallowed) and the run
    # went on (seen in a CI run as exit 0 instead of 143).
    out = subprocess.run([sys.executable, "-c", _SWALLOWED_SIGNAL], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "stopped", (out.stdout, out.stderr[-2000:])
    assert "RecursionError" not in out.stderr and "Exception ignored" not in out.stderr, out.stderr[-2000:]


def test_console_entry_flushes_runs_atexit_and_keeps_the_status(tmp_path):
    # `entry` (the console script, `python -m jaxff`) ends the process with os._exit after
    # main() returns (no interpreter teardown: 0.5–1.2 s of a design's wall time). What a
    # normal exit guarantees must still hold: the status main() returned, both streams
    # flushed into pipes (block-buffered here: no PYTHONUNBUFFERED), atexit handlers run.
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('atexit handler ran'))\n"
        "print('printed before main')\n"
        "from jaxff._cli import entry\n"
        "sys.argv = ['jaxff', 'design', '--rho-km', '-1', '--out', sys.argv[1]]\n"
        "entry()\n"
        "print('not reached')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    proc = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stderr[-2000:]  # a refused input, as main() returns it
    assert proc.stdout.splitlines() == ["printed before main", "atexit handler ran"]
    assert proc.stderr.strip().splitlines()[-1].startswith("jaxff: error: rho-km must be > 0")
    assert not (tmp_path / "out").exists()
