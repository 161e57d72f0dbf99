"""JAX's persistent compilation cache, in the user's cache folder.

`enable_compilation_cache` is what the `jaxff` command (first thing in `main`, before
anything is compiled) and the notebooks (their set-up cell) call; importing jaxff does not
call it: a library changes no global JAX setting by being imported.
"""

from __future__ import annotations

import os

__all__ = ["CACHE_ENV", "cache_folder", "enable_compilation_cache"]

#: The environment variable that names jaxff's compilation-cache folder (an empty value
#: turns the cache off).
CACHE_ENV = "JAXFF_CACHE_DIR"

#: Programs that compile in less than this many seconds are not written to the cache.
#: JAX's own default is 1 s; `jaxff design` compiles ~70 programs of 0.01–1 s each (3.7 s
#: of its warm run went to the 60 under 0.1 s), so jaxff keeps every program (the whole
#: design run's cache is 0.5 MB).
MIN_COMPILE_TIME_SECS = 0.0


def _default_folder(environ) -> str:
    # The XDG base-directory rule: $XDG_CACHE_HOME if it is set to an absolute path
    # (a relative one is to be ignored), else ~/.cache.
    xdg = environ.get("XDG_CACHE_HOME", "")
    base = xdg if os.path.isabs(xdg) else os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxff")


def cache_folder(environ=None) -> str | None:
    """The folder `enable_compilation_cache()` uses, from the environment (default
    `os.environ`); `None` means the cache is off.

    **Arguments:**

    - `environ`: a mapping of environment variables (default `os.environ`).

    **Returns:** `$JAXFF_CACHE_DIR` when that variable is set (its empty value: `None`,
    off); else `$JAX_COMPILATION_CACHE_DIR` when set (JAX's own variable, which the test
    suite and the notebook tests use); else `$XDG_CACHE_HOME/jaxff` when `XDG_CACHE_HOME`
    is an absolute path; else `~/.cache/jaxff`. The path is made absolute, `~` expanded.
    """
    environ = os.environ if environ is None else environ
    if CACHE_ENV in environ:
        value = environ[CACHE_ENV]
    elif environ.get("JAX_COMPILATION_CACHE_DIR"):
        value = environ["JAX_COMPILATION_CACHE_DIR"]
    else:
        value = _default_folder(environ)
    if not value:
        return None
    return os.path.abspath(os.path.expanduser(value))


def enable_compilation_cache(path: str | os.PathLike[str] | None = None) -> str | None:
    """Turn on JAX's persistent compilation cache, so that a program compiled once (a
    solver's `jit`, a `vmap`ped scan) is read back from disk in later processes instead of
    compiled again.

    The folder (first that applies):

    1. `path`, when given;
    2. the environment variable `JAXFF_CACHE_DIR`; set to the empty string it turns the
       cache off: this function then changes nothing and returns `None`;
    3. a folder already configured for JAX in this process (`jax_compilation_cache_dir`,
       set by `jax.config.update` or by JAX's `JAX_COMPILATION_CACHE_DIR` variable): kept
       with its options, so a test suite's or a notebook test's folder is not redirected;
    4. `$XDG_CACHE_HOME/jaxff` when `XDG_CACHE_HOME` is an absolute path, else
       `~/.cache/jaxff` (the XDG base-directory rule).

    The JAX options it sets: `jax_compilation_cache_dir` (the folder, created if missing)
    and `jax_persistent_cache_min_compile_time_secs` = 0 (JAX's default, 1 s, would skip
    most of jaxff's programs, which compile in 0.01–1 s each), unless that option was set
    through its environment variable `JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`.
    `jax_persistent_cache_min_entry_size_bytes` keeps JAX's default (0: no size limit).
    The cache folder grows without limit (JAX's `jax_compilation_cache_max_size`
    is not set); deleting it is always safe. A cache holds executable code: do not share
    the folder with users you do not trust (JAX's warning).

    Call it before the first computation, as the `jaxff` command does; called later, it
    still applies to the programs compiled from then on. The library never calls it on
    import.

    **Arguments:**

    - `path`: the cache folder (default: the rule above).

    **Returns:** the folder in use (an absolute path), or `None` when the cache is off.
    """
    import jax

    if path is None and CACHE_ENV not in os.environ:
        configured = jax.config.jax_compilation_cache_dir  # pyright: ignore[reportAttributeAccessIssue]
        if configured:
            # Already configured (a test suite, JAX_COMPILATION_CACHE_DIR): left as it is.
            return os.path.abspath(configured)
    folder = cache_folder() if path is None else os.path.abspath(os.path.expanduser(os.fspath(path)))
    if folder is None:
        return None
    os.makedirs(folder, exist_ok=True)
    current = jax.config.jax_compilation_cache_dir  # pyright: ignore[reportAttributeAccessIssue]
    jax.config.update("jax_compilation_cache_dir", folder)
    if current is not None and os.path.abspath(current) != folder:
        # JAX opens its cache once per process, at the first compilation; another folder
        # takes effect after a reset (JAX's public API).
        from jax.experimental.compilation_cache import compilation_cache as cc

        cc.reset_cache()
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_SECS)
    return folder
