"""The axisymmetric discretisation: Q4 uniform-strain elements in the (r, z) section.

A discretisation owns what depends on the element and the dimension: the
node coordinates (n_nodes, dim), the CSR pattern of its tangent, the element
passes (kinematics, material call, assembly) and the distortion check.  The
Newton / incrementation / cutback driver (``solve.py``) sees only this
interface, so the axisymmetric and the 3-D (``solver.fe3d``) discretisations
share it:

- ``dim`` (dofs per node), ``n_dof``, ``indptr``, ``indices``, ``diag``;
- ``V0`` (n_el,) fill volumes (mm3, whole part), ``hourglass_shape`` the shape of
  the per-element hourglass force state;
- ``evaluate(x_n, x1, stress_n, eps_pl_n, ev_pl_n, density_n, Q_n, E_n, nu_n,
  update, with_matrix) -> PointUpdate`` fills ``f`` (n_dof,) N, ``data``
  (nnz,) N/mm, ``Q1`` and ``V1`` (n_el,) mm3, and adds its seconds to ``timings``;
- ``volumes(x)``, ``jacobian_ratio(x)`` (n_el,) the smallest det J over the
  element's Gauss points divided by its fill value;
- ``where(e, x)``: the place of element e in words, for messages;
- ``stress_out(stress)``: the stress components a result keeps (here r, z,
  theta, rz).
"""
from __future__ import annotations

import time as _time

import numpy as np


class Discretisation:
    """Uniform-strain elements with one material point: the state and work arrays of the element
    passes.  A subclass names its kernel modules (``kernels() -> (assembly, element)``: ``pattern``,
    ``kinematics_pass``, ``assemble``; ``volumes``, ``jacobians``, numba functions of one signature
    per dimension) and its shapes."""

    permc_spec = "MMD_AT_PLUS_A"   # SuperLU column ordering of the tangent (3-D: measured in bench)
    dim = 0                 # dofs per node
    nodes_per_element = 0
    gradient_size = 0       # entries of the midpoint gradient kept for the tangent
    hourglass_tail = ()     # per-element hourglass force state: (n_el, *hourglass_tail)

    def __init__(self, mesh, timings):
        assembly, element = self.kernels()
        self._kinematics_pass, self._assemble = assembly.kinematics_pass, assembly.assemble
        self._volumes, self._jacobians = element.volumes, element.jacobians
        self.elements = np.ascontiguousarray(mesh.elements, dtype=np.int64)
        self.x_fill = np.ascontiguousarray(mesh.nodes, dtype=np.float64)
        n_el = self.elements.shape[0]
        self.n_dof = self.dim * self.x_fill.shape[0]
        self.indptr, self.indices, self.pos, self.diag = assembly.pattern(self.elements, self.x_fill.shape[0])
        self.V0, _ = self._volumes(self.x_fill, self.elements)
        self.J0 = self._jacobians(self.x_fill, self.elements)
        self.hourglass_shape = (n_el, *self.hourglass_tail)
        self.timings = timings
        self.de = np.empty((n_el, 6))
        self.s_rot = np.empty((n_el, 6))
        self.e_rot = np.empty((n_el, 6))
        self.b_end = np.empty((n_el, 3, self.nodes_per_element))
        self.b_mid = np.empty((n_el, 3, self.nodes_per_element))
        self.V1 = np.empty(n_el)
        self.grad = np.empty((n_el, self.gradient_size))
        self.data = np.zeros(self.indices.size)
        self.f = np.empty(self.n_dof)
        self.Q1 = np.empty(self.hourglass_shape)

    @staticmethod
    def kernels():
        raise NotImplementedError

    def evaluate(self, x_n, x1, stress_n, eps_pl_n, ev_pl_n, density_n, Q_n, E_n, nu_n, update, with_matrix=True):
        """Internal force (and tangent) at trial coordinates x1 (n_nodes, dim) mm; returns the PointUpdate."""
        t0 = _time.perf_counter()
        self._kinematics_pass(x_n, x1, self.elements, stress_n, eps_pl_n, self.de, self.s_rot, self.e_rot,
                              self.b_end, self.b_mid, self.V1, self.grad)
        t1 = _time.perf_counter()
        res = update(self.de, self.s_rot, ev_pl_n, self.e_rot, density_n)
        t2 = _time.perf_counter()
        self._assemble(x_n, x1, self.elements, self.b_end, self.b_mid, self.V1, self.grad, res.stress, res.tangent,
                       self.s_rot, Q_n, E_n, nu_n, self.pos, self.f, self.data, self.Q1, with_matrix)
        t3 = _time.perf_counter()
        self.timings["assembly"] += (t1 - t0) + (t3 - t2)
        self.timings["return_mapping"] += t2 - t1
        return res

    def volumes(self, x):
        return self._volumes(x, self.elements)[0]

    def hourglass_work(self, x_n, x1, Q_n) -> float:
        """Work of the hourglass forces over the increment just converged (N mm); NaN: not computed."""
        return float("nan")

    def jacobian_ratio(self, x):
        return (self._jacobians(x, self.elements) / self.J0).min(axis=1)


class Axisymmetric(Discretisation):
    """Q4 uniform-strain elements (element.py) on a :class:`solver.fe.mesh.Mesh`."""

    #: SuperLU column ordering: the structured mesh numbers nodes along the short side (banded), so
    #: the natural order beats the minimum-degree ones (bench/bench_fe.py prints all four)
    permc_spec = "NATURAL"
    dim = 2
    nodes_per_element = 4
    gradient_size = 5
    hourglass_tail = (2,)

    @staticmethod
    def kernels():
        from . import assembly, element
        return assembly, element

    def where(self, e, x):
        c = x[self.elements[e]].mean(axis=0)
        return f"r = {c[0]:.3f} mm, z = {c[1]:.3f} mm"

    @staticmethod
    def stress_out(stress):
        return stress[:, :4]
