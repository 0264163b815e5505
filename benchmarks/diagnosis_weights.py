"""Fit the weights of the stiction score (stictiontools.diagnosis.WEIGHTS) once, on the
ISDB loops and on simulated loops, and report leave-one-out accuracy on ISDB.

    python benchmarks/diagnosis_weights.py --isdb DIR [--seeds 7,13,17] [--sim 100] [--json]

A class-balanced logistic regression with a small L2 penalty on the features of
``stictiontools.diagnosis.features``; the printed dict is what verdict.py holds. The
simulated loops are random_loops(sim, seed) of each seed (default 7, 13 and 17: 300
loops; the benchmark's seed 11 is never trained on). Also printed: each seed's
accuracy when it is left out of the training, and how often the sign of the score
was right on the training loops inside the undetermined band.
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
from stictiontools.diagnosis.verdict import UNDETERMINED_BAND

KEYS = [k for k in WEIGHTS if k != "bias"]


def _feats(rec):
    with threadpool_limits(1):
        return features(rec)[0]


def score(w, X):
    """The logistic score of weights w (bias first) on the feature rows X."""
    return 1 / (1 + np.exp(-(w[0] + X @ w[1:])))


def fit(X, y, lam=0.1):
    w_class = np.where(y == 1, 0.5 / y.mean(), 0.5 / (1 - y.mean()))

    def loss(w):
        p = score(w, X)
        ll = y * np.log(p + 1e-12) + (1 - y) * np.log(1 - p + 1e-12)
        return -np.sum(w_class * ll) + lam * np.sum(w[1:] ** 2)

    return minimize(loss, np.zeros(X.shape[1] + 1), method="BFGS").x


def predict(w, X, band=UNDETERMINED_BAND):
    p = score(w, X)
    return np.where(p > 0.5 + band, 1, np.where(p < 0.5 - band, 0, -1))


def balanced(pred, y):
    return float((np.mean(pred[y == 1] == 1) + np.mean(pred[y == 0] == 0)) / 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--isdb", required=True)
    ap.add_argument("--sim", type=int, default=100, help="loops per seed")
    ap.add_argument("--seeds", default="7,13,17", help="seeds of the simulated loops")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    seeds = [int(v) for v in args.seeds.split(",")]
    with open(os.path.join(args.isdb, "labels.csv")) as fh:
        labels = {r["loop"]: int(r["label"] == "stiction") for r in csv.DictReader(fh)}
    names = sorted(labels)
    recs = [read_csv(os.path.join(args.isdb, n + ".csv")) for n in names]
    sims = [(seed, s) for seed in seeds for s in random_loops(args.sim, seed=seed)]
    feats = Parallel(n_jobs=2)(delayed(_feats)(r) for r in recs + [s[0] for _, s in sims])
    X = np.array([[f[k] for k in KEYS] for f in feats])
    y = np.r_[[labels[n] for n in names], [int(s[1] > 0) for _, s in sims]]
    source = np.r_[np.full(len(names), -1), [seed for seed, _ in sims]]
    ni = len(names)
    w = fit(X, y)
    loo = np.array([predict(fit(np.delete(X, i, 0), np.delete(y, i)), X[i:i + 1])[0]
                    for i in range(ni)])
    left_out = {}
    for seed in seeds:
        out = source == seed
        left_out[seed] = float(np.mean(predict(fit(X[~out], y[~out]), X[out]) == y[out]))
    p = score(w, X)
    band = np.abs(p - 0.5) < UNDETERMINED_BAND
    out = {"weights": {"bias": round(float(w[0]), 3),
                       **{k: round(float(v), 3) for k, v in zip(KEYS, w[1:])}},
           "isdb_balanced_accuracy": balanced(predict(w, X[:ni]), y[:ni]),
           "isdb_loo_balanced_accuracy": balanced(loo, y[:ni]),
           "sim_accuracy": float(np.mean(predict(w, X[ni:]) == y[ni:])),
           "sim_accuracy_seed_left_out": left_out,
           "band_loops": int(band.sum()),
           "band_sign_right": int(np.sum((p[band] > 0.5) == (y[band] == 1)))}
    print(json.dumps(out) if args.json else out)


if __name__ == "__main__":
    main()
