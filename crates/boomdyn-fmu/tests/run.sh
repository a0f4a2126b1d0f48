#!/usr/bin/env bash
# The FMU tests under fmpy (tests/python/test_fmu.py), run by .ci/run:
#
#   bash crates/boomdyn-fmu/tests/run.sh
#
# Builds the workspace (the CLI and the FMU's shared library beside it), writes the luffing
# FMU for FMI 2.0 and 3.0, a luffing FMU whose solver may take only 20 steps, and the
# reference `boomdyn run --preset luffing`, then runs pytest in a virtual environment with the
# pinned fmpy, pytest and numpy from PyPI (FMU_VENV, default target/fmu-venv). A missing tool
# fails the run; nothing is skipped.
set -euo pipefail
cd "$(dirname "$0")/../../.."
TARGET="${CARGO_TARGET_DIR:-$PWD/target}"
VENV="${FMU_VENV:-$TARGET/fmu-venv}"
WORK="$TARGET/fmu-test"
HERE=crates/boomdyn-fmu/tests/python

if [ -z "${PYTHON:-}" ]; then
  if command -v python3.11 >/dev/null 2>&1; then PYTHON=python3.11; else PYTHON=python3; fi
fi
command -v "$PYTHON" >/dev/null || { echo "FMU tests: $PYTHON not found" >&2; exit 1; }

cargo build --release --workspace
BOOMDYN="$TARGET/release/boomdyn"

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$HERE/requirements.txt"

rm -rf "$WORK"
mkdir -p "$WORK"
"$BOOMDYN" fmu --preset luffing --fmi 2 --out "$WORK/luffing2.fmu"
"$BOOMDYN" fmu --preset luffing --fmi 3 --out "$WORK/luffing3.fmu"
"$BOOMDYN" config --preset luffing | sed 's/^max_steps = 10000000 /max_steps = 20 /' > "$WORK/maxsteps.toml"
grep -q '^max_steps = 20 ' "$WORK/maxsteps.toml"
"$BOOMDYN" fmu "$WORK/maxsteps.toml" --out "$WORK/maxsteps2.fmu"
"$BOOMDYN" run --preset luffing --out "$WORK/run" > /dev/null

FMU_DIR="$WORK" RUN_CSV="$WORK/run/timeseries.csv" BOOMDYN="$BOOMDYN" \
  "$VENV/bin/python" -m pytest -q -s "$HERE" -p no:cacheprovider
