"""tetheropt.plan: the multiple-shooting approach planner against analytic optimal-control answers."""

import numpy as np
import pytest
from scipy.linalg import expm

from tetheropt import PlanFailed, ProblemError, load_problem
from tetheropt.errors import TetheroptError
from tetheropt.orbit import hcw_matrices
from tetheropt.plan import Plan, approach, load_solver, open_loop


def single_robot(**approach_keys):
    """One free robot (topology 'none'), no keep-out, exact arrival point (taut_tolerance 0)."""
    a = {"start_position_m": [0.0, -1000.0, 0.0], "duration_s": 600.0, "intervals": 40, "standoff_m": 3.0,
         "capture_speed_m_s": 2.0, "keep_out_radius_m": 0.0, "taut_tolerance": 0.0, "objective": "energy"}
    a.update(approach_keys)
    return {"tether": {"topology": "none", "nodes": 1}, "robots": {"count": 1, "max_thrust_n": 50.0},
            "aero": {"density_kg_m3": 0.0}, "approach": a}  # (no air: the closed forms are of HCW alone)


def _robot_states(plan):
    s = plan.states()
    return np.concatenate([s["robot_pos"][:, 0], s["robot_vel"][:, 0]], axis=1)


def _gramians(n, T, N):
    A, B = hcw_matrices(n)
    dt = T / N
    M = np.zeros((9, 9))
    M[:6, :6], M[:6, 6:] = A, B
    E = expm(M * dt)
    Ad, Bd = E[:6, :6], E[:6, 6:]
    Wd = np.zeros((6, 6))
    P = np.eye(6)
    for _ in range(N):  # Σ Ad^j Bd Bd' Ad'^j
        Wd += P @ Bd @ Bd.T @ P.T
        P = Ad @ P
    # continuous Gramian by Van Loan: expm([[-A, BB'], [0, A']] T)
    V = np.zeros((12, 12))
    V[:6, :6], V[:6, 6:], V[6:, 6:] = -A, B @ B.T, A.T
    EV = expm(V * T)
    Wc = EV[6:, 6:].T @ EV[:6, 6:]
    return expm(A * T), Ad, Wd, Wc


def test_energy_optimal_matches_discrete_and_continuous_minimum_energy():
    """Minimum-energy control of a linear system (HCW): for piecewise-constant thrust the optimum of
    Σ|F_k|² dt to reach x_f from x_0 is m² dt rᵀ W_d⁻¹ r, W_d the discrete controllability Gramian,
    r = x_f − A_dᴺ x_0 (Kalman); with continuous thrust m² rᵀ W_c⁻¹ r (W_c: continuous Gramian). The
    planner's cost matches the discrete value to 1e-6 and approaches the continuous one as O(1/N²)."""
    costs, conts = {}, None
    for N in (20, 40, 80):
        prob = load_problem(single_robot(intervals=N))
        plan = approach(prob)
        xs = _robot_states(plan)
        m, T, n = prob.robots.mass_kg, plan.duration_s, prob.orbit.mean_motion_rad_s
        Phi, Ad, Wd, Wc = _gramians(n, T, N)
        r = xs[-1] - Phi @ xs[0]
        Jd = m * m * (T / N) * r @ np.linalg.solve(Wd, r)
        conts = m * m * r @ np.linalg.solve(Wc, r)
        assert plan.objective == pytest.approx(Jd, rel=1e-6)
        costs[N] = plan.objective
        # the arrival is the commanded one: standoff before the target, capture speed along +y
        np.testing.assert_allclose(xs[-1, 3:], [0, 2.0, 0], atol=1e-7)
    e = {N: costs[N] - conts for N in costs}
    assert all(v > 0 for v in e.values())
    assert e[20] / e[40] == pytest.approx(4.0, rel=0.05)
    assert e[40] / e[80] == pytest.approx(4.0, rel=0.05)


def test_fuel_objective_is_bang_off_bang():
    """Minimum-fuel double integrator (|a| ≤ a_max, x: 0 → D, v: 0 → v_c in T): accelerate to v1,
    coast, brake to v_c, with v1² − v1(a T + v_c) + a D + v_c²/2 = 0 and fuel m(2 v1 − v_c)."""
    D, T, Fmax, vc = 100.0, 30.0, 3.0, 1.0
    spec = single_robot(start_position_m=[0.0, -D - 3.0, 0.0], duration_s=T, intervals=60, objective="fuel",
                        capture_speed_m_s=vc)
    spec["robots"]["max_thrust_n"] = Fmax
    spec["orbit"] = {"dynamics": "free"}
    prob = load_problem(spec)
    plan = approach(prob)
    a = Fmax / prob.robots.mass_kg
    v1 = ((a * T + vc) - np.sqrt((a * T + vc) ** 2 - 4 * (a * D + vc ** 2 / 2))) / 2
    assert plan.objective == pytest.approx(prob.robots.mass_kg * (2 * v1 - vc), rel=0.01)
    mag = np.linalg.norm(plan.thrust[:, 0], axis=1)
    between = np.sum((mag > 0.02 * Fmax) & (mag < 0.98 * Fmax))
    assert between <= 3  # only the switching intervals
    on = mag > 0.98 * Fmax
    assert on[0] and on[-1] and not on[len(on) // 2]  # bang ... off ... bang


def test_free_final_time_minimum_time_saturates_the_thrust_bound():
    """Minimum-time double integrator (bang-bang): peak speed v_p² = a D + v_c²/2, T* = (2 v_p − v_c)/a;
    the thrust norm is at its bound on every interval but the switching one."""
    D, Fmax, vc = 100.0, 3.0, 1.0
    spec = single_robot(start_position_m=[0.0, -D - 3.0, 0.0], duration_s=[5.0, 60.0], intervals=40,
                        objective="time", capture_speed_m_s=vc)
    spec["robots"]["max_thrust_n"] = Fmax
    spec["orbit"] = {"dynamics": "free"}
    prob = load_problem(spec)
    plan = approach(prob)
    a = Fmax / prob.robots.mass_kg
    vp = np.sqrt(a * D + vc ** 2 / 2)
    assert plan.duration_s == pytest.approx((2 * vp - vc) / a, rel=0.01)
    mag = np.linalg.norm(plan.thrust[:, 0], axis=1)
    assert np.sum(mag > Fmax * (1 - 1e-6)) >= len(mag) - 1


def test_unreachable_capture_speed_raises_plan_failed_naming_the_group():
    """Infeasible request: 15 m/s with 0.01 N on 3 kg in 60 s (Δv ≤ 0.2 m/s) -> PlanFailed with IPOPT's
    own status and the violated constraint group."""
    spec = single_robot(duration_s=60.0, capture_speed_m_s=15.0, intervals=20)
    spec["robots"]["max_thrust_n"] = 0.01
    with pytest.raises(PlanFailed) as info:
        approach(load_problem(spec))
    err = info.value
    assert err.status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Maximum_Iterations_Exceeded")
    assert err.status in str(err)
    assert any(g in str(err) for g in ("arrival velocity", "dynamics (continuity)", "arrival position"))
    assert "max_thrust_n" in str(err)
    assert err.plan is not None


def test_inconsistent_approach_keys_fail_validation():
    """Problem validation names the key: 'face' needs a fixed time; keep-out inside the standoff."""
    with pytest.raises(ProblemError, match="approach.direction"):
        load_problem(single_robot(direction="face", duration_s=[100.0, 200.0], objective="time"))
    with pytest.raises(ProblemError, match="approach.keep_out_radius_m"):
        load_problem(single_robot(keep_out_radius_m=5.0))


def test_solver_file_unknown_keys_are_errors(tmp_path):
    """Solver files: unknown sections/keys/IPOPT options are errors that name the key."""
    with pytest.raises(ProblemError, match="transcription.substep"):
        load_solver({"transcription": {"substep": 2}})
    with pytest.raises(ProblemError, match="ipopt.tolerance"):
        load_solver({"ipopt": {"tolerance": 1e-6}})
    p = tmp_path / "s.toml"
    p.write_text("[ipopt]\ntol = 1e-6\n[warm_start]\nmu_init = 1e-5\n")
    assert load_solver(p).ipopt["tol"] == 1e-6


def test_formation_plan_arrives_in_shape_and_warm_start_resolves(tmp_path):
    """4 robots 'x' (quasi-static arms): arrival shape, keep-out, thrust norm bound; a warm re-solve of
    a perturbed problem (spin, capture speed) takes fewer iterations; HDF5 round trip; zero-order hold."""
    spec = {"robots": {"max_thrust_n": 2.0},
            "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 30,
                         "capture_speed_m_s": 5.0}}
    prob = load_problem(spec)
    plan = approach(prob)
    s = plan.states()
    hub = s["target_pos"][-1] + np.array([0, -3.0, 0])  # (the target drifts under its drag)
    rel = s["robot_pos"][-1] - hub
    assert np.allclose(rel[:, 1], 0, atol=1e-6)  # in the capture plane (normal +y)
    chord = np.linalg.norm(rel, axis=1)
    assert np.all(chord <= 2.0 + 1e-6) and np.all(chord >= 2.0 * 0.98 - 1e-6)
    np.testing.assert_allclose(s["robot_vel"][-1] - s["target_vel"][-1], np.tile([0, 5.0, 0], (4, 1)), atol=1e-6)
    assert np.all(np.linalg.norm(plan.thrust, axis=2) <= 2.0 * (1 + 1e-6))
    prob2 = prob.with_overrides({"target.angular_velocity_deg_s": [1, 0.5, 0.2], "approach.capture_speed_m_s": 5.5})
    warm = approach(prob2, warm_start=plan)
    cold = approach(prob2, {"transcription": {"cold_predictor": False}})  # the plain cold solve
    assert warm.success and warm.iterations < cold.iterations
    assert warm.objective == pytest.approx(cold.objective, rel=1e-6)
    # the cold solve from the predictor's step at the guess (the equality-constrained optimum with
    # its active-set corrections: a QP on this problem) is that optimum, accepted at iteration 0
    predicted = approach(prob2)
    assert predicted.success and predicted.iterations == 0 < cold.iterations
    assert "cold_predictor_s" in predicted.meta and not predicted.meta.get("predictor_fallback")
    assert predicted.objective == pytest.approx(cold.objective, rel=1e-6)
    path = plan.save(tmp_path / "plan.h5")
    back = Plan.load(path)
    np.testing.assert_array_equal(back.thrust, plan.thrust)
    assert back.status == plan.status and back.settings == plan.settings
    assert back.states()["target_omega"].shape == (31, 3)
    import h5py

    with h5py.File(path, "a") as h:  # a file of another state layout is refused, not misread
        h.attrs["version"] = 1
    with pytest.raises(TetheroptError, match="plan file version 1"):
        Plan.load(path)
    ctl = open_loop(back)
    k = 7
    np.testing.assert_array_equal(ctl(0.5 * (plan.t[k] + plan.t[k + 1]), None), plan.thrust[k])
    assert not ctl(plan.t[-1] + 1.0, None).any()


def _taut_formation(**approach_keys):
    a = {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 30, "capture_speed_m_s": 5.0,
         "taut_phase_s": 20.0, "arm_tension_n": 0.2}
    a.update(approach_keys)
    return load_problem({"robots": {"max_thrust_n": 2.0}, "approach": a})


def test_taut_phase_thrusts_outward_with_the_arm_tension_and_holds_the_chord():
    """Taut phase (quasi-static 'x', last 20 s = 5 intervals of 4 s, T = 0.2 N): every arm's chord from
    the robots' centroid is its length L at each state of the phase (window at arrival), and the
    outward component of each robot's thrust beyond the formation's common thrust, (F_i − F̄)·û_i,
    equals the tension T (force balance of the rigid 'x': m a = F_i − T û_i for every robot, and
    Σ û_i = 0; differential gravity over 2 m is ~1e-5 N). Without the phase (T = 0) that outward
    thrust stays near zero."""
    prob = _taut_formation()
    plan = approach(prob)
    N, nt, L, T = plan.intervals, plan.meta["taut_intervals"], prob.tether.arm_length_m, 0.2
    assert nt == 5 and plan.success
    rp = plan.states()["robot_pos"]
    rel = rp - rp.mean(axis=1, keepdims=True)
    chord = np.linalg.norm(rel, axis=2)
    np.testing.assert_allclose(chord[N - nt:N], L, atol=1e-6)
    assert np.all(chord[N] <= L + 1e-6) and np.all(chord[N] >= L * (1 - prob.approach.taut_tolerance) - 1e-6)
    def outward(p):  # interval k's internal thrust against the directions of its end state
        r = p.states()["robot_pos"]
        u = (r - r.mean(axis=1, keepdims=True))[1:]
        u /= np.linalg.norm(u, axis=2, keepdims=True)
        return np.einsum("krj,krj->kr", p.thrust - p.thrust.mean(axis=1, keepdims=True), u)

    np.testing.assert_allclose(outward(plan)[N - nt:], T, atol=1e-3)
    slack = approach(_taut_formation(arm_tension_n=0.0))
    assert slack.meta["taut_intervals"] == 0
    assert np.abs(outward(slack)[N - nt:]).max() < 0.1 * T


def test_taut_phase_keys_fail_validation_naming_the_key():
    """approach.arm_tension_n < 0 and a taut phase longer than the (shortest) duration are errors that
    name the key; a phase equal to the duration is accepted."""
    with pytest.raises(ProblemError, match="approach.arm_tension_n"):
        load_problem(single_robot(arm_tension_n=-0.1))
    with pytest.raises(ProblemError, match="approach.taut_phase_s"):
        load_problem(single_robot(taut_phase_s=601.0))
    with pytest.raises(ProblemError, match="approach.taut_phase_s"):
        load_problem(single_robot(taut_phase_s=-1.0))
    with pytest.raises(ProblemError, match="approach.taut_phase_s"):
        load_problem(single_robot(duration_s=[100.0, 200.0], objective="time", taut_phase_s=150.0))
    assert load_problem(single_robot(taut_phase_s=600.0)).approach.taut_phase_s == 600.0
    assert load_problem(single_robot()).approach.taut_phase_s == "all"


def test_thrust_fraction_leaves_headroom_and_is_validated():
    """approach.thrust_fraction f: the plan's thrust norm bound is f·robots.max_thrust_n. On the
    minimum-time double integrator the answer is the bang-bang one for a = f·F_max/m (T* = (2 v_p −
    v_c)/a, v_p² = a D + v_c²/2) with the thrust at f·F_max; f outside (0, 1] fails validation
    naming the key; the default 1.0 plans with the whole bound."""
    D, Fmax, vc, f = 100.0, 3.0, 1.0, 0.5
    spec = single_robot(start_position_m=[0.0, -D - 3.0, 0.0], duration_s=[5.0, 60.0], intervals=40,
                        objective="time", capture_speed_m_s=vc, thrust_fraction=f)
    spec["robots"]["max_thrust_n"] = Fmax
    spec["orbit"] = {"dynamics": "free"}
    prob = load_problem(spec)
    plan = approach(prob)
    a = f * Fmax / prob.robots.mass_kg
    vp = np.sqrt(a * D + vc ** 2 / 2)
    assert plan.duration_s == pytest.approx((2 * vp - vc) / a, rel=0.01)
    mag = np.linalg.norm(plan.thrust[:, 0], axis=1)
    assert mag.max() <= f * Fmax * (1 + 1e-6)
    assert np.sum(mag > f * Fmax * (1 - 1e-6)) >= len(mag) - 1
    assert plan.meta["plan_max_thrust_n"] == pytest.approx(f * Fmax)
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ProblemError, match="approach.thrust_fraction"):
            load_problem(single_robot(thrust_fraction=bad))
    assert load_problem(single_robot()).approach.thrust_fraction == 1.0


def test_target_spin_is_a_number_not_a_structure():
    """The target's attitude (a cube: isotropic) is propagated exactly in the planner's step, so a
    study changing the spin (here 0 -> 5 deg/s on 12 s intervals; RK4 would need 6 substeps) reuses
    the compiled NLP: the second plan is a cache hit with no build, and its predicted attitude at
    arrival is the torque-free body's (``tetheropt.plan.target_attitude``, the closed form for a cube)."""
    from tetheropt.plan import CACHE
    from tetheropt.plan import target_attitude

    spec = {"robots": {"max_thrust_n": 2.0}, "aero": {"density_kg_m3": 0.0},  # (no air: compared with hcw_stm)
            "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 10,
                         "capture_speed_m_s": 5.0}}
    CACHE.clear()
    approach(load_problem(spec))
    built = dict(CACHE.values()[0].ms.solver_build_s)  # the IPOPT instances the first plan built
    spun = load_problem(spec, {"target.angular_velocity_deg_s": [5.0, 0.0, 2.0], "target.position_m": [20.0, -5.0, 3.0],
                               "target.velocity_m_s": [0.01, 0.03, -0.02]})
    plan = approach(spun)
    assert len(CACHE) == 1 and CACHE.values()[0].cached_hits == 1
    assert CACHE.values()[0].ms.solver_build_s == built  # (the second plan built none)
    q, w = target_attitude(spun, plan.duration_s)
    np.testing.assert_allclose(plan.states()["target_quat"][-1], q, atol=1e-12)
    np.testing.assert_allclose(plan.states()["target_omega"][-1], w, atol=1e-15)
    # at a fixed final time the target's trajectory is computed ahead and fixed, its continuity rows
    # left out; it is the model's own discrete step (HCW to RK4 accuracy: ~1e-9 m here)
    ms = CACHE.values()[0].ms
    assert ms.defect_rows == ms.nx - 13
    from tetheropt.orbit import hcw_stm
    tp = plan.states()["target_pos"]
    r0 = np.r_[spun.target.position_m, spun.target.velocity_m_s]
    exact = np.array([hcw_stm(spun.orbit.mean_motion_rad_s, t) @ r0 for t in plan.t])[:, :3]
    np.testing.assert_allclose(tp, exact, atol=1e-6)
    assert np.abs(exact[-1] - exact[0]).max() > 1.0  # (the target does move)


def _attitude_angle_deg(q1, q2):
    """Rotation angle (degrees) between two attitudes (scalar-first unit quaternions), via atan2."""
    w = q1[0] * q2[0] + np.dot(q1[1:], q2[1:])
    v = q1[0] * np.asarray(q2[1:]) - q2[0] * np.asarray(q1[1:]) - np.cross(q1[1:], q2[1:])
    return float(np.degrees(2 * np.arctan2(np.linalg.norm(v), abs(w))))


@pytest.mark.parametrize("size, dt", [(1.15, 0.01), ((2.0, 1.0, 0.5), 0.002)])
def test_planned_target_attitude_is_the_simulators_after_600_s(size, dt):
    """The planner's target (the plan's states, ``target_attitude``, the "face" aim) is the
    torque-free body the simulator integrates: a tumble of [1, 0.5, 0.2] deg/s (relative to LVLH,
    body axes) in LEO, a 600 s approach planned and the target alone simulated for 600 s (one
    robot 1 km away, no contact; dt large, the robot alone sets no stiff step): the attitudes agree
    within 0.1° for the cube (isotropic) and a 2 × 1 × 0.5 m box (Euler's equations; the
    simulator's first-order step contributes 0.004° at dt = 0.01 s and 0.015° at 0.002 s, its
    error ∝ dt), and the plan arrives at the face that faces the start in the simulator's attitude
    at arrival. Meanwhile the LVLH frame turns by n T = 38°: a rate held constant relative to it
    ends far off."""
    from tetheropt.plan import approach_direction, target_attitude
    from tetheropt.sim import Simulator

    spec = single_robot(direction="face")
    spec["robots"]["grip"] = False
    spec["target"] = {"size_m": list(size) if isinstance(size, tuple) else size,
                      "angular_velocity_deg_s": [1.0, 0.5, 0.2]}
    spec["initial"] = {"position_m": [0.0, -1000.0, 0.0], "velocity_m_s": [0.0, 0.0, 0.0]}
    spec["aero"] = {"density_kg_m3": 0.0}
    spec["sim"] = {"dt_s": dt, "duration_s": 600.0, "output_rate_hz": 1.0, "control_rate_hz": 1.0}
    prob = load_problem(spec)
    assert prob.orbit.altitude_km == 500.0
    traj = Simulator(prob).run(progress=False)
    assert traj.t[-1] == pytest.approx(600.0) and traj.contact_count.max() == 0
    q_sim = traj.target_quat[-1]
    plan = approach(prob)
    assert plan.success and plan.duration_s == 600.0
    q_plan = plan.states()["target_quat"][-1]
    assert _attitude_angle_deg(q_plan, q_sim) < 0.1
    assert _attitude_angle_deg(target_attitude(prob, 600.0)[0], q_sim) < 0.1
    # the aim: minus the outward normal (LVLH, the simulator's attitude) of the face towards the start
    w, x, y, z = q_sim
    Rm = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                   [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                   [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    normals = prob.target.polyhedron.face_normals @ Rm.T
    towards = np.asarray(prob.approach.start_position_m) / np.linalg.norm(prob.approach.start_position_m)
    face = normals[np.argmax(normals @ towards)]
    d = approach_direction(prob)
    assert np.degrees(np.arccos(np.clip(-d @ face, -1, 1))) < 0.1
    np.testing.assert_allclose(plan.meta["direction"], d)
    # a rate held constant relative to the turning LVLH frame
    w_rel = prob.target.angular_velocity_rad_s
    a = np.linalg.norm(w_rel) * 300.0
    held = np.r_[np.cos(a), np.sin(a) * w_rel / np.linalg.norm(w_rel)]
    assert _attitude_angle_deg(held, q_sim) > 30.0


@pytest.mark.parametrize("tether", ["quasi-static", "dynamic"])
def test_structured_derivatives_equal_casadi_autodiff(tether):
    """The default transcription (expand = "structured") assembles the constraint Jacobian and
    the Hessian of the Lagrangian from one interval's derivatives; they equal CasADi's own
    derivatives of the whole NLP (MX autodiff) at a point and random multipliers: the quasi-static
    'x' (RK4 step, formation coordinates, fixed offsets) and the dynamic tether (M = 1, Radau
    collocation stages)."""
    from tetheropt.plan import CACHE

    spec = {"robots": {"max_thrust_n": 2.0},
            "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 6,
                         "capture_speed_m_s": 5.0}}
    solver = {"transcription": {"tether_model": tether, "tether_nodes_per_arm": 1, "expand": False},
              "ipopt": {"max_iter": 2}}
    CACHE.clear()
    plan = approach(load_problem(spec), solver, raise_on_fail=False)
    ms = CACHE.values()[0].ms
    ours = ms.structured_derivatives()
    ref = ms.nlpsol(False, False)
    lam = np.random.default_rng(3).normal(size=ms.ng)
    J0 = ref.get_function("nlp_jac_g")(plan.w, plan.P)[1].full()
    J1 = ours["jac_g"](plan.w, plan.P)[1].full()
    np.testing.assert_allclose(J1, J0, rtol=0, atol=1e-12 * np.abs(J0).max())
    H0 = ref.get_function("nlp_hess_l")(plan.w, plan.P, 0.7, lam).full()
    H1 = ours["hess_lag"](plan.w, plan.P, 0.7, lam).full()
    np.testing.assert_allclose(H1, H0, rtol=0, atol=1e-12 * np.abs(H0).max())
    assert np.abs(H0).max() > 0 and ms.nc == (ms.nx if tether == "dynamic" else 0)


@pytest.mark.parametrize("M", [0, 1])
def test_dynamic_tether_plan_arrives_and_carries_the_quasi_static_arm_tension(M):
    """Dynamic reduced tether (compliance form, slaved tether nodes, Radau IIA), taut over a short
    approach (200 m in 120 s to 5 m/s, T = 0.1 N): the plan converges; the arrival meets its
    constraints (hub at the arrival point, every robot at the capture velocity, the robots' 'x' in
    the capture plane on its corner rays, each arm's chord within the taut window); and, the arms
    taut and slowly varying, the tether's tension is the quasi-static plan's arm tension: every
    element within the tether nodes' inertia (Σ m_node · max|a|, the most they can unbalance) of T,
    and the plan's energy within 1e-4 of the quasi-static plan's (the arm mass sits on the hub
    instead of the robots). M = 0: the hub trails behind the robots' plane by the quasi-static
    balance of its inertia, 4 T z/ℓ = m_hub a (a the formation's acceleration along the approach),
    to 1 %."""
    T = 0.1
    prob = load_problem({"robots": {"max_thrust_n": 2.0},
                         "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 12,
                                      "capture_speed_m_s": 5.0, "taut_phase_s": "all", "arm_tension_n": T}})
    qs = approach(prob)
    dy = approach(prob, {"transcription": {"tether_model": "dynamic", "tether_nodes_per_arm": M}})
    assert dy.success and dy.settings["tether_form"] == "slaved"
    s = dy.states()
    R = 4
    pos, vel = s["node_pos"], s["node_vel"]
    hub = pos[:, R]
    np.testing.assert_allclose(hub[-1] - s["target_pos"][-1], [0.0, -3.0, 0.0], atol=1e-6)  # (the target drifts under its drag)
    np.testing.assert_allclose(vel[-1, :R] - s["target_vel"][-1], np.tile([0.0, 5.0, 0.0], (R, 1)), atol=1e-6)
    rel = pos[-1, :R] - pos[-1, :R].mean(axis=0)
    np.testing.assert_allclose(rel[:, 1], 0.0, atol=1e-6)  # the robots' plane is the capture plane
    rq = qs.states()["robot_pos"][-1]
    rays = (rq - rq.mean(axis=0)) / np.linalg.norm(rq - rq.mean(axis=0), axis=1, keepdims=True)
    np.testing.assert_allclose(np.cross(rel, rays), 0.0, atol=1e-6)  # on the quasi-static plan's corner rays
    assert np.all(np.einsum("ij,ij->i", rel, rays) > 0)
    chord = np.linalg.norm(pos[-1, :R] - hub[-1], axis=1)
    L = prob.tether.arm_length_m
    assert np.all(chord >= L * (1 - prob.approach.taut_tolerance) - 1e-6) and np.all(chord <= L * 1.01)
    tension = dy.x[:, -R * (M + 1):]  # the tension states (compliance form), element by element
    a = dy.thrust.sum(axis=1) / dy.node_mass_kg.sum()  # the formation's acceleration per interval (thrust only)
    inertia = dy.node_mass_kg[R:].sum() * np.linalg.norm(a, axis=1).max()
    assert inertia < 0.05 * T  # (the bound is a real test)
    assert np.abs(tension[1:] - T).max() <= inertia
    assert dy.objective == pytest.approx(qs.objective, rel=1e-4)
    if M == 0:
        lag = -((hub - pos[:, :R].mean(axis=1)) @ np.array([0.0, 1.0, 0.0]))[1:-1]
        ell = np.linalg.norm(pos[1:-1, 0] - hub[1:-1], axis=1)
        np.testing.assert_allclose(lag, dy.node_mass_kg[R] * a[:-1, 1] * ell / (4 * T), rtol=1e-2)


def test_sensitivity_predictor_is_the_perturbed_optimum_of_the_quasi_static_approach():
    """The warm start's first-order predictor (``MultipleShooting.predict``: one Newton step on the
    perturbed problem's KKT conditions at the nominal primal-dual point, nominal active set). The
    quasi-static taut approach is, on its active set, an equality-constrained QP (LTI steps with the
    pull held, ∫|F|² dt, the capture speed entering the arrival rows linearly), so its optimum is
    affine in the capture speed and the prediction is the perturbed optimum: IPOPT accepts it at
    iteration 0, it arrives at the new capture speed, and its energy is that of a plain IPOPT solve
    from the initial guess (no predictor of either kind)."""
    spec = {"robots": {"max_thrust_n": 2.0}, "aero": {"density_kg_m3": 0.0},  # (no air: the drag is not affine)
            "approach": {"start_position_m": [0.0, -200.0, 0.0], "duration_s": 120.0, "intervals": 30,
                         "capture_speed_m_s": 5.0}}
    prob = load_problem(spec)
    plan = approach(prob)
    prob2 = prob.with_overrides({"approach.capture_speed_m_s": 5.5, "target.angular_velocity_deg_s": [1, 0.5, 0.2]})
    warm = approach(prob2, warm_start=plan)
    cold = approach(prob2, {"transcription": {"cold_predictor": False}})
    assert cold.success and cold.iterations > 0 and "cold_predictor_s" not in cold.meta
    assert warm.iterations == 0 and warm.success and "predictor_s" in warm.meta
    np.testing.assert_allclose(warm.states()["robot_vel"][-1], np.tile([0.0, 5.5, 0.0], (4, 1)), atol=1e-6)
    assert warm.objective == pytest.approx(cold.objective, rel=1e-7)
    plain = approach(prob2, {"transcription": {"warm_predictor": False}}, warm_start=plan)
    assert plain.iterations >= 1 and plain.objective == pytest.approx(cold.objective, rel=1e-7)


def test_warm_start_of_another_structure_is_refused_naming_the_key():
    """A plan of 40 intervals cannot warm-start a problem of 30: the error names ``warm_start`` and
    both sizes, and nothing is solved from the wrong vector."""
    plan = approach(load_problem(single_robot()))
    with pytest.raises(ProblemError, match=r"^warm_start: plan has another structure \(\d+ variables, this problem \d+\)"):
        approach(load_problem(single_robot(intervals=30)), warm_start=plan)
