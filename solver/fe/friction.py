"""Coulomb friction with elastic slip (ABAQUS/Standard's default), shared by the axisymmetric
tooling (``solver.fe.contact``, a one-dimensional wall tangent) and the prismatic one
(``solver.fe3d.contact``, a two-dimensional tangent plane).

A node in frictional contact does not stick exactly: it may slip elastically by e (k
tangential components) and carries the friction force ``mu N e / gamma`` up to |e| = gamma,
beyond which it slides with ``mu N`` along e.  With ``P = -mu N`` (the tooling's
``sum w f_n``) the node's tangential residual is ``f_t - P q``, q = e / max(|e|, gamma); stick
or slip is the return mapping of the trial e = e_n + slip onto |e| <= gamma at every iterate
(not an active set), and the tangent gains ``-P dq/dslip``: I / gamma sticking,
(I - q q^T) / |e| sliding (zero for k = 1).  gamma is ``friction.elastic_slip`` times the
characteristic contact length, the average edge length of the elements touching the contact
nodes.
"""
from __future__ import annotations

import numpy as np
from numba import njit

#: a trial elastic slip within this relative distance of gamma lies on the slip surface (round-off)
SURFACE_TOL = 1.0e-9


def elastic_slip_return(e, P, gamma):
    """Return mapping of the trial elastic slips e (m, k) mm of nodes with friction capacity P (m,)
    (P = -mu N < 0: in compression, carrying friction) onto |e| <= gamma (mm, > 0).

    Returns (q (m, k): the friction direction times its fraction of mu N, |q| <= 1, 0 where P >= 0;
    on (m,) bool: the nodes carrying friction; block (m, k, k): ``-P dq/de``, the tangent's
    addition on each node's tangential dofs)."""
    e = np.asarray(e, dtype=float)
    en = np.sqrt((e * e).sum(axis=1))
    on = P < 0.0
    # on the slip surface (|e| = gamma: a node that slid in the last increment, at its first iterate)
    # takes the sliding branch, whose tangent has no stiffness along the slip (a node that goes on
    # sliding is not held back at its first iterate as a sticking one would be)
    sliding = on & (en >= gamma * (1.0 - SURFACE_TOL))
    q = np.where(on[:, None], e / gamma, 0.0)
    q[sliding] = e[sliding] / en[sliding, None]
    k = e.shape[1]
    block = np.zeros((e.shape[0], k, k))
    block[on] = -(P[on] / gamma)[:, None, None] * np.eye(k)[None]
    qs = q[sliding]
    block[sliding] = -(P[sliding] / en[sliding])[:, None, None] * (np.eye(k)[None] - qs[:, :, None] * qs[:, None, :])
    return q, on, block


def slip_state(q, on):
    """The stick/slip state of each node from the return mapping's q (m, k) and on (m,): 0 carries
    no friction, 1 sticks (|q| < 1), 2 slides (k = 1: forwards; 3 backwards), as int8 (m,).
    Newton iterates between which any node's state changed are severe-discontinuity iterations
    (``solver.fe.solve``), as stick/slip changes are for ABAQUS/Standard."""
    qn = np.sqrt((q * q).sum(axis=1))
    state = np.where(on, np.where(qn >= 1.0 - SURFACE_TOL, 2, 1), 0).astype(np.int8)
    if q.shape[1] == 1:
        state[(state == 2) & (q[:, 0] < 0.0)] = 3
    return state


def add_tangential_blocks(t, block, indptr, indices, data):
    """Add block (m, k, k) to the tangent's CSR data at the tangential dofs t (m, k) of m nodes
    (-1: padding)."""
    valid = (t[:, :, None] >= 0) & (t[:, None, :] >= 0)
    rows = np.broadcast_to(t[:, :, None], block.shape)[valid]
    cols = np.broadcast_to(t[:, None, :], block.shape)[valid]
    _csr_add(indptr, indices, data, rows.astype(np.int64), cols.astype(np.int64), block[valid])


@njit(cache=True)
def _csr_add(indptr, indices, data, rows, cols, vals):
    """data[(rows[j], cols[j])] += vals[j] in a CSR matrix with sorted columns in each row (every
    entry in the pattern; a binary search per entry).

    indptr (n_rows + 1,) int, indices (nnz,) int, data (nnz,) float: the tangent (N/mm), changed in
    place; rows, cols (m,) int64 dof indices; vals (m,) float N/mm."""
    for j in range(rows.shape[0]):
        lo = indptr[rows[j]]
        hi = indptr[rows[j] + 1]
        while lo < hi:
            mid = (lo + hi) // 2
            if indices[mid] < cols[j]:
                lo = mid + 1
            else:
                hi = mid
        data[lo] += vals[j]


def contact_length(mesh, nodes, edges):
    """Average edge length (mm, fill) of the elements with a node among ``nodes``: the characteristic
    length of ABAQUS's elastic slip.  ``edges``: the element's edges as pairs of local node indices."""
    el = np.asarray(mesh.elements, dtype=np.int64)
    el = el[np.isin(el, nodes).any(axis=1)]
    if not el.size:
        return 0.0
    x = np.asarray(mesh.nodes, dtype=float)
    a, b = np.array(edges).T
    return float(np.linalg.norm(x[el[:, a]] - x[el[:, b]], axis=2).mean())
