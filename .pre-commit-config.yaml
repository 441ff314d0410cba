# The static part of `make test`, before each commit: `pre-commit install` once.
# Local hooks only, run from the project's venv (make install): the standard
# pre-commit-hooks repository needs GitHub, which this project's machines cannot reach.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types_or: [python, pyi]
      - id: lint-imports
        name: import-linter (the layers)
        entry: .venv/bin/lint-imports
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy (servo_env, agents)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
