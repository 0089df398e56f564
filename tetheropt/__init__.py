"""tetheropt: plan, track and verify satellite capture by networks of tethered robots.

    import tetheropt
    problem = tetheropt.load_problem("problems/paper_capture.toml", {"target.mass_kg": 300})
    traj = tetheropt.simulate(problem)
    print(tetheropt.assess(traj))
"""

from .errors import GeometryError, PlanFailed, ProblemError, SimulationDiverged, TetheroptError
from .problem import Problem, load_problem

__version__ = "0.1.0"


def simulate(problem, controller=None, progress=None):
    """Simulate ``problem`` in the high-fidelity simulator (see :func:`tetheropt.sim.simulate`)."""
    from .sim import simulate as _simulate

    return _simulate(problem, controller, progress=progress)


def assess(trajectory) -> dict:
    """Capture metrics of a trajectory (see :mod:`tetheropt.sim.metrics`)."""
    from .sim.metrics import assess as _assess

    return _assess(trajectory)


__all__ = ["GeometryError", "PlanFailed", "Problem", "ProblemError", "SimulationDiverged", "TetheroptError",
           "__version__", "assess", "load_problem", "simulate"]
