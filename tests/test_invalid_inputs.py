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


@pytest.mark.parametrize("area, what, call, kind, match", TABLE.CASES, ids=[f"{a}: {w}" for a, w, *_ in TABLE.CASES])
def test_invalid_input_raises_a_clear_error(area, what, call, kind, match):
    # The exact type (a ConvergenceError or an EquinoxRuntimeError is not accepted where a
    # JaxffInputError is due, nor the reverse) and the message that says what was wrong.
    with pytest.raises(kind, match=match) as info:
        call()
    assert type(info.value) is kind, f"{what}: raised {type(info.value).__name__}, expected {kind.__name__}"
    if kind is ConvergenceError:  # names the residual and the iterations (raise_if_failed)
        assert "residual" in str(info.value) and "iterations" in str(info.value)


def test_docs_table_is_current():
    assert TABLE.OUT.read_text() == TABLE.render(), "run python tools/invalid_inputs_table.py"
