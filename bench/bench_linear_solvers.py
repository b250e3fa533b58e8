"""Linear solvers for the 3-D tangents, chosen by measurement (issue 13 item 5).

    python bench/bench_linear_solvers.py [--sizes 1.5 0.9 0.62 0.5] [--stages early late]
        [--solvers superlu pardiso mumps amg precond | SPEC ...] [--repeat 3] [--threads 2]
        [--max-tangents N] [--cache DIR] [--late 0.9] [--capture-deadline S] [--capture-only]
        [--mumps-python PY ...] [--timeout 300] [--json FILE]

Real tangents of the verification part (config/cases/lug.yaml): a run of the shared Newton driver
(solver.fe.solve) at each mesh size, with the run's linear solver wrapped by a spy
(bench/linear_spy.py) that stores every tangent it is given (the CSR data of K) and the right-hand
side of its solve (b = -R), for the whole of two increments: the first ("early": elastic-ish, the
powder at fill density) and the first one starting at pressing fraction ``--late`` ("late":
plastic, Coulomb friction slipping on the die and core rods) -- or the first to converge after
``--capture-deadline`` seconds, or the last converged one if the run fails before.  The run stops
after the late increment.  Cached under ``--cache`` (one folder per size and stage; ``--recapture``
redoes them); the run's own linear solves: PARDISO (analysis reused) for an increment's first
tangent, GMRES preconditioned by that factorisation for its later ones (refactorised if GMRES
misses 1e-10 in 100 iterations) when pypardiso is installed, else SuperLU.

Each solver then runs in a fresh subprocess per (size, stage) -- so that its peak memory is its
own: VmHWM of /proc/self/status at the end, less VmHWM right after the matrices were loaded -- with
``--threads`` OpenMP/MKL/BLAS threads, over the increment's sequence of tangents, ``--repeat`` times
(the median is reported; a worker whose first repeat takes more than a third of ``--timeout``
stops there).  Columns:

    setup   once per increment (or per run, when the pattern is fixed): PARDISO / MUMPS symbolic
            analysis, AMG hierarchy, the factorisation used as a preconditioner (s)
    per-it  per Newton iteration: factor + solve, or the Krylov solve (s, mean over the increment)
    incr    the whole increment: setup + all its iterations (s)
    its     Krylov iterations per Newton iteration (min-max over the increment)
    relres  largest ||K x - b|| / ||b|| over the increment
    peak    extra peak resident memory of the worker (MB)
    det     the solutions bit-identical over the repeats (yes / NO)

Solvers (``--solvers``, families; a missing package skips its rows, saying why):

    superlu   scipy.sparse.linalg.splu, as the driver calls it (CSC = K^T, trans='T'), each
              permc_spec; '+sym' = options SymmetricMode (diag_pivot_thresh 0.001)
    pardiso   MKL PARDISO through pypardiso's library handle (mtype 11, defaults):
              'call' = analysis + factorisation + solve at every iteration (phase 13, what
              pypardiso.spsolve does); 'reuse' = analysis once (phase 11) then phase 22 + 33;
              '+cnr' = conditional numerical reproducibility (MKL_CBWR=AUTO, iparm(34))
    mumps     python-mumps (``import mumps``), 'call' = analyse + factor per iteration, 'reuse' =
              factor(reuse_analysis=True); with ``--mumps-python`` in other interpreters too (e.g.
              a venv with numpy < 2 for the PyPI wheel, or one with python-mumps built on Debian's
              libmumps-seq)
    amg       pyamg (smoothed aggregation / root-node on the 3x3-block BSR matrix with the six
              rigid-body modes in the constraints' local axes; AIR on the CSR) as preconditioner of
              scipy's gmres(restart 50) / bicgstab, to 1e-10 relative residual, at most
              ``--max-krylov`` iterations: 'reuse' = the hierarchy of the increment's first tangent
              for all its iterations, 'rebuild' = a hierarchy per iteration ('/reuse' after the
              spec: that mode only; AIR's set-up takes minutes, so it runs only up to 5k dofs)
    precond   the first tangent's factorisation (PARDISO, else SuperLU) as the preconditioner of
              GMRES for the increment's later tangents (first iteration: a direct solve)
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KRYLOV_RTOL = 1e-10
JSON_MARK = "@@bench-json "      # a worker's result line (libraries may print to stdout too)

# ----------------------------------------------------------------------------------------- helpers


def _status_kb(key):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def _set_threads(n):
    for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[v] = str(n)


def _digest(arrays):
    h = hashlib.sha1()
    for a in arrays:
        h.update(a.tobytes())
    return h.hexdigest()[:12]


# --------------------------------------------------------------------------------- the solvers


def PardisoLU(iparm=None):  # noqa: N802  (a class, built when first needed)
    """The solver's MKL PARDISO (real non-symmetric, mtype 11; solver/fe/linear.py) on scipy CSR
    matrices: ``analyse(K)`` (phase 11) once per pattern, ``factor(K)`` (phase 22) per tangent,
    ``solve(b)`` (phase 33) -> x with K x = b.  ``iparm`` None: MKL's defaults (the bench's
    variants add CNR).  Imported here, not at the top: a worker sets its thread and MKL_CBWR
    environment before numpy and MKL load."""
    import numpy as np

    from solver.fe.linear import Pardiso

    class _PardisoLU(Pardiso):
        def _pattern(self, K):
            return self.set_pattern(K.indptr, K.indices, K.shape[0])

        def analyse(self, K):
            self._pattern(K)
            self.a = np.ascontiguousarray(K.data, dtype=np.float64)
            self._run(11)
            self.analysed = True

        def factor(self, K, reuse=True):
            if not (reuse and self._pattern(K) and self.analysed):
                self.analyse(K)
            self.a = np.ascontiguousarray(K.data, dtype=np.float64)
            self._run(22)

    return _PardisoLU(iparm=iparm or {})


def _time(fn, *a, **k):
    t = time.perf_counter()
    out = fn(*a, **k)
    return time.perf_counter() - t, out


def _relres(K, x, b):
    import numpy as np
    return float(np.linalg.norm(K @ x - b) / max(np.linalg.norm(b), 1e-300))


def run_superlu(variant, mats, bs, B, repeat, budget):
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu
    permc, _, sym = variant.partition("+")
    kw = {"permc_spec": permc}
    if sym:
        kw.update(diag_pivot_thresh=0.001, options={"SymmetricMode": True})
    reps, fill = [], None
    for r in range(repeat):
        t0 = time.perf_counter()
        its, xs, rr = [], [], []
        for K, b in zip(mats, bs):
            KT = sp.csc_matrix((K.data, K.indices, K.indptr), shape=K.shape)
            t = time.perf_counter()
            lu = splu(KT, **kw)
            x = lu.solve(b, trans="T")
            its.append(time.perf_counter() - t)
            fill = lu.L.nnz + lu.U.nnz
            del lu
            xs.append(x)
            rr.append(_relres(K, x, b))
        reps.append({"setup": 0.0, "per_it": statistics.fmean(its), "incr": sum(its), "relres": max(rr),
                     "hash": _digest(xs)})
        if time.perf_counter() - t0 > budget / 3:
            break
    return reps, {"note": f"fill L+U {fill / 1e6:.2f} M"}


#: MKL's defaults for mtype 11 spelt out (iparm(1) = 1 makes PARDISO read them), 1-based
PARDISO_DEFAULTS = {1: 1, 2: 2, 10: 13, 11: 1, 13: 1, 18: -1}


def pardiso_iparm(variant):
    """'+cnr': conditional numerical reproducibility (MKL_CBWR set by the worker before MKL loads,
    iparm(34) = the thread count)."""
    if "+cnr" not in variant:
        return None
    return {**PARDISO_DEFAULTS, 34: int(os.environ.get("MKL_NUM_THREADS", "2"))}


def run_pardiso(variant, mats, bs, B, repeat, budget):
    reps = []
    iparm = pardiso_iparm(variant)
    variant = variant.split("+")[0]
    for r in range(repeat):
        t0 = time.perf_counter()
        lu = PardisoLU(iparm)
        its, xs, rr = [], [], []
        setup = 0.0
        for i, (K, b) in enumerate(zip(mats, bs)):
            if variant == "reuse" and i == 0:
                setup, _ = _time(lu.analyse, K)
            t = time.perf_counter()
            if variant == "reuse":
                lu.factor(K)
                x = lu.solve(b)
            else:                       # phase 13 = 11 + 22 + 33 at every call
                lu._pattern(K)
                lu.a = K.data
                x = lu._run(13, b)
                lu.analysed = True
            its.append(time.perf_counter() - t)
            xs.append(x)
            rr.append(_relres(K, x, b))
        perturbed = int(lu.iparm[13])   # iparm(14): perturbed pivots of the last factorisation
        lu.release()
        reps.append({"setup": setup, "per_it": statistics.fmean(its), "incr": setup + sum(its),
                     "relres": max(rr), "hash": _digest(xs)})
        if time.perf_counter() - t0 > budget / 3:
            break
    return reps, {"note": f"fill L+U {int(lu.iparm[17]) / 1e6:.2f} M, perturbed pivots {perturbed}"}


def run_mumps(variant, mats, bs, B, repeat, budget):
    import mumps
    import scipy.sparse as sp
    mode, _, ordering = variant.partition(":")
    ordering = ordering or "auto"
    reps = []
    for r in range(repeat):
        t0 = time.perf_counter()
        its, xs, rr = [], [], []
        setup = 0.0
        ctx = mumps.Context()
        for i, (K, b) in enumerate(zip(mats, bs)):
            if mode == "reuse" and i == 0:
                t = time.perf_counter()
                ctx.set_matrix(sp.coo_matrix(K))
                ctx.analyze(ordering=ordering)
                setup = time.perf_counter() - t
            t = time.perf_counter()
            ctx.set_matrix(sp.coo_matrix(K))
            ctx.factor(ordering=ordering, reuse_analysis=(mode == "reuse"))
            x = ctx.solve(b)
            its.append(time.perf_counter() - t)
            xs.append(x)
            rr.append(_relres(K, x, b))
        used = mumps.mumps.ordering_name[ctx.mumps_instance.infog[7]] if hasattr(mumps, "mumps") else "?"
        fill = ctx.mumps_instance.infog[29]     # INFOG(29): entries in the factors
        del ctx                                 # its destructor frees MUMPS's memory (job -2)
        reps.append({"setup": setup, "per_it": statistics.fmean(its), "incr": setup + sum(its),
                     "relres": max(rr), "hash": _digest(xs)})
        if time.perf_counter() - t0 > budget / 3:
            break
    import numpy
    return reps, {"note": f"ordering {used}, fill {fill / 1e6:.2f} M, numpy {numpy.__version__}"}


def _krylov(name, K, b, M, maxit):
    import numpy as np
    from scipy.sparse.linalg import bicgstab, gmres
    count = [0]

    def cb(_):
        count[0] += 1
    if name == "gmres":
        x, info = gmres(K, b, rtol=KRYLOV_RTOL, atol=0.0, restart=50, maxiter=max(maxit // 50, 1), M=M,
                        callback=cb, callback_type="pr_norm")
    else:
        x, info = bicgstab(K, b, rtol=KRYLOV_RTOL, atol=0.0, maxiter=maxit, M=M, callback=cb)
    if not np.all(np.isfinite(x)):
        x = np.zeros_like(b)
    return x, count[0]


def _hierarchy(kind, K, B):
    """The hierarchy, with one V-cycle applied so that pyamg's lazy parts (the smoothers' block
    inverses, the coarse solver's factorisation) are set up here, not in the first Krylov solve."""
    import numpy as np
    import pyamg
    co = {"coarse_solver": "splu", "max_coarse": 300}
    if kind == "air":
        ml = pyamg.air_solver(K.tocsr(), coarse_solver="splu")
    elif kind == "rootnode":
        ml = pyamg.rootnode_solver(K.tobsr(blocksize=(3, 3)), B=B, symmetry="nonsymmetric", **co)
    elif kind == "sa-evol":
        ml = pyamg.smoothed_aggregation_solver(
            K.tobsr(blocksize=(3, 3)), B=B, symmetry="nonsymmetric",
            strength=("evolution", {"k": 2, "epsilon": 4.0}), smooth=("energy", {"krylov": "gmres", "degree": 2}),
            presmoother=("gauss_seidel_nr", {"sweep": "symmetric"}),
            postsmoother=("gauss_seidel_nr", {"sweep": "symmetric"}), **co)
    else:
        ml = pyamg.smoothed_aggregation_solver(K.tobsr(blocksize=(3, 3)), B=B, symmetry="nonsymmetric", **co)
    ml.aspreconditioner(cycle="V") @ np.ones(K.shape[0])
    return ml


def run_amg(variant, mats, bs, B, repeat, budget, maxit=1000):
    """variant 'KIND+KRYLOV': both modes in one worker -- reuse (the first tangent's hierarchy for
    all) and rebuild (a hierarchy per tangent)."""
    variant, _, only = variant.partition("/")
    kind, _, kry = variant.partition("+")
    modes = (only,) if only else ("reuse", "rebuild")
    out = {m: [] for m in modes}
    for r in range(repeat):
        t0 = time.perf_counter()
        for mode in modes:
            its, xs, rr, kits, setups = [], [], [], [], []
            ml = None
            for i, (K, b) in enumerate(zip(mats, bs)):
                if ml is None or mode == "rebuild":
                    ts, ml = _time(_hierarchy, kind, K, B)
                    setups.append(ts)
                M = ml.aspreconditioner(cycle="V")
                t, (x, n) = _time(_krylov, kry, K, b, M, maxit)
                its.append(t + (setups[-1] if mode == "rebuild" else 0.0))
                kits.append(n)
                xs.append(x)
                rr.append(_relres(K, x, b))
            setup = setups[0] if mode == "reuse" else 0.0
            out[mode].append({"setup": setup, "per_it": statistics.fmean(its), "incr": setup + sum(its),
                              "relres": max(rr), "hash": _digest(xs), "its": kits,
                              "levels": len(ml.levels)})
        if time.perf_counter() - t0 > budget / 3:
            break
    return out, {"note": f"{out[modes[0]][0]['levels']} levels"}


def run_precond(variant, mats, bs, B, repeat, budget, maxit=500):
    """variant 'pardiso' or 'superlu': the first tangent factorised, GMRES for the later ones."""
    import numpy as np
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, splu
    reps = []
    for r in range(repeat):
        t0 = time.perf_counter()
        its, xs, rr, kits = [], [], [], []
        setup = 0.0
        lu = None
        for i, (K, b) in enumerate(zip(mats, bs)):
            if i == 0:
                t = time.perf_counter()
                if variant.startswith("pardiso"):
                    lu = PardisoLU(pardiso_iparm(variant))
                    lu.factor(K)
                    apply = lu.solve
                else:
                    f = splu(sp.csc_matrix((K.data, K.indices, K.indptr), shape=K.shape),
                             permc_spec="MMD_AT_PLUS_A")
                    apply = lambda v, f=f: f.solve(v, trans="T")        # noqa: E731
                setup = time.perf_counter() - t
                t, x = _time(apply, b)
                n = 0
            else:
                M = LinearOperator(K.shape, matvec=apply, dtype=np.float64)
                t, (x, n) = _time(_krylov, "gmres", K, b, M, maxit)
            its.append(t)
            kits.append(n)
            xs.append(x)
            rr.append(_relres(K, x, b))
        if variant.startswith("pardiso"):
            lu.release()
        reps.append({"setup": setup, "per_it": statistics.fmean(its), "incr": setup + sum(its),
                     "relres": max(rr), "hash": _digest(xs), "its": kits[1:] or [0]})
        if time.perf_counter() - t0 > budget / 3:
            break
    return reps, {"note": "iteration 0 direct; its = GMRES on the later tangents"}


RUNNERS = {"superlu": run_superlu, "pardiso": run_pardiso, "mumps": run_mumps, "amg": run_amg,
           "precond": run_precond}
REQUIRES = {"pardiso": "pypardiso", "mumps": "mumps", "amg": "pyamg", "precond": None, "superlu": None}


def worker(spec, set_dir, repeat, budget, threads, max_tangents=None):
    """Runs in a fresh interpreter: loads one increment's tangents, runs one solver spec, prints JSON."""
    import numpy as np
    import scipy.sparse as sp
    family, _, variant = spec.partition(":")
    d = Path(set_dir)
    meta = json.loads((d / "meta.json").read_text())
    indptr, indices = np.load(d / "indptr.npy"), np.load(d / "indices.npy")
    n = meta["n_dof"]
    n_tangents = min(meta["n_tangents"], max_tangents or meta["n_tangents"])
    mats = [sp.csr_matrix((np.load(d / f"data_{i}.npy"), indices, indptr), shape=(n, n))
            for i in range(n_tangents)]
    bs = [np.load(d / f"b_{i}.npy") for i in range(n_tangents)]
    B = np.load(d / "B.npy")
    for K in mats:
        K.has_sorted_indices = True
    if "+cnr" in variant:
        os.environ["MKL_CBWR"] = "AUTO"
    if family == "pardiso" or variant.startswith("pardiso"):
        __import__("pypardiso")
    base = _status_kb("VmHWM")
    reps, info = RUNNERS[family](variant, mats, bs, B, repeat, budget)
    peak = _status_kb("VmHWM")
    groups = reps if isinstance(reps, dict) else {"": reps}
    rows = []
    for mode, rs in groups.items():
        rows.append({"solver": spec + (f" ({mode})" if mode else ""), "repeats": len(rs),
                     "setup": statistics.median(x["setup"] for x in rs),
                     "per_it": statistics.median(x["per_it"] for x in rs),
                     "incr": statistics.median(x["incr"] for x in rs),
                     "relres": max(x["relres"] for x in rs), "its": rs[0].get("its"),
                     "det": len({x["hash"] for x in rs}) == 1 if len(rs) > 1 else None,
                     "hash": rs[0]["hash"]})
    print(JSON_MARK + json.dumps({"rows": rows, "peak_mb": (peak - base) / 1024, "base_mb": base / 1024,
                      "note": info.get("note", ""), "threads": threads}))


def probe(family):
    """Why a family cannot run in this interpreter ('' if it can)."""
    mod = REQUIRES.get(family)
    if family == "precond":
        mod = None
    if mod is None:
        return ""
    try:
        __import__(mod)
    except Exception as exc:        # noqa: BLE001 -- any import failure is a reason to skip
        return f"{mod} not importable ({type(exc).__name__}: {str(exc).splitlines()[0][:90]})"
    return ""


# ------------------------------------------------------------------------------------ capture


def capture(size, late, out_root, max_increments=200, deadline=None):
    """Run the lug at mesh size ``size`` and store the tangents of its first and of its first
    increment starting at pressing fraction >= ``late`` (or the first to converge after ``deadline``
    seconds of the run)."""
    import dataclasses

    import numpy as np
    import scipy.sparse as sp
    import solver.fe.solve as S
    from solver.fe.case import load_case
    from solver.fe.mesh import build_mesh

    from linear_spy import wrapped_linear_solver

    case = load_case(ROOT / "config" / "cases" / "lug.yaml")
    case = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=size),
                               increments=dataclasses.replace(case.increments, max_increments=max_increments))
    mesh = build_mesh(case)
    try:
        lu = PardisoLU()
        standin = "PARDISO + GMRES"
    except Exception:       # noqa: BLE001
        lu, standin = None, "SuperLU"
    from scipy.sparse.linalg import LinearOperator
    st = {"buf": [], "done": set(), "n_conv": 0, "t_solve": 0.0, "n_solve": 0, "n_factor": 0}

    class _Stop(Exception):
        pass

    class _Spy:
        """Stands in for the run's linear solver (bench/linear_spy.py): stores every tangent and
        right-hand side; the solves are the stand-in's, or the run's own solver's without PARDISO."""

        def __init__(self, own):
            self.own = own

        def factor(self, indptr, indices, data, n):
            self.entry = {"data": data.copy()}
            st["buf"].append(self.entry)
            self.K = K = sp.csr_matrix((data.copy(), indices, indptr), shape=(n, n))
            t = time.perf_counter()
            # PARDISO: the increment's first tangent factorised, its later ones solved by GMRES with
            # that factorisation as the preconditioner (refactorised if GMRES misses 1e-10 in 100
            # iterations)
            self.first = len(st["buf"]) == 1
            if lu is None:
                self.own.factor(indptr, indices, data, n)
            elif self.first:
                lu.factor(K)
                st["n_factor"] += 1
            st["t_solve"] += time.perf_counter() - t

        def solve(self, b):
            K = self.K
            self.entry["b"] = np.array(b, copy=True)
            t = time.perf_counter()
            if lu is None:
                x = self.own.solve(b)
            elif self.first:
                x = lu.solve(b)
            else:
                x, _ = _krylov("gmres", K, b, LinearOperator(K.shape, matvec=lu.solve), 100)
                if _relres(K, x, b) > 10 * KRYLOV_RTOL:
                    lu.factor(K)
                    st["n_factor"] += 1
                    x = lu.solve(b)
            st["t_solve"] += time.perf_counter() - t
            st["n_solve"] += 1
            return x

    def save(stage, run, t0, t1, inc=None):
        d = Path(out_root) / stage
        d.mkdir(parents=True, exist_ok=True)
        ents = [e for e in st["buf"] if "b" in e]
        np.save(d / "indptr.npy", run.indptr)
        np.save(d / "indices.npy", run.indices)
        for i, e in enumerate(ents):
            np.save(d / f"data_{i}.npy", e["data"])
            np.save(d / f"b_{i}.npy", e["b"])
        x = run.x_n - run.x_n.mean(axis=0)
        nd = run.n_dof
        cols = []
        for k in range(3):                      # translations
            v = np.zeros(nd)
            v[k::3] = 1.0
            cols.append(v)
        for a, b_ in ((0, 1), (1, 2), (2, 0)):  # rotations in the planes (a, b)
            v = np.zeros(nd)
            v[a::3] = -x[:, b_]
            v[b_::3] = x[:, a]
            cols.append(v)
        B = np.column_stack([run.tooling.local_vector(c) for c in cols])
        np.save(d / "B.npy", B)
        K = sp.csr_matrix((ents[-1]["data"], run.indices, run.indptr), shape=(nd, nd))
        rows = np.repeat(np.arange(nd), np.diff(K.indptr))
        off = (K.indices != rows) & (K.data != 0.0)
        n_off = np.bincount(rows[off], minlength=nd)
        fixed = np.flatnonzero(n_off == 0)
        free = np.ones(nd, bool)
        free[fixed] = False
        Kf = K[free][:, free]
        asym = float(sp.linalg.norm(Kf - Kf.T) / sp.linalg.norm(Kf))
        tool = run.tooling
        stick = getattr(tool, "stick", None)
        surf = run.surface_n
        meta = {"size": size, "stage": stage, "n_dof": int(nd), "nnz": int(run.indices.size),
                "n_tangents": len(ents), "t0": float(t0), "t1": float(t1), "increment": inc or st["n_conv"] + 1,
                "fixed_rows": int(fixed.size), "slip_rows": int(len(tool.slip_rows()[0])),
                "wall_records": int(stick.size) if stick is not None else 0,
                "sticking": int(np.count_nonzero(stick)) if stick is not None else 0,
                "plastic_elements": float(np.count_nonzero(surf > 0) / surf.size),
                "density": [float(run.density_n.min()), float(run.density_n.max())],
                "asymmetry_free": asym, "capture_solver": standin}
        (d / "meta.json").write_text(json.dumps(meta, indent=1))
        print(f"  captured {stage}: increment {meta['increment']} t {t0:.4f}->{t1:.4f}, "
              f"{len(ents)} tangents, {nd} dofs", flush=True)

    orig_inc = S._Run.increment

    def increment(self, t0, t1, scale, tol, max_newton):
        st["buf"] = []
        res = orig_inc(self, t0, t1, scale, tol, max_newton)
        stage = None
        if st["n_conv"] == 0:
            stage = "early"
        elif "late" not in st["done"] and (t0 >= late - 1e-9 or (
                deadline and time.perf_counter() - t_start > deadline)):
            stage = "late"
        if stage:
            save(stage, self, t0, t1)
            st["done"].add(stage)
        else:
            st["last"] = (self, t0, t1, st["buf"], st["n_conv"] + 1)
        st["n_conv"] += 1
        print(f"    increment {st['n_conv']} to t {t1:.4f} converged at {time.perf_counter() - t_start:.0f} s",
              flush=True)
        if {"early", "late"} <= st["done"]:
            raise _Stop("captured")
        return res

    S._Run.increment = increment
    t = t_start = time.perf_counter()
    try:
        with wrapped_linear_solver(_Spy):
            sol = S.solve(case, mesh)
    finally:
        S._Run.increment = orig_inc
    wall = time.perf_counter() - t
    ok = "captured" in sol.message
    if not ok and "early" in st["done"] and st.get("last"):
        # the run ended before --late: its last converged increment stands for the late one
        run, t0, t1, st["buf"], inc = st["last"]
        print(f"  the run ended at t {sol.time[-1] if len(sol.time) else 0:.4f} ({sol.message[:160]}); "
              f"its last converged increment is the late one", flush=True)
        save("late", run, t0, t1, inc)
        ok = True
    print(f"  capture run {size} mm: {wall:.0f} s, {sol.n_newton_iterations} Newton iterations, linear "
          f"solves ({standin}) {st['t_solve']:.0f} s over {st['n_solve']} ({st['n_factor']} factorisations); "
          f"{'ok' if ok else sol.status + ': ' + sol.message}", flush=True)
    return ok


# ------------------------------------------------------------------------------------ install sizes


def install_sizes(packages):
    """{package: (MB of its files, MB with its dependencies)} from the installed distributions' RECORDs."""
    from importlib import metadata
    import re

    def own(name):
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            return None, []
        tot = 0
        for f in dist.files or []:
            p = dist.locate_file(f)
            try:
                tot += os.path.getsize(p)
            except OSError:
                pass
        reqs = [re.split(r"[ ;<>=!~\[(]", r, maxsplit=1)[0] for r in (dist.requires or []) if "extra ==" not in r]
        return tot / 2 ** 20, reqs
    out = {}
    for p in packages:
        mb, reqs = own(p)
        if mb is None:
            continue
        seen, todo, total = {p.lower()}, list(reqs), mb
        skip = {"numpy", "scipy", "setuptools", "pytest", "mpi4py"}    # the project has these already
        while todo:
            r = todo.pop().lower()
            if r in seen or r in skip:
                continue
            seen.add(r)
            m2, r2 = own(r)
            if m2 is not None:
                total += m2
                todo += r2
        out[p] = (mb, total, sorted(seen - {p.lower()}))
    return out


def debian_sizes(pkgs):
    out = {}
    for p in pkgs:
        try:
            kb = subprocess.run(["dpkg-query", "-W", "-f=${Installed-Size}", p], capture_output=True,
                                text=True, timeout=10).stdout.strip()
            if kb:
                out[p] = int(kb) / 1024
        except Exception:       # noqa: BLE001
            pass
    return out


# ------------------------------------------------------------------------------------------ main


DEFAULT_SPECS = {
    "superlu": ["superlu:MMD_AT_PLUS_A", "superlu:COLAMD", "superlu:MMD_ATA", "superlu:MMD_AT_PLUS_A+sym",
                "superlu:COLAMD+sym"],
    "pardiso": ["pardiso:call", "pardiso:reuse", "pardiso:call+cnr", "pardiso:reuse+cnr"],
    "mumps": ["mumps:call", "mumps:reuse"],
    "amg": ["amg:sa+gmres", "amg:sa+bicgstab", "amg:sa-evol+gmres", "amg:rootnode+gmres", "amg:air+gmres/reuse"],
    "precond": ["precond:pardiso", "precond:pardiso+cnr", "precond:superlu"],
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1.5, 0.9, 0.62, 0.5], help="mesh sizes, mm")
    ap.add_argument("--stages", nargs="+", default=["early", "late"], choices=["early", "late"])
    ap.add_argument("--solvers", nargs="+", default=list(DEFAULT_SPECS),
                    help="families (superlu pardiso mumps amg precond) or specs such as superlu:COLAMD")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--late", type=float, default=0.9, help="pressing fraction of the late increment")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "lug-tangents"))
    ap.add_argument("--recapture", action="store_true")
    ap.add_argument("--capture-deadline", type=float,
                    help="s: the first increment converging after this much of the capture run is the late one")
    ap.add_argument("--capture-only", action="store_true")
    ap.add_argument("--mumps-python", nargs="*", default=[],
                    help="other interpreters to run the MUMPS rows in (e.g. a venv with numpy < 2)")
    ap.add_argument("--timeout", type=float, default=300.0, help="per solver worker, s")
    ap.add_argument("--superlu-max-dofs", type=int, default=60000,
                    help="SuperLU above this size: MMD_AT_PLUS_A only, one repeat; above 1.5x: skipped")
    ap.add_argument("--amg-max-dofs", type=int, default=10 ** 9)
    ap.add_argument("--max-krylov", type=int, default=1000)
    ap.add_argument("--max-tangents", type=int, help="use only the first N tangents of each increment")
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--set", help=argparse.SUPPRESS)
    ap.add_argument("--capture", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--probe", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)

    if a.worker:
        worker(a.worker, a.set, a.repeat, a.timeout, a.threads, a.max_tangents)
        return 0
    if a.probe:
        print(json.dumps({"why": probe(a.probe), "python": sys.executable}))
        return 0
    if a.capture is not None:
        ok = capture(a.capture, a.late, Path(a.cache) / f"lug_{a.capture:g}", deadline=a.capture_deadline)
        return 0 if ok else 1

    env = dict(os.environ)
    _set_threads(a.threads)
    env.update({k: os.environ[k] for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                           "NUMBA_NUM_THREADS")})
    me = [sys.executable, str(Path(__file__).resolve())]
    print(f"# {' '.join(['python', 'bench/bench_linear_solvers.py'] + (argv if argv is not None else sys.argv[1:]))}")
    print(f"# load before: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} "
          f"(1/5/15 min), {os.cpu_count()} cores, threads {a.threads}")
    # captures
    for s in a.sizes:
        d = Path(a.cache) / f"lug_{s:g}"
        if a.recapture or not all((d / st / "meta.json").exists() for st in a.stages):
            print(f"# capturing the lug's tangents at {s:g} mm into {d}", flush=True)
            r = subprocess.run(me + ["--capture", f"{s:g}", "--late", str(a.late), "--cache", a.cache]
                               + (["--capture-deadline", str(a.capture_deadline)] if a.capture_deadline else []),
                               env=env)
            if r.returncode:
                print(f"# capture at {s:g} mm failed", flush=True)
    if a.capture_only:
        return 0

    specs = []
    for s in a.solvers:
        specs += DEFAULT_SPECS.get(s, [s])
    pythons = {"": sys.executable}
    for p in a.mumps_python:
        pythons[p] = p
    skipped = {}
    rows = []
    for s in a.sizes:
        for stage in a.stages:
            d = Path(a.cache) / f"lug_{s:g}" / stage
            if not (d / "meta.json").exists():
                continue
            meta = json.loads((d / "meta.json").read_text())
            n = meta["n_dof"]
            print(f"\n## {s:g} mm, {stage}: {n} dofs, nnz {meta['nnz'] / 1e6:.2f} M, increment {meta['increment']} "
                  f"(t {meta['t0']:.3f} -> {meta['t1']:.3f}), {meta['n_tangents']} tangents"
                  f"{f' (first {a.max_tangents} used)' if a.max_tangents and a.max_tangents < meta['n_tangents'] else ''}; "
                  f"{meta['fixed_rows']} prescribed rows, {meta['slip_rows']} slip rows, "
                  f"{meta['sticking']}/{meta['wall_records']} wall records sticking, "
                  f"{100 * meta['plastic_elements']:.0f} % elements plastic, density "
                  f"{meta['density'][0]:.2f}-{meta['density'][1]:.2f} g/cm3, "
                  f"||K-K^T||/||K|| (free) {meta['asymmetry_free']:.2e}", flush=True)
            hdr = (f"{'solver':34s} {'setup s':>8s} {'per-it s':>9s} {'incr s':>8s} {'its':>9s} "
                   f"{'relres':>8s} {'peak MB':>8s} {'det':>4s}  note")
            print(hdr)
            for spec in specs:
                family = spec.split(":")[0]
                if family == "mumps":
                    pys = list(pythons.values())
                else:
                    pys = [sys.executable]
                for py in pys:
                    label_py = "" if py == sys.executable else f" [{Path(py).parents[1].name}]"
                    if (family, py) not in skipped:
                        why = json.loads(subprocess.run([py, me[1], "--probe", family], capture_output=True,
                                                        text=True, env=env).stdout or '{"why": "probe failed"}')["why"]
                        skipped[(family, py)] = why
                    why = skipped[(family, py)]
                    if spec.startswith("precond:pardiso") and skipped.get(("pardiso", py)) is None:
                        skipped[("pardiso", py)] = probe("pardiso")
                    if spec.startswith("precond:pardiso") and skipped[("pardiso", py)]:
                        why = skipped[("pardiso", py)]
                    if not why and family in ("superlu",) or spec == "precond:superlu":
                        if n > 1.5 * a.superlu_max_dofs:
                            why = f"skipped above {1.5 * a.superlu_max_dofs:.0f} dofs (--superlu-max-dofs)"
                        elif n > a.superlu_max_dofs and spec not in ("superlu:MMD_AT_PLUS_A",):
                            why = f"only MMD_AT_PLUS_A above {a.superlu_max_dofs} dofs"
                    if not why and family == "amg" and n > a.amg_max_dofs:
                        why = f"skipped above {a.amg_max_dofs} dofs (--amg-max-dofs)"
                    if not why and spec.startswith("amg:air") and n > 5000:
                        why = "AIR only up to 5k dofs (its set-up takes minutes there)"
                    if why:
                        print(f"{spec + label_py:34s} skipped: {why}", flush=True)
                        continue
                    rep = 1 if (family == "superlu" and n > a.superlu_max_dofs) else a.repeat
                    cmd = [py, me[1], "--worker", spec, "--set", str(d), "--repeat", str(rep),
                           "--timeout", str(a.timeout), "--threads", str(a.threads)]
                    if a.max_tangents:
                        cmd += ["--max-tangents", str(a.max_tangents)]
                    t = time.perf_counter()
                    try:
                        r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=a.timeout)
                    except subprocess.TimeoutExpired:
                        print(f"{spec + label_py:34s} timeout after {a.timeout:.0f} s", flush=True)
                        rows.append({"size": s, "stage": stage, "n_dof": n, "solver": spec + label_py,
                                     "timeout": a.timeout})
                        continue
                    found = [ln[len(JSON_MARK):] for ln in r.stdout.splitlines() if ln.startswith(JSON_MARK)]
                    if r.returncode or not found:
                        err = ((r.stderr.strip() or r.stdout.strip()).splitlines() or ["?"])[-1][:110]
                        print(f"{spec + label_py:34s} failed (exit {r.returncode}): {err}", flush=True)
                        continue
                    res = json.loads(found[-1])
                    for row in res["rows"]:
                        its = row["its"]
                        its_s = "" if its is None else (f"{min(its)}-{max(its)}" if min(its) != max(its) else f"{its[0]}")
                        if its is not None and row["relres"] > 10 * KRYLOV_RTOL:
                            its_s += "!"
                        det = "" if row["det"] is None else ("yes" if row["det"] else "NO")
                        print(f"{row['solver'] + label_py:34s} {row['setup']:8.3f} {row['per_it']:9.3f} "
                              f"{row['incr']:8.2f} {its_s:>9s} {row['relres']:8.1e} {res['peak_mb']:8.0f} "
                              f"{det:>4s}  {res['note']}", flush=True)
                        rows.append({"size": s, "stage": stage, "n_dof": n, **row, "solver": row["solver"] + label_py,
                                     "peak_mb": res["peak_mb"], "note": res["note"], "wall": time.perf_counter() - t})
    print(f"\n# load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())} (1/5/15 min)")
    print("# 'its' ending in '!': the Krylov solve missed 1e-10 (relres = the worst true residual reached)")
    # install sizes
    print("\n# install size (files of the distribution; with its dependencies beyond numpy/scipy):")
    for py in pythons.values():
        code = ("import json, sys; sys.path.insert(0, %r); import bench_linear_solvers as b; "
                "print(json.dumps(b.install_sizes(['pypardiso', 'pyamg', 'python-mumps', 'mumpspy', 'scipy'])))"
                % str(Path(__file__).resolve().parent))
        r = subprocess.run([py, "-c", code], capture_output=True, text=True)
        try:
            sizes = json.loads(r.stdout.strip().splitlines()[-1])
        except Exception:       # noqa: BLE001
            sizes = {}
        for p, (mb, tot, deps) in sizes.items():
            print(f"  {p:12s} {mb:8.1f} MB, {tot:8.1f} MB with {', '.join(deps) or '-'}   [{py}]")
    deb = debian_sizes(["libmumps-seq-5.5", "libscotch-7.0", "libmetis5", "libopenblas0-pthread", "libgfortran5"])
    if deb:
        print("  Debian packages: " + ", ".join(f"{k} {v:.1f} MB" for k, v in deb.items()))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    if "--worker" in sys.argv or "--capture" in sys.argv:
        i = sys.argv.index("--threads") + 1 if "--threads" in sys.argv else None
        _set_threads(int(sys.argv[i]) if i else 2)
        sys.path.insert(0, str(ROOT))
    sys.exit(main())
