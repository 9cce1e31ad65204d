# The documentation site: `mkdocs build --strict` (tests/test_docs_site.py), `mkdocs serve`
# to browse it locally.  Pages are docs/*.md (read by the tests by path: do not move them);
# the API reference (docs/api/) is generated from the numpydoc docstrings by mkdocstrings.
site_name: hldesign
site_description: >-
  Dynamics and design of Hyperloop / maglev capsules on flexible guideways: symbolic
  CasADi models, IPOPT tuning, rig identification, linear analysis.
docs_dir: docs
site_dir: site
strict: true
hooks:
  - mkdocs_hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Command line: cli.md
      - The model: model.md
      - Track irregularity: irregularity.md
      - Clearance study: study.md
      - Tuning: tuning.md
      - Spectral clearance constraint: spectral.md
      - Active secondary suspension: active.md
      - Linear analysis: linear.md
      - Sweeps and envelopes: sweep.md
      - The reduced-scale rig: rig.md
      - Rig log format: rig-log-format.md
      - Identification: identification.md
      - Figures: figures.md
  - Architecture: architecture.md
  - Validation and benchmarks:
      - Overview: validation.md
      - Technical brief and reference results: design-brief.md
      - Experiment design for the rig: experiment_design.md
  - API reference:
      - Overview: api/index.md
      - hldesign: api/hldesign.md
      - parameters: api/parameters.md
      - model: api/model.md
      - irregularity: api/irregularity.md
      - simulation: api/simulation.md
      - analysis: api/analysis.md
      - linear: api/linear.md
      - design: api/design.md
      - sweep: api/sweep.md
      - execution: api/execution.md
      - study: api/study.md
      - rig: api/rig.md
      - identification: api/identification.md
      - plotting: api/plotting.md
      - errors: api/errors.md
