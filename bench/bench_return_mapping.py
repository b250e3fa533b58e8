"""Return-mapping throughput and numba compile/load times (issue 2, section 5).

    python bench/bench_return_mapping.py [--points 100000]

Prints: point updates per second on one core for points in cap loading
(every point plastic on the cap), after compilation; and the time of the
first call in a fresh process with an empty numba cache (compile) and with
a warm one (load).  Goal: >= 1e6 updates/s.  Also prints the elastic share of
the cost and the throughput with K = 0.9, which takes the tensor-space return.
The machine's speed varies by up to 25 % between runs; the best of the repeats
is the figure of the code, the median that of the moment.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
from solver.card import load_material
from solver.material import pack, update
card = load_material('config/ring-material.yaml')
update(pack(card), np.full((1, 6), -1e-3), np.zeros((1, 6)), np.array([card.ev_pl0]), np.zeros((1, 6)),
       np.array([card.fill_density]))
print(time.perf_counter() - t0)
"""


def first_call_seconds(cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", FIRST_CALL], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def cap_loading(n: int):
    """n points on the ring's cap at various densities, each given a compressive increment."""
    import numpy as np

    from solver.card import load_material

    card = load_material(ROOT / "config/ring-material.yaml")
    rng = np.random.default_rng(0)
    ev = card.ev_pl0 + rng.uniform(0.1, 0.6, n)
    pb = np.array([card.pb(e) for e in ev])
    rho = card.fill_density * np.exp(ev - card.ev_pl0)
    sig = np.zeros((n, 6))
    sig[:, :3] = -0.98 * pb[:, None]
    sig[:, 2] -= 0.05 * pb          # a little axial deviator, as in die pressing
    de = np.zeros((n, 6))
    de[:, 2] = -rng.uniform(2e-3, 5e-3, n)
    de[:, 3] = rng.uniform(-1e-3, 1e-3, n)
    return card, de, sig, ev, np.zeros((n, 6)), rho


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as cache:
        cold = first_call_seconds(cache)
        warm = first_call_seconds(cache)
    print(f"first call, empty numba cache (compile): {cold:6.2f} s")
    print(f"first call, warm numba cache (load):     {warm:6.2f} s")

    import numpy as np

    from solver.material import Surface, pack, update

    card, de, sig, ev, eps_pl, rho = cap_loading(args.points)

    def timed(arrays, de_):
        res = update(arrays, de_, sig, ev, eps_pl, rho)          # compile or load
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            update(arrays, de_, sig, ev, eps_pl, rho)
            times.append(time.perf_counter() - t0)
        times = np.array(times) * 1e6 / args.points
        return res, times

    res, times = timed(pack(card), de)
    surfaces = np.bincount(res.surface, minlength=6)
    print(f"points: {args.points}, on the cap: {surfaces[Surface.CAP]}, status ok: {(res.status == 0).sum()},"
          f" substeps used: max {res.substeps.max()}")
    print(f"return mapping, cap loading, one core: {1e6 / times.min():,.0f} point updates/s"
          f" ({times.min():.2f} us per point; best of {args.repeats}, median {np.median(times):.2f} us)")
    # the same points unloading (elastic): the cost of everything but the return itself
    res, times = timed(pack(card), -1e-3 * de)
    assert (res.surface == Surface.ELASTIC).all()
    print(f"  of which the elastic part (same points, unloading): {times.min():.2f} us per point")
    # K < 1 takes the tensor-space Newton (8 unknowns) from the invariant-space root
    k_card = card.with_values(K=0.9)
    res, times = timed(pack(k_card), de)
    print(f"same points with K = 0.9 (tensor-space return): {1e6 / times.min():,.0f} point updates/s"
          f" ({times.min():.2f} us per point), on the cap: {(res.surface == Surface.CAP).sum()}")


if __name__ == "__main__":
    main()
