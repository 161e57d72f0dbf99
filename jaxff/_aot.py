"""Exported programs on disk: a warm first call without tracing (issue 19).

With JAX's persistent compilation cache warm, a solver's first call in a new process still
traces and lowers its program in Python before the cache lookup (0.3–1 s for jaxff's larger
`eqx.filter_jit` programs). `aot` wraps such a program: on a concrete call (every array
argument a concrete array, not under `jit`/`vmap`/`grad`) it looks the program up in a
folder of `jax.export` serializations, keyed by everything that changes the program, and
calls the deserialized program; on a miss it exports the program once (`jax.export.export`
over the arguments' array leaves), writes it (a temporary file, then `os.replace`) and calls
it. The compile of the exported program itself still goes through JAX's persistent
compilation cache. Traced calls, calls whose static part holds a callable that is not
jaxff's or a dependency's, and programs that cannot be exported (host callbacks) run the
plain `eqx.filter_jit` path, exactly as without this module.

It is on when `enable_compilation_cache` turns the compilation cache on (the `jaxff` command,
the notebooks), in its folder's `aot/` subfolder; `JAXFF_AOT=0` keeps it off. A cache file holds
a pickled program (executable code, as JAX's own cache does): share the folder only with
users you trust.

Source: `jax.export` (JAX documentation, "Exporting and serializing staged-out computations").
"""

from __future__ import annotations

import collections
import functools
import hashlib
import io
import logging
import os
import pickle
import re
import types
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["AOT_ENV", "MAX_BYTES_ENV", "aot", "aot_folder", "enable_aot", "prune", "stats"]

#: The environment variable that turns the exported-program cache off (`0`, `false`, `off`,
#: `no`) even where the compilation cache is on.
AOT_ENV = "JAXFF_AOT"

#: Bumped when the file layout or the key changes (old files are then never read).
_FORMAT = 1

#: The environment variable for the folder's size budget in bytes (default `_MAX_BYTES`).
MAX_BYTES_ENV = "JAXFF_AOT_MAX_BYTES"

#: Default size budget of the folder: 1 GiB. Every change of jaxff's sources (an upgrade) or
#: of a dependency's version gives every program a new key, and `propagate` compiles one
#: program per baked μ value, so the folder would otherwise grow without bound (a test
#: cache reached 1 375 files, 627 MB). A program is 20 KB–2 MB.
_MAX_BYTES = 2**30

#: Top-level packages whose functions and classes may appear in a program's static part (a
#: callable of another package, e.g. a user's vector field, can change its body under the same
#: name, which no key sees: such calls bypass the cache).
_TRUSTED = (
    *("jaxff", "jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax", "numpy"),
    *("builtins", "math", "functools", "operator", "collections"),  # a partial's function is checked too
)

#: JAX options that change what a program lowers to: they enter the key.
_CONFIG = ("jax_enable_x64", "jax_default_matmul_precision", "jax_numpy_dtype_promotion", "jax_default_prng_impl")

#: JAX options under which the plain path behaves differently from a compiled program (no
#: compilation at all, or op-by-op re-runs on a NaN): calls bypass the cache while one is on.
_BYPASS_CONFIG = ("jax_disable_jit", "jax_debug_nans", "jax_debug_infs")

#: The distributions whose versions enter the key.
_VERSIONED = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy")

#: What happened, per process: `hit` (read from disk), `memo` (already loaded in this
#: process), `miss` (exported and written), `bypass` (traced or refused arguments), `refused`
#: (a foreign callable in the static part), `failed` (the export failed: plain path),
#: `corrupt` (an unreadable file, ignored and rewritten), `write_error`, `pruned` (files
#: `prune` deleted).
stats: collections.Counter[str] = collections.Counter()

_log = logging.getLogger("jaxff.aot")
_folder: str | None = None
_memo: dict[str, tuple[Callable[..., Any], Any, list]] = {}
_fast: dict[tuple, Any] = {}
_UNSEEN: Any = object()
_failed: set[str] = set()
_source_digest: str | None = None
#: Set by the test suite's conftest: `enable_aot` then keeps the cache off in this process (a
#: test that monkeypatches a module constant read while tracing would otherwise be served the
#: unpatched program from disk; the key covers jaxff's source files, not runtime patches).
#: Subprocesses the tests start are not affected.
_process_off = False

F = TypeVar("F", bound=Callable[..., Any])


def _env_off(environ=None) -> bool:
    environ = os.environ if environ is None else environ
    return environ.get(AOT_ENV, "").strip().lower() in ("0", "false", "off", "no")


def enable_aot(folder: str | os.PathLike[str] | None) -> str | None:
    """Use `folder` for exported programs (`None`: off). `enable_compilation_cache` calls it
    with its folder's `aot/` subfolder; `JAXFF_AOT=0` keeps it off.

    **Returns:** the folder in use, or `None` when off.
    """
    global _folder
    if folder is None or _env_off() or _process_off:
        _folder = None
        return None
    _folder = os.path.abspath(os.fspath(folder))
    return _folder


def aot_folder() -> str | None:
    """The folder of exported programs in use, or `None` when the cache is off."""
    return _folder


def _sources_digest() -> str:
    # sha256 over every jaxff/**/*.py (relative path and bytes), once per process.
    global _source_digest
    if _source_digest is None:
        root = os.path.dirname(os.path.abspath(__file__))
        h = hashlib.sha256()
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames.sort()
            for name in sorted(filenames):
                if name.endswith(".py"):
                    path = os.path.join(dirpath, name)
                    h.update(os.path.relpath(path, root).encode())
                    with open(path, "rb") as f:
                        h.update(hashlib.sha256(f.read()).digest())
        _source_digest = h.hexdigest()
    return _source_digest


@functools.lru_cache(maxsize=1)
def _versions() -> str:
    from importlib import metadata

    out = []
    for name in _VERSIONED:
        try:
            out.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name}=?")
    return ";".join(out)


class _Refused(Exception):
    pass


class _KeyPickler(pickle.Pickler):
    # Pickles the static part for the key, refusing callables and classes from packages
    # outside _TRUSTED (functions, classes and methods are pickled by reference: their body is
    # not in the pickle, so a user's callable could change under the same name).
    def reducer_override(self, obj):
        if isinstance(obj, (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType)):
            module = getattr(obj, "__module__", None) or ""
            if module.split(".")[0] not in _TRUSTED:
                raise _Refused(f"{getattr(obj, '__qualname__', obj)!r} from module {module!r}")
            if isinstance(obj, types.FunctionType) and "<locals>" in obj.__qualname__:
                raise _Refused(f"local function {obj.__qualname__!r}")
        return NotImplemented


def _static_bytes(static) -> bytes:
    buf = io.BytesIO()
    _KeyPickler(buf, protocol=4).dump(static)
    return buf.getvalue()


class _Slot:
    """Stands for an array output in a stored output skeleton."""

    __slots__ = ("weak_type",)

    def __init__(self, weak_type: bool = False):
        self.weak_type = weak_type

    def __getstate__(self):
        return self.weak_type

    def __setstate__(self, state):
        self.weak_type = state


def _is_slot(x) -> bool:
    return isinstance(x, _Slot)


def _concrete(leaves) -> bool:
    # No tracer among the array leaves, and no transformation of the caller's in progress
    # (under jit/vmap/grad a closed-over concrete array is no tracer, but the call is traced).
    from jax._src import core

    if any(isinstance(x, core.Tracer) for x in leaves):
        return False
    try:
        return core.trace_state_clean()
    except AttributeError:  # pragma: no cover - other JAX internals: the tracer test alone
        return True


def _config() -> tuple:
    import jax

    return tuple(getattr(jax.config, name, None) for name in _CONFIG)


def _bypass_config() -> bool:
    import jax

    return any(getattr(jax.config, name, False) for name in _BYPASS_CONFIG)


def _key(qualname: str, static: bytes, treedef, leaves) -> str:
    import jax

    h = hashlib.sha256()
    for part in (
        f"format={_FORMAT}",
        _sources_digest(),
        _versions(),
        f"config={_config()}",
        f"backend={jax.default_backend()}",
        qualname,
        # The structure; object addresses (a static field's function: its repr) differ per
        # process and are dropped: those objects are in the static part's pickle, by name.
        re.sub(r" at 0x[0-9a-fA-F]+", "", str(treedef)),
    ):
        h.update(part.encode())
        h.update(b"\0")
    h.update(hashlib.sha256(static).digest())
    for x in leaves:
        h.update(f"{tuple(x.shape)}|{x.dtype}|{bool(getattr(x, 'weak_type', False))};".encode())
    return h.hexdigest()


def _load(path: str):
    import jax

    with open(path, "rb") as f:
        data = pickle.load(f)
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise ValueError("not a jaxff exported program")
    return jax.export.deserialize(data["exported"]), data["skeleton"]


def _write_file(path: str, data: bytes) -> None:
    # jaxff._io's atomic write (a temporary beside the file, then os.replace), without its
    # fsyncs: a damaged file is ignored and written again.
    from ._io import atomic_write_bytes

    os.makedirs(os.path.dirname(path), exist_ok=True)
    atomic_write_bytes(path, data, durable=False)


def _write(path: str, blob: bytes, skeleton) -> None:
    _write_file(path, pickle.dumps(dict(format=_FORMAT, exported=blob, skeleton=skeleton), protocol=4))


def _max_bytes(environ=None) -> int:
    environ = os.environ if environ is None else environ
    raw = environ.get(MAX_BYTES_ENV, "").strip()
    try:
        return int(float(raw)) if raw else _MAX_BYTES
    except ValueError:
        _log.warning("aot: ignoring %s=%r (not a number of bytes)", MAX_BYTES_ENV, raw)
        return _MAX_BYTES


def prune(folder: str | None = None, max_bytes: int | None = None, keep: str | None = None) -> int:
    """Delete the least recently used files of the exported-program folder (default: the one
    in use) until it holds at most 80 % of `max_bytes` (default `JAXFF_AOT_MAX_BYTES`, else
    1 GiB), when it holds more than `max_bytes`. "Used" is the file's modification time: a
    file is written on export and touched when a process first reads it. Called after every
    export (an export costs 0.1–1 s; a scan of the folder, milliseconds). Files another
    process deletes meanwhile are skipped; a deleted program is exported again when needed;
    `keep` (the file just written) is never deleted.

    **Returns:** the number of files deleted."""
    folder = _folder if folder is None else folder
    budget = _max_bytes() if max_bytes is None else int(max_bytes)
    if folder is None or not os.path.isdir(folder):
        return 0
    files = []
    for dirpath, _, names in os.walk(folder):
        for name in names:
            if name.endswith((".aot", ".failed")):
                path = os.path.join(dirpath, name)
                try:
                    st = os.stat(path)
                except OSError:
                    continue
                files.append((st.st_mtime, st.st_size, path))
    total = sum(f[1] for f in files)
    if total <= budget:
        return 0
    removed = 0
    for _, size, path in sorted(files):
        if total <= 0.8 * budget:
            break
        if keep is not None and os.path.abspath(path) == os.path.abspath(keep):
            continue
        try:
            os.remove(path)
        except OSError:
            continue
        total -= size
        removed += 1
    stats["pruned"] += removed
    return removed


def _touch(path: str) -> None:
    try:
        os.utime(path)
    except OSError:  # a read-only folder: still readable
        pass


def _mark_failed(path: str, reason: str) -> None:
    # A marker beside where the program would be: later processes skip the export attempt
    # (a trace and a lowering) for this key. Best effort.
    from ._errors import JaxffInputError

    try:
        _write_file(path, reason[:2000].encode())
    except (OSError, JaxffInputError):
        pass


def _export(jitted, static, treedef, leaves):
    import equinox as eqx
    import jax

    box: dict[str, Any] = {}

    def flat(*dyn_leaves):
        args, kwargs = eqx.combine(jax.tree.unflatten(treedef, list(dyn_leaves)), static)
        out = jitted(*args, **kwargs)
        dyn, out_static = eqx.partition(out, eqx.is_array)
        out_leaves, out_def = jax.tree.flatten(dyn)
        box["skeleton"] = (out_def, out_static, [bool(getattr(x.aval, "weak_type", False)) for x in out_leaves])
        return out_leaves

    # Custom calls without JAX's cross-version compatibility guarantee (LAPACK's QR, ...) are
    # allowed: a file is only ever read by the same jax/jaxlib versions (they are in the key).
    # Host callbacks still refuse to export (they hold pointers into this process).
    checks = [jax.export.DisabledSafetyCheck.custom_call("ALL")]
    exported = jax.export.export(jax.jit(flat), disabled_checks=checks)(*leaves)
    out_def, out_static, weak = box["skeleton"]
    slots = jax.tree.unflatten(out_def, [_Slot(w) for w in weak])
    skeleton = eqx.combine(slots, out_static, is_leaf=_is_slot)
    pickle.dumps(skeleton, protocol=4)  # an unpicklable output (a local function) fails here, before writing
    blob = bytes(exported.serialize())
    # This process runs the program a later one reads back (the deserialized one): the
    # in-memory export lowers to a module that differs in its metadata, so it would be
    # another compilation-cache entry, compiled again by the next process.
    return jax.export.deserialize(bytearray(blob)), blob, skeleton


def _entry(exported, skeleton):
    # (the jitted call of the exported program, the output structure, its leaves with a
    # _Slot for each array output)
    import jax

    out_leaves, out_def = jax.tree.flatten(skeleton, is_leaf=_is_slot)
    return jax.jit(exported.call), out_def, out_leaves


def _aval(x) -> tuple:
    return (tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False)))


def _rebuild(out_def, out_leaves, outs):
    import jax

    it = iter(outs)
    new = []
    for leaf in out_leaves:
        if _is_slot(leaf):
            x = next(it)
            if leaf.weak_type:  # the plain program's weak-typed outputs stay weak
                try:
                    from jax._src.lax import lax as _lax

                    x = _lax._convert_element_type(x, x.dtype, weak_type=True)
                except (ImportError, AttributeError, TypeError):  # pragma: no cover - other JAX internals
                    pass
            new.append(x)
        else:
            new.append(leaf)
    return jax.tree.unflatten(out_def, new)


def _forget() -> None:
    """Drop this process's memos (loaded programs, failures, the fast lookup): the next call
    reads the files again, as a new process would. For tests."""
    _memo.clear()
    _fast.clear()
    _failed.clear()


def aot(jitted: F) -> F:
    """Wrap an `eqx.filter_jit` program so that its concrete calls use an exported program
    on disk when the cache is on (see the module docstring); every other call, and every
    call while the cache is off, is `jitted(*args, **kwargs)` itself.

    **Arguments:**

    - `jitted`: an `eqx.filter_jit`-wrapped function (its array leaves are its dynamic
      arguments, everything else static, as `eqx.filter_jit` splits them).

    **Returns:** the wrapped function (`__wrapped__` is `jitted`).
    """
    target = getattr(jitted, "__wrapped__", jitted)
    qualname = f"{getattr(target, '__module__', '?')}.{getattr(target, '__qualname__', repr(target))}"

    def lookup(args, kwargs):
        # The slow path: the key from the pickled static part, the memo, the file, an export.
        # Returns the entry, or None for the plain path.
        import equinox as eqx
        import jax

        dyn, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, treedef = jax.tree.flatten(dyn)
        try:
            static_b = _static_bytes(static)
        except _Refused as e:
            stats["refused"] += 1
            _log.debug("aot %s: bypass, %s", qualname, e)
            return None
        except Exception as e:  # an unpicklable static part (a jitted function, a mesh)
            stats["failed"] += 1
            _log.debug("aot %s: static part not picklable (%s)", qualname, e)
            return None
        key = _key(qualname, static_b, treedef, leaves)
        entry = _memo.get(key)
        if entry is not None:
            stats["memo"] += 1
            return entry
        if key in _failed:
            return None
        path = os.path.join(_folder or "", key[:2], key + ".aot")
        if os.path.exists(path[:-4] + ".failed"):  # this or another process could not export it
            stats["failed"] += 1
            _failed.add(key)
            return None
        if os.path.exists(path):
            try:
                exported, skeleton = _load(path)
                entry = _entry(exported, skeleton)
                stats["hit"] += 1
                _touch(path)  # recently used: `prune` deletes the least recently used first
            except Exception as e:  # truncated, corrupt, another format: export again
                stats["corrupt"] += 1
                _log.warning("aot %s: ignoring unreadable %s (%s)", qualname, path, e)
        if entry is None:
            try:
                exported, blob, skeleton = _export(jitted, static, treedef, leaves)
            except Exception as e:  # host callbacks, ...
                stats["failed"] += 1
                _failed.add(key)
                _log.debug("aot %s: export failed, plain path (%s: %s)", qualname, type(e).__name__, e)
                _mark_failed(path[:-4] + ".failed", f"{type(e).__name__}: {e}")
                return None
            stats["miss"] += 1
            try:
                _write(path, blob, skeleton)
                prune(keep=path)
            except Exception as e:  # a read-only or full disk: still this process's program
                stats["write_error"] += 1
                _log.warning("aot %s: could not write %s (%s)", qualname, path, e)
            entry = _entry(exported, skeleton)
        _memo[key] = entry
        return entry

    @functools.wraps(jitted)
    def call(*args, **kwargs):
        if _folder is None:
            return jitted(*args, **kwargs)
        import equinox as eqx
        import jax

        flat, tdef = jax.tree.flatten((args, kwargs))
        mask = tuple(eqx.is_array(x) for x in flat)
        leaves = [x for x, m in zip(flat, mask, strict=True) if m]
        if _bypass_config() or not _concrete(leaves):
            stats["bypass"] += 1
            return jitted(*args, **kwargs)
        # The in-process fast path, as `eqx.filter_jit`'s own cache: the structure, the static
        # leaves (with their types: 1, 1.0 and True are equal, not the same program) and the
        # leaves' avals; no pickling, no hashing of bytes. Unhashable static leaves: slow path.
        try:
            static_leaves = tuple((type(x), x) for x, m in zip(flat, mask, strict=True) if not m)
            # `qualname` first: two programs called with the same arguments are different programs.
            fast = (qualname, _folder, _config(), tdef, mask, static_leaves, tuple(_aval(x) for x in leaves))
            entry = _fast.get(fast, _UNSEEN)
        except TypeError:
            fast, entry = None, _UNSEEN
        if entry is _UNSEEN:
            entry = lookup(args, kwargs)
            if fast is not None:
                _fast[fast] = entry
        else:
            stats["memo" if entry is not None else "bypass"] += 1
        if entry is None:
            return jitted(*args, **kwargs)
        fn, out_def, out_leaves = entry
        return _rebuild(out_def, out_leaves, fn(*leaves))

    call.__wrapped__ = jitted  # pyright: ignore[reportAttributeAccessIssue]
    return call  # pyright: ignore[reportReturnType]
