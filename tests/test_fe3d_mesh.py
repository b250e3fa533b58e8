"""Prismatic parts: the geometry keys (solver.fe3d.geometry) and the hexahedral mesh (solver.fe3d.mesh)."""
import math
from types import SimpleNamespace

import meshio
import numpy as np
import pytest

from solver.fe.case import divisions
from solver.fe3d.geometry import read_geometry
from solver.fe3d.mesh import build_prism_mesh, scaled_jacobians, write_prism_mesh


def fail(key, msg):
    raise ValueError(f"{key}: {msg}")


def col(lo, hi):
    return SimpleNamespace(fill_lo=lo, fill_hi=hi)


THETA = math.radians(10.0)
R_DIE, R_CORE = 11.2, 7.35
RING_WEDGE = {
    "outline": {"circle": {"centre": [0, 0], "radius": R_DIE}},
    "holes": [{"circle": {"centre": [0, 0], "radius": R_CORE}}],
    "mirror": [{"point": [0, 0], "normal": [0, -1]},
               {"point": [0, 0], "normal": [-math.sin(THETA), math.cos(THETA)]}],
}
RECTANGLE = {"outline": {"polygon": [[0, 0], [10, 0], [10, 6], [0, 6]]}}
# a rectangle with a central square region pressed by its own punches
TWO_REGIONS = {
    "outline": {"polygon": [[0, 0], [10, 0], [10, 6], [0, 6]]},
    "regions": [{"polygon": [[0, 0], [10, 0], [10, 6], [0, 6]]},
                {"polygon": [[3, 2], [7, 2], [7, 4], [3, 4]]}],
}
# a body with two ears, a hole in each ear and one in the body; regions: left ear, body, right ear
LUG = {
    "outline": {"path": [[-6, -5], [6, -5], [8, -3.5], [12, -3.5], {"arc": {"centre": [12, 0], "ccw": True}},
                         [12, 3.5], [8, 3.5], [6, 5], [-6, 5], [-8, 3.5], [-12, 3.5],
                         {"arc": {"centre": [-12, 0], "ccw": True}}, [-12, -3.5], [-8, -3.5]]},
    "holes": [{"circle": {"centre": [-12, 0], "radius": 1.75}}, {"circle": {"centre": [0, 0], "radius": 2.0}},
              {"circle": {"centre": [12, 0], "radius": 1.75}}],
    "regions": [{"path": [[-8, -3.5], [-8, 3.5], [-12, 3.5], {"arc": {"centre": [-12, 0], "ccw": True}},
                          [-12, -3.5]]},
                {"polygon": [[-8, -3.5], [-6, -5], [6, -5], [8, -3.5], [8, 3.5], [6, 5], [-6, 5], [-8, 3.5]]},
                {"path": [[8, -3.5], [12, -3.5], {"arc": {"centre": [12, 0], "ccw": True}}, [12, 3.5], [8, 3.5]]}],
    "mirror": [{"point": [0, 0], "normal": [-1, 0]}, {"point": [0, 0], "normal": [0, -1]}],
}
LUG_COLUMNS = [col(2.0, 16.0), col(0.0, 20.0), col(2.0, 16.0)]


@pytest.fixture(scope="module")
def rectangle():
    g = read_geometry(RECTANGLE, 1, fail)
    return g, build_prism_mesh(g, [col(0.0, 5.0)], 0.5, 100_000)


@pytest.fixture(scope="module")
def wedge():
    g = read_geometry(RING_WEDGE, 1, fail)
    return g, build_prism_mesh(g, [col(0.0, 31.0)], 0.5, 100_000)


@pytest.fixture(scope="module")
def two_regions():
    g = read_geometry(TWO_REGIONS, 2, fail)
    # the square's lower punch face is higher and its upper one lower than the frame's
    return g, build_prism_mesh(g, [col(0.0, 10.0), col(2.0, 8.0)], 0.5, 100_000)


@pytest.fixture(scope="module")
def lug():
    g = read_geometry(LUG, 3, fail)
    return g, build_prism_mesh(g, LUG_COLUMNS, 0.5, 100_000)


def tet_volume(nodes, elements):
    """Hexahedron volumes from 6 tetrahedra (0, a, b, 6), a-b around the ring of faces at node 0
    (exact for planar faces, as those of extruded quads)."""
    p = nodes[elements]
    total = np.zeros(len(elements))
    for tri in ((1, 2), (2, 3), (3, 7), (7, 4), (4, 5), (5, 1)):
        u = p[:, tri[0]] - p[:, 0]
        v = p[:, tri[1]] - p[:, 0]
        w = p[:, 6] - p[:, 0]
        total += np.einsum("ni,ni->n", np.cross(u, v), w) / 6.0
    return total


def boundary_faces(elements):
    """Faces (4 node lists, in element order) that belong to one element, and their element."""
    faces = ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))
    seen = {}
    for e, el in enumerate(elements):
        for f in faces:
            nodes = tuple(int(el[i]) for i in f)
            seen.setdefault(frozenset(nodes), []).append((e, nodes))
    return [v[0] for v in seen.values() if len(v) == 1], seen


# ---------------------------------------------------------------------------
# the geometry
# ---------------------------------------------------------------------------
def test_areas_are_exact():
    g = read_geometry(RING_WEDGE, 1, fail)
    assert g.area_fraction == pytest.approx(THETA / (2 * math.pi), rel=1e-12)
    assert g.region_areas()[0] == pytest.approx(THETA / 2 * (R_DIE ** 2 - R_CORE ** 2), rel=1e-12)
    assert g.full_area == pytest.approx(math.pi * (R_DIE ** 2 - R_CORE ** 2), rel=1e-12)
    lug = read_geometry(LUG, 3, fail)
    # by hand: body 12 x 10 plus two trapezoids (10 + 7) / 2 x 2, minus the hole; ear 4 x 7 + half disc - hole
    body = 12 * 10 + 2 * (10 + 7) / 2 * 2 - math.pi * 2.0 ** 2
    ear = 4 * 7 + math.pi * 3.5 ** 2 / 2 - math.pi * 1.75 ** 2
    assert lug.full_area == pytest.approx(body + 2 * ear, rel=1e-12)
    np.testing.assert_allclose(lug.region_areas(), [0.0, body / 4, ear / 2], rtol=1e-12, atol=1e-12)
    assert lug.area_fraction == pytest.approx(0.25, rel=1e-12)
    assert lug.region_images == ((2, 1, 0), (0, 1, 2))
    two = read_geometry(TWO_REGIONS, 2, fail)
    np.testing.assert_allclose(two.region_areas(), [60 - 8, 8], rtol=1e-12)


def test_mirror_convention():
    # the model keeps the side each normal points away from: here x <= 5 and y <= 3
    g = read_geometry(dict(RECTANGLE, mirror=[{"point": [5, 0], "normal": [1, 0]},
                                              {"point": [1, 3], "normal": [0, 1]}]), 1, fail)
    assert g.area_fraction == pytest.approx(0.25, rel=1e-12)
    assert g.mirrors[1].side([[0.0, 0.0]])[0] < 0 < g.mirrors[1].side([[0.0, 6.0]])[0]
    # x <= 0, y <= 0 and x + y >= 0 leave only the centre of a square
    square = {"outline": {"polygon": [[-1, -1], [1, -1], [1, 1], [-1, 1]]}}
    planes = [{"point": [0, 0], "normal": n} for n in ([1, 0], [0, 1], [-1, -1])]
    with pytest.raises(ValueError, match="^mirror: the planes leave nothing"):
        read_geometry(dict(square, mirror=planes), 1, fail)


def test_path_arcs_and_orientation():
    # a D shape given clockwise, two vertices joined by an arc (the shorter one: no ccw needed)
    d = {"outline": {"path": [[0, 1], {"arc": {"centre": [0, 0]}}, [1, 0]]}}
    g = read_geometry(d, 1, fail)
    assert g.full_area == pytest.approx(math.pi / 4 - 0.5, rel=1e-12)
    assert g.outline.area > 0                      # made counter-clockwise
    # the shorter arc is clockwise; ccw: true takes the long way round: three quarters of the disc
    # plus the triangle
    d["outline"]["path"][1]["arc"]["ccw"] = False
    assert read_geometry(d, 1, fail).full_area == pytest.approx(math.pi / 4 - 0.5, rel=1e-12)
    d["outline"]["path"][1]["arc"]["ccw"] = True
    assert read_geometry(d, 1, fail).full_area == pytest.approx(3 * math.pi / 4 + 0.5, rel=1e-12)
    # an arc item after the last vertex bends the closing edge
    closing = {"outline": {"path": [[1, 0], [1, 1], [-1, 1], [-1, 0], {"arc": {"centre": [0, 0], "ccw": True}}]}}
    assert read_geometry(closing, 1, fail).full_area == pytest.approx(2 + math.pi / 2, rel=1e-12)


BAD = [
    ({"outline": {"polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}}, 1, "outline", "intersects itself"),
    ({"outline": {"polygon": [[0, 0], [1, 0]]}}, 1, "outline.polygon", "at least 3"),
    ({"outline": {"path": [[0, 0], [1, 0]]}}, 1, "outline.path", "at least 3"),
    ({"outline": {"polygon": [[0, 0], [1, 0], [2, 0]]}}, 1, "outline", "zero area"),
    ({"outline": {"polygon": [[0, 0], [1, 0], [1, 0], [0, 1]]}}, 1, "outline.polygon[2]", "repeats"),
    ({"outline": {"polygon": [[0, 0], [1, 0], [0, 1], [0, 0]]}}, 1, "outline.polygon[3]", "closed implicitly"),
    ({"outline": {"polygon": [[0, 0], ["a", 0], [0, 1]]}}, 1, "outline.polygon[1][0]", "number"),
    ({"outline": {"polygon": [[0, 0], [float("nan"), 0], [0, 1]]}}, 1, "outline.polygon[1][0]", "finite"),
    ({"outline": {"polygon": [[0, 0], [1, float("inf")], [0, 1]]}}, 1, "outline.polygon[1][1]", "finite"),
    ({"outline": {"polygon": [[0, 0], [True, 0], [0, 1]]}}, 1, "outline.polygon[1][0]", "number"),
    ({"outline": {"polygon": [[0, 0], [1, 0, 2], [0, 1]]}}, 1, "outline.polygon[1]", "point [x, y]"),
    ({"outline": {"square": 1}}, 1, "outline.square", "unknown key"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 1}, "polygon": [[0, 0], [1, 0], [0, 1]]}}, 1,
     "outline", "exactly one"),
    ({}, 1, "outline", "required"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [0, 0], "radius": -1}}]}, 1, "holes[0].circle.radius",
     "must lie in (0, inf) mm (got -1)"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [20, 0], "radius": 1}}]}, 1, "holes[0]", "outside"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [4.5, 0], "radius": 1}}]}, 1, "holes[0]", "crosses"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [1, 0], "radius": 1}}, {"circle": {"centre": [-0.5, 0], "radius": 1}}]},
     1, "holes[1]", "overlaps"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [1, 0], "radius": 1}}, {"circle": {"centre": [-1, 0], "radius": 1}}]},
     1, "holes[1]", "touches"),
    ({"outline": {"path": [[1, 0], {"arc": {"centre": [0, 0]}}, [0, 1.1], [0, 0]]}}, 1,
     "outline.path[1].arc.centre", "equally far"),
    ({"outline": {"path": [[1, 0], {"arc": {"centre": [0, 0]}}, [-1, 0]]}}, 1, "outline.path[1].arc", "ccw"),
    ({"outline": {"path": [[1, 0], {"arc": {"centre": [0, 0], "ccw": "yes"}}, [0, 1], [0, 0]]}}, 1,
     "outline.path[1].arc.ccw", "true or false"),
    ({"outline": {"path": [{"arc": {"centre": [0, 0]}}, [1, 0], [0, 1], [0, 0]]}}, 1, "outline.path[0]",
     "starts with a vertex"),
    (RECTANGLE, 2, "regions", "required"),
    (dict(RECTANGLE, regions=[RECTANGLE["outline"]]), 2, "regions", "one loop per column"),
    (dict(RECTANGLE, regions=[{"polygon": [[0, 0], [6, 0], [6, 6], [0, 6]]},
                              {"polygon": [[5, 0], [10, 0], [10, 6], [5, 6]]}]), 2, "regions[1]", "overlaps"),
    (dict(RECTANGLE, regions=[{"polygon": [[0, 0], [4, 0], [4, 6], [0, 6]]},
                              {"polygon": [[5, 0], [10, 0], [10, 6], [5, 6]]}]), 2, "regions", "gap"),
    (dict(RECTANGLE, regions=[{"polygon": [[0, 0], [5, 0], [5, 6], [0, 6]]},
                              {"polygon": [[5, 0], [11, 0], [11, 6], [5, 6]]}]), 2, "regions[1]", "sticks out"),
    ({"outline": {"polygon": [[0, 0], [10, 0], [10, 6], [0, 6]]},
      "holes": [{"circle": {"centre": [5, 3], "radius": 1}}],
      "regions": [{"polygon": [[0, 0], [5, 0], [5, 6], [0, 6]]}, {"polygon": [[5, 0], [10, 0], [10, 6], [5, 6]]}]},
     2, "regions[0]", "partly covers holes[0]"),
    (dict(RECTANGLE, mirror=[{"point": [4, 0], "normal": [1, 0]}]), 1, "mirror[0]", "not a symmetry plane"),
    (dict(RECTANGLE, mirror=[{"point": [5, 3], "normal": [1, 1]}]), 1, "mirror[0]", "not a symmetry plane"),
    (dict(RECTANGLE, mirror=[{"point": [5, 0], "normal": [0, 0]}]), 1, "mirror[0].normal", "non-zero"),
    (dict(RECTANGLE, mirror=[{"point": [5, 0], "normal": [1, 0]}, {"point": [5, 2], "normal": [-1, 0]}]), 1,
     "mirror[1]", "lies on the plane of mirror[0]"),
    ({"outline": {"circle": {"centre": [0, 0], "radius": 5}},
      "holes": [{"circle": {"centre": [2, 0], "radius": 1}}],
      "mirror": [{"point": [0, 0], "normal": [1, 0]}]}, 1, "mirror[0]", "holes[0] is no hole"),
    (dict(TWO_REGIONS, regions=[TWO_REGIONS["regions"][0], {"polygon": [[2, 2], [7, 2], [7, 4], [2, 4]]}],
          mirror=[{"point": [5, 0], "normal": [1, 0]}]), 2, "mirror[0]", "regions[1] is no region"),
]


@pytest.mark.parametrize("data, n_columns, key, words", BAD)
def test_bad_geometry_names_the_key(data, n_columns, key, words):
    with pytest.raises(ValueError) as err:
        read_geometry(data, n_columns, fail)
    msg = str(err.value)
    assert msg.startswith(f"{key}: "), msg
    assert words in msg, msg


# ---------------------------------------------------------------------------
# the mesh
# ---------------------------------------------------------------------------
def test_rectangle_prism(rectangle):
    g, m = rectangle
    assert m.elements.shape[1] == 8 and m.elements.dtype == np.int64
    assert (scaled_jacobians(m.nodes, m.elements) > 0).all()
    layers = divisions(5.0, 0.5)
    assert m.z_levels.size == layers + 1
    assert m.n_elements == m.plane_quads.shape[0] * layers
    assert m.n_nodes == m.plane_nodes.shape[0] * (layers + 1)
    assert np.unique(m.elements).size == m.n_nodes
    vol = tet_volume(m.nodes, m.elements)
    assert (vol > 0).all()
    assert vol.sum() == pytest.approx(60.0 * 5.0, rel=1e-9)
    assert m.area_fraction == 1.0 and 0.3 < m.min_scaled_jacobian <= 1.0
    np.testing.assert_array_equal(m.node_sets["punch_lower_0"], np.flatnonzero(m.nodes[:, 2] == 0.0))
    np.testing.assert_array_equal(m.node_sets["punch_upper_0"], np.flatnonzero(m.nodes[:, 2] == 5.0))
    # the four corner columns of nodes have two die entries each (one per edge), with the edge normals
    corner = np.flatnonzero((m.nodes[:, 0] == 10.0) & (m.nodes[:, 1] == 6.0))
    assert corner.size == layers + 1
    for n in corner:
        e = m.walls.select("die")
        normals = m.walls.normal[e][m.walls.node[e] == n]
        assert sorted(map(tuple, normals)) == [(0.0, 1.0), (1.0, 0.0)]
    # interior die nodes: one entry
    edge = np.flatnonzero((m.nodes[:, 1] == 0.0) & (m.nodes[:, 0] > 0.0) & (m.nodes[:, 0] < 10.0))
    e = m.walls.select("die")
    counts = np.bincount(m.walls.node[e], minlength=m.n_nodes)
    assert (counts[edge] == 1).all()
    assert counts[m.node_sets["die"]].min() == 1
    assert m.node_sets["core_rod"].size == 0


def test_collinear_vertex_gives_one_entry():
    # (5, 0) splits the bottom edge into two collinear edges: one wall entry per node there
    g = read_geometry({"outline": {"polygon": [[0, 0], [5, 0], [10, 0], [10, 6], [0, 6]]}}, 1, fail)
    m = build_prism_mesh(g, [col(0.0, 2.0)], 1.0, 10_000)
    at = np.flatnonzero((m.nodes[:, 0] == 5.0) & (m.nodes[:, 1] == 0.0))
    assert at.size == divisions(2.0, 1.0) + 1
    for n in at:
        sel = m.walls.node == n
        assert sel.sum() == 1
        np.testing.assert_array_equal(m.walls.normal[sel][0], [0.0, -1.0])


def test_determinism(rectangle, lug):
    for data, n, cols in ((RECTANGLE, 1, [col(0.0, 5.0)]), (LUG, 3, LUG_COLUMNS)):
        g = read_geometry(data, n, fail)
        a = build_prism_mesh(g, cols, 0.5, 100_000)
        b = rectangle[1] if n == 1 else lug[1]
        for name in ("nodes", "elements", "element_column", "plane_nodes", "plane_quads"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
        assert a.node_sets.keys() == b.node_sets.keys()
        for k in a.node_sets:
            assert a.node_sets[k].tobytes() == b.node_sets[k].tobytes()
        for name in ("node", "normal", "curve"):
            assert getattr(a.walls, name).tobytes() == getattr(b.walls, name).tobytes()
        assert list(a.walls.kind) == list(b.walls.kind) and list(a.walls.moves_with) == list(b.walls.moves_with)
        assert a.min_scaled_jacobian == b.min_scaled_jacobian


def test_ring_wedge(wedge):
    g, m = wedge
    x, y, z = m.nodes.T
    r = np.hypot(x, y)
    assert m.elements.shape[1] == 8
    assert (scaled_jacobians(m.nodes, m.elements) > 0).all()
    layers = divisions(31.0, 0.5)
    assert m.n_elements == m.plane_quads.shape[0] * layers
    assert m.n_nodes == m.plane_nodes.shape[0] * (layers + 1)
    assert m.area_fraction == pytest.approx(THETA / (2 * math.pi), rel=1e-12)
    die, core = m.node_sets["die"], m.node_sets["core_rod"]
    np.testing.assert_allclose(r[die], R_DIE, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r[core], R_CORE, rtol=0, atol=1e-12)
    # every node at r = R is a die node; angles within the wedge
    assert set(np.flatnonzero(np.abs(r - R_DIE) < 1e-9)) == set(die)
    ang = np.arctan2(y, x)
    assert ang.min() > -1e-15 and ang.max() < THETA + 1e-15
    # walls: radial normals, out of the powder (into the die: +radial; into the core rod: -radial)
    w = m.walls
    for kind, sign in (("die", 1.0), ("core_rod", -1.0)):
        e = w.select(kind)
        radial = m.nodes[w.node[e], :2] / r[w.node[e], None]
        np.testing.assert_allclose(w.normal[e], sign * radial, rtol=0, atol=1e-12)
        assert set(w.node[e]) == set(m.node_sets[kind])
    # mirror planes: nodes on them, normals the plane normals (out of the model)
    for i, normal in enumerate(([0.0, -1.0], [-math.sin(THETA), math.cos(THETA)])):
        s = m.node_sets[f"mirror_{i}"]
        np.testing.assert_allclose(m.nodes[s, :2] @ np.array(normal), 0.0, rtol=0, atol=1e-12)
        e = w.select("mirror")
        e = e[np.isin(w.node[e], s)]
        assert set(w.node[e]) == set(s)
        mine = e[np.abs(m.nodes[w.node[e], :2] @ np.array(normal)) < 1e-9]
        np.testing.assert_allclose(w.normal[mine], np.tile(normal, (mine.size, 1)), rtol=0, atol=1e-15)
    # corners: a die node on a mirror plane has one die and one mirror entry
    corner = np.flatnonzero((np.abs(r - R_DIE) < 1e-9) & (np.abs(y) < 1e-12))
    assert corner.size == layers + 1
    for n in corner:
        kinds = sorted(w.kind[w.node == n])
        assert kinds == ["die", "mirror"]
    assert len(w.select("side")) == 0
    assert set(w.moves_with) == {""}


def test_ring_wedge_volume(wedge):
    """Nodes on the arcs: the straight-edged quads lose the circular segments beyond the chords, so
    the volume is the polygonal area of the boundary nodes times the height (to round-off), which
    is the sector's area less each die chord's segment and plus each core-rod chord's."""
    g, m = wedge
    vol = tet_volume(m.nodes, m.elements)
    assert (vol > 0).all()
    base = m.nodes[:, 2] == 0.0
    r = np.hypot(m.nodes[:, 0], m.nodes[:, 1])

    def chord_loss(radius):
        on = base & (np.abs(r - radius) < 1e-9)
        phi = np.sort(np.arctan2(m.nodes[on, 1], m.nodes[on, 0]))
        d = np.diff(phi)
        return np.sum(radius ** 2 / 2 * (d - np.sin(d)))

    polygon_area = g.region_areas()[0] - chord_loss(R_DIE) + chord_loss(R_CORE)
    assert vol.sum() == pytest.approx(polygon_area * 31.0, rel=1e-12)
    # the chords' error is small: ~ (size / R)^2 / 6 of the area
    assert vol.sum() == pytest.approx(g.region_areas()[0] * 31.0, rel=2e-3)


def test_two_region_side_faces(two_regions):
    g, m = two_regions
    x, y, z = m.nodes.T
    assert (scaled_jacobians(m.nodes, m.elements) > 0).all()
    vol = tet_volume(m.nodes, m.elements)
    for k, expected in enumerate((52.0 * 10.0, 8.0 * 6.0)):
        assert vol[m.element_column == k].sum() == pytest.approx(expected, rel=1e-9)
    inside = (x >= 3 - 1e-12) & (x <= 7 + 1e-12) & (y >= 2 - 1e-12) & (y <= 4 + 1e-12)
    on_square = inside & ~((x > 3 + 1e-12) & (x < 7 - 1e-12) & (y > 2 + 1e-12) & (y < 4 - 1e-12))
    sets = m.node_sets
    # punch faces on the right z, over the right region (closure)
    np.testing.assert_array_equal(sets["punch_lower_0"], np.flatnonzero((z == 0.0) & (~inside | on_square)))
    np.testing.assert_array_equal(sets["punch_upper_0"], np.flatnonzero((z == 10.0) & (~inside | on_square)))
    np.testing.assert_array_equal(sets["punch_lower_1"], np.flatnonzero((z == 2.0) & inside))
    np.testing.assert_array_equal(sets["punch_upper_1"], np.flatnonzero((z == 8.0) & inside))
    # 2-D rule: the frame reaches below the square's lower face and above its upper face, so the
    # frame's powder lies against the sides of punches lower_1 (z 0..2) and upper_1 (z 8..10)
    w = m.walls
    side = w.select("side")
    assert set(w.moves_with[side]) == {"lower_1", "upper_1"}
    for moves, z0, z1 in (("lower_1", 0.0, 2.0), ("upper_1", 8.0, 10.0)):
        e = w.select("side", moves)
        expected = np.flatnonzero(on_square & (z >= z0 - 1e-12) & (z <= z1 + 1e-12))
        assert set(w.node[e]) == set(expected)
        np.testing.assert_array_equal(sets[f"side_1_{moves.split('_')[0]}"], expected)
        # the normal points out of the frame's powder into the square (the punch)
        px, py = m.nodes[w.node[e], 0], m.nodes[w.node[e], 1]
        nx, ny = w.normal[e].T
        for edge_x, n_x in ((3.0, 1.0), (7.0, -1.0)):
            sel = (px == edge_x) & (py > 2) & (py < 4)
            assert sel.any()
            np.testing.assert_array_equal(nx[sel], n_x)
            np.testing.assert_array_equal(ny[sel], 0.0)
        for edge_y, n_y in ((2.0, 1.0), (4.0, -1.0)):
            sel = (py == edge_y) & (px > 3) & (px < 7)
            np.testing.assert_array_equal(ny[sel], n_y)
        # a corner of the square has one entry per side of the punch
        c = np.flatnonzero((x == 3.0) & (y == 2.0) & (z == z0))
        assert sorted(map(tuple, w.normal[e][w.node[e] == c[0]])) == [(0.0, 1.0), (1.0, 0.0)]
    # the square's own nodes at its fill levels are shared (conforming), none duplicated
    assert np.unique(np.round(m.nodes, 12), axis=0).shape[0] == m.n_nodes


def test_two_region_reversed_levels():
    """The square goes deeper than the frame: its powder lies against the frame's punch sides,
    normals out of the square."""
    g = read_geometry(TWO_REGIONS, 2, fail)
    m = build_prism_mesh(g, [col(1.0, 9.0), col(0.0, 10.0)], 0.5, 100_000)
    w = m.walls
    side = w.select("side")
    assert set(w.moves_with[side]) == {"lower_0", "upper_0"}
    for moves, z0, z1 in (("lower_0", 0.0, 1.0), ("upper_0", 9.0, 10.0)):
        e = w.select("side", moves)
        z = m.nodes[w.node[e], 2]
        assert z.min() == z0 and z.max() == z1
        px = m.nodes[w.node[e], 0]
        sel = (px == 3.0) & (m.nodes[w.node[e], 1] > 2) & (m.nodes[w.node[e], 1] < 4)
        np.testing.assert_array_equal(w.normal[e][sel], np.tile([-1.0, 0.0], (sel.sum(), 1)))
    # the frame's nodes exist only from z = 1 to 9
    frame_only = (m.nodes[:, 0] < 2.9)
    assert m.nodes[frame_only, 2].min() == 1.0 and m.nodes[frame_only, 2].max() == 9.0


@pytest.mark.parametrize("which", ["two_regions", "lug", "wedge"])
def test_no_free_surface(which, request):
    """Every boundary face is on a punch face of its column or on a wall whose entries at its four
    nodes point out of it."""
    g, m = request.getfixturevalue(which)
    faces, _ = boundary_faces(m.elements)
    w = m.walls
    by_node = {}
    for i in range(len(w)):
        by_node.setdefault(int(w.node[i]), []).append((w.kind[i], w.moves_with[i], w.normal[i]))
    cols = LUG_COLUMNS if which == "lug" else ([col(0.0, 10.0), col(2.0, 8.0)] if which == "two_regions"
                                                else [col(0.0, 31.0)])
    for e, nodes in faces:
        p = m.nodes[list(nodes)]
        k = int(m.element_column[e])
        if np.ptp(p[:, 2]) == 0.0:
            face = "lower" if p[0, 2] == cols[k].fill_lo else "upper"
            assert p[0, 2] == (cols[k].fill_lo if face == "lower" else cols[k].fill_hi)
            assert np.isin(nodes, m.node_sets[f"punch_{face}_{k}"]).all()
            continue
        centre = m.nodes[m.elements[e]].mean(axis=0)
        n = np.cross(p[1] - p[0], p[3] - p[0])[:2]
        n /= np.linalg.norm(n)
        if n @ (p.mean(axis=0) - centre)[:2] < 0:
            n = -n
        walls_here = [{(kd, mv) for kd, mv, nn in by_node.get(int(q), []) if nn @ n > 0.99} for q in nodes]
        assert set.intersection(*walls_here), (which, p)


def test_lug(lug):
    g, m = lug
    assert m.min_scaled_jacobian > 0.3
    assert (scaled_jacobians(m.nodes, m.elements) > 0).all()
    assert m.area_fraction == pytest.approx(0.25)
    # the left ear lies beyond the plane x = 0: no elements, empty punch sets
    assert not (m.element_column == 0).any()
    assert m.node_sets["punch_lower_0"].size == 0 and m.node_sets["punch_upper_0"].size == 0
    vol = tet_volume(m.nodes, m.elements)
    heights = [c.fill_hi - c.fill_lo for c in LUG_COLUMNS]
    for k in (1, 2):
        # the straight-edged quads lose at most a few per mille of the area at the arcs
        assert vol[m.element_column == k].sum() == pytest.approx(g.region_areas()[k] * heights[k], rel=5e-3)
    x, y = m.nodes[:, 0], m.nodes[:, 1]
    assert x.min() == 0.0 and y.min() == 0.0
    np.testing.assert_array_equal(x[m.node_sets["mirror_0"]], 0.0)
    np.testing.assert_array_equal(y[m.node_sets["mirror_1"]], 0.0)
    # hole nodes on their circles, the ear's arc nodes on the arc
    core = m.node_sets["core_rod"]
    rc = np.minimum(np.abs(np.hypot(x[core], y[core]) - 2.0), np.abs(np.hypot(x[core] - 12, y[core]) - 1.75))
    assert rc.max() < 1e-12
    # where a hole meets a mirror plane: a core_rod and a mirror entry
    n = np.flatnonzero((x == 13.75) & (y == 0.0))
    assert n.size > 0 and all(sorted(m.walls.kind[m.walls.node == i]) == ["core_rod", "mirror"] for i in n)
    # the body is taller than the ears: side faces of the ear's punches at x = 8
    side = m.walls.select("side")
    assert set(m.walls.moves_with[side]) == {"lower_2", "upper_2"}
    assert (m.nodes[m.walls.node[side], 0] == 8.0).all()
    np.testing.assert_array_equal(m.walls.normal[side], np.tile([1.0, 0.0], (side.size, 1)))


def test_write_vtu(two_regions, tmp_path):
    g, m = two_regions
    path = tmp_path / "part.vtu"
    write_prism_mesh(m, path, cell_data={"volume": tet_volume(m.nodes, m.elements)})
    back = meshio.read(path)
    assert back.points.shape == (m.n_nodes, 3)
    assert back.cells[0].type == "hexahedron" and back.cells[0].data.shape == (m.n_elements, 8)
    np.testing.assert_array_equal(back.cell_data["column"][0], m.element_column)
    bits = back.point_data["node_set"]
    b = sorted(m.node_sets).index("die")
    np.testing.assert_array_equal(np.flatnonzero(bits & (1 << b)), m.node_sets["die"])


def test_max_elements_refused_before_meshing():
    g = read_geometry(RECTANGLE, 1, fail)
    with pytest.raises(ValueError, match=r"^mesh\.size = 0\.001 mm gives about"):
        build_prism_mesh(g, [col(0.0, 5.0)], 0.001, 200_000)      # a size typed in m, not mm
    # the exact count from the 2-D mesh times the layers
    with pytest.raises(ValueError, match=r"^mesh\.size = 0\.5 mm gives \d+ elements"):
        build_prism_mesh(g, [col(0.0, 5.0)], 0.5, 1000)
    with pytest.raises(ValueError, match=r"^regions: "):
        build_prism_mesh(g, [col(0.0, 5.0), col(0.0, 5.0)], 0.5, 1000)



def test_size_too_coarse_for_the_section_is_a_case_error():
    """At 3 mm a face of the lug's section gets an odd number of boundary edges, which gmsh's
    full-quad recombination cannot pair ("1D mesh cannot be divided by 2"): an error naming
    mesh.size, not gmsh's bare Exception; 2 mm meshes."""
    g = read_geometry(LUG, 3, fail)
    assert build_prism_mesh(g, LUG_COLUMNS, 2.0, 100_000).n_elements > 0
    with pytest.raises(ValueError, match=r"^key 'mesh\.size': 3 mm is too coarse for gmsh .*1D mesh cannot be "
                                         r"divided by 2.*give a smaller size"):
        build_prism_mesh(g, LUG_COLUMNS, 3.0, 100_000)


def test_grading_z():
    g = read_geometry(RECTANGLE, 1, fail)
    m = build_prism_mesh(g, [col(0.0, 5.0)], 1.0, 10_000, grading_z=3.0)
    z = m.z_levels
    assert z[0] == 0.0 and z[-1] == 5.0 and (np.diff(z) > 0).all()
    dz = np.diff(z)
    assert dz[0] < dz[len(dz) // 2] and dz[-1] < dz[len(dz) // 2]     # finer at the punch faces
    assert (scaled_jacobians(m.nodes, m.elements) > 0).all()


def test_structured_wedge_has_the_axisymmetric_radii():
    """mesh.structured: a ring wedge's quads are a transfinite grid with divisions(width, size)
    radial elements, so its nodes on the mirror planes sit at the axisymmetric mesh's radii."""
    import math

    from solver.fe.case import load_case
    from solver.fe.mesh import build_mesh

    t = math.radians(5.0)
    common = {"material": "config/ring-material.yaml", "friction": {"die": 0.1, "punch": "tied"}}
    wedge = load_case({"geometry": "prismatic", "outline": {"circle": {"centre": [0, 0], "radius": 11.2}},
                       "holes": [{"circle": {"centre": [0, 0], "radius": 7.35}}],
                       "mirror": [{"point": [0, 0], "normal": [0, -1]},
                                  {"point": [0, 0], "normal": [-math.sin(t), math.cos(t)]}],
                       "columns": [{"fill": [0.0, 31.0], "final": [7.75, 23.25]}],
                       "mesh": {"size": 0.49, "structured": True}, **common})
    axi = load_case({"columns": [{"r": [7.35, 11.2], "fill": [0.0, 31.0], "final": [7.75, 23.25]}],
                     "core_rod": True, "mesh": {"size": 0.49}, **common})
    m3, m2 = build_mesh(wedge), build_mesh(axi)
    on_plane = np.abs(m3.nodes[:, 1]) < 1e-12
    r3 = np.unique(np.round(m3.nodes[on_plane, 0], 9))
    r2 = np.unique(np.round(m2.nodes[:, 0], 9))
    assert np.allclose(r3, r2, atol=1e-9)
    assert m3.n_elements == 2 * m2.n_elements             # two elements through the 5 degrees
    assert load_case(wedge.to_dict()).structured


def test_regions_a_mirror_maps_onto_each_other_must_press_alike():
    """The lug's ears are mirror images: the model keeps one, so the other's column must move the
    same (a different one was silently ignored and its forces reported as copies of the kept one's)."""
    from solver.fe.case import CaseError, load_case

    columns = [{"fill": [2.0, 16.0], "final": [4.0, 12.0]}, {"fill": [0.0, 20.0], "final": [4.0, 14.0]},
               {"fill": [2.0, 16.0], "final": [4.0, 12.0]}]
    case = {"geometry": "prismatic", "material": "config/ring-material.yaml", **LUG, "columns": columns,
            "friction": {"die": 0.1, "punch": "tied"}, "mesh": {"size": 1.5}}
    assert load_case(case).columns[0] == load_case(case).columns[2]
    columns[2] = {"fill": [2.0, 16.0], "final": [5.0, 12.0]}
    with pytest.raises(CaseError) as exc:
        load_case(case)
    msg = str(exc.value)
    assert "columns[2]" in msg and "mirror[0] maps region 0 onto region 2" in msg, msg
    assert "'final': [4.0, 12.0]" in msg and "'final': [5.0, 12.0]" in msg, msg
