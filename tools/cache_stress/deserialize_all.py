"""Deserialise every entry of a JAX persistent-cache folder, the way JAX reads a hit
(jax/_src/compilation_cache.py get_executable_and_time → backend.deserialize_executable),
without tracing or lowering anything.

    python -X faulthandler deserialize_all.py CACHE_DIR RECORD_DIR [--repeat N]
        [--stack-kib K] [--only SUBSTRING] [--quiet]

RECORD_DIR holds what tools/cache_stress/cache_record.py saved for each key (the compile
options and device ids a hit needs). With --stack-kib the deserialisation runs in a new
thread with that stack size (threading.stack_size), to measure the stack an entry needs.
Prints one line per entry: module, entry size, ELF object files inside, time; exit 0 when
every entry deserialised."""

import argparse
import json
import os
import sys
import threading
import time

import jax

jax.config.update("jax_enable_x64", True)
from jax._src import compilation_cache as cc  # noqa: E402
from jax._src import xla_bridge  # noqa: E402
from jax._src.lib import xla_client as xc  # noqa: E402

ELF = b"\x7fELF"


def entries(cache_dir, record_dir, only):
    for name in sorted(os.listdir(cache_dir)):
        if not name.endswith("-cache"):
            continue
        key = name[: -len("-cache")]
        meta = os.path.join(record_dir, key + ".json")
        if not os.path.exists(meta):
            continue
        with open(meta) as f:
            info = json.load(f)
        if only and only not in info["module"]:
            continue
        with open(os.path.join(record_dir, key + ".opts"), "rb") as f:
            opts = f.read()
        with open(os.path.join(cache_dir, name), "rb") as f:
            blob = f.read()
        yield key, info, opts, blob


def main():
    p = argparse.ArgumentParser()
    p.add_argument("cache_dir")
    p.add_argument("record_dir")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--stack-kib", type=int, default=0)
    p.add_argument("--only", default="")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args()
    backend = xla_bridge.get_backend("cpu")
    devices = {d.id: d for d in jax.devices("cpu")}
    todo = list(entries(a.cache_dir, a.record_dir, a.only))
    n = [0]

    def work():
        for _ in range(a.repeat):
            for key, info, opts, blob in todo:
                t = time.perf_counter()
                exe, _ = cc.extract_executable_and_time(cc.decompress_executable(blob))
                dl = xc.DeviceList(tuple(devices[i] for i in info["devices"]))
                loaded = backend.deserialize_executable(exe, dl, xc.CompileOptions.ParseFromString(opts))
                del loaded
                n[0] += 1
                if not a.quiet:
                    print(
                        f"{info['module'][:60]:60s} {len(blob):9d} B {exe.count(ELF):4d} obj "
                        f"{1e3 * (time.perf_counter() - t):8.1f} ms",
                        flush=True,
                    )

    if a.stack_kib:
        threading.stack_size(a.stack_kib * 1024)
        th = threading.Thread(target=work)
        th.start()
        th.join()
    else:
        work()
    print(f"deserialised {n[0]} of {len(todo) * a.repeat}", flush=True)
    return 0 if n[0] == len(todo) * a.repeat else 1


if __name__ == "__main__":
    sys.exit(main())
