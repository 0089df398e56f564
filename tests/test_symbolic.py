"""tetheropt.symbolic: the CasADi formation model against HCW (orbit.py) and the tether law (paper eqs. 1-3)."""

import casadi as ca
import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.orbit import hcw_matrices, inertial_rate, relative_rate, torque_free_attitude
from tetheropt.symbolic import P_TENSION, FormationModel, target_inertia


def _free_problem(**over):
    base = {"tether": {"topology": "none", "nodes": 1}, "robots": {"count": 1}, "orbit": {"altitude_km": 500.0},
            "aero": {"density_kg_m3": 0.0}}  # (no air: drag has its own tests, tests/test_drag.py)
    base.update(over)
    return load_problem(base)


def test_hcw_part_of_f_equals_hcw_matrices():
    """HCW (Clohessy & Wiltshire 1960; orbit.hcw_matrices): ∂f/∂(r, v) = A(n), ∂f/∂F = B/m for a robot."""
    prob = _free_problem()
    m = FormationModel(prob)
    n = prob.orbit.mean_motion_rad_s
    x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu)
    J = ca.Function("J", [x, u], [ca.jacobian(m.f(x, u, m.params()), x), ca.jacobian(m.f(x, u, m.params()), u)])
    x0 = m.formation_state([10.0, -300.0, 5.0], [0.1, 0.2, -0.3], [0, 1, 0])
    Jx, Ju = (np.array(v) for v in J(x0, np.zeros(3)))
    A, B = hcw_matrices(n)
    idx = np.r_[m.slices["robot_pos"].start:m.slices["robot_pos"].stop, m.slices["robot_vel"].start:m.slices["robot_vel"].stop]
    np.testing.assert_allclose(Jx[np.ix_(idx, idx)], A, atol=1e-15)
    np.testing.assert_allclose(Ju[idx], B / prob.robots.mass_kg, atol=1e-15)
    # the target obeys the same HCW law
    it = np.r_[m.slices["target_pos"].start:m.slices["target_vel"].stop]
    np.testing.assert_allclose(Jx[np.ix_(it, it)], A, atol=1e-15)


def test_step_matches_matrix_exponential():
    """RK4 discrete step vs the exact HCW transition expm(A dt) (free drift, 10 s, LEO)."""
    from scipy.linalg import expm

    prob = _free_problem()
    m = FormationModel(prob, substeps=2)
    A, _ = hcw_matrices(prob.orbit.mean_motion_rad_s)
    x0 = m.formation_state([10.0, -300.0, 5.0], [0.1, 0.2, -0.3], [0, 1, 0])
    x1 = np.array(m.step(x0, np.zeros(3), m.params(), 10.0)).ravel()
    idx = np.r_[0:3, 3:6]
    np.testing.assert_allclose(x1[idx], expm(A * 10.0) @ x0[idx], rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("M", [0, 1, 3])
def test_reduced_tether_static_tension_is_k_times_stretch(M):
    """Paper eqs. 1-2 (Kelvin-Voigt, k = EA/l0), as in the simulator: a reduced element stretched by δ
    (≫ the smoothing) at rest carries T = k δ; the robot feels −T r̂; slack elements carry ~0."""
    prob = load_problem({"aero": {"density_kg_m3": 0.0}})  # (no air: the tether law alone)
    m = FormationModel(prob, M)
    t = prob.tether
    l0 = t.arm_length_m / (M + 1)
    k = t.E_pa * t.area_m2 / l0
    x = m.formation_state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0, 1, 0])
    pos = x[m.slices["node_pos"]].reshape(m.nodes, 3)
    # stretch the outermost element of arm 0 by δ = 5 cm (move robot 0 outwards), shrink arm 1's chord
    delta = 0.05  # 50 smoothing lengths: the softplus error k s e^(-50) is negligible
    r = pos[0] - (pos[m.interior_node(0, M)] if M else pos[m.hub])
    rhat = r / np.linalg.norm(r)
    pos[0] += delta * rhat
    inner = pos[m.hub] if M == 0 else pos[m.interior_node(1, M)]
    pos[1] = inner + (pos[1] - inner) * (1 - 0.02)  # 2 % slack
    x[m.slices["node_pos"]] = pos.ravel()
    T = np.array(m.tension(x)).ravel()
    outer0 = (M + 1) * 0 + M  # elements are listed arm by arm, hub outwards
    np.testing.assert_allclose(T[outer0], k * delta, rtol=1e-9)
    slack = 0.02 * l0  # documented residue of the softplus: k s e^(-slack/s)
    assert 0 < T[(M + 1) * 1 + M] <= 1.01 * k * m.smoothing_m * np.exp(-slack / m.smoothing_m)
    xdot = np.array(m.f(x, np.zeros(m.nu), m.params(0.0))).ravel()
    acc0 = xdot[m.slices["robot_vel"]][:3]
    np.testing.assert_allclose(acc0 * m.node_mass_kg[0], -k * delta * rhat, rtol=1e-9)
    # masses: half of each element to each end (ρ A l0), robots add robots.mass_kg
    m_e = t.rho_kg_m3 * t.area_m2 * l0
    np.testing.assert_allclose(m.node_mass_kg[0], prob.robots.mass_kg + m_e / 2)
    np.testing.assert_allclose(m.node_mass_kg[m.hub], 4 * m_e / 2)
    # damping of eq. 3
    assert m.elements[0].damping_n_s_m == pytest.approx(2 * t.xi * np.sqrt(m_e * k))


def test_quasi_static_arm_tension_pulls_each_robot_towards_the_centroid():
    """Quasi-static arms with the tension parameter p[1] = T: each robot's acceleration gains
    −T û_i / m_i (û_i from the robots' centroid to robot i); with all chords equal the pulls cancel
    (Σ m_i Δa_i = 0); T = 0 (the default params()) leaves the dynamics unchanged."""
    prob = load_problem({})
    m = FormationModel(prob, quasi_static=True)
    R = m.robots
    x = m.formation_state([1.0, -50.0, 2.0], [0.0, 3.0, 0.0], [0, 1, 0])
    u = np.zeros(m.nu)
    T = 0.3
    p0 = m.params()
    assert p0[P_TENSION] == 0.0
    f0 = np.array(m.f(x, u, p0)).ravel()
    f1 = np.array(m.f(x, u, m.params(arm_tension_n=T))).ravel()
    pos = x[m.slices["robot_pos"]].reshape(R, 3)
    uhat = (pos - pos.mean(axis=0)) / np.linalg.norm(pos - pos.mean(axis=0), axis=1, keepdims=True)
    da = (f1 - f0)[m.slices["robot_vel"]].reshape(R, 3)
    np.testing.assert_allclose(da, -T * uhat / m.node_mass_kg[:R, None], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose((m.node_mass_kg[:R, None] * da).sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(np.delete(f1 - f0, np.r_[m.slices["robot_vel"]]), 0.0)


def _qmul(a, b):
    """Hamilton product, scalar first (written out here, independent of the package)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _closed_form_isotropic(q0, w, n, t):
    """A body of isotropic inertia keeps its inertial rate ``w`` (body axes); the LVLH frame turns
    at ``n`` about ``z`` under it: ``q(t) = q_z(−n t) ⊗ q0 ⊗ exp(w t / 2)``."""
    a = np.linalg.norm(w) * t
    spin = np.r_[np.cos(a / 2), np.sin(a / 2) * np.asarray(w) / np.linalg.norm(w)]
    turn = np.array([np.cos(n * t / 2), 0.0, 0.0, -np.sin(n * t / 2)])
    return _qmul(turn, _qmul(q0, spin))


def _kernel_equations_reference(q0, w_rel0, inertia, n, T):
    """Independent reference: scipy's DOP853 on the simulator's equations as it writes them in the
    LVLH frame (``sim.kernels.advance``: ``I ω̇ = −ω × I ω``, ``q̇ = ½ q ⊗ (0, ω − Rᵀ n ẑ)``, ``ω``
    inertial in body axes, ``ω(0) = ω_rel(0) + Rᵀ n ẑ`` as ``sim.state.initial_state``)."""
    from scipy.integrate import solve_ivp

    def rz(q):  # Rᵀ ẑ, the last row of the rotation matrix
        w, x, y, z = q
        return np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])

    Ji = np.linalg.inv(inertia)

    def rhs(_t, y):
        q, w = y[:4], y[4:]
        return np.r_[0.5 * _qmul(q, np.r_[0.0, w - n * rz(q)]), -Ji @ np.cross(w, inertia @ w)]

    q0 = np.asarray(q0, float) / np.linalg.norm(q0)
    sol = solve_ivp(rhs, (0.0, T), np.r_[q0, np.asarray(w_rel0) + n * rz(q0)], method="DOP853",
                    rtol=1e-12, atol=1e-14)
    q = sol.y[:4, -1]
    return q / np.linalg.norm(q), sol.y[4:, -1]


def _angle_deg(q1, q2):
    """Rotation angle (degrees) between two attitudes, accurate near zero (atan2, not arccos)."""
    d = _qmul(np.r_[q1[0], -np.asarray(q1[1:])], q2)
    return float(np.degrees(2 * np.arctan2(np.linalg.norm(d[1:]), abs(d[0]))))


def test_lti_step_is_rk4_of_f_and_the_attitude_is_exact():
    """Without tether dynamics ``step`` is RK4 written as matrices: with
    the arms slack (p[1] = 0) it equals ``substeps`` classical RK4 steps of ``f`` for the robots
    and the target's HCW motion to roundoff, and the attitude of the target (a cube: isotropic, its
    inertial rate constant) is the closed form of the torque-free body in the turning LVLH frame,
    q_z(−n t) ⊗ q0 ⊗ exp(ω t / 2), also for a fast spin."""
    prob = load_problem({"target": {"angular_velocity_deg_s": [20.0, -10.0, 5.0]}, "aero": {"density_kg_m3": 0.0}})  # (no air: the held drag is not RK4 of f)
    n = prob.orbit.mean_motion_rad_s
    for sub in (1, 3):
        m = FormationModel(prob, quasi_static=True, substeps=sub)
        assert m.target_isotropic
        q0 = np.array([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
        w = inertial_rate(q0, prob.target.angular_velocity_rad_s, n)
        x = m.formation_state([30.0, -400.0, 7.0], [0.2, 4.0, -0.1], [0, 1, 0], [1.0, 2.0, 3.0], [0.01, 0.0, -0.02],
                              q0, w)
        u = np.random.default_rng(1).normal(size=m.nu) * 0.3
        p = m.params()
        h = 6.0 / sub
        y = x.copy()
        for _ in range(sub):
            f = lambda z: np.array(m.f(z, u, p)).ravel()  # noqa: E731
            k1 = f(y); k2 = f(y + h / 2 * k1); k3 = f(y + h / 2 * k2); k4 = f(y + h * k3)  # noqa: E702
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = np.array(m.step(x, u, p, 6.0)).ravel()
        q = m.slices["target_quat"]
        rest = np.ones(m.nx, bool)
        rest[q] = False
        np.testing.assert_allclose(got[rest], y[rest], rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(got[m.slices["target_omega"]], w)  # (isotropic: ω constant)
        np.testing.assert_allclose(got[q], _closed_form_isotropic(q0, w, n, 6.0), atol=1e-13)
        assert np.abs(y[q] - got[q]).max() > 1e-8  # (RK4 of the attitude would not be exact)


def test_torque_free_attitude_is_the_closed_form_for_an_isotropic_body_and_the_simulators_equations():
    """``orbit.torque_free_attitude`` from the problem's convention (q0 body -> LVLH, the rate
    relative to LVLH at t = 0): for an isotropic inertia the closed form q_z(−n t) ⊗ q0 ⊗
    exp(ω t / 2) at every time of a 600 s LEO arc (any order of the times), the inertial rate
    constant; for an anisotropic one (the 2 × 1 × 0.5 m box) the simulator's equations in the
    LVLH frame, integrated independently (DOP853), after 600 s: its split (the body's motion in
    inertial space, the frame's turn exactly) is the same motion. The LVLH frame's turn matters:
    a rate held constant relative to LVLH ends tens of degrees off (n T = 38° of turn)."""
    prob = load_problem({"target": {"angular_velocity_deg_s": [1.0, 0.5, 0.2]}})
    n = prob.orbit.mean_motion_rad_s
    q0 = np.array([0.8, -0.2, 0.5, 0.26]) / np.linalg.norm([0.8, -0.2, 0.5, 0.26])
    w_rel = prob.target.angular_velocity_rad_s
    w = inertial_rate(q0, w_rel, n)
    np.testing.assert_allclose(relative_rate(q0, w, n), w_rel, atol=1e-18)
    t = np.array([600.0, 0.0, 17.5, 300.0, 600.0])
    qs, ws = torque_free_attitude(q0, w_rel, 7.3 * np.eye(3), n, t)
    assert qs.shape == (5, 4) and ws.shape == (5, 3)
    for k, tk in enumerate(t):
        np.testing.assert_allclose(qs[k], _closed_form_isotropic(q0, w, n, tk), atol=1e-14)
        np.testing.assert_allclose(ws[k], w, atol=0)
    q_ref, w_ref = _kernel_equations_reference(q0, w_rel, np.eye(3), n, 600.0)
    assert _angle_deg(qs[0], q_ref) < 1e-7
    half = np.linalg.norm(w_rel) * 300.0  # the rate held constant relative to LVLH instead: 27° off here
    held = _qmul(q0, np.r_[np.cos(half), np.sin(half) * w_rel / np.linalg.norm(w_rel)])
    assert _angle_deg(held, qs[0]) > 20.0
    # anisotropic: Euler's equations
    box = load_problem({"target": {"size_m": [2.0, 1.0, 0.5]}})
    J = target_inertia(box)
    assert np.trace(J) == pytest.approx(3.0) and not np.allclose(J, np.eye(3))
    qa, wa = torque_free_attitude(q0, w_rel, J, n, 600.0)
    qa_ref, wa_ref = _kernel_equations_reference(q0, w_rel, box.target.polyhedron.inertia(box.target.mass_kg), n, 600.0)
    assert _angle_deg(qa, qa_ref) < 1e-7
    np.testing.assert_allclose(wa, wa_ref, rtol=0, atol=1e-12)
    assert np.linalg.norm(wa - inertial_rate(q0, w_rel, n)) > 1e-3 * np.linalg.norm(w_rel)  # (ω does move)


def test_anisotropic_target_rotation_in_the_step_follows_eulers_equations():
    """An anisotropic target (a 2 × 1 × 0.5 m box): the model's attitude and inertial rate follow
    Euler's equations — ``f`` is ``orbit.attitude_rates`` at the model's inertia, and the step's
    RK4 substeps (``attitude_substeps``) with the frame's turn exact match the torque-free motion
    over 100 steps of 6 s to 1e-5 degrees (RK4 of 1.5 s substeps: 1.1e-6° measured)."""
    prob = load_problem({"tether": {"topology": "none", "nodes": 1}, "robots": {"count": 1},
                         "target": {"size_m": [2.0, 1.0, 0.5], "angular_velocity_deg_s": [1.0, 0.5, 0.2]}})
    n = prob.orbit.mean_motion_rad_s
    m = FormationModel(prob, attitude_substeps=4)
    assert not m.target_isotropic and m.attitude_substeps == 4
    assert FormationModel(load_problem({}), attitude_substeps=4).attitude_substeps == 1  # (a cube needs none)
    q0 = np.asarray(prob.target.attitude_quat, float)
    w_rel = prob.target.angular_velocity_rad_s
    x = m.formation_state([0.0, -500.0, 0.0], [0.0, 0.0, 0.0], [0, 1, 0], target_quat=q0,
                          target_omega=inertial_rate(q0, w_rel, n))
    xdot = np.array(m.f(x, np.zeros(m.nu), m.params())).ravel()
    J = m.target_inertia
    w0 = x[m.slices["target_omega"]]
    np.testing.assert_allclose(xdot[m.slices["target_omega"]], -np.linalg.solve(J, np.cross(w0, J @ w0)), atol=1e-18)
    np.testing.assert_allclose(xdot[m.slices["target_quat"]], 0.5 * _qmul(q0, np.r_[0.0, w_rel]), atol=1e-18)
    step = m.step.mapaccum(100)
    X = np.array(step(x, np.zeros((m.nu, 100)), np.tile(m.params(), (100, 1)).T, 6.0)).T
    qt, wt = torque_free_attitude(q0, w_rel, J, n, 6.0 * np.arange(1, 101))
    err = max(_angle_deg(a, b) for a, b in zip(X[:, m.slices["target_quat"]], qt))
    assert err < 1e-5
    np.testing.assert_allclose(X[:, m.slices["target_omega"]], wt, atol=1e-9)  # (5e-8 of |ω|)


def _radau_step(m, x, u, p, dt):
    """Solve the model's Radau IIA collocation equations for one step (Newton, casadi.rootfinder)."""
    nc = m.nx * (m.radau_stages - 1)
    z = ca.SX.sym("z", nc + m.nx)
    res = m.collocation(x, z[:nc], z[nc:], u, p, dt)
    rf = ca.rootfinder("rf", "newton", ca.Function("r", [z], [res]), {"abstol": 1e-10, "max_iter": 100})
    guess = np.tile(x, m.radau_stages)
    return np.array(rf(guess)).ravel()[nc:]


@pytest.mark.parametrize("M", [0, 1])
def test_radau_step_of_the_reduced_tether_conserves_momentum_and_dissipates(M):
    """The dynamic tether's implicit step (Radau IIA, 2 stages) in free space, from a formation
    whose arms are stretched 1 mm and moving apart: internal forces only, so the total momentum
    Σ m_i v_i is conserved exactly (the scheme is linear in f) for any step — here 0.5 s, ~1500
    times the hub's axial period — and the mechanical energy (kinetic + k δ²/2 of the
    elements) does not grow: the L-stable step damps the stiff modes instead of exploding, as
    explicit RK4 does at this step."""
    prob = load_problem({"orbit": {"dynamics": "free"}, "aero": {"density_kg_m3": 0.0}})  # (no air: internal forces only)
    m = FormationModel(prob, M, smoothing_m=1e-6)
    x = m.formation_state([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0, 1, 0])
    pos = x[m.slices["node_pos"]].reshape(m.nodes, 3)
    vel = x[m.slices["node_vel"]].reshape(m.nodes, 3)
    hub = pos[m.hub].copy()
    pos[:] = hub + (pos - hub) * (1 + 1e-3 / m.arm_length_m)
    vel[: m.robots] += 0.01 * (pos[: m.robots] - hub)  # arms opening
    x[m.slices["node_pos"]] = pos.ravel()
    x[m.slices["node_vel"]] = vel.ravel()
    mass = m.node_mass_kg[:, None]
    u = np.zeros(m.nu)
    p = m.params(0.0)

    def energy(y):
        v = y[m.slices["node_vel"]].reshape(m.nodes, 3)
        d = np.array(m.stretch(y)).ravel()
        k = np.array([e.stiffness_n_m for e in m.elements])
        return 0.5 * float((mass * v * v).sum()) + 0.5 * float((k * np.maximum(d, 0) ** 2).sum())

    y = x
    e0, mom0 = energy(x), (mass * vel).sum(axis=0)
    for _ in range(4):
        y = _radau_step(m, y, u, p, 0.5)
        v = y[m.slices["node_vel"]].reshape(m.nodes, 3)
        np.testing.assert_allclose((mass * v).sum(axis=0), mom0, rtol=0, atol=1e-9)
        assert energy(y) <= e0 * (1 + 1e-9)
    assert np.all(np.isfinite(y))
    rk4 = FormationModel(prob, M, smoothing_m=1e-6, substeps=1).step
    rk = x
    for _ in range(4):  # the same four steps with explicit RK4
        rk = np.array(rk4(rk, u, p, 0.5)).ravel()
    assert not np.all(np.isfinite(rk)) or energy(rk) > 1e3 * e0


def test_compliance_form_is_the_simulators_kelvin_voigt_law_and_the_smoothed_law_when_slack():
    """Compliance form of the reduced tether (``tether_form = "compliant"``): each element's
    tension is a state, and its collocation row is the material law in metres. Taut (p[1] > 0,
    the taut phase) the row vanishes exactly at the simulator's Kelvin-Voigt tension
    ``T = k δ + d δ̇`` (paper eqs. 1-3, as ``sim.kernels.kelvin_voigt_tension``; written out here:
    importing the compiled simulator costs the fast suite ~20 s) for a stretched
    element opening at a rate; slack (p[1] = 0) at the force form's smoothed tension; and the
    forces on the nodes are those of the force form at the same tension."""
    def kelvin_voigt_tension(k, d, length, rest, rate):  # the simulator's law (sim.kernels, same name)
        t = k * (length - rest) + d * rate
        return t if (length > rest) and t > 0.0 else 0.0

    prob = load_problem({})
    M = 1
    force = FormationModel(prob, M)
    comp = FormationModel(prob, M, tether_form="compliant")
    assert comp.nx == force.nx + len(comp.elements)
    xf = force.formation_state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0, 1, 0])
    pos = xf[force.slices["node_pos"]].reshape(force.nodes, 3)
    vel = xf[force.slices["node_vel"]].reshape(force.nodes, 3)
    hub = pos[force.hub].copy()
    pos[:] = hub + (pos - hub) * (1 + 2e-5)  # every element stretched by 2e-5 of its length (~0.4 N)
    vel[:] = 0.05 * (pos - hub)  # and opening (d δ̇ ~ 0.14 N)
    xf[force.slices["node_pos"]] = pos.ravel()
    xf[force.slices["node_vel"]] = vel.ravel()
    k = np.array([e.stiffness_n_m for e in comp.elements])
    d = np.array([e.damping_n_s_m for e in comp.elements])
    sim = []
    for e in comp.elements:
        r = pos[e.j] - pos[e.i]
        ell = np.linalg.norm(r)
        sim.append(kelvin_voigt_tension(e.stiffness_n_m, e.damping_n_s_m, ell, e.rest_length_m,
                                        float((vel[e.j] - vel[e.i]) @ r / ell)))
    sim = np.array(sim)
    assert np.all(sim > 1.2 * k * 2e-5 * comp.elements[0].rest_length_m)  # (the damping counts)
    xc = np.concatenate([xf, sim])
    taut = comp.params(0.0, arm_tension_n=0.1)
    # (to the smoothed norm sqrt(|r|² + ε²): a length error ε²/2ℓ, i.e. k ε²/(2ℓT) relative in the tension)
    eps_rel = k * comp.norm_eps_m ** 2 / (2 * comp.elements[0].rest_length_m) / sim
    np.testing.assert_allclose(np.array(comp.compliance(xc, taut)).ravel() * k / sim, 0.0, atol=1.01 * eps_rel.max())
    # slack law: the force form's smoothed tension makes the row vanish
    xs = xf.copy()
    pos2 = pos.copy()
    pos2[:] = hub + (pos - hub) * (1 - 2e-4)  # 0.4 mm short per element: slack, in the softplus tail
    xs[force.slices["node_pos"]] = pos2.ravel()
    Tf = np.array(force.tension(xs)).ravel()
    xcs = np.concatenate([xs, Tf])
    np.testing.assert_allclose(np.array(comp.compliance(xcs, comp.params(0.0))).ravel() * k,
                               0.0, atol=1e-9 * k.max() * comp.smoothing_m)
    # same tension, same forces
    af = np.array(force.f(xs, np.zeros(force.nu), force.params(0.0))).ravel()
    ac = np.array(comp.f(xcs, np.zeros(comp.nu), comp.params(0.0))).ravel()
    np.testing.assert_allclose(ac[:force.nx], af, rtol=1e-12, atol=1e-12 * np.abs(af).max())
    assert np.all(ac[force.nx:] == 0)
