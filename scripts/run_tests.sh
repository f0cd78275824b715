#!/usr/bin/env bash
# The whole suite: ruff, then pytest with an isolated ROS domain. A run that collects
# no test fails (pytest exit 5 is turned into a failure).
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( 100 + $$ % 100 ))}
echo "[test] ruff check"
.venv/bin/ruff check src tests bench || exit 1
echo "[test] pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, discovery LOCALHOST)"
# no arguments: the suite without the tests marked long (`make test-long` runs those)
if [ $# -eq 0 ]; then set -- -m "not long"; fi
.venv/bin/python -m pytest "$@"
rc=$?
if [ $rc -eq 5 ]; then echo "[test] no test was collected: failing"; exit 1; fi
exit $rc
