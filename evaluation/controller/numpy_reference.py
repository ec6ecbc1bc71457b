"""NumPy references of the controller, machine-independent.

``dense_weights``, ``matvec_numpy``, ``tanh_numpy``, ``matvec_tanh_numpy``: the
reference's computation in plain NumPy (the gymnasium oracle's controller).
``sgemv_t_numpy`` sums ``W @ x`` in the order of the OpenBLAS kernels the reference ran
on (blas.py), so the oracle gives the reference's bits on any CPU; this machine's own
``W @ x`` does so only where OpenBLAS picks those kernels (``blas_is_the_reference``).
``check_numpy_matches_reference``: does this machine's ``np.tanh`` compute the
reference's bits (the compiled kernels depend on neither)?
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..._jit import njit
from .blas import N_LANES, sgemv_t_table
from .intrinsics import _JIT, F32
from .plan import _check_edges, uses_sequential_sum
from .tanh import tanh_reference

# Memory order of the reference's dense W: C (numpy's ``W @ x`` then runs
# OpenBLAS sgemv_t). Only C order with float64 tanh reproduces the golden
# episodes (tests/test_evaluator.py); the F-order (sgemv_n) emulation was
# removed with the float32 SIMD tanh it had been paired with.
REFERENCE_W_ORDER = "C"


# --------------------------------------------------------------------------
# NumPy references (what the published code computes)
# --------------------------------------------------------------------------


def dense_weights(n_neurons, post, pre, w, order=None) -> np.ndarray:
    """float32 W[post, pre] = w, the reference's dense matrix, in memory order
    ``order`` ("C" or "F"; default ``REFERENCE_W_ORDER``)."""
    n, post, pre = _check_edges(n_neurons, post, pre)
    W = np.zeros((n, n), dtype=np.float32, order=REFERENCE_W_ORDER if order is None else order)
    W[post, pre] = np.asarray(w, dtype=np.float32).ravel()
    return W


def fma_f32_numpy(a, b, c) -> np.ndarray:
    """float32 a * b + c with one rounding, elementwise, in NumPy (which has no fma).

    a * b is exact in float64 (24 + 24 significant bits); the float64 sum is made
    round-to-odd (TwoSum gives its exact error; an inexact sum with an even last bit
    moves one ulp toward the error), and a round-to-odd value with at least two bits more
    than float32 rounds to float32 as the exact value does (Boldo and Melquiond 2008).
    """
    p = np.asarray(a, np.float32).astype(np.float64) * np.asarray(b, np.float32)
    c = np.asarray(c, np.float32).astype(np.float64)
    s = p + c
    t = s - p
    err = (p - (s - t)) + (c - t)
    to_odd = (err != 0) & ((s.view(np.int64) & 1) == 0)
    s = np.where(to_odd, np.nextafter(s, np.copysign(np.inf, err)), s)
    return s.astype(np.float32)


@lru_cache(maxsize=64)
def _sgemv_t_schedule(n: int):
    """(fused[n, 1], columns[T, n, 8], rem_start[n]): columns[t, i, l] is the t-th column
    (ascending) that row i adds into its accumulator lane l, -1 past the lane's last one;
    rem_start[i] the first of row i's C-tail columns."""
    fused, lane, rem_start = sgemv_t_table(n)
    per_lane = [[np.flatnonzero(lane[i, : rem_start[i]] == k) for k in range(N_LANES)]
                for i in range(n)]  # fmt: skip
    steps = max([c.size for row in per_lane for c in row] + [0])
    columns = np.full((steps, n, N_LANES), -1, np.int64)
    for i, row in enumerate(per_lane):
        for k, c in enumerate(row):
            columns[: c.size, i, k] = c
    return fused[:, None], columns, rem_start


def sgemv_t_numpy(W, x) -> np.ndarray:
    """float32 ``W @ x`` in the order of the reference's OpenBLAS sgemv_t (blas.py's row
    recipe: eight accumulator lanes, fma or rounded product, the fixed lane tree, the C
    tail), whatever this machine's BLAS does. W: (N, N) float32 dense (zeros included,
    as BLAS reads them); x: (N,) float32."""
    W = np.asarray(W, dtype=np.float32)
    x = np.asarray(x, dtype=np.float32)
    n = W.shape[0]
    fused, columns, rem_start = _sgemv_t_schedule(n)
    rows = np.arange(n)[:, None]
    acc = np.zeros((n, N_LANES), np.float32)
    for cols in columns:  # the lanes' t-th columns, every row and lane at once
        j = np.maximum(cols, 0)
        a, b = W[rows, j], x[j]
        summed = np.where(fused, fma_f32_numpy(a, b, acc), acc + a * b)
        acc = np.where(cols >= 0, summed, acc)
    L = acc.T
    y = ((L[0] + L[4]) + (L[1] + L[5])) + ((L[2] + L[6]) + (L[3] + L[7]))
    for i in np.flatnonzero(rem_start < n):  # the C tail of sgemv_t_4.c, 1..3 columns
        j = int(rem_start[i])
        a, xs = W[i, j:], x[j:]
        if a.size == 1:
            y[i] = fma_f32_numpy(a[0], xs[0], y[i])
            continue
        t = fma_f32_numpy(a[0], xs[0], a[1] * xs[1])
        if a.size == 3:
            t = fma_f32_numpy(a[2], xs[2], t)
        y[i] = y[i] + t
    return y


def matvec_numpy(W, x, sequential=None) -> np.ndarray:
    """The reference sum: ``W @ x`` as the reference's BLAS computed it with C-ordered W
    (``sgemv_t_numpy``), or the sequential CSR sum.

    sequential=None applies ``uses_sequential_sum`` to W's shape and nonzero count.
    """
    W = np.asarray(W, dtype=np.float32)
    x = np.ascontiguousarray(x, dtype=np.float32)
    n = W.shape[0]
    if sequential is None:
        sequential = uses_sequential_sum(n, int(np.count_nonzero(W)))
    if not sequential:
        return sgemv_t_numpy(W, x)
    y = np.zeros(n, dtype=np.float32)
    for i in range(n):
        s = F32(0.0)
        for j in np.flatnonzero(W[i]):
            s = F32(s + F32(W[i, j] * x[j]))
        y[i] = s
    return y


def tanh_numpy(s) -> np.ndarray:
    """The reference's tanh: float64 tanh of float32 sums, rounded once to float32."""
    return np.tanh(np.asarray(s, dtype=np.float32).astype(np.float64)).astype(np.float32)


def matvec_tanh_numpy(W, x, sequential=None) -> np.ndarray:
    """tanh(W @ x) as the reference computes it (see ``matvec_numpy``, ``tanh_numpy``)."""
    return tanh_numpy(matvec_numpy(W, x, sequential))


# --------------------------------------------------------------------------
# Does this machine's plain NumPy compute what the reference computed?
# --------------------------------------------------------------------------


class NumpyMismatchError(RuntimeError):
    """This machine's NumPy does not reproduce the reference's arithmetic."""


@njit(**_JIT)
def _tanh_reference_array(xs, out):
    for i in range(xs.shape[0]):
        out[i] = tanh_reference(xs[i])


def _probe_products(rng):
    """(W, X) pairs for many N: dense C-ordered W with some zeros, four x each."""
    for n in list(range(1, 21)) + [31, 48, 49, 64, 97, 100, 130, 257, 420]:
        W = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        W[rng.random((n, n)) < 0.3] = 0
        yield W, rng.uniform(-1, 1, (4, n)).astype(np.float32)


@lru_cache(maxsize=1)
def blas_is_the_reference() -> bool:
    """Does this machine's ``W @ x`` (C-ordered float32 W) sum as the reference's BLAS did?

    True where OpenBLAS runs the kernels blas.py models (its SkylakeX core); other cores
    (Haswell, Zen, ...) sum in other orders, which the oracle does not use
    (``matvec_numpy`` is ``sgemv_t_numpy``). Probes many N; cached per process."""
    for W, X in _probe_products(np.random.default_rng(20240611)):
        for x in X:
            if not np.array_equal((W @ x).view(np.uint32), sgemv_t_numpy(W, x).view(np.uint32)):
                return False
    return True


@lru_cache(maxsize=1)
def check_numpy_matches_reference() -> None:
    """Raise ``NumpyMismatchError`` unless this machine's ``np.tanh`` gives the reference's bits.

    The compiled controller does not need this (it carries glibc's tanh itself); the
    plain-NumPy oracle does (its sums are ``sgemv_t_numpy``, machine-independent). Probes
    ``np.tanh`` in float64 rounded to float32 against glibc's tanh, including arguments
    whose tanh lies near a float32 rounding midpoint. Cached: runs once per process.
    """
    rng = np.random.default_rng(20240611)
    xs = np.concatenate(
        [
            rng.normal(0, 1, 100_000).astype(np.float32) * F32(10) ** rng.integers(-8, 2, 100_000),
            _MIDPOINT_PROBES.view(np.float32),
        ]
    ).astype(np.float32)
    want = np.empty_like(xs)
    _tanh_reference_array(xs, want)
    got = tanh_numpy(xs)
    bad = np.flatnonzero(got.view(np.uint32) != want.view(np.uint32))
    if bad.size:
        raise NumpyMismatchError(
            f"np.tanh (float64, rounded to float32) differs from glibc's tanh on {bad.size} "
            f"of {xs.size} probes (first x={xs[bad[0]]!r}): the NumPy oracle would not "
            "reproduce the reference's tanh on this machine"
        )


# float32 arguments whose float64 tanh lies within 64 double ulps of a float32
# rounding midpoint (found by search), and their negatives: where two tanh
# implementations are most likely to round apart.
_MIDPOINT_PROBES = np.array(
    [
        0x39B89BA2,
        0x39B89BA3,
        0x3A27BA3B,
        0x3A5E773A,
        0x3C4E34B0,
        0x3C96AE2E,
        0x3DA99442,
        0x3DC95DB7,
        0x3F172BE6,
        0x3F20B67F,
    ],
    dtype=np.uint32,
)
_MIDPOINT_PROBES = np.concatenate([_MIDPOINT_PROBES, _MIDPOINT_PROBES | np.uint32(0x80000000)])
