"""Servicing physics: a tether that breaks at its load, a robot that lets go of its tether, a
docked network at rest, and a gripping robot that rolls over the target's surface and around an
edge. Each test names the law it checks."""

import numpy as np
import pytest

from tetheropt.capture import docked
from tetheropt.errors import ProblemError, TetheroptError
from tetheropt.problem import load_problem
from tetheropt.sim import Command, Simulator
from tetheropt.validation.problems import base_problem

# a thin 'line' between two robots flying apart in deep space: 0.3 mm cord, 212 N breaking load
LINE = {"tether.topology": "line", "tether.nodes": 9, "tether.arm_length_m": 1.0, "robots.count": 2,
        "tether.diameter_m": 3e-4, "sim.dt_s": 1e-5, "sim.duration_s": 0.4, "sim.output_rate_hz": 1000.0,
        "initial.normal": [0.0, 0.0, 1.0], "robots.mass_kg": 60.0}


def _momentum(traj, k):
    return (traj.node_mass[:, None] * traj.node_vel[k]).sum(axis=0)


def _flying_apart(speed, **extra):
    sim = Simulator(base_problem({**LINE, **extra}))
    s, m = sim.state, sim.model
    a, b = m.robot_nodes
    axis = s.pos[b] - s.pos[a]
    axis /= np.linalg.norm(axis)
    s.vel[a], s.vel[b] = -speed * axis, speed * axis
    return sim, sim.run()


def test_a_line_pulled_past_its_breaking_load_breaks_at_that_load():
    """An element breaks when its tension exceeds its breaking load (strength × area, scattered by
    tether.strength_scatter): the event's tension is that element's load within 1 %, the weakest
    element of the uniformly loaded line breaks, and only it; the halves then fly apart (each robot keeps moving away), total
    momentum is conserved to round-off (no external force), and the audit closes with the lost
    strain energy booked as dissipated_break."""
    sim, traj = _flying_apart(1.0)
    load = sim.model.breaking_load_n
    breaks = [e for e in traj.events if e["kind"] == "break"]
    assert len(breaks) == 1, traj.events
    e = breaks[0]["element"]
    own = sim.model.break_load[e]
    assert own <= breaks[0]["value"] <= 1.01 * own, (breaks[0], own)
    assert own == sim.model.break_load.min() and abs(own / load - 1) <= 3 * 0.05
    p0 = _momentum(traj, 0)
    scale = float((traj.node_mass * np.linalg.norm(traj.node_vel[0], axis=1)).sum())
    for k in range(len(traj.t)):
        np.testing.assert_allclose(_momentum(traj, k), p0, atol=1e-12 * scale)
    a, b = sim.model.robot_nodes
    axis = traj.node_pos[-1, b] - traj.node_pos[-1, a]
    axis /= np.linalg.norm(axis)
    assert traj.node_vel[-1, b] @ axis > 0 and traj.node_vel[-1, a] @ axis < 0
    assert traj.tension[-1].max() == 0.0  # nothing joins the halves
    # the lost strain energy is the broken element's ½ k s² at the break: about 1/8 of the line's
    k = int(np.searchsorted(traj.t, breaks[0]["t"]))
    assert 0.08 < traj.energy["dissipated_break"][-1] / traj.energy["elastic"][k - 1] < 0.2


def test_the_audit_across_a_break_closes_to_first_order_in_the_step():
    """The halves recoil violently (the released elements' nodes snap back at ~10⁷ m/s²); what the
    audit does not explain is the explicit step's error, first order in dt: it halves with the step
    (and is 3 % of the released strain energy at dt = 10 µs)."""
    res = []
    for dt in (1e-5, 5e-6):
        _, traj = _flying_apart(1.0, **{"sim.dt_s": dt, "sim.duration_s": 0.1})
        res.append(abs(traj.energy_residual()[-1]))
    assert 1.7 < res[0] / res[1] < 3.0, res
    assert res[0] < 0.05 * 60.0, res


def test_an_unbreakable_line_holds_the_same_pull():
    """tether.breakage = false: the same pull passes the breaking load with no break (the
    control case: the break above comes from the load, not from the set-up)."""
    sim, traj = _flying_apart(1.0, **{"tether.breakage": False})
    assert not [e for e in traj.events if e["kind"] == "break"]
    assert traj.peak_tension.max() > sim.model.breaking_load_n


def test_a_robot_that_lets_go_of_its_tether_keeps_momentum():
    """Command.detach removes the element at the robot at once: the event names the robot, total
    momentum is unchanged (an internal force stops acting), the robot then moves freely (no
    tension reaches it) and its arm reads detached; a second detach is refused in one line."""
    p = base_problem({**LINE, "tether.diameter_m": 1e-3, "sim.duration_s": 0.1, "robots.mass_kg": 3.0})
    sim = Simulator(p)
    s, m = sim.state, sim.model
    a, b = m.robot_nodes
    axis = (s.pos[b] - s.pos[a]) / np.linalg.norm(s.pos[b] - s.pos[a])
    s.vel[a], s.vel[b] = -1.0 * axis, 1.0 * axis

    def let_go(t, obs):
        return Command(np.zeros((2, 3)), detach=np.array([1, 0]) if 0.03 <= t < 0.035 else None)

    traj = sim.run(let_go)
    ev = [e for e in traj.events if e["kind"] == "detach"]
    assert len(ev) == 1 and ev[0]["robot"] == 0 and ev[0]["value"] >= 0, traj.events
    p0 = _momentum(traj, 0)
    for k in range(len(traj.t)):
        np.testing.assert_allclose(_momentum(traj, k), p0, atol=1e-12)
    after = traj.t > ev[0]["t"] + 1e-3
    v_robot = traj.node_vel[after][:, a]
    np.testing.assert_allclose(v_robot, v_robot[:1].repeat(len(v_robot), 0), atol=1e-12)  # free flight
    assert traj.attached[-1].tolist() == [0, 1]
    with pytest.raises(TetheroptError, match="robot 0 has no tether left"):
        sim.detach(0)


def test_the_line_a_robot_let_go_of_touches_nothing():
    """An element that is gone (let go, or broken: rest length inf) joins nothing: no segment contact
    runs along the line between its former ends. A robot that has let go of its tether above a 1 m
    box, its former neighbour node below it, the line between them through the box: neither feels
    a contact force and both keep their velocities (no force acts on either)."""
    p = base_problem({**LINE, "tether.diameter_m": 1e-3, "sim.duration_s": 0.01, "robots.mass_kg": 3.0,
                      "robots.radius_m": 0.1, "target.shape": "box", "target.size_m": 1.0, "target.mass_kg": 100.0,
                      "contact.stiffness": 1e5, "contact.damping_model": "calibrated"})
    sim = Simulator(p)
    s, m = sim.state, sim.model
    a, b = m.robot_nodes
    line = [int(n) for n in m.arm_nodes[0, :m.arm_count[0] + 1]]
    line += [int(n) for n in m.arm_nodes[1, :m.arm_count[1] + 1][::-1] if n not in line]
    assert line[0] == a and line[-1] == b and len(line) == m.node_count
    s.pos[a] = [0.0, 0.8, 0.0]  # above the +y face
    for q, n in enumerate(line[1:]):  # the rest of the line below the box, along x
        s.pos[n] = [0.15 * q, -0.8, 0.0]
    s.rest[:] = np.linalg.norm(s.pos[m.edges[:, 1]] - s.pos[m.edges[:, 0]], axis=1)
    s.vel[a] = [0.3, 0.0, 0.0]
    sim.detach(0)
    e = int(m.arm_edges[0, 0])
    assert sorted(m.edges[e]) == sorted(line[:2]) and s.rest[e] == np.inf
    traj = sim.run()
    assert traj.peak_contact_force.max() == 0.0
    for n in line[:2]:
        np.testing.assert_array_equal(traj.node_vel[:, n], traj.node_vel[:1, n].repeat(len(traj.t), 0))


def test_detach_without_a_tether_is_refused():
    p = base_problem({"tether.topology": "none", "tether.nodes": 1, "robots.count": 1})
    sim = Simulator(p)
    with pytest.raises(TetheroptError) as info:
        sim.run(lambda t, obs: Command(np.zeros((1, 3)), detach=np.ones(1)), duration_s=1e-3)
    assert "robot 0 has no tether" in str(info.value) and "\n" not in str(info.value)


# ------------------------------------------------------------------- docked and rolling

# the paper's 1.15 m cube in deep space, its front face y = −0.575 m; robots at its corners
DOCK = {"tether.nodes": 29, "sim.dt_s": 1e-5, "reels.enabled": True, "orbit.dynamics": "free",
        "aero.density_kg_m3": 0.0}
FRONT = np.array([[0.4, -0.575, 0.4], [-0.4, -0.575, 0.4], [-0.4, -0.575, -0.4], [0.4, -0.575, -0.4]])


def test_a_docked_network_stays_at_rest():
    """Built on the surface with zero strain and at rest with the target, the docked network stays
    there: after 0.3 s every node moves slower than 1 mm/s relative to the target, every grip holds."""
    sim = docked(load_problem("paper_capture", DOCK), FRONT)
    assert sim.state.grip_on.tolist() == [1, 1, 1, 1]
    traj = sim.run(duration_s=0.3)
    assert traj.status == "completed"
    rel = traj.node_vel[-1] - traj.target_vel[-1]
    assert np.linalg.norm(rel, axis=1).max() < 1e-3
    assert traj.grip[-1].tolist() == [1, 1, 1, 1]
    assert traj.tension.max() < 1.0


def test_a_grip_point_off_the_surface_is_refused():
    with pytest.raises(ProblemError) as info:
        docked(load_problem("paper_capture", DOCK), FRONT + [0.0, -0.3, 0.0] * np.eye(4, 3)[[1]])
    err = info.value
    assert err.path == "grip_points[0]" and "off the target's surface" in err.reason, str(err)


def test_a_gripping_robot_rolls_around_an_edge_to_its_goal():
    """Command.roll_to moves a gripping robot's anchor over the surface at robots.roll_speed_m_s:
    from the front face around the edge x = y = ±0.575 onto the side face. The roll takes its
    surface path's length over the roll speed (within 5 %: the path over the edge's arc), ends
    gripping at the goal (within 1 cm), and the audit closes with the drive's work (work_roll)."""
    p = load_problem("paper_capture", {**DOCK, "robots.roll_speed_m_s": 0.2})
    sim = docked(p, FRONT)
    goal = np.full((4, 3), np.nan)
    goal[0] = [0.575, 0.0, 0.3]

    def roll(t, obs):
        rate = np.zeros(4)
        rate[0] = -0.25 if obs.rolling[0] else 0.0  # pay the arm out as the robot moves away from the hub
        return Command(np.zeros((4, 3)), roll_to=goal, reel_rate=rate)

    traj = sim.run(roll, duration_s=6.0)
    rolling = np.flatnonzero(traj.rolling[:, 0])
    t_roll = traj.t[rolling[-1] + 1] - traj.t[rolling[0]]
    # the anchor (the robot's centre, 0.1 m off the surface) heads for the goal in the tangent plane:
    # over the front face along (0.275, −0.1) to the edge's arc, a quarter turn of radius 0.1 m,
    # then straight down the side face
    front = 0.175 * np.hypot(0.275, 0.1) / 0.275
    z_edge = 0.4 - 0.175 * 0.1 / 0.275
    length = front + 0.5 * np.pi * 0.1 + np.hypot(0.575, z_edge - 0.3)
    assert t_roll == pytest.approx(length / 0.2, rel=0.02)
    assert traj.grip[-1].tolist() == [1, 1, 1, 1]
    assert not [e for e in traj.events if e["kind"] == "release"]
    R = np.zeros((3, 3))
    from tetheropt.sim.kernels import quat_to_matrix
    quat_to_matrix(traj.target_quat[-1], R)
    robot_b = R.T @ (traj.robot_pos[-1, 0] - traj.target_pos[-1])
    assert np.linalg.norm(robot_b - [0.675, 0.0, 0.3]) < 0.01
    E_scale = max(abs(traj.energy["work_roll"]).max(), 1e-3)
    assert abs(traj.energy_residual()[-1]) < 0.05 * E_scale


def test_a_roll_goal_off_the_surface_is_refused():
    sim = docked(load_problem("paper_capture", DOCK), FRONT)
    goal = np.full((4, 3), np.nan)
    goal[2] = [0.0, 0.0, 0.0]  # the target's centre
    with pytest.raises(TetheroptError) as info:
        sim.run(lambda t, obs: Command(np.zeros((4, 3)), roll_to=goal), duration_s=1e-3)
    assert "roll_to[2]" in str(info.value) and "off the target's surface" in str(info.value)


# ------------------------------------------------------------------- the servicing section


@pytest.mark.parametrize("overrides, path, reason", [
    ({"servicing.crawl_goals_m": [[0.575, -0.2, 0.35], [-0.35, -0.2, 0.575], [0.0, 0.0, 0.0], [0.35, -0.2, -0.575]]},
     "servicing.crawl_goals_m[2]", "-0.575 m off the target's surface"),
    ({"servicing.dock_points_m": [[0.4, -0.575, 0.4]]}, "servicing.dock_points_m", "4 expected (got 1)"),
    ({"servicing.slip_robot": 4}, "servicing.slip_robot", "below robots.count = 4"),
    ({"servicing.min_anchored": 4}, "servicing.min_anchored", "at most robots.count − 1 = 3"),
    ({"reels.enabled": "auto"}, "reels.enabled", "servicing needs the reels"),
    ({"servicing.bogus": 1}, "servicing.bogus", "unknown key"),
    ({"servicing.start": "capture"}, "servicing.start", "needs the active capture"),
    ({"servicing.start": "landed"}, "servicing.start", "'docked' or 'capture'"),
    # the placement after the servicing: a problem with a payload, flown with these robots on this target
    ({"servicing.placement": "paper_capture"}, "servicing.placement", "no [payload] with payload.grip_points_m"),
    ({"servicing.placement": "no_such_problem"}, "servicing.placement", "problem file not found"),
    ({"servicing.placement": "servicing"}, "servicing.placement", "'servicing' has a [servicing] section"),
    # a larger cube (its points moved out with it): the payload's goal spot is off its surface
    ({"target.size_m": 1.5, "servicing.dock_points_m": [[0.4, -0.75, 0.4], [-0.4, -0.75, 0.4], [-0.4, -0.75, -0.4],
                                                         [0.4, -0.75, -0.4]],
      "servicing.crawl_goals_m": [[0.75, -0.2, 0.35], [-0.35, -0.2, 0.75], [-0.75, -0.2, -0.35], [0.35, -0.2, -0.75]]},
     "servicing.placement", "payload.goal_point_m: [0.0, -0.575, 0.0] m is -0.175 m off the target's surface"),
])
def test_bad_servicing_input_is_refused_with_its_key(overrides, path, reason):
    with pytest.raises(ProblemError) as info:
        load_problem("servicing", overrides)
    err = info.value
    assert err.path == path and reason in err.reason and "\n" not in str(err), str(err)


def test_a_docked_start_needs_its_dock_points(tmp_path):
    """servicing.start = "docked" (the default) without dock_points_m is refused with the key."""
    from tetheropt.resources import shipped

    text = shipped("problems", "servicing.toml").read_text()
    f = tmp_path / "no_dock_points.toml"
    f.write_text("\n".join(line for line in text.splitlines() if not line.startswith("dock_points_m")))
    with pytest.raises(ProblemError) as info:
        load_problem(f)
    assert info.value.path == "servicing.dock_points_m" and "needed to start docked" in info.value.reason


def test_a_capture_that_has_not_docked_every_robot_is_reported_with_its_trajectory():
    """servicing.start = "capture": the crawl starts from every robot gripping; a capture cut
    short (0.05 s, before the net reaches the cube) is a one-line error naming capture_s, and the
    capture's trajectory is kept on the error."""
    from tetheropt.capture import run_servicing

    p = load_problem("capture_servicing", {"servicing.capture_s": 0.05})
    with pytest.raises(TetheroptError) as info:
        run_servicing(p, progress=False)
    msg = str(info.value)
    assert msg.startswith("servicing.capture_s:") and "0 of 4 robots grip" in msg and "\n" not in msg
    assert info.value.trajectory.t[-1] == pytest.approx(0.05)


@pytest.mark.slow
def test_a_crawl_planned_from_the_captured_state_flies_to_its_goal():
    """The chain capture -> crawl (servicing.start = "capture", problems/capture_servicing.toml):
    after the active capture's capture_s (15 m/s, physical contact) every robot grips wherever it
    docked; the crawl planned from that state (not from a constructed docked one) flies the first
    robot of its order from where it docked to its goal on a side face, the other three gripping and still
    throughout, no grip lost, every arm below the grip strength; its anchor ends on the goal's
    (within the servicing's goal tolerance)."""
    from tetheropt.capture import CaptureController, CrawlController
    from tetheropt.capture.servicing import GOAL_TOLERANCE_M
    from tetheropt.plan import crawl

    p = load_problem("capture_servicing")
    sim = Simulator(p)
    sim.run(CaptureController(p), duration_s=p.servicing.capture_s)
    assert sim.state.grip_on.all(), sim.state.grip_on
    goals = np.asarray(p.servicing.crawl_goals_m, float)
    r = crawl(p, sim, goals, min_anchored=3).order[0]
    one = np.full_like(goals, np.nan)  # the others stay
    one[r] = goals[r]
    plan = crawl(p, sim, one, min_anchored=3)
    assert [mv.robot for mv in plan.moves] == [r]
    crawler = CrawlController(p, plan)
    t0 = sim.state.t
    traj = sim.run(crawler, duration_s=plan.duration_s + 6.0)
    assert crawler.done, crawler.log
    others = np.arange(4) != r
    assert ((traj.grip[:, others] == 1) & (traj.rolling[:, others] == 0)).all()  # three anchored throughout
    assert not [e for e in traj.events if e["kind"] == "release"], traj.events
    assert traj.reel_tension.max() < p.robots.grip_strength_n
    goal_anchor = goals[r] + p.robots.radius_m * traj.grip_normal[-1, r]
    assert np.linalg.norm(traj.grip_anchor[-1, r] - goal_anchor) < GOAL_TOLERANCE_M, traj.grip_anchor[-1, r]
    assert traj.t[0] == pytest.approx(t0)


def test_the_shipped_servicing_problem_docks_at_rest():
    """problems/servicing.toml (physical Hertz contact) docks its network at rest: 0.2 s later no
    node moves faster than 1 mm/s relative to the target, every grip holds, the audit closes."""
    p = load_problem("servicing")
    sim = docked(p, np.array(p.servicing.dock_points_m))
    traj = sim.run(duration_s=0.2)
    assert np.linalg.norm(traj.node_vel[-1] - traj.target_vel[-1], axis=1).max() < 1e-3
    assert traj.grip[-1].tolist() == [1, 1, 1, 1]


def test_a_push_changes_momentum_by_its_impulse():
    """Simulator.push applies an external force at a robot for whole controller intervals: the
    total momentum changes by exactly force × duration (Newton's second law), and the push's work
    is booked with the thrust's, so the audit still closes."""
    sim = Simulator(base_problem({**LINE, "tether.diameter_m": 1e-3, "robots.mass_kg": 3.0, "sim.duration_s": 0.1,
                                  "sim.control_rate_hz": 100.0}))
    f = np.array([0.0, 40.0, 0.0])
    sim.push(1, f, 0.05)
    traj = sim.run(lambda t, obs: np.zeros((2, 3)))
    np.testing.assert_allclose(_momentum(traj, -1) - _momentum(traj, 0), f * 0.05, atol=1e-9)
    assert abs(traj.energy_residual()[-1]) < 1e-3 * traj.energy["work_thrust"][-1]
    with pytest.raises(TetheroptError, match="no robot 2"):
        sim.push(2, f, 0.1)


@pytest.mark.slow
def test_the_servicing_demo_crawls_slips_and_recovers(tmp_path):
    """`tetheropt demo --servicing` (problems/servicing.toml, physical contact): all four robots
    cross from the front face to the side faces one at a time, never fewer than three anchored and
    no grip lost; the pulled robot's grip tears at its strength and it is back and gripping within
    15 s near its anchor, no other grip lost, no element broken. Then the robots crawl back to the
    grip points of payload_placement.toml, take its 10 kg box there and place it within 1 cm and 2°
    of its spot by reeling, the placement going on from the servicing's time. The outputs are
    written."""
    import json

    from tetheropt.cli import main

    assert main(["demo", "--servicing", "--out", str(tmp_path), "--quiet"]) == 0
    out = tmp_path / "servicing"
    for name in ("trajectory.h5", "metrics.json", "snapshots.png", "energy.png", "reels.png", "view.html"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["crawl_arrived"] == 4 and m["crawl_min_anchored"] >= 3 and m["crawl_grips_lost"] == 0, m
    assert m["slip_torn"] and m["slip_load_n"] == pytest.approx(m["grip_strength_n"], rel=0.05), m
    assert m["slip_recovered"] and m["slip_recovery_s"] < 15.0 and m["slip_regrip_off_anchor_m"] < 0.3, m
    assert m["other_grips_lost"] == 0 and m["robots_gripping_at_end"] == 4 and m["tether_breaks"] == 0, m
    assert m["max_tension_n"] < m["grip_strength_n"] and m["energy_balance_error"] < 1e-2, m
    # then the gather (one robot moving at a time, no grip lost) and the payload: placed within 1 cm
    # and 2° of its spot, every arm below its bound all the way
    assert m["gather_min_anchored"] >= 3 and m["gather_grips_lost"] == 0 and m["gather_time_s"] > 0.0, m
    for name in ("trajectory.h5", "snapshots.png"):
        assert (out / "gather" / name).is_file(), name
    pm = json.loads((out / "placement" / "metrics.json").read_text())
    assert pm["duration_s"] == pytest.approx(4.0), pm  # payload_placement's sim.duration_s, after the gather
    assert pm["position_error_m"] < 0.01 and pm["attitude_error_deg"] < 2.0, pm
    assert pm["max_peak_tension_n"] < pm["tension_bound_n"] and pm["grips_lost"] == 0, pm
    assert pm["min_arm_tension_placed_n"] > 0.0, pm  # every arm taut once placed
    for name in ("trajectory.h5", "metrics.json", "snapshots.png", "reels.png", "view.html"):
        assert (out / "placement" / name).is_file(), name


def test_a_failed_gather_is_one_line_and_keeps_the_servicing_flown(tmp_path, monkeypatch, capsys):
    """`demo --servicing` whose gather fails (here: refused at once; the servicing cut to 0.05 s):
    exit code 2 with a one-line error naming servicing.placement, and the servicing flown before
    it written (trajectory, metrics, plots), nothing of a placement."""
    import tetheropt.capture.servicing as S
    from tetheropt.cli import main

    def refuse(problem, placing, sim, result, progress):
        err = TetheroptError("servicing.placement: the gather did not end at payload.grip_points_m")
        err.servicing = result
        raise err

    real = S.run_servicing
    monkeypatch.setattr(S, "run_servicing", lambda p, progress=None: real(p.with_overrides({"sim.duration_s": 0.05}),
                                                                       progress))
    monkeypatch.setattr(S, "_gather_and_place", refuse)
    assert main(["demo", "--servicing", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: servicing.placement: the gather did not end at payload.grip_points_m"], err
    out = tmp_path / "servicing"
    for name in ("trajectory.h5", "metrics.json", "snapshots.png", "energy.png", "reels.png", "view.html"):
        assert (out / name).is_file(), name
    assert not (out / "placement").exists()


def test_rolling_and_attached_series_survive_a_file(tmp_path):
    """The servicing series (rolling, attached, grip anchors) and a break's event are saved and
    loaded unchanged."""
    from tetheropt.sim import Trajectory

    _, traj = _flying_apart(1.0)
    back = Trajectory.load(traj.save(tmp_path / "t.h5"))
    for name in ("rolling", "attached", "grip_anchor", "grip_normal"):
        np.testing.assert_array_equal(getattr(traj, name), getattr(back, name), err_msg=name)
    assert [e for e in back.events if e["kind"] == "break"] == [e for e in traj.events if e["kind"] == "break"]
    assert back.attached[-1].tolist() == traj.attached[-1].tolist()


def test_a_restart_keeps_a_let_go_arm_cut():
    """tetheropt.sim.restart at a sample after a detach: the arm stays cut (no element joins the
    robot again, its reel does not act), as in the run."""
    from tetheropt.sim import restart

    p = base_problem({**LINE, "tether.diameter_m": 1e-3, "sim.duration_s": 0.05, "robots.mass_kg": 3.0,
                      "reels.enabled": True, "reels.stored_length_m": 0.3})
    sim = Simulator(p)
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), detach=np.array([1, 0]) if t < 0.01 else None))
    again = restart(p, traj, 0.04)
    from tetheropt.sim.kernels import SV_CUT

    assert again.state.service[:, SV_CUT].tolist() == [1.0, 0.0]
    e = again.model.arm_edges[0, again.state.reel_k[0]]
    assert np.isinf(again.state.rest[e])


def test_payload_grip_points_off_the_surface_are_refused():
    with pytest.raises(ProblemError) as info:
        load_problem("payload_placement", {"payload.grip_points_m": [[0.4, -0.575, 0.4], [-0.4, -0.575, 0.4],
                                                                     [-0.4, -0.9, -0.4], [0.4, -0.575, -0.4]]})
    err = info.value
    assert err.path == "payload.grip_points_m[2]" and "off the target's surface" in err.reason, str(err)
