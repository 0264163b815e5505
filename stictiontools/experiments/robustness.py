"""Robustness map: SU, SI and SE on the tank over a grid of the plant's true friction
(fS, fD of valve 1), measurement noise and seeds, with the controllers' model fixed
at the nominal fS = 6, fD = 2.

Measures per run: J_CL (29) against the nominal SE's valve positions, the squared error
of the levels, valve travel and reversals. Many independent runs: the study to send
to a cluster (``reproduce robustness --scheduler ADDRESS``).
"""
from pathlib import Path

import numpy as np

from . import common
from .fig14 import Run, nominal, simulate
from .sweep import sweep

NAMES = ("SU", "SI", "SE")
#: true (fS, fD) of valve 1, noise levels R_wn and seeds of the full study
PAIRS = [(3.0, 1.0), (3.0, 2.0), (6.0, 1.0), (6.0, 2.0), (6.0, 4.0), (9.0, 1.0),
         (9.0, 2.0), (9.0, 4.0)]
LEVELS = [0.0, 1e-3, 1e-2]
SEEDS = (0, 1, 2, 3, 4, 5)
#: set-point intervals of the full map: 0.3 of the studies' (45 samples, 225 s of
#: plant time each, about three time constants of the tank at 12 cm), so that 312
#: runs fit in well under an hour on two cores
FULL_SCALE = 0.3
#: the quick variant (tests): two frictions, no noise, shortened set-point intervals
QUICK = dict(pairs=[(3.0, 2.0), (9.0, 2.0)], levels=[0.0], seeds=(0,), scale=0.2)


def jobs(pairs, levels, seeds, scale):
    """The sweep's (key, kwargs): a noise-free run needs one seed only."""
    out = []
    for n in NAMES:
        for fs, fd in pairs:
            for r in levels:
                for s in (seeds[:1] if r == 0 else seeds):
                    out.append((f"{n}_{fs:g}_{fd:g}_{r:g}_{s}_{scale:g}",
                                dict(name=n, R_wn=r, seed=s, scale=scale, fs_true=fs,
                                     fd_true=fd)))
    return out


def run(out_dir=None, quick=False, progress=False):
    grid = QUICK if quick else dict(pairs=PAIRS, levels=LEVELS, seeds=SEEDS, scale=FULL_SCALE)
    scale = grid["scale"]
    cache = None if out_dir is None else Path(out_dir) / "runs" / "robustness"
    todo = jobs(grid["pairs"], grid["levels"], grid["seeds"], scale)
    runs = sweep(simulate, todo, cache, progress=progress, desc="robustness")
    # J_CL's reference: the nominal SE on the same set-point schedule
    chi_se = Run(simulate("SE", scale=scale)).chi
    cells = {}
    for key, kw in todo:
        r = Run(runs[key])
        p = common.plain(r)
        cell = cells.setdefault((kw["name"], kw["fs_true"], kw["fd_true"], kw["R_wn"]), [])
        cell.append({"J_CL": common.score(kw["name"], r, chi_se), "sse": float(p["sse"]),
                     "travel": float(np.sum(p["travel"])),
                     "reversals": float(np.sum(p["reversals"]))})
    med = {k: {m: float(np.median([c[m] for c in v])) for m in v[0]} for k, v in cells.items()}
    table = {n: {f"{fs:g}/{fd:g}": {f"{r:g}": med[(n, fs, fd, r)]
                                    for r in grid["levels"]} for fs, fd in grid["pairs"]}
             for n in NAMES}
    def best_by(measure):
        return {f"{fs:g}/{fd:g}": {f"{r:g}": min(NAMES, key=lambda n: med[(n, fs, fd, r)][measure])
                                   for r in grid["levels"]} for fs, fd in grid["pairs"]}
    best, best_jcl = best_by("sse"), best_by("J_CL")
    share = lambda b: float(np.mean([v == "SE" for row in b.values() for v in row.values()]))
    data = {"study": "robustness", "runs": len(todo), "pairs": grid["pairs"],
            "levels": grid["levels"], "seeds": list(grid["seeds"]), "scale": scale,
            "median": table, "best_by_sse": best, "best_by_jcl": best_jcl,
            "se_best_fraction": share(best), "se_best_fraction_jcl": share(best_jcl)}
    lines = [f"Robustness map ({len(todo)} runs): median squared error of the levels "
             f"[cm^2] (J_CL [1e7]); controllers' model fS = 6, fD = 2",
             "  true fS/fD  R_wn   " + "".join(f"{n:>18s}" for n in NAMES)
             + "   best (sse / J_CL)"]
    for fs, fd in grid["pairs"]:
        for r in grid["levels"]:
            row = [med[(n, fs, fd, r)] for n in NAMES]
            lines.append(f"  {fs:4g}/{fd:<4g}  {r:6g} " + "".join(
                f"{m['sse']:10.1f} ({m['J_CL']:5.2f})" for m in row)
                + f"   {best[f'{fs:g}/{fd:g}'][f'{r:g}']} / {best_jcl[f'{fs:g}/{fd:g}'][f'{r:g}']}")
    lines.append(f"  SE best in {data['se_best_fraction']:.0%} of cells by squared error, "
                 f"in {data['se_best_fraction_jcl']:.0%} by J_CL")
    text = "\n".join(lines)
    if out_dir is not None:
        _plot(grid, med, best, Path(out_dir) / "robustness.png")
        common.write_outputs(out_dir, "robustness", data, text,
                             [(n, fs, fd, r, *med[(n, fs, fd, r)].values())
                              for n in NAMES for fs, fd in grid["pairs"]
                              for r in grid["levels"]],
                             ["controller", "fs_true", "fd_true", "R_wn", "J_CL", "sse",
                              "travel", "reversals"])
    return data, text


def _plot(grid, med, best, path):
    from ..plotting import COLORS, figure, save

    pairs, levels = grid["pairs"], grid["levels"]
    fig, axes = figure(1, len(NAMES) + 1, figsize=(4 * (len(NAMES) + 1), 0.5 * len(pairs) + 2))
    sse = np.array([[[med[(n, fs, fd, r)]["sse"] for r in levels] for fs, fd in pairs]
                    for n in NAMES])
    lo, hi = np.log10(max(sse.min(), 1e-9)), np.log10(sse.max())
    ylabels = [f"{fs:g}/{fd:g}" for fs, fd in pairs]
    xlabels = [f"{r:g}" for r in levels]
    for ax, n, z in zip(axes, NAMES, sse):
        ax.imshow(np.log10(z), vmin=lo, vmax=hi, cmap="viridis", aspect="auto")
        for i in range(len(pairs)):
            for j in range(len(levels)):
                ax.text(j, i, f"{z[i, j]:.0f}", ha="center", va="center", fontsize=7,
                        color="w")
        ax.set_title(f"{n}: squared error [cm^2] (log color)")
        ax.set_xticks(range(len(levels)), xlabels)
        ax.set_yticks(range(len(pairs)), ylabels)
        ax.set_xlabel("R_wn")
        ax.set_ylabel("true fS/fD")
    ax = axes[-1]
    idx = np.array([[NAMES.index(best[y][x]) for x in xlabels] for y in ylabels])
    from matplotlib.colors import ListedColormap
    ax.imshow(idx, cmap=ListedColormap([COLORS[n] for n in NAMES]), vmin=0,
              vmax=len(NAMES) - 1, aspect="auto")
    for i in range(len(pairs)):
        for j in range(len(levels)):
            ax.text(j, i, NAMES[idx[i, j]], ha="center", va="center", fontsize=8)
    ax.set_title("best by squared error")
    ax.set_xticks(range(len(levels)), xlabels)
    ax.set_yticks(range(len(pairs)), ylabels)
    ax.set_xlabel("R_wn")
    save(fig, path)
