# pre-commit install   (then every commit runs these on the staged files)
# The ruff version matches the `lint` extra in pyproject.toml and the checks in .ci/run.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
      - id: ruff-format
