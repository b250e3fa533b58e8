"""Robustness: random strain increments from random admissible states across the valid
parameter space (R 0.01-1.5, beta 20-78 degrees, alpha 0 up to its validity limit,
K 0.778-1), table hardening and the exponential law both.

Every update must converge (no status not_converged), return a state on or
inside the yield surface, and never a plastic density above theoretical.
"""
import math

import numpy as np
import pytest

from solver.card import HardeningExponential, alpha_limit, ev_pl_at_full_density, load_material
from solver.material import Status, pack, update
from solver.material.kernels import yield_values

N_CARDS = 100
N_POINTS = 100              # per card: 10,000 increments in all
MAX_COMPONENT = 0.05
YIELD_TOL = 1e-8            # admissibility: F <= YIELD_TOL * stress scale + round-off of ev_pl
ULPS = 4                    # near W the exponential law is so steep that F moves by many MPa per ulp


def random_card(rng, law):
    beta = rng.uniform(20.0, 78.0)
    rho0, rho_th = rng.uniform(2.5, 4.0), rng.uniform(6.5, 8.0)
    ev0 = rng.uniform(0.0, 0.1)
    ev_max = ev_pl_at_full_density(ev0, rho0, rho_th)
    if law == "table":
        ev = np.linspace(0.0, ev_max, 9)
        pb = rng.uniform(1.0, 20.0) * np.exp(rng.uniform(3.0, 8.0) * ev / ev_max)
        hardening = {"ev_pl": ev.tolist(), "pb": pb.tolist()}
    else:
        hardening = {"W": ev_max * rng.uniform(0.9, 1.0), "D": rng.uniform(1e-3, 1e-2)}
    E = ({"a": rng.uniform(300.0, 1500.0), "b": rng.uniform(0.4, 0.9)} if rng.random() < 0.5
         else {"relative_density": [0.3, 0.6, 0.95], "value": sorted(rng.uniform(1e3, 2e5, 3).tolist())})
    return load_material({
        "d": {"relative_density": [0.4, 0.9], "value": rng.uniform(0.0, 30.0, 2).tolist()},
        "beta": beta, "R": {"relative_density": [0.4, 0.9], "value": rng.uniform(0.01, 1.5, 2).tolist()},
        "alpha": rng.uniform(0.0, 0.999) * alpha_limit(beta), "K": rng.uniform(0.778, 1.0),
        "ev_pl0": ev0, "hardening": hardening, "E": E, "nu": rng.uniform(0.0, 0.45),
        "fill_density": rho0, "theoretical_density": rho_th,
    })


def f_yield(card, sig, ev, rho):
    """Yield values (MPa) of states (n, 6), (n,), (n,) and their stress scales."""
    sig = np.atleast_2d(sig)
    ev = np.atleast_1d(np.asarray(ev, dtype=float))
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    f = yield_values(*pack(card), sig, ev, rho, np.empty(len(ev)))
    p = -sig[:, :3].mean(axis=1)
    pb = np.array([card.pb(e) for e in ev])
    d = np.array([card.parameter("d", r) for r in rho])
    return f, np.maximum.reduce([np.abs(sig).sum(axis=1), pb, d, np.ones_like(p)])


def admissible_states(card, rng, n, ev=None, cap_side=False):
    """n random (stress (n, 6), ev_pl (n,), density (n,)) inside the elastic domain; ev_pl drawn
    from the lower 90 % of its range unless given; p from the apex to pb, or with cap_side from
    the cap's junction pa to pb."""
    if ev is None:
        ev_top = min(card.ev_pl_max, getattr(card.hardening, "W", np.inf))
        ev = card.ev_pl0 + rng.uniform(0.0, 0.9, n) * (ev_top - card.ev_pl0)
    rho = rng.uniform(card.fill_density, card.theoretical_density, n)
    d = np.array([card.parameter("d", r) for r in rho])
    tanb = np.tan(np.radians([card.parameter("beta", r) for r in rho]))
    pb = np.array([card.pb(e) for e in ev])
    R = np.array([card.parameter("R", r) for r in rho])
    p = rng.uniform((pb - R * d) / (1.0 + R * tanb) if cap_side else -d / tanb, pb)
    direction = rng.standard_normal((n, 6))
    direction[:, :3] -= direction[:, :3].mean(axis=1, keepdims=True)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    centre = np.zeros((n, 6))
    centre[:, :3] = -p[:, None]
    lo, hi = np.zeros(n), 10.0 * (pb + d + 1.0)
    for _ in range(50):   # bisection for the surface along each deviatoric ray
        mid = 0.5 * (lo + hi)
        inside = f_yield(card, centre + mid[:, None] * direction, ev, rho)[0] <= 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return centre + (rng.uniform(0.0, 1.0, n) * lo)[:, None] * direction, ev, rho


def genuine_refusal(card, sig, ev, rho, de):
    E, nu = card.parameter("E", rho), card.parameter("nu", rho)
    p_trial = -sig[:3].mean() - E / (3 * (1 - 2 * nu)) * de[:3].sum()
    if isinstance(card.hardening, HardeningExponential):
        ev_limit = card.hardening.W * (1 - 1e-12)
        d, beta, R = (card.parameter(k, rho) for k in ("d", "beta", "R"))
        tanb = math.tan(math.radians(beta))
        return p_trial > (card.pb(ev_limit) - R * d) / (1 + R * tanb)
    # table: held constant past its end, so only the density limit can refuse
    return ev - card.ev_pl0 + max(-de[:3].sum(), 0.0) > card.ev_pl_max - card.ev_pl0 - 1e-12


def check_increments(rng, cards, draw_ev=None, max_component=MAX_COMPONENT, cap_side=False, compaction=0.0,
                     allow_failures=False):
    """Random increments from N_POINTS admissible states of each card: every update converges
    or is a genuine refusal at theoretical density, and every state returned is admissible.
    draw_ev(card, rng, n): the states' ev_pl (None: the lower 90 % of the range); cap_side: the
    states right of the cap's junction; compaction: subtracted from each normal strain;
    allow_failures: not_converged points are counted, not refused, and must keep their state, and
    refusals at theoretical density are counted without the check against the increment's trial
    pressure (a dilating substep raises p above it)."""
    counts = {s.name: 0 for s in Status}
    worst = 0.0
    refused = []
    for card in cards:
        ev = None if draw_ev is None else draw_ev(card, rng, N_POINTS)
        sig_n, ev_n, rho_n = admissible_states(card, rng, N_POINTS, ev, cap_side)
        de = rng.uniform(-max_component, max_component, (N_POINTS, 6))
        de[:, :3] -= compaction
        res = update(pack(card), de, sig_n, ev_n, np.zeros((N_POINTS, 6)), rho_n)
        for code in res.status:
            counts[Status(code).name] += 1
        ok = res.status == Status.OK
        assert np.all(np.isfinite(res.stress[ok])) and np.all(np.isfinite(res.tangent[ok]))
        ev = res.ev_pl[ok]
        f, scale = f_yield(card, res.stress[ok], ev, rho_n[ok])
        ulp = ULPS * np.spacing(ev)
        roundoff = np.abs(f_yield(card, res.stress[ok], ev + ulp, rho_n[ok])[0]
                          - f_yield(card, res.stress[ok], ev - ulp, rho_n[ok])[0])
        bad = f > YIELD_TOL * scale + roundoff
        assert not bad.any(), (card.to_dict(), sig_n[ok][bad], ev_n[ok][bad], de[ok][bad], f[bad])
        worst = max(worst, (f / scale).max(initial=0.0))
        assert np.all(ev <= card.ev_pl_max)
        # refusals at theoretical density must be genuine: the trial pressure exceeds the
        # cap position at the law's representable limit W (1 - 1e-12), or ev_pl passes ev_pl_max
        for i in np.nonzero(res.status == Status.THEORETICAL_DENSITY)[0]:
            refused.append(genuine_refusal(card, sig_n[i], ev_n[i], rho_n[i], de[i]))
        failed = res.status == Status.NOT_CONVERGED
        assert np.array_equal(res.stress[failed], sig_n[failed]) and np.array_equal(res.ev_pl[failed], ev_n[failed])
    print(f"{counts}, worst F/scale = {worst:.2e}")
    assert counts["INVALID_INPUT"] == 0, counts
    assert counts["NOT_CONVERGED"] == 0 or allow_failures, counts
    assert all(refused) or allow_failures, refused
    return counts


@pytest.mark.parametrize("law", ["table", "exponential"])
def test_random_increments(law):
    rng = np.random.default_rng(20261213 + (law == "table"))
    check_increments(rng, (random_card(rng, law) for _ in range(N_CARDS)))


@pytest.mark.parametrize("R, alpha", [(0.01, 0.01), (0.01, 0.22), (0.88, 0.09), (1.5, 0.01), (1.5, 0.22)])
def test_increments_next_to_the_exponential_laws_asymptote(R, alpha):
    """Compaction next to full density: the ring card (K = 1) at the corners of the calibration's
    box, from states right of the cap's junction within 1e-10 to 1e-3 (relative) of W, where the
    cap hardens so steeply that the return's F moves by more than its tolerance per double of
    ev_pl (a re-entrant punch corner of a fine mesh gets there), compacting increments: every
    update converges or is refused at theoretical density, and returns an admissible state.
    Before the return accepted a bracket resolved to round-off, 25 to 78 of each 4000 failed to
    converge.  (Left of the junction, where shear dilates and the cap's retreat is as steep, about
    3 % still fail: docs/return-mapping.md.)"""
    from importlib import resources

    card = load_material(str(resources.files("solver") / "examples" / "ring-material.yaml"))
    card = card.with_values(R=R, alpha=alpha)

    def near_w(card, rng, n):
        return card.hardening.W * (1.0 - 10.0 ** rng.uniform(-10.0, -3.0, n))

    counts = check_increments(np.random.default_rng(20261217), [card] * 40, near_w, 0.002, True, 0.005)
    assert counts["OK"] > 40 * N_POINTS // 2, counts


@pytest.mark.parametrize("R, alpha, most", [(0.01, 0.01, 70), (0.88, 0.09, 34), (1.5, 0.22, 20)])
def test_shear_next_to_full_density_is_recorded(R, alpha, most):
    """The known gap next to W: from states anywhere in the elastic domain, increments that
    shear the point left of the cap's junction dilate it, and the cap retreats by dpa/dev_pl
    (about 1e6-1e12 MPa there) per unit.  Where the retreat outruns the stress the transition's
    root hides from reduced_root's bracket (junction_root finds it); where it outruns every
    multiplier the backward-Euler system has no solution on any segment.  Those points must
    report not_converged with their state kept, never an inadmissible state; the count is
    printed (docs/return-mapping.md) and may not grow past `most`, its value when junction_root
    was added (81, 166 and more before either fallback; 80, 150, 235 with the round-off one)."""
    from importlib import resources

    card = load_material(str(resources.files("solver") / "examples" / "ring-material.yaml"))
    card = card.with_values(R=R, alpha=alpha)

    def near_w(card, rng, n):
        return card.hardening.W * (1.0 - 10.0 ** rng.uniform(-10.0, -3.0, n))

    counts = check_increments(np.random.default_rng(20261218), [card] * 40, near_w, 0.01, allow_failures=True)
    print(f"R {R}, alpha {alpha}: {counts['NOT_CONVERGED']} of {40 * N_POINTS} not converged, "
          f"{counts['THEORETICAL_DENSITY']} refused at theoretical density")
    assert counts["OK"] > 40 * N_POINTS // 2, counts
    assert counts["NOT_CONVERGED"] <= most, counts


def test_invalid_input_returns_the_committed_state_of_that_point_only():
    """A point with a NaN strain or state is refused (INVALID_INPUT) and hands back its committed
    state untouched, tangent zero; its neighbours are updated as usual."""
    from importlib import resources

    from solver.material import pack

    card = load_material(str(resources.files("solver") / "examples" / "ring-material.yaml"))
    rng = np.random.default_rng(5)
    n = 4
    de = np.tile([-2e-3, -2e-3, -4e-3, 1e-4, 0.0, 0.0], (n, 1))
    stress_n = -rng.uniform(10.0, 60.0, (n, 6)) * np.array([1, 1, 1, 0.1, 0.1, 0.1])
    ev_n, eps_n, rho_n = np.full(n, 0.3), rng.uniform(-1e-3, 1e-3, (n, 6)), np.full(n, 5.5)
    de[1, 2] = np.nan
    ev_n[2] = np.nan
    out = update(pack(card), de, stress_n, ev_n, eps_n, rho_n)
    for i in (1, 2):
        assert out.status[i] == Status.INVALID_INPUT
        assert np.array_equal(out.stress[i], stress_n[i]) and np.array_equal(out.eps_pl[i], eps_n[i])
        assert np.array_equal(out.ev_pl[i], ev_n[i], equal_nan=True) and not out.tangent[i].any()
    for i in (0, 3):
        assert out.status[i] == Status.OK and not np.array_equal(out.stress[i], stress_n[i])
