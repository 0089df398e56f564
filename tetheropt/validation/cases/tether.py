"""The tether's Kelvin-Voigt elements: slack time of a two-mass line, the tension wave's speed,
no force in compression."""

from __future__ import annotations

import math

import numpy as np

from ..check import Check, crossing, make_check
from ..problems import base_problem, simulator


def _two_mass(stretch: float, xi: float, dt: float = 5e-6):
    p = base_problem({"tether.topology": "line", "tether.nodes": 2, "robots.count": 2, "tether.arm_length_m": 1.0,
                      "tether.damping_ratio": xi, "initial.normal": [0.0, 0.0, 1.0],
                      "sim.dt_s": dt, "sim.duration_s": 0.02, "sim.output_rate_hz": 1.0 / dt})
    sim = simulator(p)
    m = sim.model
    l0 = m.rest_length0[0]
    c = sim.state.pos.mean(axis=0)
    u = (sim.state.pos[1] - sim.state.pos[0]) / np.linalg.norm(sim.state.pos[1] - sim.state.pos[0])
    sim.state.pos[0] = c - 0.5 * l0 * (1 + stretch) * u
    sim.state.pos[1] = c + 0.5 * l0 * (1 + stretch) * u
    sim.state.vel[:] = 0.0
    traj = sim.run()
    k = m.EA[0] / l0
    d = m.damping[0]
    mu = m.node_mass[0] * m.node_mass[1] / (m.node_mass[0] + m.node_mass[1])
    x = traj.node_pos[:, 1] - traj.node_pos[:, 0]
    L = np.linalg.norm(x, axis=1)
    rate = np.einsum("ti,ti->t", traj.node_vel[:, 1] - traj.node_vel[:, 0], x / L[:, None])
    unclamped = k * (L - l0) + d * rate  # the Kelvin-Voigt tension before its clamp at zero
    return traj, k, d, mu, l0, crossing(traj.t, unclamped), p


def check_slack_time() -> Check:
    """Undamped two-mass line released at 1 % stretch: tension vanishes at π/2 √(μ/k)."""
    traj, k, d, mu, l0, t_slack, p = _two_mass(0.01, 0.0)
    h = p.sim.dt_s
    w = math.sqrt(k / mu)
    expected = 0.5 * math.pi / w
    tol = h + expected * (w * h) ** 2 / 24.0  # half-step stagger of symplectic Euler + its frequency error
    return make_check("slack_time",
                      "released pre-stretched 2-mass line (ξ=0) goes slack after a quarter period π/2 √(μ/k),"
                      " μ = m1 m2/(m1+m2)",
                      t_slack * 1e3, expected * 1e3, tol * 1e3, "ms",
                      f"k = {k:.5g} N/m, μ = {mu:.5g} kg; tolerance h + (T/4)(ωh)²/24, h = {h:.3g} s")


def check_slack_time_damped() -> Check:
    """Damped two-mass line: tension k s + d ṡ first vanishes where the damped solution says."""
    from scipy.optimize import brentq

    xi = 20.0  # material ξ of eq. 3 is per element mass; the 3 kg robots see ζ = ξ √(m_e / μ)
    traj, k, d, mu, l0, t_slack, p = _two_mass(0.01, xi)
    h = p.sim.dt_s
    w = math.sqrt(k / mu)
    z = d / (2.0 * math.sqrt(k * mu))
    wd = w * math.sqrt(1.0 - z * z)
    s0 = 0.01 * l0

    def tension(t):  # μ s̈ + d ṡ + k s = 0, s(0) = s0, ṡ(0) = 0
        e = math.exp(-z * w * t)
        s = s0 * e * (math.cos(wd * t) + z * w / wd * math.sin(wd * t))
        sd = -s0 * e * (w * w / wd) * math.sin(wd * t)
        return k * s + d * sd

    expected = brentq(tension, 1e-9, 0.5 * math.pi / wd)
    tol = h + expected * (w * h) ** 2 / 24.0
    return make_check("slack_time_damped",
                      "damped 2-mass line: Kelvin-Voigt tension k s + d ṡ first reaches 0 where the damped"
                      " oscillator's solution says (before s = 0)",
                      t_slack * 1e3, expected * 1e3, tol * 1e3, "ms",
                      f"mode damping ratio ζ = {z:.3f}; undamped quarter period {0.5e3 * math.pi / w:.5g} ms")


def check_tension_wave() -> Check:
    """A velocity step at one end of a 101-node line: the tension front travels at √(E/ρ)."""
    nodes, length, v = 101, 10.0, 1.0
    dt = 2e-6
    p = base_problem({"tether.topology": "line", "tether.nodes": nodes, "robots.count": 2,
                      "tether.arm_length_m": length, "tether.damping_ratio": 0.0, "sim.dt_s": dt,
                      "sim.duration_s": 2.4e-3, "sim.output_rate_hz": 1.0 / dt})
    sim = simulator(p)
    u = sim.state.pos[0] - sim.state.pos[-1]
    sim.state.vel[0] = v * u / np.linalg.norm(u)  # the end robot pulls away from the line
    traj = sim.run()
    tet = p.tether
    c = math.sqrt(tet.E_pa / tet.rho_kg_m3)
    l0 = length / (nodes - 1)
    j = 80  # element j joins nodes j and j+1; its centre is (j + ½) l0 from the pulled end
    x = (j + 0.5) * l0
    plateau = tet.area_m2 * math.sqrt(tet.E_pa * tet.rho_kg_m3) * v  # impedance ρ A c × v
    t_half = crossing(traj.t, 0.5 * plateau - traj.tension[:, j])
    expected = x / c
    # the lumped chain's front is an Airy profile of width (j/8)^{1/3} elements, l0/c each
    airy = (j / 8.0) ** (1.0 / 3.0) * l0 / c
    tol = airy + 2 * dt
    # the half level of ∫_X^∞ Ai lies at X = −0.4096: the front's half point lags x/c by 0.41 widths
    airy_pred = expected + 0.4096029560737012 * airy
    return make_check("tension_wave",
                      "tension front of a velocity step reaches an element at distance x after x/√(E/ρ)"
                      " (lumped chain: l0√(k/m) = √(E/ρ)); arrival = half the impedance tension ρAc·v",
                      t_half * 1e3, expected * 1e3, tol * 1e3, "ms",
                      f"x = {x:.3g} m, c = {c:.5g} m/s, measured front speed {x / t_half:.5g} m/s;"
                      f" plateau ρAcv = {plateau:.3g} N, peak {traj.tension[:, j].max():.3g} N;"
                      f" tolerance (j/8)^(1/3) l0/c + 2h; Airy-front prediction of the half point"
                      f" {airy_pred * 1e3:.5g} ms (measured − that = {(t_half - airy_pred) * 1e6:+.2f} µs)")


def check_compression_force_free() -> Check:
    """A line shorter than its rest length carries exactly zero tension; its nodes fly straight."""
    p = base_problem({"tether.topology": "line", "tether.nodes": 6, "robots.count": 2, "tether.arm_length_m": 1.0,
                      "sim.dt_s": 1e-5, "sim.duration_s": 0.1})
    sim = simulator(p)
    s = sim.state
    c = s.pos.mean(axis=0)
    rng = np.random.default_rng(1)
    s.pos[:] = c + 0.5 * (s.pos - c) + rng.normal(0.0, 0.01, s.pos.shape)  # every element ≈ l0/2
    s.vel[:] = rng.normal(0.0, 0.1, s.vel.shape)
    x0, v0 = s.pos.copy(), s.vel.copy()
    traj = sim.run()
    ballistic = x0[None] + traj.t[:, None, None] * v0[None]
    dev = float(np.abs(traj.node_pos - ballistic).max())
    vel_dev = float(np.abs(traj.node_vel - v0[None]).max())
    t_max = float(np.abs(traj.tension).max())
    L = np.linalg.norm(np.diff(traj.node_pos, axis=1), axis=2)
    slack = bool((L < traj.rest_length).all())
    return make_check("compression_force_free",
                      "a rope cannot push: elements shorter than l0 carry tension exactly 0 and the nodes move"
                      " ballistically (max |x − (x0 + v0 t)|)",
                      dev, 0.0, 1e-12, "m",
                      f"max tension {t_max:g} N, max |v − v0| {vel_dev:g} m/s, all elements slack: {slack}",
                      extra_ok=(t_max == 0.0 and vel_dev == 0.0 and slack))
