"""Convex polyhedron model of the target satellite (paper §3.2).

The paper models the target spacecraft "as a convex polyhedra" and uses GJK "to detect
collision between the tether and the target satellite and also to calculate the penetration
depth". :class:`ConvexPolyhedron` turns a vertex list into the face planes, polygons, edges and
mass properties the simulator and the viewer need; :func:`box` builds the paper's cube.
Distances come from the numba kernels in :mod:`tetheropt.sim.gjk`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .errors import GeometryError, ProblemError

# Relative tolerances (fractions of the bounding radius R).
_DUPLICATE_REL = 1e-9  # two points closer than this * R coincide
_FLAT_REL = 1e-9  # thickness (smallest principal extent) below this * R: coplanar
_VOLUME_REL = 1e-9  # volume below this * R^3: degenerate
_PLANE_REL = 1e-10  # a hull triangle whose vertices are this * R from a face's plane joins it


def _frozen(a):
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


class ConvexPolyhedron:
    """A convex polyhedron given by its vertices, in the body frame (paper §3.2).

    Build it as ``ConvexPolyhedron(vertices_m, path="target.vertices_m")``; every given point
    must be a vertex of the convex hull (no interior, duplicate or redundant points), else
    :class:`~tetheropt.errors.GeometryError` names ``path`` and the reason.

    Attributes (numpy float64 unless stated, read-only)::

        vertices       # (V, 3) vertex positions, m, body frame (the input order)
        face_normals   # (F, 3) outward unit normals, body frame; one per plane
        face_offsets   # (F,) plane offsets h, m: inside <=> face_normals @ x <= face_offsets
        faces          # list of F int arrays: vertex indices of each face polygon,
                       #   counter-clockwise seen from outside (for plotting)
        triangles      # (T, 3) int hull triangles, counter-clockwise seen from outside
        edges          # (E, 2) int unique polygon edges (i < j)
        centroid       # (3,) volume centroid, m
        volume         # float, m^3
        bounding_radius  # float, m: max |vertex - centroid|

    Coplanar hull triangles are merged, so a box has 6 faces and 12 edges.
    """

    def __init__(self, vertices_m, path: str = "target.vertices_m"):
        self.path = path
        verts = self._validated(vertices_m, path)
        centre = verts.mean(axis=0)
        radius = float(np.max(np.linalg.norm(verts - centre, axis=1)))
        if radius == 0.0:
            raise GeometryError(path, "all points coincide")
        self._check_duplicates(verts, radius, path)
        # Thickness along the thinnest principal direction (SVD of centred points).
        thickness = np.linalg.svd(verts - centre, compute_uv=False)[-1] / np.sqrt(len(verts))
        if thickness <= _FLAT_REL * radius:
            raise GeometryError(
                path, f"points are coplanar or collinear (thickness {thickness:.3g} m "
                f"for size {radius:.3g} m): the polyhedron has no volume")
        try:
            hull = ConvexHull(verts)
        except QhullError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "qhull failed"
            raise GeometryError(path, f"degenerate point set (qhull: {first})") from None
        if hull.volume <= _VOLUME_REL * radius**3:
            raise GeometryError(
                path, f"degenerate polyhedron: volume {hull.volume:.3g} m^3 is near zero for "
                f"size {radius:.3g} m")
        on_hull = np.zeros(len(verts), bool)
        on_hull[hull.vertices] = True
        if not on_hull.all():
            i = int(np.flatnonzero(~on_hull)[0])
            raise GeometryError(
                path, f"point {i} {verts[i].tolist()} is not a vertex of the convex hull "
                "(interior, on a face or edge, or the set is not convex)")

        self.vertices = _frozen(verts)
        tris, tri_n, tri_h = self._oriented_triangles(verts, hull)
        self.triangles = _frozen(tris)
        self._merge_faces(verts, tri_n, tri_h, tris, radius)
        self._mass_properties(verts, tris, centre)

    # ------------------------------------------------------------------ construction helpers

    @staticmethod
    def _validated(vertices_m, path):
        try:
            verts = np.array(vertices_m, dtype=np.float64)
        except (TypeError, ValueError):
            raise GeometryError(
                path, "must be a (V, 3) array of finite numbers (could not convert "
                f"{type(vertices_m).__name__} to floats)") from None
        if verts.ndim != 2 or verts.shape[1] != 3:
            raise GeometryError(path, f"must be a (V, 3) array of points (got shape {verts.shape})")
        bad = ~np.isfinite(verts).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise GeometryError(path, f"point {i} is not finite ({verts[i].tolist()})")
        if len(verts) < 4:
            raise GeometryError(
                path, f"needs at least 4 points for a polyhedron (got {len(verts)})")
        return verts

    @staticmethod
    def _check_duplicates(verts, radius, path):
        pairs = cKDTree(verts).query_pairs(_DUPLICATE_REL * radius, output_type="ndarray")
        if len(pairs):
            i, j = sorted(int(k) for k in pairs[np.lexsort(pairs.T[::-1])[0]])
            raise GeometryError(path, f"points {i} and {j} coincide ({verts[i].tolist()})")

    @staticmethod
    def _oriented_triangles(verts, hull):
        tris = np.array(hull.simplices, dtype=np.int64)
        n = hull.equations[:, :3].copy()
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        p0, p1, p2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        flip = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), n) < 0.0
        tris[flip] = tris[flip][:, [0, 2, 1]]
        h = np.max(verts @ n.T, axis=0)  # every vertex satisfies n.v <= h
        return tris, n, h

    def _merge_faces(self, verts, tri_n, tri_h, tris, radius):
        """Merge coplanar hull triangles into one polygon per plane."""
        group = -np.ones(len(tris), np.int64)
        normals, offsets = [], []
        tol = _PLANE_REL * radius
        for t in range(len(tris)):
            tv = verts[tris[t]]
            for g, (n, h) in enumerate(zip(normals, offsets)):
                if n @ tri_n[t] > 0.5 and np.all(np.abs(tv @ n - h) <= tol):
                    group[t] = g
                    break
            else:
                group[t] = len(normals)
                normals.append(tri_n[t])
                offsets.append(tri_h[t])
        face_n = np.empty((len(normals), 3))
        faces = []
        for g in range(len(normals)):
            members = tris[group == g]
            # Area-weighted normal of the merged triangles.
            p0, p1, p2 = verts[members[:, 0]], verts[members[:, 1]], verts[members[:, 2]]
            n = np.cross(p1 - p0, p2 - p0).sum(axis=0)
            n /= np.linalg.norm(n)
            face_n[g] = n
            idx = np.unique(members)
            pts = verts[idx]
            c = pts.mean(axis=0)
            u = pts[0] - c
            u -= (u @ n) * n
            u /= np.linalg.norm(u)
            w = np.cross(n, u)
            ang = np.arctan2((pts - c) @ w, (pts - c) @ u)
            faces.append(_frozen(idx[np.argsort(ang, kind="stable")]))
        face_h = np.max(verts @ face_n.T, axis=0)
        self.face_normals = _frozen(face_n)
        self.face_offsets = _frozen(face_h)
        self.faces = faces
        edges = set()
        for f in faces:
            for i, j in zip(f, np.roll(f, -1)):
                edges.add((min(int(i), int(j)), max(int(i), int(j))))
        self.edges = _frozen(np.array(sorted(edges), dtype=np.int64).reshape(-1, 2))

    def _mass_properties(self, verts, tris, ref):
        """Volume, centroid and second moment by tetrahedra fanned from ``ref``."""
        a = verts[tris[:, 0]] - ref
        b = verts[tris[:, 1]] - ref
        c = verts[tris[:, 2]] - ref
        vol6 = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 x signed tetra volume
        vol = vol6 / 6.0
        volume = float(vol.sum())
        centroid_rel = (vol[:, None] * (a + b + c)).sum(axis=0) / (4.0 * volume)
        # Tetrahedron (0, a, b, c): int x x^T dV = V/20 (sum_i v_i v_i^T + S S^T), S = a + b + c.
        s = a + b + c
        second = (vol[:, None, None] / 20.0) * (
            np.einsum("ti,tj->tij", a, a) + np.einsum("ti,tj->tij", b, b)
            + np.einsum("ti,tj->tij", c, c) + np.einsum("ti,tj->tij", s, s))
        second = second.sum(axis=0) - volume * np.outer(centroid_rel, centroid_rel)
        self.volume = volume
        self.centroid = _frozen(ref + centroid_rel)
        self._second_moment = _frozen(second)  # int (x - centroid)(x - centroid)^T dV, m^5
        self.bounding_radius = float(np.max(np.linalg.norm(verts - self.centroid, axis=1)))

    # ------------------------------------------------------------------------------ methods

    def inertia(self, mass_kg: float) -> np.ndarray:
        """(3, 3) inertia tensor, kg m^2, about the centroid for a uniform density (exact)."""
        m = float(mass_kg)
        if not np.isfinite(m) or m <= 0.0:
            raise ProblemError("mass_kg", f"must be a finite number > 0 (got {mass_kg!r})")
        c = (m / self.volume) * self._second_moment
        inertia = np.trace(c) * np.eye(3) - c
        return 0.5 * (inertia + inertia.T)

    def signed_distance(self, points):
        """Signed distance (m) and outward unit normal of points (body frame), by GJK.

        ``points`` (P, 3) gives ``(distance (P,), normal (P, 3))``; a single (3,) point gives
        ``(float, (3,))``. Negative inside (depth to the nearest face plane); the normal is the
        gradient of the signed distance: from the closest surface point toward the point
        outside, the nearest face's outward normal inside.
        """
        from .sim.gjk import points_signed_distance

        p = np.asarray(points, dtype=np.float64)
        single = p.ndim == 1
        q = np.ascontiguousarray(p.reshape(1, -1) if single else p)
        if q.ndim != 2 or q.shape[1] != 3:
            raise ProblemError("points", f"must be (3,) or (P, 3) (got shape {p.shape})")
        if not np.isfinite(q).all():
            raise ProblemError("points", "must be finite")
        dist = np.empty(len(q))
        normal = np.empty((len(q), 3))
        points_signed_distance(q, self.vertices, self.face_normals, self.face_offsets,
                               dist, normal)
        if single:
            return float(dist[0]), normal[0]
        return dist, normal

    def translated(self, offset) -> "ConvexPolyhedron":
        """The same polyhedron moved by ``offset`` (3,), m."""
        d = np.asarray(offset, dtype=np.float64)
        if d.shape != (3,) or not np.isfinite(d).all():
            raise ProblemError("offset", f"must be 3 finite numbers (got {offset!r})")
        return ConvexPolyhedron(self.vertices + d, path=self.path)

    def __repr__(self) -> str:
        return (f"ConvexPolyhedron({len(self.vertices)} vertices, {len(self.faces)} faces, "
                f"{len(self.edges)} edges, volume={self.volume:.6g} m^3, "
                f"bounding_radius={self.bounding_radius:.6g} m)")


def box(size_m, path: str = "target.size_m") -> ConvexPolyhedron:
    """Axis-aligned box centred on the origin; ``size_m`` is an edge (cube) or 3 edges, m.

    The paper's target is a 1.15 m cube (§3.2).
    """
    try:
        size = np.array(size_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise GeometryError(path, f"must be a number or 3 numbers (got {size_m!r})") from None
    if size.ndim == 0:
        size = np.full(3, float(size))
    if size.shape != (3,) or not np.isfinite(size).all() or (size <= 0.0).any():
        raise GeometryError(path, f"must be one edge length or 3, each finite and > 0 "
                            f"(got {size_m!r})")
    half = 0.5 * size
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                       dtype=np.float64) * half
    return ConvexPolyhedron(corners, path=path)
