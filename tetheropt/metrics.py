"""Capture metrics; the implementation lives in :mod:`tetheropt.sim.metrics`."""

from .sim.metrics import assess, enclosure_series, held_series

__all__ = ["assess", "enclosure_series", "held_series"]
