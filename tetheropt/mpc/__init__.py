"""Tracking (issue 4): the OSQP LTV-MPC tracker and MPC-in-the-loop flights.

- :class:`Tracker` — ``Tracker(problem, plan, settings="solvers/osqp_mpc.toml")``, a controller
  ``tracker(t, observation) -> thrust (robots, 3)`` (see :mod:`.tracker` for the QP).
- :func:`fly` — fly a plan in the simulator with the problem's ``[disturbances]`` (nav errors,
  thruster errors, initial dispersion) under the tracker or open loop; reports the same miss and
  capture metrics as :func:`tetheropt.plan.verify`.
- :func:`load_settings`, :class:`MPCSettings`, :class:`PlanMismatch`, :func:`check_plan`.
"""

from .flight import fly
from .settings import MPCSettings, SettingsError, load_settings
from .tracker import PlanMismatch, Tracker, check_plan

__all__ = ["MPCSettings", "PlanMismatch", "SettingsError", "Tracker", "check_plan", "fly", "load_settings"]
