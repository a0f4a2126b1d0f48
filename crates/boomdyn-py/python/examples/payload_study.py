"""How the platform's deviation from the rigid arm grows with the payload: many runs in
parallel with run_many (in Rust, all cores, the GIL released).

Run: python payload_study.py
"""

import os

import boomdyn

quick = bool(os.environ.get("BOOMDYN_EXAMPLE_QUICK"))
masses = [80.0, 150.0, 230.0, 310.0] if quick else [80.0 + 20.0 * i for i in range(12)]
cases = []
for mass in masses:
    s = boomdyn.scenario("hold")
    s["platform"]["mass"] = mass
    s["time"]["t_end"] = 0.5 if quick else 2.0
    cases.append(s)

for mass, r in zip(masses, boomdyn.run_many(cases)):
    if isinstance(r, boomdyn.CaseFailed):
        print(f"{mass:6.0f} kg: failed: {r.error}")
        continue
    m = r.summary["metrics"]
    print(f"{mass:6.0f} kg: max deviation {m['platform_max_deviation_m'] * 1e3:7.3f} mm, "
          f"lowest py {r['py'].min():.4f} m")
