"""The linear solver of the Newton iterations: ``factor(K)`` then ``solve(b) -> x`` with K x = b.

K is the tangent in CSR form on a pattern that never changes during a run (docs/linear-solver.md):

- :class:`SuperLU` -- SciPy's ``splu`` on the CSR arrays read as CSC (that is K^T, solved with
  ``trans='T'``), with the discretisation's column ordering; ``symmetric_mode`` (SuperLU's
  SymmetricMode: diagonal pivots preferred, the ordering of K + K^T kept) is 15-40 % faster on the
  3-D tangents, which are structurally symmetric and only 1-2 % non-symmetric in value.
- :class:`Pardiso` -- MKL PARDISO (real non-symmetric, mtype 11) through the ``pypardiso`` package's
  library: the symbolic analysis once per pattern (phase 11), a numerical factorisation per tangent
  (phase 22), the solve (phase 33); conditional numerical reproducibility on (``MKL_CBWR=AUTO``,
  iparm(34) the thread count) and MKL's dynamic thread count off, so a run repeats bit for bit on one
  machine however loaded it is (with dynamic threads on, MKL used fewer threads when the other core
  was busy, and 4 of 40 repeated sequences of solves differed in the last bits).
  With ``reuse`` (the 3-D runs' default, ``DPC_PARDISO_REUSE``), a later tangent is solved by
  GMRES (SciPy's) preconditioned with the last factorisation, factorised only when GMRES does not
  converge.  Not PARDISO's own CGS on the old factors (iparm(4), phase 23): with identical inputs
  it returned different iterates from run to run (1 or 16 iterations for the same matrix and
  right-hand side, whatever the thread count or the arrays' alignment), so the lug's first increment
  at a corner converged or failed by chance.

:func:`linear_solver` picks one: the axisymmetric discretisation keeps SuperLU (its results are
the regression reference, bit-identical); the 3-D one takes PARDISO when ``pypardiso`` is installed
(``pip install -e ".[fast]"``) and SuperLU with SymmetricMode otherwise.  The environment variable
``DPC_LINEAR_SOLVER`` (``superlu`` or ``pardiso``) overrides the choice.
"""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

#: PARDISO's iparm (1-based as in MKL's documentation): user values, nested-dissection ordering,
#: 13 pivot perturbation, scaling and weighted matching on, report perturbed pivots
PARDISO_IPARM = {1: 1, 2: 2, 10: 13, 11: 1, 13: 1, 18: -1}
ENV = "DPC_LINEAR_SOLVER"
#: PARDISO only: the GMRES tolerance exponent L of Pardiso(reuse=L); 0 factorises every tangent
REUSE_ENV = "DPC_PARDISO_REUSE"
#: the 3-D runs' default: GMRES to a relative residual of 1e-8, far below what the Newton test needs
REUSE_DEFAULT = 8
#: GMRES on the reused factors: restart length and the iterations allowed before factorising instead
KRYLOV_RESTART, KRYLOV_MAX = 30, 60


#: MKL's CNR constants (mkl_service.h): the branch query, and AUTO (the machine's own branch, fixed)
_MKL_CBWR_BRANCH, _MKL_CBWR_AUTO = 1, 2
# read by MKL when it initialises: set before anything loads it (pypardiso's import does)
os.environ.setdefault("MKL_CBWR", "AUTO")
os.environ.setdefault("MKL_DYNAMIC", "FALSE")


def _reproducible(lib) -> None:
    """MKL's results bit for bit repeatable on one machine: CNR on and a fixed thread count (MKL's
    dynamic threads off), set through the library too in case it was initialised before the
    environment variables were."""
    import ctypes

    lib.MKL_Set_Dynamic(ctypes.c_int(0))
    lib.MKL_CBWR_Get.restype = ctypes.c_int
    if lib.MKL_CBWR_Get(ctypes.c_int(_MKL_CBWR_BRANCH)) != _MKL_CBWR_AUTO:
        lib.MKL_CBWR_Set(ctypes.c_int(_MKL_CBWR_AUTO))


class LinearSolverError(RuntimeError):
    """A singular or failed factorisation (the increment is cut back)."""


class SuperLU:
    name = "superlu"

    def __init__(self, permc_spec: str, symmetric_mode: bool = False):
        self.permc_spec, self.symmetric_mode = permc_spec, symmetric_mode
        self._lu = None

    def factor(self, indptr, indices, data, n: int) -> None:
        # CSR data of K read as CSC is K^T: solve with trans='T'
        KT = sp.csc_matrix((data, indices, indptr), shape=(n, n))
        try:
            self._lu = splu(KT, permc_spec=self.permc_spec,
                            options={"SymmetricMode": True} if self.symmetric_mode else {})
        except RuntimeError as exc:
            raise LinearSolverError(str(exc)) from None

    def solve(self, b):
        return self._lu.solve(b, trans="T")


class Pardiso:
    name = "pardiso"

    def __init__(self, threads: int | None = None, iparm: dict | None = None, reuse: int = 0):
        """``iparm``: PARDISO's iparm (1-based keys) instead of PARDISO_IPARM with CNR; {} = MKL's defaults.
        ``reuse`` L > 0: a new tangent of the same pattern is first solved by GMRES preconditioned with
        the last factorisation, to a true relative residual of 10^-L; it is factorised when GMRES does
        not get there in KRYLOV_MAX iterations.  ``stats`` counts factorisations and GMRES solves."""
        import ctypes

        import pypardiso

        self._ct = ctypes
        self._ps = pypardiso.PyPardisoSolver(mtype=11)      # keeps the library loaded
        _reproducible(self._ps.libmkl)
        self._call = self._ps._mkl_pardiso
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        threads = threads or int(os.environ.get("MKL_NUM_THREADS", os.cpu_count() or 1))
        for k, v in ({**PARDISO_IPARM, 34: threads} if iparm is None else iparm).items():
            self.iparm[k - 1] = v
        self.ia = self.ja = None
        self.a = self.a_factored = np.zeros(1)
        self.n = 0
        self.analysed = False
        self.reuse = int(reuse)
        if not 0 <= self.reuse <= 9:
            raise ValueError(f"reuse: the GMRES tolerance exponent L must be in [0, 9], got {reuse}")
        self.factored = False       # factors of some tangent of this pattern exist (of a_factored)
        self.pending = False        # factor() was given a tangent that is not factorised yet
        self.stats = {"factorisations": 0, "gmres_solves": 0, "gmres_iterations": 0, "gmres_failed": 0}

    def _run(self, phase: int, b=None, a=None):
        """PARDISO's phase on the matrix values ``a`` (default: the last tangent given)."""
        ct = self._ct
        i32, f64 = ct.POINTER(ct.c_int32), ct.POINTER(ct.c_double)
        a = self.a if a is None else a
        b = np.zeros(self.n) if b is None else np.ascontiguousarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        err = ct.c_int32(0)
        perm = np.zeros(0, dtype=np.int32)
        self._call(self.pt.ctypes.data_as(ct.POINTER(ct.c_int64)), ct.byref(ct.c_int32(1)),
                   ct.byref(ct.c_int32(1)), ct.byref(ct.c_int32(11)), ct.byref(ct.c_int32(phase)),
                   ct.byref(ct.c_int32(self.n)), a.ctypes.data_as(f64),
                   self.ia.ctypes.data_as(i32), self.ja.ctypes.data_as(i32), perm.ctypes.data_as(i32),
                   ct.byref(ct.c_int32(1)), self.iparm.ctypes.data_as(i32), ct.byref(ct.c_int32(0)),
                   b.ctypes.data_as(f64), x.ctypes.data_as(f64), ct.byref(err))
        if err.value != 0:
            raise LinearSolverError(f"PARDISO phase {phase}: error {err.value}")
        return x

    def set_pattern(self, indptr, indices, n: int) -> bool:
        """Keep the CSR pattern (one-based copies); False (and the analysis released) when it is new."""
        same = (self.ia is not None and n == self.n and indices.size == self.ja.size
                and np.array_equal(self.ia, indptr + 1) and np.array_equal(self.ja, indices + 1))
        if not same:
            self.release()
            self.n = n
            self.ia = (indptr + 1).astype(np.int32)
            self.ja = (indices + 1).astype(np.int32)
            self._indptr, self._indices = indptr.copy(), indices.copy()
        return same

    def factor(self, indptr, indices, data, n: int) -> None:
        self.set_pattern(indptr, indices, n)
        self.a = np.array(data, dtype=np.float64)
        if not self.analysed:
            self._run(11)
            self.analysed = True
        if self.reuse and self.factored:
            self.pending = True      # solve() tries GMRES on the old factors first
            return
        self._factorise()

    def _factorise(self) -> None:
        self._run(22)
        self.a_factored = self.a
        self.factored, self.pending = True, False
        self.stats["factorisations"] += 1

    def solve(self, b):
        if not self.pending:
            return self._run(33, b)
        self.pending = False
        x, iterations = self._gmres(np.asarray(b, dtype=np.float64))
        self.stats["gmres_solves"] += 1
        if x is not None:
            self.stats["gmres_iterations"] += iterations
            return x
        self.stats["gmres_failed"] += 1
        self._factorise()             # later tangents are preconditioned with these factors
        return self._run(33, b)

    def _gmres(self, b):
        """GMRES on the current tangent, preconditioned with the factors of ``a_factored`` (PARDISO's
        solve, phase 33, on those values: a fixed linear operator): (x, iterations), or (None, its)
        when the true residual is not below 10^-L of |b| after KRYLOV_MAX iterations."""
        from scipy.sparse.linalg import LinearOperator, gmres

        K = sp.csr_matrix((self.a, self._indices, self._indptr), shape=(self.n, self.n))
        M = LinearOperator(K.shape, matvec=lambda r: self._run(33, r, a=self.a_factored), dtype=np.float64)
        rtol = 10.0 ** -self.reuse
        count = [0]

        def tally(_residual):
            count[0] += 1

        x, info = gmres(K, b, rtol=rtol, atol=0.0, restart=KRYLOV_RESTART,
                        maxiter=KRYLOV_MAX // KRYLOV_RESTART, M=M, callback=tally, callback_type="pr_norm")
        ok = info == 0 and np.all(np.isfinite(x)) and np.linalg.norm(b - K @ x) <= rtol * np.linalg.norm(b)
        return (x if ok else None), count[0]

    def release(self) -> None:
        if self.analysed:
            self._run(-1, a=np.zeros(1))
        self.analysed = False
        self.factored = self.pending = False
        self.a = self.a_factored = np.zeros(1)

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass


def pardiso_available() -> bool:
    try:
        import pypardiso  # noqa: F401
    except ImportError:
        return False
    return True


def linear_solver(disc):
    """The linear solver for a discretisation (module docstring)."""
    choice = os.environ.get(ENV, "").strip().lower()
    if choice not in ("", "superlu", "pardiso"):
        raise ValueError(f"environment variable {ENV}={choice!r}: must be superlu or pardiso")
    if disc.dim == 2 and choice != "pardiso":
        return SuperLU(disc.permc_spec)
    if choice == "pardiso" or (choice == "" and pardiso_available()):
        if not pardiso_available():
            raise ValueError(f"{ENV}=pardiso but the pypardiso package is not installed "
                             "(pip install -e '.[fast]')")
        return Pardiso(reuse=pardiso_reuse())
    return SuperLU(disc.permc_spec, symmetric_mode=True)


def pardiso_reuse() -> int:
    """The GMRES tolerance exponent L of the 3-D runs' PARDISO: ``DPC_PARDISO_REUSE`` (0 factorises every
    tangent), default REUSE_DEFAULT."""
    text = os.environ.get(REUSE_ENV, "").strip()
    if not text:
        return REUSE_DEFAULT
    if not text.isdigit() or int(text) > 9:
        raise ValueError(f"environment variable {REUSE_ENV}={text!r}: must be an integer in [0, 9] (the GMRES "
                         "tolerance 10^-L; 0 factorises every tangent)")
    return int(text)
