"""Saving results to disk exactly: `save(result, path, **metadata)` and `load(path)`.

One `.npz` file per result: every array field bit for bit (float64 stays float64), the
static fields and the metadata as JSON under the key `__jaxff__`. The metadata always
holds the jaxff version and the file-format version; add what a reader needs to trust
the numbers (model, μ, epoch, tolerances). Writes go to a temporary file that is then
renamed, so a killed process never leaves a half-written result. `load` refuses files
written by a different file-format version (with the versions named) and types it
does not know.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from ._errors import JaxffInputError

__all__ = ["FORMAT_VERSION", "save", "load", "load_metadata", "atomic_savez", "atomic_write"]

#: Version of the on-disk layout; a loader accepts only its own.
FORMAT_VERSION = 1


def _registry():
    # The result types that can be saved (an explicit list: `load` never imports by name).
    from .formation._metrics import FormationMetrics
    from .formation._optics import FormationDesign
    from .formation._optimise import AlphaOptimisation
    from .formation._scan import FormationScan
    from .leo._design import LEODesign
    from .leo._dynamics import RelativeTrajectory
    from .leo._keeping import LEOKeepingResult
    from .periodic._correct import PeriodicOrbit
    from .periodic._family import OrbitFamily

    types = (
        PeriodicOrbit,
        OrbitFamily,
        FormationDesign,
        FormationScan,
        FormationMetrics,
        AlphaOptimisation,
        LEODesign,
        RelativeTrajectory,
        LEOKeepingResult,
    )
    return {f"{t.__module__.split('._')[0]}.{t.__name__}": t for t in types}


def _name(obj):
    return f"{type(obj).__module__.split('._')[0]}.{type(obj).__name__}"


def atomic_write(path, write, suffix="") -> None:
    """Call `write(tmp)` for a temporary file beside `path`, then rename it onto `path`
    atomically; the temporary is removed if `write` fails. `suffix` keeps writers that
    append an extension (np.save adds .npy, np.savez .npz) from renaming the file."""
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}{suffix}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_savez(path, **arrays) -> None:
    """`np.savez` to `path` through a temporary file and an atomic rename."""
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays), ".npz")


def save(result, path, **metadata) -> None:
    """Write a jaxff result (`PeriodicOrbit`, `OrbitFamily`, `FormationDesign`, `FormationScan`,
    `FormationMetrics`, `AlphaOptimisation`, `leo.LEODesign`, `leo.RelativeTrajectory`,
    `leo.KeepingResult`) to `path` (`.npz`), with JSON-serialisable `metadata`
    (e.g. `model="cr3bp", mu=..., epoch_jd=..., tolerances=dict(rtol=1e-12)`)."""
    from . import __version__

    name = _name(result)
    if name not in _registry():
        raise JaxffInputError(f"cannot save a {type(result).__name__}; savable types: {', '.join(sorted(_registry()))}")
    arrays, static = {}, {}
    for f in dataclasses.fields(result):
        v = getattr(result, f.name)
        if f.metadata.get("static", False) or isinstance(v, (str, bool, int, float)) and not hasattr(v, "shape"):
            static[f.name] = v
        elif v is None:
            static[f.name] = None
        else:
            arrays[f.name] = np.asarray(v)
    try:
        meta = json.dumps(
            dict(
                format="jaxff",
                format_version=FORMAT_VERSION,
                jaxff_version=__version__,
                type=name,
                static=static,
                metadata=metadata,
            )
        )
    except TypeError as e:
        raise JaxffInputError(f"metadata must be JSON-serialisable (numbers, strings, lists, dicts): {e}") from None
    if "__jaxff__" in arrays:
        raise JaxffInputError("a field may not be called __jaxff__")
    atomic_savez(path, __jaxff__=np.array(meta), **arrays)


def load_metadata(path) -> dict:
    """The JSON header of a saved result: format and jaxff versions, type, metadata."""
    try:
        with np.load(path, allow_pickle=False) as d:
            if "__jaxff__" not in d.files:
                raise JaxffInputError(f"{path} is not a jaxff result file (no __jaxff__ header)")
            return json.loads(str(d["__jaxff__"]))
    except JaxffInputError:
        raise
    except (OSError, ValueError) as e:
        raise JaxffInputError(f"cannot read {path}: {e}") from None


def load(path):
    """Read a result written by `save`; arrays come back bit for bit (as NumPy arrays)."""
    head = load_metadata(path)
    if head.get("format") != "jaxff":
        raise JaxffInputError(f"{path} is not a jaxff result file")
    if head.get("format_version") != FORMAT_VERSION:
        raise JaxffInputError(
            f"{path} was written in jaxff file format {head.get('format_version')} (jaxff {head.get('jaxff_version')}); "
            f"this jaxff reads format {FORMAT_VERSION} only"
        )
    reg = _registry()
    cls = reg.get(head.get("type"))
    if cls is None:
        raise JaxffInputError(f"{path} holds an unknown result type {head.get('type')!r}")
    obj = object.__new__(cls)
    with np.load(path, allow_pickle=False) as d:
        for f in dataclasses.fields(cls):
            if f.name in head["static"]:
                value = head["static"][f.name]
            elif f.name in d.files:
                value = d[f.name]
            else:
                raise JaxffInputError(f"{path} lacks the field {f.name!r} of {cls.__name__}")
            object.__setattr__(obj, f.name, value)
    return obj
