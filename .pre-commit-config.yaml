# ruff before each commit (pip install pre-commit && pre-commit install); the rules are pyproject.toml's [tool.ruff].
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
