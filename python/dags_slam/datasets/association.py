"""Timestamp association of two streams, exactly as the TUM RGB-D benchmark's ``associate.py``.

All pairs ``(a, b)`` with ``|a - (b + offset)| < max_difference`` (strict) are candidates; they are
taken greedily in order of increasing time difference (ties broken by ``a`` then ``b``, as Python
sorts the tuples ``(diff, a, b)``), each stamp being used at most once. The result is one-to-one
and sorted by the first stream's stamps. Candidates are found with a sorted search instead of the
script's all-pairs loop, which gives the same set.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np


def associate(
    first_stamps: np.ndarray,
    second_stamps: np.ndarray,
    max_difference: float = 0.02,
    offset: float = 0.0,
) -> Tuple[np.ndarray, np.ndarray]:
    """One-to-one greedy association (TUM ``associate.py``).

    Returns index arrays ``(i, j)`` into ``first_stamps`` / ``second_stamps`` with
    ``|first[i] - (second[j] + offset)| < max_difference``, sorted by ``first[i]``. Stamps within
    each stream are expected to be unique (TUM's dictionaries make them so).
    """
    first = np.asarray(first_stamps, dtype=np.float64).ravel()
    second = np.asarray(second_stamps, dtype=np.float64).ravel() + offset
    if first.size == 0 or second.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    order = np.argsort(second, kind="stable")
    second_sorted = second[order]
    lo = np.searchsorted(second_sorted, first - max_difference, side="left")
    hi = np.searchsorted(second_sorted, first + max_difference, side="right")
    counts = hi - lo
    cand_first = np.repeat(np.arange(first.size), counts)
    starts = np.repeat(lo - np.cumsum(counts) + counts, counts)
    cand_second_sorted = np.arange(cand_first.size) + starts
    cand_second = order[cand_second_sorted]
    diff = np.abs(first[cand_first] - second[cand_second])
    keep = diff < max_difference
    cand_first, cand_second, diff = cand_first[keep], cand_second[keep], diff[keep]
    # Python sorts (diff, a, b) tuples: by difference, then first stamp, then second stamp.
    ranking = np.lexsort((second[cand_second], first[cand_first], diff))
    used_first = np.zeros(first.size, dtype=bool)
    used_second = np.zeros(second.size, dtype=bool)
    pairs_first = []
    pairs_second = []
    for k in ranking:
        i = cand_first[k]
        j = cand_second[k]
        if not used_first[i] and not used_second[j]:
            used_first[i] = True
            used_second[j] = True
            pairs_first.append(i)
            pairs_second.append(j)
    i_arr = np.asarray(pairs_first, dtype=np.intp)
    j_arr = np.asarray(pairs_second, dtype=np.intp)
    by_time = np.argsort(first[i_arr], kind="stable")
    return i_arr[by_time], j_arr[by_time]


def nearest_within(
    query_stamps: np.ndarray, reference_stamps: np.ndarray, max_difference: float = 0.02
) -> np.ndarray:
    """For each query stamp, the index of the nearest reference stamp, or -1 when the nearest is
    ``max_difference`` or more away (not one-to-one; used for 100 Hz ground truth vs 30 Hz
    frames)."""
    query = np.asarray(query_stamps, dtype=np.float64).ravel()
    ref = np.asarray(reference_stamps, dtype=np.float64).ravel()
    if ref.size == 0:
        return np.full(query.size, -1, dtype=np.intp)
    order = np.argsort(ref, kind="stable")
    ref_sorted = ref[order]
    right = np.clip(np.searchsorted(ref_sorted, query), 0, ref.size - 1)
    left = np.clip(right - 1, 0, ref.size - 1)
    pick = np.where(
        np.abs(ref_sorted[left] - query) <= np.abs(ref_sorted[right] - query), left, right
    )
    result = order[pick]
    result[np.abs(ref[result] - query) >= max_difference] = -1
    return result.astype(np.intp)
