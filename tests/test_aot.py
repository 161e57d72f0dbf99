"""jaxff._aot: exported programs on disk (issue 19, warm first calls without tracing).

A second process reads the exported program and answers bit for bit as the first and as
the plain `eqx.filter_jit` path; traced calls (jit, vmap, grad) and foreign callables in the
static part bypass it; a changed key ingredient misses; a corrupt file is ignored and
rewritten; a program that cannot be exported runs the plain path, tried once per key."""

import json
import os
import subprocess
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxff
from jaxff import _aot

# The exported-program cache stays off for this module: it turns the exported-program cache on and off itself (tests/conftest.py).
pytestmark = pytest.mark.no_aot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Each child: correct_halo (periodic._correct._correct) and OPTICs for two deputies
# (formation._optics._optics_design), first through the exported programs (the cache on, as
# the `jaxff` command has it), then through the plain path (the cache off); every output
# leaf's bytes, and the exported-program counters.
_CHILD = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import jaxff
from jaxff import _aot
folder = jaxff.enable_compilation_cache()
from jax import monitoring

events = collections.Counter()
monitoring.register_event_listener(lambda e, **k: events.update([e.rsplit("/", 1)[-1]]))
assert _aot.aot_folder() == folder + "/aot", (_aot.aot_folder(), folder)
mu = jaxff.SUN_EARTH_THESIS.mu
guess = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
offsets = jnp.stack([jaxff.formation_offset(1.0 / jaxff.SUN_EARTH_THESIS.length_km, a, 0.3) for a in (0.2, 1.1)])

def run():
    orbit = jaxff.correct_halo(mu, guess, 1.53)
    chief = jaxff.Chief.from_orbit(orbit)
    design = jaxff.optics(chief, offsets)
    return [np.asarray(x).tobytes().hex() for x in jax.tree.leaves((orbit, design))]

aot = run()
stats = dict(_aot.stats)
compiles = dict(requests=events["compile_requests_use_cache"], hits=events["cache_hits"])
_aot.enable_aot(None)
plain = run()
print("JSON:" + json.dumps(dict(aot=aot, plain=plain, stats=stats, compiles=compiles, files=sorted(
    os.path.relpath(os.path.join(d, f), folder) for d, _, fs in os.walk(folder + "/aot") for f in fs))))
""".replace("import json, sys", "import collections, json, os, sys")


def _child(cache):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION", "JAX_PERSISTENT", "JAXFF_"))}
    env["JAXFF_CACHE_DIR"] = str(cache)
    env["PYTHONPATH"] = os.pathsep.join([ROOT, env.get("PYTHONPATH", "")])
    p = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads([ln for ln in p.stdout.splitlines() if ln.startswith("JSON:")][-1][5:])


def test_second_process_reads_the_exported_programs_bit_for_bit(tmp_path):
    first = _child(tmp_path)
    # The first process exported both programs (a miss each) and wrote them.
    assert first["stats"].get("miss", 0) >= 2 and first["stats"].get("hit", 0) == 0, first["stats"]
    assert len([f for f in first["files"] if f.endswith(".aot")]) == first["stats"]["miss"]
    second = _child(tmp_path)
    # The second read them (a hit each) and exported nothing.
    assert second["stats"].get("hit", 0) == first["stats"]["miss"] and second["stats"].get("miss", 0) == 0
    assert second["files"] == first["files"]
    # Every compile of the second process's exported programs is a compilation-cache hit: the
    # first process compiled the deserialized program, the one the second reads (with the
    # in-memory export instead, 1 of 8 requests missed: its lowering differs in metadata).
    assert second["compiles"]["requests"] >= 2 and second["compiles"]["hits"] == second["compiles"]["requests"]
    # Bit for bit: both processes, through the exported programs and through the plain path.
    assert first["aot"] == first["plain"] == second["aot"] == second["plain"]


@pytest.fixture
def aot_on(tmp_path):
    """The cache on in this process, in `tmp_path`, with fresh counters and memos."""
    saved = (_aot._folder, _aot._process_off)
    _aot._process_off = False
    _aot.enable_aot(tmp_path)
    _aot._forget()
    _aot.stats.clear()
    yield tmp_path
    _aot._folder, _aot._process_off = saved
    _aot._forget()
    _aot.stats.clear()


@_aot.aot
@eqx.filter_jit
def _toy(x, y, *, n, scale=2.0):
    # A small program with a static int and float; its outputs include a weak-typed scalar
    # (`y` is weak when made from a Python float, and stays weak times a Python number) and a
    # static leaf (the string).
    return dict(a=jnp.sin(x) * n + y, b=scale * jnp.sum(x), c=y * scale, tag="toy")


def _user_field(x):
    return x * 3.0


@_aot.aot
@eqx.filter_jit
def _apply(f, x):
    return f(x) + 1.0


def _same(a, b):
    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    assert ta == tb
    for u, v in zip(la, lb, strict=True):
        if isinstance(u, jax.Array):
            assert isinstance(v, jax.Array) and u.dtype == v.dtype and u.shape == v.shape
            assert u.weak_type == v.weak_type
            assert np.asarray(u).tobytes() == np.asarray(v).tobytes()
        else:
            assert u == v


def test_concrete_calls_hit_then_memo_and_equal_the_plain_path(aot_on):
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)
    plain = _toy.__wrapped__(x, y, n=3)
    assert plain["c"].weak_type  # the case the exported path must keep (its outputs are strong)
    got = _toy(x, y, n=3)
    assert _aot.stats["miss"] == 1
    _same(got, plain)
    _same(_toy(x, y, n=3), plain)
    assert _aot.stats["memo"] == 1
    # A new process's view: the memo gone, the file read back.
    _aot._forget()  # a new process's view
    _same(_toy(x, y, n=3), plain)
    assert _aot.stats["hit"] == 1 and _aot.stats["miss"] == 1
    # Another static value, dtype or shape is another program.
    _toy(x, y, n=4)
    _toy(x.astype(jnp.float32), y, n=3)
    _toy(x[:3], y, n=3)
    assert _aot.stats["miss"] == 4


@_aot.aot
@eqx.filter_jit
def _twin_sum(x, y):
    return x + y


@_aot.aot
@eqx.filter_jit
def _twin_pair(x, y):
    return (x * y, x - y)


def test_two_programs_with_the_same_arguments_are_two_programs(aot_on):
    # The in-process fast lookup is keyed by the program too: two functions called with the same
    # argument structure must not share an entry (keep_formation's _sampled_jit and _linearise
    # did: the second returned the first's program, with its output structure).
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)
    _same(_twin_sum(x, y), _twin_sum.__wrapped__(x, y))
    _same(_twin_pair(x, y), _twin_pair.__wrapped__(x, y))
    _same(_twin_sum(x, y), x + y)
    assert _aot.stats["miss"] == 2


def test_traced_calls_bypass(aot_on):
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)

    def f(x):
        return _toy(x, y, n=3)["b"]

    def g(x):
        return _toy.__wrapped__(x, y, n=3)["b"]

    for transform in (jax.jit, jax.grad):
        assert np.asarray(transform(f)(x)).tobytes() == np.asarray(transform(g)(x)).tobytes()
    xs = jnp.stack([x, 2 * x])
    assert np.asarray(jax.vmap(f)(xs)).tobytes() == np.asarray(jax.vmap(g)(xs)).tobytes()
    # A concrete array closed over inside jit: no tracer among the leaves, still bypassed.
    assert np.asarray(jax.jit(lambda: _toy(x, y, n=3)["b"])()) == np.asarray(g(x))
    assert _aot.stats["bypass"] == 4 and _aot.stats["miss"] == 0
    # jax.disable_jit: the plain path runs op by op, and so does this call.
    with jax.disable_jit():
        _same(_toy(x, y, n=3), _toy.__wrapped__(x, y, n=3))
    assert _aot.stats["bypass"] == 5 and _aot.stats["miss"] == 0
    assert not os.listdir(aot_on)


def test_changed_source_hash_misses(aot_on, monkeypatch):
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)
    _toy(x, y, n=3)
    _aot._forget()  # a new process's view
    monkeypatch.setattr(_aot, "_source_digest", "0" * 64)  # as if a jaxff source file changed
    _toy(x, y, n=3)
    assert _aot.stats["miss"] == 2 and _aot.stats["hit"] == 0
    monkeypatch.undo()  # the real digest again: the first file is read back
    _aot._forget()  # a new process's view
    _toy(x, y, n=3)
    assert _aot.stats["hit"] == 1 and _aot.stats["miss"] == 2


def _files(folder):
    return sorted(os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupt_file_is_ignored_and_rewritten(aot_on, damage):
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)
    plain = _toy.__wrapped__(x, y, n=3)
    _toy(x, y, n=3)
    (path,) = _files(aot_on)
    data = open(path, "rb").read()
    with open(path, "wb") as f:
        f.write(dict(truncate=data[: len(data) // 2], garbage=b"\x80\x04not a pickle", empty=b"")[damage])
    _aot._forget()  # a new process's view
    _same(_toy(x, y, n=3), plain)
    assert _aot.stats["corrupt"] == 1 and _aot.stats["miss"] == 2
    assert _files(aot_on) == [path] and open(path, "rb").read() != b""  # rewritten, no temporary left
    _aot._forget()  # a new process's view
    _same(_toy(x, y, n=3), plain)
    assert _aot.stats["hit"] == 1


def test_user_callable_in_static_part_bypasses(aot_on):
    x = jnp.linspace(0.0, 1.0, 5)
    got = _apply(_user_field, x)  # a function of this test module: its body is not in any key
    assert _aot.stats["refused"] == 1 and _aot.stats["miss"] == 0
    assert np.asarray(got).tobytes() == np.asarray(_apply.__wrapped__(_user_field, x)).tobytes()
    _apply(lambda v: v * 3.0, x)
    assert _aot.stats["refused"] == 2
    _apply(jnp.sum, x)  # jax's own function: exported
    assert _aot.stats["miss"] == 1
    assert not _aot._static_bytes((jaxff.cr3bp_rhs, 1.0)) == b""  # jaxff's own: accepted


@_aot.aot
@eqx.filter_jit
def _with_callback(x):
    jax.debug.callback(lambda v: None, x)  # a host callback: jax.export refuses it
    return x + 1.0


def test_export_failure_runs_the_plain_path_once_per_key(aot_on, monkeypatch):
    x = jnp.arange(3.0)
    assert np.array_equal(_with_callback(x), x + 1.0)
    assert np.array_equal(_with_callback(x), x + 1.0)
    assert _aot.stats["failed"] == 1 and _aot.stats["miss"] == 0
    # A marker on disk: a new process does not try again (no trace, no lowering).
    (marker,) = _files(aot_on)
    assert marker.endswith(".failed") and "callback" in open(marker).read()
    _aot._forget()
    monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
    assert np.array_equal(_with_callback(x), x + 1.0)
    assert _aot.stats["failed"] == 2


def test_off_unless_enabled(tmp_path, monkeypatch):
    saved = _aot._folder, _aot._process_off
    try:
        _aot._process_off = False
        monkeypatch.setenv("JAXFF_AOT", "0")
        assert _aot.enable_aot(tmp_path) is None and _aot.aot_folder() is None
        monkeypatch.delenv("JAXFF_AOT")
        assert _aot.enable_aot(tmp_path) == str(tmp_path)
        _aot._process_off = True  # the suite's own setting (tests/conftest.py)
        assert _aot.enable_aot(tmp_path) is None
    finally:
        _aot._folder, _aot._process_off = saved


def test_prune_deletes_least_recently_used_files_to_the_budget(aot_on, monkeypatch):
    # Four programs (n = 1…4), their files aged 4, 3, 2, 1 hours; n=1's file then read by "a
    # new process" (touched): the budget of three files' size keeps the most recently used.
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.asarray(0.5)
    paths = []
    for n in (1, 2, 3, 4):
        before = set(_files(aot_on))
        _toy(x, y, n=n)
        (new,) = set(_files(aot_on)) - before
        paths.append(new)
    now = time.time()
    for age, path in zip((4, 3, 2, 1), paths, strict=True):
        os.utime(path, (now - 3600 * age, now - 3600 * age))
    _aot._forget()  # a new process's view
    _toy(x, y, n=1)  # a hit: touched
    assert _aot.stats["hit"] == 1 and os.path.getmtime(paths[0]) > now - 60
    sizes = [os.path.getsize(p) for p in paths]
    assert _aot.prune(max_bytes=10 * sum(sizes)) == 0  # under budget: nothing deleted
    budget = int((sizes[0] + sizes[2] + sizes[3]) / 0.8) + 1  # 80 % of it holds n = 1, 3, 4
    assert _aot.prune(max_bytes=budget) == 1
    assert _files(aot_on) == sorted([paths[0], paths[2], paths[3]])  # n = 2, least recently used
    # The environment's budget applies after an export: 1 byte leaves only the new file.
    monkeypatch.setenv(_aot.MAX_BYTES_ENV, "1")
    _toy(x, y, n=5)
    assert len(_files(aot_on)) == 1 and _aot.stats["pruned"] == 4
    _aot._forget()
    plain = _toy.__wrapped__(x, y, n=2)
    _same(_toy(x, y, n=2), plain)  # a pruned program is exported again
