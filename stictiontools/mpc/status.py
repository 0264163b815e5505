"""Structured status of one controller sample: a code, a message and counters.

No paper equations here. A sample is OK, used a FALLBACK (another solver, the time
limit's incumbent, an inaccurate solve), REJECTED its measurement (predict only),
kept the last good target (TARGET_NOT_REACHED) or FAILED (the shifted plan is held).
The code is what programs read; the message is for people and is never parsed.
"""
import enum
from dataclasses import dataclass

__all__ = ["Status", "StepStatus"]


class Status(enum.IntEnum):
    """What happened in one sample, in increasing order of severity.

    Examples
    --------
    >>> Status.OK < Status.FALLBACK < Status.FAILED
    True
    >>> str(Status.TARGET_NOT_REACHED)
    'target-not-reached'
    """

    OK = 0                   #: every problem solved to optimality
    FALLBACK = 1             #: solved, by a documented fallback (see the message)
    REJECTED = 2             #: the measurement was rejected: the estimator only predicted
    TARGET_NOT_REACHED = 3   #: the target failed or left the bounds: the last good one used
    FAILED = 4               #: the dynamic optimizer failed: the shifted previous plan held

    def __str__(self):
        return self.name.lower().replace("_", "-")


@dataclass(frozen=True)
class StepStatus:
    """Status of one sample: the worst :class:`Status` met, why, and the counters.

    Parameters
    ----------
    code : Status
        The most severe event of the sample.
    message : str
        What happened, for people (empty when OK).
    nodes : int
        Branch-and-bound nodes solved (0 for a plain QP).
    fallbacks : int
        Solves of this sample finished by a fallback solver.
    rejected : int
        Consecutive rejected measurements, this one included (0 if accepted).

    Examples
    --------
    >>> s = StepStatus().worse(Status.FALLBACK, "DAQP iteration limit: Clarabel")
    >>> s.code, s.ok, str(s)
    (<Status.FALLBACK: 1>, True, 'fallback: DAQP iteration limit: Clarabel')
    """

    code: Status = Status.OK
    message: str = ""
    nodes: int = 0
    fallbacks: int = 0
    rejected: int = 0

    @property
    def ok(self):
        """True when the sample's plan is an optimum (OK or FALLBACK)."""
        return self.code <= Status.FALLBACK

    def worse(self, code, message="", **counters):
        """This status with `code` added (the more severe one wins) and counters set."""
        msg = "; ".join(m for m in (self.message, message) if m)
        return StepStatus(max(self.code, Status(code)), msg,
                          **{k: counters.get(k, getattr(self, k))
                             for k in ("nodes", "fallbacks", "rejected")})

    def __str__(self):
        return str(self.code) + (f": {self.message}" if self.message else "")
