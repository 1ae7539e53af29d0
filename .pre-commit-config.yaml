# pre-commit install  (then every commit runs these; `pre-commit run --all-files` runs them now)
# Local hooks over the tools the `dev` extra installs (pip install -e ".[dev]"), at the versions
# pinned there, so the hooks and .ci/run check with the same ruff and pyright.
repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: pyright
        name: pyright (basic, gecko_jax/)
        entry: pyright
        language: system
        types: [python]
        pass_filenames: false
