#!/usr/bin/env bash
# The main command: set-up (if needed), then the built-in demo. Extra args go to `cuprl demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
.venv/bin/cuprl demo "$@"
