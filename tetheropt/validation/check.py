"""The verification record: :class:`Check` (one measured number next to its reference and
tolerance) and the small measurements several cases share."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Check", "make_check", "crossing", "contact_note"]


@dataclass(frozen=True)
class Check:
    """One verification: ``passed`` iff |measured − expected| ≤ tolerance (same unit)."""

    name: str
    law: str  # the physical law checked and its reference, in words
    measured: float
    expected: float
    tolerance: float
    unit: str
    passed: bool
    note: str = ""  # extra numbers worth reading (reference values, other errors)

    @property
    def error(self) -> float:
        return abs(self.measured - self.expected)


def make_check(name, law, measured, expected, tolerance, unit, note="", extra_ok=True) -> Check:
    measured, expected, tolerance = float(measured), float(expected), float(tolerance)
    ok = bool(math.isfinite(measured) and abs(measured - expected) <= tolerance and extra_ok)
    return Check(name, law, measured, expected, tolerance, unit, ok, note)


def crossing(t: np.ndarray, f: np.ndarray, start: int = 0) -> float:
    """First time after index ``start`` where ``f`` changes sign (+ to ≤ 0), linearly interpolated."""
    for k in range(max(start, 1), len(f)):
        if f[k - 1] > 0.0 >= f[k]:
            return float(t[k - 1] + (t[k] - t[k - 1]) * f[k - 1] / (f[k - 1] - f[k]))
    return math.nan


def contact_note(traj) -> str:
    e = traj.energy
    return (f"{int(traj.contact_count.max())} contacts at once, peak normal force "
            f"{traj.peak_contact_force.max():.3g} N, friction dissipated {e['dissipated_friction'][-1]:.3g} J")
