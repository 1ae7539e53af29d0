site_name: gecko_jax
site_description: Differentiable, certified stability margins for climbing robots with directional dry-adhesive feet
repo_name: gecko_jax
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      primary: teal
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorial.py"]
      execute: true
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
nav:
  - Home: index.md
  - Tutorial: tutorial.py
  - The model: model.md
  - Workflows:
      - The solver: solver.md
      - Sweeps and grids: sweeps.md
      - Large sweeps: large_sweeps.md
      - Design studies: design.md
      - A climbing step: step.md
      - Any terrain: terrain.md
      - "The paper's two claims": claims.md
      - Limit surfaces: limit_surfaces.md
      - Regions and capacities: regions.md
      - Risk: risk.md
      - Actuated legs from URDF: actuation.md
      - Moving: motion.md
      - Pads, not points: pads.md
      - Seeing it (3D view): view.md
  - API reference: api.md
