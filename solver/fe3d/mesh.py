"""Hexahedral meshes of prismatic die-compacted parts.

``build_prism_mesh(geometry, columns, size, max_elements) -> PrismMesh``:

1. a 2-D all-quad mesh of the modelled domain (outline minus holes, cut by the
   mirror planes, fragmented along every region boundary so that it conforms
   to them) by gmsh (OpenCASCADE kernel, Frontal-Delaunay for quads with
   full-quad recombination, target size ``size``; one thread, fixed random
   factor and seed, gmsh initialised and finalised per call, nothing written:
   the same input gives bit-identical arrays).  Every gmsh curve is matched to
   the exact curve it lies on (an outline / hole / region edge or arc, a mirror
   plane), and every node on it is put onto that curve (a corner onto the
   intersection of its two curves, a given vertex at its given coordinates),
   so nodes on arcs lie on them to round-off and wall normals come from the
   exact geometry (arc: radial; line: the edge normal), not from the mesh;
2. the extrusion: the punch-face levels at fill cut z into segments, each
   split into ``divisions(height, size)`` layers (as the axisymmetric mesh
   does); the quads of region k become hexahedra between column k's fill_lo
   and fill_hi; columns share their nodes wherever their z ranges overlap;
3. hexahedra in VTK_HEXAHEDRON order (0-3 the bottom face counter-clockwise
   seen from +z, 4-7 above them);
4. nodes numbered level by level, plane node by plane node (both in the 2-D
   reverse Cuthill-McKee order) or by 3-D reverse Cuthill-McKee, whichever has
   the smallest envelope (tall parts: levels; flat parts: plane nodes; measured
   in ``docs/prismatic-parts.md``), elements by their lowest node;
5. walls (:class:`WallNodes`): a die, core-rod or mirror curve bounding region k
   lists its nodes at the levels of column k (both ends included); the
   interface of regions a and b lists, as in the axisymmetric mesh, the powder
   of the column reaching below (above) the other's lower (upper) punch face
   against the side of that punch, from its own face level to the punch's,
   with the interface's normal out of that powder.

A mesh with more elements than ``max_elements`` is refused (ValueError naming
``mesh.size``) before the 3-D arrays are built, and so is one with a
non-positive jacobian.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from ..atomic_io import atomic_output
from ..fe.case import MAX_ELEMENTS, divisions, fill_levels
from ..fe.mesh import graded
from .geometry import NORMAL_TOL, PrismGeometry, Segment

#: the kinds of wall entries, in the order WallNodes lists them at one node
WALL_KINDS = ("die", "core_rod", "side", "mirror")
#: a size whose rough estimate (area / size^2 x layers) exceeds max_elements by this factor is
#: refused before gmsh runs (the exact count is checked on the 2-D mesh)
ESTIMATE_FACTOR = 4.0
#: gmsh curves lie on their exact curve within this, relative to the outline's diagonal
MATCH_TOL = 1.0e-6
#: gmsh is one global state: one mesh at a time per process
_GMSH_LOCK = threading.Lock()


# ---------------------------------------------------------------------------
# the interface
# ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WallNodes:
    """The nodes lying against a wall, one entry per (node, wall) pair.

    ``node`` (m,) int64; ``kind`` (m,) str: 'die', 'core_rod', 'side' (the side of a
    neighbouring column's punch), 'mirror'; ``normal`` (m, 2) unit in-plane vector
    pointing out of the powder (into the die, core rod or punch; out of the
    modelled domain at a mirror plane); ``moves_with`` (m,) str: for 'side' the
    punch ('lower_<k>', 'upper_<k>'), '' otherwise; ``curve`` (m,) int64: index
    into ``curve_names`` (the case key of the exact curve, e.g. 'outline.path[4]',
    'holes[0].circle', 'mirror[1]', 'regions[0]|regions[2]').  A node at a corner
    between walls appears once per wall; walls that meet with the same normal
    (collinear edges, a tangent arc) give one entry.  Sorted by node, then kind.
    """

    node: np.ndarray
    kind: np.ndarray
    normal: np.ndarray
    moves_with: np.ndarray
    curve: np.ndarray
    curve_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.node.shape[0])

    def select(self, kind: str | None = None, moves_with: str | None = None) -> np.ndarray:
        """Indices of the entries of ``kind`` (and punch ``moves_with``)."""
        mask = np.ones(len(self), dtype=bool)
        if kind is not None:
            mask &= self.kind == kind
        if moves_with is not None:
            mask &= self.moves_with == moves_with
        return np.flatnonzero(mask)


@dataclass(frozen=True, eq=False)
class PrismMesh:
    """A hexahedral mesh of a prismatic part in the fill configuration.

    nodes: (n_nodes, 3) float64 [x, y, z] mm.
    elements: (n_el, 8) int64, VTK_HEXAHEDRON order (positive jacobian).
    element_column: (n_el,) int64, the column (= region) of each element.
    node_sets: name -> sorted int64 node indices: 'punch_lower_<k>', 'punch_upper_<k>'
        (region k's closure at column k's fill_lo / fill_hi; empty for a region the
        mirror planes leave out), 'die', 'core_rod' (empty without holes),
        'mirror_<i>', 'side_<k>_<lower|upper>' (powder against the side of column k's
        punch, as the axisymmetric mesh names them).
    walls: the wall entries (:class:`WallNodes`).
    min_scaled_jacobian: over the hexahedra, at their 8 corners.
    area_fraction: modelled area over the whole part's (scale forces and volumes by 1 / it).
    plane_nodes (n2, 2), plane_quads (nq, 4) counter-clockwise, plane_region (nq,): the 2-D
        mesh; node_plane (n_nodes,) its node under each node, node_level (n_nodes,) the index
        of the node's z in z_levels (the z grid).
    numbering: the node numbering chosen ('rcm', 'layers' or 'columns': the smallest envelope).
    """

    nodes: np.ndarray
    elements: np.ndarray
    element_column: np.ndarray
    node_sets: dict
    walls: WallNodes
    min_scaled_jacobian: float
    area_fraction: float
    plane_nodes: np.ndarray = field(repr=False, default=None)
    plane_quads: np.ndarray = field(repr=False, default=None)
    plane_region: np.ndarray = field(repr=False, default=None)
    node_plane: np.ndarray = field(repr=False, default=None)
    node_level: np.ndarray = field(repr=False, default=None)
    z_levels: np.ndarray = field(repr=False, default=None)
    numbering: str = ""

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]

    def write(self, path, cell_data=None, point_data=None, points=None):
        write_prism_mesh(self, path, cell_data=cell_data, point_data=point_data, points=points)


# ---------------------------------------------------------------------------
# exact curves the gmsh curves lie on
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Carrier:
    """An exact curve: a segment (line or arc) of a loop, or a mirror plane (infinite line)."""

    kind: str              # 'die', 'core_rod', 'mirror', 'region'
    label: str
    index: int             # mirror index for 'mirror'
    segment: Segment | None = None
    point: tuple = None    # mirror: a point and the unit direction (left normal = the plane normal)
    direction: tuple = None

    @property
    def is_circle(self) -> bool:
        return self.segment is not None and self.segment.is_arc

    def line(self):
        """(a, d): a point and the unit direction of a straight carrier."""
        if self.segment is None:
            return np.asarray(self.point, float), np.asarray(self.direction, float)
        a, b = np.asarray(self.segment.start, float), np.asarray(self.segment.end, float)
        return a, (b - a) / np.linalg.norm(b - a)

    def distance(self, pts) -> np.ndarray:
        if self.segment is not None:
            return self.segment.distance(pts)
        a, d = self.line()
        rel = np.atleast_2d(pts) - a
        return np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])

    def project(self, p) -> np.ndarray:
        p = np.asarray(p, float)
        if self.is_circle:
            c = np.asarray(self.segment.centre, float)
            v = p - c
            return c + self.segment.radius * v / np.linalg.norm(v)
        a, d = self.line()
        return a + ((p - a) @ d) * d

    def normal(self, p) -> np.ndarray:
        """Unit normal at p (circle: radial outward; line: the left normal of its direction)."""
        if self.is_circle:
            v = np.asarray(p, float) - np.asarray(self.segment.centre, float)
            return v / np.linalg.norm(v)
        _, d = self.line()
        return np.array([-d[1], d[0]])

    def tangent(self, p) -> np.ndarray:
        n = self.normal(p)
        return np.array([n[1], -n[0]])


def _carriers(geometry: PrismGeometry) -> list[_Carrier]:
    """Candidate exact curves, in the order a gmsh curve is attributed to them."""
    out = [_Carrier("die", s.key, 0, s) for s in geometry.outline.segments]
    for h in geometry.holes:
        out += [_Carrier("core_rod", s.key, 0, s) for s in h.segments]
    for i, m in enumerate(geometry.mirrors):
        out.append(_Carrier("mirror", m.key, i, None, m.point, (m.normal[1], -m.normal[0])))
    for r in geometry.regions:
        out += [_Carrier("region", s.key, 0, s) for s in r.segments]
    return out


def _intersection(c1: _Carrier, c2: _Carrier, near) -> np.ndarray | None:
    """The intersection of two carriers nearest to ``near`` (None if they do not meet)."""
    near = np.asarray(near, float)
    if c1.is_circle and not c2.is_circle:
        c1, c2 = c2, c1
    if not c1.is_circle and not c2.is_circle:
        a1, d1 = c1.line()
        a2, d2 = c2.line()
        den = d1[0] * d2[1] - d1[1] * d2[0]
        if den == 0.0:
            return None
        r = a2 - a1
        s = (r[0] * d2[1] - r[1] * d2[0]) / den
        return a1 + s * d1
    if not c1.is_circle:                        # line c1, circle c2
        a, d = c1.line()
        c, rad = np.asarray(c2.segment.centre, float), c2.segment.radius
        w = a - c
        b = w @ d
        disc = b * b - (w @ w - rad * rad)
        if disc < 0.0:
            return None
        s0 = (near - a) @ d
        roots = (-b - math.sqrt(disc), -b + math.sqrt(disc))
        s = min(roots, key=lambda t: abs(t - s0))
        return a + s * d
    ca, ra = np.asarray(c1.segment.centre, float), c1.segment.radius
    cb, rb = np.asarray(c2.segment.centre, float), c2.segment.radius
    dv = cb - ca
    dist = float(np.linalg.norm(dv))
    if dist == 0.0:
        return None
    x = (dist * dist + ra * ra - rb * rb) / (2.0 * dist)
    h2 = ra * ra - x * x
    if h2 < 0.0:
        return None
    e = dv / dist
    base = ca + x * e
    perp = np.array([-e[1], e[0]]) * math.sqrt(h2)
    return min((base + perp, base - perp), key=lambda q: float(np.linalg.norm(q - near)))


# ---------------------------------------------------------------------------
# the 2-D mesh (gmsh)
# ---------------------------------------------------------------------------
@dataclass
class _PlaneMesh:
    nodes: np.ndarray                   # (n2, 2)
    quads: np.ndarray                   # (nq, 4) counter-clockwise
    quad_region: np.ndarray             # (nq,)
    curves: list                        # of _Curve
    recombination: str = ""


@dataclass
class _Curve:
    carrier: _Carrier
    kind: str                            # 'die', 'core_rod', 'mirror', 'interface', 'inner'
    regions: tuple                       # adjacent regions (1 for a wall, 2 for an interface)
    nodes: np.ndarray                    # plane node indices on the curve, ends included
    edges: np.ndarray                    # (m, 2) its mesh edges
    label: str = ""
    signs: dict = field(default_factory=dict)   # region -> +-1: the carrier normal's sign out of it


def _gmsh():
    try:
        import gmsh
    except (ImportError, OSError) as exc:           # pragma: no cover - a dependency of the package
        raise ImportError("the prismatic mesh needs the gmsh package (a dependency in pyproject.toml), whose "
                          "library loads the X11/OpenGL client libraries (Debian: libglu1-mesa libgl1 libxrender1 "
                          "libxcursor1 libxfixes3 libxext6 libxft2 libfontconfig1 libxinerama1 libx11-6 libgomp1, "
                          f"as .ci/run installs them); importing it failed: {exc}") from exc
    return gmsh


def _add_loop(occ, loop) -> int:
    """An OCC plane surface bounded by ``loop`` (lines and 3-point circle arcs)."""
    pts = [occ.addPoint(s.start[0], s.start[1], 0.0) for s in loop.segments]
    curves = []
    n = len(pts)
    for i, s in enumerate(loop.segments):
        a, b = pts[i], pts[(i + 1) % n]
        if s.is_arc:
            mid = s.point(0.5)[0]
            m = occ.addPoint(mid[0], mid[1], 0.0)
            curves.append(occ.addCircleArc(a, m, b, center=False))
            occ.remove([(0, m)])
        else:
            curves.append(occ.addLine(a, b))
    return occ.addPlaneSurface([occ.addCurveLoop(curves)])


def _add_outside(occ, geometry: PrismGeometry, m) -> int:
    """A large rectangle covering the side of mirror ``m`` that the model leaves out."""
    verts = geometry.outline.vertices
    big = 10.0 * geometry.scale + float(np.max(np.abs(verts))) + abs(m.point[0]) + abs(m.point[1])
    q, n = np.asarray(m.point), np.asarray(m.normal)
    t = np.array([-n[1], n[0]])
    corners = [q - big * t, q + big * t, q + big * t + 2 * big * n, q - big * t + 2 * big * n]
    pts = [occ.addPoint(p[0], p[1], 0.0) for p in corners]
    lines = [occ.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)]
    return occ.addPlaneSurface([occ.addCurveLoop(lines)])


def _plane_mesh(geometry: PrismGeometry, size: float, structured: bool = False) -> _PlaneMesh:
    gmsh = _gmsh()
    with _GMSH_LOCK:
        if gmsh.isInitialized():
            raise RuntimeError("gmsh is already initialised in this process; the prismatic mesher "
                               "initialises and finalises it itself")
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            return _plane_mesh_in_session(gmsh, geometry, size, structured)
        finally:
            gmsh.finalize()


def _set_transfinite(gmsh, size: float):
    """Structured (transfinite) quads on every four-sided face: each curve gets
    ``divisions(length, size)`` elements, as an axisymmetric band does, opposite curves of a face
    the larger of their counts (repeated until every face agrees)."""
    curves = [t for _, t in gmsh.model.getEntities(1)]
    count = {c: divisions(gmsh.model.occ.getMass(1, c), size) for c in curves}
    faces = []
    for _, f in gmsh.model.getEntities(2):
        bound = [abs(t) for _, t in gmsh.model.getBoundary([(2, f)], oriented=True, recursive=False)]
        if len(bound) != 4:
            raise ValueError(f"mesh.structured: a face of the modelled domain has {len(bound)} sides; "
                             "structured meshes need four-sided faces (e.g. a wedge of a ring)")
        faces.append((f, bound))
    changed = True
    while changed:
        changed = False
        for _, (a, b, c, d) in faces:
            for u, v in ((a, c), (b, d)):
                n = max(count[u], count[v])
                if count[u] != n or count[v] != n:
                    count[u] = count[v] = n
                    changed = True
    for c in curves:
        gmsh.model.mesh.setTransfiniteCurve(c, count[c] + 1)
    for f, _ in faces:
        gmsh.model.mesh.setTransfiniteSurface(f)
        gmsh.model.mesh.setRecombine(2, f)


def _set_options(gmsh, size: float, subdivide: bool):
    opt = gmsh.option.setNumber
    for name, value in (("General.Terminal", 0), ("General.Verbosity", 0), ("General.NumThreads", 1),
                        ("Mesh.MaxNumThreads1D", 1), ("Mesh.MaxNumThreads2D", 1),
                        ("Geometry.OCCParallel", 0),
                        ("Mesh.Algorithm", 8), ("Mesh.RecombineAll", 1),
                        ("Mesh.RecombinationAlgorithm", 2),
                        ("Mesh.SubdivisionAlgorithm", 1 if subdivide else 0),
                        ("Mesh.Smoothing", 5),
                        ("Mesh.MeshSizeMin", 0.0), ("Mesh.MeshSizeMax", 2.0 * size if subdivide else size),
                        ("Mesh.MeshSizeFactor", 1.0), ("Mesh.MeshSizeFromPoints", 0),
                        ("Mesh.MeshSizeFromCurvature", 0), ("Mesh.MeshSizeExtendFromBoundary", 1),
                        ("Mesh.RandomFactor", 1e-9), ("Mesh.RandomSeed", 1)):
        opt(name, value)


def _plane_mesh_in_session(gmsh, geometry: PrismGeometry, size: float, structured: bool = False) -> _PlaneMesh:
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("prism")
    occ = gmsh.model.occ
    regions = [_add_loop(occ, r) for r in geometry.regions]
    holes = [_add_loop(occ, h) for h in geometry.holes]
    outside = [_add_outside(occ, geometry, m) for m in geometry.mirrors]
    inputs = regions + holes + outside
    if len(inputs) > 1:
        _, out_map = occ.fragment([(2, t) for t in inputs], [])
    else:                                  # nothing to fragment (gmsh returns nothing for one surface)
        out_map = [[(2, inputs[0])]]
    member: dict[int, set] = {}
    for i, dimtags in enumerate(out_map):
        for dim, tag in dimtags:
            if dim == 2:
                member.setdefault(tag, set()).add(i)
    loop_area = [abs(r.area) for r in geometry.regions]
    surface_region = {}
    drop = []
    for tag in sorted(member):
        ins = member[tag]
        regs = [i for i in ins if i < len(regions)]
        if not regs or any(i >= len(regions) for i in ins):
            drop.append((2, tag))
            continue
        surface_region[tag] = min(regs, key=lambda k: (loop_area[k], k))    # the innermost region
    if drop:
        occ.remove(drop, recursive=True)
    occ.synchronize()
    if not surface_region:
        raise ValueError("mirror: the planes leave nothing of the part to mesh")

    for subdivide in (False, True):
        _set_options(gmsh, size, subdivide)
        gmsh.model.mesh.clear()
        if structured:
            _set_transfinite(gmsh, size)
        try:
            gmsh.model.mesh.generate(2)
        except Exception as exc:       # gmsh raises a bare Exception with its last error message
            # the full-quad recombination needs an even number of boundary edges per face, which a
            # size coarse against the part's curves can miss ("1D mesh cannot be divided by 2");
            # the subdivision pass has no such condition
            if subdivide:
                raise ValueError(f"key 'mesh.size': {size:g} mm is too coarse for gmsh to mesh the section's "
                                 f"curves with quadrilaterals (gmsh: {exc}); give a smaller size, about the length "
                                 "of the section's shortest edges or less") from None
            continue
        if not any(t == 2 for s in surface_region for t in gmsh.model.mesh.getElements(2, s)[0]):
            break
    else:                                              # pragma: no cover - subdivision gives quads only
        raise ValueError(f"mesh.size = {size:g} mm: gmsh left triangles in the quad mesh; try another size")

    tags, xyz, _ = gmsh.model.mesh.getNodes()
    order = np.argsort(tags)
    tags = tags[order]
    xy = xyz.reshape(-1, 3)[order, :2].copy()

    def index(t):
        return np.searchsorted(tags, np.asarray(t, dtype=tags.dtype))

    quads, quad_region = [], []
    for s in sorted(surface_region):
        types, _, enodes = gmsh.model.mesh.getElements(2, s)
        for ty, en in zip(types, enodes):
            if ty != 3:
                raise ValueError(f"mesh.size = {size:g} mm: gmsh made elements of type {ty} (not quads)")
            q = index(en).reshape(-1, 4)
            quads.append(q)
            quad_region.append(np.full(q.shape[0], surface_region[s], dtype=np.int64))
    quads = np.concatenate(quads).astype(np.int64)
    quad_region = np.concatenate(quad_region)

    carriers = _carriers(geometry)
    tol = MATCH_TOL * geometry.scale
    curves = []
    curve_of_tag = {}
    for _, c in gmsh.model.getEntities(1):
        up, _down = gmsh.model.getAdjacencies(1, c)
        adjacent = sorted({surface_region[s] for s in up if s in surface_region})
        n_up = sum(1 for s in up if s in surface_region)
        if n_up == 0:
            continue
        lo, hi = gmsh.model.getParametrizationBounds(1, c)
        ts = np.linspace(lo[0], hi[0], 7)
        pts = np.asarray(gmsh.model.getValue(1, c, ts)).reshape(-1, 3)[:, :2]
        ctype = gmsh.model.getType(1, c)
        match = None
        for car in carriers:
            if car.is_circle != (ctype == "Circle"):
                continue
            if np.max(car.distance(pts)) <= tol:
                match = car
                break
        if match is None:
            raise RuntimeError(f"prism mesh: gmsh curve {c} ({ctype} through {pts[0]}..{pts[-1]}) lies on "
                               "no curve of the geometry")
        if match.kind != "region":
            kind = match.kind
            if n_up != 1:
                raise RuntimeError(f"prism mesh: the {kind} curve {match.label} lies inside the domain")
        elif n_up == 1:
            p = pts[len(pts) // 2]
            raise ValueError(f"regions: the mesh has a free boundary near ({p[0]:.6g}, {p[1]:.6g}) "
                             "(the regions leave a gap)")
        else:
            kind = "interface" if len(adjacent) == 2 else "inner"
        _, _, enodes = gmsh.model.mesh.getElements(1, c)
        edges = index(np.concatenate(enodes)).reshape(-1, 2) if len(enodes) else np.zeros((0, 2), np.int64)
        ntags, _, _ = gmsh.model.mesh.getNodes(1, c, includeBoundary=True)
        label = match.label if kind != "interface" else "|".join(f"regions[{k}]" for k in adjacent)
        curve_of_tag[c] = len(curves)
        curves.append(_Curve(match, kind, tuple(adjacent), np.unique(index(ntags)), edges.astype(np.int64), label))

    # snap nodes onto their exact curves; corners onto the intersection of their curves
    given = [s.start for loop in (geometry.outline, *geometry.holes, *geometry.regions) for s in loop.segments]
    given = np.array(given, dtype=float)
    for _, p in gmsh.model.getEntities(0):
        ptags, _, _ = gmsh.model.mesh.getNodes(0, p)
        if len(ptags) == 0:
            continue
        node = int(index(ptags)[0])
        up, _ = gmsh.model.getAdjacencies(0, p)
        cars = [curves[curve_of_tag[c]].carrier for c in up if c in curve_of_tag]
        if not cars:
            continue
        xy[node] = _snap_vertex(xy[node], cars, given, tol)
    _snap_curve_nodes(gmsh, xy, curves, curve_of_tag, index)
    return _PlaneMesh(xy, quads, quad_region, curves, "subdivided" if subdivide else "full-quad")


def _snap_vertex(p, cars, given, tol) -> np.ndarray:
    d = np.linalg.norm(given - p, axis=1)
    i = int(np.argmin(d))
    if d[i] <= tol:
        return given[i].copy()
    best, pair = 1e-3, None
    for a in range(len(cars)):
        for b in range(a + 1, len(cars)):
            ta, tb = cars[a].tangent(p), cars[b].tangent(p)
            s = abs(float(ta[0] * tb[1] - ta[1] * tb[0]))
            if s > best:
                best, pair = s, (cars[a], cars[b])
    if pair is not None:
        q = _intersection(pair[0], pair[1], p)
        if q is not None and np.linalg.norm(q - p) <= tol:
            return q
    return cars[0].project(p)


def _snap_curve_nodes(gmsh, xy, curves, curve_of_tag, index):
    """Nodes inside a curve (not on its end points) onto the curve's exact geometry."""
    for c, i in curve_of_tag.items():
        ntags, _, _ = gmsh.model.mesh.getNodes(1, c, includeBoundary=False)
        if len(ntags) == 0:
            continue
        nodes = index(ntags)
        car = curves[i].carrier
        p = xy[nodes]
        if car.is_circle:
            c = np.asarray(car.segment.centre, float)
            v = p - c
            xy[nodes] = c + car.segment.radius * v / np.linalg.norm(v, axis=1)[:, None]
        else:
            a, d = car.line()
            xy[nodes] = a + ((p - a) @ d)[:, None] * d


# ---------------------------------------------------------------------------
# the 3-D mesh
# ---------------------------------------------------------------------------
#: hexahedron corner -> its three neighbours (right-handed) for the corner jacobians (VTK order)
_HEX_CORNERS = np.array([[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7],
                         [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]])


def scaled_jacobians(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(n_el, 8) scaled jacobian at each corner of each hexahedron: det[e1, e2, e3] / (|e1||e2||e3|)
    with e the edges from the corner to its three neighbours (1 for a cube, <= 0 when inverted)."""
    p = nodes[elements]                                      # (n, 8, 3)
    e = p[:, _HEX_CORNERS, :] - p[:, :, None, :]             # (n, 8, 3 edges, 3)
    det = np.einsum("nci,nci->nc", e[:, :, 0], np.cross(e[:, :, 1], e[:, :, 2]))
    lengths = np.prod(np.linalg.norm(e, axis=3), axis=2)
    return det / lengths


def hexahedron_volumes(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(n_el,) volume of each trilinear hexahedron, mm3 (2 x 2 x 2 Gauss points: exact)."""
    g = 1.0 / math.sqrt(3.0)
    ref = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                    [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)
    p = nodes[elements]
    vol = np.zeros(elements.shape[0])
    for xi in (-g, g):
        for eta in (-g, g):
            for zeta in (-g, g):
                pt = np.array([xi, eta, zeta])
                # dN/dxi (8, 3) of the trilinear shape functions
                f = 1.0 + ref * pt
                dn = np.empty((8, 3))
                dn[:, 0] = ref[:, 0] * f[:, 1] * f[:, 2] / 8.0
                dn[:, 1] = ref[:, 1] * f[:, 0] * f[:, 2] / 8.0
                dn[:, 2] = ref[:, 2] * f[:, 0] * f[:, 1] / 8.0
                jac = np.einsum("nai,aj->nij", p, dn)
                vol += np.linalg.det(jac)
    return vol


def _level_index(levels, z) -> int:
    return min(range(len(levels)), key=lambda i: abs(levels[i] - z))


def _quad_scaled_jacobians(xy, quads) -> np.ndarray:
    p = xy[quads]
    e1 = np.roll(p, -1, axis=1) - p
    e2 = np.roll(p, 1, axis=1) - p
    cross = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    return cross / (np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2))


def _wall_signs(plane: _PlaneMesh):
    """For every wall / interface curve and adjacent region, the sign that turns the carrier's
    normal into the normal pointing out of that region's powder (from the quads' orientation)."""
    xy, quads = plane.nodes, plane.quads
    n2 = xy.shape[0]
    directed = {}
    for i in range(4):
        u, v = quads[:, i], quads[:, (i + 1) % 4]
        for q, key in enumerate((u * n2 + v).tolist()):
            directed[key] = q
    for cv in plane.curves:
        if cv.kind == "inner":
            continue
        votes = {}
        for a, b in cv.edges.tolist():
            mid = 0.5 * (xy[a] + xy[b])
            nc = cv.carrier.normal(mid)
            for u, v in ((a, b), (b, a)):
                q = directed.get(u * n2 + v)
                if q is None:
                    continue
                d = xy[v] - xy[u]
                out = np.array([d[1], -d[0]])            # right of u -> v: out of the quad
                votes.setdefault(int(plane.quad_region[q]), []).append(1 if out @ nc > 0 else -1)
        for r, v in votes.items():
            if min(v) != max(v):
                raise RuntimeError(f"prism mesh: inconsistent orientation along {cv.label}")
            cv.signs[r] = v[0]
        if set(cv.signs) != set(cv.regions):
            raise RuntimeError(f"prism mesh: curve {cv.label} is not bounded by the quads of {cv.regions}")


def build_prism_mesh(geometry: PrismGeometry, columns, size: float, max_elements: int = MAX_ELEMENTS,
                     *, grading_z: float = 1.0, structured: bool = False) -> PrismMesh:
    """The hexahedral mesh of a prismatic part at fill (see the module docstring).

    ``columns``: one object per region with ``fill_lo``, ``fill_hi`` (z of the lower / upper
    punch face at fill, mm), in region order; ``size``: target element size (mm);
    ``max_elements``: a mesh with more hexahedra is refused (ValueError naming mesh.size) before
    the 3-D arrays are built; ``grading_z``: as ``mesh.grading.z`` of the axisymmetric mesh.
    """
    columns = tuple(columns)
    if len(columns) != geometry.n_regions:
        raise ValueError(f"regions: the geometry has {geometry.n_regions} regions for {len(columns)} columns")
    size = float(size)
    if not (math.isfinite(size) and size > 0.0):
        raise ValueError(f"mesh.size must be a number > 0 mm (got {size!r})")
    n_reg = geometry.n_regions

    # z grid: every punch-face level at fill, each segment in divisions(height, size) layers
    levels = fill_levels(columns)
    z_parts, level_j = [np.array([levels[0]])], [0]
    for a, b in zip(levels, levels[1:]):
        z_parts.append(graded(a, b, divisions(b - a, size), grading_z)[1:])
        level_j.append(level_j[-1] + len(z_parts[-1]))
    z_grid = np.concatenate(z_parts)
    nz = z_grid.size
    j_lo = np.array([level_j[_level_index(levels, c.fill_lo)] for c in columns], dtype=np.int64)
    j_hi = np.array([level_j[_level_index(levels, c.fill_hi)] for c in columns], dtype=np.int64)
    layers = j_hi - j_lo
    estimate = float(np.sum(geometry.region_areas() / size ** 2 * layers))
    if estimate > ESTIMATE_FACTOR * max_elements:
        raise ValueError(f"mesh.size = {size:g} mm gives about {estimate:.3g} elements, more than "
                         f"mesh.max_elements = {max_elements} (is the size in mm? raise max_elements if meant)")

    plane = _plane_mesh(geometry, size, structured)
    nq_region = np.bincount(plane.quad_region, minlength=n_reg)
    n_el = int(np.sum(nq_region * layers))
    if n_el > max_elements:
        raise ValueError(f"mesh.size = {size:g} mm gives {n_el} elements ({plane.quads.shape[0]} quads in the "
                         f"section), more than mesh.max_elements = {max_elements} (raise max_elements if meant)")

    # compact the plane nodes to those of quads, orient the quads counter-clockwise
    used2 = np.unique(plane.quads)
    remap = np.full(plane.nodes.shape[0], -1, dtype=np.int64)
    remap[used2] = np.arange(used2.size)
    xy = plane.nodes[used2]
    quads = remap[plane.quads]
    p = xy[quads]
    area = 0.5 * np.sum(p[..., 0] * np.roll(p[..., 1], -1, 1) - np.roll(p[..., 0], -1, 1) * p[..., 1], axis=1)
    quads[area < 0] = quads[area < 0][:, [0, 3, 2, 1]]
    for cv in plane.curves:
        cv.nodes = remap[cv.nodes]
        cv.edges = remap[cv.edges]
        if (cv.nodes < 0).any() or (cv.edges < 0).any():
            raise RuntimeError(f"prism mesh: curve {cv.label} has nodes outside the quads")
    plane = _PlaneMesh(xy, quads, plane.quad_region, plane.curves, plane.recombination)
    sj2 = _quad_scaled_jacobians(xy, quads)
    if not sj2.min() > 0.0:
        q = int(np.argmin(sj2.min(axis=1)))
        c = xy[quads[q]].mean(axis=0)
        raise ValueError(f"mesh.size = {size:g} mm: the section's quad mesh has an element with a non-positive "
                         f"jacobian near ({c[0]:.6g}, {c[1]:.6g}) (scaled jacobian {sj2.min():.3g}); try another "
                         "mesh.size")
    _wall_signs(plane)
    n2 = xy.shape[0]

    # which (plane node, level) nodes exist
    used = np.zeros((n2, nz), dtype=bool)
    for k in range(n_reg):
        qn = np.unique(quads[plane.quad_region == k])
        used[qn, j_lo[k]:j_hi[k] + 1] = True
    new_of, node_plane, node_level, numbering = _numbering(used, quads, plane.quad_region, j_lo, j_hi)
    n3 = node_plane.size
    nodes = np.empty((n3, 3))
    nodes[:, :2] = xy[node_plane]
    nodes[:, 2] = z_grid[node_level]

    # hexahedra, bottom face then top face, ordered by their lowest node
    hexes, cols = [], []
    for k in range(n_reg):
        qk = quads[plane.quad_region == k]
        for j in range(j_lo[k], j_hi[k]):
            hexes.append(np.concatenate([new_of[qk, j], new_of[qk, j + 1]], axis=1))
            cols.append(np.full(qk.shape[0], k, dtype=np.int64))
    elements = np.concatenate(hexes).astype(np.int64) if hexes else np.zeros((0, 8), np.int64)
    element_column = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    order = np.lexsort((np.arange(elements.shape[0]), elements.max(axis=1), elements.min(axis=1)))
    elements, element_column = elements[order], element_column[order]
    sj = scaled_jacobians(nodes, elements)
    min_sj = float(sj.min())
    if not min_sj > 0.0:
        raise ValueError(f"mesh.size = {size:g} mm: a hexahedron has a non-positive jacobian "
                         f"(scaled {min_sj:.3g}); try another mesh.size")

    walls, wall_sets = _walls(plane, new_of, used, j_lo, j_hi)
    sets = {}
    for k in range(n_reg):
        qn = np.unique(quads[plane.quad_region == k])
        sets[f"punch_lower_{k}"] = np.unique(new_of[qn, j_lo[k]]) if qn.size else np.zeros(0, np.int64)
        sets[f"punch_upper_{k}"] = np.unique(new_of[qn, j_hi[k]]) if qn.size else np.zeros(0, np.int64)
    for name, plane_nodes in (("die", _curve_nodes(plane, "die")), ("core_rod", _curve_nodes(plane, "core_rod"))):
        sets[name] = _all_levels(new_of, plane_nodes)
    for i in range(len(geometry.mirrors)):
        sets[f"mirror_{i}"] = _all_levels(new_of, _curve_nodes(plane, "mirror", i))
    sets.update(wall_sets)
    sets = {k: np.asarray(v, dtype=np.int64) for k, v in sets.items()}
    return PrismMesh(nodes, elements, element_column, sets, walls, min_sj, geometry.area_fraction,
                     xy, quads, plane.quad_region, node_plane, node_level, z_grid, numbering)


def _curve_nodes(plane: _PlaneMesh, kind: str, mirror: int | None = None) -> np.ndarray:
    parts = [cv.nodes for cv in plane.curves
             if cv.kind == kind and (mirror is None or cv.carrier.index == mirror)]
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)


def _all_levels(new_of: np.ndarray, plane_nodes: np.ndarray) -> np.ndarray:
    ids = new_of[plane_nodes].ravel()
    return np.unique(ids[ids >= 0])


#: the node numberings build_prism_mesh chooses from (the one with the smallest envelope)
NUMBERINGS = ("rcm", "layers", "columns")


def envelope(elements: np.ndarray, n_nodes: int) -> int:
    """Sum over nodes i of i - (lowest node sharing an element with i): the profile of the
    node graph, which bounds the fill of a factorisation in natural order (SuperLU's L + U
    measured at about 17 x this for 3 dof per node, in docs/prismatic-parts.md)."""
    lo = np.arange(n_nodes)
    np.minimum.at(lo, elements.ravel(), np.repeat(elements.min(axis=1), elements.shape[1]))
    return int(np.sum(np.arange(n_nodes) - lo))


def _numbering(used, quads, quad_region, j_lo, j_hi, method: str = "auto"):
    """Node numbers: ``new_of`` (n2, nz) -> node index or -1, per node its plane node and level,
    and the numbering's name.

    'rcm': reverse Cuthill-McKee over the 3-D node graph; 'layers': level by level, each
    level in the 2-D RCM order (best for tall parts); 'columns': plane node by plane node in
    the 2-D RCM order, each one's levels consecutively (best for flat parts); 'auto': the
    one of these with the smallest envelope (ties in that order).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n2, nz = used.shape
    pp, jj = np.nonzero(used)                              # plane-node-major
    n3 = pp.size
    first = np.full((n2, nz), -1, dtype=np.int64)
    first[pp, jj] = np.arange(n3)
    hexes = []
    for k in range(j_lo.size):
        qk = quads[quad_region == k]
        for j in range(j_lo[k], j_hi[k]):
            hexes.append(np.concatenate([first[qk, j], first[qk, j + 1]], axis=1))
    el = np.concatenate(hexes)

    def perm_of(name):                                     # perm[new] = old
        if name == "rcm":
            rows = np.repeat(el, 8, axis=1).ravel()
            cols = np.tile(el, (1, 8)).ravel()
            g = sp.csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n3, n3))
            return reverse_cuthill_mckee(g, symmetric_mode=True).astype(np.int64)
        rows = np.repeat(quads, 4, axis=1).ravel()
        cols = np.tile(quads, (1, 4)).ravel()
        g2 = sp.csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n2, n2))
        rank2 = np.empty(n2, dtype=np.int64)
        rank2[reverse_cuthill_mckee(g2, symmetric_mode=True)] = np.arange(n2)
        if name == "columns":
            return np.lexsort((jj, rank2[pp]))
        if name == "layers":
            return np.lexsort((rank2[pp], jj))
        raise ValueError(f"unknown numbering {name!r}")

    best = None
    for name in (NUMBERINGS if method == "auto" else (method,)):
        perm = perm_of(name)
        new = np.empty(n3, dtype=np.int64)
        new[perm] = np.arange(n3)
        env = envelope(new[el], n3) if method == "auto" else 0
        if best is None or env < best[0]:
            best = (env, name, perm, new)
    _, name, perm, new = best
    new_of = np.full((n2, nz), -1, dtype=np.int64)
    new_of[pp, jj] = new
    return new_of, pp[perm], jj[perm], name


def _walls(plane: _PlaneMesh, new_of, used, j_lo, j_hi):
    """The wall entries (node, wall) and the side node sets."""
    xy = plane.nodes
    curve_names = []
    # 2-D entries grouped by (plane node, kind, moves_with): [normal, curve, set of levels]
    groups: dict[tuple, list] = {}

    def add(p, kind, normal, moves, curve, levels):
        if not len(levels):
            return
        entries = groups.setdefault((int(p), kind, moves), [])
        for e in entries:
            if np.max(np.abs(e[0] - normal)) <= NORMAL_TOL:
                e[1] = min(e[1], curve)
                e[2].update(levels)
                return
        entries.append([normal, curve, set(levels)])

    for cv in plane.curves:
        if cv.kind == "inner":
            continue
        ci = len(curve_names)
        curve_names.append(cv.label)
        if cv.kind in ("die", "core_rod", "mirror"):
            (r,) = cv.regions
            s = cv.signs[r]
            levels = range(int(j_lo[r]), int(j_hi[r]) + 1)
            for p in cv.nodes.tolist():
                add(p, cv.kind, s * cv.carrier.normal(xy[p]), "", ci, levels)
            continue
        a, b = cv.regions                         # interface: powder of a against b's punch and back
        for powder, punch in ((a, b), (b, a)):
            s = cv.signs[powder]
            spans = []
            if j_lo[powder] < j_lo[punch]:        # powder reaches below the punch's lower face
                spans.append((f"lower_{punch}", int(j_lo[powder]), int(min(j_lo[punch], j_hi[powder]))))
            if j_hi[powder] > j_hi[punch]:        # ... above its upper face
                spans.append((f"upper_{punch}", int(max(j_hi[punch], j_lo[powder])), int(j_hi[powder])))
            for moves, j0, j1 in spans:
                for p in cv.nodes.tolist():
                    add(p, "side", s * cv.carrier.normal(xy[p]), moves, ci, range(j0, j1 + 1))

    node, kind, normal, moves_with, curve = [], [], [], [], []
    for (p, k, moves), entries in groups.items():
        for nrm, ci, levels in entries:
            lv = np.array(sorted(levels), dtype=np.int64)
            ids = new_of[p, lv]
            if (ids < 0).any():
                raise RuntimeError("prism mesh: a wall entry at a level without a node")
            node.append(ids)
            m = ids.size
            kind += [k] * m
            moves_with += [moves] * m
            normal.append(np.repeat(nrm[None, :], m, axis=0))
            curve.append(np.full(m, ci, dtype=np.int64))
    if node:
        node = np.concatenate(node)
        normal = np.concatenate(normal)
        curve = np.concatenate(curve)
    else:
        node, normal, curve = np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, np.int64)
    kind = np.array(kind, dtype=object)
    moves_with = np.array(moves_with, dtype=object)
    rank = np.array([WALL_KINDS.index(k) for k in kind], dtype=np.int64)
    mv = np.array(moves_with, dtype=str) if len(moves_with) else np.zeros(0, str)
    order = np.lexsort((curve, mv, rank, node)) if len(node) else np.zeros(0, np.int64)
    walls = WallNodes(node[order].astype(np.int64), kind[order], normal[order], moves_with[order],
                      curve[order], tuple(curve_names))
    sides = {}
    for moves in sorted(set(walls.moves_with.tolist()) - {""}):
        face, k = moves.split("_")
        sides[f"side_{k}_{face}"] = np.unique(walls.node[walls.moves_with == moves])
    return walls, sides


# ---------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------
def write_prism_mesh(mesh: PrismMesh, path, cell_data=None, point_data=None, points=None):
    """Write the hexahedral mesh (fill configuration, or ``points`` (n_nodes, 3)) to VTU via meshio,
    atomically.  Adds cell data ``column`` and, unless given, point data ``node_set`` (bit b set
    for the b-th name of ``sorted(mesh.node_sets)``, at most 63 sets), as the axisymmetric
    ``write_mesh`` does."""
    from pathlib import Path

    import meshio

    path = Path(path)
    if path.suffix.lower() != ".vtu":
        raise ValueError(f"{path}: the prismatic mesh is written as .vtu")
    cells = {"column": mesh.element_column}
    cells.update(cell_data or {})
    pdata = dict(point_data or {})
    if "node_set" not in pdata:
        names = sorted(mesh.node_sets)
        if len(names) > 63:
            raise ValueError(f"{path}: {len(names)} node sets do not fit the 63 bits of node_set; "
                             "pass point_data={'node_set': ...} yourself")
        bits = np.zeros(mesh.n_nodes, dtype=np.int64)
        for b, name in enumerate(names):
            bits[mesh.node_sets[name]] |= 1 << b
        pdata["node_set"] = bits
    pts = mesh.nodes if points is None else np.asarray(points, dtype=float)
    out = meshio.Mesh(pts, [("hexahedron", np.asarray(mesh.elements, dtype=np.int64))],
                      point_data={k: np.asarray(v) for k, v in pdata.items()},
                      cell_data={k: [np.asarray(v)] for k, v in cells.items()})
    with atomic_output(path) as tmp:
        meshio.write(tmp, out, file_format="vtu")
