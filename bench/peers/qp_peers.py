"""Times OSQP, DAQP and ProxQP (pip: osqp, daqp, proxsuite) on the QPs icc-bench writes.

Usage: qp_peers.py IN.json OUT.json. IN is {"qps": [{"n", "m", "h", "f", "a", "lo", "hi"}]} with
row-major matrices and null for an infinite bound; OUT is {solver: {"x": [[...]], "solve_ns":
[...], "iterations": [...], "status": [...]}} or {solver: {"unavailable": reason}}. Each
solver's own reported solve time is used (its setup, which factorises what does not change
between solves, is excluded, as icc's offline factorisation is), the median of `REPEATS` solves.
"""
import json
import statistics
import sys

import numpy as np

REPEATS = 15
BIG = 1e20  # an infinite bound, for the solvers that want a number


def problems(path):
    with open(path) as f:
        for q in json.load(f)["qps"]:
            n, m = q["n"], q["m"]
            h = np.array(q["h"], dtype=float).reshape(n, n)
            a = np.array(q["a"], dtype=float).reshape(m, n)
            bound = lambda v, s: np.array([s * BIG if b is None else b for b in v], dtype=float)
            yield h, np.array(q["f"], dtype=float), a, bound(q["lo"], -1), bound(q["hi"], 1)


def daqp_solver():
    import daqp

    def solve(h, f, a, lo, hi):
        x, _, exitflag, info = daqp.solve(h, f, a, hi, lo, primal_tol=1e-10)
        return x, info["solve_time"] * 1e9, info["iterations"], int(exitflag)

    return solve


def osqp_solver():
    import osqp
    import scipy.sparse as sp

    def solve(h, f, a, lo, hi):
        p = osqp.OSQP()
        p.setup(P=sp.csc_matrix(np.triu(h)), q=f, A=sp.csc_matrix(a), l=lo, u=hi,
                eps_abs=1e-10, eps_rel=1e-10, polishing=True, verbose=False, max_iter=200000)
        r = p.solve()
        return r.x, r.info.solve_time * 1e9, r.info.iter, str(r.info.status)

    return solve


def proxqp_solver():
    import proxsuite

    def solve(h, f, a, lo, hi):
        n, m = h.shape[0], a.shape[0]
        qp = proxsuite.proxqp.dense.QP(n, 0, m)
        qp.settings.eps_abs = 1e-10
        qp.settings.verbose = False
        qp.settings.compute_timings = True
        qp.init(h, f, None, None, a, lo, hi)
        qp.solve()
        r = qp.results
        return r.x, r.info.solve_time * 1e3, r.info.iter, str(r.info.status)

    return solve


def main():
    src, dst = sys.argv[1], sys.argv[2]
    qps = list(problems(src))
    out = {}
    for name, make in [("daqp", daqp_solver), ("osqp", osqp_solver), ("proxqp", proxqp_solver)]:
        try:
            solve = make()
        except ImportError as e:
            out[name] = {"unavailable": f"{e} (pip install {'proxsuite' if name == 'proxqp' else name})"}
            continue
        xs, times, iters, status = [], [], [], []
        for h, f, a, lo, hi in qps:
            runs = [solve(h, f, a, lo, hi) for _ in range(REPEATS)]
            xs.append([float(v) for v in runs[-1][0]])
            times.append(statistics.median(r[1] for r in runs))
            iters.append(int(runs[-1][2]))
            status.append(str(runs[-1][3]))
        out[name] = {"x": xs, "solve_ns": times, "iterations": iters, "status": status}
    with open(dst, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
