# The documentation: the prose pages of docs/ and an API reference generated from the docstrings
# (mkdocstrings). Build: pip install '.[docs]' && mkdocs build --strict (warnings are errors: a broken
# link or a cross-reference to a name that does not exist fails the build; tests/integration/test_docs.py).
site_name: quadctl
site_description: Quadrotor simulation and attitude-controller comparison, after Rinaldi, Primatesta, Guglieri (2023)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Guides:
      - The model and its readings: model.md
      - Vehicles and their presets: vehicles.md
      - Sensors and estimation: sensors.md
      - Reproducing the paper: reproduction.md
      - Metrics: metrics.md
      - Campaigns: campaigns.md
      - A fair comparison: fair-comparison.md
      - Robustness margins: margins.md
      - Gymnasium environments: envs.md
      - Your own controller: plugins.md
  - API reference:
      - The vehicle and its model: api/model.md
      - The plant ladder: api/plants.md
      - Sensors and estimation: api/sensors.md
      - Controllers: api/controllers.md
      - Simulation: api/simulation.md
      - Metrics: api/metrics.md
      - Configuration: api/configuration.md
      - The paper's studies: api/studies.md
      - Campaigns: api/campaigns.md
      - Tuning: api/tuning.md
      - Robustness margins: api/margins.md
      - Gymnasium environments: api/envs.md
      - Figures and reports: api/figures.md
      - The command line: api/cli.md
  - Changes: changelog.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/griffe_rest.py
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
            filters: ["!^_"]
