"""The material card (solver.card): every invalid case of issue 2 section 3, and valid cards of every form.

Expected values are computed here by hand (linear interpolation, the
exponential laws, cos(beta)/sin^2(beta)), not taken from the loader.
"""
from __future__ import annotations

import math
import subprocess
import sys
from importlib.resources import files

import pytest
import yaml

from solver.card import CardError, load_material
from solver.cli import main

BASE = {
    "d": 26.2, "beta": 77.1, "R": 0.88, "alpha": 0.09, "K": 1.0, "ev_pl0": 0.01,
    "hardening": {"pb": [10.0, 100.0, 600.0], "ev_pl": [0.0, 0.3, 0.8]},
    "E": 200000.0, "nu": 0.29, "fill_density": 3.2, "theoretical_density": 7.85,
}


def card_with(**changes):
    data = {**BASE, **changes}
    return {k: v for k, v in data.items() if v is not None}


def limit(beta_deg):
    b = beta_deg * math.pi / 180.0
    return math.cos(b) / math.sin(b) ** 2


LIMIT_77 = limit(77.1)


def test_alpha_limit_value_of_the_design_notes():
    assert round(LIMIT_77, 3) == 0.235 and round(limit(80.0), 3) == 0.179


# (changes, key named in the message, allowed range or rule named in the message)
INVALID = [
    # R <= 0
    (dict(R=0.0), "R", "(0, inf)"),
    (dict(R=-0.3), "R", "(0, inf)"),
    (dict(R={"relative_density": [0.4, 0.9], "value": [0.5, 0.0]}), "R.value[1]", "(0, inf)"),
    # alpha < 0, at or above cos(beta)/sin^2(beta)
    (dict(alpha=-0.01), "alpha", f"[0, {LIMIT_77:g})"),
    (dict(alpha=LIMIT_77), "alpha", f"[0, {LIMIT_77:g})"),
    (dict(alpha=0.25), "alpha", "cos(beta)/sin^2(beta) at beta = 77.1 degrees"),
    # a beta table: the limit is that of the largest beta
    (dict(beta={"relative_density": [0.4, 0.9], "value": [60.0, 80.0]}, alpha=0.2), "alpha",
     f"[0, {limit(80.0):g})"),
    # K outside [0.778, 1]
    (dict(K=0.777), "K", "[0.778, 1]"),
    (dict(K=1.01), "K", "[0.778, 1]"),
    (dict(K=0.5), "K", "[0.778, 1]"),
    # beta outside (0, 90)
    (dict(beta=0.0, alpha=0.0), "beta", "(0, 90)"),
    (dict(beta=90.0, alpha=0.0), "beta", "(0, 90)"),
    (dict(beta=-10.0, alpha=0.0), "beta", "(0, 90)"),
    (dict(beta=120.0, alpha=0.0), "beta", "(0, 90)"),
    (dict(beta={"relative_density": [0.4, 0.9], "value": [70.0, 90.0]}, alpha=0.0), "beta.value[1]", "(0, 90)"),
    # hardening not increasing or starting at pb <= 0
    (dict(hardening={"pb": [10.0, 5.0, 600.0], "ev_pl": [0.0, 0.3, 0.8]}), "hardening.pb", "strictly increasing"),
    (dict(hardening={"pb": [10.0, 10.0, 600.0], "ev_pl": [0.0, 0.3, 0.8]}), "hardening.pb", "strictly increasing"),
    (dict(hardening={"pb": [10.0, 100.0, 600.0], "ev_pl": [0.0, 0.3, 0.3]}), "hardening.ev_pl",
     "strictly increasing"),
    (dict(hardening={"pb": [0.0, 100.0, 600.0], "ev_pl": [0.0, 0.3, 0.8]}), "hardening.pb[0]", "(0, inf) MPa (got 0)"),
    (dict(hardening={"pb": [-5.0, 100.0, 600.0], "ev_pl": [0.0, 0.3, 0.8]}), "hardening.pb[0]", "(0, inf) MPa (got -5)"),
    # tables of unequal length
    (dict(hardening={"pb": [10.0, 100.0, 600.0], "ev_pl": [0.0, 0.8]}), "hardening", "equal length (3 != 2)"),
    (dict(d={"relative_density": [0.4, 0.6, 0.9], "value": [1.0, 2.0]}), "d", "equal length (3 != 2)"),
    (dict(E={"relative_density": [0.4, 0.9], "value": [1e4, 5e4, 2e5]}), "E", "equal length (2 != 3)"),
    # unknown keys, at the top and inside tables
    (dict(Beta=77.1), "Beta", "allowed keys are d, beta, R, alpha, hardening, E, nu"),
    (dict(hardening={"pb": [10.0, 600.0], "ev_pl": [0.0, 0.8], "kind": "table"}), "hardening",
     "{pb, ev_pl} or {W, D}"),
    (dict(R={"rho": [0.4, 0.9], "value": [0.5, 0.9]}), "R", "{relative_density, value}"),
    (dict(E={"a": 719.4, "b": 0.76, "c": 1.0}), "E", "{relative_density, value} or {a, b}"),
    # the neighbours of those ranges
    (dict(nu=0.5), "nu", "(-1, 0.5)"),
    (dict(d=-1.0), "d", "[0, inf)"),
    (dict(E=0.0), "E", "(0, inf)"),
    (dict(E={"a": -1.0, "b": 0.76}), "E.a", "(0, inf"),
    (dict(d={"relative_density": [0.0, 0.9], "value": [1.0, 2.0]}), "d.relative_density[0]", "(0, 1]"),
    (dict(d={"relative_density": [0.9, 0.4], "value": [1.0, 2.0]}), "d.relative_density", "strictly increasing"),
    (dict(theoretical_density=3.0), "theoretical_density", "(3.2, 25]"),
    (dict(ev_pl0=0.9), "ev_pl0", "[0, 0.8]"),
    (dict(ev_pl0=-0.01), "ev_pl0", "[0, 1)"),
    (dict(hardening={"W": 0.95, "D": 0.003}), "hardening.W",
     f"at most ev_pl0 + ln(theoretical_density/fill_density) = {0.01 + math.log(7.85 / 3.2):.6g}"),
    (dict(hardening={"W": 0.5, "D": 0.0}), "hardening.D", "(0, inf"),
    (dict(hardening={"W": 0.005, "D": 0.003}), "ev_pl0", "below hardening.W = 0.005"),
    (dict(d="26.2"), "d", "must be a finite number in [0, inf) MPa (got '26.2', text"),
    (dict(K=True), "K", "must be a finite number in [0.778, 1] (got True)"),
    (dict(alpha=None), "alpha", "is required"),
]


@pytest.mark.parametrize("changes, key, allowed", INVALID, ids=[f"{k}:{a}" for _, k, a in INVALID])
def test_invalid_card_names_key_and_range(changes, key, allowed):
    with pytest.raises(CardError) as err:
        load_material(card_with(**changes))
    msg = str(err.value)
    assert f"key '{key}'" in msg
    assert allowed in msg


def test_errors_name_the_file(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(card_with(K=0.6)))
    with pytest.raises(CardError, match=r"^" + str(f).replace(".", r"\.") + r": key 'K': must lie in \[0\.778, 1\]"):
        load_material(f)
    f.write_text("d: [1, 2\n")
    with pytest.raises(CardError, match="bad.yaml: not valid YAML"):
        load_material(f)
    f.write_text("- 1\n- 2\n")
    with pytest.raises(CardError, match="bad.yaml: a material card is a mapping"):
        load_material(f)
    with pytest.raises(CardError, match="missing.yaml: cannot read"):
        load_material(tmp_path / "missing.yaml")


def test_boundaries_that_are_admitted():
    below = LIMIT_77 * (1 - 1e-9)
    assert load_material(card_with(alpha=below)).alpha == below
    assert load_material(card_with(alpha=0.0)).alpha == 0.0
    assert load_material(card_with(K=0.778)).K == 0.778
    assert load_material(card_with(beta=89.9, alpha=0.0)).parameter("beta", 5.0) == 89.9
    assert load_material(card_with(R=0.01)).parameter("R", 5.0) == 0.01


# ---------------------------------------------------------------------------
# valid cards of every form
# ---------------------------------------------------------------------------
def test_constant_parameters_and_defaults():
    card = load_material(card_with(K=None, ev_pl0=None))
    assert card.K == 1.0 and card.ev_pl0 == 0.0
    for rho in (2.0, 3.2, 6.0, 9.0):          # constants do not depend on density
        assert card.parameter("d", rho) == 26.2
        assert card.parameter("beta", rho) == 77.1
        assert card.parameter("R", rho) == 0.88
        assert card.parameter("E", rho) == 200000.0
        assert card.parameter("nu", rho) == 0.29


def test_density_tables_interpolate_and_clamp():
    card = load_material(card_with(
        d={"relative_density": [0.5, 0.9], "value": [2.0, 10.0]},
        beta={"relative_density": [0.4, 0.6, 0.9], "value": [60.0, 65.0, 70.0]},
        R={"relative_density": [0.5, 0.9], "value": [0.4, 0.8]},
        E={"relative_density": [0.5, 0.9], "value": [20000.0, 180000.0]},
        nu={"relative_density": [0.5, 0.9], "value": [0.2, 0.3]},
        alpha=0.1))
    rho_th = 7.85
    # relative density 0.7: halfway through the two-point tables
    assert card.parameter("d", 0.7 * rho_th) == pytest.approx(6.0, rel=1e-14)
    assert card.parameter("R", 0.7 * rho_th) == pytest.approx(0.6, rel=1e-14)
    assert card.parameter("E", 0.7 * rho_th) == pytest.approx(100000.0, rel=1e-14)
    assert card.parameter("nu", 0.7 * rho_th) == pytest.approx(0.25, rel=1e-14)
    # beta at 0.75: halfway between 0.6 and 0.9
    assert card.parameter("beta", 0.75 * rho_th) == pytest.approx(67.5, rel=1e-14)
    # held constant outside the table (as ABAQUS), including past theoretical density
    assert card.parameter("d", 0.3 * rho_th) == 2.0
    assert card.parameter("d", 0.95 * rho_th) == 10.0
    assert card.parameter("d", 1.2 * rho_th) == 10.0
    assert card.parameter("beta", 0.1 * rho_th) == 60.0


def test_exponential_modulus():
    card = load_material(card_with(E={"a": 719.4, "b": 0.7641}))
    for rho in (3.2, 5.0, 7.2):
        assert card.parameter("E", rho) == pytest.approx(719.4 * math.exp(0.7641 * rho), rel=1e-14)
    # the dissertation's Equation 26 gives 8.3 GPa at fill and 176.3 GPa at 7.2 g/cm3
    assert round(card.parameter("E", 3.2) / 1000, 1) == 8.3
    assert round(card.parameter("E", 7.2) / 1000, 1) == 176.3
    # never extrapolated past theoretical density
    assert card.parameter("E", 9.0) == pytest.approx(719.4 * math.exp(0.7641 * 7.85), rel=1e-14)


def test_hardening_table():
    card = load_material(card_with())
    assert card.pb(0.0) == 10.0 and card.pb(0.3) == 100.0 and card.pb(0.8) == 600.0
    assert card.pb(0.15) == pytest.approx(55.0, rel=1e-14)
    assert card.pb(0.55) == pytest.approx(350.0, rel=1e-14)
    assert card.pb(-0.1) == 10.0 and card.pb(1.0) == 600.0          # held at the ends


def test_hardening_exponential_law():
    W, D = 0.9, 0.0031
    card = load_material(card_with(hardening={"W": W, "D": D}))
    for pb in (1.0, 50.0, 600.0):
        ev = W * (1 - math.exp(-D * pb))
        assert card.pb(ev) == pytest.approx(pb, rel=1e-10)
    assert card.pb(W) == math.inf and card.pb(W + 0.01) == math.inf
    assert 0 < card.pb(-0.2) <= 1e-2             # dilatant softening: clamped to a small positive floor


def test_largest_W_is_admitted():
    w_max = 0.01 + math.log(7.85 / 3.2)
    assert load_material(card_with(hardening={"W": w_max, "D": 0.003})).hardening.W == w_max


def test_bundled_example_card():
    card = load_material(files("solver") / "examples" / "ring-material.yaml")
    assert card.alpha == 0.09 and card.R.value == 0.88 and card.ev_pl0 == 0.01
    assert card.parameter("E", 3.2) == pytest.approx(719.4 * math.exp(0.7641 * 3.2), rel=1e-14)


@pytest.mark.parametrize("changes", [
    {},
    dict(hardening={"W": 0.9, "D": 0.0031}, E={"a": 719.4, "b": 0.7641}),
    dict(d={"relative_density": [0.5, 0.9], "value": [2.0, 10.0]}, beta={"relative_density": [0.5, 0.9],
         "value": [60.0, 70.0]}, nu={"relative_density": [0.5, 0.9], "value": [0.2, 0.3]}, K=0.8, alpha=0.2),
])
def test_round_trip(tmp_path, changes):
    card = load_material(card_with(**changes))
    assert load_material(card.to_dict()) == card
    f = tmp_path / "card.yaml"
    f.write_text(card.to_yaml())
    assert load_material(f) == card
    assert load_material(f).to_json() == card.to_json()


def test_with_values_revalidates():
    card = load_material(card_with())
    moved = card.with_values(R=0.3, alpha=0.05)
    assert moved.parameter("R", 5.0) == 0.3 and moved.alpha == 0.05 and moved.d == card.d
    with pytest.raises(CardError, match=r"key 'alpha'"):
        card.with_values(alpha=0.3)


# ---------------------------------------------------------------------------
# the command line: a bad card or a bad path exits non-zero with the message on stderr
# ---------------------------------------------------------------------------
GOOD_PATH = [{"steps": 2, "strain": {"zz": -0.01}}]


def cli_inputs(tmp_path, card=BASE, segments=GOOD_PATH):
    mat, pth = tmp_path / "mat.yaml", tmp_path / "path.yaml"
    mat.write_text(yaml.safe_dump(card))
    pth.write_text(yaml.safe_dump(segments))
    out = tmp_path / "out" / "result.csv"
    return ["material-point", "--material", str(mat), "--path", str(pth), "-o", str(out)], mat, pth, out


def test_cli_bad_card(tmp_path, capsys):
    argv, mat, _, out = cli_inputs(tmp_path, card=card_with(R=-0.5))
    assert main(argv) == 2
    assert f"{mat}: key 'R': must lie in (0, inf" in capsys.readouterr().err
    assert not out.parent.exists()


def test_cli_bad_path(tmp_path, capsys):
    argv, _, pth, out = cli_inputs(tmp_path, segments=[{"steps": 2, "strain": {"xx": 1.0}, "stress": {"xx": 1.0}}])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{pth}: segment 1: key 'stress.xx'" in err and "not both" in err
    assert not out.parent.exists()


@pytest.mark.parametrize("bad", ["card", "path"])
def test_cli_subprocess_exit_code(tmp_path, bad):
    argv, mat, pth, out = cli_inputs(tmp_path, **({"card": card_with(K=0.5)} if bad == "card" else
                                                  {"segments": [{"steps": 0, "strain": {"zz": -0.1}}]}))
    proc = subprocess.run([sys.executable, "-m", "solver", *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and proc.stdout == ""
    expected = f"{mat}: key 'K': must lie in [0.778, 1]" if bad == "card" else \
        f"{pth}: segment 1: key 'steps': must lie in [1, inf) (got 0)"
    assert expected in proc.stderr
    assert not out.parent.exists()


def test_card_does_not_import_the_material_kernels():
    """The material package depends on the card, not the other way (no import cycle): loading a
    card in a fresh interpreter imports neither solver.material nor numba."""
    code = ("import sys; from solver.card import load_material; load_material({!r}); "
            "print(sorted(m for m in sys.modules if m.startswith(('solver.material', 'numba'))))").format(BASE)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stdout
