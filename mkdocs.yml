site_name: patrol_env
site_description: Multi-robot patrol with collective anomaly perception
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle: { icon: material/brightness-7, name: Dark mode }
    - scheme: slate
      toggle: { icon: material/brightness-4, name: Light mode }

markdown_extensions:
  - admonition
  - tables
  - toc: { permalink: true }
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/assets/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

not_in_nav: |
  assets/*

nav:
  - Home: index.md
  - Guide:
      - Environment API: env.md
      - Command line: cli.md
      - Model: model.md
      - Metrics: metrics.md
      - Baselines: baselines.md
      - Perception: perception.md
      - Studies: study.md
      - Learned patrollers: agents.md
      - Training with other libraries: training-libraries.md
      - Robustness: robustness.md
      - Architecture: architecture.md
      - Performance: performance.md
  - Results:
      - results/index.md
      - The 2014 recorded runs on grid: results/grid-2014.md
      - The navground backend: results/navground-backend.md
      - Scripted encounters per edge: results/encounters-per-edge.md
      - Reference study: results/reference-study.md
      - Meetings in narrow passages: results/meetings-in-passages.md
      - Resilience study: results/resilience-study.md
      - Fidelity presets and ablations: results/fidelity-presets.md
      - Baselines as the reference code runs them: results/baselines-reference-code.md
      - The classics under failures and message loss: results/classics-under-faults.md
      - Perception study: results/perception-study.md
      - Learned patrollers at the reference settings: results/learned-reference.md
      - Reward designs for average idleness: results/reward-designs.md
      - MAPPO at the reference settings: results/mappo-reference.md
      - MAPPO on the honest observation: results/mappo-honest.md
      - Learned patrollers under faults: results/learned-faults.md
      - MAPPO with TorchRL: results/mappo-ring.md
      - "RLlib PPO on cumberland": results/rllib-training.md
      - "Performance: first pass": results/perf-first-pass.md
      - "Performance: env layer pass": results/perf-env-layer.md
      - "Performance: simulator core pass": results/perf-core-pass.md
      - "Performance: before and after in one sitting": results/perf-before-after.md
      - "Performance: the sitting of 2026-12-17": results/perf-sitting-2026-12-17.md
      - "Performance: the MARL path": results/perf-marl-path.md
      - "Performance: the TorchRL layer and its masks": results/perf-torchrl.md
      - "Performance after the encoder and simulator parts": results/perf-2026-12-25.md
  - API reference:
      - patrol_env: api/patrol_env.md
      - Simulator: api/sim.md
      - baselines: api/baselines.md
      - agents: api/agents.md
      - Studies: api/study.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
