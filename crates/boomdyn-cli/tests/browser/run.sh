#!/usr/bin/env bash
# Browser test of report.html (issue 15), called by .ci/run after the other steps: the reports of
# `boomdyn compare` (hold) and `boomdyn run --preset luffing`, opened from the file system in
# headless Chromium at #t=0&paused and #t=2.5&scale=500&paused, must log no console error, make
# no network request, draw the arm, and differ where the arm is between the two frames.
#
# Needs Debian's chromium (installed with apt-get when /usr/bin/chromium is missing; CI runs as
# root) and Python 3 for a virtual environment with the pinned Playwright client
# (BROWSER_VENV, default target/browser-venv). A missing tool fails the test, never skips it.
# Screenshots go to target/browser-report/ (BROWSER_OUT).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
here=crates/boomdyn-cli/tests/browser

if [ ! -x /usr/bin/chromium ]; then
    echo "browser test: installing Debian's chromium" >&2
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y chromium
fi
test -x /usr/bin/chromium || { echo "browser test: /usr/bin/chromium is missing" >&2; exit 1; }

venv="${BROWSER_VENV:-$PWD/target/browser-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt"

target="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build --release -p boomdyn-cli
boomdyn="$target/release/boomdyn"
out="${BROWSER_OUT:-$PWD/target/browser-report}"
rm -rf "$out"
mkdir -p "$out"
"$boomdyn" compare --out "$out/compare" 2> "$out/compare.log"
"$boomdyn" run --preset luffing --out "$out/luffing" 2> "$out/luffing.log"

"$venv/bin/python" "$here/check.py" --screenshots "$out" \
    "$out/compare/report.html" "$out/luffing/report.html"
