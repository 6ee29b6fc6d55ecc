"""The augmented-Lagrangian multiplier update of a static solve (between Newton solves).

A contact node i of a pair presses with p_i = max(0, lambda_i - k_i g_i) (``tongue_fem.contact``).
Between equilibrium solves the multipliers are updated, lambda_i <- lambda_i + beta (p_i - lambda_i)
(beta = the component's ``al_relaxation``), at every pressing node whose gap lies outside the
band |g_i| <= band x FTOLN of its pair:

* g_i < -FTOLN: it penetrates more than allowed (the paper's criterion, as ``Contact.augment``);
* g_i > +FTOLN with p_i > 0: a multiplier left from earlier in the load path holds it off the
  target by more than FTOLN. A continuation that pressed a node at one load and lifted it at the
  next would otherwise keep pushing it away: the static answer would depend on the path by more
  than FTOLN (seen on the ICP velum, 0.35 mm). A run's ``Contact.augment`` keeps such a multiplier
  (or, with ``al_release``, sets it to 0 at once); here it is lowered to p, the Uzawa step, and the
  statistics refresh below (mode ``"off"``) leaves it.

Nodes that no longer press (p_i = 0, or not active) get lambda_i = 0. Returns the number of
multipliers changed; the contact's statistics are then refreshed by ``Contact.augment`` in its
bookkeeping-only mode (``"off"``).
"""
from __future__ import annotations

import numpy as np


def update_multipliers(model, state, band: float = 1.0) -> int:
    """One multiplier round at ``state`` (module docstring); 0 when the contact has converged."""
    ct = model.component("contact")
    if ct is None:
        return 0
    mem = ct.entry(state)
    changed = 0
    for i, pair in enumerate(ct.pairs):
        st = mem.pairs[i]
        k = st.k if st.k is not None else ct.penalty.stiffness(model, None, i)
        q = pair.target.query(state.x[pair.nodes])
        act = q.status == 1
        g = np.where(act, q.gap, 0.0)
        p = np.where(act, np.maximum(0.0, st.lam - k * g), 0.0)
        on = p > 0
        cand = on & (np.abs(g) > band * pair.ftoln)
        if cand.any():
            st.lam[cand] = st.lam[cand] + ct.al_relaxation * (p[cand] - st.lam[cand])
            st.n_updates += int(cand.sum())
            changed += int(cand.sum())
        sep = ~on & (st.lam != 0.0)
        st.lam[sep] = 0.0
    ct.augment(model, state, mode="off")  # statistics, friction anchors, separations
    return changed
