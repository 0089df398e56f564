"""tetheropt: plan, track and verify satellite capture by networks of tethered robots."""

from .errors import GeometryError, PlanFailed, ProblemError, SimulationDiverged, TetheroptError
from .problem import Problem, load_problem

__version__ = "0.1.0"

__all__ = ["GeometryError", "PlanFailed", "Problem", "ProblemError", "SimulationDiverged",
           "TetheroptError", "load_problem", "__version__"]
