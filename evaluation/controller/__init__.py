"""Bit-exact compiled controller: ``x <- tanh(W @ x)`` as the reference computes it
(spec sections 3, 8).

What the published reference computes in each thinking iteration (established
against ../shared/golden, see tests/test_controller.py):

* the sum ``W @ x``: NumPy float32 ``W @ x`` with W **C-ordered**, i.e.
  OpenBLAS ``sgemv_t`` (SkylakeX kernels; blas.py says where each term
  lands); for networks with N >= 256 and E < 16 N a sequential float32
  sum over a neuron's incoming edges in ascending presynaptic index
  (``uses_sequential_sum``);
* ``tanh`` in float64, rounded once to float32:
  ``np.float32(math.tanh(np.float64(s)))`` (glibc's tanh), NOT NumPy's
  float32 SIMD tanh. C order with this tanh reproduces every golden frozen
  and plastic episode and 99.7% of the non-stationary rows (the rest are
  not understood yet); F order, or NumPy's float32 tanh, each break some.

Nothing here depends on this machine's NumPy or BLAS: the sum is emulated from
the edge list with exact single-rounding ``llvm.fma`` where OpenBLAS fuses, and
``tanh_reference`` is exact by construction (see its docstring). The plain NumPy
version used by the gymnasium oracle (``matvec_tanh_numpy``) sums with
``sgemv_t_numpy``, a NumPy model of the same BLAS kernels (this machine's own
``W @ x`` is the reference's only on an OpenBLAS SkylakeX core:
``blas_is_the_reference``), and takes this machine's ``np.tanh``, which
``check_numpy_matches_reference`` verifies.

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

The modules, each readable on its own:

* ``intrinsics``: LLVM intrinsics (exact fma, bit casts, glibc tanh) and the
  helpers of the 16-wide vector code;
* ``tanh``: ``tanh_reference``, ``lanes_tanh``, ``tanh_inplace``, magnitude flags;
* ``blas``: where each term of ``W @ x`` lands inside OpenBLAS's ``sgemv_t``;
* ``plan``: ``MatvecPlan``, ``prepare_matvec`` and the one-vector kernels;
* ``lanes``: the lockstep form, ``prepare_lanes`` and the ``lanes_*`` operations;
* ``fast``: the opt-in fast form (``backend="fast"``): not the reference's bits;
* ``numpy_reference``: the NumPy references (``sgemv_t_numpy``, ``fma_f32_numpy``)
  and the checks of this machine's NumPy.
"""

from __future__ import annotations

from .blas import MAX_DENSE_N
from .fast import FastProgram, fast_iteration, prepare_fast, tanh_fast
from .intrinsics import LANES, fma_f32
from .lanes import (
    LaneProgram,
    aligned_zeros,
    lanes_column_sums,
    lanes_column_sums_add,
    lanes_hebbian_update,
    lanes_iteration,
    lanes_muladd,
    lanes_muladd2,
    lanes_muladd4,
    lanes_muladd_exact,
    lanes_muladd_guarded,
    lanes_muladd_small,
    lanes_row_flags,
    prepare_lanes,
)
from .numpy_reference import (
    REFERENCE_W_ORDER,
    NumpyMismatchError,
    blas_is_the_reference,
    check_numpy_matches_reference,
    dense_weights,
    fma_f32_numpy,
    matvec_numpy,
    matvec_tanh_numpy,
    sgemv_t_numpy,
    tanh_numpy,
)
from .plan import (
    MatvecPlan,
    matvec_f32,
    matvec_f32_raw,
    matvec_tanh,
    matvec_tanh_raw,
    prepare_matvec,
    restrict_plan,
    rows_reaching,
    uses_sequential_sum,
)
from .tanh import lanes_flags, lanes_tanh, tanh_inplace, tanh_reference

__all__ = [
    "LANES",
    "MAX_DENSE_N",
    "REFERENCE_W_ORDER",
    "FastProgram",
    "LaneProgram",
    "MatvecPlan",
    "NumpyMismatchError",
    "aligned_zeros",
    "blas_is_the_reference",
    "check_numpy_matches_reference",
    "dense_weights",
    "fast_iteration",
    "fma_f32",
    "fma_f32_numpy",
    "lanes_column_sums",
    "lanes_column_sums_add",
    "lanes_hebbian_update",
    "lanes_flags",
    "lanes_iteration",
    "lanes_muladd",
    "lanes_muladd2",
    "lanes_muladd4",
    "lanes_muladd_exact",
    "lanes_muladd_guarded",
    "lanes_muladd_small",
    "lanes_row_flags",
    "lanes_tanh",
    "matvec_f32",
    "matvec_f32_raw",
    "matvec_numpy",
    "matvec_tanh",
    "matvec_tanh_numpy",
    "matvec_tanh_raw",
    "prepare_fast",
    "prepare_lanes",
    "prepare_matvec",
    "restrict_plan",
    "rows_reaching",
    "sgemv_t_numpy",
    "tanh_fast",
    "tanh_inplace",
    "tanh_numpy",
    "tanh_reference",
    "uses_sequential_sum",
]
