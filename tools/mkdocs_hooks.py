"""mkdocs hooks for the jaxff site (mkdocs.yml `hooks:`).

Two kinds of page are not kept under docs/ so that nothing lives in git twice:

- the notebooks (notebooks/*.ipynb, one per thesis chapter) are added to the site as
  `notebooks/<name>.ipynb`, read in place and rendered by mkdocs-jupyter (its `on_files`
  runs after this one, see the priority below);
- `tour.md` and `command.md` are cut from the README's "A short tour" and "The `jaxff`
  command" sections, with `docs/...` links made relative to the site.

A README section that is missing or renamed fails the build (the page would silently vanish).
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]

# page -> (title of the page, README heading whose section it holds, lead paragraph)
README_PAGES = {
    "tour.md": (
        "A short tour",
        "## A short tour",
        "The README's tour: one line per capability, with the thesis table or figure each"
        " value reproduces. Run it top to bottom in one Python session.",
    ),
    "command.md": (
        "The `jaxff` command",
        "## The `jaxff` command",
        "The command-line front end (`jaxff design`, `jaxff scan`, `jaxff leo`); `jaxff --help`"
        " and `jaxff <command> --help` list every option.",
    ),
}


def readme_section(text: str, heading: str) -> str:
    """The README text under `heading` up to the next heading of the same level."""
    level = heading.split(" ", 1)[0]
    lines = text.splitlines()
    try:
        start = lines.index(heading)
    except ValueError:
        raise RuntimeError(f"README.md has no section {heading!r} (mkdocs page needs it: tools/mkdocs_hooks.py)")
    body = []
    in_code = False
    for line in lines[start + 1 :]:
        if line.startswith("```"):
            in_code = not in_code
        if not in_code and line.startswith("#") and line.split(" ", 1)[0] == level:
            break
        body.append(line)
    return "\n".join(body).strip() + "\n"


def _site_links(markdown: str) -> str:
    # README links are relative to the repository root; the site's root is docs/.
    markdown = re.sub(r"\]\(docs/", "](", markdown)
    # sub-headings move one level up ("### x" under "## tour" becomes "## x" under "# tour")
    return re.sub(r"^#(#+ )", r"\1", markdown, flags=re.MULTILINE)


def readme_page(name: str) -> str:
    title, heading, lead = README_PAGES[name]
    section = readme_section((ROOT / "README.md").read_text(encoding="utf-8"), heading)
    return f"# {title}\n\n{lead}\n\n{_site_links(section)}"


@event_priority(100)  # before mkdocs-jupyter's on_files, which wraps every .ipynb it is given
def on_files(files: Files, config) -> Files:
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        # src_dir = the repository root, so that src_uri "notebooks/x.ipynb" is the file itself
        # (File.generated would leave src_dir unset, and mkdocs-jupyter's wrapper needs it)
        files.append(
            File(
                f"notebooks/{nb.name}",
                src_dir=str(ROOT),
                dest_dir=config["site_dir"],
                use_directory_urls=config["use_directory_urls"],
            )
        )
    for name in README_PAGES:
        files.append(File.generated(config, name, content=readme_page(name)))
    return files
