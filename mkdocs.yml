# The jaxff documentation site: pip install -e ".[docs]", then
#   mkdocs serve              (live preview at http://127.0.0.1:8000)
#   mkdocs build --strict     (what CI runs: a broken link or reference fails)
site_name: jaxff
site_description: Differentiable astrodynamics for spacecraft formation flight near libration points and in LEO, in JAX
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: light mode}

# notebooks/*.ipynb and the README's tour and command sections become pages here
extra_css:
  - stylesheets/extra.css

hooks:
  - tools/mkdocs_hooks.py

watch:
  - README.md
  - notebooks
  - jaxff
  - tools/mkdocs_hooks.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]   # only notebooks (the default also takes *.py and jupytext *.md)
      execute: false         # rendered with the outputs stored in notebooks/ (the tests run them)
      include_source: true   # a download link to the .ipynb
      ignore_h1_titles: true # the page title from the nav below, not the notebook's long h1
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # the docstrings are Markdown with **Arguments:** / **Returns:** lists (diffrax
            # style): rendered as written, not parsed as Google/NumPy sections
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_root_members_full_path: false
            show_object_full_path: false
            show_source: false
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false  # the fields are listed in each class docstring
            heading_level: 3

nav:
  - Getting started: index.md
  - Tour: tour.md
  - The jaxff command: command.md
  - Capabilities:
      - Models, frames and units: models.md
      - Periodic orbits: periodic.md
      - "Families: robust continuation": continuation.md
      - "The catalogue: families of any system": catalogue.md
      - Ephemerides and disturbances: perturbations.md
      - Formation flight near L1/L2: formation.md
      - "Floquet formations: beyond one period": floquet.md
      - "Quasi-halo tori: formations that never repeat": torus.md
      - "Formation keeping over many periods": keeping.md
      - The real solar system: real_model.md
      - The DE421 model and its frames: ephemeris_model.md
      - Station keeping in Monte Carlo: station_keeping.md
      - LEO formation flight: leo.md
      - "OEM export (GMAT, Orekit, STK)": oem.md
      - "Figures and reports": figures.md
      - "Reliability: what converged promises": reliability.md
      - "Performance: the compilation cache": performance.md
      - "Sampled manifold tubes": sampling.md
      - Basins of convergence: basins.md
      - Checkpoints and saved files: checkpoints.md
      - "Several processes: distributed scans and sweeps": distributed.md
      - Invalid inputs: invalid_inputs.md
  - The thesis:
      - Reference: thesis.md
      - Errata: errata.md
      - Reproduction table: reproduction.md
  - Notebooks:
      - "Ch 2: the three-body problem": notebooks/02_three_body.ipynb
      - "Ch 3.2: halo orbits": notebooks/03_halo_orbits.ipynb
      - "Ch 3.3: disturbances": notebooks/03b_disturbances.ipynb
      - "Ch 4.3: formation at L1": notebooks/04_formation_L1.ipynb
      - "Ch 4.4: formation at L2": notebooks/04b_formation_L2.ipynb
      - "The real solar system": notebooks/05_ephemeris.ipynb
      - "Formations that hold for years": notebooks/06_formations_that_hold.ipynb
      - "A periodic-orbit catalogue": notebooks/07_catalogue.ipynb
      - "Ch 8: LEO formations": notebooks/08_leo_formation.ipynb
  - API reference:
      - api/index.md
      - Systems, CR3BP, libration points: api/core.md
      - Propagation, sections, shooting: api/propagation.md
      - Periodic orbits: api/periodic.md
      - Formation near L1/L2: api/formation.md
      - Ephemerides: api/ephemeris.md
      - Perturbations and keeping: api/perturbations.md
      - LEO: api/leo.md
      - Results, errors, saving: api/results.md
      - Plotting: api/plotting.md
  - Design notes:
      - Architecture: design/ARCHITECTURE.md
      - Style: design/STYLE.md
