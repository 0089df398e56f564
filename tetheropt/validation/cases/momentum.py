"""Conservation of linear and angular momentum through a capture with contact and friction."""

from __future__ import annotations

import numpy as np

from ...orbit import quat_matrix
from ...problem import Problem
from ..check import Check, contact_note, make_check
from ..problems import capture_problem, simulator


def _momenta(traj, problem: Problem):
    """Linear and angular momentum (about the LVLH origin) of nodes + target, and their scales."""
    from ...sim.model import compile_model

    m = traj.node_mass
    M = problem.target.mass_kg
    I_b = compile_model(problem, check_dt=False).inertia
    p_nodes = m[None, :, None] * traj.node_vel  # (T, N, 3)
    p_t = M * traj.target_vel
    P = p_nodes.sum(1) + p_t
    R = quat_matrix(traj.target_quat)
    spin = np.einsum("tij,jk,tk->ti", R, I_b, traj.target_omega)  # free dynamics: ω_rel = ω
    l_nodes = np.cross(traj.node_pos, p_nodes)
    l_t = np.cross(traj.target_pos, p_t)
    L = l_nodes.sum(1) + l_t + spin
    if traj.robot_omega.size:  # robots that turn: solid spheres, I = ⅖ m r²
        r = problem.robots
        L = L + 0.4 * r.mass_kg * r.radius_m**2 * traj.robot_omega.sum(1)
    p_scale = (np.linalg.norm(p_nodes, axis=2).sum(1) + np.linalg.norm(p_t, axis=1)).max()
    l_scale = (np.linalg.norm(l_nodes, axis=2).sum(1) + np.linalg.norm(l_t, axis=1)
               + np.linalg.norm(spin, axis=1)).max()
    return P, L, p_scale, l_scale


_MOMENTUM_CACHE: dict = {}


def clear_cache() -> None:
    """Forget the capture run the momentum cases share."""
    _MOMENTUM_CACHE.clear()


def _momentum_run():
    if "traj" not in _MOMENTUM_CACHE:
        p = capture_problem(**{"robots.attitude": "free"})  # a closed system: robots turn under friction
        traj = simulator(p).run()
        _MOMENTUM_CACHE["traj"], _MOMENTUM_CACHE["problem"] = traj, p
    return _MOMENTUM_CACHE["traj"], _MOMENTUM_CACHE["problem"]


def check_momentum_linear() -> Check:
    """Σ m v (nodes + target) is constant through a capture with contact and friction."""
    traj, p = _momentum_run()
    P, _, scale, _ = _momenta(traj, p)
    drift = float(np.linalg.norm(P - P[0], axis=1).max() / scale)
    return make_check("momentum_linear",
                      "linear momentum Σm v of nodes + target conserved (free space, no drag/thrust; contact,"
                      " friction, tether damping on): max |P(t) − P(0)| / max Σ|m v|",
                      drift, 0.0, 1e-9, "rel", contact_note(traj))


def _angular_case(name: str, traj, p: Problem, what: str) -> Check:
    _, L, _, scale = _momenta(traj, p)
    drift = float(np.linalg.norm(L - L[0], axis=1).max() / scale)
    from ...sim.model import compile_model

    I_b = compile_model(p, check_dt=False).inertia
    w = float(np.linalg.norm(traj.target_omega, axis=1).max())
    spin = float(np.linalg.norm(np.einsum("ij,tj->ti", I_b, traj.target_omega), axis=1).max())
    h, T = p.sim.dt_s, float(traj.t[-1])
    tol = h * T * w * w * spin / scale  # explicit Euler on Euler's equations: O(h) error h T ω² |Iω|
    return make_check(name,
                      "angular momentum Σ r×m v + R I ω of nodes + target about the LVLH origin conserved"
                      f" ({what}): max |L(t) − L(0)| / max Σ|L_i|",
                      drift, 0.0, tol, "rel",
                      f"{contact_note(traj)}; tolerance h T ω² |Iω| / scale (explicit rotation step),"
                      f" h = {h:g} s, ω_max = {w:.3g} rad/s")


def check_momentum_angular() -> Check:
    """Σ r × m v + R I ω (nodes + target, about the LVLH origin) is constant through the capture."""
    traj, p = _momentum_run()
    return _angular_case("momentum_angular", traj, p, "same capture, friction on")


def check_momentum_angular_frictionless() -> Check:
    """The same capture with friction off: only normal contact, tether and target rotation."""
    p = capture_problem(**{"friction.static": 0.0, "friction.dynamic": 0.0, "robots.attitude": "free"})
    traj = simulator(p).run()
    return _angular_case("momentum_angular_frictionless", traj, p, "same capture, friction off")
