"""The start-up shortcuts of issue 16 (the whole ``tongue-sim run`` process) against the plain paths.

* build_model sets each contact target up once, for adjust_to_touch and the contact component
  (the same target object), and the contact built from a shared target equals one built alone.
"""
import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.builders import contact as contact_builder
from tongue_fem.mesh import surface as surface_module

SCENE = "scenes/paper/fig5_upright.toml"
COARSE = ['mesh.resolution="coarse"', "scene.duration=0.01", 'contact.initial_penetration="adjust"']


def test_build_model_sets_each_contact_target_up_once(monkeypatch):
    made = []
    init = surface_module.TriangleSurface.__init__

    def counting(self, *a, **k):
        made.append(k.get("name", a[2] if len(a) > 2 else None))
        init(self, *a, **k)
    monkeypatch.setattr(surface_module.TriangleSurface, "__init__", counting)
    built = build_model(SCENE, COARSE)
    pairs = built.model.component("contact").pairs
    assert made and sorted(made) == sorted(p.name for p in pairs) and len(made) == len(set(made))


def test_shared_targets_give_the_contact_of_separate_ones():
    built = build_model(SCENE, COARSE)
    cfg, mesh, anatomy = built.config, built.model.mesh, built.anatomy
    fixed = built.model.fixed
    alone = contact_builder.contact(cfg, mesh, anatomy, fixed)
    memo = {}
    contact_builder.adjust_to_touch(cfg, mesh, anatomy, memo)
    shared = contact_builder.contact(cfg, mesh, anatomy, fixed, memo)
    assert [p.name for p in alone.pairs] == [p.name for p in shared.pairs]
    for a, b in zip(alone.pairs, shared.pairs):
        assert b.target is memo[b.name]
        assert np.array_equal(a.nodes, b.nodes)
        x = mesh.nodes[a.nodes]
        qa, qb = a.target.query(x), b.target.query(x)
        assert np.array_equal(qa.gap, qb.gap) and np.array_equal(qa.triangle, qb.triangle)
