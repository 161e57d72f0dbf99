"""A pytest plugin (``-p cache_record``, this folder on PYTHONPATH) for the cache stress test.

For every compile request that goes through JAX's persistent cache it records, beside the
cache folder's entry, what ``backend.deserialize_executable`` needs to read the entry back
(the compile options and the device ids), in ``$CACHE_RECORD_DIR/<key>.json`` + ``.opts``,
so that tools/cache_stress/deserialize_all.py can deserialise every entry without tracing
or lowering anything."""

import json
import os

from jax._src import compiler

_DIR = os.environ["CACHE_RECORD_DIR"]
os.makedirs(_DIR, exist_ok=True)
_orig = compiler._cache_read


def _recording_cache_read(module_name, cache_key, compile_options, backend, executable_devices):
    base = os.path.join(_DIR, cache_key)
    if not os.path.exists(base + ".json"):
        with open(base + ".opts", "wb") as f:
            f.write(compile_options.SerializeAsString())
        with open(base + ".json", "w") as f:
            json.dump(dict(module=module_name, devices=[d.id for d in executable_devices]), f)
    return _orig(module_name, cache_key, compile_options, backend, executable_devices)


compiler._cache_read = _recording_cache_read


def _maps():
    with open("/proc/self/maps", "rb") as f:
        return f.read().count(b"\n")


_LOG = os.environ.get("CACHE_MAPS_LOG")


def pytest_runtest_logfinish(nodeid, location):
    # The process's memory-mapping count after each test (Linux caps it at vm.max_map_count).
    if _LOG:
        with open(_LOG, "a") as f:
            f.write(f"{os.getpid()} {_maps()} {nodeid}\n")
