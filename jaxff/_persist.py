"""Saving results to disk exactly: `save(result, path, **metadata)` and `load(path)`.

One `.npz` file per result: every array field bit for bit (float64 stays float64, int32
status codes stay int32), the static fields and the metadata as JSON under the key
`__jaxff__`. The metadata always holds the jaxff version and the file-format version;
add what a reader needs to trust the numbers (model, μ, epoch, tolerances). Writes go
to a unique temporary file in the target's folder that is `fsync`-ed and then renamed
(`jaxff._io.atomic_savez`), so a killed process, a full disk or a concurrent `save` to
the same path never leaves a half-written or mixed result, and a symlink at the path is
replaced, never written through. `load` refuses files written by a
different file-format version (with the versions named) and types that are not
registered (`jaxff._io.register_result`); it returns `jax.numpy` arrays in every array
field.

File layout (format 2): the array of field `f` is stored under the key `f`; a field
holding a registered result (a nested Module) is stored field by field under `f.g`,
its type named in the header's `modules`; Python scalars, strings, `None` and static
fields are in the header's `static`, keyed the same way.
"""

from __future__ import annotations

import dataclasses
import json
import os
import typing
import zipfile
import zlib

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import JaxffInputError
from ._io import atomic_savez, atomic_write, registered_results, result_name

__all__ = ["FORMAT_VERSION", "save", "load", "load_metadata", "atomic_savez", "atomic_write"]

#: Version of the on-disk layout; a loader accepts only its own. 2: nested results,
#: arrays restricted to numeric/bool dtypes, `load` returns jnp arrays.
FORMAT_VERSION = 2

_HEADER = "__jaxff__"


def _savable():
    return ", ".join(sorted(registered_results()))


def _check_registered(cls, where: str) -> str:
    name = result_name(cls)
    if registered_results().get(name) is not cls:
        raise JaxffInputError(
            f"cannot save {where}a {cls.__name__}: it is not a registered result type "
            f"(jaxff._io.register_result); savable types: {_savable()}"
        )
    return name


def _flatten(obj, prefix, arrays, static, modules):
    modules[prefix] = _check_registered(type(obj), f"field {prefix!r} holding " if prefix else "")
    hints, dims, strict = _hints(type(obj)), {}, modules[prefix].startswith("jaxff.")
    for f in dataclasses.fields(obj):
        key = f"{prefix}.{f.name}" if prefix else f.name
        v = getattr(obj, f.name)
        if f.metadata.get("static", False) or v is None:
            try:
                json.dumps(v)
            except (TypeError, ValueError):
                raise JaxffInputError(f"cannot save the static field {key!r}: {v!r} is not JSON-serialisable") from None
            static[key] = v
        elif isinstance(v, (str, bool, int, float)) and not hasattr(v, "shape"):
            static[key] = v  # a Python scalar comes back as the same Python scalar
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            _flatten(v, key, arrays, static, modules)
        elif isinstance(v, (np.ndarray, np.generic, jax.Array)):
            a = np.asarray(v)
            if a.dtype.kind not in "biufc":
                raise JaxffInputError(f"cannot save field {key!r}: dtype {a.dtype} (only numeric and bool arrays)")
            _check_array("cannot save", key, a, hints.get(f.name), dims, strict)  # what load would refuse
            arrays[key] = a
        else:
            raise JaxffInputError(
                f"cannot save field {key!r} of type {type(v).__name__} (arrays, Python scalars, strings, None, "
                "or a registered result)"
            )


def save(result, path: str | os.PathLike, **metadata) -> None:
    """Write a registered jaxff result to `path` (`.npz`), bit for bit.

    **Arguments:**

    - `result`: a registered result (`jaxff._io.registered_results()`: `PeriodicOrbit`,
      `OrbitFamily`, `FormationDesign`, `FormationScan`, `FormationSweep`, `FormationMetrics`,
      `AlphaOptimisation`, `leo.LEODesign`, `leo.RelativeTrajectory`, `leo.KeepingResult`, …).
    - `path`: the file, written atomically and durably (a unique temporary file beside
      it, `fsync`, a rename; a symlink at `path` is replaced, not followed). A missing
      folder, a folder as `path` or a name over the file system's NAME_MAX (255 bytes)
      is a `JaxffInputError`; a failed write (e.g. a full disk) raises its `OSError` and
      leaves any previous file at `path` intact.
    - `metadata`: JSON-serialisable values a reader needs
      (e.g. `model="cr3bp", mu=..., epoch_jd=..., tolerances=dict(rtol=1e-12)`).
    """
    from . import __version__

    if not (dataclasses.is_dataclass(result) and not isinstance(result, type)):
        raise JaxffInputError(f"cannot save a {type(result).__name__}; savable types: {_savable()}")
    arrays, static, modules = {}, {}, {}
    _flatten(result, "", arrays, static, modules)
    try:
        meta = json.dumps(
            dict(
                format="jaxff",
                format_version=FORMAT_VERSION,
                jaxff_version=__version__,
                type=modules.pop(""),
                modules=modules,
                static=static,
                metadata=metadata,
            )
        )
    except TypeError as e:
        raise JaxffInputError(f"metadata must be JSON-serialisable (numbers, strings, lists, dicts): {e}") from None
    if _HEADER in arrays:
        raise JaxffInputError(f"a field may not be called {_HEADER}")
    atomic_savez(path, **{_HEADER: np.array(meta)}, **arrays)


def _read(path, f):
    # The header and the archive of an open file: every way a file can be damaged or
    # foreign (truncated, a bad CRC, not a zip, a header that is not a JSON object) is a
    # JaxffInputError naming the file.
    d = np.load(f, allow_pickle=False)
    if not hasattr(d, "files"):
        raise JaxffInputError(f"{path} is not a jaxff result file (a single array, not an archive)")
    if _HEADER not in d.files:
        raise JaxffInputError(f"{path} is not a jaxff result file (no {_HEADER} header)")
    head = d[_HEADER]
    if head.dtype.kind != "U" or head.shape != ():
        raise JaxffInputError(f"{path} has a malformed header (a {head.dtype} array, not a JSON string)")
    head = json.loads(str(head))
    if not isinstance(head, dict):
        raise JaxffInputError(f"{path} has a malformed header (JSON {type(head).__name__}, not an object)")
    return head, d


_DAMAGED = (OSError, ValueError, EOFError, KeyError, IndexError, TypeError, zipfile.BadZipFile, zlib.error)


def _damaged(path, e):
    return JaxffInputError(f"cannot read {path}: damaged or not a jaxff result file ({type(e).__name__}: {e})")


def load_metadata(path: str | os.PathLike) -> dict:
    """The JSON header of a saved result: format and jaxff versions, type, metadata.
    A missing, truncated or foreign file raises `JaxffInputError`."""
    try:
        with open(path, "rb") as f:
            head, d = _read(path, f)
            d.close()
            return head
    except JaxffInputError:
        raise
    except _DAMAGED as e:
        raise _damaged(path, e) from None


def _as_jnp(path, key, a):
    wide = a.dtype.itemsize > (8 if a.dtype.kind == "c" else 4)
    if a.dtype.kind in "iufc" and wide and not jax.config.read("jax_enable_x64"):
        raise JaxffInputError(
            f"{path}: field {key!r} is {a.dtype}; enable 64-bit JAX "
            '(jax.config.update("jax_enable_x64", True)) before load, or it would be rounded'
        )
    return jnp.asarray(a)


_KINDS = {"float": "f", "int": "iu", "bool": "b", "complex": "c"}


def _hints(cls):
    try:
        return typing.get_type_hints(cls)
    except Exception:  # an annotation that does not resolve: no per-field checks
        return {}


def _check_array(path, key, a, hint, dims, strict):
    # Every result jaxff computes is float64 (it refuses to run without x64): in a jaxff
    # type (`strict`) a narrower float is a file written otherwise, or edited. A jaxtyping
    # annotation (Float[Array, "*batch 6"]) fixes the kind and the trailing shape; a name
    # is bound across the fields of one result, and a stacked (vmapped) result may add
    # leading dimensions. `save` runs the same checks, so it never writes what `load` refuses.
    if strict and a.dtype.kind in "fc" and a.dtype.name not in ("float64", "complex128"):
        raise JaxffInputError(f"{path}: field {key!r} is {a.dtype}; jaxff results are float64 (file edited?)")
    dtypes, dim_str = getattr(hint, "dtypes", None), getattr(hint, "dim_str", None)
    if dtypes is None or dim_str is None:
        return
    names = [str(t) for t in dtypes] if isinstance(dtypes, (tuple, list)) else []  # Shaped: any dtype
    want = "".join(k for kind, k in _KINDS.items() if any(t.startswith(kind) for t in names))
    if want and a.dtype.kind not in want:
        raise JaxffInputError(f"{path}: field {key!r} is {a.dtype}, its type says {hint.__name__}")
    tokens = dim_str.split()
    variadic = bool(tokens) and tokens[0].startswith(("*", "..."))
    fixed = tokens[1:] if variadic else tokens
    if a.ndim < len(fixed):
        raise JaxffInputError(f"{path}: field {key!r} has shape {a.shape}, its type says ({dim_str})")
    lead, tail = a.shape[: a.ndim - len(fixed)], a.shape[a.ndim - len(fixed) :]
    lead_name = (tokens[0].lstrip("*.") or "...") if variadic else "<stack>"
    bound = [(lead_name, lead)] if lead_name != "..." else []
    for tok, n in zip(fixed, tail):
        if tok.isdigit():
            if int(tok) != n:
                raise JaxffInputError(f"{path}: field {key!r} has shape {a.shape}, its type says ({dim_str})")
        elif tok not in ("_", "..."):
            bound.append((tok, n))
    for name, n in bound:
        if dims.setdefault(name, n) != n:
            raise JaxffInputError(
                f"{path}: field {key!r} has shape {a.shape}: {name} = {n}, another field has {name} = {dims[name]}"
            )


def _check_static(path, key, value, hint):
    if hint in (str, bool, int, float):
        ok = isinstance(value, hint) and not (hint is int and isinstance(value, bool))
        ok = ok or (hint is float and isinstance(value, int) and not isinstance(value, bool))
        if not ok:
            raise JaxffInputError(f"{path}: field {key!r} is {value!r}, its type says {hint.__name__}")


def _as_tuple(v):
    return tuple(_as_tuple(x) for x in v) if isinstance(v, list) else v


def _build(path, cls, prefix, head, d, used):
    obj = object.__new__(cls)  # the stored fields as they were: no __init__, no converters
    hints, dims, strict = _hints(cls), {}, result_name(cls).startswith("jaxff.")
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        hint = hints.get(f.name)
        if key in head["static"]:
            value = head["static"][key]
            if (hint is tuple or typing.get_origin(hint) is tuple) and isinstance(value, list):
                value = _as_tuple(value)  # JSON has no tuples: a tuple field comes back a tuple
            _check_static(path, key, value, hint)
            used.add(key)
        elif key in head["modules"]:
            sub = registered_results().get(str(head["modules"][key]))
            if sub is None:
                raise JaxffInputError(f"{path} holds an unknown result type {head['modules'][key]!r} in {key!r}")
            used.add(key)
            value = _build(path, sub, key, head, d, used)
        elif key in d.files:
            a = d[key]
            _check_array(path, key, a, hint, dims, strict)
            value = _as_jnp(path, key, a)
            used.add(key)
        else:
            raise JaxffInputError(f"{path} lacks the field {key!r} of {cls.__name__}")
        object.__setattr__(obj, f.name, value)
    return obj


def load(path: str | os.PathLike):
    """Read a result written by `save`: its registered type, every array field a
    `jax.numpy` array bit for bit (dtype and shape kept; needs 64-bit JAX for float64),
    Python scalars, strings and static fields as saved.

    The file is opened once (a concurrent `save` to the same path, being a rename, gives
    the old file or the new one whole). Refused with a `JaxffInputError`: a missing,
    truncated or corrupt file (bad CRC), a malformed header, another file-format
    version, an unregistered type, fields the type lacks or does not have, a float
    field narrower than float64, and an array whose dtype kind or shape disagrees with
    the type's jaxtyping annotation (`Float[Array, "*batch 6"]`). (A float field narrower
    than float64 is refused in jaxff's own types only; `save` refuses the same.)"""
    try:
        with open(path, "rb") as f:
            head, d = _read(path, f)
            with d:
                return _load(path, head, d)
    except JaxffInputError:
        raise
    except _DAMAGED as e:
        raise _damaged(path, e) from None


def _load(path, head, d):
    if head.get("format") != "jaxff":
        raise JaxffInputError(f"{path} is not a jaxff result file")
    if head.get("format_version") != FORMAT_VERSION:
        raise JaxffInputError(
            f"{path} was written in jaxff file format {head.get('format_version')} (jaxff {head.get('jaxff_version')}); "
            f"this jaxff reads format {FORMAT_VERSION} only"
        )
    if not (isinstance(head.get("static"), dict) and isinstance(head.get("modules"), dict)):
        raise JaxffInputError(f"{path} has a malformed header (no 'static' and 'modules' tables)")
    cls = registered_results().get(str(head.get("type")))
    if cls is None:
        raise JaxffInputError(
            f"{path} holds an unknown result type {head.get('type')!r} (not registered); loadable types: {_savable()}"
        )
    used: set[str] = set()
    obj = _build(path, cls, "", head, d, used)
    extra = sorted((set(d.files) | set(head["static"]) | set(head["modules"])) - used - {_HEADER})
    if extra:
        raise JaxffInputError(
            f"{path} holds fields {extra} that {cls.__name__} does not have (written by another jaxff version?)"
        )
    return obj
