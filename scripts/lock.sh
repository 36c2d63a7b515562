#!/usr/bin/env bash
# Refresh the lock files from the ranges in pyproject.toml: the newest versions those ranges
# allow today, for Python 3.11 on Linux x86_64, every file's sha256 included.
#
#   requirements.lock        the default install and the [test] and [cluster] (Ray) extras
#                            (what .venv/ gets: the sweep tests start a real Ray head)
#   requirements-build.lock  pip, setuptools and wheel, which install takeapart itself
#
# After a refresh, run the full tests on the new lock before committing it:
#   bash scripts/lock.sh && rm -rf .venv && bash scripts/test.sh
# uv (the resolver) lives in build/lock-venv/, apart from .venv/.
set -euo pipefail
cd "$(dirname "$0")/.."
TOOLS=build/lock-venv
UV_VERSION=0.13.15
if [ ! -x "$TOOLS/bin/uv" ]; then
  python3 -m venv "$TOOLS"
  "$TOOLS/bin/pip" install -q "uv==$UV_VERSION"
fi
COMMON=(--python-version 3.11 --python-platform x86_64-manylinux_2_28 --generate-hashes
        --custom-compile-command "bash scripts/lock.sh" --quiet)
"$TOOLS/bin/uv" pip compile pyproject.toml --extra test --extra cluster "${COMMON[@]}" -o requirements.lock
"$TOOLS/bin/uv" pip compile scripts/build-requirements.in "${COMMON[@]}" -o requirements-build.lock
echo "lock files refreshed: now run  rm -rf .venv && bash scripts/test.sh" >&2
