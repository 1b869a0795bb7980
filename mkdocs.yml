site_name: ibvs_sim
site_description: Image-based visual servoing of a simulated UR3 with fuzzy adaptive MPC
docs_dir: docs
strict: true
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - search.highlight
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

extra_css:
  - css/extra.css

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/hooks/griffe_rst_roles.py:RstRoles
            docstring_style: google
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Command line: cli.md
  - Experiments:
      - The paper's experiments and results: experiments.md
      - Generality suite and statistics: suite.md
      - Monte Carlo sweeps: sweeps.md
  - Set-up:
      - Scenarios and their keys: scenarios.md
      - Workspace and default set-up: workspace.md
      - Robots (UR3, UR5e, Panda): robots.md
  - Controllers:
      - Your own controller: controllers.md
      - How the controllers work: control.md
  - Gymnasium environment: gym.md
  - Outputs:
      - Figures, recordings and videos: outputs.md
  - Internals:
      - Architecture: architecture.md
      - Vision: vision.md
      - A camera that is not ideal: camera.md
      - Frame clock and calibration errors: camera-calibration.md
      - Faults, robustness and limits: robustness.md
      - Performance: performance.md
  - API reference:
      - api/index.md
      - core: api/core.md
      - utils: api/utils.md
      - control: api/control.md
      - vision: api/vision.md
      - sim: api/sim.md
      - plant: api/plant.md
      - sensor: api/sensor.md
      - experiment: api/experiment.md
      - plots: api/plots.md
      - record: api/record.md
      - video: api/video.md
      - bench: api/bench.md
      - sweep: api/sweep.md
      - gym: api/gym.md
      - studies: api/studies.md
      - cli: api/cli.md
