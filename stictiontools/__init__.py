"""stictiontools: model predictive control of multivariable processes with sticky valves.

A python-control-style toolbox implementing Bacci di Capaci, Vaccari and Pannocchia,
"Model predictive control design for multivariable processes in the presence of valve
stiction": valve laws (4)-(8), process models (26)-(27), python-control blocks for
plant (3), linearization (28), and the offset-free MPCs of Section 3.
"""
from .valves import (HeStiction, HeStandardStiction, StenmanStiction, KanoStiction,
                     ValveParams, STICK, SLIP_UP, SLIP_DOWN)
from .processes import (QuadrupleTank, QuadrupleTankParams, RK4Process, LinearProcess,
                        IOSystemProcess, as_process, third_order_plant, PRESETS)
from .blocks import ValveBlock, valve, hammerstein, HammersteinPlant, HammersteinSystem
from .linearize import (OperatingPoint, operating_point, linearize, linearize_plant,
                        plant_jacobians)
from .simulate import (simulate_open_loop, closed_loop, OpenLoopResponse,
                       ClosedLoopResponse)
from .mpc import (StictionUnawareMPC, StictionInversionMPC, StictionEmbeddingMPC,
                  Status)

__version__ = "0.2.0"

__all__ = ["HeStiction", "HeStandardStiction", "StenmanStiction", "KanoStiction",
           "ValveParams", "STICK", "SLIP_UP", "SLIP_DOWN", "QuadrupleTank",
           "QuadrupleTankParams", "RK4Process", "LinearProcess", "IOSystemProcess",
           "as_process", "third_order_plant", "PRESETS", "ValveBlock", "valve",
           "hammerstein", "HammersteinPlant", "HammersteinSystem", "OperatingPoint",
           "operating_point", "linearize", "linearize_plant", "plant_jacobians",
           "simulate_open_loop", "closed_loop", "OpenLoopResponse", "ClosedLoopResponse",
           "StictionUnawareMPC", "StictionInversionMPC", "StictionEmbeddingMPC", "Status"]
