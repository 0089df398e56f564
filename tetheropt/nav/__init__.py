"""Navigation: what the controller knows of the robots and the target, and what its thrusters deliver.

Composition, not simulator changes: the simulator stays the judge of physics; what a controller
sees and what its thrusters deliver are wrapped around it::

    controller -> nav.Sensed(ctl, sensor, actuator) -> sim.simulate(problem, wrapped)

``navigation.source`` picks the sensor (:class:`DisturbedCase`):

- "truth" — :class:`Truth`: the simulator's observation as is.
- "noise" — :class:`GaussianNav`: Gaussian errors on the robots' positions and velocities
  (``disturbances.nav_position_sigma_m``, ``nav_velocity_sigma_m_s``), white or first-order
  Gauss-Markov (``navigation.noise_correlation_s``).
- "ground", "ground+relative" — :class:`GroundNav` (``nav.ground``): the stations of
  ``[[stations]]`` (radar, optical, laser) measure the target and the robots in their passes, with
  noise, bias and latency; the onboard relative sensor measures robot -> target; a joint EKF
  (:class:`NavFilter`, ``nav.filter``; models in ``nav.measurements``) propagated on HCW with the
  robots' accelerometers gives the controller its estimates.

Also: :class:`ThrusterErrors` (noise, bias, misalignment), :func:`initial_dispersion` and
:func:`apply_initial_dispersion` (the robots' start-state errors); :class:`DisturbedCase` builds
them all from a problem, one seed, separate random streams, so open and closed loop fly the same
disturbed case.

Ground surveillance (imported on first use; skyfield and sgp4 load with them):
:class:`ReferenceOrbit` (``nav.orbits``: the problem's orbit in GCRS, SGP4 for a TLE, two-body
otherwise, and the LVLH <-> inertial transform of ``nav.frames``); :class:`Station` and
:func:`passes` (``nav.stations``); :func:`analyse` (``nav.analysis``: the accuracy before and along
a planned approach, what ``tetheropt nav`` prints).
"""

import importlib as _importlib

from .disturbances import (DisturbedCase, GaussianNav, Sensed, ThrusterErrors, Truth, apply_initial_dispersion,
                           initial_dispersion)

_LAZY = {"ReferenceOrbit": "orbits", "Station": "stations", "Pass": "stations", "passes": "stations",
         "topocentric": "stations", "GroundNav": "ground", "NavFilter": "filter", "Measurement": "measurements",
         "analyse": "analysis", "NavAnalysis": "analysis"}

__all__ = ["DisturbedCase", "GaussianNav", "Sensed", "ThrusterErrors", "Truth", "apply_initial_dispersion",
           "initial_dispersion", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
