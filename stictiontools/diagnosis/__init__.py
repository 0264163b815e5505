"""Stiction diagnosis from routine loop data: read a record, detect oscillation and
stiction, quantify He's fS and fD (4) by Hammerstein identification.

>>> from stictiontools.diagnosis import simulate_loop, diagnose
>>> diagnose(simulate_loop(40.0, 4.0, fs=0.0, fd=0.0, seed=3)).stiction
False
"""
from .records import (LoopRecord, read_csv, write_csv, read_isdb, loop_files,
                      MIN_SAMPLES, GAP_STEPS)
from .oscillation import Oscillation, detect_oscillation, acf
from .detection import horch_index, curve_fit_index
from .hammerstein_id import HammersteinFit, fit_hammerstein, he_positions
from .verdict import (Diagnosis, diagnose, features, WEIGHTS, WEAK_IMPROVEMENT,
                      EVIDENCE_ALONE)
from .simloops import simulate_loop, random_loops, disturbed_loops, within_tolerance

__all__ = ["LoopRecord", "read_csv", "write_csv", "read_isdb", "loop_files",
           "MIN_SAMPLES", "GAP_STEPS", "Oscillation", "detect_oscillation", "acf",
           "horch_index", "curve_fit_index", "HammersteinFit", "fit_hammerstein",
           "he_positions", "Diagnosis", "diagnose", "features", "WEIGHTS",
           "WEAK_IMPROVEMENT", "EVIDENCE_ALONE", "simulate_loop", "random_loops",
           "disturbed_loops", "within_tolerance"]
