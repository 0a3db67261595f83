# The CI of tubebench for users on GitHub: the same entry point as local CI
# (.ci/run = `make test`, then the quick performance-regression check).
name: ci

on:
  push:
  pull_request:

permissions:
  contents: read

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: |
            pyproject.toml
            constraints.txt
      - name: make test, then the quick perf check
        run: bash .ci/run
        env:
          PYTHON: python
      - name: keep the perf measurement
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: perf-measurement
          path: results/perf-check.json
          if-no-files-found: ignore
