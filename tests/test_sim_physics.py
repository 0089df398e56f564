"""Physics of the simulator: the verification cases of :mod:`tetheropt.validation` (the numbers
``tetheropt validate`` prints), direct tests of the force laws, trajectory files and divergence.

Each ``test_check_*`` asserts ``passed`` on the very :class:`~tetheropt.validation.Check` the CLI
shows; none is expected to fail.
"""

import math

import numpy as np
import pytest

from tetheropt import validation as V
from tetheropt.validation.problems import GRIP, base_problem, capture_problem
from tetheropt.errors import ProblemError, SimulationDiverged, TetheroptError
from tetheropt.sim import Simulator, Trajectory
from tetheropt.sim import kernels as K


def _run(name):
    check = V.CHECKS[name]()
    assert check.name == name
    assert math.isfinite(check.measured), check
    return check


def _assert_passed(check):
    assert check.passed, (f"{check.name}: measured {check.measured:.6g} {check.unit}, expected "
                          f"{check.expected:.6g} ± {check.tolerance:.3g} ({check.law}; {check.note})")


# ------------------------------------------------------------------- verification cases


def test_check_momentum_linear():
    """Σ m v of nodes + target is conserved through a capture with contact and friction."""
    _assert_passed(_run("momentum_linear"))


def test_check_momentum_angular():
    """Σ r × m v + R I ω of nodes + target is conserved through a capture with friction."""
    _assert_passed(_run("momentum_angular"))


def test_check_momentum_angular_frictionless():
    """Σ r × m v + R I ω is conserved with normal contact only (to the O(h) rotation-step error)."""
    _assert_passed(_run("momentum_angular_frictionless"))


def test_check_energy_conservative():
    """Damping off: |E − E0| ≤ h ω_max E0 and the error is O(h) (node and segment contacts)."""
    _assert_passed(_run("energy_conservative"))


def test_check_energy_conservative_nodes():
    """Damping off, node contacts only: energy conserved to symplectic Euler's O(h) bound."""
    _assert_passed(_run("energy_conservative_nodes"))


def test_check_energy_audit():
    """Paper-like capture: ΔE − (work in − dissipated) stays below 0.1 % of E0."""
    _assert_passed(_run("energy_audit"))


def test_check_energy_audit_nodes():
    """Paper-like capture, node contacts only: the energy audit closes to 0.1 % of E0."""
    _assert_passed(_run("energy_audit_nodes"))


def test_check_energy_audit_physical():
    """The physical variant's audit closes to 0.1 % of E0 without the contact-switching energy."""
    _assert_passed(_run("energy_audit_physical"))


def test_check_grip_landing():
    """Robots landing at 0.5, 1 and 2 m/s (dt 1 and 0.5 µs) grip once and hold a 1 N pull for 1 s."""
    _assert_passed(_run("grip_landing"))


def test_check_grip_limits():
    """A 0.5 N gripper is torn off; a 4 m/s touch (above grip_max_speed) does not grip."""
    _assert_passed(_run("grip_limits"))


def test_check_friction_stick():
    """Coulomb stick at 10 and 2.5 µs for 1 g and 73 mg: slip below eq. 9's creep speed."""
    _assert_passed(_run("friction_stick"))


def test_check_friction_slide():
    """Sliding at (F − μ_d f_N)/m within 1 % for 1 g and 73 mg at 10 and 2.5 µs."""
    _assert_passed(_run("friction_slide"))


def test_check_rolling_sphere():
    """A free sphere pulled at its centre rolls without slipping: a = F/(1.4 m), v + ω r = 0."""
    _assert_passed(_run("rolling_sphere"))


def test_check_segment_once():
    """A chain on a face: same normal force with segments on and off; no jump over an edge."""
    _assert_passed(_run("segment_once"))


def test_check_reel_momentum_mass():
    """A line reeled in at 0.5 m/s (nodes taken in) keeps Σ m v to round-off and its mass exactly."""
    _assert_passed(_run("reel_momentum_mass"))


def test_check_reel_audit():
    """Reeling in against a 1 N pull: the audit closes to 1e-3 of the motor's work, O(h), no stall."""
    _assert_passed(_run("reel_audit"))


def test_check_reel_clutch():
    """A slipping clutch caps the reel tension at clutch_tension_n; its heat is ∫T dl (to the strain)."""
    _assert_passed(_run("reel_clutch"))


def test_check_reel_stall():
    """The arm holds against a pull above the stall and reels at the commanded rate below it."""
    _assert_passed(_run("reel_stall"))


def test_check_reel_split_merge_stable():
    """Reel-in to min_length_m and pay-out of the whole store: exact end lengths, node counts, stable."""
    _assert_passed(_run("reel_split_merge_stable"))


def test_check_reel_restart():
    """restart() from a sample of a reeling run repeats the run's next samples to round-off."""
    _assert_passed(_run("reel_restart"))


def test_check_slack_time():
    """A released pre-stretched two-mass line goes slack after π/2 √(μ/k)."""
    _assert_passed(_run("slack_time"))


def test_check_slack_time_damped():
    """With damping the Kelvin-Voigt tension k s + d ṡ vanishes where the damped solution says."""
    _assert_passed(_run("slack_time_damped"))


def test_check_tension_wave():
    """A velocity step's tension front reaches distance x after x / √(E/ρ)."""
    _assert_passed(_run("tension_wave"))


def test_check_hcw_drift():
    """A lone robot's free drift follows the closed-form HCW state-transition matrix."""
    _assert_passed(_run("hcw_drift"))


@pytest.mark.parametrize("law", ["calibrated", "flores", "lankarani_nikravesh"])
def test_check_restitution(law):
    """A bounce on a fixed face rebounds with the restitution the damping law predicts (1 %)."""
    _assert_passed(_run(f"restitution_{law}"))


def test_restitution_calibrated_hits_requested_e():
    """The calibrated law reproduces the requested e itself, within 1 %."""
    c = _run("restitution_calibrated")
    assert abs(c.measured - 0.3) <= 0.003


def test_lankarani_nikravesh_misses_low_e():
    """Lankarani-Nikravesh (eq. 8) is a high-e law: at e = 0.3 it rebounds at more than twice e."""
    c = _run("restitution_lankarani_nikravesh")
    assert c.measured > 2 * 0.3


def test_check_sliding_friction():
    """A sphere pressed by F and sliding decelerates at μ_d F / m."""
    _assert_passed(_run("sliding_friction"))


def test_check_compression_force_free():
    """A line shorter than its rest length carries exactly no force."""
    _assert_passed(_run("compression_force_free"))


def test_check_grip_follow():
    """A slow touch grips; the robot then rides its body-fixed anchor on the tumbling target."""
    _assert_passed(_run("grip_follow"))


def test_check_grip_release():
    """A gripper holds below grip_strength_n and lets go above it, at a load ≥ the strength."""
    _assert_passed(_run("grip_release"))


def test_check_dt_bound():
    """The refused-step bound is 2(√(1+ζ²) − ζ)/ω of the two-mass line and the true stability limit."""
    _assert_passed(_run("dt_bound"))


def test_run_checks_and_table():
    """run_checks by name returns Checks; format_checks prints law, numbers and verdict."""
    checks = V.run_checks(["compression_force_free", "dt_bound"])
    assert [c.name for c in checks] == ["compression_force_free", "dt_bound"]
    table = V.format_checks(checks)
    for c in checks:
        assert c.name in table and c.law in table
    assert "pass" in table and "2 of 2 checks passed" in table
    with pytest.raises(TetheroptError, match="unknown check"):
        V.run_checks(["no_such_check"])


def test_every_check_has_a_test():
    """Each registered case is exercised above (keeps CLI table and tests in step)."""
    tested = {n[len("test_check_"):] for n in globals() if n.startswith("test_check_")}
    for name in V.CHECKS:
        assert name in tested or name.startswith("restitution_"), name


# ------------------------------------------------------------------- force laws, directly


def test_anderson_friction_limits():
    """Eq. 9: 0 at zero slip, → μ_d f_N at large slip, peak near μ_s f_N just above zero slip."""
    fn, mu_s, mu_d, vs, p, kt = 10.0, 0.7, 0.5, 1e-3, 2.0, 1e4
    assert K.anderson_friction(fn, 0.0, mu_s, mu_d, vs, p, kt) == 0.0
    assert K.anderson_friction(fn, 10.0, mu_s, mu_d, vs, p, kt) == pytest.approx(mu_d * fn, rel=1e-12)
    v = np.logspace(-6, 1, 2000)
    f = np.array([K.anderson_friction(fn, x, mu_s, mu_d, vs, p, kt) for x in v])
    assert f.max() <= mu_s * fn
    assert f.max() > 0.95 * mu_s * fn  # the static peak is reached (tanh saturates before Stribeck decays)
    assert v[f.argmax()] < 2 * vs
    assert np.all(f >= 0.0)


def _edge_cluster():
    """A tether segment across a cube's vertical edge and its two end nodes, one on each face: the
    rows, forces and velocities of a wrap state of the paper's capture (73 mg nodes, dt 5 µs, the
    cube spinning at 0.27 rad/s), target at the origin."""
    rows = [  # i, j, s, normal, point, f_N, 1/m_eff
        (0, -1, 0.0, (0.073188, -0.997318, 0.0), (0.297496, -0.308164, 0.156922), 61.153865, 13740.0),
        (1, -1, 0.0, (0.997318, 0.073188, 0.0), (0.343165, -0.259133, 0.166854), 63.327737, 13740.0),
        (0, 1, 0.580474, (0.643507, -0.76544, 0.0), (0.324006, -0.279703, 0.162687), 1.751335, 7047.965693),
    ]
    cbuf = np.zeros((3, K.CB_SIZE))
    for c, (i, j, s, n, p, fn, im) in enumerate(rows):
        n = np.asarray(n) / np.linalg.norm(n)
        K._record_contact(cbuf, c, i, j, s, *n, *p, fn, im, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cbuf[:2, K.CB_SHARED] = 1.0  # the end nodes' own contacts share their node with the segment's
    return dict(cbuf=cbuf, frc=np.array([[16.9102, 1.5473, -26.352], [-0.6545, 16.7542, -32.5856]]),
                pos=np.array([[0.297496, -0.308164, 0.156922], [0.343165, -0.259133, 0.166854]]),
                vel=np.array([[0.032190, 1.215009, 0.0], [0.024610, 1.223561, 0.0]]),
                inv_mass=np.full(2, 13740.0), tvel=np.array([-0.047072, 1.134651, 0.0]),
                wrel=np.array([0.0, 0.0, 0.265550]))


def _solve(case):
    law = (0.0, 0.0, 0.0, 0.7, 0.5, 1.0 / 0.001, 2.0, 1e4)
    c = {k: v.copy() for k, v in case.items()}
    K.friction_solve(c["cbuf"], 3, law, c["frc"], np.zeros((2, 3)), np.zeros(6), c["pos"], c["vel"], np.zeros((2, 3)),
       c["inv_mass"], np.zeros(2), np.zeros(3), c["tvel"], c["wrel"], np.zeros((3, 3)), 0.0, 0.0, 5e-6,
       np.zeros(3), np.zeros(3), np.zeros(2, np.int64))
    return c, law


def test_friction_sweeps_converge_on_a_segment_across_an_edge():
    """Coulomb's law with eq. 9 holds at every row of a node-segment-node cluster across an edge
    after the sweeps: a row that sticks has no slip at the end of the step (the force that would
    stop its residual slip is below 1e-4 μs f_N), and a slipping row's force opposes its slip with
    eq. 9's magnitude or the static limit μs f_N. (Sliding at eq. 9's μd value where the row stuck
    in the sweep before would make the segment stick and slide in turn without end.)"""
    c, law = _solve(_edge_cluster())
    mu_s, h = law[3], 5e-6
    cbuf, frc, vel, im = c["cbuf"], c["frc"], c["vel"], c["inv_mass"]
    v1 = vel + h * frc * im[:, None]  # the nodes' velocities at the end of the step (n = 0, no spin)
    for r in range(3):
        i, j, s = int(cbuf[r, K.CB_I]), int(cbuf[r, K.CB_J]), cbuf[r, K.CB_S]
        n = cbuf[r, K.CB_NX:K.CB_NZ + 1]
        p = cbuf[r, K.CB_PX:K.CB_PZ + 1]
        body = v1[i] if j < 0 else (1 - s) * v1[i] + s * v1[j]
        u = body - (c["tvel"] + np.cross(c["wrel"], p))
        u -= (u @ n) * n
        F = cbuf[r, K.CB_FX:K.CB_FZ + 1]
        fn_, cone = cbuf[r, K.CB_FN], mu_s * cbuf[r, K.CB_FN]
        assert np.linalg.norm(F) <= cone * (1 + 1e-12), r
        if np.linalg.norm(u) / (h * cbuf[r, K.CB_IM]) <= 1e-4 * cone:
            continue  # sticks
        f_eq9 = K.anderson_friction(fn_, np.linalg.norm(u), mu_s, law[4], 1.0 / law[5], law[6], law[7])
        assert np.linalg.norm(F / np.linalg.norm(F) + u / np.linalg.norm(u)) < 1e-3, r
        f = np.linalg.norm(F)
        assert min(abs(f - f_eq9), abs(f - cone)) < 1e-4 * cone, (r, f, f_eq9, cone)


def test_hertz_normal_force_never_pulls():
    """Eqs. 4-8: the normal force is K δ^n without damping, grows with penetration rate, never < 0."""
    K_, n, chi = 500.0, 1.5, 0.6825
    assert K.hertz_normal_force(K_, n, 0.0, 0.01, -5.0, 1.0) == pytest.approx(K_ * 0.01**1.5)
    rng = np.random.default_rng(3)
    for _ in range(500):
        delta, rate, imp = rng.uniform(0, 0.05), rng.normal(0, 5), rng.uniform(1e-3, 5)
        assert K.hertz_normal_force(K_, n, chi, delta, rate, imp) >= 0.0
    assert K.hertz_normal_force(K_, n, chi, 0.01, -10.0, 1.0) == 0.0  # fast separation: clamped, not pulling
    assert K.hertz_normal_force(K_, n, chi, 0.01, 1.0, 1.0) > K.hertz_normal_force(K_, n, chi, 0.01, 0.0, 1.0)


def test_peak_contact_force_of_an_elastic_impact_is_the_robots():
    """Eq. 4 with no damping (e = 1): a sphere hitting a fixed face at v stores its kinetic energy
    at the deepest point, ½ m v² = K δ^(n+1)/(n+1), where the force peaks at K δ^n. The run's peak
    is that within 0.5 %, it is the robots' peak, and the tether (there is none) has 0 N."""
    from tetheropt.validation.cases.contact import bounce_simulator

    v = 2.0
    sim = bounce_simulator("calibrated", 1.0, v)
    m, K_, n = sim.model.node_mass[0], sim.model.node_K[0], sim.problem.contact.exponent
    traj = sim.run()
    delta = ((n + 1.0) * 0.5 * m * v * v / K_) ** (1.0 / (n + 1.0))
    assert traj.node_vel[-1, 0, 1] < 0.0  # it bounced
    assert traj.peak_robot_contact_force.max() == pytest.approx(K_ * delta**n, rel=5e-3)
    np.testing.assert_array_equal(traj.peak_contact_force, traj.peak_robot_contact_force)
    assert traj.peak_tether_contact_force.max() == 0.0


def test_peak_contact_force_by_body_on_a_chain_at_rest():
    """Eq. 4 at rest (δ̇ = 0: no damping part): a chain lying on a face with a tiny robot at each
    end. The robots' peak is the largest K δ^n of the two robots, the tether's that of its nodes
    (segments lying on a face add nothing), the overall peak the larger of the two."""
    from tetheropt.validation.cases.contact import chain_on_face

    sim = chain_on_face(True, 0.0)
    m, s = sim.model, sim.state
    f = m.node_K * np.where(s.node_depth > 0.0, s.node_depth, 0.0) ** m.prm[K.P_EXP]
    robots = np.zeros(m.node_count, bool)
    robots[m.robot_nodes] = True
    assert np.all(s.node_depth > 0.0) and not np.any(s.seg_depth > 0.0)
    assert s.peaks[K.K_ROBOT_CONTACT_FORCE] == pytest.approx(f[robots].max(), rel=1e-12)
    assert s.peaks[K.K_TETHER_CONTACT_FORCE] == pytest.approx(f[~robots].max(), rel=1e-12)
    assert s.peaks[K.K_CONTACT_FORCE] == max(s.peaks[K.K_ROBOT_CONTACT_FORCE], s.peaks[K.K_TETHER_CONTACT_FORCE])
    assert s.peaks[K.K_ROBOT_CONTACT_FORCE] != s.peaks[K.K_TETHER_CONTACT_FORCE]  # the two bodies apart


def test_cross_flow_drag_is_normal_to_element():
    """Eq. 10: drag has no component along the element and opposes the normal velocity."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        v = rng.normal(size=3) * 100
        f = np.array(K.cross_flow_drag(0.3, *v, *e))
        assert abs(f @ e) <= 1e-12 * (1 + np.linalg.norm(f))
        vp = v - (v @ e) * e
        assert f @ vp <= 0.0
        assert np.linalg.norm(f) == pytest.approx(0.3 * np.linalg.norm(vp) ** 2, rel=1e-12)
    assert np.allclose(K.cross_flow_drag(0.3, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0), 0.0)


def test_kelvin_voigt_tension_only_when_stretched():
    """Eq. 1: k (L − l0) + d L̇ when taut; zero when slack or when damping would make it push."""
    assert K.kelvin_voigt_tension(100.0, 1.0, 1.01, 1.0, 0.0) == pytest.approx(1.0)
    assert K.kelvin_voigt_tension(100.0, 1.0, 0.99, 1.0, 5.0) == 0.0
    assert K.kelvin_voigt_tension(100.0, 1.0, 1.01, 1.0, -5.0) == 0.0


def _segment_depth(a, b):
    from tetheropt.geometry import box
    from tetheropt.sim import gjk

    P = box(1.0)
    verts = np.ascontiguousarray(P.vertices - P.centroid)
    fn = np.ascontiguousarray(P.face_normals)
    fh = np.ascontiguousarray(P.face_offsets - P.face_normals @ P.centroid)
    r = gjk.segment_query(*a, *b, verts, fn, fh, np.zeros(5, np.int64))
    return -r[0], np.array(r[1:4]), r[4]


def test_segment_contact_force_is_gradient_of_its_depth():
    """A segment dipping over a box edge: the kernel's contact direction × length is −∂δ/∂a / (1−s)
    (Danskin: the tied faces weighted by the LP dual), so the contact force is conservative."""
    from tetheropt.geometry import box

    a, b = np.array([0.40, 0.52, 0.0]), np.array([0.52, 0.40, 0.0])
    depth, n, s = _segment_depth(a, b)
    assert depth > 0
    eps = 1e-7
    grad = np.array([(_segment_depth(a + eps * e, b)[0] - _segment_depth(a - eps * e, b)[0]) / (2 * eps)
                     for e in np.eye(3)])
    P = box(1.0)
    fn = np.ascontiguousarray(P.face_normals)
    fh = np.ascontiguousarray(P.face_offsets - P.face_normals @ P.centroid)
    ux, uy, uz, g = K.segment_depth_gradient(*a, *b, s, fn, fh, *n, 0.0)
    # at this segment grad = −(1−s)(n_x + n_y)/2 = (−0.25, −0.25, 0)
    np.testing.assert_allclose(grad, -(1 - s) * g * np.array([ux, uy, uz]), atol=1e-6)


# ------------------------------------------------------------------- trajectories, divergence


def _small_capture():
    return capture_problem(**{"sim.duration_s": 0.3})


def test_trajectory_hdf5_round_trip(tmp_path):
    """Trajectory.save then Trajectory.load gives equal arrays, energy terms, events and metadata."""
    p = base_problem(dict(GRIP, **{"sim.duration_s": 0.2}))
    sim = Simulator(p)
    w = p.target.angular_velocity_rad_s
    r = np.array([0.601, 0.0, 0.0])
    sim.state.pos[0], sim.state.vel[0] = r, np.cross(w, r) - [0.05, 0, 0]
    traj = sim.run()
    assert any(e["kind"] == "grip" for e in traj.events)
    path = traj.save(tmp_path / "sub" / "traj.h5")
    back = Trajectory.load(path)
    for name in traj.__dataclass_fields__:
        a, b = getattr(traj, name), getattr(back, name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert back.energy.keys() == traj.energy.keys()
    for k in traj.energy:
        np.testing.assert_array_equal(traj.energy[k], back.energy[k], err_msg=k)
    assert len(back.target_faces) == len(traj.target_faces) == 6
    for f1, f2 in zip(traj.target_faces, back.target_faces):
        np.testing.assert_array_equal(f1, f2)
    assert back.events == traj.events
    assert back.problem == traj.problem and back.status == traj.status == "completed"
    assert back.dt_s == traj.dt_s and back.breaking_load_n == traj.breaking_load_n


def test_trajectory_ends_at_the_duration():
    """The last sample is the state at sim.duration_s, also when the duration is not a whole number
    of output intervals (here 10.5 of them): no simulated time goes unrecorded."""
    p = _small_capture().with_overrides({"sim.duration_s": 0.0105, "sim.output_rate_hz": 1000.0})
    sim = Simulator(p)
    traj = sim.run()
    assert traj.t[-1] == pytest.approx(0.0105, abs=1e-12) == sim.state.t
    assert len(traj.t) == 12 and np.all(np.diff(traj.t) > 0) and traj.node_pos.shape[0] == 12
    assert np.array_equal(traj.node_pos[-1], sim.state.pos)


def test_trajectory_load_rejects_other_files(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    with pytest.raises(TetheroptError, match="not a readable HDF5"):
        Trajectory.load(bad)


def test_divergence_keeps_partial_trajectory_energy_growth(tmp_path):
    """Runaway energy stops the run with SimulationDiverged carrying what was simulated (and it saves)."""
    p = _small_capture().with_overrides({"sim.energy_growth_limit": 0.5})  # any sample trips it
    with pytest.raises(SimulationDiverged, match="runaway energy") as info:
        Simulator(p).run()
    traj = info.value.trajectory
    assert traj is not None and traj.status == "diverged" and "runaway" in traj.message
    assert 1 < len(traj.t) < round(p.sim.duration_s * p.sim.output_rate_hz) + 1
    assert np.all(np.diff(traj.t) > 0) and traj.node_pos.shape[0] == len(traj.t)
    back = Trajectory.load(traj.save(tmp_path / "diverged.h5"))
    assert back.status == "diverged" and len(back.t) == len(traj.t)


def test_divergence_keeps_partial_trajectory_non_finite():
    """A non-finite node position stops the run naming a node and the time; samples before it are kept."""
    p = _small_capture()
    sim = Simulator(p)
    sim.run(duration_s=0.05)
    sim.state.vel[2, 0] = np.inf
    with pytest.raises(SimulationDiverged, match=r"non-finite position of node \d+ at t") as info:
        sim.run(duration_s=0.1)
    traj = info.value.trajectory
    assert traj.status == "diverged" and len(traj.t) >= 1
    assert np.all(np.isfinite(traj.node_pos[0]))


@pytest.mark.slow
def test_physical_variant_energy_audit():
    """Energy audit of the physically derived capture (K from eqs. 5-6, 6.2e8 N/m^1.5 for a tether
    node, edges rounded by 5 mm) over its first 0.6 s at the shipped dt = 1e-6 s closes to 1 %
    (measured 0.16 %; 7.2 % with sharp edges, where the stiff contact normal flips across an edge)."""
    from tetheropt import load_problem
    from tetheropt.sim import simulate

    p = load_problem("problems/paper_capture_physical.toml", {"sim.duration_s": 0.6})
    traj = simulate(p)
    err = float(np.abs(traj.energy_residual()).max() / traj.total_energy()[0])
    assert err < 0.01, err


def test_dt_bound_of_the_physical_variant_is_conservative():
    """The start-up step bound is a stability statement. In the physical variant (K from eqs. 5-6)
    a node's own contact and those of the two segments beside it can press at once, on top of its
    elements; counting them puts the bound between 2e-6 s, where the energy audit closes (< 1 %),
    and 3e-6 s, which is refused; 6e-6 s, twice beyond it, diverges."""
    from tetheropt import load_problem
    from tetheropt.sim.model import compile_model

    def run(dt, **extra):
        p = load_problem("problems/paper_capture_physical.toml", {"sim.dt_s": dt, "sim.duration_s": 0.4, **extra})
        return Simulator(p, compile_model(p, check_dt=False)).run()

    p = load_problem("problems/paper_capture_physical.toml", {"sim.dt_s": 1e-7})
    bound = compile_model(p).stable_dt_s
    assert 2e-6 < bound < 3e-6, bound
    with pytest.raises(ProblemError, match="sim.dt_s.*in contact"):
        compile_model(p.with_overrides({"sim.dt_s": 3e-6}))
    traj = run(2e-6)
    assert float(np.abs(traj.energy_residual()).max() / traj.total_energy()[0]) < 0.01
    with pytest.raises(SimulationDiverged):  # (an unbreakable line: else the blow-up's first tensions break it)
        run(6e-6, **{"tether.breakage": False})


def test_rounded_edges_core_and_distance():
    """target.edge_radius_m: the contact core is the box shrunk by r, and the rounded body's signed
    distance (core distance − r) near a corner is |p − corner_core| − r (a sphere around the corner)."""
    from tetheropt.geometry import box
    from tetheropt.sim import gjk
    from tetheropt.sim.model import rounded_core

    P = box(1.0)
    r = 0.1
    core, h = rounded_core(np.ascontiguousarray(P.vertices), np.ascontiguousarray(P.face_normals),
                           np.ascontiguousarray(P.face_offsets), r)
    np.testing.assert_allclose(np.sort(np.abs(core).ravel()), np.full(24, 0.4), atol=1e-12)
    np.testing.assert_allclose(h, 0.4, atol=1e-12)
    p = np.array([0.55, 0.6, 0.52])
    d = gjk.point_query(*p, np.ascontiguousarray(core), np.ascontiguousarray(P.face_normals), h,
                        np.zeros(5, np.int64))[0]
    assert d - r == pytest.approx(np.linalg.norm(p - 0.4) - r, abs=1e-12)
    with pytest.raises(ProblemError, match="target.edge_radius_m"):
        rounded_core(P.vertices, P.face_normals, P.face_offsets, 0.3)
