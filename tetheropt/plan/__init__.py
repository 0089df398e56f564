"""Planning (issue 3): multiple-shooting transcription, the approach problem, Plan, verification."""

from .approach import approach, approach_direction, target_attitude
from .reel_in import ReelInStart, reel_in
from .result import OpenLoop, Plan, open_loop
from .solver import SolverSettings, load_solver
from .transcription import CACHE, MultipleShooting


def verify(plan, problem, controller=None, **kwargs):
    """Fly ``plan`` in the high-fidelity simulator; see :func:`tetheropt.plan.verification.verify`."""
    from .verification import verify as _verify

    return _verify(plan, problem, controller, **kwargs)


__all__ = ["CACHE", "MultipleShooting", "OpenLoop", "Plan", "ReelInStart", "SolverSettings", "approach",
           "approach_direction", "load_solver", "open_loop", "reel_in", "target_attitude", "verify"]
