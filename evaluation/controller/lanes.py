"""The lockstep form: ``LANES`` = 16 state vectors at once, stored ``[row, lane]``.

``prepare_lanes`` (Python, once per network) turns a ``MatvecPlan`` into a straight-line
program of row operations; ``lanes_iteration`` (njit) runs one thinking iteration of 16
state vectors with it, each lane doing exactly the operations of the one-vector kernel
(plan.py), so the results are the same bits. The row operations (``lanes_fma``,
``lanes_muladd`` and its subnormal-safe variants, ...) are intrinsics.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from llvmlite import ir

from ..._jit import intrinsic, lazy_module, njit
from .blas import N_LANES
from .intrinsics import (
    _JIT,
    _LANE_SHIFT,
    _LEAF_JIT,
    _VD,
    _VF,
    _VI,
    LANES,
    SLOW_SUBNORMALS,
    _check_lane_arrays,
    _lane_ptr,
    _splat,
    _vf,
    _vfabs,
    _vfma,
    _vi,
)
from .plan import _HEADER, _TAIL_WIDTH, MODE_SEQUENTIAL, MODE_SGEMV_T, MatvecPlan
from .tanh import (
    _ABS,
    _SIGN,
    SUSPECTS,
    _finish_lanes,
    lanes_flags,
    lanes_tanh,
    tanh_rows,
)

types = lazy_module("numba.core.types")
cgutils = lazy_module("numba.core.cgutils")
errors = lazy_module("numba.core.errors")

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
# ZERO instead of a zeroed accumulator (the same +0). Instructions, each one
# uint64 word of four row numbers (``_pack_ops``: one load instead of three or four
# int32 offsets, which made a loop of FMAs 25% faster in isolation, a CartPole thinking
# iteration 4-7%: the loops are bound by their loads):
#
#   FMA     d, a, b, c   Y[d] = fma(W[a], X[b], Y[c])         (vfmadd rows)
#   MULADD  d, a, b, c   Y[d] = Y[c] + W[a] * X[b]            (mulps+addps, CSR)
#   FUSED   d, a, b, c   Y[d] = Y[c] + W[a] * X[b]            (a reduction add
#                                                          with a one-product chain)
#   ADD     d, a, b, -   Y[d] = Y[a] + Y[b]                   (lane reduction)
#   MUL     d, a, b, -   Y[d] = W[a] * X[b]                   (C tail)
#
# In the two edge sections c is ZERO for the first operation of a chain and d
# otherwise; each section lists its chains' first operations first, and
# ``lanes_iteration`` runs those with a +0 constant for Y[ZERO] and the others
# with c = d, reading neither c nor ZERO (one load less per row operation).
#
# The 8-lane reduction tree ((l0+l4)+(l1+l5))+((l2+l6)+(l3+l7)) keeps only the
# adds whose both operands exist: an absent lane is +0 and v + 0 == v (up to
# the sign of a zero sum, which no later operation can observe: products and
# sums of a nonzero value never depend on it, and -0 == +0 in the argmax).
# Chains are interleaved (all first operations, then all second ones, ...) so
# consecutive instructions do not wait on each other.

OP_FMA, OP_MULADD, OP_ADD, OP_MUL = range(4)
# An instruction's word: d in bits 0-12, b 13-25, c 26-38 (rows of Y or X), a 39-63 (a
# row of W, or of Y in an ADD)
_ROW_BITS, _A_SHIFT = 13, 39
_ROW_MASK = np.uint64((1 << _ROW_BITS) - 1)
_B_SHIFT, _C_SHIFT = np.uint64(_ROW_BITS), np.uint64(2 * _ROW_BITS)
_TO_OFFSET = np.uint64(_LANE_SHIFT)  # row -> offset: row << _TO_OFFSET
# meta: N, E, rows of Y, ZERO row, TMP row, then the instruction counts of
# the sections (edge FMAs, edge MULADDs, ADDs, tail), then how many of the
# edge FMAs and of the edge MULADDs are first operations of their chains, the
# count of FUSED instructions, and the FUSED and the ADD counts of each of the
# reduction tree's 3 levels; ``ops`` holds the 4-word instructions in the
# order FMA, MULADD, then per level FUSED and ADD, then the tail.
_M_N, _M_E, _M_ROWS, _M_ZERO, _M_TMP, _M_FMA, _M_MULADD, _M_ADD, _M_TAIL = range(9)
_M_FMA_FIRST, _M_MULADD_FIRST, _M_FUSED = 9, 10, 11
_M_FUSED_LEVEL, _M_ADD_LEVEL = 12, 15  # per tree level: 3 counts each
_M_ROWS_COMPUTED = 18  # how many rows get a sum and tanh (listed after the instructions)
_M_ROWS_AT = 19  # where the rows program starts in ops (-1: none, see ``_row_groups_program``)
_TREE = (0, 4, 1, 5, 2, 6, 3, 7)  # leaf order of the reduction tree


class LaneProgram(NamedTuple):
    """A network's product in lockstep form (see the notes above ``OP_FMA``).

    meta: int64[20]: N, E, rows of the accumulator buffer, ZERO row, TMP row,
        counts of edge-FMA, edge-MULADD, ADD and tail instructions, of the
        edge FMAs and MULADDs that start a chain (listed first in their sections),
        of FUSED instructions, of FUSED and of ADD instructions per tree level,
        of the rows computed, and where the rows program starts (-1: none).
    ops: int32[2 * instructions + 4 * tail + computed rows + ...]: the instructions,
        section after section, each one uint64 word (``_pack_ops``) as two int32
        words; the tail's, four words each (offsets; the opcode in the last word's
        high bits, see ``lanes_iteration``); then the computed rows, ascending, as offsets;
        then, for a sequential plan on a CPU where subnormal products are fast, the
        rows program (``_row_groups_program``), which ``lanes_iteration`` runs instead.
    edges: int32[2 * E]: (post, pre) of plan edge k, premultiplied by LANES
        (for the plasticity trace ``H[k] += Y[post] * X[pre]``).
    """

    meta: np.ndarray
    ops: np.ndarray
    edges: np.ndarray

    @property
    def n_rows(self) -> int:
        return int(self.meta[_M_ROWS])


def prepare_lanes(plan: MatvecPlan, rows: np.ndarray | None = None) -> LaneProgram:
    """The lockstep program of ``plan``: weights stay in plan order (row k = plan edge k).

    rows: bool[N], the neurons whose state to compute (None: all); the others' rows of
    Y are not written. For a plan restricted to them (``restrict_plan``) whose rows are
    closed under predecessors (``rows_reaching``), no computed row reads another row.
    """
    code = plan.code
    mode, n, e, e_fused, e_main, n_extra = (int(v) for v in code[:6])
    computed = np.ones(n, dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
    if computed.shape != (n,) or not computed[plan.post].all():
        raise ValueError("rows must be a bool array of the N neurons covering every edge's post")
    slot = code[_HEADER : _HEADER + 2 * e : 2].astype(np.int64)
    pre = code[_HEADER + 1 : _HEADER + 2 * e : 2].astype(np.int64)
    edges = np.stack([plan.post.astype(np.int64), plan.pre.astype(np.int64)], axis=1) * LANES
    edges = edges.astype(np.int32).ravel()
    if mode == MODE_SEQUENTIAL and not SLOW_SUBNORMALS:
        return _rows_only_program(n, e, slot, pre, computed, edges)
    k_main = np.arange(e_main)  # edges summed in lane chains (the rest: sgemv_t's C tail)
    if mode == MODE_SEQUENTIAL:  # one chain per row, in plan (= ascending pre) order
        row, lane = slot, np.zeros(e, np.int64)
        kind = np.full(e, OP_MULADD)
    else:
        row, lane = slot[:e_main] % n, slot[:e_main] // n
        kind = np.where(k_main < e_fused, OP_FMA, OP_MULADD)

    # Y row of each (row, lane) chain: the row itself for the leftmost present
    # leaf of the row's reduction tree (the tree's result lands there), else
    # an extra row (numbered row by row, in tree order within a row).
    present = np.zeros((n, N_LANES), dtype=bool)
    present[row, lane] = True
    leaves = present[:, _TREE]
    first = leaves & (np.cumsum(leaves, axis=1) == 1)
    extra = leaves & ~first
    extra_row = n - 1 + np.cumsum(extra.ravel()).reshape(n, N_LANES)
    rows = np.broadcast_to(np.arange(n)[:, None], (n, N_LANES))
    tree_rows = np.where(first, rows, np.where(extra, extra_row, -1))  # -1: absent
    chain_row = np.empty((n, N_LANES), dtype=np.int64)
    chain_row[:, _TREE] = tree_rows
    n_rows = n + int(np.count_nonzero(extra))
    zero, tmp = n_rows, n_rows + 1
    n_rows += 2

    # Edge instructions: each chain in plan order (ascending column), the
    # chains interleaved by rank (all first operations, then all second ...;
    # so a section's first operations come first).
    dest = chain_row[row, lane]
    by_chain = np.argsort(dest, kind="stable")
    rank = np.empty(e_main, np.int64)
    if e_main:
        d_sorted = dest[by_chain]
        start = np.flatnonzero(np.r_[True, d_sorted[1:] != d_sorted[:-1]])
        rank[by_chain] = np.arange(e_main) - np.repeat(start, np.diff(np.r_[start, e_main]))
    src = np.where(rank == 0, zero, dest)
    edge_ops = np.stack([dest, k_main, pre[k_main], src], axis=1)

    # Reduction adds, level by level over all rows (pairs (l0,l4), (l1,l5), ...,
    # then their sums); a row without any input is set to +0. An add one of whose
    # operands is a chain of one operation (its single product) that no add has
    # written becomes one FUSED multiply-add in that chain's place:
    # Y[a] + fma(w, x, +0) == Y[a] + round(w * x) (up to the sign of a zero sum).
    # Each level's fused multiply-adds and plain adds run after the level below.
    has_main = present.any(axis=1)
    has_tail = np.zeros(n, dtype=bool)
    if mode == MODE_SGEMV_T:
        has_tail[code[_HEADER + 2 * e :: _TAIL_WIDTH][:n_extra]] = True
    unset = np.flatnonzero(~has_main & ~has_tail & computed)
    unset_adds = np.stack([unset, np.full_like(unset, zero), np.full_like(unset, zero)], 1)
    chain_ops = np.bincount(dest, minlength=n_rows)
    op_of_chain = np.full(n_rows, -1, np.int64)
    op_of_chain[dest[rank == 0]] = np.flatnonzero(rank == 0)
    written = np.zeros(n_rows, dtype=bool)  # by an add so far
    fused_ops, fused_by_level, adds_by_level = [], [], []
    nodes = tree_rows[present.sum(axis=1) > 1]
    for level in range(3):  # the tree's levels, each over all rows
        a_all, b_all = nodes[:, 0::2], nodes[:, 1::2]
        both = (a_all >= 0) & (b_all >= 0)
        a, b = a_all[both], b_all[both]
        single_b = ~written[b] & (chain_ops[b] == 1)
        single_a = ~single_b & ~written[a] & (chain_ops[a] == 1)
        fused, plain = [], ~(single_a | single_b)
        for sel, product, other in ((single_b, b, a), (single_a, a, b)):
            m = op_of_chain[product[sel]]
            fused.append(np.stack([a[sel], k_main[m], pre[k_main[m]], other[sel]], axis=1))
            fused_ops.append(m)
        fused_by_level.append(np.concatenate(fused))
        plain_adds = np.stack([a[plain], a[plain], b[plain]], axis=1)
        plain_adds = np.concatenate([unset_adds, plain_adds]) if level == 0 else plain_adds
        adds_by_level.append(np.c_[plain_adds, np.zeros(len(plain_adds), np.int64)])
        written[a] = True
        nodes = np.where(a_all >= 0, a_all, b_all)
    kept = np.ones(e_main, dtype=bool)
    kept[np.concatenate(fused_ops)] = False

    sections, firsts = [], []
    for op in (OP_FMA, OP_MULADD):
        sel = np.flatnonzero((kind == op) & kept)
        sections.append(edge_ops[sel[np.lexsort((dest[sel], rank[sel]))]])
        firsts.append(int(np.count_nonzero(rank[sel] == 0)))

    # The C tail of sgemv_t_4.c (as in plan.py's matvec_f32_raw); absent weights read W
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

    levels = zip(fused_by_level, adds_by_level, strict=True)
    reduction = [m for level in levels for m in level]  # each level's fused, adds
    if tail.size and (tail.max() >= 2**31 or (tail[:, 3] & 0xFFFFFF).max() >= 2**24):
        raise ValueError("network too large for the lockstep program's int32 offsets")
    n_fused, n_adds = [len(m) for m in fused_by_level], [len(m) for m in adds_by_level]
    counts = [len(sections[0]), len(sections[1]), sum(n_adds), len(tail), *firsts, sum(n_fused)]
    counts += [*n_fused, *n_adds, int(np.count_nonzero(computed))]
    packed = _pack_ops(np.concatenate([sections[0], sections[1], *reduction]))
    ops = np.concatenate([packed, tail.ravel(), np.flatnonzero(computed) * LANES])
    ops = ops.astype(np.int32)
    rows_at = -1
    if mode == MODE_SEQUENTIAL and not SLOW_SUBNORMALS:
        rows_at = ops.size
        ops = np.concatenate([ops, _row_groups_program(row, pre, computed)])
    meta = np.array([n, e, n_rows, zero, tmp, *counts, rows_at], dtype=np.int64)
    return LaneProgram(meta, ops, edges)


def _pack_ops(ops: np.ndarray) -> np.ndarray:
    """Instructions (rows d, a, b, c, one per row of ``ops``) as their uint64 words (see
    ``_ROW_BITS``), each as two int32 words (low, high) of the program."""
    ops = np.asarray(ops, np.int64).reshape(-1, 4)
    if ops.size and (ops[:, [0, 2, 3]].max() >> _ROW_BITS or ops[:, 1].max() >> 64 - _A_SHIFT):
        raise ValueError("network too large for the lockstep program's instruction words")
    words = ops[:, 0] | ops[:, 2] << _ROW_BITS | ops[:, 3] << 2 * _ROW_BITS | ops[:, 1] << _A_SHIFT
    return words.view(np.int32).astype(np.int64)


@njit(inline="always", **_JIT)
def _op_offsets(word):
    """(d, a, b, c) of an instruction word, as offsets (rows x LANES)."""
    d = (word & _ROW_MASK) << _TO_OFFSET
    b = ((word >> _B_SHIFT) & _ROW_MASK) << _TO_OFFSET
    c = ((word >> _C_SHIFT) & _ROW_MASK) << _TO_OFFSET
    a = (word >> np.uint64(_A_SHIFT)) << _TO_OFFSET
    return np.int64(d), np.int64(a), np.int64(b), np.int64(c)


def _rows_only_program(n, e, row, pre, computed, edges) -> LaneProgram:
    """``prepare_lanes`` of a sequential plan where subnormal products are fast: there
    ``lanes_iteration`` runs only the rows program, so the instruction sections (whose
    building was half of a GA evaluation's set-up) are left empty. A sequential plan has
    one chain per row, so no extra rows: the buffers hold the N rows, ZERO and TMP."""
    if e and (row.max() >= 2**31 // LANES or pre.max() >= 2**31 // LANES):
        raise ValueError("network too large for the lockstep program's int32 offsets")
    n_computed = int(np.count_nonzero(computed))
    listed = np.flatnonzero(computed) * LANES
    ops = np.concatenate([listed, _row_groups_program(row, pre, computed)]).astype(np.int32)
    meta = np.zeros(_M_ROWS_AT + 1, dtype=np.int64)
    meta[[_M_N, _M_E, _M_ROWS, _M_ZERO, _M_TMP]] = n, e, n + 2, n, n + 1
    meta[_M_ROWS_COMPUTED], meta[_M_ROWS_AT] = n_computed, listed.size
    return LaneProgram(meta, ops, edges)


def _rows_by_count(row: np.ndarray, pre: np.ndarray, computed: np.ndarray):
    """A sequential plan's computed rows in the order both rows programs list them, by
    edge count (stable, so ascending within a count: the jump on the count is predicted,
    and in ``_row_groups_program`` it is a group's loop invariant): (rows, their edge
    counts, their first edges, the pre of their edges in that order). The plan lists the
    edges row by row, each row's in its summation order (ascending pre), so row r's
    weights are the consecutive rows from its first edge on."""
    if np.any(np.diff(row) < 0):
        raise AssertionError("a sequential plan lists its edges row by row")
    counts = np.bincount(row, minlength=computed.size)
    first = np.cumsum(counts) - counts
    order = np.flatnonzero(computed)
    order = order[np.argsort(counts[order], kind="stable")]
    per_row = counts[order]
    return order, per_row, first[order], pre[np.repeat(first[order], per_row) + _ranks(per_row)]


def _ranks(per_row: np.ndarray) -> np.ndarray:
    """Each edge's rank within its row, for rows of ``per_row`` edges listed in turn."""
    return np.arange(per_row.sum()) - np.repeat(np.cumsum(per_row) - per_row, per_row)


def _row_words(headers: list[np.ndarray], per_row: np.ndarray, pres: np.ndarray) -> np.ndarray:
    """Each row's header words (``headers``: one array per word) followed by the pre of
    its ``per_row`` edges (``pres``, row after row)."""
    sizes = len(headers) + per_row
    at = np.cumsum(sizes) - sizes
    words = np.empty(int(sizes.sum()), np.int64)
    for m, header in enumerate(headers):
        words[at + m] = header
    words[np.repeat(at + len(headers), per_row) + _ranks(per_row)] = pres
    return words


def _rows_program(row: np.ndarray, pre: np.ndarray, computed: np.ndarray) -> np.ndarray:
    """A sequential plan's sums row by row (the fast form's, ``fast.fast_iteration``; the
    exact one runs them grouped, ``_row_groups_program``): for each computed row r, in
    ``_rows_by_count``'s order, the words (r, first edge of r, its edge count L) and the L
    edges' pre, as offsets."""
    order, per_row, first, pres = _rows_by_count(row, pre, computed)
    headers = [order * LANES, first * LANES, per_row]
    return _row_words(headers, per_row, pres * LANES).astype(np.int32)


def _row_groups_program(row: np.ndarray, pre: np.ndarray, computed: np.ndarray) -> np.ndarray:
    """A sequential plan's sums for ``_rows_iteration``: the rows of ``_rows_by_count``
    grouped by edge count; the number of groups, then per group its count L and its number
    of rows, then each of its rows' words (r, first edge of r) and the L edges' pre, as
    offsets. One switch on the count then serves the group's rows."""
    order, per_row, first, pres = _rows_by_count(row, pre, computed)
    words = _row_words([order * LANES, first * LANES], per_row, pres * LANES)
    sizes, n_rows = np.unique(per_row, return_counts=True)
    out, start = [np.array([sizes.size], np.int64)], 0
    for size, count in zip(sizes, n_rows, strict=True):
        end = start + int(count) * (2 + int(size))  # the group's words
        out += [np.array([size, count], np.int64), words[start:end]]
        start = end
    return np.concatenate(out).astype(np.int32)


_UNROLLED = 8  # rows of up to this many edges run straight-line code (no loop branch)


def _check_ops(name, ops):
    """A rows program must be a 1-D int32 array (a TypingError naming the kernel)."""
    if not (isinstance(ops, types.Array) and ops.ndim == 1 and ops.dtype == types.int32):
        raise errors.TypingError(f"{name}: ops must be a 1-D int32 array, got {ops}")


def _switch_on_count(b, n, straight, looped):
    """A row kernel's control flow: a switch on its edge count n jumps to the straight-line
    code ``straight(count)`` for n up to ``_UNROLLED``, to ``looped()`` beyond; both then
    continue after it."""
    done = b.append_basic_block("row_done")
    loop_block = b.append_basic_block("row_loop")
    switch = b.switch(n, loop_block)
    for count in range(_UNROLLED + 1):
        case = b.append_basic_block(f"row_{count}")
        switch.add_case(ir.Constant(n.type, count), case)
        b.position_at_end(case)
        straight(count)
        b.branch(done)
    b.position_at_end(loop_block)
    looped()
    b.branch(done)
    b.position_at_end(done)


def _named_intrinsic(typer, name: str, doc: str):
    """``intrinsic(typer)`` under ``name`` with ``doc`` (for the intrinsics a factory makes)."""
    typer.__name__ = typer.__qualname__ = name
    typer.__doc__ = doc
    return intrinsic(typer)


def _row_group_intrinsic(name: str, doc: str, shared: bool):
    """``lanes_row_group_sum``, or with ``shared`` ``lanes_row_group_sum_shared``: their
    codegen differs only in how an edge's weight is loaded."""

    def row_group_sum(typingctx, y, yo, w, wo, x, xo, ops, k, n, rows):
        _check_lane_arrays(y, w, x)
        _check_ops(name, ops)
        i = types.intp
        sig = types.void(y, i, w, i, x, i, ops, i, i, i)

        def codegen(context, builder, signature, args):
            b, i64 = builder, ir.IntType(64)
            y_, yo_, w_, wo_, x_, xo_, ops_, k_, n_, rows_ = args
            ty_y, ty_w, ty_x, ty_ops = (signature.args[m] for m in (0, 2, 4, 6))
            words = context.make_array(ty_ops)(context, b, value=ops_).data
            w_data = context.make_array(ty_w)(context, b, value=w_).data

            def word(at):
                return b.sext(b.load(b.gep(words, [at])), i64)

            def weight(first, j):  # edge j's weights of the LANES lanes, the row's from first
                if shared:  # one weight for every lane: one scalar load, broadcast
                    edge = b.ashr(first, ir.Constant(i64, _LANE_SHIFT))
                    wj = b.load(b.gep(w_data, [b.add(b.add(wo_, edge), j)]), align=4)
                    return b.shuffle_vector(
                        b.insert_element(ir.Constant(_VF, ir.Undefined), wj, ir.Constant(i64, 0)),
                        ir.Constant(_VF, ir.Undefined),
                        ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES),
                    )
                at = b.add(b.add(wo_, first), b.mul(j, ir.Constant(i64, LANES)))
                return b.load(_lane_ptr(context, b, ty_w, w_, at), align=4)

            def add_edge(at, first, j, total):  # total + round(w_j * x[xo + ops[at + 2 + j]])
                pre = word(b.add(b.add(at, ir.Constant(i64, 2)), j))
                xv = b.load(_lane_ptr(context, b, ty_x, x_, b.add(xo_, pre)), align=4)
                return b.fadd(total, b.fmul(weight(first, j), xv))

            def row_words(index, stride):  # (at, row, first) of the group's row ``index``
                at = b.add(k_, b.mul(index, stride))
                return at, word(at), word(b.add(at, ir.Constant(i64, 1)))

            def store(row, total):
                b.store(total, _lane_ptr(context, b, ty_y, y_, b.add(yo_, row)), align=4)

            def straight(count):  # the group's rows, each in straight-line code
                stride = ir.Constant(i64, 2 + count)
                with cgutils.for_range(b, rows_) as loop:
                    at, row, first = row_words(loop.index, stride)
                    total = _vf(0.0)  # the row's sum starts at +0, as the one-vector kernel's
                    for j in range(count):
                        total = add_edge(at, first, ir.Constant(i64, j), total)
                    store(row, total)

            def looped():
                stride = b.add(n_, ir.Constant(i64, 2))
                with cgutils.for_range(b, rows_) as loop:
                    at, row, first = row_words(loop.index, stride)
                    total = cgutils.alloca_once_value(b, _vf(0.0))
                    with cgutils.for_range(b, n_) as edge:
                        b.store(add_edge(at, first, edge.index, b.load(total)), total)
                    store(row, b.load(total))

            _switch_on_count(b, n_, straight, looped)
            return context.get_dummy_value()

        return sig, codegen

    return _named_intrinsic(row_group_sum, name, doc)


lanes_row_group_sum = _row_group_intrinsic(
    "lanes_row_group_sum",
    """For each of ``rows`` rows of n edges, their words at ops[k:] (``_row_groups_program``:
    the row r, its first edge f, the n edges' pre, all offsets):
    y[yo + r] = (((+0 + round(w[wo + f] x[xo + pre_0])) + round(w[wo + f + LANES] x[xo +
    pre_1])) + ...) per lane, the MULADD chain of one sequential row, its sum kept in
    registers. One switch on n per group picks straight-line code for n up to
    ``_UNROLLED``, a loop beyond.""",
    shared=False,
)
lanes_row_group_sum_shared = _row_group_intrinsic(
    "lanes_row_group_sum_shared",
    """``lanes_row_group_sum`` where every lane has the same weights, w[wo + f / LANES + j]
    for edge j (a frozen batch): a scalar load and a broadcast per edge instead of a row of
    LANES weights (one memory operation in three of the sum's, and the weights' cache
    footprint / LANES).""",
    shared=True,
)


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
    def op(typingctx, d, do, a, ao, b, bo, c, co):
        _check_lane_arrays(d, a, b, c)
        i = types.intp
        return types.void(d, i, a, i, b, i, c, i), _lanes_codegen(emit, 3)

    return _named_intrinsic(op, name, doc)


def _lanes_op2(name, doc, emit):
    def op(typingctx, d, do, a, ao, b, bo):
        _check_lane_arrays(d, a, b)
        i = types.intp
        return types.void(d, i, a, i, b, i), _lanes_codegen(emit, 2)

    return _named_intrinsic(op, name, doc)


# Subnormal numbers. The controller's states are often tiny (neurons far from the
# inputs: the developed weights are all near 1/8), so products, Hebbian products above
# all, often round to subnormals or have subnormal operands. On Intel cores a float32
# multiply, fma or subtract that produces a subnormal from normal operands, or a
# multiply or fma with a subnormal operand, takes a microcode assist (~100 cycles per
# instruction; measured on the Xeon; AMD's Zen 5 takes none, an underflowing vector
# multiply-add costs it about 3x a normal one, see ``intrinsics._subnormals_are_slow``),
# while integer operations, fma with a normal result,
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
    t = b_.and_(b_.bitcast(_vfma(b_, a, b, c), _VI), _vi(_ABS))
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


lanes_fma = _lanes_op3("lanes_fma", "d = fma(a, b, c) per lane, single rounding", _vfma)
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


def _emit_trace_sum(b, c, *rows):
    """(((c + round(r0 r1)) + round(r2 r3)) + ...): the trace's products in turn."""
    for x, y in zip(rows[::2], rows[1::2], strict=True):
        c = b.fadd(c, _emit_mul(b, x, y))
    return c


@intrinsic
def lanes_muladd2(typingctx, d, do, c, co, a1, ao1, b1, bo1, a2, ao2, b2, bo2):
    """d = (c + round(a1 * b1)) + round(a2 * b2) per lane: two ``lanes_muladd`` in a row
    (the same bits), every operand loaded first and d stored once. The Hebbian trace of
    two thinking iterations, which would otherwise store and reload each edge's trace
    between them (the compiler cannot keep it in a register: it cannot tell that the
    states read between them are not the trace)."""
    _check_lane_arrays(d, c, a1, b1, a2, b2)
    i = types.intp
    return types.void(d, i, c, i, a1, i, b1, i, a2, i, b2, i), _lanes_codegen(_emit_trace_sum, 5)


@intrinsic
def lanes_muladd4(
    typingctx, d, do, c, co, a1, ao1, b1, bo1, a2, ao2, b2, bo2, a3, ao3, b3, bo3, a4, ao4, b4,
    bo4
):  # fmt: skip
    """d = (((c + round(a1 * b1)) + round(a2 * b2)) + round(a3 * b3)) + round(a4 * b4) per
    lane: ``lanes_muladd2`` for four thinking iterations' trace products."""
    _check_lane_arrays(d, c, a1, b1, a2, b2, a3, b3, a4, b4)
    i = types.intp
    sig = types.void(d, i, c, i, a1, i, b1, i, a2, i, b2, i, a3, i, b3, i, a4, i, b4, i)
    return sig, _lanes_codegen(_emit_trace_sum, 9)


lanes_fma_first = _lanes_op2(
    "lanes_fma_first",
    "d = fma(a, b, +0) per lane (a chain's first FMA, its accumulator +0)",
    lambda b, x, y: _vfma(b, x, y, _vf(0.0)),
)
lanes_muladd_first = _lanes_op2(
    "lanes_muladd_first",
    "d = +0 + round(a * b) per lane (a chain's first MULADD, its accumulator +0)",
    lambda b, x, y: b.fadd(_vf(0.0), _emit_mul(b, x, y)),
)
lanes_add = _lanes_op2("lanes_add", "d = a + b per lane", lambda b, x, y: b.fadd(x, y))
lanes_mul = _lanes_op2("lanes_mul", "d = round(a * b) per lane", _emit_mul)


def _column_sums_intrinsic(name: str, doc: str, accumulate: bool):
    """``lanes_column_sums``, or with ``accumulate`` ``lanes_column_sums_add``: they differ
    only in where the sums start."""

    def column_sums(typingctx, out, src, offset, n_rows):
        if not (isinstance(out, types.Array) and out.ndim == 1 and out.dtype == types.float64):
            raise errors.TypingError(f"{name}: out must be a 1-D float64 array, got {out}")
        _check_lane_arrays(src)
        sig = types.void(out, src, types.intp, types.intp)

        def codegen(context, builder, signature, args):
            b, vd = builder, ir.VectorType(ir.DoubleType(), LANES)
            dst = context.make_array(signature.args[0])(context, b, value=args[0]).data
            dst = b.bitcast(dst, vd.as_pointer())
            start = b.load(dst, align=8) if accumulate else ir.Constant(vd, [0.0] * LANES)
            total = cgutils.alloca_once_value(b, start)
            data = context.make_array(signature.args[1])(context, b, value=args[1]).data
            with cgutils.for_range(b, args[3]) as loop:
                at = b.add(args[2], b.mul(loop.index, ir.Constant(ir.IntType(64), LANES)))
                row = b.load(b.bitcast(b.gep(data, [at]), _VF.as_pointer()), align=4)
                b.store(b.fadd(b.load(total), b.fpext(row, vd)), total)
            b.store(b.load(total), dst, align=8)
            return context.get_dummy_value()

        return sig, codegen

    return _named_intrinsic(column_sums, name, doc)


lanes_column_sums = _column_sums_intrinsic(
    "lanes_column_sums",
    """out[0:LANES] = sum over k < n_rows of float64(src[offset + k * LANES + lane]),
    accumulated in ascending k from 0.0 in registers (float64 out, float32 src).""",
    accumulate=False,
)
lanes_column_sums_add = _column_sums_intrinsic(
    "lanes_column_sums_add",
    """``lanes_column_sums`` from out's values instead of 0.0: out = ((out + row 0) + row 1)
    + ..., so that rows summed a chunk at a time give the bits of one sum over them all.""",
    accumulate=True,
)


@intrinsic
def lanes_hebbian_update(typingctx, p, h, w, absd, n_rows, decay, eta):
    """The published rule on n_rows rows of LANES (edge, lane) slots, every lane updating:
    p' = round(decay p) + round(eta h), w += p' - p, absd = |p' - p| (rollout's
    ``_rule_value`` and ``commit_update`` with ``on`` all ones: the same bits). decay, eta:
    LANES float32 factors per lane, loaded once: the loop that numba makes of the lanes
    reloads them per row (the stores may alias them) and tests the lanes' count."""
    _check_lane_arrays(p, h, w, absd, decay, eta)
    sig = types.void(p, h, w, absd, types.intp, decay, eta)

    def codegen(context, builder, signature, args):
        b, i64 = builder, ir.IntType(64)
        n_, ty = args[4], signature.args

        def row(m, at):  # pointer to row ``at`` of argument m
            return _lane_ptr(context, b, ty[m], args[m], b.mul(at, ir.Constant(i64, LANES)))

        neg_zero = _vf(-0.0)
        decay_v = b.load(row(5, ir.Constant(i64, 0)), align=4)
        eta_v = b.load(row(6, ir.Constant(i64, 0)), align=4)
        with cgutils.for_range(b, n_) as loop:
            k = loop.index
            pv, hv, wv = (b.load(row(m, k), align=4) for m in (0, 1, 2))
            p_new = b.fadd(_vfma(b, decay_v, pv, neg_zero), _vfma(b, eta_v, hv, neg_zero))
            delta = b.fsub(p_new, pv)
            b.store(p_new, row(0, k), align=4)
            b.store(b.fadd(wv, delta), row(2, k), align=4)
            b.store(_vfabs(b, delta), row(3, k), align=4)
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


@njit(**_LEAF_JIT)
def lanes_row_flags(X, xo, n_rows, F, fo):
    """F[fo + r] = magnitude flags (1 TINY, 2 VERY_TINY, 4 SUBNORMAL) of row r of X, r < n_rows;
    where subnormal products are plain (``SLOW_SUBNORMALS`` False) they are 0 and never
    read, and F is left as it is."""
    if not SLOW_SUBNORMALS:
        return
    for r in range(n_rows):
        F[fo + r] = lanes_flags(X, xo + r * LANES) >> 16


@njit(inline="always", **_JIT)
def lanes_muladd_guarded(flags, risky, d, do, a, ao, b, bo, c, co):
    """``lanes_muladd`` (d = a * b + c) in the form the operands' magnitude flags call
    for: the plain form unless ``flags & risky`` (a product may be subnormal), then the
    subnormal-safe ``_small`` or ``_exact`` form (the same bits). Where subnormals are
    fast (``SLOW_SUBNORMALS`` False) always the plain form, the flags unread."""
    if not SLOW_SUBNORMALS or flags & risky == 0:
        lanes_muladd(d, do, a, ao, b, bo, c, co)
    elif flags & 4 == 0:
        lanes_muladd_small(d, do, a, ao, b, bo, c, co)
    else:
        lanes_muladd_exact(d, do, a, ao, b, bo, c, co)


@njit(inline="always", **_JIT)
def lanes_iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo, shared_w=None):
    """One thinking iteration of LANES state vectors: Y[0:N rows] = tanh(W @ X) per lane.

    ops, meta: ``LaneProgram.ops`` / ``.meta``; W, X, Y: float32 arrays holding
    the block at offsets wo, xo, yo (rows of LANES floats; W has E + 1 rows,
    the last all zero; X and Y have ``meta[_M_ROWS]`` rows, row ZERO zero).
    Y must not be X. FX[fo + r]: magnitude flags of X's row r (``lanes_row_flags``);
    FY[fo + r] receives those of the new state. A program given ``rows`` writes those rows
    of Y only; a sequential plan's runs its rows program where products are plain.
    shared_w: float32[E], given when every lane has the weights w (a frozen batch): the rows
    program then reads them, not W (``lanes_row_group_sum_shared``); the other forms read W.
    """
    if not SLOW_SUBNORMALS and meta[_M_ROWS_AT] >= 0:
        _rows_iteration(ops, meta, W, wo, X, xo, Y, yo, FY, fo, shared_w)
        return
    n_words = meta[_M_FMA] + meta[_M_MULADD] + meta[_M_FUSED] + meta[_M_ADD]
    code = ops[: 2 * n_words].view(np.uint64)  # the instruction words
    # i unsigned: numba then indexes the words without its negative-index wraparound code,
    # which LLVM cannot prove away after the first loops (a constant, a compare and a
    # select from a stack slot per load)
    i, one = np.uint64(0), np.uint64(1)
    for _ in range(meta[_M_FMA_FIRST]):  # c = ZERO: the accumulator is +0
        d, a, b, _c = _op_offsets(code[i])
        lanes_fma_first(Y, yo + d, W, wo + a, X, xo + b)
        i += one
    for _ in range(meta[_M_FMA] - meta[_M_FMA_FIRST]):  # c = d
        d, a, b, _c = _op_offsets(code[i])
        lanes_fma(Y, yo + d, W, wo + a, X, xo + b, Y, yo + d)
        i += one
    zero = yo + meta[_M_ZERO] * LANES
    for _ in range(meta[_M_MULADD_FIRST]):  # c = ZERO
        d, a, b, _c = _op_offsets(code[i])
        flags = FX[fo + (b >> _LANE_SHIFT)]  # w * x subnormal only for tiny x
        if not SLOW_SUBNORMALS or flags & 6 == 0:
            lanes_muladd_first(Y, yo + d, W, wo + a, X, xo + b)
        else:  # the subnormal-safe forms, reading the +0 of row ZERO
            lanes_muladd_guarded(flags, 6, Y, yo + d, W, wo + a, X, xo + b, Y, zero)
        i += one
    for _ in range(meta[_M_MULADD] - meta[_M_MULADD_FIRST]):  # c = d
        d, a, b, _c = _op_offsets(code[i])
        flags = FX[fo + (b >> _LANE_SHIFT)]
        lanes_muladd_guarded(flags, 6, Y, yo + d, W, wo + a, X, xo + b, Y, yo + d)
        i += one
    for level in range(3):  # the reduction tree, a level at a time
        for _ in range(meta[_M_FUSED_LEVEL + level]):  # a chain's single product + a row
            d, a, b, c = _op_offsets(code[i])
            flags = FX[fo + (b >> _LANE_SHIFT)]
            lanes_muladd_guarded(flags, 6, Y, yo + d, W, wo + a, X, xo + b, Y, yo + c)
            i += one
        for _ in range(meta[_M_ADD_LEVEL + level]):
            d, a, b, _c = _op_offsets(code[i])
            lanes_add(Y, yo + d, Y, yo + a, Y, yo + b)
            i += one
    # the tail's instructions follow, four int32 words each
    k = np.uint64(2 * n_words)
    two, three, four = np.uint64(2), np.uint64(3), np.uint64(4)
    for _ in range(meta[_M_TAIL]):  # a few rows; opcode in the high bits of word 3
        d = yo + ops[k]
        c = ops[k + three] & 0xFFFFFF
        op = ops[k + three] >> 24
        if op == OP_FMA:
            lanes_fma(Y, d, W, wo + ops[k + one], X, xo + ops[k + two], Y, yo + c)
        elif op == OP_MUL:
            lanes_mul(Y, d, W, wo + ops[k + one], X, xo + ops[k + two])
        else:
            lanes_add(Y, d, Y, yo + ops[k + one], Y, yo + ops[k + two])
        k += four
    # the computed rows' list follows the tail
    _tanh_computed_rows(ops, np.int64(k), meta, Y, yo, FY, fo)


@njit(**_LEAF_JIT)  # not inlined, like _tanh_listed_rows
def _rows_iteration(ops, meta, W, wo, X, xo, Y, yo, FY, fo, shared_w):
    """``lanes_iteration`` by the rows program, a group of rows of one edge count at a
    time: each computed row's sum in registers (``lanes_row_group_sum``, or
    ``lanes_row_group_sum_shared`` on ``shared_w``, a compile-time choice), then their tanh
    (the same bits as the instruction sections: each row's chain in the same order, from
    the same +0). With the count constant over a group, the next row's words do not wait
    on a load of this row's count: Acrobot iterations 10-25% faster in isolation."""
    _rows_sums(ops, meta[_M_ROWS_AT], W, wo, X, xo, Y, yo, shared_w)
    listed = meta[_M_ROWS_AT] - meta[_M_ROWS_COMPUTED]  # the list precedes the rows program
    _tanh_computed_rows(ops, listed, meta, Y, yo, FY, fo)


@njit(inline="always", **_JIT)
def _rows_sums(ops, at, W, wo, X, xo, Y, yo, shared_w):
    """The sums of the rows program at ops[at:] (``_row_groups_program``), a group of rows
    of one edge count at a time, into Y at yo (``lanes_row_group_sum``, or
    ``lanes_row_group_sum_shared`` on ``shared_w``, a compile-time choice)."""
    # k unsigned: numba then indexes ops without its negative-index wraparound code (a
    # shift, an and, a compare and a select per load: a third of a row's header)
    k = np.uint64(at)
    one, two = np.uint64(1), np.uint64(2)
    n_groups = ops[k]
    k += one
    for _ in range(n_groups):
        count, n_rows = ops[k], ops[k + one]
        k += two
        if shared_w is None:
            lanes_row_group_sum(Y, yo, W, wo, X, xo, ops, np.int64(k), count, n_rows)
        else:
            lanes_row_group_sum_shared(Y, yo, shared_w, 0, X, xo, ops, np.int64(k), count, n_rows)
        k += np.uint64(n_rows * (2 + count))


@njit(inline="always", **_JIT)  # each kernel keeps one inlined tanh loop, see below
def _tanh_computed_rows(ops, listed, meta, Y, yo, FY, fo):
    """The tanh of the program's computed rows of Y at yo, in place, and their magnitude
    flags in FY[fo:]: every row, or (a restricted program) the rows listed at ops[listed:]."""
    if meta[_M_ROWS_COMPUTED] < meta[_M_N]:
        _tanh_listed_rows(ops, listed, meta[_M_ROWS_COMPUTED], Y, yo, FY, fo)
        return
    if not SLOW_SUBNORMALS:  # elsewhere each row's flags need its whole tanh at once
        _tanh_all_rows(Y, yo, meta[_M_N])
        return
    for r in range(meta[_M_N]):
        o = yo + r * LANES
        mask = lanes_tanh(Y, o)
        if SLOW_SUBNORMALS:  # elsewhere the flags are never read (and always 0)
            FY[fo + r] = (mask >> 16) & 7
        if mask & SUSPECTS:
            _finish_lanes(Y, o, mask & SUSPECTS)


@njit(**_LEAF_JIT)  # not inlined, like _tanh_listed_rows: one copy of the passes' loops,
def _tanh_all_rows(Y, yo, n):  # not one per iteration of a kernel (_think_block_grouped: 7)
    """``tanh_rows`` of the n rows of Y at yo."""
    tanh_rows(Y, yo, None, n)


@njit(**_LEAF_JIT)  # not inlined: two inlined tanh loops in one kernel slowed it by up to 35%
def _tanh_listed_rows(ops, k, count, Y, yo, FY, fo):
    """``lanes_iteration``'s tanh of the rows ops[k : k + count] (offsets)."""
    listed = ops[k : k + count]  # indexed from 0 by the counter: no wraparound code
    if not SLOW_SUBNORMALS:
        tanh_rows(Y, yo, listed, count)
        return
    for i in range(count):
        o = yo + listed[i]
        mask = lanes_tanh(Y, o)
        if SLOW_SUBNORMALS:
            FY[fo + (listed[i] >> _LANE_SHIFT)] = (mask >> 16) & 7
        if mask & SUSPECTS:
            _finish_lanes(Y, o, mask & SUSPECTS)
