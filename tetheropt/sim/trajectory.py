"""Trajectory: the decimated record of a simulation, saved to and loaded from HDF5.

HDF5 layout (open it with h5py, no tetheropt needed; every dataset carries a ``units`` attribute)::

    /                      attrs: format="tetheropt-trajectory", version, status, message,
                                  problem (JSON of the resolved problem), dt_s, wall_time_s,
                                  breaking_load_n
    /t                     (T,)        s
    /node_pos, /node_vel   (T, N, 3)   m, m/s       LVLH
    /node_mass             (N,)        kg           robots included
    /edges                 (E, 2)      node indices
    /robot_nodes           (R,)        robot i is node robot_nodes[i]
    /rest_length           (T, E)      m
    /tension               (T, E)      N            at the sample instant
    /thrust                (T, R, 3)   N            LVLH, held command
    /grip                  (T, R)      1 while robot r's gripper holds
    /robot_omega           (T, R, 3)   rad/s        robots' spin, LVLH (0 unless robots.attitude = "free")
    /target/pos, /vel      (T, 3)      m, m/s       centre of mass, LVLH
    /target/quat           (T, 4)      body->LVLH, scalar first
    /target/omega          (T, 3)      rad/s        relative to LVLH, body axes
    /target/vertices       (V, 3)      m            body frame, about the centre of mass
    /target/face_vertices  (sum,) int, /target/face_start (F+1,) int: face f is
                           face_vertices[face_start[f]:face_start[f+1]]
    /contact/force, /torque (T, 3)     N, N m       on the target (torque about its CoM), LVLH
    /contact/count         (T,)        contacts active (max over the interval)
    /contact/peak_force    (T,)        N            max normal force over the interval
    /contact/peak_force_robots, /peak_force_tether (T,) N   the same on the robots' spheres alone, and
                           on the tether's nodes and segments (and a payload's corners) alone
    /contact/peak_penetration (T,)     m            max depth over the interval
    /peak_tension          (T,)        N            max tether element tension over the interval (not a payload's bars)
    /energy/<term>         (T,)        J            kinetic_nodes, kinetic_target, elastic,
                           contact_potential, grip_potential, dissipated_tether,
                           dissipated_contact, dissipated_friction, dissipated_grip,
                           work_thrust (of the thrust and of Simulator.push), work_drag,
                           work_orbit, work_reel (the reel motors'),
                           dissipated_clutch (the slip clutches' ∫T dl), dissipated_reel (nodes
                           caught by a reel, less the contact potential of a node let
                           out inside the target), dissipated_self_contact (the tether's
                           impulses on itself, contact.self_contact), work_switching (energy that contact episodes bring
                           in by starting or ending at a depth: reported, not part of the balance),
                           dissipated_break (strain energy of elements that broke or were
                           let go), work_roll (the roll drives'), dissipated_free_flight (lost by
                           the free-flight step, sim.free_flight)
    /reels/arm_length      (T, R)      m            deployed rest length of each arm
    /reels/tension         (T, R)      N            tension at each robot's reel
    /reels/stored_length   (T, R)      m            spare tether on each reel
    /reels/stowed          (T, R)      int          nodes stowed on each reel (arm_nodes[r, 1..k])
    /reels/speed           (T, R)      m/s          each reel motor's reel-in rate (slews to the command)
    /reels/command         (T, R)      m/s          held reel-rate command (positive reels in)
    /reels/arm_nodes       (R, M+1)    int          each arm from the robot to its junction, −1 padded
    /grip_anchor, /grip_normal (T, R, 3) m, 1       body frame, of each closed grip
    /robot_contact         (T, R)      1 while robot r's shell touches the target
    /robot_rolling         (T, R)      1 while robot r's gripper rolls over the surface
    /robot_attached        (T, R)      1 while robot r's arm is whole (0: detached or broken)
    /payload/pos           (T, 3)      m            the payload's centre of mass, LVLH ([payload]; empty without)
    /payload/quat          (T, 4)      1            its attitude payload->LVLH, scalar first (best fit of its nodes)
    /events                (K, 4)      [t s, kind (1 grip, 2 release, 3 opened), robot, value]
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import TetheroptError

ENERGY_TERMS = ("kinetic_nodes", "kinetic_target", "elastic", "contact_potential", "grip_potential",
                "dissipated_tether", "dissipated_contact", "dissipated_friction", "dissipated_grip",
                "work_thrust", "work_drag", "work_orbit", "work_switching", "work_reel", "dissipated_clutch",
                "dissipated_reel", "dissipated_break", "work_roll", "dissipated_self_contact", "dissipated_free_flight")
EVENT_KINDS = {1: "grip", 2: "release", 3: "open", 4: "break", 5: "detach"}
FORMAT = "tetheropt-trajectory"
VERSION = 1

_SERIES = {  # name -> units, for the time series that live at the root
    "t": "s", "node_pos": "m", "node_vel": "m/s", "rest_length": "m", "tension": "N", "thrust": "N",
    "grip": "1", "peak_tension": "N",
}
_TARGET = {"target_pos": ("target/pos", "m"), "target_vel": ("target/vel", "m/s"),
           "target_quat": ("target/quat", "1"), "target_omega": ("target/omega", "rad/s")}
_CONTACT = {"contact_force": ("contact/force", "N"), "contact_torque": ("contact/torque", "N m"),
            "contact_count": ("contact/count", "1"), "peak_contact_force": ("contact/peak_force", "N"),
            "peak_penetration": ("contact/peak_penetration", "m")}

_OPTIONAL = {  # read when the file has them (reels, grips, payload, contact by body)
    "arm_length": ("reels/arm_length", "m"), "reel_tension": ("reels/tension", "N"),
    "stored_length": ("reels/stored_length", "m"), "reel_k": ("reels/stowed", "1"),
    "reel_speed": ("reels/speed", "m/s"), "reel_command": ("reels/command", "m/s"),
    "arm_nodes": ("reels/arm_nodes", "1"), "grip_anchor": ("grip_anchor", "m"),
    "grip_normal": ("grip_normal", "1"), "contact": ("robot_contact", "1"),
    "rolling": ("robot_rolling", "1"), "attached": ("robot_attached", "1"),
    "payload_pos": ("payload/pos", "m"), "payload_quat": ("payload/quat", "1"),
    "peak_robot_contact_force": ("contact/peak_force_robots", "N"),
    "peak_tether_contact_force": ("contact/peak_force_tether", "N")}


@dataclass
class Trajectory:
    """Decimated time series of one run; array shapes as in the module docstring."""

    t: np.ndarray
    node_pos: np.ndarray
    node_vel: np.ndarray
    rest_length: np.ndarray
    tension: np.ndarray
    thrust: np.ndarray
    grip: np.ndarray
    peak_tension: np.ndarray
    target_pos: np.ndarray
    target_vel: np.ndarray
    target_quat: np.ndarray
    target_omega: np.ndarray
    contact_force: np.ndarray
    contact_torque: np.ndarray
    contact_count: np.ndarray
    peak_contact_force: np.ndarray
    peak_penetration: np.ndarray
    energy: dict[str, np.ndarray]
    node_mass: np.ndarray
    edges: np.ndarray
    robot_nodes: np.ndarray
    target_vertices: np.ndarray
    target_faces: list[np.ndarray]
    events: list[dict] = field(default_factory=list)
    robot_omega: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    arm_length: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reel_tension: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    stored_length: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reel_k: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    reel_speed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reel_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    grip_anchor: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    grip_normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    contact: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))
    rolling: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))
    attached: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))
    arm_nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    payload_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    payload_quat: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    peak_robot_contact_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    peak_tether_contact_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: str = "completed"
    message: str = ""
    problem: dict = field(default_factory=dict)
    dt_s: float = 0.0
    wall_time_s: float = 0.0
    breaking_load_n: float = float("inf")

    @property
    def robot_pos(self) -> np.ndarray:
        """(T, R, 3) m, robot positions."""
        return self.node_pos[:, self.robot_nodes]

    @property
    def robot_vel(self) -> np.ndarray:
        return self.node_vel[:, self.robot_nodes]

    def total_energy(self) -> np.ndarray:
        """(T,) J, mechanical energy: kinetic + elastic + contact and grip potentials."""
        e = self.energy
        return (e["kinetic_nodes"] + e["kinetic_target"] + e["elastic"] + e["contact_potential"]
                + e["grip_potential"])

    def energy_residual(self, credit_switching: bool = False) -> np.ndarray:
        """(T,) J, what the audit does not explain: ΔE − (work in − dissipated). With
        ``credit_switching`` the energy of contact episodes that start or end at a depth (the
        penalty model's onset error, ``work_switching``) is counted as work in."""
        e = self.energy
        z = np.zeros_like(e["work_thrust"])
        work = e["work_thrust"] + e["work_drag"] + e["work_orbit"] + e.get("work_reel", z) + e.get("work_roll", z)
        if credit_switching:
            work = work + e.get("work_switching", 0.0)
        diss = (e["dissipated_tether"] + e["dissipated_contact"] + e["dissipated_friction"] + e["dissipated_grip"]
                + e.get("dissipated_clutch", z) + e.get("dissipated_reel", z) + e.get("dissipated_break", z)
                + e.get("dissipated_free_flight", z) + e.get("dissipated_self_contact", z))
        E = self.total_energy()
        return (E - E[0]) - (work - diss)

    def truncated(self, n: int) -> "Trajectory":
        """The first ``n`` samples (used to keep what was simulated before a failure)."""
        kw = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "energy":
                v = {k: a[:n] for k, a in v.items()}
            elif (isinstance(v, np.ndarray) and name not in ("node_mass", "edges", "robot_nodes", "target_vertices",
                                                                   "arm_nodes")
                  and v.shape[0] > 0):
                v = v[:n]
            kw[name] = v
        return Trajectory(**kw)

    # --- files -------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the HDF5 file described in the module docstring."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with h5py.File(tmp, "w") as f:
            f.attrs.update(format=FORMAT, version=VERSION, status=self.status, message=self.message,
                           problem=json.dumps(self.problem), dt_s=self.dt_s, wall_time_s=self.wall_time_s,
                           breaking_load_n=self.breaking_load_n)
            for name, units in _SERIES.items():
                f.create_dataset(name, data=getattr(self, name), compression="gzip").attrs["units"] = units
            for name, (key, units) in {**_TARGET, **_CONTACT}.items():
                f.create_dataset(key, data=getattr(self, name), compression="gzip").attrs["units"] = units
            for name, units in (("node_mass", "kg"), ("edges", "1"), ("robot_nodes", "1")):
                f.create_dataset(name, data=getattr(self, name)).attrs["units"] = units
            f.create_dataset("robot_omega", data=self.robot_omega, compression="gzip").attrs["units"] = "rad/s"
            for name, (key, units) in _OPTIONAL.items():
                f.create_dataset(key, data=getattr(self, name), compression="gzip").attrs["units"] = units
            f.create_dataset("target/vertices", data=self.target_vertices).attrs["units"] = "m"
            fv = np.concatenate(self.target_faces) if self.target_faces else np.zeros(0, np.int64)
            start = np.cumsum([0] + [len(x) for x in self.target_faces])
            f.create_dataset("target/face_vertices", data=fv.astype(np.int64))
            f.create_dataset("target/face_start", data=start.astype(np.int64))
            for term, arr in self.energy.items():
                f.create_dataset(f"energy/{term}", data=arr).attrs["units"] = "J"
            ev = np.array([[e["t"], e["code"], e.get("element", e["robot"]), e["value"]] for e in self.events]).reshape(-1, 4)
            f.create_dataset("events", data=ev).attrs["columns"] = ("t_s,kind(1 grip,2 release,3 open,4 break,5 detach),"
                                                                    "robot (a break: its element),value")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        path = Path(path)
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise TetheroptError(f"{path}: not a readable HDF5 file ({exc})") from None
        with f:
            if f.attrs.get("format") != FORMAT:
                raise TetheroptError(f"{path}: not a tetheropt trajectory (format {f.attrs.get('format')!r})")
            kw = {name: f[name][()] for name in _SERIES}
            kw.update({name: f[key][()] for name, (key, _) in {**_TARGET, **_CONTACT}.items()})
            kw.update(node_mass=f["node_mass"][()], edges=f["edges"][()], robot_nodes=f["robot_nodes"][()],
                      target_vertices=f["target/vertices"][()])
            fv, start = f["target/face_vertices"][()], f["target/face_start"][()]
            kw["target_faces"] = [fv[start[i]:start[i + 1]] for i in range(len(start) - 1)]
            kw["energy"] = {k: f[f"energy/{k}"][()] for k in f["energy"]}
            if "robot_omega" in f:
                kw["robot_omega"] = f["robot_omega"][()]
            kw.update({name: f[key][()] for name, (key, _) in _OPTIONAL.items() if key in f})
            kw["events"] = [event(*row) for row in f["events"][()]]
            kw.update(status=str(f.attrs["status"]), message=str(f.attrs["message"]),
                      problem=json.loads(f.attrs["problem"]), dt_s=float(f.attrs["dt_s"]),
                      wall_time_s=float(f.attrs["wall_time_s"]), breaking_load_n=float(f.attrs["breaking_load_n"]))
        return cls(**kw)


def event(t: float, code: float, robot: float, value: float) -> dict:
    """One trajectory event as a dict: grips carry the touch speed, releases and detaches the load;
    a break names its ``element`` (robot −1) and carries the tension it broke at."""
    code = int(code)
    if code == 4:
        return {"t": float(t), "code": code, "kind": "break", "robot": -1, "element": int(robot), "value": float(value)}
    return {"t": float(t), "code": code, "kind": EVENT_KINDS.get(code, str(code)), "robot": int(robot),
            "value": float(value)}
