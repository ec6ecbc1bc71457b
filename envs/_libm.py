"""The C math library's ``cos``, ``sin``, ``pow`` and ``powf``, callable from numba, opaque to LLVM.

gymnasium's classic-control physics calls ``numpy.cos``/``numpy.sin`` on float64
scalars (glibc ``cos``/``sin`` here) and squares with ``x**2`` on NumPy and
Python floats, which is C ``pow(x, 2.0)``.  ``pow(x, 2.0)`` is *not* always
``x * x``: glibc's ``pow`` misrounds about one argument in a thousand (an
exact square lying very close to a rounding midpoint), so a twin must call
the same ``pow``.

Inside numba that is harder than it looks: ``x ** 2`` becomes ``x * x`` and
LLVM rewrites ``llvm.pow(x, 2.0)`` to ``x * x`` as soon as it can see the
constant exponent, and with SVML installed numba would vectorise ``math.cos``
to a different implementation.  So the three functions are bound to private
symbol names (``morphoplast_libm_*``) that LLVM knows nothing about: a call
to them is a plain call into libm, never folded, contracted or vectorised.
``_jit.c_function`` registers the symbols with llvmlite when numba is first needed,
before any code that uses them is compiled or loaded from numba's cache, and the
ahead-of-time build defines them in C.
"""

from llvmlite import ir

from .._jit import c_function, intrinsic, lazy_module

types = lazy_module("numba.core.types")
cgutils = lazy_module("numba.core.cgutils")


def _register(name: str, c_type: str = "double", n_args: int = 1) -> str:
    """libm's ``name`` under the private symbol ``morphoplast_libm_<name>``."""
    return c_function(f"morphoplast_libm_{name}", name, c_type, n_args)


_COS = _register("cos")
_SIN = _register("sin")
_POW = _register("pow", n_args=2)
_POWF = _register("powf", "float", 2)


def _call_double(symbol: str, n_args: int, real=ir.DoubleType):
    """Codegen for ``double symbol(double, ...)`` (or ``float``); pure, so LLVM may still CSE
    repeated calls."""

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(real(), [real()] * n_args)
        fn = cgutils.get_or_insert_function(builder.module, fnty, symbol)
        fn.attributes.add("nounwind")
        fn.attributes.add("readnone")
        return builder.call(fn, args)

    return codegen


@intrinsic
def libm_cos(typingctx, x):
    """C ``cos(x)`` on float64 (what ``numpy.cos`` computes for a float64 scalar here)."""
    return types.float64(types.float64), _call_double(_COS, 1)


@intrinsic
def libm_sin(typingctx, x):
    """C ``sin(x)`` on float64 (what ``numpy.sin`` computes for a float64 scalar here)."""
    return types.float64(types.float64), _call_double(_SIN, 1)


@intrinsic
def libm_pow(typingctx, x, y):
    """C ``pow(x, y)``: what ``x ** y`` computes for NumPy/Python float64 scalars."""
    return types.float64(types.float64, types.float64), _call_double(_POW, 2)


@intrinsic
def libm_powf(typingctx, x, y):
    """C ``powf(x, y)``: what ``x ** 2`` computes for a NumPy float32 scalar (not ``x * x``:
    glibc's powf is not always correctly rounded)."""
    return types.float32(types.float32, types.float32), _call_double(_POWF, 2, ir.FloatType)
