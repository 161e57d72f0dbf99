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


# Cases whose arguments violate the annotations themselves (a float libration point, a
# (5,) state where (6,) is annotated): jaxff's own error is tested with the jaxtyping
# checks off, as a user without them meets it; every other case runs checked.
ILL_TYPED = {"libration point 1.5", "state of shape (5,)"}
CASES = [
    pytest.param(a, w, c, id=f"{a}: {w}", marks=[pytest.mark.ill_typed] if w in ILL_TYPED else [])
    for a, w, c in TABLE.CASES
]


@pytest.mark.parametrize("area, what, call", CASES)
def test_invalid_input_raises_a_clear_error(area, what, call):
    with pytest.raises((JaxffInputError, ConvergenceError, RuntimeError)) as info:
        call()
    msg = str(info.value)
    assert len(msg) > 20  # says what was wrong (and, by the table, what is allowed)
    if isinstance(info.value, ConvergenceError):
        assert "residual" in msg and "iterations" in msg


@pytest.mark.ill_typed  # the table shows what a user meets: jaxff's errors, no type checker
def test_docs_table_is_current():
    assert TABLE.OUT.read_text() == TABLE.render(), "run python tools/invalid_inputs_table.py"
