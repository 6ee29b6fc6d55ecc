"""Activation stiffening: the law of an active muscle's elements is scaled by s(a) >= 1.

s(a) = 1 + (s_max - 1) a for a normalised activation a in [0, 1]. s_max is chosen so that the
small-strain Young modulus of fully active tissue stays at or below E_max = 110 kPa (DESIGN section
3): E_passive = 3 mu = 6 C10 for a nearly incompressible Yeoh/neo-Hookean law (mu = 2 C10), so
s_max = E_max / (6 C10) = 17.7 for C10 = 1037 Pa (ArtiSynth uses s = 1 + 9 a).

(A twin may live in ``tongue_fem/materials/activation.py``; the two follow the same definition.)
"""
from __future__ import annotations

import numpy as np

E_MAX_ACTIVE = 110e3  # Pa, stiffest active tissue


def stiffening_factor(a, s_max: float) -> np.ndarray:
    """s = 1 + (s_max - 1) clip(a, 0, 1) (same shape as ``a``); dimensionless."""
    a = np.clip(np.asarray(a, dtype=np.float64), 0.0, 1.0)
    return 1.0 + (float(s_max) - 1.0) * a


def passive_young_modulus(c10: float, c01: float = 0.0) -> float:
    """Small-strain Young modulus [Pa] of an incompressible Mooney-Rivlin/Yeoh law: 6 (C10 + C01)."""
    return 6.0 * (float(c10) + float(c01))


def max_stiffening_factor(c10: float, E_max: float = E_MAX_ACTIVE, c01: float = 0.0) -> float:
    """s_max = E_max / E_passive (at least 1) for a law with C10 [Pa] (and C01 [Pa])."""
    E = passive_young_modulus(c10, c01)
    if E <= 0:
        raise ValueError(f"passive modulus must be > 0, got C10={c10}, C01={c01}")
    return max(1.0, float(E_max) / E)
