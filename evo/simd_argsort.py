"""Pure-Python emulation of numpy's x86-simd-sort ``argsort`` for float64.

Why this exists
---------------
The published GA ranked its population with ``numpy.argsort(f)[::-1]`` on a
float64 array of fitnesses (default ``kind``).  On x86-64, numpy >= 1.26
dispatches that call to Intel's x86-simd-sort, whose sorting network puts
*equal* fitnesses in an order that is neither stable nor the order numpy's
generic introsort gives.  Ties are common (many individuals share a fitness),
so the published ranking depends on that order.  Platforms without the
dispatch (ARM, or a numpy built without it) get different rankings.  This
module gives the same order as the x86-simd-sort path on every platform.

What it follows
---------------
The logic of ``src/xss-common-argsort.h`` and ``src/xss-network-keyvaluesort.hpp``
in intel/x86-simd-sort, the copy numpy 2.x vendors under
``numpy/_core/src/npysort/x86-simd-sort`` (``x86simdsortStatic::argsort(arr,
arg, size, hasnan=true)``).  It was checked against numpy 2.4.6 on an
AVX-512 (X86_V4) machine, and against the same numpy forced onto the AVX2
(X86_V3) path:

* Arrays containing NaN go to ``std_argsort_withnan``, which is libstdc++'s
  ``std::sort`` (introsort) with NaNs last.  :func:`_std_sort` reproduces that
  introsort step by step.
* Arrays already sorted (non-decreasing) return the identity
  (the ``std::is_sorted`` early exit).
* Up to 256 elements: ``argsort_n<vtype, argtype, 256>``, one bitonic
  key/index network over registers.  The last registers are filled with
  key ``+inf`` and index ``UINT64_MAX`` (the masked loads).  Every
  ``cmp_merge``/``COEX`` keeps a lane's own index when the two keys compare
  equal, so each comparator swaps only when the lower position holds the
  strictly larger key.  Written out over positions, the AVX-512 (8-lane) and
  the AVX2 (4-lane) register code are the same comparator network, so both
  give the same order here.
* Above 256 elements: the quicksort ``argsort_`` with ``get_pivot_64bit``,
  ``argpartition_unrolled<.., 4>`` and the ``std_argsort`` fallback once
  ``2*log2(n)`` levels are used up.  Here the two instruction sets really
  differ: the pivot samples (8 vs 4), the partition block (32 vs 16 elements)
  and the store order (AVX-512 ``compressstore`` vs the AVX2
  ``double_compressstore`` permutation).  Pick one with ``isa``.

The network works on whole numpy arrays and takes well under 1 ms at n=50.
The quicksort path and the NaN path run pure Python loops, so they are slow
for very large arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np

__all__ = ["NETWORK_MAX", "simd_argsort"]

#: Largest length that x86-simd-sort sorts with the network alone.
NETWORK_MAX = 256

#: Lanes of 64-bit values per register, by instruction set.
_LANES = {"avx512": 8, "avx2": 4}

#: ``argpartition_unrolled<vtype, argtype, 4>``: registers handled per step.
_UNROLL = 4

#: libstdc++ ``_S_threshold``: introsort leaves ranges this short to the
#: final insertion sort.
_STD_THRESHOLD = 16

#: What the padding lanes' index (``UINT64_MAX``) reads as in numpy's intp.
_PAD_INDEX = -1

Less = Callable[[int, int], bool]


def simd_argsort(values: np.ndarray, *, isa: str = "avx512") -> np.ndarray:
    """Return ``numpy.argsort(values)`` as numpy's x86-simd-sort path computes it.

    ``values`` must be 1-D and convertible to float64.  ``isa`` picks the
    register width, ``"avx512"`` (numpy on an X86_V4 CPU) or ``"avx2"``
    (X86_V3).  Up to ``NETWORK_MAX`` elements, and for any array containing
    NaN, both give the same order.  Above that they can differ.  Returns an
    int64 index array.
    """
    if isa not in _LANES:
        raise ValueError(f"isa must be one of {sorted(_LANES)}, got {isa!r}")
    keys = np.asarray(values)
    if keys.ndim != 1:
        raise ValueError(f"simd_argsort needs a 1-D array, got shape {keys.shape}")
    keys = keys.astype(np.float64, copy=False)
    n = keys.size
    if n <= 1:
        return np.arange(n, dtype=np.int64)
    if np.isnan(keys).any():
        return _argsort_with_nan(keys)
    # The early exit x86-simd-sort takes for already sorted input.
    if not (keys[1:] < keys[:-1]).any():
        return np.arange(n, dtype=np.int64)
    if n <= NETWORK_MAX:
        return _network_argsort(keys, np.arange(n, dtype=np.int64))
    return _quicksort_argsort(keys, _LANES[isa])


# --------------------------------------------------------------------------
# The bitonic network (argsort_n), n <= 256
# --------------------------------------------------------------------------


def _network_size(n: int) -> int:
    """Number of positions (real plus padding) ``argsort_n_vec`` sorts for ``n``.

    ``argsort_n_vec`` halves ``numVecs`` while ``2*N <= numVecs*lanes``,
    which leaves the next power of two >= n, but never less than one
    register.  The 8 lanes of AVX-512 are used for both instruction sets:
    the extra padding of +inf only meets comparators that never swap it, so
    AVX2's 4-lane minimum gives the same result.
    """
    return max(_LANES["avx512"], 1 << (n - 1).bit_length())


@cache
def _network_stages(size: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Comparator stages ``(lo, hi)`` of the x86-simd-sort network over ``size``.

    Each stage pairs position ``p`` with ``p ^ m``.  For a bitonic block of
    ``g`` positions the masks are ``g-1`` (``bitonic_merge_n_vec`` compares
    a register with the *reversed* partner register, and the in-register sort
    uses ``reverse``/``NETWORK_64BIT_1``), then ``g/4, g/8, ..., 1``
    (``bitonic_clean_n_vec`` across registers, then ``bitonic_merge_reg_8lanes``
    or ``bitonic_merge_ymm_64bit`` inside them).  The in-register sorts
    (``sort_reg_8lanes``, ``sort_ymm_64bit``) are the same pattern for
    g = 2, 4, 8, so one loop over g = 2, 4, ..., size covers the whole network.
    In every ``cmp_merge`` mask the higher lane of a pair takes the max, so
    ``lo`` is always the smaller position.
    """
    positions = np.arange(size, dtype=np.int64)
    stages = []
    block = 2
    while block <= size:
        masks = [block - 1]
        step = block // 4
        while step >= 1:
            masks.append(step)
            step //= 2
        for mask in masks:
            # p is the lower partner of p ^ mask when mask's top bit is clear in p.
            top_bit = 1 << (mask.bit_length() - 1)
            lo = positions[(positions & top_bit) == 0]
            stages.append((lo, lo ^ mask))
        block *= 2
    return tuple(stages)


def _network_argsort(keys: np.ndarray, arg: np.ndarray) -> np.ndarray:
    """Sort the indices ``arg`` by ``keys[arg]`` with the x86-simd-sort network.

    The register lanes past ``len(arg)`` hold key +inf and the padding index.
    The masked store writes back only the first ``len(arg)`` lanes.
    """
    n = arg.size
    size = _network_size(n)
    lane_keys = np.full(size, np.inf)
    lane_keys[:n] = keys[arg]
    lane_idx = np.full(size, _PAD_INDEX, dtype=np.int64)
    lane_idx[:n] = arg
    for lo, hi in _network_stages(size):
        key_lo = lane_keys[lo]
        key_hi = lane_keys[hi]
        # COEX / cmp_merge keep the own index when the keys compare equal:
        # only a strictly larger key in the lower position moves.
        swap = key_lo > key_hi
        if swap.any():
            lo_s, hi_s = lo[swap], hi[swap]
            lane_keys[lo_s], lane_keys[hi_s] = key_hi[swap], key_lo[swap]
            idx_lo = lane_idx[lo_s]
            lane_idx[lo_s] = lane_idx[hi_s]
            lane_idx[hi_s] = idx_lo
    return lane_idx[:n]


# --------------------------------------------------------------------------
# The quicksort (argsort_), n > 256
# --------------------------------------------------------------------------


def _quicksort_argsort(keys: np.ndarray, lanes: int) -> np.ndarray:
    """``argsort_`` from the top: quicksort down to ranges of <= 256 elements."""
    n = keys.size
    key_list = keys.tolist()
    arg = list(range(n))
    max_iters = 2 * int(math.log2(n))
    _argsort_range(keys, key_list, arg, 0, n - 1, max_iters, lanes)
    return np.asarray(arg, dtype=np.int64)


def _argsort_range(
    keys: np.ndarray,
    key_list: list[float],
    arg: list[int],
    left: int,
    right: int,
    max_iters: int,
    lanes: int,
) -> None:
    """``argsort_(arr, arg, left, right, max_iters)``: ``right`` is inclusive."""
    if max_iters <= 0:
        # Quicksort is not making progress: libstdc++ std::sort on the range.
        _std_sort(arg, left, right + 1, lambda a, b: key_list[a] < key_list[b])
        return
    if right + 1 - left <= NETWORK_MAX:
        sub = np.asarray(arg[left : right + 1], dtype=np.int64)
        arg[left : right + 1] = _network_argsort(keys, sub).tolist()
        return
    pivot = _get_pivot(key_list, arg, left, right, lanes)
    pivot_index, smallest, biggest = _partition_unrolled(
        key_list, arg, left, right + 1, pivot, lanes
    )
    # No recursion into a side that holds only the pivot value.
    if pivot != smallest:
        _argsort_range(keys, key_list, arg, left, pivot_index - 1, max_iters - 1, lanes)
    if pivot != biggest:
        _argsort_range(keys, key_list, arg, pivot_index, right, max_iters - 1, lanes)


def _get_pivot(key_list: list[float], arg: list[int], left: int, right: int, lanes: int) -> float:
    """``get_pivot_64bit``: lane ``lanes/2`` of one sorted register of samples.

    Only the value is used, so the sample network's tie order does not matter.
    """
    size = (right - left) // lanes
    samples = sorted(key_list[arg[left + k * size]] for k in range(1, lanes + 1))
    return samples[lanes // 2]


def _partition_unrolled(
    key_list: list[float],
    arg: list[int],
    left: int,
    right: int,
    pivot: float,
    lanes: int,
) -> tuple[int, float, float]:
    """``argpartition_unrolled<vtype, argtype, 4>`` over ``arg[left:right]``.

    Returns the first index of the ``>= pivot`` side and the smallest and
    largest key of the range.  x86-simd-sort tracks those with min/max
    registers, and only their values matter.  For the ranges it is called on
    (> 256 elements) the non-unrolled ``argpartition`` is never reached, on
    either instruction set.
    """
    values = [key_list[a] for a in arg[left:right]]
    smallest, biggest = min(values), max(values)
    block = _UNROLL * lanes
    partition_vec = _partition_vec_avx512 if lanes == 8 else _partition_vec_avx2

    # Scalar prelude: shorten the range to a multiple of the block.
    for _ in range((right - left) % block):
        if not key_list[arg[left]] < pivot:
            right -= 1
            arg[left], arg[right] = arg[right], arg[left]
        else:
            left += 1
    if left == right:
        return left, smallest, biggest

    # The first and last blocks are held in registers and partitioned last,
    # which frees room to store into on both sides.
    first_regs = [arg[left + lanes * i : left + lanes * (i + 1)] for i in range(_UNROLL)]
    last_regs = [
        arg[right - lanes * (_UNROLL - i) : right - lanes * (_UNROLL - i - 1)]
        for i in range(_UNROLL)
    ]
    r_store = right - lanes
    l_store = left
    left += block
    right -= block

    def store(regs: list[list[int]]) -> None:
        nonlocal l_store, r_store
        for reg in regs:
            reg_keys = [key_list[a] for a in reg]
            n_ge = partition_vec(arg, l_store, r_store + lanes, reg, reg_keys, pivot)
            l_store += lanes - n_ge
            r_store -= n_ge

    while right - left != 0:
        # Load from the side with less free space left, so stores never
        # overwrite elements that have not been read yet.
        if (r_store + lanes) - right < left - l_store:
            right -= block
            start = right
        else:
            start = left
            left += block
        store([arg[start + lanes * i : start + lanes * (i + 1)] for i in range(_UNROLL)])
    store(first_regs)
    store(last_regs)
    return l_store, smallest, biggest


def _partition_vec_avx512(
    arg: list[int],
    left: int,
    right: int,
    reg: list[int],
    reg_keys: list[float],
    pivot: float,
) -> int:
    """``partition_vec_avx512``: two ``mask_compressstoreu``, lane order kept.

    Lanes ``< pivot`` go to ``arg[left:]``, lanes ``>= pivot`` end at ``right``.
    """
    low = [a for a, k in zip(reg, reg_keys, strict=True) if not k >= pivot]
    high = [a for a, k in zip(reg, reg_keys, strict=True) if k >= pivot]
    arg[left : left + len(low)] = low
    arg[right - len(high) : right] = high
    return len(high)


def _partition_vec_avx2(
    arg: list[int],
    left: int,
    right: int,
    reg: list[int],
    reg_keys: list[float],
    pivot: float,
) -> int:
    """``partition_vec_avx2`` -> ``avx2_double_compressstore64``.

    The compress-store lookup table puts the lanes ``< pivot`` first, in lane
    order, and the lanes ``>= pivot`` last, in reverse lane order.  The whole
    register is then stored at ``arg[left:]`` and again ending at ``right``,
    left store first.
    """
    low = [a for a, k in zip(reg, reg_keys, strict=True) if not k >= pivot]
    high = [a for a, k in zip(reg, reg_keys, strict=True) if k >= pivot]
    permuted = low + high[::-1]
    arg[left : left + len(permuted)] = permuted
    arg[right - len(permuted) : right] = permuted
    return len(high)


# --------------------------------------------------------------------------
# libstdc++ std::sort (std_argsort, std_argsort_withnan)
# --------------------------------------------------------------------------


def _argsort_with_nan(keys: np.ndarray) -> np.ndarray:
    """``std_argsort_withnan`` on the whole array: std::sort with NaNs last."""
    key_list = keys.tolist()
    is_nan = np.isnan(keys).tolist()

    def less(a: int, b: int) -> bool:
        # The x86-simd-sort comparator: NaN is never less, and every number
        # is less than NaN.
        if not is_nan[a] and not is_nan[b]:
            return key_list[a] < key_list[b]
        return not is_nan[a]

    arg = list(range(keys.size))
    _std_sort(arg, 0, keys.size, less)
    return np.asarray(arg, dtype=np.int64)


def _std_sort(arg: list[int], first: int, last: int, less: Less) -> None:
    """libstdc++ ``std::sort(arg + first, arg + last, less)``, step by step.

    Its order of equal elements is a property of the algorithm, so the
    introsort, heapsort fallback and final insertion sort are reproduced as
    written in ``bits/stl_algo.h`` / ``bits/stl_heap.h``.
    """
    n = last - first
    if n < 2:
        return
    _introsort_loop(arg, first, last, 2 * (n.bit_length() - 1), less)
    _final_insertion_sort(arg, first, last, less)


def _introsort_loop(arg: list[int], first: int, last: int, depth: int, less: Less) -> None:
    while last - first > _STD_THRESHOLD:
        if depth == 0:
            _heap_sort(arg, first, last, less)
            return
        depth -= 1
        cut = _unguarded_partition_pivot(arg, first, last, less)
        _introsort_loop(arg, cut, last, depth, less)
        last = cut


def _unguarded_partition_pivot(arg: list[int], first: int, last: int, less: Less) -> int:
    mid = first + (last - first) // 2
    _move_median_to_first(arg, first, first + 1, mid, last - 1, less)
    return _unguarded_partition(arg, first + 1, last, first, less)


def _move_median_to_first(arg: list[int], result: int, a: int, b: int, c: int, less: Less) -> None:
    if less(arg[a], arg[b]):
        if less(arg[b], arg[c]):
            median = b
        elif less(arg[a], arg[c]):
            median = c
        else:
            median = a
    elif less(arg[a], arg[c]):
        median = a
    elif less(arg[b], arg[c]):
        median = c
    else:
        median = b
    arg[result], arg[median] = arg[median], arg[result]


def _unguarded_partition(arg: list[int], first: int, last: int, pivot: int, less: Less) -> int:
    while True:
        while less(arg[first], arg[pivot]):
            first += 1
        last -= 1
        while less(arg[pivot], arg[last]):
            last -= 1
        if not first < last:
            return first
        arg[first], arg[last] = arg[last], arg[first]
        first += 1


def _final_insertion_sort(arg: list[int], first: int, last: int, less: Less) -> None:
    if last - first > _STD_THRESHOLD:
        _insertion_sort(arg, first, first + _STD_THRESHOLD, less)
        for i in range(first + _STD_THRESHOLD, last):
            _unguarded_linear_insert(arg, i, less)
    else:
        _insertion_sort(arg, first, last, less)


def _insertion_sort(arg: list[int], first: int, last: int, less: Less) -> None:
    for i in range(first + 1, last):
        value = arg[i]
        if less(value, arg[first]):
            arg[first + 1 : i + 1] = arg[first:i]
            arg[first] = value
        else:
            _unguarded_linear_insert(arg, i, less)


def _unguarded_linear_insert(arg: list[int], last: int, less: Less) -> None:
    value = arg[last]
    prev = last - 1
    while less(value, arg[prev]):
        arg[last] = arg[prev]
        last = prev
        prev -= 1
    arg[last] = value


def _heap_sort(arg: list[int], first: int, last: int, less: Less) -> None:
    """``std::__partial_sort(first, last, last)``: make_heap, then sort_heap."""
    length = last - first
    if length >= 2:
        parent = (length - 2) // 2
        while True:
            _adjust_heap(arg, first, parent, length, arg[first + parent], less)
            if parent == 0:
                break
            parent -= 1
    while last - first > 1:
        last -= 1
        value = arg[last]
        arg[last] = arg[first]
        _adjust_heap(arg, first, 0, last - first, value, less)


def _adjust_heap(
    arg: list[int], first: int, hole: int, length: int, value: int, less: Less
) -> None:
    top = hole
    child = hole
    while child < (length - 1) // 2:
        child = 2 * (child + 1)
        if less(arg[first + child], arg[first + child - 1]):
            child -= 1
        arg[first + hole] = arg[first + child]
        hole = child
    if length % 2 == 0 and child == (length - 2) // 2:
        child = 2 * (child + 1)
        arg[first + hole] = arg[first + child - 1]
        hole = child - 1
    # __push_heap
    parent = (hole - 1) // 2
    while hole > top and less(arg[first + parent], value):
        arg[first + hole] = arg[first + parent]
        hole = parent
        parent = (hole - 1) // 2
    arg[first + hole] = value
