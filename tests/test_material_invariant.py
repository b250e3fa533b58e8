"""The K = 1 return in invariant space (solver.material.invariant).

The scalar root must solve all four invariant-space equations; the
hand-reduced tangent must equal the solution of the full 4 x 4 system and the
finite-difference derivative of the return.  test_material_tangent.py checks
the whole update's tangent; this checks the pieces, and that the cap and shear
returns of a K = 1 card take this path (root found and resolved to the
tensor-space tolerance) rather than the tensor-space fallback.
"""
import math

import numpy as np
import pytest

from solver.material import Surface, pack, pressure_and_mises
from solver.material.invariant import ROOT_FOUND, chain_tangent, reduced_root
from solver.material.kernels import REL_TOL
from solver.material.surfaces import cap_position, elastic_stiffness, stress_invariants, surface_terms

from material_helpers import cap_geometry, hydrostatic, ring_card

EV = 0.4
DENSITY = 5.0
CAP = int(Surface.CAP)
SHEAR = int(Surface.SHEAR)


def setting(card):
    d = card.parameter("d", DENSITY)
    beta = math.radians(card.parameter("beta", DENSITY))
    R = card.parameter("R", DENSITY)
    D = np.empty((6, 6))
    Kb, G = elastic_stiffness(card.parameter("E", DENSITY), card.parameter("nu", DENSITY), D)
    return dict(d=d, tanb=math.tan(beta), cosb=math.cos(beta), R=R, alpha=card.alpha, Kb=Kb, G=G, D=D)


def trial_states(card):
    """(regime, sig_tr) pairs outside the surface: compressive on the cap, deviatoric on the shear line."""
    pb, pa, Y, p_tan, p_apex = cap_geometry(card, EV)
    rng = np.random.default_rng(7)
    states = []
    for _ in range(20):
        sig = hydrostatic(rng.uniform(0.9, 1.3) * pb)
        sig += rng.uniform(-0.3, 0.3, 6) * pb
        states.append((CAP, sig))
    for _ in range(20):
        sig = hydrostatic(rng.uniform(0.0, 0.8) * p_tan + 0.1 * p_apex)
        dev = rng.normal(size=6)
        dev[:3] -= dev[:3].mean()
        states.append((SHEAR, sig + rng.uniform(1.5, 4.0) * Y * dev / np.linalg.norm(dev)))
    return states


def solve(card, s, regime, sig_tr):
    p_tr, q_tr, t_tr = stress_invariants(sig_tr, 1.0)
    arrays = pack(card)
    pb, pa, dpa = cap_position(EV, s["d"], s["tanb"], s["R"], arrays.scalars, arrays.hard_x, arrays.hard_y)
    scale = max(np.abs(sig_tr[:3]).sum() + q_tr, pb, s["d"], 1.0)
    out = reduced_root(regime, EV, pa, dpa, p_tr, t_tr, s["Kb"], s["G"], s["d"], s["tanb"], s["cosb"],
                       s["R"], s["alpha"], arrays.scalars, arrays.hard_x, arrays.hard_y,
                       0.01 * REL_TOL * scale)
    return out, (p_tr, t_tr), scale


def returned_stress(sig_tr, p_tr, t_tr, p, t):
    S_tr = sig_tr.copy()
    S_tr[:3] += p_tr
    sig = S_tr * (t / t_tr)
    sig[:3] -= p
    return sig


@pytest.fixture(scope="module")
def card():
    return ring_card(R=0.88, alpha=0.09, E=1e4, nu=0.3)


def test_root_solves_the_four_equations(card):
    s = setting(card)
    for regime, sig_tr in trial_states(card):
        (code, ev, p, t, dlam, f, pa, dpa, _), (p_tr, t_tr), scale = solve(card, s, regime, sig_tr)
        # every one of these returns takes the invariant-space path, not the tensor fallback
        assert code == ROOT_FOUND, regime
        assert abs(f) <= REL_TOL * scale, (regime, f)
        F, F_p, F_t, F_pa, G_p, G_t, *_ = surface_terms(regime, p, t, pa, s["d"], s["tanb"], s["cosb"],
                                                        s["R"], s["alpha"])
        assert dlam > 0 and ev != EV
        residuals = np.array([p - p_tr + s["Kb"] * dlam * G_p, t - t_tr + 3 * s["G"] * dlam * G_t, F,
                              s["Kb"] * (ev - EV - dlam * G_p)])
        assert np.abs(residuals).max() <= 1e-9 * scale, (regime, residuals)


def test_reduced_tangent_equals_4x4_solve_and_finite_differences(card):
    s = setting(card)
    D = s["D"]
    for regime, sig_tr in trial_states(card):
        (code, ev, p, t, dlam, f, pa, dpa, _), (p_tr, t_tr), scale = solve(card, s, regime, sig_tr)
        assert code == ROOT_FOUND, regime
        M = np.zeros((7, 6))
        assert chain_tangent(regime, p, t, dlam, pa, dpa, sig_tr, p_tr, t_tr, s["Kb"], s["G"], s["d"],
                             s["tanb"], s["cosb"], s["R"], s["alpha"], 1e-13 * scale, M, D.copy(),
                             np.empty(6), np.empty(6))
        # the full 4 x 4 system: J dz = e for unit p_tr, t_tr, ev_pl_n
        F, F_p, F_t, F_pa, G_p, G_t, G_pp, G_pt, G_tt, _ = surface_terms(
            regime, p, t, pa, s["d"], s["tanb"], s["cosb"], s["R"], s["alpha"])
        Kb, G3 = s["Kb"], 3 * s["G"]
        J = np.array([
            [1 + Kb * dlam * G_pp, Kb * dlam * G_pt, Kb * G_p, -Kb * dlam * G_pp * dpa],
            [G3 * dlam * G_pt, 1 + G3 * dlam * G_tt, G3 * G_t, -G3 * dlam * G_pt * dpa],
            [F_p, F_t, 0.0, F_pa * dpa],
            [-dlam * G_pp, -dlam * G_pt, -G_p, 1 + dlam * G_pp * dpa]])
        Z = np.linalg.solve(J, np.eye(4)[:, [0, 1, 3]])
        # finite differences of the return with respect to the trial stress, chained with D
        h = 1e-7 * scale
        dsig = np.empty((7, 6))
        for k in range(6):
            col = []
            for sign in (1, -1):
                pert = sig_tr.copy()
                pert[k] += sign * h
                (c2, ev2, p2, t2, *_), (pt2, tt2), _ = solve(card, s, regime, pert)
                assert c2 == ROOT_FOUND
                col.append(np.r_[returned_stress(pert, pt2, tt2, p2, t2), ev2])
            dsig[:, k] = (col[0] - col[1]) / (2 * h)
        expected = dsig @ D
        assert np.allclose(M, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max()), (regime, M - expected)
        # the responses of p and ev_pl to p_tr agree with the 4 x 4 solve (z = p, t, dlam, ev_pl)
        hydro = -np.r_[1.0, 1.0, 1.0, 0.0, 0.0, 0.0]     # d sigma_tr for a unit rise of p_tr
        assert -(dsig[:3] @ hydro).sum() / 3 == pytest.approx(Z[0, 0], rel=1e-5, abs=1e-9)
        assert dsig[6] @ hydro == pytest.approx(Z[3, 0], rel=1e-5, abs=1e-12)


def test_array_p_q_agree_with_the_kernels_invariants():
    """The result fields' p, q (numpy, over arrays) and the return mapping's (numba, per point) are
    two implementations of one definition: they agree to round-off on general stresses."""
    rng = np.random.default_rng(11)
    stress = rng.normal(scale=50.0, size=(200, 6)) + hydrostatic(rng.uniform(-20.0, 300.0))
    stress[:20, 3:] = 0.0                       # axisymmetric-like and nearly hydrostatic states too
    stress[20:40] = hydrostatic(1.0)[None, :] * rng.uniform(1.0, 500.0, (20, 1)) + 1e-9 * stress[20:40]
    p, q = pressure_and_mises(stress)
    kernel = np.array([stress_invariants(s, 1.0)[:2] for s in stress])
    scale = np.abs(stress).max(axis=1)
    np.testing.assert_array_equal(p, kernel[:, 0])              # the same sum, the same bits
    assert np.all(np.abs(q - kernel[:, 1]) <= 1e-15 * scale)     # J2 summed in another order
    assert pressure_and_mises(stress[:3].reshape(3, 1, 6))[1].shape == (3, 1)
