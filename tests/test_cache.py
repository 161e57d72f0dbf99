"""The persistent compilation cache (jaxff/_cache.py): the folder rule, the `jaxff` command
turns it on, importing jaxff does not."""

import os
import pathlib
import subprocess
import sys

import pytest

import jaxff

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _clean_env(**extra):
    # A child's environment without any cache variable of the caller's (the suite's own
    # JAXFF_TEST_CACHE and JAX_* settings), so each case sees only what it sets.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "JAXFF_", "XDG_CACHE"))}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def test_folder_rule_xdg_home_override_and_off(tmp_path):
    home = os.path.expanduser("~")
    assert jaxff.cache_folder({}) == os.path.join(home, ".cache", "jaxff")
    xdg = str(tmp_path / "xdg")
    assert jaxff.cache_folder({"XDG_CACHE_HOME": xdg}) == os.path.join(xdg, "jaxff")
    # The XDG spec: a relative XDG_CACHE_HOME is ignored.
    assert jaxff.cache_folder({"XDG_CACHE_HOME": "rel/dir"}) == os.path.join(home, ".cache", "jaxff")
    own = str(tmp_path / "own")
    assert jaxff.cache_folder({"XDG_CACHE_HOME": xdg, "JAXFF_CACHE_DIR": own}) == own
    # JAX's own variable (what tests/test_notebooks.py sets) is respected; jaxff's wins over it.
    jaxdir = str(tmp_path / "jax")
    assert jaxff.cache_folder({"JAX_COMPILATION_CACHE_DIR": jaxdir}) == jaxdir
    assert jaxff.cache_folder({"JAX_COMPILATION_CACHE_DIR": jaxdir, "JAXFF_CACHE_DIR": own}) == own
    # Empty: off, whatever else is set.
    assert jaxff.cache_folder({"JAXFF_CACHE_DIR": "", "JAX_COMPILATION_CACHE_DIR": jaxdir}) is None


_PROBE = """
import os, sys, jax
import jaxff
before = jax.config.jax_compilation_cache_dir
got = jaxff.enable_compilation_cache(*sys.argv[1:])
print(repr(before), repr(got), repr(jax.config.jax_compilation_cache_dir),
      jax.config.jax_persistent_cache_min_compile_time_secs)
"""


def _probe(env, *args):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, *args], env=env, capture_output=True, text=True, timeout=60, check=True
    )
    return out.stdout.split()


def test_import_does_not_enable_and_the_function_does(tmp_path):
    xdg = tmp_path / "xdg"
    before, got, after, min_time = _probe(_clean_env(XDG_CACHE_HOME=str(xdg)))
    assert before == "None"  # importing jaxff changed nothing
    assert got == after == repr(str(xdg / "jaxff"))
    assert float(min_time) == 0.0
    assert (xdg / "jaxff").is_dir()


def test_empty_is_off_and_explicit_jax_folder_is_kept(tmp_path):
    before, got, after, _ = _probe(_clean_env(JAXFF_CACHE_DIR=""))
    assert (before, got, after) == ("None", "None", "None")
    # A folder already given to JAX (the suite's, a notebook test's) is not redirected,
    # nor its minimum compile time.
    jaxdir = str(tmp_path / "jax")
    env = _clean_env(JAX_COMPILATION_CACHE_DIR=jaxdir, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5")
    before, got, after, min_time = _probe(env)
    assert before == got == after == repr(jaxdir)
    assert float(min_time) == 0.5
    # An explicit path wins.
    own = str(tmp_path / "own")
    assert _probe(env, own)[1:3] == [repr(own), repr(own)]


def test_the_command_writes_cache_entries(tmp_path):
    cache = tmp_path / "cache"
    import matplotlib

    # Another HOME shows that nothing goes to ~/.cache/jaxff; matplotlib keeps its font cache.
    env = _clean_env(JAXFF_CACHE_DIR=str(cache), HOME=str(tmp_path / "home"), MPLCONFIGDIR=matplotlib.get_configdir())
    # The cheapest command that compiles: a 3×3 linear scan (the chief's correction and STM, the scan).
    cmd = [sys.executable, "-m", "jaxff", "scan", "--alpha-step-deg", "90", "--beta-step-deg", "90", "--samples", "50"]
    cmd += ["--method", "linear", "--out", str(tmp_path / "out")]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr
    entries = [p for p in cache.iterdir() if p.is_file()]
    assert len(entries) >= 5, entries  # the scan compiles the chief's correction, its STM and the scan
    assert not (tmp_path / "home" / ".cache" / "jaxff").exists()  # nothing went to the default folder


def test_the_suites_folder_is_kept_in_process(monkeypatch):
    # tests/conftest.py gives JAX the suite's folder by jax.config.update (no environment
    # variable): the command, run in-process by the CLI tests, must not redirect it.
    import jax

    suite = jax.config.jax_compilation_cache_dir
    if not suite:
        pytest.skip("the suite runs without a persistent cache (JAXFF_TEST_CACHE is empty)")
    monkeypatch.delenv("JAXFF_CACHE_DIR", raising=False)
    min_time = jax.config.jax_persistent_cache_min_compile_time_secs
    assert jaxff.enable_compilation_cache() == os.path.abspath(suite)
    assert jax.config.jax_compilation_cache_dir == suite
    assert jax.config.jax_persistent_cache_min_compile_time_secs == min_time


# ---- sampled solves are cacheable (issue 19 item 2) ----------------------------------------
# JAX writes no program with a host callback to the persistent cache, and diffrax's runtime
# checks of SaveAt(ts) (and its throw=True) are host callbacks: every sampled solve was
# compiled again in every process. The child below runs a sampled `propagate` (throw=True,
# the default) and `formation_metrics` (a vmapped sampled solve), counting JAX's cache events
# around that work only: '/jax/compilation_cache/compile_requests_use_cache' (every program
# compiled with the cache on) and '.../cache_hits' (read back from disk), recorded in
# jax/_src/compiler.py; a program with a host callback is requested, not written, never hit.
# A control program with a host callback (an eqx.error_if: what diffrax's checks are) shows
# that the count does catch one.

_SAMPLED = """
import collections, json, sys
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np, equinox as eqx
import jaxff
jaxff.enable_compilation_cache(sys.argv[1])
from jax import monitoring
counts = collections.Counter()
monitoring.register_event_listener(lambda e, **k: counts.update([e]))
def events():
    c = dict(counts); counts.clear()
    return {k.rsplit("/", 1)[-1]: v for k, v in c.items() if "compilation_cache/" in k}
out = {}
mu = jaxff.SUN_EARTH_THESIS.mu
x0 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
tr = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=jnp.linspace(0.0, 1.5, 30), rtol=1e-10, atol=1e-10)
tr.ys.block_until_ready()
out["propagate"] = events()
chief = jaxff.Chief(x0, 3.06, args=mu)
m = jaxff.formation_metrics(chief, x0 + jnp.array([1e-8, 0, 0, 0, 0, 0]), 1e-8, n_samples=40,
                            integrator=jaxff.Integrator(rtol=1e-10, atol=1e-10))
m.relative.block_until_ready()
out["formation_metrics"] = events()
x = jnp.ones(3)
events()
eqx.filter_jit(lambda x: eqx.error_if(x, x > 2, "big"))(x).block_until_ready()
out["callback"] = events()
out["ys"] = np.asarray(tr.ys).tolist()
print(json.dumps(out))
"""


def test_a_second_process_reads_every_sampled_solve_from_the_cache(tmp_path):
    import json

    import matplotlib

    # JAXFF_AOT=0: the compilation cache alone, every program traced in both processes (the
    # exported programs' own first process compiles a few more small programs while exporting;
    # tests/test_aot.py counts the hits with them on).
    env = _clean_env(HOME=str(tmp_path / "home"), MPLCONFIGDIR=matplotlib.get_configdir(), JAXFF_AOT="0")
    runs = []
    for _ in range(2):
        out = subprocess.run(
            [sys.executable, "-c", _SAMPLED, str(tmp_path / "cache")],
            env=env,
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert out.returncode == 0, out.stderr
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    for work in ("propagate", "formation_metrics"):
        requests = warm[work].get("compile_requests_use_cache", 0)
        assert cold[work].get("compile_requests_use_cache", 0) == requests >= 1, (work, cold[work], warm[work])
        assert warm[work].get("cache_hits", 0) == requests, (work, warm[work])  # a host callback: one fewer
    # The control: a program with a host callback is not written, so the second process compiles it.
    assert warm["callback"].get("compile_requests_use_cache", 0) == 1, warm["callback"]
    assert warm["callback"].get("cache_hits", 0) == 0, warm["callback"]
    # The cached program gives the same samples (bit for bit: one executable).
    assert cold["ys"] == warm["ys"]


def test_unchecked_solve_equals_diffrax_and_ts_is_checked_in_python():
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np
    import pytest

    mu = jaxff.SUN_EARTH_THESIS.mu
    x0 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
    ts = jnp.linspace(0.0, 1.5, 25)
    tr = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=ts, rtol=1e-10, atol=1e-10)
    # diffrax's own (checked) diffeqsolve, the same solve: identical samples (the copy leaves
    # out only the error_if checks, which change no value).
    ref = diffrax.diffeqsolve(
        diffrax.ODETerm(jaxff.cr3bp_rhs),
        diffrax.Dopri8(),
        0.0,
        1.5,
        None,
        x0,
        jnp.asarray(mu),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-10),
        max_steps=200_000,
    )
    np.testing.assert_array_equal(np.asarray(tr.ys), np.asarray(ref.ys))
    # Backwards in time: ts decreasing from t0 to t1.
    back = jaxff.propagate(jaxff.cr3bp_rhs, tr.ys[-1], 1.5, 0.0, mu, ts=ts[::-1], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(np.asarray(back.ys[-1]), np.asarray(x0), atol=1e-8)  # 1e-10 tolerance, 1.5 TU
    # What diffrax checked at run time, jaxff checks in Python.
    with pytest.raises(jaxff.JaxffInputError, match="increasing"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=ts[::-1])
    with pytest.raises(jaxff.JaxffInputError, match="within"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=jnp.array([0.0, 1.0, 1.6]))
    with pytest.raises(jaxff.JaxffInputError, match="decreasing"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 1.5, 0.0, mu, ts=ts)
    # A traced ts (a user's jit) keeps diffrax's runtime check.
    bad = jnp.array([0.0, 1.0, 0.5])
    f = eqx.filter_jit(lambda t: jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=t, rtol=1e-8, atol=1e-8).ys)
    with pytest.raises(Exception, match="increasing or decreasing"):
        jax.block_until_ready(f(bad))
    # throw=True (the default) still raises diffrax's error on a failed solve, eagerly and under jit.
    with pytest.raises(eqx.EquinoxRuntimeError, match="(?i)max.?steps"):
        jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=ts, max_steps=3)
    g = eqx.filter_jit(lambda x: jaxff.propagate(jaxff.cr3bp_rhs, x, 0.0, 1.5, mu, ts=ts, max_steps=3).ys)
    with pytest.raises(eqx.EquinoxRuntimeError, match="(?i)max.?steps"):
        jax.block_until_ready(g(x0))
    ok = jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.5, mu, ts=ts, max_steps=3, throw=False)
    assert not bool(ok.successful)


def test_fused_programs_give_the_eager_answers():
    # formation_metrics is one compiled program now (_metrics) and the command's pair distances
    # another (_cli._pair_distances); the previous form, op by op, must agree to 1e-14 relative
    # (the same float64 operations, fused by XLA; 1e-14 leaves room for a reordered reduction).
    import jax.numpy as jnp
    import numpy as np

    from jaxff._cli import _pair_distances
    from jaxff.formation._metrics import _batch_relative, _samples, _stats

    mu = jaxff.SUN_EARTH_THESIS.mu
    x0 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
    chief = jaxff.Chief(x0, 3.06, args=mu)
    integ = jaxff.Integrator(rtol=1e-10, atol=1e-10)
    states = x0 + jnp.array([[1e-8, 0, 0, 0, 0, 0], [0, 0, 1e-8, 0, 0, 0], [0, -1e-8, 0, 0, 0, 0]])
    req = jnp.array([1e-8, 1e-8, 2e-8])
    m = jaxff.formation_metrics(chief, states, req, n_samples=60, integrator=integ)
    ts = _samples(chief, 60)
    rel = _batch_relative(chief, states, ts, integ)
    rho = jnp.linalg.norm(rel, axis=-1)
    eager = (ts, rel, rho) + _stats(rho, req[:, None])
    for got, want in zip((m.ts, m.relative, m.rho, m.sigma, m.sigma_req, m.max_dev, m.rho_min, m.rho_max), eager):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-14, atol=0)
    one = jaxff.formation_metrics(chief, states[1], 1e-8, n_samples=60, integrator=integ)  # a single deputy
    np.testing.assert_allclose(np.asarray(one.rho), np.asarray(rho[1]), rtol=1e-14, atol=0)
    assert one.sigma.shape == ()
    dist, pairs = _pair_distances(np.asarray(rel))
    want, want_pairs = jaxff.pair_distances(rel)
    assert pairs == want_pairs
    np.testing.assert_allclose(np.asarray(dist), np.asarray(want), rtol=1e-14, atol=0)


# ---- the crash the suite met: memory mappings, not the cache (issue 19 items 2 and 5) -------
# Every loaded XLA:CPU executable, compiled or read from the cache, keeps ~3 memory mappings
# per kernel, alive as long as JAX's jit caches hold the program; past vm.max_map_count
# (65 530) XLA's next compile or cache read aborts or segfaults (docs/performance.md).
# jaxff._cache.relieve_memory_maps frees them (jax.clear_caches); tests/conftest.py calls it.

_MAPS = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import jaxff
from jaxff._cache import memory_maps, relieve_memory_maps
mu = jaxff.SUN_EARTH_THESIS.mu
x0 = jnp.array([0.991841763696132, 0.0, -0.001871684394736, 0.0, -0.011750780966904, 0.0])
def run(k):
    ts = jnp.linspace(0.0, 1.0, 10 + k)  # another length: another program
    return jaxff.propagate(jaxff.cr3bp_rhs, x0, 0.0, 1.0, mu, ts=ts, rtol=1e-9, atol=1e-9).ys.block_until_ready()
run(0)
base = memory_maps()
for k in range(1, 3):
    run(k)
grown = memory_maps()
kept = relieve_memory_maps(0.99)  # far below 99 % of the limit: nothing freed
after_kept = memory_maps()
freed = relieve_memory_maps(1e-6)  # above any small fraction: freed
after = memory_maps()
again = run(1)  # still computes after the caches were cleared
print(json.dumps(dict(base=base, grown=grown, kept=kept, after_kept=after_kept, freed=freed, after=after)))
"""


def test_relieve_memory_maps_frees_the_mappings_of_compiled_programs(tmp_path):
    import json

    if jaxff._cache.memory_maps() is None:
        pytest.skip("no /proc/self/maps (not Linux)")
    env = _clean_env(JAXFF_CACHE_DIR="")
    out = subprocess.run([sys.executable, "-c", _MAPS], env=env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    programs = r["grown"] - r["base"]
    # Two sampled solves: ~56 object files each, ~3 mappings per object file (measured
    # 160–170 per program); at least 100 each shows the count sees them.
    assert programs >= 200, r
    assert r["kept"] is False and r["after_kept"] >= r["grown"] - 10, r
    # Freed: back to at most the count before those two programs (the first one and JAX's
    # own small programs go too; the 50-mapping slack is the allocator's arenas that stay).
    assert r["freed"] is True and r["after"] <= r["base"] + 50, r


def test_relieve_memory_maps_refuses_a_bad_fraction():
    for bad in (0.0, 1.0, -0.5, 2.0):
        with pytest.raises(ValueError, match="fraction"):
            jaxff._cache.relieve_memory_maps(bad)
    assert jaxff._cache.max_memory_maps() >= 1


def test_the_default_cache_is_off_on_macos_with_old_jaxlib(tmp_path):
    from jaxff._cache import _cache_refused

    assert "0.9.2" in _cache_refused("darwin", "0.9.2")
    assert _cache_refused("darwin", "0.4.38") is not None
    assert _cache_refused("darwin", "0.10.2") is None
    assert _cache_refused("darwin", "0.11.0rc1") is None
    assert _cache_refused("linux", "0.4.38") is None
    # The command's call on such a machine: no folder, a warning; an explicit folder still wins.
    child = (
        "import sys, warnings, jax, jaxff, jaxlib.version\n"
        "sys.platform = 'darwin'; jaxlib.version.__version__ = '0.9.2'  # after JAX's own version check\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    got = jaxff.enable_compilation_cache()\n"
        "print(repr(got), repr(jax.config.jax_compilation_cache_dir), any('macOS' in str(x.message) for x in w))\n"
        "print(repr(jaxff.enable_compilation_cache(sys.argv[1])))\n"
    )
    own = str(tmp_path / "own")
    out = subprocess.run(
        [sys.executable, "-c", child, own],
        env=_clean_env(XDG_CACHE_HOME=str(tmp_path / "xdg")),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.split("\n")[:2]
    assert first == "None None True", out.stdout
    assert second == repr(own), out.stdout
