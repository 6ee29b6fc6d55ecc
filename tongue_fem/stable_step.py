"""The stable-step estimate: the highest natural frequency of a model and the step it allows.

* :func:`max_frequency` -- an upper bound of the highest natural frequency [rad/s] and what sets
  it: per cell 2 c_d / L with the activation-scaled stiffness (c_d the dilatational wave speed,
  L the cell's smallest height), times the calibration factor, and every force component's own
  bound (springs, penalties, fibers) added in quadrature on top;
* :func:`gershgorin_max_frequency` -- the same with the elements' part from their Gershgorin bound
  (:mod:`tongue_fem.gershgorin`; ``[time] stable_step = "gershgorin"`` or ``"gershgorin_current"``);
* :func:`frequency_factor` -- calibrates the element bound once per model against the largest
  eigenvalue of M^-1/2 K0 M^-1/2 (Lanczos);
* :func:`explicit_damped_limit` -- the central-difference limit with explicitly treated Rayleigh
  damping; :class:`StableStep` -- the limit of the central-difference step for a control;
* :func:`implicit_step` -- the implicit integrators have no stability limit: they report their
  default step instead, so that dt = "auto" gives it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def element_frequency(model, control, factor: float = 1.0) -> tuple[float, int]:
    """Largest element bound factor x 2 c_d / L [rad/s] over the cells that deform, and its
    model-wide cell index (-1 when no cell deforms): rigid- and fixed-only cells are skipped."""
    best, idx = 0.0, -1
    skip = model.fixed | model.rigid_mask()
    for b in model.blocks:
        om = b.wave_frequency(control.element_scale[b.offset:b.offset + b.n_elements], b.density_scale)
        active = ~np.all(skip[b.conn], axis=1)
        if not np.any(active):
            continue
        om = np.where(active, om, 0.0) * factor
        i = int(np.argmax(om))
        if om[i] > best:
            best, idx = float(om[i]), b.offset + i
    return best, idx


def max_frequency(model, control, factor: float = 1.0, state=None) -> tuple[float, str, int]:
    """Upper bound of the highest natural frequency [rad/s], with what sets it.

    Returns (omega_max, source, index): source is "element" (index = model-wide cell index), a
    component name (index -1) or "none". ``factor`` calibrates the element bounds
    (:func:`frequency_factor`); ``state`` is the run's state whose memory the components read (the
    fibers' last positions; None: the start of a run).
    """
    best, idx = element_frequency(model, control, factor)
    best, src = _with_components(model, control, state, best, "element" if idx >= 0 else "none")
    return best, src, idx


def _with_components(model, control, state, best: float, src: str) -> tuple[float, str]:
    """(w, source): the elements' bound ``best`` [rad/s] with every force component's own bound
    added in quadrature (springs, penalties and fibers act in parallel with the elements on the
    nodes they touch: a conservative sum of the two); source the last component whose own bound
    is above the sum so far, else ``src``."""
    for c in model.components:
        om = float(c.max_frequency(model, control, state))
        if om > 0:
            tot = float(np.sqrt(best ** 2 + om ** 2))
            if om > best:
                src = c.name
            best = tot
    return best, src


def gershgorin_max_frequency(model, control, bound, state=None) -> tuple[float, str, int]:
    """:func:`max_frequency` with the elements' part from ``bound`` (a
    :class:`~tongue_fem.gershgorin.GershgorinBound`): source ``"gershgorin"`` with the node that sets
    it as index, or the component whose own bound is the larger (index -1), as there."""
    best, node = bound.frequency(control, state)
    best, src = _with_components(model, control, state, best, "gershgorin" if node >= 0 else "none")
    return best, src, node if src == "gershgorin" else -1


def free_dofs(model) -> np.ndarray:
    """(3 n_nodes,) bool: the free degrees of freedom (not fixed, not in a rigid region, with
    mass), dof 3 i + k."""
    free = ~(np.asarray(model.fixed_dofs, bool) | model.rigid_mask()[:, None]).reshape(-1)
    return free & (np.repeat(model.mass, 3) > 0)


def mass_scaled_free(model, K):
    """M^-1/2 K M^-1/2 (CSR) on the free degrees of freedom (not fixed, not in a rigid region, with
    mass) for the stiffness K (3n, 3n) [N/m], or None with fewer than 2 of them."""
    import scipy.sparse as sp

    m3 = np.repeat(model.mass, 3)
    idx = np.flatnonzero(free_dofs(model))
    if len(idx) < 2:
        return None
    Dm = sp.diags(1.0 / np.sqrt(m3[idx]))
    return (Dm @ sp.csr_matrix(K)[idx][:, idx] @ Dm).tocsr()


def largest_eigenvalue(A, tol: float = 1e-4) -> float:
    """The largest eigenvalue of the symmetric A (n, n) (:func:`mass_scaled_free`: the square of the
    assembled system's highest natural frequency [rad^2/s^2]): dense below 200 rows, else Lanczos
    (ARPACK) to relative tolerance ``tol`` from a fixed start vector. Raises where ARPACK does not
    converge."""
    import scipy.sparse.linalg as spla

    n = A.shape[0]
    if n < 200:
        return float(np.linalg.eigvalsh(A.toarray())[-1])
    # a fixed start vector: ARPACK's default one is random (SciPy >= 1.15 draws it from fresh OS
    # entropy), which made the step, and so every result, vary in the last bits
    v0 = np.random.default_rng(0).uniform(-1.0, 1.0, n)
    return float(spla.eigsh(A, k=1, which="LA", tol=tol, return_eigenvectors=False, ncv=min(n, 40), v0=v0)[0])


def frequency_factor(model, K_el) -> float:
    """Calibration factor >= 1 of the element-wise frequency bound against the assembled system.

    2 c_d / L (L the smallest element height) is exact for a 1D lumped-mass element but
    underestimates the highest frequency of 3D hex8/tet4 elements (by up to ~1.54 for a cube
    whose volumetric and shear modes combine). The largest eigenvalue of M^-1/2 K_el M^-1/2 on the
    free degrees of freedom (Lanczos, a few ms to a second) gives the true w_max at the reference
    state; the factor max(1, w_true / w_bound) then scales every element bound, so activation
    stiffening and mass scaling still act element by element. K_el (3n, 3n): the elements'
    reference tangent.
    """
    A = mass_scaled_free(model, K_el)
    if A is None:
        return 1.0
    w_bound, _, _ = max_frequency(model, model.passive_control())
    try:
        lam = largest_eigenvalue(A)
    except Exception:  # no convergence: keep the conservative textbook bound x sqrt(3)
        lam = (np.sqrt(3.0) * w_bound) ** 2
    # components (springs) are added in quadrature in max_frequency; calibrate elements only
    w_el = max((float((b.wave_frequency(np.ones(b.n_elements), b.density_scale)).max()) for b in model.blocks),
               default=0.0)
    return max(1.0, np.sqrt(max(lam, 0.0)) / w_el) if w_el > 0 else 1.0


def explicit_damped_limit(omega: float, alpha: float, beta: float) -> float:
    """Central-difference limit with explicit Rayleigh damping [s] for a mode of frequency omega:
    (2 / w)(sqrt(1 + xi^2) - xi), xi = alpha / (2 w) + beta w / 2."""
    if omega <= 0:
        return np.inf
    xi = alpha / (2 * omega) + beta * omega / 2
    return 2.0 / omega * (np.sqrt(1 + xi * xi) - xi)


def undamped_limit(model, control, factor: float = 1.0, state=None) -> tuple[float, str, int]:
    """Undamped central-difference limit 2 / omega_max [s], with its source (see max_frequency)."""
    om, src, idx = max_frequency(model, control, factor, state)
    return (2.0 / om if om > 0 else np.inf), src, idx


@dataclass(frozen=True)
class StableStep:
    """The central-difference limit of a model: 2 / omega_max with the damping solved implicitly
    (``treatment = "implicit"``: the undamped limit holds), the damped limit with ``"explicit"``.

    factor : the element-bound calibration (:func:`frequency_factor`); alpha [1/s], beta [s]: the
    Rayleigh constants. gershgorin : None (the default: the elements' part is the calibrated
    element bound, DESIGN.md) or a :class:`~tongue_fem.gershgorin.GershgorinBound` of the model
    (``[time] stable_step = "gershgorin"``): the elements' part is then its bound, strict at the
    reference geometry and 1.96x below the element bound on the ICP tongue; or a
    :class:`~tongue_fem.gershgorin.CurrentGershgorinBound` (``"gershgorin_current"``), strict at the
    state the limit is taken at. Source ``"gershgorin"`` for either, index the node that sets it.
    The components' bounds are added in quadrature in all three (:func:`max_frequency`).
    """

    model: object
    factor: float = 1.0
    treatment: str = "implicit"
    alpha: float = 0.0
    beta: float = 0.0
    gershgorin: object = None

    @property
    def bound(self) -> str:
        """The elements' bound in use, as ``[time] stable_step`` names it: ``"element"``,
        ``"gershgorin"`` or ``"gershgorin_current"``."""
        return "element" if self.gershgorin is None else self.gershgorin.key

    def limit(self, control, state=None) -> tuple[float, str, int]:
        """(dt_max [s], source, index) for ``control`` at ``state`` (None: the start of a run)."""
        if self.gershgorin is None:
            om, src, idx = max_frequency(self.model, control, self.factor, state)
        else:
            om, src, idx = gershgorin_max_frequency(self.model, control, self.gershgorin, state)
        if om <= 0:
            return np.inf, src, idx
        if self.treatment == "implicit":
            return 2.0 / om, src, idx
        return explicit_damped_limit(om, self.alpha, self.beta), src, idx


def implicit_step(default_dt: float, safety: float) -> tuple[float, str, int]:
    """(default_dt / safety, "implicit", -1): no stability limit; dt = "auto" gives default_dt [s]."""
    return default_dt / safety, "implicit", -1
