"""Bad input gets a clear error, never a NaN orbit (issue 9): every case of
tools/invalid_inputs_table.py raises a jaxff error, and docs/invalid_inputs.md is current."""

import importlib.util
import pathlib

import pytest

from jaxff import ConvergenceError, JaxffInputError

ROOT = pathlib.Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("invalid_inputs_table", ROOT / "tools" / "invalid_inputs_table.py")
TABLE = importlib.util.module_from_spec(spec)
spec.loader.exec_module(TABLE)


@pytest.mark.parametrize("area, what, call", TABLE.CASES, ids=[f"{a}: {w}" for a, w, _ in TABLE.CASES])
def test_invalid_input_raises_a_clear_error(area, what, call):
    with pytest.raises((JaxffInputError, ConvergenceError, RuntimeError)) as info:
        call()
    msg = str(info.value)
    assert len(msg) > 20  # says what was wrong (and, by the table, what is allowed)
    if isinstance(info.value, ConvergenceError):
        assert "residual" in msg and "iterations" in msg


def test_docs_table_is_current():
    assert TABLE.OUT.read_text() == TABLE.render(), "run python tools/invalid_inputs_table.py"
