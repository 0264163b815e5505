"""Table 2: J_CL (29) of SU, SI, SE (and SE-paper) at eight output-noise levels R_wn.

v = R_wn^(1/2) v_rnd, v_rnd standard normal with a fixed seed (seed 0 is the table);
chi^SE is the valve trajectory of the nominal default SE run. Extra seeds give mean and
spread; the plain measures (squared error, valve travel, reversals) need no reference.
"""
from pathlib import Path

import numpy as np

from . import common
from .fig14 import Run, nominal, simulate
from .sweep import sweep

NOISE = [0.0, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1]
PAPER = {"SU": [1.6510, 1.8130, 1.8908, 1.5204, 1.6556, 1.8591, 1.8925, 1.8638],
         "SI": [1.7459, 1.2992, 1.3418, 1.3434, 1.5666, 1.4930, 1.3238, 1.9481],
         "SE": [0.1009, 0.1235, 0.8343, 1.2361, 4.5288, 7.1767, 8.7153, 8.4120]}
PAPER["SE-paper"] = PAPER["SE"]
NAMES = ("SU", "SI", "SE", "SE-paper")


def check_levels(levels):
    levels = [float(v) for v in levels]
    if any(not np.isfinite(v) or v < 0 for v in levels):
        raise ValueError(f"noise levels must be finite and >= 0 (got {levels})")
    return levels


def paper_values(name, levels):
    """The paper's Table 2 entries at these levels (NaN where it has none)."""
    return [PAPER[name][NOISE.index(v)] if v in NOISE else float("nan") for v in levels]


def run(out_dir=None, quick=False, progress=False, levels=None, seeds=(0, 1, 2)):
    levels = check_levels(NOISE if levels is None else levels)
    nom, scale = nominal(out_dir, quick, progress)
    chi_se = nom["SE"].chi
    seeds = seeds[:1] if quick else seeds
    jobs = [(f"{n}_{v:g}_{s}_{scale:g}", dict(name=n, R_wn=v, seed=s, scale=scale))
            for s in seeds for v in levels for n in NAMES
            if not (v == 0 and s != seeds[0])]          # no noise: one run is enough
    cache = None if out_dir is None else Path(out_dir) / "runs" / "table2"
    runs = sweep(simulate, jobs, cache, progress=progress, desc="table2")

    def get(n, v, s):
        return Run(runs[f"{n}_{v:g}_{s if v else seeds[0]}_{scale:g}"])

    def J(n, v, s):
        return common.score(n, get(n, v, s), chi_se)

    table = {n: [J(n, v, seeds[0]) for v in levels] for n in NAMES}
    spread = {n: [[J(n, v, s) for s in seeds] for v in levels] for n in NAMES}
    plain = {n: {k: [float(np.mean([np.sum(common.plain(get(n, v, s))[k]) for s in seeds]))
                     for v in levels] for k in ("sse", "travel", "reversals")}
             for n in NAMES}
    data = {"study": "table2", "noise_levels": levels, "J_CL": table,
            "paper": {n: paper_values(n, levels) for n in NAMES},
            "seeds": list(seeds),
            "J_CL_mean": {n: [float(np.mean(r)) for r in spread[n]] for n in NAMES},
            "J_CL_std": {n: [float(np.std(r)) for r in spread[n]] for n in NAMES},
            "plain_mean": plain}
    head = "Table 2: J_CL [1e7], ours (seed 0) / paper\n  R_wn     " + "".join(
        f"{v:>15g}" for v in levels)
    lines = [head]
    for n in NAMES:
        lines.append(f"  {n:8s} " + "".join(f"{a:7.3f}/{p:<7.3f}" for a, p in
                                           zip(table[n], paper_values(n, levels))))
    if len(seeds) > 1:
        lines.append(f"  mean +- sd over seeds {list(seeds)}:")
        for n in NAMES:
            lines.append(f"  {n:8s} " + "".join(
                f"{m:7.3f}+-{s:<6.3f}" for m, s in zip(data["J_CL_mean"][n],
                                                       data["J_CL_std"][n])))
    for k, label in (("sse", "squared error of the levels [cm^2]"),
                     ("travel", "valve travel, both valves [%]"),
                     ("reversals", "valve reversals, both valves")):
        lines.append(f"  {label}, mean over the seeds:")
        for n in NAMES:
            lines.append(f"  {n:8s} " + "".join(f"{x:15.1f}" for x in plain[n][k]))
    text = "\n".join(lines)
    if out_dir is not None:
        from ..plotting import plot_sweep
        plot_sweep(levels, {n: np.array(spread[n]) for n in NAMES},
                   Path(out_dir) / "table2.png", "output noise covariance R_wn",
                   "Effect of noise (Table 2)", logx=True,
                   paper={n: paper_values(n, levels) for n in ("SU", "SI", "SE")})
        common.write_outputs(out_dir, "table2", data, text,
                             [(v,) + tuple(table[n][i] for n in NAMES)
                              for i, v in enumerate(levels)], ["R_wn", *NAMES])
    return data, text
