"""Offset-free MPC of Section 3.2 (Figure 10): one module per box.

models (9)-(11), estimator (12)-(13), target (14)-(16), dynamic (17)-(19), and the
controllers that put them together.
"""
from .compiled import CompiledQP, SolverError, QPResult
from .models import UnawareModel, LinearModel, EmbeddingModel, check_detectability
from .estimator import EKF
from .target import TargetOptimizer
from .dynamic import DynamicOptimizer
from .controllers import (StictionUnawareMPC, StictionInversionMPC, StictionEmbeddingMPC,
                          OffsetFreeMPC)
from .hybrid import HybridValveDynamics, ModeBranchAndBound

__all__ = ["CompiledQP", "SolverError", "QPResult", "UnawareModel", "LinearModel",
           "EmbeddingModel", "check_detectability", "EKF", "TargetOptimizer",
           "DynamicOptimizer", "StictionUnawareMPC", "StictionInversionMPC",
           "StictionEmbeddingMPC", "OffsetFreeMPC", "HybridValveDynamics",
           "ModeBranchAndBound"]
