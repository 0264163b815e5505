"""Per-sample time of the linear (SI-type) MPC of the quadruple tank at N = 50.

1. Closed loop, valve 1 sticky (fS = 6, fD = 2), Section 4.2 tuning, set-point steps:
   estimator + target + dynamic optimizer per sample (first solve excluded), median and
   p95, for each backend: the compiled data with Clarabel or OSQP, and plain
   ``problem.solve`` (cvxpy's per-call path) as the in-process baseline.
2. The same finite-horizon problem (from one state, no Delta-u terms, which
   python-control's cost cannot express) solved by ``control.optimal.create_mpc_iosystem``
   and by our dynamic optimizer: time ratio and optimum agreement.

Run: python benchmarks/linear_mpc.py [--json] [--skip-python-control]
"""
import argparse
import json
import time

import control
import control.optimal as opt
import cvxpy as cp
import numpy as np

from stictiontools import HeStiction
from stictiontools.experiments import common
from stictiontools.mpc import DynamicOptimizer, LinearModel, StictionInversionMPC
from stictiontools.simulate import closed_loop

N = common.N
TUNING = common.TUNING["SI"]


def closed_loop_times(solver, samples=160):
    proc, xi0 = common.tank()
    chi0 = common.CHI0
    plant = common.plant()
    opts = dict(solver=cp.CLARABEL) if solver == "cvxpy" else None
    mpc = StictionInversionMPC(proc, HeStiction([6.0, 0.0], [2.0, 0.0]), chi_op=chi0, N=N,
                               x0=xi0, u0=chi0, solver=solver, solver_opts=opts, **TUNING)
    third = samples // 3
    sp = np.vstack([np.tile([12.0, 12.19], (third, 1)), np.tile([13.0, 13.0], (third, 1)),
                    np.tile([12.0, 12.19], (samples - 2 * third, 1))]).T
    res = closed_loop(plant, mpc, sp, np.r_[chi0, xi0])
    t = res.solve_time[1:]
    return float(np.median(t)), float(np.percentile(t, 95))


def same_problem():
    """One finite-horizon QP, ours and python-control's, in deviation variables."""
    proc, _ = common.tank()
    chi0 = common.CHI0
    model = LinearModel(proc, chi0)
    Q, R, QN = TUNING["Q"], TUNING["R"], TUNING["QN"]
    x0 = np.zeros(4)
    x_ss = np.linalg.solve(np.eye(4) - model.A, model.B @ [8.0, 6.0])
    u_ss = np.array([8.0, 6.0])
    lb, ub = -chi0, 100.0 - chi0
    # python-control sums the stage cost over all N + 1 time points (x_N and a free
    # u_N included), so its terminal weight QN equals our QN + Q
    sys = control.ss(model.A, model.B, model.C, 0, dt=5.0)
    mpc = opt.create_mpc_iosystem(
        sys, np.arange(N + 1) * 5.0, opt.quadratic_cost(sys, Q, R, x0=x_ss, u0=u_ss),
        [opt.input_range_constraint(sys, lb, ub)],
        terminal_cost=opt.quadratic_cost(sys, QN, None, x0=x_ss))
    t0 = time.perf_counter()
    u_pc = mpc.output(0, np.zeros(mpc.nstates), x0)
    t_pc = time.perf_counter() - t0
    lin = type("Lin", (), dict(linear=True, A=model.A, B=model.B, C=model.C, n=4, m=2,
                               p=2, offset=np.zeros(4)))()
    dyn = DynamicOptimizer(lin, N, Q, R=R, QN=QN + Q, u_min=lb, u_max=ub)
    dyn.dynamics.update(x0, np.zeros(2), None)
    dyn.solve(x0, np.zeros(2), x_ss, u_ss)                    # first solve: setup
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        U = dyn.solve(x0, np.zeros(2), x_ss, u_ss).U
        times.append(time.perf_counter() - t0)
    ours = float(np.median(times))
    # python-control's objective of its own plan, for the optimum comparison
    ocp = opt.OptimalControlProblem(
        sys, np.arange(N + 1) * 5.0, opt.quadratic_cost(sys, Q, R, x0=x_ss, u0=u_ss),
        [opt.input_range_constraint(sys, lb, ub)],
        terminal_cost=opt.quadratic_cost(sys, QN, None, x0=x_ss))
    pc_plan = ocp.compute_trajectory(x0, print_summary=False)
    J_pc = float(ocp._cost_function(pc_plan.inputs.reshape(-1)))
    U_full = np.vstack([U, u_ss])                # our plan plus the free last input
    J_ours = float(ocp._cost_function(U_full.T.reshape(-1)))
    return dict(python_control_s=t_pc, ours_s=ours, ratio=t_pc / ours,
                u0_python_control=np.asarray(u_pc).tolist(), u0_ours=U[0].tolist(),
                objective_python_control=J_pc, objective_ours=J_ours,
                objective_rel_diff=abs(J_pc - J_ours) / abs(J_ours))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--skip-python-control", action="store_true",
                    help="skip the slow create_mpc_iosystem comparison")
    args = ap.parse_args()
    rows = {s: closed_loop_times(s) for s in ("clarabel", "osqp", "cvxpy")}
    # the default solver="auto" takes OSQP here (fixed QP matrices)
    out = dict(N=N, solver="auto (osqp)", median_s=rows["osqp"][0], p95_s=rows["osqp"][1],
               backends={k: dict(median_s=v[0], p95_s=v[1]) for k, v in rows.items()})
    if not args.skip_python_control:
        out.update(same_problem())
    if args.json:
        print(json.dumps(out))
        return
    print(f"linear MPC, quadruple tank, N = {N}, per closed-loop sample "
          "(estimator + target + dynamic optimizer):")
    for k, v in rows.items():
        label = {"cvxpy": "cvxpy problem.solve (Clarabel)"}.get(k, f"compiled data, {k}")
        print(f"  {label:34s} median {v[0] * 1e3:6.2f} ms   p95 {v[1] * 1e3:6.2f} ms")
    if "ratio" in out:
        print(f"same QP, one solve: create_mpc_iosystem {out['python_control_s']:.2f} s, "
              f"ours {out['ours_s'] * 1e3:.2f} ms, ratio {out['ratio']:.0f}x")
        print(f"  objective: python-control {out['objective_python_control']:.6g}, ours "
              f"{out['objective_ours']:.6g} (relative difference "
              f"{out['objective_rel_diff']:.1e})")


if __name__ == "__main__":
    main()
