"""Elastic slip of the axisymmetric tooling's friction (``friction.elastic_slip``, solver.fe.contact).

- node by node: a die node sticking within gamma carries k_t x slip, k_t = mu N / gamma, with the
  tangent k_t on its tangential dof; beyond gamma it slides with mu N against the slip (exact to
  round-off), and a tied punch face still holds its nodes exactly;
- the ring through pressing and unloading: every wall node in contact carries at most mu N, those
  within gamma exactly k_t x elastic slip, and some stick within gamma;
- elastic_slip -> 0 is exact stick: in the same increments the pressed ring approaches the
  exact-stick run as gamma falls;
- the option is read for axisymmetric cases, within its range, and kept by the case's dict;
- iterations that change a node's stick/slip state are severe discontinuities outside the Newton
  budget: the first increment from the fill at a corner of the search box converges at its initial
  size in more iterations than max_newton, where it used to be cut back.
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from solver.fe.assembly import pattern
from solver.fe.case import ELASTIC_SLIP, CaseError, load_case, with_design_values
from solver.fe.contact import Tooling, constrain
from solver.fe.friction import slip_state
from solver.fe.mesh import build_mesh
from solver.fe.solve import _no_convergence, solve

ROOT = Path(__file__).resolve().parents[1]
MU, N = 0.17, 1000.0
T1 = 0.01


def ring_data(**friction):
    data = yaml.safe_load((ROOT / "config" / "cases" / "ring.yaml").read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    data["friction"] = {**data["friction"], **friction}
    data["mesh"] = {"size": 1.0}
    return data


@pytest.fixture(scope="module")
def die_node():
    """The ring's tooling (die and core-rod friction MU), one die node away from the punch faces with
    a normal contact force N in its internal force, and the tangent's CSR pattern."""
    case = load_case(ring_data())
    mesh = build_mesh(case)
    tool = Tooling(case, mesh)
    tool.set_friction(np.full(len(mesh.elements), case.material.fill_density), case.material.theoretical_density)
    fr = tool.fr
    x_n = np.asarray(mesh.nodes, dtype=float)
    j = int(np.flatnonzero(fr.kind == "die")[len(fr.kind) // 8])
    f = np.zeros(x_n.size)
    f[fr.ndof[j]] = -fr.side[j] * N        # N = -side f_n: the die presses the powder
    indptr, indices, _, _ = pattern(np.asarray(mesh.elements, dtype=np.int64), x_n.shape[0])
    return tool, j, x_n, f, indptr, indices


def friction_force(die_node, slip):
    """The friction force on the node's tangential dof at a slip (mm) of it, and the tangent's
    diagonal there."""
    tool, j, x_n, f, indptr, indices = die_node
    fr = tool.fr
    x_1 = x_n.copy()
    x_1[fr.node[j], 1] += slip
    data = np.zeros(indices.size)
    tool.follow_slip(f, x_n, x_1, 0.0, T1, indptr, indices, data)
    t_rows, n_rows, coef = tool.slip_rows()
    R = f.copy()
    constrain(indptr, np.zeros(0), np.zeros(0, np.int64), R, f, t_rows, n_rows, coef,
              np.zeros(0, np.int64), np.zeros(0))
    t = fr.tdof[j]
    diag = data[indptr[t] + np.searchsorted(indices[indptr[t]:indptr[t + 1]], t)]
    return f[t] - R[t], diag


def test_sticking_node_force_is_k_t_times_slip_below_mu_n(die_node):
    tool = die_node[0]
    assert tool.gamma == pytest.approx(ELASTIC_SLIP * 1.0, rel=0.2)     # 1 mm elements
    k_t = MU * N / tool.gamma
    for slip in (0.6 * tool.gamma, -0.3 * tool.gamma):
        force, diag = friction_force(die_node, slip)
        assert abs(force - (-k_t * slip)) <= 1e-12 * MU * N             # opposes the slip
        assert diag == pytest.approx(k_t, rel=1e-12)
    # beyond gamma: mu N against the slip, no tangential stiffness
    for slip in (3.0 * tool.gamma, -1.5 * tool.gamma):
        force, diag = friction_force(die_node, slip)
        assert abs(force - (-MU * N * np.sign(slip))) <= 1e-12 * MU * N
        assert diag == 0.0


def test_sticking_node_tangent_is_the_force_derivative(die_node):
    gamma = die_node[0].gamma
    h = 1e-6 * gamma
    for slip in (0.4 * gamma, 2.0 * gamma):
        _, diag = friction_force(die_node, slip)
        numeric = (friction_force(die_node, slip + h)[0] - friction_force(die_node, slip - h)[0]) / (2 * h)
        # the tangent is the residual's derivative, the residual is minus the friction force
        assert abs(diag + numeric) <= 1e-6 * MU * N / gamma


def test_exact_stick_takes_no_elastic_slip():
    case = load_case(ring_data(elastic_slip=0.0))
    tool = Tooling(case, build_mesh(case))
    assert tool.gamma == 0.0
    assert not tool._elastic().any()


def test_unloaded_ring_wall_nodes_stick_within_gamma_or_slide_with_mu_n():
    """After unloading (elastic slip 0.05 of the 1 mm elements: with the default 0.005 every wall node
    slides as the ring springs back), every die and core-rod node in contact carries at most mu N;
    those whose elastic slip is within gamma carry exactly mu N e / gamma (to the Newton force
    tolerance), and half of them do."""
    import time

    from solver.fe.solve import _Run

    case = load_case({**ring_data(elastic_slip=0.05), "steps": ["pressing", "unloading"]})
    run = _Run(case, build_mesh(case), None, None, time.perf_counter())
    run.press()
    tool, f = run.tooling, run.f_n
    fr = tool.fr
    wall = fr.active & np.isin(fr.kind, ["die", "core_rod"])
    N = -fr.side * f[fr.ndof]
    T = f[fr.tdof]
    e = fr.e_n
    assert np.all(N[wall] > 0) and np.all(np.abs(e[wall]) <= tool.gamma * (1 + 1e-9))
    fscale = max(np.abs(f).sum() / np.count_nonzero(f), run.force_sum / run.n_inc)      # the driver's
    inside = wall & (np.abs(e) < tool.gamma * (1 - 1e-6))
    print(f"wall nodes in contact {wall.sum()}: sticking within gamma {inside.sum()}")
    assert 0 < inside.sum() < wall.sum()
    err = np.abs(T[wall] + fr.mu[wall] * N[wall] * e[wall] / tool.gamma).max() / fscale
    print(f"largest friction defect {err:.2e} of the force scale")
    assert err <= case.increments.tolerances.force
    assert np.all(np.abs(T[inside]) < fr.mu[inside] * N[inside])


def test_tied_punch_faces_hold_exactly():
    """Unloading makes the upper punch faces contacts; tied, they keep exact stick (no elastic slip)."""
    case = load_case(ring_data())
    mesh = build_mesh(case)
    tool = Tooling(case, mesh)
    tool.begin_unloading({"upper_0": 0.5})
    tool.set_friction(np.full(len(mesh.elements), case.material.fill_density), case.material.theoretical_density)
    fr = tool.fr
    tied = (fr.kind == "punch") & np.isinf(fr.mu)
    assert tied.sum() > 0 and fr.stick[tied].all()
    assert tool._elastic()[np.isin(fr.kind, ["die", "core_rod"])].all() and not tool._elastic()[tied].any()


def _pressed(elastic_slip, dt=0.02):
    """The ring on 1 mm elements pressed in fixed increments dt."""
    data = {**ring_data(elastic_slip=elastic_slip), "increments": {"initial": dt, "minimum": dt, "maximum": dt}}
    case = load_case(data)
    sol = solve(case, build_mesh(case))
    assert sol.status == "converged", sol.message
    return sol


def test_vanishing_elastic_slip_is_exact_stick():
    """In the same increments, the pressed ring's density, stress and punch forces approach the
    exact-stick run's as gamma falls, and meet it once every wall node slides beyond gamma
    (measured: density 4.5e-4, 5.6e-6 and 0 g/cm3 apart at 0.05, 0.005 and 0.0005)."""
    exact = _pressed(0.0)
    diffs = []
    for es in (0.05, 0.005, 0.0005):
        sol = _pressed(es)
        diffs.append([np.abs(sol.density - exact.density).max(), np.abs(sol.stress - exact.stress).max(),
                      np.abs(sol.punch_force - exact.punch_force).max()])
    diffs = np.array(diffs)
    print("largest density (g/cm3), stress (MPa), punch force (kN) differences to exact stick:\n", diffs)
    assert np.all(diffs[1] < 0.1 * diffs[0])
    assert np.all(diffs[2] <= 1e-9 * np.array([1.0, 100.0, 100.0]))


def test_elastic_slip_option_is_read_for_axisymmetric_cases():
    assert load_case(ring_data()).friction.elastic_slip == ELASTIC_SLIP
    case = load_case(ring_data(elastic_slip=0.0))
    assert case.friction.elastic_slip == 0.0
    assert case.to_dict()["friction"]["elastic_slip"] == 0.0
    assert load_case(case.to_dict()).friction == case.friction
    for bad in (-0.001, 0.5, "small", float("nan")):
        with pytest.raises(CaseError, match=r"key 'friction.elastic_slip': must (lie in|be a finite number in) "
                                            r"\[0, 0.1\]"):
            load_case(ring_data(elastic_slip=bad))


def test_slip_state_codes():
    """0 no friction, 1 stick, 2 / 3 sliding forwards / backwards on a one-dimensional wall tangent;
    2 sliding in a tangent plane, whatever the direction."""
    q1 = np.array([[0.3], [1.0], [-1.0], [-0.2], [1.0]])
    on = np.array([True, True, True, True, False])
    assert slip_state(q1, on).tolist() == [1, 2, 3, 1, 0]
    q2 = np.array([[0.6, 0.8], [-0.6, -0.8], [0.3, 0.4]])
    assert slip_state(q2, np.ones(3, bool)).tolist() == [2, 2, 1]
    assert slip_state(q2, np.ones(3, bool)).dtype == np.int8


def test_stick_slip_changes_extend_the_newton_budget():
    """The coarse ring at the search box's corner R 1.5, alpha 0.01, mu 0.35: the first increment from
    the stress-free fill needs 16 iterations, most of them turning wall nodes between stick and slip.
    Counted as severe discontinuities (as ABAQUS/Standard counts stick/slip changes), it converges at
    the case's initial increment instead of being cut back to a quarter, and the run completes."""
    data = yaml.safe_load((ROOT / "config" / "tests" / "ring-coarse.yaml").read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    case = with_design_values(load_case(data), {"R": 1.5, "alpha": 0.01, "mu": 0.35})
    seen = []
    sol = solve(case, build_mesh(case), progress=seen.append)
    assert sol.status == "converged", sol.message
    first = seen[0]
    assert first["time_fraction"] == pytest.approx(case.increments.of_step("pressing").initial)
    assert first["newton_iterations"] > case.increments.max_newton


def test_budget_message_names_the_stick_slip_iterations():
    msg = _no_convergence(20, 12, 0, 0, 0.5, slip_changes=8)
    assert "max_newton 12 plus one per iteration that changed the stick/slip state" in msg and "were 8" in msg
    msg = _no_convergence(22, 12, 2, 0, 0.5, slip_changes=8)
    assert "of which there were 2 plus one per iteration" in msg
    assert "stick/slip" not in _no_convergence(12, 12, 0, 0, 0.5)
