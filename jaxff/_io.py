"""Leaf I/O: atomic file writes and the registry of savable result types.

This module imports nothing from jaxff but `_errors`, so any module may import it
(`formation/_scan.py` writes its checkpoints with `atomic_savez`; `_persist.save/load`
look types up in the registry) without an import cycle.

A result type becomes savable with `jaxff.save` / `jaxff.load` by registering it:

    @register_result
    class MyResult(eqx.Module): ...

or, for a class defined elsewhere, `register_result(MyResult)` once at import (the
subpackages register their result types in their `__init__.py`). `load` only ever
builds registered types: it never imports a module or evaluates a name from a file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from ._errors import JaxffInputError

__all__ = ["atomic_savez", "atomic_write", "register_result", "registered_results", "result_name"]

_T = TypeVar("_T", bound=type)

#: name → type of every savable result (filled by `register_result`).
_REGISTRY: dict[str, type] = {}


def result_name(cls: type) -> str:
    """The name a result type is saved under: its public package and class name,
    e.g. `jaxff.periodic.PeriodicOrbit` for `jaxff.periodic._correct.PeriodicOrbit`."""
    return f"{cls.__module__.split('._')[0]}.{cls.__qualname__}"


def register_result(cls: _T) -> _T:
    """Class decorator (or plain call): make the dataclass/`eqx.Module` result type `cls`
    savable with `jaxff.save` and loadable with `jaxff.load`; returns `cls` unchanged.

    Registering the same class twice is a no-op; a different class under a name already
    taken is refused (two savable types may not share a name)."""
    if not (isinstance(cls, type) and hasattr(cls, "__dataclass_fields__")):
        raise JaxffInputError(f"register_result takes a dataclass or eqx.Module type; got {cls!r}")
    name = result_name(cls)
    other = _REGISTRY.get(name)
    if other is not None and other is not cls:
        raise JaxffInputError(f"a different result type is already registered as {name!r}")
    _REGISTRY[name] = cls
    return cls


def registered_results() -> dict[str, type]:
    """A copy of the registry: saved name → result type."""
    return dict(_REGISTRY)


def atomic_write(path: str | os.PathLike, write: Callable[[str], object], suffix: str = "") -> None:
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


def atomic_savez(path: str | os.PathLike, **arrays: Any) -> None:
    """`np.savez(path, **arrays)` (array-likes) through a temporary file and an atomic rename."""
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays), ".npz")
