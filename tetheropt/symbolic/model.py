"""CasADi model of the formation and the target's relative motion, for the planner.

State ``x`` (all LVLH, SI), in this order::

    node_pos   (nodes, 3) m     model nodes: robots 0..R-1, then the hub, then the interior
                                tether nodes arm by arm (arm a, node j = 1..M from the hub out)
    node_vel   (nodes, 3) m/s
    target_pos (3,)       m     target centre of mass
    target_vel (3,)       m/s
    target_quat (4,)      -     body -> LVLH, scalar first
    target_omega (3,)     rad/s target's inertial angular velocity, body axes (the simulator's
                                state; a problem's ``target.angular_velocity`` is the rate relative
                                to LVLH, ``ω − Rᵀ n ẑ``, at t = 0: ``orbit.inertial_rate``)

Input ``u``: thrust on each robot, (robots, 3) N, LVLH, flattened row by row.

Parameters ``p`` (so that one compiled model serves many solves)::

    p[0]    n, mean motion of the reference orbit, rad/s (0 = free space)
    p[1]    arm tension T, N (quasi-static model only; 0 = slack arms, the default): each robot
            feels ``−T û_i``, ``û_i`` the smoothed unit vector from the robots' centroid (the hub of
            the symmetric formation) to robot ``i``. With every chord equal, ``Σ û_i ∝ Σ(r_i − c)
            = 0``: the internal forces cancel. The planner sets it per shooting interval (the
            approach's taut phase, ``tetheropt.plan.approach``); other users leave it at 0.

Physics:

- HCW relative motion for every node and the target (``orbit.hcw_acceleration``, the one
  definition of the law):
  ``ẍ = 3n²x + 2nẏ + fx/m,  ÿ = −2nẋ + fy/m,  z̈ = −n²z + fz/m``.
- Reduced tether: each arm (hub to robot) is cut into ``M + 1`` equal Kelvin-Voigt elements of
  rest length ``l0 = L/(M+1)`` (paper eqs. 1-3): ``k = EA/l0`` (eq. 2), ``d = 2ξ√(m_e k)`` with
  ``m_e = ρ A l0`` the element's mass (eq. 3). Masses are lumped as in the simulator: half of each
  element to each end node; robot nodes add ``robots.mass_kg``.
- Smoothing (so that gradients exist): length ``ℓ = sqrt(|r|² + ε²)``, stretch ``δ = ℓ − l0``,
  tension ``T = k s·softplus(δ/s) + σ(δ/s)·d·(v·r̂)`` with sharpness ``s`` (m) =
  ``smoothing_m``. For ``δ ≫ s`` this is eq. 1 (error ``k s e^(−δ/s)``); for ``δ ≪ −s`` it is zero
  (the slack tether carries ``k s e^(−|δ|/s)``). At ``δ = 0`` the smoothed tether carries
  ``k s ln 2``.
- Drag (``tetheropt.aero``, the simulator's laws; none where the air density is zero): every
  body ``−½ρ c_d A |w| w`` at its centre (robots ``robots.drag_*``, the target ``target.drag_*``),
  so the relative motion feels the differential drag; the tether ``aero.tether_drag_law`` on each
  element, half to each end node (quasi-static arms: the chord from the robots' centroid, half at
  the robot's velocity, half at the centroid's, all on the robot). Without tether (the LTI step)
  the drag is held over a step at its start value, as the pull.
- Target: HCW point; attitude of a torque-free rigid body, as the simulator integrates it
  (``orbit.attitude_rates``): Euler's equations ``I ω̇ = −ω × I ω`` for the inertial rate and
  ``q̇ = ½ q ⊗ (0, ω − Rᵀ n ẑ)`` in the turning LVLH frame. ``I`` is the target's inertia scaled to
  trace 3 (:func:`target_inertia`; the motion does not depend on its scale): a number of the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..aero import air_velocity_lvlh, body_drag_acceleration, tether_drag_force
from ..errors import ProblemError
from ..orbit import attitude_rates, hcw_acceleration, is_isotropic

# Radau IIA Butcher matrices (Hairer & Wanner II, Table 5.5/5.6): stages -> (A, c); order 2s - 1
_S6 = math.sqrt(6.0)
RADAU_IIA = {
    1: ([[1.0]], [1.0]),  # implicit Euler
    2: ([[5 / 12, -1 / 12], [3 / 4, 1 / 4]], [1 / 3, 1.0]),
    3: ([[(88 - 7 * _S6) / 360, (296 - 169 * _S6) / 1800, (-2 + 3 * _S6) / 225],
         [(296 + 169 * _S6) / 1800, (88 + 7 * _S6) / 360, (-2 - 3 * _S6) / 225],
         [(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9]], [(4 - _S6) / 10, (4 + _S6) / 10, 1.0]),
}

PARAM_NAMES = ("mean_motion_rad_s", "arm_tension_n")
P_TENSION = PARAM_NAMES.index("arm_tension_n")


def softplus(z):
    """Overflow-safe ``log(1 + exp(z))``."""
    return ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z)))


def sigmoid(z):
    return 0.5 * (1 + ca.tanh(0.5 * z))


def target_inertia(problem) -> np.ndarray:
    """The target's inertia tensor (body axes, about its centre of mass, as the simulator's) scaled
    to trace 3: all that its torque-free rotation depends on (Euler's equations are homogeneous in
    ``I``). Exactly the identity for an isotropic body (a cube) and for no target (shape 'none')."""
    poly = problem.target.polyhedron
    if poly is None:
        return np.eye(3)
    inertia = poly.inertia(1.0)
    J = 3.0 * inertia / np.trace(inertia)
    return np.eye(3) if is_isotropic(J) else J


def drag_constants(problem) -> dict | None:
    """The model's drag constants (module docstring; None without air): the air's LVLH velocity,
    ``½ρ c_d A`` of a robot (N/(m/s)²), ``½ρ c_d A / m`` of the target (1/m), ``¼ρ c_d d`` of the
    tether (N/(m/s)² per m) and its law. Part of every cache key of a compiled model."""
    rho = problem.air_density_kg_m3
    if rho <= 0:
        return None
    return {"air_m_s": air_velocity_lvlh(problem.orbit.orbital_speed_m_s),
            "robot": 0.5 * rho * problem.robot_drag_cd_area_m2,
            "target": 0.5 * rho * problem.target_drag_cd_area_m2 / problem.target.mass_kg,
            "tether": 0.25 * rho * problem.aero.drag_coefficient * problem.tether.diameter_m,
            "law": problem.aero.tether_drag_law}


def _rk4(fun, x0, h, m):
    """``m`` classical Runge-Kutta steps of ``h`` of ẋ = fun(x) from ``x0`` (numbers or CasADi)."""
    xk = x0
    for _ in range(m):
        k1 = fun(xk)
        k2 = fun(xk + h / 2 * k1)
        k3 = fun(xk + h / 2 * k2)
        k4 = fun(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xk


@dataclass(frozen=True)
class TetherElement:
    i: int  # node index (inner end)
    j: int  # node index (outer end)
    rest_length_m: float
    stiffness_n_m: float  # k = EA/l0, eq. 2
    damping_n_s_m: float  # d of eq. 1: Tether.element_damping_n_s_m (eq. 3 or the material form)
    arm: int


class FormationModel:
    """Robots (point masses, HCW + thrust), a reduced tether and the target, as CasADi Functions.

    Parameters
    ----------
    problem : tetheropt.Problem
    tether_nodes_per_arm : int
        ``M`` interior nodes per arm (0: each robot joined to the hub by one element).
    substeps : int
        RK4 substeps per call of :attr:`step`.
    smoothing_m : float
        Sharpness ``s`` of the softplus slack (m of stretch).
    norm_eps_m : float
        ``ε`` of the smoothed norm ``sqrt(|r|² + ε²)``.
    attitude_substeps : int
        RK4 substeps of the target's rotation per call of :attr:`step` without tether dynamics,
        for an anisotropic inertia only (an isotropic body's rotation is exact in one step; 1).

    Functions (all ``casadi.Function``, SX inside)
    ----------------------------------------------
    ``f(x, u, p) -> xdot``                    continuous dynamics
    ``step(x, u, p, dt) -> x_next``           RK4, ``substeps`` substeps of ``dt/substeps``
    ``step_imex(x, u, p, dt, x_next) -> x``   RK4 of everything but the tether, with the tether's
                                              acceleration held at its value in ``x_next``
                                              (implicit in the stiff part; see :meth:`step_imex`)
    ``quasi_static=True`` (planning over long intervals, see ``tetheropt.plan.approach``): no
    tether nodes or forces; each robot carries its arm's mass ``ρ A L``; the arms enter only as
    constraints (chord to the robots' centroid, i.e. the hub of a symmetric formation) and, when
    the parameter ``p[1]`` (arm tension) is non-zero, through the pull ``−T û_i`` on each robot.

    ``tension(x) -> (E,)`` N, ``stretch(x) -> (E,)`` m, ``tether_accel(x) -> (3·nodes,)`` m/s²
    """

    def __init__(self, problem, tether_nodes_per_arm: int = 0, *, substeps: int = 1,
                 smoothing_m: float = 1e-3, norm_eps_m: float = 1e-6, quasi_static: bool = False,
                 radau_stages: int = 2, tether_form: str = "force", attitude_substeps: int = 1):
        if tether_nodes_per_arm < 0:
            raise ProblemError("transcription.tether_nodes_per_arm", f"must be >= 0 (got {tether_nodes_per_arm})")
        if substeps < 1:
            raise ProblemError("transcription.substeps", f"must be >= 1 (got {substeps})")
        if attitude_substeps < 1:
            raise ProblemError("transcription.attitude_substeps", f"must be >= 1 (got {attitude_substeps})")
        if smoothing_m <= 0:
            raise ProblemError("transcription.smoothing_m", f"must be > 0 (got {smoothing_m})")
        topo = problem.topology
        if topo.kind not in ("x", "star", "none"):
            raise ProblemError("tether.topology", f"the planning model supports 'x', 'star' and 'none' (got {topo.kind!r})")
        self.problem = problem
        self.kind = topo.kind
        self.quasi_static = bool(quasi_static) and topo.kind != "none"
        self.arms = topo.kind != "none"  # the formation has tether arms (constraints know them)
        self.tethered = self.arms and not self.quasi_static  # the tether is in the dynamics
        self.M = int(tether_nodes_per_arm) if self.tethered else 0
        self.substeps = int(substeps)
        self.target_inertia = target_inertia(problem)
        self.target_isotropic = is_isotropic(self.target_inertia)
        self.attitude_substeps = 1 if self.target_isotropic else int(attitude_substeps)
        if radau_stages not in RADAU_IIA:
            raise ProblemError("transcription.radau_stages", f"must be 1, 2 or 3 (got {radau_stages})")
        self.radau_stages = int(radau_stages)
        if tether_form not in ("force", "compliant", "slaved"):
            raise ProblemError("transcription.tether_form",
                               f"must be 'force', 'compliant' or 'slaved' (got {tether_form!r})")
        self.compliant = self.tethered and tether_form in ("compliant", "slaved")
        self.slaved = self.tethered and tether_form == "slaved"
        self.smoothing_m = float(smoothing_m)
        self.norm_eps_m = float(norm_eps_m)
        R = self.robots = problem.robots.count
        t = problem.tether
        L = t.arm_length_m
        self.arm_length_m = L

        # formation-frame rest positions of the robots (from the full topology) -> unit corners
        self.robot_offsets_m = np.asarray(topo.positions_m[topo.robot_nodes], float)  # (R,3) formation frame
        # nodes
        self.hub = R if self.tethered else None
        self.nodes = R + (1 + R * self.M if self.tethered else 0)
        mass = np.full(self.nodes, 0.0)
        mass[:R] = problem.robots.mass_kg
        if self.quasi_static:  # each robot carries its arm's mass; no tether nodes or forces
            mass[:R] += t.rho_kg_m3 * t.area_m2 * L
        elements: list[TetherElement] = []
        if self.tethered:
            l0 = L / (self.M + 1)
            EA = t.E_pa * t.area_m2
            k = EA / l0
            m_e = t.rho_kg_m3 * t.area_m2 * l0
            d = float(t.element_damping_n_s_m(l0))
            for a in range(R):
                chain = [self.hub] + [self.interior_node(a, j) for j in range(1, self.M + 1)] + [a]
                for i, j in zip(chain[:-1], chain[1:]):
                    elements.append(TetherElement(i, j, l0, k, d, a))
                    mass[i] += 0.5 * m_e
                    mass[j] += 0.5 * m_e
            self.element_mass_kg = m_e
            self.breaking_strain = t.strength / t.E_pa
        else:
            self.element_mass_kg = 0.0
            self.breaking_strain = t.strength / t.E_pa if self.arms else math.inf
        self.node_mass_kg = mass
        self.elements = tuple(elements)
        self.drag = drag_constants(problem)
        self.n_tension = len(elements) if self.compliant else 0
        self.nx = 6 * self.nodes + 13 + self.n_tension
        self.nu = 3 * R
        self.np = len(PARAM_NAMES)
        n3 = 3 * self.nodes
        self.slices = {
            "node_pos": slice(0, n3),
            "node_vel": slice(n3, 2 * n3),
            "robot_pos": slice(0, 3 * R),
            "robot_vel": slice(n3, n3 + 3 * R),
            "tether_pos": slice(3 * R, n3),
            "tether_vel": slice(n3 + 3 * R, 2 * n3),
            "target_pos": slice(2 * n3, 2 * n3 + 3),
            "target_vel": slice(2 * n3 + 3, 2 * n3 + 6),
            "target_quat": slice(2 * n3 + 6, 2 * n3 + 10),
            "target_omega": slice(2 * n3 + 10, 2 * n3 + 13),
        }
        if self.compliant:
            self.slices["tension"] = slice(2 * n3 + 13, 2 * n3 + 13 + self.n_tension)
        self._build()

    # ---- layout helpers -------------------------------------------------------------------
    def interior_node(self, arm: int, j: int) -> int:
        """Model node index of interior node ``j`` (1..M, from the hub out) on ``arm``."""
        return self.robots + 1 + arm * self.M + (j - 1)

    @property
    def key(self) -> tuple:
        """Everything the compiled Functions depend on (cache key)."""
        t = self.problem.tether
        return (self.kind, self.quasi_static, self.compliant, self.slaved, self.robots, self.M, self.substeps, self.radau_stages, self.smoothing_m,
                self.norm_eps_m,
                float(self.problem.robots.mass_kg), t.E_pa, t.rho_kg_m3, t.damping_law, t.diameter_m, t.arm_length_m,
                tuple(map(tuple, np.round(self.robot_offsets_m, 12))),
                tuple(np.round(self.target_inertia, 12).ravel()), self.attitude_substeps,
                tuple(sorted(self.drag.items())) if self.drag else None)

    @property
    def settings(self) -> dict:
        return {"topology": self.kind, "tether_model": "quasi-static" if self.quasi_static else
                ("dynamic" if self.tethered else "none"), "robots": self.robots, "tether_nodes_per_arm": self.M,
                "tether_form": "slaved" if self.slaved else ("compliant" if self.compliant else "force"),
                "substeps": self.substeps, "attitude_substeps": self.attitude_substeps, "smoothing_m": self.smoothing_m, "norm_eps_m": self.norm_eps_m,
                "nodes": self.nodes, "states": self.nx, "elements": len(self.elements)}

    def unpack(self, x) -> dict:
        """Named numpy views of a state vector ``(nx,)`` or trajectory ``(T, nx)``."""
        x = np.asarray(x, float)
        lead = x.shape[:-1]
        out = {}
        for name, sl in self.slices.items():
            v = x[..., sl]
            out[name] = v.reshape(lead + (-1, 3)) if name not in ("target_pos", "target_vel", "target_quat",
                                                                  "target_omega", "tension") else v
        return out

    def stiff_rate_rad_s(self) -> float:
        """Upper bound of the taut tether's fastest eigenvalue magnitude (elementwise two-mass bound)."""
        best = 0.0
        m = self.node_mass_kg
        for e in self.elements:
            inv = 1 / m[e.i] + 1 / m[e.j]
            best = max(best, math.sqrt(e.stiffness_n_m * inv) + e.damping_n_s_m * inv)
        return best

    def formation_coordinates(self) -> np.ndarray:
        """Linear map ``x = C x̃`` from formation coordinates to the state (``(nx, nx)``, invertible).

        ``x̃`` has the state's layout, but in the node slots: robots 0..R−2 hold their offset from
        the robots' centroid, the slot of robot R−1 holds the centroid itself (its offset is minus
        the others' sum), the tether nodes hold their offset from the centroid; the same for the
        velocities; the target is unchanged. In absolute coordinates the reduced tether's stretch
        (mm, against k = EA/l0 ~ 10⁴ N/m) is a difference of positions of 1 km: an NLP in them
        sees curvatures of k/s · (1 km)², and IPOPT's Newton steps fail (measured: restoration
        failure from the first iterations). In formation coordinates a stretch is a difference of
        metre-sized offsets."""
        nx, R, n3 = self.nx, self.robots, 3 * self.nodes
        C = np.eye(nx)
        c = R - 1  # slot of the centroid
        for base in (0, n3):
            blk = np.zeros((self.nodes, self.nodes))
            for i in range(self.nodes):
                blk[i, c] = 1.0
                if i != c:
                    blk[i, i] = 1.0
            for j in range(R - 1):
                blk[c, j] = -1.0
            C[base:base + n3, base:base + n3] = np.kron(blk, np.eye(3))
        return C

    def formation_state(self, hub_pos, hub_vel, normal, target_pos=(0, 0, 0), target_vel=(0, 0, 0),
                        target_quat=(1, 0, 0, 0), target_omega=(0, 0, 0)) -> np.ndarray:
        """State of the formation in its rest shape (arms straight, unstretched) in the plane with
        ``normal`` (``topology.formation_basis``), all nodes moving at ``hub_vel``; the target's
        ``target_omega`` is its inertial angular velocity in body axes (``orbit.inertial_rate``)."""
        from ..topology import formation_basis

        basis = formation_basis(normal)
        hub_pos = np.asarray(hub_pos, float)
        pos = np.zeros((self.nodes, 3))
        off = self.robot_offsets_m @ basis
        pos[: self.robots] = hub_pos + off
        if self.tethered:
            pos[self.hub] = hub_pos
            for a in range(self.robots):
                for j in range(1, self.M + 1):
                    pos[self.interior_node(a, j)] = hub_pos + off[a] * j / (self.M + 1)
        vel = np.tile(np.asarray(hub_vel, float), (self.nodes, 1))
        return np.concatenate([pos.ravel(), vel.ravel(), target_pos, target_vel, target_quat, target_omega,
                               np.zeros(self.n_tension)]).astype(float)

    # ---- symbolic construction ------------------------------------------------------------
    def _tether_terms(self, x):
        n3 = 3 * self.nodes
        pos = ca.reshape(x[0:n3], 3, self.nodes)
        vel = ca.reshape(x[n3:2 * n3], 3, self.nodes)
        s = self.smoothing_m
        forces = [ca.SX.zeros(3, 1) for _ in range(self.nodes)]
        tensions, stretches = [], []
        for ie, e in enumerate(self.elements):
            r = pos[:, e.j] - pos[:, e.i]
            v = vel[:, e.j] - vel[:, e.i]
            ell = ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)
            rhat = r / ell
            delta = ell - e.rest_length_m
            z = delta / s
            if self.compliant:  # the tension is a state (algebraic): its law is a collocation row
                T = x[self.slices["tension"].start + ie]
            else:
                T = e.stiffness_n_m * s * softplus(z) + sigmoid(z) * e.damping_n_s_m * ca.dot(v, rhat)
            forces[e.i] = forces[e.i] + T * rhat
            forces[e.j] = forces[e.j] - T * rhat
            tensions.append(T)
            stretches.append(delta)
        acc = ca.vertcat(*[forces[i] / self.node_mass_kg[i] for i in range(self.nodes)])
        return acc, ca.vertcat(*tensions) if tensions else ca.SX(0, 1), \
            ca.vertcat(*stretches) if stretches else ca.SX(0, 1)

    def _drag_terms(self, x):
        """Drag (module docstring): the force on each node (list of (3, 1)) and the target's
        acceleration (3, 1); None without air."""
        D = self.drag
        if D is None:
            return None
        n3, R = 3 * self.nodes, self.robots
        pos = ca.reshape(x[0:n3], 3, self.nodes)
        vel = ca.reshape(x[n3:2 * n3], 3, self.nodes)
        va, law = D["air_m_s"], D["law"]
        forces = [ca.SX.zeros(3, 1) for _ in range(self.nodes)]
        for i in range(R):
            forces[i] = forces[i] + ca.vertcat(*body_drag_acceleration(vel[:, i], va, D["robot"]))
        if self.tethered:
            for e in self.elements:
                r = pos[:, e.j] - pos[:, e.i]
                ell = ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)
                for k in (e.i, e.j):
                    f = tether_drag_force(D["tether"] * ell, vel[:, k], va, r / ell, law)
                    forces[k] = forces[k] + ca.vertcat(*f)
        elif self.arms:  # quasi-static arms: the chord from the centroid, its drag on the robot
            c, vc = ca.sum2(pos[:, :R]) / R, ca.sum2(vel[:, :R]) / R
            coef = D["tether"] * self.arm_length_m
            for i in range(R):
                r = pos[:, i] - c
                e = r / ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)
                forces[i] = forces[i] + ca.vertcat(*tether_drag_force(coef, vel[:, i], va, e, law)) \
                    + ca.vertcat(*tether_drag_force(coef, vc, va, e, law))
        a_target = ca.vertcat(*body_drag_acceleration(x[2 * n3 + 3:2 * n3 + 6], va, D["target"]))
        return forces, a_target

    def _compliance(self, x, taut):
        """Compliance form of each element's law (metres of stretch), zero when the tension state
        ``T`` obeys it: taut (``taut`` = 1, the taut phase, where ``T ≥ arm tension > 0`` is
        required) the Kelvin-Voigt law of the simulator exactly, ``δ + (d/k) δ̇ − T/k`` (paper
        eqs. 1-3, ``T = k δ + d δ̇``; no smoothing: a taut element is never slack); otherwise the
        smoothed law of the force form, ``s·softplus(δ/s) + σ(δ/s) (d/k) δ̇ − T/k``. Linear in
        ``T`` with slope ``1/k``: as ``k → ∞`` the row tends to a rigid-length constraint instead
        of a force ``k δ`` whose derivatives grow with ``k`` (compliant constraints, XPBD)."""
        n3 = 3 * self.nodes
        pos = ca.reshape(x[0:n3], 3, self.nodes)
        vel = ca.reshape(x[n3:2 * n3], 3, self.nodes)
        s = self.smoothing_m
        rows = []
        for ie, e in enumerate(self.elements):
            r = pos[:, e.j] - pos[:, e.i]
            v = vel[:, e.j] - vel[:, e.i]
            ell = ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)
            delta = ell - e.rest_length_m
            rate = ca.dot(v, r) / ell
            T = x[self.slices["tension"].start + ie]
            c = e.damping_n_s_m / e.stiffness_n_m
            exact = delta + c * rate
            smooth = s * softplus(delta / s) + sigmoid(delta / s) * c * rate
            rows.append(taut * exact + (1 - taut) * smooth - T / e.stiffness_n_m)
        return ca.vertcat(*rows)

    def _slaved_stage(self, res, X, u, p):
        """Stage residual with the tether nodes' rows replaced (``tether_form = "slaved"``): the
        73 mg-4 mg tether nodes against 3 kg robots are a singular perturbation (axial modes
        10³-10⁴ rad/s); on its slow manifold each node moves with the formation — velocity the
        robots' centroid velocity — and its elements balance its inertia in the formation's
        acceleration: ``Σ_e T_e r̂_e = m_i (ΣF/M + g(c) − g(r_i))`` (``ΣF`` the thrust, ``M`` the
        total mass, ``g`` HCW; the tether forces are internal). Rows: the force balance (N) in
        the position slots, ``v_i − v_c`` in the velocity slots; index-1 algebraic equations."""
        R, n3 = self.robots, 3 * self.nodes
        n = p[0]
        pos = ca.reshape(X[0:n3], 3, self.nodes)
        vel = ca.reshape(X[n3:2 * n3], 3, self.nodes)
        c = ca.sum2(pos[:, :R]) / R
        vc = ca.sum2(vel[:, :R]) / R
        Ftot = ca.sum2(ca.reshape(u, 3, R))
        a_f = Ftot / float(self.node_mass_kg.sum())
        forces = [ca.SX.zeros(3, 1) for _ in range(self.nodes)]
        for ie, e in enumerate(self.elements):
            r = pos[:, e.j] - pos[:, e.i]
            rhat = r / ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)
            T = X[self.slices["tension"].start + ie]
            forces[e.i] = forces[e.i] + T * rhat
            forces[e.j] = forces[e.j] - T * rhat
        bal, kin = [], []
        for i in range(R, self.nodes):
            d = c - pos[:, i]
            dg = ca.vertcat(*hcw_acceleration(d, (0, 0, 0), n))  # g(c) − g(r_i) at equal velocities
            bal.append(forces[i] - self.node_mass_kg[i] * (a_f + dg))
            kin.append(vel[:, i] - vc)
        return ca.vertcat(res[0:3 * R], *bal, res[n3:n3 + 3 * R], *kin, res[2 * n3:])

    def _build(self):
        nx, nu = self.nx, self.nu
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        p = ca.SX.sym("p", self.np)
        dt = ca.SX.sym("dt")
        a_t = ca.SX.sym("a_tether", 3 * self.nodes)
        n = p[0]
        n3 = 3 * self.nodes
        R = self.robots

        def hcw_acc(r, v):
            return ca.vertcat(*hcw_acceleration(r, v, n))

        acc_t, tens, stretch = self._tether_terms(x)
        self.tether_accel = ca.Function("tether_accel", [x], [acc_t], ["x"], ["a"])
        self.tension = ca.Function("tension", [x], [tens], ["x"], ["T"])
        self.stretch = ca.Function("stretch", [x], [stretch], ["x"], ["delta"])

        # quasi-static taut arms: each robot pulled towards the centroid by the tension p[1]
        pull = [ca.SX.zeros(3, 1) for _ in range(R)]
        if self.quasi_static:
            rob = ca.reshape(x[0:3 * R], 3, R)
            c = ca.sum2(rob) / R
            for i in range(R):
                r = rob[:, i] - c
                pull[i] = -p[P_TENSION] * r / ca.sqrt(ca.sumsqr(r) + self.norm_eps_m ** 2)

        drag = self._drag_terms(x)
        f_drag = drag[0] if drag else [0.0] * self.nodes
        a_drag_t = drag[1] if drag else 0.0
        a_drag = ca.vertcat(*[f_drag[i] / self.node_mass_kg[i] for i in range(self.nodes)], a_drag_t) if drag \
            else ca.SX.zeros(n3 + 3)
        self.drag_accel = ca.Function("drag_accel", [x], [a_drag], ["x"], ["a"])  # nodes, then the target

        # dynamics with a given tether acceleration a_t
        dpos, dvel = [], []
        for i in range(self.nodes):
            r = x[3 * i:3 * i + 3]
            v = x[n3 + 3 * i:n3 + 3 * i + 3]
            acc = hcw_acc(r, v) + a_t[3 * i:3 * i + 3]
            if i < R:
                acc = acc + (u[3 * i:3 * i + 3] + pull[i]) / self.node_mass_kg[i]
            if drag:
                acc = acc + f_drag[i] / self.node_mass_kg[i]
            dpos.append(v)
            dvel.append(acc)
        tr = x[2 * n3:2 * n3 + 3]
        tv = x[2 * n3 + 3:2 * n3 + 6]
        q = x[self.slices["target_quat"]]
        w = x[self.slices["target_omega"]]
        dq, dw = attitude_rates(q, w, self.target_inertia, np.linalg.inv(self.target_inertia), n)
        xdot_ext = ca.vertcat(*dpos, *dvel, tv, hcw_acc(tr, tv) + a_drag_t, *dq, *dw, ca.SX.zeros(self.n_tension))
        self.f_ext = ca.Function("f_ext", [x, u, p, a_t], [xdot_ext], ["x", "u", "p", "a_tether"], ["xdot"])
        self.f = ca.Function("f", [x, u, p], [self.f_ext(x, u, p, acc_t)], ["x", "u", "p"], ["xdot"])

        h = dt / self.substeps
        if self.tethered:
            x_next = _rk4(lambda y: self.f(y, u, p), x, h, self.substeps)
        else:
            x_next = self._lti_rk4(x, u, p, h, pull, drag)
        self.step = ca.Function("step", [x, u, p, dt], [x_next], ["x", "u", "p", "dt"], ["x_next"])
        xn = ca.SX.sym("x_next", nx)
        a_n = self.tether_accel(xn)
        self.step_imex = ca.Function(
            "step_imex", [x, u, p, dt, xn], [_rk4(lambda y: self.f_ext(y, u, p, a_n), x, h, self.substeps)],
            ["x", "u", "p", "dt", "x_next"], ["x_next_pred"])

        # Radau IIA collocation (implicit, L-stable, stiffly accurate: the last stage is x_next)
        s_c = self.radau_stages
        A_r = RADAU_IIA[s_c][0]
        xc = ca.SX.sym("x_stages", nx * (s_c - 1))
        stages = [xc[j * nx:(j + 1) * nx] for j in range(s_c - 1)] + [xn]
        fs = [self.f(X, u, p) for X in stages]
        res = [stages[j] - x - dt * sum(float(A_r[j][l]) * fs[l] for l in range(s_c)) for j in range(s_c)]
        if self.compliant:  # tension states: the element law at each stage (index-1 DAE, stiffly accurate)
            nd = nx - self.n_tension
            taut = ca.if_else(p[P_TENSION] > 0, 1, 0)
            self.compliance = ca.Function("compliance", [x, p], [self._compliance(x, taut)], ["x", "p"], ["residual"])
            res = [ca.vertcat(res[j][0:nd], self._compliance(stages[j], taut)) for j in range(s_c)]
            if self.slaved:  # tether nodes on the slow manifold: algebraic force balance, moving with the robots
                res = [self._slaved_stage(res[j], stages[j], u, p) for j in range(s_c)]
        self.collocation = ca.Function("collocation", [x, xc, xn, u, p, dt], [ca.vertcat(*res)],
                                       ["x", "x_stages", "x_next", "u", "p", "dt"], ["residual"])

    def _lti_rk4(self, x, u, p, h, pull, drag=None):
        """RK4 of the model without tether forces, written as its matrices: for ``ẋ = A x + b``
        (HCW per node; ``b`` the thrust, the arm pull and the drag, held over the step at their
        values at ``x``) ``substeps`` RK4 steps of ``h`` give exactly ``x⁺ = Pᵐ x + (Σ_{j<m} Pʲ) h Q
        b`` with ``P = I + Z + Z²/2 + Z³/6 + Z⁴/24``, ``Q = I + Z/2 + Z²/6 + Z³/24``, ``Z = hA``:
        the same numbers as stepping RK4 on ``f`` without air (the pull is the only other
        state-dependent force: held at its start value, it is exact while the 'x' keeps its
        orientation, as in the taut phase; the held drag departs from RK4 of ``f`` by 4e-8 m over a
        6 s step of a formation deformed by 0.3 N of thrust, measured at 500 km), at a fraction of
        the expression size, so that the NLP's Jacobian and Hessian stay small (per
        interval: Jacobian 15.3 k -> 2.3 k, Hessian 38 k -> 2.6 k instructions). The target's
        attitude: see :meth:`_attitude_step`."""
        n = p[0]
        m = self.substeps
        n3 = 3 * self.nodes
        R = self.robots

        def powers(Z, k):
            out = [ca.SX.eye(Z.shape[0])]
            for _ in range(k):
                out.append(ca.mtimes(out[-1], Z))
            return out

        rv = ca.SX.sym("rv", 6)  # HCW is linear in [r, v]: its matrix is the Jacobian of the law
        A6 = ca.vertcat(ca.horzcat(ca.SX.zeros(3, 3), ca.SX.eye(3)),
                        ca.jacobian(ca.vertcat(*hcw_acceleration(rv[0:3], rv[3:6], n)), rv))
        Z = powers(h * A6, 4)
        P6 = Z[0] + Z[1] + Z[2] / 2 + Z[3] / 6 + Z[4] / 24
        Q6 = Z[0] + Z[1] / 2 + Z[2] / 6 + Z[3] / 24
        Pm = powers(P6, m)
        S6 = sum(Pm[:m][1:], Pm[0])  # Σ_{j<m} Pʲ
        G6 = ca.mtimes(S6, Q6)[:, 3:6] * h  # response to a constant acceleration
        Pm6 = Pm[m]
        pos_next, vel_next = [], []
        for i in range(self.nodes):
            rv = ca.vertcat(x[3 * i:3 * i + 3], x[n3 + 3 * i:n3 + 3 * i + 3])
            y = ca.mtimes(Pm6, rv)
            if i < R:
                f = u[3 * i:3 * i + 3] + pull[i] + (drag[0][i] if drag else 0.0)
                y = y + ca.mtimes(G6, f / self.node_mass_kg[i])
            pos_next.append(y[0:3])
            vel_next.append(y[3:6])
        tgt = ca.mtimes(Pm6, x[2 * n3:2 * n3 + 6])
        if drag:
            tgt = tgt + ca.mtimes(G6, drag[1])
        q_next, w_next = self._attitude_step(x[self.slices["target_quat"]], x[self.slices["target_omega"]], n, h * m)
        return ca.vertcat(*pos_next, *vel_next, tgt, q_next, w_next)

    def _attitude_step(self, q, w, n, H):
        """The target's torque-free attitude over ``H``: ``q⁺ = q_z(−nH) ⊗ q_b``, the LVLH frame's
        turn exactly (it commutes with the body's motion, ``orbit.torque_free_attitude``), ``q_b``
        the body's rotation in inertial space from ``q``. Isotropic inertia (``ω`` constant):
        exactly ``q_b = q ⊗ exp(ω H / 2)`` (its matrix exponential), so the spin needs no substeps
        and does not change the discretisation (a study varying the spin keeps one compiled NLP);
        otherwise ``attitude_substeps`` RK4 steps of Euler's equations and the kinematics
        (``orbit.attitude_rates`` with ``n = 0``), ``q_b`` normalised."""
        if self.target_isotropic:
            Om = 0.5 * ca.vertcat(ca.horzcat(0, -w[0], -w[1], -w[2]),
                                  ca.horzcat(w[0], 0, w[2], -w[1]),
                                  ca.horzcat(w[1], -w[2], 0, w[0]),
                                  ca.horzcat(w[2], w[1], -w[0], 0))  # q ⊗ (0, ω) = 2 Om q
            # (Om H)² = −φ² I with φ = |ω| H / 2, so exp(Om H) = cos φ I + (sin φ / φ) Om H
            phi = ca.sqrt(ca.sumsqr(w) + 1e-30) * H / 2  # (+1e-30: differentiable in ω at ω = 0)
            small = phi < 1e-4
            sinc = small * (1 - phi ** 2 / 6 + phi ** 4 / 120) + (1 - small) * ca.sin(phi) / ca.fmax(phi, 1e-12)
            q_b = ca.mtimes(ca.cos(phi) * ca.SX.eye(4) + sinc * H * Om, q)
            w_next = w
        else:
            J = self.target_inertia
            Ji = np.linalg.inv(J)

            def rate(y):
                dq, dw = attitude_rates(y[0:4], y[4:7], J, Ji, 0.0)
                return ca.vertcat(*dq, *dw)

            k = self.attitude_substeps
            hh = H / k
            y = _rk4(rate, ca.vertcat(q, w), hh, k)
            q_b = y[0:4] / ca.norm_2(y[0:4])
            w_next = y[4:7]
        c, s = ca.cos(n * H / 2), ca.sin(n * H / 2)  # q_z(−nH) = (c, 0, 0, −s), applied from the left
        q_next = ca.vertcat(c * q_b[0] + s * q_b[3], c * q_b[1] + s * q_b[2],
                            c * q_b[2] - s * q_b[1], c * q_b[3] - s * q_b[0])
        return q_next, w_next

    def params(self, mean_motion_rad_s: float | None = None, arm_tension_n: float = 0.0) -> np.ndarray:
        """The parameter vector ``p`` (:data:`PARAM_NAMES`; the orbit from the problem by default;
        arms slack)."""
        n = self.problem.orbit.mean_motion_rad_s if mean_motion_rad_s is None else mean_motion_rad_s
        return np.array([float(n), float(arm_tension_n)])
