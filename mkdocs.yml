# The documentation site: `mkdocs build --strict` (warnings are errors), tested by
# tests/test_docs_site.py. The pages are the repository's own (docs/site_hooks.py gathers
# README.md, CHANGELOG.md, docs/ and benchmarks/README.md); the API page is from the docstrings.
site_name: flexslew
site_description: System modes of articulated flexible structures and slew simulation
docs_dir: docs
site_dir: out/site
strict: true
use_directory_urls: false
validation:  # every check a warning, so that --strict fails on it
  nav: {omitted_files: warn, not_found: warn, absolute_links: warn}
  links: {not_found: warn, anchors: warn, absolute_links: warn, unrecognized_links: warn}
hooks:
  - docs/site_hooks.py
exclude_docs: |
  *.py
nav:
  - Home: README.md
  - Tutorial: docs/tutorial.md
  - Scenario format: docs/scenario-format.md
  - The modal database: docs/modal-database.md
  - Database format: docs/database-format.md
  - Slew simulation: docs/slew-simulation.md
  - Slews and sweeps: docs/slews-and-sweeps.md
  - Torque-driven joints: docs/torque-driven.md
  - Results format: docs/results-format.md
  - Exudyn reference: docs/exudyn.md
  - The model: docs/model.md
  - The paper: docs/paper.md
  - Validation: docs/validation.md
  - Input errors: docs/input-errors.md
  - Layout: docs/layout.md
  - Python interface: docs/api.md
  - Benchmarks: benchmarks/README.md
  - Database benchmark results: benchmarks/database-results.md
  - Refactoring behaviour diff: docs/verification/refactoring-behaviour-diff.md
  - Changelog: CHANGELOG.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
