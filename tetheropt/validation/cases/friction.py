"""Friction (Anderson law, eq. 9): sliding, sticking, rolling."""

from __future__ import annotations

import math

import numpy as np

from ...problem import Problem
from ..check import Check, make_check
from ..problems import base_problem, simulator


def check_sliding_friction() -> Check:
    """A robot pressed onto a face with force F slides to rest decelerating at μ_d F / m."""
    F, v0, mass, K = 10.0, 1.0, 3.0, 1e6
    p = base_problem({"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.mass_kg": mass,
                      "robots.max_thrust_n": 2 * F,
                      "target.shape": "box", "target.size_m": 4.0, "target.mass_kg": 1e9,
                      "contact.stiffness": K, "contact.restitution": 0.3, "contact.damping_model": "calibrated",
                      "sim.dt_s": 1e-4, "sim.duration_s": 0.5, "sim.output_rate_hz": 1000.0,
                      "sim.control_rate_hz": 100.0})
    sim = simulator(p)
    r = p.robots.radius_m
    depth = (F / K) ** (1.0 / p.contact.exponent)  # static equilibrium K δ^n = F
    sim.state.pos[0] = [-1.0, 2.0 + r - depth, 0.0]  # on the +y face, sliding along +x
    sim.state.vel[0] = [v0, 0.0, 0.0]
    traj = sim.run(controller=lambda t, obs: np.array([[0.0, -F, 0.0]]))
    vx = traj.node_vel[:, 0, 0]
    sel = (vx < 0.9 * v0) & (vx > 0.2 * v0)
    slope = np.polyfit(traj.t[sel], vx[sel], 1)[0]
    expected = p.friction.dynamic * F / mass
    return make_check("sliding_friction",
                      "a sphere pressed on a face by F and sliding (v ≫ v_s) decelerates at μ_d F / m"
                      " (Anderson law, eq. 9, at large slip)",
                      -slope, expected, 0.02 * expected, "m/s²",
                      f"F = {F:g} N, m = {mass:g} kg, μ_d = {p.friction.dynamic}; fitted over"
                      f" {0.9 * v0:g} > v > {0.2 * v0:g} m/s; speed at the end {abs(vx[-1]):.2g} m/s")


def _pressed_body(mass: float, pull: float, dt: float, attitude: str = "held"):
    """A body of ``mass`` (1 cm sphere, no grip) resting on a 400 m box (1e9 kg, free space), pressed
    with 1 N and pulled along the face with ``pull`` N from t = 0.1 s. Returns (traj, problem)."""
    p = base_problem({"robots.attitude": attitude, "tether.topology": "none", "robots.count": 1, "tether.nodes": 1,
                      "robots.mass_kg": mass,
                      "robots.radius_m": 0.01, "robots.grip": False, "robots.max_thrust_n": 10.0,
                      "target.shape": "box", "target.size_m": 400.0, "target.mass_kg": 1e9,
                      "orbit.dynamics": "free", "contact.stiffness": 1e6, "aero.density_kg_m3": 0.0,
                      "sim.dt_s": dt, "sim.duration_s": 0.2, "sim.output_rate_hz": 1000.0})
    sim = simulator(p)
    sim.state.pos[0] = [0.0, -200.0 - 0.01 + (1.0 / 1e6) ** (1.0 / p.contact.exponent), 0.0]  # K δ^n = 1 N
    sim.state.vel[0] = 0.0
    return sim.run(lambda t, obs: np.array([[pull if t >= 0.1 else 0.0, 1.0, 0.0]])), p


def _creep_speed(p: Problem, ratio: float) -> float:
    """Slip speed at which eq. 9 (f_N = 1) gives ``ratio``: the creep the regularised law allows."""
    from ...sim.kernels import anderson_friction

    f = p.friction
    law = (f.static, f.dynamic, f.stribeck_velocity_m_s, f.exponent, f.slope_s_m)
    grid = np.geomspace(1e-12, 1.0, 2000)  # eq. 9 rises (tanh) to a peak near μ_s, then falls to μ_d
    lo, hi = 0.0, float(grid[np.argmax([anderson_friction(1.0, v, *law) for v in grid])])
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if anderson_friction(1.0, mid, *law) < ratio else (lo, mid)
    return hi


def check_friction_stick() -> Check:
    """Static friction holds a 1 g body and a 73 mg node (0.6 N pull, 1 N press) at two steps."""
    worst, rows, creep = 0.0, [], math.nan
    for mass in (1e-3, 7.3e-5):
        for dt in (1e-5, 2.5e-6):
            traj, p = _pressed_body(mass, 0.6, dt)
            creep = _creep_speed(p, 0.6)
            vmax = float(np.abs(traj.node_vel[traj.t >= 0.1, 0, 0]).max())
            worst = max(worst, vmax)
            rows.append(f"{mass * 1e3:g} g @ {dt * 1e6:g} µs: {vmax:.2g} m/s")
    return make_check("friction_stick",
                      "a body pressed with 1 N and pulled with 0.6 N < μ_s·1 N sticks at any step: its slip"
                      " speed stays below eq. 9's own creep speed (where eq. 9 gives 0.6 N)",
                      worst, 0.0, creep, "m/s", "; ".join(rows))


def check_friction_slide() -> Check:
    """Pulled with 0.8 N > μ_s·1 N the body slides at (0.8 − μ_d·1 N)/m (eq. 9 at large slip)."""
    worst, rows = 0.0, []
    for mass in (1e-3, 7.3e-5):
        for dt in (1e-5, 2.5e-6):
            traj, p = _pressed_body(mass, 0.8, dt)
            sel = traj.t >= 0.15
            a = float(np.polyfit(traj.t[sel], traj.node_vel[sel, 0, 0], 1)[0])
            expected = (0.8 - p.friction.dynamic) / mass
            worst = max(worst, abs(a / expected - 1.0))
            rows.append(f"{mass * 1e3:g} g @ {dt * 1e6:g} µs: {a:.5g} m/s² (expected {expected:.5g})")
    return make_check("friction_slide",
                      "a body pressed with 1 N and pulled with 0.8 N > μ_s·1 N slides with acceleration"
                      " (0.8 − μ_d) / m: max relative error over masses and steps",
                      worst, 0.0, 0.01, "rel", "; ".join(rows))


def check_rolling_sphere() -> Check:
    """A free sphere pulled at its centre along a face rolls without slipping: a = F / (1.4 m)."""
    worst, rows, slip_max = 0.0, [], 0.0
    for dt in (1e-5, 2.5e-6):
        traj, p = _pressed_body(1e-3, 0.6, dt, attitude="free")
        sel = traj.t >= 0.15
        a = float(np.polyfit(traj.t[sel], traj.node_vel[sel, 0, 0], 1)[0])
        expected = 0.6 / (1.4 * 1e-3)  # I = ⅖ m r²: F = (m + I/r²) a
        # the contact point, ρ above the centre towards the −y face, is at rest: v_x − ω_z ρ = 0
        v = traj.node_vel[-1, 0, 0]
        slip = abs(v - traj.robot_omega[-1, 0, 2] * p.robots.radius_m)
        worst = max(worst, abs(a / expected - 1.0))
        slip_max = max(slip_max, slip / abs(v))
        rows.append(f"{dt * 1e6:g} µs: {a:.5g} m/s² (expected {expected:.5g}), contact-point slip {slip:.2g} m/s"
                    f" at v = {v:.3g} m/s")
    return make_check("rolling_sphere",
                      "a solid sphere (robots.attitude = free, I = ⅖ m r²) pulled at its centre with 0.6 N on a"
                      " face, pressed with 1 N, rolls without slipping (friction 0.17 N < μs f_N): a = F / (1.4 m),"
                      " contact point at rest (v + ω × r = 0 to 1e-6 of v)",
                      worst, 0.0, 0.01, "rel", "; ".join(rows), extra_ok=slip_max < 1e-6)
