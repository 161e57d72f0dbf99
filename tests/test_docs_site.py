"""The documentation site (mkdocs.yml, docs/) and the README's links, checked without building.

`mkdocs build --strict` (in .ci/run) catches broken links and unknown `:::` references in
what it renders; these tests catch what it cannot see or what it would accept silently:

- a public name with no API entry (mkdocstrings renders only what a page names);
- a nav entry for a page that is not there, a notebook missing from the nav, a README
  section the site cuts its tour and command pages from;
- links in README.md that do not resolve in a clone (issue 20, point 7: `../shared/...`).
"""

import importlib
import inspect
import re
from pathlib import Path

import pytest
import yaml

import jaxff

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
API = DOCS / "api"
# subpackages whose public names need API entries (each also reachable as jaxff.<sub>)
SUBPACKAGES = ("periodic", "formation", "ephemeris", "perturbations", "leo")
# pages the hook (tools/mkdocs_hooks.py) generates from the README, not files under docs/
GENERATED_PAGES = {"tour.md", "command.md"}


def _public(module) -> dict[str, object]:
    """The names a user imports from `module`: no underscore, not a submodule."""
    return {n: v for n, v in vars(module).items() if not n.startswith("_") and not inspect.ismodule(v)}


def _public_names() -> dict[str, object]:
    names = {f"jaxff.{n}": v for n, v in _public(jaxff).items()}
    for sub in SUBPACKAGES:
        mod = importlib.import_module(f"jaxff.{sub}")
        names.update({f"jaxff.{sub}.{n}": v for n, v in _public(mod).items()})
    plotting = importlib.import_module("jaxff.plotting")
    names.update(
        {
            f"jaxff.plotting.{n}": v
            for n, v in _public(plotting).items()
            if getattr(v, "__module__", None) == "jaxff.plotting"
        }
    )
    return names


def _directives() -> list[str]:
    """Every `::: path` of the API pages, in page order."""
    out = []
    for page in sorted(API.glob("*.md")):
        out += re.findall(r"^::: ([\w.]+)\s*$", page.read_text(encoding="utf-8"), flags=re.MULTILINE)
    return out


def _resolve(path: str):
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p)
        return obj
    raise ImportError(path)


def _is_documented(path: str, obj, directives: set[str], objects: list[object]) -> bool:
    if path in directives:
        return True
    module = path.rsplit(".", 1)[0]
    if module == "jaxff.plotting" and "jaxff.plotting" in directives:
        return True  # the module directive renders every public function of the module
    # the same object documented under another path (jaxff.X for jaxff.periodic.X); plain
    # numbers and strings only by their own path (small ints and strings are shared objects)
    if isinstance(obj, (int, float, complex, str, bytes, tuple, frozenset)) or obj is None:
        return False
    return any(obj is o for o in objects)


def test_every_public_name_has_an_api_entry():
    directives = _directives()
    objects = [_resolve(d) for d in directives]
    missing = [p for p, v in _public_names().items() if not _is_documented(p, v, set(directives), objects)]
    assert not missing, (
        f"{len(missing)} public names have no `::: name` line in docs/api/*.md (add each to the page of "
        f"its subpackage): {missing}"
    )


def test_api_entries_exist_and_are_not_repeated():
    directives = _directives()
    assert len(directives) > 100  # the pages were parsed (≈ 240 entries)
    for d in directives:
        _resolve(d)  # raises AttributeError / ImportError for a stale entry
    repeated = sorted({d for d in directives if directives.count(d) > 1})
    assert not repeated, f"documented twice: {repeated}"


def test_the_check_can_fail():
    # a name absent from the pages is reported (the check above is not vacuous)
    directives = [d for d in _directives() if d != "jaxff.correct_halo"]
    objects = [_resolve(d) for d in directives]
    assert not _is_documented("jaxff.correct_halo", jaxff.correct_halo, set(directives), objects)
    every = _directives()
    assert _is_documented("jaxff.periodic.correct_halo", jaxff.correct_halo, set(every), [_resolve(d) for d in every])


def _nav_pages(nav) -> list[str]:
    out = []
    for entry in nav:
        if isinstance(entry, str):
            out.append(entry)
        elif isinstance(entry, dict):
            for value in entry.values():
                out += _nav_pages(value) if isinstance(value, list) else [value]
    return out


def _config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def test_nav_pages_exist_and_every_page_and_notebook_is_in_the_nav():
    nav = _nav_pages(_config()["nav"])
    for page in nav:
        if page in GENERATED_PAGES:
            continue
        if page.startswith("notebooks/"):
            assert (ROOT / page).is_file(), page
        else:
            assert (DOCS / page).is_file(), page
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert pages - set(nav) == set(), "pages under docs/ missing from the nav of mkdocs.yml"
    notebooks = {f"notebooks/{p.name}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert notebooks - set(nav) == set(), "notebooks missing from the nav of mkdocs.yml"


def test_readme_sections_of_the_generated_pages():
    pytest.importorskip("mkdocs")  # the hook imports mkdocs ([docs] extra)
    import sys

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        hooks = importlib.import_module("mkdocs_hooks")
    finally:
        sys.path.pop(0)
    tour = hooks.readme_page("tour.md")
    assert "jaxff.correct_halo(" in tour and "```python" in tour
    command = hooks.readme_page("command.md")
    assert "jaxff design" in command and "](docs/" not in command
    assert "## `jaxff design --model ephemeris`" in command  # sub-heading moved up a level
    with pytest.raises(RuntimeError, match="no section"):
        hooks.readme_section("# x\n\n## other\n", "## A short tour")


def _links(markdown: str) -> list[str]:
    text = re.sub(r"```.*?```", "", markdown, flags=re.DOTALL)  # not inside code blocks
    return re.findall(r"\]\(([^)\s]+)\)", text)


def test_readme_links_resolve_in_a_clone():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "../shared" not in readme, "README points outside the repository (a clone has no ../shared)"
    for link in _links(readme):
        if re.match(r"[a-z]+:", link) or link.startswith("#"):
            continue
        assert (ROOT / link.split("#")[0]).exists(), f"README link {link!r} does not resolve"


def test_design_notes_and_thesis_reference_live_in_the_repo():
    for page in ("design/ARCHITECTURE.md", "design/STYLE.md", "thesis.md"):
        text = (DOCS / page).read_text(encoding="utf-8")
        assert "../shared" not in text and "formation-flight-thesis.md" not in text, page
    assert "Formation Flight Design Using Natural Dynamics" in (DOCS / "thesis.md").read_text(encoding="utf-8")


def test_getting_started_code_runs_and_prints_what_it_says():
    # the "First Python lines" of docs/index.md, run as written; the values its comments
    # show are checked to the digits they print
    page = (DOCS / "index.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL)
    assert len(blocks) == 1
    namespace: dict = {"print": lambda *a: None}
    exec(compile(blocks[0], "docs/index.md", "exec"), namespace)
    sys_, halo, deputy = namespace["sys"], namespace["halo"], namespace["deputy"]
    assert bool(halo.converged) and bool(deputy.converged)
    assert f"{float(sys_.to_days(halo.period)):.2f}" == "177.72"
    dv = sys_.to_kms(deputy.state0[3:] - halo.state0[3:])
    assert [f"{v:.1e}" for v in dv.tolist()] == ["7.1e-08", "3.5e-08", "-1.5e-07"]
