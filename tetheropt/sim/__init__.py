"""High-fidelity simulator of tether, contact and target (paper §3), numba-compiled."""

from ._kernel_cache import drop_stale_kernels

drop_stale_kernels()  # before any kernel module loads its cache

from .model import SimModel, compile_model
from .simulator import Command, Observation, Simulator, restart, simulate
from .state import SimState, initial_state
from .trajectory import Trajectory

__all__ = ["Command", "Observation", "restart", "SimModel", "SimState", "Simulator", "Trajectory", "compile_model", "initial_state",
           "simulate"]
