"""Unloading, ejection and the free part (solver.fe.solve, case key ``steps``) against closed forms.

A solid cylinder (r 0-5 mm, 10 -> 8 mm high) pressed in a frictionless closed die is in uniaxial
strain: every element has the same state, so the elastic spring-back has a closed form.  Pressed
this lightly (105 MPa) its unloading and ejection stay elastic (no element reaches the shear
surface, which harder pressing does at the die's edge); with a constant E the closed form holds
exactly whatever the increments.  Newton runs to tight tolerances so that round-off, not the
convergence criterion, sets the agreement.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver.fe.case import load_case
from solver.fe.element import volumes
from solver.fe.mesh import build_mesh
from solver.fe.solve import solve

E, NU = 60000.0, 0.29
M = E * (1 - NU) / ((1 + NU) * (1 - 2 * NU))        # constrained (oedometric) modulus


def cylinder(steps, mu=0.0, d=26.2, modulus=E, size=1.0, increments=None):
    card = {"d": d, "beta": 77.1, "R": 0.88, "alpha": 0.09, "K": 1.0, "ev_pl0": 0.01,
            "hardening": {"W": 0.9073, "D": 0.0031}, "E": modulus, "nu": NU,
            "fill_density": 3.2, "theoretical_density": 7.85}
    case = {"material": card, "columns": [{"r": [0.0, 5.0], "fill": [0.0, 10.0], "final": [1.0, 9.0]}],
            "friction": {"die": mu, "punch": "tied"}, "mesh": {"size": size}, "process": "double",
            "increments": {"tolerances": {"force": 1e-9, "displacement": 1e-8}, **(increments or {})},
            "steps": list(steps), "die_top": 10.0}
    case = load_case(case)
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    assert sol.status == "converged", sol.message
    return case, mesh, sol


def snap(sol, name):
    return next(s for s in sol.steps if s["name"] == name)


def height(nodes):
    return nodes[:, 1].max() - nodes[:, 1].min()


def test_elastic_unloading_of_a_frictionless_closed_die_is_the_closed_form():
    """Unloaded in the die, each element recovers the axial log strain -sigma_z / M, and its radial
    stress falls by nu / (1 - nu) sigma_z (uniaxial strain, E at the compacted density)."""
    _, _, sol = cylinder(("pressing", "unloading"))
    p, u = snap(sol, "pressed"), snap(sol, "unloaded")
    sz, sr = p["stress"][:, 1], p["stress"][:, 0]
    assert np.ptp(sz) < 1e-9 * abs(sz).max()                # uniform: the closed form applies
    strain = math.log(height(u["nodes"]) / height(p["nodes"]))
    expected = -sz.mean() / M
    print(f"axial spring-back {strain:.9f}, closed form {expected:.9f}")
    assert strain == pytest.approx(expected, rel=1e-6)
    assert np.abs(u["stress"][:, 1]).max() < 1e-9 * abs(sz).max()      # the upper punch is gone
    residual = sr - NU / (1 - NU) * sz
    assert np.allclose(u["stress"][:, 0], residual, rtol=1e-6, atol=0)


def test_mass_is_conserved_through_every_step():
    case, mesh, sol = cylinder(("pressing", "unloading", "ejection"), mu=0.1)
    mass = case.material.fill_density * volumes(mesh.nodes, mesh.elements)[0].sum()
    assert [s["name"] for s in sol.steps] == ["pressed", "unloaded", "ejected"]
    for s in sol.steps:
        V, _ = volumes(s["nodes"], mesh.elements)
        assert abs((s["density"] * V).sum() / mass - 1) < 1e-9, s["name"]


def test_frictionless_press_and_eject_leaves_a_free_part():
    """Uniform density, elastic release: the ejected part carries no stress and no punch force,
    and it has left the die (its bottom above the die's top edge)."""
    case, _, sol = cylinder(("pressing", "unloading", "ejection"))
    pressed = np.abs(snap(sol, "pressed")["stress"]).max()
    free = np.abs(snap(sol, "ejected")["stress"]).max()
    print(f"largest stress: pressed {pressed:.1f} MPa, ejected {free:.3g} MPa")
    assert free < 1e-4 * pressed
    assert np.abs(sol.punch_force[-1]).max() < 1e-9 * np.abs(sol.punch_force).max()
    assert sol.nodes_final[:, 1].min() > case.die_top
    assert np.isnan(sol.crack_time).all()
    # the radial release of a uniform elastic part: eps_r = -(1 - nu) sigma_r / E with sigma_z = 0,
    # from the unloaded state (log strain, as the stress update)
    sr = snap(sol, "unloaded")["stress"][:, 0].mean()
    grow = math.log(sol.nodes_final[:, 0].max() / 5.0)
    print(f"radial spring-back {grow:.9f}, closed form {-(1 - NU) * sr / E:.9f}")
    # 6e-5 apart: passing the die's edge the elements rotate a little, and the hypoelastic update
    # is path-dependent at the order of rotation x elastic strain
    assert grow == pytest.approx(-(1 - NU) * sr / E, rel=1e-4)


def test_the_ejected_map_is_the_elastic_density_change_in_the_pressed_frame():
    """The map of the ejected part (capfit.compare.at_step, 'ejected') is read with its bottom face
    lowered back to where pressing left it, and its density is the pressed one less the elastic
    release of the whole pressed stress, rho exp(-p / K) (mass over current volume; within 1e-4, the
    hypoelastic path-dependence at the die's edge, as the radial spring-back above: measured 3e-7 on
    the mean, 6e-6 between photos)."""
    from capfit.compare import area_average, at_step
    from solver.fe.result import to_dataset

    case, mesh, sol = cylinder(("pressing", "unloading", "ejection"))
    ds = to_dataset(case, mesh, sol)
    pressed, ejected = at_step(ds, "pressed"), at_step(ds, "ejected")
    assert float(ejected["node_z"].min()) == pytest.approx(float(pressed["node_z"].min()), abs=1e-9)
    assert float(ds["node_z"].min()) > case.die_top            # the result itself keeps the part out
    r, z = np.meshgrid([1.0, 2.5, 4.0], [2.0, 5.0, 8.0], indexing="ij")
    size = np.full(r.size, 1.0)
    change = (area_average(ejected, r.ravel(), z.ravel(), size, size)
              - area_average(pressed, r.ravel(), z.ravel(), size, size))
    s = snap(sol, "pressed")["stress"]
    p = -s[:, :3].sum(axis=1).mean() / 3
    rho = snap(sol, "pressed")["density"].mean()
    expected = rho * (math.exp(-p / (E / (3 * (1 - 2 * NU)))) - 1)
    print(f"map change {change.mean():.9f} (spread {np.ptp(change):.2g}), closed form {expected:.9f} g/cm3")
    assert np.allclose(change, expected, rtol=1e-4, atol=0)


def test_ejection_force_is_friction_times_the_residual_wall_pressure():
    """The largest ejection force of a nearly uniform cylinder (mu 0.05) against mu times the mean
    radial stress of the unloaded part times the wall area (within 5 %; measured 5.0 % low on a
    0.5 mm mesh, 2.5 % on this 0.25 mm one: the die-edge corners converge with the mesh)."""
    mu = 0.05
    _, mesh, sol = cylinder(("pressing", "unloading", "ejection"), mu=mu, size=0.25)
    u = snap(sol, "unloaded")
    V, _ = volumes(u["nodes"], mesh.elements)
    sr = (u["stress"][:, 0] * V).sum() / V.sum()
    radius, h = u["nodes"][:, 0].max(), height(u["nodes"])
    expected = mu * -sr * 2 * math.pi * radius * h / 1000.0      # kN
    eject = (sol.time > 2.0) & (sol.time <= 3.0)
    peak = sol.punch_force[eject, 0].max()
    print(f"ejection force {peak:.4f} kN; mu x wall pressure x wall area {expected:.4f} kN")
    assert peak == pytest.approx(expected, rel=0.05)


def test_each_step_keeps_to_its_own_increment_sizes():
    """increments.unloading / increments.ejection bound those steps' increments (fractions of each
    step's time), the pressing keeps its own; the unloading ends in one increment once the upper
    punch has left the part, since the rest of its retraction touches nothing."""
    _, _, sol = cylinder(("pressing", "unloading", "ejection"), mu=0.1,
                         increments={"maximum": 0.2, "ejection": {"initial": 0.02, "maximum": 0.04}})
    t = np.concatenate([[0.0], sol.time])
    dt = np.diff(t)
    pressing, unloading, ejection = (t[1:] <= 1.0 + 1e-12), (t[:-1] >= 1.0 - 1e-12) & (t[1:] <= 2.0 + 1e-12), \
        (t[:-1] >= 2.0 - 1e-12) & (t[1:] <= 3.0 + 1e-12)
    print(f"increments: pressing {pressing.sum()} (largest {dt[pressing].max():.3g}), unloading "
          f"{unloading.sum()}, ejection {ejection.sum()} (largest {dt[ejection].max():.3g})")
    assert dt[pressing].max() > 0.04 + 1e-9 and dt[pressing].max() <= 0.2 + 1e-12
    assert dt[ejection].max() <= 0.04 + 1e-12 and ejection.sum() >= 25
    upper = sol.punch_force[:, sol.punch_names.index("upper_0")]
    clear = np.flatnonzero(unloading & (np.abs(upper) < 1e-9 * np.abs(upper).max()))
    # the increment that released the punch's last node, then one to the step's end
    assert clear.size == 2 and clear[1] == clear[0] + 1, (t, upper)
    assert t[clear[1] + 1] == pytest.approx(2.0, abs=1e-12) and t[clear[0] + 1] < 1.5


@pytest.mark.parametrize("increments, key, words", [
    ({"ejection": {"maximum": 0.1}}, "increments.ejection", "the case has no ejection step"),
    ({"unloading": {"initial": 0.01, "minimum": 0.1}}, "increments.unloading.minimum", "at most"),
    ({"unloading": {"initial": 0.5, "maximum": 0.2}}, "increments.unloading", "minimum <= initial <= maximum"),
    ({"unloading": {"largest": 0.5}}, "increments.unloading.largest", "unknown key"),
])
def test_bad_step_increments_are_refused(increments, key, words):
    with pytest.raises(Exception) as info:
        cylinder(("pressing", "unloading"), increments=increments)
    assert f"key '{key}'" in str(info.value) and words in str(info.value), str(info.value)


@pytest.mark.parametrize("steps, key, words", [
    (["pressing", "ejection"], "steps", "needs unloading before it"),
    (["unloading"], "steps", "each step needs the ones before it"),
    (["pressing", "unloading", "ejection", "sintering"], "steps", "unknown step"),
])
def test_impossible_step_orders_are_refused(steps, key, words):
    with pytest.raises(Exception) as info:
        cylinder(steps)
    assert f"key '{key}'" in str(info.value) and words in str(info.value)


def test_ejection_needs_a_die_top_that_holds_the_fill():
    base = {"material": {"d": 26.2, "beta": 77.1, "R": 0.88, "alpha": 0.09, "hardening": {"W": 0.9073, "D": 0.0031},
                         "E": E, "nu": NU, "fill_density": 3.2, "theoretical_density": 7.85},
            "columns": [{"r": [0.0, 5.0], "fill": [0.0, 20.0], "final": [3.0, 11.0]}],
            "friction": {"die": 0.1, "punch": "tied"}, "mesh": {"size": 1.0},
            "steps": ["pressing", "unloading", "ejection"]}
    with pytest.raises(Exception, match="key 'die_top': is required with the ejection step"):
        load_case(base)
    with pytest.raises(Exception, match="key 'die_top': = 15 mm is below the top of the fill"):
        load_case({**base, "die_top": 15.0})


def test_a_trial_state_past_theoretical_density_is_named_as_a_newton_trial():
    """A Newton iterate that diverges can give a trial strain past theoretical density while the
    committed part is far from it: the message says it was a trial state, beside the committed
    highest density, instead of blaming the part.  (The ring's unloading at R 1.5, alpha 0.01 once
    failed so; it converges now, so the failure is injected: from the fifth increment on, the
    material refuses every Newton trial after an attempt's first iterate.)"""
    from solver.material import update
    from solver.material.codes import Status

    seen = {"state": None, "states": 0, "calls": 0}

    def refusing_trials(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, *rest):
        out = update(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, *rest)
        state = np.asarray(ev_pl_n).tobytes()        # committed; stress_n is rotated per iterate
        if state != seen["state"]:
            seen.update(state=state, states=seen["states"] + 1, calls=0)
        seen["calls"] += 1
        if seen["states"] >= 5 and seen["calls"] >= 2:
            out.status[0] = Status.THEORETICAL_DENSITY
            seen["calls"] = 0           # the next call starts the cut-back attempt
        return out

    card = {"d": 26.2, "beta": 77.1, "R": 0.88, "alpha": 0.09, "K": 1.0, "ev_pl0": 0.01,
            "hardening": {"W": 0.9073, "D": 0.0031}, "E": E, "nu": NU, "fill_density": 3.2,
            "theoretical_density": 7.85}
    case = load_case({"material": card, "columns": [{"r": [0.0, 5.0], "fill": [0.0, 10.0], "final": [1.0, 9.0]}],
                      "friction": {"die": 0.1, "punch": "tied"}, "mesh": {"size": 1.0}})
    sol = solve(case, build_mesh(case), point_update=refusing_trials)
    print(sol.message)
    assert sol.status == "failed", sol.message
    assert "theoretical density reached at Newton iterate 2 (a trial state)" in sol.message, sol.message
    highest = float(sol.message.split("highest plastic density ")[1].split(" g/cm3")[0])
    assert highest < 0.95 * case.material.theoretical_density, sol.message


def test_a_tied_node_that_lets_go_and_presses_back_in_slides_instead_of_chattering():
    """Unloading a tied upper punch: a node whose converged contact force turns tensile is released;
    when, within the same increment, it then presses into the face again, it has neither state
    (held it pulls, free it penetrates; the ring on a 0.1225 mm mesh went on flipping until the
    increment failed at the minimum size), so it comes back in contact without friction: its
    slip row carries no tangential force (not inf x 0).  In the next increment a released node
    that touches again is tied again."""
    import yaml
    from pathlib import Path

    from solver.fe.contact import GAP_TOL, Tooling

    root = Path(__file__).resolve().parents[1]
    data = yaml.safe_load((root / "config" / "cases" / "ring.yaml").read_text())
    data["material"] = str(root / "config" / "ring-material.yaml")
    data["mesh"] = {"size": 1.0}
    case = load_case(data)
    mesh = build_mesh(case)
    tool = Tooling(case, mesh)
    uppers = [n for n in tool.punch_names if n.startswith("upper")]
    tool.begin_unloading({n: 0.5 for n in uppers})
    tool.set_friction(np.full(len(mesh.elements), 6.4), case.material.theoretical_density)
    fr = tool.fr
    j = int(np.flatnonzero((fr.kind == "punch") & fr.can_separate & fr.stick)[0])
    assert fr.active[j] and fr.stick[j] and np.isinf(fr.mu[j])
    x_n = np.asarray(mesh.nodes, dtype=float)
    t0, t1 = 1.0, 1.01
    inside = x_n.copy()                 # the node pressed into the face by 1e-3 mm
    inside[fr.node[j], 1] = tool._normal_target(np.arange(fr.node.size) == j, t1)[0] + fr.side[j] * 1e-3
    assert fr.side[j] * (inside[fr.node[j], 1] - tool._normal_target(np.arange(fr.node.size) == j, t1)[0]) > GAP_TOL
    pulling = np.zeros(x_n.size)
    pulling[fr.ndof[j]] = fr.side[j] * 10.0          # N = -side f = -10 N: tensile

    def converged(f, x_1):
        return tool.update_active_set(f, x_n, x_1, t0, t1, force_scale=1000.0)

    tool.snapshot()                     # the increment's first attempt
    assert converged(pulling, x_n) and not fr.active[j]
    assert converged(np.zeros(x_n.size), inside) and fr.active[j]
    assert not fr.stick[j] and fr.s[j] == 0.0       # in contact, the tie let go: frictionless
    t_rows, _, coef = tool.slip_rows()
    k = np.flatnonzero(t_rows == fr.tdof[j])
    assert k.size == 1 and coef[k[0]] == 0.0 and np.isfinite(coef).all()
    assert not converged(np.zeros(x_n.size), inside)  # no direction is ever given to an infinite mu
    assert fr.s[j] == 0.0

    tool.snapshot()                     # the next increment: released and touching again -> tied
    assert converged(pulling, x_n) and not fr.active[j]
    tool.snapshot()
    assert converged(np.zeros(x_n.size), inside) and fr.active[j] and fr.stick[j]
