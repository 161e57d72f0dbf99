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
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    # The same folder for the Python subprocesses the tests start (the reproduction table,
    # the SIGKILL/Ctrl-C resume runs, `python -m jaxff`, the notebooks' kernels): JAX reads
    # these variables at import, and jaxff.enable_compilation_cache keeps a folder JAX has.
    # (tests/test_cache.py starts its children without any JAX_/JAXFF_ variable.)
    # Measured: tools/reproduction_table.py --check 43.6 s of CPU alone, 14.5 s with the cache warm.
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.5"
else:
    # Off for the command run in-process and for every subprocess too (empty = off,
    # jaxff.enable_compilation_cache), not redirected to the user's ~/.cache/jaxff.
    os.environ["JAXFF_CACHE_DIR"] = ""
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)

import pytest  # noqa: E402

import jaxff  # noqa: E402
import jaxff._aot  # noqa: E402

# The exported-program cache (jaxff._aot) stays off in the test processes themselves: tests
# monkeypatch module constants read while tracing (_scan._CHORD_STEPS, _sampling._MAX_ROWS,
# ...), which its key cannot see. The subprocesses they start (`python -m jaxff`, the
# notebooks, the reproduction table) use it as a user's would; tests/test_aot.py turns it on
# in-process for its own checks.
jaxff._aot._process_off = True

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
    # Order: the group totals of `--durations=80` at 12:30 UTC, 15 Dec 2026 (a loaded
    # machine: 30 min in all), longest first; "notebook-NN_" names a notebook by its number.
    heavy = (
        "notebook-05_",
        "notebook-04_",
        "notebook-03_",
        "notebook-04b_",
        "notebook-03b_",
        "test_sections",
        "test_formation_auto",
        "test_perturbations",
        "test_reproduction",
        "test_cache",
        "test_nbody",
        "test_cli",
        "test_formation",
        "test_family",
        "notebook-08_",
        "notebook-02_",
        "test_ephemeris",
        "test_correct_methods",
        "test_formation_ch4",
        "test_richardson_jit",
        "test_cli_ephemeris",
        "test_errata_ch3",
        "test_status",
        "test_station_keeping_mc",
        "test_to_ephemeris",
        "test_frames",
        "test_persistence",
        "test_report_html",
    )

    def rank(item):
        group = item.get_closest_marker("xdist_group").args[0]
        for k, h in enumerate(heavy):
            if group == h or (h.endswith("_") and h.startswith("notebook-") and group.startswith(h)):
                return k
        return len(heavy)

    items.sort(key=rank)


if os.environ.get("JAXFF_TEST_TIMELINE"):
    # A measuring aid: JAXFF_TEST_TIMELINE=FILE appends "worker start|finish time nodeid" per
    # test, for the per-worker wall times of a run (each xdist worker appends its own lines).
    import time as _time

    def _timeline(kind, nodeid):
        with open(os.environ["JAXFF_TEST_TIMELINE"], "a") as f:
            f.write(f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')} {kind} {_time.time():.3f} {nodeid}\n")

    def pytest_runtest_logstart(nodeid, location):
        _timeline("start", nodeid)

    def pytest_runtest_logfinish(nodeid, location):
        _timeline("finish", nodeid)
