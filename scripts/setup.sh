#!/usr/bin/env bash
# Create .venv/ at the repository root and install takeapart with its test and cluster (Ray)
# extras, exactly the versions that were tested: requirements.lock (every file's sha256 checked), then takeapart
# itself with the locked pip, setuptools and wheel (requirements-build.lock). pyproject.toml
# keeps its ranges for people who install the library into their own environment.
#
#   bash scripts/setup.sh            .venv/ from the lock files (skipped when already done)
#   bash scripts/setup.sh --latest   .venv-latest/ with the newest versions the ranges allow
#                                    (what the next lock refresh would bring; scripts/test.sh
#                                    --latest runs the tests there)
# Refresh the lock: bash scripts/lock.sh (README, "Dependencies").
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=locked
if [ "${1:-}" = "--latest" ]; then MODE=latest; fi
VENV=.venv
if [ "$MODE" = latest ]; then VENV=.venv-latest; fi

if [ ! -x "$VENV/bin/python" ]; then
  python3.11 -m venv "$VENV" 2>/dev/null || python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
# pip here is configured with local mirror folders that may be absent: drop its warnings
# about them, keep everything else it says.
pipq() { "$PY" -m pip "$@" 2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2); }

if [ "$MODE" = latest ]; then
  pipq install -q --upgrade pip setuptools wheel
  pipq install -q --upgrade --upgrade-strategy eager -e ".[test,cluster]"
  exit 0
fi

# The stamp records which lock (and pyproject) this venv was built from: a changed lock
# reinstalls, an unchanged one costs nothing.
STAMP="$VENV/.takeapart-lock"
WANT=$(cat requirements.lock requirements-build.lock pyproject.toml | sha256sum | cut -d' ' -f1)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ]; then
  exit 0
fi
pipq install -q --require-hashes --no-deps -r requirements-build.lock
pipq install -q --require-hashes --no-deps -r requirements.lock
pipq install -q --no-deps --no-build-isolation -e .
"$PY" -m pip check > /dev/null || { "$PY" -m pip check >&2; exit 1; }
echo "$WANT" > "$STAMP"
