# The docs site: sources in docs/, built by ./scripts/docs (and, warnings as errors, by
# tests/test_docs.py inside ./scripts/test). Offline: no theme asset, font or script from a CDN.
site_name: ilc_pin
site_description: Task-space iterative learning control for robot arms with wrong kinematic models
docs_dir: docs
strict: true
use_directory_urls: false  # the built site opens from file:// as well as from a server

theme:
  name: mkdocs
  highlightjs: false  # it would load highlight.js from a CDN
  navigation_depth: 3

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    not_found: warn
  links:
    not_found: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.snippets:  # tables kept once, in README.md, and shown here too
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: true

nav:
  - Home: index.md
  - Tutorials:
      - The bundled demo: tutorials/demo.md
      - Your own URDF: tutorials/own-urdf.md
      - A real robot and a tracker: tutorials/real-robot.md
      - Calibrating from the trials: tutorials/calibration.md
      - Calibrating from a tracker campaign: tutorials/campaign.md
      - A study on Dask: tutorials/study.md
      - At speed: tutorials/at-speed.md
  - How-to:
      - Command line: howto/cli.md
      - Conventions and file formats: howto/conventions.md
      - The simulated servo: howto/simulated-servo.md
      - The run directory: howto/run-directory.md
      - Exit codes: howto/exit-codes.md
      - Troubleshooting: howto/troubleshooting.md
      - The learning law at speed: howto/dynamic-law.md
      - Writing these docs: howto/docs.md
  - API reference:
      - Overview: api/index.md
      - Core: api/core.md
      - Inverse kinematics: api/ik.md
      - Runs: api/runs.md
      - Studies: api/studies.md
      - Viewer and plots: api/viz.md
      - The paper: api/paper.md
      - Benchmarks: api/bench.md
      - Command line: api/cli.md
  - The paper: paper.md
  - Performance: performance.md
