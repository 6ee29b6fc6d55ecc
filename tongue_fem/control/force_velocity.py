"""Force-velocity dependence of the active muscle force (Laboissiere, Ostry & Feldman 1996).

The paper (Buchaillard, Perrier & Payan, section 3.1) multiplies the lambda-model force by a factor
that "decreases dramatically when the length variation rate becomes too large", following
Laboissiere, Ostry & Feldman (1996) "The control of multi-muscle systems: human jaw and hyoid
movements", Biol. Cybern. 74:373-384, as used in the 2D tongue model of Payan & Perrier (1997).

Form used here (with v = dl/dt [m/s], lengthening positive, l_r the fiber's rest length [m])::

    f_v = [ f1 + f2 arctan(f3 + f4 v / l_r) + f5 v / l_r ]^+

Source of the form and constants: the GEPPETO 2D tongue model code (Payan & Perrier 1997; Perrier et
al. 2003) as ported to Matlab in the public repository ``winkijeg/SPEECHart``, file
``@tongueSim/udot3_init.m``: "F = M.(f1+f2.atan(f3+f4.l'/longrepos)+f5.l'/longrepos)" with
f1 = 0.80, f2 = 0.5, f3 = 0.43, f4 = 0.8/1.5 s, f5 = 0.023/0.7 s, and the muscle files (``HYO.m``...)
apply it to rho (exp(c A) - 1) with l' the current (not delayed) rate and longrepos the fiber's rest
length. That code works in mm, but v / l_r is a strain rate [1/s], so the constants carry over to SI
unchanged.

Doubts, stated plainly: the original article was not available here, so the constants are those of
the GEPPETO code, not checked against Laboissiere et al.'s printed table; a value f1 = 0.82 and a
velocity coefficient in s/m (not normalised by the rest length) are sometimes quoted for the jaw
model. Every constant is a parameter of :class:`ForceVelocity`.

Properties with the default constants: f_v(0) = 0.80 + 0.5 arctan(0.43) = 1.0030 (not exactly 1;
``normalize=True`` divides by f_v(0)); f_v(-1/s) = 0.72, f_v(-3/s) = 0.27, f_v(-5/s) = 0.06, zero
beyond -5.86 rest lengths per second (clipped: never negative); under lengthening it rises
toward f1 + f2 pi/2 = 1.585 plus the small linear term (1.59 at +5/s, 2.2 at +20/s). Smooth except at the clip.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ForceVelocity:
    """f_v(v, l_rest) = max(0, f1 + f2 arctan(f3 + f4 v/l_rest) + f5 v/l_rest).

    f1, f2, f3 : dimensionless; f4, f5 : [s] (they multiply the strain rate v / l_rest [1/s]);
    normalize : divide by f_v(0) so that the isometric factor is exactly 1.
    """

    f1: float = 0.80
    f2: float = 0.5
    f3: float = 0.43
    f4: float = 0.8 / 1.5
    f5: float = 0.023 / 0.7
    normalize: bool = False

    @property
    def isometric(self) -> float:
        """The raw factor at zero velocity, f1 + f2 arctan(f3)."""
        return self.f1 + self.f2 * float(np.arctan(self.f3))

    def __call__(self, rate, rest_length) -> np.ndarray:
        """Factor (same shape as ``rate``) for rates dl/dt [m/s] and rest lengths [m] (broadcast)."""
        r = np.asarray(rate, dtype=np.float64) / np.asarray(rest_length, dtype=np.float64)
        f = self.f1 + self.f2 * np.arctan(self.f3 + self.f4 * r) + self.f5 * r
        if self.normalize:
            f = f / self.isometric
        return np.maximum(f, 0.0)

    def derivative(self, rate, rest_length) -> np.ndarray:
        """d f_v / d(dl/dt) [s/m] (0 where clipped)."""
        lr = np.asarray(rest_length, dtype=np.float64)
        r = np.asarray(rate, dtype=np.float64) / lr
        u = self.f3 + self.f4 * r
        f = self.f1 + self.f2 * np.arctan(u) + self.f5 * r
        d = (self.f2 * self.f4 / (1.0 + u * u) + self.f5) / lr
        if self.normalize:
            d = d / self.isometric
        return np.where(f > 0.0, d, 0.0)


#: the default relation (GEPPETO constants)
LABOISSIERE_1996 = ForceVelocity()


def force_velocity(rate, rest_length, params: ForceVelocity = LABOISSIERE_1996) -> np.ndarray:
    """Force-velocity factor f_v >= 0 for rates dl/dt [m/s] (lengthening > 0) and rest lengths [m]."""
    return params(rate, rest_length)
