#!/usr/bin/env python3
"""Cross-check of rovbridge's `global` certificate with an independent build in cvxpy.

Reads the JSON of `rovbridge certify --json --margins` (from a file, or by running the binary),
rebuilds every axis's `global` LMIs from the problem data it reports (docs/certificate.md,
part B), solves them with cvxpy (CLARABEL, or SCS), and bisects the same margins with the same
rule (double until infeasible, at most 10 times, then bisect to a relative width of 1e-3).
Exit status 0 iff feasibility agrees on every axis and every margin agrees within 2 %.

Usage:
  crosscheck_cvxpy.py --json certify.json
  crosscheck_cvxpy.py --bin target/release/rovbridge --params params/bluerov2.toml
Requires: numpy, cvxpy (with clarabel; scs optional).
"""

import argparse
import os
import json
import multiprocessing
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor

# The LMIs are small: BLAS threads would only contend with the per-axis processes below. Set
# before numpy loads OpenBLAS (the spawned workers inherit it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cvxpy as cp  # noqa: E402
import numpy as np  # noqa: E402

PSI_MARGIN = 1e-6
POS_MARGIN = 1e-9
REL_TOL = 1e-3
MAX_DOUBLINGS = 10
AGREE = 0.02


def row(n, entries):
    r = np.zeros((1, n))
    for i, c in entries:
        r[0, i] += c
    return r


def sym(a, b):
    """Sym(a^T b) for row vectors (constants or affine expressions)."""
    m = a.T @ b
    return m + m.T


def global_feasible(d, solver):
    """Builds and solves the `global` LMIs of one axis; True iff solved to optimality."""
    k, al, T, d2 = d["kp"], d["kd"], d["saturation"], d["d2"]
    betas = d["betas"]
    nb = len(betas)
    n = 9 + nb
    V, A, PHI = 0, 1, 2
    psi = [3 + i for i in range(nb)]
    PHID, PHI2, DE, DV, DE2, DV2 = 3 + nb, 4 + nb, 5 + nb, 6 + nb, 7 + nb, 8 + nb
    v, a, phi = row(n, [(V, 1)]), row(n, [(A, 1)]), row(n, [(PHI, 1)])
    q_a = cp.Variable()
    q = cp.Variable(nb) if nb else None
    p0, p1 = cp.Variable(), cp.Variable()
    R = cp.Variable((2, 2), symmetric=True)
    X = cp.Variable((2, 2))
    Q3 = cp.Variable((2, 2), symmetric=True)
    Q2 = cp.Variable((2, 2), symmetric=True)
    N = cp.Variable((n, 1))
    # Nonlinearities: (selector, slope argument minus k e(t)).
    nl = [(phi, al * v)]
    for i, b in enumerate(betas):
        nl.append((row(n, [(psi[i], 1)]), b * v))
    s_d = row(n, [(DE, -k), (V, al), (DV, -al)])
    s_2 = s_d + row(n, [(DE2, -k), (DV2, -al)])
    nl.append((row(n, [(PHID, 1)]), s_d))
    nl.append((row(n, [(PHI2, 1)]), s_2))
    pairs = [(j, l) for j in range(len(nl)) for l in range(j + 1, len(nl))]
    lam = cp.Variable(len(pairs))
    B = np.vstack([v, a])
    z1 = np.vstack([row(n, [(DE, 1)]), row(n, [(DV, 1)])])
    z2 = np.vstack([row(n, [(DE2, 1)]), row(n, [(DV2, 1)])])
    w0 = np.vstack([v, phi])
    wd = np.vstack([row(n, [(V, 1), (DV, -1)]), row(n, [(PHID, 1)])])
    w2 = np.vstack([row(n, [(V, 1), (DV, -1), (DV2, -1)]), row(n, [(PHI2, 1)])])
    cons = [q_a >= POS_MARGIN, lam >= POS_MARGIN]
    total = q_a
    if nb:
        cons.append(q >= POS_MARGIN)
        total = total + cp.sum(q)
    cons.append(total == 1)
    for m in d["mass"]:
        cons.append(p0 + p1 * m >= 1e-6)
    cons += [R >> POS_MARGIN * np.eye(2), Q2 >> POS_MARGIN * np.eye(2), Q3 >> POS_MARGIN * np.eye(2)]
    cons.append(cp.bmat([[R, X], [X.T, R]]) >> POS_MARGIN * np.eye(4))
    for m in d["mass"]:
        for D in d["damping"]:
            for dd in d["mu"]:
                psi_m = 0.5 * q_a * sym(phi, k * v + al * a)
                for i, b in enumerate(betas):
                    psi_m = psi_m + 0.5 * q[i] * sym(row(n, [(psi[i], 1)]), k * v + b * a)
                psi_m = psi_m + (p0 + p1 * m) * sym(v, a)
                psi_m = psi_m + d2 * (B.T @ R @ B)
                Z = np.vstack([z1, z2])
                psi_m = psi_m - (1.0 / d2) * (Z.T @ cp.bmat([[R, X], [X.T, R]]) @ Z)
                psi_m = psi_m + w0.T @ Q3 @ w0 - (1 - dd) * (wd.T @ Q3 @ wd)
                psi_m = psi_m + (1 - dd) * (wd.T @ Q2 @ wd) - w2.T @ Q2 @ w2
                g = row(n, [(A, -m), (V, -D), (PHID, -1)])
                psi_m = psi_m + N @ g + g.T @ N.T
                for idx, (j, l) in enumerate(pairs):
                    do = nl[j][0] - nl[l][0]
                    ds = nl[j][1] - nl[l][1]
                    psi_m = psi_m + lam[idx] * sym(do, ds - do)
                psi_m = psi_m + d["eps"] * (v.T @ v)
                psi_s = 0.5 * (psi_m + psi_m.T)
                cons.append(-psi_s >> PSI_MARGIN * np.eye(n))
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError:
        return False
    return prob.status == cp.OPTIMAL


def terminal_speed(lam, c, T):
    if c > 0:
        return (-lam + (lam * lam + 4 * c * T) ** 0.5) / (2 * c)
    if lam > 0:
        return T / lam
    return None


def search(nominal, up, ok):
    factor = 2.0 if up else 0.5
    good, bad = nominal, None
    for _ in range(MAX_DOUBLINGS):
        x = good * factor
        if ok(x):
            good = x
        else:
            bad = x
            break
    if bad is None:
        return {"value": good, "at_limit": True}
    while abs(bad - good) > REL_TOL * abs(good):
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return {"value": good, "at_limit": False}


def axis_margins(axis, solver):
    data, _ = axis["global"]
    plant = axis["plant"]
    out = {}
    out["d2_max"] = search(data["d2"], True, lambda x: global_feasible(dict(data, d2=x), solver))

    def with_m1(m1):
        return global_feasible(dict(data, mass=[m1, data["mass"][1]]), solver)

    out["m1_min"] = search(data["mass"][0], False, with_m1)
    if plant["speed_bound"] is not None and plant["damping_quadratic"][1] > 0:
        l1, l2 = plant["damping_linear"]
        c1, c2 = plant["damping_quadratic"]
        vt = terminal_speed(l1, c1, plant["saturation"]) or 0.0

        def with_speed(vb):
            vb = max(vb, vt)
            return global_feasible(dict(data, damping=[l1, l2 + c2 * vb]), solver)

        out["speed_max"] = search(plant["speed_bound"], True, with_speed)
    else:
        out["speed_max"] = None
    return out


def timed_axis_margins(axis, solver):
    t0 = time.perf_counter()
    out = axis_margins(axis, solver)
    return out, time.perf_counter() - t0


def close(a, b):
    if a is None or b is None:
        return a is None and b is None
    if a["at_limit"] and b["at_limit"]:
        return True
    return abs(a["value"] - b["value"]) <= AGREE * max(abs(a["value"]), abs(b["value"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="output of `rovbridge certify --json --margins`")
    ap.add_argument("--bin", help="rovbridge binary to run instead")
    ap.add_argument("--params", default="params/bluerov2.toml")
    ap.add_argument("--solver", default="CLARABEL", choices=["CLARABEL", "SCS"])
    ap.add_argument("--no-margins", action="store_true", help="compare feasibility only")
    args = ap.parse_args()
    if args.json:
        with open(args.json) as f:
            cert = json.load(f)
    elif args.bin:
        cmd = [args.bin, "certify", "--params", args.params, "--formulation", "global",
               "--json", "--no-cache"]
        if not args.no_margins:
            cmd.append("--margins")
        t0 = time.perf_counter()
        cert = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        print(f"rovbridge certify wall time (incl. margins: {not args.no_margins}): "
              f"{time.perf_counter() - t0:.2f} s")
    else:
        ap.error("give --json or --bin")
    if cert["formulation"] != "global":
        sys.exit("the cross-check covers the `global` formulation")
    ok = True
    rust_ms = 0.0
    py_s = 0.0
    for ax in cert["axes"]:
        if ax["global"] is None:
            print(f"{ax['axis']}: not certified by rovbridge ({ax['status']['kind']}); "
                  "no problem data to rebuild")
            ok = False
            continue
        data, _ = ax["global"]
        t0 = time.perf_counter()
        feas = global_feasible(data, args.solver)
        dt = time.perf_counter() - t0
        py_s += dt
        rust_ms += ax["solve_ms"]
        agree = feas == ax["certified"]
        ok &= agree
        print(f"{ax['axis']}: rovbridge certified={ax['certified']} ({ax['solve_ms']:.1f} ms), "
              f"cvxpy/{args.solver} feasible={feas} ({dt * 1e3:.1f} ms) -> "
              f"{'agree' if agree else 'DISAGREE'}")
    print(f"nominal solve, all axes: rovbridge {rust_ms:.1f} ms, cvxpy {py_s * 1e3:.1f} ms, "
          f"ratio cvxpy/rovbridge {py_s * 1e3 / max(rust_ms, 1e-9):.1f}")
    if not args.no_margins:
        margins = {m["axis"]: m for m in cert.get("margins") or []}
        axes = [ax for ax in cert["axes"] if ax["global"] is not None and ax["axis"] in margins]
        # The axes' searches are independent: one process per core. Spawned, not forked: a
        # child forked after the parent's solves would inherit OpenBLAS's thread pool locked.
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=os.cpu_count(), mp_context=ctx) as pool:
            found = list(pool.map(timed_axis_margins, axes, [args.solver] * len(axes)))
        for ax, (mine, dt) in zip(axes, found):
            theirs = margins[ax["axis"]]
            for name in ("d2_max", "m1_min", "speed_max"):
                agree = close(mine[name], theirs[name])
                ok &= agree
                print(f"{ax['axis']} {name}: rovbridge {theirs[name]} cvxpy {mine[name]} -> "
                      f"{'agree' if agree else 'DISAGREE'}")
            print(f"{ax['axis']} margins: cvxpy {dt:.1f} s, rovbridge "
                  f"{theirs['solve_ms'] / 1e3:.1f} s")
    print("CROSS-CHECK", "PASSED" if ok else "FAILED")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
