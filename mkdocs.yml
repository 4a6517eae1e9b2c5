site_name: conic_planner
site_description: Plan where a camera-carrying multirotor should fly so that a small dark target stands out against bright background.
repo_url: https://github.com/conic-planner/conic_planner
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - The model: model.md
  - The control loop: control.md
  - The closed loop: closed-loop.md
  - Detection: detection.md
  - Real hardware: hardware.md
  - Flying it: flying.md
  - Table 4 and baselines: baselines.md
  - CLI reference: cli.md
  - API reference: api.md
  - Results:
      - results/index.md
      - Planner speed: results/bench_planner.md
      - Options of the model: results/bench_options.md
      - Control: results/bench_control.md
      - Detection speed: results/bench_detect.md
      - Closed loop: results/bench_closed_loop.md
      - Start-up: results/bench_startup.md

hooks:
  - docs/hooks/cli_reference.py

exclude_docs: |
  hooks/
  make_figures.py

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
