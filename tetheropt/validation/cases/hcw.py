"""Hill-Clohessy-Wiltshire free drift against the closed-form state transition."""

from __future__ import annotations

import math

import numpy as np

from ...orbit import hcw_matrices, hcw_stm
from ..check import Check, make_check
from ..problems import base_problem, simulator


def _se_map(n: float, h: float) -> np.ndarray:
    """One-step matrix of the kernels' semi-implicit Euler for HCW free drift (state [r, v])."""
    A, _ = hcw_matrices(n)  # ẋ = A x, x = [r, v]
    kick = np.eye(6)
    kick[3:6, :] += h * A[3:6, :]  # v += h v̇(r, v), then r += h v
    drift = np.eye(6)
    drift[0:3, 3:6] = h * np.eye(3)
    return drift @ kick


def check_hcw_drift() -> Check:
    """A lone robot in free drift for one orbit against the closed-form HCW state transition."""
    dt, periods = 1.0, 1.0
    p = base_problem({"orbit.dynamics": "hcw", "tether.topology": "none", "tether.nodes": 1, "robots.count": 1,
                      "sim.dt_s": dt, "sim.output_rate_hz": 0.01, "sim.control_rate_hz": 0.01})
    n = p.orbit.mean_motion_rad_s
    T = round(periods * 2 * math.pi / n / dt) * dt
    x0 = np.array([10.0, -50.0, 5.0, 0.01, -0.02, 0.005])
    sim = simulator(p)
    sim.state.pos[0], sim.state.vel[0] = x0[:3], x0[3:]
    sim.run(duration_s=T)
    got = np.concatenate([sim.state.pos[0], sim.state.vel[0]])
    ref = hcw_stm(n, T) @ x0
    err = float(np.linalg.norm(got[:3] - ref[:3]))
    steps = int(round(T / dt))
    se = np.linalg.matrix_power(_se_map(n, dt), steps) @ x0
    predicted = float(np.linalg.norm(se[:3] - ref[:3]))  # the O(h) error of the scheme itself
    tol = 1.5 * predicted + 1e-6
    return make_check("hcw_drift",
                      "free drift of a lone robot under HCW matches the closed-form Clohessy-Wiltshire"
                      " state-transition matrix after one orbit: |r_sim − Φ(T) x0|",
                      err, 0.0, tol, "m",
                      f"T = {T:.0f} s, h = {dt:g} s (n h = {n * dt:.2e}); O(h) error of semi-implicit Euler"
                      f" predicted from its one-step map: {predicted:.3g} m (tolerance 1.5×); |r0| = 51 m")
