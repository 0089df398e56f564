"""The reel-in problem: after the net has wrapped the target, each robot reels its tether in to pull
itself onto the target's surface, where its gripper closes (docking).

Direct multiple shooting in the style of :class:`~tetheropt.plan.transcription.MultipleShooting`
(scaled node states, piecewise-constant controls, one interval's SX derivatives mapped over the
intervals and placed: :class:`ReelInNLP`), with a Radau IIA collocation defect per interval: the
Hessian of an interval of two RK4 substeps costs ~70x the model's right-hand side (700 k against
10 k SX instructions for 4 robots; 300 ms per IPOPT iteration), a 2-stage collocation interval 2x.
Its own transcription because an interval's stage cost here needs both ends of the interval (the
reels' work), the docking points and the peak-tension bound are global variables, and the anchors
are parameters (``MultipleShooting``'s stage cost sees ``x_k`` only and its known states need an
explicit defect).

Reduced model (LVLH frame, SI)
------------------------------
- Robot ``r``: a point mass ``m = robots.mass_kg`` under HCW (``orbit.hcw_matrices``, mean motion
  ``n = orbit.mean_motion_rad_s``), its thrust ``F_r`` and its tether's pull ``−T_r e_r``.
- Tether ``r``: straight, taut and inextensible between the robot's centre ``x_r`` and its
  **anchor** ``a_r = c + R(q) b_r``, a point ``b_r`` fixed on the target's body (body frame centred on
  the target's centre of mass, as the simulator's). The anchor is where the arm touches the target
  nearest the robot (:meth:`ReelInStart.from_simulator`): the rest of the arm, wrapped around the
  target up to the hub, is assumed not to slide. ``e_r = (x_r − a_r)/|x_r − a_r|``.
- Reel: ``l̇_r = −u_r`` (``u_r > 0`` reels in), ``|u_r| ≤ reels.max_rate_m_s``,
  ``|u̇_r| ≤ reels.max_accel_m_s2``, ``l_r ≥ reels.min_length_m``. The tension ``T_r`` is a control (the reel motor's torque over the
  drum radius: the multiplier of the tether's constraint), ``T_min ≤ T_r ≤ T_max`` with
  ``T_max = min(reels.max_tension_n, robots.grip_strength_n, tether breaking load)/margin`` and
  ``T_min > 0`` small (the tether stays taut).
- Target: a rigid body (``target.mass_kg``, inertia ``target.polyhedron.inertia(mass)``) under HCW
  and the reactions ``+T_r e_r`` of the arms at the anchors: force ``Σ T_r e_r``, torque
  ``Σ b_r × Rᵀ T_r e_r`` in Euler's equations (``orbit.attitude_rates`` plus ``I⁻¹ τ``); the state
  carries its inertial angular velocity in body axes (as the approach planner's and the
  simulator's). ``target_fixed=True``: the target does not feel the arms (an infinitely heavy
  target, for closed-form checks).

The holonomic constraint ``|x_r − a_r| = l_r`` and its velocity form ``e_r·(ẋ_r − ȧ_r) = −u_r`` are
satisfied identically: the arm length is *eliminated*, ``l_r ≡ ρ_r = |x_r − a_r|``, and the reel rate
is the robot's radial speed, ``u_r ≡ −ρ̇_r = −e_r·(v_r − ȧ_r)``, a function of the state. The bounds on
``u_r`` and ``l_r`` are path constraints on the state. (Keeping ``l_r`` as a state with a
piecewise-constant control ``u_r`` and the two constraint forms at the nodes is degenerate: with the
tether inextensible the robot's radial speed *is* the reel rate, continuous under bounded tension,
so a reel rate held constant over intervals and matched at both ends of each interval forces the
same rate on every interval.) The plan's ``reel_rate`` on interval ``k`` is the mean
``(l_k − l_{k+1})/Δt`` (it integrates to the planned lengths at the nodes); the rate at the nodes,
``−ρ̇(x_k)``, is ``meta["reel_rate_nodes_m_s"]``.

Optimal control problem (``N`` intervals of ``Δt = t_f/N``, piecewise-constant ``F_r``, ``T_r``)
----------------------------------------------------------------------------------------------
- path, on each interval's end state: ``|F_r|² ≤ F_max²`` ("thrust bound"),
  ``|u_r| ≤ v_max`` ("reel rate"), ``ρ_r ≥ l_min`` ("arm length"), the reel motor's slew limit
  ``|u_r(x_{k+1}) − u_r(x_k)| ≤ reels.max_accel_m_s2 · Δt`` ("reel acceleration": a reel is no
  velocity source, the simulator's motor changes its rate at most that fast), the robot above the plane of its
  docking face, ``n_f·Rᵀ(x_r − c) − h_f ≥ min(r_robot, its start height)`` ("above docking face");
  with ``objective = "peak_tension"`` also ``T_r ≤ τ`` ("peak tension").
- arrival (``t = t_f``): each robot's centre at its docking point ``c + R(q) y_r``
  ("docking position"); its speed relative to the target's surface point below
  ``dock_speed_fraction · robots.grip_max_speed_m_s`` ("docking speed"). ``y_r`` is chosen by the
  optimiser on the docking face ``f_r``, ``y_r = p + r_robot n_f`` with ``p`` on the face polygon at
  least ``r_robot/2`` from its edges ("docking face", "docking face polygon"), or given
  (``docking_points``, body frame, fixed through ``lbx = ubx``). ``y_r`` (and ``τ``) are global
  decision variables; the anchors and docking faces are parameters.
- objectives: ``"time"`` (free final time, plus ``1e-5 ∫ Σ(|F|²/F_max² + T²/T_max²) dt`` so that
  the controls off the critical robot are unique), ``"energy"``
  (``∫ Σ_r |F_r|²/F_max² dt + Σ_r ∫ T_r u_r dt / (T_max v_max)``: thrust effort and the reels' work,
  fixed final time), ``"peak_tension"`` (``τ``, fixed final time).

A start whose robot moves along its arm a little faster than its reel (at most 25 % of the rate)
has that robot's rate bound relaxed on the first nodes (the thrust takes the excess out; the arm
slackens by millimetres); a faster one is refused. Robots that already grip ride with the target
(not planned, reel held); a start whose arms all grip, or touch nothing, is refused.

Docking face: among the faces through the anchor, the one the robot hangs over (largest
``n_f·(x_r − a_r)``); an anchor off the surface (the hub): the face the robot is most outside of.

Limits of the model: the free span is a straight massless line (no sag, no wave, no stretch:
``T/EA`` is 0.5 % at 100 N for the 1 mm cord) that may cross neither the target nor the other arms
(not checked); the wrapped part of the arm does not slide, so the anchors stay where they were at the
start (friction and the other arms' pull must hold them); the start is taut (a slack arm's slack
is not modelled: ``ReelInStart.slack_m`` reports it); the robots are points that touch the target
only at the docking point (the above-face row is the only keep-out); no reel inertia, drum
dynamics or clutch (the tension bound keeps the plan below the stall and clutch tensions); the
gripper's closing and the contact at docking are not modelled; tether and hub masses are neglected.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import PlanFailed, ProblemError
from ..orbit import (attitude_rates, hcw_matrices, hcw_stm, inertial_rate, quat_matrix, quat_matrix_entries,
                     torque_free_attitude)
from ..symbolic.model import RADAU_IIA
from .result import Plan
from .solver import DEFAULT_IPOPT, DEFAULT_WARM, SolverSettings, load_solver
from .transcription import CACHE, MultipleShooting, SolveResult, warm_start_point

OBJECTIVES = ("time", "energy", "peak_tension")
DEFAULT_MARGIN = 1.5  # T_max = min(reel stall, grip strength, breaking load) / margin
DEFAULT_MIN_TENSION_N = 0.1  # T_min: the arm stays taut (a thruster holds it against 10 % of a 1 N bound)
DOCK_SPEED_FRACTION = 0.5  # docking speed relative to the surface below this × robots.grip_max_speed_m_s
CONTACT_TOL_M = 0.01  # an arm node this close to the target's surface (beyond the tether's radius) touches it
TIME_REGULARIZATION = 1e-5  # "time": weight of ∫Σ(|F|²/F_max² + T²/T_max²) dt (unique controls off the critical robot)
# warm starts: a perturbed start moves the solution off the old active set; IPOPT's default warm
# options for the approach (mu 1e-9, pushes 1e-12) then take more iterations than a cold solve
# (4 robots, N = 40, robot positions +1 cm and velocities +2 cm/s: 91 against 40 cold,
# "time"); mu 1e-4 with pushes 1e-4 takes 24 ("time", cold 37) and 27 ("energy", cold 69; at 1e-3:
# 66, at 1e-2: 44). The first-order predictor (MultipleShooting.predict) costs 0.9-2.9 s on that problem and
# saves nothing: off unless asked for.
REEL_IN_WARM = {"mu_init": 1e-4, "warm_start_bound_push": 1e-4, "warm_start_bound_frac": 1e-4,
                "warm_start_slack_bound_push": 1e-4, "warm_start_slack_bound_frac": 1e-4,
                "warm_start_mult_bound_push": 1e-4}
# MUMPS's automatic ordering factors the reel-in's KKT matrix 3x slower than QAMD (4 robots,
# N = 80: 6.9 s against 2.3 s of linear solves in 48 iterations; N = 40: equal for "time", 1.6x for
# "energy"); used unless the solver file's [ipopt] sets mumps_pivot_order
REEL_IN_IPOPT = {"mumps_pivot_order": 6}
REEL_IN_MAX_ITER = 300  # unless the solver file sets [ipopt] max_iter: converging solves take 20-90
DEFAULT_STAGES = 2  # Radau IIA stages per interval (order 3)
EDGE_MARGIN_FRACTION = 0.5
# a start whose robot moves along its arm faster than its reel (by at most this × reels.max_rate_m_s):
# the rate bound is relaxed on the first nodes, shrinking linearly to the bound over twice the time
# the thrust needs to take the excess out (the arm slackens by ~excess²/(2 F_max/m): 7 mm for 0.07 m/s
# at 1 N on 3 kg); a larger excess is refused (the arm is going slack or slipping its clutch)
RATE_EXCESS_FRACTION = 0.25  # a free docking point's contact point stays this × robot radius inside its face


def _arr(name, value, shape, R=None):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"ReelInStart.{name}", f"must be numbers of shape {shape} (got {type(value).__name__})") from None
    want = tuple(R if s == "R" else s for s in shape)
    if a.shape != want:
        raise ProblemError(f"ReelInStart.{name}", f"must have shape {want} (got {a.shape})")
    if not np.all(np.isfinite(a)):
        raise ProblemError(f"ReelInStart.{name}", "must be finite")
    return a


@dataclass
class ReelInStart:
    """The state a reel-in starts from (LVLH, SI, at the simulator's time ``t0``).

    ``robot_pos``, ``robot_vel`` (R, 3); ``arm_length`` (R,) the tether deployed between each robot's
    reel and its anchor (rest length, m); ``anchor`` (R, 3) the anchors in LVLH at ``t0`` (points
    fixed on the target's body from then on); ``target_pos``, ``target_vel`` (3,) its centre of mass;
    ``target_quat`` (4,) body -> LVLH, scalar first; ``target_omega`` (3,) rad/s its angular velocity
    relative to LVLH in body axes (as :class:`tetheropt.sim.Observation` and problem files).

    Optional: ``anchor_node`` (R,) the simulator node of each anchor (−1: given by hand),
    ``wrapped_length`` (R,) rest length of the arm from the anchor to the hub, ``gripped`` (R,) robots
    whose gripper already holds (they ride with the target and are not planned), ``reel_speed`` (R,)
    m/s the reel motors' rates at ``t0`` (see :meth:`matched_to_reels`), ``source`` (how to rebuild the simulator: ``{"trajectory": path,
    "t_s": t}``), ``simulator`` (the :class:`~tetheropt.sim.Simulator` it was read from, not saved).
    """

    robot_pos: np.ndarray
    robot_vel: np.ndarray
    arm_length: np.ndarray
    anchor: np.ndarray
    target_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    target_omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t0: float = 0.0
    anchor_node: np.ndarray | None = None
    wrapped_length: np.ndarray | None = None
    gripped: np.ndarray | None = None
    reel_speed: np.ndarray | None = None
    source: dict = field(default_factory=dict)
    simulator: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        rp = np.asarray(self.robot_pos)
        if rp.ndim != 2 or rp.shape[1:] != (3,) or rp.shape[0] < 1:
            raise ProblemError("ReelInStart.robot_pos", f"must have shape (R, 3), R >= 1 (got {rp.shape})")
        R = rp.shape[0]
        self.robot_pos = _arr("robot_pos", self.robot_pos, ("R", 3), R)
        self.robot_vel = _arr("robot_vel", self.robot_vel, ("R", 3), R)
        self.arm_length = _arr("arm_length", self.arm_length, ("R",), R)
        self.anchor = _arr("anchor", self.anchor, ("R", 3), R)
        self.target_pos = _arr("target_pos", self.target_pos, (3,))
        self.target_vel = _arr("target_vel", self.target_vel, (3,))
        self.target_quat = _arr("target_quat", self.target_quat, (4,))
        self.target_omega = _arr("target_omega", self.target_omega, (3,))
        nq = float(np.linalg.norm(self.target_quat))
        if abs(nq - 1.0) > 1e-6:
            raise ProblemError("ReelInStart.target_quat", f"must be a unit quaternion (norm {nq:.6g})")
        if np.any(self.arm_length <= 0):
            raise ProblemError("ReelInStart.arm_length", f"must be > 0 (got {self.arm_length.tolist()})")
        self.anchor_node = (np.full(R, -1, np.int64) if self.anchor_node is None
                            else np.asarray(self.anchor_node, np.int64).reshape(R))
        self.gripped = np.zeros(R, bool) if self.gripped is None else np.asarray(self.gripped, bool).reshape(R)
        if self.wrapped_length is not None:
            self.wrapped_length = np.asarray(self.wrapped_length, float).reshape(R)
        if self.reel_speed is not None:
            self.reel_speed = _arr("reel_speed", self.reel_speed, ("R",), R)
        self.t0 = float(self.t0)

    @property
    def robots(self) -> int:
        return int(self.robot_pos.shape[0])

    def chord_m(self) -> np.ndarray:
        """(R,) m, straight distance from each robot's centre to its anchor."""
        return np.linalg.norm(self.robot_pos - self.anchor, axis=1)

    def slack_m(self) -> np.ndarray:
        """(R,) m, deployed length beyond the chord (> 0: the arm is slack; the model assumes taut)."""
        return self.arm_length - self.chord_m()

    def subset(self, keep) -> "ReelInStart":
        """The start of the robots ``keep`` (a mask or indices) only."""
        keep = np.asarray(keep)
        pick = (lambda a: None if a is None else np.asarray(a)[keep])
        return ReelInStart(robot_pos=self.robot_pos[keep], robot_vel=self.robot_vel[keep],
                           arm_length=self.arm_length[keep], anchor=self.anchor[keep], target_pos=self.target_pos,
                           target_vel=self.target_vel, target_quat=self.target_quat, target_omega=self.target_omega,
                           t0=self.t0, anchor_node=pick(self.anchor_node), wrapped_length=pick(self.wrapped_length),
                           gripped=pick(self.gripped), reel_speed=pick(self.reel_speed), source=dict(self.source),
                           simulator=self.simulator)

    def radial_speed(self, n: float = 0.0) -> np.ndarray:
        """(R,) m/s, each robot's speed away from its anchor (−ρ̇ is the reel rate of a taut arm)."""
        Rm = _rotation(self.target_quat)
        Om = Rm @ self.target_omega  # relative to LVLH, LVLH axes
        rel = self.robot_pos - self.anchor
        e = rel / np.linalg.norm(rel, axis=1, keepdims=True)
        va = self.target_vel + np.cross(Om, self.anchor - self.target_pos)
        return np.einsum("ij,ij->i", e, self.robot_vel - va)

    def matched_to_reels(self, robot_mass: float, target_mass: float, inertia, slack_tol_m: float = 0.01):
        """The start with each taut arm's robot moving along it at its reel motor's rate
        (``reel_speed``), and the change in ``impulse_n_s`` (R,) (N s, + pulls the robot in).

        A reel motor is slew-limited, so a plan must begin at the rate it turns at; the tether is
        stiff (1 mm cord over 2 m: k ≈ 10⁴ N/m, with a 3 kg robot an axial mode of ~57 rad/s) and
        brings the robot's speed along a taut arm to the reel's rate within a few hundredths of a
        second. The start takes it there at once: an impulse J along the arm between the robot and
        the anchor, ``J = m_eff (ρ̇ + u_reel)``, ``1/m_eff = 1/m + 1/M + |I^{-1/2} (b × e)|²`` (robot,
        target translation, target rotation about the anchor's lever ``b``), which keeps the linear
        and angular momentum. Only a pull: a robot that approaches its anchor faster than its reel
        takes in is left alone (its arm goes slack), and so are arms slack by more than
        ``slack_tol_m``."""
        if self.reel_speed is None:
            return self, np.zeros(self.robots)
        Rm = _rotation(self.target_quat)
        I_inv = np.linalg.inv(np.asarray(inertia, float))
        out = dataclasses.replace(self, robot_vel=self.robot_vel.copy(), target_vel=self.target_vel.copy(),
                                  target_omega=self.target_omega.copy(), source=dict(self.source))
        J = np.zeros(self.robots)
        for r in range(self.robots):
            if self.slack_m()[r] > slack_tol_m or self.gripped[r]:
                continue
            rel = out.robot_pos[r] - out.anchor[r]
            e = rel / np.linalg.norm(rel)
            bxe = np.cross(Rm.T @ (out.anchor[r] - out.target_pos), Rm.T @ e)  # body axes
            inv_m = 1.0 / robot_mass + 1.0 / target_mass + float(bxe @ I_inv @ bxe)
            rho_dot = float(out.radial_speed()[r])
            J[r] = min(0.0, -(rho_dot + self.reel_speed[r]) / inv_m)  # (< 0: towards the anchor; a tether only pulls)
            out.robot_vel[r] += J[r] * e / robot_mass
            out.target_vel -= J[r] * e / target_mass
            out.target_omega -= I_inv @ bxe * J[r]  # (the rate relative to LVLH changes as the inertial one)
        return out, -J

    def anchors_body(self) -> np.ndarray:
        """(R, 3) m, the anchors in the target's body frame (centred on its centre of mass)."""
        Rm = _rotation(self.target_quat)
        return (self.anchor - self.target_pos) @ Rm

    # ---- from the simulator -----------------------------------------------------------------
    @classmethod
    def from_simulator(cls, sim, contact_tol_m: float = CONTACT_TOL_M) -> "ReelInStart":
        """The start of a reel-in from a simulator's current state.

        Each robot's anchor: walking its free arm (``sim.model.arm_nodes[r, reel_k[r]+1:]``, the
        nodes not stowed on its reel) from the hub outward, the last node within ``contact_tol_m``
        (plus the tether's and the edges' radii) of the target's surface, projected onto the
        surface; the hub when no node of that arm touches. Its deployed length is the observed
        ``arm_length`` (reel to hub) less the rest length from the anchor node to the hub.
        Raises :class:`~tetheropt.errors.PlanFailed` when no arm touches the target."""
        obs = sim.observe()
        model, problem = sim.model, sim.problem
        poly = problem.target.polyhedron
        if poly is None:
            raise PlanFailed(f"the target has no shape (target.shape = 'none') at t = {obs.t:.4g} s: nothing to reel against")
        arm_nodes = np.asarray(model.arm_nodes, np.int64)
        R = arm_nodes.shape[0]
        reel_k = np.asarray(getattr(sim.state, "reel_k", np.zeros(R, np.int64)), np.int64).reshape(R)
        q = np.asarray(obs.target_quat, float)
        Rm = _rotation(q)
        com = np.asarray(poly.centroid, float)
        body = (np.asarray(obs.node_pos, float) - obs.target_pos) @ Rm  # (nodes, 3), centred on the CoM
        dist, normal = poly.signed_distance(body + com)
        tol = float(contact_tol_m) + 0.5 * problem.tether.diameter_m + problem.target.edge_radius_m
        edge_of = {}
        for ie, (i, j) in enumerate(np.asarray(model.edges, np.int64)):
            edge_of[(int(i), int(j))] = edge_of[(int(j), int(i))] = ie
        rest = np.asarray(sim.state.rest, float)
        arm_len_obs = np.asarray(getattr(obs, "arm_length", np.zeros(R)), float).reshape(R)
        anchors, nodes, wrapped, deployed = np.zeros((R, 3)), np.full(R, -1, np.int64), np.zeros(R), np.zeros(R)
        touched_any = False
        for r in range(R):
            row = [int(n) for n in arm_nodes[r, reel_k[r] + 1:] if n >= 0]  # robot side first, hub last
            if not row:
                raise PlanFailed(f"robot {r}'s arm is wholly stowed on its reel at t = {obs.t:.4g} s: nothing to reel against")
            from_hub = row[::-1]
            touching = [n for n in from_hub if dist[n] <= tol]
            node = touching[-1] if touching else from_hub[0]
            touched_any |= bool(touching)
            if touching:  # project onto the surface (outside: the closest point; inside: the nearest face)
                b = body[node] - dist[node] * normal[node]
            else:
                b = body[node]
            anchors[r] = obs.target_pos + Rm @ b
            nodes[r] = node
            # rest length from the anchor node to the hub along the arm
            k0 = from_hub.index(node)
            w = 0.0
            for a_, b_ in zip(from_hub[:k0], from_hub[1:k0 + 1]):
                ie = edge_of.get((a_, b_))
                if ie is not None:
                    w += rest[ie]
            wrapped[r] = w
            if arm_len_obs[r] > 0:
                deployed[r] = arm_len_obs[r] - w
            else:  # (an observation without arm lengths: the rest lengths from the reel to the anchor)
                full = [int(arm_nodes[r, 0])] + row
                kk = full.index(node)
                deployed[r] = sum(rest[edge_of[(a_, b_)]] for a_, b_ in zip(full[:kk], full[1:kk + 1])
                                  if (a_, b_) in edge_of)
        if not touched_any:
            raise PlanFailed(f"no arm touches the target at t = {obs.t:.4g} s: nothing to reel against"
                             f" (no free arm node within {tol:.3g} m of its surface)")
        chord = np.linalg.norm(obs.robot_pos - anchors, axis=1)
        deployed = np.where(deployed > 0, deployed, chord)
        return cls(robot_pos=obs.robot_pos, robot_vel=obs.robot_vel, arm_length=deployed, anchor=anchors,
                   target_pos=obs.target_pos, target_vel=obs.target_vel, target_quat=q / np.linalg.norm(q),
                   target_omega=obs.target_omega, t0=float(obs.t), anchor_node=nodes, wrapped_length=wrapped,
                   gripped=np.asarray(obs.grip).astype(bool), simulator=sim,
                   reel_speed=(np.asarray(sim.state.reel_speed, float).copy() if hasattr(sim.state, "reel_speed")
                               else None))

    @classmethod
    def from_trajectory(cls, problem, trajectory, t_s: float, contact_tol_m: float = CONTACT_TOL_M) -> "ReelInStart":
        """The start at sample time ``t_s`` of a trajectory (a :class:`~tetheropt.sim.Trajectory` or the
        path of its HDF5 file): the simulator rebuilt there (``tetheropt.sim.restart``)."""
        from ..sim import restart
        from ..sim.trajectory import Trajectory

        path = None
        if not hasattr(trajectory, "node_pos"):
            path = str(trajectory)
            trajectory = Trajectory.load(path)
        sim = restart(problem, trajectory, float(t_s))
        st = cls.from_simulator(sim, contact_tol_m)
        st.source = {"trajectory": path, "t_s": float(t_s)} if path else {"t_s": float(t_s)}
        return st


def as_start(problem, start, contact_tol_m: float = CONTACT_TOL_M) -> ReelInStart:
    """``start`` as a :class:`ReelInStart`: itself, a Simulator's state, or a ``(Trajectory, t_s)`` pair."""
    if isinstance(start, ReelInStart):
        return start
    if isinstance(start, tuple) and len(start) == 2:
        return ReelInStart.from_trajectory(problem, start[0], start[1], contact_tol_m)
    if hasattr(start, "observe") and hasattr(start, "model") and hasattr(start, "state"):
        return ReelInStart.from_simulator(start, contact_tol_m)
    raise ProblemError("start", "must be a ReelInStart, a tetheropt.sim.Simulator or a (Trajectory, t_s) pair"
                                f" (got {type(start).__name__})")

# ---- the reduced model ------------------------------------------------------------------------
def _rotation(q) -> np.ndarray:
    """Rotation matrix body -> LVLH of the quaternion ``q`` (scalar first) after normalising it."""
    q = np.asarray(q, float)
    return quat_matrix(q / np.linalg.norm(q))


class ReelInModel:
    """The reduced reel-in model (module docstring) as CasADi Functions.

    State ``x`` (LVLH, SI)::

        robot_pos (R, 3), robot_vel (R, 3), target_pos (3), target_vel (3), target_quat (4, body ->
        LVLH, scalar first), target_omega (3, rad/s, inertial, body axes)

    Control ``u = [F/F_s (R·3), T/T_s (R)]`` (scaled: ``F_s = F_max``, ``T_s = T_max``); parameter
    ``b`` (R·3): the anchors in the target's body frame (centred on its centre of mass).

    ``f(x, u, b) -> ẋ``; ``geometry(x, b, y) -> (length ρ (R), reel rate −ρ̇ (R), anchors (R, 3),
    directions e (R, 3), docking points (R, 3) and the robots' velocities relative to them (R, 3),
    LVLH)`` with ``y`` (R·3) the docking points in the body frame.
    """

    def __init__(self, R: int, robot_mass: float, target_mass: float, inertia, n: float, target_fixed: bool,
                 F_scale: float, T_scale: float):
        self.R, self.m, self.M = int(R), float(robot_mass), float(target_mass)
        self.inertia = np.asarray(inertia, float)
        self.inv_inertia = np.linalg.inv(self.inertia)
        self.n, self.target_fixed = float(n), bool(target_fixed)
        self.F_scale, self.T_scale = float(F_scale), float(T_scale)
        self.key = (self.R, self.m, self.M, tuple(np.round(self.inertia, 12).ravel()), self.n, self.target_fixed,
                    self.F_scale, self.T_scale)
        R3 = 3 * self.R
        o = 2 * R3
        self.slices = {"robot_pos": slice(0, R3), "robot_vel": slice(R3, 2 * R3), "target_pos": slice(o, o + 3),
                       "target_vel": slice(o + 3, o + 6), "target_quat": slice(o + 6, o + 10),
                       "target_omega": slice(o + 10, o + 13)}
        self.nx = o + 13
        self.nu = 4 * self.R
        self.np = R3
        self.node_mass_kg = np.full(self.R, self.m)
        self._build()

    def parts(self, x):
        R = self.R
        d = {k: x[s] for k, s in self.slices.items()}
        d["pos"] = ca.reshape(d["robot_pos"], 3, R)
        d["vel"] = ca.reshape(d["robot_vel"], 3, R)
        d["Rm"] = ca.vertcat(*[ca.horzcat(*row) for row in quat_matrix_entries(d["target_quat"])])
        # the target's angular velocity relative to LVLH, in LVLH axes: R ω − n ẑ
        d["Omega"] = ca.mtimes(d["Rm"], d["target_omega"]) - ca.vertcat(0, 0, self.n)
        return d

    def arms(self, d, b):
        """Per robot: (anchor in LVLH, unit vector e anchor -> robot, length ρ, reel rate −ρ̇, R b)."""
        bb = ca.reshape(b, 3, self.R)
        c, V, Rm, Om = d["target_pos"], d["target_vel"], d["Rm"], d["Omega"]
        out = []
        for r in range(self.R):
            rb = ca.mtimes(Rm, bb[:, r])
            a = c + rb
            rel = d["pos"][:, r] - a
            rho = ca.sqrt(ca.sumsqr(rel))
            e = rel / rho
            out.append((a, e, rho, -ca.dot(e, d["vel"][:, r] - (V + ca.cross(Om, rb))), rb))
        return out

    def surface_velocity(self, d, y_body):
        """LVLH position and velocity of the body-fixed point ``y_body`` (3,)."""
        ry = ca.mtimes(d["Rm"], y_body)
        return d["target_pos"] + ry, d["target_vel"] + ca.cross(d["Omega"], ry)

    def _build(self):
        R, nx, nu = self.R, self.nx, self.nu
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        b = ca.SX.sym("b", self.np)
        A, _ = hcw_matrices(self.n)
        A3 = ca.DM(A[3:6, :])
        d = self.parts(x)
        arms = self.arms(d, b)
        bb = ca.reshape(b, 3, R)
        F = ca.reshape(u[0:3 * R], 3, R) * self.F_scale
        T = u[3 * R:4 * R] * self.T_scale
        acc, ft, tau = [], ca.SX.zeros(3), ca.SX.zeros(3)
        for r in range(R):
            e = arms[r][1]
            acc.append(ca.mtimes(A3, ca.vertcat(d["pos"][:, r], d["vel"][:, r])) + (F[:, r] - T[r] * e) / self.m)
            ft = ft + T[r] * e
            tau = tau + ca.cross(bb[:, r], ca.mtimes(d["Rm"].T, T[r] * e))
        c, V, q, w = d["target_pos"], d["target_vel"], d["target_quat"], d["target_omega"]
        acc_t = ca.mtimes(A3, ca.vertcat(c, V))
        dq, dw = attitude_rates(q, w, self.inertia, self.inv_inertia, self.n)
        dw = ca.vertcat(*dw)
        if not self.target_fixed:
            acc_t = acc_t + ft / self.M
            dw = dw + ca.mtimes(ca.DM(self.inv_inertia), tau)
        xdot = ca.vertcat(d["robot_vel"], *acc, V, acc_t, *dq, dw)
        self.f = ca.Function("f", [x, u, b], [xdot], ["x", "u", "b"], ["xdot"])
        y = ca.SX.sym("y", 3 * R)
        yy = ca.reshape(y, 3, R)
        dock = [self.surface_velocity(d, yy[:, r]) for r in range(R)]
        self.geometry = ca.Function(
            "geometry", [x, b, y],
            [ca.vertcat(*[a[2] for a in arms]), ca.vertcat(*[a[3] for a in arms]),
             ca.horzcat(*[a[0] for a in arms]).T, ca.horzcat(*[a[1] for a in arms]).T,
             ca.horzcat(*[p for p, _ in dock]).T,
             ca.horzcat(*[d["vel"][:, r] - dock[r][1] for r in range(R)]).T],
            ["x", "b", "y"], ["length", "reel_rate", "anchor", "direction", "dock", "dock_rel_vel"])




class ReelInNLP:
    """The reel-in OCP of one structure (model, intervals, objective, target shape, Radau stages).

    Decision vector ``w = [X̃ (N+1)·nx, C̃ N·nc, U N·nu, G̃ ng, t_f]``: the scaled states at the
    shooting nodes (``x = X̃ ∘ xs``; the first fixed to the start through ``lbx = ubx``), the Radau
    IIA stages before each interval's end (``nc = (stages − 1)·nx``), the piecewise-constant scaled
    controls, the global variables ``G`` (the docking points ``y`` (R·3, body frame) and, for
    "peak_tension", the bound ``τ``), and the final time (fixed: ``lbx = ubx``). Parameters
    ``P = [b (R·3), n_f (R·3), h_f (R), xs (nx), gs (ng)]``: anchors and docking faces (body frame),
    state and global scales: numbers at solve time, so that one built NLP serves every start.

    Each interval ``k`` sees ``z_k = [x̃_k, c̃_k, u_k, x̃_{k+1}, G̃, t_f]``; its rows are the Radau
    IIA collocation equations (a one-step implicit integrator of order ``2·stages − 1``; the
    multiple-shooting continuity of the interval) and the path rows on ``x_{k+1}``; its stage cost may
    use both ends (the reels' work ``T_k (ρ_k − ρ_{k+1})``). One interval's rows and cost are
    differentiated once (SX), mapped over the intervals and placed with constant index arrays (the
    constraint Jacobian and the Lagrangian's Hessian, as ``MultipleShooting.structured_derivatives``;
    shared entries of consecutive intervals, ``G`` and ``t_f`` summed).
    """

    def __init__(self, model: ReelInModel, N: int, objective: str, face_n, face_h, robot_radius: float,
                 v_max: float, stages: int, settings: SolverSettings):
        t_build = time.perf_counter()
        self.model, self.N, self.objective, self.stages = model, int(N), objective, int(stages)
        if stages not in RADAU_IIA or stages < 2:
            raise ProblemError("stages", f"Radau IIA stages must be 2 or 3 (got {stages})")
        m, R, N = model, model.R, self.N
        nx, nu = m.nx, m.nu
        self.nx, self.nu = nx, nu
        self.peak = objective == "peak_tension"
        self.ng_glob = ngl = 3 * R + (1 if self.peak else 0)
        self.nc = nc = (stages - 1) * nx
        self.n_par = 3 * R + 3 * R + R + nx + ngl
        self.nzl = nzl = 2 * nx + nc + nu + ngl + 1
        face_n, face_h = np.asarray(face_n, float), np.asarray(face_h, float)
        self.n_faces = F = len(face_h)
        self.ipopt_options = dict(settings.ipopt)
        self.warm_options = dict(settings.warm_start)

        # ---- one interval ----
        z = ca.SX.sym("z", nzl)
        p = ca.SX.sym("P", self.n_par)
        b, nf, hf = p[0:3 * R], ca.reshape(p[3 * R:6 * R], 3, R), p[6 * R:7 * R]
        xs, gs = p[7 * R:7 * R + nx], p[7 * R + nx:]
        xk = z[0:nx] * xs
        cst = [z[nx + j * nx:nx + (j + 1) * nx] * xs for j in range(stages - 1)]
        o = nx + nc
        u = z[o:o + nu]
        xk1 = z[o + nu:o + nu + nx] * xs
        G = z[o + nu + nx:o + nu + nx + ngl] * gs
        tf = z[nzl - 1]
        dt = tf / N
        A_r = RADAU_IIA[stages][0]
        X = cst + [xk1]
        fs = [m.f(Xj, u, b) for Xj in X]
        dyn = [(X[j] - xk - dt * sum(float(A_r[j][l]) * fs[l] for l in range(stages))) / xs for j in range(stages)]
        d1 = m.parts(xk1)
        arms1 = m.arms(d1, b)
        Fs = ca.reshape(u[0:3 * R], 3, R)
        Ts = u[3 * R:4 * R]
        rows, groups = [], []
        rows.append(ca.sum1(Fs ** 2).T)
        groups.append(("thrust bound", R))
        rows.append(ca.vertcat(*[a[3] for a in arms1]))
        groups.append(("reel rate", R))
        rows.append(ca.vertcat(*[a[2] for a in arms1]))
        groups.append(("arm length", R))
        arms0 = m.arms(m.parts(xk), b)
        rows.append(ca.vertcat(*[(arms1[r][3] - arms0[r][3]) / dt for r in range(R)]))
        groups.append(("reel acceleration", R))
        rows.append(ca.vertcat(*[ca.dot(nf[:, r], ca.mtimes(d1["Rm"].T, d1["pos"][:, r] - d1["target_pos"])) - hf[r]
                                 for r in range(R)]))
        groups.append(("above docking face", R))
        if self.peak:
            rows.append(Ts * m.T_scale - G[3 * R])
            groups.append(("peak tension", R))
        self.path_groups = groups
        self.n_path = sum(s_ for _, s_ in groups)
        reg = TIME_REGULARIZATION * (ca.sumsqr(Fs) + ca.sumsqr(Ts)) * dt
        if objective == "time":
            lk = reg
        elif objective == "energy":
            rho0 = ca.vertcat(*[a[2] for a in arms0])
            rho1 = ca.vertcat(*[a[2] for a in arms1])
            lk = ca.sumsqr(Fs) * dt + ca.dot(Ts, rho0 - rho1) / float(v_max)  # (T/T_max)·Δl / v_max
        else:
            lk = G[3 * R] / m.T_scale * dt / tf + reg  # Σ = τ / T_max
        gk = ca.vertcat(*dyn, *rows)
        self.n_dyn = stages * nx
        self.nrow = nrow = self.n_dyn + self.n_path
        self.interval = ca.Function("interval", [z, p], [gk, lk])

        # ---- terminal: x_N and G ----
        zt = ca.SX.sym("zt", nx + ngl)
        xN = zt[0:nx] * xs
        Gt = zt[nx:] * gs
        dN = m.parts(xN)
        yy = ca.reshape(Gt[0:3 * R], 3, R)
        tg, tgroups = [], []
        dock = [m.surface_velocity(dN, yy[:, r]) for r in range(R)]
        tg.append(ca.vertcat(*[dN["pos"][:, r] - dock[r][0] for r in range(R)]))
        tgroups.append(("docking position", 3 * R))
        tg.append(ca.vertcat(*[ca.sumsqr(dN["vel"][:, r] - dock[r][1]) for r in range(R)]))
        tgroups.append(("docking speed", R))
        tg.append(ca.vertcat(*[ca.dot(nf[:, r], yy[:, r]) - hf[r] for r in range(R)]))
        tgroups.append(("docking face", R))
        tg.append(ca.vertcat(*[ca.mtimes(ca.DM(face_n), yy[:, r] - robot_radius * nf[:, r]) - ca.DM(face_h)
                               for r in range(R)]))
        tgroups.append(("docking face polygon", R * F))
        gt = ca.vertcat(*tg)
        self.terminal = ca.Function("terminal", [zt, p], [gt])
        self.terminal_groups = tgroups
        self.n_term = gt.shape[0]

        # ---- layout ----
        self.offsets = {"X": 0, "C": (N + 1) * nx}
        self.offsets["U"] = self.offsets["C"] + N * nc
        self.offsets["G"] = self.offsets["U"] + N * nu
        self.offsets["T"] = self.offsets["G"] + ngl
        self.nw = nw = self.offsets["T"] + 1
        self.ng = N * nrow + self.n_term
        oC, oU, oG = self.offsets["C"], self.offsets["U"], self.offsets["G"]
        self._idx = [np.r_[k * nx:(k + 1) * nx, oC + k * nc:oC + (k + 1) * nc, oU + k * nu:oU + (k + 1) * nu,
                           (k + 1) * nx:(k + 2) * nx, oG:oG + ngl, [nw - 1]].astype(int) for k in range(N)]
        self._tidx = np.r_[N * nx:(N + 1) * nx, oG:oG + ngl].astype(int)
        names = ["dynamics (collocation)"] + [g_ for g_, _ in groups] + [g_ for g_, _ in tgroups]
        gid = np.concatenate([np.zeros(self.n_dyn, int)] + [np.full(s_, 1 + i) for i, (_, s_) in enumerate(groups)])
        tid = np.concatenate([np.full(s_, 1 + len(groups) + i) for i, (_, s_) in enumerate(tgroups)])
        self.group_names = names
        self.row_group = np.concatenate([np.tile(gid, N), tid])

        # ---- the NLP (MX over the mapped SX functions) ----
        w = ca.MX.sym("w", nw)
        P = ca.MX.sym("P", self.n_par)
        Zsel = np.concatenate(self._idx)
        Zl = ca.reshape(w[Zsel.tolist()], nzl, N)
        gm, lm = self.interval.map(N, settings.map_mode)(Zl, ca.repmat(P, 1, N))
        g = ca.vertcat(ca.vec(gm), self.terminal(w[self._tidx.tolist()], P))
        J = ca.sum2(lm) + (w[nw - 1] if objective == "time" else 0)
        self._nlp = {"x": w, "p": P, "f": J, "g": g}
        self._zsel = Zsel
        self.derivatives = self._structured_derivatives(settings.map_mode)  # (MultipleShooting.predict reads it)
        self._solvers: dict = {}
        self.nlpsol(False)
        self.build_s = time.perf_counter() - t_build

    def _structured_derivatives(self, map_mode) -> dict:
        """Constraint Jacobian and Lagrangian Hessian assembled from one interval's SX derivatives."""
        N, nzl, nrow, nw = self.N, self.nzl, self.nrow, self.nw
        z = ca.SX.sym("z", nzl)
        p = ca.SX.sym("P", self.n_par)
        sig = ca.SX.sym("sigma")
        lam = ca.SX.sym("lam", nrow)
        gk, lk = self.interval(z, p)
        fj = ca.Function("interval_jacobian", [z, p], [ca.jacobian(gk, z)])
        fh = ca.Function("interval_hessian", [z, p, sig, lam], [ca.hessian(sig * lk + ca.dot(lam, gk), z)[0]])
        zt = ca.SX.sym("zt", len(self._tidx))
        gt = self.terminal(zt, p)
        lt = ca.SX.sym("lt", self.n_term)
        ftj = ca.Function("terminal_jacobian", [zt, p], [ca.jacobian(gt, zt)])
        fth = ca.Function("terminal_hessian", [zt, p, lt], [ca.hessian(ca.dot(lt, gt), zt)[0]])

        w = ca.MX.sym("w", nw)
        P = ca.MX.sym("P", self.n_par)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        Zl = ca.reshape(w[self._zsel.tolist()], nzl, N)
        PP = ca.repmat(P, 1, N)
        L = ca.reshape(lam_g[0:N * nrow], nrow, N)
        Jm = fj.map(N, map_mode)(Zl, PP)
        Hm = fh.map(N, map_mode)(Zl, PP, lam_f, L)
        wt = w[self._tidx.tolist()]
        nt = self.n_term
        Jt = ftj(wt, P)
        Ht = fth(wt, P, lam_g[self.ng - nt:])
        jr, jc = (np.asarray(v, int) for v in fj.sparsity_out(0).get_triplet())
        hr, hc = (np.asarray(v, int) for v in fh.sparsity_out(0).get_triplet())
        tr, tc = (np.asarray(v, int) for v in ftj.sparsity_out(0).get_triplet())
        thr, thc = (np.asarray(v, int) for v in fth.sparsity_out(0).get_triplet())
        Jrows, Jcols, Hrows, Hcols, Hsrc = [], [], [], [], []
        for k in range(N):
            idx = self._idx[k]
            Jrows.append(k * nrow + jr)
            Jcols.append(idx[jc])
            gr, gc = idx[hr], idx[hc]
            up = gr <= gc
            Hrows.append(gr[up]); Hcols.append(gc[up]); Hsrc.append(k * len(hr) + np.nonzero(up)[0])  # noqa: E702
        Jrows.append(self.ng - nt + tr)
        Jcols.append(self._tidx[tc])
        gr, gc = self._tidx[thr], self._tidx[thc]
        up = gr <= gc
        Hrows.append(gr[up]); Hcols.append(gc[up]); Hsrc.append(N * len(hr) + np.nonzero(up)[0])  # noqa: E702
        nHloc = N * len(hr) + len(thr)
        Jrows, Jcols = np.concatenate(Jrows), np.concatenate(Jcols)
        spJ, mJ = ca.Sparsity.triplet(self.ng, nw, Jrows.tolist(), Jcols.tolist(), True)
        inv = np.empty(spJ.nnz(), int)
        inv[np.asarray(mJ, int)] = np.arange(len(Jrows))
        J_nz = ca.vertcat(Jm.nz[list(range(N * len(jr)))], Jt.nz[list(range(len(tr)))])
        Jmat = ca.MX(spJ, J_nz[inv.tolist()])
        Hrows, Hcols, Hsrc = np.concatenate(Hrows), np.concatenate(Hcols), np.concatenate(Hsrc)
        spH, mH = ca.Sparsity.triplet(nw, nw, Hrows.tolist(), Hcols.tolist(), True)
        S = ca.DM.triplet(list(map(int, mH)), Hsrc.tolist(), ca.DM.ones(len(Hsrc)), spH.nnz(), nHloc)
        H_nz = ca.vertcat(Hm.nz[list(range(N * len(hr)))], Ht.nz[list(range(len(thr)))])
        Hmat = ca.MX(spH, ca.mtimes(S, H_nz))
        g_fun = ca.Function("g", [self._nlp["x"], self._nlp["p"]], [self._nlp["g"]])
        jac = ca.Function("nlp_jac_g", [w, P], [g_fun(w, P), Jmat], ["x", "p"], ["g", "jac_g_x"])
        hess = ca.Function("nlp_hess_l", [w, P, lam_f, lam_g], [Hmat], ["x", "p", "lam_f", "lam_g"],
                           ["triu_hess_gamma_x_x"])
        return {"jac_g": jac, "hess_lag": hess}

    def nlpsol(self, warm: bool) -> ca.Function:
        """The cold (``warm=False``) or warm-start nlpsol of this NLP (the warm one reuses the cold one's
        derivative Functions)."""
        if warm not in self._solvers:
            opts = dict(self.ipopt_options)
            extra = dict(self.derivatives)
            if warm:
                opts.update(self.warm_options)
                opts["warm_start_init_point"] = "yes"
                cold = self.nlpsol(False)
                extra["grad_f"] = cold.get_function("nlp_grad_f")
            self._solvers[warm] = ca.nlpsol("reel_in_warm" if warm else "reel_in", "ipopt", self._nlp,
                                            {"ipopt": opts, "print_time": False, "expand": False,
                                             "error_on_fail": False, "calc_lam_p": False, **extra})
        return self._solvers[warm]

    def solve(self, *, P, w0, lbx, ubx, lbg, ubg, lam_g0=None, lam_x0=None) -> SolveResult:
        warm = lam_g0 is not None and lam_x0 is not None
        solver = self.nlpsol(warm)
        args = dict(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if warm:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_s = time.perf_counter() - t0
        stt = solver.stats()
        return SolveResult(np.array(sol["x"]).ravel(), np.array(sol["lam_g"]).ravel(), np.array(sol["lam_x"]).ravel(),
                      np.array(sol["g"]).ravel(), float(sol["f"]), str(stt.get("return_status", "")),
                      bool(stt.get("success", False)), int(stt.get("iter_count", -1)), solve_s, warm)

    def violations(self, g, lbg, ubg) -> list[tuple[str, float]]:
        """Largest bound violation of each constraint group, largest first."""
        g, lbg, ubg = map(np.asarray, (g, lbg, ubg))
        viol = np.maximum(0, np.maximum(lbg - g, g - ubg))
        out = [(name, float(viol[self.row_group == i].max(initial=0.0))) for i, name in enumerate(self.group_names)]
        return sorted(out, key=lambda kv: -kv[1])

    def raise_failed(self, res: SolveResult, lbg, ubg, plan, hint: str = "") -> None:
        worst = [f"{name} (max violation {v:.3g})" for name, v in self.violations(res.g, lbg, ubg) if v > 1e-6][:3]
        msg = f"IPOPT: {res.status} after {res.iterations} iterations"
        msg += "; violated: " + ", ".join(worst) if worst else "; no constraint group violated"
        if hint:
            msg += f"; {hint}"
        raise PlanFailed(msg, res.status, plan)


def get_nlp(model: ReelInModel, N: int, objective: str, face_n, face_h, robot_radius: float, v_max: float,
            stages: int, settings: SolverSettings) -> ReelInNLP:
    """The cached :class:`ReelInNLP` of this structure (a re-plan from another start only changes numbers)."""
    key = ("reel-in", model.key, int(N), objective, tuple(np.round(np.ravel(face_n), 12)),
           tuple(np.round(np.ravel(face_h), 12)), float(robot_radius), float(v_max) if objective == "energy" else None,
           int(stages), settings.ipopt_key(), settings.map_mode)
    return CACHE.get(key, lambda: ReelInNLP(model, N, objective, face_n, face_h, robot_radius, v_max, stages,
                                            settings))


def tension_bounds(problem, margin: float = DEFAULT_MARGIN, min_tension_n: float = DEFAULT_MIN_TENSION_N):
    """``(T_min, T_max)`` N: ``T_max = min(reels.max_tension_n, robots.grip_strength_n, breaking load)/margin``."""
    if not margin >= 1.0:
        raise ProblemError("margin", f"must be >= 1 (got {margin})")
    t_max = min(problem.reels.max_tension_n, problem.robots.grip_strength_n, problem.tether.breaking_load_n) / margin
    if not 0.0 <= min_tension_n < t_max:
        raise ProblemError("min_tension_n", f"must be in [0, T_max = {t_max:.4g} N) (got {min_tension_n})")
    return float(min_tension_n), float(t_max)


def target_body_frame(problem):
    """The target's faces in its body frame centred on the centre of mass (the simulator's frame):
    ``(normals (F, 3), offsets (F,), vertices (V, 3), faces (list of vertex index arrays), centroid)``."""
    poly = problem.target.polyhedron
    if poly is None:
        raise ProblemError("target.shape", "the reel-in needs a target shape (target.shape is 'none')")
    com = np.asarray(poly.centroid, float)
    n = np.asarray(poly.face_normals, float)
    h = np.asarray(poly.face_offsets, float) - n @ com
    return n, h, np.asarray(poly.vertices, float) - com, [np.asarray(f, int) for f in poly.faces], com


def _inside(p, face_n, face_h, skip, margin):
    viol = face_n @ p - face_h
    viol[skip] = -np.inf
    return bool(np.all(viol <= -margin))


def choose_faces(problem, start: ReelInStart, docking_points=None, face_tol_m: float = 0.02):
    """Per robot, its docking face (index), the face's normal and offset (body frame)."""
    fn, fh, _, _, _ = target_body_frame(problem)
    b = start.anchors_body()
    Rm = _rotation(start.target_quat)
    xb = (start.robot_pos - start.target_pos) @ Rm
    out = np.zeros(start.robots, int)
    for r in range(start.robots):
        if docking_points is not None:
            out[r] = int(np.argmax(fn @ docking_points[r] - fh))
            continue
        off = fn @ b[r] - fh  # 0 on a face's plane
        cand = np.nonzero(np.abs(off) <= face_tol_m)[0]
        if len(cand):
            out[r] = int(cand[np.argmax(fn[cand] @ (xb[r] - b[r]))])
        else:  # an anchor off the surface (the hub): the face the robot is most outside of
            out[r] = int(np.argmax(fn @ xb[r] - fh))
    return out, fn[out], fh[out]


def dock_guess(problem, start: ReelInStart, faces, l_min: float) -> np.ndarray:
    """A docking point per robot on its face (body frame, the robot's centre): a point of the face
    polygon (contact point at least the edge margin inside) at least ``1.1 l_min`` from the anchor,
    nearest to the robot."""
    fn, fh, verts, face_list, _ = target_body_frame(problem)
    rr = problem.robots.radius_m
    margin = EDGE_MARGIN_FRACTION * rr
    b = start.anchors_body()
    Rm = _rotation(start.target_quat)
    xb = (start.robot_pos - start.target_pos) @ Rm
    out = np.zeros((start.robots, 3))
    for r in range(start.robots):
        f = int(faces[r])
        n, h = fn[f], fh[f]
        centre = verts[face_list[f]].mean(axis=0)
        t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        bf = b[r] - (n @ b[r] - h) * n  # the anchor on the face's plane
        s0 = math.sqrt(max((1.15 * l_min) ** 2 - (rr + max(0.0, n @ b[r] - h)) ** 2, 0.0)) + 1e-3
        cands = [xb[r] - (n @ xb[r] - h) * n, centre]
        for ang in np.linspace(0, 2 * np.pi, 48, endpoint=False):
            for sc in (1.0, 1.25, 1.6, 2.2):
                cands.append(bf + sc * s0 * (math.cos(ang) * t1 + math.sin(ang) * t2))
        best, best_d = None, np.inf
        for p in cands:
            y = p + rr * n
            if not _inside(p, fn, fh, f, margin) or np.linalg.norm(y - b[r]) < 1.05 * l_min:
                continue
            dd = np.linalg.norm(xb[r] - y)
            if dd < best_d:
                best, best_d = y, dd
        out[r] = best if best is not None else centre + rr * n
    return out


def _slerp(a, b, s):
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    c = float(np.clip(a @ b, -1.0, 1.0))
    om = math.acos(c)
    if om < 1e-6:
        v = (1 - s) * a + s * b
    elif om > math.pi - 1e-6:  # opposite: turn about any normal
        ax = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        ax /= np.linalg.norm(ax)
        v = math.cos(s * om) * a + math.sin(s * om) * np.cross(ax, a)
    else:
        v = (math.sin((1 - s) * om) * a + math.sin(s * om) * b) / math.sin(om)
    return v / np.linalg.norm(v)


def _radial_profile(D, T, a, v_max):
    """Length progress (0 -> D) of a guess: accelerate at ``a`` to a cruise speed, then cruise to D at T."""
    disc = (a * T) ** 2 - 2 * a * abs(D)
    if disc <= 0:
        return lambda t: D * np.clip(t / T, 0, 1), lambda t: D / T + 0 * t
    vc = a * T - math.sqrt(disc)
    ta = vc / a
    sg = 1.0 if D >= 0 else -1.0

    def s(t):
        t = np.asarray(t, float)
        return sg * np.where(t < ta, 0.5 * a * t ** 2, 0.5 * a * ta ** 2 + vc * (t - ta))

    def v(t):
        t = np.asarray(t, float)
        return sg * np.where(t < ta, a * t, vc)
    return s, v


def estimate_time(problem, start: ReelInStart, docks, T_max: float, F_max: float, l_min: float) -> float:
    """A minimum-time estimate (s): the bang-bang reel-in of each arm (``D/v_max + m v_max/(2 T_max)``)
    plus, with thrust, the time to swing the arm's direction to the docking point's at ``F_max/m``."""
    m, v = problem.robots.mass_kg, problem.reels.max_rate_m_s
    b = start.anchors_body()
    Rm = _rotation(start.target_quat)
    xb = (start.robot_pos - start.target_pos) @ Rm
    t = 0.0
    for r in range(start.robots):
        rho0 = np.linalg.norm(xb[r] - b[r])
        rhof = max(np.linalg.norm(docks[r] - b[r]), l_min)
        D = abs(rho0 - rhof)
        tr = D / v + m * v / (2 * T_max)
        e0, ef = (xb[r] - b[r]) / rho0, (docks[r] - b[r]) / rhof
        lat = rhof * math.acos(float(np.clip(e0 @ ef, -1, 1)))
        if F_max > 0:
            tr += 2 * math.sqrt(lat / (F_max / m))
        t = max(t, tr)
    return max(t, 1e-2)



def _target_track(start: ReelInStart, J, n: float, t) -> tuple:
    """The target's free motion (no arm forces) at times ``t``: position, velocity (HCW), attitude and
    inertial rate (torque-free, ``orbit.torque_free_attitude``)."""
    t = np.atleast_1d(np.asarray(t, float))
    r0 = np.concatenate([start.target_pos, start.target_vel])
    cv = np.stack([hcw_stm(n, tk) @ r0 for tk in t])
    q, w = torque_free_attitude(start.target_quat, start.target_omega, J, n, t)
    return cv[:, :3], cv[:, 3:], q, w


def _initial_guess(nlp: ReelInNLP, problem, start, x0, xs, gs, docks, T, T_min, T_max, F_max, J):
    """The robots reeled along their arms (accelerating at 0.7 T_max/m to a cruise speed that arrives
    at ``T``), each arm's direction turned from the start's to the docking point's (slerp in the body
    frame), the target in its free motion; tension and thrust = the force that path needs (its part
    along the arm as tension, clipped to the bounds, the rest as thrust, clipped)."""
    model = nlp.model
    R, N, nx, s = model.R, nlp.N, model.nx, nlp.stages
    m, n = model.m, model.n
    sl = model.slices
    b = start.anchors_body()
    Rm0 = _rotation(start.target_quat)
    xb0 = (start.robot_pos - start.target_pos) @ Rm0
    a_g = 0.7 * T_max / m
    paths = []
    for r in range(R):
        rho0 = np.linalg.norm(xb0[r] - b[r])
        e0 = (xb0[r] - b[r]) / rho0
        rhof = np.linalg.norm(docks[r] - b[r])
        ef = (docks[r] - b[r]) / rhof
        prog, _ = _radial_profile(rho0 - rhof, T, a_g, problem.reels.max_rate_m_s)
        paths.append((rho0, e0, ef, prog))

    def body_pt(r, tt):
        rho0, e0, ef, prog = paths[r]
        tt = min(max(tt, 0.0), T)
        sm = 3 * (tt / T) ** 2 - 2 * (tt / T) ** 3
        return b[r] + (rho0 - float(prog(tt))) * _slerp(e0, ef, sm)

    def states(times):
        c, V, q, w = _target_track(start, J, n, times)
        out = np.zeros((len(times), nx))
        h = 1e-5 * T
        for k, tk in enumerate(times):
            Rk = _rotation(q[k])
            Om = Rk @ w[k] - np.array([0.0, 0.0, n])
            for r in range(R):
                pb = body_pt(r, tk)
                lo, hi = max(tk - h, 0.0), min(tk + h, T)
                vb = (body_pt(r, hi) - body_pt(r, lo)) / (hi - lo)
                rw = Rk @ pb
                out[k, 3 * r:3 * r + 3] = c[k] + rw
                out[k, 3 * R + 3 * r:3 * R + 3 * r + 3] = V[k] + np.cross(Om, rw) + Rk @ vb
            out[k, sl["target_pos"]], out[k, sl["target_vel"]] = c[k], V[k]
            out[k, sl["target_quat"]], out[k, sl["target_omega"]] = q[k], w[k]
        return out

    t = np.linspace(0.0, T, N + 1)
    X = states(t)
    X[0] = x0
    cst = RADAU_IIA[s][1][:-1]
    C = np.stack([states(t[:-1] + cj * T / N) for cj in cst], axis=1) if s > 1 else np.zeros((N, 0, nx))
    A, _ = hcw_matrices(n)
    dt = T / N
    Fg, Tg = np.zeros((N, R, 3)), np.zeros((N, R))
    bflat = b.ravel()
    for k in range(N):
        e = np.array(model.geometry(X[k], bflat, docks.ravel())[3])
        for r in range(R):
            pr, vr = X[k, 3 * r:3 * r + 3], X[k, 3 * R + 3 * r:3 * R + 3 * r + 3]
            acc = (X[k + 1, 3 * R + 3 * r:3 * R + 3 * r + 3] - vr) / dt
            need = m * (acc - A[3:6] @ np.r_[pr, vr])
            Tg[k, r] = np.clip(-need @ e[r], T_min, T_max)
            f = need + Tg[k, r] * e[r]
            nf = np.linalg.norm(f)
            Fg[k, r] = f * min(1.0, 0.9 * F_max / nf) if nf > 0 and F_max > 0 else 0.0
    U = np.concatenate([Fg.reshape(N, -1) / model.F_scale, Tg / model.T_scale], axis=1)
    G = docks.ravel()
    if nlp.peak:
        G = np.r_[G, 1.05 * Tg.max()]
    return np.concatenate([(X / xs).ravel(), (C / xs).ravel(), U.ravel(), G / gs, [T]])


def reel_in(problem, start, solver=None, *, docking_points=None, objective: str = "time", intervals: int | None = None,
            duration_s=None, margin: float = DEFAULT_MARGIN, min_tension_n: float = DEFAULT_MIN_TENSION_N,
            max_thrust_n: float | None = None, target_fixed: bool = False, stages: int = DEFAULT_STAGES,
            dock_speed_fraction: float = DOCK_SPEED_FRACTION, contact_tol_m: float = CONTACT_TOL_M,
            warm_start: Plan | None = None, predictor: bool = False, settings: SolverSettings | None = None,
            raise_on_fail: bool = True) -> Plan:
    """Plan the reel-in of every robot onto the target (module docstring) -> :class:`Plan` (kind
    ``"reel-in"``).

    ``start``: a :class:`ReelInStart`, a :class:`tetheropt.sim.Simulator` (its current state) or a
    ``(Trajectory or trajectory.h5 path, t_s)`` pair. ``docking_points``: ``(R, 3)`` robot centres at
    docking, body frame centred on the target's centre of mass (default: chosen by the optimiser on
    each robot's docking face). ``objective``: ``"time"`` (free final time), ``"energy"`` or
    ``"peak_tension"`` (fixed final time ``duration_s``, default 1.5 × the minimum-time estimate).
    ``duration_s``: a number (fixed) or ``(min, max)`` (free; "time" only). ``intervals``: shooting
    intervals (default: the solver file's, else 40). ``margin``: ``T_max`` = the smallest of the
    reel's stall tension, the grip strength and the breaking load, over this. ``min_tension_n``:
    ``T_min``. ``max_thrust_n``: the thrust bound (default ``robots.max_thrust_n``; 0: no thrust).
    ``target_fixed``: the target does not feel the arms. ``stages``: Radau IIA stages per interval
    (2: order 3; 3: order 5). ``warm_start``: a Plan of the same structure (primal point and
    multipliers reused, with the solver file's [warm_start] IPOPT options, else :data:`REEL_IN_WARM`;
    ``predictor``: first move it by ``MultipleShooting.predict``).
    Raises :class:`~tetheropt.errors.PlanFailed` (IPOPT's status and the violated groups; a start
    whose arms touch nothing; robots that already grip)."""
    if objective not in OBJECTIVES:
        raise ProblemError("objective", f"must be one of {', '.join(OBJECTIVES)} (got {objective!r})")
    st = settings or load_solver(solver)
    if st.warm_start == DEFAULT_WARM:  # (no [warm_start] of the solver file's own: the reel-in's defaults)
        st = dataclasses.replace(st, warm_start={**DEFAULT_WARM, **REEL_IN_WARM})
    if "mumps_pivot_order" not in st.ipopt:
        st = dataclasses.replace(st, ipopt={**st.ipopt, **REEL_IN_IPOPT})
    if st.ipopt.get("max_iter") == DEFAULT_IPOPT["max_iter"]:  # (a converging reel-in takes 20-90 iterations)
        st = dataclasses.replace(st, ipopt={**st.ipopt, "max_iter": REEL_IN_MAX_ITER})
    predictor = bool(predictor)
    start = as_start(problem, start, contact_tol_m)
    R = problem.robots.count
    if start.robots != R:
        raise ProblemError("start", f"has {start.robots} robots, the problem robots.count = {R}")
    if start.gripped.all():
        raise PlanFailed(f"every robot already grips the target at t = {start.t0:.4g} s: nothing to reel in")
    J_full = problem.target.polyhedron.inertia(problem.target.mass_kg)
    full, impulse = start.matched_to_reels(problem.robots.mass_kg, problem.target.mass_kg, J_full)
    active = ~start.gripped
    start = full.subset(active) if not active.all() else full
    R_full, R = R, int(active.sum())
    if docking_points is not None:
        docking_points = np.asarray(docking_points, float)
        if docking_points.shape != (R_full, 3) or not np.all(np.isfinite(docking_points)):
            raise ProblemError("docking_points", f"must be ({R_full}, 3) finite body-frame points (got shape"
                                                 f" {docking_points.shape})")
        docking_points = docking_points[active]
    N = int(intervals or st.intervals or 40)
    if N < 2:
        raise ProblemError("intervals", f"must be >= 2 (got {N})")
    T_min, T_max = tension_bounds(problem, margin, min_tension_n)
    F_max = problem.robots.max_thrust_n if max_thrust_n is None else float(max_thrust_n)
    if F_max < 0:
        raise ProblemError("max_thrust_n", f"must be >= 0 (got {F_max})")
    v_max, l_min = problem.reels.max_rate_m_s, problem.reels.min_length_m
    a_reel = float(getattr(problem.reels, "max_accel_m_s2", np.inf))
    rr = problem.robots.radius_m
    v_dock = float(dock_speed_fraction) * problem.robots.grip_max_speed_m_s
    n_orb = problem.orbit.mean_motion_rad_s
    fn_all, fh_all, verts, _, _ = target_body_frame(problem)
    chord = start.chord_m()
    u0 = -start.radial_speed(n_orb)  # the reel rate a taut arm has at the start
    excess = np.maximum(np.abs(u0) - v_max, 0.0)
    a_thrust = F_max / problem.robots.mass_kg
    fast = excess > (RATE_EXCESS_FRACTION * v_max if a_thrust > 0 else 1e-3)
    if np.any(fast):
        r = int(np.nonzero(fast)[0][0])
        rob = int(np.nonzero(active)[0][r])
        what = "approaches its anchor" if u0[r] > 0 else "moves away from its anchor"
        raise PlanFailed(f"robot {rob} {what} at {abs(u0[r]):.3g} m/s at t = {start.t0:.4g} s, faster than its reel"
                         f" (reels.max_rate_m_s = {v_max:g}): its arm "
                         + ("is going slack" if u0[r] > 0 else "would slip its clutch")
                         + "; the reel-in needs a taut arm moving with its reel (start later or earlier)")
    short = chord < l_min
    if np.any(short):
        r = int(np.nonzero(short)[0][0])
        raise PlanFailed(f"robot {int(np.nonzero(active)[0][r])} is {chord[r]:.3g} m from its anchor at t = {start.t0:.4g} s,"
                         f" closer than reels.min_length_m = {l_min:g}: no arm to reel")
    faces, nf, hf = choose_faces(problem, start, docking_points)
    docks = docking_points if docking_points is not None else dock_guess(problem, start, faces, l_min)

    q0 = start.target_quat / np.linalg.norm(start.target_quat)
    w0 = inertial_rate(q0, start.target_omega, n_orb)
    J = problem.target.polyhedron.inertia(problem.target.mass_kg)
    t_est = estimate_time(problem, start, docks, T_max, F_max, l_min)
    if objective == "time":
        dur = (max(1e-3, 0.05 * t_est), 20.0 * t_est + 10.0) if duration_s is None else duration_s
    else:
        dur = 1.5 * t_est if duration_s is None else duration_s
    if isinstance(dur, (tuple, list)):
        Tlo, Thi = (float(v) for v in dur)
        if not 0 < Tlo < Thi:
            raise ProblemError("duration_s", f"(min, max) needs 0 < min < max (got {list(dur)})")
        if objective != "time":
            raise ProblemError("duration_s", f"objective {objective!r} needs a fixed duration (a number)")
    else:
        Tlo = Thi = float(dur)
        if not Tlo > 0:
            raise ProblemError("duration_s", f"must be > 0 (got {dur})")
        if objective == "time":
            raise ProblemError("duration_s", "objective 'time' needs a free final time, (min, max)")
    T_guess = min(max(1.2 * t_est, Tlo), Thi)

    model = ReelInModel(R, problem.robots.mass_kg, problem.target.mass_kg, J, n_orb, target_fixed,
                        F_max if F_max > 0 else 1.0, T_max)
    t_build = time.perf_counter()
    nlp = get_nlp(model, N, objective, fn_all, fh_all, rr, v_max, stages, st)
    build_s = time.perf_counter() - t_build
    model = nlp.model
    nx, nu, R3 = model.nx, model.nu, 3 * R
    sl = model.slices
    x0 = np.zeros(nx)
    x0[sl["robot_pos"]], x0[sl["robot_vel"]] = start.robot_pos.ravel(), start.robot_vel.ravel()
    x0[sl["target_pos"]], x0[sl["target_vel"]] = start.target_pos, start.target_vel
    x0[sl["target_quat"]], x0[sl["target_omega"]] = q0, w0
    b = start.anchors_body()

    # scales: positions (m), velocities (m/s), rates (rad/s), docking points (m), tension (N)
    if warm_start is not None and len(warm_start.P) == nlp.n_par:  # (the warm point is in its scales)
        xs = np.asarray(warm_start.P[7 * R:7 * R + nx], float)
        gs = np.asarray(warm_start.P[7 * R + nx:], float)
    else:
        size = float(np.linalg.norm(verts, axis=1).max())
        L = max(1.0, float(np.abs(start.robot_pos).max()), float(np.abs(start.target_pos).max()))
        Vs = max(v_max, 0.1, float(np.abs(start.robot_vel).max()), float(np.abs(start.target_vel).max()))
        xs = np.ones(nx)
        xs[sl["robot_pos"]] = xs[sl["target_pos"]] = L
        xs[sl["robot_vel"]] = xs[sl["target_vel"]] = Vs
        xs[sl["target_omega"]] = max(0.05, float(np.abs(w0).max()))
        gs = np.full(nlp.ng_glob, max(size, 0.1))
        if nlp.peak:
            gs[-1] = T_max
    P = np.concatenate([b.ravel(), nf.ravel(), hf, xs, gs])

    # bounds on w
    o = nlp.offsets
    lbx = np.full(nlp.nw, -np.inf)
    ubx = np.full(nlp.nw, np.inf)
    lbx[0:nx] = ubx[0:nx] = x0 / xs
    Fb = F_max / model.F_scale
    U_lo = np.concatenate([np.full(R3, -Fb), np.full(R, T_min / T_max)])
    U_hi = np.concatenate([np.full(R3, Fb), np.full(R, 1.0)])
    lbx[o["U"]:o["U"] + N * nu] = np.tile(U_lo, N)
    ubx[o["U"]:o["U"] + N * nu] = np.tile(U_hi, N)
    if docking_points is not None:
        lbx[o["G"]:o["G"] + R3] = ubx[o["G"]:o["G"] + R3] = docking_points.ravel() / gs[:R3]
    if nlp.peak:
        lbx[o["G"] + R3] = 0.0
    lbx[o["T"]], ubx[o["T"]] = Tlo, Thi

    # bounds on g: per interval [collocation rows = 0, path rows], then the terminal rows
    blo, bhi = np.zeros(nlp.nrow), np.zeros(nlp.nrow)
    c0 = nlp.n_dyn
    blo[c0:c0 + R], bhi[c0:c0 + R] = (-np.inf, np.inf) if F_max == 0 else (0.0, Fb ** 2)
    c0 += R
    blo[c0:c0 + R], bhi[c0:c0 + R] = -v_max, v_max
    c_rate = c0
    c0 += R
    blo[c0:c0 + R], bhi[c0:c0 + R] = np.minimum(l_min, chord), np.inf
    c0 += R
    blo[c0:c0 + R], bhi[c0:c0 + R] = -a_reel, a_reel
    c0 += R
    Rm0 = _rotation(q0)
    h0 = np.einsum("ij,ij->i", nf, (start.robot_pos - start.target_pos) @ Rm0) - hf
    blo[c0:c0 + R], bhi[c0:c0 + R] = np.minimum(rr, h0) - 1e-3, np.inf
    c0 += R
    if nlp.peak:
        blo[c0:c0 + R], bhi[c0:c0 + R] = -np.inf, 0.0
    tlo, thi = np.zeros(nlp.n_term), np.zeros(nlp.n_term)
    c0 = R3  # docking position: 0
    tlo[c0:c0 + R], thi[c0:c0 + R] = -np.inf, v_dock ** 2
    c0 += R
    free_dock = docking_points is None
    tlo[c0:c0 + R] = thi[c0:c0 + R] = rr  # docking face: n_f·y − h_f = r
    if not free_dock:
        tlo[c0:c0 + R], thi[c0:c0 + R] = -np.inf, np.inf
    c0 += R
    Fc = nlp.n_faces
    edge = EDGE_MARGIN_FRACTION * rr
    for r in range(R):
        hi = np.full(Fc, -edge)
        hi[faces[r]] = np.inf  # (its own face: the equality row)
        if not free_dock:
            hi[:] = np.inf
        tlo[c0 + r * Fc:c0 + (r + 1) * Fc], thi[c0 + r * Fc:c0 + (r + 1) * Fc] = -np.inf, hi
    lbg = np.concatenate([np.tile(blo, N), tlo])
    ubg = np.concatenate([np.tile(bhi, N), thi])
    if np.any(excess > 0):  # a start a little faster than its reel: the thrust takes the excess out
        k_e = int(np.ceil(N * 2.0 * float(excess.max()) / a_thrust / T_guess)) + 1
        for k in range(min(k_e, N)):
            relax = v_max + excess * (1.0 - (k + 1) / k_e)
            lbg[k * nlp.nrow + c_rate:k * nlp.nrow + c_rate + R] = -relax
            ubg[k * nlp.nrow + c_rate:k * nlp.nrow + c_rate + R] = relax

    info = {}
    if warm_start is not None:
        w_init, lam_g0, lam_x0 = warm_start_point(warm_start, nlp.nw, nlp.ng)
        w_init[0:nx] = x0 / xs
        if predictor:  # first-order parametric sensitivity (one sparse KKT solve, MultipleShooting.predict)
            t_pred = time.perf_counter()
            w_init, lam_g0, lam_x0 = MultipleShooting.predict(nlp, w0=warm_start.w, lam_g0=lam_g0, lam_x0=lam_x0,
                                                              P=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            info["predictor_s"] = time.perf_counter() - t_pred
    else:
        w_init = _initial_guess(nlp, problem, start, x0, xs, gs, docks, T_guess, T_min, T_max, F_max, J)
        lam_g0 = lam_x0 = None
    w_init = np.clip(w_init, lbx, ubx)
    res = nlp.solve(P=P, w0=w_init, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g0, lam_x0=lam_x0)
    if warm_start is not None and not res.success:  # the warm start misled IPOPT: a cold solve
        t_w = res.solve_s
        w_init = np.clip(_initial_guess(nlp, problem, start, x0, xs, gs, docks, T_guess, T_min, T_max, F_max, J),
                         lbx, ubx)
        res = nlp.solve(P=P, w0=w_init, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        res.solve_s += t_w
        info["warm_fallback"] = True
    plan = _make_plan(problem, full, active, impulse, nlp, res, P, xs, gs, build_s, st, objective, faces, dict(
        T_min=T_min, T_max=T_max, F_max=F_max, v_max=v_max, a_reel=a_reel, l_min=l_min, v_dock=v_dock, margin=margin,
        target_fixed=target_fixed, free_dock=free_dock, t_est=t_est, duration=[Tlo, Thi]))
    plan.meta.update(info)
    if not res.success and raise_on_fail:
        hint = ""
        if objective != "time":
            hint = f"the fixed duration_s = {Tlo:.4g} s may be too short (the minimum-time estimate is {t_est:.3g} s)"
        nlp.raise_failed(res, lbg, ubg, plan, hint)
    return plan


def _make_plan(problem, full, active, impulse, nlp, res, P, xs, gs, build_s, st, objective, faces, bnd) -> Plan:
    """The Plan of every robot: the planned ones from the solution, the gripping ones riding with
    the target at their body points (no thrust, reel held)."""
    model = nlp.model
    N, nx, nu, Ra = nlp.N, nlp.nx, nlp.nu, model.R
    R = full.robots
    idx = np.nonzero(active)[0]
    w = res.w
    o = nlp.offsets
    X = w[0:(N + 1) * nx].reshape(N + 1, nx) * xs
    U = w[o["U"]:o["U"] + N * nu].reshape(N, nu)
    G = w[o["G"]:o["G"] + nlp.ng_glob] * gs
    T = float(w[o["T"]])
    t = np.linspace(0.0, T, N + 1)
    b_all = full.anchors_body()
    Rm0 = _rotation(full.target_quat)
    docks = (full.robot_pos - full.target_pos) @ Rm0  # gripping robots: where they hold
    docks[idx] = G[:3 * Ra].reshape(Ra, 3)
    geo = [model.geometry(X[k], b_all[idx].ravel(), docks[idx].ravel()) for k in range(N + 1)]
    sl = model.slices
    tq, tw = X[:, sl["target_quat"]], X[:, sl["target_omega"]]
    c, V = X[:, sl["target_pos"]], X[:, sl["target_vel"]]
    pos, vel = np.zeros((N + 1, R, 3)), np.zeros((N + 1, R, 3))
    pos[:, idx] = X[:, sl["robot_pos"]].reshape(N + 1, Ra, 3)
    vel[:, idx] = X[:, sl["robot_vel"]].reshape(N + 1, Ra, 3)
    length, node_rate = np.zeros((N + 1, R)), np.zeros((N + 1, R))
    length[:, idx] = np.stack([np.array(g[0]).ravel() for g in geo])
    node_rate[:, idx] = np.stack([np.array(g[1]).ravel() for g in geo])
    for k in range(N + 1):
        Rk = _rotation(tq[k])
        Om = Rk @ tw[k] - np.array([0.0, 0.0, model.n])
        for r in np.nonzero(~active)[0]:
            ry = Rk @ docks[r]
            pos[k, r], vel[k, r] = c[k] + ry, V[k] + np.cross(Om, ry)
            length[k, r] = np.linalg.norm(docks[r] - b_all[r])
    x = np.concatenate([pos.reshape(N + 1, -1), vel.reshape(N + 1, -1), X[:, 6 * Ra:]], axis=1)
    thrust = np.zeros((N, R, 3))
    tension = np.zeros((N, R))
    if bnd["F_max"] > 0:
        thrust[:, idx] = (U[:, :3 * Ra] * model.F_scale).reshape(N, Ra, 3)
    tension[:, idx] = U[:, 3 * Ra:] * model.T_scale
    reel_rate = (length[:-1] - length[1:]) / (T / N)
    rel_v = np.zeros((R, 3))
    rel_v[idx] = np.array(geo[-1][5])
    dock_lvlh = c[-1] + docks @ _rotation(tq[-1]).T
    face_all = np.full(R, -1)
    face_all[idx] = faces
    settings = {"model": "reel-in (point robots, straight inextensible arms, rigid target)", "intervals": N,
                "integrator": f"radau{nlp.stages}", "radau_stages": nlp.stages, "states": nx, "controls": nu,
                "variables": nlp.nw, "constraints": nlp.ng, "solver_file": st.source, "ipopt": dict(st.ipopt)}
    meta = {
        "start_time_s": full.t0, "anchors_body_m": b_all.tolist(), "anchors_lvlh_m": full.anchor.tolist(),
        "anchor_nodes": full.anchor_node.tolist(), "planned_robots": idx.tolist(),
        "gripped_at_start": np.nonzero(~active)[0].tolist(),
        "docking_points_body_m": docks.tolist(), "docking_points_lvlh_m": dock_lvlh.tolist(),
        "docking_faces": face_all.tolist(), "docking_points_free": bool(bnd["free_dock"]),
        "docking_relative_speed_m_s": np.linalg.norm(rel_v, axis=1).tolist(),
        "min_tension_n": bnd["T_min"], "max_tension_n": bnd["T_max"], "tension_margin": bnd["margin"],
        "max_thrust_n": bnd["F_max"], "max_reel_rate_m_s": bnd["v_max"], "max_reel_accel_m_s2": bnd["a_reel"],
        "min_length_m": bnd["l_min"], "dock_speed_limit_m_s": bnd["v_dock"], "target_fixed": bool(bnd["target_fixed"]),
        "start_arm_length_m": full.arm_length.tolist(), "start_slack_m": full.slack_m().tolist(),
        "start_impulse_n_s": np.asarray(impulse, float).tolist(),
        "start_reel_speed_m_s": None if full.reel_speed is None else full.reel_speed.tolist(),
        "reel_rate_nodes_m_s": node_rate.tolist(), "mean_motion_rad_s": model.n, "time_estimate_s": bnd["t_est"],
        "duration_bounds_s": bnd["duration"], "start": dict(full.source), "peak_tension_n": float(tension.max()),
    }
    if nlp.peak:
        meta["peak_tension_bound_n"] = float(G[3 * Ra])
    if full.wrapped_length is not None:
        meta["wrapped_length_m"] = full.wrapped_length.tolist()
    return Plan(t=t, x=x, thrust=thrust, settings=settings, objective_kind=objective, objective=res.f,
                status=res.status, success=res.success, iterations=res.iterations, build_s=build_s,
                solve_s=res.solve_s, warm=res.warm, kind="reel-in", problem_name=problem.name, meta=meta,
                state_names=state_names(R), node_mass_kg=np.full(R, problem.robots.mass_kg), w=res.w,
                lam_g=res.lam_g, lam_x=res.lam_x, P=P, problem=problem.to_dict(), reel_rate=reel_rate,
                tension=tension, arm_length=length)


def state_names(R: int) -> list[str]:
    """Names of a reel-in plan's state entries (``Plan.x``)."""
    names = [f"robot_pos[{r}].{c}" for r in range(R) for c in "xyz"]
    names += [f"robot_vel[{r}].{c}" for r in range(R) for c in "xyz"]
    names += [f"target_pos.{c}" for c in "xyz"] + [f"target_vel.{c}" for c in "xyz"]
    names += [f"target_quat.{c}" for c in "wxyz"] + [f"target_omega.{c}" for c in "xyz"]
    return names


__all__ = ["OBJECTIVES", "ReelInModel", "ReelInNLP", "ReelInStart", "as_start", "choose_faces", "dock_guess",
           "estimate_time", "get_nlp", "reel_in", "state_names", "target_body_frame", "tension_bounds"]
