"""Friction learned in closed loop: every slip the loop sees measures fS and fD of (5).

fD is a slowly varying state of the estimator (:class:`~.models.FrictionModel`): each
landing the measurements see moves it. fS is measured by the slips that do not
happen: after each slip the controller applies, a second estimate runs beside the
first under the hypothesis "the valve stayed where it was"; when the measurements of
the next samples favour it by a likelihood ratio of e^5, it replaces the first and
fS_hat is raised above the |e| that failed. Until a landing has been seen (the
variance of the valve position is small again) the valve does not slip again.
"""
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FrictionLearner", "FrictionState", "Hypothesis"]


@dataclass
class Hypothesis:
    """"The slip of sticky valve i at sample k did not happen", as an estimate."""

    k: int               #: sample of the slip
    i: int               #: index of the valve among the sticky ones
    e: float             #: u_k - chi_{k-1} of the slip
    est: object          #: EstimatorState under the hypothesis
    u: np.ndarray        #: input keeping valve i where it was (its first time update)
    llr: float = 0.0     #: log-likelihood of the hypothesis minus the main estimate's


@dataclass
class FrictionState:
    """The learner's memory (part of the controller's state)."""

    fs: np.ndarray                   #: fS_hat per sticky valve
    fs_lo: np.ndarray                #: evidence: fS >= fs_lo (slips that did not happen)
    since: np.ndarray                #: samples since each valve's last slip
    fit: float = 0.0                 #: mean normalized innovation between slips
    quiet: int = 0                   #: measurements in that mean
    hypotheses: list = field(default_factory=list)   #: Hypothesis objects under test
    log: list = field(default_factory=list)          #: (k, valve, what, value)


class FrictionLearner:
    """Measures fS from slips that do not happen and gates slips on seen landings.

    Parameters
    ----------
    valves : ValveParams
        The controller's prior valve model.
    tolerance : float
        Relative uncertainty of the prior friction (fraction of fS): after a slip that
        did not happen fS_hat is raised to ``|e| (1 + tolerance)``, to at most
        ``1 + 2 tolerance`` times the prior fS.
    settle : float
        Standard deviation of the estimated valve position (% of travel) below which
        a landing counts as seen.
    settle_max : int
        Samples after a slip after which the valve may slip again in any case
        (noisy measurements may never bring the variance down); also how long a
        hypothesis is tested.
    adapt : bool
        Test the "no slip" hypotheses and raise fS_hat (True), or only gate.
    threshold : float, default 5.0
        Log-likelihood ratio that decides for a hypothesis.
    fit_max : float, default 5.0
        Model-quality bound of :meth:`trusts`.
    forget : float, default 0.95
        Forgetting factor of the model-quality mean.
    quiet_min : int, default 10
        Measurements between slips needed before the model is trusted.
    """

    def __init__(self, valves, tolerance, settle, settle_max, adapt=True, threshold=5.0,
                 fit_max=5.0, forget=0.95, quiet_min=10):
        self.valves, self.tol = valves, float(tolerance)
        self.S = valves.sticky
        self.settle, self.settle_max, self.adapt = float(settle), int(settle_max), adapt
        self.threshold, self.fit_max, self.forget = float(threshold), float(fit_max), forget
        self.quiet_min = int(quiet_min)

    def initial(self, fs, p):
        S = len(self.S)
        return FrictionState(np.array(fs, float), np.zeros(S), np.full(S, 10 ** 6),
                             fit=float(p))

    def trusts(self, fr, p, d=None):
        """Learn friction only while the process model is shown good: over at least
        `quiet_min` measurements between slips (where the valve model plays no part)
        the mean normalized innovation squared stays within `fit_max` times its
        expectation p, and the estimated input disturbance `d` of each sticky valve
        is no larger than its static friction (a model that misses the plant by more
        than the friction it learns would teach the friction its own errors)."""
        if d is not None and np.any(np.abs(np.asarray(d)[self.S]) > fr.fs):
            return False
        return fr.quiet >= self.quiet_min and fr.fit <= self.fit_max * p

    def quality(self, fr, nis):
        """Fold one measurement's normalized innovation into the model-quality mean,
        when no slip of the last `settle_max` samples is in it."""
        if np.all(fr.since >= self.settle_max):
            fr.fit = self.forget * fr.fit + (1 - self.forget) * nis
            fr.quiet += 1

    def unsettled(self, fr, est):
        """Sticky valves (indices into the sticky ones) whose last landing the
        estimator has not seen yet: they must not slip again now."""
        return [i for i, j in enumerate(self.S)
                if fr.since[i] < self.settle_max and est.P[j, j] > self.settle ** 2]

    def test(self, fr, ekf, y, k):
        """After the main measurement update with y_k: update the hypotheses and
        decide. Returns True when one was adopted (the estimator's state replaced,
        fS_hat raised)."""
        if not fr.hypotheses:
            return False
        if not self.trusts(fr, len(ekf.last.used) or 1, ekf.state.d):
            fr.hypotheses = []
            return False
        main_ll = ekf.last.loglik
        keep = []
        for h in fr.hypotheses:
            ll = _with_state(ekf, h.est, lambda: (ekf.correct(y), ekf.last.loglik)[1])
            h.llr += ll - main_ll
            if h.llr > self.threshold and k - h.k >= 2:
                return self._adopt(fr, ekf, h, k)
            if k - h.k < self.settle_max and h.llr > -4 * self.threshold:
                keep.append(h)
        fr.hypotheses = keep
        return False

    def _adopt(self, fr, ekf, h, k):
        """The valve did not slip: its estimate becomes the main one, fS_hat rises
        (every other hypothesis was made against the replaced estimate: dropped)."""
        ekf.state = h.est
        fr.hypotheses = []
        i = h.i
        fr.fs_lo[i] = max(fr.fs_lo[i], abs(h.e))
        lo, hi = self.valves.limits
        prior = self.valves.fs[self.S][i]
        new = min(max(fr.fs[i], abs(h.e) * (1 + self.tol)), prior * (1 + 2 * self.tol),
                  0.5 * (hi - lo))
        fr.log.append((k, int(self.S[i]), "fs", float(new)))
        fr.since[i] = 10 ** 6
        fr.fs[i] = new
        return True

    def record(self, fr, ekf, u, k, law):
        """After the controller chose u_k, before the time update: count samples and
        open a hypothesis for each slip the model predicts. `law` is the model's
        valve law with one entry per valve."""
        fr.since += 1
        chi = ekf.state.x[:len(u)]
        after = law.step(chi, u)
        for i, j in enumerate(self.S):
            if after[j] == chi[j]:
                continue                                  # the model says it sticks
            fr.since[i] = 0
            # a slip far beyond fS_hat failing would not be friction: no hypothesis
            if self.adapt and abs(u[j] - chi[j]) <= fr.fs[i] * (1 + 4 * self.tol):
                fr.hypotheses = [h for h in fr.hypotheses if h.i != i]
                u_stuck = np.array(u, float)
                u_stuck[j] = chi[j]                       # e = 0: the valve stays
                fr.hypotheses.append(Hypothesis(k, i, float(u[j] - chi[j]),
                                                ekf.state.copy(), u_stuck))

    def advance(self, fr, ekf, u):
        """Time update of the hypotheses with u_k (the first one with the input that
        keeps the valve where it was)."""
        for h in fr.hypotheses:
            uk = u if h.u is None else h.u
            _with_state(ekf, h.est, lambda: ekf.predict(uk))
            h.u = None


def _with_state(ekf, state, fn):
    """Run ``fn`` with the estimator on `state` (the main state and the record of the
    last correction are put back)."""
    main, last = ekf.state, ekf.last
    ekf.state = state
    try:
        return fn()
    finally:
        ekf.state, ekf.last = main, last
