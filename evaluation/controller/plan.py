"""The one-vector form: ``MatvecPlan``, ``prepare_matvec`` and its kernels.

``prepare_matvec`` (Python, once per network) flattens the product ``W @ x`` in the
reference's order (blas.py's sgemv_t recipe, or the sequential CSR sum) into one uint32
program; ``matvec_f32_raw`` / ``matvec_tanh_raw`` (njit) run it on one state vector.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import njit
from .blas import MAX_DENSE_N, N_LANES, sgemv_t_table
from .intrinsics import _JIT, F32, fma_f32
from .tanh import tanh_inplace

# --------------------------------------------------------------------------
# Plans (one state vector)
# --------------------------------------------------------------------------
#
# The kernel reads one flat uint32 "code" array (plus a float32 scratch array)
# instead of a tuple of arrays: numba increfs/decrefs every array it pulls out
# of a tuple, which cost more than the whole product for small networks.
#
# code layout:
#   [0:8]          header: mode, N, E, e_fused, e_main, n_extra, 0, 0
#   [8 : 8+2E]     per plan edge k: (slot_k, pre_k); slot_k is the accumulator
#                  of the edge: lane * N + post (sgemv_t), the output row post
#                  (sequential)
#   [8+2E : ...]   sgemv_t: n_extra tail rows of 6 words (row, first column,
#                  present-mask, edge of column 0, 1, 2 -- 0 where absent)

MODE_SGEMV_T = 0
MODE_SEQUENTIAL = 1
_HEADER = 8
_H_MODE, _H_N, _H_E, _H_E_FUSED, _H_E_MAIN, _H_N_EXTRA = range(6)
_TAIL_WIDTH = 6


class MatvecPlan(NamedTuple):
    """One network's product plan; kernels take ``code`` and ``work``, the rest is for callers.

    n_neurons, n_edges: sizes. sequential: True = CSR sum, False = sgemv_t order.
    meta: int64[8], the header of ``code``: mode, N, E, e_fused, e_main, n_extra.
    edge_order: int64[E], plan edge k is the caller's edge edge_order[k], so
        ``w_plan = w_caller[edge_order]``.
    post, pre: int32[E] endpoints in plan order.
    code: uint32 program read by ``matvec_f32`` / ``matvec_tanh``.
    work: float32 scratch, overwritten by every call (one plan per thread).
    """

    n_neurons: int
    n_edges: int
    sequential: bool
    meta: np.ndarray
    edge_order: np.ndarray
    post: np.ndarray
    pre: np.ndarray
    code: np.ndarray
    work: np.ndarray

    # (No str field: numba types a str in a tuple argument slowly, ~300 us a call.)
    @property
    def order(self) -> str:
        return "sequential" if self.sequential else "C"


def uses_sequential_sum(n_neurons: int, n_edges: int) -> bool:
    """The reference's choice: sequential CSR sum iff N >= 256 and E < 16 N, else dense BLAS."""
    return n_neurons >= 256 and n_edges < 16 * n_neurons


def _check_edges(n_neurons, post, pre):
    n = int(n_neurons)
    post = np.asarray(post).astype(np.int64, copy=False).ravel()
    pre = np.asarray(pre).astype(np.int64, copy=False).ravel()
    if n < 1:
        raise ValueError(f"n_neurons must be >= 1, got {n}")
    if post.shape != pre.shape:
        raise ValueError(f"post and pre differ in length: {post.size} vs {pre.size}")
    if post.size and (post.min() < 0 or pre.min() < 0 or post.max() >= n or pre.max() >= n):
        raise ValueError(f"edge endpoint outside 0..{n - 1}")
    keys = np.sort(post * n + pre)
    if np.any(keys[1:] == keys[:-1]):
        raise ValueError("duplicate (post, pre) edge: a dense W cannot hold two weights")
    return n, post, pre


def _sgemv_t_plan(n, post, pre):
    """(order, slots, e_fused, e_main, n_extra, extra words) for a C-ordered W."""
    fused_row, lane_tab, rem_start = sgemv_t_table(n)
    lane = lane_tab[post, pre].astype(np.int64)
    # Kernel groups: 0 = fma lanes, 1 = mul+add lanes, 2 = C tail columns;
    # within a group by row, then ascending column (the kernels' order).
    kind = np.where(lane < 0, 2, np.where(fused_row[post], 0, 1))
    order = np.argsort((kind * n + post) * n + pre)
    post_o, pre_o, kind_o = post[order], pre[order], kind[order]
    slot = np.where(kind_o < 2, lane[order] * n + post_o, 0)
    e_fused = int(np.count_nonzero(kind_o == 0))
    e_main = e_fused + int(np.count_nonzero(kind_o == 1))
    t = np.arange(e_main, post.size)  # tail edges, grouped by row
    rows = np.unique(post_o[t])
    tail = np.zeros((rows.size, _TAIL_WIDTH), np.int64)
    tail[:, 0] = rows
    tail[:, 1] = rem_start[rows]
    r = np.searchsorted(rows, post_o[t])
    c = pre_o[t] - rem_start[post_o[t]]  # 0..2
    np.bitwise_or.at(tail[:, 2], r, 1 << c)
    tail[r, 3 + c] = t
    return order, slot, e_fused, e_main, rows.size, tail.ravel()


def prepare_matvec(n_neurons, post, pre, dense_order=None) -> MatvecPlan:
    """Plan for ``W @ x`` over the edges pre[k] -> post[k] (any order, no duplicates).

    dense_order: None = the reference's rule (``uses_sequential_sum``);
    True = always the BLAS (sgemv_t, C-ordered W) order; False = always the
    sequential sum.
    """
    n, post, pre = _check_edges(n_neurons, post, pre)
    e = post.size
    sequential = uses_sequential_sum(n, e) if dense_order is None else not dense_order
    if sequential:
        # Row by row in ascending presynaptic index (scipy CSR order); the
        # kernel scatters into out[post], which keeps that order per row.
        mode, order = MODE_SEQUENTIAL, np.argsort(post * n + pre)
        slot, e_fused, e_main, n_extra, extra = post[order], 0, e, 0, np.zeros(0, np.int64)
        n_acc = 0
    else:
        if n > MAX_DENSE_N:
            raise ValueError(
                f"N={n}: numpy's sgemv would run multi-threaded (N > {MAX_DENSE_N}), "
                "an order this module does not model"
            )
        mode = MODE_SGEMV_T
        order, slot, e_fused, e_main, n_extra, extra = _sgemv_t_plan(n, post, pre)
        n_acc = N_LANES * n

    code = np.zeros(_HEADER + 2 * e + extra.size, dtype=np.uint32)
    code[:6] = [mode, n, e, e_fused, e_main, n_extra]
    code[_HEADER : _HEADER + 2 * e : 2] = slot
    code[_HEADER + 1 : _HEADER + 2 * e : 2] = pre[order]
    code[_HEADER + 2 * e :] = extra
    return MatvecPlan(
        n,
        e,
        bool(sequential),
        code[:_HEADER].astype(np.int64),
        order.astype(np.int64),
        post[order].astype(np.int32),
        pre[order].astype(np.int32),
        code,
        np.zeros(max(n_acc, 1), dtype=np.float32),
    )


def rows_reaching(n_neurons: int, post, pre, targets) -> np.ndarray:
    """bool[N]: which neurons have a path to one of ``targets`` (the targets included).

    The set is closed under predecessors: every edge into one of its neurons comes from
    one of its neurons. So the states of these neurons, and the weights and traces of
    the edges into them, evolve by themselves: the rest of the network cannot change
    them, under any rule that updates an edge from its own weight, trace and endpoints.
    """
    post = np.asarray(post, dtype=np.int64)
    pre = np.asarray(pre, dtype=np.int64)
    reach = np.zeros(int(n_neurons), dtype=bool)
    reach[np.asarray(targets, dtype=np.int64)] = True
    frontier = reach.copy()
    while frontier.any():  # one hop backwards per pass
        step = np.zeros_like(reach)
        step[pre[frontier[post]]] = True
        frontier = step & ~reach
        reach |= step
    return reach


def restrict_plan(plan: MatvecPlan, rows: np.ndarray) -> MatvecPlan:
    """``plan`` computing only the rows ``rows`` (bool[N]) of ``W @ x``: the plan edges into
    them, in the same order, slots and C-tail columns, so each of those rows gets exactly
    the bits of the full product; the other rows read as +0. The sizes stay the full
    network's (the reference's summation order depends on N); ``edge_order`` still maps
    plan edges to the caller's (``w_plan = w_caller[edge_order]``)."""
    code = plan.code
    mode, n, e, e_fused, e_main, n_extra = (int(v) for v in code[:6])
    rows = np.asarray(rows, dtype=bool)
    if rows.shape != (n,):
        raise ValueError(f"rows must be a bool array of the {n} neurons, got {rows.shape}")
    kept = np.flatnonzero(rows[plan.post])
    new_index = np.full(e, -1, np.int64)
    new_index[kept] = np.arange(kept.size)
    tail = code[_HEADER + 2 * e :].astype(np.int64).reshape(-1, _TAIL_WIDTH)[:n_extra]
    tail = tail[rows[tail[:, 0]]]
    for c in range(3):  # columns present in a kept row are edges into it, so kept
        present = (tail[:, 2] >> c) & 1 == 1
        tail[present, 3 + c] = new_index[tail[present, 3 + c]]
    out = np.zeros(_HEADER + 2 * kept.size + tail.size, dtype=np.uint32)
    k_fused = int(np.count_nonzero(kept < e_fused))
    k_main = int(np.count_nonzero(kept < e_main))
    out[:6] = [mode, n, kept.size, k_fused, k_main, len(tail)]
    body = code[_HEADER : _HEADER + 2 * e].reshape(e, 2)[kept]
    out[_HEADER : _HEADER + 2 * kept.size] = body.ravel()
    out[_HEADER + 2 * kept.size :] = tail.ravel()
    return plan._replace(
        n_edges=int(kept.size),
        meta=out[:_HEADER].astype(np.int64),
        edge_order=plan.edge_order[kept],
        post=plan.post[kept],
        pre=plan.pre[kept],
        code=out,
    )


# --------------------------------------------------------------------------
# Kernels (one state vector)
# --------------------------------------------------------------------------


@njit(**_JIT)
def matvec_f32_raw(code, work, w, x, out):
    """out[:N] = W @ x exactly as numpy float32 computes it (C-ordered W).

    code, work: ``plan.code``, ``plan.work``; w: float32[E] in plan order;
    x: float32[N]; out: float32[N], not aliasing x.
    """
    mode = code[_H_MODE]
    n = np.int64(code[_H_N])
    e = np.int64(code[_H_E])
    e_fused = np.int64(code[_H_E_FUSED])
    e_main = np.int64(code[_H_E_MAIN])
    n_extra = np.int64(code[_H_N_EXTRA])
    base = _HEADER + 2 * e
    if mode == MODE_SEQUENTIAL:
        # scipy CSR matvec: s = 0; s += round(w * x[pre]) per row, ascending
        # pre, no fma. Scattering into out[row] keeps each row's order.
        out[:n] = F32(0.0)
        for k in range(e):
            i = code[_HEADER + 2 * k]
            out[i] = out[i] + w[k] * x[code[_HEADER + 2 * k + 1]]
        return

    # sgemv_t (blas.sgemv_t_row): 8 lanes per row at acc[lane * n + row].
    acc = work
    acc[:] = F32(0.0)
    for k in range(e_fused):  # vfmadd231ps kernels
        s = code[_HEADER + 2 * k]
        acc[s] = fma_f32(w[k], x[code[_HEADER + 2 * k + 1]], acc[s])
    for k in range(e_fused, e_main):  # mulps + addps kernels
        s = code[_HEADER + 2 * k]
        acc[s] = acc[s] + w[k] * x[code[_HEADER + 2 * k + 1]]
    for i in range(n):  # vextractf128 + vaddps, then 2x vhaddps
        out[i] = ((acc[i] + acc[4 * n + i]) + (acc[n + i] + acc[5 * n + i])) + (
            (acc[2 * n + i] + acc[6 * n + i]) + (acc[3 * n + i] + acc[7 * n + i])
        )
    # The C tail of sgemv_t_4.c for the last 1..3 columns (GCC-contracted
    # FMAs); an absent entry is a dense zero.
    for r in range(n_extra):
        t = base + _TAIL_WIDTH * r
        i = code[t]
        j = np.int64(code[t + 1])
        present = code[t + 2]
        a0 = w[code[t + 3]] if present & 1 else F32(0.0)
        if n - j == 1:
            out[i] = fma_f32(a0, x[j], out[i])
            continue
        a1 = w[code[t + 4]] if present & 2 else F32(0.0)
        acc_t = fma_f32(a0, x[j], a1 * x[j + 1])
        if n - j == 3:
            a2 = w[code[t + 5]] if present & 4 else F32(0.0)
            acc_t = fma_f32(a2, x[j + 2], acc_t)
        out[i] = out[i] + acc_t


@njit(**_JIT)
def matvec_tanh_raw(code, work, w, x, out):
    """out[:N] = tanh(W @ x) as the reference computes it (arguments as ``matvec_f32_raw``)."""
    matvec_f32_raw(code, work, w, x, out)
    tanh_inplace(out[: code[_H_N]])


@njit(**_JIT)
def matvec_f32(plan, w, x, out):
    """``matvec_f32_raw(plan.code, plan.work, w, x, out)``."""
    matvec_f32_raw(plan.code, plan.work, w, x, out)


@njit(**_JIT)
def matvec_tanh(plan, w, x, out):
    """out = tanh(W @ x) as the reference: ``matvec_tanh_raw(plan.code, plan.work, w, x, out)``.

    Taking the fields out of the plan costs numba ~50 ns of reference counting
    per call; hot loops can unpack ``code, work`` once and call the _raw form.
    """
    matvec_tanh_raw(plan.code, plan.work, w, x, out)
