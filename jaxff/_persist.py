"""Saving results to disk exactly: `save(result, path, **metadata)` and `load(path)`.

One `.npz` file per result: every array field bit for bit (float64 stays float64, int32
status codes stay int32), the static fields and the metadata as JSON under the key
`__jaxff__`. The metadata always holds the jaxff version and the file-format version;
add what a reader needs to trust the numbers (model, μ, epoch, tolerances). Writes go
to a temporary file that is then renamed (`jaxff._io.atomic_savez`), so a killed
process never leaves a half-written result. `load` refuses files written by a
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
      `OrbitFamily`, `FormationDesign`, `FormationScan`, `FormationMetrics`,
      `AlphaOptimisation`, `leo.LEODesign`, `leo.RelativeTrajectory`, `leo.KeepingResult`, …).
    - `path`: the file, written atomically (a temporary file, then a rename).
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


def load_metadata(path: str | os.PathLike) -> dict:
    """The JSON header of a saved result: format and jaxff versions, type, metadata."""
    try:
        with np.load(path, allow_pickle=False) as d:
            if _HEADER not in d.files:
                raise JaxffInputError(f"{path} is not a jaxff result file (no {_HEADER} header)")
            return json.loads(str(d[_HEADER]))
    except JaxffInputError:
        raise
    except (OSError, ValueError) as e:
        raise JaxffInputError(f"cannot read {path}: {e}") from None


def _as_jnp(path, key, a):
    wide = a.dtype.itemsize > (8 if a.dtype.kind == "c" else 4)
    if a.dtype.kind in "iufc" and wide and not jax.config.read("jax_enable_x64"):
        raise JaxffInputError(
            f"{path}: field {key!r} is {a.dtype}; enable 64-bit JAX "
            '(jax.config.update("jax_enable_x64", True)) before load, or it would be rounded'
        )
    return jnp.asarray(a)


def _build(path, cls, prefix, head, d, used):
    obj = object.__new__(cls)  # the stored fields as they were: no __init__, no converters
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        if key in head["static"]:
            value = head["static"][key]
        elif key in head["modules"]:
            sub = registered_results().get(head["modules"][key])
            if sub is None:
                raise JaxffInputError(f"{path} holds an unknown result type {head['modules'][key]!r} in {key!r}")
            value = _build(path, sub, key, head, d, used)
        elif key in d.files:
            value = _as_jnp(path, key, d[key])
            used.add(key)
        else:
            raise JaxffInputError(f"{path} lacks the field {key!r} of {cls.__name__}")
        object.__setattr__(obj, f.name, value)
    return obj


def load(path: str | os.PathLike):
    """Read a result written by `save`: its registered type, every array field a
    `jax.numpy` array bit for bit (dtype and shape kept; needs 64-bit JAX for float64),
    Python scalars, strings and static fields as saved."""
    head = load_metadata(path)
    if head.get("format") != "jaxff":
        raise JaxffInputError(f"{path} is not a jaxff result file")
    if head.get("format_version") != FORMAT_VERSION:
        raise JaxffInputError(
            f"{path} was written in jaxff file format {head.get('format_version')} (jaxff {head.get('jaxff_version')}); "
            f"this jaxff reads format {FORMAT_VERSION} only"
        )
    cls = registered_results().get(str(head.get("type")))
    if cls is None:
        raise JaxffInputError(
            f"{path} holds an unknown result type {head.get('type')!r} (not registered); loadable types: {_savable()}"
        )
    used: set[str] = set()
    with np.load(path, allow_pickle=False) as d:
        obj = _build(path, cls, "", head, d, used)
        extra = sorted(set(d.files) - used - {_HEADER})
    if extra:
        raise JaxffInputError(
            f"{path} holds fields {extra} that {cls.__name__} does not have (written by another jaxff version?)"
        )
    return obj
