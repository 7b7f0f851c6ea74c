site_name: jaxquad
site_description: A differentiable JAX simulator of a quadrotor's closed loop, for tuning controller gains by gradient descent
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks.py

theme:
  name: material
  font: false  # no web fonts: the site reads offline
  features:
    - navigation.sections
    - content.code.copy

hooks:
  - docs/hooks.py  # index from the README, API pages, result figures, executed notebooks, links to them

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false  # types are in the signatures and the prose
              warn_unknown_params: false  # docstrings document related parameters together: "a, b: ..."
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false  # tests/test_notebooks.py executes them (docs/hooks.py)
      cache: false
      include_source: true

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Scenario-file reference: scenario-reference.md
  - Equations of the closed loop: equations.md
  - Control laws and comparisons: control-laws.md
  - Monte Carlo studies: monte-carlo.md
  - Gain tuning: tuning.md
  - Worst-case search: worst-case.md
  - Vehicles: vehicles.md
  - Performance and benchmarks: performance.md
  - Deviations from the paper: paper-deviations.md
  - Convergence of the integrators: convergence.md
  - Notebooks:
      - Reproducing the paper: notebooks/paper_reproduction.ipynb
      - Monte Carlo study: notebooks/monte_carlo.ipynb
      - Tuning the gains: notebooks/gain_tuning.ipynb
  - Using the library: library.md
  - API reference:
      - api/index.md
      - jaxquad.app: api/app.md
      - jaxquad.config: api/config.md
      - jaxquad.studies: api/studies.md
      - jaxquad.sim: api/sim.md
      - jaxquad.controllers: api/controllers.md
      - jaxquad.plant: api/plant.md
      - jaxquad.trajectories: api/trajectories.md
      - jaxquad.math: api/math.md
