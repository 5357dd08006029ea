"""The trunk mesher: valid, conforming, watertight chambers, the robot's dimensions, exact 120 deg symmetry."""

import numpy as np
import pytest

from softfd_sim.mesh import (MATERIAL_CAP, RESOLUTIONS, MeshResolution, TrunkGeometry, bar_mesh,
                             build_trunk_mesh, surface_faces, tet_quality, tet_volumes, tube_mesh)
from softfd_sim.pneumatics import ChamberSurfaces

G = TrunkGeometry()


@pytest.fixture(scope='module')
def mesh():
    return build_trunk_mesh(resolution='default')


def faces_of(tets):
    faces = np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]], tets[:, [1, 2, 3]]])
    return np.unique(np.sort(faces, axis=1), axis=0, return_counts=True)


def union_area(radius, offset):
    """Area of the union of three disks of `radius` with centres `offset` from the axis, 120 deg apart."""
    d = np.sqrt(3) * offset        # distance between two centres
    lens = 2 * radius**2 * np.arccos(d / (2 * radius)) - d / 2 * np.sqrt(4 * radius**2 - d**2)
    return 3 * np.pi * radius**2 - 3 * lens   # the three disks share only the axis point


def test_default_mesh_is_real_time_sized_and_valid(mesh):
    assert mesh.n_nodes >= 1000, 'the default mesh must stay physically meaningful (>= 1000 nodes)'
    quality = tet_quality(mesh.nodes, mesh.tets)
    assert quality.min() > 0.05, f'worst element quality {quality.min():.3f}'
    assert mesh.info['quality_min'] == pytest.approx(quality.min())
    assert np.all(tet_volumes(mesh.nodes, mesh.tets) > 0)


def test_mesh_is_conforming(mesh):
    """Every face is shared by two tets, except the outer surface and the chamber walls (one)."""
    _, counts = faces_of(mesh.tets)
    assert set(counts) <= {1, 2}
    boundary = counts == 1
    chamber = np.unique(np.sort(np.concatenate(mesh.chamber_faces), axis=1), axis=0)
    unique, counts = faces_of(mesh.tets)
    boundary_faces = {tuple(f) for f in unique[counts == 1]}
    assert all(tuple(f) in boundary_faces for f in chamber), 'chamber walls must be mesh boundary faces'
    assert boundary.sum() > len(chamber)


def test_surface_faces_close_the_solid_and_its_chambers(mesh):
    """The outer surface is closed (every edge in two of its faces) and outward: by the divergence theorem
    it encloses the solid's volume plus the chambers' (whose walls, oriented into the chambers, enclose
    minus theirs)."""
    outer = surface_faces(mesh)
    edges = np.sort(outer[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    assert set(np.unique(edges, axis=0, return_counts=True)[1]) == {2}

    def enclosed(faces):
        p = mesh.nodes[faces]
        return np.einsum('fi,fi->', p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0

    chambers = -sum(enclosed(f) for f in mesh.chamber_faces)
    assert chambers > 0
    assert enclosed(outer) == pytest.approx(tet_volumes(mesh.nodes, mesh.tets).sum() + chambers, rel=1e-9)


def test_quadratic_surface_faces_follow_the_middle_nodes_and_close_the_solid(mesh):
    """On the quadratic mesh each outer face is split into four through its edges' middle nodes: four times
    the linear mesh's faces, closed, outward, and enclosing exactly the solid tiled by the eight flat
    tetrahedra of each element's corners and middle nodes (the faces' own tiling), plus the chambers."""
    quadratic = build_trunk_mesh(resolution='default', order=2)
    outer = surface_faces(quadratic)
    assert len(outer) == 4 * len(surface_faces(mesh))
    edges = np.sort(outer[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    assert set(np.unique(edges, axis=0, return_counts=True)[1]) == {2}
    t = quadratic.tets.T
    c0, c1, c2, c3, m01, m12, m02, m03, m13, m23 = t        # TET10_EDGES order: 01 12 02 03 13 23
    eight = np.concatenate([np.column_stack(tet) for tet in (
        (c0, m01, m02, m03), (m01, c1, m12, m13), (m02, m12, c2, m23), (m03, m13, m23, c3),
        (m01, m02, m03, m13), (m01, m12, m02, m13), (m02, m12, m23, m13), (m02, m23, m03, m13))])
    tiled = tet_volumes(quadratic.nodes, eight)
    assert tiled.min() > 0

    def enclosed(faces):
        p = quadratic.nodes[faces]
        return np.einsum('fi,fi->', p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0

    chambers = -sum(enclosed(f) for f in quadratic.chamber_faces)
    assert enclosed(outer) == pytest.approx(tiled.sum() + chambers, rel=1e-9)


@pytest.mark.parametrize('i', range(3))
def test_chamber_surfaces_are_closed_and_enclose_the_chamber(mesh, i):
    faces = mesh.chamber_faces[i]
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2), 'a closed surface: every edge borders exactly two faces'
    p = mesh.nodes[faces]
    volume = ChamberSurfaces(mesh.chamber_faces, mesh.n_nodes).volumes(mesh.nodes)[i]
    assert volume > 0, 'faces are oriented with normals into the chamber'
    # the chamber is a prism over the polygon of its floor: the enclosed volume is exactly
    # floor area x chamber length, and the polygon is inscribed in the chamber circle
    floor = p[np.isclose(p[:, :, 2], G.end_wall).all(axis=1)]
    floor_area = 0.5 * np.linalg.norm(np.cross(floor[:, 1] - floor[:, 0], floor[:, 2] - floor[:, 0]), axis=1).sum()
    assert volume == pytest.approx(floor_area * (G.segment_length - 2 * G.end_wall), rel=1e-12)
    assert 0.95 * np.pi * G.chamber_radius**2 < floor_area < np.pi * G.chamber_radius**2


def test_dimensions_match_the_robot(mesh):
    assert mesh.nodes[:, 2].min() == 0.0 and mesh.nodes[:, 2].max() == pytest.approx(G.height)
    radial = np.linalg.norm(mesh.nodes[:, :2], axis=1)
    assert radial.max() == pytest.approx(G.segment_offset + G.segment_width / 2, rel=1e-9)
    solid = tet_volumes(mesh.nodes, mesh.tets).sum()
    exact = (union_area(G.segment_width / 2, G.segment_offset) * G.height
             - 3 * np.pi * G.chamber_radius**2 * (G.segment_length - 2 * G.end_wall))
    # the outer boundary is a polygon inscribed in the circles: a few per cent of area at this h
    assert solid == pytest.approx(exact, rel=0.03)
    cap = mesh.material == MATERIAL_CAP
    assert np.all(mesh.nodes[mesh.tets[cap]][:, :, 2] >= G.segment_length - 1e-12)
    assert np.all(mesh.nodes[mesh.fixed, 2] == 0.0) and mesh.fixed.sum() > 0


def test_outer_volume_converges_with_refinement():
    """Solid plus chambers fill the inscribed outer polygon: its error shrinks like h^2."""
    exact = union_area(G.segment_width / 2, G.segment_offset) * G.height
    errors = []
    for name in ('default', 'fine'):
        m = build_trunk_mesh(resolution=name)
        chambers = ChamberSurfaces(m.chamber_faces, m.n_nodes).volumes(m.nodes).sum()
        errors.append((exact - tet_volumes(m.nodes, m.tets).sum() - chambers) / exact)
    h_ratio = RESOLUTIONS['fine'].h / RESOLUTIONS['default'].h
    assert 0 < errors[1] < errors[0] * h_ratio      # at least first order (h^2 expected)


def test_mesh_is_exactly_symmetric_under_120_degree_rotation(mesh):
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    rotated = mesh.nodes @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    key = lambda p: np.round(p / 1e-9).astype(np.int64)   # noqa: E731  (nm grid)
    index = {tuple(k): i for i, k in enumerate(key(mesh.nodes))}
    image = np.array([index[tuple(k)] for k in key(rotated)])   # KeyError: a node has no image
    tets = {tuple(sorted(t)) for t in mesh.tets}
    assert all(tuple(sorted(image[t])) in tets for t in mesh.tets)


def test_paper_resolution_has_about_the_papers_node_count():
    m = build_trunk_mesh(resolution='paper')
    assert abs(m.n_nodes - 9376) / 9376 < 0.05


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match='unknown mesh resolution'):
        build_trunk_mesh(resolution='huge')
    with pytest.raises(ValueError, match='chambers apart'):
        TrunkGeometry(chamber_radius=0.0155)
    with pytest.raises(ValueError, match='segments joined'):
        TrunkGeometry(segment_offset=0.03)
    with pytest.raises(ValueError, match='positive'):
        MeshResolution(h=0.0, h_z=0.01)
    with pytest.raises(ValueError, match='inner < outer radius'):
        tube_mesh(0.016, 0.010, 0.108, 0.006)
    with pytest.raises(ValueError, match='2 end_wall < length'):
        tube_mesh(0.010, 0.016, 0.010, 0.006)
    assert set(RESOLUTIONS) >= {'default', 'paper'}


def test_tube_mesh_encloses_its_chamber_and_is_valid():
    """The tube's chamber surface is closed and encloses the inscribed polygon's prism (the chamber's
    triangles are the ones inside its ring, not the first wall ring's)."""
    m = tube_mesh(0.010, 0.016, 0.108, 0.006, n_theta=24, n_wall=3, n_z=6)
    assert tet_volumes(m.nodes, m.tets).min() > 0
    polygon = 0.5 * 24 * 0.010 ** 2 * np.sin(2 * np.pi / 24)
    volume = ChamberSurfaces(m.chamber_faces, m.n_nodes).volumes(m.nodes)
    np.testing.assert_allclose(volume, [polygon * 0.096], rtol=1e-12)


def test_bar_mesh_is_conforming_and_exact():
    m = bar_mesh(0.01, 0.1, 3, 10)
    assert tet_volumes(m.nodes, m.tets).sum() == pytest.approx(1e-5, rel=1e-12)
    _, counts = faces_of(m.tets)
    # boundary faces: 2 per square on the 4 sides and both ends
    assert (counts == 1).sum() == 2 * (4 * 3 * 10 + 2 * 3 * 3)
