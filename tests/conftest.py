import os

import jax

# jaxff never enables x64 itself; the test suite (like the CLI and notebooks) does.
jax.config.update("jax_enable_x64", True)
# JAX's persistent compilation cache for the suite: ON, in ~/.cache/jaxff/tests (the XDG rule of
# jaxff.cache_folder, + "tests"), so a rerun reads compiled programs back instead of compiling
# them; JAXFF_TEST_CACHE=FOLDER moves it, JAXFF_TEST_CACHE= (empty) turns it off. It was off
# after two full runs on 15 Dec 2026 each lost an xdist worker inside XLA (a segfault in
# `deserialize_executable`, an abort compiling); the cause was the worker's memory-mapping
# count reaching vm.max_map_count (65 530), with or without the cache (a cache-off run crashed
# the same way, compiling): see pytest_runtest_teardown below and docs/performance.md.
from jaxff._cache import _default_folder  # noqa: E402  (jaxff._cache imports no JAX)

_cache = os.environ.get("JAXFF_TEST_CACHE", os.path.join(_default_folder(os.environ), "tests"))
if _cache:
    jax.config.update("jax_compilation_cache_dir", _cache)
    # Every program is written, however fast it compiled: jaxff.enable_compilation_cache's own
    # setting (0), so the suite runs what the command and the notebooks run. With 0.5 s (until
    # 24 Dec 2026) a warm run still compiled most programs again: 163 of test_formation.py's 209,
    # 108 of the 120 of `jaxff design --model ephemeris` (the cache's compile_requests_use_cache
    # and cache_hits events; the JAXFF_TEST_TIMELINE aid below counts them per test).
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    # The same folder for the Python subprocesses the tests start (the reproduction table,
    # the SIGKILL/Ctrl-C resume runs, `python -m jaxff`, the notebooks' kernels): JAX reads
    # these variables at import, and jaxff.enable_compilation_cache keeps a folder JAX has.
    # (tests/test_cache.py starts its children without any JAX_/JAXFF_ variable.)
    # Measured: tools/reproduction_table.py --check 43.6 s of CPU alone, 14.5 s with the cache warm.
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
else:
    # Off for the command run in-process and for every subprocess too (empty = off,
    # jaxff.enable_compilation_cache), not redirected to the user's ~/.cache/jaxff.
    os.environ["JAXFF_CACHE_DIR"] = ""
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)

import pytest  # noqa: E402

import jaxff  # noqa: E402
import jaxff._aot  # noqa: E402

# The exported-program cache (jaxff._aot) is on in the test processes, module by module, as
# a user's `jaxff` command and notebooks have it (tests/test_cli_ephemeris.py's design run:
# 68 s → 10 s warm, 24 Dec 2026; the export is what a warm run skips: tracing). A module that
# monkeypatches a jaxff constant read while tracing (_scan._CHORD_STEPS, _sampling._MAX_ROWS,
# ...) — which no key can see — is marked `pytestmark = pytest.mark.no_aot` and runs with it off
# (tests/test_aot.py turns it on and off itself). `_process_off` keeps calls of
# `enable_compilation_cache` (inside `main`) from turning it on where it must stay off.
jaxff._aot._process_off = True


@pytest.fixture(scope="module", autouse=True)
def _module_aot(request):
    if _cache and request.node.get_closest_marker("no_aot") is None:
        jaxff._aot._process_off = False
        jaxff._aot.enable_aot(os.path.join(_cache, "aot"))
    try:
        yield
    finally:
        jaxff._aot._process_off = True
        jaxff._aot.enable_aot(None)


MU = jaxff.SUN_EARTH_THESIS.mu

#: Thesis Table 3.3 computed halo initial state (L1, x fixed), used as a realistic
#: halo-like test orbit; its period is ≈ 3.06 nondimensional time units.
HALO_L1_TABLE_3_3 = [0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0]
HALO_PERIOD_APPROX = 3.06


@pytest.fixture
def mu():
    return MU


def refine_chunk_args(chief, rho_km, grid, n_samples, tol=1e-13, max_iter=30):
    """The argument tuple of `jaxff.formation._scan._refine_chunk` for the deputies of a
    `grid` × `grid` (α, β radians) formation at `rho_km` (Sun–Earth thesis units), seeded
    and limited by the linear pass, as `formation_scan(method="newton")` builds it (one chunk
    of every deputy, no mesh)."""
    import jax.numpy as jnp
    import numpy as np

    from jaxff.formation._metrics import _samples
    from jaxff.formation._scan import _linear_pass

    rho = rho_km / jaxff.SUN_EARTH_THESIS.length_km
    bb, aa = np.meshgrid(grid, grid, indexing="ij")
    off = np.asarray(jaxff.formation_offset(rho, aa, bb)).reshape(-1, 3)
    ts = _samples(chief, n_samples)
    _, _, seeds, vlim = _linear_pass(chief, off, ts, rho, tol, None, off.shape[0])
    return (
        chief,
        jnp.asarray(off),
        jnp.asarray(seeds),
        jnp.asarray(vlim),
        rho,
        ts,
        tol,
        max_iter,
        jaxff.Integrator(),
        None,
    )


@pytest.fixture(autouse=True)
def _ill_typed(request):
    # A test marked `ill_typed` passes arguments that violate jaxff's annotations on
    # purpose (a string for a libration point, None for a number) to check jaxff's own
    # JaxffInputError; the jaxtyping/beartype hook (pyproject addopts) would answer
    # first, so it is switched off for that test only.
    if request.node.get_closest_marker("ill_typed") is None:
        yield
        return
    import jaxtyping

    before = jaxtyping.config.jaxtyping_disable
    jaxtyping.config.update("jaxtyping_disable", True)
    try:
        yield
    finally:
        jaxtyping.config.update("jaxtyping_disable", before)


def pytest_runtest_teardown(item, nextitem):
    # After each test file: free JAX's compiled programs when this process holds more than
    # half of Linux's memory-mapping limit (vm.max_map_count, 65 530). Each loaded XLA:CPU
    # executable keeps ~3 mappings per kernel for as long as JAX's jit caches hold it, so a
    # worker that runs hundreds of tests reaches the limit, and XLA's next compile or cache
    # read then aborts or segfaults: the two worker crashes of 15 Dec 2026 (tools/cache_stress,
    # docs/performance.md). Programs used again are read back from the cache (~50 ms) or
    # compiled again.
    if nextitem is None or nextitem.path != item.path:
        from jaxff._cache import relieve_memory_maps

        relieve_memory_maps(0.5)


def pytest_collection_modifyitems(config, items):
    # With pytest-xdist's `--dist loadgroup` (pyproject addopts): the tests of one file
    # stay on one worker, so module fixtures and JAX compilations are not repeated;
    # each notebook is its own group, so the slow notebooks spread over the workers.
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            name = item.path.stem
            callspec = getattr(item, "callspec", None)
            if name == "test_notebooks" and callspec is not None:
                name = f"notebook-{callspec.id}"
            item.add_marker(pytest.mark.xdist_group(name))
    # The longest groups first, longest-processing-time-first (pyproject's
    # --no-loadscope-reorder keeps this order; each worker takes the next group when it has
    # ≤ 2 tests left), so the two workers do not end with one long group running alone.
    # Groups missing from GROUP_SECONDS (a new file, unmeasured) go first: a long one last
    # would run alone at the end, a short one first costs nothing.
    items.sort(key=lambda item: -GROUP_SECONDS.get(item.get_closest_marker("xdist_group").args[0], float("inf")))


#: Each xdist group's wall seconds in a warm run (the persistent cache full), from which
#: pytest_collection_modifyitems orders the groups: `JAXFF_TEST_TIMELINE=FILE python -m pytest`
#: then `python tools/suite_timeline.py FILE --groups 100`, 02:34–02:55 UTC 24 Dec 2026 (a
#: shared machine: 21:00 in all, the suite had 57 % of the 2 cores; both workers ended within
#: 16 s of each other).
GROUP_SECONDS = {
    "test_to_ephemeris": 214.1,
    "test_cli_ephemeris": 145.4,
    "test_leo": 140.2,
    "test_cache": 125.5,
    "notebook-05_ephemeris.ipynb": 123.8,
    "test_cli": 116.0,
    "test_propagate": 95.2,
    "test_distributed": 92.4,
    "test_perturbations": 70.5,
    "test_formation_newton": 62.8,
    "notebook-03b_disturbances.ipynb": 55.9,
    "test_formation_ch4": 55.7,
    "notebook-04_formation_L1.ipynb": 53.4,
    "notebook-03_halo_orbits.ipynb": 53.0,
    "test_ephemeris": 49.7,
    "test_status": 46.9,
    "test_properties": 46.5,
    "notebook-04b_formation_L2.ipynb": 45.9,
    "test_persistence": 45.8,
    "test_reproduction": 45.4,
    "notebook-08_leo_formation.ipynb": 43.4,
    "test_formation_auto": 43.1,
    "test_shooting": 42.5,
    "test_ephemeris_model": 42.4,
    "test_sampled_fast": 38.0,
    "test_nbody": 35.9,
    "notebook-02_three_body.ipynb": 35.0,
    "test_x64": 34.3,
    "test_richardson_jit": 32.0,
    "test_cli_front": 30.5,
    "test_cli_reliability": 28.4,
    "test_scipy_ephemeris_reference": 27.9,
    "test_oem": 25.3,
    "test_formation": 24.4,
    "test_richardson": 24.3,
    "test_family": 23.3,
    "test_sections": 22.9,
    "test_fast_defaults": 21.7,
    "test_station_keeping_mc": 18.0,
    "test_errata_ch3": 17.2,
    "test_numerics_reliability": 17.0,
    "test_report_html": 13.2,
    "test_invalid_inputs": 13.1,
    "test_optics_defaults": 12.4,
    "test_leo_uniform": 12.3,
    "test_correct_methods": 11.9,
    "test_periodic": 11.7,
    "test_plotting": 9.0,
    "test_dtypes": 7.6,
    "test_checkpoint": 7.1,
    "test_frames": 6.9,
    "test_libration": 5.3,
    "test_symmetry": 3.2,
    "test_docs_site": 0.6,
    "test_systems": 0.3,
    "test_notebooks": 0.1,
}


if os.environ.get("JAXFF_TEST_TIMELINE"):
    # A measuring aid: JAXFF_TEST_TIMELINE=FILE appends one line per test start and finish,
    # "worker start|finish wall cpu compiles compile_s hits nodeid" (each xdist worker appends
    # its own lines; the controller's copies say "main"): wall, time.time(); cpu, the process's
    # user + system seconds and those of its finished children (subprocesses, notebook kernels),
    # os.times(), steadier than wall on a shared machine; compiles, compile_s and hits, this
    # process's running totals of JAX's backend compilations (their seconds, cache reads
    # included) and persistent-cache hits (jax.monitoring events), so that the programs a warm
    # run still compiles show up. tools/suite_timeline.py FILE sums them per worker, group, test.
    import collections as _collections
    import time as _time

    from jax import monitoring as _monitoring

    _jax_events = _collections.Counter()

    def _on_event(name, **kwargs):
        if name == "/jax/compilation_cache/cache_hits":
            _jax_events["hits"] += 1

    def _on_duration(name, seconds, **kwargs):
        if name == "/jax/core/compile/backend_compile_duration":
            _jax_events["compiles"] += 1
            _jax_events["compile_s"] += seconds

    _monitoring.register_event_listener(_on_event)
    _monitoring.register_event_duration_secs_listener(_on_duration)

    def _timeline(kind, nodeid):
        t = os.times()
        cpu = t.user + t.system + t.children_user + t.children_system
        e = _jax_events
        line = f"{_time.time():.3f} {cpu:.2f} {e['compiles']} {e['compile_s']:.3f} {e['hits']} {nodeid}"
        with open(os.environ["JAXFF_TEST_TIMELINE"], "a") as f:
            f.write(f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')} {kind} {line}\n")

    def pytest_runtest_logstart(nodeid, location):
        _timeline("start", nodeid)

    def pytest_runtest_logfinish(nodeid, location):
        _timeline("finish", nodeid)
