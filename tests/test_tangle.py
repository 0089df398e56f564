"""The tangle measure (:mod:`tetheropt.sim.tangle`): exact linking and winding numbers of polygons
against known links and an independent quadrature, then the measure on constructed tethers around
the paper's 1.15 m cube, and on a short simulated run.
"""

from __future__ import annotations

import numpy as np
import pytest

from tetheropt.sim import metrics as M
from tetheropt.sim import tangle as TG
from tetheropt.sim.trajectory import ENERGY_TERMS, Trajectory

from nets import star_net

H = 0.575  # cube half-size, m
S = H + 0.01  # tether nodes this far from the centre over a face
CUBE = np.array([[x, y, z] for x in (-H, H) for y in (-H, H) for z in (-H, H)])
LEO = {"orbit": {"altitude_km": 500.0, "dynamics": "hcw"}, "tether": {"arm_length_m": 2.0}}


def _circle(centre=(0, 0, 0), radius=1.0, normal_axes=(0, 1), n=48, turns=1, phase=0.0):
    """Polygon of ``n`` vertices on a circle in the plane of coordinate axes ``normal_axes``
    (counter-clockwise from the first axis to the second)."""
    t = phase + np.linspace(0.0, 2.0 * np.pi * turns, n, endpoint=False)
    p = np.zeros((n, 3))
    p[:, normal_axes[0]] = radius * np.cos(t)
    p[:, normal_axes[1]] = radius * np.sin(t)
    return p + np.asarray(centre, float)


def _random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _subdivide(P, k):
    """Each edge of the closed polygon split into k (the same curve)."""
    Q = np.roll(P, -1, axis=0)
    u = np.arange(k)[:, None, None] / k
    return (P[None] + u * (Q - P)[None]).transpose(1, 0, 2).reshape(-1, 3)


def _gauss_quadrature(A, B, m=60):
    """Brute-force Gauss double integral ∮∮ (a − b)·(da × db) / |a − b|³ / 4π by the midpoint rule,
    m points per segment."""
    u = (np.arange(m) + 0.5) / m

    def pts(C):
        d = np.roll(C, -1, axis=0) - C
        return (C[:, None] + u[None, :, None] * d[:, None]).reshape(-1, 3), np.repeat(d / m, m, axis=0)

    pa, da = pts(A)
    pb, db = pts(B)
    r = pa[:, None] - pb[None]
    num = np.einsum("abi,abi->ab", r, np.cross(da[:, None], db[None]))
    return float((num / np.linalg.norm(r, axis=2) ** 3).sum() / (4.0 * np.pi))


# ----------------------------------------------------------------------------- known links

def _hopf():
    return _circle(), _circle(centre=(1.0, 0.0, 0.0), normal_axes=(0, 2))


def test_hopf_link_is_one_with_the_sign_of_the_orientation():
    """Lk(Hopf) = ±1, the sign fixed by the orientations (right-hand rule: B passing through A's
    disk along A's normal counts +1); reversing either component flips it, swapping them does not."""
    A, B = _hopf()  # B passes through A's disk (anticlockwise about +z) along −z
    assert TG.linking_number(A, B) == pytest.approx(-1.0, abs=1e-9)
    assert TG.linking_number(A, B[::-1]) == pytest.approx(1.0, abs=1e-9)
    assert TG.linking_number(A[::-1], B) == pytest.approx(1.0, abs=1e-9)
    assert TG.linking_number(B, A) == pytest.approx(-1.0, abs=1e-9)


def test_unlinked_circles_are_zero():
    """Two circles apart, side by side, or one beside the other's plane: Lk = 0."""
    A = _circle()
    assert TG.linking_number(A, A + [3.0, 0.0, 0.0]) == pytest.approx(0.0, abs=1e-9)
    assert TG.linking_number(A, A + [0.0, 0.0, 0.5]) == pytest.approx(0.0, abs=1e-9)  # stacked, coaxial
    assert TG.linking_number(A, _circle(centre=(2.5, 0, 0), normal_axes=(0, 2))) == pytest.approx(0.0, abs=1e-9)


def _whitehead():
    """The Whitehead link: A a twisted loop (a figure-eight with its crossing resolved), its lobes
    turning in opposite senses about z; B an unknotted loop threading both lobes upwards."""
    t = np.linspace(0.0, 2.0 * np.pi, 120, endpoint=False)
    A = np.stack([2.0 * np.cos(t), np.sin(2.0 * t), 0.3 * np.sin(t)], axis=1)
    B = np.array([[1, 0, -1], [1, 0, 1], [0, 1.5, 1], [0, 1.5, -1],
                  [-1, 0, -1], [-1, 0, 1], [0, -1.5, 1], [0, -1.5, -1]], float)
    return A, B


def _torus_link_2_4():
    """T(2, 4): two (1, 2) curves on a torus (R = 2, r = 1), half a meridian apart."""
    t = np.linspace(0.0, 2.0 * np.pi, 200, endpoint=False)
    comps = []
    for j in range(2):
        th = 2.0 * t + j * np.pi
        comps.append(np.stack([(2 + np.cos(th)) * np.cos(t), (2 + np.cos(th)) * np.sin(t), np.sin(th)], axis=1))
    return comps


def test_whitehead_link_is_zero_and_torus_link_2_4_is_two():
    """The Whitehead link is linked but has Lk = 0; the (2,4) torus link has |Lk| = 2; the Whitehead
    loop threading the lobes in opposite directions instead (that is the (2,4) torus link) gives 2."""
    A, B = _whitehead()
    assert TG.linking_number(A, B) == pytest.approx(0.0, abs=1e-9)
    C, D = _torus_link_2_4()
    assert abs(TG.linking_number(C, D)) == pytest.approx(2.0, abs=1e-9)
    loop = np.array([[1, 0, -1], [1, 0, 1], [0, 1.5, 1], [-1, 0, 1], [-1, 0, -1], [0, 1.5, -1]], float)
    assert abs(TG.linking_number(A, loop)) == pytest.approx(2.0, abs=1e-9)


def test_linking_is_invariant_under_rigid_motion_and_subdivision():
    """Lk is a topological invariant: the same after a random rotation and translation of both
    curves, and after subdividing each polygon's edges (the same curves, more vertices)."""
    rng = np.random.default_rng(3)
    for A, B, lk in (*[(*_hopf(), -1.0)], (*_whitehead(), 0.0), (*_torus_link_2_4(), None)):
        ref = TG.linking_number(A, B)
        if lk is not None:
            assert ref == pytest.approx(lk, abs=1e-9)
        Rm, c = _random_rotation(rng), rng.normal(size=3) * 10
        assert TG.linking_number(A @ Rm.T + c, B @ Rm.T + c) == pytest.approx(ref, abs=1e-9)
        assert TG.linking_number(_subdivide(A, 3), _subdivide(B, 2)) == pytest.approx(ref, abs=1e-9)


def test_exact_formula_matches_a_brute_force_gauss_integral():
    """Independent reference: on a random link (a random closed polygon threaded by a coil) and on
    a random pair of open polylines (where the value is not an integer), the solid-angle sum agrees
    with a midpoint quadrature of the Gauss double integral to its accuracy."""
    rng = np.random.default_rng(7)
    A = _circle(n=7) * rng.uniform(0.8, 1.2, size=(7, 1)) + rng.normal(scale=0.1, size=(7, 3))
    t = np.linspace(0.0, 2.0 * np.pi, 9, endpoint=False)
    B = np.stack([1.0 + 0.4 * np.cos(t), 0.3 * np.sin(2 * t), 0.5 * np.sin(t)], axis=1) + rng.normal(scale=0.05,
                                                                                                      size=(9, 3))
    exact = TG.linking_number(A, B)
    assert abs(exact - round(exact)) < 1e-9 and round(exact) != 0
    assert _gauss_quadrature(A, B) == pytest.approx(exact, abs=2e-3)
    P, Q = rng.normal(size=(5, 3)), rng.normal(size=(4, 3)) + [0.3, 0.0, 0.0]
    open_exact = TG.linking_number(P, Q, closed=False)
    u = (np.arange(400) + 0.5) / 400
    pa = (P[:-1, None] + u[None, :, None] * np.diff(P, axis=0)[:, None]).reshape(-1, 3)
    pb = (Q[:-1, None] + u[None, :, None] * np.diff(Q, axis=0)[:, None]).reshape(-1, 3)
    da, db = np.repeat(np.diff(P, axis=0) / 400, 400, 0), np.repeat(np.diff(Q, axis=0) / 400, 400, 0)
    r = pa[:, None] - pb[None]
    quad = (np.einsum("abi,abi->ab", r, np.cross(da[:, None], db[None])) / np.linalg.norm(r, axis=2) ** 3).sum()
    assert abs(open_exact - round(open_exact)) > 0.01  # a genuinely fractional value
    assert quad / (4 * np.pi) == pytest.approx(open_exact, abs=2e-3)


def test_touching_curves_have_no_linking_number():
    """Where the curves meet the integer is undefined: NaN."""
    A = _circle()
    B = [2.0, 0.0, 0.0] - _circle(normal_axes=(0, 2))  # through A's vertex (1, 0, 0)
    assert np.isnan(TG.linking_number(A, B))


# ----------------------------------------------------------------------------- winding about a line

def test_winding_about_a_line():
    """A circle about a line: 1 (anticlockwise seen from the line's tip; −1 reversed or with the
    line reversed); wound twice: 2; a curve beside the line, not enclosing it: 0; a tilted
    circle about a tilted line with an off-centre point: still 1; invariant under subdivision."""
    C = _circle()
    z = [0.0, 0.0, 1.0]
    assert TG.winding_about_line(C, [0, 0, 0], z) == 1.0
    assert TG.winding_about_line(C[::-1], [0, 0, 0], z) == -1.0
    assert TG.winding_about_line(C, [0, 0, 5.0], [0, 0, -1.0]) == -1.0
    helix = _circle(n=97, turns=2) + np.linspace(0.0, 0.3, 97)[:, None] * [0, 0, 1]
    assert TG.winding_about_line(helix, [0.1, -0.2, 0.0], z) == 2.0
    assert TG.winding_about_line(C + [2.5, 0.0, 0.0], [0, 0, 0], z) == 0.0
    rng = np.random.default_rng(5)
    Rm = _random_rotation(rng)
    assert TG.winding_about_line(C @ Rm.T + 1.0, Rm @ [0.3, 0.2, 7.0] + 1.0, Rm @ z) == 1.0
    assert TG.winding_about_line(_subdivide(helix, 4), [0.1, -0.2, 0.0], z) == 2.0


def test_winding_is_exact_near_the_line_and_undefined_on_it():
    """A unit square with a corner 1e-9 m from the line has its integer (each segment turns through
    the exact angle between its ends): 1 with the line just inside the corner, 0 just outside;
    with the corner on the line, or the line within ``clearance`` of the square, it is NaN."""
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    z = [0, 0, 1]
    assert TG.winding_about_line(sq - [1e-9, 1e-9, 0], [0, 0, 0], z) == 1.0
    assert TG.winding_about_line(sq + [1e-9, 1e-9, 0], [0, 0, 0], z) == 0.0
    assert np.isnan(TG.winding_about_line(sq, [0, 0, 0], z))
    assert np.isnan(TG.winding_about_line(sq - 0.5, [0, 0, 0], z, clearance=0.6))
    assert TG.winding_about_line(sq - 0.5, [0, 0, 0], z, clearance=0.4) == 1.0


# ----------------------------------------------------------------------------- tethers around the cube

def _traj(node_pos, edges, robots, rest=None, quat=(1.0, 0.0, 0.0, 0.0), centre=(0.0, 0.0, 0.0)) -> Trajectory:
    """A Trajectory of the given node positions (T, N, 3) about a cube at ``centre`` with attitude
    ``quat``; mechanical records zero."""
    node_pos = np.asarray(node_pos, float)
    if node_pos.ndim == 2:
        node_pos = node_pos[None]
    T, N = node_pos.shape[:2]
    E, R = len(edges), len(robots)
    z = np.zeros
    return Trajectory(
        t=np.arange(T) * 0.01, node_pos=node_pos, node_vel=np.zeros_like(node_pos),
        rest_length=np.full((T, E), 0.1) if rest is None else rest, tension=z((T, E)),
        thrust=z((T, R, 3)), grip=z((T, R), np.int8), peak_tension=z(T),
        target_pos=np.tile(np.asarray(centre, float), (T, 1)), target_vel=z((T, 3)),
        target_quat=np.tile(np.asarray(quat, float), (T, 1)), target_omega=z((T, 3)),
        contact_force=z((T, 3)), contact_torque=z((T, 3)), contact_count=z(T, np.int32),
        peak_contact_force=z(T), peak_penetration=z(T), energy={k: z(T) for k in ENERGY_TERMS},
        node_mass=np.full(N, 0.01), edges=np.asarray(edges, np.int64).reshape(-1, 2),
        robot_nodes=np.asarray(robots, np.int64), target_vertices=CUBE, target_faces=[], problem=LEO,
        dt_s=1e-4, wall_time_s=1.0)


def _star(hub, arms, per_leg=4):
    """Hub (node 0) and arms along polylines of waypoints; each arm's last node is its robot."""
    return star_net(hub, arms, per_leg)


def _chain(points):
    """A two-robot tether along the points: robots at its ends."""
    P = np.asarray(points, float)
    return P, np.stack([np.arange(len(P) - 1), np.arange(1, len(P))], axis=1), np.array([0, len(P) - 1])


def _x_wrapped():
    """The 'x' wrapped: hub on the front face (−y) centre, arms over the front face diagonals to the
    corners and along the edges to the back corners (the robots)."""
    arms = [[(sx * S, -S, sz * S), (sx * S, S, sz * S)] for sx, sz in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    return _star((0.0, -S, 0.0), arms)


def _x_flat(offset=(0.0, 0.0, 0.0)):
    """The 'x' flat in front of the cube, 1 m from its front face: 2 m arms on the diagonals."""
    hub = np.array([0.0, -H - 1.0, 0.0]) + offset
    arms = [[hub + 2.0 * np.array([sx, 0.0, sz]) / np.sqrt(2)] for sx, sz in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    return _star(hub, arms, per_leg=10)


def test_one_loop_of_tether_round_the_target_is_one_wrap():
    """A tether from one robot round the cube's waist (about body z) to the other, the robots side
    by side at the back: one wrap. The same with the cube turned (body axes not LVLH's) and moved."""
    a = np.linspace(-np.pi / 2 + 0.15, 3 * np.pi / 2 - 0.15, 60)
    belt = np.stack([0.9 * np.cos(a), 0.9 * np.sin(a), 0.1 * np.ones_like(a)], axis=1)
    s = TG.tangle_series(_traj(*_chain(belt)))
    assert s["wraps"][0] == 1.0 and s["links"][0] == 0.0
    q = np.array([np.cos(0.4), np.sin(0.4) * 0.6, 0.0, np.sin(0.4) * 0.8])
    from tetheropt.orbit import quat_matrix

    c = np.array([3.0, -1.0, 2.0])
    s = TG.tangle_series(_traj(belt @ quat_matrix(q).T + c, *_chain(belt)[1:], quat=q, centre=c))
    assert s["wraps"][0] == 1.0


def test_wrapped_x_is_one_wrap_and_unlinked():
    """The 'x' wrapped over the front face onto the back corners: every loop through opposite
    robots goes once round the cube (about body x and z), so 1 wrap; its neighbouring wedges are
    not linked: 0 links. The hub sits over the y axis's end: no loop counts about y there."""
    s = TG.tangle_series(_traj(*_x_wrapped()), detail=True)
    assert s["wraps"][0] == 1.0 and s["links"][0] == 0.0
    w = s["winding"][0]
    k = s["loops"].index("r0-r2")
    assert abs(w[k, 0]) == 1.0 and abs(w[k, 2]) == 1.0 and np.isnan(w[:, 1]).all()
    assert s["pairs"] == [("r0-r1", "r2-r3"), ("r0-r3", "r1-r2")]


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.05, 0.0, 0.02), (0.83, 0.0, 0.0), (0.0, 0.6, 0.0)])
def test_flat_x_in_front_of_the_target_is_not_tangled(offset):
    """The 'x' flat in front of the cube, its hub on the target's y axis or off it (0.83 m aside
    puts the axis at the centre of a wedge of the net, clear of its tether by 0.59 m; 0.6 m
    closer, 0.4 m off the face): 0 wraps and 0 links. A wedge round the infinite y axis winds
    once about it, but lies wholly in front of the cube, outside its extent along the axis: no
    wrap."""
    nodes, edges, robots = _x_flat(offset)
    s = TG.tangle_series(_traj(nodes, edges, robots))
    assert s["wraps"][0] == 0.0 and s["links"][0] == 0.0
    if offset[0] > 0.5:  # the winding about the infinite line alone would count a wrap here
        a, b = robots[2], robots[3]
        loop = [a, *range(a - 1, robots[1], -1), 0, *range(a + 1, b + 1)]
        assert abs(TG.winding_about_line(nodes[loop], [0, 0, 0], [0, 1, 0], clearance=TG.WRAP_CLEARANCE * H)) == 1.0


def _figure_eight(same_sense: bool):
    """A two-robot tether round the cube in two lobes stacked along body z: the top lobe once
    anticlockwise about z, then across the front face to the bottom lobe, once round again,
    anticlockwise (``same_sense``) or clockwise; the robots meet at the front, the chord closing."""
    t = np.linspace(0.02, 1.98, 240)
    s = 1.0 if same_sense else -1.0
    d = 0.05
    phi = np.where(t < 1, -np.pi / 2 + 2 * np.pi * t, -np.pi / 2 + s * 2 * np.pi * (t - 1))
    z = np.where(t < 1, 0.3 * np.sin(np.pi * t) + d * (2 * t - 1), -0.3 * np.sin(np.pi * (t - 1)) + d * (3 - 2 * t))
    return np.stack([0.9 * np.cos(phi), 0.9 * np.sin(phi), z], axis=1)


def test_figure_eight_round_the_target():
    """The winding counts turns with their sense. A figure-eight whose two lobes each go round the
    cube's z axis, in opposite senses: 0 (like a figure-eight turn on a post, it slides off); in the
    same sense: 2 (a two-turn coil)."""
    assert TG.tangle_series(_traj(*_chain(_figure_eight(False))))["wraps"][0] == 0.0
    assert TG.tangle_series(_traj(*_chain(_figure_eight(True))))["wraps"][0] == 2.0


def test_linked_wedges_of_the_net_are_one_link():
    """An 'x' whose wedge r0-r1 (a loop in the x-y plane through the hub) is threaded once by the
    wedge r2-r3 (a loop in the x-z plane through the hub that passes through the first one's
    disk): 1 link. The cube sits 3.5 m away: within reach (measured), but no loop reaches into its
    extent (no wraps)."""
    a = np.linspace(0.0, np.pi - 0.1, 12)[1:]
    lobe = np.stack([1.5 - 1.5 * np.cos(a), 1.5 * np.sin(a), 0 * a], axis=1)  # hub to near (3, 0, 0)
    arm0, arm1 = lobe, lobe * [1, -1, 1]
    arm2 = np.array([[0, 0, 0.5], [0, 0, 1.0], [1.5, 0.1, 1.0], [1.5, 0.1, 0.2]])
    arm3 = np.array([[-0.3, 0, -0.5], [-0.5, 0, -1.0], [1.5, -0.1, -1.0], [1.5, -0.1, -0.2]])
    nodes, edges, robots = _star((0, 0, 0), [list(arm0), list(arm1), list(arm2), list(arm3)], per_leg=2)
    s = TG.tangle_series(_traj(nodes + [0, 0, 3.5], edges, robots), detail=True)
    assert s["links"][0] == 1.0 and s["wraps"][0] == 0.0
    assert ("r0-r1", "r2-r3") in s["pairs"]


def test_beyond_reach_of_the_target_nothing_is_measured():
    """The series are measured only while some node is within the capture metric's reach of the
    target (its bounding radius plus TETHER_REACH arm lengths): the same linked net 10 m away
    reads NaN (not measured), not 0."""
    a = np.linspace(0.0, np.pi - 0.1, 12)[1:]
    lobe = np.stack([1.5 - 1.5 * np.cos(a), 1.5 * np.sin(a), 0 * a], axis=1)
    arm2 = np.array([[0, 0, 0.5], [0, 0, 1.0], [1.5, 0.1, 1.0], [1.5, 0.1, 0.2]])
    arm3 = np.array([[-0.3, 0, -0.5], [-0.5, 0, -1.0], [1.5, -0.1, -1.0], [1.5, -0.1, -0.2]])
    nodes, edges, robots = _star((0, 0, 0), [list(lobe), list(lobe * [1, -1, 1]), list(arm2), list(arm3)], per_leg=2)
    s = TG.tangle_series(_traj(nodes + [0, 0, 10.0], edges, robots))
    assert np.isnan(s["links"][0]) and np.isnan(s["wraps"][0])


def test_stowed_elements_count_as_zero_length():
    """Elements on a reel (rest length inf) have both nodes at the robot: a wrap whose first arm
    nodes are stowed (recorded anywhere) is still one wrap, the stowed part collapsed onto the
    robot."""
    a = np.linspace(-np.pi / 2 + 0.15, 3 * np.pi / 2 - 0.15, 60)
    belt = np.stack([0.9 * np.cos(a), 0.9 * np.sin(a), 0.1 * np.ones_like(a)], axis=1)
    nodes, edges, robots = _chain(belt)
    rest = np.full((1, len(edges)), 0.1)
    rest[0, :3] = np.inf
    nodes = nodes.copy()
    nodes[1:4] = [0.0, 0.0, 0.0]  # recorded through the axis: ignored, they sit at robot 0
    assert TG.tangle_series(_traj(nodes, edges, robots, rest=rest))["wraps"][0] == 1.0


def test_series_over_time_and_non_finite_samples():
    """Sample by sample: the flat 'x' (0), then wrapped (1); a sample with a non-finite node is NaN."""
    n1, e1, r1 = _x_wrapped()
    flat, _, _ = _star((0.0, -H - 1.0, 0.0), [[(sx * S, -H - 1.0, sz * S), (sx * S, -H - 1.0 + 0.01, sz * S)]
                                               for sx, sz in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
    pos = np.stack([flat, n1, n1])
    pos[2, 3] = np.nan
    s = TG.tangle_series(_traj(pos, e1, r1))
    np.testing.assert_array_equal(s["wraps"][:2], [0.0, 1.0])
    assert np.isnan(s["wraps"][2]) and np.isnan(s["links"][2])
    m = M.assess(_traj(pos[:2], e1, r1))
    assert m["tangle_wraps"] == 1.0 and m["tangle_wraps_max"] == 1.0 and m["tangle_links_max"] == 0.0


def test_cycles_of_the_graph_are_loops():
    """A graph with a cycle (a ring of tether round the cube's waist, no robots): the cycle basis
    gives the loop, one wrap."""
    ring = _circle(radius=0.9, n=40)
    edges = np.stack([np.arange(40), (np.arange(40) + 1) % 40], axis=1)
    s = TG.tangle_series(_traj(ring, edges, []), detail=True)
    assert len(s["loops"]) == 1 and s["loops"][0].startswith("cycle") and s["wraps"][0] == 1.0


def test_cost_of_a_121_node_trajectory():
    """A 121-node 'x' over 1200 samples (the paper's resolution) costs well under a second: 0.3-0.4 s
    measured (the machine shared); the bound, 1.5 s, leaves room for a busier one."""
    import time

    nodes, edges, robots = _x_flat()
    nodes, edges, robots = _star(nodes[0], [[nodes[robots[k]]] for k in range(4)], per_leg=30)
    rng = np.random.default_rng(0)
    pos = nodes[None] + rng.normal(scale=0.01, size=(1200, len(nodes), 3))
    traj = _traj(pos, edges, robots)
    TG.tangle_series(traj)  # compiled
    t0 = time.perf_counter()
    s = TG.tangle_series(traj)
    assert time.perf_counter() - t0 < 1.5
    assert (s["wraps"] == 0).all() and (s["links"] == 0).all()


# ----------------------------------------------------------------------------- simulated

def test_simulated_capture_wraps_once_after_contact():
    """Simulated: the paper's 'x' (29 nodes) flying at the cube, 0.3 s. assess reports the tangle
    keys. Before the first touch (0.165 s) the net is flat in front: 0 wraps and 0 links at every
    sample. After it, the arms fold round the cube onto its back and the loops through opposite
    robots go once round it (about the axes across the approach): 1 wrap; the wedges stay
    unlinked."""
    import tetheropt

    traj = tetheropt.simulate(tetheropt.load_problem("paper_capture", {
        "tether.nodes": 29, "sim.duration_s": 0.3, "sim.dt_s": 1e-5}), progress=False)
    m = tetheropt.assess(traj)
    assert {"tangle_wraps", "tangle_wraps_max", "tangle_links", "tangle_links_max"} <= m.keys()
    s = TG.tangle_series(traj)
    assert s["wraps"].shape == s["links"].shape == traj.t.shape
    before = traj.t < traj.t[np.argmax(traj.contact_count > 0)]
    assert before.sum() > 20 and (s["wraps"][before] == 0).all() and (s["links"][before] == 0).all()
    assert m["tangle_wraps_max"] == 1.0 and m["tangle_links_max"] == 0.0
    assert m["tangle_wraps_max"] == s["wraps"].max() and m["tangle_wraps"] == s["wraps"][-1]
