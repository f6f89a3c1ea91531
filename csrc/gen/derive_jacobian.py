"""Generate the exact partial derivatives the step Jacobians need, as C.

Run from the repository root:  python csrc/gen/derive_jacobian.py [--check]
Writes csrc/gen/jacobian_lanes_gen.h (both kernels on lane.h's types: every
path, one lane included, runs them); with --check it only compares.

Method (docs/dynamics.md, "Exact derivatives"): the expressions of derive.py
are differentiated in forward mode over their common-subexpression DAG. After
`sympy.cse`, each temporary t_k = f(leaves, t_j) gets, for each input v it
depends on, a tangent t_k_v = sum_j df/dt_j t_j_v (+ the leaves' own
derivatives: d sin(A)/dv = cos(A) dA/dv). Every tangent line is a small
expression of earlier ones, so the generated code is exact (no differencing)
and about as long as the kernel times the inputs each temporary depends on.
Lines no output needs are dropped.

Two kernels:
- kkt_partials: the Jacobian (13 x 18) with respect to q[2..10] and
  qd[2..10] of the rolling form's residuals at fixed accelerations a and loop
  multipliers lam,  Phi = M9(q) a + h9(q, qd) - Al(q)^T lam  (9 rows, no
  friction) and  Psi = bl(q, qd) + Al(q) a  (4 rows), Al = dc/d(q[2..10]),
  bl = the loop rows of Adot qd. Differentiating  M9 a + h9 = Q9 + Al^T lam,
  Al a = -bl  gives the tangent accelerations: the same constrained solve with
  right-hand sides -dPhi + dQ9 and -dPsi.
- loop_jacobian_dq: d(J(q) v)/dq (4 x 11) for a vector v, J = dc/dq; with
  v = qd it is the derivative of the velocity constraint J qd = 0 along q.

And the parameter derivatives (docs/gradients.md, "Parameter gradients"), two
ways on purpose, so that the step's forward and reverse modes in the
parameters hold each other:
- kkt_param_partials: forward mode, d(Phi, Psi)/dp (13 x 37) packed, what
  the forward Jacobian ds+/dp carries as one tangent column per slot.
- kkt_param_adjoint: reverse mode over the same DAG, the gradient of the one
  scalar w . (Phi, Psi) with respect to p (w the stage's cotangent of the
  residuals): one sweep whatever the number of slots, where the product of
  the packed partials with w would first have to build all of them.
- loop_param_partials: dc/dp and d(J qd)/dp (c and J qd are linear in e1..e4,
  the only slots they read), for the projection and the assembly.
Friction and the r_w of the rolling rows are added by hand in C, as in the
state Jacobians.
"""

import argparse
import pathlib
import sys

import sympy as sp

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import derive as D  # noqa: E402

A = sp.symbols(" ".join(f"acc_{k}" for k in range(9)))
LAM = sp.symbols(" ".join(f"lam_{k}" for k in range(4)))
V = sp.symbols(" ".join(f"v_{k}" for k in range(D.NQ)))
W = sp.symbols(" ".join(f"w_{k}" for k in range(13)))
# the slots the derivation reads: symbol -> slot of ucParams (friction and r_t
# are not in derive.py's expressions)
PARAM_SYMS = {}
for _k, _name in enumerate(D.PARAM_ORDER):
    if "__" in _name:
        _b, _i = _name.split("__")
        PARAM_SYMS[D.INERTIA[_b][int(_i)]] = _k
    elif _name in D.P:
        PARAM_SYMS[D.P[_name]] = _k


def c_name(sym):
    n = sym.name
    for prefix, arr in (("acc_", "a"), ("lam_", "lam"), ("v_", "v"), ("w_", "w")):
        if n.startswith(prefix):
            return f"{arr}[{n[len(prefix):]}]"
    return D.c_name(sym)


def leaf_tangents(qcols, qdcols):
    """d leaf / d input for the sines and cosines (q inputs) and rates (qd
    inputs). qcols, qdcols: coordinate index -> output column."""
    tan = {}
    for k, angle in enumerate(D.ANGLES):
        s, c = D.SC[2 * k], D.SC[2 * k + 1]
        for j, col in qcols.items():
            coef = sp.diff(angle, D.q[j])
            if coef != 0:
                tan.setdefault(s, {})[col] = coef * c
                tan.setdefault(c, {})[col] = -coef * s
    for j, col in qdcols.items():
        tan[D.qd[j]] = {col: sp.S.One}
    return tan


def forward_mode(fname, signature, exprs, tan, lhs, doc):
    """C code writing lhs(i, col) = d exprs[i] / d input col for every
    structurally non-zero pair (the caller zeroes the output first), on
    lane.h's ucl_d (derive.py's lane printing: x*x for pow(x, 2), p[k] for
    the parameters): a static inline UCL_FN kernel for lanes/jacobian.inl."""
    exprs = [e.xreplace(D.TRIG) for e in exprs]
    left = [a for e in exprs for a in e.atoms(sp.sin, sp.cos)]
    assert not left, f"trigonometry outside ANGLES: {left}"
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    tan = dict(tan)
    lines = []  # (defined symbol or None, C text, symbols it reads)

    def tangent(e):
        out = {}
        for s in sorted(e.free_symbols, key=str):
            ds = tan.get(s)
            if not ds:
                continue
            pe = sp.diff(e, s)
            for col, d in ds.items():
                out[col] = out.get(col, sp.S.Zero) + pe * d
        return {c: v for c, v in sorted(out.items()) if v != 0}

    leaves = {s: sp.Symbol(c_name(s)) for e in exprs for s in e.free_symbols}
    for e in list(tan.values()):
        for d in e.values():
            for s in d.free_symbols:
                leaves.setdefault(s, sp.Symbol(c_name(s)))

    pr = D.LanePrinter()
    decl = "const ucl_d"

    def code(e):
        text = D.lane_params(pr.doprint(e.xreplace(leaves)))
        return f"UCL_SPLAT({text})" if e.is_number else text

    for sym, e in repl:
        lines.append((sym, f"  {decl} {sym} = {code(e)};", e.free_symbols))
        tan[sym] = {}
        for col, d in tangent(e).items():
            dsym = sp.Symbol(f"{sym}_d{col}")
            lines.append((dsym, f"  {decl} {dsym} = {code(d)};", d.free_symbols))
            tan[sym][col] = dsym
    for i, e in enumerate(reduced):
        for col, d in tangent(e).items():
            lines.append((None, f"  {lhs(i, col)} = {code(d)};", d.free_symbols))
    # keep only what an output needs
    live, kept = set(), []
    for sym, text, reads in reversed(lines):
        if sym is None or sym in live:
            kept.append(text)
            live |= set(reads)
    head = f"static inline void UCL_FN({fname})({signature})"
    body = [f"/* {doc} */", head, "{", *reversed(kept), "}"]
    return "\n".join(body) + "\n", len(kept)


def reverse_mode(fname, signature, exprs, inputs, doc):
    """C code adding to gp[col] the derivative of sum_i w[i] exprs[i] with respect to
    each input symbol (inputs: symbol -> col), by reverse mode over the CSE DAG: the
    primal temporaries the partials read, forward; then, in reverse, each temporary's
    adjoint as the sum over its users (pulled, so every line is a definition); lines no
    output needs are dropped."""
    exprs = [e.xreplace(D.TRIG) for e in exprs]
    left = [a for e in exprs for a in e.atoms(sp.sin, sp.cos)]
    assert not left, f"trigonometry outside ANGLES: {left}"
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    active = set(inputs)
    for sym, e in repl:
        if e.free_symbols & active:
            active.add(sym)
    contrib = {}

    def add(e, weight):
        for v in sorted(e.free_symbols & active, key=str):
            contrib.setdefault(v, []).append(weight * sp.diff(e, v))

    for i, r in enumerate(reduced):
        add(r, W[i])
    leaves = {s: sp.Symbol(c_name(s)) for e in exprs for s in e.free_symbols}
    for s in W:
        leaves[s] = sp.Symbol(c_name(s))
    pr = D.LanePrinter()

    def code(e):
        text = D.lane_params(pr.doprint(e.xreplace(leaves)))
        return f"UCL_SPLAT({text})" if e.is_number else text

    adj = []  # (defined symbol or None, C text, symbols read), in reverse order
    for sym, e in reversed(repl):
        if sym not in active or sym not in contrib:
            continue
        bsym = sp.Symbol(f"{sym}_b")
        total = sp.Add(*contrib.pop(sym))
        adj.append((bsym, f"  const ucl_d {bsym} = {code(total)};", total.free_symbols))
        add(e, bsym)
    outs = []
    for v, col in sorted(inputs.items(), key=lambda kv: kv[1]):
        if v in contrib:
            total = sp.Add(*contrib[v])
            outs.append((None, f"  gp[{col}] += {code(total)};", total.free_symbols))
    live, kept = set(), []
    for sym, text, reads in reversed(adj + outs):  # the adjoint sweep, then the primal
        if sym is None or sym in live:
            kept.append(text)
            live |= set(reads)
    for sym, e in reversed(repl):
        if sym in live:
            kept.append(f"  const ucl_d {sym} = {code(e)};")
            live |= e.free_symbols
    head = f"static inline void UCL_FN({fname})({signature})"
    body = [f"/* {doc} */", head, "{", *reversed(kept), "}"]
    return "\n".join(body) + "\n", len(kept)


LANE_HEADER = """/* Generated by csrc/gen/derive_jacobian.py -- do not edit; run
 *   python csrc/gen/derive_jacobian.py
 * to regenerate. tests/test_generated.py checks this file is current.
 *
 * The kernels of lanes/jacobian.inl on lane.h's type ucl_d (UCL_W environments
 * per value, or one double), as lanes_gen.h is for lanes/step.inl: p holds
 * ucParams' doubles in order, sc (uci_trig's), qd, a, lam, pow(x, 2)
 * written x*x. kkt_partials writes only the structural non-zeros, packed:
 * slot k of D is row UCL_KKT_NZ[k][0], column UCL_KKT_NZ[k][1] of the 13x18
 * Jacobian, row-major order, and the slots UCL_KKT_DIAG[i] of the entries
 * (i, 9 + i) where friction adds, listed even where the rest is zero. */

"""


def kkt_exprs():
    """(phi + psi residuals, leaf tangents) of kkt_partials."""
    M9, h9, _ = D.derive(rolling=True)
    c = D.loop_constraints()
    qv, qdv = sp.Matrix(D.q), sp.Matrix(D.qd)
    J = c.jacobian(qv)
    Al = c.jacobian(sp.Matrix(D.q[2:]))
    bl = (J * qdv).jacobian(qv) * qdv
    a, lam = sp.Matrix(A), sp.Matrix(LAM)
    phi = M9 * a + h9 - Al.T * lam
    psi_ = bl + Al * a
    tan = leaf_tangents({j: j - 2 for j in range(2, D.NQ)},
                        {j: 9 + j - 2 for j in range(2, D.NQ)})
    return list(phi) + list(psi_), tan, J


def generate_lanes(exprs, tan, J):
    """The lane kernels: kkt_partials (packed non-zeros) and loop_jacobian_dq."""
    slots = {}

    def packed(i, col):
        slots[(i, col)] = len(slots)
        return f"D[{slots[(i, col)]}]"

    body, _ = forward_mode(
        "kkt_partials", "const ucl_d* p, const ucl_d* sc, const ucl_d* qd, const ucl_d* a, "
        "const ucl_d* lam, ucl_d* D", exprs, tan, packed,
        "the 13x18 Jacobian's non-zeros, packed (UCL_KKT_NZ); the friction slots "
        "UCL_KKT_DIAG that no expression writes are zeroed")
    extra = [(i, 9 + i) for i in range(9) if (i, 9 + i) not in slots]
    zero = [f"  D[{len(slots) + k}] = UCL_SPLAT(0.0);" for k in range(len(extra))]
    for e in extra:
        slots[e] = len(slots)
    body = body.replace("\n}\n", "\n" + "".join(z + "\n" for z in zero) + "}\n") \
        if zero else body
    order = sorted(slots)
    nz = [f"{{{i}, {c}, {slots[(i, c)]}}}," for i, c in order]
    nz = "\n".join("  " + " ".join(nz[k:k + 8]) for k in range(0, len(nz), 8))
    diag = ", ".join(str(slots[(i, 9 + i)]) for i in range(9))
    tables = (f"enum {{ UCL_KKT_NNZ = {len(slots)} }};\n"
              "/* (row, column, slot) of each non-zero, rows then columns ascending */\n"
              f"static const unsigned char UCL_FN(KKT_NZ)[UCL_KKT_NNZ][3] = {{\n{nz}\n}};\n"
              f"static const unsigned char UCL_FN(KKT_DIAG)[9] = {{{diag}}};\n\n")
    Jv = J * sp.Matrix(V)
    body2, _ = forward_mode(
        "loop_jacobian_dq", "const ucl_d* p, const ucl_d* sc, const ucl_d* v, ucl_d* D",
        list(Jv), leaf_tangents({j: j for j in range(D.NQ)}, {}),
        lambda i, col: f"D[{i * D.NQ + col}]",
        "d(J(q) v)/dq (row-major 4x11; zeros left untouched), J = dc/dq")
    return LANE_HEADER + tables + body + "\n" + body2 + "\n" + generate_params(exprs, J)


def generate_params(exprs, J):
    """The parameter kernels: kkt_param_partials (forward, packed), kkt_param_adjoint
    (reverse) and loop_param_partials."""
    pslots = {}

    def packed(i, col):
        pslots[(i, col)] = len(pslots)
        return f"Dp[{pslots[(i, col)]}]"

    ptan = {s: {k: sp.S.One} for s, k in PARAM_SYMS.items()}
    fwd, _ = forward_mode(
        "kkt_param_partials", "const ucl_d* p, const ucl_d* sc, const ucl_d* qd, "
        "const ucl_d* a, const ucl_d* lam, ucl_d* Dp", exprs, ptan, packed,
        "d(Phi, Psi)/dp: the 13 x UC_NPARAM Jacobian's non-zeros, packed (UCL_KKTP_NZ); "
        "no friction")
    order = sorted(pslots)
    nz = [f"{{{i}, {c}, {pslots[(i, c)]}}}," for i, c in order]
    nz = "\n".join("  " + " ".join(nz[k:k + 8]) for k in range(0, len(nz), 8))
    tables = (f"enum {{ UCL_KKTP_NNZ = {len(pslots)} }};\n"
              "/* (row, slot of ucParams, packed slot) of each non-zero of d(Phi, Psi)/dp */\n"
              f"static const unsigned char UCL_FN(KKTP_NZ)[UCL_KKTP_NNZ][3] = {{\n{nz}\n}};\n\n")
    rev, _ = reverse_mode(
        "kkt_param_adjoint", "const ucl_d* p, const ucl_d* sc, const ucl_d* qd, "
        "const ucl_d* a, const ucl_d* lam, const ucl_d* w, ucl_d* gp", exprs, PARAM_SYMS,
        "gp += d(w . (Phi, Psi))/dp over the slots the residuals read (w: 13, Phi's rows "
        "then Psi's); no friction")
    c = D.loop_constraints()
    loops = list(c) + list(J * sp.Matrix(D.qd))
    etan = {D.P[f"e{k}"]: {k - 1: sp.S.One} for k in range(1, 5)}
    lp, _ = forward_mode(
        "loop_param_partials", "const ucl_d* sc, const ucl_d* qd, ucl_d* D",
        loops, etan, lambda i, col: f"D[{i * 4 + col}]",
        "dc/d(e1..e4) (rows 0..3) and d(J qd)/d(e1..e4) (rows 4..7), row-major 8x4 (zeros "
        "left untouched): the only slots the loops read")
    return tables + fwd + "\n" + rev + "\n" + lp


def generate():
    return generate_lanes(*kkt_exprs())


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    here = pathlib.Path(__file__)
    ap.add_argument("--out", default=str(here.with_name("jacobian_lanes_gen.h")))
    args = ap.parse_args(argv)
    out, text = pathlib.Path(args.out), generate()
    if args.check:
        stale = not (out.exists() and out.read_text() == text)
        print(f"{out} stale: run python csrc/gen/derive_jacobian.py" if stale else "up to date")
        return 1 if stale else 0
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
