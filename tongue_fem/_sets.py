"""Sorted unique integers (private): ``np.unique(a)`` by a sort and a neighbour comparison.

NumPy 2.3+ answers ``np.unique`` of an integer array without ``return_*`` flags by a hash table
and then sorts the distinct values; on this package's index keys (row * n + col of a sparse
pattern: 10^5-10^6 values over a range of ~10^7) that takes 30-40x a plain sort (NumPy 2.4.6,
660 k keys: 600-675 ms against 16 ms). The result is the same array: the distinct values in
ascending order, of a's dtype.
"""
from __future__ import annotations

import numpy as np


def unique(a) -> np.ndarray:
    """The sorted distinct values of the integer array ``a`` (flattened), as ``np.unique(a)``."""
    s = np.sort(np.asarray(a).ravel())
    if len(s) < 2:
        return s
    keep = np.empty(len(s), bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]
