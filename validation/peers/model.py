"""Independent numpy/numba model of the folding-boom arm, `paper` formulation, N = 2 booms
with n = 2 sine modes each (docs/model.md), for the work-precision study.

Derived by hand from docs/model.md (not from the Rust sources, and not generated from
../derive.py, whose SymPy derivation is an independent cross-check of the same equations):

  z = [th1, th2, q11, q12, q21, q22],  w = dz/dt,  state x = [z, w] (12 entries)

  paper: T = 1/2 w^T M0(th) w with M0 = M(th, q = 0) (the seed's G, H, M of eq. 13), which
  depends on th only through c12 = cos(th1 - th2):
    M0[0,0] = (m1/3 + m2 + mp) l1^2     M0[0,1] = A c12,  A = (m2/2 + mp) l1 l2
    M0[1,1] = (m2/3 + mp) l2^2          M0[0,2] = m1 l1/pi,  M0[0,3] = -m1 l1/(2 pi)
    M0[0,4] = B c12,  B = 2 m2 l1/pi    M0[1,4] = m2 l2/pi,  M0[1,5] = -m2 l2/(2 pi)
    M0[q,q] = diag(m1/2, m1/2, m2/2, m2/2), all other entries 0.
  Lagrange: M0 w' + dM0/dt w - dT/dz = -dV/dz + Q, with s12 = sin(th1 - th2):
    (dM0/dt w - dT/dz) = s12 * [A w2^2 + B w2 w21,  -(A w1^2 + B w1 w21),  0, 0,
                                -B w1 (w1 - w2),  0]
  V = g [(m1/2 + m2 + mp) l1 sin th1 + (m2/2 + mp) l2 sin th2]      (rigid part only, eq. 9)
      + sum_kp 1/2 k_kp q_kp^2,  k_k1 = EI_k pi^4 / (2 l_k^3),  k_k2 = 8 EI_k pi^4 / l_k^3.
  Cylinders, exact kinematics: a point at abscissa a of boom k is
    R = O_k + a e_k + v_k(a) n_k,  O_1 = 0,  O_2 = l1 e1,  v_k(a) = sum_p q_kp sin(p pi a/l_k);
    y = |R_rod - R_base|,  J = dy/dz,  b = (dJ/dt) w = u . R''|_(z''=0) + (|d'|^2 - y'^2)/y,
    F = f0 - c (y - y_free) - d y' - m_y (J z'' + b),  Q = J^T F
  so M = M0 + sum m_y J^T J and f = -(dM0/dt w - dT/dz) - dV/dz + sum J^T (f0 - c (y - y_free)
  - d y' - m_y b). The accelerations solve M z'' = f by an unrolled Cholesky factorization.

The equations are written once, as a straight-line program of scalar assignments (`Program`,
only + - * /, sin, cos, sqrt and named temporaries), from which two back ends are generated:

  * Python source compiled with numba.njit when numba imports (the fast path), else run as
    plain Python/numpy (the fallback; set PEERS_NO_NUMBA=1 to force it);
  * DiffSL source for pydiffsol (`diffsl_code`), so the pydiffsol peer integrates exactly the
    same equations, JIT-compiled by its own LLVM back end.

All parameters come from the JSON of `boomdyn eval --preset hold` (`arm`, `gravity`, `z`,
`zdot`); `Model.from_boomdyn(binary)` runs it.
"""

import json
import math
import os
import subprocess

import numpy as np

try:
    if os.environ.get("PEERS_NO_NUMBA"):
        raise ImportError("PEERS_NO_NUMBA is set")
    import numba
    HAVE_NUMBA = True
    NUMBA_VERSION = numba.__version__
except ImportError:  # plain numpy fallback
    numba = None
    HAVE_NUMBA = False
    NUMBA_VERSION = None

NZ = 6   # generalized coordinates
NX = 12  # first-order state


def _num(v):
    """A float literal that both Python and DiffSL parse (negatives parenthesized)."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"non-finite parameter {v}")
    s = repr(v)
    return f"({s})" if v < 0 else s


class Program:
    """A straight-line program: ordered scalar assignments name = expr."""

    RESERVED = {"u", "t", "F", "M", "dudt", "in", "out", "stop", "reset", "N"}

    def __init__(self):
        self.stmts = []
        self.names = set()

    def let(self, name, expr):
        assert name.isalnum() and name[0].isalpha() and name not in self.RESERVED, name
        assert name not in self.names, f"duplicate {name}"
        self.names.add(name)
        self.stmts.append((name, expr))
        return name


def _lin(terms):
    """Sum of (coefficient_expr, name) terms, skipping None coefficients."""
    parts = [f"{c} * {n}" for c, n in terms if c is not None]
    return " + ".join(parts) if parts else "0.0"


def build_program(arm):
    """The paper-formulation right-hand side of the arm as a Program.

    Inputs are named x0..x11 (the state); outputs: mm{i}{j} (mass matrix, i <= j), ff{i}
    (force), acc{i} (accelerations), px, py (platform), cyly{j} (cylinder lengths)."""
    booms = arm["booms"]
    assert len(booms) == 2 and all(int(b["modes"]) == 2 for b in booms), \
        "this model is written for 2 booms with 2 modes each"
    for b in booms:
        fam = b.get("mode_family", "pinned-pinned-sine")
        assert fam == "pinned-pinned-sine", fam
    l1, l2 = (float(b["length"]) for b in booms)
    m1, m2 = (float(b["mass"]) for b in booms)
    EI1, EI2 = (float(b["bending_stiffness"]) for b in booms)
    mp = float(arm["platform"]["mass"])
    g = float(arm["gravity"])
    pi = math.pi
    L = [l1, l2]

    p = Program()
    th1, th2, q11, q12, q21, q22 = (p.let(n, f"x{i}") for i, n in
                                    enumerate(["th1", "th2", "q11", "q12", "q21", "q22"]))
    w1, w2, r11, r12, r21, r22 = (p.let(n, f"x{i + 6}") for i, n in
                                  enumerate(["w1", "w2", "r11", "r12", "r21", "r22"]))
    z = [th1, th2, q11, q12, q21, q22]
    wv = [w1, w2, r11, r12, r21, r22]
    q = [[q11, q12], [q21, q22]]
    r = [[r11, r12], [r21, r22]]
    c1 = p.let("c1", f"cos({th1})")
    s1 = p.let("s1", f"sin({th1})")
    c2 = p.let("c2", f"cos({th2})")
    s2 = p.let("s2", f"sin({th2})")
    c12 = p.let("c12", f"{c1} * {c2} + {s1} * {s2}")   # cos(th1 - th2)
    s12 = p.let("s12", f"{s1} * {c2} - {c1} * {s2}")   # sin(th1 - th2)
    e = [(c1, s1), (c2, s2)]
    nrm = [(f"(-{s1})", c1), (f"(-{s2})", c2)]

    # frozen arm mass matrix M0 (upper triangle; zeros omitted)
    A = (m2 / 2 + mp) * l1 * l2
    B = 2 * m2 * l1 / pi
    M0 = {
        (0, 0): _num((m1 / 3 + m2 + mp) * l1 ** 2),
        (0, 1): f"{_num(A)} * {c12}",
        (1, 1): _num((m2 / 3 + mp) * l2 ** 2),
        (0, 2): _num(m1 * l1 / pi), (0, 3): _num(-m1 * l1 / (2 * pi)),
        (0, 4): f"{_num(B)} * {c12}",
        (1, 4): _num(m2 * l2 / pi), (1, 5): _num(-m2 * l2 / (2 * pi)),
        (2, 2): _num(m1 / 2), (3, 3): _num(m1 / 2),
        (4, 4): _num(m2 / 2), (5, 5): _num(m2 / 2),
    }
    # arm force: -(dM0/dt w - dT/dz) - dV/dz
    kq = [EI1 * pi ** 4 / (2 * l1 ** 3), 8 * EI1 * pi ** 4 / l1 ** 3,
          EI2 * pi ** 4 / (2 * l2 ** 3), 8 * EI2 * pi ** 4 / l2 ** 3]
    farm = [
        f"-{s12} * ({_num(A)} * {w2} * {w2} + {_num(B)} * {w2} * {r21})"
        f" - {_num(g * (m1 / 2 + m2 + mp) * l1)} * {c1}",
        f"{s12} * ({_num(A)} * {w1} * {w1} + {_num(B)} * {w1} * {r21})"
        f" - {_num(g * (m2 / 2 + mp) * l2)} * {c2}",
        f"-{_num(kq[0])} * {q11}",
        f"-{_num(kq[1])} * {q12}",
        f"{_num(B)} * {s12} * {w1} * ({w1} - {w2}) - {_num(kq[2])} * {q21}",
        f"-{_num(kq[3])} * {q22}",
    ]
    # structural damping (docs/model.md): -2 zeta sqrt(k_p m_p) q_p' per mode, with the boom's
    # own modal mass m_p = m / 2 of a sine mode (the platform is not in it)
    zeta = [float(b.get("damping_ratio", 0.0)) for b in booms]
    modal_mass = [m1 / 2, m1 / 2, m2 / 2, m2 / 2]
    for k, rate in enumerate([r11, r12, r21, r22]):
        z_k = zeta[k // 2]
        if z_k != 0.0:
            c_k = 2 * z_k * math.sqrt(kq[k] * modal_mass[k])
            farm[2 + k] += f" - {_num(c_k)} * {rate}"

    # --- points of the arm, their partial derivatives and velocity-quadratic accelerations
    def point(spec, tag):
        """Returns (X, Y, dX[i], dY[i], aX, aY) as names/exprs; dX[i] None where zero."""
        if "ground" in spec:
            gx = _num(spec["ground"]["x"])
            gy = _num(spec["ground"]["y"])
            return gx, gy, [None] * NZ, [None] * NZ, None, None
        k = int(spec["boom"]["boom"])
        a = float(spec["boom"]["abscissa"])
        S = [math.sin((pp + 1) * pi * a / L[k]) for pp in range(2)]
        v = p.let(f"v{tag}", _lin([(_num(S[0]), q[k][0]), (_num(S[1]), q[k][1])]))
        vd = p.let(f"vd{tag}", _lin([(_num(S[0]), r[k][0]), (_num(S[1]), r[k][1])]))
        ek, nk = e[k], nrm[k]
        wk = wv[k]
        X = f"{_num(a)} * {ek[0]} + {v} * {nk[0]}"
        Y = f"{_num(a)} * {ek[1]} + {v} * {nk[1]}"
        # dR/dth_k = a n_k - v e_k; dR/dq_kp = S_p n_k
        dX = [None] * NZ
        dY = [None] * NZ
        dX[k] = p.let(f"dx{tag}t", f"{_num(a)} * {nk[0]} - {v} * {ek[0]}")
        dY[k] = p.let(f"dy{tag}t", f"{_num(a)} * {nk[1]} - {v} * {ek[1]}")
        for pp in range(2):
            dX[2 + 2 * k + pp] = f"{_num(S[pp])} * {nk[0]}"
            dY[2 + 2 * k + pp] = f"{_num(S[pp])} * {nk[1]}"
        # R''(z'' = 0) = -(a w^2 + 2 v' w) e_k - v w^2 n_k
        ce = p.let(f"ce{tag}", f"-({_num(a)} * {wk} * {wk} + 2.0 * {vd} * {wk})")
        cn = p.let(f"cn{tag}", f"-{v} * {wk} * {wk}")
        aX = f"{ce} * {ek[0]} + {cn} * {nk[0]}"
        aY = f"{ce} * {ek[1]} + {cn} * {nk[1]}"
        if k == 1:  # origin of boom 2 at the (undeflected) tip of boom 1
            X = f"{_num(l1)} * {c1} + " + X
            Y = f"{_num(l1)} * {s1} + " + Y
            dX[0] = f"{_num(-l1)} * {s1}"
            dY[0] = f"{_num(l1)} * {c1}"
            aX = f"{_num(-l1)} * {w1} * {w1} * {c1} + " + aX
            aY = f"{_num(-l1)} * {w1} * {w1} * {s1} + " + aY
        X = p.let(f"X{tag}", X)
        Y = p.let(f"Y{tag}", Y)
        aX = p.let(f"ax{tag}", aX)
        aY = p.let(f"ay{tag}", aY)
        return X, Y, dX, dY, aX, aY

    def sub(a, b):
        if a is None and b is None:
            return None
        if b is None:
            return f"({a})"
        if a is None:
            return f"(-({b}))"
        return f"({a} - {b})"

    Mc = {}   # cylinder mass contributions (i, j) -> list of terms
    fc = [[] for _ in range(NZ)]
    cyl_lengths = []
    for j, cyl in enumerate(arm.get("cylinders", [])):
        Xb, Yb, dXb, dYb, aXb, aYb = point(cyl["base"], f"b{j}")
        Xr, Yr, dXr, dYr, aXr, aYr = point(cyl["rod"], f"r{j}")
        dx = p.let(f"dx{j}", f"{Xr} - {Xb}")
        dy = p.let(f"dy{j}", f"{Yr} - {Yb}")
        y = p.let(f"cyly{j}", f"sqrt({dx} * {dx} + {dy} * {dy})")
        cyl_lengths.append(y)
        ux = p.let(f"ux{j}", f"{dx} / {y}")
        uy = p.let(f"uy{j}", f"{dy} / {y}")
        Jn = []
        Dx, Dy = [], []
        for i in range(NZ):
            gx = sub(dXr[i], dXb[i])
            gy = sub(dYr[i], dYb[i])
            if gx is None and gy is None:
                Jn.append(None)
                Dx.append(None)
                Dy.append(None)
                continue
            gxn = p.let(f"gx{j}z{i}", gx if gx is not None else "0.0")
            gyn = p.let(f"gy{j}z{i}", gy if gy is not None else "0.0")
            Dx.append(gxn)
            Dy.append(gyn)
            Jn.append(p.let(f"jac{j}z{i}", f"{ux} * {gxn} + {uy} * {gyn}"))
        ddx = p.let(f"ddx{j}", _lin([(Dx[i], wv[i]) for i in range(NZ)]))   # d'
        ddy = p.let(f"ddy{j}", _lin([(Dy[i], wv[i]) for i in range(NZ)]))
        yd = p.let(f"yd{j}", _lin([(Jn[i], wv[i]) for i in range(NZ)]))
        acx = sub(aXr, aXb) or "0.0"
        acy = sub(aYr, aYb) or "0.0"
        bias = p.let(f"bias{j}", f"{ux} * {acx} + {uy} * {acy}"
                     f" + ({ddx} * {ddx} + {ddy} * {ddy} - {yd} * {yd}) / {y}")
        law = cyl["law"]
        my = float(law["piston_mass"])
        Fr = p.let(f"frest{j}",
                   f"{_num(law['preload'])} - {_num(law['stiffness'])} * ({y} - "
                   f"{_num(law['free_length'])}) - {_num(law['damping'])} * {yd}"
                   f" - {_num(my)} * {bias}")
        for i in range(NZ):
            if Jn[i] is None:
                continue
            fc[i].append(f"{Jn[i]} * {Fr}")
            if my != 0.0:
                for k in range(i, NZ):
                    if Jn[k] is not None:
                        Mc.setdefault((i, k), []).append(f"{_num(my)} * {Jn[i]} * {Jn[k]}")

    # assemble M (upper triangle) and f
    Mn = {}
    for i in range(NZ):
        for k in range(i, NZ):
            terms = ([M0[(i, k)]] if (i, k) in M0 else []) + Mc.get((i, k), [])
            Mn[(i, k)] = p.let(f"mm{i}{k}", " + ".join(terms) if terms else "0.0")
    fn = [p.let(f"ff{i}", " + ".join([f"({farm[i]})"] + fc[i])) for i in range(NZ)]

    # Cholesky M = L L^T, unrolled (Lij for i >= j), then forward/back substitution
    Ln = {}
    for jj in range(NZ):
        s = Mn[(jj, jj)] + "".join(f" - {Ln[(jj, k)]} * {Ln[(jj, k)]}" for k in range(jj))
        Ln[(jj, jj)] = p.let(f"lc{jj}{jj}", f"sqrt({s})")
        inv = p.let(f"li{jj}", f"1.0 / {Ln[(jj, jj)]}")
        for i in range(jj + 1, NZ):
            s = Mn[(jj, i)] + "".join(f" - {Ln[(i, k)]} * {Ln[(jj, k)]}" for k in range(jj))
            Ln[(i, jj)] = p.let(f"lc{i}{jj}", f"({s}) * {inv}")
    yv = []
    for i in range(NZ):
        s = fn[i] + "".join(f" - {Ln[(i, k)]} * {yv[k]}" for k in range(i))
        yv.append(p.let(f"fw{i}", f"({s}) * li{i}"))
    acc = [None] * NZ
    for i in reversed(range(NZ)):
        s = yv[i] + "".join(f" - {Ln[(k, i)]} * {acc[k]}" for k in range(i + 1, NZ))
        acc[i] = p.let(f"acc{i}", f"({s}) * li{i}")
    p.let("px", f"{_num(l1)} * {c1} + {_num(l2)} * {c2}")
    p.let("py", f"{_num(l1)} * {s1} + {_num(l2)} * {s2}")
    p.outputs = {"M": Mn, "f": fn, "acc": acc, "y": cyl_lengths, "P": ["px", "py"]}
    return p


# --------------------------------------------------------------------------- back ends


def python_source(prog):
    """Source of rhs(t, x), evaluate(x) and jac(t, x) for the program."""
    body = "".join(f"    {n} = {e}\n" for n, e in prog.stmts)
    head = "".join(f"    x{i} = x[{i}]\n" for i in range(NX))
    out = prog.outputs
    rhs = ("def rhs(t, x):\n" + head + body +
           "    out = np.empty(12)\n" +
           "".join(f"    out[{i}] = x{i + 6}\n" for i in range(NZ)) +
           "".join(f"    out[{i + 6}] = {out['acc'][i]}\n" for i in range(NZ)) +
           "    return out\n")
    ev = ("def evaluate_raw(x):\n" + head + body +
          "    M = np.empty((6, 6))\n    f = np.empty(6)\n    a = np.empty(6)\n"
          "    y = np.empty(2)\n    P = np.empty(2)\n" +
          "".join(f"    M[{i}, {k}] = {out['M'][(i, k)]}\n    M[{k}, {i}] = {out['M'][(i, k)]}\n"
                  for i in range(NZ) for k in range(i, NZ)) +
          "".join(f"    f[{i}] = {out['f'][i]}\n    a[{i}] = {out['acc'][i]}\n"
                  for i in range(NZ)) +
          "".join(f"    y[{j}] = {n}\n" for j, n in enumerate(out["y"])) +
          "    P[0] = px\n    P[1] = py\n"
          "    return M, f, a, y, P\n")
    return rhs + "\n" + ev


def _make_jac(rhs):
    def jac(t, x):
        """Forward-difference Jacobian of rhs (the upper half, d(z')/dw = I, is exact)."""
        f0 = rhs(t, x)
        Jm = np.zeros((12, 12))
        for i in range(6):
            Jm[i, i + 6] = 1.0
        xp = x.copy()
        for jj in range(12):
            h = 1.4901161193847656e-08 * max(1.0, abs(x[jj]))
            xp[jj] = x[jj] + h
            h = xp[jj] - x[jj]
            f1 = rhs(t, xp)
            for i in range(6, 12):
                Jm[i, jj] = (f1[i] - f0[i]) / h
            xp[jj] = x[jj]
        return Jm
    return jac


def diffsl_code(prog, x0):
    """DiffSL source of the same program, x' = [w, M^-1 f], for pydiffsol."""
    lines = ["u_i {"]
    lines += [f"  x{i} = {_num(v)}," for i, v in enumerate(x0)]
    lines.append("}")
    for n, e in prog.stmts:
        lines.append(f"{n} {{ {e} }}")
    lines.append("F_i {")
    lines += [f"  x{i + 6}," for i in range(NZ)]
    lines += [f"  {a}," for a in prog.outputs["acc"]]
    lines.append("}")
    return "\n".join(lines) + "\n"


class Model:
    """The compiled model of one arm. Attributes: rhs(t, x) -> x' (12), jac(t, x) -> 12x12,
    evaluate(z, zdot) -> dict(M, f, acc, y, P), x0, l1, l2, backend, diffsl."""

    def __init__(self, eval_json, use_numba=None):
        arm = eval_json["arm"]
        self.arm = arm
        self.l1 = float(arm["booms"][0]["length"])
        self.l2 = float(arm["booms"][1]["length"])
        self.x0 = np.array(list(eval_json["z"]) + list(eval_json["zdot"]), dtype=float)
        assert self.x0.size == NX, "expected 2 booms x 2 modes (12 states)"
        # the `arm` JSON has a gravity entry; the top level one is the same
        arm = dict(arm)
        arm.setdefault("gravity", eval_json.get("gravity", 9.81))
        self.program = build_program(arm)
        self.source = python_source(self.program)
        ns = {"np": np, "sin": math.sin, "cos": math.cos, "sqrt": math.sqrt}
        exec(compile(self.source, "<boom-model>", "exec"), ns)
        if use_numba is None:
            use_numba = HAVE_NUMBA
        if use_numba and not HAVE_NUMBA:
            raise RuntimeError("numba is not available")
        if use_numba:
            njit = numba.njit(cache=False, fastmath=False, nogil=True)
            self.rhs = njit(ns["rhs"])
            self._evaluate = njit(ns["evaluate_raw"])
            self.jac = njit(_make_jac(self.rhs))
            self.backend = f"numba {NUMBA_VERSION}"
        else:
            self.rhs = ns["rhs"]
            self._evaluate = ns["evaluate_raw"]
            self.jac = _make_jac(self.rhs)
            self.backend = "plain python/numpy (no numba)"
        self.diffsl = diffsl_code(self.program, self.x0)
        # warm up (numba compiles on the first call)
        self.rhs(0.0, self.x0)
        self.jac(0.0, self.x0)
        self._evaluate(self.x0)

    @classmethod
    def from_boomdyn(cls, binary, preset="hold", use_numba=None, damping_ratio=0.0):
        js = boomdyn_eval(binary, preset, damping_ratio=damping_ratio)
        assert js.get("formulation") == "paper", js.get("formulation")
        return cls(js, use_numba=use_numba)

    def evaluate(self, z, zdot):
        x = np.concatenate([np.asarray(z, float), np.asarray(zdot, float)])
        M, f, a, y, P = self._evaluate(x)
        return {"M": M, "f": f, "acc": a, "y": y, "P": P}

    def platform(self, theta1, theta2):
        """P = l1 e1 + l2 e2 (sine modes leave the tips undeflected), arrays allowed."""
        return (self.l1 * np.cos(theta1) + self.l2 * np.cos(theta2),
                self.l1 * np.sin(theta1) + self.l2 * np.sin(theta2))


def boomdyn_eval(binary, preset="hold", state=None, damping_ratio=0.0):
    cmd = [binary, "eval", "--preset", preset, "--formulation", "paper",
           f"--damping-ratio={damping_ratio!r}"]
    if state is not None:
        cmd += ["--state", ",".join(repr(float(v)) for v in state)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` exited {proc.returncode}:\n{proc.stderr}")
    return json.loads(proc.stdout)
