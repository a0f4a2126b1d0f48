"""The seed paper's case from Python: the flexible arm against the rigid one, and the modes.

Run: python quickstart.py   (BOOMDYN_EXAMPLE_QUICK=1 for a short run)
"""

import os

import boomdyn

t_end = 0.5 if os.environ.get("BOOMDYN_EXAMPLE_QUICK") else None

# The flexible arm (the paper's formulation) against the rigid arm: Figs. 3-6 as numbers.
c = boomdyn.compare(preset="hold", t_end=t_end)
print(c)
flex, rigid = c.flexible, c.rigid
sag = (flex["py"] - rigid["py"]).min()
print(f"platform sags {-sag * 1e3:.2f} mm below the rigid prediction at worst")

# A run with its metrics against the rigid, ideally tracked path.
r = boomdyn.run(preset="luffing", t_end=2.0 if t_end else None)
m = r.summary["metrics"]
print(f"luffing: platform deviation {m['platform_max_deviation_m'] * 1e3:.2f} mm max, "
      f"cylinder 1 pressure {r['pa1'].max() / 1e5:.1f} bar max")

# The natural modes at the initial pose.
for label in boomdyn.modes(preset="hold", count=4)["labels"]:
    print(label)

# Everything as a DataFrame (needs pandas).
try:
    df = r.to_pandas()
    print(df[["t", "theta1", "px", "py"]].describe().loc[["min", "max"]])
except ImportError:
    print("pip install pandas for Result.to_pandas()")
