"""tetheropt: plan, track and verify satellite capture by networks of tethered robots.

    import tetheropt
    problem = tetheropt.load_problem("paper_capture", {"target.mass_kg": 300})
    traj = tetheropt.simulate(problem)
    print(tetheropt.assess(traj))

One import gives every entry point: the subpackages (``tetheropt.plan``, ``.mpc``, ``.study``,
``.nav``, ``.sim``, ``.symbolic``, ``.viz``, ``.validation``, ...) and the main classes
(:class:`Problem`, :class:`~tetheropt.plan.Plan`, :class:`~tetheropt.sim.Trajectory`, the error
classes) load on first use, so ``import tetheropt`` itself stays fast.
"""

import importlib as _importlib
from typing import TYPE_CHECKING as _TYPE_CHECKING

from .errors import GeometryError, PlanFailed, ProblemError, SimulationDiverged, TetheroptError

__version__ = "0.1.0"

# Subpackages and modules, imported on first attribute access (PEP 562).
_SUBMODULES = ("aero", "capture", "cli", "errors", "geometry", "materials", "metrics", "mpc", "nav", "orbit", "plan",
              "problem", "resources", "sim", "study", "symbolic", "topology", "validation", "viz")

# Public names of the top level defined in a submodule: name -> module.
_LAZY = {
    "Problem": "problem",
    "load_problem": "problem",
    "Plan": "plan",
    "Trajectory": "sim",
    "SettingsError": "mpc",
    "PlanMismatch": "mpc",
    "StudyError": "study",
}

if _TYPE_CHECKING:  # what the lazy names are, for type checkers and editors
    from . import aero, capture, cli, geometry, materials, metrics, mpc, nav, orbit, plan  # noqa: F401
    from . import problem, resources  # noqa: F401
    from . import sim, study, symbolic, topology, validation, viz  # noqa: F401
    from .mpc import PlanMismatch, SettingsError
    from .plan import Plan
    from .problem import Problem, load_problem
    from .sim import Trajectory
    from .study import StudyError


def simulate(problem, controller=None, progress=None):
    """Simulate ``problem`` in the high-fidelity simulator (see :func:`tetheropt.sim.simulate`)."""
    from .sim import simulate as _simulate

    return _simulate(problem, controller, progress=progress)


def assess(trajectory) -> dict:
    """Capture metrics of a trajectory (see :mod:`tetheropt.sim.metrics`)."""
    from .sim.metrics import assess as _assess

    return _assess(trajectory)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({n for n in globals() if not n.startswith("_") or n.startswith("__")} | set(_LAZY) | set(_SUBMODULES))


__all__ = ["GeometryError", "Plan", "PlanFailed", "PlanMismatch", "Problem", "ProblemError", "SettingsError",
           "SimulationDiverged", "StudyError", "TetheroptError", "Trajectory", "__version__", "assess",
           "load_problem", "simulate"]  # the subpackages load on access (dir() lists them), not by a star import
