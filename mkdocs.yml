site_name: servo-tune
site_description: A Gymnasium environment and benchmark for tuning an electrohydraulic servo (Leung 1989)
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  templates/
  generate.py
  docsgen/
  data/

theme:
  name: material
  features:
    - content.code.copy
    - content.tabs.link
    - navigation.sections
    - navigation.top
    - toc.follow
  palette:
    - scheme: default
      primary: blue grey
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: blue grey
      toggle:
        icon: material/brightness-4
        name: Light mode

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.tabbed:
      alternate_style: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_if_no_docstring: false
            merge_init_into_class: true

nav:
  - Home: index.md
  - The environment: env.md
  - The model: model.md
  - Modelling decisions and the ablation: ablation.md
  - Benchmark: benchmark.md
  - Findings: findings.md
  - Speed: speed.md
  - Training: training.md
  - A policy as a controller: export.md
  - Datasets and offline tuners: datasets.md
  - The closed loop: closed_loop.md
  - The JAX twin: jax.md
  - Command line: cli.md
  - Installing: install.md
  - API reference:
      - Environments: api/envs.md
      - Scenarios: api/scenarios.md
      - Atlas: api/atlas.md
      - Analysis: api/analysis.md
      - Model parameters: api/model.md
      - Baselines: api/baselines.md
      - The JAX twin: api/jax.md
