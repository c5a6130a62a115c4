site_name: gisd
site_description: Symmetry-aware unsupervised skill discovery — GISD, with METRA as a first-class baseline
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Install and quickstart: index.md
  - The method in the code: method.md
  - Your own environment: environments.md
  - Watching and tracking runs: watching.md
  - The CLI: cli.md
  - The Python API: api.md
  - Results: results/README.md
  - Reproducing a result: reproducing.md
# docs/results/ holds the committed results (CSV, figures, run folders' notes); its README, with the claims
# table, is the site's results page, and the rest stays the repository's
exclude_docs: |
  results/**
  !results/README.md
  hooks/
hooks:
  - docs/hooks/cli_help.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
