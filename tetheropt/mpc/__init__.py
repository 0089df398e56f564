"""Tracking: the OSQP LTV-MPC tracker and disturbed flights.

- :class:`Tracker` — ``Tracker(problem, plan, settings="solvers/osqp_mpc.toml")``, a controller
  ``tracker(t, observation) -> thrust (robots, 3)`` (see :mod:`.tracker` for the QP).
- :func:`fly` — fly a plan in the simulator with the problem's ``[disturbances]`` (nav errors,
  thruster errors, initial dispersion) under the tracker or open loop, through
  :func:`tetheropt.plan.verification.fly_plan`: the same miss and capture metrics as
  :func:`tetheropt.plan.verify`; a reel-in plan from its ``start=`` (:func:`fly_reel_in`: the
  tracker then commands thrust, reel rates and grippers).
- :func:`load_settings`, :class:`MPCSettings`, :class:`PlanMismatch`, :func:`check_plan`.
"""

from .flight import Flight, fly, fly_reel_in, tracking_error
from .plan_check import PlanMismatch, check_plan
from .settings import MPCSettings, SettingsError, load_settings
from .tracker import Tracker

__all__ = ["Flight", "MPCSettings", "PlanMismatch", "SettingsError", "Tracker", "check_plan", "fly", "fly_reel_in",
           "load_settings", "tracking_error"]
