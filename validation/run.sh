#!/usr/bin/env bash
# Independent symbolic check of `boomdyn eval` (see README.md).
#
#   BOOMDYN=path/to/boomdyn VALIDATION_VENV=dir validation/run.sh [derive.py options]
#
# BOOMDYN defaults to target/release/boomdyn relative to the repository root (build it
# first); VALIDATION_VENV defaults to validation/.venv. The venv is created if missing
# and the pinned requirements are installed quietly from PyPI. The last line printed is
# `N passed, M failed`; the exit code is non-zero on any failure.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(dirname "$HERE")"
VENV="${VALIDATION_VENV:-$HERE/.venv}"
BIN="${BOOMDYN:-target/release/boomdyn}"
case "$BIN" in
  /*) ;;
  *) if [ -e "$BIN" ]; then BIN="$(pwd)/$BIN"; else BIN="$REPO/$BIN"; fi ;;
esac

if [ -z "${PYTHON:-}" ]; then
  if command -v python3.11 >/dev/null 2>&1; then PYTHON=python3.11; else PYTHON=python3; fi
fi

fail_setup() {
  echo "validation setup failed: $1" >&2
  echo "0 passed, 1 failed"
  exit 1
}

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV" || fail_setup "could not create a venv in $VENV with $PYTHON"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
  -r "$HERE/requirements.txt" || fail_setup "pip install of validation/requirements.txt"

exec "$VENV/bin/python" "$HERE/derive.py" --boomdyn "$BIN" "$@"
