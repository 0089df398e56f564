"""Planning: multiple-shooting transcription, the approach, reel-in and crawl problems, Plan, verification."""

from .approach import approach
from .crawl import CrawlMove, CrawlPlan, crawl
from .place import PlacementStart, place
from .reel_in import ReelInStart, reel_in
from .result import OpenLoop, Plan, open_loop
from .solver import SolverSettings, load_solver
from .target import approach_direction, target_attitude
from .transcription import CACHE, MultipleShooting


def verify(plan, problem, controller=None, **kwargs):
    """Fly ``plan`` in the high-fidelity simulator; see :func:`tetheropt.plan.verification.verify`."""
    from .verification import verify as _verify

    return _verify(plan, problem, controller, **kwargs)


def fly_plan(plan, problem, controller=None, **kwargs):
    """Fly ``plan`` in the high-fidelity simulator under ``controller`` -> ``(metrics, trajectory)``;
    see :func:`tetheropt.plan.verification.fly_plan`."""
    from .verification import fly_plan as _fly_plan

    return _fly_plan(plan, problem, controller, **kwargs)


__all__ = ["CACHE", "CrawlMove", "CrawlPlan", "MultipleShooting", "OpenLoop", "Plan", "PlacementStart", "ReelInStart",
           "SolverSettings", "approach", "approach_direction", "crawl", "fly_plan", "load_solver", "open_loop", "place",
           "reel_in", "target_attitude", "verify"]
