"""Reference orbit, LVLH frame and Hill-Clohessy-Wiltshire relative motion.

Frame: LVLH of a circular orbit through the target's initial centre of mass;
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


def hcw_acceleration(r, v, n):
    """HCW gravity-gradient and Coriolis acceleration ``[3n²x + 2nẏ, −2nẋ, −n²z]`` (module
    docstring) of the position ``r`` and velocity ``v`` relative to the reference orbit. Written
    component by component, so that ``r, v, n`` may be floats, numpy arrays (leading axis: the
    component) or CasADi symbols; returns a list of three. The one definition of the law: the
    matrices below, the symbolic model and the planners use it, the simulator's numba kernels are
    tested against it."""
    return [3 * n * n * r[0] + 2 * n * v[1], -2 * n * v[0], -n * n * r[2]]


def quat_matrix_entries(q):
    """The rotation matrix body -> LVLH of a scalar-first unit quaternion ``q`` as nested lists
    ``[[R00, R01, R02], …]``, component by component, so that ``q`` may be floats, numpy arrays
    (leading axis: the component; any trailing shape) or CasADi symbols. The one definition of the
    attitude's matrix: :func:`quat_matrix` (numpy) and the symbolic models build on it, the
    simulator's numba kernel is tested against it."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def quat_matrix(q) -> np.ndarray:
    """Rotation matrices body -> LVLH of scalar-first unit quaternions ``q (..., 4)``: ``(..., 3, 3)``."""
    q = np.asarray(q, float)
    e = quat_matrix_entries(np.moveaxis(q, -1, 0))
    return np.moveaxis(np.array(e, float), (0, 1), (-2, -1))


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
    """Closed-form HCW state-transition matrix Φ(t) (6,6) for free drift (Clohessy & Wiltshire 1960);
    an array of times gives (..., 6, 6)."""
    if isinstance(t, (float, int)) or np.ndim(t) == 0:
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
    t = np.asarray(t, float)  # an array of times: the same entries, filled along the leading axes
    phi = np.zeros(t.shape + (6, 6))
    if n == 0.0:
        phi[..., range(6), range(6)] = 1.0
        phi[..., range(3), range(3, 6)] = t[..., None]
        return phi
    s, c = np.sin(n * t), np.cos(n * t)
    phi[..., 0, 0], phi[..., 0, 3], phi[..., 0, 4] = 4 - 3 * c, s / n, 2 * (1 - c) / n
    phi[..., 1, 0], phi[..., 1, 1], phi[..., 1, 3], phi[..., 1, 4] = (6 * (s - n * t), 1.0, -2 * (1 - c) / n,
                                                                      (4 * s - 3 * n * t) / n)
    phi[..., 2, 2], phi[..., 2, 5] = c, s / n
    phi[..., 3, 0], phi[..., 3, 3], phi[..., 3, 4] = 3 * n * s, c, 2 * s
    phi[..., 4, 0], phi[..., 4, 3], phi[..., 4, 4] = -6 * n * (1 - c), -2 * s, 4 * c - 3
    phi[..., 5, 2], phi[..., 5, 5] = -n * s, c
    return phi


def hcw_input_matrix(n: float, t: float) -> np.ndarray:
    """Closed-form ``Γ(t) = ∫₀ᵗ Φ(s) B ds`` (6,3): the state an acceleration ``a`` held constant over
    ``t`` adds to the HCW drift, ``x(t) = Φ(t) x(0) + Γ(t) a`` (the integral of :func:`hcw_stm`'s
    velocity columns)."""
    if n == 0.0:
        g = np.zeros((6, 3))
        g[0:3, :] = 0.5 * t * t * np.eye(3)
        g[3:6, :] = t * np.eye(3)
        return g
    nt = n * t
    s = np.sin(nt)
    one_c = 2.0 * np.sin(0.5 * nt) ** 2  # 1 − cos(nt) without cancellation
    if abs(nt) < 0.1:  # (t − sin(nt)/n)/n by its series (the difference cancels at small nt)
        u = nt * nt
        t_s = n * t**3 / 6.0 * (1.0 - u / 20.0 * (1.0 - u / 42.0 * (1.0 - u / 72.0)))
    else:
        t_s = (t - s / n) / n
    return np.array([
        [one_c / n**2, 2 * t_s, 0],
        [-2 * t_s, 4 * one_c / n**2 - 1.5 * t * t, 0],
        [0, 0, one_c / n**2],
        [s / n, 2 * one_c / n, 0],
        [-2 * one_c / n, 4 * s / n - 3 * t, 0],
        [0, 0, s / n],
    ])


# ---- the target's attitude: a torque-free rigid body seen from the rotating LVLH frame ----------
#
# The conventions of the simulator's target state: ``q`` rotates body -> LVLH (unit, scalar first);
# ``ω`` is the inertial angular velocity in body axes; the LVLH frame turns at ``n ẑ`` (orbit
# normal), so the rate relative to LVLH is ``ω_rel = ω − Rᵀ n ẑ`` (``R`` the rotation of ``q``). A
# problem's ``target.angular_velocity`` is ``ω_rel`` at t = 0, the state carries ``ω``.

ISOTROPY_RTOL = 1e-9  # an inertia within this (relative) of a multiple of the identity is isotropic


def is_isotropic(inertia, rtol: float = ISOTROPY_RTOL) -> bool:
    """Whether ``inertia`` (3, 3) is a multiple of the identity (a cube, a sphere): then ``I ω ∥ ω``
    for every ``ω``, and a torque-free body keeps its inertial rate in body axes."""
    J = np.asarray(inertia, float)
    s = float(np.trace(J)) / 3.0
    return s > 0.0 and float(np.abs(J - s * np.eye(3)).max()) <= rtol * s


def attitude_rates(q, w, inertia, inv_inertia, n):
    """Rates ``(q̇ (4), ω̇ (3))`` of a torque-free rigid body in the LVLH frame, which turns at
    ``n ẑ`` about the orbit normal: Euler's equations ``I ω̇ = −ω × I ω`` for the inertial angular
    velocity ``ω`` in body axes, and the kinematics ``q̇ = ½ q ⊗ (0, ω_rel)`` of the attitude
    ``q`` (body -> LVLH, scalar first) with ``ω_rel = ω − Rᵀ n ẑ`` (``R`` the rotation of ``q``).
    The simulator's target obeys the same law (its contact torque aside); ``n = 0`` gives the
    motion in inertial space. Written component by component, so that ``q, w, n`` may be floats,
    numpy arrays (leading axis: the component) or CasADi symbols; ``inertia, inv_inertia`` are
    (3, 3) numbers (body axes, any common scale). Returns two lists; for an isotropic inertia
    ``ω̇`` is exactly zero."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    # Rᵀ ẑ: the last row of R (a unit quaternion)
    z0, z1, z2 = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
    u0, u1, u2 = w[0] - n * z0, w[1] - n * z1, w[2] - n * z2
    dq = [0.5 * (-qx * u0 - qy * u1 - qz * u2), 0.5 * (qw * u0 + qy * u2 - qz * u1),
          0.5 * (qw * u1 - qx * u2 + qz * u0), 0.5 * (qw * u2 + qx * u1 - qy * u0)]
    J = np.asarray(inertia, float)
    if is_isotropic(J):
        return dq, [0.0 * w[0], 0.0 * w[1], 0.0 * w[2]]
    Ji = np.asarray(inv_inertia, float)
    L = [_dot3(J[i], w) for i in range(3)]
    g = [-(w[1] * L[2] - w[2] * L[1]), -(w[2] * L[0] - w[0] * L[2]), -(w[0] * L[1] - w[1] * L[0])]
    dw = [_dot3(Ji[i], g) for i in range(3)]
    return dq, dw


def _dot3(row, v):
    """``row · v`` with the zero entries of the numeric ``row`` left out (smaller symbolic graphs)."""
    out = 0.0
    for a in range(3):
        if row[a] != 0.0:
            out = out + float(row[a]) * v[a]
    return out


def _quat_mul(a, b) -> np.ndarray:
    """Hamilton product of scalar-first quaternions ``(..., 4)``."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    return np.concatenate([aw * bw - np.sum(av * bv, axis=-1, keepdims=True),
                           aw * bv + bw * av + np.cross(av, bv)], axis=-1)


def _lvlh_z(q) -> np.ndarray:
    """``Rᵀ ẑ``, the orbit normal in body axes, of unit quaternions ``(..., 4)`` (body -> LVLH)."""
    q = np.asarray(q, float)
    qw, qx, qy, qz = (q[..., i] for i in range(4))
    return np.stack([2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)], axis=-1)


def relative_rate(q, omega, n: float) -> np.ndarray:
    """Angular velocity relative to LVLH in body axes, ``ω − Rᵀ n ẑ`` (``q`` body -> LVLH, ``ω``
    inertial, body axes; ``(..., 4)``, ``(..., 3)``)."""
    return np.asarray(omega, float) - n * _lvlh_z(q)


def inertial_rate(q, omega_rel, n: float) -> np.ndarray:
    """Inertial angular velocity in body axes, ``ω_rel + Rᵀ n ẑ``: the inverse of :func:`relative_rate`."""
    return np.asarray(omega_rel, float) + n * _lvlh_z(q)


def lvlh_turn(n: float, t) -> np.ndarray:
    """``q_z(−n t)`` ``(..., 4)``: how the LVLH frame's own turn through ``n t`` about ``ẑ`` rotates
    every body at rest in inertial space, seen in LVLH (``q_LVLH(t) = q_z(−n t) ⊗ q_inertial(t)``,
    the inertial frame the one aligned with LVLH at ``t = 0``)."""
    a = -0.5 * n * np.asarray(t, float)
    z = np.zeros_like(a)
    return np.stack([np.cos(a), z, z, np.sin(a)], axis=-1)


def torque_free_attitude(q0, omega_rel0, inertia, n: float, t, rtol: float = 1e-12):
    """Attitude of a torque-free rigid body in the LVLH frame (:func:`attitude_rates`) at times
    ``t`` (s, >= 0, scalar or array, any order) from ``q0`` (body -> LVLH) and the LVLH-relative
    rate ``omega_rel0`` (rad/s, body axes; a problem's ``target.angular_velocity``) at ``t = 0``;
    ``inertia`` (3, 3) in body axes, any scale. Returns ``(q, omega)``: ``(..., 4)`` unit
    quaternions and ``(..., 3)`` the inertial angular velocity in body axes (the state of the
    simulator and of the planner's model).

    The body turns in inertial space as if there were no orbit, the LVLH frame turns under it:
    ``q(t) = q_z(−n t) ⊗ q_i(t)`` (:func:`lvlh_turn`), ``q_i`` the attitude in the inertial frame
    aligned with LVLH at ``t = 0``. While ``I ω ∥ ω`` (isotropic inertia, e.g. a cube, or a spin
    about a principal axis) ``ω`` is constant and ``q_i(t) = q0 ⊗ exp(ω t / 2)`` in closed form;
    otherwise scipy's DOP853 at ``rtol`` integrates Euler's equations and the kinematics of
    ``q_i`` (:func:`attitude_rates` with ``n = 0``)."""
    t_in = np.asarray(t, float)
    ts = np.atleast_1d(t_in).ravel()
    if np.any(ts < 0) or not np.all(np.isfinite(ts)):
        raise ValueError("torque_free_attitude: times must be finite and >= 0")
    q0 = np.asarray(q0, float)
    q0 = q0 / np.linalg.norm(q0)
    J = np.asarray(inertia, float)
    if J.shape != (3, 3):
        raise ValueError(f"torque_free_attitude: inertia must be (3, 3) (got {J.shape})")
    w0 = inertial_rate(q0, omega_rel0, n)
    Lw = J @ w0
    w_norm = float(np.linalg.norm(w0))
    if w_norm == 0.0 or is_isotropic(J) or np.linalg.norm(np.cross(w0, Lw)) <= 1e-12 * w_norm * np.linalg.norm(Lw):
        ang = w_norm * ts
        axis = w0 / w_norm if w_norm > 0.0 else np.zeros(3)
        body = np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * axis], axis=1)
        q_i = _quat_mul(np.broadcast_to(q0, (len(ts), 4)), body)
        w = np.tile(w0, (len(ts), 1))
    else:
        from scipy.integrate import solve_ivp

        Ji = np.linalg.inv(J)

        def rhs(_t, y):
            dq, dw = attitude_rates(y[:4], y[4:], J, Ji, 0.0)
            return np.array(dq + dw)

        order = np.argsort(ts)
        tu, inv = np.unique(ts[order], return_inverse=True)
        y0 = np.r_[q0, w0]
        if tu[-1] > 0:
            sol = solve_ivp(rhs, (0.0, tu[-1]), y0, method="DOP853", t_eval=tu, rtol=rtol,
                            atol=rtol * max(w_norm, 1e-3))
            if not sol.success:
                raise RuntimeError(f"torque_free_attitude: {sol.message}")
            Y = sol.y.T
        else:
            Y = y0[None, :]
        Y = Y[inv][np.argsort(order)]
        q_i, w = Y[:, :4], Y[:, 4:]
    q = _quat_mul(lvlh_turn(n, ts), q_i)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    shape = t_in.shape
    return q.reshape(shape + (4,)), w.reshape(shape + (3,))
