"""Constructed tether networks the metric tests share."""

import numpy as np


def star_net(hub, legs_per_arm, per_leg):
    """Hub (node 0) and arms along polylines of waypoints (``legs_per_arm[a]``: the waypoints after
    the hub); each leg gets ``per_leg`` nodes ending on its waypoint (so corners are nodes), each
    arm's last node is its robot. Returns (nodes (N, 3), edges (E, 2), robot nodes (R,))."""
    nodes, edges, robots = [np.asarray(hub, float)], [], []
    for way in legs_per_arm:
        prev_pt, prev = nodes[0], 0
        for w in way:
            w = np.asarray(w, float)
            for j in range(1, per_leg + 1):
                nodes.append(prev_pt + (w - prev_pt) * j / per_leg)
                edges.append((prev, len(nodes) - 1))
                prev = len(nodes) - 1
            prev_pt = w
        robots.append(prev)
    return np.array(nodes), np.array(edges), np.array(robots)
