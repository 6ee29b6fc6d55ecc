"""Fixed CSR patterns with 3x3 node blocks, built once per element block."""
from __future__ import annotations

import numpy as np

from .._sets import unique


class BlockPattern:
    """CSR pattern of a (3n, 3n) matrix made of dense 3x3 node blocks.

    Built from node pairs (rows, cols). Block b = (i, j) has its entry (3 i + r, 3 j + c) at
    ``data[base[b] + r * stride[b] + c]``.
    """

    def __init__(self, n_nodes: int, rows: np.ndarray, cols: np.ndarray):
        n = int(n_nodes)
        key = unique(np.asarray(rows, np.int64) * n + np.asarray(cols, np.int64))
        self.n_nodes = n
        self.keys = key
        brow = key // n
        bcol = key % n
        counts = np.bincount(brow, minlength=n).astype(np.int64)
        bptr = np.zeros(n + 1, np.int64)
        np.cumsum(counts, out=bptr[1:])
        self.n_blocks = len(key)
        # scalar CSR
        self.base = (9 * bptr[brow] + 3 * (np.arange(len(key)) - bptr[brow])).astype(np.int64)
        self.stride = (3 * counts[brow]).astype(np.int64)
        indptr = np.zeros(3 * n + 1, np.int64)
        row_nnz = np.repeat(3 * counts, 3)
        np.cumsum(row_nnz, out=indptr[1:])
        indices = np.empty(9 * len(key), np.int64)
        for r in range(3):
            for c in range(3):
                indices[self.base + r * self.stride + c] = 3 * bcol + c
        # scipy keeps int32 index arrays as they are (int64 ones would be copied on every call)
        itype = np.int32 if 9 * len(key) < 2 ** 31 - 1 else np.int64
        self.indptr = indptr.astype(itype)
        self.indices = indices.astype(itype)
        self.nnz = 9 * len(key)

    def block_index(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Block numbers of node pairs (must be in the pattern)."""
        q = np.asarray(rows, np.int64) * self.n_nodes + np.asarray(cols, np.int64)
        b = np.searchsorted(self.keys, q)
        if np.any(b >= len(self.keys)) or np.any(self.keys[np.minimum(b, len(self.keys) - 1)] != q):
            raise KeyError("node pair outside the sparsity pattern")
        return b.astype(np.int64)
