"""Taylor tests of the consistent tangent (dpc-model.md, check 5).

For a trial state strictly inside one regime and a perturbation direction that
keeps it there, with a fixed substep count, the remainder
|sigma(de + h delta) - sigma(de) - h C delta| must fall as O(h^2) (at
round-off in the elastic and apex regimes, where the update is linear).
"""

import numpy as np
import pytest

from solver.material import Surface

from material_helpers import cap_geometry, call, hydrostatic, ring_card

STEPS = (1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5)
EV = 0.4          # state variable of the test states
DEV = np.array([1.0, -0.6, -0.4, 0.5, 0.2, -0.3])   # a deviatoric direction (trace 0)


def remainders(card, sig_n, ev_n, de, delta, substeps):
    base = call(card, de, sig_n, ev_n, substeps=substeps)
    C = base.tangent[0]
    rows = []
    for h in STEPS:
        pert = call(card, de + h * delta, sig_n, ev_n, substeps=substeps)
        diff = pert.stress[0] - base.stress[0]
        rows.append((h, np.linalg.norm(diff), np.linalg.norm(diff - h * C @ delta), pert.surface[0]))
    return base, rows


def regime_cases(card):
    """(name, expected surface, candidate (sig_n, de) list, delta) for each regime of this card.

    Each regime gets a few candidate trial states; the test uses the first one
    that lands in the regime with all its perturbations (where a regime is
    tiny, e.g. the shear segment at large R and alpha, only some do).
    """
    pb, pa, Y, p_tan, p_apex = cap_geometry(card, EV)
    E = card.parameter("E", 5.0)
    dev = DEV / np.linalg.norm(DEV)
    shear_side = [(hydrostatic(p_apex + f * (p_tan - p_apex)), m * Y / E * dev)
                  for f in (0.0, 0.3, 0.6) for m in (0.1, 0.3, 1.0)]
    arc = [(hydrostatic(p_tan + f * (pa - p_tan)), m * Y / E * dev) for f in (0.5, 0.2, 0.8) for m in (3, 1, 0.5)]
    return [
        ("elastic", Surface.ELASTIC, [(hydrostatic(0.5 * pb), 0.05 * pb / E * dev)],
         np.r_[1.0, 0.3, -0.2, 0.4, 0.1, 0.2] / E),
        ("cap", Surface.CAP, [(hydrostatic(0.9 * pb), np.array([-1.0, -1.2, -1.5, 0.3, 0.1, 0.2]) * 0.05 * pb / E)],
         np.r_[0.2, -0.5, 0.3, 0.1, -0.2, 0.4] * pb / E),
        ("shear", Surface.SHEAR, shear_side, np.r_[0.3, 0.2, -0.1, 0.1, 0.3, -0.2] * Y / E),
        ("transition", Surface.TRANSITION, arc, np.r_[0.1, -0.1, 0.05, 0.2, 0.1, 0.1] * Y / E),
        # deviatoric perturbations keep p_trial = pa_n, the junction of cap and transition
        ("corner", Surface.CORNER, [(hydrostatic(pa), 3 * Y / E * dev)],
         np.r_[0.3, -0.1, -0.2, 0.2, 0.1, -0.1] * Y / E),
        # the shear-side flow is volumetric at t = 0, so only hydrostatic tension reaches the apex
        ("apex", Surface.APEX, [(hydrostatic(0.5 * p_apex), np.r_[1, 1, 1, 0, 0, 0] * abs(p_apex) / E * 3)],
         np.r_[1, 1, 1, 0, 0, 0] * abs(p_apex) / E),
    ]


CARDS = {
    "ring K=1": dict(R=0.88, alpha=0.09, E=1e4, nu=0.3),
    "K=0.8 large R": dict(R=1.4, alpha=0.2, K=0.8, E=1e4, nu=0.25),
    "alpha=0.01 small R": dict(R=0.1, alpha=0.01, E=5e3, nu=0.2),
}


@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("card_name", list(CARDS))
def test_taylor_each_regime(card_name, substeps):
    card = ring_card(**CARDS[card_name])
    for name, expected, candidates, delta in regime_cases(card):
        for sig_n, de in candidates:
            base, rows = remainders(card, sig_n, EV, de, delta, substeps)
            if base.surface[0] == expected and all(r[3] == expected for r in rows):
                break
        else:
            pytest.fail(f"no candidate state stays in the {name} regime")
        assert base.status[0] == 0, name
        e1 = np.array([r[1] for r in rows])
        e2 = np.array([r[2] for r in rows])
        scale = np.linalg.norm(base.stress[0]) + 1.0
        if expected in (Surface.ELASTIC, Surface.APEX):
            assert e2.max() <= 1e-9 * scale, (name, e2)
            continue
        order1 = np.log2(e1[:-1] / e1[1:])
        order2 = np.log2(e2[:-1] / e2[1:])
        assert np.all(np.abs(order1 - 1) < 0.05), (name, order1)
        assert np.all(order2 > 1.9), (name, order2, e2)
