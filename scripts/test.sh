#!/usr/bin/env bash
# The test command: set-up (if needed), lint, then the test suite. Extra args go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
bash scripts/install_ros.sh || echo "test.sh: ROS 1 could not be installed; the ROS tests will skip" >&2
.venv/bin/ruff check src tests
.venv/bin/ruff format --check src tests
.venv/bin/python -m pytest "$@"
