"""Reference orbit, LVLH frame and Hill-Clohessy-Wiltshire relative motion.

Frame (DESIGN.md): LVLH of a circular orbit through the target's initial centre of mass;
x radial (away from Earth), y along-track, z orbit normal. HCW:
``ẍ = 3n²x + 2nẏ + fx/m,  ÿ = −2nẋ + fy/m,  z̈ = −n²z + fz/m``.
"""

from __future__ import annotations

import numpy as np

MU_EARTH_M3_S2 = 3.986004418e14
R_EARTH_M = 6378137.0
GEO_ALTITUDE_KM = 35786.0

# Exponential atmosphere (Vallado, Fundamentals of Astrodynamics, table 8-4):
# base altitude km, nominal density kg/m^3, scale height km.
_ATMOSPHERE = np.array([
    (0, 1.225, 7.249), (25, 3.899e-2, 6.349), (30, 1.774e-2, 6.682), (40, 3.972e-3, 7.554),
    (50, 1.057e-3, 8.382), (60, 3.206e-4, 7.714), (70, 8.770e-5, 6.549), (80, 1.905e-5, 5.799),
    (90, 3.396e-6, 5.382), (100, 5.297e-7, 5.877), (110, 9.661e-8, 7.263), (120, 2.438e-8, 9.473),
    (130, 8.484e-9, 12.636), (140, 3.845e-9, 16.149), (150, 2.070e-9, 22.523),
    (180, 5.464e-10, 29.740), (200, 2.789e-10, 37.105), (250, 7.248e-11, 45.546),
    (300, 2.418e-11, 53.628), (350, 9.518e-12, 53.298), (400, 3.725e-12, 58.515),
    (450, 1.585e-12, 60.828), (500, 6.967e-13, 63.822), (600, 1.454e-13, 71.835),
    (700, 3.614e-14, 88.667), (800, 1.170e-14, 124.64), (900, 5.245e-15, 181.05),
    (1000, 3.019e-15, 268.00),
])
_ATMOSPHERE_TOP_KM = 2000.0  # above this the model returns zero (GEO: no drag)


def mean_motion_rad_s(altitude_m: float) -> float:
    """Mean motion n = sqrt(μ / a³) of the circular reference orbit."""
    a = R_EARTH_M + altitude_m
    return float(np.sqrt(MU_EARTH_M3_S2 / a**3))


def orbital_speed_m_s(altitude_m: float) -> float:
    """Circular orbital speed sqrt(μ / a); the air flows past the target at about −this along y."""
    return float(np.sqrt(MU_EARTH_M3_S2 / (R_EARTH_M + altitude_m)))


def atmosphere_density_kg_m3(altitude_m: float) -> float:
    """Exponential atmosphere ρ = ρ0 exp(−(h − h0)/H), piecewise by altitude band (Vallado)."""
    h_km = altitude_m / 1e3
    if h_km < 0:
        raise ValueError(f"altitude must be >= 0 km (got {h_km})")
    if h_km > _ATMOSPHERE_TOP_KM:
        return 0.0
    i = int(np.searchsorted(_ATMOSPHERE[:, 0], h_km, side="right") - 1)
    h0, rho0, scale = _ATMOSPHERE[i]
    return float(rho0 * np.exp(-(h_km - h0) / scale))


def hcw_matrices(n: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous HCW state-space ``(A (6,6), B (6,3))`` for state [r, v] and input f/m."""
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    A[3, 0] = 3 * n * n
    A[3, 4] = 2 * n
    A[4, 3] = -2 * n
    A[5, 2] = -n * n
    B = np.zeros((6, 3))
    B[3:6, :] = np.eye(3)
    return A, B


def hcw_stm(n: float, t: float) -> np.ndarray:
    """Closed-form HCW state-transition matrix Φ(t) (6,6) for free drift (Clohessy & Wiltshire 1960)."""
    if n == 0.0:
        phi = np.eye(6)
        phi[0:3, 3:6] = t * np.eye(3)
        return phi
    s, c = np.sin(n * t), np.cos(n * t)
    return np.array([
        [4 - 3 * c, 0, 0, s / n, 2 * (1 - c) / n, 0],
        [6 * (s - n * t), 1, 0, -2 * (1 - c) / n, (4 * s - 3 * n * t) / n, 0],
        [0, 0, c, 0, 0, s / n],
        [3 * n * s, 0, 0, c, 2 * s, 0],
        [-6 * n * (1 - c), 0, 0, -2 * s, 4 * c - 3, 0],
        [0, 0, -n * s, 0, 0, c],
    ])
