"""A 1 000-case study through a 2-worker Dask LocalCluster against `boomdyn sweep`, side by side.

    python sweep_vs_cli.py [--cli target/release/boomdyn] [--count 1000] [--t-end 5.0]

The study: `hold` with the platform mass and the initial pose varied (Latin hypercube). The CLI
runs on all cores (rayon); the cluster has 2 workers of 1 thread each (the machine's 2 cores),
started before the clock runs (its start is reported apart). Prints both wall times and the
ratio, and checks that the tables agree case for case.
"""

import argparse
import csv
import pathlib
import subprocess
import tempfile
import time

import boomdyn


def table(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    drop = rows[0].index("wall_time_s")
    return [[c for i, c in enumerate(r) if i != drop] for r in rows]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--cli", default=str(pathlib.Path(__file__).resolve().parents[3] / "target/release/boomdyn"))
    p.add_argument("--count", type=int, default=1000)
    p.add_argument("--t-end", type=float, default=5.0)
    a = p.parse_args()

    STUDY = f"""sampling = "latin-hypercube"
    count = {a.count}
    seed = 1
    base = {{ preset = "hold" }}
    [[parameters]]
    field = "platform.mass"
    range = [80.0, 300.0]
    [[parameters]]
    field = "initial.theta[1]"
    range = [1.9, 2.2]
    [[parameters]]
    field = "time.t_end"
    range = [{a.t_end}, {a.t_end}]
    """

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        study = tmp / "study.toml"
        study.write_text(STUDY)
        t = time.perf_counter()
        subprocess.run([a.cli, "sweep", str(study), "--out", str(tmp / "cli")], check=True, capture_output=True)
        cli = time.perf_counter() - t

        from distributed import Client, LocalCluster

        t = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as client:
            start = time.perf_counter() - t
            t = time.perf_counter()
            boomdyn.sweep(str(study), client=client, journal=tmp / "dask", progress=False)
            dask = time.perf_counter() - t
        same = table(tmp / "cli" / "sweep.csv") == table(tmp / "dask" / "sweep.csv")
        print(f"{a.count} cases of hold, t_end {a.t_end} s:")
        print(f"  CLI sweep (all cores):            {cli:8.2f} s")
        print(f"  Dask LocalCluster 2x1 (started):  {dask:8.2f} s   (cluster start {start:.2f} s apart)")
        print(f"  Dask / CLI: {dask / cli:.3f}; tables equal case for case: {same}")


if __name__ == "__main__":  # Dask's worker processes import this file
    main()
