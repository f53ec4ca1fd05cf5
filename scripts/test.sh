#!/usr/bin/env bash
# Set up everything (including model backends when requirements-models.txt exists) and run the tests.
# Usage: bash scripts/test.sh [extra pytest args]
# Exit code: pytest's; "no tests collected" (pytest's 5) counts as a failure.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh --models || { echo "[test] ERROR: setup failed" >&2; exit 1; }
echo "[test] .venv/bin/python -m pytest -q -p no:cacheprovider --durations=25 -rf test $*"
.venv/bin/python -m pytest -q -p no:cacheprovider --durations=25 -rf test "$@"
rc=$?
if [[ $rc -eq 5 ]]; then
    echo "[test] ERROR: pytest collected no tests" >&2
fi
exit $rc
