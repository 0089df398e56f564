"""Navigation filter benchmark: one radar update and one 50 Hz prediction of the joint EKF
(``tetheropt.nav.filter.NavFilter``) against ``filterpy.kalman.ExtendedKalmanFilter`` on the same
model.

Case: target + 4 robots (30 states), a dense covariance (the cross terms of a filter that has
seen relative measurements), one radar measurement (range, azimuth, elevation, range rate) of
robot 2 from a station at 40° elevation, 1000 km away, at the filter's time.

Rows, µs per call, each call timed on its own (``time.perf_counter_ns``), ``--calls`` calls per
run from the same prior (restored untimed), medians over ``--repeat`` runs, ours and filterpy
interleaved (``timing.interleaved``: the same load):

- ``update``: ``NavFilter.update(measurement)`` (the radar model, the residual, the azimuth rule,
  the sparse Joseph update, the bookkeeping) against the radar model evaluated once, its ``H``
  placed in a (4, 30) matrix, ``R = diag(σ²)`` and ``ExtendedKalmanFilter.update`` (dense
  Joseph form) with them and the angle-wrapping residual;
- ``update_algebra``: the linear algebra alone, given ``z_pred`` and ``H``: the compiled kernel
  against ``ExtendedKalmanFilter.update``;
- ``predict``: ``NavFilter.predict(t + 0.02 s)`` (step cached) against
  ``ExtendedKalmanFilter.predict`` with ``F = Φ``, ``B = Γ``, ``Q`` of the same step over the 30
  states (block diagonal) and the same input;
- ``predict_miss`` (ours only): a prediction over a step size not cached (its process noise by quadrature);
- ``late_update`` (ours only): a radar update 0.3 s late at 50 Hz (the replay of 15 steps and 3
  measurements).

Both sides' posteriors are checked equal (x and P to 1e-9 of their scale) before the timings.
Writes ``benchmarks/results/nav_filter.json`` (untracked). Run:
``.venv/bin/python benchmarks/nav_filter.py [--repeat 15] [--calls 200]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from timing import ROOT, interleaved, write_results

from tetheropt.nav import measurements as meas
from tetheropt.nav.filter import NavFilter, _joseph_update, hcw_discrete
from tetheropt.nav.measurements import Geometry
from tetheropt.orbit import MU_EARTH_M3_S2, R_EARTH_M, mean_motion_rad_s

N_OBJ = 5
N = 6 * N_OBJ
OBJ = 2
DT_S = 0.02
SIGMA = np.array([10.0, 2e-4, 2e-4, 0.05])


def scene(seed: int = 0):
    """``(n, x0 (5, 6), P0 (30, 30), geometry, measurement of robot 2)``."""
    rng = np.random.default_rng(seed)
    n = mean_motion_rad_s(500e3)
    a = R_EARTH_M + 500e3
    v = math.sqrt(MU_EARTH_M3_S2 / a)
    r_ref = np.array([a, 0.0, 0.0])
    v_ref = np.array([0.0, v * math.cos(0.9), v * math.sin(0.9)])
    el, az = math.radians(40.0), math.radians(30.0)
    up = np.array([1.0, 0.0, 0.0])
    east = np.array([0.0, 1.0, 0.0])
    north = np.cross(up, east)
    los = 1e6 * (math.cos(el) * (math.sin(az) * east + math.cos(az) * north) + math.sin(el) * up)
    r_s = r_ref - los
    r_s *= R_EARTH_M / np.linalg.norm(r_s)  # on the ground, the line of sight about as above
    up = r_s / np.linalg.norm(r_s)
    east = np.cross([0.0, 0.0, 1.0], up)
    east /= np.linalg.norm(east)
    north = np.cross(up, east)
    g = Geometry(r_ref, v_ref, r_s, np.cross([0.0, 0.0, 7.2921159e-5], r_s), np.column_stack([east, north, up]))
    x0 = rng.standard_normal((N_OBJ, 6)) * [50, 50, 50, 0.05, 0.05, 0.05]
    L = rng.standard_normal((N, N)) * 0.3
    sd = np.tile([30.0, 30.0, 30.0, 0.03, 0.03, 0.03], N_OBJ)
    P0 = (np.eye(N) + L @ L.T / N) * np.outer(sd, sd)
    x_true = x0[OBJ] + rng.standard_normal(6) * [30, 30, 30, 0.03, 0.03, 0.03]
    m = meas.measure("radar", x_true, g, SIGMA, 0.0, rng, t_s=0.0, station=0, obj=OBJ)
    return n, x0, P0, g, m


def _time_us(fn, reset, calls: int) -> float:
    ts = []
    for _ in range(calls):
        reset()
        t = time.perf_counter_ns()
        fn()
        ts.append(time.perf_counter_ns() - t)
    return statistics.median(ts) / 1e3


class Ours:
    def __init__(self, n, x0, P0):
        self.n, self.x0, self.P0 = n, x0, P0
        self.f = NavFilter(n, x0, P0, 1e-4, max_latency_s=1.0)

    def reset(self):
        f = self.f
        f._x[:] = f._T @ self.x0.reshape(-1)  # the filter keeps the target and the relative states
        f._P[:] = f._T @ self.P0 @ f._T.T
        del f._events[1:]
        del f._keys[1:]
        f._done = 1
        f._t = 0.0


class Filterpy:
    def __init__(self, n, x0, P0):
        self.x0, self.P0 = x0.reshape(-1), P0
        self.ekf = ExtendedKalmanFilter(N, 4)
        phi, gam, q1 = hcw_discrete(n, DT_S)
        self.ekf.F = np.kron(np.eye(N_OBJ), phi)
        self.ekf.B = np.kron(np.eye(N_OBJ), gam)
        self.ekf.Q = np.kron(np.eye(N_OBJ), 1e-8 * q1)
        self.u = np.zeros(3 * N_OBJ)

    def reset(self):
        self.ekf.x = self.x0.copy()
        self.ekf.P = self.P0.copy()


def _residual(a, b):
    return meas.residual("radar", a, b)


def filterpy_update(fp: Filterpy, m, g):
    z_pred, Hb = meas.radar(fp.ekf.x[6 * OBJ:6 * OBJ + 6], g)
    H = np.zeros((4, N))
    H[:, 6 * OBJ:6 * OBJ + 6] = Hb
    fp.ekf.update(m.z, lambda x: H, lambda x: z_pred, R=np.diag(m.sigma**2), residual=_residual)


def check_same(n, x0, P0, g, m):
    """Both posteriors of the update and of the prediction agree."""
    ours, fp = Ours(n, x0, P0), Filterpy(n, x0, P0)
    ours.reset()
    fp.reset()
    ours.f.update(m)
    filterpy_update(fp, m, g)
    x, P = ours.f.estimate()
    assert ours.f.nis_dof == 4
    np.testing.assert_allclose(x.reshape(-1), fp.ekf.x, rtol=0, atol=1e-9 * np.abs(fp.ekf.x).max())
    np.testing.assert_allclose(P, fp.ekf.P, rtol=0, atol=1e-9 * np.abs(fp.ekf.P).max())
    ours.reset()
    fp.reset()
    ours.f.predict(DT_S)
    fp.ekf.predict(fp.u)
    x, P = ours.f.estimate()
    np.testing.assert_allclose(x.reshape(-1), fp.ekf.x, rtol=0, atol=1e-9 * np.abs(fp.ekf.x).max())
    np.testing.assert_allclose(P, fp.ekf.P, rtol=0, atol=1e-9 * np.abs(fp.ekf.P).max())


def late_case(n, x0, P0, g, m):
    """A filter 0.3 s past the measurement, with 3 measurements in between: (filter, a fresh copy)."""
    f = NavFilter(n, x0, P0, 1e-4, max_latency_s=1.0)
    rng = np.random.default_rng(3)
    for k in range(1, 16):
        f.predict(k * DT_S)
        if k % 5 == 0:
            f.update(meas.measure("radar", x0[1], g, SIGMA, 0.0, rng, t_s=k * DT_S - 0.007, obj=1))
    return f


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "nav_filter.json"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    n, x0, P0, g, m = scene()
    check_same(n, x0, P0, g, m)
    ours, fp = Ours(n, x0, P0), Filterpy(n, x0, P0)
    late_m = meas.Measurement(t_s=0.3 - 0.3, arrival_s=0.3, kind="radar", station=0, obj=OBJ, z=m.z, sigma=m.sigma,
                              geometry=g)
    z_pred, Hb = meas.radar(x0[OBJ], g)
    y = meas.residual("radar", m.z, z_pred)
    idx = np.arange(6 * OBJ, 6 * OBJ + 6)
    r_var = m.sigma**2
    H = np.zeros((4, N))
    H[:, idx] = Hb
    # what the filter's own algebra touches: a robot's station measurement depends on the target's
    # state and the robot's relative one, the same rows on both blocks
    idx_kept = idx if OBJ == 0 else np.r_[0:6, idx]
    Hb_kept = Hb if OBJ == 0 else np.ascontiguousarray(np.hstack([Hb, Hb]))
    R = np.diag(r_var)
    rng = np.random.default_rng(9)

    def ours_run():
        row = {"update": _time_us(lambda: ours.f.update(m), ours.reset, args.calls),
               "update_algebra": _time_us(lambda: _joseph_update(ours.f._x, ours.f._P, idx_kept, Hb_kept, y, r_var),
                                          ours.reset, args.calls),
               "predict": _time_us(lambda: ours.f.predict(DT_S), ours.reset, args.calls),
               "predict_miss": _time_us(lambda: ours.f.predict(rng.uniform(0.001, 0.019)), ours.reset,
                                        max(args.calls // 10, 5))}
        state = {}

        def late_reset():
            state["f"] = late_case(n, x0, P0, g, m)

        row["late_update"] = _time_us(lambda: state["f"].update(late_m), late_reset, max(args.calls // 10, 5))
        return row, None

    def filterpy_run(_):
        return {"update": _time_us(lambda: filterpy_update(fp, m, g), fp.reset, args.calls),
                "update_algebra": _time_us(lambda: fp.ekf.update(m.z, lambda x: H, lambda x: z_pred, R=R,
                                                                 residual=_residual), fp.reset, args.calls),
                "predict": _time_us(lambda: fp.ekf.predict(fp.u), fp.reset, args.calls)}

    o, b, wall = interleaved(args.repeat, ours_run, filterpy_run)
    rows = []
    for key in ("update", "update_algebra", "predict", "predict_miss", "late_update"):
        row = {"case": key, "ours_us": o[key], "filterpy_us": b.get(key)}
        row["ratio"] = None if row["filterpy_us"] is None else o[key] / b[key]
        rows.append(row)
        base = "" if row["ratio"] is None else f" | filterpy {b[key]:8.2f} µs | ours/filterpy {row['ratio']:.3f}"
        print(f"{key:15s} | ours {o[key]:8.2f} µs{base}")
    out = write_results(args.out, [dict(r, case_wall_s=wall, load_after=os.getloadavg()) for r in rows],
                        args.repeat, load0)
    print(f"medians of {args.repeat} interleaved runs of {args.calls} calls; {wall:.1f} s; load before "
          f"{load0[0]:.2f}; wrote {out}")


if __name__ == "__main__":
    main()
