"""Leaf I/O: atomic, durable file writes, folder locks and the registry of savable
result types.

This module imports nothing from jaxff but `_errors`, so any module may import it
(`formation/_scan.py` writes its checkpoints with `atomic_savez` and locks their folder
with `folder_lock`; `_persist.save/load` look types up in the registry) without an
import cycle.

A result type becomes savable with `jaxff.save` / `jaxff.load` by registering it:

    @register_result
    class MyResult(eqx.Module): ...

or, for a class defined elsewhere, `register_result(MyResult)` once at import (the
subpackages register their result types in their `__init__.py`). `load` only ever
builds registered types: it never imports a module or evaluates a name from a file.

**Atomic writes** (`atomic_savez`, `atomic_write_bytes`, `atomic_write`): the data go to
a new temporary file in the target's own folder (`tempfile.mkstemp`: a name no other
thread or process can get, created with `O_EXCL`, so never through a symlink), named
`<name>.tmp-<8 random characters><suffix>` with `<name>` shortened so the whole fits the
folder's NAME_MAX (255 bytes); the file is `fsync`-ed, renamed onto the target
(`os.replace`: atomic on POSIX; a symlink at the target is replaced, never followed),
and the folder is `fsync`-ed so the rename survives a power loss. Readers see the old
file or the new one, never a mixture; a failed write (full disk, a kill) leaves the old
file and, but for a SIGKILL, no temporary (`remove_temporaries` cleans those).
"""

from __future__ import annotations

import contextlib
import errno
import glob
import io
import os
import socket
import tempfile
import warnings
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import numpy as np

from ._errors import JaxffInputError, JaxffWarning

__all__ = [
    "atomic_savez",
    "atomic_savez_arrays",
    "atomic_write",
    "atomic_write_bytes",
    "folder_lock",
    "register_result",
    "registered_results",
    "remove_temporaries",
    "result_name",
]

_T = TypeVar("_T", bound=type)

#: name → type of every savable result (filled by `register_result`).
_REGISTRY: dict[str, type] = {}

#: The part of every temporary file's name that marks it as one (`remove_temporaries`).
TMP_MARK = ".tmp-"
_RANDOM = 8  # characters mkstemp adds


def _read_umask() -> int:
    # The process umask, read without changing it where Linux shows it (os.umask both
    # reads and sets, which would race with other threads creating files).
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import: new files get 0o666 & ~umask, as open() gives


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


def _name_max(folder: str) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _check_target(path: str) -> tuple[str, str]:
    # The target's folder and name, refused up front where no write could succeed.
    folder, name = os.path.split(os.path.abspath(path))
    if not name or os.path.isdir(path) and not os.path.islink(path):
        raise JaxffInputError(f"cannot write {path}: it is a folder; give a file name")
    if not os.path.isdir(folder):
        raise JaxffInputError(f"cannot write {path}: the folder {folder} does not exist")
    limit = _name_max(folder)
    if len(os.fsencode(name)) > limit:
        raise JaxffInputError(
            f"cannot write {path}: its name is {len(os.fsencode(name))} bytes, the file system allows {limit}"
        )
    return folder, name


def _tmp_prefix(name: str, suffix: str, limit: int) -> str:
    # `<name>.tmp-`, `name` cut (at a character boundary) so that prefix + mkstemp's random
    # characters + suffix fit NAME_MAX: a 255-byte target still gets a temporary beside it.
    room = limit - len(os.fsencode(TMP_MARK + suffix)) - _RANDOM
    while len(os.fsencode(name)) > room:
        name = name[:-1]
    return name + TMP_MARK


class _FdWriter(io.RawIOBase):
    # A seekable binary file on a descriptor, every write through os.write (so np.savez's
    # zip writer reaches the descriptor without a second open by name).
    def __init__(self, fd: int):
        self.fd = fd

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def write(self, b) -> int:  # type: ignore[override]
        view = memoryview(b).cast("B")
        done = 0
        while done < len(view):
            done += os.write(self.fd, view[done:])
        return done

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return os.lseek(self.fd, offset, whence)

    def tell(self) -> int:
        return os.lseek(self.fd, 0, os.SEEK_CUR)

    def close(self) -> None:  # the descriptor belongs to _atomic
        super().close()


def _fsync_folder(folder: str) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder; the rename is still atomic
        pass
    finally:
        os.close(fd)


def _atomic(path: str | os.PathLike, suffix: str, write_fd=None, write_name=None, durable: bool = True) -> None:
    path = os.fspath(path)
    folder, name = _check_target(path)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(name, suffix, _name_max(folder)), suffix=suffix, dir=folder)
    try:
        try:
            os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0o600 → what open() would give
            if write_fd is not None:
                write_fd(fd)
        finally:
            os.close(fd)
        if write_name is not None:
            write_name(tmp)
        if write_name is not None and durable:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
    if durable:
        _fsync_folder(folder)


def _write_fsync(fd: int, write: Callable[[io.RawIOBase], object], durable: bool = True) -> None:
    with _FdWriter(fd) as f:
        write(f)
    if durable:
        os.fsync(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, durable: bool = True) -> None:
    """Write `data` to `path` atomically and durably (see the module docstring): a
    temporary file beside it, `fsync`, rename, `fsync` of the folder. `durable=False`
    skips the two `fsync`s (still atomic against a killed process): for caches, whose
    reader ignores a damaged file and writes it again."""
    _atomic(path, "", write_fd=lambda fd: _write_fsync(fd, lambda f: f.write(data), durable), durable=durable)


def atomic_write(path: str | os.PathLike, write: Callable[[str], object], suffix: str = "") -> None:
    """Call `write(tmp)` for a new temporary file `tmp` beside `path` (already created,
    empty; `write` may reopen it by name), then `fsync` it and rename it onto `path`
    atomically; the temporary is removed if `write` fails. `suffix` keeps writers that
    append an extension (np.save adds .npy, np.savez .npz) from renaming the file."""
    _atomic(path, suffix, write_name=write)


def atomic_savez(path: str | os.PathLike, **arrays: Any) -> None:
    """`np.savez(path, **arrays)` (array-likes, no pickles) atomically and durably: written
    through the temporary file's own descriptor, `fsync`-ed, renamed onto `path`, the
    folder `fsync`-ed."""
    atomic_savez_arrays(path, arrays)


def atomic_savez_arrays(path: str | os.PathLike, arrays: dict[str, Any], *, durable: bool = True) -> None:
    """`atomic_savez(path, **arrays)`; `durable=False` skips its two `fsync`s (still
    atomic against a killed process; after a power loss the file may be missing or
    damaged): for files whose reader verifies them and can recompute them, such as
    checkpoint chunks."""

    def write(fd):
        _write_fsync(fd, lambda f: np.savez(f, allow_pickle=False, **arrays), durable)

    _atomic(path, ".npz", write_fd=write, durable=durable)


def remove_temporaries(folder: str | os.PathLike) -> list[str]:
    """Remove the temporary files (`*.tmp-*`) that a killed writer left in `folder`; returns
    their paths. Call it only while no other writer uses the folder (`folder_lock`)."""
    removed = []
    for p in sorted(glob.glob(os.path.join(glob.escape(os.fspath(folder)), f"*{TMP_MARK}*"))):
        if os.path.isfile(p) or os.path.islink(p):
            with contextlib.suppress(FileNotFoundError):
                os.remove(p)  # a symlink is removed, not its target
                removed.append(p)
    return removed


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _holder(path: str) -> str:
    try:
        with open(path) as f:
            text = f.read(200).split()
    except OSError:
        return "another process"
    pid = text[0] if text and text[0].isdigit() else None
    host = text[1] if len(text) > 1 else "?"
    if pid is None:
        return "another process"
    return f"process {pid} on {host}"


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, what: str = "folder") -> Iterator[str]:
    """Hold an exclusive lock on `folder` for the `with` block: the file `folder/jaxff.lock`
    (created if absent, never through a symlink), locked with `flock(LOCK_EX | LOCK_NB)` and
    holding `<pid> <host>` of its holder. A second writer — another process or another
    thread — is refused at once with a `JaxffInputError` naming the holder. The kernel
    drops the lock when its holder exits, however it dies, so a lock file left by a dead
    process (a SIGKILL, a crash) is stale and simply taken over. The lock file is left in
    place on exit (removing it would let a waiter lock a deleted file). Yields the lock
    file's path. Where the file system offers no `flock`, warns and proceeds unlocked."""
    import fcntl

    folder = os.fspath(folder)
    path = os.path.join(folder, "jaxff.lock")
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o666 & ~_UMASK)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise JaxffInputError(f"cannot lock the {what} {folder}: {path} is a symlink; remove it") from None
        raise JaxffInputError(f"cannot lock the {what} {folder}: {e.strerror}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                warnings.warn(
                    f"the {what} {folder} cannot be locked ({e.strerror}): make sure no other writer uses it",
                    JaxffWarning,
                    stacklevel=3,
                )
            else:
                raise JaxffInputError(
                    f"the {what} {folder} is in use by {_holder(path)} (lock {path}); wait for it to finish, "
                    "or use another folder"
                ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        yield path
    finally:
        os.close(fd)  # releases the flock
