#!/usr/bin/env bash
# Builds the biped_sim package into the project's pinned venv (.venv, from
# tests/python/requirements.txt: python-can, cantools, pytest, maturin, numpy) and runs
# its pytest suite (python/tests). Extra arguments go to pytest (e.g. `-k model`, `-x`).
# Figures: `.venv/bin/python python/benches/bench.py`.
set -euo pipefail
# shellcheck source=tests/python/venv.sh
source "$(dirname "${BASH_SOURCE[0]}")/../tests/python/venv.sh"

# The pinned maturin from the venv builds it (no build isolation: nothing unpinned is
# fetched); pip rebuilds the wheel each time, cargo only what changed.
PATH="$VENV/bin:$PATH" "$VENV/bin/pip" install --quiet --disable-pip-version-check \
    --no-build-isolation --force-reinstall --no-deps "$ROOT/python"

exec "$VENV/bin/python" -m pytest -q -p no:cacheprovider "$ROOT/python/tests" "$@"
