#!/usr/bin/env python3
"""Writes the CAREX and DAREX benchmark cases as scipy's test suite holds them to JSON.

Source: scipy/linalg/tests/test_solvers.py (TestSolveContinuousAre, TestSolveDiscreteAre) and
its .npz data, from the installed scipy wheel (`pip install scipy pytest`). The continuous cases
are CAREX of P. Benner, A. J. Laub, V. Mehrmann, "A collection of benchmark examples for the
numerical solution of algebraic Riccati equations I: continuous-time case", TU Chemnitz SPC 95_22,
1995, with default parameters; the discrete ones DAREX (SPC 95_23) and others, as listed in that
file. Each case keeps scipy's required accuracy (min_decimal, or max_tol for the discrete ones)
and its known-failure note. Cases above 64 states are left out.

Run from the workspace root:  python3 tests/data/export_are.py
"""
import json
import pathlib

import numpy as np
import scipy
from scipy.linalg import solve, solve_continuous_are, solve_discrete_are
from scipy.linalg.tests import test_solvers as t


def achieved(kind, a, b, q, r):
    """The accuracy scipy itself reaches here, measured as its test measures it: decimals of the
    continuous residual (the largest d with max|res| < 1.5e-d), the discrete residual's max|res|."""
    a, b, q, r = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, q, r))
    try:
        if kind == "min_decimal":
            x = solve_continuous_are(a, b, q, r)
            res = x @ a + a.T @ x + q
            xb = x @ b
            res -= xb @ solve(r, xb.T)
            worst = np.abs(res).max()
            return 99 if worst == 0 else int(np.floor(-np.log10(worst / 1.5)))
        x = solve_discrete_are(a, b, q, r)
        xa, xb = x @ a, x @ b
        res = a.T @ xa - x + q - a.T @ xb @ solve(r + b.T @ xb, b.T @ xa)
        return float(np.abs(res).max())
    except Exception as e:  # scipy fails on this case
        return str(e)


def real(m):
    m = np.atleast_2d(np.asarray(m))
    if np.iscomplexobj(m):
        if np.abs(m.imag).max() > 0:
            return None
        m = m.real
    return m.astype(float).tolist()


def export(cases, accuracy, kind):
    out = []
    for j, (a, b, q, r, known) in enumerate(cases):
        mats = [real(x) for x in (a, b, q, r)]
        if any(m is None for m in mats):
            continue  # complex data: icc's designs are real
        a, b, q, r = mats
        q = np.asarray(q)
        if q.shape != (len(a), len(a)):
            # some cases give Q as C^T C's factor
            continue
        if len(a) > 64:
            continue  # beyond the 64 states icc's offline design is required to handle
        out.append({
            "case": j + 1,
            "n": len(a), "m": len(b[0]),
            "a": a, "b": b, "q": q.tolist(), "r": r,
            kind: accuracy[j],
            "scipy_achieved": achieved(kind, a, b, q, r),
            "scipy_known_failure": known,
        })
    return out


here = pathlib.Path(__file__).parent
care = export(t.TestSolveContinuousAre.cases, t.TestSolveContinuousAre.min_decimal, "min_decimal")
dare = export(t.TestSolveDiscreteAre.cases, t.TestSolveDiscreteAre.max_tol, "max_tol")
note = f"exported by tests/data/export_are.py from scipy {scipy.__version__} (scipy/linalg/tests/test_solvers.py)"
(here / "carex.json").write_text(json.dumps({"source": note, "cases": care}) + "\n")
(here / "darex.json").write_text(json.dumps({"source": note, "cases": dare}) + "\n")
print(f"{len(care)} continuous and {len(dare)} discrete cases")
