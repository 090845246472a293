# pre-commit install   (once per clone; then every commit runs what `make lint` runs)
# The rev is the ruff version in requirements.lock (tests/test_tooling.py checks they
# agree): change both with `make lock`.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        files: ^(replay|tests|benchmarks|scenes|assets)/
      - id: ruff-format
        files: ^(replay|tests|benchmarks|scenes|assets)/
