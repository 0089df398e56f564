"""The :class:`Plan` and its HDF5 file; the open-loop controller.

HDF5 layout of ``plan.h5`` (open it with h5py, MATLAB or HDFView; SI units, LVLH frame)::

    /                       attributes: format = "tetheropt-plan", version = 2, kind ("approach" |
                            "reel-in"), objective_kind ("energy" | "fuel" | "time" | "peak_tension"),
                            objective (float),
                            status (IPOPT return status), success (bool), iterations (int),
                            build_s, solve_s (float, wall seconds), warm (bool),
                            problem_name, settings_json (model + transcription settings, JSON),
                            meta_json (direction, standoff, capture speed, ..., JSON),
                            problem_json (the resolved problem the plan was solved for, JSON)
    /t                      (N+1,)            s      shooting-node times, t[0] = 0
    /x                      (N+1, states)     SI     model state at the nodes (layout: /state_names)
    /thrust                 (N, robots, 3)    N      piecewise-constant thrust on [t[k], t[k+1])
    /state_names            (states,)         str    name of every state entry ("node_pos[3].y", ...)
    /node_mass_kg           (nodes,)          kg     lumped masses of the model nodes
    /robot_nodes            (robots,)         int    model node of each robot (0..R-1)
    /solver/w               (nw,)                    IPOPT's primal solution (scaled)
    /solver/lam_g           (ng,)                    constraint multipliers
    /solver/lam_x           (nw,)                    bound multipliers
    /solver/P               (np,)                    NLP parameter vector of the solve

Reel-in plans (kind "reel-in") add three datasets (optional: files without them load as plans
without reels)::

    /reel_rate              (N, robots)       m/s    mean reel rate on [t[k], t[k+1]), positive reels in
    /tension                (N, robots)       N      planned arm tension on [t[k], t[k+1])
    /arm_length             (N+1, robots)     m      deployed arm length (robot to anchor) at the nodes

State entries: node_pos (nodes×3) then node_vel (nodes×3), target_pos (3), target_vel (3),
target_quat (4, body->LVLH, scalar first), target_omega (3, rad/s, the target's inertial angular
velocity in body axes), then the tension states of a compliant tether (N); model nodes are the
robots, then the hub, then the interior tether nodes arm by arm (see ``tetheropt.symbolic.model``).
A reel-in plan's state (``tetheropt.plan.reel_in.state_names``): robot_pos (robots×3), robot_vel
(robots×3), then the same 13 target entries; robots that gripped before the plan ride with the
target. Its meta_json holds the anchors, docking points and faces (body frame and LVLH), the
planned and the already gripping robots, the tension, thrust, rate and slew bounds, the reel rates
at the nodes (``reel_rate_nodes_m_s``), the start time (``start_time_s``, the simulator's clock at
t[0]) and the start's source (``start``: trajectory file and time).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import TetheroptError

FORMAT_VERSION = 2  # files of another version hold another state layout in /x
OPTIONAL_DATASETS = ("reel_rate", "tension", "arm_length")  # reel-in plans only


@dataclass
class Plan:
    t: np.ndarray  # (N+1,) s
    x: np.ndarray  # (N+1, states)
    thrust: np.ndarray  # (N, robots, 3) N, LVLH
    settings: dict  # model + transcription settings
    objective_kind: str
    objective: float
    status: str
    success: bool
    iterations: int
    build_s: float
    solve_s: float
    warm: bool = False
    kind: str = "approach"
    problem_name: str = ""
    meta: dict = field(default_factory=dict)
    state_names: list = field(default_factory=list)
    node_mass_kg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lam_g: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lam_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    P: np.ndarray = field(default_factory=lambda: np.zeros(0))
    problem: dict = field(default_factory=dict)  # the resolved problem (Problem.to_dict()) it was solved for
    reel_rate: np.ndarray | None = None  # (N, robots) m/s, reel-in plans: mean reel rate per interval (+ reels in)
    tension: np.ndarray | None = None  # (N, robots) N, reel-in plans: arm tension per interval
    arm_length: np.ndarray | None = None  # (N+1, robots) m, reel-in plans: arm length at the nodes

    @property
    def intervals(self) -> int:
        return int(self.thrust.shape[0])

    @property
    def robots(self) -> int:
        return int(self.thrust.shape[1])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def robot_mass_kg(self) -> np.ndarray:
        return self.node_mass_kg[: self.robots]

    def delta_v_m_s(self) -> np.ndarray:
        """Δv of each robot, ``∫|F|/m dt`` (robots,) m/s."""
        dt = np.diff(self.t)
        return (np.linalg.norm(self.thrust, axis=2) * dt[:, None]).sum(axis=0) / self.robot_mass_kg()

    def states(self) -> dict:
        """Named views (``node_pos`` (N+1, nodes, 3), ``target_quat`` (N+1, 4), ``target_omega``
        (N+1, 3), ...)."""
        nodes = len(self.node_mass_kg)
        n3 = 3 * nodes
        x = self.x
        R = self.robots
        pos = x[:, :n3].reshape(len(x), nodes, 3)
        vel = x[:, n3:2 * n3].reshape(len(x), nodes, 3)
        return {"node_pos": pos, "node_vel": vel, "robot_pos": pos[:, :R], "robot_vel": vel[:, :R],
                "target_pos": x[:, 2 * n3:2 * n3 + 3], "target_vel": x[:, 2 * n3 + 3:2 * n3 + 6],
                "target_quat": x[:, 2 * n3 + 6:2 * n3 + 10], "target_omega": x[:, 2 * n3 + 10:2 * n3 + 13]}

    # ---- files ----------------------------------------------------------------------------
    def save(self, path) -> Path:
        import h5py

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w") as h:
            h.attrs.update({"format": "tetheropt-plan", "version": FORMAT_VERSION, "kind": self.kind,
                            "objective_kind": self.objective_kind, "objective": float(self.objective),
                            "status": self.status, "success": bool(self.success),
                            "iterations": int(self.iterations), "build_s": float(self.build_s),
                            "solve_s": float(self.solve_s), "warm": bool(self.warm),
                            "problem_name": self.problem_name, "settings_json": json.dumps(self.settings),
                            "meta_json": json.dumps(self.meta), "problem_json": json.dumps(self.problem)})
            h["t"] = self.t
            h["x"] = self.x
            h["thrust"] = self.thrust
            h["state_names"] = np.array(self.state_names, dtype=h5py.string_dtype())
            h["node_mass_kg"] = self.node_mass_kg
            h["robot_nodes"] = np.arange(self.robots)
            g = h.create_group("solver")
            for k in ("w", "lam_g", "lam_x", "P"):
                g[k] = getattr(self, k)
            for k in OPTIONAL_DATASETS:
                if getattr(self, k) is not None:
                    h[k] = getattr(self, k)
        return path

    @classmethod
    def load(cls, path) -> "Plan":
        import h5py

        path = Path(path)
        if not path.is_file():
            raise TetheroptError(f"plan file not found: {path}")
        with h5py.File(path, "r") as h:
            if h.attrs.get("format") != "tetheropt-plan":
                raise TetheroptError(f"{path}: not a tetheropt plan file")
            a = h.attrs
            if int(a.get("version", 0)) != FORMAT_VERSION:
                raise TetheroptError(f"{path}: plan file version {a.get('version')}, this tetheropt reads version"
                                     f" {FORMAT_VERSION} (its state carries the target's angular velocity): plan again")
            return cls(t=h["t"][()], x=h["x"][()], thrust=h["thrust"][()],
                       settings=json.loads(a["settings_json"]), objective_kind=str(a["objective_kind"]),
                       objective=float(a["objective"]), status=str(a["status"]), success=bool(a["success"]),
                       iterations=int(a["iterations"]), build_s=float(a["build_s"]), solve_s=float(a["solve_s"]),
                       warm=bool(a["warm"]), kind=str(a["kind"]), problem_name=str(a["problem_name"]),
                       meta=json.loads(a["meta_json"]),
                       state_names=[s.decode() if isinstance(s, bytes) else str(s) for s in h["state_names"][()]],
                       node_mass_kg=h["node_mass_kg"][()], w=h["solver/w"][()], lam_g=h["solver/lam_g"][()],
                       lam_x=h["solver/lam_x"][()], P=h["solver/P"][()],
                       problem=json.loads(a["problem_json"]) if "problem_json" in a else {},
                       **{k: h[k][()] for k in OPTIONAL_DATASETS if k in h})


class OpenLoop:
    """Controller playing a plan's thrust: zero-order hold on ``[t[k], t[k+1])``, zero after the end.

    ``controller(t, observation) -> (robots, 3)`` N, LVLH; ``t`` is time since the plan's start
    (plus ``t0``). A reel-in plan (``plan.reel_rate`` present) returns a
    :class:`tetheropt.sim.Command` instead: the thrust as above, the reel rate (m/s, + reels in)
    interpolated linearly between the plan's node rates (``meta["reel_rate_nodes_m_s"]``, continuous
    as the robot's radial speed is; the interval means ``plan.reel_rate`` when absent), grippers
    armed. After the plan's end, and for a robot once its gripper holds (``observation.grip``,
    ``hold_on_grip``), the reel holds (rate 0) and the thrust is zero.
    """

    def __init__(self, plan: Plan, t0: float = 0.0, hold_on_grip: bool = True):
        self.t = np.asarray(plan.t, float) + t0
        self.thrust = np.asarray(plan.thrust, float)
        self._zero = np.zeros(self.thrust.shape[1:])
        # simulator clocks are sums of steps: 0.49999999 s means the interval that starts at 0.5 s
        self._tol = 1e-9 * float(np.min(np.diff(self.t))) if len(self.t) > 1 else 0.0
        self.reel = plan.reel_rate is not None
        self.hold_on_grip = bool(hold_on_grip)
        fmax = plan.meta.get("max_thrust_n") if self.reel else None
        self._fmax = float(fmax) if fmax else None
        if self.reel:
            nodes = plan.meta.get("reel_rate_nodes_m_s")
            self.rate_nodes = np.asarray(nodes, float) if nodes is not None else None
            self.rate = np.asarray(plan.reel_rate, float)

    def _thrust(self, t):
        if t < self.t[0] or t >= self.t[-1]:
            return self._zero.copy()
        k = int(np.searchsorted(self.t, t, side="right") - 1)
        F = self.thrust[min(k, len(self.thrust) - 1)].copy()
        if self._fmax is not None:  # (a plan on its thrust bound is on it to IPOPT's tolerance, 1e-8)
            nf = np.linalg.norm(F, axis=-1, keepdims=True)
            F *= np.minimum(1.0, self._fmax / np.maximum(nf, 1e-300))
        return F

    def reel_rate(self, t) -> np.ndarray:
        """(robots,) m/s at time ``t`` (0 outside the plan)."""
        if t < self.t[0] or t >= self.t[-1]:
            return np.zeros(self.thrust.shape[1])
        if self.rate_nodes is not None:
            return np.array([np.interp(t, self.t, self.rate_nodes[:, r]) for r in range(self.rate_nodes.shape[1])])
        k = int(np.searchsorted(self.t, t, side="right") - 1)
        return self.rate[min(k, len(self.rate) - 1)].copy()

    def __call__(self, t, observation=None):
        t = t + self._tol
        F = self._thrust(t)
        if not self.reel:
            return F
        from ..sim.simulator import Command

        u = self.reel_rate(t)
        if self.hold_on_grip and observation is not None and getattr(observation, "grip", None) is not None:
            held = np.asarray(observation.grip).astype(bool)
            F[held] = 0.0
            u[held] = 0.0
        return Command(thrust=F, reel_rate=u, grip=np.ones(len(u)))


def open_loop(plan: Plan, t0: float = 0.0, **kwargs) -> OpenLoop:
    """A controller ``(t, observation) -> thrust (robots, 3)`` (a Command for a reel-in plan) that
    plays ``plan`` open loop."""
    return OpenLoop(plan, t0, **kwargs)
