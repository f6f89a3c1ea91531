"""Derive the unicycle's equations of motion with sympy and write them as C.

Run from the repository root:  python csrc/gen/derive.py [--check]
Writes csrc/gen/dynamics_gen.c and csrc/gen/lanes_gen.h (with --check only compares).

Method (docs/dynamics.md): Kane's equations for the 11-coordinate open tree
(both five-bar loops cut at the knee), written in the wheel-plane frame
R = Rz(alpha) Rx(gamma) so every leg/body vector is planar and short.
For each body b with plane-frame centre-of-mass velocity v_b = Jv_b qd and
body-frame angular velocity w_b = Jw_b qd:

    M = sum_b  m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b
    h = sum_b  Jv_b^T m_b (dv_b/dq qd + Omega x v_b + g (0, sin gamma, cos gamma))
             + Jw_b^T (I_b dw_b/dq qd + w_b x I_b w_b)

Omega is the plane frame's angular velocity in its own components; the
Omega x v_b term turns rates of plane-frame components into plane-frame
components of the world acceleration. Friction and constraints are added by
hand in C (they are one line each).

Two forms are generated. The full one (11 coordinates, x0' and y0' free) is
the textbook KKT form. The rolling one uses the 9 speeds u = (psi' ... eta')
with rolling built in: the contact point's plane-frame velocity is then
(r_w psi', 0, 0), and Kane's equations with these nonholonomic partial
velocities give M9 = T^T M T and h9 = T^T (h + M Tdot u), T the 11x9 rolling
map; it is smaller (no yaw trigonometry) and is what the integrator uses.

Every expression depends on q only through the sines and cosines of nine
angles (ANGLES); the C code computes them once per evaluation (sc[2k] =
sin, sc[2k+1] = cos) and passes them to every generated function.
"""

import argparse
import pathlib
import re
import sys

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import precedence

NQ = 11
NAMES = ["x0", "y0", "psi", "alpha", "gamma", "beta", "th1", "th2", "th3", "th4", "eta"]

q = sp.symbols(" ".join(f"q_{n}" for n in NAMES))
qd = sp.symbols(" ".join(f"qd_{n}" for n in NAMES))
x0, y0, psi, alpha, gamma, beta, th1, th2, th3, th4, eta = q
x0d, y0d, psid, alphad, gammad, betad, th1d, th2d, th3d, th4d, etad = qd

P = {n: sp.Symbol(n) for n in
     "m_w m_b m_1 m_2 m_t e1 e2 e3 e4 e5 e6 r_w g".split()}
INERTIA = {}
for body in ("I_w", "I_b", "I_1", "I_2", "I_t"):
    INERTIA[body] = sp.symbols(f"{body}__0 {body}__1 {body}__2")


def Ry(p):
    return sp.Matrix([[sp.cos(p), 0, sp.sin(p)], [0, 1, 0], [-sp.sin(p), 0, sp.cos(p)]])


def Rz(p):
    return sp.Matrix([[sp.cos(p), -sp.sin(p), 0], [sp.sin(p), sp.cos(p), 0], [0, 0, 1]])


def Rx(p):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(p), -sp.sin(p)], [0, sp.sin(p), sp.cos(p)]])


def vec(x, z):
    return sp.Matrix([x, 0, z])


def timederiv(expr):
    """d/dt of an expression in q only (rates qd)."""
    return sum((sp.diff(expr, qi) * qdi for qi, qdi in zip(q, qd)), sp.S.Zero)


def bodies():
    """Each body: (mass, inertia triple, plane offset s from P0, body rotation
    relative to the plane frame as a 3x3 matrix)."""
    e1, e2, e3, e4, e5, e6, r = (P[k] for k in "e1 e2 e3 e4 e5 e6 r_w".split())
    W = vec(0, r)
    H = W + Ry(beta) * vec(0, e1)
    PR = W + Ry(psi) * vec(e3, 0)
    PL = W + Ry(psi) * vec(-e3, 0)
    return [
        ("wheel", P["m_w"], INERTIA["I_w"], W, Ry(psi)),
        ("body", P["m_b"], INERTIA["I_b"], W + Ry(beta) * vec(0, e5), Ry(beta)),
        ("link1", P["m_1"], INERTIA["I_1"], H + Ry(beta + th1) * vec(e2, 0), Ry(beta + th1)),
        ("link2", P["m_2"], INERTIA["I_2"], PR + Ry(psi + th2) * vec(0, e4), Ry(psi + th2)),
        ("link3", P["m_1"], INERTIA["I_1"], H + Ry(beta + th3) * vec(e2, 0), Ry(beta + th3)),
        ("link4", P["m_2"], INERTIA["I_2"], PL + Ry(psi + th4) * vec(0, e4), Ry(psi + th4)),
        ("turntable", P["m_t"], INERTIA["I_t"], W + Ry(beta) * vec(0, e6), Ry(beta) * Rz(eta)),
    ]


ANGLES = [psi, alpha, gamma, beta, eta, beta + th1, psi + th2, beta + th3, psi + th4]
SC = sp.symbols(" ".join(f"sc__{k}" for k in range(2 * len(ANGLES))))
TRIG = {}
for _k, _a in enumerate(ANGLES):
    TRIG[sp.sin(_a)] = SC[2 * _k]
    TRIG[sp.cos(_a)] = SC[2 * _k + 1]


def plane_kinematics(rolling):
    """Plane-frame angular velocity and the plane components of P0'."""
    Omega = sp.Matrix([gammad, alphad * sp.sin(gamma), alphad * sp.cos(gamma)])
    if rolling:
        return Omega, sp.Matrix([P["r_w"] * psid, 0, 0])
    u = sp.cos(alpha) * x0d + sp.sin(alpha) * y0d
    w = -sp.sin(alpha) * x0d + sp.cos(alpha) * y0d
    P0d = sp.Matrix([u, sp.cos(gamma) * w, -sp.sin(gamma) * w])
    return Omega, P0d


def body_angular_velocity(Rb, Omega):
    """Body-frame angular velocity: vee(Rb^T Omega^ Rb + Rb^T dRb/dt)."""
    Rt = Rb.T
    wskew = Rt * skew(Omega) * Rb + Rt * Rb.applyfunc(timederiv)
    wskew = wskew.applyfunc(sp.simplify)
    return sp.Matrix([wskew[2, 1], wskew[0, 2], wskew[1, 0]])


def skew(v):
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def derive(rolling=False):
    """M, h (and V) of the full 11-speed form, or of the 9-speed rolling form."""
    Omega, P0d = plane_kinematics(rolling)
    grav = P["g"] * sp.Matrix([0, sp.sin(gamma), sp.cos(gamma)])
    qdv = sp.Matrix(qd[2:] if rolling else qd)
    n = len(qdv)
    M = sp.zeros(n, n)
    h = sp.zeros(n, 1)
    V = sp.S.Zero
    for _name, m, Itrip, s, Rb in bodies():
        v = P0d + Omega.cross(s) + s.applyfunc(timederiv)
        Jv = v.jacobian(qdv)
        a_bias = v.applyfunc(timederiv) + Omega.cross(v) + grav
        w = body_angular_velocity(Rb, Omega)
        Jw = w.jacobian(qdv)
        wdot_bias = w.applyfunc(timederiv)
        I = sp.diag(*Itrip)
        M += m * Jv.T * Jv + Jw.T * I * Jw
        h += m * Jv.T * a_bias + Jw.T * (I * wdot_bias + w.cross(I * w))
        V += m * P["g"] * sp.cos(gamma) * s[2]
    return M, h, V


def loop_constraints():
    e1, e2, e3, e4 = (P[k] for k in "e1 e2 e3 e4".split())
    s, c_ = sp.sin, sp.cos
    c = sp.Matrix([
        e1 * s(beta) + 2 * e2 * c_(th1 + beta) - e3 * c_(psi) - 2 * e4 * s(psi + th2),
        e1 * c_(beta) - 2 * e2 * s(th1 + beta) + e3 * s(psi) - 2 * e4 * c_(psi + th2),
        e1 * s(beta) + 2 * e2 * c_(th3 + beta) + e3 * c_(psi) - 2 * e4 * s(psi + th4),
        e1 * c_(beta) - 2 * e2 * s(th3 + beta) - e3 * s(psi) - 2 * e4 * c_(psi + th4),
    ])
    return c


# ------------------------------------------------------- factoring the sums

def _factors(term):
    """A product as (numeric coefficient, its factors with repetition: x**3 is x, x, x)."""
    coeff, rest = term.as_coeff_Mul()
    fs = []
    for a in sp.Mul.make_args(rest):
        if a.is_Pow and a.exp.is_Integer and a.exp > 0:
            fs += [a.base] * int(a.exp)
        else:
            fs.append(a)
    return coeff, fs


def _factor_terms(terms):
    """Greedy factoring of a sum of (coefficient, factors): the factor common to the most
    terms (at least two) is pulled out of them, recursively inside and outside, until no two
    terms share one; ties go to sympy's default order, so the result is reproducible."""
    while True:
        count = {}
        for _, fs in terms:
            for f in set(fs):
                count[f] = count.get(f, 0) + 1
        shared = [f for f, n in count.items() if n >= 2]
        if not shared:
            return sp.Add(*[c * sp.Mul(*fs) for c, fs in terms])
        f = min(shared, key=lambda f: (-count[f], sp.default_sort_key(f)))
        inside, outside = [], []
        for c, fs in terms:
            if f in fs:
                fs = list(fs)
                fs.remove(f)
                inside.append((c, fs))
            else:
                outside.append((c, fs))
        q = _factor_terms(inside)
        c, fs = (sp.S.One, [q]) if q.is_Add else _factors(q)
        if not outside:
            return c * sp.Mul(f, *fs)
        terms = outside + [(c, [f] + fs)]


def factor_sums(expr):
    """expr with every sum factored greedily (_factor_terms), innermost first: fewer
    operations to evaluate than the expanded sums the derivation leaves, and what
    sympy's cse then shares across the outputs of a kernel."""
    if expr.is_Atom:
        return expr
    args = [factor_sums(a) for a in expr.args]
    if expr.is_Add:
        return _factor_terms([_factors(a) for a in args])
    return expr.func(*args)


# ---------------------------------------------------------------- C printing

def c_name(sym):
    n = sym.name
    if n.startswith("sc__"):
        return f"sc[{n[4:]}]"
    if n.startswith("q_"):
        return f"q[{NAMES.index(n[2:])}]"
    if n.startswith("qd_"):
        return f"qd[{NAMES.index(n[3:])}]"
    if "__" in n:
        base, k = n.split("__")
        return f"p->{base}[{k}]"
    return f"p->{n}"


def emit(fname, signature, outputs, doc):
    """outputs: list of (c lvalue, expr). Common subexpressions are shared."""
    exprs = [factor_sums(e.xreplace(TRIG)) for _, e in outputs]
    left = [a for e in exprs for a in e.atoms(sp.sin, sp.cos)]
    assert not left, f"trigonometry outside ANGLES: {left}"
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    subs = {s: sp.Symbol(c_name(s)) for e in exprs for s in e.free_symbols}
    lines = [f"/* {doc} */", f"void {fname}({signature})", "{"]
    for sym, e in repl:
        lines.append(f"  const double {sym} = {sp.ccode(e.xreplace(subs))};")
    for (lhs, _), e in zip(outputs, reduced):
        lines.append(f"  {lhs} = {sp.ccode(e.xreplace(subs))};")
    lines.append("}")
    nops = sum(sp.count_ops(e) for _, e in repl) + sum(sp.count_ops(e) for e in reduced)
    return "\n".join(lines) + "\n", nops


# ------------------------------------------------- lane kernels (lanes/step.inl)

# ucParams, field by field
PARAM_ORDER = ("m_w m_b m_1 m_2 m_t e1 e2 e3 e4 e5 e6 r_w r_t".split()
               + [f"{b}__{k}" for b in ("I_w", "I_b", "I_1", "I_2", "I_t") for k in range(3)]
               + "f_psi f_alpha f_beta f_th1 f_th2 f_th3 f_th4 f_eta g".split())


def lane_params(text):
    """p->name and p->name[k] (dynamics_gen.c's names) as p[index] of ucParams' doubles.
    The expressions are printed with those names first, so that sympy orders every sum and
    product as it always has: the evaluation order the recorded trajectories were made with."""
    def index(m):
        name = m.group(1) if m.group(2) is None else f"{m.group(1)}__{m.group(2)}"
        return f"p[{PARAM_ORDER.index(name)}]"
    return re.sub(r"p->(\w+?)(?:\[(\d)\])?(?![\w\[])", index, text)


class LanePrinter(C99CodePrinter):
    """pow(x, 2) as x*x: the same IEEE product in every lane and in the scalar instance."""

    def _print_Pow(self, expr):
        if expr.exp == 2:
            base = self.parenthesize(expr.base, precedence(expr))
            return f"({base}*{base})"
        raise AssertionError(f"a power the lane kernels do not print: {expr}")


def emit_lanes(fname, args, outputs, doc):
    """A kernel on lane.h's ucl_d (UCL_W lanes, or a double): every input, output and
    temporary of the scalar kernel one ucl_d; same expressions, same order of operations."""
    exprs = [factor_sums(e.xreplace(TRIG)) for _, e in outputs]
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    subs = {s: sp.Symbol(c_name(s)) for e in exprs for s in e.free_symbols}
    pr = LanePrinter()
    sig = ", ".join([f"const ucl_d* {a}" for a in args[0]] + [f"ucl_d* {a}" for a in args[1]])
    lines = [f"/* {doc} */", f"static inline void UCL_FN({fname})({sig})", "{"]
    for sym, e in repl:
        lines.append(f"  const ucl_d {sym} = {lane_params(pr.doprint(e.xreplace(subs)))};")
    for (lhs, _), e in zip(outputs, reduced):
        text = lane_params(pr.doprint(e.xreplace(subs)))
        lines.append(f"  {lhs} = {f'UCL_SPLAT({text})' if e.is_number else text};")
    lines.append("}")
    return "\n".join(lines) + "\n"


LANE_HEADER = """/* Generated by csrc/gen/derive.py -- do not edit; run
 *   python csrc/gen/derive.py
 * to regenerate. tests/test_generated.py checks this file is current.
 *
 * The kernels of lanes/step.inl on lane.h's type ucl_d: UCL_W environments per
 * value (or one double: the scalar API's instance, the only scalar copy).
 * p holds ucParams' doubles in order (one ucl_d each), sc and qd as in
 * dynamics_gen.c. pow(x, 2) is written x*x, one IEEE product in every lane. */

"""

HEADER = """/* Generated by csrc/gen/derive.py -- do not edit; run
 *   python csrc/gen/derive.py
 * to regenerate. tests/test_generated.py checks this file is current. */
#include "../internal.h"
#include <math.h>

"""


def mass_bias_outputs(M, h, full=False):
    """Upper-triangle non-zeros of M, or (full) every entry of both triangles."""
    n = M.shape[0]
    if full:
        outs = [(f"M[{i * n + j}]", M[min(i, j), max(i, j)]) for i in range(n) for j in range(n)]
    else:
        outs = [(f"M[{i * n + j}]", M[i, j]) for i in range(n) for j in range(i, n)
                if M[i, j] != 0]
    return outs + [(f"h[{i}]", h[i]) for i in range(n)]


def generate():
    M, h, V = derive()
    parts = []
    sig_qqd = "const ucParams* p, const double* sc, const double* qd"
    body, n1 = emit("ucg_mass_bias", sig_qqd + ", double* M, double* h", mass_bias_outputs(M, h),
                    "full form: upper triangle of M (row-major 11x11; zeros left untouched) "
                    "and h = Coriolis + centrifugal + gravity, no friction")
    parts.append(body)
    M9, h9, _ = derive(rolling=True)
    # lanes/step.inl's eliminate leaves out the products with these structural zeros:
    # M9's leg block (speeds 4..7) is diagonal, the rows of gamma (2) and eta (8) have no legs
    assert all(M9[i, k] == 0 for i in range(4, 8) for k in range(4, 8) if i != k)
    assert all(M9[i, k] == 0 for i in (2, 8) for k in range(4, 8))
    # two kernels: M9 depends on the position only, so a stage's mass matrix and
    # its factorisation need not wait for the previous stage's accelerations
    outs9 = mass_bias_outputs(M9, h9, full=True)
    m9_outs, h9_outs = outs9[:81], outs9[81:]
    body, n2 = emit("ucg_potential", "const ucParams* p, const double* sc, double* V",
                    [("V[0]", V)], "potential energy")
    parts.append(body)
    c = loop_constraints()
    loops = [0, 1, 2, 3]
    qdv = sp.Matrix(qd)
    J = c.jacobian(sp.Matrix(q))
    cdot = J * qdv
    cbias = cdot.jacobian(sp.Matrix(q)) * qdv
    outs_J = [(f"J[{i * NQ + j}]", J[i, j]) for i in loops for j in range(NQ) if J[i, j] != 0]
    lanes = [
        emit_lanes("mass9", (["p", "sc"], ["M"]), m9_outs,
                   "rolling form: M9 (row-major 9x9, every entry)"),
        emit_lanes("bias9", (["p", "sc", "qd"], ["h"]), h9_outs, "rolling form: h9, no friction"),
        emit_lanes("loop", (["p", "sc"], ["c"]), [(f"c[{i}]", c[i]) for i in loops],
                   "loop-closure residuals c1..c4"),
        emit_lanes("loop_jacobian", (["p", "sc"], ["J"]),
                   outs_J, "dc/dq (row-major 4x11; zeros left untouched)"),
        emit_lanes("loop_bias", (["p", "sc", "qd"], ["b"]), [(f"b[{i}]", cbias[i]) for i in loops],
                   "d/dt(dc/dq) qd, the loop rows of Adot qd"),
    ]
    lane_text = LANE_HEADER + "\n".join(lanes)
    stats = dict(mass_bias=n1, potential=n2)
    text = HEADER + "\n".join(parts)
    return text, stats, lane_text


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).with_name("dynamics_gen.c")))
    ap.add_argument("--lanes-out", default=str(pathlib.Path(__file__).with_name("lanes_gen.h")))
    args = ap.parse_args(argv)
    text, stats, lane_text = generate()
    outs = [(pathlib.Path(args.out), text), (pathlib.Path(args.lanes_out), lane_text)]
    if args.check:
        stale = [str(o) for o, t in outs if not (o.exists() and o.read_text() == t)]
        print(f"{', '.join(stale)} stale: run python csrc/gen/derive.py" if stale else "up to date")
        return 1 if stale else 0
    for o, t in outs:
        o.write_text(t)
    print(f"wrote {', '.join(str(o) for o, _ in outs)}; operation counts {stats}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
