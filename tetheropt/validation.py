"""Verification of the simulator against physical laws with known answers (``tetheropt validate``).

Each case builds a small problem, runs the simulator and compares one measured number with the
reference it must reproduce (a conservation law, a closed-form solution, the contact law's own
prediction), within a tolerance derived from the integrator's known error where one applies.
``run_checks()`` runs them; ``format_checks()`` prints the table the CLI shows. The tests assert
``passed`` on the same :class:`Check` objects, so the numbers a user sees are the tested ones.

Cases (name: law — reference):

- ``momentum_linear``, ``momentum_angular``: Σ m v and Σ r × m v + R I ω of nodes + target are
  conserved through a capture with contact and friction (free dynamics, no drag, no thrust).
- ``energy_conservative``: with every damping off, total mechanical energy is conserved to the
  O(h) fluctuation of symplectic Euler, ½ h ω_max.
- ``energy_audit``: with damping, drag, HCW and grips on (paper-like case) the audit closes:
  ΔE = work in − dissipated.
- ``slack_time``, ``slack_time_damped``: a released pre-stretched two-mass line goes slack after a
  quarter period π/2 √(μ/k) (undamped) / at the zero of k s + d ṡ of the damped oscillator.
- ``tension_wave``: a velocity step at one end of a long line reaches a distant element after
  x / √(E/ρ) (the lumped chain's long-wave speed l0 √(k/m) = √(E/ρ)).
- ``hcw_drift``: a lone robot drifts as the closed-form HCW state-transition matrix says.
- ``restitution_*``: a sphere bouncing off a (very heavy) face rebounds with the restitution each
  damping law predicts.
- ``sliding_friction``: a robot pressed onto a face by a force F and sliding decelerates at μ_d F/m.
- ``compression_force_free``: a line shorter than its rest length carries no force.
- ``grip_follow``, ``grip_release``: a gripper closes on a slow touch, rides the tumbling target's
  surface point, and lets go once its load exceeds ``robots.grip_strength_n`` (not before).
- ``reel_momentum_mass``: a drifting line reeled in (nodes taken onto the reel) keeps Σ m v to
  round-off, and the robots' body masses with their stowed nodes add up to the node masses exactly.
- ``reel_audit``: reeling in against the robots' pull, the audit closes with the motor's work
  booked (residual ≤ 1e-3 of it, O(h)).
- ``reel_clutch``: a slipping clutch never lets the tension exceed ``reels.clutch_tension_n``; its
  heat is ∫T dl over the length paid out.
- ``reel_stall``: a motor reeling in against a pull above ``reels.max_tension_n`` holds the arm,
  and reels in at the commanded rate once the pull is below.
- ``reel_split_merge_stable``: reel-in to ``reels.min_length_m`` and pay-out of the whole stored
  length end at those lengths exactly, with one node taken in or let out per nominal element,
  stable and audited at the shipped problems' step.
- ``reel_restart``: ``sim.restart`` from a sample of a reeling run repeats the run's next samples.
- ``dt_bound``: an unstable ``sim.dt_s`` is refused; the bound equals 2(√(1+ζ²) − ζ)/ω of the
  two-mass line, and it is the true stability limit of the integrator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from .errors import ProblemError, TetheroptError
from .orbit import hcw_stm
from .problem import Problem, load_problem

__all__ = ["Check", "CHECKS", "KNOWN_FAILURES", "run_checks", "format_checks"]


@dataclass(frozen=True)
class Check:
    """One verification: ``passed`` iff |measured − expected| ≤ tolerance (same unit)."""

    name: str
    law: str  # the physical law checked and its reference, in words
    measured: float
    expected: float
    tolerance: float
    unit: str
    passed: bool
    note: str = ""  # extra numbers worth reading (reference values, other errors)

    @property
    def error(self) -> float:
        return abs(self.measured - self.expected)


def _check(name, law, measured, expected, tolerance, unit, note="", extra_ok=True) -> Check:
    measured, expected, tolerance = float(measured), float(expected), float(tolerance)
    ok = bool(math.isfinite(measured) and abs(measured - expected) <= tolerance and extra_ok)
    return Check(name, law, measured, expected, tolerance, unit, ok, note)


# --------------------------------------------------------------------------- problem helpers

# Deep space, no air, nothing moving unless a case says so: the laws below hold exactly there.
_BASE = {
    "name": "validation",
    "orbit": {"dynamics": "free"},
    "aero": {"density_kg_m3": 0.0},
    "target": {"shape": "none"},
    "initial": {"position_m": [0.0, 0.0, 0.0], "velocity_m_s": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
    "robots": {"grip": False},
    "sim": {"output_rate_hz": 1000.0, "control_rate_hz": 100.0},
}


def _problem(overrides: dict) -> Problem:
    return load_problem(_BASE, overrides)


def _shipped(stem: str, overrides: dict) -> Problem:
    """The shipped problem ``problems/<stem>.toml`` with ``overrides`` (defaults where it is absent)."""
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "problems" / f"{stem}.toml"
    return load_problem(path if path.is_file() else {}, overrides)


def _sim(problem: Problem):
    from .sim.simulator import Simulator

    return Simulator(problem)


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(T, 4) scalar-first unit quaternions -> (T, 3, 3) body -> LVLH rotations."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


def _crossing(t: np.ndarray, f: np.ndarray, start: int = 0) -> float:
    """First time after index ``start`` where ``f`` changes sign (+ to ≤ 0), linearly interpolated."""
    for k in range(max(start, 1), len(f)):
        if f[k - 1] > 0.0 >= f[k]:
            return float(t[k - 1] + (t[k] - t[k - 1]) * f[k - 1] / (f[k - 1] - f[k]))
    return math.nan


# --------------------------------------------------------------------------- momentum

def _capture_problem(**extra) -> Problem:
    """A 5-node line swinging into a tumbling, non-cubic box (robots and tether both touch it)."""
    o = {
        "tether.topology": "line", "tether.nodes": 5, "tether.arm_length_m": 1.6, "robots.count": 2,
        "robots.radius_m": 0.1,
        "target.shape": "box", "target.size_m": [0.8, 0.6, 0.5], "target.mass_kg": 20.0,
        "target.angular_velocity_deg_s": [20.0, -15.0, 30.0],
        "initial.position_m": [0.2, -1.0, 0.05], "initial.velocity_m_s": [0.0, 2.0, 0.0],
        "initial.normal": [0.0, 1.0, 0.0],
        "contact.stiffness": 1e5, "contact.restitution": 0.5, "contact.damping_model": "calibrated",
        "sim.dt_s": 1e-5, "sim.duration_s": 1.0, "sim.output_rate_hz": 500.0,
    }
    o.update(extra)
    return _problem(o)


def _momenta(traj, problem: Problem):
    """Linear and angular momentum (about the LVLH origin) of nodes + target, and their scales."""
    from .sim.model import compile_model

    m = traj.node_mass
    M = problem.target.mass_kg
    I_b = compile_model(problem, check_dt=False).inertia
    p_nodes = m[None, :, None] * traj.node_vel  # (T, N, 3)
    p_t = M * traj.target_vel
    P = p_nodes.sum(1) + p_t
    R = _quat_matrices(traj.target_quat)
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


def _momentum_run():
    if "traj" not in _MOMENTUM_CACHE:
        p = _capture_problem(**{"robots.attitude": "free"})  # a closed system: robots turn under friction
        traj = _sim(p).run()
        _MOMENTUM_CACHE["traj"], _MOMENTUM_CACHE["problem"] = traj, p
    return _MOMENTUM_CACHE["traj"], _MOMENTUM_CACHE["problem"]


def _contact_note(traj) -> str:
    e = traj.energy
    return (f"{int(traj.contact_count.max())} contacts at once, peak normal force "
            f"{traj.peak_contact_force.max():.3g} N, friction dissipated {e['dissipated_friction'][-1]:.3g} J")


def check_momentum_linear() -> Check:
    """Σ m v (nodes + target) is constant through a capture with contact and friction."""
    traj, p = _momentum_run()
    P, _, scale, _ = _momenta(traj, p)
    drift = float(np.linalg.norm(P - P[0], axis=1).max() / scale)
    return _check("momentum_linear",
                  "linear momentum Σm v of nodes + target conserved (free space, no drag/thrust; contact,"
                  " friction, tether damping on): max |P(t) − P(0)| / max Σ|m v|",
                  drift, 0.0, 1e-9, "rel", _contact_note(traj))


def _angular_case(name: str, traj, p: Problem, what: str) -> Check:
    _, L, _, scale = _momenta(traj, p)
    drift = float(np.linalg.norm(L - L[0], axis=1).max() / scale)
    from .sim.model import compile_model

    I_b = compile_model(p, check_dt=False).inertia
    w = float(np.linalg.norm(traj.target_omega, axis=1).max())
    spin = float(np.linalg.norm(np.einsum("ij,tj->ti", I_b, traj.target_omega), axis=1).max())
    h, T = p.sim.dt_s, float(traj.t[-1])
    tol = h * T * w * w * spin / scale  # explicit Euler on Euler's equations: O(h) error h T ω² |Iω|
    return _check(name,
                  "angular momentum Σ r×m v + R I ω of nodes + target about the LVLH origin conserved"
                  f" ({what}): max |L(t) − L(0)| / max Σ|L_i|",
                  drift, 0.0, tol, "rel",
                  f"{_contact_note(traj)}; tolerance h T ω² |Iω| / scale (explicit rotation step),"
                  f" h = {h:g} s, ω_max = {w:.3g} rad/s")


def check_momentum_angular() -> Check:
    """Σ r × m v + R I ω (nodes + target, about the LVLH origin) is constant through the capture."""
    traj, p = _momentum_run()
    return _angular_case("momentum_angular", traj, p, "same capture, friction on")


def check_momentum_angular_frictionless() -> Check:
    """The same capture with friction off: only normal contact, tether and target rotation."""
    p = _capture_problem(**{"friction.static": 0.0, "friction.dynamic": 0.0, "robots.attitude": "free"})
    traj = _sim(p).run()
    return _angular_case("momentum_angular_frictionless", traj, p, "same capture, friction off")


# --------------------------------------------------------------------------- energy

def _conservative_drift(segments: bool, dt: float):
    p = _capture_problem(**{"tether.damping_ratio": 0.0, "friction.static": 0.0, "friction.dynamic": 0.0,
                            "contact.restitution": 1.0, "contact.damping_model": "lankarani-nikravesh",
                            "contact.segments": segments, "sim.dt_s": dt, "sim.duration_s": 0.6})
    sim = _sim(p)
    traj = sim.run()
    E = traj.total_energy()
    return float(np.abs(E - E[0]).max() / E[0]), sim.model.stable_dt_s, traj


def _conservative_case(name: str, segments: bool) -> Check:
    h = 1e-6
    drift, h_max, traj = _conservative_drift(segments, h)
    drift4, _, _ = _conservative_drift(segments, 4 * h)
    # symplectic Euler conserves a modified energy H̃ with |E − H̃| ≤ ½ h |F·v| ≤ ½ h ω E per mode,
    # so |E(t) − E(0)| ≤ h ω_max E, bounded for all t (no secular drift); ω_max = 2 / h_max.
    # An integrator error is O(h): 4× the step must give about 4× the error (≥ 2× required).
    bound = 2.0 * h / h_max
    ratio = drift4 / drift if drift > 0 else math.inf
    converges = drift < 1e-9 or ratio >= 2.0
    seg = "node and segment (capsule) contacts" if segments else "node contacts only (contact.segments = false)"
    return _check(name,
                  "mechanical energy conserved with damping off (tether ξ=0, e=1 → χ=0, μ=0, no grip;"
                  f" {seg}): max|E−E0|/E0 ≤ h ω_max, the O(h) energy error bound of symplectic Euler,"
                  " and the error is O(h) (4× the step, ≈ 4× the error)",
                  drift, 0.0, bound, "rel",
                  f"h = {h:.3g} s, ω_max = {2 / h_max:.4g} rad/s; drift at 4h / drift at h = {ratio:.3g}"
                  f" (O(h): ≈ 4, required ≥ 2); {_contact_note(traj)};"
                  f" peak contact potential {traj.energy['contact_potential'].max():.3g} J",
                  extra_ok=converges)


def check_energy_conservative() -> Check:
    """With all damping off, total mechanical energy stays within symplectic Euler's h ω_max."""
    return _conservative_case("energy_conservative", True)


def check_energy_conservative_nodes() -> Check:
    """The same, tether segments not colliding (node contacts only)."""
    return _conservative_case("energy_conservative_nodes", False)


def _audit_case(name: str, segments: bool, physical: bool = False) -> Check:
    """The paper-like capture's audit. Its residual is printed with and without the energy of
    contact episodes that start or end at a depth (``work_switching``, the penalty model's onset
    error). The replication variant (K = 500, nodes cm deep) is held to 0.1 % with that energy
    counted; the physical variant (stiff Hertz contact, µm deep) to 0.1 % without it."""
    over = {"tether.nodes": 21, "sim.duration_s": 0.6, "contact.segments": segments}
    if not physical:
        over["sim.dt_s"] = 2e-5
    p = _shipped("paper_capture_physical" if physical else "paper_capture", over)
    traj = _sim(p).run()
    E0 = traj.total_energy()[0]
    res_plain = float(np.abs(traj.energy_residual()).max() / E0)
    res_credit = float(np.abs(traj.energy_residual(credit_switching=True)).max() / E0)
    e = traj.energy
    diss = sum(e[k][-1] for k in ("dissipated_tether", "dissipated_contact", "dissipated_friction",
                                  "dissipated_grip"))
    seg = "" if segments else ", contact.segments = false"
    what = "without" if physical else "with"
    return _check(name,
                  f"energy audit of the {'physical' if physical else 'paper-like'} capture ('x', 21 nodes, 15 m/s,"
                  f" HCW, drag, damping, friction, grips{seg}) closes {what} the contact-switching energy:"
                  " max|ΔE − (W_in − D)| / E0 ≤ 0.1 %",
                  res_plain if physical else res_credit, 0.0, 1e-3, "rel",
                  f"E0 = {E0:.4g} J, dissipated {diss:.4g} J ({diss / E0:.1%}), work of orbit terms"
                  f" {e['work_orbit'][-1]:.3g} J, drag {e['work_drag'][-1]:.3g} J; contact switching"
                  f" {e['work_switching'][-1]:.3g} J; residual {res_plain:.3g} without it, {res_credit:.3g} with it")


def check_energy_audit() -> Check:
    """Paper-like case (drag, HCW, damping, friction, grips): ΔE = work in − dissipated."""
    return _audit_case("energy_audit", True)


def check_energy_audit_physical() -> Check:
    """The physical variant's audit (dt 1 µs) closes without any switching credit."""
    return _audit_case("energy_audit_physical", True, physical=True)


def check_energy_audit_nodes() -> Check:
    """The same audit with tether segments not colliding (node contacts only)."""
    return _audit_case("energy_audit_nodes", False)


# --------------------------------------------------------------------------- two-mass line

def _two_mass(stretch: float, xi: float, dt: float = 5e-6):
    p = _problem({"tether.topology": "line", "tether.nodes": 2, "robots.count": 2, "tether.arm_length_m": 1.0,
                  "tether.damping_ratio": xi, "initial.normal": [0.0, 0.0, 1.0],
                  "sim.dt_s": dt, "sim.duration_s": 0.02, "sim.output_rate_hz": 1.0 / dt})
    sim = _sim(p)
    m = sim.model
    l0 = m.rest_length0[0]
    c = sim.state.pos.mean(axis=0)
    u = (sim.state.pos[1] - sim.state.pos[0]) / np.linalg.norm(sim.state.pos[1] - sim.state.pos[0])
    sim.state.pos[0] = c - 0.5 * l0 * (1 + stretch) * u
    sim.state.pos[1] = c + 0.5 * l0 * (1 + stretch) * u
    sim.state.vel[:] = 0.0
    traj = sim.run()
    k = m.EA[0] / l0
    d = m.damping[0]
    mu = m.node_mass[0] * m.node_mass[1] / (m.node_mass[0] + m.node_mass[1])
    x = traj.node_pos[:, 1] - traj.node_pos[:, 0]
    L = np.linalg.norm(x, axis=1)
    rate = np.einsum("ti,ti->t", traj.node_vel[:, 1] - traj.node_vel[:, 0], x / L[:, None])
    unclamped = k * (L - l0) + d * rate  # the Kelvin-Voigt tension before its clamp at zero
    return traj, k, d, mu, l0, _crossing(traj.t, unclamped), p


def check_slack_time() -> Check:
    """Undamped two-mass line released at 1 % stretch: tension vanishes at π/2 √(μ/k)."""
    traj, k, d, mu, l0, t_slack, p = _two_mass(0.01, 0.0)
    h = p.sim.dt_s
    w = math.sqrt(k / mu)
    expected = 0.5 * math.pi / w
    tol = h + expected * (w * h) ** 2 / 24.0  # half-step stagger of symplectic Euler + its frequency error
    return _check("slack_time",
                  "released pre-stretched 2-mass line (ξ=0) goes slack after a quarter period π/2 √(μ/k),"
                  " μ = m1 m2/(m1+m2)",
                  t_slack * 1e3, expected * 1e3, tol * 1e3, "ms",
                  f"k = {k:.5g} N/m, μ = {mu:.5g} kg; tolerance h + (T/4)(ωh)²/24, h = {h:.3g} s")


def check_slack_time_damped() -> Check:
    """Damped two-mass line: tension k s + d ṡ first vanishes where the damped solution says."""
    from scipy.optimize import brentq

    xi = 20.0  # material ξ of eq. 3 is per element mass; the 3 kg robots see ζ = ξ √(m_e / μ)
    traj, k, d, mu, l0, t_slack, p = _two_mass(0.01, xi)
    h = p.sim.dt_s
    w = math.sqrt(k / mu)
    z = d / (2.0 * math.sqrt(k * mu))
    wd = w * math.sqrt(1.0 - z * z)
    s0 = 0.01 * l0

    def tension(t):  # μ s̈ + d ṡ + k s = 0, s(0) = s0, ṡ(0) = 0
        e = math.exp(-z * w * t)
        s = s0 * e * (math.cos(wd * t) + z * w / wd * math.sin(wd * t))
        sd = -s0 * e * (w * w / wd) * math.sin(wd * t)
        return k * s + d * sd

    expected = brentq(tension, 1e-9, 0.5 * math.pi / wd)
    tol = h + expected * (w * h) ** 2 / 24.0
    return _check("slack_time_damped",
                  "damped 2-mass line: Kelvin-Voigt tension k s + d ṡ first reaches 0 where the damped"
                  " oscillator's solution says (before s = 0)",
                  t_slack * 1e3, expected * 1e3, tol * 1e3, "ms",
                  f"mode damping ratio ζ = {z:.3f}; undamped quarter period {0.5e3 * math.pi / w:.5g} ms")


# --------------------------------------------------------------------------- tension wave

def check_tension_wave() -> Check:
    """A velocity step at one end of a 101-node line: the tension front travels at √(E/ρ)."""
    nodes, length, v = 101, 10.0, 1.0
    dt = 2e-6
    p = _problem({"tether.topology": "line", "tether.nodes": nodes, "robots.count": 2, "tether.arm_length_m": length,
                  "tether.damping_ratio": 0.0, "sim.dt_s": dt, "sim.duration_s": 2.4e-3,
                  "sim.output_rate_hz": 1.0 / dt})
    sim = _sim(p)
    u = sim.state.pos[0] - sim.state.pos[-1]
    sim.state.vel[0] = v * u / np.linalg.norm(u)  # the end robot pulls away from the line
    traj = sim.run()
    tet = p.tether
    c = math.sqrt(tet.E_pa / tet.rho_kg_m3)
    l0 = length / (nodes - 1)
    j = 80  # element j joins nodes j and j+1; its centre is (j + ½) l0 from the pulled end
    x = (j + 0.5) * l0
    plateau = tet.area_m2 * math.sqrt(tet.E_pa * tet.rho_kg_m3) * v  # impedance ρ A c × v
    t_half = _crossing(traj.t, 0.5 * plateau - traj.tension[:, j])
    expected = x / c
    # the lumped chain's front is an Airy profile of width (j/8)^{1/3} elements, l0/c each
    airy = (j / 8.0) ** (1.0 / 3.0) * l0 / c
    tol = airy + 2 * dt
    # the half level of ∫_X^∞ Ai lies at X = −0.4096: the front's half point lags x/c by 0.41 widths
    airy_pred = expected + 0.4096029560737012 * airy
    return _check("tension_wave",
                  "tension front of a velocity step reaches an element at distance x after x/√(E/ρ)"
                  " (lumped chain: l0√(k/m) = √(E/ρ)); arrival = half the impedance tension ρAc·v",
                  t_half * 1e3, expected * 1e3, tol * 1e3, "ms",
                  f"x = {x:.3g} m, c = {c:.5g} m/s, measured front speed {x / t_half:.5g} m/s;"
                  f" plateau ρAcv = {plateau:.3g} N, peak {traj.tension[:, j].max():.3g} N;"
                  f" tolerance (j/8)^(1/3) l0/c + 2h; Airy-front prediction of the half point"
                  f" {airy_pred * 1e3:.5g} ms (measured − that = {(t_half - airy_pred) * 1e6:+.2f} µs)")


# --------------------------------------------------------------------------- HCW

def _se_map(n: float, h: float) -> np.ndarray:
    """One-step matrix of the kernels' semi-implicit Euler for HCW free drift (state [r, v])."""
    A = np.zeros((3, 6))  # v̇ = A [r, v]
    A[0, 0], A[0, 4] = 3 * n * n, 2 * n
    A[1, 3] = -2 * n
    A[2, 2] = -n * n
    kick = np.eye(6)
    kick[3:6, :] += h * A
    drift = np.eye(6)
    drift[0:3, 3:6] = h * np.eye(3)
    return drift @ kick


def check_hcw_drift() -> Check:
    """A lone robot in free drift for one orbit against the closed-form HCW state transition."""
    dt, periods = 1.0, 1.0
    p = _problem({"orbit.dynamics": "hcw", "tether.topology": "none", "tether.nodes": 1, "robots.count": 1,
                  "sim.dt_s": dt, "sim.output_rate_hz": 0.01, "sim.control_rate_hz": 0.01})
    n = p.orbit.mean_motion_rad_s
    T = round(periods * 2 * math.pi / n / dt) * dt
    x0 = np.array([10.0, -50.0, 5.0, 0.01, -0.02, 0.005])
    sim = _sim(p)
    sim.state.pos[0], sim.state.vel[0] = x0[:3], x0[3:]
    sim.run(duration_s=T)
    got = np.concatenate([sim.state.pos[0], sim.state.vel[0]])
    ref = hcw_stm(n, T) @ x0
    err = float(np.linalg.norm(got[:3] - ref[:3]))
    steps = int(round(T / dt))
    se = np.linalg.matrix_power(_se_map(n, dt), steps) @ x0
    predicted = float(np.linalg.norm(se[:3] - ref[:3]))  # the O(h) error of the scheme itself
    tol = 1.5 * predicted + 1e-6
    return _check("hcw_drift",
                  "free drift of a lone robot under HCW matches the closed-form Clohessy-Wiltshire"
                  " state-transition matrix after one orbit: |r_sim − Φ(T) x0|",
                  err, 0.0, tol, "m",
                  f"T = {T:.0f} s, h = {dt:g} s (n h = {n * dt:.2e}); O(h) error of semi-implicit Euler"
                  f" predicted from its one-step map: {predicted:.3g} m (tolerance 1.5×); |r0| = 51 m")


# --------------------------------------------------------------------------- restitution

def _bounce(law: str, e: float, v: float = 2.0):
    p = _problem({"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.radius_m": 0.1,
                  "target.shape": "box", "target.size_m": 1.0, "target.mass_kg": 1e9,
                  "friction.static": 0.0, "friction.dynamic": 0.0,
                  "contact.stiffness": 1e6, "contact.restitution": e, "contact.damping_model": law,
                  "initial.velocity_m_s": [0.0, v, 0.0],  # sizes the contact time-step check
                  "sim.dt_s": 1e-5, "sim.duration_s": 0.06, "sim.output_rate_hz": 1000.0})
    sim = _sim(p)
    sim.state.pos[0] = [0.0, -0.5 - 0.1 - 0.005, 0.0]
    sim.state.vel[0] = [0.0, v, 0.0]
    traj = sim.run()
    rel_before = v
    rel_after = -(traj.node_vel[-1, 0, 1] - traj.target_vel[-1, 1])
    if traj.contact_count[-1] != 0:
        raise TetheroptError(f"restitution case ({law}, e = {e}): still in contact at the end of the bounce")
    return rel_after / rel_before, p


def _restitution_case(law: str, e: float = 0.3, others: tuple = (0.5, 0.8)) -> Check:
    from .sim.contact_laws import hysteresis_factor, restitution_of

    rows = []
    for ei in (e, *others):
        measured, p = _bounce(law, ei)
        n = p.contact.exponent
        chi = hysteresis_factor(law, ei, n)
        rows.append((ei, measured, restitution_of(chi, n), chi))
    _, measured, predicted, chi = rows[0]
    ok = all(abs(m - q) <= 0.01 * q for _, m, q, _ in rows)
    name = "restitution_" + law.replace("-", "_")
    return _check(name,
                  f"rebound/impact speed of a sphere on a fixed face ({law}, requested e = {e}) equals the"
                  f" law's own restitution restitution_of(χ = {chi:.4g}, n = {n:g}), within 1 %",
                  measured, predicted, 0.01 * predicted, "1",
                  "; ".join(f"e = {ei}: measured {m:.4f}, law predicts {q:.4f} (misses e by {(q - ei) / ei:+.1%})"
                            for ei, m, q, _ in rows),
                  extra_ok=ok)


def check_restitution_calibrated() -> Check:
    return _restitution_case("calibrated")


def check_restitution_flores() -> Check:
    return _restitution_case("flores")


def check_restitution_lankarani_nikravesh() -> Check:
    return _restitution_case("lankarani-nikravesh")


# --------------------------------------------------------------------------- friction

def check_sliding_friction() -> Check:
    """A robot pressed onto a face with force F slides to rest decelerating at μ_d F / m."""
    F, v0, mass, K = 10.0, 1.0, 3.0, 1e6
    p = _problem({"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.mass_kg": mass,
                  "robots.max_thrust_n": 2 * F,
                  "target.shape": "box", "target.size_m": 4.0, "target.mass_kg": 1e9,
                  "contact.stiffness": K, "contact.restitution": 0.3, "contact.damping_model": "calibrated",
                  "sim.dt_s": 1e-4, "sim.duration_s": 0.5, "sim.output_rate_hz": 1000.0,
                  "sim.control_rate_hz": 100.0})
    sim = _sim(p)
    r = p.robots.radius_m
    depth = (F / K) ** (1.0 / p.contact.exponent)  # static equilibrium K δ^n = F
    sim.state.pos[0] = [-1.0, 2.0 + r - depth, 0.0]  # on the +y face, sliding along +x
    sim.state.vel[0] = [v0, 0.0, 0.0]
    traj = sim.run(controller=lambda t, obs: np.array([[0.0, -F, 0.0]]))
    vx = traj.node_vel[:, 0, 0]
    sel = (vx < 0.9 * v0) & (vx > 0.2 * v0)
    slope = np.polyfit(traj.t[sel], vx[sel], 1)[0]
    expected = p.friction.dynamic * F / mass
    return _check("sliding_friction",
                  "a sphere pressed on a face by F and sliding (v ≫ v_s) decelerates at μ_d F / m"
                  " (Anderson law, eq. 9, at large slip)",
                  -slope, expected, 0.02 * expected, "m/s²",
                  f"F = {F:g} N, m = {mass:g} kg, μ_d = {p.friction.dynamic}; fitted over"
                  f" {0.9 * v0:g} > v > {0.2 * v0:g} m/s; speed at the end {abs(vx[-1]):.2g} m/s")


# --------------------------------------------------------------------------- compression

def check_compression_force_free() -> Check:
    """A line shorter than its rest length carries exactly zero tension; its nodes fly straight."""
    p = _problem({"tether.topology": "line", "tether.nodes": 6, "robots.count": 2, "tether.arm_length_m": 1.0,
                  "sim.dt_s": 1e-5, "sim.duration_s": 0.1})
    sim = _sim(p)
    s = sim.state
    c = s.pos.mean(axis=0)
    rng = np.random.default_rng(1)
    s.pos[:] = c + 0.5 * (s.pos - c) + rng.normal(0.0, 0.01, s.pos.shape)  # every element ≈ l0/2
    s.vel[:] = rng.normal(0.0, 0.1, s.vel.shape)
    x0, v0 = s.pos.copy(), s.vel.copy()
    traj = sim.run()
    ballistic = x0[None] + traj.t[:, None, None] * v0[None]
    dev = float(np.abs(traj.node_pos - ballistic).max())
    vel_dev = float(np.abs(traj.node_vel - v0[None]).max())
    t_max = float(np.abs(traj.tension).max())
    L = np.linalg.norm(np.diff(traj.node_pos, axis=1), axis=2)
    slack = bool((L < traj.rest_length).all())
    return _check("compression_force_free",
                  "a rope cannot push: elements shorter than l0 carry tension exactly 0 and the nodes move"
                  " ballistically (max |x − (x0 + v0 t)|)",
                  dev, 0.0, 1e-12, "m",
                  f"max tension {t_max:g} N, max |v − v0| {vel_dev:g} m/s, all elements slack: {slack}",
                  extra_ok=(t_max == 0.0 and vel_dev == 0.0 and slack))


# --------------------------------------------------------------------------- grips

_GRIP = {"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.grip": True,
         "robots.grip_strength_n": 50.0, "robots.max_thrust_n": 100.0,
         "target.shape": "box", "target.size_m": 1.0, "target.mass_kg": 50.0,
         "target.angular_velocity_deg_s": [0.0, 0.0, 20.0],
         "contact.stiffness": 1e6, "contact.damping_model": "calibrated",
         "sim.dt_s": 1e-4, "sim.output_rate_hz": 1000.0, "sim.control_rate_hz": 100.0}


def _grip_sim(v_touch: float = 0.05):
    p = _problem(_GRIP)
    sim = _sim(p)
    w = p.target.angular_velocity_rad_s
    r = np.array([0.5 + p.robots.radius_m + 0.001, 0.0, 0.0])  # just off the +x face
    sim.state.pos[0] = r
    sim.state.vel[0] = np.cross(w, r) - v_touch * np.array([1.0, 0.0, 0.0])  # co-moving, closing slowly
    return p, sim


def _anchor_distance(traj, anchor_b):
    R = _quat_matrices(traj.target_quat)
    a = traj.target_pos + np.einsum("tij,j->ti", R, anchor_b)
    return np.linalg.norm(traj.robot_pos[:, 0] - a, axis=1)


def check_grip_follow() -> Check:
    """A slow touch closes the gripper; the robot then rides its body-fixed anchor on the tumbling target."""
    v = 0.05
    p, sim = _grip_sim(v)
    traj = sim.run(duration_s=1.5)
    grips = [e for e in traj.events if e["kind"] == "grip"]
    releases = [e for e in traj.events if e["kind"] == "release"]
    k0 = int(np.searchsorted(traj.t, grips[0]["t"])) + 1 if grips else len(traj.t)
    dist = _anchor_distance(traj, sim.state.grip_anchor[0])[k0:]
    rob = p.robots
    wg = math.sqrt(rob.grip_stiffness_n_m / rob.mass_kg)
    w = float(np.linalg.norm(p.target.angular_velocity_rad_s))
    # critically damped mount: excursion after a touch at v is ≤ v/(e ω_g) < v/ω_g; plus the
    # centripetal load m ω² r that the spring carries while the target turns
    v_touch = grips[0]["value"] if grips else v  # the relative speed at the touch (event value)
    bound = max(v, v_touch) / wg + rob.mass_kg * w * w * 0.7 / rob.grip_stiffness_n_m
    measured = float(dist.max()) if dist.size else math.nan
    turned = math.degrees(w * (traj.t[-1] - (grips[0]["t"] if grips else 0.0)))
    return _check("grip_follow",
                  "a robot touching slower than grip_max_speed grips (event 'grip') and then stays at its"
                  " body-fixed anchor while the target tumbles: max |x − anchor| ≤ v/ω_g + mω²r/k_g",
                  measured, 0.0, bound, "m",
                  f"{len(grips)} grip event(s) (touch speed {grips[0]['value'] if grips else math.nan:.3g} m/s),"
                  f" {len(releases)} release(s); target turned {turned:.0f}° while gripped",
                  extra_ok=(len(grips) == 1 and not releases))


def check_grip_release() -> Check:
    """A pull below grip_strength_n holds; above it the gripper lets go at a load ≥ the strength."""
    p, sim = _grip_sim()
    S = p.robots.grip_strength_n
    t_hold, t_pull = 0.2, 0.6

    def pull(t, obs):
        R = _quat_matrices(obs.target_quat[None])[0]
        f = 0.0 if t < t_hold else (0.8 * S if t < t_pull else 1.2 * S)
        return (f * R[:, 0])[None, :]  # along the gripped +x face's outward normal

    traj = sim.run(controller=pull, duration_s=1.0)
    grips = [e for e in traj.events if e["kind"] == "grip"]
    releases = [e for e in traj.events if e["kind"] == "release"]
    early = [e for e in releases if e["t"] < t_pull]
    load = releases[0]["value"] if releases else math.nan
    # release within the first few steps of the pull: load between S and S plus one step's growth
    ok = bool(grips) and not early and bool(releases) and load >= S
    return _check("grip_release",
                  "a gripper holds a 0.8×strength pull and lets go under a 1.2×strength pull at a load"
                  " ≥ grip_strength_n (event 'release' value)",
                  load, S, 0.2 * S, "N",
                  f"{len(grips)} grip(s), releases at t = {[round(e['t'], 4) for e in releases]} s"
                  f" (pull above strength from {t_pull} s), {len(early)} release(s) below strength",
                  extra_ok=ok)


# --------------------------------------------------------------------------- holding on

def _landing(v: float, dt: float, strength: float = 200.0, pull: float = 1.0):
    """One robot of the physical variant lands at v on the cube's −y face (physical Hertz contact),
    then pulls away with ``pull`` N from 0.2 s after the touch for 1 s. Returns (traj, grip events,
    release events)."""
    p = _shipped("paper_capture_physical", {
        "tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "sim.dt_s": dt,
        "robots.grip_strength_n": strength, "initial.velocity_m_s": [0.0, v, 0.0],
        "aero.density_kg_m3": 0.0, "sim.output_rate_hz": 200.0})
    sim = _sim(p)
    gap, t_touch = 0.005, 0.02
    half = 0.5 * p.target.size_m
    sim.state.pos[0] = [0.0, -half - p.robots.radius_m - v * t_touch - gap, 0.0]
    sim.state.vel[0] = [0.0, v, 0.0]
    t_pull = t_touch + gap / v + 0.2
    traj = sim.run(lambda t, obs: np.array([[0.0, -pull if t >= t_pull else 0.0, 0.0]]), duration_s=t_pull + 1.0)
    return traj, [e for e in traj.events if e["kind"] == "grip"], [e for e in traj.events if e["kind"] == "release"]


def check_grip_landing() -> Check:
    """A robot landing at 0.5-2 m/s on the physical contact grips and holds a 1 N pull for 1 s."""
    rows, bad = [], 0
    for dt in (1e-6, 5e-7):
        for v in (0.5, 1.0, 2.0):
            traj, grips, releases = _landing(v, dt)
            bad += len(releases) + (len(grips) != 1)
            rows.append(f"{v:g} m/s @ {dt * 1e6:g} µs: {len(grips)} grip, {len(releases)} release")
    return _check("grip_landing",
                  "a gripper closes at a touch slower than grip_max_speed and holds through the landing's"
                  " rebound and a 1 N pull for 1 s: the mount's transmitted force stays below"
                  " grip_strength_n (count of runs with a release or without exactly one grip)",
                  float(bad), 0.0, 0.0, "runs", "; ".join(rows))


def check_grip_limits() -> Check:
    """A pull above grip_strength_n tears the gripper off; a touch above grip_max_speed does not grip."""
    traj, grips, releases = _landing(1.0, 1e-6, strength=0.5)
    torn = bool(grips) and bool(releases) and releases[0]["value"] >= 0.5
    traj4, grips4, _ = _landing(4.0, 1e-6)
    return _check("grip_limits",
                  "grip_strength_n 0.5 N under a 1 N pull: released at a load ≥ 0.5 N; a 4 m/s touch"
                  " (grip_max_speed 3 m/s) does not grip (number of grips at 4 m/s)",
                  float(len(grips4)), 0.0, 0.0, "grips",
                  f"0.5 N gripper: {len(grips)} grip, release load {releases[0]['value'] if releases else math.nan:.3g}"
                  f" N at t = {releases[0]['t'] if releases else math.nan:.4g} s",
                  extra_ok=torn)


def _pressed_body(mass: float, pull: float, dt: float, attitude: str = "held"):
    """A body of ``mass`` (1 cm sphere, no grip) resting on a 400 m box (1e9 kg, free space), pressed
    with 1 N and pulled along the face with ``pull`` N from t = 0.1 s. Returns (traj, problem)."""
    p = _problem({"robots.attitude": attitude, "tether.topology": "none", "robots.count": 1, "tether.nodes": 1,
                  "robots.mass_kg": mass,
                  "robots.radius_m": 0.01, "robots.grip": False, "robots.max_thrust_n": 10.0,
                  "target.shape": "box", "target.size_m": 400.0, "target.mass_kg": 1e9,
                  "orbit.dynamics": "free", "contact.stiffness": 1e6, "aero.density_kg_m3": 0.0,
                  "sim.dt_s": dt, "sim.duration_s": 0.2, "sim.output_rate_hz": 1000.0})
    sim = _sim(p)
    sim.state.pos[0] = [0.0, -200.0 - 0.01 + (1.0 / 1e6) ** (1.0 / p.contact.exponent), 0.0]  # K δ^n = 1 N
    sim.state.vel[0] = 0.0
    return sim.run(lambda t, obs: np.array([[pull if t >= 0.1 else 0.0, 1.0, 0.0]])), p


def _creep_speed(p: Problem, ratio: float) -> float:
    """Slip speed at which eq. 9 (f_N = 1) gives ``ratio``: the creep the regularised law allows."""
    from .sim.kernels import anderson_friction

    f = p.friction
    law = (f.static, f.dynamic, f.stribeck_velocity_m_s, f.exponent, f.slope_s_m)
    grid = np.geomspace(1e-12, 1.0, 2000)  # eq. 9 rises (tanh) to a peak near μ_s, then falls to μ_d
    lo, hi = 0.0, float(grid[np.argmax([anderson_friction(1.0, v, *law) for v in grid])])
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if anderson_friction(1.0, mid, *law) < ratio else (lo, mid)
    return hi


def check_friction_stick() -> Check:
    """Static friction holds a 1 g body and a 73 mg node (0.6 N pull, 1 N press) at two steps."""
    worst, rows, creep = 0.0, [], math.nan
    for mass in (1e-3, 7.3e-5):
        for dt in (1e-5, 2.5e-6):
            traj, p = _pressed_body(mass, 0.6, dt)
            creep = _creep_speed(p, 0.6)
            vmax = float(np.abs(traj.node_vel[traj.t >= 0.1, 0, 0]).max())
            worst = max(worst, vmax)
            rows.append(f"{mass * 1e3:g} g @ {dt * 1e6:g} µs: {vmax:.2g} m/s")
    return _check("friction_stick",
                  "a body pressed with 1 N and pulled with 0.6 N < μ_s·1 N sticks at any step: its slip"
                  " speed stays below eq. 9's own creep speed (where eq. 9 gives 0.6 N)",
                  worst, 0.0, creep, "m/s", "; ".join(rows))


def check_friction_slide() -> Check:
    """Pulled with 0.8 N > μ_s·1 N the body slides at (0.8 − μ_d·1 N)/m (eq. 9 at large slip)."""
    worst, rows = 0.0, []
    for mass in (1e-3, 7.3e-5):
        for dt in (1e-5, 2.5e-6):
            traj, p = _pressed_body(mass, 0.8, dt)
            sel = traj.t >= 0.15
            a = float(np.polyfit(traj.t[sel], traj.node_vel[sel, 0, 0], 1)[0])
            expected = (0.8 - p.friction.dynamic) / mass
            worst = max(worst, abs(a / expected - 1.0))
            rows.append(f"{mass * 1e3:g} g @ {dt * 1e6:g} µs: {a:.5g} m/s² (expected {expected:.5g})")
    return _check("friction_slide",
                  "a body pressed with 1 N and pulled with 0.8 N > μ_s·1 N slides with acceleration"
                  " (0.8 − μ_d) / m: max relative error over masses and steps",
                  worst, 0.0, 0.01, "rel", "; ".join(rows))


def check_rolling_sphere() -> Check:
    """A free sphere pulled at its centre along a face rolls without slipping: a = F / (1.4 m)."""
    worst, rows, slip_max = 0.0, [], 0.0
    for dt in (1e-5, 2.5e-6):
        traj, p = _pressed_body(1e-3, 0.6, dt, attitude="free")
        sel = traj.t >= 0.15
        a = float(np.polyfit(traj.t[sel], traj.node_vel[sel, 0, 0], 1)[0])
        expected = 0.6 / (1.4 * 1e-3)  # I = ⅖ m r²: F = (m + I/r²) a
        # the contact point, ρ above the centre towards the −y face, is at rest: v_x − ω_z ρ = 0
        v = traj.node_vel[-1, 0, 0]
        slip = abs(v - traj.robot_omega[-1, 0, 2] * p.robots.radius_m)
        worst = max(worst, abs(a / expected - 1.0))
        slip_max = max(slip_max, slip / abs(v))
        rows.append(f"{dt * 1e6:g} µs: {a:.5g} m/s² (expected {expected:.5g}), contact-point slip {slip:.2g} m/s"
                    f" at v = {v:.3g} m/s")
    return _check("rolling_sphere",
                  "a solid sphere (robots.attitude = free, I = ⅖ m r²) pulled at its centre with 0.6 N on a"
                  " face, pressed with 1 N, rolls without slipping (friction 0.17 N < μs f_N): a = F / (1.4 m),"
                  " contact point at rest (v + ω × r = 0 to 1e-6 of v)",
                  worst, 0.0, 0.01, "rel", "; ".join(rows), extra_ok=slip_max < 1e-6)


def _chain_on_face(segments: bool, tilt: float, shift_m: float = 0.0, depth_m: float = 3e-4):
    """A 7-node chain (tiny robots at its ends) on the cube's −y face at ``depth_m``, turned by
    ``tilt`` about z, shifted along x: one step; returns (normal force on the target, contacts)."""
    p = _shipped("paper_capture_physical", {
        "tether.topology": "line", "robots.count": 2, "tether.nodes": 7, "tether.arm_length_m": 0.3,
        "robots.radius_m": 0.0005, "robots.mass_kg": 1e-3, "robots.grip": False,
        "contact.segments": segments, "aero.density_kg_m3": 0.0, "orbit.dynamics": "free"})
    sim = _sim(p)
    order = [int(sim.model.robot_nodes[0])]
    while len(order) < sim.model.node_count:
        last = order[-1]
        order.append(next(int(b if a == last else a) for a, b in sim.model.edges
                          if last in (a, b) and int(b if a == last else a) not in order))
    xs = np.linspace(-0.3, 0.3, len(order)) + shift_m
    y0 = -0.5 * p.target.size_m - 0.5 * p.tether.diameter_m + depth_m
    for k, n in enumerate(order):
        sim.state.pos[n] = [xs[k] * math.cos(tilt), y0 + xs[k] * math.sin(tilt), 0.0]
    sim.state.vel[:] = 0.0
    sim.state.rest[:] = 1.0001 * (xs[1] - xs[0])
    sim._advance(1)  # noqa: SLF001 — one raw substep: the contact forces of this configuration
    from .sim.kernels import K_CONTACTS

    return float(np.linalg.norm(sim.state.scratch["tload"][:3])), int(sim.state.peaks[K_CONTACTS])


def check_segment_once() -> Check:
    """A chain lying on a face gets the same normal force with segment contact on as with it off."""
    worst, rows = 0.0, []
    for tilt in (0.0, 1e-9, 1e-6, 1e-3):
        on, c_on = _chain_on_face(True, tilt)
        off, c_off = _chain_on_face(False, tilt)
        worst = max(worst, abs(on / off - 1.0))
        rows.append(f"tilt {tilt:g}: {on:.5g} N / {off:.5g} N ({c_on} / {c_off} contacts)")
    # handover: the chain slides over the +x edge in 0.1 mm steps; no jump between neighbours
    shifts = 0.275 + 1e-4 * np.arange(80)
    forces = np.array([_chain_on_face(True, 0.0, s)[0] for s in shifts])
    jump = float((np.abs(np.diff(forces)) / forces[1:]).max())
    return _check("segment_once",
                  "segment contact counted once: a chain lying on a face (tilts 0-1e-3 rad) gets the"
                  " normal force of node contacts alone (relative difference), and sliding its end over an"
                  " edge in 0.1 mm steps changes the force by < 5 % a step",
                  worst, 0.0, 0.02, "rel",
                  "; ".join(rows) + f"; largest step change over the edge {jump:.2%}",
                  extra_ok=jump < 0.05)


# --------------------------------------------------------------------------- reels

_REEL_RATE = 0.5  # m/s, the reel-in rate the cases command (reels.max_rate_m_s)


def _reel_line(nodes: int = 21, **extra) -> Problem:
    """A free 4 m 'line' of ``nodes`` nodes between 2 robots; each reels its 2 m half (2 m stored)."""
    o = {"tether.topology": "line", "tether.nodes": nodes, "tether.arm_length_m": 4.0, "robots.count": 2,
         "reels.enabled": True, "sim.dt_s": 5e-6}
    o.update(extra)
    return _problem(o)


def _reel_sim(p: Problem, pull_n: float = 0.0):
    """The simulator of ``p``, its line stretched to carry ``pull_n`` at rest (what opposite thrusts
    of ``pull_n`` hold), and the unit vector from robot 0 to robot 1."""
    sim = _sim(p)
    s, m = sim.state, sim.model
    a, b = s.pos[m.robot_nodes[0]].copy(), s.pos[m.robot_nodes[1]].copy()
    u = (b - a) / np.linalg.norm(b - a)
    if pull_n > 0.0:  # every element to the strain T/EA; stowed nodes stay at their robots
        c = 0.5 * (a + b)
        s.pos[:] = c + (1.0 + pull_n / float(m.EA[0])) * (s.pos - c)
    return sim, u


def _reel_controller(u: np.ndarray, pull: Callable[[float], float], rate: Callable[[float], list]):
    """Robots 0 and 1 thrust apart along ∓u with ``pull(t)`` N each; the reels run at ``rate(t)`` m/s."""
    from .sim.simulator import Command

    def controller(t, obs):
        f = pull(t)
        return Command(np.array([-f * u, f * u]), np.asarray(rate(t), dtype=float))

    return controller


def _roundoff(traj, length_m: float) -> float:
    """Round-off bound of a length accumulated over every step of ``traj``: n ε L."""
    return (float(traj.t[-1] - traj.t[0]) / traj.dt_s) * np.finfo(float).eps * length_m


def check_reel_momentum_mass() -> Check:
    """A drifting, swinging line reeled in at 0.5 m/s: Σ m v constant to round-off, mass exact."""
    p = _reel_line(**{"sim.duration_s": 2.0})
    sim, u = _reel_sim(p)
    s, m = sim.state, sim.model
    r1 = int(m.robot_nodes[1])
    s.vel[:] = [0.3, -0.2, 0.1]  # the whole line drifts, and robot 1 (its reel's nodes with it) swings it
    s.vel[(s.node_host == r1) | (np.arange(m.node_count) == r1)] += 0.2 * np.cross(u, [0.0, 0.0, 1.0])
    traj = sim.run(_reel_controller(u, lambda t: 0.0, lambda t: [_REEL_RATE, 0.0]))
    p_i = traj.node_mass[None, :, None] * traj.node_vel  # stowed nodes move with their robot: the true Σ m v
    P = p_i.sum(1)
    scale = float(np.linalg.norm(p_i, axis=2).sum(1).max())
    drift = float(np.linalg.norm(P - P[0], axis=1).max() / scale)
    # mass: the state's body masses (robots carry their stowed nodes) add up to the model's
    M = float(m.node_mass.sum())
    mass_err = abs(float(s.body_mass.sum()) - M) / M
    for r, rb in enumerate(m.robot_nodes):
        stowed = m.arm_nodes[r, 1:1 + s.reel_k[r]]
        own = m.node_mass[rb] + m.node_mass[stowed].sum()
        mass_err = max(mass_err, abs(s.body_mass[rb] - own) / M, float(np.abs(s.body_mass[stowed]).max(initial=0.0)))
    mass_tol = m.node_count * np.finfo(float).eps  # summation order only
    merges = int(traj.reel_k[-1, 0] - traj.reel_k[0, 0])
    # not conserved by the lumped reel, reported: a node taken in is moved onto its robot (≈ ½ l_nom),
    # which shifts the centre of mass by m_n d / M and changes Σ r × m v by d × m_n v
    X = (traj.node_mass[None, :, None] * traj.node_pos).sum(1) / M
    com = float(np.linalg.norm(X - X[0] - (traj.t[:, None] - traj.t[0]) * P[0] / M, axis=1).max())
    l_i = np.cross(traj.node_pos, p_i)
    L = l_i.sum(1)
    l_rel = float(np.linalg.norm(L - L[0], axis=1).max() / np.linalg.norm(l_i, axis=2).sum(1).max())
    com_pred = merges * float(m.node_mass[m.arm_nodes[0, 1]]) * 0.5 * float(m.reel_nominal[0]) / M
    return _check("reel_momentum_mass",
                  "a drifting line swung by one robot and reeled in by the other at 0.5 m/s (free space, no"
                  " thrust; nodes taken onto the reel): Σ m v (stowed nodes at their robot's velocity) conserved"
                  " to round-off, max |P(t) − P(0)| / max Σ|m v|; mass exact: Σ body masses = Σ node masses,"
                  " each robot's = its own + its stowed nodes' (to N ε)",
                  drift, 0.0, 1e-9, "rel",
                  f"{merges} nodes taken in (stowed {traj.reel_k[0, 0]} → {traj.reel_k[-1, 0]}), |ΔP| max"
                  f" {np.linalg.norm(P - P[0], axis=1).max():.2g} kg m/s of {scale:.3g}; mass error {mass_err:.2g}"
                  f" (tolerance {mass_tol:.2g}); not conserved by the lumped catch (a node moved onto its robot):"
                  f" centre of mass off its straight line by {com:.2g} m (estimate merges × m_n ½ l_nom / M ="
                  f" {com_pred:.2g} m), angular momentum about the origin {l_rel:.2g} of max Σ|r × m v|",
                  extra_ok=mass_err <= mass_tol and merges > 0)


def _reel_audit_run(dt: float):
    """The line held taut by ±1 N thrusts while robot 0 reels it in at 0.5 m/s for 2 s."""
    p = _reel_line(**{"sim.dt_s": dt, "sim.duration_s": 2.0})
    sim, u = _reel_sim(p, 1.0)
    traj = sim.run(_reel_controller(u, lambda t: 1.0, lambda t: [_REEL_RATE, 0.0]))
    return float(np.abs(traj.energy_residual()).max()), traj, p


def check_reel_audit() -> Check:
    """Reeling in against the thrusts' pull: ΔE = work in − dissipated, with the motor's work booked."""
    h = 5e-6
    res, traj, p = _reel_audit_run(h)
    res2, _, _ = _reel_audit_run(2 * h)
    e = traj.energy
    w = float(e["work_reel"][-1])
    ratio = res2 / res if res > 0 else math.inf
    t_max = float(traj.reel_tension.max())
    stall = p.reels.max_tension_n
    return _check("reel_audit",
                  "energy audit of a reel-in against tension (the robots thrust apart with 1 N, robot 0 reels in"
                  " 1 m at 0.5 m/s, nodes taken in): max|ΔE − (W_thrust + W_reel − D)| / W_reel ≤ 1e-3, the"
                  " reel never stalling; the residual is the integrator's O(h) error (2× the step, ≈ 2× the"
                  " residual, ≥ 1.5× required)",
                  res / w, 0.0, 1e-3, "rel",
                  f"h = {h:g} s; motor work {w:.4g} J, thrust work {e['work_thrust'][-1]:.4g} J, dissipated: tether"
                  f" {e['dissipated_tether'][-1]:.3g} J, reel catch {e['dissipated_reel'][-1]:.3g} J, clutch"
                  f" {e['dissipated_clutch'][-1]:.3g} J; residual {res:.3g} J at h, {res2:.3g} J at 2h (ratio"
                  f" {ratio:.3g}); peak reel tension {t_max:.3g} N (stall {stall:g} N); stowed"
                  f" {traj.reel_k[0, 0]} → {traj.reel_k[-1, 0]}",
                  extra_ok=w > 0.0 and t_max < stall and ratio >= 1.5)


def check_reel_clutch() -> Check:
    """Robots flying apart at ±3 m/s, reels held: each clutch slips at clutch_tension_n, heat = ∫T dl."""
    clutch = 50.0
    p = _reel_line(**{"reels.clutch_tension_n": clutch, "sim.duration_s": 0.4, "sim.output_rate_hz": 20000.0})
    sim, u = _reel_sim(p)
    s, m = sim.state, sim.model
    for r, sign in ((0, -1.0), (1, 1.0)):
        rb = int(m.robot_nodes[r])
        s.vel[(s.node_host == rb) | (np.arange(m.node_count) == rb)] = sign * 3.0 * u
    traj = sim.run()  # no controller: the motors hold, only the clutches let tether out
    T, A = traj.reel_tension, traj.arm_length
    heat = float(traj.energy["dissipated_clutch"][-1])
    t_dl = float((0.5 * (T[1:] + T[:-1]) * np.diff(A, axis=0)).sum())
    eps = clutch / float(m.EA[0])  # strain at the clutch tension
    payout = A[-1] - A[0]
    e = traj.energy
    ke0 = float(e["kinetic_nodes"][0])
    res = float(np.abs(traj.energy_residual()).max())
    t_max = float(T.max())
    splits = int((traj.reel_k[0] - traj.reel_k[-1]).sum())
    return _check("reel_clutch",
                  "two robots flying apart at ±3 m/s on a line whose reels hold (clutch 50 N): the tension at each"
                  " reel never exceeds clutch_tension_n, and the clutches' heat is ∫T dl over the length paid out"
                  " (relative difference; tolerance the strain at the clutch tension, T/EA: the heat of tether"
                  " paid out at strain ε lies between T dl and T (1 + ε) dl)",
                  heat / t_dl - 1.0, 0.0, eps, "rel",
                  f"peak reel tension {t_max:.10g} N; clutch heat {heat:.5g} J, ∫T dl {t_dl:.5g} J (T/(2EA) ="
                  f" {0.5 * eps:.3g}: the model books T (1 + ε/2) dl, the strain energy of the length let out);"
                  f" paid out {payout[0]:.4g} m and {payout[1]:.4g} m, {splits} nodes let out; kinetic energy at"
                  f" start {ke0:.4g} J, audit residual {res:.3g} J",
                  extra_ok=t_max <= clutch * (1.0 + 1e-9) and bool(np.all(payout > 0.0)) and splits > 0
                  and res <= 1e-3 * heat)


def check_reel_stall() -> Check:
    """Reeling in against 30 N with a 20 N stall: the arm holds; below the stall it reels at the rate."""
    stall, high, low = 20.0, 30.0, 2.0
    hold_s, ramp_s, T_s = 0.3, 0.5, 1.6
    p = _reel_line(**{"reels.max_tension_n": stall, "robots.max_thrust_n": 40.0, "sim.duration_s": T_s,
                      "sim.control_rate_hz": 1000.0})
    sim, u = _reel_sim(p, high)  # at rest under the 30 N pull

    def pull(t):  # 30 N, then down to 2 N over 0.5 s, then 2 N
        return high if t < hold_s else max(low, high - (high - low) * (t - hold_s) / ramp_s)

    traj = sim.run(_reel_controller(u, pull, lambda t: [_REEL_RATE, 0.0]))
    t, A, T = traj.t, traj.arm_length[:, 0], traj.reel_tension[:, 0]
    h = p.sim.dt_s
    i_below = int(np.argmax(T[1:] <= stall)) + 1  # first sample whose step ran at or below the stall
    i_move = int(np.argmax(A < A[0]))  # first sample after the arm shortened
    held = bool(np.all(A[:i_below] == A[0])) and bool(np.all(T[1:i_below] > stall))
    prompt = i_below <= i_move <= i_below + 1
    # while reeling in the stall holds to the step's first-order error: T ≤ stall (1 + h v / (½ l_nom))
    shortened = np.diff(A) < 0.0
    t_reel = float(T[1:][shortened].max())
    t_tol = stall * (1.0 + h * _REEL_RATE / (0.5 * float(sim.model.reel_nominal[0])))
    sel = t >= T_s - 0.3
    rate = float(-np.polyfit(t[sel], A[sel], 1)[0])
    return _check("reel_stall",
                  "a reel commanded to reel in at 0.5 m/s against a 30 N pull, stall 20 N: the arm does not"
                  " shorten while the tension at the reel exceeds the stall and starts within one output"
                  " interval of it falling to the stall (the pull ramps to 2 N); it never pulls more than the"
                  " stall (to the step's l̇ h / l); once the pull is 2 N it reels in at the commanded rate"
                  " (arm length rate over the last 0.3 s; exact to round-off)",
                  rate, _REEL_RATE, 1e-9, "m/s",
                  f"arm held at {A[0]:.4g} m for {t[i_move - 1]:.4g} s, reel tension {T[1]:.4g} →"
                  f" {T[i_below - 1]:.5g} N"
                  f" (pull {pull(t[i_move - 1]):.4g} N when it started); peak reel tension while reeling in"
                  f" {t_reel:.7g} N (bound {t_tol:.7g} N); last 0.3 s: tension {T[sel].min():.3g}-{T[sel].max():.3g}"
                  f" N, arm {A[-1]:.4g} m, rate − command {rate - _REEL_RATE:.2g} m/s",
                  extra_ok=held and prompt and t_reel <= t_tol)


def _reel_through(rate: float, duration_s: float, accel: float):
    """The 17-node line (0.25 m elements) taut under ±1 N while robot 0's reel runs at ``rate``."""
    p = _reel_line(17, **{"sim.duration_s": duration_s, "reels.max_accel_m_s2": accel})
    sim, u = _reel_sim(p, 1.0)
    traj = sim.run(_reel_controller(u, lambda t: 1.0, lambda t: [rate, 0.0]))
    m = sim.model
    k = traj.reel_k[:, 0]
    deployed = float(traj.rest_length[-1, m.arm_edges[0, k[-1]:m.arm_count[0]]].sum())
    l_nom = float(m.reel_nominal[0])
    band = traj.rest_length[np.arange(len(k)), m.arm_edges[0, k]] / l_nom  # the element at the reel
    tether = np.ones(m.node_count, bool)
    tether[m.robot_nodes] = False
    v_rel = float(np.linalg.norm(traj.node_vel[:, tether] - traj.node_vel[:, [m.robot_nodes[0]]], axis=2).max())
    e = traj.energy
    w_reel = float(e["work_reel"][-1])
    res = float(np.abs(traj.energy_residual()).max())
    E = traj.total_energy()
    over = float((E - E[0] - e["work_thrust"] - e["work_reel"]).max())  # energy above what was put in
    loss_steps = min(float(np.diff(e[d]).min()) for d in ("dissipated_reel", "dissipated_tether"))
    return dict(traj=traj, p=p, deployed=deployed, arm=float(traj.arm_length[-1, 0]), dk=int(k[-1] - k[0]),
                l_nom=l_nom, band=(float(band.min()), float(band.max())), v_rel=v_rel, w_reel=w_reel, res=res,
                over=over, loss_steps=loss_steps)


def check_reel_split_merge_stable() -> Check:
    """Reel-in 2 m → 0.3 m and pay-out of all 2 m stored at sim.dt_s = 5 µs: stable, exact, audited."""
    inn = _reel_through(_REEL_RATE, 4.0, 5.0)
    out = _reel_through(-_REEL_RATE, 5.0, 0.5)  # slew below the robots' 0.67 m/s² apart: the line stays taut
    p = inn["p"]
    L0, stored, min_len = p.reel_arm_length_m, p.reels.stored_length_m, p.reels.min_length_m
    err = max(abs(inn["arm"] - min_len), abs(inn["deployed"] - min_len),
              abs(out["arm"] - (L0 + stored)), abs(out["deployed"] - (L0 + stored)))
    tol = max(_roundoff(inn["traj"], L0), _roundoff(out["traj"], L0 + stored))
    dk_in, dk_out = round((L0 - min_len) / inn["l_nom"]), -round(stored / out["l_nom"])
    ok = True
    rows = []
    for name, c, dk in (("in", inn, dk_in), ("out", out, dk_out)):
        w = abs(c["w_reel"])
        ok &= (c["dk"] == dk and c["res"] <= 1e-3 * w and c["over"] <= 1e-3 * w and c["v_rel"] <= 2 * _REEL_RATE
               and c["loss_steps"] >= -1e-12 and 0.5 <= c["band"][0] and c["band"][1] <= 2.0)
        rows.append(f"{name}: arm {c['arm']:.12g} m (Σ rest {c['deployed']:.12g} m), stowed {c['dk']:+d} (expected"
                    f" {dk:+d}), reel element {c['band'][0]:.3g}-{c['band'][1]:.3g} l_nom, audit {c['res'] / w:.3g} of"
                    f" the motor's {c['w_reel']:.4g} J, energy above the work in {c['over']:.2g} J, fastest tether"
                    f" node {c['v_rel']:.3g} m/s relative to the reeling robot, smallest loss step"
                    f" {c['loss_steps']:.2g} J")
    return _check("reel_split_merge_stable",
                  "reel-in from 2 m to reels.min_length_m 0.3 m and pay-out of the whole 2 m stored (0.25 m"
                  " elements, ±1 N holding the line taut, sim.dt_s = 5 µs as in the shipped problems): the arm"
                  " ends at 0.3 m and at 2 + 2 m exactly (its length and the sum of its rest lengths, to n ε L);"
                  " nodes stowed/let out = length reeled / nominal element; the element at the reel stays within"
                  " 0.5-2 × nominal; stable: audit ≤ 1e-3 of the motor's work, energy never above what was put in,"
                  " losses never negative, no tether node faster than 2 × the reel rate relative to the robot",
                  err, 0.0, tol, "m", "; ".join(rows), extra_ok=ok)


def check_reel_restart() -> Check:
    """restart() from a sample of a reeling run continues it: same state, same next samples."""
    from .sim.simulator import restart

    p = _reel_line(**{"sim.duration_s": 1.0})
    sim, u = _reel_sim(p, 1.0)
    # robot 0 reels in, then pays out from t = 0.5 s (its motor slewing through 0.5-0.7 s); robot 1 pays out
    ctl = _reel_controller(u, lambda t: 1.0, lambda t: [_REEL_RATE if t < 0.5 else -_REEL_RATE, -0.3])
    traj = sim.run(ctl)
    t_s = 0.55
    k = int(np.argmin(np.abs(traj.t - t_s)))
    again = restart(p, traj, t_s)
    s = again.state
    motor = s.reel_speed.copy()
    same = all(np.array_equal(a, b) for a, b in (
        (s.pos, traj.node_pos[k]), (s.vel, traj.node_vel[k]), (s.rest, traj.rest_length[k]),
        (s.reel_k, traj.reel_k[k]), (s.arm_length, traj.arm_length[k]), (s.reel_stored, traj.stored_length[k])))
    cont = again.run(ctl, duration_s=float(traj.t[-1] - traj.t[k]))
    n = min(len(cont.t), len(traj.t) - k)
    dx = float(np.abs(cont.node_pos[:n] - traj.node_pos[k:k + n]).max())
    dl = float(np.abs(cont.arm_length[:n] - traj.arm_length[k:k + n]).max())
    dk = int(np.abs(cont.reel_k[:n] - traj.reel_k[k:k + n]).max())
    changes = int(np.abs(np.diff(traj.reel_k[k:], axis=0)).sum())
    tol = _roundoff(cont, p.tether.arm_length_m)
    return _check("reel_restart",
                  "restart(problem, trajectory, t) from a sample of a reeling run (mid-slew, nodes taken in and"
                  " let out, no contact): positions, velocities, rest lengths, stowed counts, arm and stored lengths"
                  " equal the sample's, and its run repeats the original's next samples: max |Δx| over 0.45 s"
                  " (to round-off, n ε L)",
                  dx, 0.0, tol, "m",
                  f"restart at t = {traj.t[k]:.4g} s, motor rates {motor[0]:.3g}, {motor[1]:.3g} m/s;"
                  f" state equal: {same}; arm length difference {dl:.2g} m, stowed count difference {dk};"
                  f" {changes} nodes taken in or let out after the restart; {n} samples compared",
                  extra_ok=same and dk == 0 and changes > 0 and n == len(traj.t) - k)


# --------------------------------------------------------------------------- time step

def check_dt_bound() -> Check:
    """The refused-step bound equals the two-mass line's 2(√(1+ζ²) − ζ)/ω, and is the true limit."""
    from .sim.model import compile_model

    o = {"tether.topology": "line", "tether.nodes": 2, "robots.count": 2, "tether.arm_length_m": 1.0,
         "robots.mass_kg": 1e-3, "tether.damping_ratio": 0.3, "sim.dt_s": 1e-7,
         "sim.output_rate_hz": 1.0, "sim.control_rate_hz": 1.0, "sim.duration_s": 0.05}
    p = _problem(o)
    m = compile_model(p)
    mass = m.node_mass[0]
    k = m.EA[0] / m.rest_length0[0]
    w = math.sqrt(2.0 * k / mass)
    z = m.damping[0] / math.sqrt(2.0 * k * mass)
    expected = 2.0 * (math.sqrt(1.0 + z * z) - z) / w
    bound = m.stable_dt_s
    # refusal: a step 1 % above the bound is a ProblemError naming sim.dt_s and the bound
    refused = False
    try:
        compile_model(p.with_overrides({"sim.dt_s": 1.01 * bound}))
    except ProblemError as exc:
        refused = exc.path == "sim.dt_s" and f"{bound:.3g}" in str(exc)
    compile_model(p.with_overrides({"sim.dt_s": 0.99 * bound}))  # accepted
    # the bound is the real stability limit: opposite thrusts hold the line taut at s = F/k; the
    # released line settles there below the bound and keeps oscillating (limit cycle) above it
    F = 0.01
    settle = {}
    for f in (0.98, 1.02):
        sim = _sim_unchecked(p.with_overrides({"sim.dt_s": f * bound}))
        s = sim.state
        u = (s.pos[1] - s.pos[0]) / np.linalg.norm(s.pos[1] - s.pos[0])
        s.thrust[0], s.thrust[1] = -F * u, F * u
        sim._advance(6000)  # noqa: SLF001 — raw substeps: an unstable run is the point here
        settle[f] = float(abs(np.linalg.norm(s.pos[1] - s.pos[0]) - m.rest_length0[0] - F / k) / (F / k))
    stable = settle[0.98] < 1e-3 and settle[1.02] > 0.1
    return _check("dt_bound",
                  "stable-step bound of a 2-mass line equals 2(√(1+ζ²) − ζ)/ω, ω = √(2k/m); a larger"
                  " sim.dt_s is refused (ProblemError naming sim.dt_s and the bound)",
                  bound * 1e6, expected * 1e6, 1e-9 * expected * 1e6, "µs",
                  f"ζ = {z:.4f}, ω = {w:.5g} rad/s; refused at 1.01×: {refused}; |s − F/k|/(F/k) after 6000"
                  f" steps: {settle[0.98]:.2g} at 0.98×, {settle[1.02]:.2g} at 1.02× the bound",
                  extra_ok=refused and stable)


def _sim_unchecked(problem: Problem):
    from .sim.model import compile_model
    from .sim.simulator import Simulator

    return Simulator(problem, compile_model(problem, check_dt=False))


# --------------------------------------------------------------------------- runner

CHECKS: dict[str, Callable[[], Check]] = {
    "momentum_linear": check_momentum_linear,
    "momentum_angular": check_momentum_angular,
    "momentum_angular_frictionless": check_momentum_angular_frictionless,
    "energy_conservative": check_energy_conservative,
    "energy_conservative_nodes": check_energy_conservative_nodes,
    "energy_audit": check_energy_audit,
    "energy_audit_nodes": check_energy_audit_nodes,
    "energy_audit_physical": check_energy_audit_physical,
    "slack_time": check_slack_time,
    "slack_time_damped": check_slack_time_damped,
    "tension_wave": check_tension_wave,
    "hcw_drift": check_hcw_drift,
    "restitution_calibrated": check_restitution_calibrated,
    "restitution_flores": check_restitution_flores,
    "restitution_lankarani_nikravesh": check_restitution_lankarani_nikravesh,
    "sliding_friction": check_sliding_friction,
    "compression_force_free": check_compression_force_free,
    "grip_follow": check_grip_follow,
    "grip_release": check_grip_release,
    "grip_landing": check_grip_landing,
    "grip_limits": check_grip_limits,
    "friction_stick": check_friction_stick,
    "friction_slide": check_friction_slide,
    "rolling_sphere": check_rolling_sphere,
    "segment_once": check_segment_once,
    "reel_momentum_mass": check_reel_momentum_mass,
    "reel_audit": check_reel_audit,
    "reel_clutch": check_reel_clutch,
    "reel_stall": check_reel_stall,
    "reel_split_merge_stable": check_reel_split_merge_stable,
    "reel_restart": check_reel_restart,
    "dt_bound": check_dt_bound,
}


# Checks that fail because of a simulator defect found by this suite (tests mark them
# xfail(strict=True) with these reasons; the table flags them). Remove an entry when fixed.
KNOWN_FAILURES: dict[str, str] = {}


def run_checks(names: Iterable[str] | None = None) -> list[Check]:
    """Run the named checks (all by default), in table order. A case that raises becomes a failed
    Check carrying the error, so ``tetheropt validate`` always prints the whole table."""
    names = list(CHECKS) if names is None else list(names)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise TetheroptError(f"unknown check {unknown[0]!r} (known: {', '.join(CHECKS)})")
    out = []
    for name in names:
        try:
            out.append(CHECKS[name]())
        except (TetheroptError, AssertionError, FloatingPointError) as exc:
            out.append(Check(name, CHECKS[name].__doc__ or name, math.nan, math.nan, math.nan, "", False,
                             f"{type(exc).__name__}: {exc}"))
    _MOMENTUM_CACHE.clear()
    return out


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    if x == 0.0:
        return "0"
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.3e}"


def format_checks(checks: list[Check], notes: bool = True) -> str:
    """A plain-text table: name, measured, expected, tolerance, unit, pass/fail, then each law."""
    head = ("check", "measured", "expected", "± tolerance", "unit", "result")
    def verdict(c):
        if c.passed:
            return "pass" if c.name not in KNOWN_FAILURES else "pass (known defect fixed?)"
        return "FAIL (known defect)" if c.name in KNOWN_FAILURES else "FAIL"

    rows = [(c.name, _num(c.measured), _num(c.expected), _num(c.tolerance), c.unit, verdict(c)) for c in checks]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        out.append("  ".join((v.ljust(w) if i in (0, 4, 5) else v.rjust(w)) for i, (v, w) in enumerate(zip(r, widths))))
    n_fail = sum(not c.passed for c in checks)
    out.append("")
    out.append(f"{len(checks) - n_fail} of {len(checks)} checks passed" + (f", {n_fail} FAILED" if n_fail else ""))
    out.append("")
    for c in checks:
        out.append(f"{c.name}: {c.law}")
        if notes and c.note:
            out.append(f"    {c.note}")
        if not c.passed and c.name in KNOWN_FAILURES:
            out.append(f"    known defect: {KNOWN_FAILURES[c.name]}")
    return "\n".join(out)
