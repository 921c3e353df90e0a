"""Exact top-K cosine search over a dataset's features (ReMoBot.md step 1).

The reference values are the float64 cosine distances
``1 - <p, s> / (|p| |s|)`` computed row by row from the float32 features; ties
go to the lower row index. Searching N rows in float64 every decision is slow
for large N, so :class:`CosineIndex`

1. screens all rows with one float32 matrix-vector product on pre-normalised
   rows, whose error is at most ``margin`` (a bound from the float32 rounding
   analysis of a length-D dot product of unit vectors);
2. keeps every row whose screened distance is within ``2 * margin`` of the
   K-th smallest screened distance -- a superset of the true top K, ties
   included;
3. recomputes those few rows in float64 and sorts them by (distance, row).

The float64 values depend only on each row's own numbers (an elementwise
product summed along the row), so duplicate rows get bit-equal distances and
tie exactly.
"""

from __future__ import annotations

import numpy as np

_U32 = 2.0**-24  # unit roundoff of float32
_CHUNK = 8192  # rows per chunk when preparing large datasets (bounds the float64 temporaries)


def row_norms(rows: np.ndarray) -> np.ndarray:
    """(N, D) -> (N,) float64 Euclidean norms, each computed from its own row only."""
    out = np.empty(rows.shape[0], dtype=np.float64)
    for lo in range(0, rows.shape[0], _CHUNK):
        block = rows[lo : lo + _CHUNK].astype(np.float64)
        out[lo : lo + _CHUNK] = np.sqrt((block * block).sum(axis=1))
    return out


class CosineIndex:
    """Exact top-K cosine-distance search.

    Args:
        features: (N, D) float32 dataset rows, none all-zero (the dataset checks).
    """

    def __init__(self, features: np.ndarray) -> None:
        self._features = features
        self._norms = row_norms(features)
        unit = np.empty(features.shape, dtype=np.float32)
        for lo in range(0, features.shape[0], _CHUNK):
            block = features[lo : lo + _CHUNK].astype(np.float64)
            unit[lo : lo + _CHUNK] = block / self._norms[lo : lo + _CHUNK, None]
        self._unit = unit
        dim = features.shape[1]
        # |float32 screen - exact| <= gamma_D (dot) + 2u (rounding both unit vectors),
        # gamma_D = D u / (1 - D u); doubled for safety.
        self.margin = 2.0 * ((dim + 3) * _U32 / (1.0 - dim * _U32))

    @property
    def num_rows(self) -> int:
        return int(self._features.shape[0])

    def distances(self, rows: np.ndarray, query: np.ndarray, query_norm: float) -> np.ndarray:
        """Exact float64 cosine distances of ``rows`` (M,) int to ``query`` (D,) float64."""
        block = self._features[rows].astype(np.float64)
        dots = (block * query).sum(axis=1)
        return 1.0 - dots / (self._norms[rows] * query_norm)

    def topk(self, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` rows nearest to ``query`` in cosine distance, ties by lower row.

        Args:
            query: (D,) float32 or float64, finite, not all-zero.
            k: number of rows wanted (all rows when the dataset has fewer).

        Returns:
            ``(rows, dist)``: (K,) int64 rows in order and (K,) float64 distances.
        """
        q64 = np.asarray(query, dtype=np.float64)
        qnorm = float(np.sqrt((q64 * q64).sum()))
        n = self.num_rows
        if n <= k:
            cand = np.arange(n)
        else:
            screened = self._unit @ (q64 / qnorm).astype(np.float32)  # cosine similarity
            kth = np.partition(screened, n - k)[n - k]  # K-th largest similarity
            cand = np.flatnonzero(screened >= kth - 2.0 * self.margin)
        dist = self.distances(cand, q64, qnorm)
        order = np.lexsort((cand, dist))[:k]
        return cand[order].astype(np.int64), dist[order]
