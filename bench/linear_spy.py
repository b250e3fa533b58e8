"""Reach into the FE driver's linear solves: the benches wrap the linear solver object a run uses.

A run (``solver.fe.solve._Run``) takes its solver from ``solver.fe.solve.linear_solver(disc)``
(solver/fe/linear.py) and calls ``factor(indptr, indices, data, n)`` then ``solve(b)`` per Newton
iteration, K x = b with K the CSR tangent.  Inside :func:`wrapped_linear_solver` every run's solver
is replaced by ``wrap(solver)``, which must offer the same two methods.
"""
from __future__ import annotations

from contextlib import contextmanager

from solver.fe import solve as fe_solve


@contextmanager
def wrapped_linear_solver(wrap):
    """Runs inside the block use ``wrap(linear_solver(disc))`` as their linear solver."""
    make = fe_solve.linear_solver
    fe_solve.linear_solver = lambda disc: wrap(make(disc))
    try:
        yield
    finally:
        fe_solve.linear_solver = make
