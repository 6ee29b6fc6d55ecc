"""The Yeoh hyperelastic law with an isochoric/volumetric split (Neo-Hookean, Mooney-Rivlin as cases).

W(F) = c10 (I1b - 3) + c01 (I2b - 3) + c20 (I1b - 3)^2 + c30 (I1b - 3)^3 + K/2 (J - 1)^2,
I1b = J^{-2/3} tr(C), I2b = J^{-4/3} I2(C), J = det F, C = F^T F.

The paper's tongue (Buchaillard et al., Figure 1): c10 = 1037 Pa, c20 = 486 Pa; the bulk modulus K is
a scene parameter (the paper gives none).
"""
from __future__ import annotations

import numpy as np

from ._kernels import _batch_pk1, _batch_tangent


def _as_F(F) -> np.ndarray:
    F = np.ascontiguousarray(F, dtype=np.float64)
    if F.shape == (3, 3):
        F = F[None]
    if F.ndim != 3 or F.shape[1:] != (3, 3):
        raise ValueError(f"F must have shape (n, 3, 3), got {F.shape}")
    return F


class Yeoh:
    """Compressible Yeoh law (third order, with an optional c01 Mooney-Rivlin term).

    Parameters
    ----------
    c10 : float [Pa], > 0
    c20, c30 : float [Pa], higher-order Yeoh coefficients (>= 0 recommended)
    bulk_modulus : float [Pa], K > 0, in U(J) = K/2 (J - 1)^2
    c01 : float [Pa], second-invariant coefficient (Mooney-Rivlin), >= 0

    Small-strain constants: shear modulus mu = 2 (c10 + c01), Young modulus 9 K mu / (3 K + mu).
    """

    def __init__(self, c10: float, c20: float = 0.0, c30: float = 0.0, bulk_modulus: float | None = None,
                 c01: float = 0.0):
        if bulk_modulus is None:
            raise ValueError("bulk_modulus is required (the paper gives none; e.g. 10 * c10 or 100 * c10)")
        vals = {"c10": c10, "c20": c20, "c30": c30, "bulk_modulus": bulk_modulus, "c01": c01}
        for k, v in vals.items():
            if not np.isfinite(float(v)):
                raise ValueError(f"Yeoh parameter {k} must be finite, got {v!r}")
        if float(c10) <= 0.0:
            raise ValueError(f"Yeoh parameter c10 must be > 0, got {c10!r}")
        if float(bulk_modulus) <= 0.0:
            raise ValueError(f"Yeoh parameter bulk_modulus must be > 0, got {bulk_modulus!r}")
        if float(c01) < 0.0:
            raise ValueError(f"Yeoh parameter c01 must be >= 0, got {c01!r}")
        self.c10 = float(c10)
        self.c20 = float(c20)
        self.c30 = float(c30)
        self.c01 = float(c01)
        self.bulk_modulus = float(bulk_modulus)

    def __repr__(self) -> str:
        return (f"Yeoh(c10={self.c10!r}, c20={self.c20!r}, c30={self.c30!r}, bulk_modulus={self.bulk_modulus!r}, "
                f"c01={self.c01!r})")

    # --------------------------------------------------------------- constants
    @property
    def params(self) -> np.ndarray:
        """(5,) float64 [Pa]: [c10, c01, c20, c30, K], the layout the numba kernels read."""
        return np.array([self.c10, self.c01, self.c20, self.c30, self.bulk_modulus], dtype=np.float64)

    @property
    def shear_modulus(self) -> float:
        """Small-strain shear modulus mu = 2 (c10 + c01) [Pa]."""
        return 2.0 * (self.c10 + self.c01)

    @property
    def young_modulus_small_strain(self) -> float:
        """Small-strain Young modulus E = 9 K mu / (3 K + mu) [Pa] (-> 6 c10 when K >> mu)."""
        mu, K = self.shear_modulus, self.bulk_modulus
        return 9.0 * K * mu / (3.0 * K + mu)

    @property
    def poisson_ratio_small_strain(self) -> float:
        mu, K = self.shear_modulus, self.bulk_modulus
        return (3.0 * K - 2.0 * mu) / (2.0 * (3.0 * K + mu))

    @property
    def dilatational_modulus(self) -> float:
        """K + 4/3 mu [Pa], the P-wave modulus at small strain (enters the stable-step bound)."""
        return self.bulk_modulus + 4.0 / 3.0 * self.shear_modulus

    # --------------------------------------------------------------- pointwise
    def first_piola(self, F) -> np.ndarray:
        """First Piola-Kirchhoff stress. F : (n,3,3) [-] -> P : (n,3,3) [Pa]."""
        F = _as_F(F)
        P = np.empty_like(F)
        W = np.empty(len(F))
        _batch_pk1(F, self.params, P, W)
        return P

    def strain_energy(self, F) -> np.ndarray:
        """Strain-energy density. F : (n,3,3) -> W : (n,) [J/m^3]."""
        F = _as_F(F)
        P = np.empty_like(F)
        W = np.empty(len(F))
        _batch_pk1(F, self.params, P, W)
        return W

    def cauchy(self, F) -> np.ndarray:
        """Cauchy stress sigma = P F^T / J. F : (n,3,3) -> (n,3,3) [Pa]."""
        F = _as_F(F)
        P = self.first_piola(F)
        J = np.linalg.det(F)
        return np.einsum("nij,nkj->nik", P, F) / J[:, None, None]

    def tangent(self, F) -> np.ndarray:
        """Material tangent A_ijkl = dP_ij / dF_kl. F : (n,3,3) -> (n,3,3,3,3) [Pa]."""
        F = _as_F(F)
        A = np.empty((len(F), 3, 3, 3, 3))
        _batch_tangent(F, self.params, A)
        return A


def NeoHookean(shear_modulus: float, bulk_modulus: float) -> Yeoh:
    """Neo-Hookean law, W = mu/2 (I1b - 3) + K/2 (J - 1)^2, as a :class:`Yeoh` (c10 = mu / 2)."""
    if float(shear_modulus) <= 0.0:
        raise ValueError(f"NeoHookean parameter shear_modulus must be > 0, got {shear_modulus!r}")
    return Yeoh(0.5 * float(shear_modulus), bulk_modulus=bulk_modulus)


def MooneyRivlin(c10: float, c01: float, bulk_modulus: float) -> Yeoh:
    """Mooney-Rivlin law, W = c10 (I1b - 3) + c01 (I2b - 3) + K/2 (J - 1)^2, as a :class:`Yeoh`."""
    return Yeoh(c10, bulk_modulus=bulk_modulus, c01=c01)
