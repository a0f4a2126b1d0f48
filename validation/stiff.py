#!/usr/bin/env python3
"""Steps and platform error of boomdyn's methods on one preset, against a tight DOP853 reference.

The study behind the 2 % damping target in docs/solver.md: for each method and rtol
(atol = 1e-3 rtol, samples every 10 ms) it runs `boomdyn run`, reads the flexible run's steps
and wall time from summary.json and takes the largest distance of the platform (px, py) from
the reference (DOP853 at rtol 1e-11) over the samples.

    cargo build --release -p boomdyn-cli
    python3 validation/stiff.py luffing
    python3 validation/stiff.py hold --t-end 10 --damping-ratio 0.02

Standard library only. Outputs go to a temporary folder that is removed afterwards.
"""

import csv
import json
import math
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
BOOMDYN = os.path.join(HERE, "..", "target", "release", "boomdyn")
METHODS = {
    "dop853": [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9],
    "esdirk34": [1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
    "esdirk547": [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9],
}


def run(folder, preset, extra, method, rtol):
    """Run one case; return (summary, [(px, py)] per sample)."""
    out = os.path.join(folder, f"{method}_{rtol:.0e}")
    command = [BOOMDYN, "run", "--preset", preset, "--method", method,
               "--rtol", repr(rtol), "--atol", repr(rtol * 1e-3), "--dt-out", "0.01",
               "--out", out] + extra
    subprocess.run(command, check=True, capture_output=True)
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(out, "timeseries.csv")) as f:
        platform = [(float(r["px"]), float(r["py"])) for r in csv.DictReader(f)]
    return summary, platform


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    preset, extra = sys.argv[1], sys.argv[2:]
    if not os.path.exists(BOOMDYN):
        sys.exit(f"{BOOMDYN} not found: run `cargo build --release -p boomdyn-cli` first")
    with tempfile.TemporaryDirectory() as folder:
        _, reference = run(folder, preset, extra, "dop853", 1e-11)
        print("| method | rtol | steps | platform error | wall time |")
        print("|---|---|---|---|---|")
        for method, rtols in METHODS.items():
            for rtol in rtols:
                summary, platform = run(folder, preset, extra, method, rtol)
                if len(platform) != len(reference):
                    sys.exit(f"{method} at rtol {rtol}: {len(platform)} samples, "
                             f"expected {len(reference)}")
                error = max(math.hypot(a[0] - b[0], a[1] - b[1])
                            for a, b in zip(platform, reference))
                flexible = summary["run"]
                print(f"| {method} | {rtol:.0e} | {flexible['statistics']['steps']} "
                      f"| {error:.2e} m | {flexible['wall_time_s'] * 1e3:.1f} ms |")


if __name__ == "__main__":
    main()
