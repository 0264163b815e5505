"""Figure 12: warm starts and costs of the stiction-embedding MPC on the SISO example.

P(s) = 1/((10s+1)(5s+1)(s+1)) at Ts = 1, He's law fS = 5, fD = 2, M = 1.99, nominal.
The paper's NLP "stays at the initial steady state" in scenario 1 because its gradient
in u is zero while the valve sticks; a mixed-integer solver has no gradient to lose, so
that cannot be shown here. What the global optimum does instead is shown, including
with the paper's terminal cost alone (``paper_terminal_cost``), where it keeps a small
offset that only a longer horizon would find worth two slips to remove.
"""
from pathlib import Path

import numpy as np

from ..blocks import hammerstein, valve
from ..mpc import PureWarmStartMPC, StictionEmbeddingMPC
from ..processes import third_order_plant
from ..simulate import closed_loop
from ..valves import HeStiction
from .common import write_outputs
from .sweep import sweep

FS, FD, M = 5.0, 2.0, 1.99
N = 30
#: set points: 50 -> 60 (one slip) -> 55 (closer than one slip: overshoot and back)
SETPOINTS = [(50.0, 10), (60.0, 150), (55.0, 150)]
SCENARIOS = {
    "standard": dict(cost="standard"),
    "pure_warm_start": dict(cost="revised", warm_start="four_move", pure_warm_start=True),
    "warm_start": dict(cost="standard", warm_start="four_move"),
    "improved_warm_start": dict(cost="revised", warm_start="four_move"),
    "mixed_integer": dict(cost="revised"),
    "paper_terminal_cost": dict(cost="revised", valve_tail=0.0),
}


def _setup():
    P = third_order_plant(1.0)
    xi = lambda c: np.linalg.solve(np.eye(3) - P.A, P.B[:, 0] * c)
    Qxi = P.C.T @ P.C + 1e-6 * np.eye(3)
    Q = np.block([[np.eye(1), np.zeros((1, 3))], [np.zeros((3, 1)), Qxi]])
    return P, xi, Q


def schedule(scale=1.0):
    """(1, T) set points of the SISO scenario; `scale` shortens each interval."""
    return np.concatenate([np.full(max(2, int(n * scale)), v) for v, n in SETPOINTS])[None, :]


def simulate(name, scale=1.0):
    P, xi, Q = _setup()
    z0 = np.r_[50.0, xi(50.0)]
    kw = dict(SCENARIOS[name])
    cost = kw.get("cost")
    kw.update(dict(R=np.eye(1), S=np.eye(1)) if cost == "standard" else dict(Qs=np.eye(1)))
    cls = PureWarmStartMPC if kw.pop("pure_warm_start", False) else StictionEmbeddingMPC
    se = cls(P, HeStiction(FS, FD, M), N=N, Q=Q, QN=100 * Q, x0=z0, u0=[50.0], **kw)
    sp = schedule(scale)
    res = closed_loop(hammerstein(valve(FS, FD, M, dt=1.0, name="V"), P), se, sp, z0)
    return dict(t=res.time.tolist(), y=res.outputs[0].tolist(), y_sp=sp[0].tolist(),
                u=res.inputs[0].tolist(), chi=res.chi[0].tolist(),
                solve_time=res.solve_time.tolist())


def metrics(r):
    y, sp, chi = (np.asarray(r[k]) for k in ("y", "y_sp", "chi"))
    edges = np.r_[np.flatnonzero(np.diff(sp) != 0) + 1, len(sp)]
    offsets, settle = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        step = abs(sp[a] - sp[a - 1])
        offsets.append(abs(y[b - 1] - sp[b - 1]))
        outside = np.flatnonzero(np.abs(y[a:b] - sp[a]) > 0.02 * step)
        settle.append(float(outside[-1] + 1) if len(outside) else 0.0)
        if len(outside) and outside[-1] == b - a - 1:
            settle[-1] = float("inf")              # never settled in the interval
    return dict(final_offset=float(max(offsets)), settling_time=float(max(settle)),
                valve_moves=int(np.sum(np.abs(np.diff(chi)) > 1e-9)),
                solve_time_median_s=float(np.median(r["solve_time"][1:])))


PAPER = {"standard": "does not move the valve: no new set point",
         "pure_warm_start": "zero offset, very slow", "warm_start": "moves, offsets",
         "improved_warm_start": "smaller offsets, faster", "mixed_integer": "(not in paper)",
         "paper_terminal_cost": "(not in paper)"}


def run(out_dir=None, quick=False, progress=False):
    scale = 0.5 if quick else 1.0
    cache = None if out_dir is None else Path(out_dir) / "runs" / f"fig12_{scale:g}"
    runs = sweep(simulate, [(n, dict(name=n, scale=scale)) for n in SCENARIOS], cache,
                 progress=progress, desc="fig12")
    scen = {n: metrics(r) for n, r in runs.items()}
    data = {"study": "fig12", "scenarios": scen}
    lines = ["Figure 12 (SISO, fS = 5, fD = 2)   final offset  settling [s]  valve moves"
             "   paper"]
    for n, s in scen.items():
        lines.append(f"  {n:22s} {s['final_offset']:10.4f} {s['settling_time']:12.0f}"
                     f" {s['valve_moves']:11d}   {PAPER[n]}")
    text = "\n".join(lines)
    if out_dir is not None:
        from ..plotting import figure, save
        fig, ax = figure(2, 1, figsize=(9, 6), sharex=True)
        for n, r in runs.items():
            ax[0].plot(r["t"], r["y"], lw=1.1, label=n)
            ax[1].plot(r["t"], r["chi"], lw=1.1, label=n)
        r0 = next(iter(runs.values()))
        ax[0].plot(r0["t"], r0["y_sp"], "k--", lw=1, label="set point")
        ax[0].set_ylabel("process output y")
        ax[1].set_ylabel("valve position chi [%]")
        ax[1].set_xlabel("time [s]")
        ax[0].legend(fontsize=7, ncol=2)
        fig.suptitle("Stiction-embedding MPC on P(s): warm starts and costs (Figure 12)")
        save(fig, Path(out_dir) / "fig12.png")
        write_outputs(out_dir, "fig12", data, text,
                      [(n, s["final_offset"], s["settling_time"], s["valve_moves"])
                       for n, s in scen.items()],
                      ["scenario", "final_offset", "settling_time", "valve_moves"])
    return data, text
