"""The OSQP tracker flying reel-in plans (tetheropt.mpc.Tracker on a plan of tetheropt.plan.reel_in):
its linearised model, its commands, docking in the simulator from the plan's start and from
disturbed starts (against the same plan flown open loop), and its bad inputs.

Start: the shipped cube (problems/paper_capture.toml, 1.15 m, 200 kg, free) with a 'line' of 11
nodes between two robots. Robot 0 grips the +x face and holds one end; the line runs straight from
it to the +x/+y edge, bends over the edge (a node on it) and hangs straight to robot 1, at rest,
0.5 m beyond its docking point on the +y face (0.4 m from the edge, on the line: the reel-in is a
pull along the line). Taut, unloaded. Contact stiffness 1e5 (the paper's 500 lets the cord sink
centimetres into the edge, so the wrapped part slides).
"""

import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.capture.docked import _arc, arm_split, stow
from tetheropt.errors import TetheroptError
from tetheropt.mpc import PlanMismatch, Tracker, fly, load_settings
from tetheropt.plan import Plan, reel_in, verify
from tetheropt.sim import Simulator, kernels as K

H = 0.575  # half the cube


def line_problem(**extra):
    o = {"tether.topology": "line", "robots.count": 2, "tether.nodes": 11, "tether.arm_length_m": 2.0,
         "reels.enabled": True, "capture.mode": "passive", "sim.dt_s": 2e-5, "sim.output_rate_hz": 200.0,
         "sim.control_rate_hz": 50.0, "orbit.dynamics": "free", "aero.density_kg_m3": 0.0,
         "contact.stiffness": 1e5}
    o.update(extra)
    return load_problem("paper_capture", o)


def hanging(prob, preload_n=0.0, kick_m_s=(0.0, 0.0, 0.0), D=0.5, s_dock=0.4):
    """The start of the module docstring: ``(simulator, docking point (robot 1's centre, body frame
    = LVLH at the start))``. ``preload_n``: every free element's rest length shortened by T/EA
    (the line pre-loaded to that tension, unknown to the plan); ``kick_m_s``: added to robot 1's
    velocity."""
    sim = Simulator(prob)
    m, st = sim.model, sim.state
    rr, tr = prob.robots.radius_m, 0.5 * prob.tether.diameter_m
    centre0 = np.array([H + rr, H - 1.0, 0.0])
    edge = np.array([H, H, 0.0]) + (m.prm[K.P_EDGE_R] + tr) * np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    u0 = (centre0 - edge) / np.linalg.norm(centre0 - edge)
    far_end = edge + 0.6 * u0  # the arms' common end, three elements from the edge: a node on the edge
    dock = np.array([H - s_dock, H + rr, 0.0])
    e = (dock - edge) / np.linalg.norm(dock - edge)
    centre1 = edge + (np.linalg.norm(dock - edge) + D) * e
    paths = [np.vstack([far_end, centre0]), np.vstack([far_end, edge, centre1])]
    host = np.full(m.node_count, -1, np.int64)
    rest = st.rest.copy()
    f = 1.0 / (1.0 + preload_n / float(m.EA[0]))
    for r in range(2):
        arc = _arc(paths[r])
        L = float(arc[-1])
        l_nom, M = float(m.reel_nominal[r]), int(m.arm_count[r])
        k, l_reel, stored = arm_split(prob, m, r, L, "hanging")
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        for q in range(M + 1):
            if q <= k:
                x = paths[r][-1]
                if q >= 1:
                    host[nodes[q]] = nodes[0]
            else:
                x = np.array([np.interp((M - q) * l_nom, arc, paths[r][:, a]) for a in range(3)])
            st.pos[nodes[q]], st.vel[nodes[q]] = x, 0.0
        for q in range(M):
            rest[edges[q]] = np.inf if q < k else (l_reel if q == k else l_nom) * f
        st.reel_k[r], st.arm_length[r], st.reel_stored[r] = k, L * f, stored + L * (1 - f)
    st.rest[:] = rest
    st.grip_on[0], st.grip_anchor[0], st.grip_normal[0] = 1, centre0, np.array([1.0, 0.0, 0.0])
    stow(sim, host)
    st.scratch["reel_book"][:, 5] = 0.0
    r1 = m.robot_nodes[1]
    st.vel[(host == r1) | (np.arange(m.node_count) == r1)] += np.asarray(kick_m_s, float)
    return sim, dock


@pytest.fixture(scope="module")
def case():
    prob = line_problem()
    sim, dock = hanging(prob)
    plan = reel_in(prob, sim, docking_points=[[0.0, 0.0, 0.0], dock], objective="energy")
    assert plan.success
    return prob, sim, plan


def _docked(rep, r=1, within_m=0.02):
    return rep["docking_miss_m"][r] <= within_m and rep["docking_speed_m_s"][r] < rep["grip_max_speed_m_s"] \
        and rep["grip_time_s"][r] is not None and rep["grips_closed"][r]


def test_tension_column_is_the_pull_on_robot_and_target(case):
    """An arm's tension T pulls the robot towards its anchor (−T e/m) and the target the other way
    (+T e/M): the robot's velocity relative to the target changes by −T e (1/m + 1/M) per second,
    so the linearised step's tension column on the relative velocity is −e (1/m + 1/M) dt (to the
    O(dt²) of the moving arm direction), and on the relative position half of that times dt; the
    other robot is not pulled, the target under it is: −e dt/M on its relative velocity."""
    prob, sim, plan = case
    tr = Tracker(prob, plan, t0=sim.state.t)
    m, M, dt = prob.robots.mass_kg, prob.target.mass_kg, tr.dt
    j = 5
    x = plan.x[j]
    a = np.asarray(plan.meta["anchors_lvlh_m"])[1]  # (the target barely moves: 2 mm by node 5)
    e = x[3:6] - x[6 * 2:6 * 2 + 3] - (a - plan.x[0, 12:15])
    e /= np.linalg.norm(e)
    col = tr.B[j][:, 3 * 2 + 1]  # robot 1's tension
    inv = 1.0 / m + 1.0 / M
    np.testing.assert_allclose(col[9:12], -e * inv * dt, atol=2e-3 * inv * dt)
    np.testing.assert_allclose(col[3:6], -e * inv * dt ** 2 / 2, atol=5e-3 * inv * dt ** 2)
    # robot 0 is not pulled, but the target under it is (+T e/M): its relative velocity changes by −T e/M
    np.testing.assert_allclose(col[6:9], -e / M * dt, atol=2e-3 * dt / M)
    assert tr.nu == 4 * 2 and tr.keep_out.nk == 3 * 2


def test_command_at_the_reference_replays_the_plan(case):
    """With the observation on the reference (no deviation) the QP's optimum is no move: the
    thrust is the plan's, the reel rate at the step's start the plan's rate there (the robot's
    speed towards its anchor), the grippers open away from the docking point and armed within 5 cm
    of it when slower than the grip speed; a robot that grips holds (no thrust, reel held, gripper
    armed)."""
    from types import SimpleNamespace

    prob, sim, plan = case
    tr = Tracker(prob, plan, t0=0.0)
    k = 10
    y = tr.y_ref[k]
    xr = tr.x_ref[k]
    obs = SimpleNamespace(robot_pos=y[:6].reshape(2, 3) + xr[12:15], robot_vel=y[6:].reshape(2, 3) + xr[15:18],
                          target_pos=xr[12:15], target_vel=xr[15:18], target_quat=xr[18:22],
                          target_omega=np.zeros(3), grip=np.array([1, 0]))
    cmd = tr(k * tr.dt, obs)
    np.testing.assert_allclose(cmd.thrust[1], tr.u_ref[k, 3:6], atol=1e-3)
    assert cmd.reel_rate[1] == pytest.approx(tr.keep_out.w_ref[k, 1], abs=1e-3)
    assert cmd.reel_rate[1] > 0.2  # (reeling in at 0.3 m/s there)
    assert list(cmd.grip) == [1, 0] and cmd.reel_rate[0] == 0.0 and not cmd.thrust[0].any()
    # armed within mpc.grip_arm_distance_m (5 cm) of the docking point when slower than the grip speed
    from tetheropt.orbit import quat_matrix

    near = xr[12:15] + quat_matrix(xr[18:22]) @ tr.dock_body[1] + np.array([0.0, 0.03, 0.0])
    for pos, speed, armed in ((near, 0.5, 1), (near, 3.5, 0), (near + [0.0, 0.03, 0.0], 0.5, 0)):
        obs.robot_pos = np.array([obs.robot_pos[0], pos])
        obs.robot_vel = np.array([obs.robot_vel[0], xr[15:18] + [speed, 0.0, 0.0]])
        assert list(tr.grip_armed(obs)) == [1, armed]


@pytest.mark.slow
def test_tracked_flight_from_the_plans_start_docks_within_two_centimetres(case):
    """From the state the plan was made at (the model's regime: a taut, unloaded arm, robot 1 at
    rest), the tracked flight docks robot 1 within 2 cm of its docking point below the grip speed,
    its gripper closes, and no arm element's tension exceeds the plan's bound T_max (nor the reel's
    stall, the grip strength, the breaking load); robot 0 keeps its grip."""
    prob, sim, plan = case
    flight = fly(plan, prob, "mpc", start=sim, disturbed=False)
    rep = flight.metrics
    assert _docked(rep), rep
    assert rep["within_bounds"] and max(rep["max_tension_n"]) <= rep["tension_bound_n"]
    assert rep["peak_tension_n"] <= min(rep["reel_max_tension_n"], rep["grip_strength_n"], rep["breaking_load_n"])
    assert rep["grips_closed"][0] and rep["mpc_failures"] == 0
    assert rep["docking_miss_m"][1] < 0.005  # measured 1.4 mm


@pytest.mark.slow
@pytest.mark.parametrize("disturbance", [{"kick_m_s": (0.0, 0.0, 0.05)},
                                         {"kick_m_s": (0.0, 0.0, 0.05), "preload_n": 20.0}])
def test_a_disturbed_start_is_docked_by_the_tracker_and_missed_open_loop(case, disturbance):
    """Robot 1 kicked 5 cm/s across its arm (out of the plane the plan reels in), with and without
    an unmodelled 20 N pre-load in the line: open loop, its arm swings about the edge (no lateral
    force but its thrust, which the plan does not use for this) and it lands 5 cm off its docking
    point (measured 5.2 and 5.3 cm); the tracker's thrust takes the swing out and it docks within
    2 cm below the grip speed, within the tension bound."""
    prob, _, plan = case
    sim1, _ = hanging(prob, **disturbance)
    opened = fly(plan, prob, "open-loop", start=sim1, disturbed=False).metrics
    sim1, _ = hanging(prob, **disturbance)
    closed = fly(plan, prob, "mpc", start=sim1, disturbed=False).metrics
    assert opened["docking_miss_m"][1] > 0.04, opened["docking_miss_m"]
    assert _docked(closed), closed
    assert closed["within_bounds"]
    assert closed["docking_miss_m"][1] < opened["docking_miss_m"][1] / 10


@pytest.mark.slow
def test_thruster_and_navigation_errors_are_flown_through_and_docked(case):
    """Under the approach's thruster errors (1 % noise, 2 % scale, 0.5° misalignment) and Gaussian
    navigation errors (2 mm, 1 mm/s on what the tracker sees), from the plan's start: the
    delivered thrust differs from the commanded (by up to 4 cN), and the tracker still docks robot 1
    below the grip speed within the tension bound, within 5 mm of its docking point (1.1-1.5 mm
    measured over seeds 3-5; 1.4 mm undisturbed)."""
    prob, sim, plan = case
    noisy = prob.with_overrides({"disturbances": {"thrust_noise_sigma": 0.01, "thrust_bias": 0.02,
                                                  "thrust_misalignment_deg": 0.5, "nav_position_sigma_m": 0.002,
                                                  "nav_velocity_sigma_m_s": 0.001, "seed": 3},
                                 "navigation.source": "noise"})
    flight = fly(plan, noisy, "mpc", start=sim)
    rep = flight.metrics
    assert rep["disturbed"] and np.abs(flight.delivered - flight.commands).max() > 1e-4
    assert _docked(rep), rep
    assert rep["within_bounds"] and rep["docking_miss_m"][1] < 0.005, rep["docking_miss_m"]


def test_plans_the_tracker_cannot_fly_are_refused_naming_why(case, tmp_path):
    """A plan of a kind the tracker does not track, a reel-in plan without its tension dataset and
    one solved for other reels are refused before any QP is built, naming what is wrong; a reel-in
    flight with an approach's initial dispersion, or on the ground navigation filter, is refused
    naming the key."""
    import dataclasses

    prob, sim, plan = case
    crawl = dataclasses.replace(plan, kind="crawl")
    with pytest.raises(PlanMismatch, match=r"plan kind: 'crawl', the tracker tracks 'approach' and 'reel-in' plans"):
        Tracker(prob, crawl)
    bare = dataclasses.replace(plan, tension=None)
    with pytest.raises(PlanMismatch, match=r"without its tension and arm_length datasets"):
        Tracker(prob, bare)
    other = line_problem(**{"reels.max_rate_m_s": 0.4})
    with pytest.raises(PlanMismatch, match=r"reels\.max_rate_m_s: plan 0\.5 vs problem 0\.4"):
        Tracker(other, plan)
    released = line_problem(disturbances={"initial_position_sigma_m": 0.5})
    with pytest.raises(TetheroptError, match=r"^disturbances\.initial_position_sigma_m: a reel-in starts from a wrapped"):
        fly(plan, released, "mpc", start=sim)
    station = {"name": "radar", "kind": "radar", "latitude_deg": 32.2, "longitude_deg": -110.9}
    ground = line_problem(**{"navigation.source": "ground", "stations": [station]})
    with pytest.raises(TetheroptError, match=r"^navigation\.source: a reel-in is flown on 'truth' or 'noise'"):
        fly(plan, ground, "mpc", start=sim)


def test_reel_in_settings_are_the_reel_in_keys_over_the_file(case):
    """A reel-in is tracked with the settings' [reel_in] keys (default: stiffer weights, a 0.3 s
    horizon), an approach with [mpc] as it stands."""
    prob, _, plan = case
    s = load_settings("osqp_mpc")
    tr = Tracker(prob, plan, s.with_values(reel_in={"horizon": 10, "tension_weight": 2.0}))
    assert tr.N == 10 and tr.settings.tension_weight == 2.0 and tr.settings.position_weight == 1e4
    assert s.for_plan("approach") is s
    np.testing.assert_allclose(np.diag(tr.R)[6:], 2.0)


@pytest.mark.slow
def test_track_cli_flies_a_reel_in_plan_from_the_trajectory_it_names(tmp_path, capsys):
    """`tetheropt track PROBLEM --plan plan.h5` on a reel-in plan flies it under the tracker from
    the trajectory and time the plan was made from (restarted there), prints each robot's docking
    and the MPC's statistics and writes trajectory.h5 and track.json; --from without --at is
    refused."""
    import json

    from tetheropt.cli import main
    from tetheropt.plan import ReelInStart

    sets = {"tether.topology": "line", "robots.count": 2, "tether.nodes": 11, "tether.arm_length_m": 2.0,
            "reels.enabled": True, "sim.dt_s": 2e-5, "sim.output_rate_hz": 200.0, "sim.control_rate_hz": 50.0,
            "orbit.dynamics": "free", "aero.density_kg_m3": 0.0, "contact.stiffness": 1e5}
    prob = line_problem()
    sim, dock = hanging(prob)
    traj = sim.run(lambda t, o: np.zeros((2, 3)), duration_s=0.01)
    path = traj.save(tmp_path / "start.h5")
    start = ReelInStart.from_trajectory(prob, str(path), float(traj.t[-1]))
    plan = reel_in(prob, start, docking_points=[[0.0, 0.0, 0.0], dock], objective="energy")
    plan_file = plan.save(tmp_path / "plan.h5")
    args = ["track", "paper_capture", "--plan", str(plan_file), "--quiet", "--no-plots",
            *[f"--set={k}={json.dumps(v)}" for k, v in sets.items()]]
    rc = main([*args, "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "mode: closed-loop" in out and "robot 1: docking miss" in out and "iterations median" in out
    rep = json.loads((tmp_path / "o" / "track.json").read_text())
    assert rep["docking_miss_m"][1] < 0.02 and rep["within_bounds"]
    assert (tmp_path / "o" / "trajectory.h5").is_file()
    rc = main([*args, "--from", str(path)])
    err = capsys.readouterr()
    assert rc != 0 and "track: --from TRAJECTORY and --at T go together" in err.err + err.out
