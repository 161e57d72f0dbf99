"""Shared by the scripts that generate docs/*.md: write the file, or check it is current."""

from __future__ import annotations

import difflib
import sys


def write_or_check(path, text, argv, same=None) -> int:
    """With `--check` in `argv`: 0 if `path` holds `text` (or `same(old, text)`), else print a
    diff and return 1. Otherwise write `text` to `path`."""
    if "--check" in argv:
        old = path.read_text() if path.exists() else ""
        if (same(old, text) if same else old == text) and old:
            return 0
        sys.stderr.write(f"{path.name} is stale: run python tools/{sys.argv[0].split('/')[-1]}\n")
        sys.stderr.writelines(difflib.unified_diff(old.splitlines(True), text.splitlines(True)))
        return 1
    path.write_text(text)
    print(f"wrote {path}")
    return 0
