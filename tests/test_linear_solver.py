"""The Newton iterations' linear solvers (solver.fe.linear): SuperLU and PARDISO on CSR tangents."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from solver.fe import linear
from solver.fe.linear import Pardiso, SuperLU, linear_solver, pardiso_available

needs_pardiso = pytest.mark.skipif(not pardiso_available(),
                                   reason="pypardiso is not installed (pip install -e '.[fast]')")


def tangent(n=300, seed=0, shift=0.0):
    """A structurally symmetric, value-non-symmetric sparse matrix like a tangent, and a rhs."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.02, random_state=rng, format="csr")
    S = (A + A.T).tocsr()
    S.data = rng.normal(size=S.data.size)              # values non-symmetric on a symmetric pattern
    K = (S + sp.diags(np.abs(S).sum(axis=1).A1 + 1.0 + shift)).tocsr()
    K.sort_indices()
    return K, rng.normal(size=n)


def solve_with(solver, K, b):
    solver.factor(K.indptr, K.indices, K.data, K.shape[0])
    return solver.solve(b)


@pytest.mark.parametrize("make", [lambda: SuperLU("NATURAL"), lambda: SuperLU("MMD_AT_PLUS_A", True),
                                  pytest.param(Pardiso, marks=needs_pardiso)], ids=["superlu", "superlu-sym",
                                                                                     "pardiso"])
def test_solves_K_x_equals_b_and_repeats_bit_for_bit(make):
    K, b = tangent()
    s = make()
    x = solve_with(s, K, b)
    assert np.linalg.norm(K @ x - b) <= 1e-12 * np.linalg.norm(b)
    # new values on the same pattern (the next Newton iteration), then again the first: identical
    K2 = K.copy()
    K2.data = K.data * (1.0 + 0.1 * np.sin(np.arange(K.data.size)))
    x2 = solve_with(s, K2, b)
    assert np.linalg.norm(K2 @ x2 - b) <= 1e-12 * np.linalg.norm(b)
    assert np.array_equal(solve_with(s, K, b), x)
    assert np.array_equal(solve_with(make(), K, b), x)


@needs_pardiso
def test_pardiso_reusing_a_factorisation_solves_later_tangents_by_gmres():
    """reuse L: the tangents after the first are solved by GMRES preconditioned with the first one's
    factors (phase 33 only, no phase 22) to a true relative residual of 10^-L; the same sequence
    repeats bit for bit (PARDISO's own CGS, phase 23, did not: 1 or 16 iterations for the same
    inputs)."""
    K, b = tangent()
    runs = []
    for _ in range(3):
        s = Pardiso(reuse=8)
        calls = []
        run = s._run
        s._run = lambda phase, rhs=None, a=None, run=run, calls=calls: (calls.append(phase), run(phase, rhs, a))[1]
        xs = []
        for scale in (0.0, 0.02, 0.05, -0.03):
            Kn = K.copy()
            Kn.data = K.data * (1.0 + scale * np.sin(np.arange(K.data.size)))
            xs.append(solve_with(s, Kn, b))
            assert np.linalg.norm(Kn @ xs[-1] - b) <= 1e-8 * np.linalg.norm(b)
        assert calls[:3] == [11, 22, 33] and set(calls[3:]) == {33}
        assert s.stats["factorisations"] == 1 and s.stats["gmres_solves"] == 3 and s.stats["gmres_failed"] == 0
        assert s.stats["gmres_iterations"] >= 3
        runs.append(xs)
    assert all(np.array_equal(a, c) for a, c in zip(*runs[:2])) and all(
        np.array_equal(a, c) for a, c in zip(*runs[1:]))
    with pytest.raises(ValueError, match=r"GMRES tolerance exponent L must be in \[0, 9\]"):
        Pardiso(reuse=12)


@needs_pardiso
def test_pardiso_factorises_a_tangent_the_old_factors_cannot_precondition():
    """A tangent of the same pattern unlike the factorised one (new random values, no diagonal
    dominance): GMRES does not reach 10^-L in KRYLOV_MAX iterations, so it is factorised and solved
    directly, and the tangent after it is preconditioned with its factors."""
    K, b = tangent()
    s = Pardiso(reuse=9)
    solve_with(s, K, b)
    K2 = K.copy()
    K2.data = np.random.default_rng(7).normal(size=K.data.size)
    x2 = solve_with(s, K2, b)
    assert np.linalg.norm(K2 @ x2 - b) <= 1e-10 * np.linalg.norm(b)
    assert s.stats["gmres_failed"] == 1 and s.stats["factorisations"] == 2
    K3 = K2.copy()
    K3.data = K2.data * (1.0 + 0.01 * np.cos(np.arange(K2.data.size)))
    x3 = solve_with(s, K3, b)
    assert np.linalg.norm(K3 @ x3 - b) <= 1e-9 * np.linalg.norm(b)
    assert s.stats["factorisations"] == 2 and s.stats["gmres_solves"] == 2


def test_the_reuse_setting(monkeypatch):
    monkeypatch.delenv(linear.REUSE_ENV, raising=False)
    assert linear.pardiso_reuse() == linear.REUSE_DEFAULT == 8
    monkeypatch.setenv(linear.REUSE_ENV, "0")
    assert linear.pardiso_reuse() == 0
    monkeypatch.setenv(linear.REUSE_ENV, "yes")
    with pytest.raises(ValueError, match="DPC_PARDISO_REUSE='yes': must be an integer in"):
        linear.pardiso_reuse()


@needs_pardiso
def test_pardiso_analyses_once_per_pattern():
    K, b = tangent()
    s = Pardiso()
    calls = []
    run = s._run
    s._run = lambda phase, rhs=None, a=None: (calls.append(phase), run(phase, rhs, a))[1]
    for scale in (1.0, 1.1, 0.9):
        solve_with(s, K * scale, b)
    assert calls == [11, 22, 33, 22, 33, 22, 33]
    K3, b3 = tangent(n=250, seed=3)                    # another pattern: analysed again
    x3 = solve_with(s, K3, b3)
    assert calls[-4:] == [-1, 11, 22, 33]
    assert np.linalg.norm(K3 @ x3 - b3) <= 1e-12 * np.linalg.norm(b3)


def test_a_singular_tangent_is_a_linear_solver_error():
    K, b = tangent(n=50)
    K = K.tolil()
    K[7, :] = 0.0
    K = K.tocsr()
    K.eliminate_zeros()
    with pytest.raises(linear.LinearSolverError):
        solve_with(SuperLU("NATURAL"), K, b)


class _Disc:
    def __init__(self, dim, permc_spec):
        self.dim, self.permc_spec = dim, permc_spec


def test_the_choice(monkeypatch):
    monkeypatch.delenv(linear.ENV, raising=False)
    two_d = linear_solver(_Disc(2, "NATURAL"))
    assert isinstance(two_d, SuperLU) and two_d.permc_spec == "NATURAL" and not two_d.symmetric_mode
    three_d = linear_solver(_Disc(3, "MMD_AT_PLUS_A"))
    assert isinstance(three_d, Pardiso if pardiso_available() else SuperLU)
    monkeypatch.setenv(linear.ENV, "superlu")
    s = linear_solver(_Disc(3, "MMD_AT_PLUS_A"))
    assert isinstance(s, SuperLU) and s.symmetric_mode
    monkeypatch.setenv(linear.ENV, "umfpack")
    with pytest.raises(ValueError, match="DPC_LINEAR_SOLVER='umfpack': must be superlu or pardiso"):
        linear_solver(_Disc(3, "MMD_AT_PLUS_A"))


@needs_pardiso
def test_a_3d_run_is_the_same_with_either_solver(monkeypatch):
    """The closed die of a prism with wall friction: PARDISO and SuperLU agree to round-off."""
    from pathlib import Path

    from solver.fe.case import load_case
    from solver.fe.mesh import build_mesh
    from solver.fe.solve import solve

    material = str(Path(__file__).resolve().parents[1] / "config" / "ring-material.yaml")
    case = load_case({"geometry": "prismatic", "material": material,
                      "outline": {"polygon": [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]},
                      "columns": [{"fill": [0.0, 10.0], "final": [0.0, 4.5]}],
                      "friction": {"die": 0.15, "punch": "tied"}, "process": "single",
                      "mesh": {"size": 1.5}, "increments": {"initial": 0.05, "maximum": 0.1}})
    mesh = build_mesh(case)
    monkeypatch.setenv(linear.ENV, "superlu")
    a = solve(case, mesh)
    monkeypatch.setenv(linear.ENV, "pardiso")
    monkeypatch.setenv(linear.REUSE_ENV, "0")          # a factorisation per tangent: round-off only
    b = solve(case, mesh)
    assert a.status == b.status == "converged"
    assert np.abs(a.density - b.density).max() < 1e-9
    assert np.abs(a.punch_force - b.punch_force).max() < 1e-8 * np.abs(a.punch_force).max()
    # the default, one factorisation reused by GMRES (to 1e-8): the same Newton path, and results as
    # close as the two direct solvers' (measured: 1.2e-11 in density and in force)
    monkeypatch.delenv(linear.REUSE_ENV)
    c = solve(case, mesh)
    assert c.status == "converged" and c.linear_stats["gmres_solves"] > 0
    assert c.linear_stats["factorisations"] < b.linear_stats["factorisations"]
    assert (c.n_increments, c.n_newton_iterations) == (b.n_increments, b.n_newton_iterations)
    assert np.abs(c.density - b.density).max() < 1e-9
    assert np.abs(c.punch_force - b.punch_force).max() < 1e-8 * np.abs(b.punch_force).max()
