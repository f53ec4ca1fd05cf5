#!/usr/bin/env bash
# Set up everything (including model backends when requirements-models.txt exists) and run the tests.
# Usage: bash scripts/test.sh [extra pytest args]
# Exit code: pytest's; "no tests collected" (pytest's 5) counts as a failure.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh --models || { echo "[test] ERROR: setup failed" >&2; exit 1; }
# Two pytest-xdist workers, a test file per worker at a time (module fixtures are built once); each worker
# owns its ROS domain ids (test/ros_domains.py). AEROTRACK_TEST_WORKERS=0 runs in one process.
WORKERS="${AEROTRACK_TEST_WORKERS:-2}"
ARGS=(-q -p no:cacheprovider --durations=25 -rf -n "$WORKERS")
[[ "$WORKERS" != 0 ]] && ARGS+=(--dist loadfile)
echo "[test] .venv/bin/python -m pytest ${ARGS[*]} test $*"
.venv/bin/python -m pytest "${ARGS[@]}" test "$@"
rc=$?
if [[ $rc -eq 5 ]]; then
    echo "[test] ERROR: pytest collected no tests" >&2
fi
exit $rc
