site_name: factorgraph-ai
site_description: Active inference control as factor graphs, the AIC and the unbiased AIC, cross-checked with GTSAM
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Declaring models: declaring-models.md
  - Large graphs: large-graphs.md
  - Online inference: online.md
  - GTSAM cross-check: gtsam-cross-check.md
  - Drawing: drawing.md
  - The paper's models: models.md
  - Tutorial, a custom model: custom-model.md
  - A planning horizon: horizon.md
  - Reproduction: reproduction.md
  - The 2-DOF plants: reproduction-plants.md
  - The Panda: panda.md
  - Gymnasium environments: environments.md
  - Sensor faults: faults.md
  - Plants and the closed loop: loop.md
  - Sweeps and tuning: sweeps.md
  - Metrics: metrics.md
  - Reliability: reliability.md
  - Performance: performance.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # the source tree, read statically: models/ and sims/ are the folders that install as
          # factorgraph_ai.models and factorgraph_ai.sims (pyproject's package-dir)
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
