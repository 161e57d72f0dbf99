"""Execute a notebook in place with nbclient (outputs saved), e.g.
python tools/run_notebook.py notebooks/03_halo_orbits.ipynb [--out path]"""

import argparse
import pathlib

import nbformat
from nbclient import NotebookClient

p = argparse.ArgumentParser()
p.add_argument("path")
p.add_argument("--out", default=None)
a = p.parse_args()
path = pathlib.Path(a.path)
nb = nbformat.read(path, as_version=4)
NotebookClient(nb, timeout=3600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
nbformat.write(nb, a.out or path)
print("executed", path, "->", a.out or path)
