# The documentation site: `make docs` builds it into site/ with `mkdocs build --strict`.
# The CLI and scenario references, the results and the benchmark pages are generated at build
# time from the code and the committed results (safemotion_app/docsite.py, the hook below).
site_name: safemotion
site_description: Fast and biomechanically safe robot motion
docs_dir: docs
site_dir: site
repo_url: ""
strict: true
theme:
  name: material
  font: false          # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
hooks:
  - safemotion_app/docsite.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            # the docstrings document several parameters on one line ("kp, kd: gains") and
            # give types in the signature only: not a broken reference, so no warning
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Overview: index.md
  - Tutorial: tutorial.md
  - Concepts:
      - Safety curves and POIs: concepts/safety-curves.md
      - Reflected mass and self-motion: concepts/reflected-mass.md
      - The exposure cone: concepts/exposure-cone.md
      - Trocar (RCM): concepts/rcm.md
      - The offline planner: concepts/planner.md
      - Baselines and the lower bound: concepts/lower-bound.md
      - Controllers: concepts/controllers.md
      - The checker: concepts/checker.md
  - Reference:
      - Command line: reference/cli.md
      - Outputs and exit codes: reference/outputs.md
      - Scenario files: reference/scenarios.md
      - Scenario fields: reference/scenario.md
      - Robots: reference/robots.md
  - Results:
      - Results: results.md
      - Results explained: results-explained.md
      - The papers' claims: claims.md
      - Studies: studies.md
      - Benchmark results: benchmarks.md
      - Benchmarks explained: benchmarks-explained.md
  - Development:
      - Architecture: architecture.md
      - Tests: testing.md
      - Changelog: changelog.md
  - API:
      - Kernel: api/kernel.md
      - Planner: api/planner.md
      - Controllers: api/qpctrl.md
      - Application: api/app.md
