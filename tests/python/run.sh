#!/usr/bin/env bash
# Python tests of the host simulator's socketcand server with python-can and cantools.
# Creates .venv at the repository root (idempotent: reinstalls only when
# requirements.txt changes), builds biped-sim once, runs pytest. Extra arguments go to
# pytest (e.g. `-k physics`, `-x`).
set -euo pipefail
# shellcheck source=tests/python/venv.sh
source "$(dirname "${BASH_SOURCE[0]}")/venv.sh"

cargo build --release --quiet -p biped-host-sim --bin biped-sim
target_dir="$(cargo metadata --format-version 1 --no-deps |
    "$VENV/bin/python" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
export BIPED_SIM="$target_dir/release/biped-sim"

exec "$VENV/bin/python" -m pytest -q -p no:cacheprovider "$ROOT/tests/python" "$@"
