site_name: escape_jax
site_description: >-
  Differentiable batch solver, in JAX, for the tangential-thrust escape spiral, with
  Battin's closed forms compared
docs_dir: docs
site_dir: site
# The site is built from the repository's own files alone; no page fetches anything at
# build time.
strict: true
# The hook is build code, not a page or a file of the site.
exclude_docs: |
  /hooks/

theme:
  name: material
  font: false  # system fonts: the built site loads no web fonts
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

# Every kind of broken reference is a warning, and `--strict` turns warnings into errors.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn

nav:
  - Home: index.md
  - The physics: physics.md
  - The numerical method: method.md
  - Thrust strategies: steering.md
  - The study: study.md
  - Command line: cli.md
  - File formats: formats.md
  - Performance: performance.md
  - API reference: api.md
  - Notebooks:
      - The seed's study: notebooks/01_seed_study.ipynb
      - A batch study: notebooks/02_batch_study.ipynb
      - Applicability boundary: notebooks/03_applicability_boundary.ipynb
      - Fitting corrections: notebooks/04_fitting_corrections.ipynb
      - A real spacecraft: notebooks/05_real_spacecraft.ipynb
      - Design and margins: notebooks/06_design_and_margins.ipynb
      - Thrust strategies: notebooks/07_thrust_strategies.ipynb

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

# Formulas: arithmatex marks them, and docs/hooks/mathml.py renders each to MathML when
# the site is built (the reasons are in that file); the site loads no script for math.
hooks:
  - docs/hooks/mathml.py
extra_css:
  - stylesheets/extra.css

plugins:
  - search
  - mkdocs-jupyter:
      execute: false  # the notebooks are committed executed, with their outputs
      include_source: true
      cache: false  # convert every build, and write no cache into the work tree
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are Markdown with `**Arguments:**` / `**Returns:**` lists
            # (diffrax's style): rendered as written, not parsed into sections.
            docstring_style: null
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
