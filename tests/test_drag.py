"""Drag on every body (``tetheropt.aero``): the laws, the simulator's kernels against them, the
differential drag of the relative motion, the tether's two laws, the planner's and the tracker's
models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.aero import air_velocity_lvlh, body_drag_acceleration, tether_drag_force
from tetheropt.errors import ProblemError
from tetheropt.orbit import atmosphere_density_kg_m3, orbital_speed_m_s
from tetheropt.sim import Simulator
from tetheropt.sim import kernels as K
from tetheropt.sim.model import P_CD, P_DIAM, P_DRAG_LAW, P_RHO, P_SIZE, P_T_DRAG, P_VAIR_Y, compile_model

ALT_M = 500e3
RHO = atmosphere_density_kg_m3(ALT_M)
V_ORB = orbital_speed_m_s(ALT_M)
Q = 0.5 * RHO * V_ORB**2  # dynamic pressure of the air flowing past a body at rest in LVLH, Pa


def _pair(**over):
    """One robot 10 m behind the 1.15 m, 200 kg cube on V-bar at 500 km, both at rest in LVLH, no
    tether (the robot is put at (0, −10, 0), where at rest it feels no HCW acceleration, so the
    bodies differ only in their drag)."""
    o = {"orbit.altitude_km": ALT_M / 1e3, "tether.topology": "none", "tether.nodes": 1, "robots.count": 1,
         "robots.grip": False,
         "initial.position_m": [0.0, -10.0, 0.0], "initial.velocity_m_s": [0.0, 0.0, 0.0],
         "sim.dt_s": 1e-4, "sim.duration_s": 1.0, "aero.update_interval_s": 1e-4}
    o.update(over)
    return load_problem({}, o)


def _relative_acceleration(problem, T=1.0):
    """(robot's, target's, relative) mean acceleration (3,) each over ``T`` in the simulator."""
    sim = Simulator(problem)
    sim.state.pos[sim.model.robot_nodes[0]] = (0.0, -10.0, 0.0)  # on V-bar: no HCW term at rest
    n = int(round(T / problem.sim.dt_s))
    v_r0, v_t0 = sim.state.vel[sim.model.robot_nodes[0]].copy(), sim.state.target_vel.copy()
    sim.advance(n)
    a_r = (sim.state.vel[sim.model.robot_nodes[0]] - v_r0) / T
    a_t = (sim.state.target_vel - v_t0) / T
    return a_r, a_t, a_r - a_t


def test_body_and_tether_kernels_are_the_laws():
    """a = −b |w| w for a body (w = v − v_air); the tether's half element −coef |w⊥| w⊥
    (cross-flow) and −coef |w| w⊥ (eq. 10): the numba kernels equal ``tetheropt.aero``."""
    rng = np.random.default_rng(11)
    va = air_velocity_lvlh(V_ORB)
    for _ in range(100):
        v = rng.normal(size=3) * 10
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        w = v - np.asarray(va)
        np.testing.assert_allclose(K.body_drag(0.7, *w), body_drag_acceleration(v, va, 0.7), rtol=1e-13)
        np.testing.assert_allclose(K.cross_flow_drag(0.3, *w, *e), tether_drag_force(0.3, v, va, e, "cross-flow"),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(K.paper_tether_drag(0.3, *w, *e), tether_drag_force(0.3, v, va, e, "paper"),
                                   rtol=1e-12, atol=1e-12)


def test_equal_ballistic_coefficients_drift_together():
    """Robot and target with the same c_d A / m at 500 km: both decelerate by ½ρv² c_d A/m along
    −y, their relative acceleration is below 1e-9 m/s²."""
    p0 = _pair()
    ballistic_t = p0.target_drag_cd_area_m2 / p0.target.mass_kg
    area = ballistic_t * p0.robots.mass_kg / p0.aero.drag_coefficient
    p = _pair(**{"robots.drag_area_m2": area})
    assert p.robot_drag_cd_area_m2 / p.robots.mass_kg == pytest.approx(ballistic_t, rel=1e-12)
    a_r, a_t, a_rel = _relative_acceleration(p)
    assert a_t[1] == pytest.approx(-Q * ballistic_t, rel=1e-3)  # ~4.4e-7 m/s²: the drag itself is there
    assert np.linalg.norm(a_rel) < 1e-9


def test_unequal_ballistic_coefficients_give_the_differential_drag():
    """Robot (π r² shell, c_d 2.2, 3 kg) and the cube (surface/4 = 1.98 m², c_d 2.2, 200 kg): the
    relative acceleration is −½ρv² Δ(c_d A/m) ŷ within 1 %, about a twentieth of the robot's own."""
    p = _pair()
    assert p.target_drag_cd_area_m2 == pytest.approx(2.2 * 6 * 1.15**2 / 4, rel=1e-12)
    d_ballistic = p.robot_drag_cd_area_m2 / p.robots.mass_kg - p.target_drag_cd_area_m2 / p.target.mass_kg
    a_r, a_t, a_rel = _relative_acceleration(p)
    assert a_rel[1] == pytest.approx(-Q * d_ballistic, rel=1e-2)
    assert abs(a_rel[0]) < 1e-2 * abs(a_rel[1]) and abs(a_rel[2]) < 1e-2 * abs(a_rel[1])
    assert abs(a_rel[1]) < 0.1 * abs(a_r[1])  # the target's drag removes most of the robot's


def test_target_drag_work_is_booked():
    """The target's drag work enters the audit: in free space (no HCW), a target moving at 1 m/s
    through the air changes its kinetic energy by exactly the booked drag work."""
    p = _pair(**{"orbit.dynamics": "free", "target.velocity_m_s": [0.0, 1.0, 0.0], "robots.drag_coefficient": 0.0})
    traj = Simulator(p).run(duration_s=0.5)
    w = traj.energy["work_drag"][-1]
    assert w == pytest.approx(-0.5 * RHO * p.target_drag_cd_area_m2 * (V_ORB + 1.0) ** 2 * 1.0 * 0.5, rel=1e-3)
    # roundoff: v ≈ 1 m/s is stored to 1.1e-16 per step against increments of 4e-11 m/s (5000
    # steps: ~5e-13 m/s, 1e-10 J of the 100 J kinetic energy)
    assert abs(traj.energy_residual()[-1]) < 1e-5 * abs(w)


@pytest.mark.parametrize("theta_deg", [90.0, 60.0, 30.0, 10.0])
def test_tether_drag_laws_on_a_straight_segment(theta_deg):
    """An element of length L at angle θ to the flow, at rest in LVLH: eq. 10 (``"paper"``) pulls
    with ½ρ c_d d L v² sin θ, the cross-flow form with ½ρ c_d d L v² sin²θ, both normal to it."""
    th = math.radians(theta_deg)
    L, cd, d = 2.0, 2.2, 1e-3
    e = np.array([math.sin(th), math.cos(th), 0.0])  # the flow is along −y
    pos = np.ascontiguousarray(np.array([[0.0, 0.0, 0.0], L * e]))
    prm = np.zeros(P_SIZE)
    prm[P_RHO], prm[P_CD], prm[P_DIAM], prm[P_VAIR_Y] = RHO, cd, d, -V_ORB
    for law, power in ((0.0, 2), (1.0, 1)):
        prm[P_DRAG_LAW] = law
        f = np.zeros((2, 3))
        K.drag_forces(prm, pos, np.zeros((2, 3)), np.array([[0, 1]], np.int64), np.zeros(0, np.int64),
                      np.zeros(2), f)
        total = f.sum(axis=0)
        assert np.linalg.norm(total) == pytest.approx(Q * cd * d * L * math.sin(th) ** power, rel=1e-12)
        assert abs(total @ e) < 1e-12 * np.linalg.norm(total)


def test_tether_drag_law_key_and_bad_values():
    """``aero.tether_drag_law``: "cross-flow" by default, "paper" selects eq. 10; bad values of the
    drag keys are refused naming the key."""
    assert load_problem({}).aero.tether_drag_law == "cross-flow"
    assert compile_model(load_problem({})).prm[P_DRAG_LAW] == 0.0
    assert compile_model(load_problem({}, {"aero.tether_drag_law": "paper"})).prm[P_DRAG_LAW] == 1.0
    for key, bad in (("aero.tether_drag_law", "normal"), ("target.drag_area_m2", -1.0),
                     ("target.drag_coefficient", -2.2), ("robots.drag_area_m2", "big")):
        with pytest.raises(ProblemError, match=key.replace(".", r"\.")):
            load_problem({}, {key: bad})


def test_target_drag_area_from_shape_or_key():
    """The target's c_d A: its own keys, else aero.drag_coefficient × the convex shape's mean
    projected area (surface / 4); the simulator holds ½ c_d A."""
    p = load_problem({}, {"target.size_m": [2.0, 1.0, 0.5]})
    assert p.target_drag_cd_area_m2 == pytest.approx(2.2 * 2 * (2 + 1 + 0.5) / 4, rel=1e-12)
    p = load_problem({}, {"target.drag_area_m2": 3.0, "target.drag_coefficient": 2.0})
    assert p.target_drag_cd_area_m2 == 6.0
    assert compile_model(p).prm[P_T_DRAG] == 3.0
    assert load_problem({}, {"target.shape": "none"}).target_drag_cd_area_m2 == 0.0


def _state(model, rng):
    """A formation 50 m behind the target with its nodes and velocities perturbed."""
    x = model.formation_state(np.array([0.0, -50.0, 0.0]), np.array([0.1, 2.0, -0.3]), (0.3, 1.0, 0.2))
    sl = model.slices
    x[sl["node_pos"]] += rng.normal(size=3 * model.nodes) * 0.05
    x[sl["node_vel"]] += rng.normal(size=3 * model.nodes) * 0.5
    x[sl["target_vel"]] = [0.05, -0.2, 0.1]
    return x


@pytest.mark.parametrize("law", ["cross-flow", "paper"])
def test_symbolic_drag_equals_the_kernels(law):
    """The planner's model (CasADi) and the simulator's kernel give the same drag on the same
    state: robots' shells, every tether element (half to each end node), the target."""
    from tetheropt.symbolic import FormationModel

    p = load_problem({}, {"aero.tether_drag_law": law})
    prm = compile_model(p).prm
    model = FormationModel(p, 2)
    x = _state(model, np.random.default_rng(5))
    u = model.unpack(x)
    edges = np.array([[e.i, e.j] for e in model.elements], np.int64)
    drag_area = np.zeros(model.nodes)
    drag_area[:model.robots] = 0.5 * p.robot_drag_cd_area_m2
    f = np.zeros((model.nodes, 3))
    K.drag_forces(prm, np.ascontiguousarray(u["node_pos"]), np.ascontiguousarray(u["node_vel"]), edges,
                  np.arange(model.robots, dtype=np.int64), drag_area, f)
    a_sym = np.asarray(model.drag_accel(x)).ravel()
    np.testing.assert_allclose(a_sym[:-3].reshape(-1, 3), f / model.node_mass_kg[:, None], rtol=1e-9)
    tv = u["target_vel"] - np.asarray(air_velocity_lvlh(V_ORB))
    a_t = np.array(K.body_drag(prm[P_RHO] * prm[P_T_DRAG], *tv)) / p.target.mass_kg
    np.testing.assert_allclose(a_sym[-3:], a_t, rtol=1e-12)
    assert np.abs(a_sym).max() > 1e-7  # (the drag is really there)


def test_planner_step_carries_the_differential_drag():
    """The planner's quasi-static step (no tether: held drag) from rest: over 10 s the robots'
    velocity relative to the target changes by the differential drag of shell and arm."""
    from tetheropt.symbolic import FormationModel

    p = load_problem({})
    model = FormationModel(p, 0, quasi_static=True)
    x = model.formation_state(np.array([0.0, -50.0, 0.0]), np.zeros(3), (0.0, 1.0, 0.0))
    T = 10.0
    xn = np.asarray(model.step(x, np.zeros(model.nu), model.params(mean_motion_rad_s=0.0), T)).ravel()
    un = model.unpack(xn)
    rel = (un["robot_vel"] - un["target_vel"]) / T
    m = model.node_mass_kg[0]
    arm = Q * p.aero.drag_coefficient * p.tether.diameter_m * p.tether.arm_length_m  # the arm normal to the flow
    expected = -(Q * p.robot_drag_cd_area_m2 + arm) / m + Q * p.target_drag_cd_area_m2 / p.target.mass_kg
    np.testing.assert_allclose(rel[:, 1], expected, rtol=1e-6)


def test_tracker_linearisation_includes_the_drag():
    """The tracker's A (the robots' block of the plan model's step Jacobian) differs from the
    drag-free one by dt · ∂a_drag/∂x (first order in dt), and its reference from rest (no HCW)
    drifts apart from the target by the differential drag."""
    from types import SimpleNamespace

    from tetheropt.mpc.linearise import linearise, reference, relative_state, state_indices
    from tetheropt.symbolic import FormationModel

    dt = 0.5
    A = {}
    for rho in ("auto", 0.0):
        p = load_problem({}, {"aero.density_kg_m3": rho})
        model = FormationModel(p, 0, quasi_static=True)
        x0 = model.formation_state(np.array([0.0, -50.0, 0.0]), np.array([0.0, 1.0, 0.0]), (0.0, 1.0, 0.0))
        plan = SimpleNamespace(intervals=1, x=np.stack([x0, x0]), t=np.array([0.0, 10.0]), duration_s=10.0,
                               thrust=np.zeros((1, model.robots, 3)), robots=model.robots)
        ridx, tidx = state_indices(model, model.robots)
        p_int = np.tile(model.params(), (2, 1))
        A[rho], _, _ = linearise(plan, model, dt, np.zeros((2, model.nu)), p_int, ridx)
        if rho == "auto":
            import casadi as ca

            xs = ca.SX.sym("x", model.nx)
            jd = np.asarray(ca.Function("j", [xs], [ca.jacobian(model.drag_accel(xs), xs)])(x0))
            ri = [int(i) for i in ridx]
            n3, R = 3 * model.nodes, model.robots
            J_v = jd[0:3 * R][:, ri]  # ∂a/∂(robots' positions and velocities)
            xr = model.formation_state(np.array([0.0, -50.0, 0.0]), np.zeros(3), (0.0, 1.0, 0.0))
            rest = SimpleNamespace(**{**vars(plan), "x": np.stack([xr, xr])})
            p_free = np.tile(model.params(mean_motion_rad_s=0.0), (2, 1))  # (no HCW: the drag alone)
            ref = reference(rest, model, p_free, dt, 19, 0, lambda xx: relative_state(xx, ridx, tidx, R))
            drift = (ref.y_ref[-1, 3 * R:] - ref.y_ref[0, 3 * R:]) / ref.t_grid[-1]  # (9.5 s, before the coast)
            a = np.asarray(model.drag_accel(xr)).ravel()
            diff_y = a[1:3 * R:3] - a[-2]
    dA = A["auto"][0] - A[0.0][0]
    n3 = 3 * model.robots
    np.testing.assert_allclose(dA[n3:, :], dt * J_v, rtol=1e-3, atol=1e-3 * np.abs(dt * J_v).max())
    assert np.abs(J_v).max() > 0
    np.testing.assert_allclose(drift[1::3], diff_y, rtol=1e-3)


def test_planner_model_cache_tells_the_air_apart():
    """The approach planner's compiled model is cached by everything it depends on, the drag too:
    problems differing only in the air or the target's drag get their own model."""
    from tetheropt.plan.approach_nlp import model_for
    from tetheropt.plan.solver import load_solver

    s = load_solver("ipopt")
    a = load_problem("approach_leo")
    models = [model_for(q, s, 6.0) for q in (a, a.with_overrides({"aero.density_kg_m3": 0.0}),
                                             a.with_overrides({"target.mass_kg": 400.0}))]
    assert models[0].drag is not None and models[1].drag is None
    assert models[2].drag["target"] == pytest.approx(0.5 * models[0].drag["target"], rel=1e-12)


def test_planned_target_drifts_under_its_drag_and_the_plan_arrives_relative_to_it():
    """The approach planner's target (its model's discrete step) is the forced HCW solution with the
    target's drag (``plan.target.target_track``): at 500 km the 1.15 m cube at rest drifts 3.2 mm
    back in 120 s (a = ½ρv² c_d A/m along −y under HCW); the plan arrives at the standoff and capture speed
    relative to it."""
    from tetheropt.plan import approach
    from tetheropt.plan.target import target_track

    p = load_problem({"robots": {"max_thrust_n": 2.0},
                      "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 30,
                                   "capture_speed_m_s": 5.0}})
    plan = approach(p)
    s = plan.states()
    track = target_track(p, plan.t, p.orbit.mean_motion_rad_s)
    np.testing.assert_allclose(s["target_pos"], track[:, :3], atol=1e-8)
    np.testing.assert_allclose(s["target_vel"], track[:, 3:6], atol=1e-10)
    a, n, t = -Q * p.target_drag_cd_area_m2 / p.target.mass_kg, p.orbit.mean_motion_rad_s, 120.0
    # HCW under a constant along-track a: y = a (4 (1 − cos nt)/n² − 3t²/2) ≈ ½ a t² (1 − n²t²/3)
    assert s["target_pos"][-1, 1] == pytest.approx(a * (4 * (1 - math.cos(n * t)) / n**2 - 1.5 * t * t), rel=1e-5)
    hub = s["robot_pos"][-1].mean(axis=0) - s["target_pos"][-1]
    np.testing.assert_allclose(hub, [0.0, -3.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(s["robot_vel"][-1] - s["target_vel"][-1], np.tile([0.0, 5.0, 0.0], (4, 1)), atol=1e-6)
