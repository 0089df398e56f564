"""Orbit determination of the target and the robots: a joint extended Kalman filter in LVLH.

State: object ``i``'s ``x_i = [p, w]`` (0 = target, 1..R = robots) is its position and velocity
relative to the reference orbit in LVLH axes. The filter keeps ``y = [x_0, x_1 − x_0, …, x_R −
x_0]`` and its covariance: the target's state and each robot's relative to it, so that a relative
state known to millimetres next to absolute ones known to kilometres is held as such, not as the
rounding of a difference (:meth:`NavFilter.estimate` gives the objects' states and their joint
covariance). A station measures the target (``x_0``) or a robot (``x_0 + x_r``: both blocks); the
relative sensor, ``x_r − x_0`` alone.

Dynamics: HCW (``tetheropt.orbit``), linear, so the prediction is exact: ``x ← Φ(Δt) x + Γ(Δt) a``
with the closed forms ``Φ = orbit.hcw_stm`` and ``Γ = ∫₀^Δt Φ(s) B ds = orbit.hcw_input_matrix``
for the known acceleration ``a`` (the robots' accelerometers), piecewise constant
(:meth:`NavFilter.set_input`). Process noise: white acceleration of power spectral density ``σ_a²``
per axis (``σ_a`` per object, m s^-3/2), discretised exactly, ``Q = σ_a² ∫₀^Δt Φ(s) B Bᵀ Φ(s)ᵀ ds``,
by Gauss-Legendre quadrature (the integrand is a trigonometric polynomial in ``n s``; 12 nodes per
piece of ``n Δs ≤ 0.5`` reach rounding, against Van Loan's ``expm`` to 1e-13), cached per step size
(rounded to 1 ns; the last 256 sizes, shared by all filters).

Why an EKF and not a UKF. The dynamics are linear, so a UKF's only gain would be in the
measurement update, and there the curvature over the error ellipsoid is tiny at ground-station
ranges: the second-order term of a model ``½ δᵀ∇²h δ`` over the 1σ position error ``σ_p`` is
``σ_p²/(2ρ)`` for the range and ``~σ_p²/ρ²`` for the angles; at ``ρ = 1000 km``, ``σ_p = 100 m``:
5 mm against a range σ of metres (< 1e-3 σ) and 1e-8 rad against angle σ of 1e-4 rad (1e-4 σ);
the range rate's, ``|ρ̇| σ_p²/ρ² + σ_p σ_w/ρ`` with ``|ρ̇| = 7 km/s``, ``σ_w = 0.1 m/s``: 8e-5 m/s
against ~0.05 m/s (2e-3 σ). A UKF would spend ``2n + 1 = 61`` sigma points (target + 4 robots)
on that. The exception is the azimuth near its singularity (``tetheropt.nav.measurements``),
where the filter leaves the azimuth out, and the relative sensor at tens of metres with a
ground-level relative prior (``σ_p/ρ`` of order 1): its update is iterated (Gauss-Newton on the
robot's and the target's 12 states, the iterated EKF), which costs 12-state products, not 61
sigma points; once the relative state is known to the sensor's level, one iteration suffices.

Update: Joseph form ``P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ`` (``R`` diagonal, the measurement's σ²),
computed on the columns of ``H`` that are not zero: the measured object's 6 states, or 12 for a
relative measurement; then symmetrised (``P ← (P + Pᵀ)/2``). One compiled kernel (numba) does the
gain, the state, the Joseph product and the normalised innovation squared.

Late measurements: the filter keeps, in time order, every input, measurement and prediction
point of the last ``max_latency_s`` with a checkpoint ``(x, P, input)`` at each prediction point.
A measurement (or input) whose time is earlier than the filter's sends it back to the last
checkpoint before it, and the events after it are replayed in time order up to the filter's time:
the same arithmetic as if it had come on time. Events at the same time keep their arrival order.
"""

from __future__ import annotations

import bisect
import functools
import math

import numba
import numpy as np

from ..orbit import hcw_input_matrix, hcw_stm
from . import measurements as _m

_CACHE_SIZE = 256
_GAUSS_LEGENDRE = np.polynomial.legendre.leggauss(12)
_STOP, _INPUT, _MEAS = 0, 1, 2
_IEKF_ITERATIONS = 20  # Gauss-Newton iterations of a relative update at most
_IEKF_FRACTION = 0.01  # a relative update iterates when its curvature over the prior exceeds this × σ


def hcw_discrete(n_rad_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Φ (6,6), Γ (6,3), Q₁ (6,6))`` of one HCW step ``dt_s``: the state transition, the input
    integral ``∫₀^Δt Φ(s) B ds`` and the process noise of a unit white acceleration PSD (module
    docstring)."""
    # Q₁ = ∫₀^Δt Φ(s) B Bᵀ Φ(s)ᵀ ds by Gauss-Legendre on pieces of n·Δs ≤ 0.5 (the integrand is a
    # trigonometric polynomial in n s: 12 nodes a piece integrate it to rounding)
    pieces = max(1, math.ceil(abs(n_rad_s * dt_s) / 0.5))
    x, w = _GAUSS_LEGENDRE
    h = dt_s / pieces
    s = ((np.arange(pieces)[:, None] + 0.5 * (x + 1.0)[None, :]) * h).ravel()
    G = hcw_stm(n_rad_s, s)[:, :, 3:6]  # Φ(s) B
    Q = np.einsum("k,kij,klj->il", np.tile(w, pieces) * (0.5 * h), G, G)
    return hcw_stm(n_rad_s, dt_s), hcw_input_matrix(n_rad_s, dt_s), 0.5 * (Q + Q.T)


@functools.lru_cache(maxsize=_CACHE_SIZE)
def _discrete_cached(n_rad_s: float, dt_ns: int):
    """:func:`hcw_discrete` of a step of ``dt_ns`` nanoseconds, shared by all filters."""
    return hcw_discrete(n_rad_s, dt_ns * 1e-9)


@numba.njit(cache=True, error_model="numpy")
def _propagate_kernel(x, P, u, phi, gamma, q1, q):  # pragma: no cover - compiled
    """In place: ``x_i ← Φ x_i + Γ u_i``, ``P_ij ← Φ P_ij Φᵀ + q_ij Q₁`` over the (6, 6) blocks of
    the state, then ``P`` symmetrised (``x (6n,), P (6n, 6n), u (n, 3), q (n, n)``)."""
    n = u.shape[0]
    xi = np.empty(6)
    T = np.empty((6, 6))
    for o in range(n):
        b = 6 * o
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += phi[r, c] * x[b + c]
            for c in range(3):
                s += gamma[r, c] * u[o, c]
            xi[r] = s
        for r in range(6):
            x[b + r] = xi[r]
    for bi in range(n):
        for bj in range(bi, n):
            i0 = 6 * bi
            j0 = 6 * bj
            for r in range(6):  # T = Φ P_ij
                for c in range(6):
                    s = 0.0
                    for k in range(6):
                        s += phi[r, k] * P[i0 + k, j0 + c]
                    T[r, c] = s
            for r in range(6):  # Φ P_ij Φᵀ
                for c in range(6):
                    s = 0.0
                    for k in range(6):
                        s += T[r, k] * phi[c, k]
                    P[i0 + r, j0 + c] = s + q[bi, bj] * q1[r, c]
            if bi == bj:
                for r in range(6):
                    for c in range(r):
                        v = 0.5 * (P[i0 + r, i0 + c] + P[i0 + c, i0 + r])
                        P[i0 + r, i0 + c] = v
                        P[i0 + c, i0 + r] = v
            else:
                for r in range(6):
                    for c in range(6):
                        P[j0 + c, i0 + r] = P[i0 + r, j0 + c]


@numba.njit(cache=True, error_model="numpy")
def _joseph_update(x, P, idx, Hb, y, r_var):  # pragma: no cover - compiled
    """In place: the EKF update of ``x (N,), P (N,N)`` by the measurement rows ``Hb (m, k)`` on the
    states ``idx (k,)``, residual ``y (m,)``, noise variances ``r_var (m,)``; returns the NIS."""
    N = P.shape[0]
    m, k = Hb.shape
    U = np.zeros((N, m))  # P Hᵀ
    for i in range(N):
        for a in range(m):
            s = 0.0
            for j in range(k):
                s += P[i, idx[j]] * Hb[a, j]
            U[i, a] = s
    S = np.zeros((m, m))  # H P Hᵀ + R
    for a in range(m):
        for b in range(m):
            s = 0.0
            for j in range(k):
                s += Hb[a, j] * U[idx[j], b]
            S[a, b] = s
        S[a, a] += r_var[a]
    for a in range(m):  # symmetric S
        for b in range(a):
            v = 0.5 * (S[a, b] + S[b, a])
            S[a, b] = v
            S[b, a] = v
    L = np.zeros((m, m))  # S = L Lᵀ
    for a in range(m):
        for b in range(a + 1):
            s = S[a, b]
            for c in range(b):
                s -= L[a, c] * L[b, c]
            if a == b:
                if s <= 0.0:
                    raise np.linalg.LinAlgError("innovation covariance not positive definite")
                L[a, a] = math.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    # K = U S⁻¹: solve S Kᵀ = Uᵀ by the two triangles
    K = np.zeros((N, m))
    for i in range(N):
        for a in range(m):
            s = U[i, a]
            for b in range(a):
                s -= L[a, b] * K[i, b]
            K[i, a] = s / L[a, a]
        for a in range(m - 1, -1, -1):
            s = K[i, a]
            for b in range(a + 1, m):
                s -= L[b, a] * K[i, b]
            K[i, a] = s / L[a, a]
    # NIS = yᵀ S⁻¹ y
    v = np.zeros(m)
    nis = 0.0
    for a in range(m):
        s = y[a]
        for b in range(a):
            s -= L[a, b] * v[b]
        v[a] = s / L[a, a]
        nis += v[a] * v[a]
    for i in range(N):
        s = 0.0
        for a in range(m):
            s += K[i, a] * y[a]
        x[i] += s
    # Joseph: M = (I − KH) P = P − K Uᵀ (H P = Uᵀ, P symmetric); P ← M (I − KH)ᵀ + K R Kᵀ
    # = M − V Kᵀ with V = M Hᵀ − K R, whose columns idx of M are formed first (N k m); then one
    # pass over the upper triangle, mirrored (P symmetric by construction)
    Mc = np.empty((N, k))
    for i in range(N):
        for j in range(k):
            c = idx[j]
            s = P[i, c]
            for b in range(m):
                s -= K[i, b] * U[c, b]
            Mc[i, j] = s
    V = np.empty((N, m))
    for i in range(N):
        for a in range(m):
            s = -K[i, a] * r_var[a]
            for j in range(k):
                s += Mc[i, j] * Hb[a, j]
            V[i, a] = s
    for i in range(N):
        for j in range(i, N):
            s = P[i, j]
            for a in range(m):
                s -= K[i, a] * U[j, a] + V[i, a] * K[j, a]
            P[i, j] = s
            P[j, i] = s
    return nis


class NavFilter:
    """Joint EKF over the target and ``R`` robots in LVLH (module docstring).

    ``n_rad_s``: the reference orbit's mean motion; ``x0`` (R+1, 6) and ``P0`` (6(R+1), 6(R+1))
    the estimate at ``t0_s``; ``accel_sigma``: white acceleration noise per object (scalar or
    (R+1,), m s^-3/2, the square root of the PSD per axis); ``max_latency_s``: how far back a
    late measurement may reach."""

    def __init__(self, n_rad_s: float, x0, P0, accel_sigma, *, t0_s: float = 0.0, max_latency_s: float = 10.0):
        x0 = np.asarray(x0, float)
        if x0.ndim != 2 or x0.shape[1] != 6:
            raise ValueError(f"x0 must be (R+1, 6), got {x0.shape}")
        self.n_objects = x0.shape[0]
        N = 6 * self.n_objects
        P0 = np.asarray(P0, float)
        if P0.shape != (N, N):
            raise ValueError(f"P0 must be ({N}, {N}), got {P0.shape}")
        self.n_rad_s = float(n_rad_s)
        self.max_latency_s = float(max_latency_s)
        self._idx: dict[int, np.ndarray] = {}
        n = self.n_objects
        # the state kept: the target's, and each robot's relative to the target, y = T x
        self._T = np.eye(N)
        self._T[6:, :6] = np.tile(-np.eye(6), (n - 1, 1))
        self._T_inv = np.eye(N)
        self._T_inv[6:, :6] = np.tile(np.eye(6), (n - 1, 1))
        q = np.broadcast_to(np.asarray(accel_sigma, float) ** 2, (n,))
        # process noise of y: T diag(q_i) Tᵀ per unit Q₁ (blocks q_0, −q_0, q_0 + δ_rs q_r)
        self._q = np.full((n, n), q[0])
        self._q[0, 1:] = -q[0]
        self._q[1:, 0] = -q[0]
        self._q[1:, 1:] += np.diag(q[1:])
        y0 = self._T @ x0.reshape(-1)
        self._x = y0
        self._P = self._T @ (0.5 * (P0 + P0.T)) @ self._T.T
        self._u = np.zeros((n, 3))
        self._t = float(t0_s)
        self._seq = 0
        # the event log, in time order: [t_s, seq, type, payload, checkpoint]; _done: processed events
        self._events: list[list] = []
        self._keys: list[tuple[float, int]] = []
        self._done = 0
        self._insert(self._t, _STOP, None)
        self._process(1)
        self.nis = math.nan
        self.nis_dof = 0
        self.replays = 0

    # ---- the state ------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """The time of the estimate."""
        return self._t

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x (R+1, 6), P (6(R+1), 6(R+1)))`` at :attr:`t_s`: every object's state and their joint
        covariance (from the kept target-and-relative state)."""
        P = self._T_inv @ self._P @ self._T_inv.T
        return (self._T_inv @ self._x).reshape(self.n_objects, 6), 0.5 * (P + P.T)

    def checkpoint(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`estimate` as the filter's history now holds it at ``t_s`` (a prediction point still
        kept): every measurement taken before ``t_s`` that has arrived since is included."""
        for ev in self._events:
            if ev[2] == _STOP and ev[0] == t_s and ev[4] is not None:
                y, P = ev[4][0], ev[4][1]
                P = self._T_inv @ P @ self._T_inv.T
                return (self._T_inv @ y).reshape(self.n_objects, 6), 0.5 * (P + P.T)
        raise ValueError(f"no prediction point at {t_s} s in the history kept")

    def relative(self, robot: int) -> tuple[np.ndarray, np.ndarray]:
        """``(x_robot − x_target (6,), its covariance (6, 6))``, as kept (no difference of two
        absolute covariances: at kilometres of absolute and millimetres of relative uncertainty
        that difference would be rounding)."""
        r = slice(6 * robot, 6 * robot + 6)
        Pr = self._P[r, r]
        return self._x[r].copy(), 0.5 * (Pr + Pr.T)

    # ---- the events --------------------------------------------------------------------------------
    def set_input(self, t_s: float, accel) -> None:
        """The known non-gravitational accelerations ``accel`` (R+1, 3) (m/s², LVLH axes) from ``t_s`` on."""
        a = np.array(accel, float).reshape(self.n_objects, 3)
        a[1:] -= a[0]  # the relative states are driven by the difference
        self._event(float(t_s), _INPUT, a)

    def predict(self, t_s: float) -> None:
        """Advance the estimate to ``t_s`` (not before :attr:`t_s`), through the inputs set up to it;
        a checkpoint for late measurements."""
        t_s = float(t_s)
        if t_s < self._t:
            raise ValueError(f"predict to {t_s} s is before the filter's time {self._t} s")
        self._event(t_s, _STOP, None)
        self._prune()

    def update(self, measurement: _m.Measurement) -> None:
        """Apply ``measurement`` at its own time ``t_s``: after a prediction to it when it is later
        than the filter's time, by a replay from the last checkpoint before it when earlier."""
        t = float(measurement.t_s)
        if t < self._events[0][0]:
            raise ValueError(f"measurement at {t} s is older than the history kept (from {self._events[0][0]} s; "
                             f"max_latency_s = {self.max_latency_s})")
        if t > self._t:
            self.predict(t)
        self._event(t, _MEAS, measurement)

    def _insert(self, t: float, kind: int, payload) -> int:
        key = (t, self._seq)
        self._seq += 1
        j = bisect.bisect_right(self._keys, key)
        self._keys.insert(j, key)
        self._events.insert(j, [t, key[1], kind, payload, None])
        return j

    def _event(self, t: float, kind: int, payload) -> None:
        j = self._insert(t, kind, payload)
        if j < self._done:  # earlier than events already processed: replay from the checkpoint before it
            end = self._done + 1
            i = j - 1
            while self._events[i][2] != _STOP:
                i -= 1
            x, P, u, tc = self._events[i][4]
            self._x[:] = x
            self._P[:] = P
            self._u[:] = u
            self._t = tc
            self._done = i + 1
            self.replays += 1
            self._process(end)
        elif t <= self._t or kind != _INPUT:
            self._process(j + 1)
        # a later input waits in the log until a prediction or a measurement passes it
        if kind == _MEAS:
            self.nis, self.nis_dof = self._events[j][4]

    def _process(self, end: int) -> None:
        events = self._events
        while self._done < end:
            ev = events[self._done]
            t, kind = ev[0], ev[2]
            if t > self._t:
                self._propagate(t)
            if kind == _INPUT:
                self._u[:] = ev[3]
            elif kind == _MEAS:
                ev[4] = self._apply(ev[3])
            else:
                ev[4] = (self._x.copy(), self._P.copy(), self._u.copy(), self._t)
            self._done += 1

    def _prune(self) -> None:
        cutoff = self._t - self.max_latency_s
        events = self._events
        i0 = 0
        for i in range(self._done):
            if events[i][0] > cutoff:
                break
            if events[i][2] == _STOP:
                i0 = i
        if i0 > 0:
            del events[:i0]
            del self._keys[:i0]
            self._done -= i0

    # ---- the steps ---------------------------------------------------------------------------------
    def _step(self, dt: float):
        return _discrete_cached(self.n_rad_s, round(dt * 1e9))

    def _propagate(self, t: float) -> None:
        phi, gamma, q1 = self._step(t - self._t)
        _propagate_kernel(self._x, self._P, self._u, phi, gamma, q1, self._q)
        self._t = t

    def _apply(self, m: _m.Measurement) -> tuple[float, int]:
        """A station measurement of object ``m.obj``, whose state is the target's plus (a robot) its
        relative state: one EKF step when the second-order terms over the prior
        (:func:`_station_curvature`) are within ``_IEKF_FRACTION`` of the σ's, else the iterated EKF
        on the object's 6 states (a TLE-grade prior reaches a first pass tens of kilometres off,
        where the range's curvature alone, σ_p²/(2ρ), is hundreds of metres), closed by the EKF
        update linearised at the last iterate, Joseph form over all states."""
        if m.kind == "relative":
            return self._apply_relative(m)
        o = 6 * m.obj
        idx = self._idx.get(m.obj)
        if idx is None:
            idx = self._idx[m.obj] = np.arange(0, 6) if m.obj == 0 else np.r_[0:6, o:o + 6]
        if m.obj == 0:
            xb0 = self._x[0:6].copy()
            Pbb = self._P[0:6, 0:6]
        else:  # the robot's own state and covariance: x_0 + x_r, P_00 + P_rr + P_0r + P_r0
            xb0 = self._x[0:6] + self._x[o:o + 6]
            P = self._P
            Pbb = P[0:6, 0:6] + P[o:o + 6, o:o + 6] + P[0:6, o:o + 6] + P[o:o + 6, 0:6]
        sigma = np.asarray(m.sigma, float)
        r_var = sigma * sigma
        z_pred, H = _m.model(m.kind, xb0, m.geometry)
        pos_var = Pbb[0, 0] + Pbb[1, 1] + Pbb[2, 2]
        y = _m.residual(m.kind, m.z, z_pred)
        if _station_curvature(m, xb0, Pbb) > _IEKF_FRACTION:
            xi = xb0.copy()
            for _ in range(_IEKF_ITERATIONS):
                z_pred, H = _m.model(m.kind, xi, m.geometry)
                y = _m.residual(m.kind, m.z, z_pred) - H @ (xb0 - xi)
                PHt = Pbb @ H.T
                K = np.linalg.solve(H @ PHt + np.diag(r_var), PHt.T).T
                step = xb0 + K @ y - xi
                xi += step
                if np.all(np.abs(H @ step) < 1e-6 * sigma):
                    break
            z_pred, H = _m.model(m.kind, xi, m.geometry)
            y = _m.residual(m.kind, m.z, z_pred) - H @ (xb0 - xi)
        a = _m.AZIMUTH.get(m.kind)
        if a is not None and not _azimuth_usable(H[a, :3], pos_var, sigma[a]):
            keep = np.arange(len(y)) != a
            H, y, r_var = H[keep], y[keep], r_var[keep]
        Hb = H if m.obj == 0 else np.hstack([H, H])  # ∂z/∂x_0 = ∂z/∂x_r for a robot
        nis = _joseph_update(self._x, self._P, idx, np.ascontiguousarray(Hb), y, r_var)
        return float(nis), len(y)

    def _apply_relative(self, m: _m.Measurement) -> tuple[float, int]:
        """The relative sensor of robot ``m.obj``: a function of its relative state alone. One EKF
        step when the second-order terms over the prior relative position variance ``σ_p²``
        (``σ_p²/(2ρ)`` of the range, ``σ_p²/(2ρ²)`` of the angles) are within ``_IEKF_FRACTION`` of
        the σ's; else the iterated EKF (Gauss-Newton on the relative state, started where the
        measurement's range and bearing put the robot: from a kilometre-scale prior at tens of
        metres it would end far from the minimum), whose final step is the EKF update linearised
        at the last iterate, Joseph form over all states, and whose azimuth rule uses the iterate's
        posterior position variance."""
        o = 6 * m.obj
        idx = self._idx.get(-m.obj)
        if idx is None:
            idx = self._idx[-m.obj] = np.arange(o, o + 6)
        sigma = np.asarray(m.sigma, float)
        zero = np.zeros(6)

        def model(xr):  # the target at the origin of the relative state
            z, H = _m.relative(xr, zero)
            return z, np.ascontiguousarray(H[:, :6])

        xb0 = self._x[o:o + 6].copy()
        Pbb = self._P[o:o + 6, o:o + 6]
        pos_var = Pbb[0, 0] + Pbb[1, 1] + Pbb[2, 2]
        z_pred, H = model(xb0)
        rng = z_pred[0]
        if (0.5 * pos_var / rng <= _IEKF_FRACTION * sigma[0]
                and 0.5 * pos_var / rng**2 <= _IEKF_FRACTION * sigma[1:].min()):
            # curvature negligible over the prior: one EKF step
            y = _m.residual("relative", m.z, z_pred)
            r_var = sigma * sigma
            if not _azimuth_usable(H[1, :3], pos_var, sigma[1]):
                y, r_var, H = y[[0, 2]], r_var[[0, 2]], np.ascontiguousarray(H[[0, 2]])
            nis = _joseph_update(self._x, self._P, idx, H, y, r_var)
            return float(nis), len(y)
        keep = np.ones(3, bool)
        rho, az, el = m.z
        start = xb0.copy()
        start[:3] = -rho * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        for attempt in range(2):
            xi = start.copy()
            for _ in range(_IEKF_ITERATIONS):
                z_pred, H = model(xi)
                Hk = H[keep]
                y = _m.residual("relative", m.z, z_pred)[keep] - Hk @ (xb0 - xi)
                PHt = Pbb @ Hk.T
                S = Hk @ PHt + np.diag(sigma[keep] ** 2)
                K = np.linalg.solve(S, PHt.T).T
                step = xb0 + K @ y - xi
                xi += step
                if np.all(np.abs(Hk @ step) < 1e-6 * sigma[keep]):
                    break
            if attempt == 1 or not keep[1]:
                break
            P_post = Pbb - K @ PHt.T
            z_pred, H = model(xi)
            if _azimuth_usable(H[1, :3], P_post[:3, :3].trace(), sigma[1]):
                break
            keep[1] = False
        z_pred, H = model(xi)
        Hk = np.ascontiguousarray(H[keep])
        y = _m.residual("relative", m.z, z_pred)[keep] - Hk @ (xb0 - xi)
        nis = _joseph_update(self._x, self._P, idx, Hk, y, sigma[keep] ** 2)
        return float(nis), int(keep.sum())


def _station_curvature(m: _m.Measurement, x: np.ndarray, P: np.ndarray) -> float:
    """The largest second-order term of a station model over the prior ``P`` (6, 6) of the object
    at ``x``, in units of its σ: ``σ_p²/(2ρ)`` of the range, ``σ_p²/ρ²`` of the angles and
    ``|ρ̇| σ_p²/ρ² + σ_p σ_w/ρ`` of the range rate (``σ_p², σ_w²``: traces of the position and
    velocity blocks; ``ρ`` the range)."""
    g = m.geometry
    rel = g.r_ref + g.C @ x[:3] - g.r_station
    rho = math.sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2])
    pv, wv = P[0, 0] + P[1, 1] + P[2, 2], P[3, 3] + P[4, 4] + P[5, 5]
    sigma = np.asarray(m.sigma, float)
    if m.kind == "laser":
        return 0.5 * pv / rho / sigma[0]
    angles = pv / rho**2 / sigma[_m.ANGLES[m.kind][0]]
    if m.kind == "optical":
        return angles
    rate = abs(m.z[3]) * pv / rho**2 + math.sqrt(pv * wv) / rho
    return max(0.5 * pv / rho / sigma[0], angles, rate / sigma[3])


def _azimuth_usable(grad_p: np.ndarray, pos_var: float, sigma_az: float) -> bool:
    """The azimuth rule (``tetheropt.nav.measurements``): its second-order term over the position
    variance ``pos_var``, ``½ pos_var |∂az/∂p|²``, within ``AZ_CURVATURE_FRACTION`` of its σ."""
    g2 = float(grad_p @ grad_p)
    return g2 > 0.0 and 0.5 * pos_var * g2 <= _m.AZ_CURVATURE_FRACTION * sigma_az


__all__ = ["NavFilter", "hcw_discrete"]
