"""One definition of each equation (:mod:`tetheropt.orbit`) and the versions that cannot call it.

The HCW acceleration (``orbit.hcw_acceleration``) and the attitude matrix
(``orbit.quat_matrix_entries`` / ``orbit.quat_matrix``) are written once, component by component,
for numpy and CasADi. The simulator's numba kernels keep their own inlined copies (a call into
Python code is not possible there); these tests hold those copies, and the CasADi model built on
the definitions, to the same numbers.
"""

import casadi as ca
import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.orbit import hcw_acceleration, hcw_matrices, hcw_stm, quat_matrix, quat_matrix_entries

N_LEO = 1.1e-3  # rad/s, about a 500 km orbit's mean motion


def _unit_quaternions(count: int, seed: int = 3) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(count, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# ------------------------------------------------------------------- the definitions themselves


def test_hcw_acceleration_is_the_matrix_law_and_solves_the_closed_form():
    """``hcw_acceleration`` is the lower half of ``hcw_matrices``' A, and the closed-form state
    transition ``hcw_stm`` satisfies ẋ = A x with it (central difference in time)."""
    rng = np.random.default_rng(1)
    r, v = rng.normal(size=(2, 3)) * [[100.0], [0.1]]
    A, _ = hcw_matrices(N_LEO)
    np.testing.assert_allclose(hcw_acceleration(r, v, N_LEO), A[3:6] @ np.r_[r, v], rtol=1e-14, atol=1e-20)
    x0, t, dt = np.r_[r, v], 1234.0, 1e-2
    xdot = (hcw_stm(N_LEO, t + dt) @ x0 - hcw_stm(N_LEO, t - dt) @ x0) / (2 * dt)
    x = hcw_stm(N_LEO, t) @ x0
    np.testing.assert_allclose(xdot[3:6], hcw_acceleration(x[0:3], x[3:6], N_LEO), rtol=1e-6, atol=1e-12)


def test_quat_matrix_is_a_rotation_and_takes_any_leading_shape():
    """``quat_matrix`` of unit quaternions is orthogonal with determinant 1, equal to the
    entries of ``quat_matrix_entries`` and to the rotation of a vector by q ⊗ (0, v) ⊗ q*."""
    q = _unit_quaternions(50)
    R = quat_matrix(q)
    assert R.shape == (50, 3, 3)
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_array_equal(quat_matrix(q[7]), R[7])
    np.testing.assert_array_equal(quat_matrix(q.reshape(5, 10, 4)), R.reshape(5, 10, 3, 3))
    np.testing.assert_array_equal(np.array(quat_matrix_entries(q[7])), R[7])

    def mul(a, b):
        return np.r_[a[0] * b[0] - a[1:] @ b[1:], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])]

    v = np.array([0.3, -1.2, 0.7])
    for k in range(5):
        conj = q[k] * [1, -1, -1, -1]
        np.testing.assert_allclose(mul(mul(q[k], np.r_[0.0, v]), conj)[1:], R[k] @ v, atol=1e-14)


# ------------------------------------------------------------------- the numba kernels' copies


def test_kernels_quat_to_matrix_is_quat_matrix():
    """The kernels' ``quat_to_matrix`` (its own inlined copy) gives ``orbit.quat_matrix``."""
    from tetheropt.sim import kernels as K

    out = np.empty((3, 3))
    for q in _unit_quaternions(40):
        K.quat_to_matrix(q, out)
        np.testing.assert_allclose(out, quat_matrix(q), rtol=0, atol=1e-15)


def _one_step(n_steps: int = 1, target: bool = True):
    """A lone robot and the target (a box 300 m away, or none; no tether, no air, no contact) under
    HCW, each moving, advanced by ``n_steps`` raw substeps (0.05 s with the box, within its
    contact's stable step; 1 s without). Returns (n, h, before, after) with the robot's and,
    with the box, the target's (r, v)."""
    from tetheropt.sim import Simulator

    p = load_problem({}, {"orbit.dynamics": "hcw", "tether.topology": "none", "tether.nodes": 1,
                          "robots.count": 1, "aero.density_kg_m3": 0.0,
                          "target.shape": "box" if target else "none", "sim.dt_s": 0.05 if target else 1.0,
                          "sim.output_rate_hz": 0.01, "sim.control_rate_hz": 0.01})
    sim = Simulator(p)
    s = sim.state
    s.pos[0], s.vel[0] = [10.0, -50.0, 5.0], [0.01, -0.02, 0.005]
    s.target_pos[:], s.target_vel[:] = [-40.0, 300.0, -20.0], [0.03, 0.01, -0.02]
    s.thrust[:] = 0.0
    before = [(s.pos[0].copy(), s.vel[0].copy()), (s.target_pos.copy(), s.target_vel.copy())][:1 + target]
    assert sim.advance(n_steps) >= 0.0
    after = [(s.pos[0].copy(), s.vel[0].copy()), (s.target_pos.copy(), s.target_vel.copy())][:1 + target]
    return p.orbit.mean_motion_rad_s, p.sim.dt_s, before, after


def test_kernels_hcw_step_applies_hcw_acceleration():
    """One semi-implicit Euler substep of free drift (robot node and target): v⁺ = v + h a(r, v)
    with a = ``orbit.hcw_acceleration``, then r⁺ = r + h v⁺."""
    n, h, before, after = _one_step()
    assert n > 0.0 and len(before) == 2
    for (r0, v0), (r1, v1) in zip(before, after):
        a = np.array(hcw_acceleration(r0, v0, n))
        np.testing.assert_allclose((v1 - v0) / h, a, rtol=1e-9, atol=1e-16)
        np.testing.assert_allclose(r1, r0 + h * v1, rtol=1e-15, atol=1e-12)


def test_kernels_free_drift_follows_the_closed_form():
    """A lone robot's free drift over a tenth of an orbit at h = 1 s stays within the
    integrator's O(h) error of the closed-form ``orbit.hcw_stm``."""
    steps = 570
    n, h, before, after = _one_step(steps, target=False)
    (r0, v0), (r1, _) = before[0], after[0]
    ref = hcw_stm(n, steps * h) @ np.r_[r0, v0]
    assert np.linalg.norm(r1 - ref[0:3]) < 2 * n * h * np.linalg.norm(ref[3:6]) * steps * h


# ------------------------------------------------------------------- the CasADi model


@pytest.mark.parametrize("quasi_static", [False, True])
def test_symbolic_model_hcw_is_hcw_acceleration(quasi_static):
    """The formation model's f (no thrust, no tether force, no air) gives every node and the target the
    acceleration ``orbit.hcw_acceleration`` evaluates in numpy, to round-off."""
    from tetheropt.symbolic import FormationModel

    prob = load_problem({}, {"orbit.dynamics": "hcw", "aero.density_kg_m3": 0.0})  # (no air, as the kernels' tests)
    m = FormationModel(prob, quasi_static=quasi_static)
    rng = np.random.default_rng(5)
    x = m.formation_state([10.0, -300.0, 5.0], [0.1, 0.2, -0.3], [0, 1, 0], target_pos=[1.0, 2.0, -3.0],
                          target_vel=[0.01, -0.02, 0.03])
    pos = slice(0, 3 * m.nodes)
    vel = slice(3 * m.nodes, 6 * m.nodes)
    x[pos] += rng.normal(size=3 * m.nodes)
    x[vel] += rng.normal(size=3 * m.nodes) * 0.1
    p = np.zeros(m.np)
    p[0] = N_LEO
    xdot = np.array(m.f_ext(x, np.zeros(m.nu), p, np.zeros(3 * m.nodes))).ravel()
    r, v = x[pos].reshape(-1, 3).T, x[vel].reshape(-1, 3).T
    np.testing.assert_allclose(xdot[vel].reshape(-1, 3).T, np.array(hcw_acceleration(r, v, N_LEO)),
                               rtol=1e-13, atol=1e-18)
    it = m.slices["target_pos"].start
    tr, tv = x[it:it + 3], x[it + 3:it + 6]
    np.testing.assert_allclose(xdot[it + 3:it + 6], hcw_acceleration(tr, tv, N_LEO), rtol=1e-13, atol=1e-18)


def test_symbolic_hcw_symbols_and_numbers_agree():
    """``hcw_acceleration`` of CasADi symbols, evaluated, equals its numpy evaluation."""
    r, v, n = ca.SX.sym("r", 3), ca.SX.sym("v", 3), ca.SX.sym("n")
    F = ca.Function("a", [r, v, n], [ca.vertcat(*hcw_acceleration(r, v, n))])
    rv = np.random.default_rng(2).normal(size=(2, 3))
    np.testing.assert_array_equal(np.array(F(rv[0], rv[1], N_LEO)).ravel(), hcw_acceleration(rv[0], rv[1], N_LEO))
    q = ca.SX.sym("q", 4)
    G = ca.Function("R", [q], [ca.vertcat(*[ca.horzcat(*row) for row in quat_matrix_entries(q)])])
    qq = _unit_quaternions(1)[0]
    np.testing.assert_allclose(np.array(G(qq)), quat_matrix(qq), rtol=0, atol=1e-16)
