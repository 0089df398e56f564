"""The reference orbit in the inertial frame (GCRS, metres, m/s) as a function of the simulated
time ``t_s`` (seconds after ``orbit.start_utc``).

- TLE: SGP4 (``sgp4`` through skyfield's ``EarthSatellite``, TEME rotated to GCRS).
- Elements: two-body Kepler motion, μ = ``tetheropt.orbit.MU_EARTH_M3_S2``.
- ``altitude_km`` alone: the circular orbit of radius a = R_EARTH_M + altitude, speed √(μ/a), mean
  motion n = √(μ/a³) (the simulator's HCW n), inclination ``inclination_deg`` (default 51.6°), node
  ``raan_deg`` (0) and argument of latitude ``arg_latitude_deg`` (0) at t = 0.

Times are skyfield ``Time`` objects of the built-in timescale (``load.timescale(builtin=True)``:
nothing is downloaded).
"""

from __future__ import annotations

import math
from datetime import datetime

import numpy as np

from ..orbit import MU_EARTH_M3_S2
from . import frames

_TIMESCALE = None


def timescale():
    """skyfield's built-in timescale (leap seconds and ΔT shipped with skyfield), made once."""
    global _TIMESCALE
    if _TIMESCALE is None:
        from skyfield.api import load

        _TIMESCALE = load.timescale(builtin=True)
    return _TIMESCALE


def kepler_eccentric_anomaly(mean_anomaly_rad, e: float, tol: float = 1e-14) -> np.ndarray:
    """E of Kepler's equation M = E − e sin E (Newton from E = M + e sin M; vectorised)."""
    M = np.asarray(mean_anomaly_rad, float)
    E = M + e * np.sin(M)
    for _ in range(50):
        dE = (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        E = E - dE
        if np.all(np.abs(dE) < tol):
            break
    return E


def kepler_state(a_m: float, e: float, i_rad: float, raan_rad: float, argp_rad: float,
                 mean_anomaly_rad, mu_m3_s2: float = MU_EARTH_M3_S2) -> tuple[np.ndarray, np.ndarray]:
    """Two-body ``(r (n, 3) m, v (n, 3) m/s)`` at the mean anomalies ``mean_anomaly_rad (n,)``:
    the perifocal state rotated by R3(−Ω) R1(−i) R3(−ω)."""
    E = np.atleast_1d(kepler_eccentric_anomaly(mean_anomaly_rad, e))
    cE, sE = np.cos(E), np.sin(E)
    b = math.sqrt(1.0 - e * e)
    r_pf = np.stack([a_m * (cE - e), a_m * b * sE, np.zeros_like(E)], axis=-1)
    edot = math.sqrt(mu_m3_s2 / a_m**3) / (1.0 - e * cE)
    v_pf = np.stack([-a_m * sE * edot, a_m * b * cE * edot, np.zeros_like(E)], axis=-1)
    cO, sO, ci, si, cw, sw = (math.cos(raan_rad), math.sin(raan_rad), math.cos(i_rad), math.sin(i_rad),
                              math.cos(argp_rad), math.sin(argp_rad))
    R = np.array([[cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
                  [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
                  [sw * si, cw * si, ci]])
    return r_pf @ R.T, v_pf @ R.T


class ReferenceOrbit:
    """The problem's orbit (``problem.orbit``) in GCRS over the simulated time ``t_s``."""

    def __init__(self, orbit):
        from skyfield.api import EarthSatellite

        self.orbit = orbit
        self.kind = orbit.kind
        ts = timescale()
        self._satellite = None
        if self.kind == "tle":
            self._satellite = EarthSatellite.from_satrec(orbit.satrec, ts)
            epoch = self._satellite.epoch  # exact: the TLE's Julian date
        else:
            epoch = ts.from_datetime(orbit.epoch_utc)
        self.epoch = epoch
        if orbit.start_utc is None:
            self.start = epoch
            self.start_offset_s = 0.0
        else:
            self.start = ts.from_datetime(orbit.start_utc)
            self.start_offset_s = float((self.start.whole - epoch.whole) * 86400.0
                                        + (self.start.tt_fraction - epoch.tt_fraction) * 86400.0)
        self.semi_major_axis_m = orbit.semi_major_axis_m
        self.mean_motion_rad_s = math.sqrt(MU_EARTH_M3_S2 / self.semi_major_axis_m**3)
        if self.kind == "elements":
            el = orbit.elements
            self._elements = (el.a_km * 1e3, el.e, math.radians(el.i_deg), math.radians(el.raan_deg),
                              math.radians(el.argp_deg), math.radians(el.mean_anomaly_deg))
        elif self.kind == "altitude_km":
            u0 = math.radians(orbit.arg_latitude_deg or 0.0)
            self._elements = (self.semi_major_axis_m, 0.0, orbit.inclination_rad, math.radians(orbit.raan_deg or 0.0),
                              0.0, u0)

    @classmethod
    def from_problem(cls, problem) -> "ReferenceOrbit":
        return cls(problem.orbit)

    @property
    def start_utc(self) -> datetime:
        """t = 0 as an aware UTC datetime."""
        return self.start.utc_datetime()

    @property
    def period_s(self) -> float:
        """2π/n."""
        return 2.0 * math.pi / self.mean_motion_rad_s

    def times(self, t_s):
        """skyfield ``Time`` (array) of ``t_s`` seconds (SI) after the start."""
        t = np.asarray(t_s, float)
        return self.start.ts.tt_jd(self.start.whole, self.start.tt_fraction + t / 86400.0)

    def state(self, t_s, times=None) -> tuple[np.ndarray, np.ndarray]:
        """GCRS ``(r (n, 3) m, v (n, 3) m/s)`` at ``t_s`` (scalar or (n,)) seconds after the start;
        ``times``: ``self.times(t_s)`` when already made (skyfield keeps its rotations)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        if self.kind == "tle":
            g = self._satellite.at(self.times(t) if times is None else times)
            return np.asarray(g.position.m).T.reshape(-1, 3), np.asarray(g.velocity.m_per_s).T.reshape(-1, 3)
        a, e, i, raan, argp, m0 = self._elements
        M = m0 + self.mean_motion_rad_s * (self.start_offset_s + t)
        return kepler_state(a, e, i, raan, argp, M)

    def state_teme(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """SGP4's own TEME ``(r (n, 3) km, v (n, 3) km/s)`` of the TLE at ``t_s`` seconds after the
        start (``Satrec.sgp4_array`` at the epoch's Julian date plus the time); NaN where SGP4 fails."""
        if self.kind != "tle":
            raise ValueError("state_teme: only for an orbit given by a TLE")
        sat = self._satellite.model
        t = np.atleast_1d(np.asarray(t_s, float))
        jd = np.full(t.shape, sat.jdsatepoch)
        fr = sat.jdsatepochF + (self.start_offset_s + t) / 86400.0
        err, r, v = sat.sgp4_array(jd, fr)
        r[err != 0] = np.nan
        v[err != 0] = np.nan
        return r, v

    def later(self, wait_s: float) -> dict:
        """Problem overrides that start the same orbit ``wait_s`` seconds later: ``orbit.start_utc``,
        and for the circular orbit the argument of latitude it has reached by then."""
        out = {"orbit.start_utc": self.times(float(wait_s)).utc_datetime().isoformat()}
        if self.kind == "altitude_km":
            u0 = self.orbit.arg_latitude_deg or 0.0
            out["orbit.arg_latitude_deg"] = float((u0 + math.degrees(self.mean_motion_rad_s * wait_s)) % 360.0)
        return out

    def lvlh_basis(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """``(C (n, 3, 3), omega (n, 3))`` of :func:`frames.lvlh_basis` along the orbit."""
        return frames.lvlh_basis(*self.state(t_s))

    def lvlh_to_inertial(self, t_s, p, w) -> tuple[np.ndarray, np.ndarray]:
        """GCRS ``(r, v)`` of LVLH position ``p`` and velocity ``w`` ((n, 3) or (3,)) at ``t_s``."""
        r_ref, v_ref = self.state(t_s)
        return frames.lvlh_to_inertial(r_ref, v_ref, p, w)

    def inertial_to_lvlh(self, t_s, r, v) -> tuple[np.ndarray, np.ndarray]:
        """LVLH ``(p, w)`` of GCRS ``(r, v)`` at ``t_s`` (the inverse of :meth:`lvlh_to_inertial`)."""
        r_ref, v_ref = self.state(t_s)
        return frames.inertial_to_lvlh(r_ref, v_ref, r, v)
