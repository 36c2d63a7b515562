#!/usr/bin/env bash
# The default test run: set up .venv/ if needed, lint, then pytest (slow tests excluded).
# Slow tests: scripts/test.sh -m slow
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
.venv/bin/ruff check src tests benchmarks scripts || exit 1
.venv/bin/python -m pytest -q "$@"
code=$?
if [ "$code" -eq 5 ]; then
  echo "pytest collected no test for this selection (exit 5)" >&2
  exit 0
fi
exit "$code"
