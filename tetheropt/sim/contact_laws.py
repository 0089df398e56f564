"""Hysteresis damping of the Hertz contact law (paper eqs. 4, 7, 8) and its calibration.

All three laws share the form of eqs. 4 and 7,

    f_N = K δ^n (1 + χ δ̇ / δ̇⁻),        f_N ≥ 0,

with δ̇⁻ the penetration speed at the start of the contact episode (eq. 8) and a dimensionless
factor χ that depends on the requested restitution e:

* ``lankarani-nikravesh`` (eq. 8):  χ = 3 (1 − e²) / 4      — accurate only for e near 1;
* ``flores`` (Flores et al. 2011):   χ = 8 (1 − e) / (5 e)   — good over most of the range;
* ``calibrated``: χ solved once per (e, n) so that the rebound reproduces e exactly.

Scaling δ by its peak and t by the contact time shows that the restitution of this law depends on
χ and n only (not on K, the masses or the impact speed), so one calibration serves every contact.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

DAMPING_LAWS = ("lankarani-nikravesh", "flores", "calibrated")


def restitution_of(chi: float, exponent: float) -> float:
    """Coefficient of restitution that the law with factor ``chi`` yields (unit mass, K, δ̇⁻).

    Integrates ``δ̈ = −δ^n (1 + χ δ̇)⁺`` from δ = 0, δ̇ = 1 until the body leaves (δ = 0) or
    sticks (the clamped force vanishes while δ̇ ≤ 0, δ > 0: then e = 0)."""

    def rhs(_t, y):
        d, v = y
        f = max(d, 0.0) ** exponent * (1.0 + chi * v)
        return [v, -max(f, 0.0)]

    def leave(_t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 200.0), [0.0, 1.0], events=leave, rtol=1e-10, atol=1e-12,
                    max_step=0.01, first_step=1e-6)
    if sol.t_events[0].size:
        return float(-sol.y_events[0][0][1])
    return 0.0


@lru_cache(maxsize=64)
def _calibrated_chi(e: float, exponent: float) -> float:
    if e >= 1.0:
        return 0.0
    # restitution falls monotonically with chi; bracket then solve
    hi = 1.0
    while restitution_of(hi, exponent) > e:
        hi *= 4.0
        if hi > 1e6:
            raise ValueError(f"cannot calibrate the damping law for restitution {e}")
    return float(brentq(lambda c: restitution_of(c, exponent) - e, 0.0, hi, xtol=1e-12, rtol=1e-10))


def hysteresis_factor(law: str, restitution: float, exponent: float = 1.5) -> float:
    """χ of ``μ = χ K / δ̇⁻`` for ``law`` at restitution ``e`` (eq. 8 and its successors)."""
    e = float(restitution)
    if law == "lankarani-nikravesh":
        return 3.0 * (1.0 - e * e) / 4.0
    if law == "flores":
        return 8.0 * (1.0 - e) / (5.0 * e)
    if law == "calibrated":
        return _calibrated_chi(e, float(exponent))
    raise ValueError(f"unknown damping law {law!r} (allowed: {', '.join(DAMPING_LAWS)})")


def hertz_stiffness(radius_i_m: float, youngs_i_pa: float, poisson_i: float,
                    radius_j_m: float, youngs_j_pa: float, poisson_j: float) -> float:
    """K of eqs. 5-6 for two spheres (``radius_j_m = inf`` for a flat face), N/m^1.5."""
    h_i = (1.0 - poisson_i**2) / (np.pi * youngs_i_pa)
    h_j = (1.0 - poisson_j**2) / (np.pi * youngs_j_pa)
    r_eff = radius_i_m if np.isinf(radius_j_m) else radius_i_m * radius_j_m / (radius_i_m + radius_j_m)
    return float(4.0 / (3.0 * np.pi * (h_i + h_j)) * np.sqrt(r_eff))
