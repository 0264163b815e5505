"""Per-sample time of the stiction-embedding MPC (median, p95, max) in its default
configuration, with the BLAS library and thread count that ran it.

Quadruple tank, N = 50, Section 4.2 tuning, four-move warm start, set-point steps
[12.00, 12.19] -> [13, 13] -> back (`--samples` each); valve 1 sticky (fS = 6, fD = 2),
and with `--valves 2` valve 2 too (fS = 3, fD = 1); nominal and R_wn = 1e-3.

    python benchmarks/se_mpc.py [--json] [--samples 100]      # the default cases, < 3 min
    python benchmarks/se_mpc.py --scale                       # time against valves, Nb, N
    python benchmarks/se_mpc.py --load 2                      # with 2 busy processes,
                                                              # against one BLAS thread
    python benchmarks/se_mpc.py --solvers default clarabel scip

The first case of the default run (one sticky valve, nominal) is the baseline of the
printed ratios; `--json` prints one object on the last line.

Where a sample's time goes (one sticky valve, nominal, Nb = 5, idle machine, one BLAS
thread; means of 220 samples, wall clock per part): 12.7 ms in all, of which the branch
and bound 7.6 ms (eliminating the states after the re-linearization 1.7 ms, the
condensed Hessian 0.8 ms, two or three node QPs the rest), the re-linearization along
the shifted plan 1.4 ms, the two steady-state targets (free and pinned, about two
re-linearizations each) 2.3 ms, the estimator and bookkeeping about 1 ms.

What made it fast (each tested to give the nominal closed loop it replaced, to 1e-9,
tests/speed_test.py): the DAQP workspace and working set kept from sample to sample
(update of H and C, not a new setup: a two-valve sample went from 30 to 12 ms median);
the bound of the non-slip cost solved only in long searches (a QP and a Hessian less in
most samples); each leaf QP solved once a sample (the seed's modes are often the
root's); the objective's block of P and the gathers of A's blocks computed once;
Parameters of the per-sample data set without cvxpy's attribute check; the valve law
run on plain floats along a plan.
"""
import argparse
import json
import multiprocessing as mp
import os
import time

import numpy as np

from stictiontools import HeStiction, closed_loop, hammerstein, valve
from stictiontools.experiments import common
from stictiontools.mpc import StictionEmbeddingMPC

#: controller keywords of each solver choice ("default" is the controller as shipped)
SOLVERS = {"default": {}, "clarabel": dict(solver="clarabel"), "scip": dict(miqp="scip")}


def blas():
    """The BLAS library and its thread count in this process (threadpoolctl)."""
    from threadpoolctl import threadpool_info
    info = [i for i in threadpool_info() if i["user_api"] == "blas"]
    return [dict(library=i["internal_api"], threads=i["num_threads"]) for i in info]


def case(valves=1, noise=0.0, Nb=None, N=50, samples=100, solver="default", seed=0):
    proc, xi0 = common.tank()
    chi0 = common.CHI0
    fs, fd = ([6.0, 0.0], [2.0, 0.0]) if valves == 1 else ([6.0, 3.0], [2.0, 1.0])
    plant = hammerstein([valve(fs[0], fd[0], 1.99, dt=5.0, name="V1"),
                         valve(fs[1], fd[1], 1.99, dt=5.0, name="V2")], proc)
    sp = np.hstack([np.tile([[12.0], [12.19]], (1, 20)), np.tile([[13.0], [13.0]], (1, samples)),
                    np.tile([[12.0], [12.19]], (1, samples))])
    kw = dict(common.TUNING["SE"], **SOLVERS[solver])
    if Nb is not None:
        kw["Nb"] = Nb
    se = StictionEmbeddingMPC(proc, HeStiction(fs, fd, 1.99), N=N, x0=np.r_[chi0, xi0],
                              u0=chi0, warm_start="four_move",
                              ekf_R=max(noise, common.R_FLOOR) * np.eye(2), **kw)
    t0 = time.perf_counter()
    res = closed_loop(plant, se, sp, np.r_[chi0, xi0], v_cov=noise or None, seed=seed)
    wall = time.perf_counter() - t0
    t = res.solve_time[1:]
    return dict(valves=valves, noise=noise, Nb=se.Nb, N=N, solver=solver,
                median_s=float(np.median(t)), p95_s=float(np.percentile(t, 95)),
                max_s=float(t.max()), total_s=float(t.sum()), wall_s=wall,
                time_limit_hits=int(sum("time limit" in s.message for s in res.status)),
                nodes_median=float(np.median(res.nodes)), nodes_max=int(res.nodes.max()),
                statuses=sorted({str(s.code) for s in res.status}))


def _busy(stop):
    """A process that keeps BLAS (and a core) busy, as another job on the machine."""
    a = np.random.default_rng(0).standard_normal((300, 300))
    while not stop.is_set():
        a = np.tanh(a @ a.T / 300.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--samples", type=int, default=100, help="samples per set point")
    ap.add_argument("--solvers", nargs="+", default=["default"], choices=list(SOLVERS))
    ap.add_argument("--scale", action="store_true",
                    help="time against sticky valves (1, 2), Nb (3, 5, 10), N (20, 50, 100)")
    ap.add_argument("--load", type=int, default=0, help="busy processes beside the run")
    args = ap.parse_args()
    stop = mp.Event()
    busy = [mp.Process(target=_busy, args=(stop,), daemon=True) for _ in range(args.load)]
    for p in busy:
        p.start()
    try:
        if args.scale:
            grid = ([dict(valves=v, Nb=nb, N=50) for v in (1, 2) for nb in (3, 5, 10)]
                    + [dict(valves=1, Nb=5, N=n) for n in (20, 100)])
        else:
            grid = [dict(valves=v, noise=r) for v in (1, 2) for r in (0.0, 1e-3)]
        rows = []
        for solver in args.solvers:
            for g in grid:
                r = case(samples=args.samples, solver=solver, **g)
                r["ratio_to_first"] = r["total_s"] / rows[0]["total_s"] if rows else 1.0
                if args.load:
                    # the same run with every BLAS pool of the process at one thread
                    from threadpoolctl import threadpool_limits
                    with threadpool_limits(limits=1, user_api="blas"):
                        one = case(samples=args.samples, solver=solver, **g)
                    r["one_thread_median_s"] = one["median_s"]
                    r["ratio_to_one_thread"] = r["median_s"] / one["median_s"]
                rows.append(r)
                if not args.json:
                    extra = (f"  x{r['ratio_to_one_thread']:.2f} of one BLAS thread"
                             if args.load else "")
                    print(f"{solver:8s} valves={r['valves']} R_wn={r['noise']:g} Nb={r['Nb']:2d} "
                          f"N={r['N']:3d}  median {1e3 * r['median_s']:6.1f} ms  "
                          f"p95 {1e3 * r['p95_s']:6.1f} ms  max {1e3 * r['max_s']:7.1f} ms  "
                          f"nodes {r['nodes_median']:4.0f}/{r['nodes_max']:3d}  "
                          f"time limit {r['time_limit_hits']}  ratio {r['ratio_to_first']:.2f}  "
                          f"{r['statuses']}{extra}", flush=True)
    finally:
        stop.set()
        for p in busy:
            p.join(timeout=5)
    head = dict(rows[0], blas=blas(), omp=os.environ.get("OMP_NUM_THREADS"),
                openblas=os.environ.get("OPENBLAS_NUM_THREADS"), load=args.load, runs=rows)
    if args.json:
        print(json.dumps(head))
    else:
        print(f"BLAS {blas()}; OPENBLAS_NUM_THREADS={head['openblas']}; busy processes "
              f"{args.load}")


if __name__ == "__main__":
    main()
