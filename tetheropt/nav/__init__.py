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

Ground surveillance geometry (imported on first use; skyfield and sgp4 load with them):

- :class:`ReferenceOrbit` (``nav.orbits``): the problem's orbit in GCRS over the simulated time
  ``t_s`` (SGP4 for a TLE, two-body Kepler for elements and the circular ``altitude_km`` orbit),
  and the LVLH <-> inertial transform along it (``nav.frames``).
- :class:`Station` (``nav.stations``): a ``[[stations]]`` entry's GCRS position, velocity and
  East-North-Up axes; :func:`topocentric` range, azimuth and elevation; :func:`passes`
  (:class:`Pass`) above each station's elevation mask.
"""

import importlib as _importlib

from .disturbances import (DisturbedCase, GaussianNav, Sensed, ThrusterErrors, Truth, apply_initial_dispersion,
                           initial_dispersion)

_LAZY = {"ReferenceOrbit": "orbits", "Station": "stations", "Pass": "stations", "passes": "stations",
         "topocentric": "stations"}

__all__ = ["DisturbedCase", "GaussianNav", "Sensed", "ThrusterErrors", "Truth", "apply_initial_dispersion",
           "initial_dispersion", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
