#!/usr/bin/env python3
"""Work-precision study: boomdyn against Python ODE solvers on the `hold` case.

Case: `boomdyn ... --preset hold --formulation paper`, 10 s, state x = [z, z'] (12 entries).
Every peer integrates the independent model of model.py (numba-compiled when numba imports),
which is first checked against `boomdyn eval` at random states (abort on disagreement).

Steps:
 1. model check: M, f and accelerations against `boomdyn eval --state` (rel. 1e-10);
 2. reference: scipy DOP853 at rtol 1e-13, atol 1e-15 on the model, sampled at t = 0, 0.01,
    ..., 10 s; checked against DOP853 at rtol 1e-12 (self-convergence) and against boomdyn bdf
    at rtol 1e-11, atol 1e-14 (independent code);
 3. for each solver and rtol in --rtols (atol = rtol * 1e-3): wall time and errors
    error_P_m   = max over the samples of |P - P_ref| (platform, m; P = l1 e1 + l2 e2),
    error_q11_m = max over the samples of |q1_1 - q1_1,ref| (m);
    wall time: best of 3 when a run takes under 2 s, else one run; peers: the solve call
    only (output on the 0.01 s grid); boomdyn: summary.json run.wall_time_s (the process
    wall time is recorded too). A run predicted (from the solver's previous tolerances) to
    take over --max-run-s is dropped, and so are the tighter ones of that solver;
 4. results/results.csv, results/results.json, results/work_precision.{png,svg},
    results/summary.md.

Usage: study.py [--boomdyn PATH] [--rtols 1e-4,...] [--max-run-s 120] [--quick]
                [--damping-ratio Z --out DIR]   (every mode damped: the damped variant)
The binary defaults to $BOOMDYN, else target/release/boomdyn relative to the repository root.
"""

import argparse
import csv
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
import model as peer_model  # noqa: E402

T_END = 10.0
DT = 0.01
TGRID = np.round(np.arange(0, int(round(T_END / DT)) + 1) * DT, 12)
CHECK_TOL = 1e-10
BOOMDYN_METHODS = ["bdf", "tsit45", "esdirk34", "esdirk547", "tr-bdf2", "dop853"]
SCIPY_METHODS = ["DOP853", "LSODA", "RK45", "Radau", "BDF"]   # cheap ones first
PYDIFFSOL_METHODS = ["bdf", "tsit45", "esdirk34", "tr_bdf2"]
REF_RTOL, REF_ATOL = 1e-13, 1e-15
SELF_RTOL, SELF_ATOL = 1e-12, 1e-14
XREF_RTOL, XREF_ATOL = 1e-11, 1e-14
ERROR_LEVELS = [1e-4, 1e-6, 1e-8]
BEST_OF_UNDER_S = 2.0
# Structural damping ratio of every mode (--damping-ratio): 0 is the paper's case.
DAMPING_RATIO = 0.0
REPS = 3


def log(msg):
    print(msg, flush=True)


# --------------------------------------------------------------------------- binary


def resolve_binary(arg):
    b = arg or os.environ.get("BOOMDYN") or "target/release/boomdyn"
    if not os.path.isabs(b):
        b = os.path.abspath(b) if os.path.exists(b) else os.path.join(REPO, b)
    if not os.access(b, os.X_OK):
        sys.exit(f"boomdyn binary not found or not executable: {b} (build it or set BOOMDYN)")
    return b


def boomdyn_run(binary, method, rtol, atol, outdir, timeout):
    cmd = [binary, "run", "--preset", "hold", "--formulation", "paper",
           "--t-end", repr(T_END), "--dt-out", repr(DT), f"--rtol={rtol!r}",
           f"--atol={atol!r}", "--method", method, "--out", outdir,
           f"--damping-ratio={DAMPING_RATIO!r}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    proc_wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` exited {proc.returncode}: {proc.stderr.strip()}")
    with open(os.path.join(outdir, "summary.json")) as fh:
        summary = json.load(fh)
    data = np.genfromtxt(os.path.join(outdir, "timeseries.csv"), delimiter=",", names=True)
    return summary, data, proc_wall


# --------------------------------------------------------------------------- model check


def random_states(rng, count):
    states = []
    for _ in range(count):
        th = [2.09 + rng.uniform(-0.5, 0.5), 0.52 + rng.uniform(-0.5, 0.5)]
        q = [rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-6, -2) for _ in range(4)]
        zd = [rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-2, 0) for _ in range(6)]
        states.append(np.array(th + q + zd))
    return states


def rel(a, b):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def check_model(m, binary, nstates, seed):
    rng = np.random.default_rng(seed)
    states = [m.x0.copy()] + random_states(rng, nstates)
    worst = {"M": 0.0, "f": 0.0, "acc": 0.0, "y": 0.0, "P": 0.0}
    failures = []
    for si, x in enumerate(states):
        js = peer_model.boomdyn_eval(binary, state=x, damping_ratio=DAMPING_RATIO)
        r = m.evaluate(x[:6], x[6:])
        for key, bkey in [("M", "mass_matrix"), ("f", "force"), ("acc", "accelerations"),
                          ("y", "cylinder_lengths"), ("P", "platform")]:
            e = rel(r[key], js[bkey])
            worst[key] = max(worst[key], e)
            if not e < CHECK_TOL:
                failures.append(f"state {si} {key}: rel err {e:.3e} (x = {[float(v) for v in x]})")
        # the first-order right-hand side the solvers see
        xd = m.rhs(0.0, x)
        e = rel(xd[6:], js["accelerations"])
        if not e < CHECK_TOL:
            failures.append(f"state {si} rhs: rel err {e:.3e}")
    return worst, failures, len(states)


# --------------------------------------------------------------------------- peers


class Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise Timeout()


I5 = int(np.argmin(np.abs(TGRID - 5.0)))   # last sample with t <= 5 s


def upto5(e):
    return float(np.max(e[:I5 + 1]))


def errors_of(theta1, theta2, q11, ref, l1, l2):
    px = l1 * np.cos(theta1) + l2 * np.cos(theta2)
    py = l1 * np.sin(theta1) + l2 * np.sin(theta2)
    eP = np.hypot(px - ref["px"], py - ref["py"])
    eq = np.abs(q11 - ref["q11"])
    return float(np.max(eP)), float(np.max(eq)), eP, eq


def scipy_solve(m, method, rtol, atol, t_end=T_END, t_eval=TGRID, hard_s=None, x0=None):
    from scipy.integrate import solve_ivp
    kw = {"jac": m.jac} if method in ("BDF", "Radau", "LSODA") else {}
    if hard_s:
        signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(int(math.ceil(hard_s)))
    try:
        t0 = time.perf_counter()
        sol = solve_ivp(m.rhs, (0.0, t_end), m.x0 if x0 is None else x0, method=method, rtol=rtol, atol=atol,
                        t_eval=t_eval, **kw)
        wall = time.perf_counter() - t0
    finally:
        if hard_s:
            signal.alarm(0)
    return sol, wall


class PyDiffsol:
    def __init__(self, m):
        import pydiffsol as ds
        self.ds = ds
        t0 = time.perf_counter()
        self.ode = ds.Ode(m.diffsl, matrix_type=ds.nalgebra_dense)
        self.jit_s = time.perf_counter() - t0
        self.version = ds.version()
        self.diffsol_version = ds.diffsol_version()
        self.params = np.array([])
        # the JIT-compiled DiffSL right-hand side must be the model's
        rng = np.random.default_rng(3)
        worst = 0.0
        for x in [m.x0] + random_states(rng, 4):
            a = np.asarray(self.ode.rhs(self.params, 0.0, x), float)
            worst = max(worst, rel(a, m.rhs(0.0, x)))
        self.rhs_check = worst
        if not worst < 1e-12:
            raise RuntimeError(f"DiffSL rhs differs from model.rhs: rel {worst:.3e}")

    def solve(self, method, rtol, atol):
        self.ode.ode_solver = getattr(self.ds, method)
        self.ode.rtol = rtol
        self.ode.atol = atol
        t0 = time.perf_counter()
        sol = self.ode.solve_dense(self.params, TGRID)
        wall = time.perf_counter() - t0
        return np.asarray(sol.ys), np.asarray(sol.ts), wall


def scikits_cvode_solve(m, rtol, atol):
    """CVODE BDF via scikits-odes (only used where it installs; untested on this machine)."""
    from scikits.odes import ode

    def rhseqn(t, y, ydot):
        ydot[:] = m.rhs(t, np.asarray(y))

    solver = ode("cvode", rhseqn, old_api=False, lmm_type="BDF", nonlinsolver="newton",
                 rtol=rtol, atol=atol, max_steps=10 ** 8)
    t0 = time.perf_counter()
    sol = solver.solve(TGRID, m.x0)
    wall = time.perf_counter() - t0
    return sol, wall


# --------------------------------------------------------------------------- equal error


def wall_at_error(points, target):
    """points: [(error, wall)] in tolerance order. Log-log interpolation of the wall time at
    `target` on the segments that bracket it (the cheapest if several). Returns (wall, kind):
    kind 'interp', 'bound' (every run is already more accurate: wall <= the cheapest run's) or
    None (not reached)."""
    pts = [(e, w) for e, w in points if e > 0 and w > 0 and math.isfinite(e)]
    if not pts:
        return None, None
    best = None
    for (e0, w0), (e1, w1) in zip(pts, pts[1:]):
        lo, hi = min(e0, e1), max(e0, e1)
        if lo <= target <= hi:
            if e0 == e1:
                w = min(w0, w1)
            else:
                s = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
                w = math.exp(math.log(w0) + s * (math.log(w1) - math.log(w0)))
            best = w if best is None else min(best, w)
    for e, w in pts:   # a run hitting the level exactly
        if e == target:
            best = w if best is None else min(best, w)
    if best is not None:
        return best, "interp"
    if all(e < target for e, _ in pts):
        return min(w for _, w in pts), "bound"
    return None, None


# --------------------------------------------------------------------------- main


def versions():
    out = {"python": platform.python_version()}
    for mod in ("numpy", "scipy", "matplotlib", "numba", "pydiffsol"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:
            try:
                import importlib.metadata as md
                out[mod] = md.version(mod)
            except Exception:
                out[mod] = None
    try:
        import importlib.metadata as md
        out["scikits-odes"] = md.version("scikits-odes")
    except Exception:
        out["scikits-odes"] = None
    return out


def machine():
    cpu = None
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform()}


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--boomdyn", default=None)
    ap.add_argument("--rtols", default="1e-4,1e-5,1e-6,1e-7,1e-8,1e-9")
    ap.add_argument("--atol-factor", type=float, default=1e-3)
    ap.add_argument("--max-run-s", type=float, default=120.0,
                    help="drop a run predicted to take longer (and tighter ones)")
    ap.add_argument("--hard-limit-s", type=float, default=180.0,
                    help="abort a peer run that still takes longer")
    ap.add_argument("--budget-s", type=float, default=840.0,
                    help="drop a run predicted to end the study past this many seconds")
    ap.add_argument("--states", type=int, default=5, help="random states for the model check")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--solvers", default=None,
                    help="comma list to restrict, e.g. boomdyn-bdf,scipy-DOP853")
    ap.add_argument("--quick", action="store_true",
                    help="smoke test: rtols 1e-4,1e-5, one repetition")
    ap.add_argument("--damping-ratio", type=float, default=0.0,
                    help="structural damping ratio of every mode (0: the paper's case)")
    args = ap.parse_args()
    global DAMPING_RATIO
    if not 0.0 <= args.damping_ratio < 1.0:
        sys.exit(f"--damping-ratio {args.damping_ratio}: expected a ratio in [0, 1)")
    DAMPING_RATIO = args.damping_ratio
    t_study = time.perf_counter()
    rtols = [float(s) for s in args.rtols.split(",")]
    reps = REPS
    if args.quick:
        rtols, reps = [1e-4, 1e-5], 1
    binary = resolve_binary(args.boomdyn)
    os.makedirs(args.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="peers-study-")
    meta = {"binary": binary, "versions": versions(), "machine": machine(),
            "case": "hold, paper formulation, t_end 10 s, samples every 0.01 s"
                    + (f", modal damping ratio {DAMPING_RATIO:g}" if DAMPING_RATIO else ""),
            "damping_ratio": DAMPING_RATIO,
            "rtols": rtols, "atol_factor": args.atol_factor, "notes": [], "skipped": []}
    bv = subprocess.run([binary, "--version"], capture_output=True, text=True)
    meta["boomdyn_version"] = bv.stdout.strip()
    import hashlib
    with open(binary, "rb") as fh:
        meta["boomdyn_sha256"] = hashlib.sha256(fh.read()).hexdigest()
    log(f"boomdyn: {binary} ({meta['boomdyn_version']})")
    log(f"versions: {meta['versions']}")

    # ---- model and its check against boomdyn eval
    t0 = time.perf_counter()
    m = peer_model.Model.from_boomdyn(binary, damping_ratio=DAMPING_RATIO)
    meta["model_backend"] = m.backend
    meta["model_build_s"] = time.perf_counter() - t0
    log(f"model: {m.backend}, {len(m.program.stmts)} scalar statements, "
        f"built in {meta['model_build_s']:.1f} s")
    worst, failures, nst = check_model(m, binary, args.states, args.seed)
    meta["model_check"] = {"states": nst, "tolerance": CHECK_TOL, "worst_rel": worst}
    log(f"model check at {nst} states (initial + {nst - 1} random): worst rel. errors "
        + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    if failures:
        for f in failures:
            log("FAIL " + f)
        sys.exit("model.py disagrees with `boomdyn eval`: aborting before any timing")
    import timeit
    x0 = m.x0
    n = 20000
    meta["rhs_call_us"] = min(timeit.repeat(lambda: m.rhs(0.0, x0), number=n, repeat=3)) / n * 1e6
    meta["jac_call_us"] = min(timeit.repeat(lambda: m.jac(0.0, x0), number=n // 10,
                                            repeat=3)) / (n // 10) * 1e6
    log(f"model.rhs {meta['rhs_call_us']:.2f} us/call from Python, "
        f"FD jac {meta['jac_call_us']:.2f} us/call")

    # ---- reference
    log(f"reference: scipy DOP853 rtol {REF_RTOL:g} atol {REF_ATOL:g} ...")
    sol, wall = scipy_solve(m, "DOP853", REF_RTOL, REF_ATOL)
    if sol.status != 0:
        sys.exit(f"reference failed: {sol.message}")
    ref = {"t": sol.t, "th1": sol.y[0], "th2": sol.y[1], "q11": sol.y[2]}
    ref["px"], ref["py"] = m.platform(sol.y[0], sol.y[1])
    meta["reference"] = {"solver": "scipy DOP853", "rtol": REF_RTOL, "atol": REF_ATOL,
                         "wall_s": wall, "nfev": int(sol.nfev)}
    log(f"  {wall:.1f} s, {sol.nfev} rhs evaluations; theta1(10) = {sol.y[0, -1]:.12f}, "
        f"P(10) = ({ref['px'][-1]:.9f}, {ref['py'][-1]:.9f}) m")
    np.savetxt(os.path.join(args.out, "reference.csv"),
               np.column_stack([sol.t, sol.y.T, ref["px"], ref["py"]]), delimiter=",",
               header="t,theta1,theta2,q1_1,q1_2,q2_1,q2_2,dtheta1,dtheta2,dq1_1,dq1_2,"
                      "dq2_1,dq2_2,px,py", comments="", fmt="%.17g")
    s2, w2 = scipy_solve(m, "DOP853", SELF_RTOL, SELF_ATOL)
    eP, eq, ePt, _ = errors_of(s2.y[0], s2.y[1], s2.y[2], ref, m.l1, m.l2)
    meta["reference"]["self_check"] = {"rtol": SELF_RTOL, "atol": SELF_ATOL,
                                       "diff_P_m": eP, "diff_q11_m": eq,
                                       "diff_P_5s_m": upto5(ePt), "wall_s": w2}
    log(f"  self-check DOP853 rtol {SELF_RTOL:g}: max |dP| {eP:.2e} m, |dq11| {eq:.2e} m")
    # round-off floor: the same reference from an initial angle moved by one ulp. The
    # equilibrium is unstable, so such a perturbation grows ~e^t: errors at t = 10 s below
    # this floor are round-off, not truncation, and cannot be resolved by any tolerance.
    floor = {"diff_P_m": 0.0, "diff_q11_m": 0.0, "diff_P_5s_m": 0.0}
    for i in (0, 1):
        xp = m.x0.copy()
        xp[i] = np.nextafter(xp[i], np.inf)
        sp_ = scipy_solve(m, "DOP853", REF_RTOL, REF_ATOL, x0=xp)[0]
        a, b, c, _ = errors_of(sp_.y[0], sp_.y[1], sp_.y[2], ref, m.l1, m.l2)
        floor = {"diff_P_m": max(floor["diff_P_m"], a), "diff_q11_m": max(floor["diff_q11_m"], b),
                 "diff_P_5s_m": max(floor["diff_P_5s_m"], upto5(c))}
    meta["reference"]["roundoff_floor"] = floor
    log(f"  round-off floor (theta1(0) or theta2(0) + 1 ulp): max |dP| {floor['diff_P_m']:.2e} m "
        f"(up to 5 s {floor['diff_P_5s_m']:.2e}), |dq11| {floor['diff_q11_m']:.2e} m")
    summ, data, pw = boomdyn_run(binary, "bdf", XREF_RTOL, XREF_ATOL,
                                 os.path.join(work, "xref"), timeout=600)
    assert np.allclose(data["t"], TGRID, atol=1e-9), "boomdyn samples are not the 0.01 s grid"
    eP, eq, ePt, _ = errors_of(data["theta1"], data["theta2"], data["q1_1"], ref, m.l1, m.l2)
    eP_csv = float(np.max(np.hypot(data["px"] - ref["px"], data["py"] - ref["py"])))
    pcons = float(np.max(np.hypot(*(np.array(m.platform(data["theta1"], data["theta2"]))
                                    - np.array([data["px"], data["py"]])))))
    meta["reference"]["boomdyn_check"] = {
        "method": "bdf", "rtol": XREF_RTOL, "atol": XREF_ATOL,
        "diff_P_m": eP_csv, "diff_P_m_from_theta": eP, "diff_q11_m": eq,
        "diff_P_m_up_to_5s": upto5(np.hypot(data["px"] - ref["px"], data["py"] - ref["py"])),
        "wall_s": summ["run"]["wall_time_s"], "steps": summ["run"]["statistics"]["steps"],
        "px_py_vs_theta_m": pcons}
    log(f"  boomdyn bdf rtol {XREF_RTOL:g} atol {XREF_ATOL:g}: max |dP| {eP_csv:.2e} m "
        f"(up to 5 s {meta['reference']['boomdyn_check']['diff_P_m_up_to_5s']:.2e}), "
        f"|dq11| {eq:.2e} m; its px,py vs l1 e1 + l2 e2: {pcons:.1e} m")

    # ---- solver list
    solvers = [("boomdyn-" + mm, "boomdyn", mm) for mm in BOOMDYN_METHODS]
    pyd = None
    try:
        pyd = PyDiffsol(m)
        meta["pydiffsol"] = {"installed": True, "version": pyd.version,
                             "diffsol": pyd.diffsol_version, "jit_s": pyd.jit_s,
                             "rhs_check_rel": pyd.rhs_check}
        solvers += [("pydiffsol-" + mm, "pydiffsol", mm) for mm in PYDIFFSOL_METHODS]
        log(f"pydiffsol {pyd.version} (diffsol {pyd.diffsol_version}): DiffSL JIT "
            f"{pyd.jit_s:.2f} s, rhs vs model.rhs rel {pyd.rhs_check:.1e}")
    except ImportError as exc:
        meta["pydiffsol"] = {"installed": False, "reason": str(exc)}
        log(f"pydiffsol not available: {exc}")
    except Exception as exc:  # installed but unusable
        meta["pydiffsol"] = {"installed": True, "usable": False, "reason": repr(exc)}
        log(f"pydiffsol unusable: {exc!r}")
    try:
        import scikits.odes  # noqa: F401
        meta["scikits_odes"] = {"installed": True}
        solvers.append(("scikits-odes-cvode-bdf", "scikits", "cvode"))
    except ImportError as exc:
        meta["scikits_odes"] = {"installed": False, "reason": str(exc)}
        log(f"scikits-odes not available: {exc}")
    solvers += [("scipy-" + mm, "scipy", mm) for mm in SCIPY_METHODS]
    if args.solvers:
        keep = set(args.solvers.split(","))
        solvers = [s for s in solvers if s[0] in keep]
    # optional-install log written by run.sh
    inst = os.path.join(HERE, "results", "optional_installs.txt")
    if os.path.exists(inst):
        with open(inst) as fh:
            meta["optional_installs"] = fh.read().strip()

    # warm up scipy code paths (numba specializations) outside the timings
    for _, kind, mm in solvers:
        if kind == "scipy":
            scipy_solve(m, mm, 1e-4, 1e-7, t_end=0.01, t_eval=None)

    # ---- the runs
    rows = []
    for name, kind, mm in solvers:
        history = []   # wall times of this solver, loose to tight
        dropped = False
        for rtol in rtols:
            atol = rtol * args.atol_factor
            if dropped:
                meta["skipped"].append({"solver": name, "rtol": rtol,
                                        "why": "a looser tolerance was already dropped"})
                continue
            if history:
                # growth per tolerance step: the larger of the last two ratios, + 20 %
                ratios = [b / a for a, b in zip(history[:-1], history[1:])][-2:]
                fac = max(ratios) if ratios else 3.2
                fac = min(max(fac, 1.0), 10.0) * 1.2
                pred = history[-1] * fac
                elapsed = time.perf_counter() - t_study
                # a best-of-3 run costs up to 3 x 2 s more
                cost = pred if pred >= BEST_OF_UNDER_S else reps * pred
                why = None
                if pred > args.max_run_s:
                    why = (f"predicted {pred:.0f} s > {args.max_run_s:.0f} s "
                           f"(previous {history[-1]:.1f} s x {fac:.2f})")
                elif elapsed + cost > args.budget_s:
                    why = (f"predicted {pred:.0f} s would pass the study budget "
                           f"{args.budget_s:.0f} s (elapsed {elapsed:.0f} s)")
                if why:
                    dropped = True
                    meta["skipped"].append({"solver": name, "rtol": rtol, "why": why})
                    log(f"{name:24s} rtol {rtol:.0e}: dropped, {why}")
                    continue
            row = {"solver": name, "kind": "boomdyn" if kind == "boomdyn" else "peer",
                   "rtol": rtol, "atol": atol, "wall_s": None, "proc_wall_s": None,
                   "reps": 0, "error_P_m": None, "error_q11_m": None, "error_P_5s_m": None, "steps": None,
                   "nfev": None, "njev": None, "status": "ok", "note": ""}
            try:
                if kind == "boomdyn":
                    walls, pws = [], []
                    for rep in range(reps):
                        od = os.path.join(work, f"{mm}-{rtol:g}-{rep}")
                        summ, data, pw = boomdyn_run(binary, mm, rtol, atol, od,
                                                     timeout=args.hard_limit_s)
                        walls.append(summ["run"]["wall_time_s"])
                        pws.append(pw)
                        if rep == 0:
                            run0, data0 = summ["run"], data
                        shutil.rmtree(od, ignore_errors=True)
                        if walls[0] >= BEST_OF_UNDER_S:
                            break
                    st = run0["statistics"]
                    row.update(wall_s=min(walls), proc_wall_s=min(pws), reps=len(walls),
                               steps=st["steps"], nfev=st["rhs_evaluations"],
                               njev=st.get("jacobians"))
                    if run0.get("failure") or run0["t_reached"] < T_END - 1e-9:
                        row["status"] = "failed"
                        row["note"] = f"failure {run0.get('failure')} at t {run0['t_reached']}"
                    k = min(len(data0["t"]), len(TGRID))
                    sub = {kk: v[:k] for kk, v in ref.items()}
                    ePt = np.hypot(data0["px"][:k] - sub["px"], data0["py"][:k] - sub["py"])
                    eP = float(np.max(ePt))
                    eq = float(np.max(np.abs(data0["q1_1"][:k] - sub["q11"])))
                    row.update(error_P_m=eP, error_q11_m=eq, error_P_5s_m=upto5(ePt))
                elif kind == "pydiffsol":
                    walls = []
                    for rep in range(reps):
                        ys, ts, w = pyd.solve(mm, rtol, atol)
                        walls.append(w)
                        if rep == 0:
                            ys0, ts0 = ys, ts
                        if walls[0] >= BEST_OF_UNDER_S:
                            break
                    row.update(wall_s=min(walls), reps=len(walls))
                    if ys0.shape[1] != len(TGRID) or not np.all(np.isfinite(ys0)):
                        row["status"] = "failed"
                        row["note"] = f"returned {ys0.shape[1]} samples"
                    k = min(ys0.shape[1], len(TGRID))
                    sub = {kk: v[:k] for kk, v in ref.items()}
                    eP, eq, ePt, _ = errors_of(ys0[0, :k], ys0[1, :k], ys0[2, :k], sub,
                                             m.l1, m.l2)
                    row.update(error_P_m=eP, error_q11_m=eq, error_P_5s_m=upto5(ePt))
                elif kind == "scikits":
                    sol, w = scikits_cvode_solve(m, rtol, atol)
                    yv = np.asarray(sol.values.y)
                    row.update(wall_s=w, reps=1)
                    if yv.shape[0] != len(TGRID):
                        row["status"] = "failed"
                        row["note"] = f"flag {sol.flag}, {yv.shape[0]} samples"
                    k = min(yv.shape[0], len(TGRID))
                    sub = {kk: v[:k] for kk, v in ref.items()}
                    eP, eq, ePt, _ = errors_of(yv[:k, 0], yv[:k, 1], yv[:k, 2], sub, m.l1, m.l2)
                    row.update(error_P_m=eP, error_q11_m=eq, error_P_5s_m=upto5(ePt))
                else:  # scipy
                    walls = []
                    for rep in range(reps):
                        sol, w = scipy_solve(m, mm, rtol, atol, hard_s=args.hard_limit_s)
                        walls.append(w)
                        if rep == 0:
                            sol0 = sol
                        if walls[0] >= BEST_OF_UNDER_S:
                            break
                    row.update(wall_s=min(walls), reps=len(walls), nfev=int(sol0.nfev),
                               njev=int(sol0.njev))
                    if sol0.status != 0:
                        row["status"] = "failed"
                        row["note"] = sol0.message
                    k = min(len(sol0.t), len(TGRID))
                    sub = {kk: v[:k] for kk, v in ref.items()}
                    eP, eq, ePt, _ = errors_of(sol0.y[0, :k], sol0.y[1, :k], sol0.y[2, :k], sub,
                                             m.l1, m.l2)
                    row.update(error_P_m=eP, error_q11_m=eq, error_P_5s_m=upto5(ePt))
            except (Timeout, subprocess.TimeoutExpired):
                row.update(status="timeout", note=f"aborted after {args.hard_limit_s:.0f} s",
                           wall_s=args.hard_limit_s)
                dropped = True
            except Exception as exc:
                row.update(status="error", note=repr(exc)[:300])
            rows.append(row)
            if row["wall_s"] is not None:
                history.append(row["wall_s"])
            log(f"{name:24s} rtol {rtol:.0e}: wall {fmt(row['wall_s'], '.3f')} s "
                f"(x{row['reps']}), err P {fmt(row['error_P_m'], '.2e')} m, "
                f"q11 {fmt(row['error_q11_m'], '.2e')} m, nfev {row['nfev']} "
                f"{row['status']} {row['note']}")
    shutil.rmtree(work, ignore_errors=True)

    # ---- equal-error ratios
    ratios = equal_error(rows)
    meta["equal_error"] = ratios
    meta["total_s"] = time.perf_counter() - t_study
    write_outputs(args.out, rows, meta)
    log(f"wrote {args.out}/results.csv, results.json, work_precision.png/.svg, summary.md")
    log(f"total study time {meta['total_s']:.0f} s")
    return 0


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def equal_error(rows):
    by = {}
    for r in rows:
        if r["status"] == "ok" and r["error_P_m"] is not None:
            by.setdefault(r["solver"], []).append((r["error_P_m"], r["wall_s"]))
    out = []
    for level in ERROR_LEVELS:
        walls = {s: wall_at_error(p, level) for s, p in by.items()}
        entry = {"error_m": level, "wall_s": {s: w for s, (w, k) in walls.items() if w},
                 "kind": {s: k for s, (w, k) in walls.items() if w}}

        def fastest(pred):
            cands = [(w, s) for s, (w, k) in walls.items() if w and pred(s)]
            return min(cands) if cands else (None, None)
        bw, bs = fastest(lambda s: s.startswith("boomdyn-"))
        pw, ps = fastest(lambda s: not s.startswith("boomdyn-"))
        sw, ss = fastest(lambda s: s.startswith("scipy-") or s.startswith("scikits"))
        entry.update(boomdyn=bs, boomdyn_wall=bw, peer=ps, peer_wall=pw,
                     python_peer=ss, python_peer_wall=sw)
        entry["speedup_vs_fastest_peer"] = (pw / bw) if (bw and pw) else None
        entry["speedup_vs_fastest_scipy"] = (sw / bw) if (bw and sw) else None
        out.append(entry)
    return out


# --------------------------------------------------------------------------- outputs


COLUMNS = ["solver", "kind", "rtol", "atol", "wall_s", "proc_wall_s", "reps", "error_P_m",
           "error_q11_m", "error_P_5s_m", "steps", "nfev", "njev", "status", "note"]


def write_outputs(outdir, rows, meta):
    with open(os.path.join(outdir, "results.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else
                            (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                        for k in COLUMNS})
    with open(os.path.join(outdir, "results.json"), "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=1)
    plot(outdir, rows, meta["reference"].get("roundoff_floor", {}).get("diff_P_m"))
    summary_md(outdir, rows, meta)


STYLE = {  # same colour for the same algorithm in boomdyn and pydiffsol
    "bdf": ("tab:blue", "o"), "tsit45": ("tab:orange", "s"), "esdirk34": ("tab:green", "^"),
    "tr-bdf2": ("tab:red", "D"), "tr_bdf2": ("tab:red", "D"), "dop853": ("tab:purple", "v"),
    "DOP853": ("tab:purple", "v"), "LSODA": ("tab:brown", "P"), "RK45": ("tab:pink", "X"),
    "Radau": ("tab:gray", "*"), "BDF": ("tab:olive", "h"), "cvode": ("tab:cyan", "p"),
}


def plot(outdir, rows, floor=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.6), sharey=True)
    names = []
    for r in rows:
        if r["solver"] not in names:
            names.append(r["solver"])
    for ax, key, label in [(axes[0], "error_P_m", "max |P - P_ref| over t = 0..10 s (m)"),
                           (axes[1], "error_q11_m",
                            "max |q1_1 - q1_1,ref| over t = 0..10 s (m)")]:
        for s in names:
            pts = [(r[key], r["wall_s"], r["rtol"]) for r in rows
                   if r["solver"] == s and r["status"] == "ok" and r[key]]
            if not pts:
                continue
            e, w, tol = zip(*pts)
            method = s.split("-", 1)[1] if s.startswith("boomdyn-") else s.rsplit("-", 1)[-1]
            if s.startswith("scikits"):
                method = "cvode"
            color, marker = STYLE.get(method, ("black", "o"))
            solid = s.startswith("boomdyn-")
            hollow = s.startswith("pydiffsol-")
            ax.loglog(e, w, linestyle="-" if solid else "--", marker=marker, color=color,
                      lw=2.2 if solid else 1.3, ms=6 if solid else 5,
                      mfc="white" if hollow else color, label=s)
            # the loosest tolerance of each line, as a label
            ax.annotate(f"{tol[0]:.0e}", (e[0], w[0]), fontsize=6, color=color,
                        xytext=(3, 3), textcoords="offset points")
        if key == "error_P_m":
            for lev in ERROR_LEVELS:
                ax.axvline(lev, color="0.6", lw=0.8, ls=":")
            if floor:
                ax.axvspan(floor / 10, floor, color="0.85", zorder=0)
                ax.text(floor, ax.get_ylim()[0] * 1.15, " round-off\n floor", fontsize=7,
                        color="0.4", ha="right", va="bottom")
        ax.set_xlabel(label)
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("wall time of the 10 s integration (s)")
    axes[0].set_title("platform position P")
    axes[1].set_title("modal coordinate q1_1")
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    damped = f", {DAMPING_RATIO:g} modal damping" if DAMPING_RATIO else ""
    fig.suptitle(f"hold case, paper formulation, 10 s{damped}: work-precision. boomdyn solid, peers "
                 "dashed (pydiffsol hollow); label = loosest rtol; atol = rtol x 1e-3",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "work_precision.png"), dpi=130)
    fig.savefig(os.path.join(outdir, "work_precision.svg"))
    plt.close(fig)


def summary_md(outdir, rows, meta):
    L = []
    ref = meta["reference"]
    bc = ref["boomdyn_check"]
    sc = ref["self_check"]
    v = meta["versions"]
    damped = f", modal damping ratio {DAMPING_RATIO:g}" if DAMPING_RATIO else ""
    L.append(f"# Work-precision study: boomdyn vs Python peers (hold, paper, 10 s{damped})\n")
    L.append("Generated by `validation/peers/study.py` (see README.md). Machine: "
             f"{meta['machine']['cpu']}, {meta['machine']['cores']} cores; "
             f"Python {v['python']}, numpy {v['numpy']}, scipy {v['scipy']}, "
             f"numba {v['numba']}, pydiffsol {v['pydiffsol']}; {meta['boomdyn_version']}. "
             f"Total study time {meta['total_s']:.0f} s.\n")
    L.append("Error measures: `error_P_m` = max over the samples t = 0, 0.01, ..., 10 s of "
             "|P - P_ref| (platform position, m; peers: P = l1 e1 + l2 e2 from their angles, "
             "boomdyn: its px, py); `error_q11_m` = max |q1_1 - q1_1,ref| (m). Wall time: "
             "best of 3 for runs under 2 s, else one run; peers: the solve call only; "
             "boomdyn: summary.json `run.wall_time_s` (process wall time in results.csv). "
             "atol = rtol x 1e-3.\n")
    L.append("## Model check and reference\n")
    mc = meta["model_check"]
    L.append(f"- model.py ({meta['model_backend']}) vs `boomdyn eval` at {mc['states']} "
             "states: worst relative difference " +
             ", ".join(f"{k} {x:.1e}" for k, x in mc["worst_rel"].items()) +
             f" (limit {mc['tolerance']:g}). rhs call from Python {meta['rhs_call_us']:.2f} us, "
             f"finite-difference Jacobian {meta['jac_call_us']:.2f} us.")
    L.append(f"- reference: {ref['solver']} rtol {ref['rtol']:g} atol {ref['atol']:g} on "
             f"model.py ({ref['wall_s']:.1f} s, {ref['nfev']} rhs evaluations).")
    L.append(f"- reference self-check, DOP853 rtol {sc['rtol']:g}: max |dP| "
             f"{sc['diff_P_m']:.2e} m, max |dq1_1| {sc['diff_q11_m']:.2e} m.")
    fl = ref.get("roundoff_floor")
    if fl:
        L.append(f"- round-off floor: the reference restarted with theta1(0) or theta2(0) moved "
                 f"by one ulp (4e-16 rad) differs from it by up to {fl['diff_P_m']:.2e} m in P "
                 f"(up to t = 5 s: {fl['diff_P_5s_m']:.2e} m) and {fl['diff_q11_m']:.2e} m in "
                 "q1_1. The rigid equilibrium is unstable (growth ~e^t), so P errors at 10 s "
                 "below a few times this are round-off, not truncation, and no tolerance "
                 "removes them; a solver taking millions of steps sits higher on that floor.")
    L.append(f"- reference vs boomdyn bdf rtol {bc['rtol']:g} atol {bc['atol']:g} "
             f"(independent code): max |dP| {bc['diff_P_m']:.2e} m (up to t = 5 s: "
             f"{bc['diff_P_m_up_to_5s']:.2e} m), max |dq1_1| {bc['diff_q11_m']:.2e} m; "
             f"boomdyn's px, py agree with l1 e1 + l2 e2 of its angles to "
             f"{bc['px_py_vs_theta_m']:.1e} m.")
    pd = meta.get("pydiffsol", {})
    if pd.get("installed") and pd.get("usable", True):
        L.append(f"- pydiffsol {pd['version']} (diffsol {pd['diffsol']}) integrates the same "
                 f"equations as DiffSL generated by model.py (JIT {pd['jit_s']:.2f} s, not "
                 f"timed); its rhs matches model.rhs to {pd['rhs_check_rel']:.1e}.")
    L.append("")
    L.append("## Optional peers\n")
    L.append(f"- pydiffsol: {json.dumps(meta.get('pydiffsol'))}")
    L.append(f"- scikits-odes: {json.dumps(meta.get('scikits_odes'))}")
    if meta.get("optional_installs"):
        L.append("\nrun.sh install log:\n\n```\n" + meta["optional_installs"] + "\n```")
    L.append("")
    L.append("## Results\n")
    L.append("| solver | rtol | atol | wall (s) | process (s) | reps | error P (m) | "
             "error q1_1 (m) | error P, t <= 5 s (m) | steps | nfev | status |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        L.append(f"| {r['solver']} | {r['rtol']:.0e} | {r['atol']:.0e} | "
                 f"{fmt(r['wall_s'], '.4g')} | {fmt(r['proc_wall_s'], '.4g')} | {r['reps']} | "
                 f"{fmt(r['error_P_m'], '.2e')} | {fmt(r['error_q11_m'], '.2e')} | "
                 f"{fmt(r.get('error_P_5s_m'), '.2e')} | {r['steps'] if r['steps'] is not None else '-'} | "
                 f"{r['nfev'] if r['nfev'] is not None else '-'} | "
                 f"{r['status']}{(' ' + r['note']) if r['note'] else ''} |")
    if meta["skipped"]:
        L.append("\nDropped (would take over the per-run limit):\n")
        for s in meta["skipped"]:
            L.append(f"- {s['solver']} rtol {s['rtol']:.0e}: {s['why']}")
    L.append("\n## At equal error (platform position)\n")
    L.append("Each solver's wall time is interpolated log-log between its runs at the given "
             "error (`<=` marks a bound: every run of that solver was already more accurate, "
             "so the loosest run's time bounds it from above). Speed-up = fastest peer's "
             "time / fastest boomdyn method's time (> 1: boomdyn is faster). Levels within "
             "10x of the round-off floor are marked (*): there the ratio is indicative only."
             "\n")
    L.append("| error (m) | fastest boomdyn | wall (s) | fastest peer | wall (s) | speed-up | "
             "fastest scipy | wall (s) | speed-up vs scipy |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for e in meta["equal_error"]:
        def wv(s):
            if not s:
                return "not reached"
            w = e["wall_s"][s]
            return ("<= " if e["kind"][s] == "bound" else "") + f"{w:.3g}"

        def sp_(x, a, b):
            if x is None:
                return "-"
            flag = " (bound)" if "bound" in (e["kind"].get(a), e["kind"].get(b)) else ""
            return f"{x:.2f}x{flag}"
        star = " (*)" if fl and e["error_m"] < 10 * fl["diff_P_m"] else ""
        L.append(f"| {e['error_m']:.0e}{star} | {e['boomdyn'] or '-'} | {wv(e['boomdyn'])} | "
                 f"{e['peer'] or '-'} | {wv(e['peer'])} | "
                 f"{sp_(e['speedup_vs_fastest_peer'], e['boomdyn'], e['peer'])} | "
                 f"{e['python_peer'] or '-'} | {wv(e['python_peer'])} | "
                 f"{sp_(e['speedup_vs_fastest_scipy'], e['boomdyn'], e['python_peer'])} |")
    L.append("\nPer-solver wall time at each error level (s):\n")
    solvers = sorted({s for e in meta["equal_error"] for s in e["wall_s"]})
    L.append("| solver | " + " | ".join(f"{e['error_m']:.0e} m" for e in meta["equal_error"])
             + " |")
    L.append("|---|" + "---|" * len(meta["equal_error"]))
    for s in solvers:
        cells = []
        for e in meta["equal_error"]:
            if s in e["wall_s"]:
                cells.append(("<= " if e["kind"][s] == "bound" else "")
                             + f"{e['wall_s'][s]:.3g}")
            else:
                cells.append("not reached")
        L.append(f"| {s} | " + " | ".join(cells) + " |")
    L.append("\n![work-precision](work_precision.png)\n")
    with open(os.path.join(outdir, "summary.md"), "w") as fh:
        fh.write("\n".join(L) + "\n")


if __name__ == "__main__":
    sys.exit(main())
