"""The active capture controller (:mod:`tetheropt.capture`) and the capture it flies.

The controller is tested on observations built by hand (what it commands in each phase, from what
a robot senses), and in the simulator on the paper's capture (slow): the 15 m/s impact taken up
by the clutches and the robots docked, the tension far below the breaking load.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.capture import CaptureController, controller_for
from tetheropt.errors import ProblemError
from tetheropt.sim import Command, Observation

R = 4


def _obs(t, tension=0.0, contact=0, grip=0, arm=2.0, speed=0.0):
    z = np.zeros((R, 3))
    v = np.tile([0.0, speed, 0.0], (R, 1))
    return Observation(t=t, robot_pos=z, robot_vel=v, node_pos=z, node_vel=z, target_pos=np.zeros(3),
                       target_vel=np.zeros(3), target_quat=np.array([1.0, 0, 0, 0]), target_omega=np.zeros(3),
                       grip=np.full(R, grip), arm_length=np.full(R, arm), reel_tension=np.full(R, tension),
                       stored_length=np.full(R, 3.0), contact=np.full(R, contact))


@pytest.fixture
def active():
    return load_problem("problems/paper_capture.toml", {"capture.mode": "active", "capture.brake": "energy",
                                                       "capture.brake_clutch_n": 300.0, "capture.dock": "reel"})


def test_flight_locks_the_reels_and_arms_the_grippers(active):
    """Before any impact nothing moves: no thrust, no reeling, clutches at the hardware's setting."""
    ctl = CaptureController(active)
    cmd = ctl(0.0, _obs(0.0))
    assert isinstance(cmd, Command) and cmd.thrust.shape == (R, 3) and not cmd.thrust.any()
    assert not cmd.reel_rate.any() and cmd.grip.all()
    assert np.all(cmd.clutch == active.reels.clutch_tension_n)


def test_phases_follow_what_the_robots_sense(active):
    """An impact (reel tension above contact_tension_n) drops the clutches to the pass setting;
    after pass_time_s they brake (each set to stop its robot within a share of its stored tether,
    capped at brake_clutch_n); an arm that stopped paying out reels in; a gripping robot's
    clutch slips below its grip strength so that its own arm cannot tear it off."""
    c = active.capture
    ctl = CaptureController(active)
    ctl(0.0, _obs(0.0))
    cmd = ctl(0.02, _obs(0.02, tension=c.contact_tension_n + 1.0, arm=2.1))
    assert np.all(cmd.clutch == c.pass_clutch_n) and not cmd.reel_rate.any()
    t = 0.02 + c.pass_time_s
    cmd = ctl(t, _obs(t, tension=150.0, arm=2.5, speed=12.0))  # still paying out: braking
    # energy brake: ½ m v² taken out over brake_store_share of the 3 m stored, T = m v² / (2 η s)
    expected = active.robots.mass_kg * 12.0**2 / (2 * c.brake_store_share * 3.0)
    assert c.brake == "energy" and c.pass_clutch_n < expected < c.brake_clutch_n
    assert np.allclose(cmd.clutch, expected) and not cmd.reel_rate.any()
    cmd = ctl(t + 0.01, _obs(t + 0.01, tension=150.0, arm=2.6, speed=30.0))  # more than the store allows
    assert np.all(cmd.clutch == c.brake_clutch_n)
    fixed = CaptureController(load_problem("problems/paper_capture.toml", {"capture.mode": "active", "capture.dock": "reel"}))
    fixed(0.0, _obs(0.0))
    fixed(0.02, _obs(0.02, tension=c.contact_tension_n + 1.0, arm=2.1))
    cmd = fixed(t, _obs(t, tension=150.0, arm=2.5, speed=12.0))
    assert fixed.c.brake == "fixed" and np.all(cmd.clutch == fixed.c.brake_clutch_n)
    t2 = t + 0.01 + c.settle_s + 0.01
    cmd = ctl(t2, _obs(t2, tension=50.0, arm=2.6))  # no pay-out for settle_s: cinch, below the grip strength
    assert np.all(cmd.reel_rate == c.cinch_rate_m_s) and np.all(cmd.clutch == c.hold_clutch_n)
    cmd = ctl(t2 + 0.02, _obs(t2 + 0.02, tension=50.0, arm=2.59, grip=1))
    assert np.all(cmd.clutch == c.hold_clutch_n) and c.hold_clutch_n < active.robots.grip_strength_n
    assert not cmd.reel_rate.any()  # taut (50 N > hold_tension_n): hold
    cmd = ctl(t2 + 0.04, _obs(t2 + 0.04, tension=5.0, arm=2.59, grip=1))
    assert np.all(cmd.reel_rate == c.cinch_rate_m_s)  # slack: take it in


def test_a_touch_is_an_impact_too(active):
    ctl = CaptureController(active)
    ctl(0.0, _obs(0.0))
    cmd = ctl(0.02, _obs(0.02, contact=1))
    assert np.all(cmd.clutch == active.capture.pass_clutch_n)


def test_passive_problems_fly_no_controller():
    p = load_problem("problems/paper_capture.toml")
    assert p.capture.mode == "passive" and not p.reels_on and controller_for(p) is None


@pytest.mark.parametrize("overrides, path", [
    ({"capture.mode": "active", "reels.enabled": False}, "capture.mode"),
    ({"capture.mode": "active", "tether.topology": "none", "tether.nodes": 4}, "capture.mode"),
    ({"capture.mode": "active", "capture.hold_clutch_n": 250.0}, "capture.hold_clutch_n"),
    ({"capture.pass_clutch_n": 300.0, "capture.brake_clutch_n": 200.0}, "capture.pass_clutch_n"),
    ({"capture.mode": "hunting"}, "capture.mode"),
])
def test_bad_capture_settings_name_their_key(overrides, path):
    with pytest.raises(ProblemError) as err:
        load_problem("problems/paper_capture.toml", overrides)
    assert err.value.path == path


@pytest.mark.slow
def test_paper_capture_active_is_captured_docked_and_below_the_breaking_load():
    """The paper's 15 m/s capture of the static cube (121 nodes, K = 500) with the active
    controller: held to the end by every robot's grip, co-moving, the peak tension below the
    breaking load / 1.5, and the audit closing with the clutch heat booked."""
    from tetheropt import assess, simulate

    p = load_problem("problems/paper_capture.toml", {"capture.mode": "active"})
    traj = simulate(p)
    m = assess(traj)
    assert m["captured"] and m["robots_docked"] == R and m["held_by"] in ("grips", "net")
    assert m["max_tension_n"] < m["breaking_load_n"] / 1.5
    assert traj.energy["dissipated_clutch"][-1] > 0.3 * traj.total_energy()[0]
    assert m["energy_balance_error"] < 2e-3


# --- docking by thrust (capture.dock = "thrust") ----------------------------------------------------

def _dock_obs(t, pos, vel, omega_b=(0.0, 0.0, 0.0), tension=0.0, grip=0, arm=3.0):
    pos = np.tile(np.asarray(pos, float), (R, 1))
    vel = np.tile(np.asarray(vel, float), (R, 1))
    z = np.zeros((R, 3))
    return Observation(t=t, robot_pos=pos, robot_vel=vel, node_pos=z, node_vel=z, target_pos=np.zeros(3),
                       target_vel=np.zeros(3), target_quat=np.array([1.0, 0, 0, 0]),
                       target_omega=np.asarray(omega_b, float), grip=np.full(R, grip),
                       arm_length=np.full(R, arm), reel_tension=np.full(R, tension),
                       stored_length=np.full(R, 1.5), contact=np.zeros(R, np.int64))


@pytest.fixture
def thrust_dock():
    return load_problem("problems/paper_capture_physical.toml", {"capture.mode": "active", "capture.dock": "thrust"})


def _stopped(ctl, p):
    """Drive a controller through impact, pass and brake to the docking phase; returns the time."""
    c = p.capture
    ctl(0.0, _dock_obs(0.0, [1.5, 0.0, 0.0], [0.0, 0.0, 0.0]))
    ctl(0.02, _dock_obs(0.02, [1.5, 0.0, 0.0], [0.0, 0.0, 0.0], tension=c.contact_tension_n + 1.0))
    t = 0.02 + c.pass_time_s + c.settle_s + 0.02
    ctl(t, _dock_obs(t, [1.5, 0.0, 0.0], [0.0, 0.0, 0.0]))
    return t + 0.02


def test_nearest_surface_point_of_the_box_is_the_clipped_point(thrust_dock):
    """The nearest point of a box to an outside point is the point clipped to the box (a point
    inside is its own nearest point)."""
    from tetheropt.capture.dock import nearest_surface_point

    h = thrust_dock.target.size_m / 2
    rng = np.random.default_rng(3)
    for x in rng.uniform(-3.0, 3.0, (30, 3)):
        assert np.allclose(nearest_surface_point(thrust_dock, x), np.clip(x, -h, h), atol=1e-9)


def test_a_stopped_robot_thrusts_onto_the_nearest_face_and_grips_only_slowly(thrust_dock):
    """A robot at rest 0.93 m off the +x face is pushed straight at that face with the full thrust
    (ω² e = 0.96 m/s² asks for more than 2 N / 3 kg); its clutch sits between twice the thrust and
    the hold setting, its reel takes up the slack arm (down to dock_min_arm_m), and its gripper opens while it moves faster
    than dock_speed_m_s over the surface."""
    p = thrust_dock
    c, rb = p.capture, p.robots
    ctl = CaptureController(p)
    t = _stopped(ctl, p)
    assert np.all(ctl.phase == ctl.CINCH)
    cmd = ctl(t, _dock_obs(t, [1.5, 0.0, 0.0], [0.0, 0.0, 0.0]))
    assert np.allclose(cmd.thrust, [-rb.max_thrust_n, 0.0, 0.0])
    assert np.all(cmd.clutch == 2.0 * rb.max_thrust_n) and np.all(cmd.reel_rate == c.cinch_rate_m_s)
    assert cmd.grip.all()
    short = c.dock_min_arm_m - 0.01  # no take-up below the shortest docking arm
    cmd = ctl(t + 0.01, _dock_obs(t + 0.01, [1.5, 0.0, 0.0], [0.0, 0.0, 0.0], arm=short))
    assert not cmd.reel_rate.any()
    cmd = ctl(t + 0.02, _dock_obs(t + 0.02, [1.5, 0.0, 0.0], [0.0, c.dock_speed_m_s + 0.1, 0.0], tension=50.0))
    assert not cmd.grip.any() and not cmd.reel_rate.any()  # fast: open; taut: the reel does not pull
    # the clutch stops the swing within dock_arrest_m: T = m v² / (2 d)
    v = c.dock_speed_m_s + 0.1
    assert np.allclose(cmd.clutch, np.clip(rb.mass_kg * v**2 / (2 * c.dock_arrest_m), 2.0, c.hold_clutch_n))


def test_the_landing_is_braked_and_matched_to_the_turning_surface(thrust_dock):
    """Critically damped: a robot 0.1 m off the face closing at 0.5 m/s is braked (the thrust
    points away from the face). On a target turning at 0.2 rad/s about z, a robot moving with the
    goal point under it feels only the pull onto the face, m ω² (gap + press_m), and that point's
    centripetal acceleration m ω_t² r fed forward: the law asks for the surface's motion, not for
    co-rotation at the robot's distance."""
    p = thrust_dock
    c = p.capture
    h = p.target.size_m / 2
    ctl = CaptureController(p)
    t = _stopped(ctl, p)
    cmd = ctl(t, _dock_obs(t, [h + 0.1, 0.0, 0.0], [-0.5, 0.0, 0.0]))
    assert np.all(cmd.thrust[:, 0] > 0.0)
    wz = 0.2
    x = np.array([h + 0.2, 0.3, 0.0])
    v_surface = np.cross([0.0, 0.0, wz], [h - c.dock_press_m, 0.3, 0.0])  # the goal point under the robot
    cmd = ctl(t + 0.02, _dock_obs(t + 0.02, x, v_surface, omega_b=(0.0, 0.0, wz)))
    r_goal = np.array([h - c.dock_press_m, 0.3, 0.0])
    centripetal = -wz**2 * r_goal  # the goal point's acceleration, fed forward
    expected = p.robots.mass_kg * (c.dock_omega_rad_s**2 * np.array([-(0.2 + c.dock_press_m), 0.0, 0.0]) + centripetal)
    assert np.allclose(cmd.thrust, expected, atol=1e-9)


def test_a_torn_grip_docks_again(thrust_dock):
    """A gripping robot holds (no thrust); when its grip is gone it flies back onto the surface."""
    p = thrust_dock
    ctl = CaptureController(p)
    t = _stopped(ctl, p)
    h = p.target.size_m / 2
    cmd = ctl(t, _dock_obs(t, [h + 0.1, 0.0, 0.0], [0.0, 0.0, 0.0], grip=1, tension=30.0))
    assert np.all(ctl.phase == ctl.HOLD) and not cmd.thrust.any()
    cmd = ctl(t + 0.02, _dock_obs(t + 0.02, [h + 0.5, 0.0, 0.0], [0.0, 0.0, 0.0]))
    assert np.all(ctl.phase == ctl.CINCH) and np.all(cmd.thrust[:, 0] < 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("speed_m_s", [15.0, 15.0 + 1e-9])
def test_physical_tumbling_capture_docks_by_thrust_and_holds(speed_m_s):
    """Under the physical contact (Hertz K from the materials, restitution 0.5; 61 nodes, the
    tether's material damping, dt 2 µs) the 15 m/s capture of the cube tumbling at [1, 0.5, 0.2]
    deg/s, self-contact on: the clutches brake the robots, each flies onto the surface on the
    file's 2 N thrusters and grips; held by every grip to the end of 20 s, co-moving, the peak
    tension below the breaking load / 1.5, and the audit closing with the clutch heat booked. A
    start 1e-9 m/s faster (another draw of the wrap's chaos) ends the same way: on 1 N thrusters
    such a difference decides whether the net stays on the cube (`capture_robustness_physical`
    holds 12 of 20 draws at 1 N, 20 of 20 at 2 N)."""
    from tetheropt import assess, simulate

    p = load_problem("problems/paper_capture_physical.toml", {
        "capture.mode": "active", "target.angular_velocity_deg_s": [1.0, 0.5, 0.2], "contact.self_contact": True,
        "tether.nodes": 61, "tether.damping_model": "material", "sim.dt_s": 2e-6, "sim.duration_s": 20.0,
        "initial.velocity_m_s": [0.0, speed_m_s, 0.0]})
    assert p.robots.max_thrust_n == 2.0
    assert p.capture.dock == "thrust"
    traj = simulate(p)
    m = assess(traj)
    assert m["captured"] and m["held_by"] == "grips" and m["robots_docked"] == R
    assert m["max_tension_n"] < m["breaking_load_n"] / 1.5
    assert traj.energy["dissipated_clutch"][-1] > 0.3 * traj.total_energy()[0]
    assert m["energy_balance_error"] < 2e-3


def test_gripping_robots_draw_the_net_taut_only_once_all_grip(thrust_dock):
    """Docking by thrust, a gripping robot keeps its arm while another still docks (it would draw
    the hub and that robot's arm to itself); once all grip, each reels in while its arm carries
    less than hold_tension_n."""
    p = thrust_dock
    c = p.capture
    ctl = CaptureController(p)
    t = _stopped(ctl, p)
    h = p.target.size_m / 2
    obs = _dock_obs(t, [h + 0.1, 0.0, 0.0], [0.0, 0.0, 0.0], grip=1, tension=c.hold_tension_n / 2)
    obs.grip[3] = 0
    cmd = ctl(t, obs)
    assert not cmd.reel_rate[:3].any() and np.all(cmd.clutch[:3] == c.hold_clutch_n)
    cmd = ctl(t + 0.02, _dock_obs(t + 0.02, [h + 0.1, 0.0, 0.0], [0.0, 0.0, 0.0], grip=1,
                                  tension=c.hold_tension_n / 2))
    assert np.all(cmd.reel_rate == c.cinch_rate_m_s)


def test_gripping_robots_thrust_against_the_turn_with_a_braking_torque(thrust_dock):
    """Despin (capture.despin_speed_m_s): a gripping robot on a target turning at ω thrusts along
    −(ω × r) at full thrust while its grip point moves faster than despin_speed_m_s, in proportion
    below; the torque r × F about the target's centre is then −F ρ along ω (ρ the robot's distance
    from the spin axis): it brakes the turn. A robot that does not grip is not commanded by it, and
    off (0) it commands nothing."""
    from tetheropt.capture.dock import despin_thrust

    p = load_problem("problems/paper_capture_physical.toml", {"capture.mode": "active",
                                                              "capture.despin_speed_m_s": 0.05})
    f = p.robots.max_thrust_n
    h = p.target.size_m / 2
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    r = np.array([h + 0.1, 0.2, -0.3])
    rho = np.linalg.norm(np.cross(axis, r))
    which = np.array([True, True, True, False])
    for w_rad_s, share in [(0.3, 1.0), (0.5 * 0.05 / rho, 0.5)]:  # fast: saturated; slow: proportional
        obs = _dock_obs(0.0, r, np.zeros(3), omega_b=w_rad_s * axis, grip=1)
        F = despin_thrust(p, obs, which)
        torque = np.cross(r, F[0])
        assert np.allclose(np.linalg.norm(F[:3], axis=1), share * f, rtol=1e-12)
        assert np.isclose(torque @ axis, -share * f * rho, rtol=1e-12)
        assert not F[3].any()
    off = load_problem("problems/paper_capture_physical.toml", {"capture.mode": "active", "capture.despin_speed_m_s": 0.0})
    assert not despin_thrust(off, obs, which).any()
