"""tetheropt.mpc / tetheropt.nav: the OSQP LTV-MPC tracker, its disturbances and its bad-input errors.

Factory case: four free robots (topology 'none', so the simulator is fast) planned 40 m along
V-bar to the 15 m/s capture plane in 10 s (20 intervals, 20 N thrusters), exact arrival shape.
The plant is the high-fidelity simulator (dt 1e-4 s) unless a test says otherwise. The MPC
weights of these tests suit a 10 s approach (stiffer than the 600 s LEO defaults of
solvers/osqp_mpc.toml).
"""

import json
import warnings
from types import SimpleNamespace

import control
import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.mpc import PlanMismatch, SettingsError, Tracker, fly, load_settings
from tetheropt.nav import DisturbedCase
from tetheropt.plan import approach

CONTRACT = {"initial_position_sigma_m": 0.5, "initial_velocity_sigma_m_s": 0.01, "thrust_noise_sigma": 0.01,
            "thrust_bias": 0.02, "thrust_misalignment_deg": 0.5, "nav_position_sigma_m": 0.05,
            "nav_velocity_sigma_m_s": 0.005, "seed": 7}
SHORT = {"tether.topology": "none", "tether.nodes": 4, "approach.start_position_m": [0, -40, 0],
         "approach.duration_s": 10.0, "approach.intervals": 20, "approach.taut_tolerance": 0.0,
         "robots.max_thrust_n": 20.0, "sim.duration_s": 0.2, "sim.dt_s": 1e-4, "sim.output_rate_hz": 100.0}


def short_problem(**extra):
    return load_problem("approach_leo", {**SHORT, **extra})


@pytest.fixture(scope="module")
def problem():
    return short_problem(disturbances=CONTRACT)


@pytest.fixture(scope="module")
def plan(problem):
    return approach(problem)


@pytest.fixture(scope="module")
def stiff():
    """Settings for the 10 s approach."""
    return load_settings("osqp_mpc").with_values(position_weight=100.0, velocity_weight=10.0,
                                                              thrust_weight=1.0)


@pytest.fixture(scope="module")
def flights(problem, plan, stiff):
    """Closed and open loop on the same disturbed case (seed 7, approach_leo.toml's disturbances)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        closed = fly(plan, problem, "mpc", settings=stiff)
        opened = fly(plan, problem, "open-loop", settings=stiff)
    return closed, opened


def _obs(tr, k, dy):
    y = tr.y_ref[k] + dy
    R = tr.robots
    z = np.zeros(3)
    return SimpleNamespace(robot_pos=y[:3 * R].reshape(R, 3), robot_vel=y[3 * R:].reshape(R, 3), target_pos=z,
                           target_vel=z)


def test_first_move_is_the_lqr_gain_when_constraints_are_inactive(problem, plan, stiff):
    """Finite-horizon MPC with the DARE terminal cost is infinite-horizon LQR when no constraint is
    active: the first move equals −K δy with K = control.dlqr(A, B, Q, R) on the tracker's own
    linearisation (2 s horizon, robots 40 m from the keep-out sphere, thrust far from its bound)."""
    s = stiff.with_values(horizon=100, osqp={"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True,
                                             "max_iter": 100000})
    tr = Tracker(problem, plan, s)
    rng = np.random.default_rng(1)
    k = 30
    j = tr.jk[k]
    K, _, _ = control.dlqr(tr.A[j], tr.B[j], tr.Q, tr.R)
    for _ in range(3):
        dy = np.r_[0.01 * rng.standard_normal(12), 1e-3 * rng.standard_normal(12)]
        du, ok = tr.solve(k, dy)
        assert ok
        np.testing.assert_allclose(du, -K @ dy, rtol=1e-6, atol=1e-8)
    assert tr.stats()["keep_out_slack_max_m"] < 1e-9


TIMING_KEYS = ("sim_wall_s", "wall_time_s", "realtime_factor")


def test_verify_and_fly_are_views_of_one_flight(plan):
    """verify and fly (open loop, no disturbances) fly the plan through one function, fly_plan:
    the same metrics (the wall-clock ones aside); fly_plan's prepare hook changes the simulator's
    state before the run, and no one replaces tetheropt.sim.simulate meanwhile."""
    import tetheropt.sim
    from tetheropt.plan import open_loop, verify
    from tetheropt.plan.verification import fly_plan

    nominal = short_problem()
    simulate = tetheropt.sim.simulate
    thrust = open_loop(plan)

    def controller(t, obs):
        assert tetheropt.sim.simulate is simulate
        return thrust(t, obs)

    m = verify(plan, nominal)
    f = fly(plan, nominal, controller, disturbed=False)
    assert f.metrics["mode"] == "custom"
    for key, value in m.items():
        if key not in TIMING_KEYS:
            np.testing.assert_equal(f.metrics[key], value, err_msg=key)

    def shift(sim):  # every robot starts 1 m further along x
        sim.state.pos[np.asarray(sim.model.robot_nodes)] += [1.0, 0.0, 0.0]

    moved, traj = fly_plan(plan, nominal, prepare=shift)
    start = traj.node_pos[0][np.asarray(traj.robot_nodes)] - f.trajectory.node_pos[0][np.asarray(traj.robot_nodes)]
    np.testing.assert_allclose(start, np.tile([1.0, 0.0, 0.0], (plan.robots, 1)), atol=1e-12)
    assert moved["miss_position_m"] > m["miss_position_m"] + 0.5


def test_tracking_error_below_a_millimetre_without_disturbances(plan, stiff):
    """No disturbances, the simulator as plant (free robots, symplectic Euler at 1e-4 s, thrust held
    at 50 Hz): every robot stays within 1e-3 m of the reference along the whole approach."""
    nominal = short_problem()
    f = fly(plan, nominal, "mpc", settings=stiff, disturbed=False)  # approach_leo ships disturbances
    assert f.tracking_error_m.shape[0] >= 490
    assert f.metrics["tracking_error_max_m"] < 1e-3
    assert f.metrics["mpc_failures"] == 0


def test_every_applied_thrust_satisfies_the_norm_bound(problem, flights):
    """Every command of the tracker (and every thrust the simulator applied) is within
    robots.max_thrust_n; the commands also satisfy the stated facet polytope."""
    closed, _ = flights
    fmax = problem.robots.max_thrust_n
    assert np.linalg.norm(closed.commands, axis=2).max() <= fmax * (1 + 1e-12)
    assert np.linalg.norm(closed.trajectory.thrust, axis=2).max() <= fmax * (1 + 1e-9)
    tr = closed.tracker
    g = np.einsum("fa,nra->nrf", tr.G, closed.commands)
    assert g.max() <= tr.h_unit * fmax * (1 + 1e-4)
    assert tr.clipped == 0


def test_closed_loop_miss_at_least_ten_times_smaller_than_open_loop(flights):
    """Same seed, same disturbed case (0.5 m / 0.01 m/s start errors, 1 % thrust noise, 2 % bias,
    0.5° misalignment, 5 cm / 5 mm/s nav errors): the tracker's miss at the capture plane
    (position, velocity, formation shape) is at least 10× smaller than open loop's."""
    closed, opened = flights
    c, o = closed.metrics, opened.metrics
    assert c["disturbed"] and o["disturbed"] and c["seed"] == o["seed"]
    for key in ("miss_position_m", "miss_velocity_m_s", "miss_shape_m"):
        assert 10 * c[key] <= o[key], (key, c[key], o[key])
    assert c["mpc_failures"] == 0


def test_same_seed_gives_the_same_disturbed_case(problem):
    """One seed -> identical start errors, thruster biases, misalignments and noise sequences,
    whatever the controller; another seed -> another case."""
    a, b, other = DisturbedCase(problem), DisturbedCase(problem), DisturbedCase(problem, seed=8)
    np.testing.assert_array_equal(a.dpos, b.dpos)
    np.testing.assert_array_equal(a.thrusters.bias, b.thrusters.bias)
    np.testing.assert_array_equal(a.thrusters.rotation, b.thrusters.rotation)
    F = np.ones((4, 3))
    np.testing.assert_array_equal(a.thrusters(F), b.thrusters(F))
    assert not np.allclose(a.dpos, other.dpos)
    assert np.allclose(np.abs(a.thrusters.bias), 0.02)
    for Rm in a.thrusters.rotation:  # misalignment: a rotation by 0.5°
        assert np.isclose(np.degrees(np.arccos((np.trace(Rm) - 1) / 2)), 0.5)


def _lqr_fallback(tr, plan, k, dy):
    """The fallback move computed apart from the tracker: the plan's thrust at t_k as the plan plays
    it (:class:`~tetheropt.plan.OpenLoop`'s zero-order hold) minus the infinite-horizon LQR gain of
    the interval's linearisation, K = (R + BᵀSB)⁻¹BᵀSA with S from scipy's DARE solver, times δy."""
    import scipy.linalg

    from tetheropt.plan import OpenLoop

    t = k * tr.dt
    j = int(np.searchsorted(plan.t, t + 1e-9 * tr.dt, side="right")) - 1  # the plan interval holding t
    A, B = tr.A[j], tr.B[j]
    S = scipy.linalg.solve_discrete_are(A, B, tr.Q, tr.R)
    K = np.linalg.solve(tr.R + B.T @ S @ B, B.T @ S @ A)
    return OpenLoop(plan)(t, None) - (K @ dy).reshape(-1, 3)


def test_injected_qp_failure_falls_back_and_is_counted(problem, plan, stiff):
    """A QP that does not return "solved" (injected; and OSQP stopped after 1 iteration) gives the
    plan's feed-forward + LQR feedback, finite, counted as a failure."""
    tr = Tracker(problem, plan, stiff)
    k, dy = 40, np.r_[np.full(12, 0.05), np.zeros(12)]
    tr.fail_next = 3
    for i in range(3):
        cmd = tr((k + i) * tr.dt, _obs(tr, k + i, dy))
        assert np.all(np.isfinite(cmd))
        np.testing.assert_allclose(cmd, _lqr_fallback(tr, plan, k + i, dy), rtol=1e-7, atol=1e-9 * tr.fmax)
    assert tr.fallbacks == 3 and tr.stats()["status_counts"]["injected failure"] == 3
    # cold: the predicted warm start would be this QP's optimum, accepted after one iteration
    one = Tracker(problem, plan, stiff.with_values(warm_start="none", osqp={"max_iter": 1, "check_termination": 1}))
    cmd = one(k * one.dt, _obs(one, k, dy))
    assert np.all(np.isfinite(cmd)) and one.fallbacks == 1
    assert "maximum iterations reached" in one.stats()["status_counts"]


def test_bad_settings_fail_naming_the_key(tmp_path, problem, plan):
    """Unknown keys (in [mpc], in [osqp], unknown sections), bad values and a horizon longer than
    the plan fail with the key path and the reason, in the format of problem files."""
    f = tmp_path / "mpc.toml"
    f.write_text("[mpc]\nhorizn = 30\n")
    with pytest.raises(SettingsError, match=r"^mpc\.horizn: unknown key \(allowed here: accept_inaccurate, grip_arm_distance_m, horizon,"):
        load_settings(f)
    f.write_text("[mpc]\nhorizon = 0\n")
    with pytest.raises(SettingsError, match=r"^mpc\.horizon: must be >= 1 \(got 0\)$"):
        load_settings(f)
    with pytest.raises(SettingsError, match=r"^osqp\.eps_abss: unknown OSQP setting$"):
        load_settings({"osqp": {"eps_abss": 1e-3}})
    with pytest.raises(SettingsError, match=r"^osqp\.max_iter: rejected by OSQP"):
        load_settings({"osqp": {"max_iter": -1}})
    with pytest.raises(SettingsError, match=r"^solver: unknown key \(allowed here: mpc, osqp, reel_in\)$"):
        load_settings({"solver": {}})
    with pytest.raises(SettingsError, match=r"^mpc\.source: unknown key"):
        load_settings({"mpc": {"source": "x"}})
    with pytest.raises(SettingsError, match=r"^mpc\.thrust_facets: must be one of \[6, 8, 14, 26\] or an integer >= 12"):
        load_settings({"mpc": {"thrust_facets": 5}})
    with pytest.raises(SettingsError, match=r"^mpc\.thrust_margin: must be < 0\.5 \(got 0\.6\)$"):
        load_settings({"mpc": {"thrust_margin": 0.6}})
    with pytest.raises(SettingsError, match=r"^mpc\.rate_hz: input should be a valid number \(got '50'\)$"):
        load_settings({"mpc": {"rate_hz": "50"}})
    with pytest.raises(SettingsError, match=r"^mpc\.horizon: input should be a valid integer \(got True\)$"):
        load_settings({"mpc": {"horizon": True}})
    with pytest.raises(SettingsError, match=r"^mpc\.velocity_weight: must be finite \(got nan\)$"):
        load_settings({"mpc": {"velocity_weight": float("nan")}})
    with pytest.raises(SettingsError, match=r"^mpc\.horizn: unknown key"):
        load_settings(None).with_values(horizn=3)
    with pytest.raises(SettingsError, match=r"^reel_in\.horizn: unknown key"):
        load_settings({"reel_in": {"horizn": 3}})
    with pytest.raises(SettingsError, match=r"^reel_in\.tension_weight: must be > 0\.0 \(got -1\)$"):
        load_settings({"reel_in": {"tension_weight": -1}})
    with pytest.raises(SettingsError, match=r"mpc\.horizon: 600 stages .* longer than the plan \(10 s\)"):
        Tracker(problem, plan, {"mpc": {"horizon": 600}})
    with pytest.raises(SettingsError, match=r"mpc\.rate_hz"):
        Tracker(problem, plan, {"mpc": {"rate_hz": 40.0}})


def test_plan_from_another_problem_is_refused_naming_the_mismatch(plan, tmp_path):
    """A plan solved for a different problem is refused, and the message names what differs."""
    with pytest.raises(PlanMismatch, match=r"approach\.start_position_m: plan \[0\.0, -40\.0, 0\.0\] vs problem"):
        Tracker(short_problem(**{"approach.start_position_m": [0, -50, 0]}), plan)
    with pytest.raises(PlanMismatch, match=r"robots\.max_thrust_n"):
        Tracker(short_problem(**{"robots.max_thrust_n": 10.0}), plan)
    with pytest.raises(PlanMismatch, match=r"approach-leo.*orbit \(mean motion"):
        Tracker(load_problem("approach_geo", SHORT), plan)
    # keys the plan's own meta does not cover are caught through the problem the plan stores,
    # also after a round trip through plan.h5
    with pytest.raises(PlanMismatch, match=r"target\.size_m: plan 1\.15 vs problem 2\.0"):
        Tracker(short_problem(**{"target.size_m": 2.0}), plan)
    with pytest.raises(PlanMismatch, match=r"tether\.arm_length_m"):
        Tracker(short_problem(**{"tether.arm_length_m": 3.0}), type(plan).load(plan.save(tmp_path / "p.h5")))


def test_plan_saved_before_a_new_key_is_checked_against_its_default(plan):
    """A plan whose stored problem predates a key (here approach.thrust_fraction, added with a
    default that keeps the old behaviour) is accepted for a problem at that default and refused,
    naming the key, for one that sets it."""
    import copy
    import dataclasses

    stored = copy.deepcopy(plan.problem)
    del stored["approach"]["thrust_fraction"]
    old = dataclasses.replace(plan, problem=stored)
    Tracker(short_problem(disturbances=CONTRACT), old)
    with pytest.raises(PlanMismatch, match=r"approach\.thrust_fraction: plan 1\.0 vs problem 0\.9"):
        Tracker(short_problem(**{"approach.thrust_fraction": 0.9}), old)


def test_track_cli_writes_trajectory_and_plots(tmp_path, problem, plan, capsys):
    """`tetheropt track` prints the miss, capture metrics, Δv and solve-time statistics and writes
    trajectory.h5, track.json and the two plots."""
    from tetheropt.cli import main

    plan_file = plan.save(tmp_path / "plan.h5")
    sets = [f"--set={k}={json.dumps(v)}" for k, v in SHORT.items()]
    rc = main(["track", "approach_leo", "--plan", str(plan_file), "--out", str(tmp_path / "o"),
               "--quiet", "--no-disturbances", *sets])
    out = capsys.readouterr().out
    assert rc == 0
    for text in ("miss at the capture plane", "capture:", "Δv per robot", "step ms: median", "failures"):
        assert text in out
    for name in ("trajectory.h5", "track.json", "tracking_error.png", "thrust.png"):
        assert (tmp_path / "o" / name).is_file()
    data = json.loads((tmp_path / "o" / "track.json").read_text())
    assert data["mode"] == "closed-loop" and data["mpc_failures"] == 0


def test_reference_carries_the_plans_arm_tension():
    """A tethered plan with taut arms (approach.arm_tension_n): the tracker's reference, integrated
    from each plan node with the plan's own model and tension, meets the next node (defects at the
    RK4 level); integrating it with the arms slack instead would drift outward by ½ (T/m) Δt²."""
    p = load_problem("approach_leo", {"approach.start_position_m": [0, -100, 0],
                                                    "approach.duration_s": 20.0, "approach.intervals": 20,
                                                    "approach.arm_tension_n": 0.5, "robots.max_thrust_n": 5.0})
    pl = approach(p)
    assert pl.meta["taut_intervals"] > 0
    tr = Tracker(p, pl)
    pos_defect = np.abs(tr.defect[:, :3 * pl.robots]).max()
    drift = 0.5 * 0.5 / float(pl.robot_mass_kg()[0]) * (1.0 / tr.settings.rate_hz) ** 2
    assert pos_defect < 1e-3 * drift, (pos_defect, drift)


@pytest.mark.parametrize("count", [6, 8, 14, 26])
def test_two_sided_thrust_rows_are_the_same_polytope(count):
    """The symmetric facet families become one two-sided row per pair of opposite facets: half the
    rows, and −h <= G_rows F <= h holds exactly where G F <= h does (random and boundary points)."""
    from tetheropt.mpc.polytope import inner_polytope, paired_normals

    G, h = inner_polytope(count)
    rows, two = paired_normals(G)
    assert two and rows.shape == (count // 2, 3)
    rng = np.random.default_rng(0)
    F = rng.standard_normal((4000, 3))
    F *= (rng.uniform(0.5, 1.1, 4000) * h / np.max(F @ G.T, axis=1))[:, None]  # around the boundary
    inside = np.all(F @ G.T <= h, axis=1)
    inside_rows = np.all(np.abs(F @ rows.T) <= h, axis=1)
    assert 0 < inside.sum() < len(F)
    np.testing.assert_array_equal(inside, inside_rows)
    # a lattice that is not centrally symmetric keeps one row per facet
    G20, _ = inner_polytope(20)
    rows20, two20 = paired_normals(G20)
    assert not two20 and rows20.shape == G20.shape


def test_tracker_qp_holds_two_sided_thrust_rows(problem, plan, stiff):
    """7 thrust rows per robot and stage for the 14-facet polytope, bounds −cap − g·u_ref and
    cap − g·u_ref around the plan's thrust."""
    tr = Tracker(problem, plan, stiff)
    assert tr.two_sided and tr.G.shape[0] == 14 and tr.G_rows.shape[0] == 7
    rows = tr.rows["thrust"]
    assert rows.stop - rows.start == tr.N * tr.robots * 7
    cap = (1 - stiff.thrust_margin) * tr.h_unit * tr.fmax
    np.testing.assert_allclose(tr.qp.u[rows] + tr.qp.l[rows], -2 * np.einsum(
        "fa,kra->krf", tr.G_rows, tr.u_ref[:tr.N].reshape(tr.N, tr.robots, 3)).ravel(), atol=1e-12)
    np.testing.assert_allclose(tr.qp.u[rows] - tr.qp.l[rows], 2 * cap)


def test_merged_linearisations_differ_only_by_roundoff(problem, plan, stiff):
    """Plan intervals whose linearisations agree to mpc.merge_rtol (default SAME_ATOL) of the
    largest entry share one set of matrices; the shared set is within that of every interval's
    own Jacobians."""
    from tetheropt.mpc import linearise

    tr = Tracker(problem, plan, stiff)
    merged = tr.A.copy(), tr.B.copy()
    assert len(set(tr.lin_index.tolist())) < tr.J + 1  # the straight approach: few distinct ones
    saved = linearise.SAME_ATOL
    assert stiff.merge_rtol == saved
    own = Tracker(problem, plan, stiff.with_values(merge_rtol=0.0))  # only equal ones: every interval's own
    assert len(set(own.lin_index.tolist())) == tr.J + 1
    for M, O in zip(merged, (own.A, own.B)):
        assert np.abs(M - O).max() <= saved * np.abs(O).max()
    # unmerged, every window spans two linearisations (25 steps per plan interval, 30 stages): no
    # prediction, the shifted warm start, the same moves to OSQP's tolerance
    dy = np.r_[np.full(12, 0.02), np.zeros(12)]
    for k in range(30, 36):
        (du_m, ok_m), (du_o, ok_o) = tr.solve(k, dy), own.solve(k, dy)
        assert ok_m and ok_o
        np.testing.assert_allclose(du_o, du_m, atol=1e-4 * problem.robots.max_thrust_n)
    assert own.predicted == 0 and tr.predicted == 6


def test_predicted_warm_start_is_the_optimum_and_gives_the_shifted_moves(problem, plan, stiff):
    """With no thrust or keep-out row active the predicted warm start is the QP's optimum: OSQP
    accepts it after one iteration, and the move equals a tight-tolerance cold solve; along a
    disturbed flight segment 'predict' and 'shift' give the same moves to OSQP's tolerance."""
    tight = stiff.with_values(warm_start="none", osqp={"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True,
                                                       "max_iter": 100000})
    ref = Tracker(problem, plan, tight)
    pred = Tracker(problem, plan, stiff.with_values(warm_start="predict", osqp={"max_iter": 1}))
    rng = np.random.default_rng(3)
    for k in (30, 60, 90):
        dy = np.r_[0.01 * rng.standard_normal(12), 1e-3 * rng.standard_normal(12)]
        du, ok = pred.solve(k, dy)
        assert ok and pred.iterations[-1] == 1
        du_ref, ok_ref = ref.solve(k, dy)
        assert ok_ref
        np.testing.assert_allclose(du, du_ref, atol=1e-8 * np.abs(du_ref).max())
    assert pred.predicted == 3
    # 1 m off the plan: the thrust rows bind (16.1 N of the polytope's 0.807 × 20 N), the prediction
    # is refused and OSQP iterates from the shifted solution
    sat = Tracker(problem, plan, stiff.with_values(warm_start="predict"))
    du, ok = sat.solve(100, np.r_[np.full(12, 1.0), np.zeros(12)])
    assert ok and sat.predicted == 0 and sat.iterations[-1] > 1
    assert np.linalg.norm((sat.u_ref[100] + du).reshape(4, 3), axis=1).max() > 0.99 * sat.h_unit * sat.fmax
    # a decaying deviation, binding at first: 'predict' is at least as close to the tight solve
    # as 'shift' (measured: 7e-5 N against 8e-3 N), to OSQP's tolerance
    a = Tracker(problem, plan, stiff.with_values(warm_start="predict"))
    b = Tracker(problem, plan, stiff.with_values(warm_start="shift"))
    y = np.r_[np.full(12, 1.2), np.full(12, 0.01)]
    err_a, err_b = [], []
    for k in range(40, 80):
        dy = y * (1 - (k - 40) / 40)
        (du_a, ok_a), (du_b, ok_b), (du_t, ok_t) = a.solve(k, dy), b.solve(k, dy), ref.solve(k, dy)
        assert ok_a and ok_b and ok_t
        err_a.append(np.abs(du_a - du_t).max())
        err_b.append(np.abs(du_b - du_t).max())
    assert 0 < a.predicted < 40
    assert max(err_a) <= max(err_b) and max(err_a) <= 1e-4 * problem.robots.max_thrust_n


def test_warm_start_key_is_validated():
    """mpc.warm_start takes 'predict', 'shift', 'previous' or 'none'; anything else names the key."""
    assert load_settings({"mpc": {"warm_start": "predict"}}).warm_start == "predict"
    with pytest.raises(SettingsError, match=r"mpc\.warm_start: must be one of 'predict', 'shift', 'previous' or 'none'"):
        load_settings({"mpc": {"warm_start": "guess"}})


def test_predicted_check_termination_is_validated_and_used(problem, plan, stiff):
    """mpc.predicted_check_termination (integer >= 1) is OSQP's check_termination for solves from
    the prediction; solves that iterate use osqp.check_termination."""
    with pytest.raises(SettingsError, match=r"mpc\.predicted_check_termination: must be >= 1 \(got 0\)"):
        load_settings({"mpc": {"predicted_check_termination": 0}})
    tr = Tracker(problem, plan, stiff.with_values(predicted_check_termination=1, osqp={"check_termination": 10}))
    assert tr.check_termination(True) == 1 and tr.check_termination(False) == 10
    du, ok = tr.solve(30, np.r_[np.full(12, 0.01), np.zeros(12)])  # predicted: one iteration
    assert ok and tr.predicted == 1 and tr.iterations[-1] == 1 and tr.solver.check_termination == 1
    du, ok = tr.solve(31, np.r_[np.full(12, 1.0), np.zeros(12)])  # binding: iterates, checked every 10
    assert ok and tr.predicted == 1 and tr.iterations[-1] % 10 == 0 and tr.solver.check_termination == 10


def test_keep_out_rows_past_arrival_stay_finite_and_inactive(problem, plan, stiff):
    """Past the plan's end the keep-out rows get −KEEP_OUT_OFF_M (finite, so OSQP's constraint
    types do not change as the horizon slides past arrival), which no deviation reaches."""
    from tetheropt.mpc.qp_assembly import KEEP_OUT_OFF_M

    tr = Tracker(problem, plan, stiff)
    k = tr.K - 5
    lb = tr.keep_out_lower(k).reshape(tr.N, tr.nk)
    assert np.all(np.isfinite(lb))
    past = tr.t_grid[k + 1:k + tr.N + 1] >= plan.duration_s - 1e-9
    assert past.sum() >= tr.N - 5 and np.all(lb[past] == -KEEP_OUT_OFF_M)
    np.testing.assert_array_equal(tr.keep_out.window_lower(k), lb.ravel())
    du, ok = tr.solve(k, np.r_[np.full(12, 0.05), np.zeros(12)])
    assert ok and tr.slack_max_m < 1e-9


@pytest.mark.parametrize("form", ["stages", "blocks", "dense"])
def test_predictor_step_product_and_checks_match_the_full_product(problem, plan, stiff, monkeypatch, form):
    """The per-step predictor (a stationary window: the LQR recursion stage by stage; else only
    the rows that depend on δy; free robots: one small product per distinct decoupled block;
    thrust rows checked on δu through the polytope, first by a bound on max|δu|; keep-out rows
    skipped below a bound on ‖δy‖) gives the warm start and the accept decision of the full
    product ``(x, y) = w0 + W δy`` checked on every thrust and keep-out row, at deviations from
    inactive to binding, in each of its three forms."""
    from tetheropt.mpc import predictor

    if form != "stages":  # the stationary window's LQR recursion off: the products over W's rows
        monkeypatch.setattr(predictor, "stage_form",
                            lambda qp, xy0, Wxy, rows: (np.zeros(5, dtype=np.int64), np.zeros(0), rows))
    if form != "blocks":  # (free robots: the blocks cost less than the recursion, and win)
        monkeypatch.setattr(predictor, "decoupled_blocks", lambda *a, **kw: None)
    tr = Tracker(problem, plan, stiff)
    q, pr = tr.qp, tr.predictor
    nz, r_in, r_ko, r_sb = tr.nz, q.r_in, q.r_ko, q.r_sb
    rng = np.random.default_rng(11)
    seen = {"accepted": 0, "refused": 0, "thrust_exact": 0, "ko_exact": 0}
    for k in (10, 30, 60, 95):
        for scale in (1e-3, 0.05, 0.3, 1.0, 3.0, 1e3):
            dy = scale * np.r_[rng.standard_normal(12), 0.1 * rng.standard_normal(12)]
            tr.set_step(k, dy)
            w0, W = pr.kkt(int(q.lin_grid[k]))
            w = w0 + W @ dy
            x_full = w[:nz]
            y_full = np.zeros(tr.m)
            y_full[:r_in] = w[nz:nz + r_in]
            y_full[r_sb:] = w[nz + r_in:]
            ax = q.A.tocsr()[r_in:r_sb] @ x_full
            ok_full = not ((ax > q.u[r_in:r_sb]).any() or (ax < q.l[r_in:r_sb]).any())
            pred = pr.predict(k, dy)
            assert (pred is not None) == ok_full, (k, scale)
            pp = pr.current
            assert (pp.stages[0] == 1) == (form == "stages") and (pp.blocks is not None) == (form == "blocks")
            seen["ko_exact"] += not dy @ dy <= pr.ko_bound(pp, k)
            if pred is not None:
                seen["accepted"] += 1
                seen["thrust_exact"] += max(pp.du.max(), -pp.du.min()) > q.thrust_room[k]
                np.testing.assert_allclose(pred[0], x_full, rtol=0, atol=1e-12 * np.abs(x_full).max())
                np.testing.assert_allclose(pred[1], y_full, rtol=0, atol=1e-12 * np.abs(y_full).max())
                # the bounds that skipped a check were right: every row holds
                if dy @ dy <= pr.ko_bound(pp, k):
                    assert np.all(ax[r_ko - r_in:] >= q.l[r_ko:r_sb])
            else:
                seen["refused"] += 1
    assert seen["accepted"] and seen["refused"] and seen["thrust_exact"] and seen["ko_exact"], seen


def test_solution_check_refuses_non_finite_entries_and_reports_the_largest_slack():
    """An OSQP solution is accepted only when every entry is finite (NaN and ±inf refused, also
    next to entries whose squares would overflow); it is then copied whole, its largest keep-out
    slack is max(0, s), and the command is the plan's thrust plus the first move, with its largest
    robot norm² (the clip check)."""
    from tetheropt.mpc.kernels import take_solution

    xb, yb, cmd = np.empty(7), np.empty(2), np.empty(6)
    y, u_ref = np.array([4.0, 5.0]), np.array([1.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    x = np.array([0.1, 0.2, 0.3, 0.0, -1.0, 0.0, 0.5])  # δu_0 at x[1:7], a slack at x[6]
    smax, f2 = take_solution(x, y, xb, yb, 6, 7, 1, u_ref, cmd)
    assert smax == 0.5 and list(xb) == list(x) and list(yb) == [4.0, 5.0]
    np.testing.assert_array_equal(cmd, u_ref + x[1:7])
    assert f2 == max(np.sum((u_ref + x[1:7]).reshape(2, 3) ** 2, axis=1))
    x[6] = -0.5
    assert take_solution(x, y, xb, yb, 6, 7, 1, u_ref, cmd)[0] == 0.0
    x[0] = 1e200
    assert take_solution(x, y, xb, yb, 6, 7, 1, u_ref, cmd)[0] == 0.0  # its square overflows; it is finite
    for bad in (np.nan, np.inf, -np.inf):
        x[0] = bad
        assert all(np.isnan(take_solution(x, y, xb, yb, 6, 7, 1, u_ref, cmd)))


def test_fallback_commands_beyond_max_thrust_are_clipped_and_counted(problem, plan, stiff):
    """A fallback far off the plan commands more than max_thrust_n: clipped to the ball, counted;
    a command within it is returned unchanged."""
    tr = Tracker(problem, plan, stiff)
    k, dy = 40, np.r_[np.full(12, 50.0), np.zeros(12)]
    tr.fail_next = 1
    cmd = tr(k * tr.dt, _obs(tr, k, dy))
    raw = _lqr_fallback(tr, plan, k, dy)
    n = np.linalg.norm(raw, axis=1)
    assert n.min() > tr.fmax and tr.clipped == 4
    np.testing.assert_allclose(cmd, raw * (tr.fmax / n)[:, None], rtol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(cmd, axis=1), problem.robots.max_thrust_n, rtol=1e-12)
    assert np.linalg.norm(cmd, axis=1).max() <= tr.fmax * (1 + 1e-12)
    cmd = tr((k + 1) * tr.dt, _obs(tr, k + 1, np.r_[np.full(12, 1e-3), np.zeros(12)]))
    assert tr.clipped == 4 and np.linalg.norm(cmd, axis=1).max() < tr.fmax


def test_set_step_loads_the_windows_bounds_and_matrix_in_any_order(problem, plan, stiff):
    """set_step skips the thrust bounds and the matrix values when the window's keys say they
    are unchanged: in any order of steps (across plan nodes, backwards) the QP holds exactly the
    bounds and matrix values of a tracker loaded at that step directly."""
    short = stiff.with_values(horizon=10)  # windows inside one plan interval (25 steps) and across
    tr = Tracker(problem, plan, short)
    dy = np.r_[np.full(12, 0.01), np.zeros(12)]
    q = tr.qp
    r_in, r_ko, N = q.r_in, q.r_ko, tr.N
    ks = (0, 1, 5, 15, 16, 14, 24, 25, 26, 3, 60, 59, 130, 131)
    assert {q.thr_keys[k] >= 0 for k in ks} == {True, False} and min(q.fast_keys[k] for k in ks) >= 0
    for k in ks:
        tr.set_step(k, dy)
        np.testing.assert_array_equal(q.u[r_in:r_ko], tr.h_int[tr.jk[k:k + N]].ravel())
        np.testing.assert_array_equal(q.l[r_in:r_ko], tr.hl_int[tr.jk[k:k + N]].ravel())
        np.testing.assert_array_equal(q.l[q.r_ko:q.r_sb], tr.keep_out_lower(k))
        fresh = Tracker(problem, plan, short)
        fresh.set_step(k, dy)
        np.testing.assert_array_equal(q.A.data, fresh.qp.A.data)
        np.testing.assert_array_equal(q.P.data, fresh.qp.P.data)
        np.testing.assert_array_equal(q.l, fresh.qp.l)
        np.testing.assert_array_equal(q.u, fresh.qp.u)


def test_osqp_c_binding_is_verified_and_solves_exactly_as_the_python_interface(problem, plan, stiff):
    """The ctypes binding of OSQP's C API is verified against the installed library (settings
    layout = the defaults OSQP's Python interface reports), so "auto" uses it; the tracker on it
    and on osqp.OSQP, fed the same steps (predicted, iterating with binding thrust rows, across a
    plan node with its matrix update), returns the same moves, iterations and statuses: the same
    solver on the same data."""
    from tetheropt.mpc import qp

    assert not isinstance(qp.c_api(), str), qp.c_api()
    c, py = Tracker(problem, plan, stiff), Tracker(problem, plan, stiff.with_values(osqp_binding="python"))
    assert isinstance(c.solver, qp.CSolver) and isinstance(py.solver, qp.PySolver)
    rng = np.random.default_rng(5)
    for k in range(20, 60):
        dy = np.r_[rng.standard_normal(12) * (0.01 if k % 3 else 1.0), 1e-3 * rng.standard_normal(12)]
        (du_c, ok_c), (du_p, ok_p) = c.solve(k, dy), py.solve(k, dy)
        assert ok_c and ok_p
        np.testing.assert_array_equal(du_c, du_p)
    assert c.iterations == py.iterations and max(c.iterations) > 10 and c.predicted == py.predicted > 0
    assert c.matrix_updates == py.matrix_updates > 0
    assert c.stats()["status_counts"] == py.stats()["status_counts"] == {"solved": 40}
    with pytest.raises(SettingsError, match=r"mpc\.osqp_binding: must be one of"):
        load_settings({"mpc": {"osqp_binding": "cffi"}})


def test_initial_dispersion_of_a_tethered_formation_stretches_no_element():
    """A robot cannot start beyond its arm: the dispersed start (0.5 m per axis per robot, the
    contract's value, seeds with outward and sideways offsets) moves each arm as a whole, the hub
    by the robots' mean offset, and leaves every element at most as long as it started (a sideways
    0.5 m on a 2 m arm alone would stretch it 3 %, ~900 N), the tether-limited robots drawn in
    along their line to the hub."""
    from tetheropt.nav.disturbances import apply_initial_dispersion, initial_dispersion
    from tetheropt.sim import Simulator

    problem = load_problem("approach_leo")
    for seed in range(6):
        sim = Simulator(problem)
        s, m = sim.state, sim.model
        edges = np.asarray(m.edges)
        length0 = np.linalg.norm(s.pos[edges[:, 1]] - s.pos[edges[:, 0]], axis=1)
        hub0 = s.pos[0].copy()
        dpos, dvel = initial_dispersion(len(m.robot_nodes), 0.5, 0.01, np.random.default_rng(seed))
        applied = apply_initial_dispersion(sim, dpos, dvel)
        length = np.linalg.norm(s.pos[edges[:, 1]] - s.pos[edges[:, 0]], axis=1)
        assert np.all(length <= length0 * (1 + 1e-12)), (seed, (length / length0).max())
        np.testing.assert_allclose(s.pos[0] - hub0, dpos.mean(axis=0), atol=1e-12)
        assert applied["robot_dpos"].shape == dpos.shape
