"""Reels: bad inputs are refused in one line naming what is wrong; reel series survive a file and
a restart; stowed nodes ride at their robot; a reel holds while taking a node in would cut the
target. The physics of the reels
(momentum, mass, audit, clutch, stall, split/merge, restart) is
verified by the ``reel_*`` cases of :mod:`tetheropt.validation` (tests/test_sim_physics.py)."""

import numpy as np
import pytest

from tetheropt.validation.problems import base_problem
from tetheropt.errors import ProblemError, TetheroptError
from tetheropt.sim import Command, Simulator, Trajectory, restart
from tetheropt.sim.model import P_TETHER_R

LINE = {"tether.topology": "line", "tether.nodes": 9, "tether.arm_length_m": 2.0, "robots.count": 2,
        "reels.enabled": True, "reels.stored_length_m": 0.5, "sim.duration_s": 0.01}


def _problem(**extra):
    return base_problem({**LINE, **extra})


def _problem_error(**extra) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        _problem(**extra)
    err = info.value
    assert "\n" not in str(err), str(err)
    return err


# ------------------------------------------------------------------- problem inputs


def test_clutch_above_the_breaking_load_is_refused():
    """A clutch that slips only above the tether's breaking load protects nothing."""
    breaking = _problem().tether.breaking_load_n
    err = _problem_error(**{"reels.clutch_tension_n": 1.5 * breaking})
    assert err.path == "reels.clutch_tension_n", str(err)
    assert "breaking load" in err.reason and f"{breaking:.4g}" in err.reason, str(err)


@pytest.mark.parametrize("rate", [0.0, -0.5])
def test_reel_rate_bound_must_be_positive(rate):
    err = _problem_error(**{"reels.max_rate_m_s": rate})
    assert err.path == "reels.max_rate_m_s" and "> 0" in err.reason, str(err)


def test_min_length_above_the_arm_is_refused():
    """Each reel of a 2 m 'line' pays out half of it, 1 m: a 1.5 m minimum cannot be met."""
    err = _problem_error(**{"reels.min_length_m": 1.5})
    assert err.path == "reels.min_length_m", str(err)
    assert "arm length 1 m" in err.reason, str(err)


def test_reels_without_a_tether_are_refused():
    err = _problem_error(**{"tether.topology": "none", "robots.count": 1, "tether.nodes": 1})
    assert err.path == "reels.enabled" and "'none'" in err.reason, str(err)


# ------------------------------------------------------------------- commands


def _command_error(problem, command) -> TetheroptError:
    sim = Simulator(problem)
    with pytest.raises(TetheroptError) as info:
        sim.run(lambda t, obs: command, duration_s=1e-3)
    err = info.value
    assert "\n" not in str(err), str(err)
    return err


@pytest.mark.parametrize("rate", [np.zeros(3), np.zeros((2, 1)), np.zeros(1)])
def test_reel_rate_of_the_wrong_shape_is_refused(rate):
    err = _command_error(_problem(), Command(np.zeros((2, 3)), reel_rate=rate))
    assert f"reel_rate of shape {rate.shape}" in str(err) and "(2,)" in str(err), str(err)


@pytest.mark.parametrize("grip", [np.ones(3), np.ones((2, 2))])
def test_grip_of_the_wrong_shape_is_refused(grip):
    err = _command_error(_problem(), Command(np.zeros((2, 3)), grip=grip))
    assert f"grip of shape {grip.shape}" in str(err) and "(2,)" in str(err), str(err)


def test_reel_rate_without_reels_is_refused():
    command = Command(np.zeros((2, 3)), reel_rate=np.array([0.1, 0.0]))
    err = _command_error(_problem(**{"reels.enabled": False}), command)
    assert "reel rate" in str(err) and "reels" in str(err), str(err)


def test_zero_reel_rate_without_reels_is_accepted():
    """Holding (rate 0) is what a robot without a reel does anyway: no error."""
    sim = Simulator(_problem(**{"reels.enabled": False}))
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.zeros(2)), duration_s=1e-3)
    assert traj.status == "completed"


# ------------------------------------------------------------------- files and restarts


def test_reel_series_survive_a_file_and_restart_from_it(tmp_path):
    """Arm length, tension, stored length, stowed count, motor rate and command are saved; a restart
    from the loaded file resumes the motor at its recorded rate (mid-slew), not from rest."""
    p = _problem(**{"sim.duration_s": 0.04, "sim.output_rate_hz": 1000.0})
    sim = Simulator(p)
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.array([0.5, -0.5])))
    back = Trajectory.load(traj.save(tmp_path / "reel.h5"))
    for name in ("arm_length", "reel_tension", "stored_length", "reel_k", "reel_speed", "reel_command", "arm_nodes"):
        np.testing.assert_array_equal(getattr(traj, name), getattr(back, name), err_msg=name)
    # the motors slew at reels.max_accel_m_s2 (5 m/s²): 0.1 m/s after 0.02 s
    k = int(np.argmin(np.abs(back.t - 0.02)))
    np.testing.assert_allclose(back.reel_speed[k], [0.1, -0.1], rtol=1e-9)
    np.testing.assert_array_equal(back.reel_command[k], [0.5, -0.5])
    again = restart(p, back, 0.02)
    np.testing.assert_array_equal(again.state.reel_speed, back.reel_speed[k])
    np.testing.assert_array_equal(again.observe().reel_tension, back.reel_tension[k])


def test_stowed_nodes_ride_at_their_robot_and_an_element_on_a_reel_carries_nothing():
    """A node taken in by a reel moves with its robot (it is not integrated; the step puts it back):
    at every sample each stowed node has its robot's position and velocity exactly, every element
    between two stowed nodes reads zero tension, and the taken-in mass moves with the robot."""
    p = _problem(**{"sim.duration_s": 0.3, "sim.output_rate_hz": 1000.0})
    sim = Simulator(p)
    m = sim.model
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.array([0.5, 0.5])))
    assert traj.reel_k[-1].min() >= 2, traj.reel_k[-1]  # both reels took nodes in
    checked = 0
    for k in range(len(traj.t)):
        for r, robot in enumerate(m.robot_nodes):
            stowed = traj.arm_nodes[r, 1:traj.reel_k[k, r] + 1]
            for series in (traj.node_pos, traj.node_vel):
                np.testing.assert_array_equal(series[k, stowed], np.broadcast_to(series[k, robot], (len(stowed), 3)))
            checked += len(stowed)
            on_reel = np.isin(m.edges, stowed).all(axis=1)
            assert np.all(traj.tension[k, on_reel] == 0.0), traj.tension[k, on_reel]
    assert checked > 0
    # the robots' composite mass grew by what their reels hold (momentum is checked by reel_* cases)
    held = [m.node_mass[m.arm_nodes[r, 1:sim.state.reel_k[r] + 1]].sum() for r in range(2)]
    np.testing.assert_allclose(sim.state.body_mass[m.robot_nodes], m.node_mass[m.robot_nodes] + held, rtol=1e-12)


def test_the_drag_on_a_stowed_node_moves_its_robot():
    """Momentum balance with air drag (deep space, no other external force): over each window of
    the held drag the network's momentum changes by h n Σ F_drag, every node's share counted. The
    innermost stowed node carries half of its element's drag (eq. 10); it rides at its robot, so
    that share acts on the robot (were it applied to the stowed node, which the step does not move,
    the momentum would miss it)."""
    from tetheropt.sim import kernels as K
    from tetheropt.sim.model import P_DRAG_EVERY

    # the air streams past at the orbital speed: 1e-6 kg/m³ gives the robots ~2 N of drag
    p = _problem(**{"sim.duration_s": 0.3, "aero.density_kg_m3": 1e-6, "initial.velocity_m_s": [2.0, 1.0, 3.0]})
    sim = Simulator(p)
    m, s = sim.model, sim.state
    sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.array([0.5, 0.5])), duration_s=0.2)
    sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.zeros(2)), duration_s=0.15)  # the motors stop
    assert s.reel_speed.tolist() == [0.0, 0.0] and s.reel_k.min() >= 1, (s.reel_speed, s.reel_k)
    n, h = int(m.prm[P_DRAG_EVERY]), float(m.prm[K.P_DT])
    fdrag = np.zeros_like(s.pos)
    stowed = np.concatenate([m.arm_nodes[r, 1:s.reel_k[r] + 1] for r in range(2)])
    for _ in range(5):
        K.drag_forces(m.prm, s.pos, s.vel, m.edges, m.robot_nodes, m.drag_area, fdrag)
        share = n * h * np.linalg.norm(fdrag[stowed].sum(axis=0))  # the stowed nodes' impulse
        assert share > 0.0
        p0 = (s.body_mass[:, None] * s.vel).sum(axis=0)
        sim.advance(n)  # one window: the drag is evaluated at its first step and held
        dp = (s.body_mass[:, None] * s.vel).sum(axis=0) - p0
        assert np.linalg.norm(dp - n * h * fdrag.sum(axis=0)) < 1e-3 * share, (dp, share)


# ------------------------------------------------------------------- the reel at the target's edge

def _edge_reel(c_body, duration_s=0.05):
    """Robot 0 of a 9-node line 0.105 m above the +y face of a fixed 1 m box, 4.6 cm in from its
    edge with the −z face; its first free node 5.5 cm above that face near the edge, the next node
    ``c_body``, the rest of the line straight down −z from there, every element unstretched. The
    reel element is just above its merge length and robot 0 reels in at 0.5 m/s."""
    p = base_problem({**LINE, "robots.radius_m": 0.1, "target.shape": "box", "target.size_m": 1.0,
                      "target.mass_kg": 1000.0, "contact.stiffness": 1e5, "contact.damping_model": "calibrated",
                      "sim.dt_s": 5e-6, "sim.duration_s": duration_s, "sim.output_rate_hz": 2000.0})
    sim = Simulator(p)
    s, m = sim.state, sim.model
    r0, r1 = m.robot_nodes
    k = int(s.reel_k[0])
    arm = m.arm_nodes[0, :m.arm_count[0] + 1]
    free = arm[k + 1:]
    s.pos[r0] = [0.0, 0.605, -0.446]
    s.pos[free[0]] = [0.0, 0.555, -0.489]
    s.pos[free[1]] = c_body
    chain = [*free[2:], *(i for i in range(m.node_count) if s.node_host[i] < 0 and i not in arm and i != r1), r1]
    for q, i in enumerate(chain):  # the line hangs straight on along −z to robot 1
        s.pos[i] = np.asarray(c_body) + [0.0, 0.0, -0.2 * (q + 1)]
    for i in np.flatnonzero(s.node_host >= 0):  # stowed nodes ride at their robots
        s.pos[i] = s.pos[s.node_host[i]]
    ends = np.where(s.node_host[m.edges] >= 0, s.node_host[m.edges], m.edges)
    on_reel = (s.node_host[m.edges] >= 0).all(axis=1)
    s.rest[~on_reel] = np.linalg.norm(s.pos[ends[~on_reel, 1]] - s.pos[ends[~on_reel, 0]], axis=1)
    e_reel = int(m.arm_edges[0, k])
    s.rest[e_reel] = 0.5 * m.reel_nominal[0] + 2e-4  # 0.4 ms of reel-in before the next node is due
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.array([0.5, 0.0])))
    return sim, traj, k, e_reel


def _true_gaps(sim):
    """Each element's gap to the box (its capsule's surface to the box's, m; brute force along the
    element), from the robot's centre where the element ends at a reel; NaN on a reel."""
    s, m = sim.state, sim.model
    ends = np.where(s.node_host[m.edges] >= 0, s.node_host[m.edges], m.edges)
    u = np.linspace(0.0, 1.0, 20001)[:, None]
    gaps = np.full(m.edges.shape[0], np.nan)
    for e, (a, b) in enumerate(ends):
        if a == b:
            continue
        x = (1.0 - u) * s.pos[a] + u * s.pos[b] - s.target_pos  # the box stays put, unrotated
        gaps[e] = np.linalg.norm(np.maximum(np.abs(x) - 0.5, 0.0), axis=1).min() - m.prm[P_TETHER_R]
    return gaps


def test_a_reel_does_not_take_in_a_node_while_its_chord_would_cut_the_target():
    """A tether cannot pass through the target. Taking in a node replaces the reel's two elements by
    the chord from the robot's centre to the node after it; where the line bends round an edge next
    to the robot that chord cuts the edge (here 7 mm inside the box) and its segment contact would
    start that deep at once (in the physical capture: a 74 kN spike, 72 J out of nothing). The reel
    holds at the merge length instead (no node taken in, its element at 0.5 nominal). With the next
    node clear of the edge the same reel takes the node in. In both, the clearance the contact pass
    trusts for each element is a lower bound of its true gap (after a merge the element's line
    starts at the robot: the clearance found before is void)."""
    bent, traj, k, e_reel = _edge_reel([0.0, 0.44, -0.52])
    l_nom = float(bent.model.reel_nominal[0])
    assert np.all(traj.reel_k[:, 0] == k), "the reel took in a node whose chord cuts the box"
    assert traj.rest_length[:, e_reel].min() >= 0.5 * l_nom * (1.0 - 1e-12)
    assert traj.peak_contact_force.max() == 0.0 and np.nanmin(_true_gaps(bent)) > 0.0
    clear, traj, k, _ = _edge_reel([0.0, 0.52, -0.6])
    assert traj.reel_k[-1, 0] == k + 1, "the reel did not take in a node clear of the box"
    for sim in (bent, clear):
        gaps = _true_gaps(sim)
        known = np.isfinite(gaps) & (sim.state.seg_clear > 0.0)
        assert np.all(sim.state.seg_clear[known] <= gaps[known] + 1e-9), "a segment clearance above the true gap"
