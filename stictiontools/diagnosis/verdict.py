"""One stiction verdict per loop from the oscillation test, Horch's and He's indices and
the Hammerstein identification of He's law (4); the diagnosis result and ``diagnose``.

The indices are combined by a fixed logistic score (coefficients in ``WEIGHTS``, fitted
once on the ISDB loops and on simulated loops, never per loop; docs/diagnosis.md); an
identification whose evidence no healthy training loop reaches decides on its own.
"""
from dataclasses import dataclass, asdict

import numpy as np

from .detection import curve_fit_index, horch_index
from .hammerstein_id import fit_hammerstein, HammersteinFit, op_span
from .oscillation import detect_oscillation, Oscillation
from .records import LoopRecord

__all__ = ["Diagnosis", "diagnose", "features", "verdict_code", "WEIGHTS",
           "UNDETERMINED_BAND", "EVIDENCE_ALONE", "MAX_SAMPLES", "WEAK_IMPROVEMENT"]

#: Records longer than this (after decimation) are cut to their last MAX_SAMPLES.
MAX_SAMPLES = 4000

#: Logistic weights of the score, on the features of :func:`features`.
WEIGHTS = {"bias": -5.506, "evidence": 0.643, "improvement": -3.018, "horch": 1.284,
           "curve_fit": 1.022, "regular": 1.645, "friction_share": 6.27,
           "fd_ratio": 2.553}

#: A score within this distance of 0.5 is "undetermined".
UNDETERMINED_BAND = 0.05

#: A loop without a regular oscillation whose log(1 + evidence) exceeds this is sticky
#: whatever its score. The shape indices say nothing of such a quiet loop (a valve that
#: jumps, a small fS and a slow load), and the score's weights, pulled by ISDB's quiet
#: false alarms, then leave it below 0.5 even when the valve law explains far more
#: than chance; an oscillating loop's shape speaks, and the score decides it. The
#: level: the largest log(1 + evidence) of a healthy, non-oscillating training loop
#: that the score does not call sticky (ISDB's MET3, 3.12), rounded up to a tenth
#: (benchmarks/diagnosis_weights.py); every such loop above it is a false alarm of the
#: score already, so on the training loops it flags no new healthy loop.
EVIDENCE_ALONE = 3.2

#: A stiction verdict whose valve law lowers the one-step prediction error by less than
#: this factor is marked ``weak_evidence``: an oscillation from outside the loop gets a
#: dead band that explains as little, and the loop's shape carries the score. Fixed
#: where the share of such false alarms marked less the share of the true detections
#: marked is largest on the training loops: 41 of 54 against 16 of 164 (docs/diagnosis.md).
WEAK_IMPROVEMENT = 1.01


@dataclass(frozen=True)
class Diagnosis:
    """The diagnosis of one loop.

    Attributes
    ----------
    loop : str
        Loop name.
    oscillating : bool
        Thornhill's regular-oscillation test on the control error.
    stiction : bool or None
        The verdict; None is undetermined.
    score : float
        Probability-like stiction score in [0, 1].
    fs, fd : float or None
        He's friction (M = 1) in OP units; 0 without stiction, None undetermined.
    fs_std, fd_std : float or None
        Their uncertainty.
    fit : float
        Fit of the identified Hammerstein model (1 is perfect).
    indices : dict
        The individual indices (``horch``, ``curve_fit``, ``improvement``,
        ``evidence``, ``friction_share``, ``fd_ratio``, ``regularity``,
        ``period``), for inspection.
    model : HammersteinFit
        The identified model (valve law and linear block), in decimated samples.
    decimation : int
        Samples of the record per sample of the analysis.
    ts : float
        Sample time of the record.
    samples : (int, int)
        The record samples analysed, start and stop (the last ``MAX_SAMPLES`` after
        decimation of the longest run between gaps in time).
    evidence_alone : bool
        A stiction verdict that the evidence decided alone (no regular oscillation,
        log(1 + evidence) over ``EVIDENCE_ALONE``) where the score would not: the
        score is below 0.5 + ``UNDETERMINED_BAND``.
    weak_evidence : bool
        A stiction verdict whose valve law lowers the prediction error by less than
        ``WEAK_IMPROVEMENT`` (1 %): the shape of the loop carries it, and an
        oscillation entering from outside the loop looks alike; check the loops
        upstream for the same period.
    """

    loop: str
    oscillating: bool
    stiction: object
    score: float
    fs: object
    fd: object
    fs_std: object
    fd_std: object
    fit: float
    indices: dict
    model: HammersteinFit
    decimation: int
    ts: float
    samples: tuple = None

    @property
    def evidence_alone(self):
        """A stiction verdict the evidence decided where the score would not (see the
        class's attributes)."""
        return self.stiction is True and self.score < 0.5 + UNDETERMINED_BAND

    @property
    def weak_evidence(self):
        """A stiction verdict whose valve law lowers the prediction error by less than
        ``WEAK_IMPROVEMENT`` (see the class's attributes)."""
        return self.stiction is True and self.model.improvement < WEAK_IMPROVEMENT

    def to_dict(self):
        """A JSON-ready dict (the ``diagnose --json`` object of one loop)."""
        d = {k: getattr(self, k) for k in ("loop", "oscillating", "stiction", "score",
                                           "fs", "fd", "fs_std", "fd_std", "fit")}
        d["indices"] = dict(self.indices)
        # strict JSON has no NaN (the noise c of a high-pass fit)
        d["model"] = {k: None if isinstance(v, float) and not np.isfinite(v) else v
                      for k, v in asdict(self.model).items()}
        d["ts"] = self.ts
        d["decimation"] = self.decimation
        d["samples"] = None if self.samples is None else [int(v) for v in self.samples]
        d["weak_evidence"] = bool(self.weak_evidence)
        d["evidence_alone"] = bool(self.evidence_alone)
        return d


def _prepare(rec):
    """The analysed samples of a record: its longest continuous run, decimated (block
    means) when it is long with a long period, then at most its last MAX_SAMPLES;
    returns op, pv, sp, factor, oscillation and the (start, stop) record samples."""
    start, stop = rec.longest_run()
    op, pv, sp = rec.op[start:stop], rec.pv[start:stop], rec.sp[start:stop]
    osc = detect_oscillation(sp - pv)
    n = len(op)
    q = 1
    # He's law acts on the raw OP: block means distort it (of the 6 sticky loops of
    # seed 7 with a period over 400 samples, decimated 4 got their friction within
    # the tolerance, undecimated 5), so decimate only a record longer than the
    # analysis window whose period is long, no more than it takes to fit it there
    if n > MAX_SAMPLES and osc.period > 400:
        q = max(1, min(int(osc.period // 150), -(-n // MAX_SAMPLES)))
    m = n // q
    block = lambda v: v[:m * q].reshape(m, q).mean(axis=1)
    op, pv, sp = (block(v) for v in (op, pv, sp))
    kept = min(m, MAX_SAMPLES)
    op, pv, sp = op[m - kept:], pv[m - kept:], sp[m - kept:]
    if q > 1:
        osc = detect_oscillation(sp - pv)
    return op, pv, sp, q, osc, (start + (m - kept) * q, start + m * q)


def features(rec):
    """The indices of one record and its Hammerstein fit.

    Parameters
    ----------
    rec : LoopRecord

    Returns
    -------
    feats : dict
        ``evidence`` (log(1 + Hammerstein evidence)), ``improvement`` (log),
        ``horch``, ``curve_fit``, ``regular`` (1 if oscillating),
        ``friction_share`` (fitted fS over the 2-98 % range of OP, at most 1: a
        limit cycle of stiction moves OP by about fS, a valve law fitted to other
        small nonlinearities has a tiny fS), ``fd_ratio`` (fitted fD over fS, 0
        without friction: a valve law fitted to a healthy loop jumps, fD << fS,
        while a sticky valve's fit leans to a dead band, fD near fS),
        ``regularity``, ``period``.
    fit : HammersteinFit
    osc : Oscillation
    q : int
        Decimation factor.
    samples : (int, int)
        The analysed samples of the record, start and stop: the last ``MAX_SAMPLES``
        (after decimation) of its longest continuous run.

    Raises
    ------
    ValueError
        OP constant in the analysed samples.
    """
    op, pv, sp, q, osc, samples = _prepare(rec)
    if not np.ptp(op) > 0:
        raise ValueError(f"{rec.source or rec.name}: OP is constant in the analysed "
                         f"samples (a loop in manual, or an output that was not "
                         f"recorded): the record shows nothing of the valve")
    fit = fit_hammerstein(op, pv)
    span = op_span(op)
    period = osc.period if np.isfinite(osc.period) else np.nan
    feats = {
        "evidence": float(np.log1p(fit.evidence)),
        "improvement": float(np.log(fit.improvement)),
        "horch": horch_index(op, pv, period),
        "curve_fit": curve_fit_index(op, pv, period),
        "regular": float(osc.oscillating),
        "friction_share": float(min(fit.fs / span, 1.0)) if span > 0 else 0.0,
        "fd_ratio": float(fit.fd / fit.fs) if fit.fs > 0 else 0.0,
        "regularity": float(osc.regularity),
        "period": float(period * q) if np.isfinite(period) else None,
    }
    return feats, fit, osc, q, samples


def _score(feats, weights=None):
    w = WEIGHTS if weights is None else weights
    z = w["bias"] + sum(w[k] * feats[k] for k in w if k != "bias")
    return float(1.0 / (1.0 + np.exp(-z)))


def verdict_code(score, evidence, oscillating, evidence_alone=EVIDENCE_ALONE):
    """The verdict's rule, elementwise: 1 stiction, 0 no stiction, -1 undetermined.

    Stiction when the score is at least 0.5 + ``UNDETERMINED_BAND``, or when the loop
    has no regular oscillation and `evidence` (the feature, log(1 + evidence)) is over
    `evidence_alone`; no stiction when the score is at most 0.5 - ``UNDETERMINED_BAND``.
    Shared by :func:`diagnose` and the fit of the weights and of the level, so that
    the level is fitted under the rule it is used by.

    Parameters
    ----------
    score : float or array_like
        The logistic score.
    evidence : float or array_like
        The feature ``evidence``, log(1 + evidence).
    oscillating : bool or array_like
        Thornhill's regular oscillation.
    evidence_alone : float, default EVIDENCE_ALONE
        The evidence over which a loop without a regular oscillation is sticky.

    Returns
    -------
    ndarray of int
        1, 0 or -1 per loop (0-d for scalars).

    Examples
    --------
    >>> verdict_code([0.9, 0.5, 0.1, 0.1], [0.0, 0.0, 4.0, 4.0],
    ...              [False, False, False, True]).tolist()
    [1, -1, 1, 0]
    """
    score = np.asarray(score, float)
    by_score = np.where(np.abs(score - 0.5) < UNDETERMINED_BAND, -1,
                        (score > 0.5).astype(int))
    alone = (np.asarray(evidence, float) > evidence_alone) & ~np.asarray(oscillating, bool)
    return np.where(alone, 1, by_score)


def diagnose(record, *, weights=None, evidence_alone=EVIDENCE_ALONE):
    """Diagnose valve stiction in one loop record.

    The verdict follows :func:`verdict_code`: the score, and in a loop without a regular
    oscillation the evidence alone over `evidence_alone`.

    Parameters
    ----------
    record : LoopRecord
        The loop (see :func:`read_csv`).
    weights : dict, optional
        Logistic weights (default :data:`WEIGHTS`).
    evidence_alone : float, default EVIDENCE_ALONE
        The log(1 + evidence) that decides stiction alone in a loop without a regular
        oscillation (``np.inf``: the score alone decides).

    Returns
    -------
    Diagnosis

    Raises
    ------
    ValueError
        OP constant in the analysed samples (naming the record), or `evidence_alone`
        NaN.

    Examples
    --------
    >>> from stictiontools.diagnosis import simulate_loop
    >>> d = diagnose(simulate_loop(30.0, 5.0, fs=6.0, fd=3.0, seed=2))
    >>> d.stiction, bool(abs(d.fs - 6.0) < 1.2), bool(abs(d.fd - 3.0) < 1.8)
    (True, True, True)
    """
    if not isinstance(record, LoopRecord):
        raise TypeError(f"record must be a LoopRecord (got {type(record).__name__})")
    if not isinstance(evidence_alone, (int, float, np.number)) or np.isnan(evidence_alone):
        raise ValueError(f"evidence_alone must be a number (np.inf: the score alone "
                         f"decides), not {evidence_alone!r}")
    feats, fit, osc, q, samples = features(record)
    score = _score(feats, weights)
    code = int(verdict_code(score, feats["evidence"], osc.oscillating, evidence_alone))
    verdict = {1: True, 0: False, -1: None}[code]
    fs = fd = fs_std = fd_std = None
    if verdict is True:
        fs, fd, fs_std, fd_std = fit.fs, fit.fd, fit.fs_std, fit.fd_std
    elif verdict is False:
        fs = fd = fs_std = fd_std = 0.0
    return Diagnosis(record.name, bool(osc.oscillating), verdict, score, fs, fd,
                     fs_std, fd_std, fit.fit, feats, fit, q, record.ts, samples)
