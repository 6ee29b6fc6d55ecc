"""The period-2 stop names the nodes that carry the velocity reversal (tongue_fem.reversal): a few
contact nodes chattering read differently from a whole mesh past its step."""
from types import SimpleNamespace

import numpy as np

from tongue_fem.reversal import find_carriers


def _model(n, contact_nodes=(), al_release=False):
    pair = SimpleNamespace(name="soft_palate", nodes=np.asarray(contact_nodes, dtype=np.int64))
    comps = [SimpleNamespace(name="contact", pairs=[pair], al_release=al_release)] if len(contact_nodes) else []
    return SimpleNamespace(mass=np.full(n, 1e-4), components=comps)


def _velocities(n, flipping, amplitude=0.05, rest=1e-4, seed=0):
    """v(n-1/2), v(n+1/2) (n, 3) [m/s]: the ``flipping`` nodes reverse, the rest creep on."""
    rng = np.random.default_rng(seed)
    v0 = rng.normal(scale=rest, size=(n, 3))
    v1 = v0.copy()
    for i in flipping:
        v0[i] = (amplitude, 0.0, 0.0)
        v1[i] = (-amplitude, 0.0, 0.0)
    return v0, v1


def test_two_chattering_contact_nodes_are_named_with_their_pair():
    v0, v1 = _velocities(100, [8, 71])
    msg = find_carriers(_model(100, contact_nodes=[8, 71, 3]), v0, v1).clause()
    assert msg.startswith(". The reversal is carried by nodes 8, 71")
    assert "(100 % of it)" in msg or "(99 % of it)" in msg
    assert "contact nodes of 'soft_palate'" in msg and "a smaller step may not cure" in msg
    assert "al_release = true" in msg
    msg = find_carriers(_model(100, contact_nodes=[8, 71, 3], al_release=True), v0, v1).clause()
    assert "a smaller step may not cure" in msg and "al_release" not in msg


def test_chattering_nodes_off_any_contact_are_named_without_a_pair():
    v0, v1 = _velocities(100, [5, 6])
    msg = find_carriers(_model(100, contact_nodes=[50, 51]), v0, v1).clause()
    assert "nodes 5, 6" in msg and "contact" not in msg


def test_a_whole_mesh_reversing_reads_as_spread():
    rng = np.random.default_rng(1)
    v0 = rng.normal(size=(200, 3))
    msg = find_carriers(_model(200), v0, -v0).clause()
    assert msg.startswith(". It is spread over the mesh (nodes ") and "carry" in msg


def test_no_reversal_gives_nothing():
    v0, _ = _velocities(20, [])
    assert find_carriers(_model(20), v0, v0) is None


def test_a_contact_chatter_is_told_apart_from_a_mesh_past_its_step():
    v0, v1 = _velocities(100, [8, 71])
    c = find_carriers(_model(100, contact_nodes=[8, 71, 3]), v0, v1)
    assert c.nodes[:2] == (8, 71) and c.pairs == ("soft_palate",) and c.contact_chatter and c.release_hint
    v0, v1 = _velocities(100, [5, 6])
    assert not find_carriers(_model(100, contact_nodes=[50, 51]), v0, v1).contact_chatter
    v0, v1 = _velocities(100, [], rest=1e-3)
    assert find_carriers(_model(100), v0, -v0) is not None
    assert not find_carriers(_model(100, contact_nodes=[8]), v0, -v0).contact_chatter   # spread: no chatter
    assert find_carriers(_model(100), v0, v0) is None                                   # nothing reverses
