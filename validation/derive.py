#!/usr/bin/env python3
"""Independent symbolic check of `boomdyn eval`.

Derives, with sympy and from docs/model.md alone (not from the Rust sources), the
equations of motion M(z) z'' = f(z, z') of the folding-boom arm in the three
formulations (`full`, `paper`, `rigid`), the cylinder lengths, Jacobians and bias
accelerations, and the energy parts; then compares them with what `boomdyn eval`
prints at random states.

Usage: derive.py [--boomdyn PATH] [--preset hold] [--modes 2] [--states 5] [--seed S]

The binary defaults to $BOOMDYN, else target/release/boomdyn relative to the repository
root (the parent of this folder). The last line printed is `N passed, M failed`
(N, M = numbers of quantity comparisons); the exit code is non-zero on any failure.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import sympy as sp

TOL = 1e-10
FORMULATIONS = ("full", "paper", "rigid")
HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


# --------------------------------------------------------------------------- boomdyn


def run_eval(binary, preset, formulation, modes, state=None):
    cmd = [binary, "eval", "--preset", preset, "--formulation", formulation,
           "--modes", str(modes)]
    if state is not None:
        cmd += ["--state", ",".join(repr(float(v)) for v in state)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` exited {proc.returncode}:\n{proc.stderr}")
    return json.loads(proc.stdout)


# --------------------------------------------------------------------------- model


class Model:
    """Symbolic model of one arm (from the `arm` JSON) in one formulation."""

    def __init__(self, arm, formulation):
        self.formulation = formulation
        booms = arm["booms"]
        nb = len(booms)
        nmodes = [0 if formulation == "rigid" else int(b["modes"]) for b in booms]
        self.nmodes = nmodes
        self.values = {}  # parameter symbol -> numeric value

        def par(name, value, positive=False):
            s = sp.Symbol(name, positive=True) if positive else sp.Symbol(name, real=True)
            self.values[s] = float(value)
            return s

        # parameters
        self.l = [par(f"l{k+1}", b["length"], True) for k, b in enumerate(booms)]
        self.m = [par(f"m{k+1}", b["mass"], True) for k, b in enumerate(booms)]
        self.EI = [par(f"EI{k+1}", b["bending_stiffness"], True) for k, b in enumerate(booms)]
        self.mp = par("mp", arm["platform"]["mass"])
        self.g = par("g", arm["gravity"])

        # coordinates, in boomdyn's order: theta1..theta_nb, q1_1.., q2_1.., ...
        th = [sp.Symbol(f"theta{k+1}", real=True) for k in range(nb)]
        q = [[sp.Symbol(f"q{k+1}_{p+1}", real=True) for p in range(nmodes[k])]
             for k in range(nb)]
        z = th + [s for qk in q for s in qk]
        zd = [sp.Symbol(f"d_{s.name}", real=True) for s in z]
        zdd = [sp.Symbol(f"dd_{s.name}", real=True) for s in z]
        self.th, self.q, self.z, self.zd, self.zdd = th, q, z, zd, zdd
        self.names = [s.name for s in z]
        n = len(z)
        qzero = {s: 0 for qk in q for s in qk}

        def tdiff(expr):
            """Time derivative along the motion (chain rule)."""
            return sum(sp.diff(expr, zi) * zdi for zi, zdi in zip(z, zd))

        # integration placeholders: X = x, S[k][p] = sin((p+1) pi x / l_k)
        x = sp.Symbol("x", real=True)
        X = sp.Symbol("X", real=True)
        S = [[sp.Symbol(f"S{k+1}_{p+1}", real=True) for p in range(nmodes[k])]
             for k in range(nb)]
        integral_cache = {}

        def integrate_poly(expr, k):
            """int_0^l_k expr dx, expr polynomial in X and S[k] (other factors constant)."""
            gens = [X] + S[k]
            poly = sp.Poly(sp.expand(expr), *gens)
            total = 0
            for monom, coeff in poly.terms():
                key = (k, monom)
                if key not in integral_cache:
                    integrand = x ** monom[0]
                    for p, e in enumerate(monom[1:]):
                        integrand *= sp.sin((p + 1) * sp.pi * x / self.l[k]) ** e
                    integral_cache[key] = sp.integrate(integrand, (x, 0, self.l[k]))
                total += coeff * integral_cache[key]
            return total

        e = [sp.Matrix([sp.cos(t), sp.sin(t)]) for t in th]
        nrm = [sp.Matrix([-sp.sin(t), sp.cos(t)]) for t in th]

        # origins: boom 1 at O, boom k+1 at the tip of boom k (with deflection, which
        # vanishes identically for sine modes: sin(p pi) = 0)
        origin = [sp.zeros(2, 1)]

        def point(k, xs, shape):
            v = sum((qkp * sk for qkp, sk in zip(q[k], shape)), sp.Integer(0))
            return origin[k] + xs * e[k] + v * nrm[k]

        def shapes_at(k, xs):
            return [sp.sin((p + 1) * sp.pi * xs / self.l[k]) for p in range(nmodes[k])]

        for k in range(nb - 1):
            origin.append(point(k, self.l[k], shapes_at(k, self.l[k])))
        P = point(nb - 1, self.l[nb - 1], shapes_at(nb - 1, self.l[nb - 1]))
        self.P = P

        # kinetic energy and gravity of the booms, exact (deflected positions)
        T_full = sp.Integer(0)
        Vg_full = sp.Integer(0)
        Vg_rigid = sp.Integer(0)
        Vs = sp.Integer(0)
        for k in range(nb):
            rho = self.m[k] / self.l[k]
            R = point(k, X, S[k])            # any point of boom k, placeholders for x
            Rd = R.applyfunc(tdiff)
            T_full += rho / 2 * integrate_poly((Rd.T * Rd)[0, 0], k)
            Vg_full += self.g * rho * integrate_poly(R[1], k)
            Vg_rigid += self.g * rho * integrate_poly(R[1].subs(qzero), k)
            vk = sum((q[k][p] * sp.sin((p + 1) * sp.pi * x / self.l[k])
                      for p in range(nmodes[k])), sp.Integer(0))
            Vs += self.EI[k] / 2 * sp.integrate(sp.diff(vk, x, 2) ** 2, (x, 0, self.l[k]))
        Pd = P.applyfunc(tdiff)
        T_full += self.mp / 2 * (Pd.T * Pd)[0, 0]
        Vg_full += self.mp * self.g * P[1]
        Vg_rigid += self.mp * self.g * P[1].subs(qzero)
        Vs = sp.expand(Vs)

        M_full = sp.hessian(T_full, zd).applyfunc(sp.expand)
        self.M_arm_full = M_full
        if formulation == "paper":
            # kinetic energy with the mass matrix frozen at q = 0; gravity on the rigid part
            M_arm = M_full.subs(qzero)
            T = (sp.Matrix([zd]) * M_arm * sp.Matrix(zd))[0, 0] / 2
            Vg = Vg_rigid
        else:  # full, rigid (rigid has no q: both coincide)
            M_arm = M_full
            T = T_full
            Vg = Vg_full
        self.M_arm, self.T_arm, self.Vg, self.Vs = M_arm, T, Vg, Vs

        # exact Lagrange equations: d/dt dL/dzd - dL/dz = Q
        L = T - Vg - Vs
        E = []
        for i in range(n):
            pi_ = sp.diff(L, zd[i])
            dpdt = tdiff(pi_) + sum(sp.diff(pi_, zd[j]) * zdd[j] for j in range(n))
            E.append(dpdt - sp.diff(L, z[i]))
        E = sp.Matrix(E)
        M_lag = E.jacobian(zdd)
        rest = E.subs({s: 0 for s in zdd})

        # cylinders, exact kinematics in every formulation
        def attach(spec, j, which):
            if "ground" in spec:
                return sp.Matrix([par(f"{which}{j}_X", spec["ground"]["x"]),
                                  par(f"{which}{j}_Y", spec["ground"]["y"])])
            b = spec["boom"]
            k = int(b["boom"])
            a = par(f"{which}{j}_a", b["abscissa"])
            return point(k, a, shapes_at(k, a))

        ys, Js, biases, Fnp = [], [], [], []
        Q = sp.zeros(n, 1)
        M_cyl = sp.zeros(n, n)
        V_cyl = sp.Integer(0)
        T_piston = sp.Integer(0)
        for j, cyl in enumerate(arm.get("cylinders", [])):
            A = attach(cyl["base"], j + 1, "base")
            B = attach(cyl["rod"], j + 1, "rod")
            dvec = B - A
            y = sp.sqrt(dvec[0] ** 2 + dvec[1] ** 2)
            J = sp.Matrix([[sp.diff(y, zi) for zi in z]])
            ydot = (J * sp.Matrix(zd))[0, 0]
            bias = tdiff(ydot)                       # (dJ/dt) zdot
            law = cyl["law"]
            f0 = par(f"f0_{j+1}", law["preload"])
            c = par(f"c_{j+1}", law["stiffness"])
            d = par(f"d_{j+1}", law["damping"])
            my = par(f"my_{j+1}", law["piston_mass"])
            yf = par(f"yfree_{j+1}", law["free_length"])
            F_rest = f0 - c * (y - yf) - d * ydot    # F = F_rest - my * y''
            Q += J.T * (F_rest - my * bias)
            M_cyl += my * J.T * J
            V_cyl += -f0 * (y - yf) + c / 2 * (y - yf) ** 2
            T_piston += my / 2 * ydot ** 2
            ys.append(y)
            Js.append(J)
            biases.append(bias)
            Fnp.append((F_rest, my))
        self.n, self.nc = n, len(ys)

        M = M_lag + M_cyl
        f = Q - rest
        self.M_lag = M_lag

        nc = len(ys)
        Jmat = sp.Matrix.vstack(*Js) if nc else sp.zeros(0, n)
        outputs = (
            M, f,
            sp.Matrix(ys) if nc else sp.zeros(0, 1),
            Jmat,
            sp.Matrix(biases) if nc else sp.zeros(0, 1),
            sp.Matrix([F for F, _ in Fnp]) if nc else sp.zeros(0, 1),
            sp.Matrix([my for _, my in Fnp]) if nc else sp.zeros(0, 1),
            T + T_piston, Vg, Vs, V_cyl, P,
        )
        self.psyms = list(self.values)
        self.pvals = [self.values[s] for s in self.psyms]
        self._fn = sp.lambdify([z, zd, self.psyms], outputs, modules="numpy", cse=True)

    def evaluate(self, zv, zdv):
        (M, f, y, J, bias, Frest, my, Ekin, Eg, Es, Ec, P) = self._fn(
            list(zv), list(zdv), self.pvals)
        n, nc = self.n, self.nc
        M = np.array(M, dtype=float).reshape(n, n)
        f = np.array(f, dtype=float).reshape(n)
        y = np.array(y, dtype=float).reshape(nc)
        J = np.array(J, dtype=float).reshape(nc, n)
        bias = np.array(bias, dtype=float).reshape(nc)
        Frest = np.array(Frest, dtype=float).reshape(nc)
        my = np.array(my, dtype=float).reshape(nc)
        zdd = np.linalg.solve(M, f)
        rates = J @ np.asarray(zdv, dtype=float)
        forces = Frest - my * (J @ zdd + bias)
        Ekin, Eg, Es, Ec = float(Ekin), float(Eg), float(Es), float(Ec)
        return {
            "mass_matrix": M,
            "force": f,
            "accelerations": zdd,
            "cylinder_lengths": y,
            "cylinder_jacobians": J,
            "cylinder_rates": rates,
            "cylinder_bias_accelerations": bias,
            "cylinder_forces": forces,
            "platform": np.array(P, dtype=float).reshape(2),
            "energy.kinetic": Ekin,
            "energy.gravity": Eg,
            "energy.strain": Es,
            "energy.cylinders": Ec,
            "energy.total": Ekin + Eg + Es + Ec,
        }


# --------------------------------------------------------------------------- paper eq. (13)


def paper_eq13_checks(model):
    """The `paper` mass matrix at q = 0 and the strain Hessian against the seed's
    printed G, M, H, N (eq. 13): symbolic identities, independent of boomdyn."""
    if model.nmodes != [2, 2]:
        return []
    l1, l2 = model.l
    m1, m2 = model.m
    EI1, EI2 = model.EI
    m = model.mp
    th1, th2 = model.th
    pi = sp.pi
    c12 = sp.cos(th1 - th2)
    G = sp.Matrix([[(m1 / 3 + m2 + m) * l1 ** 2, (m2 / 2 + m) * l1 * l2 * c12],
                   [(m2 / 2 + m) * l1 * l2 * c12, (m2 / 3 + m) * l2 ** 2]])
    Mq = sp.diag(m1 / 2, m1 / 2, m2 / 2, m2 / 2)
    H = sp.Matrix([[m1 * l1 / pi, -m1 * l1 / (2 * pi), 2 * m2 * l1 / pi * c12, 0],
                   [0, 0, m2 * l2 / pi, -m2 * l2 / (2 * pi)]])
    N = sp.diag(EI1 * pi ** 4 / (2 * l1 ** 3), 8 * EI1 * pi ** 4 / l1 ** 3,
                EI2 * pi ** 4 / (2 * l2 ** 3), 8 * EI2 * pi ** 4 / l2 ** 3)
    Ma = model.M_arm  # frozen arm mass matrix (no pistons)
    qs = model.z[2:]
    derived = {
        "G": Ma[:2, :2], "M": Ma[2:, 2:], "H": Ma[:2, 2:],
        "N": sp.hessian(model.Vs, qs),
    }
    printed = {"G": G, "M": Mq, "H": H, "N": N}
    results = []
    for key in ("G", "M", "H", "N"):
        diff = (derived[key] - printed[key]).applyfunc(sp.simplify)
        results.append((key, diff == sp.zeros(*diff.shape), diff))
    return results


# --------------------------------------------------------------------------- comparison


def rel_err(a, b):
    """max|a - b| / max|b| (absolute if b is all zero); index of the worst entry."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if a.size == 0 and b.size == 0:   # e.g. no cylinders: [] vs a 0 x n Jacobian
        return 0.0, None, ""
    if a.shape != b.shape:
        return np.inf, None, "shape %s vs %s" % (a.shape, b.shape)
    diff = np.abs(a - b)
    scale = np.max(np.abs(b))
    idx = np.unravel_index(int(np.argmax(diff)), diff.shape)
    err = float(np.max(diff) / scale) if scale > 0 else float(np.max(diff))
    return err, tuple(int(i) for i in idx), ""


def get_boomdyn(js, key):
    if key.startswith("energy."):
        return js["energy"][key.split(".", 1)[1]]
    return js[key]


def random_states(rng, n, count):
    """Angles near the paper's pose, q of size 1e-3..1e-2 m, velocities 0.1..1."""
    states = []
    nth = 2
    for _ in range(count):
        th = [2.09 + rng.uniform(-0.5, 0.5), 0.52 + rng.uniform(-0.5, 0.5)]
        qs = [rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-3, -2) for _ in range(n - nth)]
        zd = [rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-1, 0) for _ in range(n)]
        states.append((np.array(th + qs), np.array(zd)))
    return states


def fmt_index(idx, names, shape_kind):
    if idx is None:
        return "-"
    if shape_kind == "matrix_z":
        return f"[{names[idx[0]]}, {names[idx[1]]}]"
    if shape_kind == "jac":
        return f"[cylinder {idx[0] + 1}, {names[idx[1]]}]"
    if shape_kind == "vec_z":
        return f"[{names[idx[0]]}]"
    if shape_kind == "vec_cyl":
        return f"[cylinder {idx[0] + 1}]"
    if shape_kind == "xy":
        return "[X]" if idx[0] == 0 else "[Y]"
    return ""


QUANTITIES = [
    ("mass_matrix", "matrix_z"),
    ("force", "vec_z"),
    ("accelerations", "vec_z"),
    ("cylinder_lengths", "vec_cyl"),
    ("cylinder_jacobians", "jac"),
    ("cylinder_rates", "vec_cyl"),
    ("cylinder_bias_accelerations", "vec_cyl"),
    ("cylinder_forces", "vec_cyl"),
    ("platform", "xy"),
    ("energy.kinetic", "scalar"),
    ("energy.gravity", "scalar"),
    ("energy.strain", "scalar"),
    ("energy.cylinders", "scalar"),
    ("energy.total", "scalar"),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--boomdyn", default=os.environ.get(
        "BOOMDYN", os.path.join(REPO, "target", "release", "boomdyn")),
        help="path to the boomdyn binary (default: $BOOMDYN or target/release/boomdyn)")
    ap.add_argument("--preset", default="hold")
    ap.add_argument("--modes", type=int, default=2)
    ap.add_argument("--states", type=int, default=5, help="random states per formulation")
    ap.add_argument("--seed", type=int, default=20240611)
    ap.add_argument("--formulations", default=",".join(FORMULATIONS))
    ap.add_argument("--tol", type=float, default=TOL)
    ap.add_argument("--verbose", action="store_true", help="print every comparison")
    args = ap.parse_args()

    binary = args.boomdyn
    if not os.path.isabs(binary) and not os.path.exists(binary):
        binary = os.path.join(REPO, binary)
    if not (os.path.isfile(binary) and os.access(binary, os.X_OK)):
        print(f"error: boomdyn binary not found or not executable: {binary}", file=sys.stderr)
        print("0 passed, 1 failed")
        return 2

    t_start = time.time()
    rng = np.random.default_rng(args.seed)
    passed = failed = 0
    failures = []
    table = []  # (formulation, quantity, max err, worst state)

    for form in args.formulations.split(","):
        try:
            base = run_eval(binary, args.preset, form, args.modes)
        except RuntimeError as exc:
            print(f"FAIL {form}: boomdyn eval failed: {exc}")
            failed += 1
            continue
        if base.get("formulation") != form:
            print(f"FAIL {form}: boomdyn reports formulation {base.get('formulation')!r}")
            failed += 1
            continue
        t0 = time.time()
        model = Model(base["arm"], form)
        t_derive = time.time() - t0
        names = model.names
        if base["coordinates"] != names:
            print(f"FAIL {form}: coordinates {base['coordinates']} != derived {names}")
            failed += 1
            continue
        print(f"[{form}] derived {model.n} coordinates, {model.nc} cylinders "
              f"in {t_derive:.1f} s")

        if form == "paper":
            for key, ok, diff in paper_eq13_checks(model):
                tag = f"paper eq.(13) printed {key} == derived (symbolic)"
                if ok:
                    passed += 1
                    table.append((form, f"eq13.{key} (symbolic)", 0.0, "-"))
                else:
                    failed += 1
                    failures.append(f"FAIL {tag}: derived - printed = {diff}")
                    table.append((form, f"eq13.{key} (symbolic)", np.inf, "-"))

        if form == "rigid" and args.preset == "hold" and model.nc:
            # model.md: f0 holds the rigid arm in static equilibrium at the initial pose,
            # and the law's reference length is y at that pose. Checked on our equations.
            z0 = np.array(base["z"], dtype=float)
            ref0 = model.evaluate(z0, np.zeros_like(z0))
            f0v = np.array([c["law"]["preload"] for c in base["arm"]["cylinders"]])
            scale = np.max(np.abs(ref0["cylinder_jacobians"].T @ f0v))
            checks = [
                ("hold: f(z0, 0) = 0 (rel. to J^T f0)",
                 float(np.max(np.abs(ref0["force"])) / scale)),
                ("hold: y(z0) = free_length",
                 rel_err([c["law"]["free_length"] for c in base["arm"]["cylinders"]],
                         ref0["cylinder_lengths"])[0]),
            ]
            for label, err in checks:
                if err < args.tol:
                    passed += 1
                else:
                    failed += 1
                    failures.append(f"FAIL {form} {label}: rel err {err:.3e} at z0 = {list(z0)}")
                table.append((form, label, err, "initial state"))

        worst = {qn: (-1.0, None, None) for qn, _ in QUANTITIES}
        for si, (zv, zdv) in enumerate(random_states(rng, model.n, args.states)):
            state = list(zv) + list(zdv)
            state_str = ",".join(repr(float(v)) for v in state)
            try:
                js = run_eval(binary, args.preset, form, args.modes, state)
            except RuntimeError as exc:
                failed += 1
                failures.append(f"FAIL {form} state {si}: boomdyn eval failed: {exc}")
                continue
            ref = model.evaluate(zv, zdv)
            for qn, kind in QUANTITIES:
                a = get_boomdyn(js, qn)
                b = ref[qn]
                err, idx, note = rel_err(a, b)
                ok = err < args.tol
                if ok:
                    passed += 1
                else:
                    failed += 1
                    msg = (f"FAIL {form} {qn}: rel err {err:.3e} >= {args.tol:g} "
                           f"at state {si} (z,zdot = {state_str})")
                    if note:
                        msg += f": {note}"
                    elif idx is not None:
                        av = np.asarray(a, dtype=float).reshape(np.shape(b))[idx] \
                            if np.ndim(b) else float(a)
                        bv = np.asarray(b)[idx] if np.ndim(b) else float(b)
                        msg += (f", entry {fmt_index(idx, names, kind)}: "
                                f"boomdyn {float(av):.15g}, derived {float(bv):.15g}")
                    failures.append(msg)
                if args.verbose:
                    print(f"  {form:6s} state {si} {qn:28s} {err:.2e} {'ok' if ok else 'FAIL'}")
                if err > worst[qn][0]:
                    worst[qn] = (err, si, idx if err > 0 else None)
        for qn, kind in QUANTITIES:
            err, si, idx = worst[qn]
            if si is None:  # no state evaluated
                table.append((form, qn, np.inf, "no state evaluated"))
                continue
            where = "exact at all states" if err == 0 else \
                f"state {si} {fmt_index(idx, names, kind)}"
            table.append((form, qn, err, where))

    print()
    print(f"{'formulation':11s} {'quantity':30s} {'max rel err':>12s}  {'status':6s} worst at")
    for form, qn, err, where in table:
        status = "ok" if err < args.tol else "FAIL"
        print(f"{form:11s} {qn:30s} {err:12.2e}  {status:6s} {where}")
    print()
    for msg in failures:
        print(msg)
    print(f"(tolerance {args.tol:g}, seed {args.seed}, {time.time() - t_start:.1f} s)")
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
