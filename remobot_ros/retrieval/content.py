"""Content numbers: equal feature rows get equal numbers, different rows different ones.

The trajectory filter compares distributions of states; a prefix that repeats
a state (a robot standing still renders the same frame twice) is the same
distribution as the one without the repeat. The policy numbers every row by
its content so it can merge repeats and order points canonically.

Rows are hashed with a random linear hash of their float32 bit patterns
(-0.0 counted as 0.0), then every hash group is checked element by element,
so a hash collision can never merge different rows.
"""

from __future__ import annotations

import numpy as np

_CHUNK = 8192


def _multipliers(dim: int) -> np.ndarray:
    """(dim,) odd uint64 multipliers of the hash (fixed seed: reproducible numbers)."""
    return np.random.default_rng(0x5EED).integers(1, 2**62, size=dim, dtype=np.uint64) | 1


def content_numbers(features: np.ndarray) -> np.ndarray:
    """(N, D) float32 -> (N,) int64 numbers, equal exactly for equal rows.

    Numbers are 0..U-1 for U distinct rows, in an order fixed by the data.
    """
    n, dim = features.shape
    mult = _multipliers(dim)
    hashes = np.empty(n, dtype=np.uint64)
    for lo in range(0, n, _CHUNK):
        bits = (features[lo : lo + _CHUNK] + np.float32(0)).view(np.uint32).astype(np.uint64)
        hashes[lo : lo + _CHUNK] = (bits * mult).sum(axis=1)  # wraps modulo 2**64
    _, first, numbers = np.unique(hashes, return_index=True, return_inverse=True)
    numbers = numbers.astype(np.int64).ravel()
    # every row must equal the first row of its hash group; split any that does not
    leader = first[numbers]
    shared = np.flatnonzero(leader != np.arange(n))
    if shared.size:
        same = (features[shared] + np.float32(0) == features[leader[shared]] + np.float32(0)).all(1)
        next_number = int(numbers.max()) + 1
        seen: dict[bytes, int] = {}
        for r in shared[~same].tolist():
            key = (features[r] + np.float32(0)).tobytes()
            if key not in seen:
                seen[key] = next_number
                next_number += 1
            numbers[r] = seen[key]
    return numbers
