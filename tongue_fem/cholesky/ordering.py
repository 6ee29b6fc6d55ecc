"""The fill-reducing ordering of the supernodal Cholesky's analysis (step 1 of
:mod:`~tongue_fem.cholesky.symbolic`): the better of SuperLU's multiple minimum degree and METIS's
nested dissection on the quotient graph of a pattern's column runs (a mesh node's degrees of freedom).

Candidates, each an order of the quotient graph's vertices (new -> old):

* ``mmd``: SuperLU's MMD on A^T + A (``MMD_AT_PLUS_A``, the ordering of the SciPy fallback), taken
  from an incomplete factorisation that drops every entry (only the ordering is wanted) of a
  diagonally dominant matrix of the graph (no pivoting);
* ``nd(seed)``: METIS's multilevel nested dissection (``METIS_NodeND`` through the ``pymetis``
  wheel; Karypis & Kumar, SIAM J. Sci. Comput. 20, 1998) with the random seeds ``ND_SEEDS``
  (METIS's coarsening is randomised; a fixed seed gives a fixed ordering).

The methods: ``auto`` takes the candidate with the fewest nonzeros of the quotient graph's
Cholesky factor (its column counts by the elimination tree: ~0.6 ms on the ICP tongue's 823
vertices), MMD on a tie and wherever pymetis is not installed; ``mmd`` or ``nd`` take that family
alone. On the ICP tongue nested dissection cuts the factor from 513,453 to ~429,000 nonzeros
(-16 %): its solves read and multiply 16 % fewer entries (~400 -> ~340 us, measured before the
vector dot of :mod:`._simd`) and its numeric factorisation takes ~14 -> ~10 ms. The five METIS calls cost ~20 ms per new pattern, so
``auto`` pays where a factor serves many solves: the explicit integrator's damping operator, solved
at every step, asks for it; the implicit integrators' and the equilibrium's factors (tens to
hundreds of solves each, their analysis in the run's time) keep ``mmd`` (measured with ``auto``: a 1 s preview run's three
factorisations took ~98 against ~83 ms, the analysis included, its loop unchanged within the
noise; a Figure 5 static solve unchanged, 1.29 against 1.27 s warm). The environment's
``TONGUE_FEM_ORDERING`` overrides every caller (for comparisons). Another ordering sums the
factor's entries in another order: solves agree to round-off (~1e-16 relative), and results differ
in their last bits from those made with another ordering.

Deterministic: the candidates and the choice depend on the pattern alone.
"""
from __future__ import annotations

import os
from importlib.util import find_spec

import numpy as np
import scipy.sparse as sp

from . import _kernels as K

ORDERING_ENV = "TONGUE_FEM_ORDERING"
METHODS = ("auto", "mmd", "nd")
ND_SEEDS = (0, 1, 2, 3, 4)

# the METIS wheel (a dependency; without it every ordering is MMD): found, not imported (the
# import, ~10 ms, waits for the first nested dissection)
HAVE_METIS = find_spec("pymetis") is not None


def method(asked: str | None = None) -> str:
    """The ordering method: ``TONGUE_FEM_ORDERING`` where set (every analysis, for comparisons),
    else ``asked`` (a caller's: the explicit integrator's damping operator asks ``auto``), else
    ``mmd``. A ValueError naming the variable (or the argument) for another value, or for ``nd``
    without pymetis."""
    env = os.environ.get(ORDERING_ENV, "").strip().lower()
    m, src = (env, f"{ORDERING_ENV}={os.environ.get(ORDERING_ENV)!r}") if env else (asked or "mmd", f"ordering={asked!r}")
    if m not in METHODS:
        raise ValueError(f"{src}: expected one of {', '.join(METHODS)}")
    if m == "nd" and not HAVE_METIS:
        raise ValueError(f"{src}: nested dissection needs the pymetis package (pip install pymetis), which is not installed")
    return m


def mmd(Q: sp.csc_matrix) -> np.ndarray:
    """SuperLU's MMD order (new -> old) of the quotient matrix Q (CSC, diagonally dominant,
    :func:`~tongue_fem.cholesky.symbolic.quotient_matrix`). SuperLU's perm_c gives the new
    position of each column, so the order is its inverse."""
    import scipy.sparse.linalg as spla

    opts = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    try:  # the ordering without the full factorisation (ICP tongue: 2.1 against 5.4 ms)
        lu = spla.spilu(Q, drop_tol=1e300, fill_factor=1, **opts)
    except RuntimeError:  # pragma: no cover - the diagonally dominant Q factorises
        lu = spla.splu(Q, **opts)
    return np.argsort(np.asarray(lu.perm_c, np.int64)).astype(np.int64)


def nested_dissection(Q: sp.csc_matrix, seed: int) -> np.ndarray:
    """METIS's nested dissection order (new -> old) of Q's graph (its off-diagonal pattern)."""
    import pymetis

    ng = Q.shape[0]
    col = np.repeat(np.arange(ng, dtype=np.int64), np.diff(Q.indptr))
    off = Q.indices != col  # the graph's edges: the pattern without its diagonal, columns in order
    ptr = np.zeros(ng + 1, np.int64)
    np.cumsum(np.bincount(col[off], minlength=ng), out=ptr[1:])
    adj = pymetis.CSRAdjacency(ptr, Q.indices[off].astype(np.int64))
    perm, _ = pymetis.nested_dissection(adjacency=adj, options=pymetis.Options(seed=int(seed)))
    return np.asarray(perm, np.int64)


def fill(Q: sp.csc_matrix, order: np.ndarray) -> int:
    """Nonzeros of the Cholesky factor of Q's pattern (both triangles stored, sorted) in the order
    ``order`` (new -> old): the column counts of the permuted pattern's elimination tree."""
    return int(K._fill(Q.shape[0], Q.indptr.astype(np.int64), Q.indices.astype(np.int64),
                       np.ascontiguousarray(order, np.int64)))


def choose(Q: sp.csc_matrix, how: str | None = None) -> tuple[np.ndarray, str]:
    """The order (new -> old) of Q's vertices by ``how`` (default :func:`method`) and its name:
    ``"mmd"`` or ``"nd(seed=s)"`` (module docstring)."""
    how = method() if how is None else how
    if how not in METHODS:
        raise ValueError(f"ordering: expected one of {', '.join(METHODS)}, got {how!r}")
    ng = Q.shape[0]
    cands = []
    if how in ("auto", "mmd") or ng < 2:
        cands.append(("mmd", mmd(Q)))
    if how in ("auto", "nd") and HAVE_METIS and ng >= 2:
        try:
            cands += [(f"nd(seed={s})", nested_dissection(Q, s)) for s in ND_SEEDS]
        except (ImportError, OSError, RuntimeError):  # a broken install or a METIS error: minimum degree
            if how == "nd":
                raise
            cands = cands[:1]
    if len(cands) == 1:
        return cands[0][1], cands[0][0]
    fills = [fill(Q, o) for _, o in cands]
    best = int(np.argmin(fills))  # the first of equal fills: MMD, then the lower seed
    return cands[best][1], cands[best][0]
