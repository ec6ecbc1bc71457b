"""LLVM intrinsics and 16-wide vector helpers shared by the controller's kernels.

Exact single-rounding ``llvm.fma``, bit casts between floats and integers, glibc's
tanh under a private symbol, and the llvmlite helpers of the ``LANES``-wide vector
code (``tanh.lanes_tanh`` and the ``lanes_*`` row operations of lanes.py). Also the
numba options every controller kernel compiles with (``_JIT``).
"""

from __future__ import annotations

import os

import numpy as np
from llvmlite import ir

from ..._jit import c_function, intrinsic, lazy_module

types = lazy_module("numba.core.types")
cgutils = lazy_module("numba.core.cgutils")
errors = lazy_module("numba.core.errors")


F32 = np.float32
_JIT = {"cache": True, "error_model": "numpy"}  # every controller kernel's numba options
# ... and of the kernels that allocate nothing, called per step: without the runtime's
# reference counting, which would otherwise increment and decrement, atomically, the
# count of every array such a call receives or slices
_LEAF_JIT = _JIT | {"_nrt": False}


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


def _bitcast(src: str, dst: str, name: str):
    """The bits of a ``src`` (a numba type's name) as a ``dst``."""

    def cast(typingctx, x):
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], context.get_value_type(signature.return_type))

        return getattr(types, dst)(getattr(types, src)), codegen

    cast.__name__ = name
    return intrinsic(cast)


_f32_bits = _bitcast("float32", "int32", "_f32_bits")
_bits_f32 = _bitcast("int32", "float32", "_bits_f32")
_f64_bits = _bitcast("float64", "int64", "_f64_bits")
_bits_f64 = _bitcast("int64", "float64", "_bits_f64")

# glibc's tanh under a private symbol: ``math.tanh`` in numba is the same
# libm function today, but LLVM may constant-fold or (with SVML) vectorise a
# call it recognises; a call to an unknown symbol is always the real thing.
_TANH_SYMBOL = c_function("morphoplast_libm_tanh", "tanh")


@intrinsic
def _libm_tanh(typingctx, x):
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d]), _TANH_SYMBOL)
        return builder.call(fn, args)

    return types.float64(types.float64), codegen


# --------------------------------------------------------------------------
# LANES-wide vectors (llvmlite helpers of the lockstep kernels)
# --------------------------------------------------------------------------

LANES = 16  # lockstep width: one 512-bit register of float32
_LANE_SHIFT = 4  # row offset -> row: offset >> _LANE_SHIFT


def _cpuinfo(key: str) -> str | None:
    """The first line of /proc/cpuinfo that starts with ``key``; None where there is none."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((line for line in f if line.startswith(key)), None)
    except OSError:
        return None


def _subnormals_are_slow() -> bool:
    """Does a float32 product with subnormal operands or result cost a microcode assist
    (about 100 cycles) on this CPU? Intel cores: yes, so the kernels route products of
    tiny rows through the subnormal-safe forms (``lanes_muladd_small`` / ``_exact``: the
    same bits in more instructions). AMD cores take no assist (subnormals cost them a
    little, not 100 cycles), and the plain form is faster there (Acrobot plastic
    evaluations about 1.46x). ``MORPHOPLAST_SLOW_SUBNORMALS=1`` / ``=0`` sets the answer
    (e.g. to test the other kind of CPU's kernels; both give the same bits)."""
    forced = os.environ.get("MORPHOPLAST_SLOW_SUBNORMALS")
    if forced in ("0", "1"):
        return forced == "1"
    vendor = _cpuinfo("vendor_id")
    return vendor is None or "AuthenticAMD" not in vendor


def _has_avx512() -> bool:
    """Does this CPU have AVX-512F (its compress and expand instructions, which
    ``tanh.tanh_rows`` packs the lanes of many rows with)? ``MORPHOPLAST_AVX512=0`` turns
    their use off (the same bits either way)."""
    if os.environ.get("MORPHOPLAST_AVX512") == "0":
        return False
    return "avx512f" in (_cpuinfo("flags") or "").split()


# Compile-time constants of the kernels; numba's cache keys its entries on the CPU model,
# so a cache built on one kind of CPU is not reused on the other.
SLOW_SUBNORMALS = _subnormals_are_slow()
HAS_AVX512 = _has_avx512()
_VF = ir.VectorType(ir.FloatType(), LANES)
_VI = ir.VectorType(ir.IntType(32), LANES)
_VD = ir.VectorType(ir.DoubleType(), LANES)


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


def _vfma(builder, x, y, z):
    """x * y + z per lane with one rounding (llvm.fma on a float32 or float64 vector)."""
    name = f"llvm.fma.v{x.type.count}{'f64' if x.type.element == ir.DoubleType() else 'f32'}"
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(x.type, [x.type] * 3), name)
    return builder.call(fn, [x, y, z])


def _check_lane_arrays(*arrays):
    for a in arrays:
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float32):
            raise errors.TypingError(f"lane kernels take 1-D float32 arrays, got {a}")


def _lane_ptr(context, builder, aryty, ary, offset):
    """Pointer to the LANES floats ``ary[offset : offset + LANES]`` (no bounds check)."""
    data = context.make_array(aryty)(context, builder, value=ary).data
    return builder.bitcast(builder.gep(data, [offset]), _VF.as_pointer())


def _stack_array(name: str, dtype_name: str):
    """``name(size)``: a 1-D array of ``size`` (a compile-time constant) ``dtype_name``
    items on the calling kernel's stack: scratch that costs no allocation and no reference
    counting. It lives as long as the kernel's frame, so it must not leave the kernel (nor
    an inlined function's caller)."""

    def stack_array(typingctx, size):
        if not isinstance(size, types.IntegerLiteral):
            raise errors.TypingError(f"{name} takes a literal size")
        n = size.literal_value
        dtype = getattr(types, dtype_name)
        array_type = types.Array(dtype, 1, "C")

        def codegen(context, builder, signature, args):
            from numba.np.arrayobj import populate_array

            item = context.get_data_type(dtype)
            data = cgutils.alloca_once(builder, item, size=n)  # in the entry block
            ary = context.make_array(array_type)(context, builder)
            intp = context.get_value_type(types.intp)
            itemsize = ir.Constant(intp, context.get_abi_sizeof(item))
            populate_array(ary, data=data, shape=[ir.Constant(intp, n)], strides=[itemsize],
                           itemsize=itemsize, meminfo=None)  # fmt: skip
            return ary._getvalue()

        return array_type(size), codegen

    stack_array.__name__ = stack_array.__qualname__ = name
    return intrinsic(stack_array)


stack_words = _stack_array("stack_words", "int64")  # int64 scratch on the stack
stack_floats = _stack_array("stack_floats", "float32")  # float32 scratch on the stack
