"""Where each term of ``W @ x`` lands inside OpenBLAS's float32 ``sgemv``.

NumPy's ``W @ x`` for a float32 (N, N) W and float32 (N,) x calls
``cblas_sgemv`` (numpy/_core/src/umath/matmul.c.src, ``FLOAT_gemv``), and the
memory order of W decides the kernel. The reference's W is C-contiguous
(``np.zeros((N, N)); W[post, pre] = w``): ``cblas_sgemv(ColMajor, Trans, ...)``
-> ``sgemv_t`` (kernel/x86_64/sgemv_t_4.c): every y[i] is a blocked dot product
of row i with x. (A Fortran-ordered W would run ``sgemv_n``, which sums in
another order; the golden episodes rule it out, and it is not modelled here.)

The kernel comes from KERNEL.HASWELL (included by KERNEL.SKYLAKEX); NumPy
2.4.6 bundles OpenBLAS 0.3.31, core "SkylakeX", whose sgemv_t sources equal
those of 0.3.29 and 0.3.34. ``interface/gemv.c`` first sets y = 0 (beta = 0) and
runs single-threaded while m * n < 115200 * 4 (N <= 678). N = 1 never reaches
gemv: NumPy's matmul takes its ``scalar_out`` branch (``FLOAT_dot``, one
``sdot``), which is just the rounded product.

Each kernel path reduces to a per-row recipe over the row's *columns* j (zero
entries change nothing; see below), ``sgemv_t_row``:

1. Eight float32 accumulators ("lanes") start at +0.
2. Columns ``j < rem_start`` are visited in ascending j; column j goes to lane
   ``lanes[j]`` with ``acc = fma(w, x, acc)`` if the row is ``fused`` (vfmadd
   kernels) else ``acc = acc + round(w * x)`` (mulps + addps kernels).
3. The lanes combine through the fixed tree
   ``((l0 + l4) + (l1 + l5)) + ((l2 + l6) + (l3 + l7))``.
   Adding an unused (+0) lane is exact, so narrower trees (4 lanes, or a
   kernel's own ad-hoc sum) are written as this tree with some lanes unused.
4. The remaining ``N - rem_start`` (0..3) columns are added by the compiled C
   tail of ``sgemv_t_4.c`` (GCC contracted ``a*b + c`` into FMAs there):
   1 column:  y = fma(a0, x0, y)
   2 columns: y = y + fma(a0, x0, a1 * x1)
   3 columns: y = y + fma(a2, x2, fma(a0, x0, a1 * x1))

Why zero entries can be dropped: fma(0, x, acc) == acc and acc + 0 == acc for
every finite x and acc != -0; the accumulators start at +0 and a
round-to-nearest sum can only be -0 if both operands are -0 (or an fma's exact
result underflows to -0), so the sparse recipes, run over the edges of a row
only, reproduce the dense product, including +0 for rows without edges, up to
the sign of a zero (which no later step can observe: a nonzero sum or product
never depends on it, and -0 == +0 in the argmax). (A zero weight times an
infinite or NaN x would differ; the controller's x is finite.)

Every rule below was derived from the OpenBLAS sources and confirmed against
NumPy's ``W @ x`` on this machine (tests/test_controller.py).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

N_LANES = 8

# Largest N whose sgemv runs single-threaded (interface/gemv.c: m * n <
# 115200 * GEMM_MULTITHREAD_THRESHOLD(4)). Beyond it OpenBLAS splits the rows
# over threads (gemv_thread_t), which changes the row classes below.
MAX_DENSE_N = 678


def sgemv_t_row(n: int, i: int) -> tuple[bool, np.ndarray, int]:
    """C-ordered W: (fused, lanes, rem_start) of row i; lanes[j] for j < rem_start."""
    if not 1 <= n <= MAX_DENSE_N:
        raise ValueError(f"no sgemv_t model for N={n} (1..{MAX_DENSE_N})")
    if not 0 <= i < n:
        raise ValueError(f"row {i} out of range for N={n}")
    if n <= 8:
        return _sgemv_t_small_row(n, i)
    return _sgemv_t_generic_row(n, i)


def _sgemv_t_kernel(n: int, i: int):
    """Which kernel (code path) computes row i; rows of one kernel share a layout."""
    if n <= 8:
        return next(k for k, (rows, _, _) in enumerate(_SGEMV_T_SMALL[n]) if i in rows)
    n_4x4_rows = 4 * (n >> 2)
    if i < n_4x4_rows:
        return "4x4"
    return "4x2" if (n & 2) and i < n_4x4_rows + 2 else "4x1"


def _sgemv_t_generic_row(n: int, i: int) -> tuple[bool, np.ndarray, int]:
    """N >= 9: sgemv_t_4.c main path (``m`` = row length = n, ``n`` = rows = n).

    Columns: NB = n & -4 columns go through the block kernels, the last n & 3
    through the C tail (``m3``). Rows: groups of four through
    ``sgemv_kernel_4x4`` (sgemv_t_microk_haswell-4.c), then two through
    ``sgemv_kernel_4x2`` if n & 2, then one through ``sgemv_kernel_4x1`` if
    n & 1 (both in sgemv_t_4.c).
    """
    nb = n & -4  # (NB never reaches NBMAX = 4096 column blocks for N <= 678)
    # All three kernels first handle a lone 4-column block when NB & 4
    # ("testq $4"), then blocks of 8 / 16 columns.
    s = 4 if nb & 4 else 0
    j = np.arange(nb)
    kernel = _sgemv_t_kernel(n, i)
    if kernel == "4x4":
        # 4x4 (haswell): vfmadd231ps into one ymm per row. The lone 4-block
        # uses the low xmm (lanes 0..3); afterwards column j lands in ymm lane
        # (j - s) % 8 (the 8-block and both halves of each 16-block hit the
        # same register, in column order). Reduction: vextractf128 + vaddps
        # (lane k + lane k+4), then two vhaddps -> the 8-lane tree.
        lanes = np.where(j < s, j, (j - s) % 8)
        return True, lanes.astype(np.int8), nb
    if kernel == "4x2":
        # 4x2 (SSE): mulps + addps into one xmm per row; every 4-block hits
        # the same register, so column j lands in lane j % 4; two haddps give
        # (l0 + l1) + (l2 + l3) == the 8-lane tree with lanes 4..7 unused.
        return False, (j % 4).astype(np.int8), nb
    # 4x1 (SSE): mulps + addps, the loop alternates 4-blocks between xmm10
    # (lanes 0..3 here, also used by the lone 4-block) and xmm9 (lanes 4..7);
    # reduction addps xmm9 + xmm10 (lane k + lane k+4), then two haddps.
    block = (j - s) // 4
    lanes = np.where(j < s, j, j % 4 + 4 * (block % 2))
    return False, lanes.astype(np.int8), nb


# N <= 8 (and lda == m): sgemv_t_4.c hands the whole product to the
# ``sgemv_kernel_t_<N>`` kernels of sgemv_t_microk_skylakex_template.c. With
# only N <= 8 rows, only their tail branches run. Per N: (rows, fused, lane of
# each column), p_j = round(w_j x_j).
_SGEMV_T_SMALL: dict[int, list[tuple[range, bool, tuple[int, ...]]]] = {
    # FLOAT_dot -> sdot: y = p0.
    1: [(range(0, 1), False, (0,))],
    # t_2 tail: products, permutexvar even/odd, 256-bit add: p0 + p1.
    2: [(range(0, 2), False, (0, 4))],
    # t_3: rows 0,1 by the 2-row branch: hadd -> (p0 + p1) + (p2 + 0);
    # row 2 by the C line ``y += alpha*(a0*x0 + a1*x1 + a2*x2)``: 3-column tail.
    3: [(range(0, 2), False, (0, 4, 1)), (range(2, 3), False, ())],
    # t_4 4-row loop: column vectors c1..c4, (c1 + c2) + (c3 + c4).
    4: [(range(0, 4), False, (0, 4, 1, 5))],
    # t_5: rows 0..3 by the 4-row loop: mul then fmadd chain c1..c4;
    # row 4 by the C line ``y += r0 + r1 + r2 + r3 + r4`` (left to right).
    5: [(range(0, 4), True, (0,) * 5), (range(4, 5), False, (0,) * 5)],
    # t_6: rows 0..3: (p0 + (p1 + p2)) + (p3 + (p4 + p5)); rows 4,5: the C
    # loop ``y += ret8[i]`` (left to right).
    6: [(range(0, 4), False, (0, 4, 4, 1, 5, 5)), (range(4, 6), False, (0,) * 6)],
    # t_7: rows 0..3: ((p0 + p1) + (p4 + p5)) + ((p2 + p3) + p6); rows 4..6
    # left to right.
    7: [(range(0, 4), False, (0, 4, 2, 6, 1, 5, 3)), (range(4, 7), False, (0,) * 7)],
    # t_8 8-row loop: hadd tree ((p0 + p1) + (p2 + p3)) + ((p4 + p5) + (p6 + p7)).
    8: [(range(0, 8), False, (0, 4, 1, 5, 2, 6, 3, 7))],
}


def _sgemv_t_small_row(n: int, i: int) -> tuple[bool, np.ndarray, int]:
    _, fused, lanes = _SGEMV_T_SMALL[n][_sgemv_t_kernel(n, i)]
    return fused, np.array(lanes, dtype=np.int8), len(lanes)


@lru_cache(maxsize=64)
def sgemv_t_table(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sgemv_t_row`` for every row: fused[i], lane[i, j] int8 (-1 = tail column), rem_start[i].

    Cached per N; the arrays are read-only.
    """
    fused = np.zeros(n, dtype=bool)
    lane = np.full((n, n), -1, dtype=np.int8)
    rem_start = np.zeros(n, dtype=np.int64)
    layouts = {}  # one per kernel
    for i in range(n):
        kernel = _sgemv_t_kernel(n, i)
        if kernel not in layouts:
            layouts[kernel] = sgemv_t_row(n, i)
        f, lanes, r = layouts[kernel]
        fused[i] = f
        lane[i, :r] = lanes
        rem_start[i] = r
    for a in (fused, lane, rem_start):
        a.flags.writeable = False
    return fused, lane, rem_start
