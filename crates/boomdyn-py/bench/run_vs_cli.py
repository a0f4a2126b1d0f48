"""The cost of a run from Python against the CLI's, measured side by side (alternating).

    python run_vs_cli.py [--cli target/release/boomdyn] [--preset hold] [--repeats 15]

Python: `boomdyn.run(preset=...)` with every column taken as a numpy array (the one copy).
CLI: the whole `boomdyn run --preset ... --out DIR` process (start, run, CSV and JSON written).
Also the integrations' own wall times (summary.json's run and ideal wall_time_s), which both
report, and the Python call's overhead over them. Prints medians and the ratio.
"""

import argparse
import json
import pathlib
import statistics
import subprocess
import tempfile
import time

import boomdyn

p = argparse.ArgumentParser()
p.add_argument("--cli", default=str(pathlib.Path(__file__).resolve().parents[3] / "target/release/boomdyn"))
p.add_argument("--preset", default="hold")
p.add_argument("--repeats", type=int, default=15)
a = p.parse_args()

py, cli, py_integration, cli_integration = [], [], [], []
with tempfile.TemporaryDirectory() as tmp:
    boomdyn.run(preset=a.preset)  # warm caches
    for _ in range(a.repeats):
        t = time.perf_counter()
        r = boomdyn.run(preset=a.preset)
        for name in r.columns:
            r[name]
        py.append(time.perf_counter() - t)
        s = r.summary
        py_integration.append(s["run"]["wall_time_s"] + s["ideal"]["wall_time_s"])
        t = time.perf_counter()
        subprocess.run([a.cli, "run", "--preset", a.preset, "--out", tmp], check=True, capture_output=True)
        cli.append(time.perf_counter() - t)
        s = json.loads((pathlib.Path(tmp) / "summary.json").read_text())
        cli_integration.append(s["run"]["wall_time_s"] + s["ideal"]["wall_time_s"])

m = statistics.median
print(f"preset {a.preset}, {a.repeats} alternating repeats, medians:")
print(f"  python boomdyn.run + all columns: {m(py) * 1e3:8.2f} ms (integrations {m(py_integration) * 1e3:.2f} ms)")
print(f"  CLI process (run, CSV, JSON):     {m(cli) * 1e3:8.2f} ms (integrations {m(cli_integration) * 1e3:.2f} ms)")
print(f"  python / CLI: {m(py) / m(cli):.3f}; python call over its integrations: {m(py) / m(py_integration):.3f}; "
      f"integrations python / CLI: {m(py_integration) / m(cli_integration):.3f}")
