#!/usr/bin/env bash
# Work-precision study of boomdyn against Python peers (see README.md).
#
#   BOOMDYN=path/to/boomdyn PEERS_VENV=dir validation/peers/run.sh [study.py options]
#
# BOOMDYN defaults to target/release/boomdyn relative to the repository root (build it
# first); PEERS_VENV defaults to validation/peers/.venv. The venv is created if missing, the
# pinned requirements.txt are installed, then each optional peer of requirements-optional.txt
# is tried on its own (a failure is recorded in results/optional_installs.txt and the study
# goes on without it; a failed attempt is not repeated in the same venv unless
# PEERS_RETRY_OPTIONAL=1). Then study.py runs (about 10-15 minutes on 2 cores).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
VENV="${PEERS_VENV:-$HERE/.venv}"
BIN="${BOOMDYN:-target/release/boomdyn}"
case "$BIN" in
  /*) ;;
  *) if [ -e "$BIN" ]; then BIN="$(pwd)/$BIN"; else BIN="$REPO/$BIN"; fi ;;
esac
[ -x "$BIN" ] || { echo "boomdyn not found at $BIN (cargo build --release, or set BOOMDYN)" >&2; exit 1; }

if [ -z "${PYTHON:-}" ]; then
  if command -v python3.11 >/dev/null 2>&1; then PYTHON=python3.11; else PYTHON=python3; fi
fi
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check)
"${PIP[@]}" install --quiet -r "$HERE/requirements.txt"

# optional peers, one at a time
RESULTS="$HERE/results"
mkdir -p "$RESULTS"
STATUS="$RESULTS/optional_installs.txt"
: > "$STATUS"
grep -vE '^\s*(#|$)' "$HERE/requirements-optional.txt" | while read -r spec; do
  name="${spec%%[=<>]*}"
  marker="$VENV/.optional-failed-$name"
  if "$VENV/bin/python" -m pip show --quiet "$name" >/dev/null 2>&1; then
    echo "$spec: installed" >> "$STATUS"
    continue
  fi
  if [ -e "$marker" ] && [ -z "${PEERS_RETRY_OPTIONAL:-}" ]; then
    echo "$spec: not installed (earlier attempt in this venv failed: $(cat "$marker"))" >> "$STATUS"
    continue
  fi
  log="$(mktemp)"
  if timeout 900 "${PIP[@]}" install "$spec" >"$log" 2>&1; then
    echo "$spec: installed" >> "$STATUS"
    rm -f "$marker"
  else
    why="$(grep -E 'ERROR: Unknown compiler|fatal error:|No matching distribution|ERROR:' "$log" \
           | sed 's/^ *//' | sort -u | head -3 | tr '\n' ';' | cut -c1-400)"
    echo "${why:-pip install failed, see pip output}" > "$marker"
    echo "$spec: pip install failed: ${why:-see pip output}" >> "$STATUS"
  fi
  rm -f "$log"
done
cat "$STATUS"

# one BLAS thread: the linear algebra is 12 x 12; keeps timings reproducible
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec "$VENV/bin/python" "$HERE/study.py" --boomdyn "$BIN" "$@"
