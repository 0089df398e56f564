"""Reels: momentum and mass, the energy audit, clutch, stall, split/merge, restart."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ...problem import Problem
from ..check import Check, make_check
from ..problems import base_problem, simulator


_REEL_RATE = 0.5  # m/s, the reel-in rate the cases command (reels.max_rate_m_s)


def _reel_line(nodes: int = 21, **extra) -> Problem:
    """A free 4 m 'line' of ``nodes`` nodes between 2 robots; each reels its 2 m half (2 m stored)."""
    o = {"tether.topology": "line", "tether.nodes": nodes, "tether.arm_length_m": 4.0, "robots.count": 2,
         "reels.enabled": True, "sim.dt_s": 5e-6}
    o.update(extra)
    return base_problem(o)


def _reel_sim(p: Problem, pull_n: float = 0.0):
    """The simulator of ``p``, its line stretched to carry ``pull_n`` at rest (what opposite thrusts
    of ``pull_n`` hold), and the unit vector from robot 0 to robot 1."""
    sim = simulator(p)
    s, m = sim.state, sim.model
    a, b = s.pos[m.robot_nodes[0]].copy(), s.pos[m.robot_nodes[1]].copy()
    u = (b - a) / np.linalg.norm(b - a)
    if pull_n > 0.0:  # every element to the strain T/EA; stowed nodes stay at their robots
        c = 0.5 * (a + b)
        s.pos[:] = c + (1.0 + pull_n / float(m.EA[0])) * (s.pos - c)
    return sim, u


def _reel_controller(u: np.ndarray, pull: Callable[[float], float], rate: Callable[[float], list]):
    """Robots 0 and 1 thrust apart along ∓u with ``pull(t)`` N each; the reels run at ``rate(t)`` m/s."""
    from ...sim.simulator import Command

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
    return make_check("reel_momentum_mass",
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
    return make_check("reel_audit",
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
    return make_check("reel_clutch",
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
    return make_check("reel_stall",
                      "a reel commanded to reel in at 0.5 m/s against a 30 N pull, stall 20 N: the arm does not"
                      " shorten while the tension at the reel exceeds the stall and starts within one output"
                      " interval of it falling to the stall (the pull ramps to 2 N); it never pulls more than the"
                      " stall (to the step's l̇ h / l); once the pull is 2 N it reels in at the commanded rate"
                      " (arm length rate over the last 0.3 s; exact to round-off)",
                      rate, _REEL_RATE, 1e-9, "m/s",
                      f"arm held at {A[0]:.4g} m for {t[i_move - 1]:.4g} s, reel tension {T[1]:.4g} →"
                      f" {T[i_below - 1]:.5g} N"
                      f" (pull {pull(t[i_move - 1]):.4g} N when it started); peak reel tension while reeling in"
                      f" {t_reel:.7g} N (bound {t_tol:.7g} N); last 0.3 s: tension"
                      f" {T[sel].min():.3g}-{T[sel].max():.3g}"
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
    return make_check("reel_split_merge_stable",
                      "reel-in from 2 m to reels.min_length_m 0.3 m and pay-out of the whole 2 m stored (0.25 m"
                      " elements, ±1 N holding the line taut, sim.dt_s = 5 µs as in the shipped problems): the arm"
                      " ends at 0.3 m and at 2 + 2 m exactly (its length and the sum of its rest lengths, to n ε L);"
                      " nodes stowed/let out = length reeled / nominal element; the element at the reel stays within"
                      " 0.5-2 × nominal; stable: audit ≤ 1e-3 of the motor's work, energy never above what was put in,"
                      " losses never negative, no tether node faster than 2 × the reel rate relative to the robot",
                      err, 0.0, tol, "m", "; ".join(rows), extra_ok=ok)


def check_reel_restart() -> Check:
    """restart() from a sample of a reeling run continues it: same state, same next samples."""
    from ...sim.simulator import restart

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
    return make_check("reel_restart",
                      "restart(problem, trajectory, t) from a sample of a reeling run (mid-slew, nodes taken in and"
                      " let out, no contact): positions, velocities, rest lengths, stowed counts, arm and"
                      " stored lengths"
                      " equal the sample's, and its run repeats the original's next samples: max |Δx| over 0.45 s"
                      " (to round-off, n ε L)",
                      dx, 0.0, tol, "m",
                      f"restart at t = {traj.t[k]:.4g} s, motor rates {motor[0]:.3g}, {motor[1]:.3g} m/s;"
                      f" state equal: {same}; arm length difference {dl:.2g} m, stowed count difference {dk};"
                      f" {changes} nodes taken in or let out after the restart; {n} samples compared",
                      extra_ok=same and dk == 0 and changes > 0 and n == len(traj.t) - k)
