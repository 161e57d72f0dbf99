"""The persistent compilation cache (jaxff/_cache.py): the folder rule, the `jaxff` command
turns it on, importing jaxff does not."""

import os
import pathlib
import subprocess
import sys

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
        return  # JAXFF_TEST_CACHE= (cache off): calling it would set the user's folder
    monkeypatch.delenv("JAXFF_CACHE_DIR", raising=False)
    min_time = jax.config.jax_persistent_cache_min_compile_time_secs
    assert jaxff.enable_compilation_cache() == os.path.abspath(suite)
    assert jax.config.jax_compilation_cache_dir == suite
    assert jax.config.jax_persistent_cache_min_compile_time_secs == min_time
