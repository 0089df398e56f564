"""Formation graphs G = (N, E) of paper §3: nodes, edges, robot nodes and rest geometry.

Robots are nodes of the graph (robot ``i`` is node ``robot_nodes[i]``). Geometry is in the
formation frame: the plane spanned by ``e1, e2`` with the hub at the origin; the caller places
and orients it in LVLH.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ProblemError

TOPOLOGIES = ("x", "star", "line", "none", "payload")


@dataclass(frozen=True)
class Topology:
    kind: str
    node_count: int
    edges: np.ndarray  # (E, 2) int, node indices i < j along each arm
    rest_length_m: np.ndarray  # (E,) m, unstretched length l0 of each element
    robot_nodes: np.ndarray  # (R,) int
    positions_m: np.ndarray  # (N, 3) m, formation frame (arms in the x-y plane, normal +z)
    edge_arm: np.ndarray  # (E,) int, the arm an element belongs to (-1 for none)

    @property
    def edge_count(self) -> int:
        return int(self.edges.shape[0])


def _arms(count: int, per_arm: int, arm_length_m: float, first_angle_rad: float) -> Topology:
    """A hub (node 0) with ``count`` straight arms of ``per_arm`` nodes, a robot at each tip."""
    n = 1 + count * per_arm
    pos = np.zeros((n, 3))
    l0 = arm_length_m / per_arm
    edges, arm_of = [], []
    robots = []
    for k in range(count):
        ang = first_angle_rad + 2.0 * np.pi * k / count
        u = np.array([np.cos(ang), np.sin(ang), 0.0])
        prev = 0
        for j in range(1, per_arm + 1):
            idx = 1 + k * per_arm + (j - 1)
            pos[idx] = j * l0 * u
            edges.append((prev, idx))
            arm_of.append(k)
            prev = idx
        robots.append(prev)
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    return Topology("star", n, e, np.full(len(e), l0), np.array(robots, dtype=np.int64), pos,
                    np.array(arm_of, dtype=np.int64))


def build_topology(kind: str, robots: int, nodes: int | None, arm_length_m: float,
                   yaw_rad: float = 0.0) -> Topology:
    """Build the graph for ``kind`` ('x', 'star', 'line', 'none').

    ``nodes`` is the total node count, robots included ('x' with 121 nodes: hub + 4 arms × 30).
    'x' is a 4-arm star with its arms on the diagonals (45° + k·90°, plus ``yaw_rad``).
    """
    if kind not in TOPOLOGIES:
        raise ProblemError("tether.topology", f"unknown topology {kind!r} (allowed: {', '.join(TOPOLOGIES)})")
    if kind == "none":
        if nodes is not None and nodes != robots:
            raise ProblemError("tether.nodes", f"topology 'none' has one node per robot: must be {robots} (got {nodes})")
        pos = np.zeros((robots, 3))
        ang = yaw_rad + 2.0 * np.pi * np.arange(robots) / max(robots, 1)
        pos[:, 0], pos[:, 1] = arm_length_m * np.cos(ang), arm_length_m * np.sin(ang)
        return Topology("none", robots, np.zeros((0, 2), np.int64), np.zeros(0),
                        np.arange(robots, dtype=np.int64), pos, np.zeros(0, np.int64))
    if kind == "payload":
        # one arm per robot from its end (the node that attaches to the payload) to the robot
        if nodes is None or nodes < 2 * robots or nodes % robots:
            raise ProblemError("tether.nodes", f"topology 'payload' needs {robots} × (1 + nodes per arm ≥ 1) nodes,"
                               f" e.g. {robots * 6} (got {nodes})")
        per = nodes // robots - 1
        l0 = arm_length_m / per
        pos = np.zeros((nodes, 3))
        edges, arm_of, robot_ids = [], [], []
        for k in range(robots):
            ang = yaw_rad + np.pi / 4 + 2.0 * np.pi * k / robots
            u = np.array([np.cos(ang), np.sin(ang), 0.0])
            base = k * (per + 1)
            for j in range(per + 1):
                pos[base + j] = j * l0 * u
                if j:
                    edges.append((base + j - 1, base + j))
                    arm_of.append(k)
            robot_ids.append(base + per)
        return Topology("payload", nodes, np.array(edges, np.int64), np.full(len(edges), l0),
                        np.array(robot_ids, np.int64), pos, np.array(arm_of, np.int64))
    if kind == "line":
        if robots != 2:
            raise ProblemError("robots.count", f"topology 'line' joins exactly 2 robots (got {robots})")
        if nodes is None or nodes < 2:
            raise ProblemError("tether.nodes", f"topology 'line' needs at least 2 nodes (got {nodes})")
        s = np.linspace(-0.5, 0.5, nodes) * arm_length_m
        u = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
        pos = s[:, None] * u[None, :]
        e = np.stack([np.arange(nodes - 1), np.arange(1, nodes)], axis=1).astype(np.int64)
        return Topology("line", nodes, e, np.full(nodes - 1, arm_length_m / (nodes - 1)),
                        np.array([0, nodes - 1], np.int64), pos, np.zeros(nodes - 1, np.int64))
    if kind == "x" and robots != 4:
        raise ProblemError("robots.count", f"topology 'x' has 4 robots (got {robots}); use 'star' for others")
    if robots < 2:
        raise ProblemError("robots.count", f"topology {kind!r} needs at least 2 robots (got {robots})")
    if nodes is None or nodes < 1 + robots or (nodes - 1) % robots:
        raise ProblemError("tether.nodes", f"topology {kind!r} needs 1 + {robots} × (nodes per arm ≥ 1) nodes,"
                           f" e.g. {1 + robots * 30} (got {nodes})")
    first = yaw_rad + (np.pi / 4 if kind == "x" else 0.0)
    t = _arms(robots, (nodes - 1) // robots, arm_length_m, first)
    return Topology(kind, t.node_count, t.edges, t.rest_length_m, t.robot_nodes, t.positions_m, t.edge_arm)


def formation_basis(normal) -> np.ndarray:
    """Rows e1, e2, e3 of the formation frame in LVLH: e3 = plane normal; e1 the projection of
    the orbit normal (z) onto the plane, or of the radial x when the normal is along z."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    ref = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = ref - ref.dot(n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2, n])
