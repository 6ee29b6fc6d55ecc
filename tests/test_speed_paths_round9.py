"""The explicit loop's fast paths of issue 16's ninth round against the code they replace.

Claims, each written before the runs:
- the stable-step trigger's max of ratios is np.max(a / b), NaN included;
- the contact pairs' stiffnesses from one kernel call are each pair's own, bit for bit, and are
  reused while control.element_scale is unchanged (recomputed when one cell changes by one ulp);
- a query written into the last query's arrays has a fresh query's bits;
- the pair statistics live in one array that the update kernel writes in place, and a run memory
  pickled with them as attributes loads with the same values.
"""
import pickle
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tongue_fem import _sums
from tongue_fem.build import build_model
from tongue_fem.contact import TriangleSurface
from tongue_fem.contact import _kernels as CK
from tongue_fem.contact.pair import PairMemory
from tongue_fem.mesh.surface import QueryCache

from test_contact_geometry import dome

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tongue():
    """The built-in tongue's Figure 5 model: three contact pairs (palate, soft palate, mandible)."""
    return build_model(ROOT / "scenes" / "paper" / "fig5_upright.toml").model


def test_max_ratio_kernel_is_numpys_max_of_ratios():
    rng = np.random.default_rng(0)
    for n in (1, 7, 740):
        a, b = rng.uniform(0.5, 20.0, n), rng.uniform(0.5, 20.0, n)
        assert _sums._max_ratio(a, b) == np.max(a / b)
    a, b = np.array([1.0, np.nan, 3.0]), np.ones(3)
    assert np.isnan(_sums._max_ratio(a, b)) and np.isnan(np.max(a / b))
    a, b = np.array([1.0, 2.0]), np.array([0.0, 1.0])
    assert _sums._max_ratio(a, b) == np.max(a / b) == np.inf


def test_gather_rows_kernel_is_fancy_indexing():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((50, 3))
    nodes = rng.choice(50, 17, replace=False).astype(np.int64)
    out = np.empty((17, 3))
    CK._gather_rows(x, nodes, out)
    np.testing.assert_array_equal(out, x[nodes])


def test_all_pairs_stiffness_has_each_pairs_bits_and_is_reused(tongue):
    ct = tongue.component("contact")
    assert len(ct.pairs) == 3
    rng = np.random.default_rng(2)
    scale = rng.uniform(1.0, 18.0, tongue.n_cells)
    ctrl = SimpleNamespace(element_scale=scale)
    together = ct.penalty.stiffness_all(tongue, ctrl)
    for i, pair in enumerate(ct.pairs):
        np.testing.assert_array_equal(together[i], ct.penalty.stiffness(tongue, ctrl, i), err_msg=pair.name)
    np.testing.assert_array_equal(ct.penalty.stiffness_all(tongue, None)[1], ct.penalty.stiffness(tongue, None, 1))
    mem = ct.new_memory(tongue)
    first = ct._k_all(tongue, ctrl, mem)
    assert all(a is b for a, b in zip(ct._k_all(tongue, ctrl, mem), first))  # unchanged: reused
    scale[5] = np.nextafter(scale[5], np.inf)
    again = ct._k_all(tongue, ctrl, mem)
    assert all(a is not b for a, b in zip(again, first))                   # one ulp: recomputed
    for i in range(3):
        np.testing.assert_array_equal(again[i], ct.penalty.stiffness(tongue, ctrl, i))
    with pytest.raises(IndexError, match="contact pair .*element_scale has 3 cells"):
        ct.penalty.stiffness_all(tongue, SimpleNamespace(element_scale=np.ones(3)))


def test_query_into_the_last_querys_arrays_has_a_fresh_querys_bits():
    V, T = dome(n=21, size=0.05, height=0.012)
    s = TriangleSurface(V, T, "dome", cutoff=3e-3, max_depth=2e-3)
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-0.02, 0.02, (80, 2)), rng.uniform(0.0, 0.015, 80)])
    cache, fresh_cache = QueryCache(80), QueryCache(80)
    out = s.query(p, cache=cache)
    for _ in range(20):
        p = p + 1e-4 * rng.standard_normal(p.shape)
        q = s.query(p, cache=cache, out=out)
        ref = s.query(p, cache=fresh_cache)
        assert q is out
        for name in ("gap", "normal", "closest", "status", "triangle"):
            np.testing.assert_array_equal(getattr(q, name), getattr(ref, name), err_msg=name)
    assert s.query(p[:5], out=out) is not out  # another length: new arrays


def test_pair_statistics_live_in_one_array_and_old_pickles_load(tongue):
    ct = tongue.component("contact")
    st = PairMemory(ct.pairs[0])
    st.n_updates += 3
    st.max_pen = 2.5e-4
    assert st.stats[1] == 3.0 and st.stats[6] == 2.5e-4
    assert isinstance(st.n_updates, int) and isinstance(st.max_pen, float)
    old = dict(st.__dict__)
    del old["stats"]
    old.update(update_energy=1e-6, n_updates=7, ignored_deep=1, n_active=4, pen=1e-4, force=0.2,
               max_pen=3e-4, max_force=0.5, max_node_force=0.05)
    loaded = PairMemory.__new__(PairMemory)
    loaded.__setstate__(old)
    assert (loaded.update_energy, loaded.n_updates, loaded.ignored_deep, loaded.n_active) == (1e-6, 7, 1, 4)
    assert (loaded.pen, loaded.force, loaded.max_pen, loaded.max_force, loaded.max_node_force) == \
        (1e-4, 0.2, 3e-4, 0.5, 0.05)
    back = pickle.loads(pickle.dumps(loaded))
    np.testing.assert_array_equal(back.stats, loaded.stats)


def test_a_penalty_pickled_before_the_per_node_fkn_derives_its_data_again(tongue):
    ct = tongue.component("contact")
    ctrl = SimpleNamespace(element_scale=np.random.default_rng(4).uniform(1.0, 18.0, tongue.n_cells))
    ref = ct.penalty.stiffness_all(tongue, ctrl)
    old = pickle.loads(pickle.dumps(ct.penalty)).__dict__.copy()
    old.pop("_all")
    for d in old["_stiff_data"]:
        if d is not None:
            d.pop("fkn")
            d.pop("max_cells")
    pen = type(ct.penalty).__new__(type(ct.penalty))
    pen.__setstate__(old)
    pen._stiff_model = tongue  # (the unpickled model is another object; here the same one)
    for a, b in zip(pen.stiffness_all(tongue, ctrl), ref):
        np.testing.assert_array_equal(a, b)
