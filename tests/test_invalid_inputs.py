"""Bad input gets a clear error, never a NaN orbit (issue 9): every case of
tools/invalid_inputs_table.py raises exactly its listed exception type with a message
matching its pattern, and docs/invalid_inputs.md is current."""

import importlib.util
import pathlib

import pytest

from jaxff import ConvergenceError

ROOT = pathlib.Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("invalid_inputs_table", ROOT / "tools" / "invalid_inputs_table.py")
TABLE = importlib.util.module_from_spec(spec)
spec.loader.exec_module(TABLE)


# Cases whose arguments violate the annotations themselves (a float libration point, a
# (5,) state where (6,) is annotated): jaxff's own error is tested with the jaxtyping
# checks off, as a user without them meets it; every other case runs checked.
ILL_TYPED = {"libration point 1.5", "state of shape (5,)", "keep_halo scheme 'position'"}
CASES = [
    pytest.param(a, w, c, k, m, id=f"{a}: {w}", marks=[pytest.mark.ill_typed] if w in ILL_TYPED else [])
    for a, w, c, k, m in TABLE.CASES
]


@pytest.mark.parametrize("area, what, call, kind, match", CASES)
def test_invalid_input_raises_a_clear_error(area, what, call, kind, match):
    # The exact type (a ConvergenceError or an EquinoxRuntimeError is not accepted where a
    # JaxffInputError is due, nor the reverse) and the message that says what was wrong.
    with pytest.raises(kind, match=match) as info:
        call()
    assert type(info.value) is kind, f"{what}: raised {type(info.value).__name__}, expected {kind.__name__}"
    if kind is ConvergenceError:  # names the residual and the iterations (raise_if_failed)
        assert "residual" in str(info.value) and "iterations" in str(info.value)


@pytest.mark.ill_typed  # the table shows what a user meets: jaxff's errors, no type checker
def test_docs_table_is_current():
    assert TABLE.OUT.read_text() == TABLE.render(), "run python tools/invalid_inputs_table.py"
