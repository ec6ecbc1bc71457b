"""The opt-in fast controller (``backend="fast"``): not the reference's bits.

The exact lockstep form (lanes.py) reproduces the reference's float32 sums term for term
(OpenBLAS's ``sgemv_t`` order, separate roundings where it does not fuse) and its tanh
(glibc's, rounded once). Both cost: the sums' reduction trees and the chains kept apart,
the tanh's float64 range and its midpoint checks. The fast form drops both:

* each neuron's sum over its incoming edges in ascending presynaptic index, fused
  multiply-adds on two accumulators (even and odd edges) kept in registers, added at the
  end: a different order and fewer roundings than the reference's;
* tanh as a float32 rational function (``tanh_fast``: Eigen's minimax approximation,
  by Estrin's scheme, within 5.3 float32 ulps of the true tanh), applied to the sum
  before it is stored; a row tiny in every lane is its own tanh (no arithmetic).

Every state is then within a few ulps of the exact one after an iteration, but episodes
are dynamical systems: a close state can cross an argmax (or an angle) bound and the
episode part from the exact one. ``benchmarks/bench_fast.py`` measures how often
rewards agree; tests/test_fast_backend.py holds the agreement to a floor on published
networks. The layout is the lockstep form's (rows of ``LANES`` floats, lane = episode), so
the rollout kernels (rollout.py) run either with the same bookkeeping, physics and rule.
The evaluator runs this form where the exact one emulates OpenBLAS's ``sgemv_t``; where
the reference's sum is sequential (the Acrobot networks), the exact kernels are faster
than it and the fast backend runs them (``evaluator.fast_form``).

    prog = prepare_fast(n, post, pre)           # Python, once per network
    w = weight[prog.edge_order]                 # weights in program order
    fast_iteration(prog.ops, prog.meta, W, wo, X, xo, Y, yo, H, ho, trace)   # njit
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from llvmlite import ir

from ..._jit import intrinsic, lazy_module, njit
from .intrinsics import (
    _JIT,
    _LEAF_JIT,
    _VF,
    F32,
    LANES,
    _check_lane_arrays,
    _lane_ptr,
    _vf,
    _vfabs,
    _vfma,
    fma_f32,
)
from .lanes import _check_ops, _rows_program, _switch_on_count

types = lazy_module("numba.core.types")
cgutils = lazy_module("numba.core.cgutils")

# Eigen's float32 tanh (``ptanh_float``, MathFunctionsImpl.h): x p(x^2) / q(x^2) on
# [-c, c], c = 7.90531110763549805 (beyond it the quotient is 1 to float32), x itself
# below 4e-4. Error <= 5.3 float32 ulps (tests/test_fast_backend.py measures it).
_CLAMP = 7.90531110763549805
_TINY = 0.0004
_ALPHA = (  # alpha_1, alpha_3, ..., alpha_13: the numerator's coefficients
    4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
    -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16,
)  # fmt: skip
_BETA = (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06)


@njit(**_JIT)
def tanh_fast(x):
    """``tanh_fast`` of one float32, with the fast kernel's operations (tests compare the
    kernel's vector form with it, and it with the true tanh): p and q by Estrin's scheme
    in t = x^2 with fused multiply-adds, a dependency chain of 4 instead of Horner's 7
    multiply-adds (the kernel is latency-bound: each row's sum, tanh and store is one
    chain)."""
    x = F32(x)
    c = F32(_CLAMP)
    x = min(max(x, -c), c)
    if abs(x) < F32(_TINY):
        return x
    a1, a3, a5, a7, a9, a11, a13 = _ALPHA
    b0, b2, b4, b6 = _BETA
    t = x * x
    t2 = t * t
    t4 = t2 * t2
    low = fma_f32(t2, fma_f32(t, F32(a7), F32(a5)), fma_f32(t, F32(a3), F32(a1)))
    high = fma_f32(t2, F32(a13), fma_f32(t, F32(a11), F32(a9)))
    p = fma_f32(t4, high, low)
    q = fma_f32(t2, fma_f32(t, F32(b6), F32(b4)), fma_f32(t, F32(b2), F32(b0)))
    return (x * p) / q


def _emit_tanh_fast(builder, context, x):
    """``tanh_fast`` on a vector of LANES floats: the same operations in the same order."""
    b = builder

    def call(name, *args):
        fn = cgutils.get_or_insert_function(
            b.module, ir.FunctionType(_VF, [_VF] * len(args)), f"llvm.{name}.v{LANES}f32"
        )
        return b.call(fn, list(args))

    def c(v):
        return v if isinstance(v, ir.Value) else _vf(v)

    def fma(u, v, w):
        return _vfma(b, c(u), c(v), c(w))

    x = call("maxnum", call("minnum", x, _vf(_CLAMP)), _vf(-_CLAMP))
    a1, a3, a5, a7, a9, a11, a13 = _ALPHA
    b0, b2, b4, b6 = _BETA
    t = b.fmul(x, x)
    t2 = b.fmul(t, t)
    t4 = b.fmul(t2, t2)
    low = fma(t2, fma(t, a7, a5), fma(t, a3, a1))
    high = fma(t2, a13, fma(t, a11, a9))
    p = fma(t4, high, low)
    q = fma(t2, fma(t, b6, b4), fma(t, b2, b0))
    y = b.fdiv(b.fmul(x, p), q)
    tiny = b.fcmp_ordered("<", _vfabs(b, x), _vf(_TINY))
    return b.select(tiny, x, y)


def _row_kernel(trace: bool):
    """The intrinsic ``lanes_row_tanh_fast`` (trace False) or ``lanes_row_tanh_trace``."""

    def typer(typingctx, y, yo, w, wo, x, xo, ops, k, n, h, ho):
        _check_lane_arrays(y, w, x, h)
        _check_ops("the fast row kernel", ops)
        i = types.intp
        return types.void(y, i, w, i, x, i, ops, i, i, h, i), codegen

    def codegen(context, builder, signature, args):
        b, i64 = builder, ir.IntType(64)
        y_, yo_, w_, wo_, x_, xo_, ops_, k_, n_, h_, ho_ = args
        ty_y, ty_w, ty_x, ty_ops, ty_h = (signature.args[m] for m in (0, 2, 4, 6, 9))
        words = context.make_array(ty_ops)(context, b, value=ops_).data

        def pre_row(j):  # x[xo + ops[k + j]]
            pre = b.sext(b.load(b.gep(words, [b.add(k_, j)])), i64)
            return b.load(_lane_ptr(context, b, ty_x, x_, b.add(xo_, pre)), align=4)

        def edge_ptr(ty, a, offset, j):  # row j of the row's edges in w or h
            at = b.add(offset, b.mul(j, ir.Constant(i64, LANES)))
            return _lane_ptr(context, b, ty, a, at)

        def add_edge(j, total):  # fma(w[wo + j LANES], x[xo + ops[k + j]], total)
            wv = b.load(edge_ptr(ty_w, w_, wo_, j), align=4)
            return _vfma(b, wv, pre_row(j), total)

        def trace_edge(j, yv):  # h[ho + j LANES] += y * x[xo + ops[k + j]] (fused)
            ptr = edge_ptr(ty_h, h_, ho_, j)
            b.store(_vfma(b, yv, pre_row(j), b.load(ptr, align=4)), ptr, align=4)

        def store(even, odd):  # y[yo] = tanh_fast(even + odd); returns it
            total = b.fadd(even, odd)
            ptr = _lane_ptr(context, b, ty_y, y_, yo_)
            # a row tiny in every lane (common: neurons far from the inputs) is its own
            # tanh: skip the polynomial and its division
            tiny = b.fcmp_ordered("<", _vfabs(b, total), _vf(_TINY))
            all_tiny = b.icmp_unsigned(
                "==", b.bitcast(tiny, ir.IntType(LANES)), ir.Constant(ir.IntType(LANES), -1)
            )
            with b.if_else(all_tiny, likely=False) as (then, otherwise):
                with then:
                    b.store(total, ptr, align=4)
                with otherwise:
                    b.store(_emit_tanh_fast(b, context, total), ptr, align=4)
            return b.load(ptr, align=4)

        def straight(count):
            sums = [_vf(0.0), _vf(0.0)]
            for j in range(count):
                sums[j % 2] = add_edge(ir.Constant(i64, j), sums[j % 2])
            yv = store(*sums)
            if trace:
                for j in range(count):
                    trace_edge(ir.Constant(i64, j), yv)

        def looped():
            even = cgutils.alloca_once_value(b, _vf(0.0))
            odd = cgutils.alloca_once_value(b, _vf(0.0))
            two = ir.Constant(i64, 2)
            with cgutils.for_range(b, b.sdiv(n_, two)) as loop:
                j = b.mul(loop.index, two)
                b.store(add_edge(j, b.load(even)), even)
                b.store(add_edge(b.add(j, ir.Constant(i64, 1)), b.load(odd)), odd)
            with b.if_then(b.icmp_signed("!=", b.srem(n_, two), ir.Constant(i64, 0))):
                b.store(add_edge(b.sub(n_, ir.Constant(i64, 1)), b.load(even)), even)
            yv = store(b.load(even), b.load(odd))
            if trace:
                with cgutils.for_range(b, n_) as loop:
                    trace_edge(loop.index, yv)

        _switch_on_count(b, n_, straight, looped)
        return context.get_dummy_value()

    return intrinsic(typer)


lanes_row_tanh_fast = _row_kernel(trace=False)
lanes_row_tanh_fast.__doc__ = """y[yo] = tanh_fast(sum over n edges j of w[wo + j LANES] *
x[xo + ops[k + j]]), per lane: the even edges' fused multiply-adds on one accumulator, the
odd edges' on another (two independent chains), then their sum. Rows of up to
``_UNROLLED`` edges run straight-line code (a switch on n), longer ones a loop over pairs.
h, ho: unused (the signature of ``lanes_row_tanh_trace``)."""
lanes_row_tanh_trace = _row_kernel(trace=True)
lanes_row_tanh_trace.__doc__ = """``lanes_row_tanh_fast``, then the row's Hebbian trace:
h[ho + j LANES] += y[yo] * x[xo + ops[k + j]] per edge j (fused; h's rows are the row's
edges, as w's), while the presynaptic rows are still in cache."""


class FastProgram(NamedTuple):
    """A network's product in the fast form.

    meta: int64[4]: N, E, rows of the state buffers (N), computed rows. The first three
        mean what they mean in ``LaneProgram.meta``, so the rollout kernels size and move
        their buffers the same way.
    ops: int32: the rows program (``lanes._rows_program``): per computed row its offset,
        its first edge's offset, its edge count L, and the L presynaptic offsets.
    edges: int32[2 * E]: (post, pre) of program edge k, as offsets (the Hebbian trace).
    edge_order: int64[E]: program edge k is network edge ``edge_order[k]``.
    """

    meta: np.ndarray
    ops: np.ndarray
    edges: np.ndarray
    edge_order: np.ndarray


def prepare_fast(
    n: int, post: np.ndarray, pre: np.ndarray, rows: np.ndarray | None = None
) -> FastProgram:
    """The fast program of the network ``(n, post, pre)``: edges sorted by (post, pre);
    rows: bool[N], the neurons whose state to compute (None: all), the edges into the
    others dropped (their states are then never written)."""
    post, pre = np.asarray(post, np.int64), np.asarray(pre, np.int64)
    computed = np.ones(n, dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
    order = np.lexsort((pre, post))
    order = order[computed[post[order]]]
    ops = _rows_program(post[order], pre[order], computed)
    meta = np.array([n, order.size, n, int(computed.sum())], dtype=np.int64)
    edges = (np.stack([post[order], pre[order]], axis=1) * LANES).astype(np.int32).ravel()
    return FastProgram(meta, ops, edges, order)


@njit(**_LEAF_JIT)
def fast_iteration(ops, meta, W, wo, X, xo, Y, yo, H, ho, trace):
    """One thinking iteration of LANES state vectors in the fast form:
    Y[r] = tanh_fast(W @ X)[r] for every computed row r (Y must not be X); with
    ``trace``, also H[k] += Y[post] * X[pre] for every edge k (H's block at ho)."""
    k = np.uint64(0)  # unsigned: no negative-index wraparound code (as lanes._rows_iteration)
    for _ in range(meta[3]):
        row, first, count = ops[k], ops[k + np.uint64(1)], ops[k + np.uint64(2)]
        words = np.int64(k) + 3
        if trace:
            lanes_row_tanh_trace(
                Y, yo + row, W, wo + first, X, xo, ops, words, count, H, ho + first
            )
        else:
            lanes_row_tanh_fast(Y, yo + row, W, wo + first, X, xo, ops, words, count, H, ho)
        k += np.uint64(3 + count)


def fast_iteration_numpy(prog: FastProgram, w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """One iteration for one state vector in NumPy: the same sums in another order and
    rounding (float32 products and a sequential float32 sum), NumPy's tanh; tests compare
    the kernel with it to a tolerance. The computed rows' new states, the others 0."""
    n, e = int(prog.meta[0]), int(prog.meta[1])
    post = prog.edges[0::2] // LANES
    pre = prog.edges[1::2] // LANES
    out = np.zeros(n, dtype=F32)
    if e:
        np.add.at(out, post, (w * x[pre]).astype(F32))
    return np.tanh(out.astype(np.float64)).astype(F32)
