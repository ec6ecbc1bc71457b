"""The compiled rollout: one network x a batch of (eta, lambda, protocol) points x seeds.

The arithmetic is the reference's float32 controller (:mod:`morphoplast.evaluation.controller`,
bit-exact with the published code) on the float64 gymnasium twins
(:mod:`morphoplast.envs.twins`, bit-exact with gymnasium), with the plasticity rule of
spec section 4 applied after every ``env.step``.

Two kernels compute the same statistics:

* ``rollout_points`` (the public, fast one) runs every (point, seed) episode of the
  batch in lockstep, ``LANES`` = 16 episodes to a block: each block's weights, plastic
  parts, traces and states are stored ``[row, lane]``, so every edge and neuron
  operation is one 16-wide vector instruction, and each lane does exactly the scalar
  operations of one episode (the results are the same bits). When an episode ends its
  lane is refilled with the last running episode (``_move_lane``), so finished
  episodes cost nothing further and the blocks stay full. Frozen points (no
  plasticity) run as their own batch, without the Hebbian trace or the update, every
  lane reading the one set of weights; OFF->ON points resume their frozen episodes at
  the switch (``_phase1_snapshot``). Where subnormal products are plain (AMD), the
  Hebbian trace takes four thinking iterations' products at once, with one load and one
  store of each edge's trace (``_think_block_grouped``). With ``fast`` it runs the opt-in
  fast form of the controller (``controller.fast``: not the reference's bits) on the
  same bookkeeping, physics and rule.
* ``rollout_points_scalar`` runs one episode at a time with the one-vector controller.

Both reach the task only through ``envs.twin_base`` (``env_act``: action readout and
step, ``env_observe``, ``env_reward``) with the task's twin tag ``code``: they are compiled
once per task and know no task themselves. The action is the first argmax of the output
states for a Discrete task, the E1 readout ``low + (x + 1) / 2 * (high - low)`` for a Box.
  It is the plain version the fast kernel is tested against (tests/test_evaluator.py
  checks both against the gymnasium oracle).

Both take the rule as a compiled function (``rule(p, h, w0, eta, lam) -> p_new``), so any
registered rule works, or ``None`` for the published rule: numba cannot cache a kernel
that takes a function argument on disk, and the published rule is the one every sweep
and campaign runs (see ``apply_rule``).

Statistics per (point, episode), the last axis of ``stats``: total reward, phase-1
reward, length, phase-1 length, and per phase the sum over the steps that made an update
of the step's mean |delta w| over edges (float64, edges summed in plan order). OFF->ON:
no update until phase 2 (the first is the one right after the switch step).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..envs.twin_base import env_act, env_observe, env_reward
from ..plasticity.rules import OFF_ON
from .controller import (
    LANES,
    aligned_zeros,
    fast_iteration,
    fma_f32,
    lanes_column_sums_add,
    lanes_hebbian_update,
    lanes_iteration,
    lanes_muladd,
    lanes_muladd2,
    lanes_muladd4,
    lanes_muladd_guarded,
    lanes_row_flags,
    matvec_tanh,
)
from .controller.intrinsics import (
    _JIT,
    _LANE_SHIFT,
    _LEAF_JIT,
    SLOW_SUBNORMALS,
    _bits_f32,
    _f32_bits,
)

F32 = np.float32

# Per-episode statistics, the last axis of the ``stats`` output array.
TOTAL, PHASE1, LENGTH, PHASE1_LENGTH, DW1, DW2 = range(6)
N_STATS = 6


# The kernels' long argument lists stay wrapped, not one per line:
# fmt: off

# --------------------------------------------------------------------------
# The plain kernel: one episode at a time
# --------------------------------------------------------------------------


_NEG_ZERO = F32(-0.0)
_NEG_ZERO_BITS = np.int32(-0x80000000)
_ALL_ON = np.int32(-1)  # commit_update's mask where every lane updates
_LOW_WORD, _HIGH_WORD = np.uint64(0xFFFFFFFF), np.uint64(32)
_SUM_CHUNK = 32  # edges updated before their |delta| is summed (_update_block)
# _run_batch's use of the phase-1 snapshot: none, record it, record it and stop, resume
_NONE, _RECORD, _RECORD_ONLY, _RESUME = range(4)


@njit(inline="always", **_JIT)
def hebbian_decay_fma(p, h, w0, eta, lam):
    """``plasticity.rules.hebbian_decay``, the same bits: ``f32(1 - lam) * p + f32(eta) * h``
    with each product as fma(a, b, -0) (= round(a * b) for every input; fast on subnormal
    p and h, which a float32 multiply is not, see ``controller.lanes.lanes_mul``)."""
    decayed = fma_f32(F32(1.0 - lam), p, _NEG_ZERO)
    return decayed + fma_f32(F32(eta), h, _NEG_ZERO)


@njit(**_JIT)
def apply_rule(rule, p, h, w0, eta, lam):
    """``rule(p, h, w0, eta, lam)``; ``rule=None`` is the published rule (as
    ``hebbian_decay_fma``). (A compiled function passed as a value from inside njit code
    is a pointer to a Python object, which numba will not cache on disk; None is a type,
    pruned at compile time, so the kernels called with ``rule=None`` cache.)"""
    if rule is None:
        return hebbian_decay_fma(p, h, w0, eta, lam)
    return rule(p, h, w0, eta, lam)


@njit(**_JIT)
def think(plan, w, x, y, thinking_steps, h, post, pre, plastic):
    """T iterations of ``x <- tanh(W x)`` (y is scratch); with ``plastic``, also
    ``h += post * pre`` per edge. The final state ends up in the caller's ``x``."""
    for _ in range(thinking_steps):
        matvec_tanh(plan, w, x, y)
        if plastic:
            for e in range(h.size):
                h[e] += y[post[e]] * x[pre[e]]
        x, y = y, x
    if thinking_steps % 2 == 1:  # the last result sits in the caller's y
        y[:] = x


@njit(**_JIT)
def first_argmax(x, outputs):
    """Index into ``outputs`` of the largest state; the first one on ties."""
    best = 0
    for k in range(1, outputs.size):
        if x[outputs[k]] > x[outputs[best]]:
            best = k
    return best


@njit(**_JIT)
def rollout_points_scalar(
    rule, code, plan, w0, inputs, outputs, thinking_steps, etas, decays, protocols,
    plastic_points, states0, obs0, params1, params2, switch_step, max_steps, act_low,
    act_high, stats
):
    """Fill ``stats[point, episode, :]`` for every pair, one episode after another.

    plan: ``prepare_matvec`` of the network; w0: float32 weights in plan order; code: the
    task's twin (``TaskSpec.code``); act_low / act_high: float64 bounds of a Box action
    (``env_act`` reads the action off the output states).
    """
    n = plan.meta[1]
    n_edges = w0.size
    post, pre = plan.post, plan.pre
    x = np.zeros(n, dtype=F32)
    y = np.zeros(n, dtype=F32)
    w = np.empty(n_edges, dtype=F32)
    p = np.empty(n_edges, dtype=F32)
    h = np.zeros(n_edges, dtype=F32)
    state = np.empty(states0.shape[1])
    obs = np.empty(obs0.shape[1], dtype=F32)
    outs = np.empty(outputs.size, dtype=F32)
    act = np.empty(outputs.size, dtype=F32)
    for i in range(etas.size):
        plastic = plastic_points[i]
        off_on = protocols[i] == OFF_ON
        for s in range(states0.shape[0]):
            w[:] = w0
            p[:] = 0.0
            x[:] = 0.0
            state[:] = states0[s]
            obs[:] = obs0[s]
            total = 0.0
            phase1 = 0.0
            phase1_length = 0
            dw1 = 0.0
            dw2 = 0.0
            length = 0
            for t in range(1, max_steps + 1):
                for k in range(inputs.size):
                    x[inputs[k]] = obs[k]
                if plastic:
                    h[:] = 0.0
                think(plan, w, x, y, thinking_steps, h, post, pre, plastic)
                for k in range(outputs.size):
                    outs[k] = x[outputs[k]]
                in_phase2 = t >= switch_step
                terminated = env_act(
                    code, state, outs, act, act_low, act_high, params2 if in_phase2 else params1
                )
                env_observe(code, state, obs)
                reward = env_reward(code, terminated, state)
                total += reward
                length = t
                if not in_phase2:
                    phase1 += reward
                    phase1_length = t
                # OFF->ON: eta = lambda = 0 (no change at all) until phase 2.
                if plastic and n_edges > 0 and (in_phase2 or not off_on):
                    change = 0.0
                    for e in range(n_edges):
                        p_new = apply_rule(rule, p[e], h[e], w0[e], etas[i], decays[i])
                        delta = p_new - p[e]
                        w[e] += delta
                        p[e] = p_new
                        change += abs(delta)
                    if in_phase2:
                        dw2 += change / n_edges
                    else:
                        dw1 += change / n_edges
                if terminated or t >= max_steps:
                    break
            stats[i, s, TOTAL] = total
            stats[i, s, PHASE1] = phase1
            stats[i, s, LENGTH] = length
            stats[i, s, PHASE1_LENGTH] = phase1_length
            stats[i, s, DW1] = dw1
            stats[i, s, DW2] = dw2


# --------------------------------------------------------------------------
# The fast kernel: LANES episodes per block, in lockstep
# --------------------------------------------------------------------------
#
# Batch arrays, block b, lane j (episode slot q = b * LANES + j):
#   W[b*WB + k*LANES + j]   weight of plan edge k (k = E: the zero row),  WB = (E+1)*LANES
#   X, Y[b*XB + r*LANES + j] accumulator rows (0..N-1 the state),          XB = rows*LANES
#   P, H[b*EB + k*LANES + j] plastic part, Hebbian trace of edge k,         EB = E*LANES
#   ETA, LAM, UPD[q]                         the slot's eta, lambda and "updates now" flag
# and per slot: the episode's id (point * n_seeds + seed), env state, observation and
# running statistics. Slots 0..active-1 hold running episodes; the last block's slots
# beyond them compute on stale data that nothing reads.


@njit(**_LEAF_JIT)
def _think_block(
    ops, meta, edges, W, wo, X, Y, Z, xo, FX, FY, fo, H, ho, thinking_steps, trace,
    shared_w=None
):
    """T thinking iterations of one block (X -> Y -> X ...), with the trace if asked; the
    final states are in X (T even) or Y (T odd).

    Z: three more state buffers of one block each (offsets 0, XB, 2 XB, their ZERO rows
    zero), for the trace's grouped form (``_think_block_grouped``). FX, FY: magnitude
    flags of the rows of X and Y (``controller.lanes_row_flags``), which pick the
    exact-and-fast multiply for products that may be subnormal. shared_w: the weights w0
    of a frozen batch, whose every lane has them (``lanes_iteration``).
    """
    n_edges = meta[1]
    lanes_row_flags(X, xo, meta[0], FX, fo)  # the inputs were just written
    if trace and not SLOW_SUBNORMALS and thinking_steps > 0:  # it starts the trace at +0
        _think_block_grouped(ops, meta, edges, W, wo, X, Y, Z, xo, FX, FY, fo, H, ho,
                             thinking_steps, no_iteration_hook, 0)  # fmt: skip
        return
    if trace:
        H[ho : ho + n_edges * LANES] = 0.0
    for _ in range(thinking_steps):
        lanes_iteration(ops, meta, W, wo, X, xo, Y, xo, FX, FY, fo, shared_w)
        if trace:  # H[k] += y[post] * x[pre], as the scalar kernel
            for k in range(n_edges):
                o = ho + k * LANES
                post, pre = edges[2 * k], edges[2 * k + 1]
                flags = FY[fo + (post >> _LANE_SHIFT)] | FX[fo + (pre >> _LANE_SHIFT)]
                lanes_muladd_guarded(flags, 7, H, o, Y, xo + post, X, xo + pre, H, o)
        X, Y = Y, X
        FX, FY = FY, FX


@njit(**_LEAF_JIT)  # not inlined: one copy of its code, not seven in each kernel
def _iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo):
    """``lanes_iteration`` for ``_think_block_grouped``'s seven iterations, a call each.
    Inlined at all seven, in ``_think_block`` (which inlines ``_think_block_grouped`` and
    is compiled twice), it made the kernels' first compile about 6x as long, and the
    iterations no faster."""
    lanes_iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo)


@njit(inline="always", **_JIT)
def _edge_rows(pair):
    """(post, pre) offsets of an edge from its two int32 words read as one uint64 (post
    the low word: little-endian, as every CPU numba builds these kernels for here)."""
    return np.int64(pair & _LOW_WORD), np.int64(pair >> _HIGH_WORD)


@njit(inline="always", **_JIT)
def no_iteration_hook(ctx, count, A0, o0, A1, o1, A2, o2, A3, o3, A4, o4):
    """``_think_block_grouped``'s hook of the published rule: nothing to do per iteration."""


@njit(inline="always", **_LEAF_JIT)
def _think_block_grouped(ops, meta, edges, W, wo, X, Y, Z, xo, FX, FY, fo, H, ho, T, hook, ctx):
    """``_think_block``'s traced iterations four (then two, then one) at a time, where
    subnormal products are plain (no flags to read): with five state buffers (S[t-1] ..
    S[t+3]: X, Y and Z's three blocks) each edge's trace takes the four iterations'
    products in one ``lanes_muladd4``, h = (((h + S[t][post] S[t-1][pre]) + S[t+1][post]
    S[t][pre]) + ...), the scalar kernel's roundings in its order, with one load and one
    store of h instead of four (the trace loop is bound by its loads and stores). The first
    pass adds to the +0 of Z's ZERO row instead of h (T > 0), so h needs no zeroing before.
    The flags are neither written nor read (SLOW_SUBNORMALS is False). The final states are
    then copied where ``_think_block`` leaves them if they are not there. After each pass's
    trace, ``hook(ctx, count, A0, o0, .., A4, o4)`` is given the pass's ``count`` (4, 2 or
    1) iterations A0 -> A1 -> .. -> A[count] (the buffers beyond them repeat the last; a
    general rule's neuron sums, ``rollout_rules``; ``no_iteration_hook`` here)."""
    n, n_edges, xb = meta[0], meta[1], meta[2] * LANES
    pairs = edges[: 2 * n_edges].view(np.uint64)  # (post, pre): one load per edge, not two
    # the ring of buffers S[t-1], S[t], ...: arrays, offsets, and which (0 X, 1 Y, 2.. Z)
    A0, A1, A2, A3, A4 = X, Y, Z, Z, Z
    o0, o1, o2, o3, o4 = xo, xo, 0, xb, 2 * xb
    i0, i1, i2, i3, i4 = 0, 1, 2, 3, 4
    # what each edge's trace sum adds to: +0 (Z's ZERO row, every edge) in the first pass,
    # then its h (C, c0 + k * c_step)
    C, c0, c_step = Z, meta[3] * LANES, 0
    for _ in range(T // 4):
        _iteration(ops, meta, W, wo, A0, o0, A1, o1, FX, FY, fo)
        _iteration(ops, meta, W, wo, A1, o1, A2, o2, FX, FY, fo)
        _iteration(ops, meta, W, wo, A2, o2, A3, o3, FX, FY, fo)
        _iteration(ops, meta, W, wo, A3, o3, A4, o4, FX, FY, fo)
        for k in range(n_edges):
            o = ho + k * LANES
            post, pre = _edge_rows(pairs[k])
            lanes_muladd4(
                H, o, C, c0 + k * c_step, A1, o1 + post, A0, o0 + pre, A2, o2 + post, A1,
                o1 + pre, A3, o3 + post, A2, o2 + pre, A4, o4 + post, A3, o3 + pre
            )  # fmt: skip
        hook(ctx, 4, A0, o0, A1, o1, A2, o2, A3, o3, A4, o4)
        C, c0, c_step = H, ho, LANES
        A0, A1, A2, A3, A4 = A4, A0, A1, A2, A3
        o0, o1, o2, o3, o4 = o4, o0, o1, o2, o3
        i0, i1, i2, i3, i4 = i4, i0, i1, i2, i3
    if T % 4 >= 2:
        _iteration(ops, meta, W, wo, A0, o0, A1, o1, FX, FY, fo)
        _iteration(ops, meta, W, wo, A1, o1, A2, o2, FX, FY, fo)
        for k in range(n_edges):
            o = ho + k * LANES
            post, pre = _edge_rows(pairs[k])
            lanes_muladd2(H, o, C, c0 + k * c_step, A1, o1 + post, A0, o0 + pre, A2, o2 + post,
                          A1, o1 + pre)  # fmt: skip
        hook(ctx, 2, A0, o0, A1, o1, A2, o2, A2, o2, A2, o2)
        C, c0, c_step = H, ho, LANES
        A0, A1, A2 = A2, A0, A1
        o0, o1, o2 = o2, o0, o1
        i0, i1, i2 = i2, i0, i1
    if T % 2:
        _iteration(ops, meta, W, wo, A0, o0, A1, o1, FX, FY, fo)
        for k in range(n_edges):
            o = ho + k * LANES
            post, pre = _edge_rows(pairs[k])
            lanes_muladd(H, o, A1, o1 + post, A0, o0 + pre, C, c0 + k * c_step)
        hook(ctx, 1, A0, o0, A1, o1, A1, o1, A1, o1, A1, o1)
        A0, o0, i0 = A1, o1, i1
    # where _think_block leaves the final states: X (T even) or Y (T odd)
    if i0 != T % 2:
        D = Y if T % 2 else X
        for i in range(n * LANES):
            D[xo + i] = A0[o0 + i]


@njit(**_LEAF_JIT)
def _think_block_fast(ops, meta, W, wo, X, Y, xo, H, ho, thinking_steps, trace):
    """``_think_block`` in the fast form (``controller.fast``, not the reference's bits):
    ``fast_iteration``, which also adds each row's trace products right after its sum."""
    n_edges = meta[1]
    if trace:
        H[ho : ho + n_edges * LANES] = 0.0
    for _ in range(thinking_steps):
        fast_iteration(ops, meta, W, wo, X, xo, Y, xo, H, ho, trace)
        X, Y = Y, X


@njit(inline="always", **_JIT)
def commit_update(p, p_new, w, on):
    """(p, w, |delta|) of one (edge, lane) after its rule gave ``p_new``: updated where
    ``on`` is all ones, kept where it is 0. Bit selects, not a branch, so that LLVM
    vectorises the lanes loop; where off, delta is replaced by -0 (w + -0 == w for every w,
    +-0 included)."""
    delta = p_new - p
    p_kept = _bits_f32((_f32_bits(p_new) & on) | (_f32_bits(p) & ~on))
    w_new = w + _bits_f32((_f32_bits(delta) & on) | (_NEG_ZERO_BITS & ~on))
    return p_kept, w_new, _bits_f32(_f32_bits(abs(delta)) & on)


@njit(inline="always", **_JIT)
def _rule_value(rule, p, h, w0, eta, lam, decay32, eta32):
    """``apply_rule``, the published rule (``rule=None``) from its two float32 factors
    ``f32(1 - lam)`` and ``f32(eta)``, computed once per lane (the same bits as
    ``hebbian_decay_fma``, in float32 only: so LLVM vectorises the loop 16 wide)."""
    if rule is None:
        return fma_f32(decay32, p, _NEG_ZERO) + fma_f32(eta32, h, _NEG_ZERO)
    return rule(p, h, w0, eta, lam)


@njit(inline="always", **_JIT)
def _update_lane(rule, p_block, h_block, w_block, absd, i, w0, eta, lam, decay32, eta32, on):
    """The rule on (edge, lane) slot i of a block, committed where ``on`` (see
    ``commit_update``)."""
    p = p_block[i]
    p_new = _rule_value(rule, p, h_block[i], w0, eta, lam, decay32, eta32)
    p_block[i], w_block[i], absd[i] = commit_update(p, p_new, w_block[i], on)


@njit(**_LEAF_JIT)
def _update_block(
    rule, W, wo, P, H, w0, ETA, LAM, UPD, eo, q0, n_edges, change, absd, factors
):
    """The rule on every (edge, lane) of a block (lanes innermost, so LLVM vectorises it;
    ETA, LAM, UPD hold one value per slot, from q0), then the per-lane sum of |delta| over
    edges in plan order (the scalar kernel's order). factors: float32[2 LANES] scratch."""
    # Views of the block, indexed from 0 by loop counters: LLVM can then prove every index
    # non-negative (an offset argument plus a counter may be negative, so numba would wrap
    # it, a select per access that stops vectorisation).
    m = n_edges * LANES
    p_block = P[eo : eo + m]
    h_block = H[eo : eo + m]
    w_block = W[wo : wo + m]
    l_eta = ETA[q0 : q0 + LANES]
    l_lam = LAM[q0 : q0 + LANES]
    l_upd = UPD[q0 : q0 + LANES]
    decay32 = factors[:LANES]
    eta32 = factors[LANES : 2 * LANES]
    lanes = l_upd.size  # LANES, unknown to LLVM: it vectorises the loop, not unrolls it
    all_on = True
    for j in range(lanes):
        decay32[j] = F32(1.0 - l_lam[j])
        eta32[j] = F32(l_eta[j])
        all_on = all_on and l_upd[j] != 0
    # Two loops, so that the common case (every lane updates) commits with a constant
    # mask, whose selects LLVM folds away: with the lanes' mask it makes them a masked
    # store, microcoded and slow on AMD cores. The |delta| sums run a chunk of edges at a
    # time, right after the chunk's update: the out-of-order core overlaps their chain of
    # dependent adds with the next chunk's update, and absd stays in the L1 cache.
    change[:] = 0.0
    for chunk in range((n_edges + _SUM_CHUNK - 1) // _SUM_CHUNK):
        k0 = chunk * _SUM_CHUNK
        size = min(_SUM_CHUNK, n_edges - k0)
        # the chunk's views, indexed from 0 by the loop counters (see above)
        p_chunk = p_block[k0 * LANES : (k0 + size) * LANES]
        h_chunk = h_block[k0 * LANES : (k0 + size) * LANES]
        w_chunk = w_block[k0 * LANES : (k0 + size) * LANES]
        w0_chunk = w0[k0 : k0 + size]
        if all_on and rule is None:  # the common case: one vector loop, factors in registers
            lanes_hebbian_update(p_chunk, h_chunk, w_chunk, absd, size, decay32, eta32)
        elif all_on:
            for k in range(size):
                for j in range(lanes):
                    _update_lane(rule, p_chunk, h_chunk, w_chunk, absd, k * LANES + j,
                                 w0_chunk[k], l_eta[j], l_lam[j], decay32[j], eta32[j],
                                 _ALL_ON)  # fmt: skip
        else:
            for k in range(size):
                for j in range(lanes):
                    on = -np.int32(l_upd[j] != 0)  # all ones where the rule is on, else 0
                    _update_lane(rule, p_chunk, h_chunk, w_chunk, absd, k * LANES + j,
                                 w0_chunk[k], l_eta[j], l_lam[j], decay32[j], eta32[j],
                                 on)  # fmt: skip
        lanes_column_sums_add(change, absd, 0, size)


@njit(**_JIT)
def _phase1_snapshot(point, n_seeds, n, states0, obs0):
    """(point, alive, X, states, obs, acc): the state of ``point``'s episodes at the end of
    phase 1, per seed, for ``_run_batch`` (``_record_phase1`` fills it; alive: not ended
    by then)."""
    return (
        point, np.zeros(n_seeds, dtype=np.bool_), np.zeros((n_seeds, n), dtype=F32),
        np.zeros((n_seeds, states0.shape[1])), np.zeros((n_seeds, obs0.shape[1]), dtype=F32),
        np.zeros((n_seeds, N_STATS)),
    )


@njit(**_JIT)
def _record_phase1(snap, ids, n_seeds, active, done, X, XB, n, states, obs, acc):
    """Record the snapshot point's running episodes (see ``_phase1_snapshot``)."""
    snap_point, snap_alive, snap_X, snap_states, snap_obs, snap_acc = snap
    for q in range(active):
        point, seed = divmod(ids[q], n_seeds)
        if point != snap_point:
            continue
        snap_alive[seed] = not done[q]
        snap_states[seed] = states[q]
        snap_obs[seed] = obs[q]
        snap_acc[seed] = acc[q]
        base = (q // LANES) * XB + q % LANES
        for r in range(n):
            snap_X[seed, r] = X[base + r * LANES]


@njit(**_JIT)
def _move_lane(
    src, dst, n_rows_state, n_edges, plastic, X, W, P, ETA, LAM, UPD, XB, WB, EB, ids, offon,
    states, obs, acc
):
    """Episode slot src takes over slot dst (src's data is left as it was)."""
    _move_episode(src, dst, n_rows_state, n_edges, X, W, XB, WB, ids, offon, states, obs, acc)
    if plastic:
        _move_edge_rows(P, EB, n_edges, src, dst)
        ETA[dst] = ETA[src]
        LAM[dst] = LAM[src]
        UPD[dst] = UPD[src]


# the batch bookkeeping both lockstep rollouts share (this one's and rollout_rules')


@njit(**_JIT)
def _lane_buffers(n_blocks, n_edges, n_rows, w0, traced):
    """A batch's weights W (every lane w0; a zero row E per block), states X and Y, the
    three more state buffers Z of the grouped trace (``traced`` batches where subnormal
    products are plain, ``_think_block_grouped``) and the rows' magnitude flags FX, FY."""
    WB = (n_edges + 1) * LANES
    XB = n_rows * LANES
    W = aligned_zeros(n_blocks * WB, F32)
    for b in range(n_blocks):
        for k in range(n_edges):
            W[b * WB + k * LANES : b * WB + (k + 1) * LANES] = w0[k]
    X = aligned_zeros(n_blocks * XB, F32)
    Y = aligned_zeros(n_blocks * XB, F32)
    Z = aligned_zeros(3 * XB if traced and not SLOW_SUBNORMALS else 0, F32)
    FX = np.zeros(n_blocks * n_rows, dtype=np.uint8)
    FY = np.zeros(n_blocks * n_rows, dtype=np.uint8)
    return W, X, Y, Z, FX, FY


@njit(**_JIT)
def _write_inputs(X, XB, inputs, obs, active):
    """Each active slot's observation into its input neurons' states."""
    for q in range(active):
        base = (q // LANES) * XB + q % LANES
        for k in range(inputs.size):
            X[base + inputs[k] * LANES] = obs[q, k]


@njit(**_JIT)
def _step_envs(
    code, X, XB, outputs, outs, act, act_low, act_high, params, states, obs, acc, rewards, done,
    t, in_phase2, max_steps, active
):
    """Step t of each active slot's environment on its output states (X): its reward
    into rewards and its running statistics, done where it ended."""
    for q in range(active):
        base = (q // LANES) * XB + q % LANES
        for k in range(outputs.size):
            outs[k] = X[base + outputs[k] * LANES]
        terminated = env_act(code, states[q], outs, act, act_low, act_high, params)
        env_observe(code, states[q], obs[q])
        reward = env_reward(code, terminated, states[q])
        rewards[q] = reward
        acc[q, TOTAL] += reward
        acc[q, LENGTH] = t
        if not in_phase2:
            acc[q, PHASE1] += reward
            acc[q, PHASE1_LENGTH] = t
        done[q] = terminated or t >= max_steps


@njit(**_JIT)
def _add_weight_changes(acc, change, n_edges, offon, b, active, in_phase2):
    """Block b's step of summed |delta w| (``change``, per lane) into its episodes' phase
    1 or phase 2 statistic, as their mean over the edges (an OFF->ON episode has none in
    phase 1)."""
    for q in range(b * LANES, min((b + 1) * LANES, active)):
        if in_phase2:
            acc[q, DW2] += change[q % LANES] / n_edges
        elif not offon[q]:
            acc[q, DW1] += change[q % LANES] / n_edges


@njit(**_JIT)
def _report(stats, acc, ids, n_seeds, q):
    """Slot q's finished episode's statistics into stats[point, seed]."""
    point, seed = divmod(ids[q], n_seeds)
    for m in range(N_STATS):
        stats[point, seed, m] = acc[q, m]


@njit(**_JIT)
def _move_edge_rows(A, EB, n_edges, src, dst):
    """Slot dst's lane of a per-(edge, lane) buffer A (blocks of EB) takes slot src's."""
    bs, js = divmod(src, LANES)
    bd, jd = divmod(dst, LANES)
    for k in range(n_edges):
        A[bd * EB + k * LANES + jd] = A[bs * EB + k * LANES + js]


@njit(**_JIT)
def _move_episode(src, dst, n_rows_state, n_edges, X, W, XB, WB, ids, offon, states, obs, acc):
    """What every lockstep rollout moves when slot src takes over slot dst: the states,
    weights, episode, protocol flag, environment and statistics."""
    bs, js = divmod(src, LANES)
    bd, jd = divmod(dst, LANES)
    for r in range(n_rows_state):
        X[bd * XB + r * LANES + jd] = X[bs * XB + r * LANES + js]
    _move_edge_rows(W, WB, n_edges, src, dst)
    ids[dst] = ids[src]
    offon[dst] = offon[src]
    states[dst] = states[src]
    obs[dst] = obs[src]
    acc[dst] = acc[src]


# running statistics per slot (acc columns): the N_STATS outputs
@njit(**_JIT)
def _run_batch(
    rule, plastic, episode_ids, code, meta, ops, edges, w0, inputs, outputs, thinking_steps,
    etas, decays, protocols, states0, obs0, params1, params2, switch_step, max_steps, act_low,
    act_high, stats, fast, snap, mode
):
    """All episodes ``episode_ids`` (point * n_seeds + seed) in lockstep; fills ``stats``.
    fast: the network is a ``controller.fast`` program, else a ``prepare_lanes`` one.

    snap: the phase-1 snapshot (``_phase1_snapshot``), used as ``mode`` says. RECORD: a
    frozen batch records its point's episodes at the end of step ``switch_step - 1``
    (RECORD_ONLY: and stops there); RESUME: a plastic batch of OFF->ON episodes starts
    from it at ``switch_step`` (until then such an episode is the frozen one)."""
    snap_point, snap_alive, snap_X, snap_states, snap_obs, snap_acc = snap
    resume = mode == _RESUME
    t_first = switch_step if resume else 1
    last_step = switch_step - 1 if mode == _RECORD_ONLY else max_steps
    n_seeds = states0.shape[0]
    n = meta[0]
    n_edges = meta[1]
    n_rows = meta[2]
    active = episode_ids.size
    n_blocks = (active + LANES - 1) // LANES
    slots = n_blocks * LANES
    WB = (n_edges + 1) * LANES
    XB = n_rows * LANES
    EB = n_edges * LANES
    trace = plastic and n_edges > 0

    W, X, Y, Z, FX, FY = _lane_buffers(n_blocks, n_edges, n_rows, w0, trace and not fast)
    nb_plastic = n_blocks if trace else 0
    P = aligned_zeros(nb_plastic * EB, F32)
    H = aligned_zeros(nb_plastic * EB, F32)
    ETA = aligned_zeros(slots, np.float64)  # per slot: the episode's eta, lambda and
    LAM = aligned_zeros(slots, np.float64)  # "updates now" flag
    UPD = aligned_zeros(slots, np.uint8)
    absd = aligned_zeros(_SUM_CHUNK * LANES, F32)  # |delta| of a chunk of edges
    factors = aligned_zeros(2 * LANES, F32)
    change = np.zeros(LANES)

    ids = np.zeros(slots, dtype=np.int64)
    offon = np.zeros(slots, dtype=np.bool_)
    states = np.empty((slots, states0.shape[1]))
    obs = np.empty((slots, obs0.shape[1]), dtype=F32)
    acc = np.zeros((slots, N_STATS))
    rewards = np.zeros(slots)
    outs = np.empty(outputs.size, dtype=F32)
    act = np.empty(outputs.size, dtype=F32)
    for q in range(slots):
        episode = episode_ids[min(q, active - 1)]  # spare slots copy the last episode
        point, seed = divmod(episode, n_seeds)
        ids[q] = episode
        offon[q] = protocols[point] == OFF_ON
        states[q] = states0[seed]
        obs[q] = obs0[seed]
        ETA[q] = etas[point]
        LAM[q] = decays[point]
        UPD[q] = not offon[q]
        if resume:  # the frozen episode's state at the end of phase 1
            states[q] = snap_states[seed]
            obs[q] = snap_obs[seed]
            acc[q] = snap_acc[seed]
            base = (q // LANES) * XB + q % LANES
            for r in range(n):
                X[base + r * LANES] = snap_X[seed, r]
    done = np.zeros(slots, dtype=np.bool_)

    for t in range(t_first, last_step + 1):
        if active == 0:
            break
        in_phase2 = t >= switch_step
        if trace and t == switch_step:  # OFF->ON: from now on every episode updates
            UPD[:] = 1
        _write_inputs(X, XB, inputs, obs, active)
        blocks = (active + LANES - 1) // LANES
        for b in range(blocks):
            updates = False
            if trace:
                for q in range(b * LANES, min((b + 1) * LANES, active)):
                    updates = updates or in_phase2 or not offon[q]
            if fast:
                _think_block_fast(
                    ops, meta, W, b * WB, X, Y, b * XB, H, b * EB, thinking_steps, updates
                )
            elif plastic:
                _think_block(
                    ops, meta, edges, W, b * WB, X, Y, Z, b * XB, FX, FY, b * n_rows, H,
                    b * EB, thinking_steps, updates
                )
            else:  # every lane has the weights w0
                _think_block(
                    ops, meta, edges, W, b * WB, X, Y, Z, b * XB, FX, FY, b * n_rows, H,
                    b * EB, thinking_steps, False, w0
                )
        if thinking_steps % 2 == 1:
            X, Y = Y, X  # the final states are in Y
        params = params2 if in_phase2 else params1
        _step_envs(code, X, XB, outputs, outs, act, act_low, act_high, params, states, obs,
                   acc, rewards, done, t, in_phase2, max_steps, active)  # fmt: skip
        if trace:
            for b in range(blocks):
                updates = False
                for q in range(b * LANES, min((b + 1) * LANES, active)):
                    updates = updates or in_phase2 or not offon[q]
                if not updates:
                    continue
                _update_block(
                    rule, W, b * WB, P, H, w0, ETA, LAM, UPD, b * EB, b * LANES, n_edges, change,
                    absd, factors
                )
                _add_weight_changes(acc, change, n_edges, offon, b, active, in_phase2)
        if (mode == _RECORD or mode == _RECORD_ONLY) and t == switch_step - 1:
            _record_phase1(snap, ids, n_seeds, active, done, X, XB, n, states, obs, acc)
        # finished episodes: report, then refill their slots from the end
        q = 0
        while q < active:
            if not done[q]:
                q += 1
                continue
            _report(stats, acc, ids, n_seeds, q)
            active -= 1
            if q != active:
                _move_lane(
                    active, q, n, n_edges, trace, X, W, P, ETA, LAM, UPD, XB, WB, EB, ids,
                    offon, states, obs, acc
                )
                done[q] = done[active]


@njit(**_JIT)
def rollout_points(
    rule, code, meta, ops, edges, w0, inputs, outputs, thinking_steps, etas, decays, protocols,
    plastic_points, states0, obs0, params1, params2, switch_step, max_steps, act_low, act_high,
    stats, fast=False
):
    """Fill ``stats[point, episode, :]`` (see the module constants) for every pair.

    meta, ops, edges: ``prepare_lanes`` of the network's plan, w0: float32 weights in plan
    order; or, with ``fast``, a ``controller.prepare_fast`` program and the weights in its
    order (the opt-in fast backend). Frozen and plastic points run as lockstep batches;
    plastic OFF->ON points, whose phase 1 is the frozen episode's (no update, no trace),
    as a third one that starts at the switch from the frozen episodes' states then (an
    OFF->ON grid of 22 CartPole points: 1.4-1.6x less time, the same bits).
    """
    n_seeds = states0.shape[0]
    # OFF->ON episodes are their frozen ones until the switch: with a phase 1, they start
    # from the frozen episodes' states at its end (the frozen point's, or a run of phase
    # 1 alone when there is none), not from the reset.
    off_on = np.zeros(etas.size, dtype=np.bool_)
    for i in range(etas.size):
        off_on[i] = plastic_points[i] and protocols[i] == OFF_ON
    shared = off_on.any() and 2 <= switch_step <= max_steps and n_seeds > 0
    batch_of = np.zeros(etas.size, dtype=np.int64)  # 0 frozen, 1 plastic from the reset,
    for i in range(etas.size):  # 2 OFF->ON from the snapshot
        batch_of[i] = 2 if off_on[i] and shared else (1 if plastic_points[i] else 0)
    frozen_point = -1
    for i in range(etas.size):
        if batch_of[i] == 0 and frozen_point < 0:
            frozen_point = i
    source, source_point = stats, frozen_point  # where the frozen episodes' stats land
    snap = _phase1_snapshot(-1, 0, 0, states0, obs0)
    record = _NONE  # what the frozen batch does with the snapshot
    if shared and frozen_point >= 0:
        snap = _phase1_snapshot(frozen_point, n_seeds, meta[0], states0, obs0)
        record = _RECORD
    elif shared:  # phase 1 alone, on the first OFF->ON point's seeds
        source, source_point = np.zeros_like(stats), np.argmax(off_on)
        snap = _phase1_snapshot(source_point, n_seeds, meta[0], states0, obs0)
        _run_batch(
            rule, False, source_point * n_seeds + np.arange(n_seeds), code, meta, ops, edges,
            w0, inputs, outputs, thinking_steps, etas, decays, protocols, states0, obs0,
            params1, params2, switch_step, max_steps, act_low, act_high, source, fast, snap,
            _RECORD_ONLY
        )
    for batch in range(3):
        ids = np.empty(n_seeds * np.count_nonzero(batch_of == batch), dtype=np.int64)
        m = 0
        for i in range(etas.size):
            if batch_of[i] != batch:
                continue
            for s in range(n_seeds):
                if batch == 2 and not snap[1][s]:  # ended in phase 1: the frozen stats
                    stats[i, s] = source[source_point, s]
                    continue
                ids[m] = i * n_seeds + s
                m += 1
        if m == 0:
            continue
        _run_batch(
            rule, batch > 0, ids[:m], code, meta, ops, edges, w0, inputs, outputs,
            thinking_steps, etas, decays, protocols, states0, obs0, params1, params2,
            switch_step, max_steps, act_low, act_high, stats, fast, snap,
            (record, _NONE, _RESUME)[batch]
        )


# fmt: on
