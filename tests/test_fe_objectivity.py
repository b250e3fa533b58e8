"""Objectivity of the midpoint (Hughes-Winget) update: rigid rotation and simple shear (Jaumann rate)."""
import math

import numpy as np

from solver.fe.kinematics import log_map, rotate, strain_rotation


def gradient_of_motion(F0, F1):
    """Midpoint gradient G = (F1 - F0) ((F0 + F1)/2)^-1 of a homogeneous in-plane motion x = F X."""
    return (F1 - F0) @ np.linalg.inv(0.5 * (F0 + F1))


def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def hypoelastic_step(stress, de, mu, lam):
    """sigma += lam tr(de) I + 2 mu de (Voigt, engineering shear in de)."""
    out = stress.copy()
    tr = de[0] + de[1] + de[2]
    out[:3] += lam * tr + 2 * mu * de[:3]
    out[3:] += mu * de[3:]
    return out


def test_rigid_rotation_rotates_stress_exactly():
    """A stressed element turned through 90 degrees in 7 unequal steps: zero strain increments,
    invariants kept and the tensor rotated, to round-off."""
    s0 = np.array([-120.0, -40.0, -70.0, 25.0, 0.0, 0.0])    # rr, zz, theta, rz
    angles = np.cumsum([0.0, 0.3, 0.05, 0.2, 0.4, 0.17, 0.25, math.pi / 2 - 1.37])
    de, dR, s = np.empty(6), np.empty((2, 2)), s0.copy()
    for a0, a1 in zip(angles[:-1], angles[1:]):
        strain_rotation(gradient_of_motion(rot(a0), rot(a1)), 0.0, de, dR)
        assert np.abs(de).max() < 1e-15
        out = np.empty(6)
        rotate(dR, s, False, out)
        s = out
    S0 = np.array([[s0[0], s0[3]], [s0[3], s0[1]]])
    expect = rot(math.pi / 2) @ S0 @ rot(math.pi / 2).T
    assert np.allclose([s[0], s[1], s[3]], [expect[0, 0], expect[1, 1], expect[0, 1]], rtol=0, atol=1e-12)
    assert s[2] == s0[2]
    # invariants: trace and determinant of the in-plane block
    assert abs((s[0] + s[1]) - (s0[0] + s0[1])) < 1e-12
    assert abs((s[0] * s[1] - s[3] ** 2) - (s0[0] * s0[1] - s0[3] ** 2)) < 1e-9


def test_coaxial_stretch_accumulates_exact_log_strain():
    """Stretch lambda = 0.5 in 3 unequal steps: the strain increments sum to ln(0.5) exactly."""
    lams = [1.0, 0.9, 0.6, 0.5]
    de, dR, total = np.empty(6), np.empty((2, 2)), np.zeros(6)
    for l0, l1 in zip(lams[:-1], lams[1:]):
        F0, F1 = np.diag([1.0, l0]), np.diag([1.0, l1])
        d_theta = 2 * (l1 - l0) / (l1 + l0)    # midpoint hoop strain of the same stretch
        strain_rotation(gradient_of_motion(F0, F1), d_theta, de, dR)
        total += de
    assert abs(total[1] - math.log(0.5)) < 1e-14
    assert abs(total[2] - math.log(0.5)) < 1e-14
    assert abs(total[0]) < 1e-15 and abs(total[3]) < 1e-15
    assert abs(log_map(2 * (2.0 - 1) / (2.0 + 1)) - math.log(2.0)) < 1e-15


def test_simple_shear_follows_jaumann_rate():
    """Simple shear x = X + gamma Y to gamma = 2 with a hypoelastic material: sigma_xy = mu sin(gamma),
    sigma_xx = -sigma_yy = mu (1 - cos(gamma)) (the Jaumann rate's closed form), second-order
    accurate in the increment size."""
    mu, lam = 100.0, 50.0
    errors = []
    for n in (200, 400):
        s = np.zeros(6)
        de, dR, out = np.empty(6), np.empty((2, 2)), np.empty(6)
        for k in range(n):
            g0, g1 = 2.0 * k / n, 2.0 * (k + 1) / n
            F0, F1 = np.array([[1.0, g0], [0.0, 1.0]]), np.array([[1.0, g1], [0.0, 1.0]])
            strain_rotation(gradient_of_motion(F0, F1), 0.0, de, dR)
            rotate(dR, s, False, out)
            s = hypoelastic_step(out, de, mu, lam)
        g = 2.0
        expect = np.array([mu * (1 - math.cos(g)), -mu * (1 - math.cos(g)), mu * math.sin(g)])
        errors.append(np.abs(np.array([s[0], s[1], s[3]]) - expect).max() / mu)
    assert errors[0] < 1e-4
    order = math.log(errors[0] / errors[1], 2)
    assert 1.8 < order < 2.2, (errors, order)


def test_element_rigid_rotation_through_kinematics_pass():
    """The element path (uniform-strain gradients, midpoint rule): a distorted quad turned through
    60 degrees about its centre in one increment has zero in-plane strain increments, and its
    stress is rotated exactly; only the hoop strain (the radius of the material changes) remains."""
    from solver.fe.assembly import kinematics_pass
    x0 = np.array([[5.0, 1.0], [6.2, 1.1], [6.0, 2.3], [4.9, 1.9]])
    c = x0.mean(axis=0)
    Q = rot(math.pi / 3)
    x1 = c + (x0 - c) @ Q.T
    el = np.array([[0, 1, 2, 3]], dtype=np.int64)
    s0 = np.array([[-120.0, -40.0, -70.0, 25.0, 0.0, 0.0]])
    out = [np.empty((1, 6)) for _ in range(3)] + [np.empty((1, 3, 4)), np.empty((1, 3, 4)), np.empty(1),
                                                  np.empty((1, 5))]
    de, sr = out[0], out[1]
    kinematics_pass(x0, x1, el, s0, np.zeros((1, 6)), *out)
    assert np.abs(de[0, [0, 1, 3]]).max() < 1e-14
    assert de[0, 2] != 0.0
    S0 = np.array([[s0[0, 0], s0[0, 3]], [s0[0, 3], s0[0, 1]]])
    expect = Q @ S0 @ Q.T
    assert np.allclose([sr[0, 0], sr[0, 1], sr[0, 3]], [expect[0, 0], expect[1, 1], expect[0, 1]],
                       rtol=0, atol=1e-12)
