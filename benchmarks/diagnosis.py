"""Stiction diagnosis benchmark: ISDB loops against their labels, the Pisa records'
consistency, simulated loops with known friction, and the time per loop.

    python benchmarks/diagnosis.py [--isdb DIR] [--pisa DIR] [--sim N] [--seed S[,S...]]
                                   [--disturbed N] [--json]

ISDB: the International Stiction Data Base (Jelali and Huang, Detection and Diagnosis
of Stiction in Control Loops, Springer 2010) exported to CSV with a labels.csv
(loop, sector, label). Pisa: SACAC repository records stiction-P-oilgas-DB-1..7
(Bacci di Capaci 2018; Bauer et al., Ind. Eng. Chem. Res. 58 (2019) 11430). Neither
ships with stictiontools; point --isdb and --pisa at your copies. Simulated loops are
generated (random_loops, seed 11 unless --seed says otherwise: seeds 7, 13 and 17
trained the score's weights; several seeds are also pooled). --disturbed N adds, per
seed, N healthy loops with an external oscillation (disturbed_loops, never trained on):
the false alarms of the look-alike of stiction. The last line with --json is one JSON
object.
"""
import argparse
import csv
import glob
import json
import os
import time

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from stictiontools.diagnosis import (diagnose, disturbed_loops, random_loops, read_csv,
                                     within_tolerance)


def _timed(rec):
    with threadpool_limits(1):
        t = time.perf_counter()
        d = diagnose(rec)
        return d, time.perf_counter() - t, rec.n


def _run(records, jobs):
    return Parallel(n_jobs=jobs)(delayed(_timed)(r) for r in records)


def balanced(pred, truth):
    pred, truth = np.asarray(pred, object), np.asarray(truth, bool)
    tpr = np.mean([p is True for p in pred[truth]]) if truth.any() else np.nan
    tnr = np.mean([p is False for p in pred[~truth]]) if (~truth).any() else np.nan
    return float((tpr + tnr) / 2), float(tpr), float(tnr)


def confusion(pred, truth):
    out = {}
    for t_name, t in (("stiction", True), ("no stiction", False)):
        row = [p for p, tt in zip(pred, truth) if tt == t]
        out[t_name] = {"stiction": sum(p is True for p in row),
                       "no stiction": sum(p is False for p in row),
                       "undetermined": sum(p is None for p in row)}
    return out


def _sim_report(n, seed, jobs):
    loops = random_loops(n, seed=seed)
    res = _run([r for r, _, _ in loops], jobs)
    truth = [fs > 0 for _, fs, _ in loops]
    pred = [d.stiction for d, _, _ in res]
    right = [p is t for p, t in zip(pred, truth)]
    ok = [d.stiction is True and within_tolerance(d.fs, d.fd, fs, fd)
          for (d, _, _), (_, fs, fd) in zip(res, loops) if fs > 0]
    healthy_zero = [d.fs == 0.0 for (d, _, _), (_, fs, _) in zip(res, loops) if fs == 0]
    weak = sum(d.weak_evidence for (d, _, _), (_, fs, _) in zip(res, loops) if fs > 0)
    alone = sum(d.evidence_alone for d, _, _ in res)
    t3000 = [t for _, t, _ in res]
    median, top = float(np.median(t3000)), float(np.max(t3000))
    print(f"simulated, seed {seed}: detection accuracy {np.mean(right):.3f}; fS, fD "
          f"within tolerance on {np.mean(ok):.3f} of sticky loops; healthy fS = 0 on "
          f"{np.mean(healthy_zero):.3f}; {weak} sticky loops found with weak evidence; "
          f"{alone} loops called sticky by the evidence alone; "
          f"time per 3000-sample loop median "
          f"{median:.2f} s, max {top:.2f} s (1 BLAS thread)")
    return {"loops": len(loops), "seed": seed,
            "detection_accuracy": float(np.mean(right)),
            "quantified_within_tolerance": float(np.mean(ok)),
            "healthy_fs_zero": float(np.mean(healthy_zero)),
            "confusion": confusion(pred, truth),
            "counts": {"loops": len(loops), "detected_right": int(sum(right)),
                       "sticky": len(ok), "quantified_within_tolerance": int(sum(ok)),
                       "healthy": len(healthy_zero),
                       "healthy_fs_zero": int(sum(healthy_zero)),
                       "found_with_weak_evidence": int(weak),
                       "stiction_by_evidence_alone": int(alone)},
            "time_per_3000_samples_s": {"median": median, "max": top}}


def _disturbed_report(n, seed, jobs):
    loops = disturbed_loops(n, seed=seed)
    res = _run([r for r, _ in loops], jobs)
    out = {}
    for shape in sorted({s for _, s in loops}):
        found = [d for (d, _, _), (_, s) in zip(res, loops) if s == shape]
        out[shape] = {"loops": len(found),
                      "no stiction": sum(d.stiction is False for d in found),
                      "stiction": sum(d.stiction is True for d in found),
                      "undetermined": sum(d.stiction is None for d in found),
                      "stiction_weak_evidence": sum(d.weak_evidence for d in found),
                      "stiction_by_evidence_alone": sum(d.evidence_alone for d in found)}
    right = sum(v["no stiction"] for v in out.values())
    print(f"healthy loops with an external oscillation, seed {seed}: {right}/{len(loops)} "
          f"right; " + "; ".join(f"{k}: {v['stiction']} false alarms ("
                                 f"{v['stiction_weak_evidence']} marked weak evidence), "
                                 f"{v['undetermined']} undetermined of {v['loops']}"
                                 for k, v in out.items()))
    return {"loops": len(loops), "seed": seed, "right": right, "by_shape": out}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--isdb", default=None, help="directory of ISDB CSV files + labels.csv")
    ap.add_argument("--pisa", default=None, help="directory of the Pisa records")
    ap.add_argument("--sim", type=int, default=100, help="simulated loops (default 100)")
    ap.add_argument("--seed", default="11",
                    help="seed of the simulated loops, or several: 7,11,13,17 (pooled)")
    ap.add_argument("--disturbed", type=int, default=0,
                    help="healthy loops with an external oscillation per seed (default 0)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    seeds = [int(v) for v in str(args.seed).split(",")]
    report = {"blas_threads_per_worker": 1, "jobs": args.jobs}

    if args.isdb:
        with open(os.path.join(args.isdb, "labels.csv")) as fh:
            labels = {r["loop"]: r["label"] == "stiction" for r in csv.DictReader(fh)}
        names = sorted(labels)
        res = _run([read_csv(os.path.join(args.isdb, n + ".csv")) for n in names], args.jobs)
        pred = [d.stiction for d, _, _ in res]
        truth = [labels[n] for n in names]
        bacc, tpr, tnr = balanced(pred, truth)
        report["isdb"] = {"loops": len(names), "balanced_accuracy": bacc, "tpr": tpr,
                          "tnr": tnr, "confusion": confusion(pred, truth),
                          "wrong": [n for n, p, t in zip(names, pred, truth) if p is not t],
                          "weak_evidence": [n for n, (d, _, _) in zip(names, res)
                                            if d.weak_evidence]}
        times = [t for _, t, _ in res]
        slow = int(np.argmax(times))
        start, stop = res[slow][0].samples
        slowest = {"loop": names[slow], "samples": stop - start}
        median = float(np.median(times))
        report["isdb_time"] = {"max_s": times[slow], "median_s": median,
                               "slowest": slowest}
        print(f"ISDB: balanced accuracy {bacc:.3f} (TPR {tpr:.3f}, TNR {tnr:.3f}) on "
              f"{len(names)} loops; {report['isdb']['confusion']}; weak evidence: "
              f"{report['isdb']['weak_evidence']}; time per loop median "
              f"{median:.2f} s, max {times[slow]:.2f} s "
              f"({slowest['loop']}, {slowest['samples']} record samples)")
    if args.pisa:
        files = sorted(glob.glob(os.path.join(args.pisa, "*.csv")))
        res = _run([read_csv(f) for f in files], args.jobs)
        fs = np.array([d.fs if d.fs is not None else np.nan for d, _, _ in res], float)
        cv = float(np.std(fs) / np.mean(fs)) if np.all(np.isfinite(fs)) else None
        report["pisa"] = {"records": len(files),
                          "stiction": [d.stiction for d, _, _ in res],
                          "fs": fs.tolist(), "fd": [d.fd for d, _, _ in res],
                          "cv_fs": cv}
        print(f"Pisa: {sum(d.stiction is True for d, _, _ in res)}/{len(files)} stiction; "
              f"fS = {np.round(fs, 2).tolist()}, CV {cv}")
    if args.sim:
        per_seed = {seed: _sim_report(args.sim, seed, args.jobs) for seed in seeds}
        report["sim"] = per_seed[seeds[0]]
        if len(seeds) > 1:
            report["sims"] = per_seed
            counts = {k: sum(r["counts"][k] for r in per_seed.values())
                      for k in per_seed[seeds[0]]["counts"]}
            report["sims_pooled"] = counts
            print(f"seeds {args.seed}: detection {counts['detected_right']}/"
                  f"{counts['loops']}, fS, fD within tolerance "
                  f"{counts['quantified_within_tolerance']}/{counts['sticky']}, healthy "
                  f"fS = 0 {counts['healthy_fs_zero']}/{counts['healthy']}")
    if args.disturbed:
        report["disturbed"] = {seed: _disturbed_report(args.disturbed, seed, args.jobs)
                               for seed in seeds}
        if len(seeds) > 1:
            pooled = {k: sum(r["by_shape"][s][k] for r in report["disturbed"].values()
                             for s in r["by_shape"])
                      for k in ("loops", "no stiction", "stiction", "undetermined",
                                "stiction_weak_evidence", "stiction_by_evidence_alone")}
            report["disturbed_pooled"] = pooled
            print(f"seeds {args.seed}, external oscillation: {pooled['no stiction']}/"
                  f"{pooled['loops']} right, {pooled['stiction']} false alarms ("
                  f"{pooled['stiction_weak_evidence']} marked weak evidence), "
                  f"{pooled['undetermined']} undetermined")
    if args.json:
        print(json.dumps(report))


if __name__ == "__main__":
    main()
