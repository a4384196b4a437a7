#!/usr/bin/env bash
# Run the test suite (fast tests by default; pass -m slow or -m "" for more).
set -uo pipefail
cd "$(dirname "$0")/.."
VENV="${VENV:-.venv}"
export PATH="$PWD/$VENV/bin:$PATH"
"$VENV/bin/python" -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "test: pytest collected no tests (exit 5) for: ${*:-the default selection}" >&2
  rc=0
fi
exit "$rc"
