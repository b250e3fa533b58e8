"""The seed's ring pressed double-action with friction (R, alpha) = (0.88, 0.09), on coarse meshes.

Checks: mass conservation, mirror symmetry about mid-height, where the density
is highest and lowest, Janssen-type decay of the axial stress, and (slow)
convergence with increment size and mesh size.
"""
import dataclasses
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from solver.fe.case import load_case
from solver.fe.mesh import build_mesh, element_centre
from solver.fe.solve import solve

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "config" / "cases" / "ring.yaml"


def ring_case(size=1.0, force=1e-6, displacement=1e-5, initial=0.01, maximum=0.05, growth=True):
    case = load_case(RING)
    tol = dataclasses.replace(case.increments.tolerances, force=force, displacement=displacement)
    inc = dataclasses.replace(case.increments, tolerances=tol, initial=initial, maximum=maximum)
    return dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=size), increments=inc)


@lru_cache(maxsize=None)
def ring(size=1.0):
    case = ring_case(size)
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    assert sol.status == "converged", sol.message
    return case, mesh, sol


def shoelace_volume(nodes, elements):
    """360-degree volume of each quad by Pappus: 2 pi * centroid radius * area (polygon formulas)."""
    r, z = nodes[elements, 0], nodes[elements, 1]
    r1, z1 = np.roll(r, -1, axis=1), np.roll(z, -1, axis=1)
    cross = r * z1 - r1 * z
    area = 0.5 * cross.sum(axis=1)
    rc = ((r + r1) * cross).sum(axis=1) / (6.0 * area)
    return 2.0 * math.pi * rc * area


def test_mass_conservation():
    case, mesh, sol = ring()
    V = shoelace_volume(sol.nodes_final, mesh.elements)
    mass = case.material.fill_density * shoelace_volume(mesh.nodes, mesh.elements).sum()
    mean = (sol.density * V).sum() / V.sum()
    assert abs(mean / (mass / V.sum()) - 1.0) < 1e-9
    # the final volume is the die cavity between the punches' final faces
    col = case.columns[0]
    cavity = math.pi * (col.r1 ** 2 - col.r0 ** 2) * (col.final_hi - col.final_lo)
    assert abs(V.sum() / cavity - 1.0) < 1e-9


def test_mirror_symmetry_about_mid_height():
    case, mesh, sol = ring()
    col = case.columns[0]
    c0 = element_centre(mesh.nodes, mesh.elements)
    mirrored = np.column_stack([c0[:, 0], col.fill_lo + col.fill_hi - c0[:, 1]])
    d = ((c0[None, :, :] - mirrored[:, None, :]) ** 2).sum(axis=2)
    partner = d.argmin(axis=1)
    assert np.allclose(d[np.arange(len(partner)), partner], 0.0, atol=1e-18)
    assert np.abs(sol.density - sol.density[partner]).max() < 1e-8 * sol.density.max()
    assert np.abs(sol.stress[:, 1] - sol.stress[partner, 1]).max() < 1e-6 * np.abs(sol.stress[:, 1]).max()


def test_density_highest_at_punch_die_corners_lowest_at_mid_height():
    case, mesh, sol = ring()
    col = case.columns[0]
    c = element_centre(sol.nodes_final, mesh.elements)
    h = case.mesh.size
    i, j = np.argmax(sol.density), np.argmin(sol.density)
    # highest: in an element touching the die wall and a punch face (upper or lower corner)
    assert c[i, 0] > col.r1 - h
    assert min(abs(c[i, 1] - col.final_lo), abs(c[i, 1] - col.final_hi)) < h
    # lowest: at mid-height (within one element)
    assert abs(c[j, 1] - 0.5 * (col.final_lo + col.final_hi)) < h
    # and the mid-height row is on average the least dense row
    rows = np.round(element_centre(mesh.nodes, mesh.elements)[:, 1], 9)   # element rows at fill
    means = {z: sol.density[rows == z].mean() for z in np.unique(rows)}
    assert abs(min(means, key=means.get) - 0.5 * (col.fill_lo + col.fill_hi)) < 2 * h


def test_janssen_decay_of_axial_stress():
    """Section-mean axial stress decays away from the punches; the decay rate of ln(sigma_z)
    agrees with Janssen's 4 mu Kr / D_h (hydraulic diameter D_outer - D_inner, Kr the FE's
    own mean sigma_r/sigma_z) to within 25 % -- a qualitative check of the friction."""
    case, mesh, sol = ring()
    col = case.columns[0]
    c = element_centre(sol.nodes_final, mesh.elements)
    rows = np.round(element_centre(mesh.nodes, mesh.elements)[:, 1], 9)   # element rows at fill
    zs = np.unique(rows)
    upper = zs[zs > 0.5 * (col.fill_lo + col.fill_hi)]
    sz = np.array([-sol.stress[rows == z, 1].mean() for z in upper])
    sr = np.array([-sol.stress[rows == z, 0].mean() for z in upper])
    x = col.final_hi - np.array([c[rows == z, 1].mean() for z in upper])   # distance from the upper punch
    order = np.argsort(x)
    assert np.all(np.diff(sz[order]) < 0)      # monotone decay toward mid-height
    slope = np.polyfit(x, np.log(sz), 1)[0]
    kr = (sr / sz).mean()
    janssen = 4 * 0.17 * kr / (2 * (col.r1 - col.r0))
    print(f"decay rate {-slope:.4f} 1/mm, Janssen 4 mu Kr/D_h = {janssen:.4f} 1/mm (Kr = {kr:.3f})")
    assert 0.75 < -slope / janssen < 1.25


def test_punch_forces_balance_and_history():
    case, mesh, sol = ring()
    assert sol.punch_force.shape == (sol.n_increments, 2)
    assert np.all(sol.punch_force[-1] > 0)
    # double action with a symmetric part: both punches carry the same force
    assert abs(sol.punch_force[-1, 0] / sol.punch_force[-1, 1] - 1) < 1e-8
    assert np.allclose(sol.punch_displacement[-1], [7.75, 7.75])


def test_convergence_with_increment_size():
    """Halving the (fixed) increment: density change falls about as dt^p; p printed."""
    dens = []
    for n in (10, 20, 40):
        case = ring_case(1.0, initial=1.0 / n, maximum=1.0 / n)
        case = dataclasses.replace(case, increments=dataclasses.replace(case.increments, minimum=1e-6))
        sol = solve(case, build_mesh(case))
        assert sol.status == "converged"
        dens.append(sol.density)
    d1 = np.abs(dens[0] - dens[1]).max()
    d2 = np.abs(dens[1] - dens[2]).max()
    p = math.log(d1 / d2, 2)
    print(f"max density change 1/10 -> 1/20: {d1:.3e}, 1/20 -> 1/40: {d2:.3e}, order {p:.2f}")
    assert d2 < d1 and p > 0.8


@pytest.mark.slow
def test_mesh_convergence():
    """Nested meshes 1.0 -> 0.5 -> 0.25 mm: the density of each coarse-element block (fill mass
    over current volume of the fine elements it contains -- a quantity every mesh defines) converges
    in the volume-weighted RMS; the observed order is printed.  (The largest block change does not
    converge: the tied-punch/wall corners are singular, where the peak density keeps rising.)"""
    blocks, peaks = [], []
    for size in (1.0, 0.5, 0.25):
        case, mesh, sol = ring(size)
        col = case.columns[0]
        c0 = element_centre(mesh.nodes, mesh.elements)
        i = np.floor((c0[:, 0] - col.r0) / ((col.r1 - col.r0) / 4)).astype(int)
        j = np.floor((c0[:, 1] - col.fill_lo) / ((col.fill_hi - col.fill_lo) / 31)).astype(int)
        key = i * 31 + j
        V0 = shoelace_volume(mesh.nodes, mesh.elements)
        V = shoelace_volume(sol.nodes_final, mesh.elements)
        rho = case.material.fill_density * np.bincount(key, V0, 124) / np.bincount(key, V, 124)
        blocks.append((rho, np.bincount(key, V, 124)))
        peaks.append(sol.density.max())
    def rms(a, b):
        return math.sqrt(((a[0] - b[0]) ** 2 * b[1]).sum() / b[1].sum())
    d1, d2 = rms(blocks[0], blocks[1]), rms(blocks[1], blocks[2])
    m1, m2 = np.abs(blocks[0][0] - blocks[1][0]).max(), np.abs(blocks[1][0] - blocks[2][0]).max()
    print(f"block density RMS change 1.0->0.5: {d1:.3e}, 0.5->0.25: {d2:.3e} g/cm3, order {math.log2(d1 / d2):.2f};"
          f" largest block change {m1:.3e}, {m2:.3e}; peak element density {peaks}")
    assert d2 < 0.75 * d1


def _pressed(case, mesh):
    """Run a case through the solver's driver object, to inspect the tooling's final state."""
    import time as _t

    from solver.fe.solve import _Run
    run = _Run(case, mesh, None, None, _t.perf_counter())
    run.press()
    return run


@pytest.mark.parametrize("punch, elastic_slip", [("tied", 0.0), (0.1, 0.0), ("tied", None), (0.1, None)])
def test_contact_constraints_hold_exactly(punch, elastic_slip):
    """Exact-constraint contact: no penetration, slipping nodes carry mu N, stuck nodes at most mu N
    (walls, and with punch friction 0.1 also the punch faces, where the radial slip is resisted);
    with exact stick (elastic_slip 0) and the default elastic slip, where s is the fraction of mu N
    a node carries, |s| <= 1, and nothing is stuck exactly."""
    from solver.fe.contact import GAP_TOL
    case = ring_case(1.0)
    es = case.friction.elastic_slip if elastic_slip is None else elastic_slip
    case = dataclasses.replace(case, friction=dataclasses.replace(case.friction, punch=punch, elastic_slip=es))
    mesh = build_mesh(case)
    run = _pressed(case, mesh)
    fr, f, x = run.tooling.fr, run.f_n, run.x_n
    wall = fr.can_separate
    r = x[fr.node, 0]
    act = wall & fr.active
    assert np.all(r[act] == fr.normal_pos[act])
    assert np.all(fr.side[wall] * (r[wall] - fr.normal_pos[wall]) <= GAP_TOL)
    N = -fr.side * f[fr.ndof]
    T = f[fr.tdof]
    act = act | (fr.kind == "punch")
    slip = act & ~fr.stick & (fr.s != 0)
    stick = act & fr.stick
    if punch != "tied":
        assert (fr.kind[slip] == "punch").sum() + (fr.kind[stick] == "punch").sum() > 0
    print(f"wall nodes {wall.sum()}: in contact {act.sum()}, slipping {slip.sum()}, stuck {stick.sum()}")
    assert slip.sum() > 0
    assert np.all(N[act] > 0)
    # Coulomb on slipping nodes holds to the Newton force tolerance (1e-6 of the mean nodal force)
    fscale = np.abs(f).sum() / np.count_nonzero(f)
    err = np.abs(T[slip] + fr.s[slip] * fr.mu[slip] * N[slip]).max() / fscale
    print(f"largest Coulomb defect on slipping nodes: {err:.2e} of the mean nodal force")
    assert err <= case.increments.tolerances.force
    assert np.all(np.abs(T[stick]) <= fr.mu[stick] * N[stick] * (1 + 1e-9))
    if es > 0:
        assert np.all(np.abs(fr.s[act]) <= 1.0) and not stick.any()


def _failed(sol, words):
    assert sol.status == "failed"
    assert all(w in sol.message for w in words), sol.message
    assert sol.density.shape == (sol.stress.shape[0],)
    assert sol.time.shape[0] == sol.n_increments == sol.punch_force.shape[0]


def test_failure_wall_clock_limit():
    case = dataclasses.replace(ring_case(1.0), time_limit_s=1e-4)
    _failed(solve(case, build_mesh(case)), ["wall-clock limit", "time_limit_s"])


def test_failure_theoretical_density_keeps_last_increment():
    """Pressing the ring to a compression ratio of 3 (mean 9.6 g/cm3 > 7.85) must stop with a reason."""
    case = ring_case(2.0)
    col = dataclasses.replace(case.columns[0], final_lo=31.0 / 3, final_hi=62.0 / 3)
    case = dataclasses.replace(case, columns=(col,))
    sol = solve(case, build_mesh(case))
    _failed(sol, ["minimum increment", "theoretical density"])
    assert sol.n_increments > 0 and np.all(np.isfinite(sol.density))
    assert sol.density_pl.max() < case.material.theoretical_density
    assert sol.density_pl.max() > 0.95 * case.material.theoretical_density   # it stopped close to it


def test_failure_distorted_element(monkeypatch):
    import solver.fe.solve as fe_solve
    monkeypatch.setattr(fe_solve, "JACOBIAN_RATIO_MIN", 0.9)   # any 10 % compaction counts as distorted
    case = ring_case(2.0)
    _failed(solve(case, build_mesh(case)), ["distorted", "jacobian ratio"])


def test_failure_newton_budget_names_the_contact_set_changes():
    """A Newton budget spent partly on contact/friction set changes says so: the old message,
    "Newton did not converge in 1 iterations", hid that the budget had grown by one per change
    (the 3-D lug's corner ran out of it while every solve between the changes converged).  Exact
    stick: its friction's first slips are set changes (elastic slip has none in pressing)."""
    case = ring_case(2.0)
    case = dataclasses.replace(case, increments=dataclasses.replace(case.increments, max_newton=1),
                               friction=dataclasses.replace(case.friction, elastic_slip=0.0))
    sol = solve(case, build_mesh(case))
    _failed(sol, ["Newton did not converge in ", "max_newton 1 plus one per contact/friction set change"])
    iterations = int(sol.message.split("Newton did not converge in ")[1].split(" iterations")[0])
    changes = int(sol.message.split("of which there were ")[1].split(")")[0])
    assert changes >= 1 and iterations == 1 + changes, sol.message


def test_newton_budget_message_when_the_set_did_not_settle():
    from solver.fe.solve import _no_convergence

    msg = _no_convergence(14, 12, 2, 2, 0.19)
    assert msg.startswith("Newton did not converge in 14 iterations (residual 1.90e-01 of the force scale; ")
    assert msg.endswith("2 time(s) the iterate converged and the contact/friction set then changed, so the set "
                        "did not settle rather than the equilibrium")
    assert _no_convergence(12, 12, 0, 0, 0.19) == "Newton did not converge in 12 iterations (residual 1.90e-01 of " \
        "the force scale)"


def test_unloading_spring_back():
    """Unloading: the upper punch retracts 3 % of the height; the compact springs back a little
    (elastically, so far less than the punch travel), the upper punch force falls to zero, and mass
    is conserved."""
    case = dataclasses.replace(ring_case(1.0, force=1e-6, displacement=1e-5), steps=("pressing", "unloading"))
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    assert sol.status == "converged", sol.message
    assert sol.time[-1] == 2.0
    pressed = sol.punch_force[np.searchsorted(sol.time, 1.0), 1]
    assert abs(sol.punch_force[-1, 1]) < 1e-9 * pressed
    col = case.columns[0]
    top = mesh.node_sets["punch_upper_0"]
    rise = sol.nodes_final[top, 1].max() - col.final_hi
    print(f"spring-back of the top face: {rise:.4f} mm (punch retracted {0.03 * 15.5:.3f} mm)")
    assert 0 < rise < 0.25 * 0.03 * (col.final_hi - col.final_lo)
    V = shoelace_volume(sol.nodes_final, mesh.elements)
    mass = case.material.fill_density * shoelace_volume(mesh.nodes, mesh.elements).sum()
    assert abs((sol.density * V).sum() / mass - 1) < 1e-9

def test_deterministic():
    """Same inputs, same outputs, bit for bit."""
    case = ring_case(2.0)
    mesh = build_mesh(case)
    a, b = solve(case, mesh), solve(case, mesh)
    for name in ("nodes_final", "density", "stress", "ev_pl", "punch_force", "time"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.n_newton_iterations == b.n_newton_iterations


SEARCH_CORNERS = [(0.01, 0.01), (0.01, 0.22), (1.5, 0.01), (1.5, 0.22), (0.3, 0.05), (0.88, 0.09)]


@pytest.mark.parametrize("R, alpha", SEARCH_CORNERS)
def test_search_space_corners_coarse(R, alpha):
    """The dissertation's search space (R 0.01-1.5, alpha 0.01-0.22, beta 77.1) on the coarse ring."""
    case = dataclasses.replace(ring_case(1.0, force=5e-3, displacement=1e-2), time_limit_s=120.0)
    case = dataclasses.replace(case, material=case.material.with_values(R=R, alpha=alpha))
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    assert sol.status == "converged", sol.message
    # mass: at small R the cap pulls the powder off the walls, so the final volume may be below
    # the die cavity; the mean density is the fill mass over the final volume either way
    V = shoelace_volume(sol.nodes_final, mesh.elements)
    mass = 3.2 * shoelace_volume(mesh.nodes, mesh.elements).sum()
    assert abs((sol.density * V).sum() / mass - 1) < 1e-9
    assert np.all(sol.jacobian_ratio > 0.02)


@pytest.mark.slow
@pytest.mark.parametrize("R, alpha", SEARCH_CORNERS + [(0.7, 0.15), (1.2, 0.05), (0.1, 0.1)])
def test_search_space_default_mesh(R, alpha):
    """The same sweep on the default ring mesh (2032 elements): converged, or failed with a reason."""
    case = dataclasses.replace(load_case(RING), time_limit_s=300.0)
    case = dataclasses.replace(case, material=case.material.with_values(R=R, alpha=alpha))
    sol = solve(case, build_mesh(case))
    print(f"R {R} alpha {alpha}: {sol.status} ({sol.message}), {sol.n_increments} increments, "
          f"{sol.n_newton_iterations} iterations, {sol.wall_time_s:.1f} s")
    assert sol.status == "converged" or (sol.status == "failed" and len(sol.message) > 20)


def test_multilevel_hub_side_faces():
    """The bundled hub (3 columns, 6 punches, moving side faces) on a coarse mesh: converges, conserves
    mass, and no node crosses the side face of a neighbouring punch."""
    from solver.fe.contact import GAP_TOL
    case = load_case(ROOT / "config" / "cases" / "hub.yaml")
    case = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=1.0))
    mesh = build_mesh(case)
    run = _pressed(case, mesh)
    sol = run.solution("converged", "")
    V = shoelace_volume(sol.nodes_final, mesh.elements)
    mass = case.material.fill_density * shoelace_volume(mesh.nodes, mesh.elements).sum()
    assert abs((sol.density * V).sum() / mass - 1) < 1e-9
    for sf in mesh.side_faces:
        side = 1.0 if sf.tool_outside else -1.0
        assert np.all(side * (sol.nodes_final[sf.nodes, 0] - sf.r) <= GAP_TOL)
    # each level is pressed at the same compression ratio: mean densities close to 3.2 x 2.1
    for k in range(len(case.columns)):
        sel = mesh.element_column == k
        mean = (sol.density[sel] * V[sel]).sum() / V[sel].sum()
        assert abs(mean / (3.2 * 2.1) - 1) < 0.03, (k, mean)
