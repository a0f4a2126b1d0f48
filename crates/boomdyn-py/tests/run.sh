#!/usr/bin/env bash
# The Python package's tests, as CI runs them: a fresh virtual environment, the package built
# and installed with the README's command, the pinned test requirements, then pytest against
# the CLI binary (BOOMDYN_CLI, default target/release/boomdyn: build it first).
#
#   PY_VENV=dir crates/boomdyn-py/tests/run.sh [pytest options]
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
cd "$REPO"
VENV="${PY_VENV:-$REPO/target/py-venv}"
PYTHON="${PYTHON:-python3}"
export BOOMDYN_CLI="${BOOMDYN_CLI:-$REPO/target/release/boomdyn}"
[ -x "$BOOMDYN_CLI" ] || { echo "no CLI at $BOOMDYN_CLI: cargo build --release -p boomdyn-cli" >&2; exit 1; }
rm -rf "$VENV"
"$PYTHON" -m venv "$VENV"
# shellcheck disable=SC1091
. "$VENV/bin/activate"
python -m pip install --quiet --upgrade pip
# The README's install command.
pip install ./crates/boomdyn-py
pip install --quiet -r crates/boomdyn-py/tests/requirements.txt
# Run from outside the source tree, so that the installed package is what is imported.
cd "$REPO/crates/boomdyn-py/tests"
python -m pytest -q -p no:cacheprovider "$@" .
