"""Fit the weights of the stiction score (stictiontools.diagnosis.WEIGHTS) once, on the
ISDB loops and on simulated loops, and report leave-one-out accuracy on ISDB.

    python benchmarks/diagnosis_weights.py --isdb DIR [--sim 100] [--json]

A class-balanced logistic regression with a small L2 penalty on the features of
``stictiontools.diagnosis.features``; the printed dict is what verdict.py holds. The
simulated loops use seed 7 (the benchmark's use seed 11, so they are not trained on).
"""
import argparse
import csv
import json
import os

import numpy as np
from joblib import Parallel, delayed
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from stictiontools.diagnosis import WEIGHTS, features, random_loops, read_csv

KEYS = [k for k in WEIGHTS if k != "bias"]


def _feats(rec):
    with threadpool_limits(1):
        return features(rec)[0]


def fit(X, y, lam=0.1):
    w_class = np.where(y == 1, 0.5 / y.mean(), 0.5 / (1 - y.mean()))

    def loss(w):
        p = 1 / (1 + np.exp(-(w[0] + X @ w[1:])))
        ll = y * np.log(p + 1e-12) + (1 - y) * np.log(1 - p + 1e-12)
        return -np.sum(w_class * ll) + lam * np.sum(w[1:] ** 2)

    return minimize(loss, np.zeros(X.shape[1] + 1), method="BFGS").x


def predict(w, X, band=0.05):
    p = 1 / (1 + np.exp(-(w[0] + X @ w[1:])))
    return np.where(p > 0.5 + band, 1, np.where(p < 0.5 - band, 0, -1))


def balanced(pred, y):
    return float((np.mean(pred[y == 1] == 1) + np.mean(pred[y == 0] == 0)) / 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--isdb", required=True)
    ap.add_argument("--sim", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with open(os.path.join(args.isdb, "labels.csv")) as fh:
        labels = {r["loop"]: int(r["label"] == "stiction") for r in csv.DictReader(fh)}
    names = sorted(labels)
    recs = [read_csv(os.path.join(args.isdb, n + ".csv")) for n in names]
    sims = random_loops(args.sim, seed=7)
    feats = Parallel(n_jobs=2)(delayed(_feats)(r) for r in recs + [s[0] for s in sims])
    X = np.array([[f[k] for k in KEYS] for f in feats])
    y = np.r_[[labels[n] for n in names], [int(fs > 0) for _, fs, _ in sims]]
    ni = len(names)
    w = fit(X, y)
    loo = np.array([predict(fit(np.delete(X, i, 0), np.delete(y, i)), X[i:i + 1])[0]
                    for i in range(ni)])
    out = {"weights": {"bias": round(float(w[0]), 3),
                       **{k: round(float(v), 3) for k, v in zip(KEYS, w[1:])}},
           "isdb_balanced_accuracy": balanced(predict(w, X[:ni]), y[:ni]),
           "isdb_loo_balanced_accuracy": balanced(loo, y[:ni]),
           "sim_accuracy": float(np.mean(predict(w, X[ni:]) == y[ni:]))}
    print(json.dumps(out) if args.json else out)


if __name__ == "__main__":
    main()
