"""capfit.rsm.optimizer: the Box-Wilson strategy on analytic responses, failures, the
constraint, and the ask/tell state round trip.

Responses are written in the bounds' coded units u in [-1, 1]^2 over the seed's
search space (R in [0.01, 1.5], alpha in [0.01, 0.22], start (0.3, 0.05));
expected optima are known in closed form.
"""
import hashlib
import json

import numpy as np
import pytest

from capfit.rsm import Optimizer, default_maxdes

P = {"R": (0.01, 1.5), "alpha": (0.01, 0.22)}
START = {"R": 0.3, "alpha": 0.05}
LO, HI = np.array([0.01, 0.01]), np.array([1.5, 0.22])


def u(p):
    x = np.array([p["R"], p["alpha"]])
    return (x - 0.5 * (LO + HI)) / (0.5 * (HI - LO))


def run(f, start=START, **settings):
    opt = Optimizer.create(P, start, **settings)
    while not opt.done:
        opt.tell([f(p) for p in opt.ask()])
    return opt


def bowl(t, c=0.1):
    """A quadratic with a cross term, minimum c at coded t."""
    def f(p):
        d = u(p) - t
        return {"ssr": float(d[0] ** 2 + 2 * d[1] ** 2 + 0.5 * d[0] * d[1] + c), "n": 50}
    return f


def test_default_maxdes():
    assert default_maxdes(2) == 25
    # scaled with the CCD size 2^k + 2k + 1
    assert [default_maxdes(k) for k in (1, 3, 4)] == [14, 42, 70]


def test_interior_quadratic_optimum():
    opt = run(bowl(np.array([0.3, -0.2])))
    assert opt.n_evaluations <= 25
    assert np.allclose(u(opt.best()["point"]), [0.3, -0.2], atol=1e-5)
    assert opt.stopping_reason.startswith("model optimum inside the region confirmed")


def test_optimum_on_a_bound():
    # unconstrained minimum at u = (1.4, 0.1): the constrained one is R = 1.5 (upper bound), u2 = 0.1
    opt = run(lambda p: {"ssr": float((u(p)[0] - 1.4) ** 2 + 2 * (u(p)[1] - 0.1) ** 2)})
    assert opt.n_evaluations <= 25
    assert opt.best()["point"]["R"] == 1.5
    assert u(opt.best()["point"])[1] == pytest.approx(0.1, abs=1e-4)


def test_optimum_in_a_corner():
    opt = run(lambda p: {"ssr": float((u(p)[0] - 1.4) ** 2 + 2 * (u(p)[1] + 1.3) ** 2)})
    assert opt.n_evaluations <= 25
    assert opt.best()["point"] == {"R": 1.5, "alpha": 0.01}
    for e in opt.state["evaluations"]:
        assert np.all(np.array(e["point"]) >= LO) and np.all(np.array(e["point"]) <= HI)


def test_saddle_surface():
    # f = (x - 0.3)^2 - 0.5 (y - 0.2)^2: a saddle; over the box the minimum is x = 0.3, y = -1 (lower bound)
    opt = run(lambda p: {"ssr": float(2 + (u(p)[0] - 0.3) ** 2 - 0.5 * (u(p)[1] - 0.2) ** 2)})
    assert opt.n_evaluations <= 25
    assert np.allclose(u(opt.best()["point"]), [0.3, -1.0], atol=1e-5)
    assert any("surface saddle" in line for line in opt.state["log"])


def banana(p):
    """A curved valley y = 0.5 (x - 0.3)^2 - 0.2, minimum 0 at x = 0.25, y = -0.19875."""
    x, y = u(p)
    return {"ssr": float(0.1 * (1 - (x + 0.5) / 0.75) ** 2 + 2 * ((y + 0.2) - 0.5 * (x - 0.3) ** 2) ** 2)}


def test_curved_ridge():
    f0 = banana(START)["ssr"]
    opt = run(banana)                                    # seed settings: MAXDES 25, ABSOBJ 1e-3
    assert opt.n_evaluations <= 25
    assert opt.best()["values"]["ssr"] < 0.02 * f0       # reaches the valley floor
    opt = run(banana, maxdes=60, absobj=1e-5)            # tighter: follows the valley to its minimum
    assert opt.n_evaluations <= 60
    assert np.allclose(u(opt.best()["point"]), [0.25, -0.19875], atol=0.01)


def test_flat_direction_is_reported_unidentifiable():
    opt = run(lambda p: {"ssr": float(1.0 + (u(p)[0] - 0.3) ** 2), "n": 75})
    assert opt.n_evaluations <= 25
    assert u(opt.best()["point"])[0] == pytest.approx(0.3, abs=1e-4)
    region = opt.confidence_region()
    assert any("not identifiable" in w and "alpha" in w for w in region["warnings"])
    assert region["beale"]["identifiable"] is False


def noisy(p):
    """The bowl plus deterministic pseudo-noise uniform in +-0.005 (hash of the point)."""
    h = int(hashlib.sha256(json.dumps(p, sort_keys=True).encode()).hexdigest()[:8], 16) / 2 ** 32 - 0.5
    return {"ssr": bowl(np.array([0.3, -0.2]))(p)["ssr"] + 0.01 * h}


def test_noisy_response():
    opt = run(noisy)
    assert opt.n_evaluations <= 25
    # noise 0.005 on a bowl of unit curvature: optimum located to ~sqrt(0.005) ~ 0.07 coded
    assert np.allclose(u(opt.best()["point"]), [0.3, -0.2], atol=0.07)


def test_failed_points_are_infeasible_not_data():
    calls = []

    def f(p):
        calls.append(p)
        x, y = u(p)
        if x > 0.5:                                      # the FE run fails beyond x = 0.5
            return {"status": "failed", "reason": "no convergence"}
        return {"ssr": float((x - 0.3) ** 2 + (y - 0.2) ** 2)}

    opt = run(f)
    failed = [e for e in opt.state["evaluations"] if e["status"] == "failed"]
    assert failed and all(u(dict(zip(opt.names, e["point"])))[0] > 0.5 for e in failed)
    assert np.allclose(u(opt.best()["point"]), [0.3, 0.2], atol=1e-3)
    assert opt.n_evaluations <= 25
    assert any("failed" in line for line in opt.state["log"])


def test_failed_start():
    opt = run(lambda p: None if u(p)[0] < 0 else {"ssr": 1.0})      # the whole first design fails
    assert opt.done and "no feasible start" in opt.stopping_reason
    assert opt.best() is None and opt.n_evaluations == 5
    # only the start fails: the optimiser steps back to the best neighbour and carries on
    f = bowl(np.array([0.3, -0.2]))
    opt = run(lambda p: None if u(p)[0] < -0.5 else f(p), maxdes=40)     # recovery costs ~15 runs
    assert opt.state["evaluations"][4]["status"] == "failed"
    assert np.allclose(u(opt.best()["point"]), [0.3, -0.2], atol=1e-3)


def test_rmse_constraint_active():
    # maximise r: unconstrained optimum u = (0.5, 0.3) has RMSE 0.25 > 0.23; constrained: u1 = 0.3
    def f(p):
        x, y = u(p)
        return {"r": float(0.8 - 0.3 * ((x - 0.5) ** 2 + (y - 0.3) ** 2)), "rmse": float(0.2 + 0.1 * x)}

    opt = run(f, objective="r", constraint={"rmse": 0.23})
    best = opt.best()
    assert opt.n_evaluations <= 25 and best["feasible"]
    assert np.allclose(u(best["point"]), [0.3, 0.3], atol=2e-3)
    assert best["values"]["rmse"] == pytest.approx(0.23, abs=2e-4)


def test_undefined_r_is_a_failure():
    opt = Optimizer.create(P, START, objective="r")
    opt.tell([{"r": None, "r_undefined": "simulated map is flat", "ssr": 1.0}] + [{"r": 0.5}] * (len(opt.ask()) - 1))
    rec = opt.state["evaluations"][0]
    assert rec["status"] == "failed" and "flat" in rec["reason"]


def test_proposals_are_rounded_canonically():
    opt = run(bowl(np.array([0.3, -0.2])))
    for e in opt.state["evaluations"]:
        for v, q in zip(e["point"], (1e-6, 1e-7)):       # decimal quantum <= 1e-6 of each range
            assert abs(v / q - round(v / q)) < 1e-6
        assert e["key"] == f"R={e['point'][0]!r}@alpha={e['point'][1]!r}"   # the FE run's point string
        assert opt.evaluation(e["key"]) is e          # the public lookup by key


def test_a_state_saved_with_the_old_keys_resumes_as_the_new(tmp_path):
    """States saved before the keys were the FE runs' point strings keyed points by name=value
    joined by ',': loaded, they are renamed everywhere and the run goes on as if never saved."""
    f = bowl(np.array([0.3, -0.2]))
    straight, _ = sequence(f)
    opt = Optimizer.create(P, START)
    for _ in range(3):
        opt.tell([f(p) for p in opt.ask()])
    text = json.dumps(opt.state)
    for e in opt.state["evaluations"]:
        text = text.replace(json.dumps(e["key"]), json.dumps(e["key"].replace("@", ",")))
    assert "@" not in text
    (tmp_path / "old.json").write_text(text)
    old = Optimizer.from_state(tmp_path / "old.json")
    assert old.state == opt.state
    seq = []
    while not old.done:
        seq.append(old.ask())
        old.tell([f(p) for p in seq[-1]])
    assert seq == straight[3:]


def sequence(f, tmp_path=None, resume_at=None, **settings):
    """All proposals of a run; with tmp_path, the state goes through a file at every step
    (resume_at=None) or once after round resume_at."""
    opt = Optimizer.create(P, START, **settings)
    seq, rnd = [], 0
    path = None if tmp_path is None else tmp_path / "state.json"
    while not opt.done:
        if path is not None and (resume_at is None or rnd == resume_at):
            opt.save(path)
            opt = Optimizer.from_state(path)
        pts = opt.ask()
        seq.append(pts)
        if path is not None and resume_at is None:       # also between ask and tell
            opt.save(path)
            opt = Optimizer.from_state(path)
            assert opt.ask() == pts
        opt.tell([f(p) for p in pts])
        rnd += 1
    return seq, opt


@pytest.mark.parametrize("case", ["bowl", "failures", "constraint"])
def test_resume_anywhere_gives_the_same_proposals(tmp_path, case):
    if case == "bowl":
        f, kw = bowl(np.array([0.3, -0.2])), {}
    elif case == "failures":
        f, kw = (lambda p: None if u(p)[0] > 0.5 else {"ssr": float(np.sum((u(p) - [0.3, 0.2]) ** 2))}), {}
    else:
        f = lambda p: {"r": float(0.8 - 0.3 * np.sum((u(p) - [0.5, 0.3]) ** 2)), "rmse": float(0.2 + 0.1 * u(p)[0])}
        kw = {"objective": "r", "constraint": {"rmse": 0.23}}
    ref, opt_ref = sequence(f, **kw)
    every, opt = sequence(f, tmp_path, **kw)
    assert every == ref and opt.state == opt_ref.state
    for j in range(len(ref)):
        seq, _ = sequence(f, tmp_path, resume_at=j, **kw)
        assert seq == ref
    assert (tmp_path / "state.json").stat().st_size < 50_000


def test_tell_validation():
    opt = Optimizer.create(P, START)
    n = len(opt.ask())
    with pytest.raises(ValueError, match=f"expected {n} results"):
        opt.tell([{"ssr": 1.0}])
    with pytest.raises(ValueError, match="finite number"):
        opt.tell([{"ssr": float("nan")}] * n)
    # by key, any order
    keys = opt.keys()
    opt.tell({k: {"ssr": float(i)} for i, k in reversed(list(enumerate(keys)))})
    assert [e["values"]["ssr"] for e in opt.state["evaluations"]] == list(range(n))


def test_create_validation_and_bad_state(tmp_path):
    with pytest.raises(ValueError, match=r"start R=2.0 outside the bounds \[0.01, 1.5\]"):
        Optimizer.create(P, {"R": 2.0, "alpha": 0.05})
    with pytest.raises(ValueError, match="unknown optimiser settings"):
        Optimizer.create(P, START, maxdess=3)
    with pytest.raises(ValueError, match="lower < upper"):
        Optimizer.create({"R": (1.0, 0.5)}, {"R": 0.7})
    bad = tmp_path / "s.json"
    bad.write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="s.json: not an optimiser state"):
        Optimizer.from_state(bad)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_one_to_four_parameters(k):
    names = [f"p{i}" for i in range(k)]
    t = np.linspace(0.55, 0.75, k)                 # optimum, natural units
    A = np.eye(k) + 0.3 * np.ones((k, k))          # correlated curvature

    def f(p):
        x = np.array([p[n] for n in names]) - t
        return {"ssr": float(4 * x @ A @ x + 0.1)}

    opt = Optimizer.create({n: (0.0, 1.0) for n in names}, {n: 0.2 for n in names})
    while not opt.done:
        opt.tell([f(p) for p in opt.ask()])
    assert opt.n_evaluations <= default_maxdes(k)
    assert np.allclose(list(opt.best()["point"].values()), t, atol=1e-5)


def test_inscribed_ccd_run_stays_in_bounds():
    opt = run(bowl(np.array([0.95, -0.95])), ccd="inscribed", maxdes=40)
    pts = np.array([e["point"] for e in opt.state["evaluations"]])
    assert np.all(pts >= LO) and np.all(pts <= HI)
    assert np.allclose(u(opt.best()["point"]), [0.95, -0.95], atol=1e-3)
