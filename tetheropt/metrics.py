"""Capture metrics; the implementation lives in :mod:`tetheropt.sim.metrics`."""

from .sim.metrics import assess, closure_series, enclosure_series, held_series, relative_motion_series
from .sim.tangle import linking_number, tangle_series, tether_loops, winding_about_line

__all__ = ["assess", "closure_series", "enclosure_series", "held_series", "linking_number", "relative_motion_series",
           "tangle_series", "tether_loops", "winding_about_line"]
