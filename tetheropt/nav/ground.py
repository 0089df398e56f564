"""Ground-supported navigation: the stations' and the onboard relative sensor's measurements, as
they are taken, delayed and delivered, and the filter that turns them into the estimate a
controller flies on.

- :class:`Schedule`: when each station (every 1/``rate_hz`` s, while the object is above its
  ``min_elevation_deg``) and each robot's relative sensor (every 1/``relative_rate_hz`` s, within
  ``relative_max_range_m`` of the target) measures what, with its noise, bias and latency, and
  the geometry of the frames at that time (station and reference orbit in GCRS, on cached grids).
- :class:`GroundTracking`: a :class:`~tetheropt.nav.filter.NavFilter` fed by a schedule: at each
  call with the true states it takes the measurements that fall due, queues them until they
  arrive (``latency_s``), applies what has arrived at its own time, and predicts to now.
- :func:`prior_arc`: the target tracked by the stations for ``navigation.prior_arc_s`` before
  t = 0, from the TLE-grade prior: the estimate and covariance the flight starts from.
- :class:`GroundNav`: the sensor of ``navigation.source = "ground" | "ground+relative"`` between
  the simulator and a controller (:class:`tetheropt.nav.Sensed`): the controller sees the filter's
  estimates of the robots' and the target's LVLH states; the robots' accelerometers drive the
  filter's prediction.

The true states between t = 0 and the flight are the simulator's; before t = 0 (the prior arc)
the target drifts on HCW (the simulator's own dynamics) back from its state at t = 0.
"""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np

from ..orbit import hcw_input_matrix, hcw_stm
from . import frames
from . import measurements as _m

ARCSEC_RAD = math.pi / (180.0 * 3600.0)
GRID_CHUNK_S = 3600.0  # the station and orbit geometry is computed on sample grids this long at a time
_EPS_S = 1e-9


def station_sigma(spec) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma, bias)`` per component of a station's measurement kind (units of ``z``: m, rad, m/s)."""
    a, ab = spec.angle_sigma_arcsec * ARCSEC_RAD, spec.angle_bias_arcsec * ARCSEC_RAD
    if spec.kind == "radar":
        return (np.array([spec.range_sigma_m, a, a, spec.range_rate_sigma_m_s]),
                np.array([spec.range_bias_m, ab, ab, 0.0]))
    if spec.kind == "optical":
        return np.array([a, a]), np.array([ab, ab])
    return np.array([spec.range_sigma_m]), np.array([spec.range_bias_m])


class _Grid:
    """Station and reference-orbit geometry on one station's sample grid ``k / rate_hz``, computed
    :data:`GRID_CHUNK_S` at a time. Within a chunk the Earth turns about the ITRS pole at the
    sidereal rate from skyfield's exact rotation at the chunk's start, ``RT(t) = RT(t₀) R_z(ω⊕ (t −
    t₀))``: precession and nutation move the pole by ~1e-3 arcsec an hour, a few centimetres at the
    station, the same for the truth and the filter."""

    def __init__(self, orbit, station, rate_hz: float):
        self.orbit, self.station, self.period = orbit, station, 1.0 / rate_hz
        self.k0 = None
        self.data = None

    def geometry(self, t):
        """``(r_ref, v_ref, C, omega, r_station, v_station, enu)`` at the times ``t`` (n,)."""
        from .stations import EARTH_ROTATION_RAD_S, itrs_to_gcrs

        t = np.asarray(t, float)
        RT0 = itrs_to_gcrs(self.orbit.times(t[:1]))[0]
        th = EARTH_ROTATION_RAD_S * (t - t[0])
        c, s = np.cos(th), np.sin(th)
        Rz = np.zeros((t.size, 3, 3))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
        RT = RT0 @ Rz
        st = self.station
        r_ref, v_ref = self.orbit.state(t)
        C, omega = frames.lvlh_basis(r_ref, v_ref)
        return r_ref, v_ref, C, omega, RT @ st.r_itrs_m, RT @ st.v_itrs_m_s, RT @ st.enu_itrs

    def at(self, t_s: float):
        """:meth:`geometry` at ``t_s``: the grid's when ``t_s`` is on it, else computed at ``t_s``."""
        k = round(t_s / self.period)
        if abs(k * self.period - t_s) > 1e-6:
            return tuple(a[0] for a in self.geometry(np.array([t_s])))
        if self.k0 is None or not (self.k0 <= k < self.k0 + self.data[0].shape[0]):
            n = max(int(GRID_CHUNK_S / self.period), 1)
            self.k0, self.data = k, self.geometry((k + np.arange(n)) * self.period)
        i = k - self.k0
        return tuple(a[i] for a in self.data)


class Schedule:
    """What is measured when (module docstring). ``objects``: the object ids of the filter's
    state (0 = target, 1..R = robots); ``relative``: the robots' onboard sensor is on."""

    def __init__(self, problem, orbit, stations, objects, rng: np.random.Generator, relative: bool):
        nav = problem.navigation
        self.orbit, self.stations, self.rng = orbit, stations, rng
        self.objects = list(objects)
        self.index = {o: i for i, o in enumerate(self.objects)}  # object id -> the filter's row
        self.grids = [_Grid(orbit, s, s.spec.rate_hz) for s in stations]
        self.sigma = [station_sigma(s.spec) for s in stations]
        self.tracked = [[o for o in self.objects if (o == 0 and "target" in s.spec.tracks)
                         or (o > 0 and "robots" in s.spec.tracks)] for s in stations]
        self.next_k = [None] * len(stations)
        self.relative = relative and 0 in self.objects
        self.rel_period = 1.0 / nav.relative_rate_hz
        self.rel_max = nav.relative_max_range_m
        a = nav.relative_angle_sigma_arcsec * ARCSEC_RAD
        self.rel_sigma = np.array([nav.relative_range_sigma_m, a, a])
        self.rel_next_k = None
        self.max_latency_s = max([s.spec.latency_s for s in stations], default=0.0)
        self.counts = {"taken": 0, "relative": 0}

    def due(self, t_s: float, truth: np.ndarray) -> list:
        """The measurements taken at ``t_s`` of the true states ``truth`` (len(objects), 6): every
        station sample due since the last call (taken now, at ``t_s``) of each tracked object above
        the station's elevation mask, and the relative sensor's."""
        out = []
        index = self.index
        for s, (st, grid) in enumerate(zip(self.stations, self.grids)):
            k = math.floor(t_s / grid.period + 1e-6)
            if self.next_k[s] is None:
                self.next_k[s] = k
            if k < self.next_k[s] or not self.tracked[s]:
                continue
            self.next_k[s] = k + 1
            r_ref, v_ref, C, omega, r_sta, v_sta, enu = grid.at(t_s)
            objs = self.tracked[s]
            x = truth[[index[o] for o in objs]]
            d = r_ref + x[:, :3] @ C.T - r_sta
            seen = d @ enu[:, 2] > math.sin(st.min_elevation_rad) * np.linalg.norm(d, axis=1)
            if not seen.any():
                continue
            geo = _m.Geometry(r_ref, v_ref, r_sta, v_sta, enu, C=C, omega=omega)
            sigma, bias = self.sigma[s]
            for o, xo, up in zip(objs, x, seen):
                if up:
                    out.append(_m.measure(st.spec.kind, xo, geo, sigma, bias, self.rng, t_s=t_s,
                                          latency_s=st.spec.latency_s, station=st.name, obj=index[o]))
                    self.counts["taken"] += 1
        if self.relative:
            k = math.floor(t_s / self.rel_period + 1e-6)
            if self.rel_next_k is None:
                self.rel_next_k = k
            if k >= self.rel_next_k:
                self.rel_next_k = k + 1
                xt = truth[index[0]]
                for o in self.objects:
                    if o == 0:
                        continue
                    x = truth[index[o]]
                    if np.linalg.norm(xt[:3] - x[:3]) > self.rel_max:
                        continue
                    out.append(_m.measure("relative", np.stack([x, xt]), None, self.rel_sigma, 0.0, self.rng,
                                          t_s=t_s, station=None, obj=index[o]))
                    self.counts["relative"] += 1
        return out


def accelerometer_noise(density_m_s2_rthz: float, dt_s: float, rng, shape):
    """The white noise of an accelerometer's mean over ``dt_s``: σ = density / √Δt, per axis."""
    return density_m_s2_rthz / math.sqrt(dt_s) * rng.standard_normal(shape)


class GroundTracking:
    """A filter fed by a :class:`Schedule` (module docstring). ``x0 (M, 6)``, ``P0 (6M, 6M)``: the
    estimate of the ``objects`` at ``t0_s``; ``accel (M, 3)`` known accelerations via
    :meth:`commanded`."""

    def __init__(self, problem, orbit, stations, objects, x0, P0, t0_s: float, rng, relative: bool,
                 accelerometers: bool = True):
        from .filter import NavFilter

        self.schedule = Schedule(problem, orbit, stations, objects, rng, relative)
        nav = problem.navigation
        # process noise: the unmodelled accelerations, and for robots flown on their accelerometers
        # the accelerometers' noise too (before the release they ride passively, like the target)
        imu = nav.accelerometer_noise_m_s2_rthz if accelerometers else 0.0
        sigma_a = np.array([nav.process_noise_m_s2_rthz if o == 0 else math.hypot(nav.process_noise_m_s2_rthz, imu)
                            for o in objects])
        self.filter = NavFilter(orbit.mean_motion_rad_s, x0, P0, sigma_a, t0_s=t0_s,
                                max_latency_s=self.schedule.max_latency_s + 1.0)
        self._queue: list = []  # (arrival_s, seq, measurement)
        self._seq = 0
        self.applied = 0
        self.taken: list | None = None  # a list: every measurement taken is appended to it too

    def sensed(self, t_s: float, accel) -> None:
        """The objects' sensed non-gravitational accelerations from ``t_s`` on (m/s², LVLH), (M, 3)."""
        self.filter.set_input(t_s, accel)

    def step(self, t_s: float, truth, predict: bool = True) -> None:
        """Take what falls due at ``t_s`` from the true states ``truth (M, 6)``, apply every
        measurement that has arrived by ``t_s`` (at its own time) and, with ``predict``, predict to
        ``t_s`` (a filter nobody reads until later need not: the measurements that arrive late
        then find it no further than their own time, and nothing is replayed)."""
        for m in self.schedule.due(t_s, np.asarray(truth, float)):
            heapq.heappush(self._queue, (m.arrival_s, self._seq, m))
            self._seq += 1
            if self.taken is not None:
                self.taken.append(m)
        arrived = []
        while self._queue and self._queue[0][0] <= t_s + _EPS_S:
            arrived.append(heapq.heappop(self._queue)[2])
        # in time order, before the prediction to t_s: only a measurement older than the filter's
        # time (one that another station's overtook) makes it go back and replay
        arrived.sort(key=lambda m: m.t_s)
        for m in arrived:
            self.filter.update(m)
        self.applied += len(arrived)
        if predict and t_s > self.filter.t_s:
            self.filter.predict(t_s)

    def queue(self, m) -> None:
        """Deliver measurement ``m`` at its ``arrival_s`` (applied then, at its own time)."""
        heapq.heappush(self._queue, (m.arrival_s, self._seq, m))
        self._seq += 1

    def visits(self, times):
        """The instants ``times`` (sorted) and, between them, the arrival time of every measurement
        queued by then: iterate over it and :meth:`step` at each, so that nothing arrives later
        than the filter can take it back."""
        for t in times:
            while self._queue and self._queue[0][0] < t - _EPS_S:
                yield self._queue[0][0]
            yield float(t)

    def estimate(self):
        """``(x (M, 6), P)`` at the filter's time."""
        return self.filter.estimate()

    def accuracy(self, truth) -> dict:
        """The estimate against the true states ``truth (M, 6)``: per object the position and velocity
        σ (√trace of the 3 × 3 block) and error; with the target (object 0) and robots among the
        objects, the same for each robot's state relative to the target."""
        x, P = self.filter.estimate()
        truth = np.asarray(truth, float)
        out = {"sigma_pos": [], "err_pos": [], "sigma_vel": [], "err_vel": []}
        for i in range(x.shape[0]):
            b = 6 * i
            out["sigma_pos"].append(math.sqrt(np.trace(P[b:b + 3, b:b + 3])))
            out["sigma_vel"].append(math.sqrt(np.trace(P[b + 3:b + 6, b + 3:b + 6])))
            out["err_pos"].append(float(np.linalg.norm(x[i, :3] - truth[i, :3])))
            out["err_vel"].append(float(np.linalg.norm(x[i, 3:] - truth[i, 3:])))
        rel = {"sigma_pos": [], "err_pos": [], "sigma_vel": [], "err_vel": []}
        if self.schedule.objects[0] == 0:
            for i in range(1, x.shape[0]):
                d, C = self.filter.relative(i)
                dt = truth[i] - truth[0]
                rel["sigma_pos"].append(math.sqrt(np.trace(C[:3, :3])))
                rel["sigma_vel"].append(math.sqrt(np.trace(C[3:, 3:])))
                rel["err_pos"].append(float(np.linalg.norm(d[:3] - dt[:3])))
                rel["err_vel"].append(float(np.linalg.norm(d[3:] - dt[3:])))
        return {"objects": out, "relative": rel}


def _prior_covariance(nav, objects) -> np.ndarray:
    """The diagonal start covariance of ``objects`` from the ``navigation`` priors (per axis, 1σ)."""
    d = []
    for o in objects:
        sp, sv = ((nav.target_prior_position_sigma_m, nav.target_prior_velocity_sigma_m_s) if o == 0 else
                  (nav.robot_prior_position_sigma_m, nav.robot_prior_velocity_sigma_m_s))
        d += [sp * sp] * 3 + [sv * sv] * 3
    return np.diag(d)


def arc_objects(problem) -> list[int]:
    """The objects a prior arc tracks: the target, and the robots when a station tracks them."""
    robots = any("robots" in s.tracks for s in problem.stations)
    return [0] + (list(range(1, problem.robots.count + 1)) if robots else [])


def prior_arc(problem, orbit, stations, x_true0, rng, objects=None, duration_s: float | None = None,
              record_s: float | None = None, handover_s: float = 0.0,
              handover: dict | None = None):
    """``objects`` (default :func:`arc_objects`; 0 = target) tracked by the stations (the robots ride
    passively at their release states; the relative sensor starts with the flight) over
    ``[−duration_s, 0]`` (default
    ``navigation.prior_arc_s``) from the priors of ``[navigation]``, their true states drifting on
    HCW into ``x_true0`` (M, 6) at t = 0. Returns ``(x (M, 6), P (6M, 6M), history)``: the estimate
    at t = 0 and, when ``record_s`` is given, ``history`` (n, 5) every ``record_s``: t, the first
    object's position σ (√trace, m) and error (m), the worst robot's relative position σ and error
    (NaN without robots).

    ``handover_s`` > 0 (a flight's latency) and a dict ``handover``: filled with what a filter
    continuing the arc needs so that the measurements taken in the last ``handover_s`` before t = 0,
    some of them still in transit then, are applied at their own time: the estimate at
    −``handover_s`` with every measurement taken before it (``t_s``, ``x``, ``P``), those taken
    since (``obj``: object ids) and the stations' next samples."""
    nav = problem.navigation
    objects = arc_objects(problem) if objects is None else list(objects)
    T = float(nav.prior_arc_s if duration_s is None else duration_s)
    n = orbit.mean_motion_rad_s
    P0 = _prior_covariance(nav, objects)
    x_true0 = np.asarray(x_true0, float).reshape(len(objects), 6)
    x_start_true = x_true0 @ hcw_stm(n, -T).T
    x0 = x_start_true + (np.sqrt(np.diag(P0)) * rng.standard_normal(P0.shape[0])).reshape(-1, 6)
    trk = GroundTracking(problem, orbit, stations, objects, x0, P0, -T, rng, relative=False,
                         accelerometers=False)
    hist = []
    L = float(handover_s)
    times = _arc_times(problem, orbit, stations, -T, 0.0, record_s)
    if L > 0.0:
        times = np.unique(np.concatenate([times, [-L]]))
    at_handover = None
    for t in trk.visits(times):
        truth = x_start_true @ hcw_stm(n, t + T).T
        on_record = record_s is not None and abs(t / record_s - round(t / record_s)) < 1e-9
        if L > 0.0 and at_handover is None and t >= -L - _EPS_S:
            # a prediction point at −L: at the arc's end the history holds there the estimate with
            # every measurement taken before −L (all have arrived by 0); those taken from −L on
            # go to the flight's filter
            trk.filter.predict(-L)
            at_handover = {"t_s": -L}
            trk.taken = []
        trk.step(t, truth, predict=on_record)
        if on_record:
            a = trk.accuracy(truth)
            rel = a["relative"]
            hist.append([t, a["objects"]["sigma_pos"][0], a["objects"]["err_pos"][0],
                         max(rel["sigma_pos"], default=math.nan), max(rel["err_pos"], default=math.nan)])
    trk.step(0.0, x_true0)
    x, P = trk.estimate()
    if handover is not None:
        import dataclasses

        if at_handover is not None:
            handover.update(at_handover)
            handover["x"], handover["P"] = trk.filter.checkpoint(-L)
            handover["measurements"] = [dataclasses.replace(m, obj=objects[m.obj]) for m in trk.taken]
        else:  # no latency: the flight starts from the arc's end
            handover.update({"t_s": 0.0, "x": x, "P": P, "measurements": []})
        handover["next_k"] = list(trk.schedule.next_k)
    return x, P, (np.array(hist) if hist else np.zeros((0, 5)))


def arc_handover_s(stations) -> float:
    """How long before the release a flight's filter starts: the largest latency (the measurements
    of that last stretch of the prior arc may still be in transit at t = 0)."""
    return max([s.spec.latency_s for s in stations], default=0.0)


def flight_tracking(problem, orbit, stations, truth, rng, relative: bool, t0: float = 0.0, arc=None):
    """The filter of a flight starting at ``t0`` with the objects' true states ``truth (R+1, 6)``,
    continuing the prior arc (:func:`prior_arc` with its hand-over; ``arc``: its ``(x, P, handover)``
    when already computed): from the arc's estimate :func:`arc_handover_s` before the start, the
    measurements of that last stretch applied at their own time as they arrive (none in transit at
    the release is lost), the stations' samples continuing the arc's. Robots no station tracks
    start from their prior (their release as known)."""
    R = truth.shape[0] - 1
    nav = problem.navigation
    n = orbit.mean_motion_rad_s
    tracked = arc_objects(problem)
    if arc is None:
        hand: dict = {}
        xa, Pa, _ = prior_arc(problem, orbit, stations, truth[tracked], rng, tracked,
                              handover_s=arc_handover_s(stations), handover=hand)
    else:
        xa, Pa, hand = arc
    if hand:
        xa, Pa, t_start = hand["x"], hand["P"], t0 + hand["t_s"]
    else:
        t_start = t0
    rest = [o for o in range(1, R + 1) if o not in tracked]
    Pr = _prior_covariance(nav, rest)
    x0 = np.empty_like(truth)
    x0[tracked] = xa
    x0[rest] = (truth[rest] @ hcw_stm(n, t_start - t0).T
                + (np.sqrt(np.diag(Pr)) * rng.standard_normal(6 * len(rest))).reshape(-1, 6))
    N = 6 * (R + 1)
    P_order = np.zeros((N, N))
    P_order[:Pa.shape[0], :Pa.shape[0]] = Pa
    P_order[Pa.shape[0]:, Pa.shape[0]:] = Pr
    idx = np.concatenate([np.arange(6 * o, 6 * o + 6) for o in tracked + rest])
    P0 = np.zeros((N, N))
    P0[np.ix_(idx, idx)] = P_order
    trk = GroundTracking(problem, orbit, stations, range(R + 1), x0, P0, t_start, rng, relative)
    if hand:
        trk.schedule.next_k = list(hand["next_k"])
        for m in sorted(hand["measurements"], key=lambda m: m.t_s):
            trk.queue(m)
    return trk


def _arc_times(problem, orbit, stations, t0: float, t1: float, record_s: float | None) -> np.ndarray:
    """The instants a tracking arc over ``[t0, t1]`` must visit: every station sample inside a pass
    of the target (with the latencies after it), and the recording grid."""
    from .stations import passes

    sets = []
    if stations:
        for p in passes(problem, t1 - t0, orbit=orbit, start_s=t0):
            st = next(s for s in stations if s.name == p.station)
            per = 1.0 / st.spec.rate_hz
            k0 = math.ceil(p.rise_s / per - 1e-6)
            k1 = math.floor(p.set_s / per + 1e-6)
            ts = np.arange(k0, k1 + 1) * per
            sets.append(ts)
            if st.spec.latency_s > 0:
                sets.append(ts + st.spec.latency_s)
    if record_s is not None:
        sets.append(np.arange(math.ceil(t0 / record_s), math.floor(t1 / record_s) + 1) * record_s)
    if not sets:
        return np.array([t1])
    t = np.unique(np.round(np.concatenate(sets), 9))
    return t[(t >= t0) & (t <= t1)]


@functools.lru_cache(maxsize=64)
def _imu_matrices(n_rad_s: float, dt_ns: int):
    """``(Φ(Δt), Γ_w(Δt)⁻¹)`` of a control interval of ``dt_ns`` nanoseconds (the accelerometers')."""
    dt = dt_ns * 1e-9
    return hcw_stm(n_rad_s, dt), np.linalg.inv(hcw_input_matrix(n_rad_s, dt)[3:6])


class GroundNav:
    """The sensor of ``navigation.source = "ground" | "ground+relative"`` (module docstring).

    Called with the simulator's observation at each control instant; returns it with the robots'
    and the target's positions and velocities replaced by the filter's estimates (and
    ``nav_covariance`` (R, 6, 6): each robot's relative state covariance). The filter propagates
    the robots with their accelerometers (:meth:`_accelerometers`). :attr:`log` keeps, per call,
    the time, the true and estimated relative positions and the relative σ."""

    def __init__(self, problem, rng: np.random.Generator):
        from .orbits import ReferenceOrbit
        from .stations import Station

        self.problem = problem
        self.rng = rng
        self.orbit = ReferenceOrbit.from_problem(problem)
        self.stations = Station.from_problem(problem)
        self.relative = problem.navigation.source == "ground+relative"
        self.robot_mass_kg = problem.robots.mass_kg
        self.tracking = None
        self._prev = None  # (t, true states) of the last call: the accelerometers' interval
        self.log: list = []

    def _start(self, obs, truth):
        self.tracking = flight_tracking(self.problem, self.orbit, self.stations, truth, self.rng, self.relative,
                                        float(obs.t))

    def _accelerometers(self, t_s: float, truth) -> np.ndarray:
        """Each robot's accelerometer over the last control interval: the constant non-gravitational
        acceleration ``a`` with ``Γ_w(Δt) a = w(t) − [Φ(Δt) x(t − Δt)]_w`` (thrust, tether, drag: the
        velocity change HCW does not explain), plus white noise of the density over √Δt; the
        target's: 0."""
        t0, prev = self._prev
        dt = t_s - t0
        accel = np.zeros((truth.shape[0], 3))
        if dt <= 0.0:
            return accel
        phi, gamma_w_inv = _imu_matrices(self.orbit.mean_motion_rad_s, round(dt * 1e9))
        drift = prev[1:] @ phi.T
        # the constant acceleration a that HCW turns into this velocity change: Γ_w(Δt) a = Δw
        a = (truth[1:, 3:] - drift[:, 3:]) @ gamma_w_inv.T
        density = self.problem.navigation.accelerometer_noise_m_s2_rthz
        accel[1:] = a + accelerometer_noise(density, dt, self.rng, (truth.shape[0] - 1, 3))
        return accel

    def __call__(self, obs):
        import dataclasses

        truth = np.vstack([np.concatenate([obs.target_pos, obs.target_vel])[None],
                           np.hstack([obs.robot_pos, obs.robot_vel])])
        t = float(obs.t)
        if self.tracking is None:
            self._start(obs, truth)
        else:
            self.tracking.sensed(self._prev[0], self._accelerometers(t, truth))
        self.tracking.step(t, truth)
        self._prev = (t, truth)
        f = self.tracking.filter
        x, _ = f.estimate()
        R = truth.shape[0] - 1
        rel = [f.relative(r) for r in range(1, R + 1)]
        cov = np.stack([c for _, c in rel])
        est_rel = np.stack([d for d, _ in rel])
        true_rel = truth[1:] - truth[0]
        self.log.append((float(obs.t), true_rel[:, :3].copy(), est_rel[:, :3].copy(),
                         np.sqrt(np.trace(cov[:, :3, :3], axis1=1, axis2=2))))
        return dataclasses.replace(obs, robot_pos=x[1:, :3].copy(), robot_vel=x[1:, 3:].copy(),
                                   target_pos=x[0, :3].copy(), target_vel=x[0, 3:].copy(), nav_covariance=cov)

    def metrics(self, at_s: float | None = None) -> dict:
        """The relative navigation error and σ (m, the robots' worst) at the call nearest ``at_s``
        (default: the last) and its RMS over the flight, and the measurements taken and applied."""
        if not self.log:
            return {}
        t = np.array([e[0] for e in self.log])
        i = len(t) - 1 if at_s is None else int(np.argmin(np.abs(t - at_s)))
        err = np.array([np.linalg.norm(e[1] - e[2], axis=1) for e in self.log])  # (n, R)
        sig = np.array([e[3] for e in self.log])
        c = self.tracking.schedule.counts
        return {"nav_relative_error_m": float(err[i].max()), "nav_relative_sigma_m": float(sig[i].max()),
                "nav_relative_error_rms_m": float(np.sqrt(np.mean(err ** 2))),
                "nav_measurements": int(c["taken"]), "nav_relative_measurements": int(c["relative"]),
                "nav_replays": int(self.tracking.filter.replays)}
