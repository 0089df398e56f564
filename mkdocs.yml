site_name: tetheropt
site_description: Plan, track and verify satellite capture by networks of tethered robots
docs_dir: docs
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
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences

extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

hooks:
  - mkdocs_hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: null
            show_source: false
            show_root_heading: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Tour: tour.md
  - Models and verification: models.md
  - Free flight: free_flight.md
  - Planning: planning.md
  - Reel-in: reel_in.md
  - Tracking: tracking.md
  - Navigation from the ground: navigation.md
  - Reels and the active capture: reels_and_capture.md
  - Servicing: servicing.md
  - Capture metric: capture_metric.md
  - Studies: studies.md
  - Paper replication: replication.md
  - Benchmarks: benchmarks.md
  - Files: files.md
  - API reference:
      - tetheropt: api/index.md
      - tetheropt.plan: api/plan.md
      - tetheropt.mpc: api/mpc.md
      - tetheropt.sim: api/sim.md
      - tetheropt.study: api/study.md
      - tetheropt.nav: api/nav.md
      - tetheropt.capture: api/capture.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
