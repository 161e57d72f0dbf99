"""Every README command, in order, in an empty folder (issue 20's acceptance): the bash blocks
line by line, then the tour as one script. Several minutes (two ephemeris designs, the 10-revolution
tour), so under the `slow` marker: `python -m pytest -n 0 -m slow tests/test_readme.py`."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_every_readme_command_runs_in_order(tmp_path):
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "run_readme.py"), "--keep", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "every README command ran without an error" in r.stdout
    # the commands wrote where the README says: everything under jaxff-out/ (point 8)
    assert {p.name for p in tmp_path.iterdir()} <= {
        "jaxff-out",
        "my.toml",
        "readme_tour.py",
        "halo.oem",
        "quasi_halo.oem",
    }
    for name in ("design", "scan", "scan-linear", "leo", "oem", "html", "disturbed", "l2", "my-design"):
        assert (tmp_path / "jaxff-out" / name / "report.md").exists(), name
