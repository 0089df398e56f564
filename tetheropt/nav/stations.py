"""Ground stations: position, velocity and local East-North-Up axes in GCRS, topocentric range,
azimuth and elevation, and the passes of an orbit above a station's elevation mask.

A station is a WGS84 geodetic point (skyfield ``wgs84.latlon``), fixed in the ITRS; its GCRS
position is ``Rᵀ(t) r_itrs`` and its velocity ``Rᵀ(t) (ω⊕ × r_itrs)`` with ``R(t)`` skyfield's
GCRS -> ITRS rotation (``framelib.itrs``; the built-in timescale has no polar motion) and ω⊕ =
7.2921150e-5 rad/s about the ITRS z axis, as in skyfield's own ``GeographicPosition.at``.
Azimuth is measured from north towards east, elevation from the local horizontal plane
(perpendicular to the geodetic vertical).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import frames
from .orbits import ReferenceOrbit

EARTH_ROTATION_RAD_S = 7.2921150e-5  # skyfield.constants.ANGVEL
# pass search: coarse grid step, at most this long and at most the orbit period / 200
GRID_STEP_MAX_S = 30.0
TIME_TOLERANCE_S = 0.1


def topocentric(r_sta, enu, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(range_m, azimuth_rad ∈ [0, 2π), elevation_rad)`` of the points ``r (n, 3)`` seen from
    stations at ``r_sta (n, 3)`` with ENU axes ``enu (n, 3, 3)`` (columns east, north, up), all in
    the same frame; shapes broadcast over the leading axes. With ``(e, n, u) = enuᵀ (r − r_sta)``:
    azimuth ``atan2(e, n)`` (from north towards east), elevation ``atan2(u, √(e² + n²))``."""
    d = np.asarray(r, float) - np.asarray(r_sta, float)
    local = np.einsum("...ij,...i->...j", np.asarray(enu, float), d)
    range_m = np.linalg.norm(d, axis=-1)
    azimuth_rad = np.mod(np.arctan2(local[..., 0], local[..., 1]), 2.0 * math.pi)
    elevation_rad = np.arctan2(local[..., 2], np.hypot(local[..., 0], local[..., 1]))
    return range_m, azimuth_rad, elevation_rad


def itrs_to_gcrs(t) -> np.ndarray:
    """``(n, 3, 3)`` rotations ITRS -> GCRS at the skyfield ``Time`` (array) ``t``: the transposes
    of ``skyfield.framelib.itrs.rotation_at(t)``."""
    from skyfield.framelib import itrs

    R = np.asarray(itrs.rotation_at(t), float)  # GCRS -> ITRS, (3, 3) or (3, 3, n)
    R = R[..., None] if R.ndim == 2 else R
    return np.moveaxis(R, -1, 0).transpose(0, 2, 1)


class Station:
    """A ground station of ``problem.stations`` (``spec``: the :class:`tetheropt.problem.Station`)."""

    def __init__(self, spec):
        from skyfield.api import wgs84

        self.spec = spec
        self.name = spec.name
        self.min_elevation_rad = math.radians(spec.min_elevation_deg)
        self.geographic = wgs84.latlon(spec.latitude_deg, spec.longitude_deg, elevation_m=spec.altitude_m)
        self.r_itrs_m = np.asarray(self.geographic.itrs_xyz.m, float)
        self.v_itrs_m_s = np.cross([0.0, 0.0, EARTH_ROTATION_RAD_S], self.r_itrs_m)
        lat, lon = math.radians(spec.latitude_deg), math.radians(spec.longitude_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        # columns: east, north, up (geodetic) in ITRS axes
        self.enu_itrs = np.array([[-so, -sl * co, cl * co],
                                  [co, -sl * so, cl * so],
                                  [0.0, cl, sl]])

    @classmethod
    def from_problem(cls, problem) -> list["Station"]:
        return [cls(s) for s in problem.stations]

    def state(self, orbit: ReferenceOrbit, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """GCRS ``(r (n, 3) m, v (n, 3) m/s, enu (n, 3, 3))`` at ``t_s`` seconds after ``orbit``'s
        start; ``enu``'s columns are the east, north and up axes."""
        return self.state_at(orbit.times(np.atleast_1d(np.asarray(t_s, float))))

    def state_at(self, t, RT=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`state` at the skyfield ``Time`` (array) ``t``; ``RT``: :func:`itrs_to_gcrs` of
        ``t`` when already computed."""
        RT = itrs_to_gcrs(t) if RT is None else RT
        r = RT @ self.r_itrs_m
        v = RT @ self.v_itrs_m_s
        enu = RT @ self.enu_itrs
        return r, v, enu

    def look(self, orbit: ReferenceOrbit, t_s, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`topocentric` of the GCRS points ``r (n, 3)`` at ``t_s (n,)`` from this station."""
        r_sta, _, enu = self.state(orbit, t_s)
        return topocentric(r_sta, enu, r)


@dataclass(frozen=True)
class Pass:
    """One pass above the station's ``min_elevation_deg``; times in s after the orbit's start.
    ``rise_clipped`` / ``set_clipped``: the object was already up at the start of the searched
    interval / still up at its end, and ``rise_s`` / ``set_s`` are the interval's ends."""
    station: str
    rise_s: float
    culmination_s: float
    set_s: float
    max_elevation_deg: float
    rise_utc: str
    culmination_utc: str
    set_utc: str
    rise_clipped: bool = False
    set_clipped: bool = False

    @property
    def duration_s(self) -> float:
        return self.set_s - self.rise_s


def _object_track(problem, orbit: ReferenceOrbit, target: str):
    """``(t_s, times) -> r (n, 3)``: the GCRS position of the tracked object."""
    if target not in ("target", "reference"):
        raise ValueError(f"passes: target must be 'target' or 'reference' (got {target!r})")
    p = np.asarray(problem.target.position_m, float) if target == "target" else np.zeros(3)
    if not np.any(p):
        return lambda t_s, times: orbit.state(t_s, times)[0]
    w = np.asarray(problem.target.velocity_m_s, float)

    # the target's LVLH offset, taken as fixed (metres: it does not move a pass by a tenth of a second)
    def track(t_s, times):
        r_ref, v_ref = orbit.state(t_s, times)
        return frames.lvlh_to_inertial(r_ref, v_ref, p, w)[0]
    return track


def _elevation_at(stations, orbit, track, k, t_s):
    """Elevation (rad) from station ``k[j]`` at ``t_s[j]`` (vectorised over j)."""
    t_s = np.asarray(t_s, float)
    times = orbit.times(t_s)
    r = track(t_s, times)
    RT = itrs_to_gcrs(times)
    el = np.empty(t_s.shape)
    for i in np.unique(k):
        sel = k == i
        r_sta = RT[sel] @ stations[i].r_itrs_m
        enu = RT[sel] @ stations[i].enu_itrs
        el[sel] = topocentric(r_sta, enu, r[sel])[2]
    return el


def passes(problem, duration_s: float, target: str = "target", orbit: ReferenceOrbit | None = None,
           step_s: float | None = None, start_s: float = 0.0) -> list[Pass]:
    """The passes of ``target`` ("target": the reference orbit plus the target's LVLH
    ``position_m``; "reference": the reference orbit) above each station's ``min_elevation_deg``
    within ``[start_s, start_s + duration_s]`` s after the start, sorted by rise time.

    A coarse grid (``step_s``, default min(30 s, period / 200)) brackets every crossing of the
    elevation mask; bisection refines each to 0.1 s and golden-section search the culmination to
    0.1 s, all brackets at once. A pass shorter than the grid step may be missed. A pass in
    progress at either end of the interval is clipped there and flagged (GEO seen from below: one pass of
    the whole interval)."""
    stations = Station.from_problem(problem)
    if not stations:
        return []
    orbit = orbit or ReferenceOrbit.from_problem(problem)
    track = _object_track(problem, orbit, target)
    if step_s is None:
        step_s = min(GRID_STEP_MAX_S, orbit.period_s / 200.0)
    n = max(2, int(math.ceil(duration_s / step_s)) + 1)
    end_s = start_s + duration_s
    t = np.linspace(start_s, end_s, n)
    mask = np.array([s.min_elevation_rad for s in stations])
    times = orbit.times(t)
    r, RT = track(t, times), itrs_to_gcrs(times)
    f = np.array([topocentric(RT @ s.r_itrs_m, RT @ s.enu_itrs, r)[2] for s in stations]) - mask[:, None]
    up = f > 0.0

    # crossings between grid points i and i+1: rises (down -> up) and sets (up -> down)
    k_idx, i_idx = np.nonzero(up[:, 1:] != up[:, :-1])
    lo, hi = t[i_idx].copy(), t[i_idx + 1].copy()
    rising = ~up[k_idx, i_idx]
    while np.any(hi - lo > TIME_TOLERANCE_S / 2):
        mid = 0.5 * (lo + hi)
        fm = _elevation_at(stations, orbit, track, k_idx, mid) - mask[k_idx]
        above = fm > 0.0
        # a rise: the crossing is after mid when mid is still down; a set: after mid when mid is up
        after = np.where(rising, ~above, above)
        lo = np.where(after, mid, lo)
        hi = np.where(after, hi, mid)
    crossing = 0.5 * (lo + hi)

    out = []
    for k, s in enumerate(stations):
        sel = k_idx == k
        events = sorted(zip(crossing[sel], rising[sel]))
        spans = []
        start = start_s if up[k, 0] else None
        for tc, is_rise in events:
            if is_rise:
                start = tc
            elif start is not None:
                spans.append((start, tc))
                start = None
        if start is not None:
            spans.append((start, float(end_s)))
        for a, b in spans:
            out.append((k, a, b))
    if not out:
        return []

    # culmination: golden-section search of the elevation over each pass, about its grid maximum
    kk = np.array([k for k, _, _ in out])
    a = np.array([x for _, x, _ in out])
    b = np.array([y for _, _, y in out])
    lo, hi = a.copy(), b.copy()
    el_grid = f + mask[:, None]
    for j, (k, x, y) in enumerate(out):
        inside = (t >= x) & (t <= y)
        if inside.any():
            i = np.flatnonzero(inside)[np.argmax(el_grid[k, inside])]
            lo[j], hi[j] = max(x, t[i] - step_s), min(y, t[i] + step_s)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = _elevation_at(stations, orbit, track, kk, c), _elevation_at(stations, orbit, track, kk, d)
    while np.any(hi - lo > TIME_TOLERANCE_S / 2):
        left = fc > fd  # the maximum is in [lo, d]: d <- c, a new c; else in [c, hi]: c <- d, a new d
        hi = np.where(left, d, hi)
        lo = np.where(left, lo, c)
        c_new = np.where(left, hi - g * (hi - lo), d)
        d_new = np.where(left, c, lo + g * (hi - lo))
        f_new = _elevation_at(stations, orbit, track, kk, np.where(left, c_new, d_new))
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    t_max = 0.5 * (lo + hi)
    el_max = _elevation_at(stations, orbit, track, kk, t_max)

    def utc(x):
        return orbit.times(x).utc_iso(places=1)

    rise_u, culm_u, set_u = utc(a), utc(t_max), utc(b)
    result = [Pass(station=stations[k].name, rise_s=float(a[j]), culmination_s=float(t_max[j]), set_s=float(b[j]),
                   max_elevation_deg=math.degrees(el_max[j]), rise_utc=rise_u[j], culmination_utc=culm_u[j],
                   set_utc=set_u[j], rise_clipped=bool(a[j] == start_s and up[k, 0]),
                   set_clipped=bool(b[j] == end_s and up[k, -1]))
              for j, k in enumerate(kk)]
    return sorted(result, key=lambda p: (p.rise_s, p.station))
