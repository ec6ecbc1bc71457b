"""The lockstep rollout for rules with named parameters (EXTENSIONS.md E2).

The same episodes as :func:`.rollout.rollout_points` (same blocks of ``LANES`` episodes,
same controller arithmetic, same lane refill), with the general rule signature of
:mod:`morphoplast.plasticity.rules`: besides the Hebbian trace h it accumulates per
neuron and block the sums of the pre-iteration states (a), of the outputs (b) and of the
squared outputs (q) over the T iterations, keeps an eligibility per edge, the running
reward mean rbar and the modulatory neuron's state per episode, and clips to ``w_max``.
The published rule never comes here (``rule=None`` in :mod:`.rollout` keeps its bits and
its on-disk cache); this kernel takes the rule's update (``update_block_for``: the rule
inlined, one compilation per rule and process).

Protocols: under OFF->ON the plastic part and the weights do not move before phase 2;
the eligibility and rbar (state of the rule, not plasticity) evolve from the first step.
"""

from __future__ import annotations

import functools

import numpy as np

from .._jit import njit, numba
from ..plasticity.rules import OFF_ON, _add, _mul
from .controller import (
    LANES,
    aligned_zeros,
    lanes_column_sums,
    lanes_iteration,
    lanes_muladd_guarded,
    lanes_row_flags,
)
from .controller.intrinsics import _LANE_SHIFT, SLOW_SUBNORMALS
from .rollout import (
    _ALL_ON,
    N_STATS,
    _add_weight_changes,
    _lane_buffers,
    _move_edge_rows,
    _move_episode,
    _report,
    _step_envs,
    _think_block_grouped,
    _write_inputs,
    commit_update,
)

F32 = np.float32
_JIT = {"error_model": "numpy"}  # a function argument: nothing to cache on disk

# fmt: off


SUM_A, SUM_B, SUM_Q = 1, 2, 4  # bits of ``sums``: which neuron sums a rule reads
HOISTED_PARAMETERS = 5  # a general update hoists up to this many parameters (update_block_for)


@njit(cache=True, error_model="numpy", fastmath=False)
def _neuron_sums(X, xo, Y, yo, m, SA, SB, SQ, so, sums):
    """SA += X, SB += Y, SQ += round(Y * Y) over m entries (X's from xo, Y's from yo, the
    sums' from so), each only if its bit is in ``sums`` (float32; each add and product
    written as an fma, ``plasticity.rules._add`` / ``_mul``: the same bits, and fast on
    subnormal operands)."""
    x = X[xo : xo + m]
    y = Y[yo : yo + m]
    if sums & SUM_A:
        a = SA[so : so + m]
        for i in range(m):
            a[i] = _add(x[i], a[i])
    if sums & SUM_B:
        bb = SB[so : so + m]
        for i in range(m):
            bb[i] = _add(y[i], bb[i])
    if sums & SUM_Q:
        q = SQ[so : so + m]
        for i in range(m):
            q[i] = _add(_mul(y[i], y[i]), q[i])


@njit(cache=True, error_model="numpy", fastmath=False)
def _neuron_sums4(S0, o0, S1, o1, S2, o2, S3, o3, S4, o4, m, SA, SB, SQ, so, sums):
    """``_neuron_sums`` of the four iterations S0 -> S1 -> .. -> S4 in one pass: each sum
    loaded and stored once, not four times, its four adds in the iterations' order and
    with ``_neuron_sums``' operands (the same bits; CartPole evaluations 4-5% faster under
    abcd, 3% under oja)."""
    x0, x1, x2 = S0[o0 : o0 + m], S1[o1 : o1 + m], S2[o2 : o2 + m]
    x3, x4 = S3[o3 : o3 + m], S4[o4 : o4 + m]
    if sums & SUM_A:
        a = SA[so : so + m]
        for i in range(m):
            a[i] = _add(x3[i], _add(x2[i], _add(x1[i], _add(x0[i], a[i]))))
    if sums & SUM_B:
        bb = SB[so : so + m]
        for i in range(m):
            bb[i] = _add(x4[i], _add(x3[i], _add(x2[i], _add(x1[i], bb[i]))))
    if sums & SUM_Q:
        q = SQ[so : so + m]
        for i in range(m):
            q2 = _add(_mul(x2[i], x2[i]), _add(_mul(x1[i], x1[i]), q[i]))
            q[i] = _add(_mul(x4[i], x4[i]), _add(_mul(x3[i], x3[i]), q2))


@njit(inline="always", error_model="numpy")
def _add_neuron_sums(ctx, count, A0, o0, A1, o1, A2, o2, A3, o3, A4, o4):
    """The grouped trace's hook (``rollout._think_block_grouped``): the neuron sums of its
    pass's ``count`` iterations A0 -> A1 -> .., ctx = (SA, SB, SQ, their offset, entries,
    SUM_* bits)."""
    SA, SB, SQ, so, m, sums = ctx
    if sums and count == 4:
        _neuron_sums4(A0, o0, A1, o1, A2, o2, A3, o3, A4, o4, m, SA, SB, SQ, so, sums)
    elif sums:
        _neuron_sums(A0, o0, A1, o1, m, SA, SB, SQ, so, sums)
        if count == 2:
            _neuron_sums(A1, o1, A2, o2, m, SA, SB, SQ, so, sums)


@njit(cache=True, error_model="numpy")
def _think_block_sums(
    ops, meta, edges, W, wo, X, Y, Z, xo, FX, FY, fo, H, ho, SA, SB, SQ, thinking_steps, sums
):
    """T thinking iterations of one block with the trace H and the neuron sums the rule
    reads (``sums``: SUM_A | SUM_B | SUM_Q bits). Where subnormal products are plain, the
    trace is ``rollout``'s grouped form (Z: its three more state buffers), which adds the
    sums of each iteration through its hook (``_add_neuron_sums``)."""
    n = meta[0]
    n_edges = meta[1]
    lanes_row_flags(X, xo, meta[0], FX, fo)
    if sums & SUM_A:
        SA[xo : xo + n * LANES] = 0.0
    if sums & SUM_B:
        SB[xo : xo + n * LANES] = 0.0
    if sums & SUM_Q:
        SQ[xo : xo + n * LANES] = 0.0
    ctx = (SA, SB, SQ, xo, n * LANES, sums)
    if not SLOW_SUBNORMALS and thinking_steps > 0:  # it starts the trace at +0
        _think_block_grouped(ops, meta, edges, W, wo, X, Y, Z, xo, FX, FY, fo, H, ho,
                             thinking_steps, _add_neuron_sums, ctx)  # fmt: skip
        return
    H[ho : ho + n_edges * LANES] = 0.0
    for _ in range(thinking_steps):
        lanes_iteration(ops, meta, W, wo, X, xo, Y, xo, FX, FY, fo)
        for k in range(n_edges):
            o = ho + k * LANES
            post, pre = edges[2 * k], edges[2 * k + 1]
            flags = FY[fo + (post >> _LANE_SHIFT)] | FX[fo + (pre >> _LANE_SHIFT)]
            lanes_muladd_guarded(flags, 7, H, o, Y, xo + post, X, xo + pre, H, o)
        _add_neuron_sums(ctx, 1, X, xo, Y, xo, Y, xo, Y, xo, Y, xo)
        X, Y = Y, X
        FX, FY = FY, FX


@functools.cache
def _noalias_compiler():
    """numba's compiler with its ``noalias`` flag set (no ``njit`` option sets it): every
    pointer argument of the compiled function is LLVM ``noalias``, a promise that no two
    array arguments share memory that the function writes. ``update_block``'s arrays are
    each their own allocation (``_run_batch_general``). Knowing it, LLVM drops the runtime
    overlap checks of the vectorised lane loop and need not reload what a store could have
    changed: abcd evaluations 3.5% faster."""
    from numba.core.compiler import Compiler

    class NoAliasCompiler(Compiler):
        def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
            flags = flags.copy()
            flags.noalias = True
            super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)

    return NoAliasCompiler


@functools.cache
def _lane_row(n_theta: int):
    """lane_row(lane_theta, j): lane j's n_theta parameters as a tuple of scalars from the
    parameter-major block copy (written out: an array view per lane would cost a reference
    count per (edge, lane) and stop vectorisation)."""
    items = "".join(f"lane_theta[{i * LANES} + j], " for i in range(n_theta))
    namespace = {}
    exec(f"def lane_row(lane_theta, j):\n    return ({items})\n", namespace)
    return numba().njit(inline="always")(namespace["lane_row"])


@functools.cache
def update_block_for(kernel, n_theta: int):
    """The rule update of a block, specialised on a general rule's ``kernel`` (its
    ``n_theta`` named parameters, ``w_max`` included, are its theta) with the rule
    inlined: numba inlines a copy of the rule's Python function compiled with
    ``inline="always"`` (the same float32 operations in the same order, so the same bits),
    so the per-lane loop is straight-line code, not a call per (edge, lane)."""
    inlined = numba().njit(inline="always", error_model="numpy")(kernel.py_func)
    lane_row = _lane_row(n_theta)
    # Where LLVM knows the lane count, it vectorises the lanes loop and then unrolls it, and
    # hoists each lane's parameters, converted, out of the loop over the edges (abcd 8%,
    # modulated 11%, w_max 6% faster evaluations). Where it does not, it reloads them for
    # every edge, which is faster for many parameters (morphogen_signed's nine, 4%): they
    # no longer fit in registers.
    known_lanes = n_theta <= HOISTED_PARAMETERS

    @numba().njit(inline="always", error_model="numpy")
    def update_at(
        p_block, e_block, i, h_block, a_row, b_row, q_row, w_block, absd, w0, thinking_steps,
        l_eta, l_lam, lane_theta, tag, l_mr, l_mn, l_c, j, on
    ):
        """The rule on (edge, lane) i = (k, j): its eligibility stored, its new p clipped to
        w_max (a select: w_max = inf never clips), committed where ``on``
        (``rollout.commit_update``)."""
        p = p_block[i]
        p_new, e_new = inlined(
            p, e_block[i], h_block[i], a_row[j], b_row[j], q_row[j], w_block[i], w0,
            thinking_steps, l_eta[j], l_lam[j], lane_row(lane_theta, j), tag, l_mr[j], l_mn[j]
        )
        e_block[i] = e_new
        c = F32(l_c[j])
        wc = w0 + p_new
        p_new = c - w0 if wc > c else (-c - w0 if wc < -c else p_new)
        p_block[i], w_block[i], absd[i] = commit_update(p, p_new, w_block[i], on)

    @numba().njit(pipeline_class=_noalias_compiler(), **_JIT)
    def update_block(
        n_edges, edges, tags, thinking_steps, W, wo, P, EL, H, eo, W0, SA, SB, SQ, xo,
        etas, lams, theta, wmax, upd, mr, mn, b, change, absd, lane_theta
    ):
        """The rule on every (edge, lane) of block b, lanes innermost, then the per-lane
        sum of |delta| over edges in plan order. No two of its arrays may overlap (it is
        compiled ``noalias``, see ``_noalias_compiler``). Written as
        ``rollout._update_block`` so that LLVM vectorises it: block views indexed by loop
        counters, the OFF->ON mask as bit selects; the clip is a select (w_max = inf
        never clips). The lane count is ``LANES`` for rules of up to
        ``HOISTED_PARAMETERS`` parameters (see above), else one LLVM does not know."""
        q0 = b * LANES
        m = n_edges * LANES
        p_block = P[eo : eo + m]
        e_block = EL[eo : eo + m]
        h_block = H[eo : eo + m]
        w_block = W[wo : wo + m]
        l_eta = etas[q0 : q0 + LANES]
        l_lam = lams[q0 : q0 + LANES]
        l_c = wmax[q0 : q0 + LANES]
        l_upd = upd[q0 : q0 + LANES]
        l_mr = mr[q0 : q0 + LANES]
        l_mn = mn[q0 : q0 + LANES]
        # the lane count: LANES (known to LLVM) or, for many parameters, l_upd.size (unknown)
        lanes = LANES if known_lanes else l_upd.size
        for i in range(n_theta):  # the lanes' parameters, parameter-major
            for j in range(LANES):
                lane_theta[i * LANES + j] = theta[q0 + j, i]
        all_on = True  # every lane updates: the plain commit (see rollout._update_block)
        for j in range(lanes):
            all_on = all_on and l_upd[j] != 0
        for k in range(n_edges):
            post, pre = edges[2 * k], edges[2 * k + 1]
            w0 = W0[k]
            tag = tags[k]
            a_row = SA[xo + pre : xo + pre + LANES]
            b_row = SB[xo + post : xo + post + LANES]
            q_row = SQ[xo + post : xo + post + LANES]
            if all_on:  # a constant mask, whose selects LLVM folds away
                for j in range(lanes):
                    update_at(
                        p_block, e_block, k * LANES + j, h_block, a_row, b_row, q_row, w_block,
                        absd, w0, thinking_steps, l_eta, l_lam, lane_theta, tag, l_mr, l_mn,
                        l_c, j, _ALL_ON
                    )
            else:
                for j in range(lanes):
                    on = -np.int32(l_upd[j])  # all ones where the rule is on, else 0
                    update_at(
                        p_block, e_block, k * LANES + j, h_block, a_row, b_row, q_row, w_block,
                        absd, w0, thinking_steps, l_eta, l_lam, lane_theta, tag, l_mr, l_mn,
                        l_c, j, on
                    )
        lanes_column_sums(change, absd, 0, n_edges)

    return update_block


@njit(**_JIT)
def _run_batch_general(
    update, sums, plastic, episode_ids, code, meta, ops, edges, w0, inputs, outputs, thinking_steps,
    etas, decays, protocols, theta, wmax, beta_index, mod_neuron, tags, states0, obs0,
    params1, params2, switch_step, max_steps, act_low, act_high, stats
):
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

    W, X, Y, Z, FX, FY = _lane_buffers(n_blocks, n_edges, n_rows, w0, trace)
    nbp = n_blocks if trace else 0
    P = aligned_zeros(nbp * EB, F32)
    EL = aligned_zeros(nbp * EB, F32)
    H = aligned_zeros(nbp * EB, F32)
    SA = aligned_zeros(nbp * XB, F32)
    SB = aligned_zeros(nbp * XB, F32)
    SQ = aligned_zeros(nbp * XB, F32)
    change = np.zeros(LANES)
    absd = aligned_zeros(EB, F32)  # the update's scratch: |delta| per (edge, lane)
    lane_theta = np.zeros(theta.shape[1] * LANES)

    ids = np.zeros(slots, dtype=np.int64)
    offon = np.zeros(slots, dtype=np.bool_)
    s_eta = np.zeros(slots)
    s_lam = np.zeros(slots)
    s_theta = np.zeros((slots, theta.shape[1]))
    s_wmax = np.zeros(slots)
    s_upd = np.zeros(slots, dtype=np.bool_)
    rbar = np.zeros(slots)
    mr = np.zeros(slots)
    mn = np.ones(slots)
    states = np.empty((slots, states0.shape[1]))
    obs = np.empty((slots, obs0.shape[1]), dtype=F32)
    acc = np.zeros((slots, N_STATS))
    outs = np.empty(outputs.size, dtype=F32)
    act = np.empty(outputs.size, dtype=F32)
    rewards = np.zeros(slots)
    for q in range(slots):
        episode = episode_ids[min(q, active - 1)]
        point, seed = divmod(episode, n_seeds)
        ids[q] = episode
        offon[q] = protocols[point] == OFF_ON
        states[q] = states0[seed]
        obs[q] = obs0[seed]
        s_eta[q] = etas[point]
        s_lam[q] = decays[point]
        s_theta[q] = theta[point]
        s_wmax[q] = wmax[point]
        s_upd[q] = not offon[q]
    done = np.zeros(slots, dtype=np.bool_)

    for t in range(1, max_steps + 1):
        if active == 0:
            break
        in_phase2 = t >= switch_step
        if t == switch_step:
            s_upd[:] = True
        _write_inputs(X, XB, inputs, obs, active)
        blocks = (active + LANES - 1) // LANES
        for b in range(blocks):
            if trace:
                _think_block_sums(
                    ops, meta, edges, W, b * WB, X, Y, Z, b * XB, FX, FY, b * n_rows, H, b * EB,
                    SA, SB, SQ, thinking_steps, sums
                )
            else:  # frozen (or no edges): every lane has the weights w0
                _think_plain(
                    ops, meta, W, b * WB, X, Y, b * XB, FX, FY, b * n_rows, thinking_steps, w0
                )
        if thinking_steps % 2 == 1:
            X, Y = Y, X
        params = params2 if in_phase2 else params1
        _step_envs(code, X, XB, outputs, outs, act, act_low, act_high, params, states, obs,
                   acc, rewards, done, t, in_phase2, max_steps, active)  # fmt: skip
        if trace:
            for q in range(active):  # the modulators the update reads
                mr[q] = rewards[q] - rbar[q]
                if mod_neuron >= 0:
                    mn[q] = X[(q // LANES) * XB + q % LANES + mod_neuron * LANES]
            for b in range(blocks):
                update(
                    n_edges, edges, tags, thinking_steps, W, b * WB, P, EL, H, b * EB,
                    w0, SA, SB, SQ, b * XB, s_eta, s_lam, s_theta, s_wmax, s_upd, mr, mn, b,
                    change, absd, lane_theta
                )
                _add_weight_changes(acc, change, n_edges, offon, b, active, in_phase2)
            if beta_index >= 0:
                for q in range(active):
                    rbar[q] = rbar[q] + s_theta[q, beta_index] * (rewards[q] - rbar[q])
        q = 0
        while q < active:
            if not done[q]:
                q += 1
                continue
            _report(stats, acc, ids, n_seeds, q)
            active -= 1
            if q != active:
                _move(
                    active, q, n, n_edges, trace, X, W, P, EL, XB, WB, EB, ids, offon, states,
                    obs, acc, s_eta, s_lam, s_theta, s_wmax, s_upd, rbar
                )
                done[q] = done[active]


@njit(cache=True, error_model="numpy")
def _think_plain(ops, meta, W, wo, X, Y, xo, FX, FY, fo, thinking_steps, w0):
    """T thinking iterations of a frozen block, whose every lane has the weights w0."""
    lanes_row_flags(X, xo, meta[0], FX, fo)
    for _ in range(thinking_steps):
        lanes_iteration(ops, meta, W, wo, X, xo, Y, xo, FX, FY, fo, w0)
        X, Y = Y, X
        FX, FY = FY, FX


@njit(cache=True, error_model="numpy")
def _move(
    src, dst, n_rows_state, n_edges, plastic, X, W, P, EL, XB, WB, EB, ids, offon, states,
    obs, acc, s_eta, s_lam, s_theta, s_wmax, s_upd, rbar
):
    """Episode slot src takes over slot dst (the sums SA/SB/SQ and H are rebuilt every
    step, so they need not move)."""
    _move_episode(src, dst, n_rows_state, n_edges, X, W, XB, WB, ids, offon, states, obs, acc)
    if plastic:
        _move_edge_rows(P, EB, n_edges, src, dst)
        _move_edge_rows(EL, EB, n_edges, src, dst)
    s_eta[dst] = s_eta[src]
    s_lam[dst] = s_lam[src]
    s_theta[dst] = s_theta[src]
    s_wmax[dst] = s_wmax[src]
    s_upd[dst] = s_upd[src]
    rbar[dst] = rbar[src]


@njit(**_JIT)
def rollout_points_general(
    update, sums, code, meta, ops, edges, w0, inputs, outputs, thinking_steps, etas, decays,
    protocols, plastic_points, theta, wmax, beta_index, mod_neuron, tags, states0, obs0, params1,
    params2, switch_step, max_steps, act_low, act_high, stats
):
    """``rollout.rollout_points`` for a general rule (``update``: its
    :func:`update_block_for`; ``sums``: the neuron sums it reads, SUM_* bits): theta (P, K)
    the points' named parameters, wmax (P,), beta_index the theta column of the reward
    mean's rate (-1: none), mod_neuron the modulatory neuron's state index (-1: none), tags
    (E,) the dominant morphogen of each plan edge's source."""
    n_seeds = states0.shape[0]
    for plastic in (False, True):
        count = 0
        for i in range(etas.size):
            if plastic_points[i] == plastic:
                count += n_seeds
        if count == 0:
            continue
        ids = np.empty(count, dtype=np.int64)
        m = 0
        for i in range(etas.size):
            if plastic_points[i] == plastic:
                for s in range(n_seeds):
                    ids[m] = i * n_seeds + s
                    m += 1
        _run_batch_general(
            update, sums, plastic, ids, code, meta, ops, edges, w0, inputs, outputs, thinking_steps,
            etas, decays, protocols, theta, wmax, beta_index, mod_neuron, tags, states0, obs0,
            params1, params2, switch_step, max_steps, act_low, act_high, stats
        )


# fmt: on
