"""Figure 15: J_CL of SI and SE (and SE-paper) against errors in the controller's
stiction parameters.

Actual fS = 6, fD = 2; e_S = fS - fS_hat and e_D = fD - fD_hat, varied separately,
nominal (no noise); chi^SE from the nominal default SE run.
"""
from pathlib import Path

import numpy as np

from . import common
from .fig14 import Run, nominal, simulate
from .sweep import sweep

E_S = [-2.0, -1.0, 0.0, 1.0, 2.0]
E_D = [-1.0, -0.5, 0.0, 0.5, 1.0]
NAMES = ("SI", "SE", "SE-paper")


def run(out_dir=None, quick=False, progress=False):
    nom, scale = nominal(out_dir, quick, progress)
    chi_se = nom["SE"].chi
    e_s = [-2.0, 0.0, 2.0] if quick else E_S
    e_d = [-1.0, 0.0, 1.0] if quick else E_D
    cases = {("e_S", e): (common.FS - e, common.FD) for e in e_s}
    cases.update({("e_D", e): (common.FS, common.FD - e) for e in e_d})
    jobs = [(f"{n}_{fs:g}_{fd:g}_{scale:g}", dict(name=n, fs_hat=fs, fd_hat=fd, scale=scale))
            for n in NAMES for fs, fd in sorted(set(cases.values()))]
    cache = None if out_dir is None else Path(out_dir) / "runs" / "fig15"
    runs = sweep(simulate, jobs, cache, progress=progress, desc="fig15")

    def get(n, fs, fd):
        return Run(runs[f"{n}_{fs:g}_{fd:g}_{scale:g}"])

    out = {n: {kind: [common.score(n, get(n, *cases[(kind, e)]), chi_se) for e in es]
               for kind, es in (("e_S", e_s), ("e_D", e_d))} for n in NAMES}
    plain = {n: {kind: {k: [float(np.sum(common.plain(get(n, *cases[(kind, e)]))[k]))
                            for e in es] for k in ("sse", "travel", "reversals")}
                 for kind, es in (("e_S", e_s), ("e_D", e_d))} for n in NAMES}
    data = {"study": "fig15", "e_S": e_s, "e_D": e_d, "J_CL": out, "plain": plain}
    lines = ["Figure 15: J_CL [1e7] against stiction-parameter errors (paper: SE smallest "
             "at zero error, SI flatter)"]
    for kind, es in (("e_S", e_s), ("e_D", e_d)):
        lines.append(f"  {kind:4s}    " + "".join(f"{e:>9g}" for e in es))
        for n in NAMES:
            lines.append(f"  {n:8s}" + "".join(f"{v:9.3f}" for v in out[n][kind]))
    lines.append("  squared error of the levels [cm^2] / valve reversals:")
    for kind, es in (("e_S", e_s), ("e_D", e_d)):
        for n in NAMES:
            p = plain[n][kind]
            lines.append(f"  {kind} {n:8s}" + "".join(
                f"{a:9.1f}/{int(r):<4d}" for a, r in zip(p["sse"], p["reversals"])))
    text = "\n".join(lines)
    if out_dir is not None:
        from ..plotting import COLORS, figure, save
        fig, ax = figure(1, 2, figsize=(10, 4))
        for a, kind, es in ((ax[0], "e_S", e_s), (ax[1], "e_D", e_d)):
            for n in NAMES:
                a.plot(es, out[n][kind], marker="o", color=COLORS.get(n),
                       ls="--" if n == "SE-paper" else "-", label=n)
            a.set_xlabel(f"{kind} = f{kind[-1]} - f{kind[-1]}_hat [%]")
            a.set_ylabel("J_CL [1e7]")
            a.set_yscale("log")
            a.legend()
        fig.suptitle("Effect of stiction-parameter mismatch (Figure 15)")
        save(fig, Path(out_dir) / "fig15.png")
        common.write_outputs(out_dir, "fig15", data, text,
                             [(kind, e, *(out[n][kind][i] for n in NAMES))
                              for kind, es in (("e_S", e_s), ("e_D", e_d))
                              for i, e in enumerate(es)], ["kind", "error", *NAMES])
    return data, text
