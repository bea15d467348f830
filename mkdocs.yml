site_name: pm-mujoco
site_description: A MuJoCo testbed for pneumatic-muscle control
docs_dir: docs
site_dir: site
strict: true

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
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false

nav:
  - Home: index.md
  - User guide:
      - The model: model.md
      - Results: results.md
      - On a rig: rig.md
      - Margins: margins.md
      - Tuning: tuning.md
      - Performance: performance.md
      - Your own muscle: identify.md
      - Environments: envs.md
      - Write your own controller: plugins.md
      - Inputs: inputs.md
  - Reference:
      - Design: design.md
      - Decisions: decisions.md
      - Results table: results_table.md
  - API:
      - controllers: api/controllers.md
      - pm_mujoco.core: api/core.md
      - pm_mujoco.sim: api/sim.md
      - pm_mujoco.design: api/design.md
      - pm_mujoco.jobs: api/jobs.md
      - pm_mujoco.envs: api/envs.md
      - pm_mujoco.views: api/views.md
      - pm_mujoco.cli: api/cli.md
