"""NumPy references of the controller, and a check that this machine's NumPy matches.

``dense_weights``, ``matvec_numpy``, ``tanh_numpy``, ``matvec_tanh_numpy``: the
reference's computation in plain NumPy (the gymnasium oracle's controller).
``check_numpy_matches_reference``: does this machine's NumPy/OpenBLAS compute the
reference's bits (the compiled kernels do not depend on it)?
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from .intrinsics import _JIT, F32
from .plan import _check_edges, matvec_f32_raw, prepare_matvec, uses_sequential_sum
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


def matvec_numpy(W, x, sequential=None) -> np.ndarray:
    """The reference sum: ``W @ x`` (float32 BLAS) or the sequential CSR sum.

    The BLAS product depends on W's memory order (C: sgemv_t, the reference's;
    F: sgemv_n), which is kept as given. sequential=None applies
    ``uses_sequential_sum`` to W's shape and nonzero count.
    """
    W = np.asarray(W, dtype=np.float32)
    x = np.ascontiguousarray(x, dtype=np.float32)
    n = W.shape[0]
    if sequential is None:
        sequential = uses_sequential_sum(n, int(np.count_nonzero(W)))
    if not sequential:
        return W @ x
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
    """This machine's NumPy/OpenBLAS does not reproduce the reference's arithmetic."""


@njit(**_JIT)
def _tanh_reference_array(xs, out):
    for i in range(xs.shape[0]):
        out[i] = tanh_reference(xs[i])


@njit(**_JIT)
def _product_rows(code, work, w, X, Y):
    for r in range(X.shape[0]):
        matvec_f32_raw(code, work, w, X[r], Y[r])


@lru_cache(maxsize=1)
def check_numpy_matches_reference() -> None:
    """Raise ``NumpyMismatchError`` unless this machine's NumPy computes the reference's bits.

    The compiled controller does not need this (it emulates the reference's
    order itself); the plain-NumPy oracle does. Probes: ``W @ x`` with
    C-ordered W against the sgemv_t emulation for many N (the order OpenBLAS's
    SkylakeX kernels use; other CPUs' kernels sum in other orders), and
    ``np.tanh`` in float64 rounded to float32 against glibc's tanh, including
    arguments whose tanh lies near a float32 rounding midpoint. Cached: runs
    once per process.
    """
    rng = np.random.default_rng(20240611)
    for n in list(range(1, 21)) + [31, 48, 49, 64, 97, 100, 130, 257, 420]:
        W = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        W[rng.random((n, n)) < 0.3] = 0
        X = rng.uniform(-1, 1, (4, n)).astype(np.float32)
        post, pre = np.nonzero(W)
        plan = prepare_matvec(n, post, pre, dense_order=True)
        Y = np.empty_like(X)
        _product_rows(plan.code, plan.work, W[post, pre][plan.edge_order], X, Y)
        ref = np.stack([np.ascontiguousarray(W) @ x for x in X])
        if not np.array_equal(Y.view(np.uint32), ref.view(np.uint32)):
            raise NumpyMismatchError(
                f"numpy's W @ x (C-ordered float32 W, N={n}) differs from the sgemv_t order "
                "the reference used (OpenBLAS SkylakeX kernels): the NumPy oracle would not "
                "reproduce the reference's episodes on this machine"
            )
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
