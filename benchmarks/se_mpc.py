"""Per-sample time of the stiction-embedding MPC (median, p95, max) per MIQP solver.

Quadruple tank (valve 1 sticky, fS = 6, fD = 2; N = 50, Ts = 5, Section 4.2 tuning,
revised cost (25), four-move warm start) and the SISO plant of Section 3.3 (N = 30),
closed loop over set-point steps, optionally with output noise, for our branch and
bound on Clarabel nodes ("bnb", the baseline of the ratios) or on condensed DAQP nodes
("bnb-daqp"), and for SCIP via cvxpy, with several switching horizons Nb. HiGHS, CBC,
GLPK_MI and SciPy's MILP cannot take the quadratic objective (MILP only) and are not
reachable for this problem.

Run: python benchmarks/se_mpc.py [--json] [--samples 100] [--solvers bnb bnb-daqp scip]
     [--Nb 3 5 10] [--noise 1e-3]
"""
import argparse
import json

import numpy as np

from stictiontools import HeStiction, hammerstein, third_order_plant, valve
from stictiontools.experiments import common
from stictiontools.metrics import interval_stats
from stictiontools.mpc import StictionEmbeddingMPC
from stictiontools.simulate import closed_loop


def _solver(spec):
    """Controller keywords (MIQP solver, node QP solver) of a benchmark solver name."""
    return {"bnb": dict(miqp="bnb", solver="clarabel"),
            "bnb-daqp": dict(miqp="bnb", solver="daqp"), "scip": dict(miqp="scip")}[spec]


def tank_case(solver, Nb, L, noise):
    proc, xi0 = common.tank()
    chi0 = common.CHI0
    plant = common.plant()
    sp = np.vstack([np.tile([12.0, 12.19], (20, 1)), np.tile([13.0, 13.0], (L, 1)),
                    np.tile([12.0, 12.19], (L, 1))])
    se = StictionEmbeddingMPC(proc, HeStiction([6.0, 0.0], [2.0, 0.0]), N=common.N,
                              x0=np.r_[chi0, xi0], u0=chi0, Nb=Nb, warm_start="four_move",
                              ekf_R=max(noise, common.R_FLOOR) * np.eye(2),
                              **_solver(solver), **common.TUNING["SE"])
    return closed_loop(plant, se, sp, np.r_[chi0, xi0], v_cov=noise or None, seed=0), 5.0


def siso_case(solver, Nb, L, noise):
    P = third_order_plant()
    xi = lambda c: np.linalg.solve(np.eye(3) - P.A, P.B[:, 0] * c)
    Qxi = P.C.T @ P.C + 1e-6 * np.eye(3)
    Q = np.block([[np.eye(1), np.zeros((1, 3))], [np.zeros((3, 1)), Qxi]])
    z0 = np.r_[50.0, xi(50.0)]
    sp = np.r_[np.full(10, 50.0), np.full(L, 60.0), np.full(L, 55.0)][:, None]
    se = StictionEmbeddingMPC(P, HeStiction(5.0, 2.0), N=30, Q=Q, QN=100 * Q,
                              Qs=np.eye(1), x0=z0, u0=[50.0], Nb=Nb, warm_start="four_move",
                              ekf_R=max(noise, 1e-4) * np.eye(1), **_solver(solver))
    return closed_loop(hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), P), se, sp, z0,
                       v_cov=noise or None, seed=0), 1.0


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--samples", type=int, default=100, help="samples per set point")
    ap.add_argument("--solvers", nargs="+", default=["bnb", "bnb-daqp", "scip"],
                    choices=["bnb", "bnb-daqp", "scip"])
    ap.add_argument("--noise", type=float, default=0.0, help="output noise R_wn")
    ap.add_argument("--Nb", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--cases", nargs="+", default=["tank", "siso"])
    args = ap.parse_args()
    rows = []
    for case in args.cases:
        for solver in args.solvers:
            for Nb in args.Nb:
                res, dt = (tank_case if case == "tank" else siso_case)(
                    solver, Nb, args.samples, args.noise)
                t = res.solve_time[1:]
                ptp, off = interval_stats(res.y, res.y_sp, dt, window=40 * dt)
                base = [r for r in rows if (r["case"], r["solver"], r["Nb"]) == (case, "bnb", Nb)]
                rows.append(dict(case=case, solver=solver, Nb=Nb, N=50 if case == "tank" else 30,
                                 noise=args.noise, total_s=float(t.sum()),
                                 ratio_to_bnb=(float(t.sum() / base[0]["total_s"])
                                               if base else None),
                                 median_s=float(np.median(t)),
                                 p95_s=float(np.percentile(t, 95)), max_s=float(t.max()),
                                 max_final_offset=float(off[1:].max()),
                                 statuses=sorted(set(res.status))))
                if not args.json:
                    r = rows[-1]
                    ratio = (f"  total/bnb {r['ratio_to_bnb']:5.2f}"
                             if r["ratio_to_bnb"] is not None else "")
                    print(f"{case:5s} {solver:8s} Nb={Nb:2d}  median {r['median_s'] * 1e3:7.1f} ms"
                          f"  p95 {r['p95_s'] * 1e3:7.1f} ms  max {r['max_s']:6.2f} s{ratio}  "
                          f"final offset {r['max_final_offset']:.4f}  {r['statuses']}",
                          flush=True)
    if args.json:
        tank = [r for r in rows if r["case"] == "tank" and r["solver"] == "bnb"
                and r["Nb"] == 5] or rows[:1]
        print(json.dumps(dict(median_s=tank[0]["median_s"], p95_s=tank[0]["p95_s"],
                              solver=tank[0]["solver"], N=tank[0]["N"], Nb=tank[0]["Nb"],
                              runs=rows)))


if __name__ == "__main__":
    main()
