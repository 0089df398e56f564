"""Sensing and actuation errors between a controller and the simulator.

Composition, not simulator changes: the simulator stays the judge of physics; what a controller
sees and what its thrusters deliver are wrapped around it::

    controller -> nav.Sensed(ctl, sensor) -> nav.Actuated(..., actuator) -> sim.simulate(problem, wrapped)

- :class:`Truth`: the simulator's observation as is.
- :class:`GaussianNav`: Gaussian errors on the robots' positions and velocities
  (``disturbances.nav_position_sigma_m``, ``nav_velocity_sigma_m_s``), redrawn at every call.
- :class:`ThrusterErrors`: relative thrust noise (redrawn every control step), a ± scale bias per
  robot and a misalignment rotation per robot (both drawn once).
- :func:`initial_dispersion`: the robots' start-state errors, and :func:`apply_initial_dispersion`
  to a simulator's state.
- :class:`DisturbedCase`: all of the above from a problem's ``[disturbances]`` section, one seed,
  separate random streams, so open and closed loop fly the same disturbed case.
"""

from .disturbances import (DisturbedCase, GaussianNav, Sensed, ThrusterErrors, Truth, apply_initial_dispersion,
                           initial_dispersion)

__all__ = ["DisturbedCase", "GaussianNav", "Sensed", "ThrusterErrors", "Truth", "apply_initial_dispersion",
           "initial_dispersion"]
