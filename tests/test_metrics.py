"""The capture metric (:mod:`tetheropt.sim.metrics`) on constructed trajectories with known answers.

Each trajectory is built directly from numpy arrays: a 1.15 m cube (the paper's target) and a
star network of robots and tether nodes placed on, around or away from it, moving with it or not.
One test runs the simulator: a robot gripping a tumbling box rides its surface.
"""

from __future__ import annotations

import numpy as np
import pytest

from tetheropt import metrics as public_metrics
from tetheropt.orbit import quat_matrix
from tetheropt.sim import metrics as M
from tetheropt.sim.trajectory import ENERGY_TERMS, Trajectory

from nets import star_net

H = 0.575  # cube half-size, m (the paper's 1.15 m cube)
GAP = 0.01  # nodes sit this far outside the faces, m
ROBOT_KG, NODE_KG = 3.0, 0.01
LEO = {"orbit": {"altitude_km": 500.0, "dynamics": "hcw"}, "tether": {"arm_length_m": 2.0}}
CUBE = np.array([[x, y, z] for x in (-H, H) for y in (-H, H) for z in (-H, H)])


# ----------------------------------------------------------------------------- construction

def _quat_mul(a, b):
    aw, av, bw, bv = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    return np.concatenate([aw * bw - np.sum(av * bv, -1, keepdims=True), aw * bv + bw * av + np.cross(av, bv)], -1)


def _quat_exp(rotvec):
    """(..., 4) unit quaternion of the rotation vector (..., 3)."""
    ang = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = np.divide(rotvec, ang, out=np.zeros_like(rotvec), where=ang > 0)
    return np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * axis], -1)


def _star(legs_per_arm: list[list[np.ndarray]], points_per_leg: int = 3):
    """Hub (node 0) and arms along polylines (body frame); each arm's last node is its robot.

    ``legs_per_arm[a]`` lists the waypoints after the hub; each leg gets ``points_per_leg`` nodes
    ending on its waypoint (so corners and edge points are nodes)."""
    return star_net(np.array([0.0, -(H + GAP), 0.0]), legs_per_arm, points_per_leg)


def _wrap8():
    """A closed wrap: 8 arms from the front face centre (−y) over the front face, four along the
    side-face centre lines and four over the corners and edges, onto the back face (+y), robots
    0.2 m from its centre. Nodes on all six faces, every cube corner inside the net."""
    S = H + GAP
    arms = []
    for k in range(8):
        ang = np.pi / 4 * k
        u = np.array([np.cos(ang), 0.0, np.sin(ang)])
        if k % 2 == 0:  # over an edge midpoint, along a side face's centre line
            rim = S * u
        else:  # over a corner, along an edge
            rim = S * np.sign(u)
        arms.append([rim + [0, -S, 0], rim + [0, S, 0], 0.2 * u + [0, S, 0]])
    return _star(arms)


def _edge_wrap():
    """Four arms over the front-face diagonals and along the four edges parallel to y, robots at
    the back corners: the tethers lie on the edges only, every side face is left open."""
    S = H + GAP
    arms = []
    for sx, sz in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        arms.append([np.array([sx * S, -S, sz * S]), np.array([sx * S, S, sz * S])])
    return _star(arms)


def _cup():
    """An open cup over the front face only: 8 arms across the front face, bent 0.15 m onto the
    side faces; nothing behind the cube."""
    S = H + GAP
    arms = []
    for k in range(8):
        ang = np.pi / 4 * k
        u = np.array([np.cos(ang), 0.0, np.sin(ang)])
        rim = S * u if k % 2 == 0 else S * np.sign(u)
        arms.append([rim + [0, -S, 0], rim + [0, -S + 0.15, 0]])
    return _star(arms)


def _trajectory(t, node_pos, node_vel, edges, robots, target_pos, target_vel, quat, omega_rel_body,
                grip=1, problem=LEO) -> Trajectory:
    """A Trajectory of the given motion; mechanical records (tension, contact, energy) are zero."""
    T, N = node_pos.shape[:2]
    E, R = len(edges), len(robots)
    mass = np.full(N, NODE_KG)
    mass[robots] = ROBOT_KG
    z = np.zeros
    return Trajectory(
        t=t, node_pos=node_pos, node_vel=node_vel, rest_length=z((T, E)), tension=z((T, E)),
        thrust=z((T, R, 3)), grip=np.full((T, R), grip, np.int8), peak_tension=z(T),
        target_pos=target_pos, target_vel=target_vel, target_quat=quat, target_omega=omega_rel_body,
        contact_force=z((T, 3)), contact_torque=z((T, 3)), contact_count=z(T, np.int32),
        peak_contact_force=z(T), peak_penetration=z(T), energy={k: z(T) for k in ENERGY_TERMS},
        node_mass=mass, edges=edges, robot_nodes=robots, target_vertices=CUBE,
        target_faces=[], problem=problem, dt_s=1e-4, wall_time_s=1.0)


def _rigid(body_nodes, edges, robots, omega_rel_deg_s=(0.0, 0.0, 0.0), v_target=(0.0, 0.0, 0.0),
           duration=1.0, rate=100.0, q0=(1.0, 0.0, 0.0, 0.0), **kw) -> Trajectory:
    """Target turning at a constant rate relative to LVLH (body axes) and drifting at ``v_target``;
    the network fixed in its body frame. Node velocities are finite differences of the positions,
    independent of any angular-velocity convention."""
    t = np.arange(round(duration * rate) + 1) / rate
    w = np.deg2rad(np.asarray(omega_rel_deg_s, float))
    q = _quat_mul(np.broadcast_to(np.asarray(q0, float) / np.linalg.norm(q0), (len(t), 4)),
                  _quat_exp(t[:, None] * w))  # q̇ = ½ q ⊗ (0, ω_rel)
    Rm = quat_matrix(q)
    c = np.array([0.3, -0.2, 0.1]) + t[:, None] * np.asarray(v_target, float)
    pos = c[:, None, :] + np.einsum("tij,nj->tni", Rm, body_nodes)
    vel = np.gradient(pos, t, axis=0, edge_order=2)
    return _trajectory(t, pos, vel, edges, robots, c, np.tile(np.asarray(v_target, float), (len(t), 1)), q,
                       np.tile(w, (len(t), 1)), **kw)


# ----------------------------------------------------------------------------- the definition

def test_closed_wrap_gripped_and_co_moving_is_captured():
    """A wrap with nodes on all six faces, robots gripped, all drifting with the (non-spinning)
    target: held at every sample, so captured from t = 0 with every direction closed."""
    nodes, edges, robots = _wrap8()
    m = M.assess(_rigid(nodes, edges, robots, v_target=(0.05, 0.1, -0.02)))
    assert m["captured"] is True and m["capture_time_s"] == 0.0 and m["held_share"] == 1.0
    assert m["closure"] == 1.0 and m["centre_enclosed"] is True and m["enclosure"] == 1.0
    assert m["robots_docked"] == 8 and m["robots_gripping"] == 8
    assert m["relative_kinetic_energy_j"] < 1e-12 and m["relative_speed_m_s"] < 1e-6


def test_open_cup_drifting_away_is_not_captured():
    """A cup over the front face only, drifting off the cube at 0.3 m/s: the back is open
    (closure well below 1, centre outside the net's hull) and the net leaves: not captured."""
    nodes, edges, robots = _cup()
    T = 101
    t = np.linspace(0.0, 1.0, T)
    v = np.array([0.0, -0.3, 0.0])
    pos = nodes[None] + t[:, None, None] * v
    traj = _trajectory(t, pos, np.broadcast_to(v, pos.shape).copy(), edges, robots, np.zeros((T, 3)),
                       np.zeros((T, 3)), np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 3)), grip=0)
    m = M.assess(traj)
    assert m["captured"] is False and np.isnan(m["capture_time_s"]) and m["held_share"] == 0.0
    assert 0.2 < m["closure"] < 0.8 and m["max_closure"] < 1.0 and m["centre_enclosed"] is False
    assert m["relative_speed_m_s"] == pytest.approx(0.3) and m["robots_docked"] == 0


def test_open_cup_co_moving_is_not_captured():
    """The same open cup moving exactly with the target (relative energy 0), its robots not
    gripping, is still not held: a net that covers one face does not hold the target however well
    it follows it."""
    nodes, edges, robots = _cup()
    m = M.assess(_rigid(nodes, edges, robots, v_target=(0.0, 0.2, 0.0), grip=0))
    assert m["relative_kinetic_energy_j"] < 1e-12
    assert m["captured"] is False and m["closure"] < 0.8 and m["centre_enclosed"] is False
    assert m["held_by"] == ""


def test_open_cup_docked_by_every_robot_is_held_by_grips():
    """The open cup co-moving with every robot's gripper closed: the network is fastened to the
    target at each robot, so it is held ("grips") though the net does not close; with one robot
    not gripping it is not."""
    nodes, edges, robots = _cup()
    traj = _rigid(nodes, edges, robots, v_target=(0.0, 0.2, 0.0), grip=1)
    m = M.assess(traj)
    assert m["captured"] is True and m["held_by"] == "grips" and m["closure"] < 0.8
    traj.grip[:, 0] = 0
    m = M.assess(traj)
    assert m["captured"] is False and m["held_by"] == "" and m["robots_docked"] == len(robots) - 1


def test_robots_whipping_opposite_ways_is_not_captured():
    """A closed wrap whose robots circle at 2 m/s in opposite pairs, so the network's mean
    velocity equals the target's exactly: the relative kinetic energy sees them (RMS ≈ 2 m/s)."""
    nodes, edges, robots = _wrap8()
    T, a, speed = 101, 0.05, 2.0
    t = np.linspace(0.0, 1.0, T)
    v_t = np.array([0.1, 0.0, 0.0])
    c = t[:, None] * v_t
    pos = c[:, None, :] + nodes[None]
    vel = np.broadcast_to(v_t, pos.shape).copy()
    e1, e2 = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    for i, r in enumerate(robots):
        phi = speed / a * t + np.pi * (i % 2)  # neighbours half a turn apart: velocities cancel
        pos[:, r] += a * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        vel[:, r] += speed * (-np.sin(phi)[:, None] * e1 + np.cos(phi)[:, None] * e2)
    traj = _trajectory(t, pos, vel, edges, robots, c, np.tile(v_t, (T, 1)), np.tile([1.0, 0, 0, 0], (T, 1)),
                       np.zeros((T, 3)))
    mean_v = np.einsum("n,tnk->tk", traj.node_mass, vel) / traj.node_mass.sum()
    np.testing.assert_allclose(mean_v, traj.target_vel, atol=1e-12)  # the mean motion is the target's
    m = M.assess(traj)
    assert m["closure"] == 1.0 and m["centre_enclosed"] is True  # the geometry is closed
    expected_rms = speed * np.sqrt(len(robots) * ROBOT_KG / traj.node_mass.sum())
    assert m["relative_speed_m_s"] == pytest.approx(expected_rms, rel=1e-9)
    assert m["robot_relative_speed_m_s"] == pytest.approx(speed)
    assert m["captured"] is False and m["held_share"] == 0.0


@pytest.mark.parametrize("omega_deg_s", [(1.0, 0.5, 0.2), (12.0, -9.0, 13.0)],
                         ids=["paper-tumble", "20-deg-s"])
def test_closed_wrap_spinning_with_a_tumbling_target_is_captured(omega_deg_s):
    """A closed wrap turning rigidly with a tumbling target (in LEO: the LVLH frame turns too)
    is captured: the target's rate taken relative to LVLH leaves no relative energy (< 1e-9 J,
    where treating it as an inertial rate would leave ~1e-5 J), closure stays 1 as it turns."""
    nodes, edges, robots = _wrap8()
    traj = _rigid(nodes, edges, robots, omega_rel_deg_s=omega_deg_s, v_target=(0.0, 0.05, 0.0),
                  duration=1.0, q0=(0.9, 0.1, -0.3, 0.2))
    m = M.assess(traj)
    ke, _ = M.relative_motion_series(traj)
    assert ke.max() < 1e-9
    closure, _ = M.closure_series(traj)
    assert closure.min() == 1.0
    assert m["captured"] is True and m["capture_time_s"] == 0.0


def test_closed_net_static_while_the_target_spins_is_not_captured():
    """A closed wrap standing still in LVLH while the target spins at 45 deg/s about z: the nodes
    move relative to the surface at |ω × r|, the RMS of which the metric reports: not captured."""
    nodes, edges, robots = _wrap8()
    T = 101
    t = np.linspace(0.0, 1.0, T)
    w = np.array([0.0, 0.0, np.deg2rad(45.0)])
    q = _quat_exp(t[:, None] * w)
    traj = _trajectory(t, np.broadcast_to(nodes, (T,) + nodes.shape).copy(), np.zeros((T,) + nodes.shape), edges,
                       robots, np.zeros((T, 3)), np.zeros((T, 3)), q, np.tile(w, (T, 1)))
    m = M.assess(traj)
    rel = np.cross(w, nodes)  # relative speed of a static node against the spinning surface (axis z)
    expected = np.sqrt((traj.node_mass * np.sum(rel * rel, axis=1)).sum() / traj.node_mass.sum())
    assert m["relative_speed_m_s"] == pytest.approx(expected, rel=1e-9)
    assert expected > M.CO_MOTION_M_S
    assert m["captured"] is False and m["held_share"] == 0.0


def test_edges_only_leave_the_side_faces_open():
    """A net whose tethers lie along the cube's edges only (robots at the back corners) encloses
    every corner but leaves each side face open: the target could slide out through it (its
    robots not gripping: with every robot docked it would be held by the grips)."""
    nodes, edges, robots = _edge_wrap()
    m = M.assess(_rigid(nodes, edges, robots, grip=0))
    assert m["enclosure"] == 1.0 and m["centre_enclosed"] is True
    assert m["closure"] < 1.0 and m["captured"] is False


def test_closure_and_enclosure_span_zero_to_one():
    """closure and (max_)enclosure measure the net, not the run: 0 for a net 20 m away, 1 for
    the full wrap, in between for the cup, and the maxima follow a net that arrives."""
    nodes, edges, robots = _wrap8()
    far = M.assess(_rigid(nodes + [0.0, -20.0, 0.0], edges, robots))
    assert far["closure"] == 0.0 and far["max_closure"] == 0.0
    assert far["enclosure"] == 0.0 and far["max_enclosure"] == 0.0 and far["centre_enclosed"] is False
    full = M.assess(_rigid(nodes, edges, robots))
    assert full["closure"] == 1.0 and full["enclosure"] == 1.0
    cup = M.assess(_rigid(*_cup()))
    assert 0.0 < cup["closure"] < 1.0 and cup["enclosure"] < 1.0

    # a net flying in from 20 m, wrapping at the end: the finals and maxima say so
    T = 41
    t = np.linspace(0.0, 2.0, T)
    off = np.clip(1.0 - t, 0.0, None)[:, None, None] * np.array([0.0, -20.0, 0.0])
    pos = nodes[None] + off
    vel = np.gradient(pos, t, axis=0)
    traj = _trajectory(t, pos, vel, edges, robots, np.zeros((T, 3)), np.zeros((T, 3)),
                       np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 3)))
    closure, _ = M.closure_series(traj)
    share, _ = M.enclosure_series(traj)
    assert closure[0] == 0.0 and closure[-1] == 1.0 and share[0] == 0.0 and share[-1] == 1.0
    m = M.assess(traj)
    assert m["max_closure"] == 1.0 and m["max_enclosure"] == 1.0
    assert m["captured"] is True and m["capture_time_s"] == pytest.approx(1.05)  # arrives at t = 1 (still moving there)


def test_reach_bound():
    """A closed, co-moving wrap with one robot on a tether 5 m beyond the reach bound is not held."""
    nodes, edges, robots = _wrap8()
    nodes = nodes.copy()
    nodes[robots[0]] = [0.0, 0.0, M.reach_m(_rigid(nodes, edges, robots)) + 5.0]
    m = M.assess(_rigid(nodes, edges, robots))
    assert m["robot_reach_m"] > M.reach_m(_rigid(nodes, edges, robots))
    assert m["closure"] == 1.0 and m["captured"] is False


def test_public_names_and_series():
    """tetheropt.metrics re-exports the implementation; held_series and enclosure_series agree with
    assess."""
    nodes, edges, robots = _wrap8()
    traj = _rigid(nodes, edges, robots)
    assert public_metrics.assess is M.assess
    held, rms = public_metrics.held_series(traj, 2.0)
    share, com_in = public_metrics.enclosure_series(traj)
    assert held.all() and rms.max() < 1e-6 and share.min() == 1.0 and com_in.all()
    assert held.shape == share.shape == traj.t.shape


def test_closure_matches_a_brute_force_reference():
    """The closure test is exact: on random sparse networks it agrees, direction by direction,
    with a dense sampling of every segment (4001 points each) measured against each escape path,
    with the core-cutting elements left out the same way."""
    rng = np.random.default_rng(1)
    T, N = 8, 12
    pos = rng.normal(size=(T, N, 3))
    pos *= rng.uniform(1.5, 5.0, size=(T, N, 1)) / np.linalg.norm(pos, axis=2, keepdims=True)
    edges = np.array([(i, i + 1) for i in range(N - 1) if i % 4 != 3])
    traj = _trajectory(np.arange(T) * 0.1, pos, np.zeros_like(pos), edges, np.array([3, 7, 11]), np.zeros((T, 3)),
                       np.zeros((T, 3)), np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 3)))
    share, blocked = M.closure_series(traj)
    D, rho, L = M.fibonacci_directions(), M.CORE_SHARE * H, M.reach_m(traj)
    u = np.linspace(0.0, 1.0, 4001)[:, None]
    for k in range(T):
        segs = [pos[k, i] + u * (pos[k, j] - pos[k, i]) for i, j in edges]
        pts = np.concatenate([g for g in segs if np.linalg.norm(g, axis=1).min() > rho]
                             + [pos[k][np.linalg.norm(pos[k], axis=1) > rho]])
        pd = pts @ D.T
        s = np.clip(pd, 0.0, L)
        dist = np.sqrt(np.maximum(np.sum(pts * pts, axis=1)[:, None] - s * (2 * pd - s), 0.0)).min(axis=0)
        clear = np.abs(dist - rho) > 2e-3  # away from tangency, where sampling decides
        np.testing.assert_array_equal(blocked[k][clear], (dist <= rho)[clear])
    assert 0.2 < share.mean() < 0.9  # the case is neither empty nor closed


def test_directions_are_deterministic_and_even():
    """The escape directions: unit vectors, the same every call, no two closer than ~15 degrees
    and none farther than ~20 degrees from its nearest neighbour (an even cover)."""
    d = M.fibonacci_directions()
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_array_equal(d, M.fibonacci_directions())
    cos = d @ d.T
    np.fill_diagonal(cos, -1.0)
    nearest = np.degrees(np.arccos(cos.max(axis=1)))
    assert 15.0 < nearest.min() and nearest.max() < 25.0
    assert np.linalg.norm(d.mean(axis=0)) < 1e-2


# ----------------------------------------------------------------------------- simulated

def test_simulated_gripped_robot_rides_the_tumbling_surface():
    """Simulated: one robot touches a box tumbling at 20 deg/s and grips it. After the grip it
    moves with the surface (relative speed < 2 cm/s while it sweeps at ~0.2 m/s in LVLH): the
    metric reads the recorded rate the way the simulator writes it. One robot does not close a
    net, so the box is docked, not captured."""
    from tetheropt import load_problem
    from tetheropt.sim import Simulator

    p = load_problem({
        "name": "grip-ride", "orbit": {"altitude_km": 500.0, "dynamics": "hcw"}, "aero": {"density_kg_m3": 0.0},
        "tether": {"topology": "none", "nodes": 1},
        "robots": {"count": 1, "grip": True, "grip_strength_n": 50.0, "max_thrust_n": 100.0},
        "target": {"shape": "box", "size_m": 1.0, "mass_kg": 50.0, "angular_velocity_deg_s": [0.0, 0.0, 20.0]},
        "contact": {"stiffness": 1e6, "damping_model": "calibrated"},
        "initial": {"position_m": [0.0, 0.0, 0.0], "velocity_m_s": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
        "sim": {"dt_s": 1e-4, "duration_s": 1.0, "output_rate_hz": 200.0, "control_rate_hz": 100.0},
    })
    sim = Simulator(p)
    w = p.target.angular_velocity_rad_s
    r = np.array([0.5 + p.robots.radius_m + 0.001, 0.0, 0.0])  # just off the +x face
    sim.state.pos[0] = r
    sim.state.vel[0] = np.cross(w, r) - 0.05 * np.array([1.0, 0.0, 0.0])  # co-moving, closing slowly
    traj = sim.run(duration_s=1.0)
    m = M.assess(traj)
    assert m["robots_docked"] == 1 and m["grip_events"] == 1
    _, speed = M.relative_motion_series(traj)
    gripped = traj.grip[:, 0] == 1
    assert gripped[-50:].all() and speed[gripped, 0][10:].max() < 0.02
    sweep = np.linalg.norm(traj.node_vel[:, 0] - traj.target_vel, axis=1)
    assert sweep[gripped].min() > 0.15
    assert m["captured"] is False and m["closure"] < 0.5
