"""Run every command of README.md in order, as a new user would (issue 20's acceptance).

    python tools/run_readme.py [--keep DIR] [--skip-python]

The bash blocks are run line by line in an empty folder (comments stripped; the set-up
block's install and test lines are skipped: this script runs inside that install, and the
test command would run the suite that calls this script); then the tour's Python block is
run as one script. A command that exits non-zero stops the run with its output. The run
takes several minutes (two ephemeris designs, a 181×181 scan, the 10-revolution tour).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: set-up lines that are the environment itself, not a command to try in it
SKIP = ("python3 -m venv", "python -m pytest", "pre-commit install", "ruff check", "pip install")


def blocks(text: str) -> list[tuple[str, str]]:
    """The README's fenced code blocks, as (language, body), in order."""
    return [(m.group(1), m.group(2)) for m in re.finditer(r"```(\w*)\n(.*?)```", text, re.S)]


def bash_commands(body: str) -> list[str]:
    """One command per line, comments and blank lines dropped (a `#` inside quotes kept)."""
    out = []
    for line in body.splitlines():
        words = shlex.split(line, comments=True)
        if not words:
            continue
        cmd = line.split(" #", 1)[0].strip() if "#" in line else line.strip()
        if any(cmd.startswith(s) for s in SKIP):
            continue
        out.append(cmd)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", help="run in this folder (kept) instead of a temporary one")
    ap.add_argument("--skip-python", action="store_true", help="only the bash blocks")
    args = ap.parse_args(argv)
    text = (ROOT / "README.md").read_text()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="jaxff-readme-"))
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    for lang, body in blocks(text):
        if lang == "bash":
            for cmd in bash_commands(body):
                t = time.perf_counter()
                r = subprocess.run(cmd, shell=True, cwd=work, env=env, capture_output=True, text=True)
                print(f"[{time.perf_counter() - t:6.1f} s] rc={r.returncode}  {cmd}", flush=True)
                if r.returncode != 0:
                    print(r.stdout[-3000:], r.stderr[-3000:], sep="\n")
                    return 1
        elif lang == "python" and not args.skip_python:
            script = work / "readme_tour.py"
            script.write_text(body)
            t = time.perf_counter()
            r = subprocess.run([sys.executable, str(script)], cwd=work, env=env, capture_output=True, text=True)
            print(f"[{time.perf_counter() - t:6.1f} s] rc={r.returncode}  python {script.name}", flush=True)
            if r.returncode != 0:
                print(r.stdout[-3000:], r.stderr[-3000:], sep="\n")
                return 1
    print(f"every README command ran without an error (in {work})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
