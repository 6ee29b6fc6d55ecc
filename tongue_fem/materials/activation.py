"""Activation stiffening: the strain-energy density of an active element is multiplied by s(a) >= 1.

s(a) = 1 + (s_max - 1) a, a in [0, 1] the normalised activation (clipped). Because s multiplies the
whole W, every modulus scales by s: the small-strain Young modulus of an active element is s E0.
The paper caps the contracted muscle at E = 110 kPa (Duck 1990), so s_max = 110 kPa / E0
(:func:`max_stiffening_factor`); with the paper's E0 = 6 c10 = 6.2 kPa this is about 17.7.
ArtiSynth's port of this model uses s = 1 + 9 a (s_max = 10).
"""
from __future__ import annotations

import numpy as np

ARTISYNTH_MAX_FACTOR = 10.0  # ArtiSynth: s = 1 + 9 a


def stiffening_factor(a, s_max: float):
    """s = 1 + (s_max - 1) clip(a, 0, 1). a : float or (n,) [-]; returns the same shape [-]."""
    if not s_max >= 1.0:
        raise ValueError(f"s_max must be >= 1, got {s_max!r}")
    a = np.clip(np.asarray(a, dtype=np.float64), 0.0, 1.0)
    s = 1.0 + (float(s_max) - 1.0) * a
    return float(s) if s.ndim == 0 else s


def max_stiffening_factor(material, max_young_modulus: float = 110.0e3) -> float:
    """s_max = max_young_modulus / E0, E0 the material's small-strain Young modulus [Pa].

    At full activation the small-strain Young modulus equals ``max_young_modulus`` (the paper's
    110 kPa cap). Raises if the passive material is already stiffer than the cap.
    """
    E0 = float(material.young_modulus_small_strain)
    if max_young_modulus < E0:
        raise ValueError(f"max_young_modulus {max_young_modulus!r} Pa is below the passive Young modulus {E0!r} Pa")
    return float(max_young_modulus) / E0
