"""tetheropt.plan.reel_in: the reel-in optimizer against closed-form optimal-control answers, its input
checks, its plan file and its open-loop playback (and, flown in the simulator, the docking)."""

from pathlib import Path

import numpy as np
import pytest

from tetheropt import PlanFailed, ProblemError, load_problem
from tetheropt.plan import Plan, ReelInStart, open_loop, reel_in

# a single robot on a straight arm: the anchor at the centre of the target's +x face, the arm
# leaving it at asin(r/l_f) from the face so that the robot's centre lands at height r on the face
# with the arm at l_f (the docking point given); the target held (target_fixed) or free
H = 0.575  # half the shipped 1.15 m cube
PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def one_robot(mass=3.0, v_max=0.5, t_max=1.0, f_max=0.05, l_min=0.3, **extra):
    spec = {"orbit": {"dynamics": "free"}, "tether": {"topology": "none", "nodes": 1},
            "robots": {"count": 1, "mass_kg": mass, "grip_max_speed_m_s": 3.0, "max_thrust_n": f_max},
            # T_max = min(reel stall, grip strength, breaking load) / 1.5 = the stall / 1.5
            "reels": {"max_rate_m_s": v_max, "max_tension_n": 1.5 * t_max, "min_length_m": l_min}}
    for k, v in extra.items():
        spec.setdefault(k, {}).update(v)
    return load_problem(spec)


def line_start(problem, D, l_f=0.3):
    """Robot at rest at l_f + D from the anchor, on the line that ends at its docking point."""
    r = problem.robots.radius_m
    b = np.array([H, 0.0, 0.0])
    e = np.array([r / l_f, np.sqrt(1 - (r / l_f) ** 2), 0.0])
    start = ReelInStart(robot_pos=[b + (l_f + D) * e], robot_vel=[[0.0, 0.0, 0.0]], arm_length=[l_f + D], anchor=[b])
    return start, b + l_f * e, e


@pytest.fixture(scope="module")
def min_time_plan():
    prob = one_robot()
    start, dock, e = line_start(prob, D=2.0)
    plan = reel_in(prob, start, docking_points=[dock], objective="time", intervals=40, min_tension_n=0.05,
                   target_fixed=True)
    return prob, plan, e


def test_minimum_time_reel_in_is_bang_bang_with_the_closed_form_time(min_time_plan):
    """Minimum-time reel-in along a straight arm (ρ̈ = −(T + F_r)/m, |ρ̇| ≤ v, T ≤ T_max, |F| ≤ F_max, from
    rest): accelerate at a = (T_max + F_max)/m until ρ̇ = −v, then reel at v (the thrust F = T_min
    outward holds the speed against the least tension): t* = D/v + m v/(2(T_max + F_max)). The
    discrete plan's feasible set lies inside the continuous one (the collocation is exact for a
    constant acceleration, the rate bound holds at the nodes and the speed is linear between them),
    so t* ≤ t_N, and only the interval holding the switch loses: t_N − t* ≤ a Δt²/(2v)."""
    prob, plan, e = min_time_plan
    D, m, v, t_max, f_max = 2.0, 3.0, 0.5, 1.0, 0.05
    t_star = D / v + m * v / (2 * (t_max + f_max))
    a = (t_max + f_max) / m
    dt = plan.duration_s / plan.intervals
    assert plan.success
    assert t_star - 1e-6 <= plan.duration_s <= t_star + a * dt ** 2 / (2 * v) + 1e-6
    assert plan.duration_s == pytest.approx(t_star, rel=1e-3)
    T = plan.tension[:, 0]
    rate_nodes = np.asarray(plan.meta["reel_rate_nodes_m_s"])[:, 0]
    accel = rate_nodes[1:] < v - 1e-6  # intervals that end below the rate bound
    switch = int(np.argmin(accel))  # the first interval that reaches it
    assert accel[:switch].all() and not accel[switch:].any()
    np.testing.assert_allclose(T[:switch], t_max, rtol=1e-5)  # bang: the tension bound
    np.testing.assert_allclose(plan.reel_rate[switch + 1:, 0], v, rtol=1e-6)  # then the rate bound
    np.testing.assert_allclose(T[switch + 1:], 0.05, atol=1e-5)  # at T_min ...
    np.testing.assert_allclose(plan.thrust[switch + 1:, 0] @ e, 0.05, atol=1e-5)  # ... held by the thrust
    np.testing.assert_allclose(plan.thrust[:switch, 0] @ e, -f_max, atol=1e-5)  # which pulled in before
    assert plan.arm_length[-1, 0] == pytest.approx(0.3, abs=1e-7)


@pytest.mark.parametrize("t_f, regime", [(5.0, "rate-bound"), (10.0, "accelerating")])
def test_peak_tension_objective_matches_the_least_constant_tension(t_f, regime):
    """Least peak tension to reel D in a fixed t_f from rest (thrust F_max inward helping): with the
    rate bound reached (v t_f ≤ 2D) accelerate at a = v²/(2(v t_f − D)) then reel at v, so
    τ* = m v²/(2(v t_f − D)) − F_max; otherwise accelerate all the way, a = 2D/t_f², τ* = 2 m D/t_f² − F_max.
    t_f = 5 s puts the switch (t = 2(v t_f − D)/v = 2 s) on node 16 of 40: the plan is exact."""
    D, m, v, f_max = 2.0, 3.0, 0.5, 0.05
    prob = one_robot()
    start, dock, e = line_start(prob, D=D)
    plan = reel_in(prob, start, docking_points=[dock], objective="peak_tension", duration_s=t_f, intervals=40,
                   min_tension_n=0.05, target_fixed=True)
    tau = m * v ** 2 / (2 * (v * t_f - D)) - f_max if regime == "rate-bound" else 2 * m * D / t_f ** 2 - f_max
    assert (v * t_f <= 2 * D) == (regime == "rate-bound")
    assert plan.success
    assert plan.tension.max() == pytest.approx(tau, rel=1e-5)
    assert plan.meta["peak_tension_bound_n"] == pytest.approx(tau, rel=1e-5)
    assert plan.duration_s == t_f


def test_a_free_target_closes_at_the_reduced_mass_acceleration_and_keeps_the_momentum():
    """Robot (m) and a free target (M) pulled together by the arm's tension along a line through the
    target's centre of mass (no torque): their separation closes at T/μ, μ = mM/(m + M), so the
    minimum time at the tension bound is t* = √(2 D μ/T_max) (√(2 D m/T_max) with the target held);
    the tension is internal: the total momentum m v + M V stays zero and the centre of mass stays."""
    m, M, D, t_max = 3.0, 20.0, 0.5, 0.1
    prob = one_robot(mass=m, t_max=t_max, l_min=0.05, target={"mass_kg": M})
    r = prob.robots.radius_m
    b = np.array([H, 0.0, 0.0])
    start = ReelInStart(robot_pos=[b + [r + D, 0, 0]], robot_vel=[[0, 0, 0]], arm_length=[r + D], anchor=[b])
    dock = [b + [r, 0, 0]]
    times = {}
    for fixed in (True, False):
        plan = reel_in(prob, start, docking_points=dock, objective="time", intervals=20, min_tension_n=0.0,
                       max_thrust_n=0.0, target_fixed=fixed)  # (no thrust)
        assert plan.success
        times[fixed] = plan.duration_s
        np.testing.assert_allclose(plan.tension, t_max, rtol=1e-6)
    mu = m * M / (m + M)
    assert times[True] == pytest.approx(np.sqrt(2 * D * m / t_max), rel=1e-6)
    assert times[False] == pytest.approx(np.sqrt(2 * D * mu / t_max), rel=1e-6)
    s = plan.states()
    p = m * s["robot_vel"][:, 0] + M * s["target_vel"]
    assert np.abs(p).max() < 1e-9 * m * 0.2
    com = m * s["robot_pos"][:, 0] + M * s["target_pos"]
    np.testing.assert_allclose(com, np.broadcast_to(com[0], com.shape), atol=1e-9)
    assert s["target_pos"][-1, 0] == pytest.approx(m / (m + M) * D, abs=1e-7)  # towards the robot (+x)


def test_a_start_whose_arms_touch_nothing_is_refused_naming_why():
    """A simulator at its initial state (the net 3 m in front of the target) has no arm node on the
    target's surface: nothing to pull against."""
    from tetheropt.sim import Simulator

    prob = load_problem(PROBLEMS / "paper_capture.toml", {"reels.enabled": True})
    with pytest.raises(PlanFailed, match=r"no arm touches the target at t = 0 s: nothing to reel against"):
        reel_in(prob, Simulator(prob))


@pytest.mark.parametrize("field, value, needle", [
    ("robot_pos", [[1.0, 2.0]], "ReelInStart.robot_pos: must have shape (R, 3)"),
    ("robot_vel", [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], "ReelInStart.robot_vel: must have shape (1, 3)"),
    ("arm_length", [1.0, 2.0], "ReelInStart.arm_length: must have shape (1,)"),
    ("anchor", [[0.0, 0.0]], "ReelInStart.anchor: must have shape (1, 3)"),
    ("target_quat", [1.0, 1.0, 0.0, 0.0], "ReelInStart.target_quat: must be a unit quaternion"),
    ("robot_vel", [[np.nan, 0.0, 0.0]], "ReelInStart.robot_vel: must be finite"),
])
def test_a_start_of_the_wrong_shape_is_refused_naming_the_field(field, value, needle):
    """Shapes are checked where the start is made, naming the field and the shape expected."""
    kw = dict(robot_pos=[[2.0, 0.0, 0.0]], robot_vel=[[0.0, 0.0, 0.0]], arm_length=[1.4], anchor=[[H, 0.0, 0.0]])
    kw[field] = value
    with pytest.raises(ProblemError) as info:
        ReelInStart(**kw)
    assert needle in str(info.value)


def test_planner_arguments_are_checked_against_the_problem():
    """Robot count, docking-point shape, objective and duration kind are checked before any solve."""
    prob = one_robot()
    start, dock, _ = line_start(prob, D=1.0)
    two = ReelInStart(robot_pos=[start.robot_pos[0]] * 2, robot_vel=[[0, 0, 0]] * 2, arm_length=[1.3, 1.3],
                      anchor=[start.anchor[0]] * 2)
    cases = [((two,), {}, "robots.count = 1"),
             ((start,), {"docking_points": [[0.0, 0.0]]}, "docking_points: must be (1, 3)"),
             ((start,), {"objective": "fuel"}, "objective: must be one of time, energy, peak_tension"),
             ((start,), {"objective": "time", "duration_s": 3.0}, "needs a free final time"),
             ((start,), {"objective": "energy", "duration_s": (1.0, 3.0)}, "needs a fixed duration"),
             (("not a start",), {}, "start: must be a ReelInStart")]
    for args, kw, needle in cases:
        with pytest.raises(ProblemError) as info:
            reel_in(prob, *args, **kw)
        assert needle in str(info.value)


def test_plan_file_keeps_the_reel_datasets_and_plans_without_them_still_load(min_time_plan, tmp_path):
    """The reel-in datasets (reel_rate, tension, arm_length) survive save/load; a plan file without
    them (an approach plan) loads with them absent."""
    _, plan, _ = min_time_plan
    back = Plan.load(plan.save(tmp_path / "plan.h5"))
    assert back.kind == "reel-in"
    for k in ("reel_rate", "tension", "arm_length", "thrust", "x"):
        np.testing.assert_array_equal(getattr(back, k), getattr(plan, k))
    assert back.meta["docking_points_body_m"] == plan.meta["docking_points_body_m"]
    bare = Plan(t=plan.t, x=plan.x, thrust=plan.thrust, settings={}, objective_kind="energy", objective=0.0,
                status="", success=True, iterations=0, build_s=0.0, solve_s=0.0, node_mass_kg=plan.node_mass_kg)
    old = Plan.load(bare.save(tmp_path / "old.h5"))
    assert old.reel_rate is None and old.tension is None and old.arm_length is None


def test_open_loop_plays_the_reel_rate_continuously_and_holds_a_gripped_robot(min_time_plan):
    """The reel rate is the robot's radial speed, continuous under a bounded tension: the playback
    interpolates the plan's node rates (its integral over an interval equals the planned length
    change to the trapezoid's error); a robot whose gripper holds stops reeling and thrusting."""
    from types import SimpleNamespace

    from tetheropt.sim import Command

    _, plan, _ = min_time_plan
    t0 = 10.0
    ctl = open_loop(plan, t0=t0)
    nodes = np.asarray(plan.meta["reel_rate_nodes_m_s"])[:, 0]
    k = 5
    tm = 0.5 * (plan.t[k] + plan.t[k + 1])
    cmd = ctl(t0 + tm, SimpleNamespace(grip=np.zeros(1)))
    assert isinstance(cmd, Command)
    assert cmd.reel_rate[0] == pytest.approx(0.5 * (nodes[k] + nodes[k + 1]), rel=1e-9)
    np.testing.assert_allclose(cmd.thrust, plan.thrust[k])
    assert cmd.grip[0] == 1
    held = ctl(t0 + tm, SimpleNamespace(grip=np.ones(1)))
    assert held.reel_rate[0] == 0.0 and not held.thrust.any()
    after = ctl(t0 + plan.duration_s + 0.1, None)
    assert after.reel_rate[0] == 0.0 and not after.thrust.any()
    dl = plan.arm_length[k, 0] - plan.arm_length[k + 1, 0]
    assert 0.5 * (nodes[k] + nodes[k + 1]) * (plan.t[k + 1] - plan.t[k]) == pytest.approx(dl, rel=1e-3)
