"""Offset-free MPC of Section 3.2 (Figure 10): one module per box.

models (9)-(11), estimator (12)-(13), target (14)-(16) and (22), dynamic (17)-(19) and
(25), hybrid valve modes (5), warm starts (20)-(24), and the controllers that put them
together.
"""
from .errors import SolverError, TargetError, Unfinished
from .status import Status, StepStatus
from .compiled import CompiledQP, QPResult
from .models import UnawareModel, LinearModel, EmbeddingModel, check_detectability
from .estimator import EKF, EstimatorState
from .target import TargetOptimizer, TargetResult, rest_target
from .dynamic import DynamicOptimizer, PlanResult
from .hybrid import HybridValveDynamics, ModeBranchAndBound
from .controllers import (OffsetFreeMPC, StictionUnawareMPC, StictionInversionMPC,
                          StepInfo, ControllerState)
from .embedding import StictionEmbeddingMPC, PureWarmStartMPC
from .block import mpc_block

__all__ = ["SolverError", "TargetError", "Unfinished", "Status", "StepStatus",
           "CompiledQP", "QPResult", "UnawareModel", "LinearModel", "EmbeddingModel",
           "check_detectability", "EKF", "EstimatorState", "TargetOptimizer",
           "TargetResult", "rest_target", "DynamicOptimizer", "PlanResult",
           "HybridValveDynamics", "ModeBranchAndBound", "OffsetFreeMPC",
           "StictionUnawareMPC", "StictionInversionMPC", "StictionEmbeddingMPC",
           "PureWarmStartMPC", "StepInfo", "ControllerState", "mpc_block"]
