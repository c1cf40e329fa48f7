#!/usr/bin/env python3
"""Time DAQP and quadprog next to the generated solver on the same exported QP batches.

For N = 10 and N = 20 (the shipped grid with `controller.horizon` changed, written to a
temp file) this exports the condensed QPs with

    cargo run --release -p generator -- GRID --scalar f64 --out TMP.rs --export-qp BATCH.json

(`--out` keeps the checked-in controllers untouched), then times, alternating the
solvers every repetition:

* the generated solver: `target/release/bench --batch BATCH.json --grid GRID --reps 1`
  (Rust, `generated::qp::solve` in f64; it redesigns from GRID and checks that its H and G
  are the batch's bit for bit; its times are taken inside Rust around each solve);
  Its `step` column times `generated::mpc::solve_qp` from each instance's parameter `x0`,
  as the controller's step does it: the fast path (z = K p + k and every margin affine
  in p), else f = F p + f0, w = w0 + S p and the solver warm along the batch; the
  cold/warm columns are `qp::solve` given f and w;
* DAQP cold (`daqp.solve`): its own internal `solve_time` (excludes the Python call
  overhead) and the wall time around the call; simple bounds passed natively; a fresh
  workspace every call;
* DAQP warm (`daqp.Model`: `setup` once, then per instance `update(f=..., bupper=...)`
  outside the timer and `solve()`, its `solve_time`): the workspace and the working set
  are kept between the solves, in batch order;
* quadprog (`quadprog.solve_qp`): wall time around the call (includes the Python/Cython
  overhead), bounds as general rows (quadprog has no bound interface), no warm start.

Per instance the fastest of the repetitions is kept (the same rule in the Rust side), then
median, p99 and max over the instances of each kind are printed. Run from anywhere:

    python3 bench/peers/run_peers.py [--reps 3] [--horizons 10,20] [--no-venv]

It creates a venv in $TMPDIR/hvdc-peers-venv and installs requirements.txt into it.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
VENV = os.path.join(tempfile.gettempdir(), "hvdc-peers-venv")


def ensure_venv(args):
    if args.no_venv or os.environ.get("HVDC_PEERS_IN_VENV") == "1":
        return
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
    subprocess.check_call([py, "-m", "pip", "install", "-q", "-r", os.path.join(HERE, "requirements.txt")])
    env = dict(os.environ, HVDC_PEERS_IN_VENV="1")
    os.execve(py, [py, os.path.abspath(__file__)] + sys.argv[1:], env)


def quantiles(values):
    s = sorted(values)
    if not s:
        return (float("nan"),) * 3
    q = lambda p: s[int(round((len(s) - 1) * p))]
    return q(0.5), q(0.99), s[-1]


def export(horizon, tmp):
    with open(os.path.join(REPO, "grid.json")) as fh:
        grid = json.load(fh)
    grid["controller"]["horizon"] = horizon
    gpath = os.path.join(tmp, f"grid-N{horizon}.json")
    with open(gpath, "w") as fh:
        json.dump(grid, fh, indent=2)
    bpath = os.path.join(tmp, f"batch-N{horizon}.json")
    subprocess.check_call(
        ["cargo", "run", "--release", "-q", "-p", "generator", "--", gpath,
         "--scalar", "f64", "--out", os.path.join(tmp, f"controller-N{horizon}.rs"),
         "--export-qp", bpath],
        cwd=REPO, stdout=subprocess.DEVNULL)
    return gpath, bpath


def run_generated(bench, gpath, bpath):
    out = subprocess.check_output([bench, "--batch", bpath, "--grid", gpath, "--reps", "1"], cwd=REPO)
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--horizons", default="10,20")
    ap.add_argument("--no-venv", action="store_true")
    args = ap.parse_args()
    ensure_venv(args)
    import numpy as np
    import daqp
    import quadprog
    from importlib.metadata import version

    subprocess.check_call(["cargo", "build", "--release", "-q", "-p", "bench", "-p", "generator"], cwd=REPO)
    bench = os.path.join(REPO, "target", "release", "bench")
    print(f"# peers: daqp {version('daqp')}, quadprog {version('quadprog')}, numpy {version('numpy')}, python {sys.version.split()[0]}")
    tmp = tempfile.mkdtemp(prefix="hvdc-peers-")
    for horizon in [int(h) for h in args.horizons.split(",")]:
        gpath, bpath = export(horizon, tmp)
        with open(bpath) as fh:
            batch = json.load(fh)
        n, m = batch["n"], batch["m"]
        meta = batch["meta"]
        nb = meta["simple_bound_rows"]
        nc = m - nb
        H = np.ascontiguousarray(np.array(batch["H"], dtype=np.float64))
        G = np.array(batch["G"], dtype=np.float64)
        inst = batch["instances"]
        kinds = meta["instance_kinds"]
        # Simple bounds: rows nc.. are ±e_i with constant right-hand sides.
        lb = np.full(n, -1e30)
        ub = np.full(n, 1e30)
        w0 = inst[0]["w"]
        for r in range(nc, m):
            i = int(np.argmax(np.abs(G[r])))
            if G[r, i] > 0:
                ub[i] = w0[r]
            else:
                lb[i] = -w0[r]
        A = np.ascontiguousarray(G[:nc])
        sense = np.zeros(n + nc, dtype=np.intc)
        C = np.ascontiguousarray(-G.T)
        fs = [np.array(x["f"], dtype=np.float64) for x in inst]
        ws = [np.array(x["w"], dtype=np.float64) for x in inst]
        zref = [np.array(x["z_ref"], dtype=np.float64) for x in inst]
        K = len(inst)
        inf = float("inf")
        res = {
            "gen_cold": [inf] * K, "gen_warm": [inf] * K,
            "gen_step": [inf] * K, "daqp_warm": [inf] * K,
            "daqp_internal": [inf] * K, "daqp_wall": [inf] * K, "quadprog_wall": [inf] * K,
        }
        iters = {"gen_cold": [0] * K, "gen_warm": [0] * K, "gen_step": [0] * K, "daqp_warm": [0] * K,
                 "daqp_internal": [0] * K, "quadprog_wall": [0] * K}
        err = {"gen": float("nan"), "gen_step": float("nan"), "daqp": 0.0, "daqp_warm": 0.0, "quadprog": 0.0}
        fails = {"daqp": 0, "daqp_warm": 0, "quadprog": 0, "gen_step": 0}
        fast_hits = 0
        solvers = ["generated", "daqp_warm", "daqp", "quadprog"]
        for rep in range(args.reps):
            for k in range(len(solvers)):
                s = solvers[(k + rep) % len(solvers)]
                if s == "generated":
                    g = run_generated(bench, gpath, bpath)
                    for j in range(K):
                        res["gen_cold"][j] = min(res["gen_cold"][j], g["cold_ns"][j] / 1e3)
                        res["gen_warm"][j] = min(res["gen_warm"][j], g["warm_ns"][j] / 1e3)
                        res["gen_step"][j] = min(res["gen_step"][j], g["step_ns"][j] / 1e3)
                    iters["gen_cold"] = g["cold_iterations"]
                    iters["gen_warm"] = g["warm_iterations"]
                    iters["gen_step"] = g["step_iterations"]
                    err["gen"] = g["max_abs_z_minus_z_ref"]
                    err["gen_step"] = g["step_max_abs_z_minus_z_ref"]
                    fails["gen_step"] = g["step_not_solved_first_rep"]
                    fast_hits = g["step_zero_iterations_first_rep"]
                elif s == "daqp_warm":
                    model = daqp.Model()
                    bl = np.concatenate([lb, np.full(nc, -1e30)])
                    model.setup(H, fs[0], A, np.concatenate([ub, ws[0][:nc]]), bl, sense)
                    for j in range(K):
                        model.update(f=fs[j], bupper=np.concatenate([ub, ws[j][:nc]]))
                        x, fval, flag, info = model.solve()
                        res["daqp_warm"][j] = min(res["daqp_warm"][j], info["solve_time"] * 1e6)
                        iters["daqp_warm"][j] = info["iterations"]
                        if flag != 1:
                            fails["daqp_warm"] += 1
                        err["daqp_warm"] = max(err["daqp_warm"], float(np.max(np.abs(np.asarray(x) - zref[j]))))
                elif s == "daqp":
                    for j in range(K):
                        bu = np.concatenate([ub, ws[j][:nc]])
                        bl = np.concatenate([lb, np.full(nc, -1e30)])
                        t0 = time.perf_counter()
                        x, fval, flag, info = daqp.solve(H, fs[j], A, bu, bl, sense)
                        dt = (time.perf_counter() - t0) * 1e6
                        res["daqp_wall"][j] = min(res["daqp_wall"][j], dt)
                        res["daqp_internal"][j] = min(res["daqp_internal"][j], info["solve_time"] * 1e6)
                        iters["daqp_internal"][j] = info["iterations"]
                        if flag != 1:
                            fails["daqp"] += 1
                        err["daqp"] = max(err["daqp"], float(np.max(np.abs(np.asarray(x) - zref[j]))))
                else:
                    for j in range(K):
                        b = -ws[j]
                        a = -fs[j]
                        t0 = time.perf_counter()
                        try:
                            sol = quadprog.solve_qp(H, a, C, b, 0)
                        except ValueError:
                            sol = None
                        dt = (time.perf_counter() - t0) * 1e6
                        res["quadprog_wall"][j] = min(res["quadprog_wall"][j], dt)
                        if sol is None:
                            fails["quadprog"] += 1
                            continue
                        iters["quadprog_wall"][j] = int(sol[3][0])
                        err["quadprog"] = max(err["quadprog"], float(np.max(np.abs(sol[0] - zref[j]))))
        print(f"\n### N = {horizon}: n = {n}, m = {m} rows ({nc} general + {nb} simple-bound rows), {K} QPs, {args.reps} repetitions (solver order rotated)\n")
        print("| instances | solver (timer) | median µs | p99 µs | max µs | median / DAQP warm median | max / DAQP warm max | iterations median / max | max abs(z − z_ref) |")
        print("|---|---|---|---|---|---|---|---|---|")
        rows = [
            ("generated step: fast path, else warm solver, from x0 (Rust clock)", "gen_step", err["gen_step"]),
            ("generated qp::solve f64, warm, f and w given (Rust clock)", "gen_warm", err["gen"]),
            ("generated qp::solve f64, cold (Rust clock)", "gen_cold", err["gen"]),
            ("DAQP warm (daqp.Model, its solve_time)", "daqp_warm", err["daqp_warm"]),
            ("DAQP cold (daqp.solve, its solve_time)", "daqp_internal", err["daqp"]),
            ("DAQP cold (wall around daqp.solve)", "daqp_wall", err["daqp"]),
            ("quadprog cold (wall around solve_qp)", "quadprog_wall", err["quadprog"]),
        ]
        for kind in ["closed_loop", "sampled"]:
            idx = [j for j in range(K) if kinds[j] == kind]
            base = quantiles([res["daqp_warm"][j] for j in idx])
            for name, key, e in rows:
                q = quantiles([res[key][j] for j in idx])
                it = iters.get(key, iters["daqp_internal"])
                its = sorted(it[j] for j in idx)
                print(f"| {kind} ({len(idx)}) | {name} | {q[0]:.2f} | {q[1]:.2f} | {q[2]:.2f} | {q[0] / base[0]:.2f} | {q[2] / base[2]:.2f} | {its[len(its) // 2]} / {its[-1]} | {e:.1e} |")
        print(f"\ngenerated step: {fast_hits} of {K} instances solved with no iteration (fast path, the kept working set, or a base-guess seed that was already optimal), {fails['gen_step']} not solved (first repetition)")
        print(f"failures (not optimal): daqp cold {fails['daqp']}, daqp warm {fails['daqp_warm']}, quadprog {fails['quadprog']} (over all repetitions)")


if __name__ == "__main__":
    main()
