"""Elastic slip of the 3-D tooling's wall friction (``friction.elastic_slip``), node by node.

- a stuck node's tangential force is k_t x slip, k_t = mu N / gamma, below mu N, and mu N along
  the slip beyond gamma (exact to round-off), with the tangent k_t on its tangential dofs;
- the sliding node's tangent block is the derivative of its friction force (central differences);
- the option is read within its range and kept by the case's dict.
"""
from pathlib import Path

import numpy as np
import pytest

from solver.fe.case import CaseError, load_case
from solver.fe.contact import constrain
from solver.fe.mesh import build_mesh
from solver.fe3d.assembly import pattern
from solver.fe.case import ELASTIC_SLIP
from solver.fe3d.contact import Tooling3D

MATERIAL = str(Path(__file__).resolve().parents[1] / "config" / "ring-material.yaml")
MU, N = 0.2, 1000.0
T1 = 0.01


def block_case(friction):
    return load_case({"geometry": "prismatic", "material": MATERIAL,
                      "outline": {"polygon": [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]},
                      "columns": [{"fill": [0.0, 10.0], "final": [0.0, 4.5]}],
                      "friction": friction, "process": "single", "mesh": {"size": 1.5}})


@pytest.fixture(scope="module")
def wall_node():
    """The tooling of a block with die friction MU, one record of a node on one straight wall,
    its internal force with a normal contact force N, and the tangent's CSR pattern."""
    case = block_case({"die": MU})
    mesh = build_mesh(case)
    tool = Tooling3D(case, mesh)
    tool.set_friction(np.full(mesh.n_elements, case.material.fill_density), case.material.theoretical_density)
    x_n = np.asarray(mesh.nodes, dtype=float)
    tool.targets(0.0, T1, x_n)
    j = int(np.flatnonzero((tool.rec_t >= 0).all(axis=1) & (tool.rec_w[:, 0] == MU))[0])
    F = np.zeros(x_n.size)
    F[tool.rec_d[j, 0]] = -N            # P = w f_n = -mu N: the wall presses the powder
    indptr, indices, _, _ = pattern(np.asarray(mesh.elements, dtype=np.int64), x_n.shape[0])
    return tool, j, x_n, tool.global_vector(F), indptr, indices


def friction_force(wall_node, slip):
    """The friction force (2,) on the record's tangential dofs at a slip (2,) mm, and the tangent's
    block there (2, 2)."""
    tool, j, x_n, f, indptr, indices = wall_node
    X = np.zeros(x_n.size)
    X[tool.rec_t[j]] = slip
    x_1 = x_n + tool.global_vector(X).reshape(x_n.shape)
    data = np.zeros(indices.size)
    tool.follow_slip(f, x_n, x_1, 0.0, T1, indptr, indices, data)
    t_rows, n_rows, coef = tool.slip_rows()
    f_c = tool.local_vector(f)
    R = f_c.copy()
    constrain(indptr, np.zeros(0), np.zeros(0, np.int64), R, f_c, t_rows, n_rows, coef,
              np.zeros(0, np.int64), np.zeros(0))
    t = tool.rec_t[j]
    block = np.array([[data[indptr[r] + np.searchsorted(indices[indptr[r]:indptr[r + 1]], c)] for c in t]
                      for r in t])
    return f_c[t] - R[t], block


def test_stuck_node_force_is_k_t_times_slip_below_mu_n(wall_node):
    tool = wall_node[0]
    assert tool.gamma > 0.0
    k_t = MU * N / tool.gamma
    slip = 0.6 * tool.gamma * np.array([0.6, 0.8])
    force, block = friction_force(wall_node, slip)
    assert np.abs(force - (-k_t * slip)).max() <= 1e-12 * MU * N      # opposes the slip
    assert np.abs(block - k_t * np.eye(2)).max() <= 1e-12 * k_t
    # beyond gamma: mu N against the slip
    slip = 3.0 * tool.gamma * np.array([0.6, 0.8])
    force, _ = friction_force(wall_node, slip)
    assert np.abs(force - (-MU * N * np.array([0.6, 0.8]))).max() <= 1e-12 * MU * N


def test_sliding_node_tangent_is_the_force_derivative(wall_node):
    gamma = wall_node[0].gamma
    slip = gamma * np.array([2.0, -1.5])
    _, block = friction_force(wall_node, slip)
    h = 1e-6 * gamma
    numeric = np.column_stack([(friction_force(wall_node, slip + h * e)[0]
                                - friction_force(wall_node, slip - h * e)[0]) / (2 * h) for e in np.eye(2)])
    # the block is the residual's derivative, the residual is minus the friction force
    assert np.abs(block + numeric).max() <= 1e-6 * np.abs(block).max()


def test_elastic_slip_option_is_read_for_prismatic_parts():
    """(axisymmetric cases: tests/test_fe_friction.py)"""
    assert block_case({"die": MU}).friction.elastic_slip == ELASTIC_SLIP
    case = block_case({"die": MU, "elastic_slip": 0.0})
    assert case.friction.elastic_slip == 0.0
    assert case.to_dict()["friction"]["elastic_slip"] == 0.0
    for bad in (-0.001, 0.5, "small"):
        with pytest.raises(CaseError, match=r"key 'friction.elastic_slip': must (lie in|be a finite number in) "
                                            r"\[0, 0.1\]"):
            block_case({"die": MU, "elastic_slip": bad})
