"""Where the compiled evaluator's time goes (issue 14): a profile breakdown and a roofline.

``breakdown(net, episodes, points)`` times one real ``evaluate`` call (CPU time) and, on
the same network, each part of the lockstep rollout in isolation on one block of
``LANES`` states and pre-activations recorded from a real episode of the network:

* matrix-vector sums: ``lanes_iteration`` minus its tanh, x T per environment step;
* tanh: the kernels' exact tanh of the N rows (``lanes._tanh_computed_rows``: by ranges,
  ``tanh_rows``, where subnormal products are plain; row by row with the magnitude flags
  elsewhere), x T;
* plasticity: the Hebbian trace (``_think_block`` with minus without it) and the rule's
  update (``_update_block``), plastic episodes only;
* physics: the twin's action readout, step, observation and reward, per episode step;
* bookkeeping and the rest: what the parts above do not explain (inputs, row flags,
  lane refill, the last partly filled block, statistics, call set-up, and the slow
  subnormal-safe paths the real states take more often than the recorded ones).

The block counts are the evaluation's environment steps / LANES (the lane refill keeps
the blocks full). Subnormal-dependent paths follow the real states only approximately,
so the parts are estimates; they sum to the measured total by construction of the last,
unless they overshoot it (printed: then "the rest" is 0 and the parts are too large).
The roofline line: the edge multiply-adds the sums do (E x T x episode steps) per second,
overall and inside the sums alone, against the core's float32 FMA peak.

And, where the reference's sum is sequential (Acrobot), what the weights' streaming costs
the sums (``footprint``): a plastic block's weights (E x LANES floats, 64-110 KiB on the
competent Acrobot networks) exceed a core's L1, so every thinking iteration reads them
from L2. The sums over a rows program of all its rows, T iterations in a row, against the
same rows in chunks of whole strongly connected components (topological order, at most
``CHUNK_EDGES`` in-edges a chunk, each chunk's T iterations in turn, its weights then in
L1), per edge, on random states: what the weights' L2 reads cost the sums. The kernels
do not run that order. A whole thinking step in it needs each chunk's states of every
iteration, for the chunks downstream and for the trace, and with them it ran no faster
than the kernels' order (``benchmarks/HISTORY.md``, the twelfth session).

And what subnormal results cost (``subnormal_cost``), which the parts above, timed on
recorded states, see only in part: the same ``evaluate`` call timed with the core's
flush-to-zero and denormals-are-zero modes set (MXCSR FTZ | DAZ) against the default,
alternately, per environment step. A float32 product whose result underflows costs a
Zen 5 core about 3x a normal one, in every lane of its vector if one lane underflows;
flushed, it costs nothing extra. Those modes change the results (an underflow becomes 0,
so the episodes differ), which is why they are used here for the timing only and per step.
And that penalty itself (``underflow_penalty``, the core's: ``bench_evaluator.py`` prints
it once): a vector multiply-add on rows in L1 whose product underflows to 0 in one lane,
against a normal one (each three loads and a store; a subnormal product costs the same,
``benchmarks/HISTORY.md``).
"""

from __future__ import annotations

import platform
import time

import numba
import numpy as np
from llvmlite import ir
from morphoplast.envs.twin_base import env_act, env_observe, env_reward
from morphoplast.evaluation.controller import (
    LANES,
    aligned_zeros,
    lanes_iteration,
    lanes_muladd,
    lanes_row_flags,
    prepare_lanes,
    prepare_matvec,
)
from morphoplast.evaluation.controller.lanes import (
    _row_groups_program,
    _rows_sums,
    _tanh_computed_rows,
)
from morphoplast.evaluation.evaluator import evaluate
from morphoplast.evaluation.rollout import _think_block, _update_block
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

F32 = np.float32


@numba.njit(cache=True)
def _time_iterations(ops, meta, W, X, Y, FX, FY, reps):
    for _ in range(reps):
        lanes_row_flags(X, 0, meta[0], FX, 0)
        lanes_iteration(ops, meta, W, 0, X, 0, Y, 0, FX, FY, 0)
    return Y[0]


_REFILL = 4  # _time_tanh's passes per fresh copy of the pre-activations


@numba.njit(cache=True)
def _time_tanh(ops, meta, Y, Z, FY, reps):
    """reps passes of the kernels' tanh over the N rows of Y (a program of every row), in
    place, from a fresh copy of Z every _REFILL passes: a few tanh of tanh keep each row in
    its range (the copy would otherwise be a third of the time measured, and its
    subtraction as noisy as the difference)."""
    for rep in range(reps):
        if rep % _REFILL == 0:
            Y[: Z.size] = Z
        _tanh_computed_rows(ops, np.int64(0), meta, Y, 0, FY, 0)
    return Y[0]


@numba.njit(cache=True)
def _time_copy(Y, Z, reps):  # the refills of _time_tanh, subtracted
    for rep in range(reps):
        if rep % _REFILL == 0:
            Y[: Z.size] = Z
    return Y[0]


@numba.njit(cache=True)
def _time_think(ops, meta, edges, W, X, Y, Z, FX, FY, H, T, trace, reps):
    for _ in range(reps):
        _think_block(ops, meta, edges, W, 0, X, Y, Z, 0, FX, FY, 0, H, 0, T, trace)
    return H[0]


@numba.njit(cache=True)
def _time_update(W, P, H, w0, ETA, LAM, UPD, n_edges, change, absd, factors, reps):
    for _ in range(reps):
        _update_block(None, W, 0, P, H, w0, ETA, LAM, UPD, 0, 0, n_edges, change, absd, factors)
    return P[0]


@numba.njit(cache=True)
def _time_physics(code, states0, obs0, params, low, high, outputs, steps):
    """``steps`` twin steps driven by the rows of ``outputs`` (output states in turn),
    restarting from the first initial state when an episode ends."""
    state = states0[0].copy()
    obs = obs0[0].copy()
    act = np.empty(outputs.shape[1], dtype=F32)
    total = 0.0
    for t in range(steps):
        done = env_act(code, state, outputs[t % outputs.shape[0]], act, low, high, params)
        env_observe(code, state, obs)
        total += env_reward(code, done, state)
        if done:
            state[:] = states0[0]
    return total


@intrinsic
def _swap_mxcsr(typingctx, value):
    """MXCSR <- value (the SSE / AVX control and status word); the old value."""

    def codegen(context, builder, signature, args):
        slot = cgutils.alloca_once(builder, ir.IntType(32))
        pointer = builder.bitcast(slot, ir.IntType(8).as_pointer())
        fnty = ir.FunctionType(ir.VoidType(), [pointer.type])
        store = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse.stmxcsr")
        load = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse.ldmxcsr")
        builder.call(store, [pointer])
        old = builder.load(slot)
        builder.store(args[0], slot)
        builder.call(load, [pointer])
        return old

    return types.uint32(types.uint32), codegen


@numba.njit
def swap_mxcsr(value):
    return _swap_mxcsr(value)


_FTZ_DAZ = 0x8040  # MXCSR's flush-to-zero (bit 15) and denormals-are-zero (bit 6) modes
_ALL_MASKED = 0x1F80  # MXCSR at power-on: every exception masked, round to nearest


def subnormal_cost(net, episodes, points, rounds: int = 5) -> float:
    """The share of ``evaluate``'s CPU time per environment step that the flush-to-zero
    and denormals-are-zero modes save (see the module's notes): best of ``rounds``
    alternating calls each way. 0 on a CPU without MXCSR (not x86-64)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return 0.0
    # read it by a swap with every exception masked (0 would unmask them until the restore)
    default = int(swap_mxcsr(np.uint32(_ALL_MASKED)))
    swap_mxcsr(np.uint32(default))
    per_step = {False: np.inf, True: np.inf}
    for _ in range(rounds):
        for flushed in (False, True):
            swap_mxcsr(np.uint32(default | _FTZ_DAZ if flushed else default))
            try:
                t0 = time.process_time()
                ev = evaluate(net, episodes, points)
                seconds = time.process_time() - t0
            finally:
                swap_mxcsr(np.uint32(default))
            per_step[flushed] = min(per_step[flushed], seconds / float(np.nansum(ev.lengths)))
    return max(0.0, 1.0 - per_step[True] / per_step[False])


_PENALTY_ROWS = 48  # four arrays of 48 rows of LANES floats: 12 KiB, in L1


@numba.njit(cache=True)
def _time_muladds(D, A, B, C, reps):
    for _ in range(reps):
        for k in range(_PENALTY_ROWS):
            o = k * LANES
            lanes_muladd(D, o, A, o, B, o, C, o)
    return D[0]


def underflow_penalty() -> dict:
    """{"normal", "underflow"}: ns per vector multiply-add d = c + a * b, independent rows
    in L1, with every product normal, and with one lane's product underflowing (2^-80 x
    2^-80 rounds to 0, the same cost as a subnormal result here)."""

    def rows(first_lane):
        a = aligned_zeros(_PENALTY_ROWS * LANES, F32)
        a[:] = 0.5
        a[::LANES] = first_lane
        return a

    D, C = aligned_zeros(_PENALTY_ROWS * LANES, F32), rows(0.5)
    reps = 20_000
    t = _interleaved({
        "normal": (_time_muladds, (D, rows(0.5), rows(0.5), C), reps),
        "underflow": (_time_muladds, (D, rows(2.0**-80), rows(2.0**-80), C), reps),
    })  # fmt: skip
    return {name: seconds / _PENALTY_ROWS * 1e9 for name, seconds in t.items()}


def _cpu(fn, *args, reps_arg: int) -> float:
    """CPU seconds per repetition of ``fn(*args, reps)`` (best of 3, after a warm call)."""
    fn(*args, 1)
    best = np.inf
    for _ in range(3):
        t0 = time.process_time()
        fn(*args, reps_arg)
        best = min(best, time.process_time() - t0)
    return best / reps_arg


def _interleaved(timings: dict, rounds: int = 7) -> dict:
    """{name: CPU seconds per repetition} of ``timings`` = {name: (fn, args, reps)}, each
    measured once per round in turn (after a warm call), as the median over the rounds of
    its share of the round's first timing, times that timing's median. This VM's speed
    drifts by up to 1.6x within seconds: parts timed at different moments could disagree
    by more than the differences taken of them (a negative sum once)."""
    for fn, args, _ in timings.values():
        fn(*args, 1)
    per_round = {name: [] for name in timings}
    for _ in range(rounds):
        for name, (fn, args, reps) in timings.items():
            t0 = time.process_time()
            fn(*args, reps)
            per_round[name].append((time.process_time() - t0) / reps)
    first = np.asarray(next(iter(per_round.values())))
    scale = float(np.median(first))
    return {name: float(np.median(np.asarray(v) / first)) * scale for name, v in per_round.items()}


CHUNK_EDGES = 256  # a chunk's weights: 256 x LANES floats = 16 KiB, inside any L1


@numba.njit(cache=True)
def _time_chunk_sums(ops, starts, W, X, Y, T, reps):
    """reps x (for each chunk's rows program at ops[starts[c]:]: T passes of its sums,
    the kernels' own ``_rows_sums``)."""
    for _ in range(reps):
        for c in range(starts.size):
            for _ in range(T):
                _rows_sums(ops, starts[c], W, 0, X, 0, Y, 0, None)
    return Y[0]


def component_chunks(n: int, post: np.ndarray, pre: np.ndarray) -> tuple[list, int]:
    """Row masks of chunks of whole strongly connected components in a topological order
    of their condensation, each of at most CHUNK_EDGES in-edges (a larger component
    alone), and the number of components."""
    graph = csr_matrix((np.ones(pre.size), (pre, post)), shape=(n, n))
    n_comp, label = connected_components(graph, directed=True, connection="strong")
    cross = label[pre] != label[post]
    src, dst = np.unique(np.stack([label[pre][cross], label[post][cross]]), axis=1)
    indegree = np.bincount(dst, minlength=n_comp)
    ready, order = list(np.flatnonzero(indegree == 0)), []
    while ready:  # Kahn's order
        c = ready.pop()
        order.append(c)
        for d in dst[src == c]:
            indegree[d] -= 1
            if indegree[d] == 0:
                ready.append(d)
    in_edges = np.bincount(label[post], minlength=n_comp)
    chunks, current, size = [], [], 0
    for c in order:
        if current and size + in_edges[c] > CHUNK_EDGES:
            chunks.append(current)
            current, size = [], 0
        current.append(c)
        size += in_edges[c]
    chunks.append(current)
    return [np.isin(label, chunk) for chunk in chunks], n_comp


def footprint(net, plan) -> dict | None:
    """{"whole", "chunked"}: ns per edge of the sums (see the module doc), with the chunk
    and component counts; None where the plan is not sequential (or has no edges or no
    thinking iterations)."""
    n, e, T = net.n_neurons, plan.n_edges, net.thinking_steps
    if not plan.sequential or e == 0 or T == 0:
        return None
    post, pre = plan.post.astype(np.int64), plan.pre.astype(np.int64)
    rng = np.random.default_rng(0)
    W = aligned_zeros((e + 1) * LANES, F32)
    W[: e * LANES] = rng.normal(0, 0.5, e * LANES)
    X = aligned_zeros(n * LANES, F32)
    X[:] = rng.uniform(-1, 1, n * LANES)
    Y = aligned_zeros(n * LANES, F32)
    whole = _row_groups_program(post, pre, np.ones(n, dtype=bool))
    masks, n_comp = component_chunks(n, post, pre)
    programs = [_row_groups_program(post, pre, mask) for mask in masks]
    starts = np.cumsum([0] + [p.size for p in programs[:-1]]).astype(np.int64)
    args = {"whole": (whole, np.zeros(1, np.int64)), "chunked": (np.concatenate(programs), starts)}
    sums = {}
    for name, (ops, at) in args.items():  # the chunks give every row its sum, once
        Y[:] = np.nan
        _time_chunk_sums(ops, at, W, X, Y, 1, 1)
        sums[name] = Y.copy()
    if not np.array_equal(sums["whole"].view(np.int32), sums["chunked"].view(np.int32)):
        raise AssertionError("the component chunks do not compute the network's sums")
    reps = max(1, int(2e7 / (e * LANES * T)))
    t = _interleaved({
        name: (_time_chunk_sums, (ops, at, W, X, Y, T), reps) for name, (ops, at) in args.items()
    })  # fmt: skip
    per_edge = {name: seconds / (e * T) * 1e9 for name, seconds in t.items()}
    return {**per_edge, "chunks": len(masks), "components": n_comp}


def recorded_states(net, episodes, plan, w0, samples: int = LANES):
    """``samples`` (state, pre-activation) pairs of thinking iterations of a real frozen
    episode (the first reset seed; NumPy arithmetic, close to but not the kernel's bits),
    spread over the episode, as [row, lane] blocks: the inputs the parts are timed on."""
    spec = episodes.spec
    states0, obs0 = episodes.starts
    params1, _, _ = episodes.physics
    low, high = spec.bounds_arrays
    dense = np.zeros((net.n_neurons, net.n_neurons), dtype=F32)
    np.add.at(dense, (plan.post, plan.pre), w0)
    state, obs = states0[0].copy(), obs0[0].copy()
    x = np.zeros(net.n_neurons, dtype=F32)
    act = np.empty(net.outputs.size, dtype=F32)
    xs, zs = [], []
    for _ in range(spec.max_steps):
        x[net.inputs] = obs
        for _ in range(net.thinking_steps):
            z = dense @ x
            xs.append(x.copy())
            zs.append(z)
            x = np.tanh(z).astype(F32)
        done = env_act(spec.code, state, x[net.outputs].copy(), act, low, high, params1)
        env_observe(spec.code, state, obs)
        if done:
            break
    pick = np.linspace(0, len(xs) - 1, samples).astype(int)
    xs, zs = (np.ascontiguousarray(np.stack([v[i] for i in pick], 1).ravel()) for v in (xs, zs))
    return xs, zs


def breakdown(net, episodes, points) -> dict:
    """{part: seconds} of one ``evaluate(net, episodes, points)`` and the roofline figures."""
    evaluate(net, episodes, points)  # compiled / cached
    t0 = time.process_time()
    ev = evaluate(net, episodes, points)
    total = time.process_time() - t0
    frozen = points.frozen(episodes.rule)
    lengths = ev.lengths
    steps_all = float(np.nansum(lengths))
    steps_plastic = float(np.nansum(lengths[~frozen]))
    blocks_all, blocks_plastic = steps_all / LANES, steps_plastic / LANES

    plan = prepare_matvec(net.n_neurons, net.post, net.pre)
    prog = prepare_lanes(plan)
    meta, ops, edges = prog.meta, prog.ops, prog.edges
    n, e, rows = int(meta[0]), int(meta[1]), int(meta[2])
    T = net.thinking_steps
    rng = np.random.default_rng(0)
    w0 = net.weight.astype(F32)[plan.edge_order]
    W = aligned_zeros((e + 1) * LANES, F32)
    W[: e * LANES] = np.repeat(w0, LANES)
    states, Z = recorded_states(net, episodes, plan, w0)
    X = aligned_zeros(rows * LANES, F32)
    X[: n * LANES] = states
    Y = aligned_zeros(rows * LANES, F32)
    FX, FY = np.zeros(rows, np.uint8), np.zeros(rows, np.uint8)
    H = aligned_zeros(max(e, 1) * LANES, F32)

    reps = max(1, int(2e7 / max(1, e * LANES)))
    t = _interleaved({
        "iteration": (_time_iterations, (ops, meta, W, X.copy(), Y, FX, FY), reps),
        "tanh+copy": (_time_tanh, (ops, meta, Y, Z, FY), reps),
        "copy": (_time_copy, (Y, Z), reps),
    })  # fmt: skip
    iteration = t["iteration"]
    tanh = min(max(t["tanh+copy"] - t["copy"], 0.0), iteration)
    eb = e * LANES
    P = aligned_zeros(eb, F32)
    Hs = (rng.normal(0, 0.5, eb)).astype(F32)
    update_args = (W.copy(), P, Hs, w0, np.full(LANES, 0.01), np.full(LANES, 0.01),
                   np.ones(LANES, np.uint8), e, np.zeros(LANES), aligned_zeros(eb, F32),
                   aligned_zeros(2 * LANES, F32))  # fmt: skip
    think = (ops, meta, edges, W, X.copy(), Y, aligned_zeros(3 * rows * LANES, F32), FX, FY, H, T)
    t = _interleaved({
        "plain": (_time_think, (*think, False), max(1, reps // T)),
        "traced": (_time_think, (*think, True), max(1, reps // T)),
        "update": (_time_update, update_args, reps),
    })  # fmt: skip
    plain, traced, update = t["plain"], t["traced"], t["update"]
    spec = episodes.spec
    states0, obs0 = episodes.starts
    params1, _, _ = episodes.physics
    low, high = spec.bounds_arrays
    outputs = rng.uniform(-1, 1, (1024, net.outputs.size)).astype(F32)
    physics = _cpu(
        _time_physics, spec.code, states0, obs0, params1, low, high, outputs,
        reps_arg=200_000,
    )  # fmt: skip
    parts = {
        "matrix-vector sums": (iteration - tanh) * T * blocks_all,
        "tanh": tanh * T * blocks_all,
        "plasticity (trace + update)": (max(traced - plain, 0.0) + update) * blocks_plastic,
        "physics": physics * steps_all,
    }
    parts["bookkeeping and the rest"] = max(total - sum(parts.values()), 0.0)
    macs = e * T * steps_all
    return {
        "total": total,
        "parts": parts,
        "subnormal_cost": subnormal_cost(net, episodes, points),
        "edge_macs_per_s": macs / total,
        "edge_macs_per_s_in_sums": e * LANES / max(iteration - tanh, 1e-12),
        "footprint": footprint(net, plan),
    }


def print_breakdown(result: dict, peak: float) -> None:
    total = result["total"]
    print(f"  profile of one evaluate call ({total:.2f} s CPU):")
    for part, seconds in result["parts"].items():
        print(f"    {part:<28} {seconds / total:6.1%}  ({seconds:.3f} s)")
    explained = sum(result["parts"].values())
    if explained > total * 1.02:  # "the rest" is then 0: say how far off the estimates are
        print(f"    (the parts, each timed alone on recorded states, add up to "
              f"{explained / total:.0%} of the measured total)")  # fmt: skip
    print(f"    {'subnormal results (of all)':<28} {result['subnormal_cost']:6.1%}  (saved "
          f"per step with flush-to-zero: what the core's underflow penalty costs)")  # fmt: skip
    fp = result["footprint"]
    if fp is not None:
        print(f"    {'sums, weights from L2':<28} {fp['whole']:.2f} ns per edge; in L1, by "
              f"{fp['chunks']} chunks of its {fp['components']} components: "
              f"{fp['chunked']:.2f} ns ({fp['chunked'] / fp['whole'] - 1:+.0%})")  # fmt: skip
    print(
        f"  roofline: {result['edge_macs_per_s'] / 1e9:.2f} G edge multiply-adds/s overall "
        f"({result['edge_macs_per_s'] / peak:.1%} of the {peak / 1e9:.0f} G/s FMA peak); "
        f"inside the sums {result['edge_macs_per_s_in_sums'] / 1e9:.2f} G/s "
        f"({result['edge_macs_per_s_in_sums'] / peak:.1%})"
    )
