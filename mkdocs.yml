# Docs site: `make docs` (= python docs/gen_cli_reference.py && mkdocs build --strict) writes site/.
# Works offline: no web fonts (theme.font: false), no CDN scripts; search is material's bundled lunr.
site_name: riskltl
site_description: Risk-aware driving policies from LTL traffic rules
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

exclude_docs: |
  *.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - attr_list
  - md_in_html
  - admonition
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Method:
      - Architecture: architecture.md
      - LTL and DFAs: ltl.md
      - Vehicle: vehicle.md
      - Risk fields: risk_field.md
      - Closed loop: simulation.md
      - Road-user models: road_users.md
  - Using riskltl:
      - Command line: cli.md
      - Scenario files: scenarios.md
      - Model files: model-files.md
      - Storm and PRISM: interchange.md
      - highway-env: highway.md
      - SUMO: sumo.md
      - Reliability: reliability.md
  - Results:
      - Reproduced results: results.md
      - Performance: performance.md
      - Evaluation report: evaluation/report.md
      - SUMO evaluation report: evaluation/sumo/report.md
      - SUMO evaluation report, seeds 2000–2099: evaluation/sumo/unseen/report.md
  - API reference:
      - Overview: api/index.md
      - riskltl: api/riskltl.md
      - riskltl.logic: api/logic.md
      - riskltl.mdp: api/mdp.md
      - riskltl.mdp.solvers: api/solvers.md
      - riskltl.vehicle: api/vehicle.md
      - riskltl.worlds: api/worlds.md
      - riskltl.experiments: api/experiments.md
  - CLI reference: cli-reference.md
