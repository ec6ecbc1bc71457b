"""Bit-exact compiled controller: ``x <- tanh(W @ x)`` as the reference computes it
(spec sections 3, 8).

What the published reference computes in each thinking iteration (established
against ../shared/golden, see tests/test_controller.py):

* the sum ``W @ x``: NumPy float32 ``W @ x`` with W **C-ordered**, i.e.
  OpenBLAS ``sgemv_t`` (SkylakeX kernels; controller_blas.py says where each
  term lands); for networks with N >= 256 and E < 16 N a sequential float32
  sum over a neuron's incoming edges in ascending presynaptic index
  (``uses_sequential_sum``);
* ``tanh`` in float64, rounded once to float32:
  ``np.float32(math.tanh(np.float64(s)))`` (glibc's tanh), NOT NumPy's
  float32 SIMD tanh. C order with this tanh reproduces every golden frozen
  and plastic episode and 99.7% of the non-stationary rows (the rest are
  not understood yet); F order, or NumPy's float32 tanh, each break some.

Nothing here depends on this machine's NumPy: the sum is emulated from the
edge list with exact single-rounding ``llvm.fma`` where OpenBLAS fuses, and
``tanh_reference`` is exact by construction (see its docstring). Only the
plain NumPy version used by the gymnasium oracle (``matvec_tanh_numpy``)
relies on this machine's NumPy/OpenBLAS, which ``check_numpy_matches_reference``
verifies.

Two forms of the same computation:

* one state vector at a time (the plain compiled form, used by tests and as the
  reference for the batched form)::

      plan = prepare_matvec(n, post, pre)    # Python, once per network
      w = w_caller[plan.edge_order]          # weights in plan order
      matvec_tanh(plan, w, x, out)           # njit; callable from njit code

  ``plan.code`` (uint32) is the whole product flattened; ``plan.work`` is
  float32 scratch, overwritten by every call (one plan per thread). Hot loops
  can call ``matvec_tanh_raw(code, work, w, x, out)`` to spare numba's
  reference counting of tuple fields. ``out`` must not alias ``x``.

* ``LANES`` = 16 independent state vectors in lockstep (the evaluator's form):
  data laid out ``[row, lane]`` so that every edge and neuron operation is one
  16-wide vector instruction over the lanes, each lane doing exactly the
  operations of the one-vector form (so the results are the same bits)::

      prog = prepare_lanes(plan)               # Python, once per network
      lanes_iteration(prog.ops, prog.meta, W, wo, X, xo, Y, yo)

  See ``prepare_lanes`` for the layout.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import lru_cache
from typing import NamedTuple

import llvmlite.binding as llvm
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic

from .controller_blas import MAX_DENSE_N, N_LANES, sgemv_t_table

__all__ = [
    "LANES",
    "REFERENCE_W_ORDER",
    "LaneProgram",
    "MatvecPlan",
    "NumpyMismatchError",
    "check_numpy_matches_reference",
    "dense_weights",
    "fma_f32",
    "lanes_flags",
    "lanes_iteration",
    "lanes_muladd",
    "lanes_muladd_exact",
    "lanes_muladd_small",
    "lanes_row_flags",
    "lanes_tanh",
    "matvec_f32",
    "matvec_f32_raw",
    "matvec_numpy",
    "matvec_tanh",
    "matvec_tanh_numpy",
    "matvec_tanh_raw",
    "prepare_lanes",
    "prepare_matvec",
    "tanh_inplace",
    "tanh_numpy",
    "tanh_reference",
    "uses_sequential_sum",
]

F32 = np.float32
_JIT = {"cache": True, "error_model": "numpy"}

# Memory order of the reference's dense W: C (numpy's ``W @ x`` then runs
# OpenBLAS sgemv_t). Only C order with float64 tanh reproduces the golden
# episodes (tests/test_evaluator.py); the F-order (sgemv_n) emulation was
# removed with the float32 SIMD tanh it had been paired with.
REFERENCE_W_ORDER = "C"


# --------------------------------------------------------------------------
# LLVM intrinsics: exact fma, bit casts, glibc tanh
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


def _bitcast(src, dst, name):
    @intrinsic
    def cast(typingctx, x):
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], context.get_value_type(dst))

        return dst(src), codegen

    cast.__name__ = name
    return cast


_f32_bits = _bitcast(types.float32, types.int32, "_f32_bits")
_bits_f32 = _bitcast(types.int32, types.float32, "_bits_f32")
_f64_bits = _bitcast(types.float64, types.int64, "_f64_bits")
_bits_f64 = _bitcast(types.int64, types.float64, "_bits_f64")

# glibc's tanh under a private symbol: ``math.tanh`` in numba is the same
# libm function today, but LLVM may constant-fold or (with SVML) vectorise a
# call it recognises; a call to an unknown symbol is always the real thing.
_LIBM = ctypes.CDLL(ctypes.util.find_library("m"))
_TANH_SYMBOL = "morphoplast_libm_tanh"
llvm.add_symbol(_TANH_SYMBOL, ctypes.cast(_LIBM.tanh, ctypes.c_void_p).value)


@intrinsic
def _libm_tanh(typingctx, x):
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d]), _TANH_SYMBOL)
        return builder.call(fn, args)

    return types.float64(types.float64), codegen


# --------------------------------------------------------------------------
# tanh: float32(glibc tanh(float64(x))), exact and fast
# --------------------------------------------------------------------------
#
# Rounding a double y to float32 gives the reference's bits whenever y is
# closer to tanh(x) than tanh(x) is to a float32 rounding midpoint (a point
# halfway between two float32 neighbours): then y, glibc's tanh(x) (within
# ~1 double ulp) and the exact value all round the same way. So each range
# below computes a cheap approximation with a known error bound, checks that
# it is not within that bound of a midpoint, and otherwise ("suspect", a few
# in a million) calls glibc. The ranges, by |x|:
#
#   [0, 2^-13)     the result is x itself: tanh(x) = x (1 - x^2/3 + ...) is
#                  within x^3/3 < ulp(x)/4 below x (checked exhaustively).
#   [2^-13, 2^-4)  float32 arithmetic: tanh(x) = x + corr, corr = x^3 c(x^2)
#                  (odd Taylor series to x^9, truncation < 1e-14 relative).
#                  |corr| < x/768, so its float32 rounding errors (< 2^-20
#                  |corr|) are tiny against ulp(x); s = fl(x + corr) and the
#                  exact remainder r = (x + corr) - s (Fast2Sum) tell how far
#                  x + corr is from the midpoint next to s. Vectorises at 16
#                  float32 lanes; the controller's states live almost all here
#                  or below.
#   [2^-4, 9.1)    float64: tanh(a) = (1 - t) / (1 + t), t = exp(-2a) by range
#                  reduction and a degree-12 Taylor polynomial (< 40 double
#                  ulps in all); checked against midpoints on the double's
#                  bits (float32 rounding drops its low 29 mantissa bits).
#   [9.1, inf]     +-1: tanh(9.1) > 1 - 2^-25, the midpoint below 1.
#   NaN            glibc.

_IDENT_BITS = np.int32(0x39000000)  # 2^-13
_SMALL_BITS = np.int32(0x3D800000)  # 2^-4
_SAT_BITS = np.int32(0x4111999A)  # float32(9.1)
_ABS = np.int32(0x7FFFFFFF)
_SIGN = np.int32(-0x80000000)
_EXP = np.int32(0x7F800000)
_MANT = np.int32(0x007FFFFF)
_TWO24 = np.int32(24 << 23)  # subtracting it from the exponent field divides by 2^24

# odd Taylor series of tanh: x + x^3 (C3 + x^2 (C5 + x^2 (C7 + x^2 C9)))
_C3, _C5, _C7, _C9 = -1.0 / 3.0, 2.0 / 15.0, -17.0 / 315.0, 62.0 / 2835.0
_C3F, _C5F, _C7F, _C9F = F32(_C3), F32(_C5), F32(_C7), F32(_C9)
# corr's float32 evaluation error is < 7 roundings of 2^-24 relative, < 2^-20
# |corr| with margin; the series truncation (< 1e-14 x) and glibc's error are
# covered by 2^-44 |x| (ulp(x) / 2 is at least 2^-25 |x|).
_CORR_ERR = F32(2.0**-20)
_ABS_ERR = F32(2.0**-44)

# exp(-2a): fdlibm's split of ln 2 (LN2_HI has 32 trailing zero bits, so
# k * LN2_HI is exact), round-to-integer by adding 1.5 * 2^52.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_ROUND = 6755399441055744.0
_E = tuple(1.0 / np.prod(np.arange(1, k + 1, dtype=np.float64)) for k in range(13))
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12 = _E[2:]
_LOW29 = np.int64((1 << 29) - 1)
_MID29 = np.int64(1 << 28)
_SLACK = np.int64(1024)  # double ulps: > 25x the error bound above


@njit(inline="always", **_JIT)
def _tanh_small(x):
    """(fl32 result, suspect) for 2^-13 <= |x| < 2^-4; see the range notes."""
    x2 = x * x
    c = _C9F * x2 + _C7F
    c = c * x2 + _C5F
    c = c * x2 + _C3F
    corr = x * (x2 * c)
    s = x + corr
    r = corr - (s - x)  # x + corr == s + r exactly (Fast2Sum: |x| > |corr|)
    sb = _f32_bits(s)
    half_ulp = _bits_f32((sb & _EXP) - _TWO24)
    bound = abs(corr) * _CORR_ERR + abs(x) * _ABS_ERR
    # s a power of two: the gap below it is half as wide; just call it suspect
    suspect = abs(abs(r) - half_ulp) <= bound or (sb & _MANT) == 0
    return s, suspect


@njit(inline="always", **_JIT)
def _tanh_mid(a):
    """(tanh(a) as a double, suspect) for 2^-4 <= a < 9.1; see the range notes."""
    z = -2.0 * a
    kd = z * _INV_LN2 + _ROUND
    k = _f64_bits(kd)  # the low bits hold round(z / ln 2)
    kd = kd - _ROUND
    r = (z - kd * _LN2_HI) - kd * _LN2_LO
    p = _E12 * r + _E11
    p = p * r + _E10
    p = p * r + _E9
    p = p * r + _E8
    p = p * r + _E7
    p = p * r + _E6
    p = p * r + _E5
    p = p * r + _E4
    p = p * r + _E3
    p = p * r + _E2
    p = p * r + 1.0
    p = p * r + 1.0
    t = p * _bits_f64((k + 1023) << 52)  # exp(r) * 2^k
    y = (1.0 - t) / (1.0 + t)
    return y, abs((_f64_bits(y) & _LOW29) - _MID29) <= _SLACK


@njit(**_JIT)
def tanh_reference(x):
    """``np.float32(math.tanh(np.float64(x)))`` for a float32 x, bit for bit (glibc's tanh)."""
    ax = _f32_bits(x) & _ABS
    if ax < _IDENT_BITS:
        return x
    if ax < _SMALL_BITS:
        s, suspect = _tanh_small(x)
        if not suspect:
            return s
    elif ax < _SAT_BITS:
        y, suspect = _tanh_mid(abs(np.float64(x)))
        if not suspect:
            return _bits_f32(_f32_bits(F32(y)) | (_f32_bits(x) & _SIGN))
    elif ax <= _EXP:  # up to inf
        return _bits_f32(np.int32(0x3F800000) | (_f32_bits(x) & _SIGN))
    return F32(_libm_tanh(np.float64(x)))


LANES = 16  # lockstep width: one 512-bit register of float32
_LANE_SHIFT = 4  # row offset -> row: offset >> _LANE_SHIFT
_VF = ir.VectorType(ir.FloatType(), LANES)
_VI = ir.VectorType(ir.IntType(32), LANES)


def _splat(vty, value):
    return ir.Constant(vty, [value] * vty.count)


def _vf(value):
    return _splat(_VF, float(F32(value)))


def _vi(value):
    return _splat(_VI, int(value))


def _vfabs(builder, v):
    fn = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(_VF, [_VF]), f"llvm.fabs.v{LANES}f32"
    )
    return builder.call(fn, [v])


def _check_lane_arrays(*arrays):
    for a in arrays:
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float32):
            raise TypingError(f"lane kernels take 1-D float32 arrays, got {a}")


def _lane_ptr(context, builder, aryty, ary, offset):
    """Pointer to the LANES floats ``ary[offset : offset + LANES]`` (no bounds check)."""
    data = context.make_array(aryty)(context, builder, value=ary).data
    return builder.bitcast(builder.gep(data, [offset]), _VF.as_pointer())


@intrinsic
def lanes_tanh(typingctx, a, offset):
    """a[offset : offset + LANES] = tanh_reference(...) in place, except "suspect" lanes.

    Returns a bit mask: bit j (j < LANES) = lane j could not be settled (NaN, or too
    near a rounding midpoint: a few in a million) and is left unchanged for the
    caller to finish with ``tanh_reference``; bits ``TINY``, ``VERY_TINY`` and
    ``SUBNORMAL`` describe the results (see ``lanes_flags``). Each lane does the
    arithmetic of its range in ``tanh_reference`` (``_tanh_small`` in float32,
    subnormal-free: lanes below 2^-13 compute on 0 and keep x, their result;
    ``_tanh_mid`` in float64, only when some lane needs it).
    """
    _check_lane_arrays(a)
    sig = types.int64(a, types.intp)

    def codegen(context, builder, signature, args):
        b = builder
        i64, mask_ty = ir.IntType(64), ir.IntType(LANES)
        ptr = _lane_ptr(context, b, signature.args[0], args[0], args[1])
        x0 = b.load(ptr, align=4)
        ax = b.and_(b.bitcast(x0, _VI), _vi(_ABS))
        flags = _magnitude_flags(b, ax)  # tiny inputs are their own results
        tiny = b.icmp_unsigned("<", ax, _vi(_IDENT_BITS))
        # Rows whose lanes are all below 2^-13 (common: a neuron far from the inputs
        # is tiny in every episode) keep x as it is: skip the arithmetic.
        all_tiny = b.icmp_unsigned(
            "==", b.bitcast(tiny, mask_ty), ir.Constant(mask_ty, (1 << LANES) - 1)
        )
        entry = b.block
        work = b.append_basic_block("tanh_lanes_work")
        mid = b.append_basic_block("tanh_lanes_mid")
        join = b.append_basic_block("tanh_lanes_join")
        done = b.append_basic_block("tanh_lanes_done")
        b.cbranch(all_tiny, done, work)

        # [2^-13, 2^-4): _tanh_small on every lane
        b.position_at_end(work)
        big = b.icmp_unsigned(">=", ax, _vi(_SMALL_BITS))  # also inf and NaN
        x = b.select(b.or_(tiny, big), _vf(0.0), x0)
        x2 = b.fmul(x, x)
        c = b.fadd(b.fmul(_vf(_C9F), x2), _vf(_C7F))
        c = b.fadd(b.fmul(c, x2), _vf(_C5F))
        c = b.fadd(b.fmul(c, x2), _vf(_C3F))
        corr = b.fmul(x, b.fmul(x2, c))
        s = b.fadd(x, corr)
        r = b.fsub(corr, b.fsub(s, x))
        sb = b.bitcast(s, _VI)
        half_ulp = b.bitcast(b.sub(b.and_(sb, _vi(_EXP)), _vi(_TWO24)), _VF)
        bound = b.fadd(b.fmul(_vfabs(b, corr), _vf(_CORR_ERR)), b.fmul(_vfabs(b, x), _vf(_ABS_ERR)))
        near = b.fcmp_ordered("<=", _vfabs(b, b.fsub(_vfabs(b, r), half_ulp)), bound)
        pow2 = b.icmp_unsigned("==", b.and_(sb, _vi(_MANT)), _vi(0))
        small_suspect = b.and_(b.or_(near, pow2), b.not_(b.or_(tiny, big)))
        # the float64 range only if some lane is in [2^-4, 9.1) or NaN (saturated
        # lanes, common in strongly driven networks, just take +-1 below)
        sat = b.and_(big, b.icmp_unsigned(">=", ax, _vi(_SAT_BITS)))
        needs_mid = b.xor(big, b.and_(sat, b.icmp_unsigned("<=", ax, _vi(_EXP))))
        any_mid = b.icmp_unsigned("!=", b.bitcast(needs_mid, mask_ty), ir.Constant(mask_ty, 0))
        one = b.bitcast(b.or_(_vi(0x3F800000), b.and_(b.bitcast(x0, _VI), _vi(_SIGN))), _VF)
        work_end = b.block
        b.cbranch(any_mid, mid, join)

        # [2^-4, inf] and NaN: _tanh_mid in float64, +-1 from 9.1 on, NaN suspect
        b.position_at_end(mid)
        mid_y, mid_suspect = _emit_tanh_mid(b, x0, ax)
        mid_end = b.block
        b.branch(join)

        b.position_at_end(join)
        big_y = b.phi(_VF)
        big_y.add_incoming(one, work_end)  # every big lane saturated (or none)
        big_y.add_incoming(mid_y, mid_end)
        big_suspect = b.phi(mid_suspect.type)
        big_suspect.add_incoming(ir.Constant(mid_suspect.type, [0] * LANES), work_end)
        big_suspect.add_incoming(mid_suspect, mid_end)
        took_mid = b.phi(i64)  # for profiling: which ranges were computed
        took_mid.add_incoming(ir.Constant(i64, _COMPUTED_SMALL), work_end)
        took_mid.add_incoming(ir.Constant(i64, _COMPUTED_SMALL | _COMPUTED_MID), mid_end)
        suspect = b.or_(small_suspect, b.and_(big, big_suspect))
        y = b.select(big, big_y, s)
        b.store(b.select(b.or_(tiny, suspect), x0, y), ptr, align=4)
        mask = b.or_(b.zext(b.bitcast(suspect, mask_ty), i64), took_mid)
        join_end = b.block
        b.branch(done)

        b.position_at_end(done)
        result = b.phi(i64)
        result.add_incoming(ir.Constant(i64, 0), entry)
        result.add_incoming(mask, join_end)
        return b.or_(result, flags)

    return sig, codegen


def _emit_tanh_mid(b, x0, ax):
    """(float32 results, suspect mask) of the lanes with |x| >= 2^-4: ``_tanh_mid`` on
    a clamped to [2^-4, 9.1] (other lanes compute garbage), +-1 from 9.1 to inf,
    NaN suspect."""
    vl = ir.VectorType(ir.IntType(64), LANES)

    def cd(v):
        return _splat(_VD, float(v))

    def cl(v):
        return _splat(vl, int(v))

    a = b.fpext(b.bitcast(ax, _VF), _VD)
    a = b.select(b.fcmp_ordered("<", a, cd(2.0**-4)), cd(2.0**-4), a)
    a = b.select(b.fcmp_ordered(">", a, cd(9.1)), cd(9.1), a)
    z = b.fmul(cd(-2.0), a)
    kd = b.fadd(b.fmul(z, cd(_INV_LN2)), cd(_ROUND))
    k = b.bitcast(kd, vl)
    kd = b.fsub(kd, cd(_ROUND))
    r = b.fsub(b.fsub(z, b.fmul(kd, cd(_LN2_HI))), b.fmul(kd, cd(_LN2_LO)))
    p = b.fadd(b.fmul(cd(_E12), r), cd(_E11))
    for coef in (_E10, _E9, _E8, _E7, _E6, _E5, _E4, _E3, _E2, 1.0, 1.0):
        p = b.fadd(b.fmul(p, r), cd(coef))
    t = b.fmul(p, b.bitcast(b.shl(b.add(k, cl(1023)), cl(52)), _VD))
    y = b.fdiv(b.fsub(cd(1.0), t), b.fadd(cd(1.0), t))
    low = b.sub(b.and_(b.bitcast(y, vl), cl(_LOW29)), cl(_MID29))
    near = b.icmp_signed(
        "<=", b.select(b.icmp_signed("<", low, cl(0)), b.neg(low), low), cl(_SLACK)
    )
    sat = b.icmp_unsigned(">=", ax, _vi(_SAT_BITS))
    nan = b.icmp_unsigned(">", ax, _vi(_EXP))
    f = b.bitcast(b.select(sat, _vf(1.0), b.fptrunc(y, _VF)), _VI)
    f = b.bitcast(b.or_(f, b.and_(b.bitcast(x0, _VI), _vi(_SIGN))), _VF)  # x's sign
    suspect = b.or_(b.and_(near, b.not_(sat)), nan)
    return f, suspect


# Magnitude flags of a row, for choosing how to multiply by it (see ``_emit_mul_small``):
# TINY: some lane has 0 < |v| < 2^-63, so a product of two such rows can be subnormal;
# VERY_TINY: some lane has 0 < |v| < 2^-100, so even a product with a weight of
# magnitude >= 2^-26 can be; SUBNORMAL: some lane is subnormal. (Bits 16.. of the
# lanes_tanh / lanes_flags results; ``lanes_row_flags`` stores them shifted to 1, 2, 4.)
TINY = 1 << 16
VERY_TINY = 1 << 17
SUBNORMAL = 1 << 18
_COMPUTED_SMALL = 1 << 19  # (lanes_tanh: which ranges it computed, for profiling)
_COMPUTED_MID = 1 << 20
SUSPECTS = (1 << LANES) - 1


def _magnitude_flags(b, ax):
    """TINY | VERY_TINY | SUBNORMAL bits (as i64) of a row, from its lanes' |bits| ``ax``."""
    i64 = ir.IntType(64)
    nonzero = b.icmp_unsigned("!=", ax, _vi(0))
    out = ir.Constant(i64, 0)
    for bit, bound in ((TINY, 2.0**-63), (VERY_TINY, 2.0**-100), (SUBNORMAL, 2.0**-126)):
        below = b.and_(nonzero, b.icmp_unsigned("<", ax, _vi(int(F32(bound).view(np.uint32)))))
        anyb = b.icmp_unsigned(
            "!=", b.bitcast(below, ir.IntType(LANES)), ir.Constant(ir.IntType(LANES), 0)
        )
        out = b.or_(out, b.select(anyb, ir.Constant(i64, bit), ir.Constant(i64, 0)))
    return out


@intrinsic
def lanes_flags(typingctx, a, offset):
    """The ``TINY`` / ``VERY_TINY`` / ``SUBNORMAL`` bits of the row a[offset : offset + LANES]."""
    _check_lane_arrays(a)

    def codegen(context, builder, signature, args):
        ptr = _lane_ptr(context, builder, signature.args[0], args[0], args[1])
        ax = builder.and_(builder.bitcast(builder.load(ptr, align=4), _VI), _vi(_ABS))
        return _magnitude_flags(builder, ax)

    return types.int64(a, types.intp), codegen


@njit(inline="always", **_JIT)
def _finish_lanes(a, offset, mask):
    """Settle the lanes ``lanes_tanh`` left (bit j of mask = a[offset + j])."""
    for j in range(LANES):
        if (mask >> j) & 1:
            a[offset + j] = tanh_reference(a[offset + j])


@njit(**_JIT)
def tanh_inplace(a):
    """a[:] = tanh_reference(a) (contiguous float32 array), LANES at a time."""
    n = a.shape[0]
    full = n - n % LANES
    for o in range(0, full, LANES):
        mask = lanes_tanh(a, o) & SUSPECTS
        if mask:
            _finish_lanes(a, o, mask)
    for i in range(full, n):
        a[i] = tanh_reference(a[i])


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

    # sgemv_t (controller_blas.sgemv_t_row): 8 lanes per row at acc[lane * n + row].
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


# --------------------------------------------------------------------------
# Lockstep form: LANES state vectors at once
# --------------------------------------------------------------------------
#
# Every quantity is stored as rows of LANES floats, lane j = state vector j:
# a block's weights W[k * LANES + j] (row k = plan edge k; row E is all zero),
# its states X[r * LANES + j]. One row operation is one vector instruction.
#
# The product becomes a straight-line program over rows of an accumulator
# buffer Y, whose rows 0..N-1 are the neurons' sums (and, after tanh, the new
# state), followed by one row per extra sgemv_t lane, a zero row ZERO (never
# written) and a scratch row TMP. Each per-lane accumulator chain of the
# one-vector kernel is kept in its order; the first operation of a chain reads
# ZERO instead of a zeroed accumulator (the same +0). Instructions, int32
# words, row operands premultiplied by LANES (they are offsets):
#
#   FMA     d, a, b, c   Y[d] = fma(W[a], X[b], Y[c])         (vfmadd rows)
#   MULADD  d, a, b, c   Y[d] = Y[c] + W[a] * X[b]            (mulps+addps, CSR)
#   ADD     d, a, b, -   Y[d] = Y[a] + Y[b]                   (lane reduction)
#   MUL     d, a, b, -   Y[d] = W[a] * X[b]                   (C tail)
#
# The 8-lane reduction tree ((l0+l4)+(l1+l5))+((l2+l6)+(l3+l7)) keeps only the
# adds whose both operands exist: an absent lane is +0 and v + 0 == v (up to
# the sign of a zero sum, which no later operation can observe: products and
# sums of a nonzero value never depend on it, and -0 == +0 in the argmax).
# Chains are interleaved (all first operations, then all second ones, ...) so
# consecutive instructions do not wait on each other.

OP_FMA, OP_MULADD, OP_ADD, OP_MUL = range(4)
# meta: N, E, rows of Y, ZERO row, TMP row, then the instruction counts of
# the four sections (edge FMAs, edge MULADDs, ADDs, tail), each section of
# 4-word instructions in ``ops`` after the previous one.
_M_N, _M_E, _M_ROWS, _M_ZERO, _M_TMP, _M_FMA, _M_MULADD, _M_ADD, _M_TAIL = range(9)
_TREE = (0, 4, 1, 5, 2, 6, 3, 7)  # leaf order of the reduction tree


class LaneProgram(NamedTuple):
    """A network's product in lockstep form (see the notes above ``OP_FMA``).

    meta: int64[9]: N, E, rows of the accumulator buffer, ZERO row, TMP row,
        counts of edge-FMA, edge-MULADD, ADD and tail instructions.
    ops: int32[4 * total]: the instructions, section after section; tail
        instructions carry their opcode in the last word's high bits (see
        ``lanes_iteration``).
    edges: int32[2 * E]: (post, pre) of plan edge k, premultiplied by LANES
        (for the plasticity trace ``H[k] += Y[post] * X[pre]``).
    """

    meta: np.ndarray
    ops: np.ndarray
    edges: np.ndarray

    @property
    def n_rows(self) -> int:
        return int(self.meta[_M_ROWS])


def prepare_lanes(plan: MatvecPlan) -> LaneProgram:
    """The lockstep program of ``plan``: weights stay in plan order (row k = plan edge k)."""
    code = plan.code
    mode, n, e, e_fused, e_main, n_extra = (int(v) for v in code[:6])
    slot = code[_HEADER : _HEADER + 2 * e : 2].astype(np.int64)
    pre = code[_HEADER + 1 : _HEADER + 2 * e : 2].astype(np.int64)
    k_main = np.arange(e_main)  # edges summed in lane chains (the rest: sgemv_t's C tail)
    if mode == MODE_SEQUENTIAL:  # one chain per row, in plan (= ascending pre) order
        row, lane = slot, np.zeros(e, np.int64)
        kind = np.full(e, OP_MULADD)
    else:
        row, lane = slot[:e_main] % n, slot[:e_main] // n
        kind = np.where(k_main < e_fused, OP_FMA, OP_MULADD)

    # Y row of each (row, lane) chain: the row itself for the leftmost present
    # leaf of the row's reduction tree (the tree's result lands there), else
    # an extra row.
    present = np.zeros((n, N_LANES), dtype=bool)
    present[row, lane] = True
    chain_row = np.full((n, N_LANES), -1, dtype=np.int64)
    n_rows = n
    for i in np.flatnonzero(present.any(axis=1)):
        leaves = [j for j in _TREE if present[i, j]]
        chain_row[i, leaves[0]] = i
        for j in leaves[1:]:
            chain_row[i, j] = n_rows
            n_rows += 1
    zero, tmp = n_rows, n_rows + 1
    n_rows += 2

    # Edge instructions: each chain in plan order (ascending column), the
    # chains interleaved by rank (all first operations, then all second ...).
    dest = chain_row[row, lane]
    by_chain = np.argsort(dest, kind="stable")
    rank = np.empty(e_main, np.int64)
    if e_main:
        d_sorted = dest[by_chain]
        start = np.flatnonzero(np.r_[True, d_sorted[1:] != d_sorted[:-1]])
        rank[by_chain] = np.arange(e_main) - np.repeat(start, np.diff(np.r_[start, e_main]))
    src = np.where(rank == 0, zero, dest)
    edge_ops = np.stack([dest, k_main, pre[k_main], src], axis=1)
    sections = []
    for op in (OP_FMA, OP_MULADD):
        sel = np.flatnonzero(kind == op)
        sections.append(edge_ops[sel[np.lexsort((dest[sel], rank[sel]))]])

    # Reduction adds, level by level over all rows (pairs (l0,l4), (l1,l5), ...,
    # then their sums); a row without any input is set to +0.
    has_main = present.any(axis=1)
    tail_rows = set()
    if mode == MODE_SGEMV_T:
        tail_rows = {int(code[_HEADER + 2 * e + _TAIL_WIDTH * r]) for r in range(n_extra)}
    adds = [(i, zero, zero) for i in np.flatnonzero(~has_main) if int(i) not in tail_rows]
    levels = [[], [], []]
    for i in np.flatnonzero(present.sum(axis=1) > 1):
        nodes = [chain_row[i, j] for j in _TREE]  # -1: absent
        for level in levels:
            merged = []
            for a, b in zip(nodes[0::2], nodes[1::2], strict=True):
                if a >= 0 and b >= 0:
                    level.append((a, a, b))
                merged.append(a if a >= 0 else b)
            nodes = merged
    adds += levels[0] + levels[1] + levels[2]
    adds = np.array([(d, a, b, 0) for d, a, b in adds], np.int64).reshape(-1, 4)

    # The C tail of sgemv_t_4.c (as in matvec_f32_raw); absent weights read W
    # row E (zeros); the row's sum so far is ZERO if it had no lane chains.
    tail = []
    for r in range(n_extra if mode == MODE_SGEMV_T else 0):
        t = _HEADER + 2 * e + _TAIL_WIDTH * r
        i, j, mask = (int(v) for v in code[t : t + 3])
        wk = [int(code[t + 3 + c]) if mask & (1 << c) else e for c in range(3)]
        y_in = i if has_main[i] else zero
        if n - j == 1:
            tail.append((OP_FMA, i, wk[0], j, y_in))
            continue
        tail.append((OP_MUL, tmp, wk[1], j + 1, 0))
        tail.append((OP_FMA, tmp, wk[0], j, tmp))
        if n - j == 3:
            tail.append((OP_FMA, tmp, wk[2], j + 2, tmp))
        tail.append((OP_ADD, i, y_in, tmp, 0))
    # as offsets; the opcode goes in the high bits of the last word
    opcodes = np.array([t[0] for t in tail], np.int64)
    tail = np.array([t[1:] for t in tail], np.int64).reshape(-1, 4) * LANES
    tail[:, 3] |= opcodes << 24

    ops = np.concatenate([sections[0] * LANES, sections[1] * LANES, adds * LANES, tail])
    if ops.size and (ops.max() >= 2**31 or (ops[:, 3] & 0xFFFFFF).max() >= 2**24):
        raise ValueError("network too large for the lockstep program's int32 offsets")
    meta = np.array(
        [n, e, n_rows, zero, tmp, len(sections[0]), len(sections[1]), len(adds), len(tail)],
        dtype=np.int64,
    )
    edges = np.stack([plan.post.astype(np.int64), plan.pre.astype(np.int64)], axis=1) * LANES
    return LaneProgram(meta, ops.astype(np.int32).ravel(), edges.astype(np.int32).ravel())


def _lanes_codegen(emit, n_operands):
    """Codegen of ``d[do : do+LANES] = emit(a[ao : ...], ...)`` for (array, offset) pairs."""

    def codegen(context, builder, signature, vals):
        ptrs = [
            _lane_ptr(context, builder, signature.args[2 * m], vals[2 * m], vals[2 * m + 1])
            for m in range(n_operands + 1)
        ]
        loaded = [builder.load(p, align=4) for p in ptrs[1:]]
        builder.store(emit(builder, *loaded), ptrs[0], align=4)
        return context.get_dummy_value()

    return codegen


def _lanes_op3(name, doc, emit):
    @intrinsic
    def op(typingctx, d, do, a, ao, b, bo, c, co):
        _check_lane_arrays(d, a, b, c)
        i = types.intp
        return types.void(d, i, a, i, b, i, c, i), _lanes_codegen(emit, 3)

    op.__name__, op.__doc__ = name, doc
    return op


def _lanes_op2(name, doc, emit):
    @intrinsic
    def op(typingctx, d, do, a, ao, b, bo):
        _check_lane_arrays(d, a, b)
        i = types.intp
        return types.void(d, i, a, i, b, i), _lanes_codegen(emit, 2)

    op.__name__, op.__doc__ = name, doc
    return op


def _emit_fma(builder, a, b, c):
    fn = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(_VF, [_VF] * 3), f"llvm.fma.v{LANES}f32"
    )
    return builder.call(fn, [a, b, c])


# Subnormal numbers. The controller's states are often tiny (neurons far from the
# inputs: the developed weights are all near 1/8), so products, Hebbian products above
# all, often round to subnormals or have subnormal operands. On x86 cores a float32
# multiply, fma or subtract that produces a subnormal from normal operands, or a
# multiply or fma with a subnormal operand, takes a microcode assist (~100 cycles per
# instruction; measured here), while integer operations, fma with a normal result,
# float32 -> float64 conversion and double arithmetic on normal doubles do not. Two
# exact replacements for round(a * b) (the same bits for every input) avoid them:
#
# ``_emit_mul_small`` (a, b not subnormal): c = 2^-126 with the product's sign and
#   t = fma(a, b, c), a normal number. If |t| < 2^-125, the exact product p has
#   |p| < 2^-126 and t = c + RN(p) on the 2^-149 grid of [2^-126, 2^-125], so the bits
#   of |RN(p)| are bits(|t|) - bits(2^-126) (same exponent: the difference of the
#   mantissas; t = 2^-125 gives 2^-126, also right), with the sign or'ed in. Otherwise
#   a * b, with a replaced by 0 in the small lanes (a zero, not subnormal, product).
# ``_emit_mul_exact`` (any a, b): p = double(a) * double(b), exact and never subnormal;
#   |p| >= 2^-126: float(p), one rounding; |p| < 2^-126: the subnormal with the sign
#   and mantissa k = RN(p * 2^149) (round-half-even to an integer by adding and
#   subtracting 2^52), built from its bits (float(p) of small lanes converts 0 instead).
#
# They cost ~4x and ~8x a multiply, so kernels pick them per row from the rows'
# magnitude flags (``lanes_flags``): the plain multiply where no product can be
# subnormal.
_VD = ir.VectorType(ir.DoubleType(), LANES)


def _vd(value):
    return _splat(_VD, float(value))


def _emit_mul(builder, a, b):
    return builder.fmul(a, b)


# LLVM may rewrite select(m, x, op(select(m, 0, y))) into select(m, x, op(y)) (the
# inner select only matters where m is false), which would multiply the small lanes
# after all. The inner selects therefore test a copy of the mask passed through an
# empty inline asm statement (an opaque copy of an integer register, valid on every
# target), which the optimiser cannot relate to m.
_OPAQUE = ir.InlineAsm(ir.FunctionType(ir.IntType(32), [ir.IntType(32)]), "", "=r,0")


def _opaque_mask(builder, mask):
    i16, i32 = ir.IntType(LANES), ir.IntType(32)
    word = builder.call(_OPAQUE, [builder.zext(builder.bitcast(mask, i16), i32)])
    return builder.bitcast(builder.trunc(word, i16), mask.type)


def _emit_mul_small(builder, a, b):
    b_ = builder
    sign = b_.and_(b_.xor(b_.bitcast(a, _VI), b_.bitcast(b, _VI)), _vi(_SIGN))
    c = b_.bitcast(b_.or_(sign, _vi(0x00800000)), _VF)
    t = b_.and_(b_.bitcast(_emit_fma(b_, a, b, c), _VI), _vi(_ABS))
    small = b_.icmp_unsigned("<", t, _vi(0x01000000))  # |t| < 2^-125 (and not NaN)
    tiny = b_.bitcast(b_.or_(b_.sub(t, _vi(0x00800000)), sign), _VF)
    big = b_.fmul(b_.select(_opaque_mask(b_, small), _vf(0.0), a), b)
    return b_.select(small, tiny, big)


def _emit_mul_exact(builder, a, b):
    b_ = builder
    sign = b_.and_(b_.xor(b_.bitcast(a, _VI), b_.bitcast(b, _VI)), _vi(_SIGN))
    p = b_.fmul(b_.fpext(a, _VD), b_.fpext(b, _VD))
    fabs = cgutils.get_or_insert_function(
        b_.module, ir.FunctionType(_VD, [_VD]), f"llvm.fabs.v{LANES}f64"
    )
    ap = b_.call(fabs, [p])
    small = b_.fcmp_ordered("<", ap, _vd(2.0**-126))
    k = b_.fsub(b_.fadd(b_.fmul(ap, _vd(2.0**149)), _vd(2.0**52)), _vd(2.0**52))
    tiny = b_.bitcast(b_.or_(b_.fptosi(k, _VI), sign), _VF)
    big = b_.fptrunc(b_.select(_opaque_mask(b_, small), _vd(0.0), p), _VF)
    return b_.select(small, tiny, big)


lanes_fma = _lanes_op3("lanes_fma", "d = fma(a, b, c) per lane, single rounding", _emit_fma)
lanes_muladd = _lanes_op3(
    "lanes_muladd",
    "d = c + round(a * b) per lane (not fused)",
    lambda b, x, y, z: b.fadd(z, _emit_mul(b, x, y)),
)
lanes_muladd_small = _lanes_op3(
    "lanes_muladd_small",
    "``lanes_muladd``, the same bits, fast on subnormal products of non-subnormal operands",
    lambda b, x, y, z: b.fadd(z, _emit_mul_small(b, x, y)),
)
lanes_muladd_exact = _lanes_op3(
    "lanes_muladd_exact",
    "``lanes_muladd``, the same bits, fast on subnormal operands",
    lambda b, x, y, z: b.fadd(z, _emit_mul_exact(b, x, y)),
)
lanes_add = _lanes_op2("lanes_add", "d = a + b per lane", lambda b, x, y: b.fadd(x, y))
lanes_mul = _lanes_op2("lanes_mul", "d = round(a * b) per lane", _emit_mul)


@intrinsic
def lanes_column_sums(typingctx, out, src, offset, n_rows):
    """out[0:LANES] = sum over k < n_rows of float64(src[offset + k * LANES + lane]),
    accumulated in ascending k from 0.0 in registers (float64 out, float32 src)."""
    if not (isinstance(out, types.Array) and out.ndim == 1 and out.dtype == types.float64):
        raise TypingError(f"lanes_column_sums: out must be a 1-D float64 array, got {out}")
    _check_lane_arrays(src)
    sig = types.void(out, src, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        vd = ir.VectorType(ir.DoubleType(), LANES)
        total = cgutils.alloca_once_value(builder, ir.Constant(vd, [0.0] * LANES))
        data = context.make_array(signature.args[1])(context, builder, value=args[1]).data
        with cgutils.for_range(builder, args[3]) as loop:
            at = builder.add(args[2], builder.mul(loop.index, ir.Constant(ir.IntType(64), LANES)))
            row = builder.load(builder.bitcast(builder.gep(data, [at]), _VF.as_pointer()), align=4)
            builder.store(builder.fadd(builder.load(total), builder.fpext(row, vd)), total)
        dst = context.make_array(signature.args[0])(context, builder, value=args[0]).data
        builder.store(builder.load(total), builder.bitcast(dst, vd.as_pointer()), align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(**_JIT)
def aligned_zeros(n, dtype):
    """np.zeros(n, dtype) starting on a 64-byte boundary (a LANES row never straddles cache
    lines, which costs split loads and failed store forwarding)."""
    item = np.zeros(1, dtype).itemsize
    buf = np.zeros(n + 64 // item, dtype)
    start = ((-buf.ctypes.data) % 64) // item
    return buf[start : start + n]


@njit(**_JIT)
def lanes_row_flags(X, xo, n_rows, F, fo):
    """F[fo + r] = magnitude flags (1 TINY, 2 VERY_TINY, 4 SUBNORMAL) of row r of X, r < n_rows."""
    for r in range(n_rows):
        F[fo + r] = lanes_flags(X, xo + r * LANES) >> 16


@njit(inline="always", **_JIT)
def lanes_iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo):
    """One thinking iteration of LANES state vectors: Y[0:N rows] = tanh(W @ X) per lane.

    ops, meta: ``LaneProgram.ops`` / ``.meta``; W, X, Y: float32 arrays holding
    the block at offsets wo, xo, yo (rows of LANES floats; W has E + 1 rows,
    the last all zero; X and Y have ``meta[_M_ROWS]`` rows, row ZERO zero).
    Y must not be X. FX[fo + r]: magnitude flags of X's row r (``lanes_row_flags``);
    FY[fo + r] receives those of the new state.
    """
    k = 0
    for _ in range(meta[_M_FMA]):
        lanes_fma(Y, yo + ops[k], W, wo + ops[k + 1], X, xo + ops[k + 2], Y, yo + ops[k + 3])
        k += 4
    for _ in range(meta[_M_MULADD]):
        flags = FX[fo + (ops[k + 2] >> _LANE_SHIFT)]  # w * x subnormal only for tiny x
        if flags & 6 == 0:
            lanes_muladd(Y, yo + ops[k], W, wo + ops[k + 1], X, xo + ops[k + 2], Y, yo + ops[k + 3])
        elif flags & 4 == 0:
            lanes_muladd_small(
                Y, yo + ops[k], W, wo + ops[k + 1], X, xo + ops[k + 2], Y, yo + ops[k + 3]
            )
        else:
            lanes_muladd_exact(
                Y, yo + ops[k], W, wo + ops[k + 1], X, xo + ops[k + 2], Y, yo + ops[k + 3]
            )
        k += 4
    for _ in range(meta[_M_ADD]):
        lanes_add(Y, yo + ops[k], Y, yo + ops[k + 1], Y, yo + ops[k + 2])
        k += 4
    for _ in range(meta[_M_TAIL]):  # a few rows; opcode in the high bits of word 3
        d = yo + ops[k]
        c = ops[k + 3] & 0xFFFFFF
        op = ops[k + 3] >> 24
        if op == OP_FMA:
            lanes_fma(Y, d, W, wo + ops[k + 1], X, xo + ops[k + 2], Y, yo + c)
        elif op == OP_MUL:
            lanes_mul(Y, d, W, wo + ops[k + 1], X, xo + ops[k + 2])
        else:
            lanes_add(Y, d, Y, yo + ops[k + 1], Y, yo + ops[k + 2])
        k += 4
    for r in range(meta[_M_N]):
        o = yo + r * LANES
        mask = lanes_tanh(Y, o)
        FY[fo + r] = (mask >> 16) & 7
        if mask & SUSPECTS:
            _finish_lanes(Y, o, mask & SUSPECTS)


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
