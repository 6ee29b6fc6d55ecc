"""The contact force component: node-to-rigid-target penalties with augmented-Lagrangian multipliers.

Normal law (per node i of a pair, force units [N] per node)
------------------------------------------------------------
g_i = target gap at the node's current position [m] (negative = penetration), n_i the unit gradient
of the gap (pointing to the allowed side), lambda_i >= 0 the node's multiplier [N]. The node's
normal contact force is

    p_i = max(0, lambda_i - k_i g_i)  [N],   f_i = p_i n_i,

applied only to nodes whose query status is *active* (see :mod:`tongue_fem.contact.targets`). For
lambda_i = 0 this is the plain penalty k_i max(0, -g_i). For a fixed multiplier the force derives
from the potential p_i^2 / (2 k_i) = 1/2 k_i g_i^2 (penalty part) - lambda_i g_i + lambda_i^2/(2 k_i)
(multiplier part) while p_i > 0, so the force is continuous and conservative between updates.

Penalty stiffness: k_i = FKN x A_i x mean_e(s_e E_e / h_e) [N/m] (ANSYS FKN logic, see
:mod:`tongue_fem.contact.penalty`), or ``ContactPair(stiffness=...)``.

Augmented-Lagrangian update (``after_step``)
--------------------------------------------
At an accepted state, for nodes whose penetration -g exceeds FTOLN (absolute, per pair):
lambda <- lambda + beta (p - lambda), beta = ``al_relaxation`` (1: the textbook lambda <- p).
Nodes that separate (p = 0, i.e. gap > lambda / k, or leave the active region) get lambda = 0.
A node that leaves its target keeps its multiplier until p reaches 0, at g = lambda / k: a push
from outside the target. With ``al_release = True`` (opt-in) a node outside its target by more
than FTOLN (g > FTOLN) while a held lambda still pushes it (p = lambda - k g > 0) is released
(lambda = 0), in every mode but ``"off"``; its -p^2/2k is counted in the multiplier energy.
Without it, two soft-palate nodes of the ICP tongue at strong commands held lambda = 0.40 N at
gap +1 mm with k = 10.8 N/m (p > 0 until g = 37 mm), a push whose direction flipped with the
closest face every step (a period-2 chatter that stops the run), and the built-in tongue's supine
Figure 3 run at the paper preset ends with 3 soft-palate nodes pushed from 0.6-0.7 mm outside
(0.27 N of the pair's 0.39 N).
In explicit dynamics an update adds p_new^2/2k - p_old^2/2k of energy and, done at every step during
an impact, acts as an undamped integral controller (unstable). The default ``al_update =
"quasi_static"`` therefore updates a node only when its motion normal to the target is
quasi-static: the amplitude estimate sqrt((v_n/w)^2 + (a_n/w^2)^2) < ``gate`` x FTOLN, with
w = sqrt(k/m) the node's contact frequency and a_n the normal acceleration from successive
velocities; during impacts the plain penalty acts. ``"always"`` updates whenever the penetration
exceeds FTOLN (for static/implicit solvers: call ``augment`` between equilibrium solves);
``"off"`` gives a pure penalty. The energy added by updates is reported (``multiplier_energy_J``).

Friction (``friction = mu > 0``)
--------------------------------
Regularised Coulomb law with return mapping: when a node enters contact an anchor is set at its
position; the trial tangential force is f_t = -k_t P (x - anchor), P = I - n n^T, k_t =
``tangential_factor`` x k_n; if |f_t| > mu p the node slips: f_t <- mu p f_t / |f_t|. ``add_forces``
never changes the anchors; ``after_step`` commits them (slip moves the anchor to x + f_t / k_t; a
node leaving contact loses its anchor). The anchor lives in world coordinates (exact for planes,
first-order for curved targets).

Explicit-dynamics notes
-----------------------
The force uses the gap at the current positions (no prediction). No tunnelling: a node moving less
than the target's ``max_depth`` per step (and less than ``cutoff`` on the allowed side) is always
seen; with tongue speeds < 1 m/s and dt ~ 1e-4 s it moves < 0.1 mm per step against max_depth =
2 mm. It is stopped before reaching max_depth behind a thin shell if v_n < w max_depth
(w = sqrt(k/m), e.g. > 10 m/s for w = 5e3 rad/s); a node deeper than max_depth is taken to be on the
other side of the shell (ignored, counted as ``ignored_deep``). The penalties add
w = sqrt(max(k_n, k_t) / m_i) to the stable-step bound (``max_frequency``).
"""
from __future__ import annotations

import numpy as np

from .._sums import _same
from ..mesh.surface import TriangleSurface
from ..protocols import Component
from . import _kernels as CK
from .pair import ContactMemory, PairMemory
from .penalty import PenaltyStiffness
from .targets import Sphere

def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    """np.array_equal for two arrays of one shape (NaN unequal), without its argument handling
    (~3 us of NumPy's Python layer; it runs for every pair at every residual evaluation)."""
    return bool((a == b).all())


class Contact(Component):
    """Force component for a list of :class:`ContactPair` (``name = "contact"``).

    Parameters
    ----------
    pairs : list of ContactPair
    al_update : "quasi_static" (default) | "always" | "off", when ``after_step`` updates the
        multipliers (module docstring)
    al_relaxation : float in (0, 1], beta of lambda <- lambda + beta (p - lambda)
    al_release : bool, release nodes held off their target by more than FTOLN (module docstring;
        default False: rounds 1-16's numbers)
    gate : float, quasi-static gate as a fraction of FTOLN
    follow_activation : bool, the element-based stiffness follows ``control.element_scale``
    conservative : bool or None. True: the forces derive from ``potential_energy`` (the stored
        penalty energy) and integrators do not book their work; False: ``potential_energy`` is 0
        and the integrators book the contact work in ``work_external`` (exact with multiplier
        updates and friction). None (default): True only for a frictionless pure penalty
        (``al_update="off"``). ``stored_energy`` always gives the stored energy.

    Protocol: :class:`~tongue_fem.protocols.ForceComponent`; the run's multipliers, anchors and
    statistics are its run-memory entry (:class:`ContactMemory`). The model needs ``mass``
    (n_nodes,) [kg] (the quasi-static gate and ``max_frequency``) and, unless every pair has a
    ``stiffness``, ``blocks`` (each with ``conn``, ``offset``, ``material`` (with
    ``young_modulus_small_strain``), ``volume0``, ``char_length``) and ``mesh`` (None, or a Mesh
    whose boundary faces give the tributary areas).
    """

    name = "contact"

    def __init__(self, pairs, al_update: str = "quasi_static", al_relaxation: float = 1.0, gate: float = 0.5,
                 follow_activation: bool = True, conservative: bool | None = None, al_release: bool = False):
        self.pairs = list(pairs)
        names = [p.name for p in self.pairs]
        if len(set(names)) != len(names):
            raise ValueError(f"contact pair names repeat: {names}")
        if al_update not in ("quasi_static", "pressing", "always", "off"):
            raise ValueError(f"al_update must be 'quasi_static', 'pressing', 'always' or 'off', got {al_update!r}")
        if not 0 < al_relaxation <= 1:
            raise ValueError(f"al_relaxation must be in (0, 1], got {al_relaxation}")
        self.al_update = al_update
        self.al_relaxation = float(al_relaxation)
        self.al_release = bool(al_release)
        self.gate = float(gate)
        self.follow_activation = bool(follow_activation)
        if conservative is None:
            conservative = al_update == "off" and all(p.friction == 0 for p in self.pairs)
        self.conservative = bool(conservative)
        self.penalty = PenaltyStiffness(self.pairs, self.follow_activation)
        self._rows_needed = [int(p.nodes.max()) + 1 for p in self.pairs]  # x must have this many rows

    def new_memory(self, model) -> ContactMemory:
        return ContactMemory([PairMemory(p) for p in self.pairs])

    def query_at(self, i, x, st):
        """Pair i's last query (memory ``st``) if it was made at x[nodes] exactly (the same bits,
        signed zeros included), else None: the query this component's forces and tangent used at
        x, read without a search and without touching the search cache."""
        xs = st.cache_x
        if xs is None or st.cache_q is None or xs.shape != (self.pairs[i].n_nodes, 3):
            return None
        now = np.ascontiguousarray(x[self.pairs[i].nodes], np.float64)
        return st.cache_q if np.array_equal(now.view(np.int64), np.ascontiguousarray(xs).view(np.int64)) else None

    # ------------------------------------------------------------ stiffness
    def _stiffness(self, model, control, i, st=None) -> np.ndarray:
        """(k,) normal stiffness [N/m] of pair i for ``control`` (passive if None); recorded as the
        run's last stiffness in the pair's memory ``st`` when given."""
        k = self.penalty.stiffness(model, control, i)
        if st is not None:
            st.k = k
            st.k_scale = None if control is None else np.array(control.element_scale, dtype=float)
        return k

    def stiffness(self, model, control=None) -> dict:
        """{pair: (k,) normal penalty stiffness [N/m]} for the given control (passive if None)."""
        return {p.name: self._stiffness(model, control, i).copy() for i, p in enumerate(self.pairs)}

    def _k_all(self, model, control, mem) -> list:
        """[k] of every pair: for ``control`` the run's last ones while ``control.element_scale``
        equals the copy the pairs share (one comparison), else all pairs' from one kernel call,
        recorded in the run memory (the same values: k is a function of it); without a control
        each pair's :meth:`_k`."""
        sts = mem.pairs
        if control is None:
            return [self._k(model, i, st) for i, st in enumerate(sts)]
        ks = sts[0].k_scale if sts else None
        scale = control.element_scale
        if ks is not None and all(st.k is not None and st.k_scale is ks for st in sts):
            if ks.shape == scale.shape and ks.ndim == 1 and _same(ks, np.ascontiguousarray(scale, np.float64)):
                return [st.k for st in sts]
        k = self.penalty.stiffness_all(model, control)
        copy = np.array(scale, dtype=float)
        for st, ki in zip(sts, k):
            st.k, st.k_scale = ki, copy
        return k

    def _k(self, model, i, st):
        """The run's last stiffness of pair i (the passive one before any)."""
        return self._stiffness(model, None, i, st) if st.k is None else st.k

    # ------------------------------------------------------------ evaluation
    @staticmethod
    def _plain(x) -> bool:
        """Can the query kernels read the positions x as they are (C-contiguous (n, 3) float64)?"""
        return isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 2 and x.flags.c_contiguous

    def _query(self, i, x, st, plain_x=None):
        """Pair i's query at x[nodes] (the cached one when x[nodes] is bit for bit where it was
        made); ``plain_x`` is ``_plain(x)`` when the caller has it (one test for all pairs)."""
        nodes = self.pairs[i].nodes
        kept = st.cache_x is not None and st.cache_x.shape == (len(nodes), 3)
        plain = (self._plain(x) if plain_x is None else plain_x) and x.shape[0] >= self._rows_needed[i]
        if kept:
            # x[nodes] == cache_x (without the copy when x is plain)
            if CK._rows_equal(x, nodes, st.cache_x) if plain else _equal(st.cache_x, x[nodes]):
                return st.cache_x, st.cache_q
        target = self.pairs[i].target
        if kept and plain and isinstance(target, TriangleSurface):
            # the last query's arrays are the cache's: written again in place (no new arrays)
            xs = st.cache_x
            CK._gather_rows(x, nodes, xs)
            q = st.cache_q
            if len(st.search) == len(nodes) and len(q.gap) == len(nodes):  # what query() would check
                target.query_cached_into(xs, st.search, q)
            else:
                q = target.query(xs, cache=st.search, out=q)
        else:
            xs = x[nodes]
            q = target.query(xs, cache=st.search)
        st.cache_x, st.cache_q = xs, q
        return xs, q

    def _normal(self, q, k, st):
        act = q.status == 1
        g = np.where(act, q.gap, 0.0)
        p = np.where(act, np.maximum(0.0, st.lam - k * g), 0.0)
        return g, p, p > 0

    def _friction(self, i, xs, q, p, on, k, st):
        """Tangential forces (k, 3) [N], slip mask, trial magnitude (for committed anchors)."""
        pair = self.pairs[i]
        n_nodes = pair.n_nodes
        ft = np.zeros((n_nodes, 3))
        slip = np.zeros(n_nodes, bool)
        mag = np.zeros(n_nodes)
        if pair.friction <= 0:
            return ft, slip, mag
        idx = np.flatnonzero(on & st.anchored)
        if len(idx):
            n = q.normal[idx]
            d = xs[idx] - st.anchor[idx]
            dt = d - np.einsum("ij,ij->i", d, n)[:, None] * n
            kt = pair.tangential_factor * k[idx]
            trial = -kt[:, None] * dt
            m = np.linalg.norm(trial, axis=1)
            lim = pair.friction * p[idx]
            s = m > lim
            sc = np.where(s, lim / np.where(m > 0, m, 1.0), 1.0)
            ft[idx] = trial * sc[:, None]
            slip[idx] = s
            mag[idx] = m
        return ft, slip, mag

    def add_forces(self, model, state, control, f) -> None:
        """Add the contact forces [N] of every pair into f (n_nodes, 3)."""
        mem = self.entry(state)
        ks = self._k_all(model, control, mem)
        x = state.x
        plain_x = self._plain(x)
        for i, pair in enumerate(self.pairs):
            st = mem.pairs[i]
            k = ks[i]
            xs, q = self._query(i, x, st, plain_x)
            if pair.friction <= 0:  # the kernel of the lines below
                CK._normal_forces(q.gap, q.normal, q.status, st.lam, k, pair.nodes, f)
                continue
            g, p, on = self._normal(q, k, st)
            if not on.any():
                continue
            fn = p[:, None] * q.normal
            if pair.friction > 0:
                ft, _, _ = self._friction(i, xs, q, p, on, k, st)
                fn += ft
            f[pair.nodes[on]] += fn[on]  # nodes of a pair are unique

    def potential_energy(self, model, state) -> float:
        """[J] ``stored_energy`` when the component is ``conservative``, else 0.

        A non-conservative component's work is accounted by the integrators (``work_external``);
        reporting its stored energy as well would count it twice in the energy balance.
        """
        return self.stored_energy(model, state) if self.conservative else 0.0

    def stored_energy(self, model, state) -> float:
        """Stored contact energy [J]: sum p^2/(2k) over active nodes (= 1/2 k g^2 penalty part
        - lambda g + lambda^2/(2k) multiplier part) + sum |f_t|^2/(2 k_t) (friction stick springs)."""
        E = 0.0
        mem = self.entry(state)
        for i, pair in enumerate(self.pairs):
            st = mem.pairs[i]
            k = self._k(model, i, st)
            xs, q = self._query(i, state.x, st)
            g, p, on = self._normal(q, k, st)
            E += float(np.sum(p[on] ** 2 / (2.0 * k[on])))
            if pair.friction > 0:
                ft, _, _ = self._friction(i, xs, q, p, on, k, st)
                kt = pair.tangential_factor * k
                E += float(np.sum(np.einsum("ij,ij->i", ft, ft)[on] / (2.0 * kt[on])))
        return E

    def max_frequency(self, model, control, state=None) -> float:
        """max_i sqrt(max(k_n, k_t)_i / m_i) [rad/s] over the pairs' nodes (with m_i > 0); the
        stiffness for ``control`` becomes the run's last stiffness (``state``'s memory, if given)."""
        best = 0.0
        mass = np.asarray(model.mass)
        mem = self.entry(state) if state is not None else None
        ks = self._k_all(model, control, mem) if mem is not None and control is not None else None
        for i, pair in enumerate(self.pairs):
            st = mem.pairs[i] if mem is not None else None
            k = ks[i] if ks is not None else self._stiffness(model, control, i, st)
            k = k * max(1.0, pair.tangential_factor if pair.friction > 0 else 1.0)
            m = mass[pair.nodes]
            ok = m > 0
            if ok.any():
                best = max(best, float(np.sqrt(np.max(k[ok] / m[ok]))))
        return best

    def after_step(self, model, state) -> None:
        """Commit friction anchors, update the multipliers (see ``al_update``), record statistics."""
        self.augment(model, state, mode=self.al_update)

    def augment(self, model, state, mode: str = "always") -> int:
        """Multiplier update at an accepted/equilibrium state; returns the number of nodes updated.

        mode : "always" (every node with penetration > FTOLN), "quasi_static" (also gated, see the
        module docstring) or "off" (only bookkeeping, anchors and separations).
        """
        if mode not in CK.MODES:
            raise ValueError(f"mode must be 'always', 'pressing', 'quasi_static' or 'off', got {mode!r}")
        total = 0
        mem = self.entry(state)
        x = state.x
        plain_x = self._plain(x)
        code = CK.MODES[mode]
        for i, pair in enumerate(self.pairs):
            st = mem.pairs[i]
            k = self._k(model, i, st)
            xs, q = self._query(i, x, st, plain_x)
            if pair.friction <= 0:
                total += self._augment_kernel(model, state, code, i, st, k, q)
            else:
                total += self._augment_numpy(model, state, mode, i, st, k, xs, q)
        return total

    def _augment_kernel(self, model, state, code, i, st, k, q) -> int:
        """A frictionless pair's update by the kernel (the same numbers as ``_augment_numpy``);
        code = ``CK.MODES[mode]``."""
        pair = self.pairs[i]
        n = len(pair.nodes)
        sc = getattr(st, "_scratch", None)
        if sc is None or len(sc) != 2 or len(sc[0]) != n:
            sc = st._scratch = (np.empty(n), np.empty(n))
        p, buf = sc
        v = state.v
        has_v = v is not None
        cnt = CK._augment(code, q.gap, q.normal, q.status, st.lam, k, pair.nodes, model.mass,
                          v if has_v else np.zeros((1, 3)), has_v, float(state.t),
                          float(st.t_prev) if st.t_prev is not None else 0.0, st.t_prev is not None, pair.ftoln,
                          self.gate, self.al_relaxation, self.al_release, st.vn_prev, st.quiet, p, buf, st.stats)
        st.t_prev = state.t
        return int(cnt)

    def _augment_numpy(self, model, state, mode, i, st, k, xs, q) -> int:
        """One pair's update in NumPy (pairs with friction; the reference of the kernel)."""
        pair = self.pairs[i]
        total = 0
        mass = model.mass
        g, p, on = self._normal(q, k, st)
        # friction: commit anchors at the accepted positions
        if pair.friction > 0:
            ft, slip, _ = self._friction(i, xs, q, p, on, k, st)
            kt = pair.tangential_factor * k
            new = on & ~st.anchored
            st.anchor[new] = xs[new]
            moved = on & slip
            if moved.any():
                old = st.anchor[moved].copy()
                st.anchor[moved] = xs[moved] + ft[moved] / kt[moved, None]
                st.friction_dissipated += float(np.sum(np.linalg.norm(ft[moved], axis=1)
                                                       * np.linalg.norm(st.anchor[moved] - old, axis=1)))
            st.anchored = on.copy()
        # normal velocity for the quasi-static gate
        v = state.v  # None for a state without velocities (a static iterate)
        if v is not None:  # summed as the kernel does (einsum's SIMD order differs in the last bit)
            vs, nq = np.asarray(v)[pair.nodes], q.normal
            vn = vs[:, 0] * nq[:, 0] + vs[:, 1] * nq[:, 1] + vs[:, 2] * nq[:, 2]
        else:
            vn = np.zeros(pair.n_nodes)
        pen = -g
        cand = on & (pen > pair.ftoln)
        if mode == "off":
            cand[:] = False
        elif mode == "quasi_static":
            dtt = (state.t - st.t_prev) if st.t_prev is not None else 0.0
            if dtt > 0:
                m = np.asarray(mass)[pair.nodes]
                w2 = np.where(m > 0, k / np.where(m > 0, m, 1.0), np.inf)
                an = (vn - st.vn_prev) / dtt
                amp = np.sqrt(vn ** 2 / w2 + an ** 2 / w2 ** 2)
                calm = on & (amp < self.gate * pair.ftoln)
                st.quiet = np.where(calm, st.quiet + dtt, 0.0)
                # calm for a whole contact period 2 pi / w since the last change
                cand &= st.quiet >= 2.0 * np.pi / np.sqrt(w2)
            else:
                cand[:] = False
        elif mode == "pressing":
            # update only while the node is not already being pushed out (v . n <= 0): the
            # multiplier waits for the (slow, heavily damped) tissue to answer the last update
            # instead of winding up as "always" does on a creeping tongue
            cand &= vn <= 0.0
        elif mode != "always":
            raise ValueError(f"mode must be 'always', 'pressing', 'quasi_static' or 'off', got {mode!r}")
        # release (al_release): a node outside its target by more than FTOLN (g > FTOLN) that a
        # held lambda still pushes (p > 0) gets lambda = 0, in the updating modes (not "off": bookkeeping
        # only, as a static solve's multiplier rounds use it); cand and rel never overlap
        rel = on & (g > pair.ftoln) if self.al_release and mode != "off" else np.zeros(pair.n_nodes, bool)
        if cand.any() or rel.any():
            p = p.copy()
            de = np.zeros(pair.n_nodes)
            lam_new = st.lam[cand] + self.al_relaxation * (p[cand] - st.lam[cand])
            p_new = np.maximum(0.0, lam_new + k[cand] * pen[cand])
            de[cand] = (p_new ** 2 - p[cand] ** 2) / (2.0 * k[cand])
            de[rel] = -(p[rel] ** 2) / (2.0 * k[rel])
            st.update_energy += float(np.sum(de[cand | rel]))
            st.lam[cand] = lam_new
            st.quiet[cand] = 0.0
            st.n_updates += int(cand.sum())
            total += int(cand.sum())
            p[cand] = p_new
            p[rel] = 0.0
            on = on & ~rel
            st.n_released += int(rel.sum())
        # separation (p = 0) and release: reset
        sep = ~on
        st.lam[sep] = 0.0
        st.vn_prev = np.where(on, vn, 0.0)
        st.t_prev = state.t
        # statistics
        st.ignored_deep = int(np.sum(q.status == 3))
        st.n_active = int(on.sum())
        st.pen = float(np.max(pen[on])) if on.any() else 0.0
        st.force = float(np.sum(p))
        st.max_pen = max(st.max_pen, st.pen)
        st.max_force = max(st.max_force, st.force)
        st.max_node_force = max(st.max_node_force, float(p.max()) if len(p) else 0.0)
        held = (p > 0) & (g > pair.ftoln)
        st.held_off = float(np.sum(p[held])) if held.any() else 0.0
        st.max_held_off = max(st.max_held_off, st.held_off)
        return total

    def add_tangent(self, model, state, control, rows, cols, vals) -> None:
        """Append COO triplets of the contact stiffness -df/dx (dof 3 i + a).

        Active nodes: k n n^T, minus p dn/dx for a Sphere target (p (I - n n^T)/r); sticking nodes
        add k_t (I - n n^T), slipping nodes (mu p / |f_t trial|) k_t (I - n n^T - t t^T). The
        curvature of triangle targets at edges and vertices is neglected (exact inside faces).
        """
        mem = self.entry(state)
        ks = self._k_all(model, control, mem)
        x = state.x
        plain_x = self._plain(x)
        for i, pair in enumerate(self.pairs):
            st = mem.pairs[i]
            k = ks[i]
            xs, q = self._query(i, x, st, plain_x)
            g, p, on = self._normal(q, k, st)
            idx = np.flatnonzero(on)
            if not len(idx):
                continue
            n = q.normal[idx]
            nn = n[:, :, None] * n[:, None, :]
            Kb = k[idx, None, None] * nn
            P = np.eye(3)[None] - nn
            if isinstance(pair.target, Sphere):
                r = np.linalg.norm(xs[idx] - pair.target.center, axis=1)
                Kb = Kb - (p[idx] / r)[:, None, None] * P
            if pair.friction > 0:
                ft, slip, mag = self._friction(i, xs, q, p, on, k, st)
                kt = pair.tangential_factor * k[idx]
                anch = st.anchored[idx]
                sl = slip[idx]
                stick = anch & ~sl
                Kb[stick] += kt[stick, None, None] * P[stick]
                if sl.any():
                    t = ft[idx][sl]
                    t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
                    fac = pair.friction * p[idx][sl] / mag[idx][sl] * kt[sl]
                    Kb[sl] += fac[:, None, None] * (P[sl] - t[:, :, None] * t[:, None, :])
            d = 3 * pair.nodes[idx]
            r_ = (d[:, None, None] + np.arange(3)[None, :, None]) + np.zeros((1, 1, 3), np.int64)
            c_ = (d[:, None, None] + np.arange(3)[None, None, :]) + np.zeros((1, 3, 1), np.int64)
            rows.append(r_.ravel())
            cols.append(c_.ravel())
            vals.append(Kb.ravel())

    # ------------------------------------------------------------ reporting
    def multipliers(self, memory) -> dict:
        """{pair: (k,) lambda [N]} (copies) of the run ``memory``."""
        return {p.name: st.lam.copy() for p, st in zip(self.pairs, memory.components[self.name].pairs)}

    def summary(self, memory) -> dict:
        """{pair: {...}}: the run's maxima (penetration [m], total normal force [N]) and sizes."""
        out = {}
        for pair, st in zip(self.pairs, memory.components[self.name].pairs):
            out[pair.name] = {
                "max_penetration_m": st.max_pen,
                "max_force_N": st.max_force,
                "max_node_force_N": st.max_node_force,
                "n_faces": int(pair.target.n_faces),
                "n_nodes": pair.n_nodes,
                "n_active": st.n_active,
                "final_penetration_m": st.pen,
                "final_force_N": st.force,
                "ftoln_m": pair.ftoln,
                "fkn": pair.fkn,
                "friction": pair.friction,
                "k_n_mean_N_per_m": float(np.mean(st.k)) if st.k is not None else None,
                "multiplier_updates": st.n_updates,
                "multiplier_energy_J": st.update_energy,
                "multiplier_releases": st.n_released,
                "final_held_off_force_N": st.held_off,
                "max_held_off_force_N": st.max_held_off,
                "friction_dissipated_J": st.friction_dissipated,
                "ignored_deep": st.ignored_deep,
            }
        return out

    def history(self, memory) -> dict:
        """Per-frame values at the run's last accepted state: total normal force [N], max penetration [m]."""
        out = {}
        for pair, st in zip(self.pairs, memory.components[self.name].pairs):
            out[f"contact_force_{pair.name}"] = st.force
            out[f"contact_penetration_{pair.name}"] = st.pen
        return out
