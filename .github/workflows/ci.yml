# The CI of tubebench for users on GitHub: the same entry point as local CI
# (.ci/run = `make test`, then the quick performance-regression check). On a pull
# request the perf check compares with the pull request's base, measured in the same
# job on the same runner (`make perf-check-against`, i.e. `tubebench perf-check --against`),
# since the committed baseline holds only for the machine it was made on.
name: ci

on:
  push:
  pull_request:

permissions:
  contents: read

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 40
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0 # the pull request's base commit, for perf-check --against
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: |
            pyproject.toml
            constraints.txt
      - name: make test, then the quick perf check against the committed baseline
        if: github.event_name != 'pull_request'
        run: bash .ci/run
        env:
          PYTHON: python
      - name: make test, then the quick perf check against the pull request's base
        if: github.event_name == 'pull_request'
        run: |
          make test
          make perf-check-against REV=${{ github.event.pull_request.base.sha }}
        env:
          PYTHON: python
      - name: keep the perf measurement
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: perf-measurement
          path: results/perf-check.json
          if-no-files-found: ignore
