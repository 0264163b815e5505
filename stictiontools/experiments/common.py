"""Shared set-up of the quadruple-tank studies of Section 4: plant, tuning, controllers.

The tuning is Section 4.2's, exactly; the set-point sequence, which the paper only
draws, is defined here (:data:`SETPOINTS`) and kept as the default.
"""
import json
import os
from pathlib import Path

import numpy as np

from ..blocks import hammerstein, valve
from ..metrics import interval_stats, jcl, jcl_weights, plain_measures
from ..mpc import StictionEmbeddingMPC, StictionInversionMPC, StictionUnawareMPC
from ..processes import QuadrupleTank
from ..simulate import closed_loop
from ..valves import HeStiction

TS = 5.0
N = 50
CHI0 = np.array([39.58, 38.15])
FS, FD, M = 6.0, 2.0, 1.99
#: Section 4.2: Q_ss = I2, R_ss = 0, Q_N = 100 I for all; these per formulation
TUNING = {
    "SE": dict(Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10.0, 100.0]),
               QN=100 * np.eye(6)),
    "SU": dict(Q=np.diag([1, 1, 1e-6, 1e-6]), S=np.diag([10.0, 100.0]),
               R=np.diag([1e3, 1e3]), QN=100 * np.eye(4)),
}
TUNING["SI"] = TUNING["NMPC-SF"] = TUNING["SU"]
TUNING["SE-paper"] = TUNING["SE"]
#: EKF of all formulations (the paper prints none; the authors' own default, docs/facts.md):
#: Q_kf = blkdiag(1e-5 I, I_d), P0 = Q_kf, R_kf = R_wn with a floor of 1e-4 when the
#: noise is zero (a Kalman filter needs R_kf > 0)
R_FLOOR = 1e-4
#: switching horizon of the SE-MPC in the studies: Nb = 3 gave the nominal closed loop
#: of Nb = 5 and 10 exactly and is 2-4x faster under noise (benchmarks/se_mpc.py)
NB_STUDY = 3
#: node QP solver of the SE-MPC's branch and bound in the studies (the controller's
#: default): the condensed dense active set (DAQP), 4-6x faster than Clarabel on this
#: tank under noise and equal to it on every node checked (benchmarks/se_mpc.py)
SE_SOLVER = "daqp"

#: Set points [y1, y2] (cm) and how many samples each holds: steps on both levels around
#: the operating point of (28), up, sideways (a small step on y1), and back.
SETPOINTS = [([12.00, 12.19], 20), ([13.0, 13.0], 150), ([12.5, 13.5], 150),
             ([12.00, 12.19], 150)]


def setpoint_schedule(schedule=None, scale=1.0):
    """(2, T) array of set points; `scale` shortens every interval (quick runs)."""
    cols = [np.tile(np.asarray(sp, float)[:, None], (1, max(2, int(round(n * scale)))))
            for sp, n in (schedule or SETPOINTS)]
    return np.hstack(cols)


def tank():
    t = QuadrupleTank()
    proc = t.discretize(TS)
    return proc, t.steady_state(CHI0)


def plant(fs=FS, fd=FD):
    proc, _ = tank()
    return hammerstein([valve(fs, fd, M, dt=TS, name="V1"),
                        valve(0.0, 0.0, dt=TS, name="V2")], proc)


#: the formulations of the studies: "SE" is the controller users get by default,
#: "SE-paper" the paper's formulation on our MIQP (StictionEmbeddingMPC.paper)
NAMES = ("NMPC-SF", "SU", "SI", "SE", "SE-paper")


def controller(name, R_wn=0.0, fs_hat=FS, fd_hat=FD, R_kf=None):
    """One of :data:`NAMES` with the paper's tuning, as a fresh object.

    The EKF's R_kf is R_wn (floored at :data:`R_FLOOR`) as in the paper, or `R_kf`."""
    proc, xi0 = tank()
    ekf_R = (max(R_wn, R_FLOOR) if R_kf is None else R_kf) * np.eye(2)
    if name in ("SU", "NMPC-SF"):
        return StictionUnawareMPC(proc, N=N, x0=xi0, u0=CHI0, ekf_R=ekf_R, **TUNING[name])
    law = HeStiction([fs_hat, 0.0], [fd_hat, 0.0], M)
    if name == "SI":
        return StictionInversionMPC(proc, law, chi_op=CHI0, N=N, x0=xi0, u0=CHI0,
                                    ekf_R=ekf_R, **TUNING["SI"])
    if name in ("SE", "SE-paper"):
        make = StictionEmbeddingMPC if name == "SE" else StictionEmbeddingMPC.paper
        return make(proc, law, N=N, x0=np.r_[CHI0, xi0], u0=CHI0, ekf_R=ekf_R,
                    warm_start="four_move", Nb=NB_STUDY, solver=SE_SOLVER, **TUNING["SE"])
    raise ValueError(f"controller must be one of {', '.join(NAMES)} (got {name!r})")


def run(name, R_wn=0.0, seed=0, fs_hat=FS, fd_hat=FD, scale=1.0, progress=False,
        R_kf=None, fs_true=FS, fd_true=FD):
    """Closed loop of one formulation on the tank (NMPC-SF on healthy valves); the
    plant's valve 1 has friction (`fs_true`, `fd_true`), the controller's model
    (`fs_hat`, `fd_hat`)."""
    _, xi0 = tank()
    sp = setpoint_schedule(scale=scale)
    pl = plant(0.0, 0.0) if name == "NMPC-SF" else plant(fs_true, fd_true)
    return closed_loop(pl, controller(name, R_wn, fs_hat, fd_hat, R_kf), sp, np.r_[CHI0, xi0],
                       v_cov=R_wn if R_wn > 0 else None, seed=seed, progress=progress)


def score(name, res, chi_se):
    """J_CL (29) with S_p, R_p of the formulation, in units of 1e7 as in Table 2."""
    S_p, R_p = jcl_weights(name, TUNING[name])
    return jcl(res.outputs, res.y_sp, res.chi, chi_se, S_p, R_p) / 1e7


def plain(res):
    """Measures that need no reference run (:func:`~stictiontools.metrics.plain_measures`):
    squared error of the true levels, travel and reversals of each valve."""
    p = res.y_sp.shape[0]
    r = plain_measures(np.asarray(res.xi)[:p], res.y_sp, res.chi)
    return dict(sse=r["sse"], travel=r["travel"].tolist(),
                reversals=r["reversals"].tolist())


def summary(res, scale=1.0):
    """Oscillation over the last 200 s of each set-point interval (scaled with the
    intervals in shortened runs), offsets at their ends, solve times."""
    ptp, off = interval_stats(res.outputs, res.y_sp, TS, window=200.0 * scale)
    t = res.solve_time[1:]
    return dict(y1_peak_to_peak=float(ptp[1:, 0].max()),
                max_final_offset=float(off[1:].max()),
                solve_time_median_s=float(np.median(t)),
                solve_time_p95_s=float(np.percentile(t, 95)))


def write_outputs(out_dir, study, data, table_text, csv_rows=None, csv_header=None):
    """JSON, CSV and the side-by-side table of a study, written atomically."""
    if out_dir is None:
        return
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / f"{study}.json", json.dumps(data, indent=2))
    _atomic(out / f"{study}.txt", table_text + "\n")
    if csv_rows is not None:
        lines = [",".join(csv_header)] + [",".join(f"{v:.10g}" if isinstance(v, float)
                                                    else str(v) for v in r)
                                          for r in csv_rows]
        _atomic(out / f"{study}.csv", "\n".join(lines) + "\n")


def _atomic(path, text):
    tmp = Path(str(path) + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)
