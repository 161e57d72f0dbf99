# pre-commit hooks with the tools that `pip install -e ".[dev]"` installs (repo: local,
# language: system): nothing is downloaded, so they run offline, with the same versions
# as .ci/run. Install once with `pre-commit install`; run by hand with
# `pre-commit run --all-files`. Activate the venv first (pyright needs its Python).
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: pyright
        name: pyright jaxff
        entry: pyright jaxff
        language: system
        files: ^jaxff/
        types: [python]
        pass_filenames: false
