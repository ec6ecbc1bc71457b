"""The reference's tanh, ``float32(glibc tanh(float64(x)))``, exact and fast.

``tanh_reference`` (one float32, njit), ``lanes_tanh`` (``LANES`` floats of a row at
once, an intrinsic), ``tanh_rows`` (many rows, by ranges: the lockstep kernels' form where
subnormals are fast), ``tanh_inplace`` (a whole array), and the magnitude flags of a row
(``lanes_flags``) that the lockstep kernels (lanes.py) use to choose how to multiply.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir

from ..._jit import intrinsic, lazy_module, njit
from .intrinsics import (
    _JIT,
    _VD,
    _VF,
    _VI,
    F32,
    HAS_AVX512,
    LANES,
    SLOW_SUBNORMALS,
    _bits_f32,
    _bits_f64,
    _check_lane_arrays,
    _f32_bits,
    _f64_bits,
    _lane_ptr,
    _libm_tanh,
    _splat,
    _vf,
    _vfabs,
    _vfma,
    _vi,
    stack_floats,
    stack_words,
)

types = lazy_module("numba.core.types")
cgutils = lazy_module("numba.core.cgutils")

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


@intrinsic
def lanes_tanh(typingctx, a, offset):
    """a[offset : offset + LANES] = tanh_reference(...) in place, except "suspect" lanes.

    Returns a bit mask: bit j (j < LANES) = lane j could not be settled (NaN, or too
    near a rounding midpoint: a few in a million) and is left unchanged for the
    caller to finish with ``tanh_reference``; bits ``TINY``, ``VERY_TINY`` and
    ``SUBNORMAL`` describe the results (see ``lanes_flags``). Each lane does the
    arithmetic of its range in ``tanh_reference``, each range only when some lane of
    the row is in it (``_tanh_small`` in float32, subnormal-free: the other lanes compute
    on 0; ``_tanh_mid`` in float64; lanes below 2^-13 keep x, their result).
    """
    _check_lane_arrays(a)
    sig = types.int64(a, types.intp)

    def codegen(context, builder, signature, args):
        b = builder
        i64, mask_ty = ir.IntType(64), ir.IntType(LANES)
        no_lanes = ir.Constant(mask_ty, 0)
        ptr = _lane_ptr(context, b, signature.args[0], args[0], args[1])
        x0 = b.load(ptr, align=4)
        ax = b.and_(b.bitcast(x0, _VI), _vi(_ABS))
        flags = _magnitude_flags(b, ax)  # tiny inputs are their own results
        tiny = b.icmp_unsigned("<", ax, _vi(_IDENT_BITS))
        big = b.icmp_unsigned(">=", ax, _vi(_SMALL_BITS))  # also inf and NaN
        small = b.not_(b.or_(tiny, big))
        # Rows whose lanes are all below 2^-13 (common: a neuron far from the inputs
        # is tiny in every episode) keep x as it is: skip the arithmetic.
        all_tiny = b.icmp_unsigned(
            "==", b.bitcast(tiny, mask_ty), ir.Constant(mask_ty, (1 << LANES) - 1)
        )
        entry = b.block
        work = b.append_basic_block("tanh_lanes_work")
        small_only = b.append_basic_block("tanh_lanes_small_only")
        some_big = b.append_basic_block("tanh_lanes_some_big")
        small_range = b.append_basic_block("tanh_lanes_small")
        after_small = b.append_basic_block("tanh_lanes_after_small")
        mid = b.append_basic_block("tanh_lanes_mid")
        join = b.append_basic_block("tanh_lanes_join")
        done = b.append_basic_block("tanh_lanes_done")
        b.cbranch(all_tiny, done, work)

        # no lane at or above 2^-4 (the common row: lanes tiny or small): the float32
        # range and the store, without the float64 range's tests, phis and selects
        b.position_at_end(work)
        any_big = b.icmp_unsigned("!=", b.bitcast(big, mask_ty), no_lanes)
        b.cbranch(any_big, some_big, small_only)

        b.position_at_end(small_only)
        if SLOW_SUBNORMALS:
            s_only, suspect_only = _emit_tanh_small(b, x0, small)
            b.store(b.select(b.or_(tiny, suspect_only), x0, s_only), ptr, align=4)
        else:  # the tiny lanes compute on x too: their s is x (see _emit_tanh_small)
            s_only, suspect_only = _emit_tanh_small(b, x0, small, zero_others=False)
            b.store(b.select(suspect_only, x0, s_only), ptr, align=4)
        mask_only = b.or_(_mask_word(b, suspect_only), ir.Constant(i64, _COMPUTED_SMALL))
        b.branch(done)

        # the float32 range only if some lane is in [2^-13, 2^-4) (rows of saturated
        # and tiny lanes, common under strong plasticity, skip it)
        b.position_at_end(some_big)
        b.cbranch(b.icmp_unsigned("!=", b.bitcast(small, mask_ty), no_lanes), small_range,
                  after_small)  # fmt: skip

        # [2^-13, 2^-4): _tanh_small on every lane (others compute on 0)
        b.position_at_end(small_range)
        s_small, suspect_small = _emit_tanh_small(b, x0, small)
        small_end = b.block
        b.branch(after_small)

        b.position_at_end(after_small)
        s = b.phi(_VF)
        s.add_incoming(x0, some_big)  # no small lane: s is not selected anywhere
        s.add_incoming(s_small, small_end)
        small_suspect = b.phi(small.type)
        small_suspect.add_incoming(ir.Constant(small.type, [0] * LANES), some_big)
        small_suspect.add_incoming(suspect_small, small_end)
        took_small = b.phi(i64)  # for profiling: which ranges were computed
        took_small.add_incoming(ir.Constant(i64, 0), some_big)
        took_small.add_incoming(ir.Constant(i64, _COMPUTED_SMALL), small_end)
        # the float64 range only if some lane is in [2^-4, 9.1) or NaN (saturated
        # lanes, common in strongly driven networks, just take +-1 below)
        sat = b.and_(big, b.icmp_unsigned(">=", ax, _vi(_SAT_BITS)))
        needs_mid = b.xor(big, b.and_(sat, b.icmp_unsigned("<=", ax, _vi(_EXP))))
        any_mid = b.icmp_unsigned("!=", b.bitcast(needs_mid, mask_ty), no_lanes)
        one = _signed_one(b, x0)
        after_small_end = b.block
        b.cbranch(any_mid, mid, join)

        # [2^-4, inf] and NaN: _tanh_mid in float64, +-1 from 9.1 on, NaN suspect
        b.position_at_end(mid)
        mid_y, mid_suspect = _emit_tanh_mid(b, x0, ax)
        mid_end = b.block
        b.branch(join)

        b.position_at_end(join)
        big_y = b.phi(_VF)
        big_y.add_incoming(one, after_small_end)  # every big lane saturated (or none)
        big_y.add_incoming(mid_y, mid_end)
        big_suspect = b.phi(mid_suspect.type)
        big_suspect.add_incoming(ir.Constant(mid_suspect.type, [0] * LANES), after_small_end)
        big_suspect.add_incoming(mid_suspect, mid_end)
        took_mid = b.phi(i64)
        took_mid.add_incoming(ir.Constant(i64, 0), after_small_end)
        took_mid.add_incoming(ir.Constant(i64, _COMPUTED_MID), mid_end)
        suspect = b.or_(small_suspect, b.and_(big, big_suspect))
        y = b.select(big, big_y, s)
        b.store(b.select(b.or_(tiny, suspect), x0, y), ptr, align=4)
        mask = b.or_(_mask_word(b, suspect), b.or_(took_small, took_mid))
        join_end = b.block
        b.branch(done)

        b.position_at_end(done)
        result = b.phi(i64)
        result.add_incoming(ir.Constant(i64, 0), entry)
        result.add_incoming(mask_only, small_only)
        result.add_incoming(mask, join_end)
        return b.or_(result, flags)

    return sig, codegen


# The same tanh by ranges, in passes over many rows (``tanh_rows``, below): a row's lanes
# usually mix ranges, and which ranges a row needs changes from row to row, so the one
# pass of ``lanes_tanh`` mispredicts its range branches (in Acrobot evaluations, most of
# its time went to them). A first pass settles the lanes that need no arithmetic and
# lists the rows that still need a range; then each range's arithmetic runs on its listed
# rows only, with no branch to guess. Each lane does the same arithmetic as in
# ``lanes_tanh``, so the bits are the same.


def _load_row(context, b, signature, args):
    """(pointer, x, |x|'s bits) of the row ``args[0][args[1] : args[1] + LANES]``."""
    ptr = _lane_ptr(context, b, signature.args[0], args[0], args[1])
    x0 = b.load(ptr, align=4)
    return ptr, x0, b.and_(b.bitcast(x0, _VI), _vi(_ABS))


def _lanes_mask(b, word):
    """The low LANES bits of an i64 ``word`` as a lane mask."""
    return b.bitcast(b.trunc(word, ir.IntType(LANES)), ir.VectorType(ir.IntType(1), LANES))


def _signed_one(b, x0):
    """+-1 with the signs of x0's lanes: the tanh from 9.1 on."""
    return b.bitcast(b.or_(_vi(0x3F800000), b.and_(b.bitcast(x0, _VI), _vi(_SIGN))), _VF)


def _mask_word(b, mask, shift=0):
    """A lane mask as the bits shift .. shift + LANES - 1 of an i64."""
    word = b.zext(b.bitcast(mask, ir.IntType(LANES)), ir.IntType(64))
    return b.shl(word, ir.Constant(word.type, shift)) if shift else word


@intrinsic
def lanes_tanh_settle(typingctx, a, offset):
    """The first pass of the tanh by ranges on a[offset : offset + LANES], in place: the
    lanes below 2^-13 keep x (their tanh), from 9.1 on (inf included) they become +-1; the
    others are left as they are. Returns which lanes are left: bit j for a lane of the
    float32 range [2^-13, 2^-4) (``lanes_tanh_small_lanes``), bit 16 + j for one of the
    float64 range [2^-4, 9.1) or NaN (``lanes_tanh_mid_lanes``). One branch: a row all
    below 2^-13 is left at once."""
    _check_lane_arrays(a)

    def codegen(context, builder, signature, args):
        b = builder
        ptr, x0, ax = _load_row(context, b, signature, args)
        # a row whose lanes are all below 2^-13 is its own tanh: skip it (common, e.g.
        # in CartPole networks, so this one branch is well predicted)
        all_tiny = b.icmp_unsigned(
            "==", _mask_word(b, b.icmp_unsigned("<", ax, _vi(_IDENT_BITS))),
            ir.Constant(ir.IntType(64), (1 << LANES) - 1)
        )  # fmt: skip
        entry = b.block
        with b.if_then(b.not_(all_tiny)):
            small = b.icmp_unsigned("<", b.sub(ax, _vi(_IDENT_BITS)),
                                    _vi(_SMALL_BITS - _IDENT_BITS))  # fmt: skip
            sat = b.icmp_unsigned("<=", b.sub(ax, _vi(_SAT_BITS)), _vi(_EXP - _SAT_BITS))
            mid = b.and_(b.icmp_unsigned(">=", ax, _vi(_SMALL_BITS)), b.not_(sat))
            one = _signed_one(b, x0)
            b.store(b.select(sat, one, x0), ptr, align=4)
            left = b.or_(_mask_word(b, small), _mask_word(b, mid, LANES))
            work = b.block
        lanes = b.phi(left.type)
        lanes.add_incoming(ir.Constant(left.type, 0), entry)
        lanes.add_incoming(left, work)
        return lanes

    return types.int64(a, types.intp), codegen


def _range_pass_intrinsic(name: str, doc: str, emit):
    """An intrinsic ``(a, offset, lanes) -> suspects``: ``emit(b, x0, ax, mask)`` gives
    (results, suspect mask) of the range's arithmetic, stored on the lanes of ``lanes``
    (a lane mask in an int64) that are not suspect; the suspects are returned, unchanged,
    for ``_finish_lanes``."""

    def range_pass(typingctx, a, offset, lanes):
        _check_lane_arrays(a)

        def codegen(context, builder, signature, args):
            b = builder
            ptr, x0, ax = _load_row(context, b, signature, args)
            mask = _lanes_mask(b, args[2])
            y, suspect = emit(b, x0, ax, mask)
            suspect = b.and_(suspect, mask)
            b.store(b.select(b.and_(mask, b.not_(suspect)), y, x0), ptr, align=4)
            return _mask_word(b, suspect)

        return types.int64(a, types.intp, types.int64), codegen

    range_pass.__name__ = name
    range_pass.__doc__ = doc
    return intrinsic(range_pass)


lanes_tanh_small_lanes = _range_pass_intrinsic(
    "lanes_tanh_small_lanes",
    "The float32 range's tanh (``_tanh_small``) on the given lanes of a row, in place.",
    lambda b, x0, ax, mask: _emit_tanh_small(b, x0, mask),
)
lanes_tanh_mid_lanes = _range_pass_intrinsic(
    "lanes_tanh_mid_lanes",
    "The float64 range's tanh (``_tanh_mid``) on the given lanes of a row, in place.",
    lambda b, x0, ax, mask: _emit_tanh_mid(b, x0, ax),
)


# Where the CPU can compress and expand vectors (AVX-512), the float64 range's arithmetic
# runs on packed lanes: a row of the float64 range has 3.5-9 such lanes on average in
# plastic Acrobot episodes, and the arithmetic of a row costs the same for 1 lane as for
# 16 (about 50 cycles on Zen 5). So its rows' lanes are packed, row after row, into
# consecutive floats (``lanes_pack_row``), computed 16 at a time by the range's pass
# (each lane the same arithmetic as in its row), and put back (``lanes_unpack_row``): the
# same bits.


def _avx512_lane_op(b, name, source, passthrough, mask):
    """The AVX-512 lane permutation ``llvm.x86.avx512.mask.<name>.v16f32`` (compress or
    expand) of ``source``, the lanes it leaves from ``passthrough``."""
    fnty = ir.FunctionType(_VF, [_VF, _VF, mask.type])
    fn = cgutils.get_or_insert_function(b.module, fnty, f"llvm.x86.avx512.mask.{name}.v16f32")
    return b.call(fn, [source, passthrough, mask])


def _popcount(b, word):
    fn = cgutils.get_or_insert_function(
        b.module, ir.FunctionType(word.type, [word.type]), f"llvm.ctpop.i{word.type.width}"
    )
    return b.call(fn, [word])


@intrinsic
def lanes_pack_row(typingctx, a, offset, lanes, packed, at):
    """packed[at : at + LANES] = a[offset : offset + LANES]'s lanes ``lanes`` (a lane mask
    in an int64), compressed to the front, then +0 (which the next row's lanes overwrite);
    returns how many lanes that is. AVX-512 only (``HAS_AVX512``)."""
    _check_lane_arrays(a, packed)

    def codegen(context, builder, signature, args):
        b = builder
        a_, o_, lanes_, p_, at_ = args
        x0 = b.load(_lane_ptr(context, b, signature.args[0], a_, o_), align=4)
        mask = _lanes_mask(b, lanes_)
        front = _avx512_lane_op(b, "compress", x0, _vf(0.0), mask)  # the rest: +0
        b.store(front, _lane_ptr(context, b, signature.args[3], p_, at_), align=4)
        return _popcount(b, b.and_(lanes_, ir.Constant(lanes_.type, _LANE_BITS)))

    return types.int64(a, types.intp, types.int64, packed, types.intp), codegen


@intrinsic
def lanes_unpack_row(typingctx, a, offset, lanes, packed, at):
    """The inverse of ``lanes_pack_row``: a[offset : offset + LANES]'s lanes ``lanes`` take
    packed[at], packed[at + 1], ... in order, the others keep their values; returns how
    many lanes that is. AVX-512 only."""
    _check_lane_arrays(a, packed)

    def codegen(context, builder, signature, args):
        b = builder
        a_, o_, lanes_, p_, at_ = args
        ptr = _lane_ptr(context, b, signature.args[0], a_, o_)
        x0 = b.load(ptr, align=4)
        front = b.load(_lane_ptr(context, b, signature.args[3], p_, at_), align=4)
        b.store(_avx512_lane_op(b, "expand", front, x0, _lanes_mask(b, lanes_)), ptr, align=4)
        return _popcount(b, b.and_(lanes_, ir.Constant(lanes_.type, _LANE_BITS)))

    return types.int64(a, types.intp, types.int64, packed, types.intp), codegen


def _emit_tanh_small(b, x0, small, zero_others=True):
    """(float32 results, suspect mask) of ``_tanh_small`` on the lanes ``small``; the
    others compute on 0 (subnormal-free; their results are not used), or, without
    ``zero_others`` (where subnormal arithmetic is fast), on x0 itself: below 2^-13 that
    gives s = x0 exactly (|corr| < |x|^3 / 3 < ulp(x) / 12, or 0 when x^2 underflows), the
    lane's result, once s carries x0's sign (-0 + corr is +0)."""
    x = b.select(small, x0, _vf(0.0)) if zero_others else x0
    x2 = b.fmul(x, x)
    # Horner with fma: fewer roundings than _tanh_small's, inside the same bound
    c = _vfma(b, _vf(_C9F), x2, _vf(_C7F))
    c = _vfma(b, c, x2, _vf(_C5F))
    c = _vfma(b, c, x2, _vf(_C3F))
    corr = b.fmul(x, b.fmul(x2, c))
    s = b.fadd(x, corr)
    r = b.fsub(corr, b.fsub(s, x))
    if not zero_others:  # tanh is odd; s has x's sign already unless x is -0
        s = b.bitcast(b.or_(b.bitcast(s, _VI), b.and_(b.bitcast(x, _VI), _vi(_SIGN))), _VF)
    sb = b.bitcast(s, _VI)
    half_ulp = b.bitcast(b.sub(b.and_(sb, _vi(_EXP)), _vi(_TWO24)), _VF)
    bound = b.fadd(b.fmul(_vfabs(b, corr), _vf(_CORR_ERR)), b.fmul(_vfabs(b, x), _vf(_ABS_ERR)))
    near = b.fcmp_ordered("<=", _vfabs(b, b.fsub(_vfabs(b, r), half_ulp)), bound)
    pow2 = b.icmp_unsigned("==", b.and_(sb, _vi(_MANT)), _vi(0))
    return s, b.and_(b.or_(near, pow2), small)


def _emit_exp_poly(b, r, cd):
    """_tanh_mid's degree-12 polynomial of exp(r) by Estrin's scheme with fma: a chain of
    4 fmas after r^8 instead of Horner's 12 (the rows' tanh is latency-bound), with no
    more roundings per term; inside _tanh_mid's bound (every float32 in [2^-4, 9.1] of
    either sign checked against glibc, see tests/test_controller.py)."""
    coefs = (1.0, 1.0, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12)
    r2 = b.fmul(r, r)
    r4 = b.fmul(r2, r2)
    r8 = b.fmul(r4, r4)
    pairs = [_vfma(b, cd(coefs[k + 1]), r, cd(coefs[k])) for k in range(0, 12, 2)]
    pairs.append(cd(coefs[12]))
    quads = [_vfma(b, pairs[k + 1], r2, pairs[k]) for k in range(0, 6, 2)] + [pairs[6]]
    octs = [_vfma(b, quads[1], r4, quads[0]), _vfma(b, quads[3], r4, quads[2])]
    return _vfma(b, octs[1], r8, octs[0])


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
    p = _emit_exp_poly(b, r, cd)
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


# Magnitude flags of a row, for choosing how to multiply by it (see lanes.py's
# ``_emit_mul_small``):
# TINY: some lane has 0 < |v| < 2^-63, so a product of two such rows can be subnormal;
# VERY_TINY: some lane has 0 < |v| < 2^-100, so even a product with a weight of
# magnitude >= 2^-26 can be; SUBNORMAL: some lane is subnormal. (Bits 16.. of the
# lanes_tanh / lanes_flags results; ``lanes_row_flags`` (lanes.py) stores them shifted
# to 1, 2, 4.) Computed only where ``SLOW_SUBNORMALS``; elsewhere they are 0.
TINY = 1 << 16
VERY_TINY = 1 << 17
SUBNORMAL = 1 << 18
_COMPUTED_SMALL = 1 << 19  # (lanes_tanh: which ranges it computed, for profiling)
_COMPUTED_MID = 1 << 20
_LANE_BITS = (1 << LANES) - 1  # every lane's bit of a lane mask in an int64
SUSPECTS = _LANE_BITS  # (lanes_tanh's result: the lanes left for _finish_lanes)


def _magnitude_flags(b, ax):
    """TINY | VERY_TINY | SUBNORMAL bits (as i64) of a row, from its lanes' |bits| ``ax``;
    0 where subnormal products are fast (``SLOW_SUBNORMALS`` False): the flags only pick
    the subnormal-safe forms (the same bits), which such a CPU never needs, and computing
    them cost about 15% of a CartPole evaluation there (most rows are all tiny, and the
    flags were then most of the tanh's work)."""
    i64 = ir.IntType(64)
    if not SLOW_SUBNORMALS:
        return ir.Constant(i64, 0)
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


_TANH_CHUNK = 256  # rows per round of tanh_rows' passes (16 KiB of states: in the L1 cache)
_PACKED_FLOATS = (_TANH_CHUNK + 1) * LANES  # a round's lanes, and one row written past them


@njit(inline="always", **_JIT)
def _tanh_mid_packed(Y, mid, n_mid, packed):
    """The float64 range's tanh of the lanes listed in ``mid[:n_mid]`` (words (offset <<
    LANES) | lanes, as tanh_rows lists them), packed 16 to a pass through ``packed``."""
    n = 0
    for j in range(n_mid):
        n += lanes_pack_row(Y, mid[j] >> LANES, mid[j] & _LANE_BITS, packed, n)
    for at in range(0, n, LANES):  # the pass's lanes: the first n - at
        suspects = lanes_tanh_mid_lanes(packed, at, (1 << min(LANES, n - at)) - 1)
        if suspects:
            _finish_lanes(packed, at, suspects)
    n = 0
    for j in range(n_mid):
        n += lanes_unpack_row(Y, mid[j] >> LANES, mid[j] & _LANE_BITS, packed, n)


@njit(inline="always", **_JIT)
def tanh_rows(Y, yo, listed, count):
    """The tanh of ``count`` rows of Y in place: the rows at yo + listed[i] (offsets), or
    with ``listed`` None at yo + i LANES. The same bits as ``lanes_tanh`` row by row, by
    ranges (see the notes above ``lanes_tanh_settle``): per round of rows, a pass settles
    the lanes that need no arithmetic and lists, without a branch, the rows that have lanes
    of the float32 or the float64 range; then each range's arithmetic runs on its list (the
    float64 range's on its lanes packed 16 to a pass, where the CPU has AVX-512). The
    magnitude flags are not computed (only ``SLOW_SUBNORMALS`` kernels read them)."""
    small = stack_words(_TANH_CHUNK)  # (offset << LANES) | lanes, one word per listed row
    mid = stack_words(_TANH_CHUNK)
    packed = stack_floats(_PACKED_FLOATS)  # the float64 range's lanes, packed
    for start in range(0, count, _TANH_CHUNK):
        n_small = n_mid = 0
        for i in range(start, min(start + _TANH_CHUNK, count)):
            o = yo + (i * LANES if listed is None else listed[i])
            lanes = lanes_tanh_settle(Y, o)
            if lanes == 0:  # (the row all below 2^-13 in particular: that branch, merged)
                continue
            small[n_small] = (o << LANES) | (lanes & _LANE_BITS)
            n_small += (lanes & _LANE_BITS) != 0
            mid[n_mid] = (o << LANES) | (lanes >> LANES)
            n_mid += lanes > _LANE_BITS
        for j in range(n_small):
            o = small[j] >> LANES
            suspects = lanes_tanh_small_lanes(Y, o, small[j] & _LANE_BITS)
            if suspects:
                _finish_lanes(Y, o, suspects)
        if HAS_AVX512:  # the rows' lanes packed, 16 to a pass (see lanes_pack_row)
            _tanh_mid_packed(Y, mid, n_mid, packed)
        else:
            for j in range(n_mid):
                o = mid[j] >> LANES
                suspects = lanes_tanh_mid_lanes(Y, o, mid[j] & _LANE_BITS)
                if suspects:
                    _finish_lanes(Y, o, suspects)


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


@njit(**_JIT)
def tanh_inplace_by_ranges(a):
    """``tanh_inplace`` by ``tanh_rows``' passes (the same bits)."""
    n = a.shape[0]
    full = n - n % LANES
    tanh_rows(a, 0, None, full // LANES)
    for i in range(full, n):
        a[i] = tanh_reference(a[i])
