"""A Latin-hypercube study on a Dask cluster (here a LocalCluster; any dask.distributed Client
works: dask-jobqueue for Slurm/PBS, a Kubernetes cluster, ...). Needs
`pip install "./crates/boomdyn-py[dask]"`.

The journal folder makes the study resumable: run the script again after an interruption and
only the missing cases run. The table is the one `boomdyn sweep` writes.

Run: python dask_sweep.py
"""

import os

from distributed import Client, LocalCluster

import boomdyn

quick = bool(os.environ.get("BOOMDYN_EXAMPLE_QUICK"))
study = {
    "sampling": "latin-hypercube",
    "count": 8 if quick else 200,
    "seed": 1,
    "base": {"preset": "hold"},
    "parameters": [
        {"field": "platform.mass", "range": [80.0, 300.0]},
        {"field": "initial.theta[1]", "range": [1.8, 2.3]},
        {"field": "time.t_end", "range": [0.2, 0.2] if quick else [2.0, 2.0]},
    ],
}

if __name__ == "__main__":
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        df = boomdyn.sweep(study, client=client, journal="dask-sweep")
    worst = df.sort_values("platform_max_deviation_m").iloc[-1]
    print(df[["case", "platform.mass", "initial.theta[1]", "platform_max_deviation_m"]].head())
    print(f"worst case {int(worst['case'])}: {worst['platform_max_deviation_m'] * 1e3:.2f} mm "
          f"at {worst['platform.mass']:.0f} kg, theta1 = {worst['initial.theta[1]']:.3f} rad")
