site_name: hoapcom
site_description: Whole-body humanoid CoM control and learning (Matsubara et al., ICRA 2007, as software)
repo_name: hoapcom
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
  results/**
  !results/**/
  !results/**/*.png
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_javascript:
  - https://cdn.jsdelivr.net/npm/katex@0.16/dist/katex.min.js
  - https://cdn.jsdelivr.net/npm/katex@0.16/dist/contrib/auto-render.min.js
extra_css:
  - https://cdn.jsdelivr.net/npm/katex@0.16/dist/katex.min.css
hooks:
  - docs/hooks/api_tree.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/api_src]
          options:
            show_source: false
            docstring_style: null
            show_root_heading: true
            members_order: source
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Results: results.md
  - Use it:
      - Command line: cli.md
      - Look at a play: viewing.md
      - Configuration: configuration.md
      - Kinematics on your robot: robot.md
      - Tasks, and your own: tasks.md
      - Examples: examples.md
      - Distributed runs: distributed.md
      - When something goes wrong: reliability.md
  - How it works:
      - Method: method.md
      - Control: control.md
      - The QP and the pseudo-inverse: control_derivation.md
      - Simulation: sim.md
      - Learning: learning.md
      - Architecture: architecture.md
  - Benchmarks: benchmarks.md
  - API reference: api.md
  - History: history.md
