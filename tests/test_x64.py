"""x64 disabled must give a clear RuntimeError naming the one line to add."""

import subprocess
import sys

CODE = """
import jax
jax.config.update('jax_enable_x64', False)
import jaxff
for call in (lambda: jaxff.libration_points(0.01),
             lambda: jaxff.propagate(jaxff.cr3bp_rhs, [0.99, 0, 0, 0, 0.01, 0], 0.0, 1.0, 0.01),
             lambda: jaxff.flow_stm(jaxff.cr3bp_rhs, [0.99, 0, 0, 0, 0.01, 0], 0.0, 1.0, 0.01)):
    try:
        call()
    except RuntimeError as e:
        assert "jax.config.update('jax_enable_x64', True)" in str(e), str(e)
    else:
        raise SystemExit('no error raised with x64 disabled')
print('ok')
"""


def test_x64_disabled_raises_clear_error():
    # A subprocess, because conftest enables x64 for this interpreter.
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_package_import_does_not_enable_x64():
    code = "import jax, jaxff; print(jax.config.jax_enable_x64)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
