"""The optimised element kernels (issue 16) against the kernels they replaced (tests/legacy_kernels.py).

Claims, each written before the runs:
- forces and energies agree with those of the old kernels to 1e-14 relative (measured: <= 8e-16), for
  every formulation, on the built-in tongue (coarse and medium), a distorted box and a box whose element
  count is not a multiple of the 8 lanes: the lanes repeat the old operations in the old order, except
  the cube root J^{1/3}, which is no longer libm's cbrt (up to 3.1 ulp) but the vectorised iteration of
  materials/_kernels.py (at most 1 ulp, tests/test_material_cbrt.py); they were bitwise equal before
  that change; the hex8 full and F-bar forces to 1e-12 of the largest force: since round 12 of
  issue 16 their kernels fuse each product with the sum it enters (one rounding where there were
  two, elements/_kernels.py CONTRACT), on terms that cancel (the volumetric against the isochoric
  stress): measured 0.2-1.5e-14 on these meshes, 7.5e-14 on the ICP tongue at a random state, which
  is the figure this bound was set after (x13);
- tangents (analytic material tangent, new contraction order) agree with the old complex-step tangents to
  1e-12 relative to the largest entry (measured: <= 1e-15);
- the threaded hex8 kernels give the same numbers for 1 and 2 threads (bitwise), forces bitwise the serial
  ones, tangents equal to the serial ones to 1e-13.
"""
import numba
import numpy as np
import pytest

from legacy_kernels import legacy_forces, legacy_tangent_data
from tongue_fem.anatomy.builtin import builtin_tongue
from tongue_fem.elements import ElementBlock
from tongue_fem.materials import Yeoh
from tongue_fem.mesh.generators import box_mesh

PAPER = Yeoh(1037.0, 486.0, bulk_modulus=10 * 1037.0)  # the paper's tongue law, K = 10 c10
MR = Yeoh(1037.0, 486.0, 30.0, bulk_modulus=20 * 1037.0, c01=120.0)  # every term of the law
FORMULATIONS = {"hex8": ("full", "fbar", "reduced"), "tet4": ("standard", "anp")}


def _meshes():
    out = {}
    for res in ("coarse", "medium"):
        m = builtin_tongue(res).mesh
        out[f"tongue-{res}"] = (m.nodes, m.cells)
    for ct, div in (("hex8", (6, 5, 4)), ("tet4", (5, 4, 4))):  # distorted boxes
        m = box_mesh((0.05, 0.04, 0.045), div, ct, distortion=0.3, seed=3)
        out[f"box-{ct}"] = (m.nodes, m.cells)
    for ct in ("hex8", "tet4"):  # 3 hex8 / 18 tet4: not a multiple of the 8 lanes
        m = box_mesh((0.03, 0.01, 0.01), (3, 1, 1), ct, distortion=0.2, seed=4)
        out[f"odd-{ct}"] = (m.nodes, m.cells)
    return out


MESHES = _meshes()
CASES = [(name, ct, fm) for name, (_, cells) in MESHES.items() for ct in cells for fm in FORMULATIONS[ct]]


def _state(X, n_elements, seed):
    rng = np.random.default_rng(seed)
    A = np.eye(3) + 0.15 * rng.uniform(-1, 1, (3, 3))
    x = (X - X.mean(0)) @ A.T + 2e-4 * rng.uniform(-1, 1, X.shape) + X.mean(0)
    s = 1.0 + 9.0 * rng.random(n_elements)  # heterogeneous activation stiffening
    return x, s


@pytest.mark.parametrize("mat", [PAPER, MR], ids=["yeoh", "yeoh-c01"])
@pytest.mark.parametrize("name,ct,fm", CASES, ids=[f"{n}-{c}-{f}" for n, c, f in CASES])
def test_new_kernels_equal_old(name, ct, fm, mat):
    X, cells = MESHES[name]
    blk = ElementBlock(X, cells[ct], ct, fm, mat, 1000.0)
    x, s = _state(X, blk.n_elements, seed=len(name) + len(fm))
    f_old, W_old = legacy_forces(blk, x, s)
    f_new, W_new = blk.internal_forces(x, s)
    assert abs(W_new - W_old) <= 1e-14 * abs(W_old)
    fused = ct == "hex8" and fm in ("full", "fbar")  # fused multiply-adds (module docstring)
    assert np.abs(f_new - f_old).max() <= (1e-12 if fused else 1e-14) * np.abs(f_old).max()
    d_old = legacy_tangent_data(blk, x, s)
    d_new = blk.tangent(x, s).data
    assert np.abs(d_new - d_old).max() <= 1e-12 * np.abs(d_old).max()


@pytest.mark.parametrize("fm", ["full", "fbar"])
def test_threaded_hex8_is_deterministic(fm):
    X, cells = MESHES["tongue-medium"]
    ser = ElementBlock(X, cells["hex8"], "hex8", fm, MR, 1000.0, parallel=False)
    par = ElementBlock(X, cells["hex8"], "hex8", fm, MR, 1000.0, parallel=True)
    x, s = _state(X, ser.n_elements, seed=7)
    f0, W0 = ser.internal_forces(x, s)
    K0 = ser.tangent(x, s).data
    n_max = numba.config.NUMBA_NUM_THREADS
    before = numba.get_num_threads()
    results = []
    try:
        for nt in sorted({1, min(2, n_max)}):
            numba.set_num_threads(nt)
            f, W = par.internal_forces(x, s)
            results.append((f, W, par.tangent(x, s).data))
    finally:
        numba.set_num_threads(before)
    for f, W, K in results:
        assert W == W0 and np.array_equal(f, f0)  # forces: bitwise the serial kernel
        assert np.abs(K - K0).max() <= 1e-13 * np.abs(K0).max()  # tangent: colour order vs element order
        assert np.array_equal(K, results[0][2])  # the same numbers for 1 and 2 threads


def test_the_hex8_tangent_kernel_refuses_a_rule_other_than_its_eight_points():
    """The hex8 full / F-bar tangent is compiled for the 2x2x2 rule's 8 points only (one copy of the
    element, half the compile time): handed 1 point it raises instead of computing with 8."""
    from tongue_fem.elements import _tangent_kernels as KT

    X, cells = MESHES["tongue-coarse"]
    blk = ElementBlock(X, cells["hex8"], "hex8", "full", MR, 1000.0, parallel=False)
    blk.tangent(X)  # builds the pattern and the scatter maps
    one = lambda a, axis: np.ascontiguousarray(np.take(a, [0], axis=axis))  # noqa: E731
    data = np.zeros(blk._pattern.nnz)
    with pytest.raises(ValueError, match="2x2x2"):
        KT._tangent_hex8(X.copy(), blk.conn, one(blk._dNq, 1), one(blk._dNt, 3), one(blk._dNw, 1), one(blk.w0, 1),
                         blk.volume0, blk._prm, np.ones(blk.n_elements), blk._eb, blk._es, data, False)
