"""The crawl (paper §5: once docked, the robots "crawl onto the satellite's surface with each robot
moving one by one"): the planner's moves and their bounds, its refusals, and the controller flying
the plan in the simulator from the docked network. Each test names the law or requirement it
checks."""

import numpy as np
import pytest

from tetheropt.capture.crawl import CrawlController
from tetheropt.capture.docked import docked
from tetheropt.errors import ProblemError
from tetheropt.plan.crawl import DEFAULT_ACCEL_M_S2, DEFAULT_SLACK_M, _arm_distance, _balance_residual, crawl
from tetheropt.problem import load_problem
from tetheropt.sim.kernels import quat_to_matrix

# the paper's 1.15 m cube in deep space, the network docked on its front face (y = −0.575 m); the
# contact stiffer than the paper's K = 500 (which lets a 20 N arm press a robot 6 cm into the
# face), the roll twice the default speed and the controller at 250 Hz to keep the flights short
CRAWL = {"tether.nodes": 29, "sim.dt_s": 1e-5, "reels.enabled": True, "orbit.dynamics": "free",
         "aero.density_kg_m3": 0.0, "robots.roll_speed_m_s": 0.2, "sim.control_rate_hz": 250.0,
         "contact.stiffness": 2e4}
FRONT = np.array([[0.4, -0.575, 0.4], [-0.4, -0.575, 0.4], [-0.4, -0.575, -0.4], [0.4, -0.575, -0.4]])
# each robot over its nearest edge onto a side face (x = ±0.575, z = ±0.575), 0.275 m past the edge
SIDES = np.array([[0.575, -0.3, 0.4], [-0.4, -0.3, 0.575], [-0.575, -0.3, -0.4], [0.4, -0.3, -0.575]])


@pytest.fixture(scope="module")
def problem():
    return load_problem("paper_capture", CRAWL)


@pytest.fixture(scope="module")
def plan(problem):
    return crawl(problem, docked(problem, FRONT).state, SIDES)


@pytest.fixture(scope="module")
def flight(problem, plan):
    sim = docked(problem, FRONT)
    ctl = CrawlController(problem, plan)
    traj = sim.run(ctl, duration_s=plan.duration_s + 3.0)
    return sim, ctl, traj


def _normal(goal):
    """The outward normal of the cube's face a point of it lies on."""
    n = np.zeros(3)
    axis = int(np.argmax(np.abs(goal)))
    n[axis] = np.sign(goal[axis])
    return n


def _body(traj, k, x):
    R = np.zeros((3, 3))
    quat_to_matrix(traj.target_quat[k], R)
    return (x - traj.target_pos[k]) @ R


def test_each_move_is_a_converged_minimum_time_profile_within_its_bounds(problem, plan):
    """Per move, IPOPT succeeds; 0 ≤ ṡ ≤ roll speed, |s̈| ≤ its bound, |l̇| ≤ reels.max_rate_m_s and
    |l̈| ≤ reels.max_accel_m_s2; the arm stays taut, d(s) ≤ l ≤ d(s) + slack; the planned lengths
    integrate the planned reel rates. Minimum time with |s̈| ≤ a and ṡ ≤ v over a path of length S
    (S > v²/a) is the bang-coast-bang profile, T* = S/v + v/a: the plan's time within 1 %."""
    v, a = problem.robots.roll_speed_m_s, DEFAULT_ACCEL_M_S2
    w, j = problem.reels.max_rate_m_s, problem.reels.max_accel_m_s2
    assert sorted(plan.order) == [0, 1, 2, 3] and len(plan.moves) == 4
    for m in plan.moves:
        assert m.stats["status"] == "Solve_Succeeded" and m.stats["success"], m.stats
        assert m.s[0] == pytest.approx(0.0, abs=1e-9) and m.s[-1] == pytest.approx(m.length_m, abs=1e-6)
        assert m.speed.min() >= -1e-7 and m.speed.max() <= v * (1 + 1e-6)
        assert np.abs(m.accel).max() <= a * (1 + 1e-6)
        assert np.abs(m.reel_rate).max() <= w * (1 + 1e-6)
        dt = np.diff(m.t)
        assert np.abs(np.diff(m.reel_rate)).max() <= j * dt[0] * (1 + 1e-6)
        np.testing.assert_allclose(np.diff(m.arm_length), -m.reel_rate * dt, atol=1e-9)
        band = m.arm_length - m.distance
        assert band.min() >= -1e-6 and band.max() <= DEFAULT_SLACK_M + 1e-6, (band.min(), band.max())
        assert m.duration_s == pytest.approx(m.length_m / v + v / a, rel=0.01)
        # the path ends at the goal's anchor (its surface point stood off by the robot's radius)
        np.testing.assert_allclose(m.contact[-1], m.goal, atol=1e-6)
        np.testing.assert_allclose(m.anchor[-1], m.goal + problem.robots.radius_m * _normal(m.goal), atol=1e-6)
    assert plan.duration_s == pytest.approx(sum(m.duration_s for m in plan.moves))


def test_the_arm_bound_is_the_taut_length_over_the_surface(problem):
    """A taut arm takes the shortest route over the target. On the flat face, from the hub (on
    the surface) to a robot's centre (its radius off it), that is the straight line between them.
    Over one edge it is the unfolding law: with a and b the hub's and the centre's distances from
    the edge's line and Δ their separation along it, d = √((a + b)² + Δ²); that is shorter than
    the central-projection path with its stub up to the centre (the docked network's)."""
    sim = docked(problem, FRONT)
    m = sim.model
    r_t = 0.5 * problem.tether.diameter_m
    hub = np.array([0.0, -0.575 - r_t, 0.0])
    centre = np.array([0.4, -0.675, 0.4])
    assert _arm_distance(m, hub, FRONT[0], centre, r_t) == pytest.approx(np.linalg.norm(centre - hub), rel=1e-9)
    for hub in (np.array([0.0, -0.575 - r_t, 0.0]), np.array([0.05, -0.69, -0.02])):  # on the face, lifted off it
        side_c, side_a = np.array([0.575, -0.3, 0.4]), np.array([0.675, -0.3, 0.4])
        d = _arm_distance(m, hub, side_c, side_a, r_t)
        edge = np.array([0.575, -0.575, 0.0]) + r_t * np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)  # the edge x = −y = 0.575
        a = np.hypot(*(hub - edge)[:2])
        b = np.hypot(*(side_a - edge)[:2])
        assert d == pytest.approx(np.hypot(a + b, side_a[2] - hub[2]), rel=1e-6)
        from tetheropt.capture.docked import surface_path
        p = np.vstack([surface_path(m, hub, side_c, r_t), side_a])
        assert d < np.linalg.norm(np.diff(p, axis=0), axis=1).sum()


def test_the_order_is_balanced_then_shortest_move_first(problem):
    """The stated rule: every move of the 'x' is balanced at the hub, so the shortest goes first
    (robot 2's goal 0.1 m over its edge), the rest by robot index (equal lengths to the mm)."""
    goals = SIDES.copy()
    goals[2] = [-0.575, -0.475, -0.4]
    p = crawl(problem, docked(problem, FRONT).state, goals)
    assert p.order == [2, 0, 1, 3], p.order
    lengths = {m.robot: m.length_m for m in p.moves}
    assert lengths[2] < min(lengths[r] for r in (0, 1, 3))


def test_a_pull_is_balanced_only_by_arms_that_span_its_opposite():
    """Statics at the hub (tensions ≥ 0, the surface takes the normal part): arms along −x, ±y
    balance a pull along +x exactly; arms along +x and +y alone cannot (residual 1: no
    non-negative tension has a −x part); the normal part of a pull is the surface's."""
    n = np.array([0.0, 0.0, 1.0])
    x, y = np.eye(3)[0], np.eye(3)[1]
    assert _balance_residual(x, [-x, y, -y], n) == pytest.approx(0.0, abs=1e-12)
    assert _balance_residual(x, [x, y], n) == pytest.approx(1.0)
    assert _balance_residual(x + 3 * n, [-x, y, -y], n) == pytest.approx(0.0, abs=1e-12)


def test_a_goal_off_the_surface_is_refused(problem):
    sim = docked(problem, FRONT)
    goals = SIDES.copy()
    goals[2] = [-0.3, -0.3, -0.3]  # inside the target
    with pytest.raises(ProblemError) as info:
        crawl(problem, sim.state, goals)
    assert info.value.path == "goals[2]" and "off the target's surface" in info.value.reason
    assert "\n" not in str(info.value)


def test_a_goal_opposite_its_robot_is_refused(problem):
    """The path is the central projection of the chord start → goal: through the centre of mass
    it has no direction (and near it the projection races round the body), so such a goal needs an
    intermediate one."""
    goals = np.full((4, 3), np.nan)
    goals[0] = -FRONT[0]
    with pytest.raises(ProblemError) as info:
        crawl(problem, docked(problem, FRONT).state, goals)
    assert info.value.path == "goals[0]" and "intermediate goal" in info.value.reason and "\n" not in str(info.value)


def test_a_goal_for_a_robot_that_does_not_grip_is_refused(problem):
    sim = docked(problem, FRONT)
    sim.state.grip_on[1] = 0
    with pytest.raises(ProblemError) as info:
        crawl(problem, sim.state, SIDES)
    assert info.value.path == "goals[1]" and "does not grip" in info.value.reason and "\n" not in str(info.value)


def test_more_anchored_robots_than_one_moving_allows_is_refused(problem):
    sim = docked(problem, FRONT)
    with pytest.raises(ProblemError) as info:
        crawl(problem, sim.state, SIDES, min_anchored=4)
    assert info.value.path == "min_anchored" and "at most R − 1 = 3" in info.value.reason
    assert "\n" not in str(info.value)


def test_all_four_robots_crawl_onto_the_side_faces_one_at_a_time(problem, plan, flight):
    """Paper §5 flown in the simulator: every robot crawls from the front face over an edge onto
    a side face. Requirements: at every sample at least three robots grip and do not roll (and
    never two roll at once); no grip is lost (no release event, every grip closed throughout); no
    element breaks and every tension stays below the grip strength and the breaking load; each
    move starts only once the previous robot has arrived; every robot ends within 2 cm of its
    goal (its centre at the goal's surface point stood off by its radius)."""
    sim, ctl, traj = flight
    assert traj.status == "completed" and ctl.done, (traj.status, ctl.phase, ctl.log)
    anchored = ((traj.grip == 1) & (traj.rolling == 0)).sum(axis=1)
    assert anchored.min() >= 3
    assert traj.rolling.sum(axis=1).max() <= 1
    assert traj.grip.min() == 1
    kinds = {e["kind"] for e in traj.events}
    assert "release" not in kinds and "break" not in kinds, traj.events
    peak = float(traj.peak_tension.max())
    assert peak < problem.robots.grip_strength_n and peak < sim.model.breaking_load_n, peak
    assert [e["robot"] for e in ctl.log] == plan.order
    for prev, nxt in zip(ctl.log, ctl.log[1:]):
        assert prev["arrive_s"] is not None and nxt["start_s"] >= prev["arrive_s"] + ctl.settle_s - 1e-9
    # each robot rolled only during its own move
    t = traj.t
    for e in ctl.log:
        during = (t >= e["start_s"]) & (t <= e["arrive_s"] + 0.01)
        others = [r for r in range(4) if r != e["robot"]]
        assert traj.rolling[during][:, others].max() == 0
    for m in plan.moves:
        robot_b = _body(traj, -1, traj.robot_pos[-1, m.robot])
        assert np.linalg.norm(robot_b - m.path_anchor[-1]) < 0.02, (m.robot, robot_b, m.path_anchor[-1])


def _arm_excess(problem, sim, plan, ctl, traj):
    """Per move, the moving arm's deployed length at arrival less the taut length over the surface
    (the planner's d on the flown geometry: where the hub and the robot's anchor are then), and
    the arm's tension then."""
    hub_node = int(sim.model.arm_nodes[0, sim.model.arm_count[0]])
    out = []
    for m, e in zip(plan.moves, ctl.log):
        k = int(np.searchsorted(traj.t, e["arrive_s"]))
        hub = _body(traj, k, traj.node_pos[k, hub_node])
        d = _arm_distance(sim.model, hub, m.goal, traj.grip_anchor[k, m.robot], 0.5 * problem.tether.diameter_m)
        out.append((traj.arm_length[k, m.robot] - d, traj.reel_tension[k, m.robot]))
    return out


def test_each_move_is_flown_in_the_planned_time_with_its_arm_taut(problem, plan, flight):
    """The controller follows the plan's profile: each move takes its planned duration (within
    5 % and one control step). At arrival the moving arm is taut: it carries tension, and its
    deployed length is the taut length over the surface less at most 2 cm (the robot and the
    tether press into the contact) and more by at most 7 cm: the 29-node tether's elements are
    0.29 m long, and the one crossing an edge is a straight chord clear of it, longer than the arm
    wrapped round it (with 61 nodes: within 2 cm, ``test_a_finer_tether_lies_taut_over_the_edge``)."""
    sim, ctl, traj = flight
    for m, e in zip(plan.moves, ctl.log):
        flown = e["arrive_s"] - e["start_s"]
        assert flown == pytest.approx(m.duration_s, rel=0.05, abs=0.01), (m.robot, flown, m.duration_s)
    for excess, tension in _arm_excess(problem, sim, plan, ctl, traj):
        assert -0.02 <= excess <= 0.07 and tension > 1.0, (excess, tension)


@pytest.mark.slow
def test_a_finer_tether_lies_taut_over_the_edge():
    """With 61 nodes (7 free elements an arm) each moving arm ends within 2 cm of the taut length
    over the surface: the planner's d is the length a taut arm takes."""
    p = load_problem("paper_capture", {**CRAWL, "tether.nodes": 61, "sim.dt_s": 8e-6})
    sim = docked(p, FRONT)
    plan = crawl(p, sim.state, SIDES)
    ctl = CrawlController(p, plan)
    traj = sim.run(ctl, duration_s=plan.duration_s + 3.0)
    assert ctl.done and ((traj.grip == 1) & (traj.rolling == 0)).sum(axis=1).min() >= 3
    for excess, tension in _arm_excess(p, sim, plan, ctl, traj):
        assert abs(excess) <= 0.02 and tension > 1.0, (excess, tension)


def test_the_next_move_waits_for_the_robot_to_arrive():
    """Event-driven: planned at 0.2 m/s but flown by robots that roll at 0.1 m/s, each move takes
    longer than planned, the next one starts only once the robot has arrived and settled, and the
    network still keeps three robots anchored."""
    fast = load_problem("paper_capture", CRAWL)
    slow = load_problem("paper_capture", {**CRAWL, "robots.roll_speed_m_s": 0.1})
    goals = np.full((4, 3), np.nan)
    goals[0] = [0.575, -0.5, 0.4]
    goals[1] = [-0.4, -0.5, 0.575]
    p = crawl(fast, docked(fast, FRONT).state, goals)
    assert p.order == [0, 1]
    sim = docked(slow, FRONT)
    ctl = CrawlController(slow, p)
    traj = sim.run(ctl, duration_s=2 * p.duration_s + 2.5)
    assert ctl.done, ctl.log
    a, b = ctl.log
    assert a["arrive_s"] - a["start_s"] > 1.3 * p.moves[0].duration_s
    assert b["start_s"] >= a["arrive_s"] + ctl.settle_s - 1e-9
    assert ((traj.grip == 1) & (traj.rolling == 0)).sum(axis=1).min() >= 3
    assert not [e for e in traj.events if e["kind"] == "release"]


def test_the_crawl_at_the_problems_own_control_rate_and_roll_speed():
    """The tension gain follows the control step (its discrete pole at 0.7 at any rate): at the
    shipped 50 Hz and 0.1 m/s two robots cross to their side faces, three robots anchored
    throughout, no grip lost, tensions below the grip strength, each within 2 cm of its goal."""
    p = load_problem("paper_capture", {**CRAWL, "robots.roll_speed_m_s": 0.1, "sim.control_rate_hz": 50.0})
    goals = np.full((4, 3), np.nan)
    goals[[0, 2]] = SIDES[[0, 2]]
    plan = crawl(p, docked(p, FRONT).state, goals)
    sim = docked(p, FRONT)
    ctl = CrawlController(p, plan)
    traj = sim.run(ctl, duration_s=plan.duration_s + 2.5)
    assert ctl.done, ctl.log
    assert ((traj.grip == 1) & (traj.rolling == 0)).sum(axis=1).min() >= 3
    assert not [e for e in traj.events if e["kind"] in ("release", "break")]
    assert traj.peak_tension.max() < p.robots.grip_strength_n
    for m in plan.moves:
        assert np.linalg.norm(_body(traj, -1, traj.robot_pos[-1, m.robot]) - m.path_anchor[-1]) < 0.02
