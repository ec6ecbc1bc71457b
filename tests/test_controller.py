"""The compiled controller step against the plain NumPy float32 reference, bit for bit."""

import math

import numpy as np
import pytest
from morphoplast.controller import (
    MAX_DENSE_N,
    REFERENCE_W_ORDER,
    dense_weights,
    matvec_f32,
    matvec_f32_raw,
    matvec_numpy,
    matvec_tanh,
    matvec_tanh_numpy,
    matvec_tanh_raw,
    prepare_matvec,
    tanh_f32,
    tanh_inplace,
    uses_sequential_sum,
)
from morphoplast.controller_blas import sgemv_n_row, sgemv_t_row
from numba import njit

F32 = np.float32


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@njit(cache=True)
def _tanh_scalar(xs, out):
    for i in range(xs.shape[0]):
        out[i] = tanh_f32(xs[i])


@njit(cache=True)
def _matvec_rows(code, work, w, X, Y):
    for r in range(X.shape[0]):
        matvec_f32_raw(code, work, w, X[r], Y[r])


def _product(plan, w_caller, X):
    """The emulated W @ x for every row of X (weights given in caller order)."""
    Y = np.empty_like(X)
    _matvec_rows(plan.code, plan.work, w_caller[plan.edge_order], X, Y)
    return Y


# --------------------------------------------------------------------------
# tanh
# --------------------------------------------------------------------------


def _tanh_probe_bits():
    # every 61st of all 2^32 patterns (~70M, both signs, denormals, inf, nan)
    sample = np.arange(0, 1 << 32, 61, dtype=np.uint64).astype(np.uint32)
    special = np.array(
        [
            0x0,
            0x80000000,
            0x1,
            0x80000001,
            0x7FFFFF,
            0x807FFFFF,
            0x800000,
            0x3F800000,
            0xBF800000,
            0x41100000,
            0x41100001,
            0x7F000000,
            0x7F000001,
            0x7F7FFFFF,
            0xFF7FFFFF,
            0x7F800000,
            0xFF800000,
            0x7FC00000,
            0xFFC00000,
            0x7F800001,
            0x7FBFFFFF,
        ],
        dtype=np.uint32,
    )
    # every breakpoint of the table, and its neighbours
    edges = (
        np.arange(0x3D400000, 0x41200000, 0x200000, dtype=np.int64)[:, None] + np.arange(-2, 3)
    ).ravel()
    edges = np.concatenate([edges, edges | 0x80000000]).astype(np.uint32)
    return np.concatenate([sample, special, edges])


def test_tanh_matches_numpy_on_bit_pattern_sample():
    xs = _tanh_probe_bits().view(np.float32)
    ref = bits(np.tanh(xs))
    scalar = np.empty_like(xs)
    _tanh_scalar(xs, scalar)
    vector = xs.copy()
    tanh_inplace(vector)
    assert np.count_nonzero(bits(scalar) != ref) == 0
    assert np.count_nonzero(bits(vector) != ref) == 0


def test_tanh_inplace_every_length_and_offset():
    rng = np.random.default_rng(1)
    for n in range(0, 70):
        x = np.tanh(rng.normal(0, 3, n + 3)).astype(np.float32)[3:] * F32(4)
        y = x.copy()
        tanh_inplace(y)
        assert np.array_equal(bits(y), bits(np.tanh(x)))


def test_tanh_without_fma_differs():
    """Teeth: the same polynomial with separately rounded mul+add is NOT np.tanh."""
    from morphoplast.controller import _TANH_LUT

    xs = np.random.default_rng(2).uniform(-4, 4, 200_000).astype(np.float32)
    ix = bits(xs).astype(np.int64)
    k = np.clip((ix & 0x7FE00000) - 0x3D400000, 0, 0x3E00000) >> 21
    lut = _TANH_LUT
    y = np.abs(xs) - lut[0, k]
    r = lut[7, k] * y + lut[6, k]
    for m in (5, 4, 3, 2, 1):
        r = r * y + lut[m, k]
    r = np.copysign(r, xs)
    assert np.count_nonzero(bits(r) != bits(np.tanh(xs))) > 1000
    # and libm tanh rounded to float32 is not it either
    libm = np.array([math.tanh(float(v)) for v in xs[:20000]], dtype=np.float32)
    assert np.count_nonzero(bits(libm) != bits(np.tanh(xs[:20000]))) > 0


# --------------------------------------------------------------------------
# BLAS-order emulation vs numpy's W @ x
# --------------------------------------------------------------------------


def _random_x(rng, n, k):
    mode = rng.integers(0, 4)
    if mode == 0:
        return rng.uniform(-1, 1, (k, n)).astype(np.float32)
    if mode == 1:  # controller-like: many tanh-saturated exact +-1
        return np.tanh(rng.normal(0, 3, (k, n))).astype(np.float32)
    X = rng.uniform(-1, 1, (k, n)).astype(np.float32)
    if mode == 2:  # exact 0, +-1, -0
        m = rng.random((k, n))
        X[m < 0.2] = 0
        X[(m >= 0.2) & (m < 0.3)] = 1
        X[(m >= 0.3) & (m < 0.4)] = -1
        X[(m >= 0.4) & (m < 0.45)] = -0.0
        return X
    return X * F32(10 ** rng.uniform(-3, 2))  # observation-like scales


def _random_network(rng, n, kind):
    if kind == "sparse":
        e = int(np.clip(round(np.exp(rng.uniform(0, np.log(n * n)))), 1, n * n))
        keys = rng.choice(n * n, size=e, replace=False)
    elif kind == "rows":  # full rows, single-edge rows, self loops
        full = rng.choice(n, size=max(1, n // 8), replace=False)
        single = rng.choice(n, size=max(1, n // 8), replace=False)
        keys = np.concatenate(
            [
                (full[:, None] * n + np.arange(n)).ravel(),
                single * n + rng.integers(0, n, single.size),
                np.arange(n) * (n + 1),  # self loops
            ]
        )
        keys = np.unique(keys)
    else:  # dense
        keys = np.flatnonzero(rng.random(n * n) < rng.uniform(0.5, 1.0))
        if keys.size == 0:
            keys = np.array([0])
    keys = rng.permutation(keys)  # callers' edge order is arbitrary
    post, pre = keys // n, keys % n
    scale = 10 ** rng.uniform(-2, 1)
    w = rng.normal(0, scale, keys.size).astype(np.float32)
    if rng.random() < 0.2:
        w[rng.random(w.size) < 0.1] = 0  # explicit zero weights
    return post, pre, w


ORDERS = pytest.mark.parametrize("order", ["C", "F"])  # sgemv_t, sgemv_n


@ORDERS
def test_blas_order_fuzz_every_n(order):
    """Every N in 1..450, every row, sparse / full-row / dense patterns."""
    rng = np.random.default_rng(1234 if order == "C" else 4321)
    n_cases = 0
    for n in range(1, 451):
        for kind in ("sparse", "rows", "dense"):
            post, pre, w = _random_network(rng, n, kind)
            plan = prepare_matvec(n, post, pre, dense_order=True, w_order=order)
            W = dense_weights(n, post, pre, w, order=order)
            assert W.flags[f"{order}_CONTIGUOUS"]
            X = _random_x(rng, n, 4)
            got = _product(plan, w, X)
            ref = np.stack([W @ x for x in X])
            bad = bits(got) != bits(ref)
            n_cases += X.shape[0]
            assert not bad.any(), f"N={n} {kind}: rows {np.unique(np.nonzero(bad)[1])[:10]} differ"
    assert n_cases == 450 * 3 * 4


@ORDERS
def test_blas_order_adversarial_cancellation(order):
    """x = 1 and weights +-2^24, +-1: each sum reveals how terms were grouped."""
    rng = np.random.default_rng(77)
    for n in list(range(1, 60)) + [63, 64, 65, 66, 67, 100, 129, 175, 258, 420]:
        W = np.zeros((n, n), np.float32, order=order)
        for i in range(n):
            cols = rng.choice(n, size=min(n, 4), replace=False)
            W[i, cols] = rng.choice([2.0**24, -(2.0**24), 1.0, -1.0, 3.0], size=cols.size)
        post, pre = np.nonzero(W)
        plan = prepare_matvec(n, post, pre, dense_order=True, w_order=order)
        x = np.ones(n, np.float32)
        got = np.empty(n, np.float32)
        matvec_f32(plan, W[post, pre][plan.edge_order], x, got)  # the plan form
        assert np.array_equal(bits(got), bits(W @ x)), n


@ORDERS
def test_blas_order_empty_rows_and_no_edges(order):
    for n in (1, 4, 5, 9, 33, 50):
        plan = prepare_matvec(n, [], [], dense_order=True, w_order=order)
        x = np.ones(n, np.float32)
        out = np.full(n, np.nan, np.float32)
        matvec_tanh(plan, np.zeros(0, np.float32), x, out)
        assert np.array_equal(bits(out), np.zeros(n, np.uint32))  # tanh(+0) = +0, as numpy


def test_row_layout_structure():
    """Spot checks of the documented kernel mapping (controller_blas.py)."""
    fused, lanes, rem = sgemv_t_row(100, 0)  # 4x4 kernel, NB = 100 has a lone 4-block
    assert fused and rem == 100 and list(lanes[:12]) == [0, 1, 2, 3, 0, 1, 2, 3, 4, 5, 6, 7]
    fused, lanes, rem = sgemv_t_row(14, 13)  # 14 = 4*3 + 2 rows -> rows 12, 13 via 4x2
    assert not fused and rem == 12 and list(lanes) == [0, 1, 2, 3] * 3
    fused, lanes, rem = sgemv_t_row(21, 20)  # last row via 4x1, alternating registers
    assert not fused and rem == 20
    assert list(lanes) == [0, 1, 2, 3] + [0, 1, 2, 3, 4, 5, 6, 7] * 2
    assert sgemv_t_row(3, 2)[2] == 0  # N=3 last row: all three columns through the C tail

    group, lane = sgemv_n_row(48, 7)  # N <= 48: one fma chain over all columns
    assert not group.any() and not lane.any()
    group, lane = sgemv_n_row(55, 3)  # NB = 52: rows 0..3 two accumulators per block
    assert list(group) == [0] * 8 + [1] * 8 + [2] * 8 + [3] * 8 + [4] * 8 + [5] * 8 + [6] * 4 + [
        7
    ] * 2 + [8]
    assert list(lane[:8]) == [0, 1] * 4 and list(lane[48:]) == [0, 1, 0, 1, 0, 0, 0]
    group, lane = sgemv_n_row(55, 20)  # a 16-row block: one accumulator
    assert not lane.any()
    assert not sgemv_n_row(55, 53)[0].any()  # tail rows: one chain over all columns
    with pytest.raises(ValueError):
        sgemv_t_row(MAX_DENSE_N + 1, 0)


def test_wrong_orders_differ():
    """Teeth: plausible wrong orders are caught by the same comparison."""
    rng = np.random.default_rng(5)
    differs = {"sequential": 0, "other layout": 0}
    for n in (20, 64, 100, 175):
        for _ in range(5):
            post, pre, w = _random_network(rng, n, "dense")
            X = _random_x(rng, n, 4)
            for order, other in (("C", "F"), ("F", "C")):
                W = dense_weights(n, post, pre, w, order=order)
                ref = bits(np.stack([W @ x for x in X]))
                seq = _product(prepare_matvec(n, post, pre, dense_order=False), w, X)
                wrong = _product(prepare_matvec(n, post, pre, True, w_order=other), w, X)
                differs["sequential"] += int(np.count_nonzero(bits(seq) != ref))
                differs["other layout"] += int(np.count_nonzero(bits(wrong) != ref))
    assert differs["sequential"] > 0 and differs["other layout"] > 0

    # Fusing the mul+add kernels (rows of sgemv_kernel_4x2 / 4x1) is also wrong.
    n = 23  # rows 20, 21 -> 4x2, row 22 -> 4x1
    plan = prepare_matvec(n, *np.nonzero(np.ones((n, n))), dense_order=True, w_order="C")
    code = plan.code.copy()
    code[3] = code[4]  # e_fused = e_main: every lane edge through fma
    hits = 0
    for _ in range(50):
        W = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        x = rng.uniform(-1, 1, n).astype(np.float32)
        w = W[plan.post, plan.pre]
        out = np.empty(n, np.float32)
        matvec_f32_raw(code, plan.work, w, x, out)
        hits += int(np.count_nonzero(bits(out[20:]) != bits((W @ x)[20:])))
        assert np.array_equal(bits(out[:20]), bits((W @ x)[:20]))
    assert hits > 0


@njit(cache=True)
def _think(plan, w, x, out, n_think):
    for _ in range(n_think):
        matvec_tanh(plan, w, x, out)
        x[:] = out


def test_reference_w_order_reproduces_published_cartpole_episodes():
    """Why REFERENCE_W_ORDER is "F": on CartPole network 92896 the published
    rewards of seeds #9 and #16 come out of numpy's sgemv_n (F-ordered W), not
    of sgemv_t (C-ordered W); the other 399 golden networks agree with both."""
    gym = pytest.importorskip("gymnasium")
    from golden import load_golden
    from morphoplast.development.network import Network

    assert REFERENCE_W_ORDER == "F"
    record = next(r for r in load_golden("cartpole_networks") if r["network_id"] == 92896)
    net = Network.from_record(record, 4, 2)
    seeds = [record["pool_eval_seeds"][k] for k in (9, 16)]
    want = [record["pool_rewards"][k] for k in (9, 16)]
    env = gym.make("CartPole-v1")

    def episodes(order):
        plan = prepare_matvec(net.n_neurons, net.post, net.pre, w_order=order)
        w = net.weight.astype(np.float32)[plan.edge_order]
        rewards = []
        for seed in seeds:
            x, out = np.zeros(net.n_neurons, np.float32), np.empty(net.n_neurons, np.float32)
            obs, _ = env.reset(seed=seed)
            total, done = 0.0, False
            while not done:
                x[net.inputs] = np.asarray(obs, np.float32)
                _think(plan, w, x, out, net.thinking_steps)
                obs, reward, terminated, truncated, _ = env.step(int(np.argmax(x[net.outputs])))
                total += reward
                done = terminated or truncated
            rewards.append(total)
        return rewards

    assert episodes("F") == want
    assert episodes("C") != want


# --------------------------------------------------------------------------
# Sequential (CSR) path and the selector
# --------------------------------------------------------------------------


def test_uses_sequential_sum_rule():
    assert not uses_sequential_sum(255, 10)
    assert uses_sequential_sum(256, 16 * 256 - 1)
    assert not uses_sequential_sum(256, 16 * 256)
    assert uses_sequential_sum(420, 1100)
    assert not uses_sequential_sum(100, 400)
    assert prepare_matvec(400, [0], [1]).sequential
    assert not prepare_matvec(255, [0], [1]).sequential
    assert not prepare_matvec(
        300, np.repeat(np.arange(300), 16), np.tile(np.arange(16), 300)
    ).sequential


def _python_csr(n, post, pre, w, x):
    y = np.zeros(n, np.float32)
    for i in range(n):
        s = F32(0)
        for k in sorted(np.flatnonzero(post == i), key=lambda k: pre[k]):
            s = F32(s + F32(w[k] * x[pre[k]]))
        y[i] = s
    return y


def test_sequential_matches_python_loop():
    rng = np.random.default_rng(9)
    for n, e in [(1, 1), (7, 20), (256, 300), (300, 4799), (400, 1100), (420, 5000), (333, 1)]:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        w = rng.normal(0, 1, e).astype(np.float32)
        x = _random_x(rng, n, 3)
        plan = prepare_matvec(n, post, pre, dense_order=False)
        got = _product(plan, w, x)
        for r in range(x.shape[0]):
            ref = _python_csr(n, post, pre, w, x[r])
            assert np.array_equal(bits(got[r]), bits(ref)), (n, e)
            W = dense_weights(n, post, pre, w)
            assert np.array_equal(bits(matvec_numpy(W, x[r], sequential=True)), bits(ref))


def test_sequential_matches_scipy_csr():
    sp = pytest.importorskip("scipy.sparse")
    rng = np.random.default_rng(10)
    for _ in range(20):
        n = int(rng.integers(256, 421))
        e = int(rng.integers(n, 16 * n))
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        w = rng.normal(0, 1, e).astype(np.float32)
        W = dense_weights(n, post, pre, w)
        x = np.tanh(rng.normal(0, 2, n)).astype(np.float32)
        plan = prepare_matvec(n, post, pre)
        assert plan.sequential
        got = _product(plan, w, x[None])[0]
        assert np.array_equal(bits(got), bits(sp.csr_matrix(W) @ x))


# --------------------------------------------------------------------------
# The full step, called from njit code as an evaluator would
# --------------------------------------------------------------------------


@njit(cache=True)
def _run_controller(plan, w, inputs, obs, n_think, x, out, trace):
    """Per env step write the observation, then n_think times x <- tanh(W x).

    Even steps use the plan form, odd steps the raw form with unpacked arrays.
    """
    code, work = plan.code, plan.work
    for step in range(obs.shape[0]):
        for k in range(inputs.shape[0]):
            x[inputs[k]] = obs[step, k]
        for _ in range(n_think):
            if step % 2 == 0:
                matvec_tanh(plan, w, x, out)
            else:
                matvec_tanh_raw(code, work, w, x, out)
            x[:] = out
        trace[step] = x


def test_controller_loop_matches_numpy_reference():
    rng = np.random.default_rng(11)
    cases = [(6, 9), (9, 30), (25, 48), (48, 200), (49, 200), (100, 400), (175, 800)]
    for n, e in cases + [(300, 6000), (400, 1100)]:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        w = rng.normal(0, 1.5, e).astype(np.float32)
        inputs = np.arange(4) % n
        obs = rng.normal(0, 1, (30, 4)).astype(np.float32)
        plan = prepare_matvec(n, post, pre)
        x, out = np.zeros(n, np.float32), np.empty(n, np.float32)
        trace = np.empty((obs.shape[0], n), np.float32)
        _run_controller(plan, w[plan.edge_order], inputs, obs, 5, x, out, trace)

        W = dense_weights(n, post, pre, w)
        seq = uses_sequential_sum(n, e)
        xr = np.zeros(n, np.float32)
        for step in range(obs.shape[0]):
            xr[inputs] = obs[step]
            for _ in range(5):
                xr = matvec_tanh_numpy(W, xr, sequential=seq)
            assert np.array_equal(bits(trace[step]), bits(xr)), (n, e, step)


# --------------------------------------------------------------------------
# Plan bookkeeping
# --------------------------------------------------------------------------


def test_plan_edge_order_and_validation():
    post = np.array([2, 0, 1, 2, 0])
    pre = np.array([1, 2, 0, 2, 0])
    plan = prepare_matvec(3, post, pre)
    assert np.array_equal(plan.post, post[plan.edge_order])
    assert np.array_equal(plan.pre, pre[plan.edge_order])
    assert sorted(plan.edge_order) == list(range(5))
    with pytest.raises(ValueError, match="duplicate"):
        prepare_matvec(3, [0, 0], [1, 1])
    with pytest.raises(ValueError, match="outside"):
        prepare_matvec(3, [3], [0])
    with pytest.raises(ValueError, match="multi-threaded"):
        prepare_matvec(MAX_DENSE_N + 1, [0], [0], dense_order=True)
