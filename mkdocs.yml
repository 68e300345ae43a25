# The documentation site: `make docs` builds it into site/ with --strict (a warning fails it).
site_name: Free-flyer validation harness
site_description: Physics-backed validation of trajectory optimisation and MPC (MuJoCo, CVXPY, Rerun)
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
  examples/*.py
  report_screenshot.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/cli_reference.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Bring your own controller: how-to/own-controller.md
      - Fly the free-flyer (robots as data): how-to/robots.md
      - Validate in pytest: how-to/pytest-plugin.md
      - Validate against a suite: how-to/suites.md
      - Write STL requirements: how-to/requirements.md
      - Run campaigns (and on Dask): how-to/campaigns.md
      - Rare events and failures: how-to/rare-events.md
      - Tune a controller: how-to/tune.md
      - Reports in a browser: how-to/reports.md
  - Reference:
      - Commands: reference/cli.md
      - Suite file format: reference/suite-format.md
      - The JSON of a run: reference/run-json.md
      - Parquet outputs: reference/outputs.md
      - Recordings and result files: reference/recordings.md
      - Python API: reference/api.md
      - Source layout: reference/layout.md
  - Explanation:
      - Physics vs the planning model: explanation/physics.md
      - The thruster free-flyer: explanation/freeflyer.md
      - The problem and the MPC: explanation/mpc.md
      - The statistics: explanation/statistics.md
      - Sequential verdicts: sequential.md
      - How campaigns run: explanation/campaigns.md
      - The report's questions, answered: explanation/results.md
