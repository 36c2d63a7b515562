#!/usr/bin/env bash
# The default test run: set up .venv/ from the lock files if needed, lint, then pytest (slow
# tests excluded). Other runs:
#   bash scripts/test.sh -m slow         the slow tests
#   bash scripts/test.sh --latest [...]  the same run in .venv-latest/, against the newest
#                                        versions that pyproject.toml's ranges allow, to see an
#                                        upcoming break before the lock moves
set -uo pipefail
cd "$(dirname "$0")/.."
VENV=.venv
if [ "${1:-}" = "--latest" ]; then
  shift
  VENV=.venv-latest
  bash scripts/setup.sh --latest || exit 1
  "$VENV/bin/python" -m pip freeze --exclude-editable > "$VENV/versions.txt"
  echo "testing against the newest allowed versions ($VENV/versions.txt); differences from the lock:" >&2
  diff <(grep -E '^[A-Za-z0-9_.-]+==' requirements.lock | sed 's/ .*//' | tr 'A-Z_' 'a-z-' | sort) \
       <(tr 'A-Z_' 'a-z-' < "$VENV/versions.txt" | sort) >&2 || true
else
  bash scripts/setup.sh || exit 1
fi
"$VENV/bin/ruff" check src tests benchmarks scripts || exit 1
"$VENV/bin/python" -m pytest -q "$@"
code=$?
if [ "$code" -eq 5 ]; then
  echo "pytest collected no test for this selection (exit 5)" >&2
  exit 0
fi
exit "$code"
