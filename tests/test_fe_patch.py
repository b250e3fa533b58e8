"""Element checks: the axisymmetric patch test (finite strain, distorted mesh) and bending without locking."""
import math

import numpy as np
import pytest

from solver.card import load_material
from solver.fe import elastic
from solver.fe.assembly import assemble, kinematics_pass, pattern
from solver.fe.contact import constrain
from solver.material import pack

CARD = dict(d=26.2, beta=77.1, R=0.88, alpha=0.09, K=1.0, ev_pl0=0.01,
            hardening={"W": 0.9073, "D": 0.0031}, E={"a": 719.4, "b": 0.7641}, nu=0.29,
            fill_density=3.2, theoretical_density=7.85)


def grid(r0, r1, z0, z1, nr, nz):
    """Structured Q4 grid: nodes (n, 2) [r, z], elements (m, 4) counter-clockwise."""
    r, z = np.meshgrid(np.linspace(r0, r1, nr + 1), np.linspace(z0, z1, nz + 1), indexing="ij")
    nodes = np.column_stack([r.ravel(), z.ravel()])
    idx = np.arange(nodes.shape[0]).reshape(nr + 1, nz + 1)
    el = np.array([[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]]
                   for i in range(nr) for j in range(nz)], dtype=np.int64)
    boundary = np.flatnonzero((np.isclose(nodes[:, 0], r0) | np.isclose(nodes[:, 0], r1) |
                               np.isclose(nodes[:, 1], z0) | np.isclose(nodes[:, 1], z1)))
    return nodes, el, boundary


class Static:
    """A bare static problem on the library's element, kinematics and assembly (elastic material)."""

    def __init__(self, card, nodes, elements):
        self.arr = pack(load_material(card))
        self.nodes = nodes.copy()
        self.el = elements
        self.indptr, self.indices, self.pos, self.diag = pattern(elements, nodes.shape[0])
        n = elements.shape[0]
        self.stress = np.zeros((n, 6))
        self.eps = np.zeros((n, 6))
        self.Q = np.zeros((n, 2))
        self.rho = np.full(n, card["fill_density"])
        self.E, self.nu = elastic.young_poisson_many(*self.arr[:4], self.rho)

    def evaluate(self, x1):
        n = self.el.shape[0]
        de, sr, er = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
        be, bm, V = np.empty((n, 3, 4)), np.empty((n, 3, 4)), np.empty(n)
        grad = np.empty((n, 5))
        kinematics_pass(self.nodes, x1, self.el, self.stress, self.eps, de, sr, er, be, bm, V, grad)
        res = elastic.update(self.arr, de, sr, np.zeros(n), er, self.rho)
        f = np.empty(x1.size)
        data = np.zeros(self.indices.size)
        Q1 = np.empty((n, 2))
        assemble(self.nodes, x1, self.el, be, bm, V, grad, res.stress, res.tangent, sr, self.Q, self.E, self.nu,
                 self.pos, f, data, Q1, True)
        return res, f, data

    def matrix(self, data):
        import scipy.sparse as sp
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.nodes.size,) * 2)

    def newton(self, fixed, fixed_x, f_ext=None, iters=20):
        """Solve f_int(x) = f_ext with dofs `fixed` prescribed to `fixed_x`; one increment from self.nodes."""
        from scipy.sparse.linalg import spsolve
        x1 = self.nodes.copy()
        for _ in range(iters):
            res, f, data = self.evaluate(x1)
            R = f - (0.0 if f_ext is None else f_ext)
            constrain(self.indptr, data, self.diag, R, f, np.zeros(0, np.int64), np.zeros(0, np.int64),
                      np.zeros(0), fixed, fixed_x - x1.ravel()[fixed])
            du = spsolve(self.matrix(data).tocsc(), -R)
            x1 = x1 + du.reshape(-1, 2)
            if np.abs(du).max() < 1e-14 * np.abs(x1).max():
                break
        return x1, self.evaluate(x1)[0]


def test_patch_finite_strain_distorted_mesh():
    """u_r = a r, u_z = b z + c on a distorted mesh: interior nodes exact, stress uniform and exact."""
    nodes, el, bnd = grid(1.0, 3.0, 0.0, 2.0, 4, 4)
    rng = np.random.default_rng(7)
    interior = np.setdiff1d(np.arange(nodes.shape[0]), bnd)
    nodes[interior] += rng.uniform(-0.15, 0.15, (interior.size, 2))
    a, b, c = 0.03, -0.2, 0.05
    exact = np.column_stack([(1 + a) * nodes[:, 0], (1 + b) * nodes[:, 1] + c])
    fixed = np.concatenate([2 * bnd, 2 * bnd + 1])
    prob = Static(CARD, nodes, el)
    x1, res = prob.newton(fixed, exact.ravel()[fixed])
    assert np.abs(x1 - exact).max() < 1e-12 * np.abs(exact).max()
    # closed form: log strains ln(1+a) (r and theta), ln(1+b) (z); E at the fill density
    E = 719.4 * math.exp(0.7641 * 3.2)
    nu = 0.29
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    er, ez = math.log(1 + a), math.log(1 + b)
    tr = 2 * er + ez
    expect = np.array([lam * tr + 2 * mu * er, lam * tr + 2 * mu * ez, lam * tr + 2 * mu * er, 0.0])
    assert np.abs(res.stress[:, :4] - expect).max() < 1e-9 * np.abs(expect).max()


def test_patch_small_strain_linear_solve():
    """Linear (one Newton step) version: the same field at a = 1e-6 is reproduced to round-off."""
    nodes, el, bnd = grid(0.5, 2.0, -1.0, 1.0, 3, 5)
    interior = np.setdiff1d(np.arange(nodes.shape[0]), bnd)
    nodes[interior, 0] += 0.1 * np.sin(7.0 * nodes[interior, 1])
    nodes[interior, 1] += 0.1 * np.cos(5.0 * nodes[interior, 0])
    a, b, c = 1e-6, -2e-6, 1e-6
    exact = np.column_stack([(1 + a) * nodes[:, 0], (1 + b) * nodes[:, 1] + c])
    fixed = np.concatenate([2 * bnd, 2 * bnd + 1])
    x1, _ = Static(CARD, nodes, el).newton(fixed, exact.ravel()[fixed], iters=1)
    disp = exact - nodes
    assert np.abs((x1 - nodes) - disp).max() < 1e-8 * np.abs(disp).max()


@pytest.mark.parametrize("nz", [1, 2])
def test_bending_no_shear_locking(nz):
    """Cantilever (beam along r at r ~ 1000 mm, nu = 0) under a tip shear: deflection within 3 % of
    Timoshenko's PL^3/(3EI) + PL/(kGA), even with one element through the thickness (a fully
    integrated Q4 is known to lock in this test)."""
    L, h, r0 = 10.0, 1.0, 1000.0
    card = dict(CARD, E=1000.0, nu=0.0)
    nr = 10 * nz
    nodes, el, _ = grid(r0, r0 + L, 0.0, h, nr, nz)
    prob = Static(card, nodes, el)
    clamp = np.flatnonzero(np.isclose(nodes[:, 0], r0))
    tip = np.flatnonzero(np.isclose(nodes[:, 0], r0 + L))
    P = 1.0e-3
    f_ext = np.zeros(nodes.size)
    # consistent nodal loads of a uniform shear traction over the tip (trapezoid rule, exact for Q4 edges)
    w = np.full(tip.size, 1.0)
    w[[0, -1]] = 0.5
    f_ext[2 * tip + 1] = P * w / w.sum()
    fixed = np.concatenate([2 * clamp, 2 * clamp + 1])
    x1, _ = prob.newton(fixed, nodes.ravel()[fixed], f_ext=f_ext, iters=1)
    delta = (x1 - nodes)[tip, 1].mean()
    t = 2 * math.pi * (r0 + L / 2)             # the axisymmetric "thickness" at mid-span
    E = 1000.0
    I, A = t * h ** 3 / 12.0, t * h
    expect = P * L ** 3 / (3 * E * I) + P * L / (5.0 / 6.0 * E / 2.0 * A)
    print(f"tip deflection / Timoshenko = {delta / expect:.4f}")
    assert abs(delta / expect - 1.0) < 0.03, delta / expect


def test_tangent_matches_finite_differences():
    """The assembled tangent against central differences of the internal force, on a distorted
    patch with a large prestress (sigma/E ~ 0.5, so the initial-stress and rotation parts matter):
    exact up to terms of the size of the displacement increment (the error falls with it)."""
    nodes, el, _ = grid(1.0, 3.0, 0.0, 2.0, 2, 2)
    rng = np.random.default_rng(1)
    nodes += rng.uniform(-0.1, 0.1, nodes.shape)
    prob = Static(dict(CARD, E=1000.0), nodes, el)
    prob.stress = np.tile([-300.0, -500.0, -350.0, 80.0, 0.0, 0.0], (el.shape[0], 1))
    errors = []
    for scale in (1e-2, 1e-3):
        x1 = nodes + scale * rng.standard_normal(nodes.shape)
        K = prob.matrix(prob.evaluate(x1)[2]).toarray()
        Kfd = np.empty_like(K)
        h = 1e-7
        for j in range(x1.size):
            xp, xm = x1.copy(), x1.copy()
            xp.ravel()[j] += h
            xm.ravel()[j] -= h
            Kfd[:, j] = (prob.evaluate(xp)[1] - prob.evaluate(xm)[1]) / (2 * h)
        errors.append(np.abs(K - Kfd).max() / np.abs(Kfd).max())
    print("relative tangent error at increments 1e-2, 1e-3:", errors)
    assert errors[0] < 1e-2 and errors[1] < 1e-3 and errors[1] < errors[0] / 5


@pytest.mark.parametrize("rho", [3.2, 6.4])
def test_hourglass_energy_is_pure_bending_energy_and_follows_E(rho):
    """A square element (side L, far from the axis) in its hourglass mode u_r = a h, h = (1, -1, 1, -1):
    the centroid strain is zero, the hourglass force carries the whole energy, and it equals the exact
    pure-bending energy of that mode, (2/3) E/(1 - nu^2) a^2 t (t = 2 pi r), with E at the density."""
    L, r0, a = 0.5, 1000.0, 1e-7
    nodes = np.array([[r0, 0.0], [r0 + L, 0.0], [r0 + L, L], [r0, L]])
    el = np.array([[0, 1, 2, 3]], dtype=np.int64)
    prob = Static(CARD, nodes, el)
    prob.rho[:] = rho
    prob.E, prob.nu = elastic.young_poisson_many(*prob.arr[:4], prob.rho)
    x1 = nodes.copy()
    x1[:, 0] += a * np.array([1.0, -1.0, 1.0, -1.0])
    res, f, _ = prob.evaluate(x1)
    work = 0.5 * ((x1 - nodes).ravel() @ f)
    E = 719.4 * math.exp(0.7641 * rho)
    exact = 2.0 / 3.0 * E / (1 - 0.29 ** 2) * a ** 2 * 2 * math.pi * (r0 + L / 2)
    assert abs(work / exact - 1) < 2e-3          # 2 pi r varies by L/r0 = 5e-4 over the element


@pytest.mark.parametrize("E, nu", [({"a": 719.4, "b": 0.7641}, 0.29),
                                   ({"relative_density": [0.4, 0.7, 0.95], "value": [2.0e3, 3.1e4, 1.6e5]},
                                    {"relative_density": [0.4, 0.9], "value": [0.21, 0.33]})])
def test_elastic_update_is_the_cards_hookean_response_and_the_kernels_elastic_step(E, nu):
    """The stand-in's E(rho), nu(rho) are the card's, and its stiffness is the one the DPC kernel
    returns for a purely elastic increment (one implementation of both)."""
    from solver.material import update as dpc_update

    card = load_material({**CARD, "E": E, "nu": nu})
    rho = np.array([2.5, 3.2, 4.4, 5.9, 7.6, 7.85, 8.2])     # inside, between and outside the tables
    n = rho.size
    E_got, nu_got = elastic.young_poisson_many(*pack(card)[:4], rho)
    np.testing.assert_allclose(E_got, [card.parameter("E", r) for r in rho], rtol=1e-14)
    np.testing.assert_allclose(nu_got, [card.parameter("nu", r) for r in rho], rtol=1e-14)

    de = np.tile([-2e-6, 1e-6, 0.5e-6, 3e-6, -1e-6, 2e-6], (n, 1))
    stress_n = np.tile([-1.0, -2.0, -1.5, 0.1, 0.0, -0.2], (n, 1))    # well inside the elastic domain
    got = elastic.update(pack(card), de, stress_n, np.full(n, card.ev_pl0), np.zeros((n, 6)), rho)
    lam = E_got * nu_got / ((1 + nu_got) * (1 - 2 * nu_got))
    mu = E_got / (2 * (1 + nu_got))
    tr = de[:, :3].sum(axis=1)
    hooke = stress_n.copy()
    hooke[:, :3] += lam[:, None] * tr[:, None] + 2 * mu[:, None] * de[:, :3]
    hooke[:, 3:] += mu[:, None] * de[:, 3:]
    np.testing.assert_allclose(got.stress, hooke, rtol=1e-12, atol=1e-12)
    dpc = dpc_update(pack(card), de, stress_n, np.full(n, card.ev_pl0), np.zeros((n, 6)), rho)
    assert np.all(dpc.surface == 0) and np.all(dpc.status == 0)
    np.testing.assert_array_equal(got.tangent, dpc.tangent)
    np.testing.assert_array_equal(got.stress, dpc.stress)
