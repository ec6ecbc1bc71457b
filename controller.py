"""Bit-exact compiled controller step: ``x <- tanh(W @ x)`` in float32 (spec sections 3, 8).

The reference does each thinking iteration in plain NumPy float32. Its two
ingredients are reproduced bit for bit from the sparse edge list:

* ``tanh_f32`` ports NumPy's SIMD float32 tanh (numpy 2.4.6,
  loops_hyperbolic.dispatch.cpp.src, ``simd_tanh_f32``: SVML-derived table of
  32 intervals, degree-6 polynomial evaluated with fused multiply-adds). It
  uses a real single-rounding ``llvm.fma.f32`` (``fma_f32``), not float64
  emulation.
* The sum ``W @ x``: the OpenBLAS accumulation order numpy's ``W @ x`` runs
  (controller_blas.py says where each term lands), which depends on the memory
  order of W: ``sgemv_n`` for a Fortran-ordered W, ``sgemv_t`` for a
  C-ordered one. ``REFERENCE_W_ORDER = "F"``: only that reproduces every
  published CartPole reward (one network of 400 differs under "C"; see
  tests/test_controller.py). For networks with N >= 256 and E < 16 N the
  reference sums sequentially instead, over a neuron's incoming edges in
  ascending presynaptic index (``uses_sequential_sum``).

Usage (plan once per network, then many steps)::

    plan = prepare_matvec(n, post, pre)    # Python, once per network
    w = w_caller[plan.edge_order]          # weights in plan order
    matvec_tanh(plan, w, x, out)           # njit; callable from njit code

``prepare_matvec`` returns a ``MatvecPlan`` NamedTuple (same numba type for
every network). The kernels only read two of its arrays, ``code`` (uint32,
the whole plan flattened) and ``work`` (float32 scratch); hot loops can unpack
them once and call ``matvec_tanh_raw(code, work, w, x, out)``, which saves
the ~50 ns per call numba spends reference-counting fields taken out of a
tuple. ``work`` is overwritten by every call: one plan must not be used by two
threads at once. ``plan.post`` / ``plan.pre`` give the edges in plan order
(for the plasticity trace ``h += out[post] * x_old[pre]``). ``out`` must not
alias ``x``.

At import a self-check refuses (``ControllerPlatformError``) a CPU without
AVX-512/FMA and compares ``tanh_f32``, ``tanh_inplace`` and the product against
NumPy on this machine: on other CPUs NumPy and OpenBLAS run other kernels
whose bits this module does not reproduce.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from .controller_blas import MAX_DENSE_N, N_LANES, sgemv_n_table, sgemv_t_table

__all__ = [
    "REFERENCE_W_ORDER",
    "ControllerPlatformError",
    "MatvecPlan",
    "dense_weights",
    "fma_f32",
    "matvec_f32",
    "matvec_f32_raw",
    "matvec_numpy",
    "matvec_tanh",
    "matvec_tanh_numpy",
    "matvec_tanh_raw",
    "prepare_matvec",
    "tanh_f32",
    "tanh_inplace",
    "uses_sequential_sum",
]

F32 = np.float32


# --------------------------------------------------------------------------
# LLVM intrinsics: exact float32 fma and float32 <-> int32 bit casts
# --------------------------------------------------------------------------


@intrinsic
def fma_f32(typingctx, a, b, c):
    """a * b + c with a single rounding (llvm.fma.f32; vfmadd on FMA CPUs)."""
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        f32 = ir.FloatType()
        fn = builder.module.declare_intrinsic(
            "llvm.fma", [f32], ir.FunctionType(f32, [f32, f32, f32])
        )
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _f32_bits(typingctx, x):
    sig = types.int32(types.float32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(32))

    return sig, codegen


@intrinsic
def _bits_f32(typingctx, x):
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


# --------------------------------------------------------------------------
# tanh: port of numpy's simd_tanh_f32 (HWY_NATIVE_FMA && NPY_SIMD_F32 path)
# --------------------------------------------------------------------------

# lut32x8 of simd_tanh_f32, one row per coefficient: b, c0, c1, ..., c6.
# Interval k covers |x| in [b_k, b_{k+1}); the polynomial is in y = |x| - b_k.
_TANH_LUT_HEX = """
b:
    00000000 3d700000 3d900000 3db00000 3dd00000 3df00000 3e100000 3e300000
    3e500000 3e700000 3e900000 3eb00000 3ed00000 3ef00000 3f100000 3f300000
    3f500000 3f700000 3f900000 3fb00000 3fd00000 3ff00000 40100000 40300000
    40500000 40700000 40900000 40b00000 40d00000 40f00000 41100000 00000000
c0:
    00000000 3d6fb9c9 3d8fc35f 3daf9169 3dcf49ab 3deee849 3e0f0ee8 3e2e4984
    3e4d2f8e 3e6bb32e 3e8c51cd 3ea96163 3ec543f1 3edfd735 3f028438 3f18abf0
    3f2bc480 3f3bec1c 3f4f2e5b 3f613c53 3f6ce37d 3f743c4f 3f7a5feb 3f7dea85
    3f7f3b3d 3f7fb78c 3f7fefd4 3f7ffdd0 3f7fffb4 3f7ffff6 3f7fffff 3f800000
c1:
    3f800000 3f7f1f84 3f7ebd11 3f7e1e5f 3f7d609f 3f7c842d 3f7b00e5 3f789580
    3f75b8ad 3f726fd9 3f6cc59b 3f63fb92 3f59ff97 3f4f11d7 3f3d7573 3f24f360
    3f0cbfe7 3eec1a69 3eb0a801 3e6753a2 3e132f1a 3db7e7d3 3d320845 3c84d3d4
    3bc477b7 3b10d3da 3a01601e 388c1a3b 3717b0da 35a43bce 338306c6 00000000
c2:
    b0343c7b bd6ee69d bd8f0da7 bdae477d bdcd2a1f bdeba80d be0c443b be293cf3
    be44f282 be5f3651 be81c7c0 be96d7ca bea7fb8e beb50e9e bec12efe bec4be92
    bebce070 bead510e be8ef7d6 be4b8704 be083237 bdaf7449 bd2e1ec4 bc83bf06
    bbc3e0b5 bb10aadc ba0157db b88c18f2 b717b096 b5a43bae b383012c 00000000
c3:
    beaaaaa5 beab0612 bea7f01f bea4e120 bea387b7 bea15962 be9d57f7 be976b5a
    be90230d be880dff be7479b3 be4c3d88 be212482 bdeb8cba bd5e78ad 3c6b5e6e
    3d839143 3dc21ee1 3de347af 3dcbec96 3d99ef2d 3d542ea1 3cdde701 3c2cca67
    3b81cb27 3ac073a1 39ac3032 383a94d9 36ca081d 355abd4c 332b3cb6 00000000
c4:
    b76dd6b9 be1c276d 3c1dcf2f 3dc1a78d 3d96f985 3da2b61b 3dc13397 3dd2f670
    3df48a0a 3e06c5a8 3e1a3aba 3e27c405 3e2e78d0 3e2c3e44 3e1d3097 3df4a8f4
    3da38508 3d31416a 3b562657 bcaeeac9 bcce9419 bcaaeac4 bc49e7d0 bba71ddd
    bb003b0e ba3f9a05 b92c08a7 b7ba9232 b64a0b0f b4dac169 b2ab78ac 00000000
c5:
    3e0910e9 43761143 4165ecdc c190f756 c08c097d c02ba813 bf7f6bda 3f2b1dc0
    3ece105d 3f426a94 badb0dc4 3da43b17 bd51ab88 bcaea23d bd3b6d8d bd6caaad
    bd795bed bd5fddda bd038f3b bc1cad63 3abb4766 3b95f10b 3b825873 3afaea66
    3a49f878 39996bf3 388f3e6c 371bb0e3 35a8a5e6 34369b17 322487b0 00000000
c6:
    bc0e2f66 460bda12 43d638ef c3e11c3e c2baa4e9 c249da2d c1859b82 40dd5b57
    40494640 40c730a8 bf0f160e 3e30e76f bea81387 bdb26a1c bd351e57 bb4c01a0
    3c1d7bfb 3c722cd1 3c973f1c 3c33a31b 3b862ef4 3a27b3d0 ba3b5907 ba0efc22
    b97f9f0f b8c8af50 b7bdddfb b64f2950 b4e085b1 b3731dfa b15a1f04 00000000
"""
_TANH_LUT_BITS = np.array(
    [int(t, 16) for t in _TANH_LUT_HEX.split() if not t.endswith(":")], dtype=np.uint32
).reshape(8, 32)
_TANH_LUT = _TANH_LUT_BITS.view(np.float32)  # (8, 32): b, c0..c6


@njit(cache=True, inline="always")
def tanh_f32(x):
    """np.tanh on a float32 scalar, bit for bit (numpy's simd_tanh_f32, one lane)."""
    ix = _f32_bits(x)
    # Interval index from the exponent and top 2 mantissa bits of |x|:
    # clamp((bits & 0x7fe00000) - 0x3d400000, 0, 0x3e00000) >> 21.
    ndnan = ix & np.int32(0x7FE00000)
    k = ndnan - np.int32(0x3D400000)
    if k < 0:
        k = np.int32(0)
    if k > np.int32(0x3E00000):
        k = np.int32(0x3E00000)
    k = k >> 21
    lut = _TANH_LUT
    y = abs(x) - lut[0, k]
    r = fma_f32(lut[7, k], y, lut[6, k])
    r = fma_f32(r, y, lut[5, k])
    r = fma_f32(r, y, lut[4, k])
    r = fma_f32(r, y, lut[3, k])
    r = fma_f32(r, y, lut[2, k])
    r = fma_f32(r, y, lut[1, k])
    if ndnan > np.int32(0x7F000000):  # |x| >= 2^127, inf (and nan): 1.0
        r = F32(1.0)
    r = _bits_f32(_f32_bits(r) | (ix & np.int32(-0x80000000)))  # copy the sign of x
    if x != x:
        r = _bits_f32(np.int32(0x7FC00000))  # NPY_NAN
    return r


@intrinsic
def _tanh_blocks16(typingctx, arr, nblocks):
    """arr[:16 nblocks] = np.tanh(arr[:16 nblocks]) in place, 16 lanes at a time (AVX-512).

    The same operations as ``tanh_f32`` on <16 x float> vectors; the table
    lookups are ``vpermi2var.ps.512`` over the 32-entry rows, as numpy's own
    AVX-512 build does (``TwoTablesLookupLanes``) -- much cheaper than the
    gathers LLVM would emit for the scalar code.
    """
    sig = types.void(arr, types.intp)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, value=args[0]).data
        f32, i32 = ir.FloatType(), ir.IntType(32)
        vf, vi = ir.VectorType(f32, 16), ir.VectorType(i32, 16)
        mod = builder.module
        permute = cgutils.get_or_insert_function(
            mod, ir.FunctionType(vf, [vf, vi, vf]), "llvm.x86.avx512.vpermi2var.ps.512"
        )
        fma = cgutils.get_or_insert_function(
            mod, ir.FunctionType(vf, [vf, vf, vf]), "llvm.fma.v16f32"
        )

        def splat(v):
            return ir.Constant(vi, [v] * 16)

        tables = [
            (
                builder.bitcast(ir.Constant(vi, [int(b) for b in row[:16]]), vf),
                builder.bitcast(ir.Constant(vi, [int(b) for b in row[16:]]), vf),
            )
            for row in _TANH_LUT_BITS
        ]
        base = builder.bitcast(data, vf.as_pointer())
        with cgutils.for_range(builder, args[1]) as loop:
            ptr = builder.gep(base, [loop.index])
            x = builder.load(ptr, align=4)
            ix = builder.bitcast(x, vi)
            ndnan = builder.and_(ix, splat(0x7FE00000))
            k = builder.sub(ndnan, splat(0x3D400000))
            k = builder.select(builder.icmp_signed("<", k, splat(0)), splat(0), k)
            k = builder.select(builder.icmp_signed(">", k, splat(0x3E00000)), splat(0x3E00000), k)
            k = builder.lshr(k, splat(21))
            c = [builder.call(permute, [lo, k, hi]) for lo, hi in tables]  # b, c0..c6
            y = builder.fsub(builder.bitcast(builder.and_(ix, splat(0x7FFFFFFF)), vf), c[0])
            r = builder.call(fma, [c[7], y, c[6]])
            for m in (5, 4, 3, 2, 1):
                r = builder.call(fma, [r, y, c[m]])
            huge = builder.icmp_signed(">", ndnan, splat(0x7F000000))
            r = builder.select(huge, ir.Constant(vf, [1.0] * 16), r)
            ri = builder.or_(builder.bitcast(r, vi), builder.and_(ix, splat(-0x80000000)))
            ri = builder.select(builder.fcmp_unordered("uno", x, x), splat(0x7FC00000), ri)
            builder.store(builder.bitcast(ri, vf), ptr, align=4)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True)
def tanh_inplace(a):
    """a[:] = np.tanh(a) bit for bit (contiguous float32 array)."""
    nb = a.shape[0] // 16
    _tanh_blocks16(a, nb)
    for i in range(16 * nb, a.shape[0]):
        a[i] = tanh_f32(a[i])


# --------------------------------------------------------------------------
# Plans
# --------------------------------------------------------------------------
#
# The kernel reads one flat uint32 "code" array (plus a float32 scratch array)
# instead of a tuple of arrays: numba increfs/decrefs every array it pulls out
# of a tuple, which cost more than the whole product for small networks.
# Unsigned entries also spare the negative-index checks in the hot loops.
#
# code layout:
#   [0:8]          header: mode, N, E, e_fused, e_main, n_extra, 0, 0
#   [8 : 8+2E]     per plan edge k: (slot_k, pre_k); slot_k is the accumulator
#                  of the edge: lane * N + post (sgemv_t), 2 * group + lane
#                  (sgemv_n), the output row post (sequential)
#   [8+2E : ...]   sgemv_t: n_extra tail rows of 6 words (row, first column,
#                  present-mask, edge of column 0, 1, 2 -- 0 where absent);
#                  sgemv_n: the row of each of the n_extra (row, column
#                  group) pairs, in the order their sums are added

MODE_SGEMV_T = 0
MODE_SEQUENTIAL = 1
MODE_SGEMV_N = 2
_HEADER = 8
_H_MODE, _H_N, _H_E, _H_E_FUSED, _H_E_MAIN, _H_N_EXTRA = range(6)
_TAIL_WIDTH = 6

# Memory order of the reference's dense W, which picks numpy's sgemv kernel
# (controller_blas.py). "F": the published CartPole rewards (../shared/golden)
# are reproduced by an F-ordered W on all 400 networks, by a C-ordered one on
# 399 (network 92896 differs in 2 of 20 episodes). An F-ordered W is what
# e.g. ``W = A.T`` of an adjacency matrix A[pre, post] gives.
REFERENCE_W_ORDER = "F"


class MatvecPlan(NamedTuple):
    """One network's product plan; kernels take ``code`` and ``work``, the rest is for callers.

    n_neurons, n_edges: sizes. sequential: True = CSR sum, False = BLAS order
    (``order`` names it: "C" = sgemv_t, "F" = sgemv_n, or "sequential").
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
        return {MODE_SGEMV_T: "C", MODE_SGEMV_N: "F", MODE_SEQUENTIAL: "sequential"}[
            int(self.meta[_H_MODE])
        ]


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
    """(order, slots, e_fused, e_main, extra words) for a C-ordered W."""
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


def _sgemv_n_plan(n, post, pre):
    """(order, slots, e_fused, e_main, extra words) for an F-ordered W."""
    group_tab, lane_tab = sgemv_n_table(n)
    group = group_tab[post, pre].astype(np.int64)
    order = np.argsort((post * n + group) * n + pre)  # row, column group, column
    post_o, group_o = post[order], group[order]
    first = np.ones(order.size, dtype=bool)  # first edge of each (row, group)
    first[1:] = (post_o[1:] != post_o[:-1]) | (group_o[1:] != group_o[:-1])
    g = np.cumsum(first) - 1  # (row, group) pairs, in row-major order
    rows = post_o[first]
    # Number the pairs round-robin over rows (every row's first group, then
    # every row's second, ...): each row still adds its groups in order, but
    # consecutive additions hit different rows, so they do not wait on each other.
    row_first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    rank = np.arange(rows.size) - np.repeat(row_first, np.diff(np.r_[row_first, rows.size]))
    renumber = np.empty(rows.size, dtype=np.int64)
    renumber[np.argsort(rank * n + rows)] = np.arange(rows.size)
    slot = 2 * renumber[g] + lane_tab[post, pre][order]
    group_rows = np.empty(rows.size, dtype=np.int64)
    group_rows[renumber] = rows
    return order, slot, post.size, post.size, rows.size, group_rows


def prepare_matvec(n_neurons, post, pre, dense_order=None, w_order=None) -> MatvecPlan:
    """Plan for ``W @ x`` over the edges pre[k] -> post[k] (any order, no duplicates).

    dense_order: None = the reference's rule (``uses_sequential_sum``);
    True = always the BLAS (dense) order; False = always the sequential sum.
    w_order: memory order of the dense W whose ``W @ x`` is reproduced, "C"
    (sgemv_t) or "F" (sgemv_n); default ``REFERENCE_W_ORDER``.
    """
    n, post, pre = _check_edges(n_neurons, post, pre)
    e = post.size
    w_order = REFERENCE_W_ORDER if w_order is None else w_order
    if w_order not in ("C", "F"):
        raise ValueError(f"w_order must be 'C' or 'F', got {w_order!r}")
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
        mode = MODE_SGEMV_T if w_order == "C" else MODE_SGEMV_N
        build = _sgemv_t_plan if w_order == "C" else _sgemv_n_plan
        order, slot, e_fused, e_main, n_extra, extra = build(n, post, pre)
        n_acc = N_LANES * n if w_order == "C" else 2 * n_extra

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


# --------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------


@njit(cache=True)
def matvec_f32_raw(code, work, w, x, out):
    """out[:N] = W @ x exactly as numpy float32 computes it.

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

    acc = work
    if mode == MODE_SGEMV_N:
        # sgemv_n: per (row, column group) two fma chains, then the group sums
        # are added to y in order (controller_blas.sgemv_n_row).
        acc[: 2 * n_extra] = F32(0.0)
        for k in range(e):
            s = code[_HEADER + 2 * k]
            acc[s] = fma_f32(w[k], x[code[_HEADER + 2 * k + 1]], acc[s])
        out[:n] = F32(0.0)
        for g in range(n_extra):
            i = code[base + g]
            out[i] = out[i] + (acc[2 * g] + acc[2 * g + 1])
        return

    # sgemv_t (controller_blas.sgemv_t_row): 8 lanes per row at acc[lane * n + row].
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


@njit(cache=True)
def matvec_tanh_raw(code, work, w, x, out):
    """out = np.tanh(W @ x) bit for bit (arguments as ``matvec_f32_raw``)."""
    matvec_f32_raw(code, work, w, x, out)
    tanh_inplace(out)


@njit(cache=True)
def matvec_f32(plan, w, x, out):
    """``matvec_f32_raw(plan.code, plan.work, w, x, out)``."""
    matvec_f32_raw(plan.code, plan.work, w, x, out)


@njit(cache=True)
def matvec_tanh(plan, w, x, out):
    """out = np.tanh(W @ x) bit for bit: ``matvec_tanh_raw(plan.code, plan.work, w, x, out)``.

    Taking the fields out of the plan costs numba ~50 ns of reference counting
    per call; hot loops can unpack ``code, work`` once and call the _raw form.
    """
    matvec_tanh_raw(plan.code, plan.work, w, x, out)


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

    The BLAS product depends on W's memory order (C: sgemv_t, F: sgemv_n), which
    is kept as given. sequential=None applies ``uses_sequential_sum`` to W's
    shape and nonzero count.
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


def matvec_tanh_numpy(W, x, sequential=None) -> np.ndarray:
    """np.tanh(W @ x) as the reference computes it (see ``matvec_numpy``)."""
    return np.tanh(matvec_numpy(W, x, sequential))


# --------------------------------------------------------------------------
# Import-time self-check: refuse to run where numpy/OpenBLAS take other paths
# --------------------------------------------------------------------------


@njit(cache=True)
def _tanh_scalar_array(xs, out):
    for i in range(xs.shape[0]):
        out[i] = tanh_f32(xs[i])


class ControllerPlatformError(RuntimeError):
    """This machine's numpy would not compute what the compiled controller computes."""


def _self_check() -> None:
    """Refuse to import where numpy/OpenBLAS would not run the code paths emulated here.

    numpy takes simd_tanh_f32 only with native FMA, and the sgemv_t order is
    that of OpenBLAS's SkylakeX (AVX-512) kernels; on other CPUs both pick
    other code (npy_tanhf, Haswell/Zen/... sgemv kernels). The vector tanh
    also needs AVX-512 to run at all, so the CPU is checked before any probe.
    """
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    missing = [f for f in ("avx512f", "fma") if not features.get(f, False)]
    if missing:
        raise ControllerPlatformError(
            f"morphoplast.controller needs a CPU with {', '.join(missing)}: it reproduces numpy's "
            "FMA tanh and OpenBLAS's SkylakeX sgemv kernels bit for bit, and on this CPU "
            f"({llvm.get_host_cpu_name()}) numpy runs other code. Refusing to continue."
        )
    bits = np.concatenate(
        [
            np.arange(0, 1 << 32, 4099, dtype=np.uint64).astype(np.uint32),
            np.array(
                [0, 0x80000000, 1, 0x807FFFFF, 0x7F7FFFFF, 0x7F800000, 0xFF800000, 0x7FC00000],
                np.uint32,
            ),
        ]
    )
    xs = bits.view(np.float32)
    ref = np.tanh(xs).view(np.uint32)
    scalar = np.empty_like(xs)
    _tanh_scalar_array(xs, scalar)
    vector = xs.copy()
    tanh_inplace(vector)
    for name, got in (("tanh_f32", scalar), ("tanh_inplace", vector)):
        bad = np.flatnonzero(got.view(np.uint32) != ref)
        if bad.size:
            raise ControllerPlatformError(
                f"morphoplast.controller: {name} differs from np.tanh on {bad.size} of "
                f"{xs.size} probes (first x={xs[bad[0]]!r}). numpy is not running its FMA "
                "simd_tanh_f32 here, so the compiled controller would not be bit-exact. "
                "Refusing to continue."
            )
    rng = np.random.default_rng(20240611)
    for n in list(range(1, 21)) + [31, 48, 49, 64, 97, 130, 257]:
        W = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        W[rng.random((n, n)) < 0.3] = 0
        x = rng.uniform(-1, 1, n).astype(np.float32)
        post, pre = np.nonzero(W)
        for order, kernel in (("C", "sgemv_t"), ("F", "sgemv_n")):
            plan = prepare_matvec(n, post, pre, dense_order=True, w_order=order)
            out = np.empty(n, np.float32)
            matvec_f32(plan, W[post, pre][plan.edge_order], x, out)
            ref = np.asarray(W, order=order) @ x
            if not np.array_equal(out.view(np.uint32), ref.view(np.uint32)):
                raise ControllerPlatformError(
                    f"morphoplast.controller: the {kernel} emulation differs from numpy's "
                    f"W @ x for N={n} ({order}-ordered W). numpy's OpenBLAS is not running "
                    "the SkylakeX (AVX-512) sgemv kernels this order was derived from. "
                    "Refusing to continue."
                )


_self_check()
