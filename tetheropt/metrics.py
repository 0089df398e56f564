"""Capture metrics; the implementation lives in :mod:`tetheropt.sim.metrics`."""

from .sim.metrics import assess, closure_series, enclosure_series, held_series, relative_motion_series

__all__ = ["assess", "closure_series", "enclosure_series", "held_series", "relative_motion_series"]
