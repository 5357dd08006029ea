"""Tetrahedral mesh of the three-segment soft trunk, generated from its dimensions.

The trunk (paper Section III-A; ../shared/ARCHITECTURE.md) is three identical
silicone segments standing side by side around the trunk axis at 120 deg,
each a tube of outer diameter ``segment_width`` and length
``segment_length`` with a closed cylindrical air chamber inside, joined to
their neighbours along their length, with a stiff cap on top. The base
(z = 0) is fixed; z points up (REP 103).

Construction: the cross-section (the union of the three segment disks) is
triangulated once, with the chamber circles and the outer boundary resolved
by nodes; the triangulation is extruded through z layers, and each prism is
split into three tetrahedra with the diagonal rule "top copy of the lower
vertex index to bottom copy of the higher" on every side face, which makes
neighbouring prisms conforming. Triangles inside a chamber circle are left
out of the chamber's layers: the voids are the chambers, and the faces that
bound them are the pressure surfaces. Layers above ``segment_length`` are the
cap.

`quadratic_mesh` turns a linear mesh into quadratic (10-node) tetrahedra: a node at the middle of every
edge, moved onto the chamber or outer circle where the edge runs along one (`softfd_sim.elements`).

All lengths are in metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import Delaunay

from softfd_sim.elements import TET10_EDGES, integration_cells

MATERIAL_SILICONE = 0
MATERIAL_CAP = 1


@dataclass(frozen=True)
class TrunkGeometry:
    """Dimensions of the trunk, m (defaults: the paper's prototype, Section III-A)."""

    segment_length: float = 0.108   # base to cap, each segment
    segment_width: float = 0.032    # outer diameter of a segment
    segment_offset: float = 0.016   # distance of each segment's axis from the trunk axis
    chamber_radius: float = 0.010   # air chamber radius (wall: width/2 - chamber_radius)
    end_wall: float = 0.006         # solid silicone below and above each chamber
    cap_thickness: float = 0.006    # stiff cap on top of the segments
    # segment i's axis is at azimuth 120 i deg about z: segment 0 on +x (REP 103)

    def __post_init__(self):
        radius = self.segment_width / 2
        checks = {
            'segment_length > 2 * end_wall': self.segment_length > 2 * self.end_wall > 0,
            '0 < chamber_radius < segment_width / 2': 0 < self.chamber_radius < radius,
            'segment_offset > 0': self.segment_offset > 0,
            'cap_thickness > 0': self.cap_thickness > 0,
            # chambers of neighbouring segments must not touch
            'chambers apart': (np.sqrt(3) * self.segment_offset > 2 * self.chamber_radius),
            # the segments must overlap to form one body
            'segments joined': np.sqrt(3) * self.segment_offset < self.segment_width,
        }
        failed = [name for name, ok in checks.items() if not ok]
        if failed:
            raise ValueError(f'invalid trunk geometry: {", ".join(failed)} violated ({self})')

    @property
    def height(self) -> float:
        """Base to top of the cap, m."""
        return self.segment_length + self.cap_thickness

    def segment_centers(self) -> np.ndarray:
        """(3, 2) x, y of each segment's axis, m."""
        angles = np.radians([0.0, 120.0, 240.0])
        return self.segment_offset * np.column_stack([np.cos(angles), np.sin(angles)])


@dataclass(frozen=True)
class MeshResolution:
    """Target element sizes, m: ``h`` in the cross-section, ``h_z`` along the axis."""

    h: float
    h_z: float

    def __post_init__(self):
        if not (self.h > 0 and self.h_z > 0):
            raise ValueError(f'mesh sizes must be positive, got {self}')


# Named resolutions. 'default' is the real-time mesh: >= 1000 nodes, its tip response within
# 10 % of the 'paper' mesh's (BENCHMARKS.md: the lateral response converges with the
# cross-section size h, hardly with h_z). 'paper' has about the node count of the paper's
# SOFA model (9376 nodes, Section III-B).
RESOLUTIONS = {
    'default': MeshResolution(h=0.0060, h_z=0.0130),
    'medium': MeshResolution(h=0.0045, h_z=0.0160),
    'fine': MeshResolution(h=0.0035, h_z=0.0080),
    'paper': MeshResolution(h=0.0026, h_z=0.0048),
}


@dataclass
class TetMesh:
    """A tetrahedral mesh, linear or quadratic.

    Attributes
    ----------
    nodes : (N, 3) float array, rest positions, m.
    tets : (E, 4) int array, node indices, positively oriented; or (E, 10) for quadratic tetrahedra (the
        corners, then the mid-edge nodes in `softfd_sim.elements.TET10_EDGES` order).
    material : (E,) int array, MATERIAL_SILICONE or MATERIAL_CAP.
    chamber_faces : list of (F_i, 3) int arrays, one per chamber (the trunk's three): the triangles bounding
        chamber i, oriented with their normal pointing into the chamber
        (out of the solid), so pressure pushes the solid along -normal.
    fixed : (N,) bool array, nodes held at the base (z = 0).
    cap_top : (K,) int array, nodes on the top surface of the cap.
    geometry : the `TrunkGeometry` meshed (None for other shapes).
    info : dict, generation parameters and quality figures.
    """

    nodes: np.ndarray
    tets: np.ndarray
    material: np.ndarray
    chamber_faces: list
    fixed: np.ndarray
    cap_top: np.ndarray
    geometry: TrunkGeometry | None
    info: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_tets(self) -> int:
        return len(self.tets)

    @property
    def order(self) -> int:
        """1 for linear tetrahedra, 2 for quadratic ones."""
        return 1 if self.tets.shape[1] == 4 else 2


def tet_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes (E,) of tetrahedra, m^3 (positive: right-handed orientation)."""
    p = nodes[tets]
    return np.einsum('ij,ij->i', np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def tet_quality(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Normalised volume-to-edge quality (E,): 6*sqrt(2)*V / l_rms^3, 1 for a regular tetrahedron.

    Zero for a degenerate element, negative for an inverted one.
    """
    p = nodes[tets]
    edges = [p[:, j] - p[:, i] for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))]
    l_rms = np.sqrt(sum(np.einsum('ij,ij->i', e, e) for e in edges) / 6.0)
    return 6.0 * np.sqrt(2.0) * tet_volumes(nodes, tets) / l_rms**3


def _signed_area(points, triangles):
    p = points[triangles]
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _rotate(points, angle):
    c, s = np.cos(angle), np.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def _sector(geometry: TrunkGeometry, h: float):
    """Triangulate the sector |azimuth| <= 60 deg of the cross-section (segment 0's share).

    By symmetry this sector is exactly the wedge intersected with segment 0's
    disk (a point of the wedge is nearer segment 0's axis than the others'),
    a convex region, so a Delaunay triangulation of points placed in it
    covers it. Points on its two straight edges (the rays at -60 and +60 deg)
    sit at the same radii, so rotated copies of the sector join conformingly.

    Returns points (P, 2), triangles (T, 3), and the ray index of each point:
    -1 interior or arc, j >= 0 for the j-th point from the centre on either ray
    (the centre itself is j = 0, on both rays), and which ray (0: -60 deg, 1: +60 deg).
    """
    c0 = geometry.segment_centers()[0]
    radius, rc = geometry.segment_width / 2, geometry.chamber_radius
    # the rays run from the trunk axis to the cusps where segment circles meet, at
    # distance s from the axis with |s e - c0| = radius, e the ray's direction
    e = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    b_coef = -2 * e @ c0
    s_cusp = (-b_coef + np.sqrt(b_coef**2 - 4 * (c0 @ c0 - radius**2))) / 2
    s_start = max(0.0, (-b_coef - np.sqrt(b_coef**2 - 4 * (c0 @ c0 - radius**2))) / 2)
    n_ray = max(1, int(np.ceil((s_cusp - s_start) / h)))
    radii = np.linspace(s_start, s_cusp, n_ray + 1)
    e_minus = e * np.array([1, -1])
    ray_pts = [radii[:, None] * e_minus, radii[1:, None] * e]      # the centre point only once
    ray_index = np.concatenate([np.arange(n_ray + 1), np.arange(1, n_ray + 1)])
    ray_side = np.concatenate([np.zeros(n_ray + 1, int), np.ones(n_ray, int)])
    # the outer arc of segment 0 between the two cusps, cusps excluded (they are ray points)
    cusp_angle = np.arctan2(*(s_cusp * e - c0)[::-1])
    n_arc = max(3, int(np.ceil(2 * cusp_angle * radius / h)))
    arc_angle = np.linspace(-cusp_angle, cusp_angle, n_arc + 1)[1:-1]
    arc = c0 + radius * np.column_stack([np.cos(arc_angle), np.sin(arc_angle)])
    n_ch = max(12, int(np.ceil(2 * np.pi * rc / h)))
    ch_angle = np.linspace(0, 2 * np.pi, n_ch, endpoint=False)
    chamber = c0 + rc * np.column_stack([np.cos(ch_angle), np.sin(ch_angle)])
    fixed = np.vstack(ray_pts + [arc, chamber])

    def inside(pts, margin):
        azimuth = np.abs(np.arctan2(pts[:, 1], pts[:, 0]))
        to_ray = np.linalg.norm(pts, axis=1) * np.sin(np.pi / 3 - np.minimum(azimuth, np.pi / 3))
        return ((np.linalg.norm(pts - c0, axis=1) < radius - margin) & (azimuth < np.pi / 3)
                & (to_ray > margin))

    span = c0[0] + radius
    rows = np.arange(-span, span + h, h * np.sqrt(3) / 2)
    lattice = np.array([(x + (k % 2) * h / 2, y) for k, y in enumerate(rows)
                        for x in np.arange(-h, span + h, h)])
    keep = inside(lattice, 0.45 * h) & (np.abs(np.linalg.norm(lattice - c0, axis=1) - rc) > 0.45 * h)
    points = np.vstack([fixed, lattice[keep]])
    n_fixed, n_rays = len(fixed), len(ray_index)
    # ray points bulge out by a hair while triangulating, so that Qhull keeps every one of
    # them as a hull vertex (collinear hull points can be dropped), then snap back
    bulge = np.zeros_like(points)
    normal_minus, normal_plus = np.array([e_minus[1], -e_minus[0]]), np.array([-e[1], e[0]])
    bulge[:n_rays][ray_side == 0] = 1e-7 * h * normal_minus
    bulge[:n_rays][ray_side == 1] = 1e-7 * h * normal_plus
    bulge[0] = -1e-7 * h * np.array([1.0, 0.0])
    for _ in range(5):      # Delaunay, then Laplacian smoothing of the free points
        triangles = Delaunay(points + bulge).simplices
        neighbours = [[] for _ in range(len(points))]
        for a, b, c in triangles:
            neighbours[a] += [b, c]
            neighbours[b] += [a, c]
            neighbours[c] += [a, b]
        for k in range(n_fixed, len(points)):
            points[k] = points[neighbours[k]].mean(axis=0)
    triangles = Delaunay(points + bulge).simplices
    area = _signed_area(points, triangles)
    triangles[area < 0] = triangles[area < 0][:, [0, 2, 1]]
    if np.abs(area).min() < 1e-4 * h * h:
        raise ValueError(f'degenerate triangle in the cross-section at h = {h}')
    ray_j = -np.ones(len(points), int)
    ray_j[:n_rays] = ray_index
    side = -np.ones(len(points), int)
    side[:n_rays] = ray_side
    return points, triangles, ray_j, side


def cross_section(geometry: TrunkGeometry, h: float):
    """Triangulate the trunk's cross-section, exactly symmetric under rotations of 120 deg.

    The sector of segment 0 (`_sector`) is copied rotated by 120 and 240 deg;
    nodes on the rays between sectors are shared.

    Returns
    -------
    points : (P, 2) float array, m.
    triangles : (T, 3) int array, counter-clockwise.
    chamber : (T,) int array, the segment whose chamber holds the triangle, or -1.
    tri_key : (T, 3) int array, an order of each triangle's vertices that the
        120 deg rotation preserves and that two triangles sharing an edge agree
        on; the prism split's diagonal rule uses it, so the 3D mesh is
        symmetric too.
    """
    pts, tri, ray_j, side = _sector(geometry, h)
    interior = np.flatnonzero(ray_j < 0)
    n_ray = ray_j.max()
    # global nodes: the centre, then for each ray k (at 60 + 120 k deg) its points j = 1..n_ray,
    # then each sector's interior points
    points = [np.zeros((1, 2))]
    ray_pts = pts[(side == 1) & (ray_j > 0)][np.argsort(ray_j[(side == 1) & (ray_j > 0)])]
    for k in range(3):
        points.append(_rotate(ray_pts, 2 * np.pi / 3 * k))
    for k in range(3):
        points.append(_rotate(pts[interior], 2 * np.pi / 3 * k))
    points = np.vstack(points)
    triangles = []
    for k in range(3):
        local = np.empty(len(pts), int)
        local[interior] = 1 + 3 * n_ray + k * len(interior) + np.arange(len(interior))
        plus_ray, minus_ray = k, (k - 1) % 3           # rays at azimuth 120k + 60 and 120k - 60
        for j_side, ray in ((1, plus_ray), (0, minus_ray)):
            on = (side == j_side) & (ray_j > 0)
            local[on] = 1 + ray * n_ray + (ray_j[on] - 1)
        local[(ray_j == 0)] = 0
        triangles.append(local[tri])
    triangles = np.vstack(triangles)
    # a rotation-invariant order of each triangle's vertices for the prism split: the centre,
    # then ray points by distance from it, then interior points in template order; the two
    # rays' points at the same distance (which only meet inside one sector) are told apart
    # by that sector's side, minus before plus
    key = np.empty(len(points), int)
    key[0] = 0
    for ray in range(3):
        key[1 + ray * n_ray: 1 + (ray + 1) * n_ray] = 1 + np.arange(n_ray)
    for k in range(3):
        start = 1 + 3 * n_ray + k * len(interior)
        key[start:start + len(interior)] = 1 + n_ray + np.arange(len(interior))
    sector = np.repeat(np.arange(3), len(tri))
    plus_start = 1 + sector * n_ray
    on_plus_ray = (triangles >= plus_start[:, None]) & (triangles < (plus_start + n_ray)[:, None])
    tri_key = 2 * key[triangles] + on_plus_ray
    centroid = points[triangles].mean(axis=1)
    dc = np.linalg.norm(centroid[:, None, :] - geometry.segment_centers()[None], axis=2)
    chamber = np.where((dc < geometry.chamber_radius).any(axis=1), dc.argmin(axis=1), -1)
    return points, triangles, chamber, tri_key


def _z_levels(geometry: TrunkGeometry, h_z: float) -> tuple[np.ndarray, int, int, int]:
    """Layer boundaries (z levels) and the indices of the chamber's bottom, top and the cap's base."""
    def divide(a, b, target):
        count = max(1, int(np.ceil((b - a) / target - 1e-9)))
        return np.linspace(a, b, count + 1)[1:]

    w, L = geometry.end_wall, geometry.segment_length
    wall_h = min(h_z, w)    # resolve the end walls by at least one layer
    z = np.concatenate([[0.0], divide(0.0, w, wall_h), divide(w, L - w, h_z), divide(L - w, L, wall_h),
                        divide(L, geometry.height, min(h_z, geometry.cap_thickness))])
    k_bottom = int(np.argmin(np.abs(z - w)))
    k_top = int(np.argmin(np.abs(z - (L - w))))
    k_cap = int(np.argmin(np.abs(z - L)))
    return z, k_bottom, k_top, k_cap


def extrude_prisms(points: np.ndarray, triangles: np.ndarray, tri_key: np.ndarray, z: np.ndarray,
                   solid: np.ndarray):
    """Extrude a triangulation through z levels and split each prism into three tetrahedra.

    Parameters
    ----------
    points : (P, 2) cross-section points, m; triangles : (T, 3).
    tri_key : (T, 3) the order of each triangle's vertices for the split (two
        triangles sharing an edge must order its two vertices alike).
    z : (L + 1,) increasing levels, m.
    solid : (L, T) bool, which prisms exist.

    Returns
    -------
    nodes : (P (L + 1), 3), level-major; tets : (E, 4), positively oriented;
    layer : (E,) the layer of each tet; tri : (T, 3) triangles in tri_key order.

    Each side face (v_i, v_j) of a prism, v_i before v_j, is cut along the
    diagonal from the top copy of v_i to the bottom copy of v_j, so the split
    depends only on the edge and neighbouring prisms conform.
    """
    P, n_layers = len(points), len(z) - 1
    nodes = np.column_stack([np.tile(points, (len(z), 1)), np.repeat(z, P)])
    tri = np.take_along_axis(triangles, np.argsort(tri_key, axis=1), axis=1)
    tets, layer = [], []
    for k in range(n_layers):
        b, t = k * P, (k + 1) * P
        v0, v1, v2 = tri[solid[k]].T
        layer_tets = np.concatenate([
            np.column_stack([v0 + b, v1 + b, v2 + b, v0 + t]),
            np.column_stack([v1 + b, v2 + b, v0 + t, v1 + t]),
            np.column_stack([v2 + b, v0 + t, v1 + t, v2 + t]),
        ])
        tets.append(layer_tets)
        layer.append(np.full(len(layer_tets), k))
    tets, layer = np.concatenate(tets), np.concatenate(layer)
    flip = tet_volumes(nodes, tets) < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    return nodes, tets, layer, tri


def bar_mesh(width: float, length: float, n_width: int, n_length: int) -> TetMesh:
    """A square bar (width x width x length, m) along z, base fixed at z = 0, by the trunk's extrusion.

    For validation against beam theory: the cross-section is an n_width x
    n_width grid of squares, each cut into two triangles.
    """
    if width <= 0 or length <= 0 or n_width < 1 or n_length < 1:
        raise ValueError('bar dimensions and divisions must be positive')
    g = np.linspace(-width / 2, width / 2, n_width + 1)
    X, Y = np.meshgrid(g, g, indexing='ij')
    points = np.column_stack([X.ravel(), Y.ravel()])
    idx = np.arange(len(points)).reshape(n_width + 1, n_width + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    z = np.linspace(0.0, length, n_length + 1)
    nodes, tets, _, _ = extrude_prisms(points, triangles, triangles, z,
                                       np.ones((n_length, len(triangles)), bool))
    quality = tet_quality(nodes, tets)
    return TetMesh(nodes=nodes, tets=tets, material=np.zeros(len(tets), int), chamber_faces=[],
                   fixed=np.isclose(nodes[:, 2], 0.0), cap_top=np.flatnonzero(np.isclose(nodes[:, 2], length)),
                   geometry=None, info={'n_nodes': len(nodes), 'n_tets': len(tets),
                                        'quality_min': float(quality.min())})


def tube_mesh(inner_radius: float, outer_radius: float, length: float, end_wall: float, n_theta: int = 24,
              n_wall: int = 3, n_z: int = 24) -> TetMesh:
    """A closed-end thick tube along z (a single segment without its neighbours), base fixed at z = 0.

    The chamber (radius ``inner_radius``, from ``end_wall`` to ``length - end_wall``) is closed by solid
    end walls; the wall (``inner_radius`` to ``outer_radius``) has ``n_wall`` element layers through its
    thickness, ``n_theta`` around; ``n_z`` layers along the chamber. For validation against the
    axisymmetric solution of a reinforced tube (softfd_sim/README.md); m.
    """
    if not (0 < inner_radius < outer_radius and 0 < 2 * end_wall < length and n_theta >= 6 and n_wall >= 1
            and n_z >= 1):
        raise ValueError('tube dimensions and divisions must be positive, with inner < outer radius and '
                         '2 end_wall < length')
    n_in = max(2, int(round(inner_radius / (outer_radius - inner_radius) * n_wall)))
    radii = np.concatenate([np.linspace(0, inner_radius, n_in + 1)[1:],
                            np.linspace(inner_radius, outer_radius, n_wall + 1)[1:]])
    theta = 2 * np.pi * np.arange(n_theta) / n_theta
    points = np.vstack([np.zeros((1, 2))] + [r * np.column_stack([np.cos(theta), np.sin(theta)]) for r in radii])
    ring = lambda j: 1 + j * n_theta + np.arange(n_theta)            # noqa: E731 (node indices of ring j)
    nxt = lambda a: np.roll(a, -1)                                    # noqa: E731
    triangles = [np.column_stack([np.zeros(n_theta, int), ring(0), nxt(ring(0))])]
    for j in range(len(radii) - 1):
        a, b = ring(j), ring(j + 1)
        triangles += [np.column_stack([a, b, nxt(b)]), np.column_stack([a, nxt(b), nxt(a)])]
    triangles = np.vstack(triangles)
    # chamber triangles: all three vertices on or inside the chamber's ring (a centroid test would take
    # the first wall ring's triangles too when the rings are coarse)
    inside = np.linalg.norm(points, axis=1) <= inner_radius * (1 + 1e-9)
    chamber = np.where(inside[triangles].all(axis=1), 0, -1)
    z = np.concatenate([[0.0, end_wall], np.linspace(end_wall, length - end_wall, n_z + 1)[1:], [length]])
    solid = np.ones((len(z) - 1, len(triangles)), bool)
    solid[1:1 + n_z, chamber >= 0] = False
    nodes, tets, _, tri = extrude_prisms(points, triangles, triangles, z, solid)
    used, remap = _used_nodes(nodes, tets)
    faces = _chamber_faces(tri, chamber, len(points), 1, 1 + n_z, remap, nodes, np.zeros((1, 2)), length / 2)
    nodes, tets = nodes[used], remap[tets]
    quality = _checked_quality(nodes, tets, 'change the divisions')
    return TetMesh(nodes=nodes, tets=tets, material=np.zeros(len(tets), int), chamber_faces=faces,
                   fixed=np.isclose(nodes[:, 2], 0.0), cap_top=np.flatnonzero(np.isclose(nodes[:, 2], length)),
                   geometry=None, info={'n_nodes': len(nodes), 'n_tets': len(tets),
                                        'quality_min': float(quality.min())})


def surface_faces(mesh: TetMesh) -> np.ndarray:
    """The outer surface (F, 3): the faces of one tetrahedron only, without the chambers' walls, oriented with
    their normal pointing out of the solid (for pictures; the chambers are `TetMesh.chamber_faces`). On a
    quadratic mesh each face is split into four flat triangles through its edges' middle nodes, as the
    chamber faces are (`quadratic_mesh`), so the picture follows the curved walls."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])     # each tet's faces, outward for +volume
    faces = mesh.tets[:, local].reshape(-1, 3)
    _, index, counts = np.unique(np.sort(faces, axis=1), axis=0, return_index=True, return_counts=True)
    boundary = faces[np.sort(index[counts == 1])]
    if mesh.order == 2:
        edges = np.sort(mesh.tets[:, TET10_EDGES].reshape(-1, 2), axis=1)
        boundary = _split_faces(boundary, dict(zip(map(tuple, edges), mesh.tets[:, 4:].reshape(-1))))
    if mesh.chamber_faces:
        walls = {tuple(f) for f in np.sort(np.concatenate(mesh.chamber_faces), axis=1)}
        boundary = boundary[[tuple(f) not in walls for f in np.sort(boundary, axis=1)]]
    return boundary


def nearest_axis(points: np.ndarray, centers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For points (K, >= 2), m: the nearest of the vertical axes through ``centers`` (C, 2), as an index
    (K,), and the horizontal vector from that axis to each point (K, 2), m."""
    radial = np.asarray(points)[:, None, :2] - np.asarray(centers)[None]
    nearest = np.linalg.norm(radial, axis=2).argmin(axis=1)
    return nearest, radial[np.arange(len(radial)), nearest]


def hoop_edges(mesh: TetMesh, centers: np.ndarray, radius: float, tol: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The hoop edges of the chambers' lateral walls, for the rings of `softfd_sim.rings`: the edges of
    the lateral (not horizontal) triangles of `TetMesh.chamber_faces` whose two nodes are at one height
    and at ``radius`` (m, to within ``tol`` of it) from their nearest axis through ``centers`` (C, 2), m.

    Returns (edges (K, 2) node indices, extent (K,) m): each edge's extent is the length of chamber its
    level stands for, half the gaps to the chamber's levels above and below (the end levels: half a gap).
    On a `quadratic_mesh` (its chamber faces split through the middle nodes) the middle levels carry rings
    too: without them the wall balloons between the corner levels (softfd_sim/README.md).
    """
    edges, extent = [], []
    nodes = mesh.nodes
    _, radial = nearest_axis(nodes, centers)
    on_wall = np.abs(np.linalg.norm(radial, axis=1) - radius) <= tol * radius
    for faces in mesh.chamber_faces:
        lateral = faces[np.ptp(nodes[faces, 2], axis=1) > 0]        # not the end walls' chords across the disc
        e = np.unique(np.sort(lateral[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
        z = nodes[e, 2]
        e = e[on_wall[e].all(axis=1) & (np.abs(z[:, 0] - z[:, 1]) <= 1e-9 * max(1.0, np.abs(z).max()))]
        if not len(e):
            continue
        level = nodes[e[:, 0], 2]
        levels = np.unique(level)
        middles = 0.5 * (levels[1:] + levels[:-1])
        span = np.r_[middles, levels[-1]] - np.r_[levels[0], middles]
        edges.append(e)
        extent.append(span[np.searchsorted(levels, level)])
    if not edges:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    return np.concatenate(edges), np.concatenate(extent)


def build_trunk_mesh(geometry: TrunkGeometry | None = None,
                     resolution: str | MeshResolution = 'default', order: int = 1) -> TetMesh:
    """Mesh the trunk at a named resolution (see RESOLUTIONS) or explicit sizes, with linear (``order`` 1)
    or quadratic (2: `quadratic_mesh` of the linear mesh) tetrahedra.

    Raises
    ------
    ValueError
        On an unknown resolution name, or if the generated mesh has an inverted
        or degenerate element (which would be a bug, reported with its quality).
    """
    geometry = geometry or TrunkGeometry()
    if order not in (1, 2):
        raise ValueError(f'element order must be 1 (linear) or 2 (quadratic tetrahedra), got {order!r}')
    if isinstance(resolution, str):
        if resolution not in RESOLUTIONS:
            raise ValueError(f'unknown mesh resolution {resolution!r}; choose one of {sorted(RESOLUTIONS)}')
        name, resolution = resolution, RESOLUTIONS[resolution]
    else:
        name = 'custom'
    points, triangles, chamber, tri_key = cross_section(geometry, resolution.h)
    z, k_bottom, k_top, k_cap = _z_levels(geometry, resolution.h_z)
    n_layers = len(z) - 1
    solid = np.ones((n_layers, len(triangles)), bool)
    solid[k_bottom:k_top, chamber >= 0] = False          # the chambers
    nodes, tets, layer, tri = extrude_prisms(points, triangles, tri_key, z, solid)
    material = np.where(layer >= k_cap, MATERIAL_CAP, MATERIAL_SILICONE)
    used, remap = _used_nodes(nodes, tets)          # nodes inside the chambers' layers are dropped
    chamber_faces = _chamber_faces(tri, chamber, len(points), k_bottom, k_top, remap, nodes,
                                   geometry.segment_centers(), geometry.segment_length / 2)
    nodes, tets = nodes[used], remap[tets]

    quality = _checked_quality(nodes, tets, 'try another resolution')
    top = np.flatnonzero(np.isclose(nodes[:, 2], geometry.height))
    info = {
        'resolution': name, 'h': resolution.h, 'h_z': resolution.h_z,
        'geometry': asdict(geometry),
        'n_nodes': len(nodes), 'n_tets': len(tets), 'n_layers': n_layers,
        'cross_section_points': len(points),
        'quality_min': float(quality.min()), 'quality_mean': float(quality.mean()),
    }
    mesh = TetMesh(nodes=nodes, tets=tets, material=material, chamber_faces=chamber_faces,
                   fixed=np.isclose(nodes[:, 2], 0.0), cap_top=top, geometry=geometry, info=info)
    if order == 2:
        centers = geometry.segment_centers()
        circles = [(c, geometry.chamber_radius) for c in centers] + [(c, geometry.segment_width / 2) for c in centers]
        mesh = quadratic_mesh(mesh, circles)
    return mesh


def quadratic_mesh(mesh: TetMesh, circles=()) -> TetMesh:
    """The quadratic (10-node) version of a linear mesh: a node at the middle of every edge; where an edge
    runs along one of the vertical cylinders ``circles`` (a sequence of (center (2,), radius), m: both its
    nodes on it, next to each other around it), its middle node is moved onto the cylinder, so that the
    solid's curved chamber and outer walls are followed to second order. Each chamber face is split into
    four flat triangles through its edges' middle nodes (the pressure surfaces: `softfd_sim.pneumatics`),
    so a chamber is the prism of a polygon of twice the sides (98.9 % of the cylinder's volume on the
    default trunk mesh, the linear mesh's 95.5 %). ``fixed`` and ``cap_top`` gain the middle nodes of the
    edges between two of theirs. ValueError if a moved node inverts an element.
    """
    if mesh.order != 1:
        raise ValueError('quadratic_mesh needs a linear mesh')
    nodes, tets = mesh.nodes, mesh.tets
    edges, index = np.unique(np.sort(tets[:, TET10_EDGES].reshape(-1, 2), axis=1), axis=0, return_inverse=True)
    middle = 0.5 * (nodes[edges[:, 0]] + nodes[edges[:, 1]])
    for center, radius in circles:
        radial = nodes[:, :2] - np.asarray(center, float)
        on = np.abs(np.linalg.norm(radial, axis=1) - radius) <= 1e-6 * radius
        angle = np.arctan2(radial[:, 1], radial[:, 0])
        spacing = np.median(np.diff(np.unique(np.round(angle[on], 9))))       # between neighbours around it
        gap = np.abs(np.angle(np.exp(1j * (angle[edges[:, 1]] - angle[edges[:, 0]]))))
        along = on[edges].all(axis=1) & (gap <= 1.5 * spacing)
        r = middle[along, :2] - center
        middle[along, :2] = center + r * (radius / np.linalg.norm(r, axis=1))[:, None]
    all_nodes = np.vstack([nodes, middle])
    quadratic = np.concatenate([tets, len(nodes) + index.reshape(-1, 6)], axis=1)
    try:
        integration_cells(all_nodes, quadratic)
    except ValueError as err:
        raise ValueError(f'quadratic_mesh: {err} (a middle node moved onto a circle inverted an element)') from None
    middle_of = {tuple(e): len(nodes) + i for i, e in enumerate(edges)}
    in_cap = np.zeros(len(nodes), bool)
    in_cap[mesh.cap_top] = True
    info = dict(mesh.info, order=2, n_nodes=len(all_nodes))
    return TetMesh(nodes=all_nodes, tets=quadratic, material=mesh.material,
                   chamber_faces=[_split_faces(f, middle_of) for f in mesh.chamber_faces],
                   fixed=np.concatenate([mesh.fixed, mesh.fixed[edges].all(axis=1)]),
                   cap_top=np.concatenate([mesh.cap_top, len(nodes) + np.flatnonzero(in_cap[edges].all(axis=1))]),
                   geometry=mesh.geometry, info=info)


def _split_faces(faces, middle_of):
    """Triangles (F, 3) split into four (4F, 3) through their edges' middle nodes, ``middle_of``: {(i, j) with
    i < j: node}; each keeps its triangle's orientation."""
    m01, m12, m20 = (np.array([middle_of[tuple(sorted(e))] for e in faces[:, pair]], np.int64).reshape(-1)
                     for pair in ([0, 1], [1, 2], [2, 0]))
    return np.concatenate([np.column_stack(t) for t in ((faces[:, 0], m01, m20), (m01, faces[:, 1], m12),
                                                       (m20, m12, faces[:, 2]), (m01, m12, m20))])


def _used_nodes(nodes, tets):
    """(used, remap): the indices of the nodes some element uses, and each old index's new one (-1: dropped)."""
    used = np.unique(tets)
    remap = -np.ones(len(nodes), int)
    remap[used] = np.arange(len(used))
    return used, remap


def _checked_quality(nodes, tets, advice):
    """`tet_quality`, raising ValueError (with ``advice``) on a degenerate or inverted element."""
    quality = tet_quality(nodes, tets)
    if quality.min() <= 1e-3:
        raise ValueError(f'mesh generation produced a degenerate or inverted element '
                         f'(worst quality {quality.min():.3g}); {advice}')
    return quality


def _chamber_faces(tri, chamber, P, k_bottom, k_top, remap, nodes, centers, mid_z):
    """Triangles bounding each chamber, oriented with their normal into the chamber.

    ``tri``: the cross-section triangles with vertices in the prism split's order; ``centers`` (C, 2):
    each chamber's axis; ``mid_z``: a height between the chambers' floor and ceiling, m.
    """
    faces = []
    # side edges of the chamber region in the cross-section: edges with exactly one chamber
    # triangle, as (earlier, later) in the split order
    for i in range(len(centers)):
        mine = tri[chamber == i]
        edges = np.concatenate([mine[:, [0, 1]], mine[:, [1, 2]], mine[:, [0, 2]]])
        _, first, counts = np.unique(np.sort(edges, axis=1), axis=0, return_index=True, return_counts=True)
        rim = edges[first[counts == 1]]
        quads = []
        for k in range(k_bottom, k_top):
            b, t = k * P, (k + 1) * P
            lo, hi = rim[:, 0], rim[:, 1]    # diagonal from the top of the earlier to the bottom of the later
            quads.append(np.column_stack([lo + b, hi + b, lo + t]))
            quads.append(np.column_stack([hi + b, hi + t, lo + t]))
        # bottom floor (z = end_wall) and ceiling (z = length - end_wall)
        floor = mine + k_bottom * P
        ceiling = mine + k_top * P
        tris = remap[np.concatenate(quads + [floor, ceiling])]
        if (tris < 0).any():
            raise AssertionError('chamber surface references a removed node')
        # orient every triangle with its normal pointing into the chamber (towards its axis / mid-height)
        p = nodes[np.concatenate(quads + [floor, ceiling])]
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        centroid = p.mean(axis=1)
        axis_point = np.column_stack([np.broadcast_to(centers[i], (len(p), 2)), np.full(len(p), mid_z)])
        inward = axis_point - centroid
        is_side = np.arange(len(p)) < sum(len(q) for q in quads)
        inward[is_side, 2] = 0.0          # side walls: towards the axis
        inward[~is_side, :2] = 0.0        # floor and ceiling: towards mid-height
        flip = np.einsum('ij,ij->i', normal, inward) < 0
        tris[flip] = tris[flip][:, [0, 2, 1]]
        faces.append(tris)
    return faces
