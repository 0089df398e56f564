"""Grippers: closing on a slow touch, riding the anchor, holding and letting go."""

from __future__ import annotations

import math

import numpy as np

from ...orbit import quat_matrix
from ..check import Check, make_check
from ..problems import GRIP, base_problem, shipped_problem, simulator


def _grip_sim(v_touch: float = 0.05):
    p = base_problem(GRIP)
    sim = simulator(p)
    w = p.target.angular_velocity_rad_s
    r = np.array([0.5 + p.robots.radius_m + 0.001, 0.0, 0.0])  # just off the +x face
    sim.state.pos[0] = r
    sim.state.vel[0] = np.cross(w, r) - v_touch * np.array([1.0, 0.0, 0.0])  # co-moving, closing slowly
    return p, sim


def _anchor_distance(traj, anchor_b):
    R = quat_matrix(traj.target_quat)
    a = traj.target_pos + np.einsum("tij,j->ti", R, anchor_b)
    return np.linalg.norm(traj.robot_pos[:, 0] - a, axis=1)


def check_grip_follow() -> Check:
    """A slow touch closes the gripper; the robot then rides its body-fixed anchor on the tumbling target."""
    v = 0.05
    p, sim = _grip_sim(v)
    traj = sim.run(duration_s=1.5)
    grips = [e for e in traj.events if e["kind"] == "grip"]
    releases = [e for e in traj.events if e["kind"] == "release"]
    k0 = int(np.searchsorted(traj.t, grips[0]["t"])) + 1 if grips else len(traj.t)
    dist = _anchor_distance(traj, sim.state.grip_anchor[0])[k0:]
    rob = p.robots
    wg = math.sqrt(rob.grip_stiffness_n_m / rob.mass_kg)
    w = float(np.linalg.norm(p.target.angular_velocity_rad_s))
    # critically damped mount: excursion after a touch at v is ≤ v/(e ω_g) < v/ω_g; plus the
    # centripetal load m ω² r that the spring carries while the target turns
    v_touch = grips[0]["value"] if grips else v  # the relative speed at the touch (event value)
    bound = max(v, v_touch) / wg + rob.mass_kg * w * w * 0.7 / rob.grip_stiffness_n_m
    measured = float(dist.max()) if dist.size else math.nan
    turned = math.degrees(w * (traj.t[-1] - (grips[0]["t"] if grips else 0.0)))
    return make_check("grip_follow",
                      "a robot touching slower than grip_max_speed grips (event 'grip') and then stays at its"
                      " body-fixed anchor while the target tumbles: max |x − anchor| ≤ v/ω_g + mω²r/k_g",
                      measured, 0.0, bound, "m",
                      f"{len(grips)} grip event(s) (touch speed {grips[0]['value'] if grips else math.nan:.3g} m/s),"
                      f" {len(releases)} release(s); target turned {turned:.0f}° while gripped",
                      extra_ok=(len(grips) == 1 and not releases))


def check_grip_release() -> Check:
    """A pull below grip_strength_n holds; above it the gripper lets go at a load ≥ the strength."""
    p, sim = _grip_sim()
    S = p.robots.grip_strength_n
    t_hold, t_pull = 0.2, 0.6

    def pull(t, obs):
        R = quat_matrix(obs.target_quat)
        f = 0.0 if t < t_hold else (0.8 * S if t < t_pull else 1.2 * S)
        return (f * R[:, 0])[None, :]  # along the gripped +x face's outward normal

    traj = sim.run(controller=pull, duration_s=1.0)
    grips = [e for e in traj.events if e["kind"] == "grip"]
    releases = [e for e in traj.events if e["kind"] == "release"]
    early = [e for e in releases if e["t"] < t_pull]
    load = releases[0]["value"] if releases else math.nan
    # release within the first few steps of the pull: load between S and S plus one step's growth
    ok = bool(grips) and not early and bool(releases) and load >= S
    return make_check("grip_release",
                      "a gripper holds a 0.8×strength pull and lets go under a 1.2×strength pull at a load"
                      " ≥ grip_strength_n (event 'release' value)",
                      load, S, 0.2 * S, "N",
                      f"{len(grips)} grip(s), releases at t = {[round(e['t'], 4) for e in releases]} s"
                      f" (pull above strength from {t_pull} s), {len(early)} release(s) below strength",
                      extra_ok=ok)


def _landing(v: float, dt: float, strength: float = 200.0, pull: float = 1.0):
    """One robot of the physical variant lands at v on the cube's −y face (physical Hertz contact),
    then pulls away with ``pull`` N from 0.2 s after the touch for 1 s. Returns (traj, grip events,
    release events)."""
    p = shipped_problem("paper_capture_physical", {
        "tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "sim.dt_s": dt,
        "robots.grip_strength_n": strength, "initial.velocity_m_s": [0.0, v, 0.0],
        "aero.density_kg_m3": 0.0, "sim.output_rate_hz": 200.0})
    sim = simulator(p)
    gap, t_touch = 0.005, 0.02
    half = 0.5 * p.target.size_m
    sim.state.pos[0] = [0.0, -half - p.robots.radius_m - v * t_touch - gap, 0.0]
    sim.state.vel[0] = [0.0, v, 0.0]
    t_pull = t_touch + gap / v + 0.2
    traj = sim.run(lambda t, obs: np.array([[0.0, -pull if t >= t_pull else 0.0, 0.0]]), duration_s=t_pull + 1.0)
    return traj, [e for e in traj.events if e["kind"] == "grip"], [e for e in traj.events if e["kind"] == "release"]


def check_grip_landing() -> Check:
    """A robot landing at 0.5-2 m/s on the physical contact grips and holds a 1 N pull for 1 s."""
    rows, bad = [], 0
    for dt in (1e-6, 5e-7):
        for v in (0.5, 1.0, 2.0):
            traj, grips, releases = _landing(v, dt)
            bad += len(releases) + (len(grips) != 1)
            rows.append(f"{v:g} m/s @ {dt * 1e6:g} µs: {len(grips)} grip, {len(releases)} release")
    return make_check("grip_landing",
                      "a gripper closes at a touch slower than grip_max_speed and holds through the landing's"
                      " rebound and a 1 N pull for 1 s: the mount's transmitted force stays below"
                      " grip_strength_n (count of runs with a release or without exactly one grip)",
                      float(bad), 0.0, 0.0, "runs", "; ".join(rows))


def check_grip_limits() -> Check:
    """A pull above grip_strength_n tears the gripper off; a touch above grip_max_speed does not grip."""
    traj, grips, releases = _landing(1.0, 1e-6, strength=0.5)
    torn = bool(grips) and bool(releases) and releases[0]["value"] >= 0.5
    traj4, grips4, _ = _landing(4.0, 1e-6)
    return make_check("grip_limits",
                      "grip_strength_n 0.5 N under a 1 N pull: released at a load ≥ 0.5 N; a 4 m/s touch"
                      " (grip_max_speed 3 m/s) does not grip (number of grips at 4 m/s)",
                      float(len(grips4)), 0.0, 0.0, "grips",
                      f"0.5 N gripper: {len(grips)} grip, release load"
                      f" {releases[0]['value'] if releases else math.nan:.3g}"
                      f" N at t = {releases[0]['t'] if releases else math.nan:.4g} s",
                      extra_ok=torn)
