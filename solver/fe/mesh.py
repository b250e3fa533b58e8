"""Structured 4-node quadrilateral meshes of a case's axisymmetric (r, z) section.

``build_mesh(case) -> Mesh``.  The section is a tensor grid: radially, each
column is split into ``ceil(width / size)`` elements; axially, the levels of
all punch faces at fill cut z into segments, each split into ``ceil(height /
size)`` elements, shared by every column that spans it.  So neighbouring
columns share their interface nodes wherever their z ranges overlap, and a
node lies exactly at every punch-face level and interface radius.

Grading (``MeshSpec.grading_r``, ``grading_z`` = g) maps the uniform
parameter s in [0, 1] of a band to ``s - c sin(2 pi s) / (2 pi)`` with
``c = (g - 1)/(g + 1)``: element size ratio middle/ends -> g, smaller at the
walls, punch faces and corners; g = 1 is uniform.

Nodes are numbered along the shorter direction of the grid first (small
bandwidth), elements in the same order; both are deterministic.

``write_mesh`` writes VTU or XDMF (by extension) through meshio for ParaView.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic_io import atomic_output
from .case import Case, divisions, fill_levels


@dataclass(frozen=True)
class SideFace:
    """Exposed part of the interface between neighbouring columns: powder against the
    side face of a neighbouring punch, a rigid wall at radius ``r`` that moves in z
    with punch ``punch`` (e.g. 'lower_1').  ``tool_outside``: the punch occupies
    r > ``r`` (the wall holds the powder in like the die); False: r < ``r`` (like
    the core rod).  ``z_range``: the face's extent at fill, mm.  ``nodes``:
    node indices, both ends included (the ends lie on punch faces too)."""

    name: str
    punch: str
    r: float
    z_range: tuple[float, float]
    tool_outside: bool
    nodes: np.ndarray


@dataclass(frozen=True)
class Mesh:
    """A Q4 mesh of the section in the fill configuration.

    nodes: (n_nodes, 2) float64, [r, z] in mm.
    elements: (n_el, 4) int64 node indices, counter-clockwise in the (r, z) plane
        (r to the right, z up), corner 0 at the smallest (r, z).
    element_column: (n_el,) int64, the case column each element belongs to.
    node_sets: name -> sorted int64 node indices: 'die' (r = outermost radius),
        'core_rod' (r = innermost radius, when the case has one) or 'axis' (r = 0),
        'punch_lower_<k>' / 'punch_upper_<k>' (column k's punch faces, both corners
        included, so a node at an interface of flush faces is in both columns' sets),
        'side_<k>_<lower|upper>' (powder against the side of column k's punch; see
        :class:`SideFace`, one set may hold faces at both radii of the punch).
    side_faces: the side faces one by one, inner interface first.
    """

    nodes: np.ndarray
    elements: np.ndarray
    element_column: np.ndarray
    node_sets: dict
    side_faces: tuple

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]


def graded(a: float, b: float, n: int, grading: float) -> np.ndarray:
    """n + 1 node positions from a to b (exact end values), refined toward both ends."""
    s = np.arange(n + 1) / n
    c = (grading - 1.0) / (grading + 1.0)
    x = a + (b - a) * (s - c * np.sin(2.0 * math.pi * s) / (2.0 * math.pi))
    x[0], x[-1] = a, b
    return x


def _grid_index(levels, z):
    return min(range(len(levels)), key=lambda i: abs(levels[i] - z))


def build_mesh(case: Case) -> Mesh:
    """The structured mesh of ``case`` in its fill configuration (see the module docstring); for a
    prismatic case (``geometry: prismatic``) the hexahedral mesh of :mod:`solver.fe3d.mesh`."""
    if getattr(case, "geometry", None) is not None:
        from ..fe3d.mesh import build_prism_mesh
        from .case import CaseError
        try:
            return build_prism_mesh(case.geometry, case.columns, case.mesh.size, case.mesh.max_elements,
                                    structured=case.structured)
        except ValueError as exc:
            raise CaseError(f"{case.source}: {exc}") from None
    spec = case.mesh
    # radial grid: each column's band, the interface node shared
    r_parts, col_i = [], []
    for c in case.columns:
        x = graded(c.r0, c.r1, divisions(c.r1 - c.r0, spec.size), spec.grading_r)
        col_i.append(max(0, sum(len(p) for p in r_parts) - 1))
        r_parts.append(x if not r_parts else x[1:])
    r_grid = np.concatenate(r_parts)
    col_i.append(len(r_grid) - 1)               # col_i[k]..col_i[k+1]: column k's radial node indices
    # axial grid: segments between punch-face levels
    levels = fill_levels(case.columns)
    z_parts, level_j = [np.array([levels[0]])], [0]
    for a, b in zip(levels, levels[1:]):
        z_parts.append(graded(a, b, divisions(b - a, spec.size), spec.grading_z)[1:])
        level_j.append(level_j[-1] + len(z_parts[-1]))
    z_grid = np.concatenate(z_parts)
    j_lo = [level_j[_grid_index(levels, c.fill_lo)] for c in case.columns]
    j_hi = [level_j[_grid_index(levels, c.fill_hi)] for c in case.columns]

    # which grid cells exist: cell (i, j) spans r_grid[i..i+1], z_grid[j..j+1]
    ni, nj = len(r_grid), len(z_grid)
    cell_col = np.full((ni - 1, nj - 1), -1, dtype=np.int64)
    for k in range(len(case.columns)):
        cell_col[col_i[k]:col_i[k + 1], j_lo[k]:j_hi[k]] = k
    used = np.zeros((ni, nj), dtype=bool)
    ci, cj = np.nonzero(cell_col >= 0)
    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
        used[ci + di, cj + dj] = True
    # number along the shorter grid direction first (the sparse solve's bandwidth)
    order = "F" if ni <= nj else "C"          # F: r index fastest
    flat_used = used.ravel(order=order)
    ids = np.full(flat_used.size, -1, dtype=np.int64)
    ids[flat_used] = np.arange(np.count_nonzero(flat_used))
    node_id = ids.reshape((ni, nj), order=order)
    ii, jj = np.nonzero(node_id >= 0)
    nodes = np.empty((np.count_nonzero(flat_used), 2))
    nodes[node_id[ii, jj], 0] = r_grid[ii]
    nodes[node_id[ii, jj], 1] = z_grid[jj]

    cells = np.argwhere(cell_col >= 0)
    cells = cells[np.lexsort((cells[:, 0], cells[:, 1]) if order == "F" else (cells[:, 1], cells[:, 0]))]
    ci, cj = cells[:, 0], cells[:, 1]
    elements = np.stack([node_id[ci, cj], node_id[ci + 1, cj], node_id[ci + 1, cj + 1], node_id[ci, cj + 1]],
                        axis=1)
    element_column = cell_col[ci, cj]

    def line(i0, i1, j0, j1):
        ids = node_id[i0:i1 + 1, j0:j1 + 1].ravel()
        return np.unique(ids[ids >= 0])

    sets = {"die": line(ni - 1, ni - 1, 0, nj - 1),
            ("core_rod" if case.core_rod else "axis"): line(0, 0, 0, nj - 1)}
    for k in range(len(case.columns)):
        sets[f"punch_lower_{k}"] = line(col_i[k], col_i[k + 1], j_lo[k], j_lo[k])
        sets[f"punch_upper_{k}"] = line(col_i[k], col_i[k + 1], j_hi[k], j_hi[k])
    sides = []
    for k in range(1, len(case.columns)):
        i = col_i[k]
        for face, ja, jb, lower in (("lower", j_lo[k - 1], j_lo[k], True), ("upper", j_hi[k - 1], j_hi[k], False)):
            if ja == jb:
                continue                               # flush faces: no exposed interface
            # the column whose face reaches further out (lower face lower, upper face higher) has
            # powder against the other column's punch side
            outer_punch_column = k if (jb > ja) == lower else k - 1
            j0, j1 = min(ja, jb), max(ja, jb)
            name = f"side_{outer_punch_column}_{face}"
            sides.append(SideFace(name, f"{face}_{outer_punch_column}", float(r_grid[i]),
                                  (float(z_grid[j0]), float(z_grid[j1])), outer_punch_column == k,
                                  line(i, i, j0, j1)))
    for s in sides:
        sets[s.name] = np.union1d(sets.get(s.name, np.empty(0, np.int64)), s.nodes)
    return Mesh(nodes, elements, element_column, sets, tuple(sides))


# ---------------------------------------------------------------------------
# geometry of axisymmetric quads
# ---------------------------------------------------------------------------
def element_area(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(n_el,) area of each quad in the (r, z) plane, mm2 (shoelace; > 0 when counter-clockwise)."""
    r, z = nodes[elements, 0], nodes[elements, 1]
    return 0.5 * np.sum(r * np.roll(z, -1, axis=1) - np.roll(r, -1, axis=1) * z, axis=1)


def element_volume(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(n_el,) volume swept by each quad through 360 degrees, mm3.

    Pappus: V = 2 pi A r_c with r_c the area centroid's radius; exact for
    straight-edged quads (polygon first moment A r_c = sum_i (r_i + r_{i+1}) x_i / 6,
    x_i = r_i z_{i+1} - r_{i+1} z_i).
    """
    r, z = nodes[elements, 0], nodes[elements, 1]
    r1, z1 = np.roll(r, -1, axis=1), np.roll(z, -1, axis=1)
    moment = np.sum((r + r1) * (r * z1 - r1 * z), axis=1) / 6.0   # = A r_c
    return 2.0 * math.pi * moment


def element_centre(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(n_el, 2) isoparametric centre (xi = eta = 0, the mean of the corners), [r, z] mm."""
    return nodes[elements].mean(axis=1)


# ---------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------
def write_cells(points: np.ndarray, elements: np.ndarray, path, point_data=None, cell_data=None):
    """Write quads through meshio, format by extension (.vtu, .xdmf), atomically.

    points (n, 2) [r, z] mm (written as x = r, y = z, 0); point_data name -> (n, ...) arrays;
    cell_data name -> (n_el, ...) arrays.  XDMF is written with inline XML data (one file);
    meshio's XDMF writer needs h5py even then.
    """
    import meshio

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".vtu", ".xdmf"):
        raise ValueError(f"{path}: mesh output must end in .vtu or .xdmf")
    if ext == ".xdmf":
        try:
            import h5py  # noqa: F401
        except ModuleNotFoundError:
            raise ValueError(f"{path}: writing XDMF needs the h5py package (not installed); "
                             f"write .vtu instead") from None
    pts = np.zeros((points.shape[0], 3))
    pts[:, :2] = points
    mesh = meshio.Mesh(pts, [("quad", np.asarray(elements, dtype=np.int64))],
                       point_data={k: np.asarray(v) for k, v in (point_data or {}).items()},
                       cell_data={k: [np.asarray(v)] for k, v in (cell_data or {}).items()})
    kwargs = {"data_format": "XML"} if ext == ".xdmf" else {}
    with atomic_output(path) as tmp:
        meshio.write(tmp, mesh, file_format=ext[1:], **kwargs)


def write_mesh(mesh: Mesh, path, point_data=None, cell_data=None, points=None):
    """Write ``mesh`` (fill configuration, or ``points`` (n_nodes, 2) if given) to VTU/XDMF.

    Adds cell data ``column`` and, unless given, point data ``node_set`` (bit k set
    for the k-th name of ``sorted(mesh.node_sets)``) so the tooling contacts can be seen.
    """
    cells = {"column": mesh.element_column}
    cells.update(cell_data or {})
    pdata = dict(point_data or {})
    if "node_set" not in pdata:
        bits = np.zeros(mesh.n_nodes, dtype=np.int64)
        for b, name in enumerate(sorted(mesh.node_sets)):
            bits[mesh.node_sets[name]] |= 1 << b
        pdata["node_set"] = bits
    write_cells(mesh.nodes if points is None else points, mesh.elements, path, pdata, cells)
