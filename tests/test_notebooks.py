"""Every notebook under notebooks/ executes top to bottom (at reduced size)."""

import pathlib
import re

import jax
import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted(pathlib.Path(__file__).resolve().parent.parent.joinpath("notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("JAXFF_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # The kernel shares the suite's persistent compilation cache and its setting (every program
    # written: tests/conftest.py), so the programs the tests compiled (and a rerun's) are not
    # compiled again.
    cache = jax.config.jax_compilation_cache_dir
    if cache:
        monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", cache)
        monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    # Equinox's compiled checks (diffrax's SaveAt(ts) checks, `throw=True` inside jit) are
    # host callbacks, and JAX does not cache a program with one: with EQX_ON_ERROR=nan they
    # return NaN instead, and the kernel's programs come from the cache on a rerun (measured,
    # 04b at reduced size: 52 s of CPU → 30 s). jaxff's eager `throw=True` still raises
    # (a Python check), jaxff checks `ts` in Python, and a check that would have raised
    # shows up as a NaN, which the outputs must not contain (the stored ones have none).
    if cache:  # only worth it where programs are cached
        monkeypatch.setenv("EQX_ON_ERROR", "nan")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"
    ]
    assert not errors
    printed = "\n".join(
        o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )
    nans = re.findall(r".{0,80}\bnan\b.{0,20}", printed, flags=re.IGNORECASE)
    assert not nans, nans[:5]


def test_there_are_notebooks():
    assert any(p.name.startswith("02_") for p in NOTEBOOKS)
