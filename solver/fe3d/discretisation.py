"""The 3-D discretisation: 8-node uniform-strain hexahedra (element.py) on a prismatic mesh.

The interface of :mod:`solver.fe.discretisation`, so the Newton / incrementation
driver of ``solver.fe.solve`` runs it unchanged; node coordinates are
(n_nodes, 3) [x, y, z] mm, results keep all six stress components (xx, yy,
zz, xy, yz, xz).
"""
from __future__ import annotations

import numpy as np

from ..fe.discretisation import Discretisation


class Prismatic(Discretisation):
    """Hexahedra of a :class:`solver.fe3d.mesh.PrismMesh`."""

    dim = 3
    nodes_per_element = 8
    gradient_size = 9
    hourglass_tail = (4, 3)

    @staticmethod
    def kernels():
        from . import assembly, element
        return assembly, element

    def where(self, e, x):
        c = x[self.elements[e]].mean(axis=0)
        return f"x = {c[0]:.3f} mm, y = {c[1]:.3f} mm, z = {c[2]:.3f} mm"

    @staticmethod
    def stress_out(stress):
        return stress

    def hourglass_work(self, x_n, x1, Q_n) -> float:
        from .assembly import hourglass_work

        out = np.empty(self.elements.shape[0])
        hourglass_work(x_n, x1, self.elements, self.b_end, Q_n, self.Q1, out)
        return float(out.sum())
