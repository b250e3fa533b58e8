"""The density on a vertical section plane of a prismatic part's result, as a 2-D map.

``section(result, point, direction, spacing) -> xarray.Dataset``: the plane
through ``point`` (x, y mm) containing z and the in-plane ``direction``
(unit-normalised).  Its coordinate along the direction is ``s`` (mm, 0 at the
point), and it is cut by the final configuration's hexahedra.  The plane is
sampled on a grid of cells of side ``spacing`` (mm) over the part's extent;
each cell takes the field of the hexahedron containing its centre (inverse
trilinear map), cells whose centre lies in no element are left out.  The
output is a quad "section mesh" in (s, z) with the names of an axisymmetric
result (``node_r`` = s, ``node_z``, ``connectivity``, per-element ``density``
and ``density_pl``, coordinates ``r`` = s and ``z`` of the cell centres), so the
comparison stage (``capfit.compare``) reads it as it reads an axisymmetric
section: photo footprints on the measured section are given in (s, z).

Accuracy: piecewise constant, like the FE field; a cell straddling an
element boundary takes the element of its centre, so the section converges
to the FE field's trace as ``spacing`` shrinks (a quarter of the element size
is the default).
"""
from __future__ import annotations

import numpy as np
import xarray as xr

#: fields the section carries, per cell
FIELDS = ("density", "density_pl", "ev_pl", "p", "q")
#: natural-coordinate tolerance of "inside an element"
INSIDE_TOL = 1e-9


def _shape(xi):
    """Trilinear shape functions (m, 8) and their natural derivatives (m, 8, 3) at xi (m, 3)."""
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)
    a = 1.0 + s[None, :, :] * xi[:, None, :]                   # (m, 8, 3)
    N = 0.125 * a.prod(axis=2)
    dN = np.empty(a.shape)
    for c in range(3):
        others = [k for k in range(3) if k != c]
        dN[:, :, c] = 0.125 * s[None, :, c] * a[:, :, others[0]] * a[:, :, others[1]]
    return N, dN


def locate(nodes, elements, points, candidates=8):
    """Element containing each point (m,), -1 outside; nodes (n, 3), elements (n_el, 8), points (m, 3) mm."""
    from scipy.spatial import cKDTree

    centres = nodes[elements].mean(axis=1)
    k = min(candidates, len(elements))
    _, near = cKDTree(centres).query(points, k=k)
    near = near.reshape(len(points), k)
    out = np.full(len(points), -1, dtype=np.int64)
    todo = np.arange(len(points))
    for j in range(k):
        if not todo.size:
            break
        e = near[todo, j]
        xe = nodes[elements[e]]                                 # (m, 8, 3)
        xi = np.zeros((todo.size, 3))
        for _ in range(12):                                     # Newton on x(xi) = p
            N, dN = _shape(xi)
            r = np.einsum("ma,mac->mc", N, xe) - points[todo]
            J = np.einsum("mac,mad->mcd", xe, dN)
            xi -= np.linalg.solve(J, r[:, :, None])[:, :, 0]
            xi = np.clip(xi, -2.0, 2.0)
        inside = np.all(np.abs(xi) <= 1.0 + INSIDE_TOL, axis=1)
        out[todo[inside]] = e[inside]
        todo = todo[~inside]
    return out


def section(result: xr.Dataset, point, direction, spacing: float | None = None) -> xr.Dataset:
    """The section map of ``result`` (a prismatic result dataset) on the plane described above."""
    if result.attrs.get("geometry") != "prismatic":
        raise ValueError("section: the result is not a prismatic part's (attribute geometry = prismatic)")
    p0 = np.asarray(point, dtype=float).reshape(2)
    d = np.asarray(direction, dtype=float).reshape(2)
    if not np.all(np.isfinite(np.r_[p0, d])) or np.linalg.norm(d) == 0.0:
        raise ValueError(f"section: the plane needs a finite point and a non-zero direction (got {p0}, {d})")
    d = d / np.linalg.norm(d)
    nodes = np.stack([np.asarray(result[f"node_{a}"], float) for a in "xyz"], axis=1)
    elements = np.asarray(result["connectivity"], dtype=np.int64)
    if spacing is None:
        vol = np.asarray(result["volume"], float)
        spacing = 0.25 * float(np.median(vol)) ** (1.0 / 3.0)
    if not spacing > 0:
        raise ValueError(f"section: spacing must be > 0 mm (got {spacing})")
    s_nodes = (nodes[:, :2] - p0) @ d
    normal = np.array([-d[1], d[0]])
    h_nodes = (nodes[:, :2] - p0) @ normal
    # only elements the plane can cut
    el_h = h_nodes[elements]
    cut = (el_h.min(axis=1) <= 0.0) & (el_h.max(axis=1) >= 0.0)
    if not cut.any():
        raise ValueError(f"section: the plane through {p0.tolist()} along {d.tolist()} misses the part")
    s_lo, s_hi = s_nodes[elements[cut]].min(), s_nodes[elements[cut]].max()
    z_lo, z_hi = nodes[elements[cut], 2].min(), nodes[elements[cut], 2].max()
    ns = max(1, int(np.ceil((s_hi - s_lo) / spacing)))
    nz = max(1, int(np.ceil((z_hi - z_lo) / spacing)))
    s_grid = np.linspace(s_lo, s_hi, ns + 1)
    z_grid = np.linspace(z_lo, z_hi, nz + 1)
    sc = 0.5 * (s_grid[1:] + s_grid[:-1])
    zc = 0.5 * (z_grid[1:] + z_grid[:-1])
    S, Z = np.meshgrid(sc, zc, indexing="ij")
    pts = np.column_stack([p0[0] + S.ravel() * d[0], p0[1] + S.ravel() * d[1], Z.ravel()])
    cut_idx = np.flatnonzero(cut)
    owner = locate(nodes, elements[cut_idx], pts)
    keep = owner >= 0
    el = cut_idx[owner[keep]]
    ii, jj = np.unravel_index(np.flatnonzero(keep), S.shape)
    # the kept cells as quads of a node grid (ns + 1) x (nz + 1), nodes numbered i * (nz + 1) + j
    used = np.zeros((ns + 1, nz + 1), dtype=bool)
    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
        used[ii + di, jj + dj] = True
    ids = np.full(used.shape, -1, dtype=np.int64)
    ids[used] = np.arange(int(used.sum()))
    conn = np.stack([ids[ii, jj], ids[ii + 1, jj], ids[ii + 1, jj + 1], ids[ii, jj + 1]], axis=1)
    ui, uj = np.nonzero(used)
    order = np.argsort(ids[ui, uj])
    data = {name: ("element", np.asarray(result[name], float)[el], dict(result[name].attrs))
            for name in FIELDS if name in result}
    data["node_r"] = ("node", s_grid[ui[order]], {"units": "mm", "long_name": "s, along the section's direction"})
    data["node_z"] = ("node", z_grid[uj[order]], {"units": "mm", "long_name": "z"})
    data["connectivity"] = (("element", "corner"), conn, {"units": "1", "long_name": "section cell corners"})
    data["source_element"] = ("element", el, {"units": "1", "long_name": "hexahedron the cell lies in"})
    coords = {"r": ("element", S.ravel()[keep], {"units": "mm", "long_name": "cell centre s"}),
              "z": ("element", Z.ravel()[keep], {"units": "mm", "long_name": "cell centre z"})}
    attrs = {k: v for k, v in result.attrs.items() if k in ("status", "message", "parameters", "configuration")}
    attrs.update({"geometry": "section", "plane_point_mm": p0.tolist(), "plane_direction": d.tolist(),
                  "spacing_mm": float(spacing)})
    return xr.Dataset(data, coords=coords, attrs=attrs)
