# The documentation site: `mkdocs build --strict -f docs/mkdocs.yml` (CI builds it with
# warnings as errors). Pages are Markdown in docs/pages, readable on GitHub as they are but for
# the figures `stiffarm reproduce` draws during the build (docs/hooks.py); the API reference
# comes from the docstrings (mkdocstrings reads python/ and the extension's stubs), whose
# Sphinx-style roles (:class:`Pose`, :meth:`forward`) docs/hooks.py turns into links.
site_name: stiffarm
site_description: Kinematics and stiffness control of segmented tunable-stiffness continuum manipulators
docs_dir: pages
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
hooks:
  - hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [../python]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 3
            merge_init_into_class: true
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Conventions: conventions.md
  - The physics: physics.md
  - Paper to code: paper-to-code.md
  - Gradients: gradients.md
  - Spring laws and loads: loads.md
  - Stiffness control: control.md
  - Position and stiffness: shaping.md
  - Inverse problems and calibration: inverse-and-calibration.md
  - Reproducing the paper: reproducing.md
  - Errors: errors.md
  - Limits and decisions: design.md
  - Performance: performance.md
  - API reference: api.md
  - Development: development.md
