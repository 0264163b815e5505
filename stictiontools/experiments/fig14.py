"""Figure 14: nominal comparison of NMPC-SF, SU, SI and SE on the quadruple tank.

Valve 1 sticky (fS = 6, fD = 2, M = 1.99), valve 2 healthy, N = 50, Ts = 5, Section 4.2
tuning, the set-point sequence of :data:`.common.SETPOINTS`, no noise.
"""
from pathlib import Path

import numpy as np

from . import common
from .sweep import sweep

NAMES = ("NMPC-SF", "SU", "SI", "SE")
PAPER_JCL = {"SU": 1.6510, "SI": 1.7459, "SE": 0.1009}


def simulate(name, R_wn=0.0, seed=0, fs_hat=common.FS, fd_hat=common.FD, scale=1.0,
             fs_true=common.FS, fd_true=common.FD):
    res = common.run(name, R_wn, seed, fs_hat, fd_hat, scale, fs_true=fs_true,
                     fd_true=fd_true)
    return {"t": res.time.tolist(), "y": res.outputs.tolist(), "y_sp": res.y_sp.tolist(),
            "u": res.inputs.tolist(), "chi": res.chi.tolist(), "xi": res.xi.tolist(),
            "solve_time": res.solve_time.tolist(),
            "status_code": res.status_code.tolist()}


class Run:
    """A cached run (a dict of lists, as ``simulate`` returns) with array attributes
    named as a closed-loop response's (``time``, ``outputs``, ``inputs``, ``chi``...)."""

    def __init__(self, d):
        for k, v in d.items():
            setattr(self, k, np.asarray(v))
        self.time, self.outputs, self.inputs = self.t, self.y, self.u


def nominal(out_dir=None, quick=False, progress=False):
    """The four nominal runs (cached): {name: result with arrays}."""
    scale = 0.4 if quick else 1.0
    cache = None if out_dir is None else Path(out_dir) / "runs" / f"nominal_{scale:g}"
    runs = sweep(simulate, [(n, dict(name=n, scale=scale)) for n in NAMES], cache,
                 progress=progress, desc="fig14")
    return {n: Run(r) for n, r in runs.items()}, scale


def run(out_dir=None, quick=False, progress=False):
    res, scale = nominal(out_dir, quick, progress)
    chi_se = res["SE"].chi
    ctrl = {}
    for n, r in res.items():
        s = common.summary(r, scale)
        s["J_CL"] = common.score(n if n != "NMPC-SF" else "SU", r, chi_se)
        ctrl[n] = s
    data = {"study": "fig14", "controllers": ctrl,
            "max_final_offset": {n: c["max_final_offset"] for n, c in ctrl.items()},
            "setpoints": common.SETPOINTS}
    lines = ["Figure 14 (nominal)  J_CL[1e7] ours  paper   y1 p-p [cm]  max offset [cm]"
             "  solve median/p95 [ms]"]
    for n, c in ctrl.items():
        lines.append(f"  {n:8s} {c['J_CL']:14.4f} {PAPER_JCL.get(n, float('nan')):8.4f}"
                     f" {c['y1_peak_to_peak']:12.4f} {c['max_final_offset']:14.4f}"
                     f"   {c['solve_time_median_s'] * 1e3:6.1f} / {c['solve_time_p95_s'] * 1e3:6.1f}")
    text = "\n".join(lines)
    if out_dir is not None:
        from ..plotting import plot_closed_loops
        plot_closed_loops(res, Path(out_dir) / "fig14.png",
                          "Nominal comparison, valve 1 sticky (Figure 14)")
        common.write_outputs(out_dir, "fig14", data, text,
                             [(n, c["J_CL"], c["y1_peak_to_peak"], c["max_final_offset"])
                              for n, c in ctrl.items()],
                             ["controller", "J_CL", "y1_peak_to_peak", "max_final_offset"])
    return data, text
