"""CasADi model of formation + target relative motion (issue 3). See :mod:`.model`."""

from .model import PARAM_NAMES, FormationModel, TetherElement, quat_propagate_np, quat_to_matrix_np

__all__ = ["PARAM_NAMES", "FormationModel", "TetherElement", "quat_propagate_np", "quat_to_matrix_np"]
