"""Measurement models of ground navigation: what a ground station (radar, optical, laser) or the
onboard relative sensor reports about one object, as a function of that object's LVLH state.

Every model is a pure function of the object's LVLH state ``x = [p, w]`` (6,) (position and
velocity relative to the reference orbit, LVLH axes; ``tetheropt.nav.frames``) and the
:class:`Geometry` at the measurement's own time, and returns ``(z, H)`` with ``H = ∂z/∂x``
analytic. Chain rule through the frames: the object's inertial position and velocity are
``r = r_ref + C p`` and ``v = v_ref + C (w + ω × p)``, so ``∂r/∂p = C``, ``∂v/∂p = C [ω]×``,
``∂v/∂w = C`` (``∂r/∂w = 0``).

Station quantities (GCRS): line of sight ``ρ = r − r_station``, its rate ``ρ̇ = v − v_station``
(the station's inertial velocity, Earth's rotation included), topocentric components
``(e, n, u) = enuᵀ ρ``, horizontal distance ``h = √(e² + n²)``:

- ``radar``: ``[range_m, azimuth_rad, elevation_rad, range_rate_m_s]``;
- ``optical``: ``[azimuth_rad, elevation_rad]``;
- ``laser``: ``[range_m]``;
- ``relative`` (onboard, robot -> target, LVLH axes): ``d = p_target − p_robot``,
  ``[range_m, azimuth_rad, elevation_rad]`` with azimuth ``atan2(d_y, d_x)`` in the orbit plane
  (from radial toward along-track) and elevation ``atan2(d_z, √(d_x² + d_y²))`` toward the orbit
  normal; ``H`` (3, 12) over ``[x_robot, x_target]``.

Angles: azimuth ``atan2(e, n)`` from north toward east, in ``(−π, π]``; elevation
``atan2(u, h)`` in ``[−π/2, π/2]``. Angle residuals are wrapped to ``(−π, π]``
(:func:`residual`).

Singularities. The azimuth's gradient has norm ``1/h`` (it is ``(n ê − e n̂)/h²`` in ENU): it
grows without bound toward the zenith (station) or the orbit normal (relative sensor), and so
does its curvature (``~1/h²``). Exactly at ``h = 0`` the models return azimuth 0 with a zero row
of ``H``, and elevation ``±π/2`` with a zero row (a cone point: it falls off in every horizontal
direction). Close to it, the linearisation is poor over the state's error ellipsoid: the
filter (``tetheropt.nav.filter``) leaves the azimuth out of an update when its second-order term
over the position uncertainty, ``½ σ_p² |∂az/∂p|²`` (``σ_p² = trace`` of the position
covariance; for the relative sensor, of the relative position, after the iterations when the
update is iterated), exceeds :data:`AZ_CURVATURE_FRACTION` of the azimuth's σ. The elevation's
curvature near the zenith is ``~1/(ρ h)``, smaller by ``h/ρ``: it stays in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from .frames import lvlh_basis

KINDS = ("radar", "optical", "laser", "relative")
SIZES = {"radar": 4, "optical": 2, "laser": 1, "relative": 3}
ANGLES = {"radar": (1, 2), "optical": (0, 1), "laser": (), "relative": (1, 2)}  # components that are angles
AZIMUTH = {"radar": 1, "optical": 0, "relative": 1}  # the azimuth component of each kind that has one
AZ_CURVATURE_FRACTION = 0.1  # the filter drops an azimuth whose curvature term over σ_p exceeds this × its σ


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class Geometry:
    """The frames at one measurement's time, all GCRS (m, m/s): the reference orbit's state
    ``r_ref, v_ref`` (3,), the station's position and inertial velocity ``r_station, v_station``
    (3,) and ``enu`` (3, 3), whose columns are the station's east, north and up. The relative
    sensor needs none of it (``None``). Derived once: ``C``, ``omega`` (``frames.lvlh_basis``,
    unless given),
    ``C_omega = C [ω]×`` and ``packed`` (33,) ``[r_ref − r_station, v_ref − v_station, C, C_omega,
    enu]`` (row-major) for the compiled station models."""

    r_ref: np.ndarray
    v_ref: np.ndarray
    r_station: np.ndarray | None = None
    v_station: np.ndarray | None = None
    enu: np.ndarray | None = None
    C: np.ndarray | None = field(default=None, repr=False, compare=False)
    omega: np.ndarray | None = field(default=None, repr=False, compare=False)
    C_omega: np.ndarray = field(init=False, repr=False, compare=False)
    packed: np.ndarray | None = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("r_ref", "v_ref", "r_station", "v_station", "enu"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, np.asarray(v, float))
        if self.C is None or self.omega is None:
            C, omega = lvlh_basis(self.r_ref, self.v_ref)
        else:
            C, omega = np.asarray(self.C, float), np.asarray(self.omega, float)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "C_omega", C @ _skew(omega))
        packed = None
        if self.r_station is not None:
            packed = np.concatenate([self.r_ref - self.r_station, self.v_ref - self.v_station, C.ravel(),
                                     self.C_omega.ravel(), self.enu.ravel()])
        object.__setattr__(self, "packed", packed)


@dataclass(frozen=True)
class Measurement:
    """One measurement as it arrives: taken at ``t_s``, delivered at ``arrival_s`` (``t_s`` plus
    the latency), of ``kind`` (:data:`KINDS`) by ``station`` (index or name; ``None`` for the
    relative sensor) of object ``obj`` (0 = target, 1..R = robots; for ``relative`` the robot
    carrying the sensor, which looks at the target). ``z`` and ``sigma`` (per component, units
    of ``z``) as in the module docstring; ``geometry`` at ``t_s``."""

    t_s: float
    arrival_s: float
    kind: str
    station: int | str | None
    obj: int
    z: np.ndarray
    sigma: np.ndarray
    geometry: Geometry | None = None


def wrap_angle(a):
    """Angles ``a`` (rad) wrapped to ``(−π, π]``."""
    return math.pi - np.mod(math.pi - np.asarray(a, float), 2.0 * math.pi)


def residual(kind: str, z: np.ndarray, z_pred: np.ndarray) -> np.ndarray:
    """``z − z_pred`` with the angle components wrapped to ``(−π, π]``."""
    y = np.asarray(z, float) - np.asarray(z_pred, float)
    for i in ANGLES[kind]:
        y[i] = math.pi - (math.pi - y[i]) % (2.0 * math.pi)
    return y


def _angles(a: float, b: float, u: float):
    """Azimuth ``atan2(a, b)`` (from ``b`` toward ``a``) and elevation ``atan2(u, √(a² + b²))`` of
    the vector with horizontal components ``(a, b)`` and vertical ``u``, and their gradients (3,)
    with respect to ``(a, b, u)``; at ``h = 0``: azimuth 0, zero gradients (module docstring)."""
    h2 = a * a + b * b
    h = math.sqrt(h2)
    r2 = h2 + u * u
    el = math.atan2(u, h)
    if h == 0.0:
        return 0.0, el, np.zeros(3), np.zeros(3)
    az = math.atan2(a, b)
    d_az = np.array([b / h2, -a / h2, 0.0])
    k = -u / (h * r2)
    d_el = np.array([k * a, k * b, h / r2])
    return az, el, d_az, d_el


@numba.njit(cache=True)
def _station_kernel(x, geo, want_range, want_angles, want_rate, z, H):  # pragma: no cover - compiled
    """``z`` and ``H`` (filled in place, rows in the order range, azimuth, elevation, range rate,
    those wanted) of LVLH state ``x`` with the packed geometry ``geo`` (:attr:`Geometry.packed`)."""
    rho = np.empty(3)
    rd = np.empty(3)
    for i in range(3):
        s = geo[i]
        t = geo[3 + i]
        for j in range(3):
            s += geo[6 + 3 * i + j] * x[j]
            t += geo[6 + 3 * i + j] * x[3 + j] + geo[15 + 3 * i + j] * x[j]
        rho[i] = s
        rd[i] = t
    rng = math.sqrt(rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2])
    los = rho / rng
    m = z.shape[0]
    g_rho = np.zeros((m, 3))  # ∂z/∂ρ
    g_rd = np.zeros((m, 3))  # ∂z/∂ρ̇
    row = 0
    if want_range:
        z[row] = rng
        g_rho[row] = los
        row += 1
    if want_angles:
        loc = np.zeros(3)  # (e, n, u) = enuᵀ ρ
        for k in range(3):
            for i in range(3):
                loc[k] += geo[24 + 3 * i + k] * rho[i]
        e, nn, u = loc[0], loc[1], loc[2]
        h2 = e * e + nn * nn
        h = math.sqrt(h2)
        r2 = h2 + u * u
        z[row + 1] = math.atan2(u, h)
        if h == 0.0:
            z[row] = 0.0
        else:
            z[row] = math.atan2(e, nn)
            ka = -u / (h * r2)
            for i in range(3):  # enu (gradient in ENU)
                g_rho[row, i] = (geo[24 + 3 * i] * nn - geo[24 + 3 * i + 1] * e) / h2
                g_rho[row + 1, i] = (geo[24 + 3 * i] * e + geo[24 + 3 * i + 1] * nn) * ka + geo[24 + 3 * i + 2] * h / r2
        row += 2
    if want_rate:
        rr = los[0] * rd[0] + los[1] * rd[1] + los[2] * rd[2]
        z[row] = rr
        for i in range(3):
            g_rho[row, i] = (rd[i] - rr * los[i]) / rng
            g_rd[row, i] = los[i]
    # H = [∂z/∂ρ C + ∂z/∂ρ̇ C[ω]×, ∂z/∂ρ̇ C]
    for a in range(m):
        for j in range(3):
            sp = 0.0
            sw = 0.0
            for i in range(3):
                sp += g_rho[a, i] * geo[6 + 3 * i + j] + g_rd[a, i] * geo[15 + 3 * i + j]
                sw += g_rd[a, i] * geo[6 + 3 * i + j]
            H[a, j] = sp
            H[a, 3 + j] = sw


def _station(x, g: Geometry, want_range: bool, want_angles: bool, want_rate: bool):
    m = want_range + 2 * want_angles + want_rate
    z = np.empty(m)
    H = np.empty((m, 6))
    _station_kernel(np.asarray(x, float), g.packed, want_range, want_angles, want_rate, z, H)
    return z, H


def radar(x, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """``[range_m, azimuth_rad, elevation_rad, range_rate_m_s]`` of LVLH state ``x`` (6,) seen from
    the station of ``geometry``, and ``H`` (4, 6)."""
    return _station(x, geometry, True, True, True)


def optical(x, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """``[azimuth_rad, elevation_rad]`` of LVLH state ``x`` (6,) seen from the station, and ``H`` (2, 6)."""
    return _station(x, geometry, False, True, False)


def laser(x, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """``[range_m]`` of LVLH state ``x`` (6,) from the station, and ``H`` (1, 6)."""
    return _station(x, geometry, True, False, False)


def relative(x_robot, x_target) -> tuple[np.ndarray, np.ndarray]:
    """``[range_m, azimuth_rad, elevation_rad]`` of the target seen from the robot in LVLH axes
    (module docstring), and ``H`` (3, 12) with respect to ``[x_robot, x_target]``."""
    d = np.asarray(x_target, float)[:3] - np.asarray(x_robot, float)[:3]
    rng = math.sqrt(d @ d)
    # azimuth from x toward y: atan2(d_y, d_x) is _angles(a=d_y, b=d_x)
    az, el, g_az, g_el = _angles(d[1], d[0], d[2])
    G = np.array([d / rng, [g_az[1], g_az[0], 0.0], [g_el[1], g_el[0], g_el[2]]])
    H = np.zeros((3, 12))
    H[:, 0:3] = -G
    H[:, 6:9] = G
    return np.array([rng, az, el]), H


def model(kind: str, x, geometry: Geometry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(z, H)`` of ``kind``: ``x`` is one object's state (6,), or ``[x_robot, x_target]`` (2, 6)
    for ``relative`` (``geometry`` unused)."""
    if kind == "relative":
        x = np.asarray(x, float)
        return relative(x[0], x[1])
    if kind == "radar":
        return radar(x, geometry)
    if kind == "optical":
        return optical(x, geometry)
    if kind == "laser":
        return laser(x, geometry)
    raise ValueError(f"unknown measurement kind {kind!r} (one of {KINDS})")


def measure(kind: str, x_true, geometry: Geometry | None, sigma, bias, rng: np.random.Generator, *,
            t_s: float = 0.0, latency_s: float = 0.0, station: int | str | None = None,
            obj: int = 0) -> Measurement:
    """A :class:`Measurement` of ``kind`` of the true state ``x_true`` ((6,), or (2, 6)
    ``[robot, target]`` for ``relative``): the model's value plus the constant ``bias`` and
    Gaussian noise of standard deviation ``sigma`` (both per component or scalar, units of
    ``z``), azimuth wrapped to ``(−π, π]``; ``arrival_s = t_s + latency_s``."""
    z, _ = model(kind, x_true, geometry)
    k = SIZES[kind]
    sigma = np.asarray(sigma, float)
    if sigma.shape != (k,):
        sigma = np.broadcast_to(sigma, (k,)).copy()
    z = z + bias + sigma * rng.standard_normal(k)
    for i in ANGLES[kind]:
        z[i] = wrap_angle(z[i])
    return Measurement(t_s=float(t_s), arrival_s=float(t_s + latency_s), kind=kind, station=station,
                       obj=int(obj), z=z, sigma=sigma, geometry=geometry)


__all__ = ["ANGLES", "AZIMUTH", "AZ_CURVATURE_FRACTION", "Geometry", "KINDS", "Measurement", "SIZES", "laser",
           "measure", "model", "optical", "radar", "relative", "residual", "wrap_angle"]
