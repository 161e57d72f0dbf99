"""tools/suite_timeline.py reads the JAXFF_TEST_TIMELINE lines of tests/conftest.py (all three
formats it has had) and attributes each test's differences to the test, its group and worker."""

import importlib.util
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("suite_timeline", ROOT / "tools" / "suite_timeline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_reads_every_format_and_drops_the_controllers_copies(tmp_path):
    lines = [
        # the current format: wall cpu compiles compile_s hits nodeid (a node id with a space)
        "gw0 start 100.0 10.0 5 1.0 2 tests/test_a.py::test_x[a b]",
        "main start 100.0 1.0 0 0.0 0 tests/test_a.py::test_x[a b]",
        "gw0 finish 103.5 12.5 9 1.75 6 tests/test_a.py::test_x[a b]",
        "main finish 103.5 1.0 0 0.0 0 tests/test_a.py::test_x[a b]",
        # 24 Dec 2026 (wall cpu) and before (wall only)
        "gw1 start 101.0 3.0 tests/test_notebooks.py::test_notebook_executes[02_three_body.ipynb]",
        "gw1 finish 111.0 7.0 tests/test_notebooks.py::test_notebook_executes[02_three_body.ipynb]",
        "gw1 start 111.0 tests/test_b.py::test_y",
        "gw1 finish 112.25 tests/test_b.py::test_y",
    ]
    path = tmp_path / "tl.txt"
    path.write_text("\n".join(lines) + "\n")
    tool = _tool()
    tests = tool.read(path)
    assert set(tests) == {
        "tests/test_a.py::test_x[a b]",
        "tests/test_notebooks.py::test_notebook_executes[02_three_body.ipynb]",
        "tests/test_b.py::test_y",
    }
    worker, start, d = tests["tests/test_a.py::test_x[a b]"]
    assert (worker, start) == ("gw0", 100.0)
    assert d == [3.5, 2.5, 4.0, 0.75, 4.0]  # wall, CPU, compilations, their seconds, cache hits
    assert tests["tests/test_notebooks.py::test_notebook_executes[02_three_body.ipynb]"][2] == [10.0, 4.0, 0, 0, 0]
    assert tests["tests/test_b.py::test_y"][2] == [1.25, 0, 0, 0, 0]
    # The groups are tests/conftest.py's: the file, or one per notebook.
    assert tool.group_of("tests/test_a.py::test_x[a b]") == "test_a"
    assert tool.group_of("tests/test_notebooks.py::test_notebook_executes[05_ephemeris.ipynb]") == (
        "notebook-05_ephemeris.ipynb"
    )
    # Without xdist the only lines are the controller's: they are the run.
    solo = tmp_path / "solo.txt"
    solo.write_text(
        "main start 5.0 1.0 0 0.0 0 tests/test_b.py::test_y\nmain finish 6.0 1.5 2 0.5 1 tests/test_b.py::test_y\n"
    )
    assert tool.read(solo) == {"tests/test_b.py::test_y": ("main", 5.0, [1.0, 0.5, 2.0, 0.5, 1.0])}


def test_the_conftest_groups_are_the_ones_the_tool_names():
    # GROUP_SECONDS (tests/conftest.py) is keyed by the tool's group names: every key is a
    # test file or a notebook of this repository, so an entry cannot silently stop matching.
    import conftest

    files = {p.stem for p in (ROOT / "tests").glob("test_*.py")}
    notebooks = {"notebook-" + p.name for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert set(conftest.GROUP_SECONDS) <= files | notebooks, set(conftest.GROUP_SECONDS) - files - notebooks
