"""SimState: everything that changes during a run (MuJoCo's mjData to SimModel's mjModel)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..topology import formation_basis
from .kernels import A_SIZE, CB_SIZE, K_SIZE, MAX_EVENTS, SV_GOAL_X, SV_GOAL_Z, SV_SIZE, quat_to_matrix
from .model import SimModel
from .self_contact import scratch_arrays as self_contact_scratch


@dataclass
class SimState:
    """Mutable arrays of one run (SI, LVLH; grip anchors in the target's body frame)."""

    t: float
    pos: np.ndarray  # (N, 3) m, node positions
    vel: np.ndarray  # (N, 3) m/s, node velocities
    rest: np.ndarray  # (E,) m, current rest lengths (reels change them)
    tension: np.ndarray  # (E,) N, element tensions at the last output sample (energy_terms refreshes them)
    target_pos: np.ndarray  # (3,) m, target centre of mass
    target_vel: np.ndarray  # (3,) m/s
    target_quat: np.ndarray  # (4,) body -> LVLH, scalar first
    target_omega: np.ndarray  # (3,) rad/s, inertial angular velocity in body axes
    node_mem: np.ndarray  # (N,) s/m, 1/δ̇⁻ of each node's contact episode, δ̇⁻ its impact speed (0: none; −1: let out by a reel this step)
    node_depth: np.ndarray  # (N,) m, current penetration of each node
    node_warm: np.ndarray  # (N, 5) int, GJK warm-start simplex of each node
    node_omega: np.ndarray  # (N, 3) rad/s, LVLH, spin of robot spheres (0 for tether nodes)
    seg_mem: np.ndarray  # (E,) s/m, as node_mem for tether segments
    seg_depth: np.ndarray  # (E,) m
    seg_warm: np.ndarray  # (E, 5) int
    seg_clear: np.ndarray  # (E,) m, lower bound of each segment's gap to the target (0: unknown)
    grip_on: np.ndarray  # (R,) int, 1 while robot r's gripper holds the target
    grip_anchor: np.ndarray  # (R, 3) m, body-frame anchor of each closed grip (the robot's centre at closing)
    grip_normal: np.ndarray  # (R, 3) body-frame contact normal at closing: the mount's tension-only axis
    grip_free_at: np.ndarray  # (R,) s, earliest time a released gripper may close again
    grip_slow: np.ndarray  # (R, 2) s, start and last step of the robot's current slow contact
    thrust: np.ndarray  # (R, 3) N, LVLH, held between controller calls
    # reels: a stowed node rides in its robot (node_host = the robot's node, −1 when free); the
    # robot's body_mass then includes it, and the stowed node's own is 0 (inv_mass likewise)
    body_mass: np.ndarray  # (N,) kg, mass each node moves with (robots: with what their reel holds)
    inv_mass: np.ndarray  # (N,) 1/kg, 1/body_mass (0 for a stowed node)
    node_host: np.ndarray  # (N,) int
    rest_rate: np.ndarray  # (E,) m/s, rate of change of each rest length in the last step (reels)
    reel_k: np.ndarray  # (R,) int, robot r's stowed nodes are model.arm_nodes[r, 1..reel_k[r]]
    reel_stored: np.ndarray  # (R,) m, spare tether on each reel
    arm_length: np.ndarray  # (R,) m, deployed rest length of each arm (reel to junction)
    reel_cmd: np.ndarray  # (R,) m/s, commanded reel-in rate (negative pays out)
    reel_speed: np.ndarray  # (R,) m/s, the motor's reel-in rate now (slews to reel_cmd)
    reel_clutch: np.ndarray  # (R,) N, the slip clutch's setting (capped at reels.clutch_tension_n)
    grip_cmd: np.ndarray  # (R,) int, 1 gripper armed, 0 held open
    audit: np.ndarray  # (A_SIZE,) J, energy audit accumulators (kernels.A_*)
    peaks: np.ndarray  # (K_SIZE,) running maxima since the last output (kernels.K_*)
    events: np.ndarray  # (MAX_EVENTS, 4) [t, kind, robot, value], drained by the simulator
    ecount: np.ndarray  # (1,) int, events pending
    # per robot: its rolling anchor's goal and standoff, rolling and cut flags (kernels.SV_*)
    service: np.ndarray = field(default_factory=lambda: np.zeros((0, SV_SIZE)))
    scratch: dict = field(default_factory=dict)  # work arrays of the kernels (no allocation per step)
    audit_ff: np.ndarray = field(default_factory=lambda: np.zeros(1))  # J, the free-flight method's dissipation


def initial_state(model: SimModel) -> SimState:
    """Formation straight and unstretched in its plane at ``initial``, target at rest pose."""
    p = model.problem
    topo = p.topology
    basis = formation_basis(p.initial.normal)  # rows e1, e2, e3 in LVLH
    hub = np.asarray(p.target.position_m, float) + np.asarray(p.initial.position_m, float)
    pos = hub[None, :] + topo.positions_m[model.node_origin] @ basis  # stowed nodes start at their robot
    N = model.node_count
    vel = np.tile(np.asarray(p.initial.velocity_m_s, float), (N, 1))
    q = np.asarray(p.target.attitude_quat, float)
    q = q / np.linalg.norm(q)
    R = np.zeros((3, 3))
    quat_to_matrix(q, R)
    n = p.orbit.mean_motion_rad_s
    # the file gives the tumble relative to LVLH; the state holds the inertial rate (+ Rᵀ n ẑ)
    omega = p.target.angular_velocity_rad_s + n * R[2, :]
    E, R_ = model.edge_count, p.robots.count
    body_mass = model.node_mass.copy()
    host = np.full(N, -1, np.int64)
    for r in range(R_):
        rb = model.arm_nodes[r, 0]
        for s_ in model.arm_nodes[r, 1:1 + model.reel_k0[r]]:
            host[s_] = rb
            body_mass[rb] += body_mass[s_]
            body_mass[s_] = 0.0
    inv_mass = np.divide(1.0, body_mass, out=np.zeros(N), where=body_mass > 0)
    arm_length = np.zeros(R_)
    for r in range(R_):
        ce = model.arm_edges[r, model.reel_k0[r]:model.arm_count[r]]
        arm_length[r] = model.rest_length0[ce].sum() if ce.size and model.arm_count[r] > 0 else 0.0
    st = SimState(
        t=0.0, pos=np.ascontiguousarray(pos), vel=vel, rest=model.rest_length0.copy(), tension=np.zeros(E),
        target_pos=np.asarray(p.target.position_m, float).copy(),
        target_vel=np.asarray(p.target.velocity_m_s, float).copy(), target_quat=q.copy(), target_omega=omega,
        node_mem=np.zeros(N), node_depth=np.zeros(N), node_warm=np.zeros((N, 5), np.int64),
        node_omega=np.zeros((N, 3)),
        seg_mem=np.zeros(E), seg_depth=np.zeros(E), seg_warm=np.zeros((E, 5), np.int64), seg_clear=np.zeros(E),
        grip_on=np.zeros(R_, np.int64), grip_anchor=np.zeros((R_, 3)),
        grip_normal=np.zeros((R_, 3)), grip_free_at=np.zeros(R_), grip_slow=np.full((R_, 2), -np.inf),
        thrust=np.zeros((R_, 3)), body_mass=body_mass, inv_mass=inv_mass, node_host=host, rest_rate=np.zeros(E),
        reel_k=model.reel_k0.copy(), reel_stored=np.full(R_, p.reels.stored_length_m if p.reels_on else 0.0),
        arm_length=arm_length, reel_cmd=np.zeros(R_), reel_speed=np.zeros(R_), reel_clutch=np.full(R_, p.reels.clutch_tension_n), grip_cmd=np.ones(R_, np.int64), audit=np.zeros(A_SIZE), peaks=np.zeros(K_SIZE),
        events=np.zeros((MAX_EVENTS, 4)), ecount=np.zeros(1, np.int64),
    )
    if model.payload_nodes.size:  # the payload at its initial pose, each arm straight out from it
        from .payload import initial_pose, place_network

        place_network(model, st, *initial_pose(p))
    st.service = np.zeros((R_, SV_SIZE))
    st.service[:, SV_GOAL_X:SV_GOAL_Z + 1] = np.nan
    st.scratch = {"roll_warm": np.zeros((R_, 5), np.int64), "frc": np.zeros((N, 3)), "tload": np.zeros(6), "R": np.zeros((3, 3)),
                  "energy": np.zeros(5), "node_dist": np.zeros(N),
                  "fdrag": np.zeros((N, 3)), "node_sep": np.zeros(N), "node_face": np.zeros(N, np.int64), "node_cluster": np.zeros(N, np.int64),
                  "contact_flag": np.ones(1, np.int64), "stiff": np.zeros(E),
                  "face_nw": np.zeros_like(model.face_n, dtype=float), "face_hw": np.zeros_like(model.face_h, dtype=float),
                  "x_win": np.zeros((N, 3)), "v_win": np.zeros((N, 3)), "node_geo": np.zeros((N, 4)),
                  "cbuf": np.zeros((N + E, CB_SIZE)), "node_tq": np.zeros((N, 3)), "Iw": np.zeros((3, 3)),
                  "vt": np.zeros(3), "wt": np.zeros(3), "wrel": np.zeros(3), "wb": np.zeros(3),
                  "reel_book": np.hstack([np.full((R_, 1), -1.0), np.zeros((R_, 5))])}
    st.scratch.update(self_contact_scratch(N, E))  # tether self-contact: Verlet list and contact rows
    return st


def relative_omega_body(state: SimState, mean_motion_rad_s: float) -> np.ndarray:
    """Target angular velocity relative to LVLH, body axes: ω − Rᵀ n ẑ."""
    R = np.zeros((3, 3))
    quat_to_matrix(state.target_quat, R)
    return state.target_omega - mean_motion_rad_s * R[2, :]
