"""The linear solver of the Newton iterations: ``factor(K)`` then ``solve(b) -> x`` with K x = b.

K is the tangent in CSR form on a pattern that never changes during a run (docs/linear-solver.md):

- :class:`SuperLU` -- SciPy's ``splu`` on the CSR arrays read as CSC (that is K^T, solved with
  ``trans='T'``), with the discretisation's column ordering; ``symmetric_mode`` (SuperLU's
  SymmetricMode: diagonal pivots preferred, the ordering of K + K^T kept) is 15-40 % faster on the
  3-D tangents, which are structurally symmetric and only 1-2 % non-symmetric in value.
- :class:`Pardiso` -- MKL PARDISO (real non-symmetric, mtype 11) through the ``pypardiso`` package's
  library: the symbolic analysis once per pattern (phase 11), a numerical factorisation per tangent
  (phase 22), the solve (phase 33); conditional numerical reproducibility on (``MKL_CBWR`` set
  before MKL loads, iparm(34) the thread count), so a run repeats bit for bit on one machine.
  With ``reuse`` (the 3-D runs' default, ``DPC_PARDISO_REUSE``), a later tangent is solved by
  PARDISO's CGS preconditioned with the last factorisation (iparm(4), phase 23), factorised only
  when CGS does not converge: on the lug at 0.5 mm one factorisation serves the whole run.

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
#: PARDISO only: the CGS tolerance exponent L of Pardiso(reuse=L); 0 factorises every tangent
REUSE_ENV = "DPC_PARDISO_REUSE"
#: the 3-D runs' default: CGS to a relative residual of 1e-8, far below what the Newton test needs
REUSE_DEFAULT = 8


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
        ``reuse`` L > 0: a new tangent of the same pattern is first solved by CGS preconditioned with the
        last factorisation, to a relative residual of 10^-L (iparm(4) = 10 L + 1, phase 23); PARDISO
        factorises it when CGS does not converge.  ``stats`` counts factorisations and CGS solves."""
        import ctypes

        os.environ.setdefault("MKL_CBWR", "AUTO")          # before MKL loads: reproducible results
        import pypardiso

        self._ct = ctypes
        self._ps = pypardiso.PyPardisoSolver(mtype=11)      # keeps the library loaded
        self._call = self._ps._mkl_pardiso
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        threads = threads or int(os.environ.get("MKL_NUM_THREADS", os.cpu_count() or 1))
        for k, v in ({**PARDISO_IPARM, 34: threads} if iparm is None else iparm).items():
            self.iparm[k - 1] = v
        self.ia = self.ja = None
        self.a = np.zeros(1)
        self.n = 0
        self.analysed = False
        self.reuse = int(reuse)
        if not 0 <= self.reuse <= 9:
            raise ValueError(f"reuse: the CGS tolerance exponent L must be in [0, 9], got {reuse}")
        self.factored = False       # factors of some tangent of this pattern exist
        self.pending = False        # factor() was given a tangent that is not factorised yet
        self.stats = {"factorisations": 0, "cgs_solves": 0, "cgs_iterations": 0, "cgs_failed": 0}

    def _run(self, phase: int, b=None):
        ct = self._ct
        i32, f64 = ct.POINTER(ct.c_int32), ct.POINTER(ct.c_double)
        b = np.zeros(self.n) if b is None else np.ascontiguousarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        err = ct.c_int32(0)
        perm = np.zeros(0, dtype=np.int32)
        self._call(self.pt.ctypes.data_as(ct.POINTER(ct.c_int64)), ct.byref(ct.c_int32(1)),
                   ct.byref(ct.c_int32(1)), ct.byref(ct.c_int32(11)), ct.byref(ct.c_int32(phase)),
                   ct.byref(ct.c_int32(self.n)), self.a.ctypes.data_as(f64),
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
        return same

    def factor(self, indptr, indices, data, n: int) -> None:
        self.set_pattern(indptr, indices, n)
        self.a = np.ascontiguousarray(data, dtype=np.float64)
        if not self.analysed:
            self._run(11)
            self.analysed = True
        if self.reuse and self.factored:
            self.pending = True      # solve() tries CGS on the old factors first
            return
        self.iparm[3] = 0
        self._run(22)
        self.factored, self.pending = True, False
        self.stats["factorisations"] += 1

    def solve(self, b):
        if not self.pending:
            return self._run(33, b)
        self.iparm[3] = 10 * self.reuse + 1
        x = self._run(23, b)
        self.iparm[3] = 0
        self.pending = False
        # iparm(20): the CGS iterations, negative when CGS failed and PARDISO factorised instead
        its = int(self.iparm[19])
        self.stats["cgs_solves"] += 1
        if its > 0:
            self.stats["cgs_iterations"] += its
        else:
            self.stats["cgs_failed"] += 1
            self.stats["factorisations"] += 1
        return x

    def release(self) -> None:
        if self.analysed:
            self.a = np.zeros(1)
            self._run(-1)
        self.analysed = False
        self.factored = self.pending = False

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
    """The CGS tolerance exponent L of the 3-D runs' PARDISO: ``DPC_PARDISO_REUSE`` (0 factorises every
    tangent), default REUSE_DEFAULT."""
    text = os.environ.get(REUSE_ENV, "").strip()
    if not text:
        return REUSE_DEFAULT
    if not text.isdigit() or int(text) > 9:
        raise ValueError(f"environment variable {REUSE_ENV}={text!r}: must be an integer in [0, 9] (the CGS "
                         "tolerance 10^-L; 0 factorises every tangent)")
    return int(text)
