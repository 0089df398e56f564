"""CasADi model of formation + target relative motion, for the planner. See :mod:`.model`."""

from .model import P_TENSION, PARAM_NAMES, FormationModel, TetherElement, drag_constants, target_inertia

__all__ = ["P_TENSION", "PARAM_NAMES", "FormationModel", "TetherElement", "drag_constants", "target_inertia"]
