"""Checks of the 3-D hexahedron (solver.fe3d): patch test and volume, tangent (Taylor tests), objectivity,
the nodal block rotation of the CSR matrix, and agreement with the axisymmetric element on a thin wedge."""
import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from solver.card import load_material
from solver.material import pack
from solver.fe import elastic
from solver.fe3d.assembly import assemble, kinematics_pass, pattern, rotate_blocks
from solver.fe3d.element import ETA, XI, ZETA, geometric_stiffness, gradients, jacobians, volumes
from solver.fe3d.kinematics import rotate, strain_rotation, symmetric_eigen

CARD = dict(d=26.2, beta=77.1, R=0.88, alpha=0.09, K=1.0, ev_pl0=0.01,
            hardening={"W": 0.9073, "D": 0.0031}, E={"a": 719.4, "b": 0.7641}, nu=0.29,
            fill_density=3.2, theoretical_density=7.85)
NAT = np.column_stack([XI, ETA, ZETA])
#: outward faces of a VTK hexahedron
FACES = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
PRESTRESS = np.array([-300.0, -500.0, -350.0, 80.0, 40.0, -60.0])


def box(n, size=(1.0, 1.0, 1.0)):
    """Structured hex grid of n = (nx, ny, nz) cells: nodes (m, 3), elements (k, 8) VTK order, boundary nodes."""
    axes = [np.linspace(0.0, s, k + 1) for s, k in zip(size, n)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    nodes = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    idx = np.arange(nodes.shape[0]).reshape(n[0] + 1, n[1] + 1, n[2] + 1)
    el = np.array([[idx[i, j, k], idx[i + 1, j, k], idx[i + 1, j + 1, k], idx[i, j + 1, k],
                    idx[i, j, k + 1], idx[i + 1, j, k + 1], idx[i + 1, j + 1, k + 1], idx[i, j + 1, k + 1]]
                   for i in range(n[0]) for j in range(n[1]) for k in range(n[2])], dtype=np.int64)
    bnd = np.flatnonzero(np.any(np.isclose(nodes, 0.0) | np.isclose(nodes, np.array(size)), axis=1))
    return nodes, el, bnd


def rotation(axis, angle):
    """Rotation matrix about axis (3,) by angle (rad)."""
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def tensor(v, engineering=False):
    f = 0.5 if engineering else 1.0
    return np.array([[v[0], f * v[3], f * v[5]], [f * v[3], v[1], f * v[4]], [f * v[5], f * v[4], v[2]]])


def voigt(T, engineering=False):
    f = 2.0 if engineering else 1.0
    return np.array([T[0, 0], T[1, 1], T[2, 2], f * T[0, 1], f * T[1, 2], f * T[0, 2]])


def distorted_hex(seed, amp=0.15):
    """One hexahedron with non-planar faces (corners of a 1 x 1.3 x 0.8 box moved randomly)."""
    rng = np.random.default_rng(seed)
    return 0.5 * NAT * np.array([1.0, 1.3, 0.8]) + rng.uniform(-amp, amp, (8, 3))


class Static:
    """A bare static problem on the 3-D element, kinematics and assembly; elastic unless ``point`` is given."""

    def __init__(self, nodes, elements, card=None, point=None, density=None):
        card = load_material(CARD if card is None else card)
        self.arr = pack(card)
        self.nodes = nodes.copy()
        self.el = elements
        self.indptr, self.indices, self.pos, self.diag = pattern(elements, nodes.shape[0])
        n = elements.shape[0]
        self.stress = np.zeros((n, 6))
        self.eps = np.zeros((n, 6))
        self.ev = np.zeros(n)
        self.Q = np.zeros((n, 4, 3))
        self.rho = np.full(n, card.fill_density if density is None else density)
        self.E, self.nu = elastic.young_poisson_many(*self.arr[:4], self.rho)
        self.point = point or elastic.update

    def evaluate(self, x1, with_matrix=True):
        n = self.el.shape[0]
        de, sr, er = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
        be, bm, V = np.empty((n, 3, 8)), np.empty((n, 3, 8)), np.empty(n)
        grad = np.empty((n, 9))
        kinematics_pass(self.nodes, x1, self.el, self.stress, self.eps, de, sr, er, be, bm, V, grad)
        res = self.point(self.arr, de, sr, self.ev, er, self.rho)
        f = np.empty(x1.size)
        data = np.zeros(self.indices.size)
        Q1 = np.empty((n, 4, 3))
        assemble(self.nodes, x1, self.el, be, bm, V, grad, res.stress, res.tangent, sr, self.Q, self.E, self.nu,
                 self.pos, f, data, Q1, with_matrix)
        self.kin = dict(de=de, stress_rot=sr, eps_rot=er, b_end=be, V=V, grad=grad, Q=Q1)
        return res, f, data

    def matrix(self, data):
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.nodes.size,) * 2)

    def taylor(self, x1, dx, hs):
        """Remainders |f(x1 + h dx) - f(x1) - h K dx| (len(hs),), observed orders, relative defect at the smallest h,
        and whether every material point stayed on its surface."""
        res, f0, data = self.evaluate(x1)
        Kdx = self.matrix(data) @ dx.ravel()
        r, same = [], True
        for h in hs:
            rh, fh, _ = self.evaluate(x1 + h * dx, False)
            same &= bool(np.all(rh.surface == res.surface))
            r.append(np.linalg.norm(fh - f0 - h * Kdx))
        r = np.array(r)
        return r, np.log2(r[:-1] / r[1:]), r[-1] / (hs[-1] * np.linalg.norm(Kdx)), same


def single(xe):
    return xe.copy(), np.arange(8, dtype=np.int64)[None, :]


# ----------------------------------------------------------------------------------------------------------
# 1. patch test and volume


def test_patch_linear_field_distorted_mesh():
    """27 distorted hexahedra (every node moved, faces non-planar), the finite linear field x1 = F x + c:
    every element has the exact uniform midpoint gradient and strain increment, the interior residual of a
    uniform prestress + elastic update vanishes, and Newton with the boundary prescribed finds the field."""
    nodes, el, bnd = box((3, 3, 3), (3.0, 2.0, 2.5))
    rng = np.random.default_rng(11)
    nodes += rng.uniform(-0.15, 0.15, nodes.shape)
    assert jacobians(nodes, el).min() > 0.0
    F = np.eye(3) + np.array([[0.03, 0.08, -0.05], [-0.02, -0.2, 0.04], [0.06, 0.01, 0.05]])
    exact = nodes @ F.T + np.array([0.1, -0.2, 0.05])
    prob = Static(nodes, el)
    prob.stress[:] = PRESTRESS
    res, f, _ = prob.evaluate(exact)
    G = (F - np.eye(3)) @ np.linalg.inv(0.5 * (F + np.eye(3)))
    assert np.abs(prob.kin["grad"] - G.ravel()).max() < 1e-13
    de = np.empty(6)
    strain_rotation(G, de, np.empty((3, 3)))
    assert np.abs(prob.kin["de"] - de).max() < 1e-13
    assert np.abs(res.stress - res.stress[0]).max() < 1e-9 * np.abs(res.stress).max()
    assert np.abs(prob.kin["Q"]).max() < 1e-12          # linear fields excite no hourglass mode
    interior = np.setdiff1d(np.arange(nodes.shape[0]), bnd)
    free = np.concatenate([3 * interior + c for c in range(3)])
    assert np.abs(f[free]).max() < 1e-10 * np.abs(f).max()
    # Newton from the undeformed interior, boundary prescribed
    x1 = nodes.copy()
    x1[bnd] = exact[bnd]
    for _ in range(15):
        _, f, data = prob.evaluate(x1)
        du = spsolve(prob.matrix(data).tocsc()[free][:, free], -f[free])
        x1.ravel()[free] += du
        if np.abs(du).max() < 1e-14 * np.abs(x1).max():
            break
    assert np.abs(x1 - exact).max() < 1e-12 * np.abs(exact).max()


def test_patch_small_strain_linear_solve():
    """Linear version: the tangent at the undeformed, unstressed state with a linear field of size 1e-6
    prescribed on the boundary reproduces the field at the interior nodes to round-off."""
    nodes, el, bnd = box((3, 2, 3), (1.5, 1.0, 2.0))
    rng = np.random.default_rng(2)
    nodes += rng.uniform(-0.08, 0.08, nodes.shape)
    A = 1e-6 * np.array([[1.0, 0.5, -0.3], [0.2, -2.0, 0.7], [-0.4, 0.3, 1.5]])
    disp = nodes @ A.T
    interior = np.setdiff1d(np.arange(nodes.shape[0]), bnd)
    free = np.concatenate([3 * interior + c for c in range(3)])
    fixed = np.setdiff1d(np.arange(nodes.size), free)
    prob = Static(nodes, el)
    _, f, data = prob.evaluate(nodes)
    K = prob.matrix(data).tocsc()
    du = np.zeros(nodes.size)
    du[fixed] = disp.ravel()[fixed]
    du[free] = spsolve(K[free][:, free], -f[free] - K[free][:, fixed] @ du[fixed])
    assert np.abs(du - disp.ravel()).max() < 1e-8 * np.abs(disp).max()


def _gauss_volume(xe, n=5):
    """Independent volume of the trilinear hexahedron: an n-point Gauss rule of det J (numpy)."""
    p, w = np.polynomial.legendre.leggauss(n)
    V = 0.0
    for xi, wx in zip(p, w):
        for eta, wy in zip(p, w):
            for zeta, wz in zip(p, w):
                f = 1.0 + NAT * np.array([xi, eta, zeta])
                dN = 0.125 * NAT * np.column_stack([f[:, 1] * f[:, 2], f[:, 0] * f[:, 2], f[:, 0] * f[:, 1]])
                V += wx * wy * wz * np.linalg.det(dN.T @ xe)
    return V


def _tet_volume(xe):
    """24 tetrahedra (cell centre, face centre, face edge): exact for bilinear (non-planar) faces."""
    c = xe.mean(axis=0)
    V = 0.0
    for face in FACES:
        fc = xe[list(face)].mean(axis=0)
        for k in range(4):
            a, b = xe[face[k]], xe[face[(k + 1) % 4]]
            V += np.dot(a - c, np.cross(b - c, fc - c)) / 6.0
    return V


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_volume_and_gradients_of_a_warped_hex(seed):
    """V against a 5-point Gauss rule and a 24-tetrahedra decomposition; sum_a x_a (x) b_a = I, sum_a b_a = 0,
    V b_a = int dN_a/dx dV (a 5-point rule), det J at the Gauss points sums to V."""
    xe, el = single(distorted_hex(seed))
    V, jmin = volumes(xe, el)
    assert jmin[0] > 0.0
    assert abs(V[0] - _gauss_volume(xe)) < 1e-14 * V[0]
    assert abs(V[0] - _tet_volume(xe)) < 1e-14 * V[0]
    assert abs(jacobians(xe, el)[0].sum() - V[0]) < 1e-14 * V[0]
    assert abs(jacobians(xe, el)[0].min() - jmin[0]) == 0.0
    b = np.empty((3, 8))
    gradients(xe, b)
    assert np.abs(b @ xe - np.eye(3)).max() < 1e-14
    assert np.abs(b.sum(axis=1)).max() < 1e-14
    # int dN_a/dx dV with 5 points per direction (the 2-point rule must be exact)
    p, w = np.polynomial.legendre.leggauss(5)
    Vb = np.zeros((3, 8))
    for xi, wx in zip(p, w):
        for eta, wy in zip(p, w):
            for zeta, wz in zip(p, w):
                f = 1.0 + NAT * np.array([xi, eta, zeta])
                dN = 0.125 * NAT * np.column_stack([f[:, 1] * f[:, 2], f[:, 0] * f[:, 2], f[:, 0] * f[:, 1]])
                J = dN.T @ xe
                Vb += wx * wy * wz * np.linalg.det(J) * np.linalg.solve(J, dN.T)
    assert np.abs(V[0] * b - Vb).max() < 1e-14 * np.abs(Vb).max()


def test_geometric_stiffness_is_the_exact_derivative():
    """Kg against central differences of V Bbar^T sigma (a quadratic polynomial: central differences are exact)."""
    xe = distorted_hex(4)
    S = tensor(PRESTRESS)
    K = np.zeros((24, 24))
    geometric_stiffness(xe, PRESTRESS, K)

    def force(x):
        b = np.empty((3, 8))
        V, _ = gradients(x, b)
        return (V * S @ b).T.ravel()

    Kfd = np.empty((24, 24))
    h = 1e-3
    for j in range(24):
        xp, xm = xe.copy(), xe.copy()
        xp.ravel()[j] += h
        xm.ravel()[j] -= h
        Kfd[:, j] = (force(xp) - force(xm)) / (2 * h)
    assert np.abs(K - Kfd).max() < 1e-10 * np.abs(K).max()


@pytest.mark.parametrize("rho", [3.2, 6.4])
def test_hourglass_energy_of_a_cube_is_the_pure_bending_energy(rho):
    """A cube (side L) in each of its six bending modes, e.g. u_x = a xi eta: zero centroid strain, and the
    hourglass energy equals the pure-bending energy (2/3) E/(1 - nu^2) a^2 L with E at the density."""
    L, a = 0.5, 1e-7
    xe = 0.5 * L * (NAT + 1.0) + np.array([3.0, -1.0, 2.0])
    nodes, el = single(xe)
    prob = Static(nodes, el, density=rho)
    E = 719.4 * math.exp(0.7641 * rho)
    exact = 2.0 / 3.0 * E / (1 - 0.29 ** 2) * a ** 2 * L
    modes = {(0, 1): XI * ETA, (0, 2): XI * ZETA, (1, 0): XI * ETA, (1, 2): ETA * ZETA, (2, 0): XI * ZETA,
             (2, 1): ETA * ZETA}
    for (c, _), h in modes.items():
        x1 = nodes.copy()
        x1[:, c] += a * h
        res, f, _ = prob.evaluate(x1)
        assert np.abs(prob.kin["de"]).max() < 1e-8 * a / L      # the centroid strain: round-off only
        work = 0.5 * ((x1 - nodes).ravel() @ f)
        assert abs(work / exact - 1) < 1e-6          # k and gamma at x1: relative change ~ a / L


# ----------------------------------------------------------------------------------------------------------
# 2. tangent: Taylor tests

HS = (1e-2, 5e-3, 2.5e-3)


def _meshes():
    xe, el1 = single(distorted_hex(5, 0.12))
    nodes, el, _ = box((2, 2, 2))
    nodes = nodes + np.random.default_rng(6).uniform(-0.08, 0.08, nodes.shape)
    return {"hex": (xe, el1), "mesh": (nodes, el)}


MESHES = _meshes()


@pytest.mark.parametrize("mesh", list(MESHES))
@pytest.mark.parametrize("scale", [1e-6, 1e-4])
def test_taylor_elastic(mesh, scale):
    """Elastic, prestress sigma/E ~ 0.5 (initial-stress and rotation parts matter), start-of-increment
    hourglass forces, a random increment of relative size `scale`: the remainder of the full tangent
    (material + geometric + rotation + hourglass) falls as h^2 (measured orders 1.99-2.00)."""
    nodes, el = MESHES[mesh]
    rng = np.random.default_rng(7)
    prob = Static(nodes, el, card=dict(CARD, E=1000.0))
    prob.stress[:] = PRESTRESS
    prob.Q[:] = 20.0 * rng.standard_normal(prob.Q.shape)        # ~ k x 5 % of the element size
    x1 = nodes + scale * rng.standard_normal(nodes.shape)
    r, order, _, _ = prob.taylor(x1, rng.standard_normal(nodes.shape), HS)
    assert order.min() > 1.9, (r, order)


@pytest.mark.parametrize("mesh", list(MESHES))
@pytest.mark.parametrize("hourglass", [False, True])
def test_taylor_elastic_finite_rotation(mesh, hourglass):
    """A 30 degree rigid rotation in the increment (plus a strain of 1e-6): the tangent is exact at finite
    rotation, order 2 (measured 2.00): Omega = (I - W/2)^-1 dW (I + W/2)^-1, Bh turned by the half
    rotation, and the hourglass part with the change of gamma and k with x (with k gamma gamma^T
    alone, as in 2-D, the rotation's displacement times d gamma/dx made it first order, relative
    defect 0.10-0.13).  hourglass=False: E_n = 0, no hourglass stiffness."""
    nodes, el = MESHES[mesh]
    rng = np.random.default_rng(8)
    prob = Static(nodes, el, card=dict(CARD, E=1000.0))
    prob.stress[:] = PRESTRESS
    if hourglass:
        prob.Q[:] = 20.0 * rng.standard_normal(prob.Q.shape)
    else:
        prob.E[:] = 0.0
    c = nodes.mean(axis=0)
    x1 = c + (nodes - c) @ rotation([1.0, 2.0, -1.0], math.radians(30)).T + 1e-6 * rng.standard_normal(nodes.shape)
    r, order, _, _ = prob.taylor(x1, rng.standard_normal(nodes.shape), HS)
    assert order.min() > 1.9, (r, order)


def test_taylor_elastic_finite_increment():
    """A random increment of relative size 1e-2: the left-out derivatives (log map ~ d^2/4, half rotation
    ~ |de|) make the remainder first order for small h; its relative size |r| / (h |K dx|) is ~ 1e-2
    (measured 6.4e-3 at h = 2.5e-5)."""
    nodes, el = MESHES["mesh"]
    rng = np.random.default_rng(9)
    prob = Static(nodes, el, card=dict(CARD, E=1000.0))
    prob.stress[:] = PRESTRESS
    x1 = nodes + 1e-2 * rng.standard_normal(nodes.shape)
    r, order, rel, _ = prob.taylor(x1, rng.standard_normal(nodes.shape), (1e-4, 5e-5, 2.5e-5))
    assert 0.9 < order.min() and order.max() < 1.2, (r, order)
    assert rel < 1e-2, rel


@pytest.fixture(scope="module")
def cap_problem():
    """2x2x2 distorted mesh on the ring card's cap: hydrostatic-ish prestress 0.9 pb at ev_pl = 0.4, density 5,
    compressed by 1 % about its centre (every point on the cap, fixed single substep)."""
    from material_helpers import cap_geometry, ring_card
    from solver.material import update

    card = ring_card()
    nodes, el = MESHES["mesh"]
    prob = Static(nodes, el, card=card.to_dict(), point=lambda *a: update(*a, substeps=1), density=5.0)
    pb = cap_geometry(card, 0.4)[0]
    prob.ev[:] = 0.4
    prob.stress[:] = np.array([-0.9, -0.85, -0.95, 0.02, -0.01, 0.015]) * pb
    c = nodes.mean(axis=0)
    x1 = c + (nodes - c) * (1 - 1e-2)
    res, _, _ = prob.evaluate(x1)
    assert np.all(res.surface == 2) and np.all(res.status == 0)      # Surface.CAP
    return prob, x1, c


def test_taylor_dpc_cap_irrotational(cap_problem):
    """Full DPC material on the cap, a homogeneous symmetric perturbation (no spin: the rotation terms
    vanish): material C_alg + geometric + hourglass tangent give order 2 (measured 1.99, 1.99)."""
    prob, x1, c = cap_problem
    S = np.array([[0.3, 0.1, -0.2], [0.1, -0.5, 0.15], [-0.2, 0.15, 0.4]])
    r, order, _, same = prob.taylor(x1, (x1 - c) @ S.T, (1e-4, 5e-5, 2.5e-5))
    assert same
    assert order.min() > 1.9, (r, order)


def test_taylor_dpc_cap_generic(cap_problem):
    """Full DPC material on the cap, a random perturbation: d sigma / d(rotated sigma_n) is taken as the
    identity (exact only for elastic points), so the remainder tends to first order as h -> 0 (measured
    orders 1.37, 1.12), with a small relative defect (measured 5.9e-4 at h = 2.5e-5; |sigma|/E = 5.4e-3)."""
    prob, x1, _ = cap_problem
    rng = np.random.default_rng(10)
    r, order, rel, same = prob.taylor(x1, rng.standard_normal(x1.shape), (1e-4, 5e-5, 2.5e-5))
    assert same
    assert rel < 2e-3, (r, order, rel)


# ----------------------------------------------------------------------------------------------------------
# 3. objectivity

AXES = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 2.0, -1.0), (-0.3, 0.4, 0.9)]


@pytest.mark.parametrize("axis", AXES)
def test_rigid_rotation_one_increment(axis):
    """A stressed warped hex turned 30 degrees (and moved) in one increment: zero strain increment, dR equal to
    the rotation, stress and plastic strain rotated exactly."""
    xe, el = single(distorted_hex(3))
    R = rotation(axis, math.radians(30))
    c = xe.mean(axis=0)
    x1 = c + (xe - c) @ R.T + np.array([0.3, -0.1, 0.2])
    prob = Static(xe, el)
    prob.stress[:] = PRESTRESS
    prob.eps[:] = [0.01, -0.02, 0.005, 0.03, -0.01, 0.02]
    prob.evaluate(x1)
    assert np.abs(prob.kin["de"]).max() < 1e-15
    dR = np.empty((3, 3))
    strain_rotation(prob.kin["grad"][0].reshape(3, 3), np.empty(6), dR)
    assert np.abs(dR - R).max() < 1e-15
    S1 = R @ tensor(PRESTRESS) @ R.T
    assert np.abs(prob.kin["stress_rot"][0] - voigt(S1)).max() < 1e-12 * np.abs(PRESTRESS).max()
    E1 = R @ tensor(prob.eps[0], True) @ R.T
    assert np.abs(prob.kin["eps_rot"][0] - voigt(E1, True)).max() < 1e-15


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("lam", [0.5, 2.0, 3.0])
def test_uniaxial_stretch_gives_exact_log_strain(axis, lam):
    """Stretch lam along a rotated axis n in one increment: de = ln(lam) n (x) n; the same in three unequal
    steps sums to it."""
    xe, el = single(distorted_hex(1))
    n = np.asarray(axis) / np.linalg.norm(axis)
    c = xe.mean(axis=0)
    expect = voigt(math.log(lam) * np.outer(n, n), True)

    def stretch(s):
        return xe + (s - 1.0) * np.outer((xe - c) @ n, n)

    prob = Static(xe, el)
    prob.evaluate(stretch(lam))
    assert np.abs(prob.kin["de"][0] - expect).max() < 2e-15
    total = np.zeros(6)
    steps = [1.0, 1.0 + 0.2 * (lam - 1), 1.0 + 0.7 * (lam - 1), lam]
    for s0, s1 in zip(steps[:-1], steps[1:]):
        prob = Static(stretch(s0), el)
        prob.evaluate(stretch(s1))
        total += prob.kin["de"][0]
    assert np.abs(total - expect).max() < 4e-15


def test_simple_shear_follows_jaumann_rate_in_a_rotated_frame():
    """Simple shear to gamma = 2 in a plane turned by Q, hypoelastic: Q sigma_Jaumann Q^T (closed form
    sigma_12 = mu sin(gamma), sigma_11 = -sigma_22 = mu (1 - cos(gamma))), second-order in the step."""
    mu, lam = 100.0, 50.0
    Q = rotation([0.2, -0.5, 1.0], 0.7)
    errors = []
    for n in (200, 400):
        s = np.zeros(6)
        de, dR, out = np.empty(6), np.empty((3, 3)), np.empty(6)
        for k in range(n):
            F0 = Q @ (np.eye(3) + 2.0 * k / n * np.outer([1, 0, 0], [0, 1, 0])) @ Q.T
            F1 = Q @ (np.eye(3) + 2.0 * (k + 1) / n * np.outer([1, 0, 0], [0, 1, 0])) @ Q.T
            strain_rotation((F1 - F0) @ np.linalg.inv(0.5 * (F0 + F1)), de, dR)
            rotate(dR, s, False, out)
            tr = de[:3].sum()
            s = out.copy()
            s[:3] += lam * tr + 2 * mu * de[:3]
            s[3:] += mu * de[3:]
        g = 2.0
        local = np.array([[mu * (1 - math.cos(g)), mu * math.sin(g), 0.0],
                          [mu * math.sin(g), -mu * (1 - math.cos(g)), 0.0], [0.0, 0.0, 0.0]])
        errors.append(np.abs(s - voigt(Q @ local @ Q.T)).max() / mu)
    assert errors[0] < 1e-4
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.2, errors


def test_symmetric_eigensolver():
    """Jacobi: A = Q diag(lam) Q^T to round-off, Q orthonormal, also for repeated and tiny eigenvalues."""
    rng = np.random.default_rng(12)
    lam, Q = np.empty(3), np.empty((3, 3))
    cases = [rng.standard_normal((3, 3)) for _ in range(20)]
    R = rotation([1.0, 1.0, 0.3], 0.4)
    cases += [R @ np.diag([1e-3, 1e-3, -2e-3]) @ R.T, R @ np.diag([1e-300, 0.0, 0.0]) @ R.T, np.zeros((3, 3)),
              R @ np.diag([1.0, 1.0 + 1e-15, 1.0]) @ R.T, np.diag([1.0, 2.0, 3.0])]
    for A in cases:
        A = 0.5 * (A + A.T)
        symmetric_eigen(A, lam, Q)
        scale = max(np.abs(A).max(), 1e-300)
        assert np.abs(Q @ np.diag(lam) @ Q.T - A).max() <= 1e-15 * scale
        assert np.abs(Q.T @ Q - np.eye(3)).max() < 1e-15


# ----------------------------------------------------------------------------------------------------------
# 4. CSR pattern and the nodal block rotation


def test_pattern_blocks_and_positions():
    nodes, el, _ = box((2, 3, 1))
    indptr, indices, pos, diag = pattern(el, nodes.shape[0] + 1)      # one node in no element
    n = nodes.shape[0] + 1
    for i in range(n):
        rows = [indices[indptr[3 * i + c]:indptr[3 * i + c + 1]] for c in range(3)]
        assert np.array_equal(rows[0], rows[1]) and np.array_equal(rows[0], rows[2])
        assert np.array_equal(rows[0][1::3], rows[0][0::3] + 1) and np.array_equal(rows[0][2::3], rows[0][0::3] + 2)
        assert np.all(rows[0][0::3] % 3 == 0) and np.all(np.diff(rows[0]) > 0)
    assert np.array_equal(indices[diag], np.arange(3 * n))
    dofs = (3 * el[:, :, None] + np.arange(3)).reshape(el.shape[0], 24)
    row_of = np.repeat(np.arange(3 * n), np.diff(indptr))
    assert np.array_equal(indices[pos], np.broadcast_to(dofs[:, None, :], pos.shape))
    assert np.array_equal(row_of[pos], np.broadcast_to(dofs[:, :, None], pos.shape))


def test_rotate_blocks_against_dense():
    nodes, el, _ = box((2, 2, 1))
    n = nodes.shape[0]
    indptr, indices, _, _ = pattern(el, n)
    rng = np.random.default_rng(13)
    data = rng.standard_normal(indices.size)
    K = sp.csr_matrix((data, indices, indptr), shape=(3 * n, 3 * n)).toarray()
    T = np.array([rotation(rng.standard_normal(3), rng.uniform(0, math.pi)) for _ in range(n)])
    T[::5] = rng.standard_normal((len(T[::5]), 3, 3))               # any matrices, not only rotations
    mask = rng.random(n) < 0.5
    Tf = np.eye(3 * n)
    for i in np.flatnonzero(mask):
        Tf[3 * i:3 * i + 3, 3 * i:3 * i + 3] = T[i]
    rotate_blocks(indptr, indices, data, T, mask)
    out = sp.csr_matrix((data, indices, indptr), shape=(3 * n, 3 * n)).toarray()
    expect = Tf @ K @ Tf.T
    assert np.abs(out - expect).max() < 1e-14 * np.abs(expect).max()


# ----------------------------------------------------------------------------------------------------------
# 5. the thin wedge against the axisymmetric element


def _wedge_difference(dtheta):
    """Max differences of strain increment (relative), volume and nodal force between a 3-D wedge of angle
    dtheta and the axisymmetric element, under a finite field linear in (r, z)."""
    from solver.fe.assembly import assemble as assemble2, kinematics_pass as kinematics2, pattern as pattern2

    nr, nz = 3, 2
    r, z = np.meshgrid(np.linspace(4.0, 5.5, nr + 1), np.linspace(0.0, 1.2, nz + 1), indexing="ij")
    rz = np.column_stack([r.ravel(), z.ravel()])
    idx = np.arange(rz.shape[0]).reshape(nr + 1, nz + 1)
    rng = np.random.default_rng(14)
    inner = (idx[1:-1, 1:-1]).ravel()
    rz[inner] += rng.uniform(-0.1, 0.1, (inner.size, 2))
    quads = np.array([[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]]
                      for i in range(nr) for j in range(nz)], dtype=np.int64)
    # field: du_r = a r + b z + c, du_z = d r + e z + f (finite)
    du_r = 0.02 * rz[:, 0] + 0.01 * rz[:, 1] - 0.03
    du_z = -0.015 * rz[:, 0] - 0.08 * rz[:, 1] + 0.02
    rz1 = rz + np.column_stack([du_r, du_z])
    # the wedge: node k of the section at theta = -dtheta/2 (index k) and +dtheta/2 (index k + m)
    m = rz.shape[0]

    def wedge(p):
        th = np.repeat([-0.5 * dtheta, 0.5 * dtheta], m)
        rr, zz = np.tile(p[:, 0], 2), np.tile(p[:, 1], 2)
        return np.column_stack([rr * np.cos(th), rr * np.sin(th), zz])

    hexes = np.column_stack([quads[:, 0], quads[:, 1], quads[:, 1] + m, quads[:, 0] + m,
                             quads[:, 3], quads[:, 2], quads[:, 2] + m, quads[:, 3] + m])
    x0, x1 = wedge(rz), wedge(rz1)
    prob = Static(x0, hexes)
    _, f3, _ = prob.evaluate(x1)
    n = quads.shape[0]
    # axisymmetric
    de2, sr2, er2 = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    be2, bm2, V2, g2 = np.empty((n, 3, 4)), np.empty((n, 3, 4)), np.empty(n), np.empty((n, 5))
    kinematics2(rz, rz1, quads, np.zeros((n, 6)), np.zeros((n, 6)), de2, sr2, er2, be2, bm2, V2, g2)
    res2 = elastic.update(prob.arr, de2, sr2, np.zeros(n), er2, prob.rho)
    f2 = np.empty(rz.size)
    E, nu = elastic.young_poisson_many(*prob.arr[:4], prob.rho)
    _, _, pos2, _ = pattern2(quads, m)
    assemble2(rz, rz1, quads, be2, bm2, V2, g2, res2.stress, res2.tangent, sr2, np.zeros((n, 2)), E, nu, pos2,
              f2, np.zeros(1), np.empty((n, 2)), False)
    # the wedge's elements have theta = 0 at their centre: x = r, y = theta, z = z
    de3 = prob.kin["de"]
    cyl = de3[:, [0, 2, 1, 5]]                       # (rr, zz, theta theta, rz)
    d_strain = np.abs(cyl - de2[:, :4]).max() / np.abs(de2[:, :4]).max()
    d_shear = np.abs(de3[:, [3, 4]]).max()           # r-theta and theta-z: zero by symmetry
    # the chordal wedge's cross-section is a trapezoid: its volume is sin(dtheta)/dtheta of the sector's
    d_volume = np.abs(prob.kin["V"] / (V2 * math.sin(dtheta) / (2 * math.pi)) - 1).max()
    # nodal forces: the wedge's pair of nodes against the ring's, per radian, in (r, z) components
    f3 = f3.reshape(-1, 3)
    th = np.repeat([-0.5 * dtheta, 0.5 * dtheta], m)
    fr = (f3[:, 0] * np.cos(th) + f3[:, 1] * np.sin(th)).reshape(2, m).sum(axis=0)
    fz = f3[:, 2].reshape(2, m).sum(axis=0)
    f2 = f2.reshape(-1, 2) * dtheta / (2 * math.pi)
    d_force = np.abs(np.column_stack([fr, fz]) - f2).max() / np.abs(f2).max()
    return d_strain, d_shear, d_volume, d_force


def test_thin_wedge_matches_axisymmetric_element():
    """A 2 degree wedge of a distorted ring section (one hex through the angle) under a finite field linear in
    (r, z): strain increments (rr, zz, theta theta, rz) and nodal forces per radian agree with the
    axisymmetric element to O(angle^2) (measured at 2 deg: strain 4.8e-5 relative, force 2.0e-4, the
    latter mostly the chordal cross-section's area, 1 - sin(dtheta)/dtheta = 2.0e-4; both fall 4.0x at
    1 deg); the r-theta and theta-z shears vanish, and the volume is sin(dtheta)/dtheta of the ring's
    sector exactly."""
    d2 = np.array(_wedge_difference(math.radians(2.0)))
    d1 = np.array(_wedge_difference(math.radians(1.0)))
    assert d2[1] < 1e-15 and d1[1] < 1e-15
    assert d2[2] < 1e-13 and d1[2] < 1e-13
    assert d2[0] < 1e-4 and d2[3] < 3e-4
    ratio = d2[[0, 3]] / d1[[0, 3]]
    assert np.all((3.9 < ratio) & (ratio < 4.1)), ratio
