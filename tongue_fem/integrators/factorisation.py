"""A factorised sparse matrix that a run memory can copy and pickle.

The matrix is kept with the factors; the factors (SciPy SuperLU or cholespy objects, which cannot
be pickled) are dropped by ``copy``/``pickle`` and rebuilt from the kept matrix at the next solve,
so a restored run solves with the very same factors.

Kinds
-----
* ``"cholesky"``: a sparse Cholesky of a symmetric positive definite matrix, by one of two
  backends (``TONGUE_FEM_CHOLESKY`` = ``auto`` (default) | ``supernodal`` | ``cholespy``; auto:
  supernodal):

  - :mod:`tongue_fem.cholesky`, the package's own supernodal Cholesky in numba (no compiled
    dependency; the factors depend on the matrix and its node blocks, ``groups``, alone). On the
    ICP tongue's Newton matrix (n = 2472, 170 k nonzeros, one core) the numeric factorisation takes
    13-21 ms against cholespy's 48-57 (analysis and symbolic part included there; here a ~25 ms
    analysis once per node-block pattern), a solve 0.33-0.36 ms alone as cholespy's, and inside
    the time loops, where the factor no longer sits in the cache, at least as fast (it reads each
    stored value once per solve: 4.1 MB). Measured in the preview, paper and static loops
    (docs/SPEED.md, issue 16), hence the default;
  - the ``cholespy`` wheel (CHOLMOD), where installed (the tests' extra: the comparison backend).

  When the matrix is not positive definite (CHOLMOD refuses it, the supernodal factor meets a
  non-positive pivot), the factorisation falls back to ``"lu"`` with the same options; ``kind``
  then says ``"lu"``. ``backend`` names the Cholesky used.
* ``"lu"``: SuperLU with ``lu_options``.
* ``"diagonal"`` (A is diagonal) and ``"identity"`` (n = 0).

Only the lower triangle of A is read by the Cholesky kind: the caller asks for it on symmetric
matrices only (:func:`is_symmetric`; :func:`symmetrised` gives that verdict with (A + A^T) / 2 in
one pass).
"""
from __future__ import annotations

import math

import contextlib
import os

import numpy as np
import scipy.sparse as sp

from ..cholesky import NotPositiveDefinite, SupernodalCholesky

try:  # an optional speed-up: the package's supernodal Cholesky is the fallback (module docstring)
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - exercised where the wheel is absent
    _cholespy = None

HAVE_CHOLESPY = _cholespy is not None
HAVE_CHOLESKY = True  # the supernodal backend is always there (module docstring)
BACKEND_ENV = "TONGUE_FEM_CHOLESKY"


def cholesky_backend() -> str:
    """The Cholesky backend in use: ``TONGUE_FEM_CHOLESKY`` (auto | cholespy | supernodal), auto
    being supernodal (the package's own: module docstring). Raises ValueError naming the variable
    for another value, or for cholespy without the wheel."""
    v = os.environ.get(BACKEND_ENV, "auto").strip().lower() or "auto"
    if v == "auto":
        return "supernodal"
    if v not in ("cholespy", "supernodal"):
        raise ValueError(f"{BACKEND_ENV}={v!r}: expected auto, cholespy or supernodal")
    if v == "cholespy" and not HAVE_CHOLESPY:
        raise ValueError(f"{BACKEND_ENV}=cholespy, but the cholespy wheel is not installed")
    return v


def is_symmetric(A, rtol: float = 1e-13) -> bool:
    """Is the sparse square matrix A symmetric to ``rtol`` of its largest entry?"""
    if A.shape[0] != A.shape[1]:
        return False
    if A.nnz == 0:
        return True
    D = (A - A.T).tocoo()
    if D.nnz == 0:
        return True
    return float(np.max(np.abs(D.data))) <= rtol * float(np.max(np.abs(A.data)))


def symmetric_part_on_pattern(A):
    """(max |a_ij - a_ji|, max |a_ij|, whether a NaN was seen, (A + A^T) / 2 CSC kept on A's own
    pattern) in one kernel pass, where A is a square CSC matrix with a symmetric pattern (its
    indices sorted in place first: the same matrix); None otherwise. S has the values of SciPy's
    ``((A + A.T) * 0.5).tocsc()`` bit for bit, but an entry whose two values cancel stays as an
    explicit zero, where SciPy's sum drops it (every matrix of one pattern keeps that pattern)."""
    if not ((sp.isspmatrix_csc(A) or isinstance(A, sp.csc_array)) and A.shape[0] == A.shape[1]):
        return None
    if not A.has_sorted_indices:
        A.sort_indices()
    from ._pattern_kernels import _symmetric_part

    out = np.empty(len(A.data))
    ok, dmax, amax, nan = _symmetric_part(A.indptr, A.indices, np.ascontiguousarray(A.data, dtype=np.float64), out)
    if not ok:
        return None
    S = sp.csc_matrix((out, A.indices.copy(), A.indptr.copy()), shape=A.shape)
    S.has_sorted_indices = True
    return dmax, amax, nan, S


def symmetrised(A, rtol: float = 1e-13):
    """(whether A is symmetric to ``rtol`` (:func:`is_symmetric`), (A + A^T) / 2 CSC) for a square
    sparse A, in one pass of a kernel where A is CSC with sorted indices and a symmetric pattern
    (the Newton matrices of an FE mesh; :func:`symmetric_part_on_pattern`): the verdict and the
    values of :func:`is_symmetric` and SciPy's ``((A + A.T) * 0.5).tocsc()``, bit for bit, kept on
    A's pattern (an entry whose two values cancel stays as an explicit zero, where SciPy's sum drops
    it: the factor sees the same values). Otherwise, those two SciPy expressions. A CSC matrix's
    indices are sorted in place first (the same matrix; the Cholesky's analysis sorts them anyway)."""
    on_pattern = symmetric_part_on_pattern(A)
    if on_pattern is not None:
        dmax, amax, nan, S = on_pattern
        return (not nan) and (dmax == 0.0 or dmax <= rtol * amax), S
    return is_symmetric(A, rtol), ((A + A.T) * 0.5).tocsc()


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to flush
        pass


@contextlib.contextmanager
def _quiet_stdio():
    """Silence file descriptors 1 and 2 (CHOLMOD prints a warning on stdout when it refuses a
    matrix; the library never prints), flushing C's buffers before they are restored. Not
    thread-safe: the factorisations run on the caller's thread."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no standard streams to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                _flush_c_stdio()
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


class _Cholesky:
    """The sparse Cholesky of a symmetric matrix by :func:`cholesky_backend` (``backend``); raises
    NotPositiveDefinite (a ValueError) when A is not positive definite, ValueError naming
    ``TONGUE_FEM_CHOLESKY`` for a bad value of it. ``solve(r)`` takes r (n,) or (n, m).

    cholespy (CHOLMOD): the lower triangle is handed over in CSR form, which cholespy copies into
    arrays of its own: its CSC input path resizes the caller's arrays in place with ``realloc``
    (cholespy 2.2.0, src/cholesky_solver.cpp), which corrupts the heap when they belong to NumPy.
    """

    def __init__(self, A, groups=None, ordering: str | None = None):
        self.backend = cholesky_backend()
        if self.backend == "supernodal":
            self._c = SupernodalCholesky(A, groups, ordering)  # NotPositiveDefinite is a ValueError
            self.solve = self._c.solve
            return
        Lo = sp.tril(A, format="csr")
        n = A.shape[0]
        try:
            with _quiet_stdio():
                self._c = _cholespy.CholeskySolverD(n, Lo.indptr.astype(np.int32), Lo.indices.astype(np.int32),
                                                    np.ascontiguousarray(Lo.data, dtype=np.float64),
                                                    _cholespy.MatrixType.CSR)
        except ValueError as exc:  # CHOLMOD refuses a matrix that is not positive definite
            raise NotPositiveDefinite(str(exc)) from exc

    def solve(self, r: np.ndarray) -> np.ndarray:
        r = np.ascontiguousarray(r, dtype=np.float64)
        out = np.empty_like(r)
        self._c.solve(r, out)
        return out


class Factorisation:
    """A solver of A q = r for a sparse (n, n) CSC matrix A.

    kind : "cholesky" (SPD A; falls back to "lu"), "lu" (SuperLU with ``lu_options``),
    "diagonal" (A is diagonal) or "identity" (n = 0); key : the parameters the matrix was made for
    (an integrator's step or Newton coefficients); rotations : the rigid regions' rotations (3, 3)
    when it was made (a reuse test). ``kind`` holds the kind in use after any fallback.
    groups : (n,) int64, the node of each row and column (DofMap.groups) for the supernodal
    Cholesky's analysis, or None. ordering : the supernodal analysis' fill-reducing ordering
    ("mmd", "nd" or "auto": :mod:`tongue_fem.cholesky.ordering`; None: "mmd"; the environment's
    ``TONGUE_FEM_ORDERING`` overrides it). Raises RuntimeError (SuperLU's) when A is singular.
    """

    groups = None  # (the default of a Factorisation pickled before it had groups)
    ordering = None  # (and before it had an ordering)

    def __init__(self, A, kind: str = "lu", lu_options: dict | None = None, key=None, rotations=(), groups=None,
                 ordering: str | None = None):
        self.A = A
        self.groups = groups
        self.ordering = ordering
        self.kind = kind
        self.lu_options = dict(lu_options or {})
        self.key = key
        self.rotations = [R.copy() for R in rotations]
        self.backend = None  # the Cholesky backend of kind "cholesky" (cholesky_backend())
        self._solve = None
        self._factor()

    def _factor(self) -> None:
        if self.kind == "identity":
            self._solve = lambda r: r
        elif self.kind == "diagonal":
            dinv = 1.0 / self.A.diagonal()
            self._solve = lambda r, dinv=dinv: dinv * r
        else:
            if self.kind == "cholesky":
                if HAVE_CHOLESKY:
                    try:
                        chol = _Cholesky(self.A, self.groups, self.ordering)
                        self._solve, self.backend = chol.solve, chol.backend
                        return
                    except NotPositiveDefinite:  # not positive definite: the LU below
                        pass
                self.kind = "lu"
            import scipy.sparse.linalg as spla

            self._solve = spla.splu(sp.csc_matrix(self.A), **self.lu_options).solve

    def solve(self, r: np.ndarray) -> np.ndarray:
        if self._solve is None:
            self._factor()
        return self._solve(r)

    def rotated_since(self, state, tolerance: float = 0.05) -> bool:
        """Has a rigid region of ``state`` turned by more than ~tolerance [rad] since the factorisation?"""
        for R0, rs in zip(self.rotations, state.rigid):
            d = (rs.rotation - R0).ravel()
            if math.sqrt(d.dot(d)) > tolerance:  # np.linalg.norm's Frobenius norm, without its layers
                return True
        return False

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_solve"] = None
        return d
