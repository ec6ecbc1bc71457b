"""The compiled controller against what the reference computes, bit for bit.

The reference (spec sections 3, 8; established on the golden episodes): ``W @ x`` as
NumPy float32 with a C-ordered W (OpenBLAS sgemv_t, as its SkylakeX core sums), or the
sequential CSR sum for N >= 256 and E < 16 N; then tanh in float64 rounded once to
float32. ``sgemv_t_numpy`` models that BLAS in plain NumPy, so every test here runs on
any CPU; this machine's own ``W @ x`` is compared where its OpenBLAS core is SkylakeX.
"""

import math

import numpy as np
import pytest
from morphoplast.evaluation.controller import (
    LANES,
    MAX_DENSE_N,
    REFERENCE_W_ORDER,
    blas_is_the_reference,
    check_numpy_matches_reference,
    dense_weights,
    fma_f32_numpy,
    lanes_iteration,
    lanes_muladd,
    lanes_muladd_exact,
    lanes_muladd_small,
    lanes_row_flags,
    lanes_tanh,
    matvec_f32,
    matvec_f32_raw,
    matvec_numpy,
    matvec_tanh,
    matvec_tanh_numpy,
    matvec_tanh_raw,
    prepare_lanes,
    prepare_matvec,
    restrict_plan,
    rows_reaching,
    sgemv_t_numpy,
    tanh_inplace,
    tanh_numpy,
    tanh_reference,
    uses_sequential_sum,
)
from morphoplast.evaluation.controller import lanes as lanes_module
from morphoplast.evaluation.controller.blas import sgemv_t_row
from morphoplast.evaluation.controller.intrinsics import fma_f32
from morphoplast.evaluation.controller.tanh import tanh_inplace_by_ranges, tanh_rows
from morphoplast.evaluation.rollout import _think_block_grouped
from morphoplast.evaluation.rollout_rules import SUM_A, SUM_B, SUM_Q, _add_neuron_sums, _neuron_sums
from numba import njit

F32 = np.float32


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@njit(cache=True)
def _glibc_tanh(xs, out):
    """The reference's tanh, np.float32(math.tanh(np.float64(x))), in a loop."""
    for i in range(xs.shape[0]):
        out[i] = np.float32(math.tanh(np.float64(xs[i])))


def glibc_tanh(xs):
    out = np.empty_like(xs)
    _glibc_tanh(xs, out)
    return out


@njit(cache=True)
def _tanh_scalar(xs, out):
    for i in range(xs.shape[0]):
        out[i] = tanh_reference(xs[i])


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

IDENT, SMALL, SAT = 0x39000000, 0x3D800000, 0x4111999A  # 2^-13, 2^-4, 9.1f: range edges


def _tanh_probe_bits():
    # every 61st of all 2^32 patterns (~70M, both signs, subnormals, inf, nan)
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
    # 2000 patterns around each edge between the computation ranges
    edges = (np.array([IDENT, SMALL, SAT], np.int64)[:, None] + np.arange(-1000, 1000)).ravel()
    edges = np.concatenate([edges, edges | 0x80000000]).astype(np.uint32)
    return np.concatenate([sample, special, edges])


def test_tanh_reference_equals_glibc_on_bit_pattern_sample():
    xs = _tanh_probe_bits().view(np.float32)
    ref = bits(glibc_tanh(xs))
    scalar = np.empty_like(xs)
    _tanh_scalar(xs, scalar)
    vector = xs.copy()
    tanh_inplace(vector)
    by_ranges = xs.copy()
    tanh_inplace_by_ranges(by_ranges)
    assert np.count_nonzero(bits(scalar) != ref) == 0
    assert np.count_nonzero(bits(vector) != ref) == 0
    assert np.count_nonzero(bits(by_ranges) != ref) == 0


# the two lane forms of the tanh: row by row (lanes_tanh) and by ranges (tanh_rows)
LANE_TANHS = pytest.mark.parametrize(
    "tanh_lanes", [tanh_inplace, tanh_inplace_by_ranges], ids=["row_by_row", "by_ranges"]
)


def _mismatches_with_glibc(first: int, last: int, tanh_lanes) -> int:
    """How many float32 with |bits| in [first, last] (both signs) ``tanh_lanes`` gives
    other bits than glibc for, in blocks of 2^23 to bound the memory."""
    count = 0
    for sign in (0, 0x80000000):
        for start in range(first, last + 1, 1 << 23):
            b = np.arange(start, min(start + (1 << 23), last + 1), dtype=np.int64) | sign
            xs = b.astype(np.uint32).view(np.float32)
            got = xs.copy()
            tanh_lanes(got)
            count += np.count_nonzero(bits(got) != bits(glibc_tanh(xs)))
    return count


@LANE_TANHS
def test_tanh_reference_every_float_of_the_float32_range(tanh_lanes):
    """Every float32 in [2^-13, 2^-4] (both signs, ~150M), where the lane kernels compute
    in float32. (Checked offline: all 2^32 patterns.)"""
    assert _mismatches_with_glibc(IDENT, SMALL, tanh_lanes) == 0


@LANE_TANHS
def test_tanh_reference_every_float_of_the_float64_range(tanh_lanes):
    """Every float32 in [2^-4, 9.1] (both signs, ~120M), where the lane kernels compute in
    float64 (its exp polynomial by Estrin's scheme)."""
    assert _mismatches_with_glibc(SMALL, SAT, tanh_lanes) == 0


def test_tanh_numpy_float64_is_the_reference_tanh():
    xs = np.random.default_rng(3).normal(0, 1, 1_000_000).astype(np.float32)
    xs *= F32(10) ** np.random.default_rng(4).integers(-9, 2, xs.size).astype(np.float32)
    assert np.array_equal(bits(tanh_numpy(xs)), bits(glibc_tanh(xs)))


@njit(cache=True)
def _lanes_tanh(a, offset):
    return lanes_tanh(a, offset)


def test_lanes_tanh_leaves_only_flagged_lanes_for_the_caller():
    rng = np.random.default_rng(5)
    flagged_total = 0
    for _ in range(200):
        x = (rng.normal(0, 1, LANES) * F32(10) ** rng.integers(-12, 1, LANES)).astype(np.float32)
        y = x.copy()
        mask = _lanes_tanh(y, 0)
        flagged = (mask >> np.arange(LANES)) & 1 == 1
        ref = glibc_tanh(x)
        assert np.array_equal(bits(y[flagged]), bits(x[flagged]))  # untouched
        assert np.array_equal(bits(y[~flagged]), bits(ref[~flagged]))
        flagged_total += flagged.sum()
    assert flagged_total <= 2  # only near-midpoint arguments (a few in a million) and NaN
    x = np.array([np.nan, 1.0, -20.0, np.inf, -0.5, 3e-3, 1e-30, 0.0] * 2, np.float32)
    y = x.copy()
    mask = _lanes_tanh(y, 0)
    assert mask & 0xFFFF == 0b0000000100000001  # just the NaNs
    assert np.array_equal(bits(y[1:8]), bits(glibc_tanh(x[1:8])))


def test_lanes_tanh_rows_of_every_mix_of_ranges():
    """Each range's arithmetic runs only when some lane of the row is in it: every subset of
    {tiny, float32 range, float64 range, saturated, inf} in one row, in random lanes."""
    rng = np.random.default_rng(6)
    pools = [
        lambda k: rng.uniform(0, 2**-13, k),  # tiny: x itself
        lambda k: rng.uniform(2**-13, 2**-4, k),  # _tanh_small
        lambda k: rng.uniform(2**-4, 9.1, k),  # _tanh_mid
        lambda k: rng.uniform(9.1, 1e4, k),  # +-1
        lambda k: np.full(k, np.inf),
    ]
    for subset in range(1, 1 << len(pools)):
        chosen = [p for i, p in enumerate(pools) if subset >> i & 1]
        for _ in range(20):
            kind = np.r_[np.arange(len(chosen)), rng.integers(0, len(chosen), LANES)][:LANES]
            x = np.empty(LANES)
            for i, pool in enumerate(chosen):
                x[kind == i] = pool(int((kind == i).sum()))
            x = (x * rng.choice([-1.0, 1.0], LANES))[rng.permutation(LANES)].astype(np.float32)
            y = x.copy()
            mask = _lanes_tanh(y, 0) & 0xFFFF
            for j in range(LANES):
                if mask >> j & 1:
                    y[j] = tanh_reference(y[j])
            assert np.array_equal(bits(y), bits(glibc_tanh(x))), (subset, x)


@njit(cache=True)
def _tanh_rows(Y, yo, listed, every_row):
    if every_row:
        tanh_rows(Y, yo, None, listed.shape[0])
    else:
        tanh_rows(Y, yo, listed, listed.shape[0])


def test_tanh_rows_by_ranges_every_mix_and_only_the_rows_it_is_given():
    """``tanh_rows`` (the lockstep kernels' tanh where subnormals are fast) on blocks of up
    to three rounds of rows, each row a random mix of the ranges (zeros, subnormals, tiny,
    both arithmetic ranges, saturated, inf, NaN, the range edges) or one value in every
    lane, at an offset: the listed rows become their tanh, in any order, every other float
    of the array keeps its bits."""
    rng = np.random.default_rng(11)
    specials = np.array([0.0, -0.0, 1e-45, -1e-45, 2**-13, 2**-4, -(2**-4), 9.1, -9.1, 1.0,
                         np.inf, -np.inf, np.nan], np.float32)  # fmt: skip

    def values(k):
        kind = rng.integers(0, 4, k)
        v = rng.choice([-1.0, 1.0], k) * 2.0 ** rng.uniform(-150, 5, k)  # every exponent
        v[kind == 1] = rng.uniform(-9.5, 9.5, (kind == 1).sum())
        v[kind == 2] = rng.choice(specials, (kind == 2).sum())
        return v.astype(np.float32)

    for trial in range(120):
        n = int(rng.integers(1, 700))
        yo = int(rng.integers(0, 3)) * LANES
        Y = np.zeros(yo + (n + 2) * LANES, np.float32)
        rows = values(n * LANES) if trial % 3 else np.repeat(values(n), LANES)
        Y[yo : yo + n * LANES] = rows
        every_row = trial % 2 == 0
        listed = np.arange(n) if every_row else rng.permutation(n)[: rng.integers(0, n + 1)]
        listed = (listed * LANES).astype(np.int32)
        want = Y.copy()
        at = (yo + listed[:, None] + np.arange(LANES)).ravel()
        want[at] = glibc_tanh(Y[at])
        _tanh_rows(Y, yo, listed, every_row)
        assert np.array_equal(bits(Y), bits(want)), (trial, n, yo)


@njit(cache=True)
def _tiny_lanes_beside_a_small_one(sign):
    """Every float32 bit pattern below 2^-13 (with ``sign``), 15 at a time in lanes 1..15
    of a row whose lane 0 is in the float32 range: the first pattern ``lanes_tanh`` does
    not leave as it is (or flags), or -1."""
    row = np.empty(LANES, np.float32)
    lane_bits = row.view(np.int32)
    start = 0
    while start < IDENT:
        lane_bits[0] = 0x3C000000  # 2^-7: the row takes the float32 range
        for j in range(1, LANES):
            lane_bits[j] = min(start + j - 1, IDENT - 1) | sign
        mask = lanes_tanh(row, 0)
        for j in range(1, LANES):
            if (mask >> j) & 1 or lane_bits[j] != min(start + j - 1, IDENT - 1) | sign:
                return min(start + j - 1, IDENT - 1)
        start += LANES - 1
    return -1


@pytest.mark.parametrize("sign", [0, -(1 << 31)])
def test_lanes_tanh_leaves_every_tiny_float_beside_small_ones(sign):
    """Below 2^-13 the result is x itself; in a row that takes the float32 range (no lane
    at 2^-4 or above) those lanes compute that range's formula on x where subnormal
    arithmetic is fast, which must give x back bit for bit: every such float32, zeros
    and subnormals included, checked."""
    assert _tiny_lanes_beside_a_small_one(np.int32(sign)) == -1


@LANE_TANHS
def test_tanh_inplace_every_length_and_offset(tanh_lanes):
    rng = np.random.default_rng(1)
    for n in range(0, 70):
        x = (rng.normal(0, 1, n + 3) * 10.0 ** rng.uniform(-6, 1, n + 3)).astype(np.float32)[3:]
        y = x.copy()
        tanh_lanes(y)
        assert np.array_equal(bits(y), bits(glibc_tanh(x)))


@njit(cache=True)
def _tanh_small_unguarded(xs, out):
    """The float32 computation of the [2^-13, 2^-4) range, without the midpoint check."""
    c3, c5, c7, c9 = (
        np.float32(-1 / 3),
        np.float32(2 / 15),
        np.float32(-17 / 315),
        np.float32(62 / 2835),
    )
    for i in range(xs.shape[0]):
        x = xs[i]
        x2 = x * x
        out[i] = x + x * (x2 * (((c9 * x2 + c7) * x2 + c5) * x2 + c3))


def test_tanh_teeth_numpy_float32_and_the_unguarded_fast_path_differ():
    """np.tanh in float32 (the SIMD tanh) is not the reference's tanh, and the fast float32
    range needs its midpoint check."""
    xs = np.random.default_rng(2).uniform(-4, 4, 200_000).astype(np.float32)
    assert np.count_nonzero(bits(np.tanh(xs)) != bits(glibc_tanh(xs))) > 1000
    b = np.arange(IDENT, SMALL, 7, dtype=np.int64).astype(np.uint32)
    xs = b.view(np.float32)
    fast = np.empty_like(xs)
    _tanh_small_unguarded(xs, fast)
    assert np.count_nonzero(bits(fast) != bits(glibc_tanh(xs))) > 0


# --------------------------------------------------------------------------
# The compiled sgemv_t vs its NumPy model (and this machine's BLAS, where it is the
# reference's)
# --------------------------------------------------------------------------


def reference_product(W, X):
    """The reference's C-ordered ``W @ x`` for every row of X, from the NumPy model."""
    return np.stack([sgemv_t_numpy(W, x) for x in X])


@njit(cache=True)
def _fma_compiled(a, b, c, out):
    for i in range(a.size):
        out[i] = fma_f32(a[i], b[i], c[i])


def test_fma_f32_numpy_rounds_once():
    """NumPy's fma equals the hardware fma (llvm.fma.f32), including sums that lie within
    an ulp of a float32 rounding midpoint, where rounding twice (float64, then float32)
    goes wrong; and the plain float64 route does go wrong there (teeth)."""
    rng = np.random.default_rng(8)
    k = 200_000
    with np.errstate(over="ignore"):  # magnitudes up to 1e40 on purpose: some cast to inf
        a = (rng.normal(size=k) * 10.0 ** rng.integers(-20, 20, k)).astype(np.float32)
        b = (rng.normal(size=k) * 10.0 ** rng.integers(-20, 20, k)).astype(np.float32)
        c = (rng.normal(size=k) * 10.0 ** rng.integers(-20, 20, k)).astype(np.float32)
        # near midpoints: c cancels a * b down to a float32 midpoint, plus or minus a little
        p = a.astype(np.float64) * b
        mid = p.astype(np.float32).astype(np.float64)
        mid = mid + np.spacing(mid.astype(np.float32)).astype(np.float64) / 2
        c_mid = (mid - p + rng.normal(size=k) * np.abs(p) * 2.0**-60).astype(np.float32)
    c[: k // 2] = c_mid[: k // 2]
    special = np.array([0.0, -0.0, np.inf, -np.inf, 1e-45, -1e-45, 3.4e38], np.float32)
    a = np.concatenate([a, np.repeat(special, 7)])  # every pair of specials,
    b = np.concatenate([b, np.tile(special, 7)])  # with a special addend
    c = np.concatenate([c, rng.choice(special, 49)])
    want = np.empty_like(a)
    _fma_compiled(a, b, c, want)
    with np.errstate(invalid="ignore", over="ignore"):
        got = fma_f32_numpy(a, b, c)
        twice = (a.astype(np.float64) * b + c).astype(np.float32)
    same = (bits(got) == bits(want)) | (np.isnan(got) & np.isnan(want))
    assert same.all(), f"{np.count_nonzero(~same)} differ, first at {np.flatnonzero(~same)[0]}"
    assert np.count_nonzero(bits(twice) != bits(want)) > 0


def test_numpy_model_of_the_blas_equals_the_compiled_kernels_every_n():
    """Two writings of blas.py's recipe: ``sgemv_t_numpy`` (dense, lanes at once) and the
    compiled plan (edges only), on every N of the fuzz below (the model is tied to
    OpenBLAS itself by the golden episodes and, on a SkylakeX core, by
    ``test_this_machines_blas_is_the_model``)."""
    rng = np.random.default_rng(99)
    for n in list(range(1, 70)) + [97, 100, 127, 128, 129, 130, 257, 420, MAX_DENSE_N]:
        post, pre, w = _random_network(rng, n, ("sparse", "rows", "dense")[n % 3])
        plan = prepare_matvec(n, post, pre, dense_order=True)
        X = _random_x(rng, n, 3)
        got = _product(plan, w, X)
        ref = reference_product(dense_weights(n, post, pre, w), X)
        assert np.array_equal(bits(got), bits(ref)), n


def _openblas_core():
    from threadpoolctl import threadpool_info

    return next(
        (i.get("architecture") for i in threadpool_info() if i["internal_api"] == "openblas"),
        None,
    )


def test_this_machines_blas_is_the_model():
    """On an OpenBLAS SkylakeX core (the reference's), numpy's own ``W @ x`` is the model,
    on every N of a fuzz. Other cores (Haswell, Zen, ...) sum in other orders; cores that
    reuse the SkylakeX kernels (Cooperlake, SapphireRapids) would match and are checked."""
    core = _openblas_core()
    if not blas_is_the_reference():
        assert core != "SkylakeX", "OpenBLAS's SkylakeX kernels no longer sum as modelled"
        pytest.skip(f"this machine's OpenBLAS core {core} sums otherwise than SkylakeX's")
    rng = np.random.default_rng(4321)
    for n in range(1, 451):
        post, pre, w = _random_network(rng, n, ("sparse", "rows", "dense")[n % 3])
        W = dense_weights(n, post, pre, w)
        X = _random_x(rng, n, 2)
        assert np.array_equal(bits(np.stack([W @ x for x in X])), bits(reference_product(W, X)))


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


def test_blas_order_fuzz_every_n():
    """Every N in 1..450, every row, sparse / full-row / dense patterns."""
    rng = np.random.default_rng(1234)
    n_cases = 0
    for n in range(1, 451):
        for kind in ("sparse", "rows", "dense"):
            post, pre, w = _random_network(rng, n, kind)
            plan = prepare_matvec(n, post, pre, dense_order=True)
            W = dense_weights(n, post, pre, w)
            assert W.flags["C_CONTIGUOUS"]
            X = _random_x(rng, n, 4)
            got = _product(plan, w, X)
            ref = reference_product(W, X)
            bad = bits(got) != bits(ref)
            n_cases += X.shape[0]
            assert not bad.any(), f"N={n} {kind}: rows {np.unique(np.nonzero(bad)[1])[:10]} differ"
    assert n_cases == 450 * 3 * 4


def test_blas_order_adversarial_cancellation():
    """x = 1 and weights +-2^24, +-1: each sum reveals how terms were grouped."""
    rng = np.random.default_rng(77)
    for n in list(range(1, 60)) + [63, 64, 65, 66, 67, 100, 129, 175, 258, 420]:
        W = np.zeros((n, n), np.float32)
        for i in range(n):
            cols = rng.choice(n, size=min(n, 4), replace=False)
            W[i, cols] = rng.choice([2.0**24, -(2.0**24), 1.0, -1.0, 3.0], size=cols.size)
        post, pre = np.nonzero(W)
        plan = prepare_matvec(n, post, pre, dense_order=True)
        x = np.ones(n, np.float32)
        got = np.empty(n, np.float32)
        matvec_f32(plan, W[post, pre][plan.edge_order], x, got)  # the plan form
        assert np.array_equal(bits(got), bits(sgemv_t_numpy(W, x))), n


def test_blas_order_empty_rows_and_no_edges():
    for n in (1, 4, 5, 9, 33, 50):
        plan = prepare_matvec(n, [], [], dense_order=True)
        x = np.ones(n, np.float32)
        out = np.full(n, np.nan, np.float32)
        matvec_tanh(plan, np.zeros(0, np.float32), x, out)
        assert np.array_equal(bits(out), np.zeros(n, np.uint32))  # tanh(+0) = +0, as numpy


def test_row_layout_structure():
    """Spot checks of the documented kernel mapping (evaluation/controller/blas.py)."""
    fused, lanes, rem = sgemv_t_row(100, 0)  # 4x4 kernel, NB = 100 has a lone 4-block
    assert fused and rem == 100 and list(lanes[:12]) == [0, 1, 2, 3, 0, 1, 2, 3, 4, 5, 6, 7]
    fused, lanes, rem = sgemv_t_row(14, 13)  # 14 = 4*3 + 2 rows -> rows 12, 13 via 4x2
    assert not fused and rem == 12 and list(lanes) == [0, 1, 2, 3] * 3
    fused, lanes, rem = sgemv_t_row(21, 20)  # last row via 4x1, alternating registers
    assert not fused and rem == 20
    assert list(lanes) == [0, 1, 2, 3] + [0, 1, 2, 3, 4, 5, 6, 7] * 2
    assert sgemv_t_row(3, 2)[2] == 0  # N=3 last row: all three columns through the C tail
    with pytest.raises(ValueError):
        sgemv_t_row(MAX_DENSE_N + 1, 0)


def test_wrong_orders_differ():
    """Teeth: plausible wrong orders are caught by the same comparison."""
    rng = np.random.default_rng(5)
    differs = {"sequential": 0, "F-ordered W": 0}
    for n in (20, 64, 100, 175):
        for _ in range(5):
            post, pre, w = _random_network(rng, n, "dense")
            X = _random_x(rng, n, 4)
            ref = bits(reference_product(dense_weights(n, post, pre, w), X))
            seq = _product(prepare_matvec(n, post, pre, dense_order=False), w, X)
            fortran = np.stack([dense_weights(n, post, pre, w, order="F") @ x for x in X])
            differs["sequential"] += int(np.count_nonzero(bits(seq) != ref))
            differs["F-ordered W"] += int(np.count_nonzero(bits(fortran) != ref))
    assert differs["sequential"] > 0 and differs["F-ordered W"] > 0

    # Fusing the mul+add kernels (rows of sgemv_kernel_4x2 / 4x1) is also wrong.
    n = 23  # rows 20, 21 -> 4x2, row 22 -> 4x1
    plan = prepare_matvec(n, *np.nonzero(np.ones((n, n))), dense_order=True)
    code = plan.code.copy()
    code[3] = code[4]  # e_fused = e_main: every lane edge through fma
    hits = 0
    for _ in range(50):
        W = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        x = rng.uniform(-1, 1, n).astype(np.float32)
        w = W[plan.post, plan.pre]
        out = np.empty(n, np.float32)
        matvec_f32_raw(code, plan.work, w, x, out)
        ref = sgemv_t_numpy(W, x)
        hits += int(np.count_nonzero(bits(out[20:]) != bits(ref[20:])))
        assert np.array_equal(bits(out[:20]), bits(ref[:20]))
    assert hits > 0


def test_numpy_tanh_on_this_machine_is_the_reference_tanh():
    check_numpy_matches_reference()


# --------------------------------------------------------------------------
# The golden episodes pin the reference's semantics down
# --------------------------------------------------------------------------


def _fortran_blas(W, x):
    return np.asfortranarray(W) @ x  # OpenBLAS sgemv_n: another order


def _numpy_episode(net, env, seed, product, tanh, eta=0.0, decay=0.0):
    """One episode of the reference controller in plain NumPy, the sum ``product(W, x)``."""
    n = net.n_neurons
    w0 = net.weight.astype(np.float32)
    w, p = w0.copy(), np.zeros_like(w0)
    x = np.zeros(n, np.float32)
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        x[net.inputs] = np.asarray(obs, np.float32)
        W = dense_weights(n, net.post, net.pre, w)
        h = np.zeros_like(w0)
        for _ in range(net.thinking_steps):
            y = tanh(product(W, x))
            h += y[net.post] * x[net.pre]
            x = y
        obs, reward, terminated, truncated, _ = env.step(int(np.argmax(x[net.outputs])))
        total += reward
        if eta:
            p_new = np.float32(1.0 - decay) * p + np.float32(eta) * h
            w = w + (p_new - p)
            p = p_new
        if terminated or truncated:
            return total


GOLDEN_CASES = [
    # (network id, golden file, which episodes, eta, decay)
    (92896, "cartpole_networks", "pool #9, #16", 0.0, 0.0),
    (181585, "cartpole_plastic", "seed 54", 0.0, 0.0),
    (119087, "cartpole_plastic", "seed 56", 0.2, 0.1),
]


def _golden_case(network_id, name):
    from golden import load_golden
    from morphoplast.development import Genome, grow_network
    from morphoplast.development.network import Network

    if name == "cartpole_networks":
        rec = next(r for r in load_golden(name) if r["network_id"] == network_id)
        net = Network.from_record(rec, 4, 2)
        return net, [(rec["pool_eval_seeds"][k], rec["pool_rewards"][k]) for k in (9, 16)]
    rec = next(r for r in load_golden(name) if r["network_id"] == network_id)
    return grow_network(Genome.from_dict(rec["genome"]), 4, 2), rec["points"]


def test_golden_episodes_need_c_order_and_float64_tanh():
    """The C-ordered sgemv_t sum (its NumPy model) + float64 tanh reproduces the three
    episodes below; float32 (SIMD) tanh breaks the first two, an F-ordered W (sgemv_n) the
    third (the evaluator's tests check all golden episodes with the compiled controller)."""
    gym = pytest.importorskip("gymnasium")
    assert REFERENCE_W_ORDER == "C"
    env = gym.make("CartPole-v1")
    float32_tanh = np.tanh  # numpy's float32 SIMD tanh

    net, episodes = _golden_case(92896, "cartpole_networks")
    for seed, want in episodes:
        assert _numpy_episode(net, env, seed, sgemv_t_numpy, tanh_numpy) == want
    assert any(
        _numpy_episode(net, env, s, sgemv_t_numpy, float32_tanh) != want for s, want in episodes
    )

    net, points = _golden_case(181585, "cartpole_plastic")
    frozen = next(p for p in points if p["eta"] == 0.0)
    want = frozen["rewards"][frozen["seeds"].index(54)]
    assert _numpy_episode(net, env, 54, sgemv_t_numpy, tanh_numpy) == want == 130
    assert _numpy_episode(net, env, 54, sgemv_t_numpy, float32_tanh) != want

    net, points = _golden_case(119087, "cartpole_plastic")
    point = next(p for p in points if (p["eta"], p["decay"]) == (0.2, 0.1))
    want = point["rewards"][point["seeds"].index(56)]
    assert _numpy_episode(net, env, 56, sgemv_t_numpy, tanh_numpy, 0.2, 0.1) == want == 476
    assert _numpy_episode(net, env, 56, _fortran_blas, tanh_numpy, 0.2, 0.1) != want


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
# Lockstep form == one-vector form, lane by lane
# --------------------------------------------------------------------------


@njit(cache=True)
def _iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo, shared_w=None):
    lanes_iteration(ops, meta, W, wo, X, xo, Y, yo, FX, FY, fo, shared_w)


@njit(cache=True)
def _row_flags(X, xo, n, F, fo):
    lanes_row_flags(X, xo, n, F, fo)


@njit(cache=True)
def _one_vector_rows(plan, w, X, Y):
    for r in range(X.shape[0]):
        matvec_tanh(plan, w, X[r], Y[r])


def _lanes_vs_one_vector(rng, n, post, pre, w, dense_order=None, iterations=3, shared=False):
    """Run ``iterations`` lockstep iterations on LANES random states; compare every lane.
    shared: every lane has the weights w, given as ``shared_w`` (a frozen batch); where the
    rows program runs, W is then all NaN, so that reading it would show."""
    plan = prepare_matvec(n, post, pre, dense_order=dense_order)
    prog = prepare_lanes(plan)
    wp = w[plan.edge_order]
    e, rows = plan.n_edges, prog.n_rows
    # states from +-10 down to subnormal (1e-42), products and sums of every kind
    X = (rng.normal(0, 1, (LANES, n)) * 10.0 ** rng.uniform(-42, 1, (LANES, n))).astype(F32)
    # lanes get different weights too (as plastic lanes do), unless shared
    Wl = np.zeros((e + 1) * LANES, F32)
    w_lanes = (wp[:, None] * rng.uniform(0.5, 1.5, (e, LANES))).astype(F32)
    if shared:
        w_lanes = np.repeat(wp[:, None], LANES, axis=1)
    Wl[: e * LANES] = w_lanes.ravel()
    if shared and prog.meta[lanes_module._M_ROWS_AT] >= 0:  # the rows program reads w, not W
        Wl[:] = np.nan
    A = np.zeros(rows * LANES, F32)
    B = np.full(rows * LANES, np.nan, F32)  # scratch rows may hold anything...
    B[prog.meta[3] * LANES : (prog.meta[3] + 1) * LANES] = 0.0  # ...but ZERO is zero
    A[: n * LANES] = X.T.ravel()
    FA, FB = np.zeros(rows, np.uint8), np.zeros(rows, np.uint8)
    _row_flags(A, 0, n, FA, 0)
    ref = X.copy()
    for _ in range(iterations):
        _iteration(prog.ops, prog.meta, Wl, 0, A, 0, B, 0, FA, FB, 0, wp if shared else None)
        A, B, FA, FB = B, A, FB, FA
        flags_again = np.zeros(rows, np.uint8)
        _row_flags(A, 0, n, flags_again, 0)
        assert np.array_equal(FA[:n], flags_again[:n])  # the iteration's own flags
        for j in range(LANES):
            out = np.empty(n, F32)
            _one_vector_rows(plan, np.ascontiguousarray(w_lanes[:, j]), ref[j : j + 1], out[None])
            ref[j] = out
        got = A[: n * LANES].reshape(n, LANES).T
        # bit for bit, except that a zero may differ in sign (see evaluation/controller/lanes.py)
        same = (bits(got) == bits(ref)) | ((got == 0) & (ref == 0))
        assert same.all(), (n, plan.n_edges, plan.order, np.argwhere(~same)[:5])


def test_lanes_equal_the_one_vector_controller_every_n():
    rng = np.random.default_rng(21)
    for n in list(range(1, 70)) + [97, 100, 101, 130, 200, 255]:
        for kind in ("sparse", "rows", "dense"):
            post, pre, w = _random_network(rng, n, kind)
            _lanes_vs_one_vector(rng, n, post, pre, w, dense_order=True)


def test_lanes_equal_the_one_vector_controller_sequential_and_empty():
    rng = np.random.default_rng(22)
    for n, e in [(256, 300), (300, 900), (400, 1100), (420, 5000), (333, 1), (9, 0), (300, 0)]:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        w = rng.normal(0, 1, e).astype(np.float32)
        _lanes_vs_one_vector(rng, n, post, pre, w)
        _lanes_vs_one_vector(rng, n, post, pre, w, shared=True)  # a frozen batch's weights


def test_lanes_with_shared_weights_every_n():
    # the shared weights of a frozen batch on every plan kind (only the rows program reads
    # them; the other forms read W, which then holds them in every lane)
    rng = np.random.default_rng(23)
    for n in [1, 7, 33, 100, 255]:
        for kind in ("sparse", "rows", "dense"):
            post, pre, w = _random_network(rng, n, kind)
            _lanes_vs_one_vector(rng, n, post, pre, w, dense_order=True, shared=True)


def test_rows_only_program_is_the_general_ones_rows(monkeypatch):
    # where subnormal products are fast a sequential plan's program skips the instruction
    # sections, which only the subnormal-safe kernels run: the same buffers, computed rows,
    # rows program and trace edges as the general builder's (here made to build them all)
    rng = np.random.default_rng(24)
    for n, e in [(256, 300), (400, 1100), (420, 5000), (333, 1), (300, 0)]:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        plan = prepare_matvec(n, post, pre)
        for rows in (None, rows_reaching(n, post, pre, [0, n - 1])):
            p = plan if rows is None else restrict_plan(plan, rows)
            monkeypatch.setattr(lanes_module, "SLOW_SUBNORMALS", False)
            short = prepare_lanes(p, rows)
            monkeypatch.setattr(lanes_module, "SLOW_SUBNORMALS", True)
            full = prepare_lanes(p, rows)
            rows_at = lanes_module._M_ROWS_AT
            assert short.meta[rows_at] >= 0 and full.meta[rows_at] == -1
            assert np.array_equal(short.meta[:5], full.meta[:5])  # N, E, rows, ZERO, TMP
            computed = int(full.meta[lanes_module._M_ROWS_COMPUTED])
            assert short.meta[lanes_module._M_ROWS_COMPUTED] == computed
            listed = short.ops[short.meta[rows_at] - computed : short.meta[rows_at]]
            assert np.array_equal(listed, full.ops[full.ops.size - computed :])
            keep = np.ones(n, bool) if rows is None else rows
            words = lanes_module._row_groups_program(p.post.astype(np.int64), p.pre, keep)
            assert np.array_equal(short.ops[short.meta[rows_at] :], words)
            assert np.array_equal(short.edges, full.edges)


def _rows_of_program(words):
    """(row, first, pres) per row of a ``_rows_program``."""
    out, k = [], 0
    while k < words.size:
        count = int(words[k + 2])
        out.append((int(words[k]), int(words[k + 1]), tuple(words[k + 3 : k + 3 + count])))
        k += 3 + count
    return out


def _rows_of_groups(words):
    """(row, first, pres) per row of a ``_row_groups_program``, and the groups' counts."""
    out, counts, k = [], [], 1
    for _ in range(int(words[0])):
        count, n_rows = int(words[k]), int(words[k + 1])
        counts.append(count)
        k += 2
        for _ in range(n_rows):
            out.append((int(words[k]), int(words[k + 1]), tuple(words[k + 2 : k + 2 + count])))
            k += 2 + count
    assert k == words.size
    return out, counts


def test_row_groups_hold_the_rows_program_by_count():
    """``_row_groups_program``: the rows of ``_rows_program`` in its order, each with its
    first edge and its pre list, grouped by edge count (one group per count, ascending;
    rows of 0 edges and rows beyond ``_UNROLLED`` edges included)."""
    rng = np.random.default_rng(31)
    for n, e in [(256, 300), (400, 1100), (300, 4000), (333, 1), (300, 0)]:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = np.sort(keys // n), keys % n
        order = np.lexsort((pre, post))
        post, pre = post[order], pre[order]
        for computed in (np.ones(n, bool), rng.random(n) < 0.5):
            rows = _rows_of_program(lanes_module._rows_program(post, pre, computed))
            grouped, counts = _rows_of_groups(lanes_module._row_groups_program(post, pre, computed))
            assert grouped == rows
            assert counts == sorted(set(counts))
            assert sum(len(r[2]) for r in rows) == np.count_nonzero(computed[post])


@njit(cache=True)
def _decoded(ops, n_words):
    out = np.empty((n_words, 4), np.int64)
    code = ops[: 2 * n_words].view(np.uint64)
    for i in range(n_words):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = lanes_module._op_offsets(code[i])
    return out


def test_instruction_words_hold_their_rows_up_to_the_limits():
    """``_pack_ops`` / ``_op_offsets``: every field back as its offset (rows x LANES), the
    largest rows included, the rest of the program after the words; a row beyond a field's
    width is an error, not a wrapped offset."""
    rng = np.random.default_rng(7)
    rows_max, a_max = 2**13 - 1, 2**25 - 1
    ops = np.c_[
        rng.integers(0, rows_max + 1, 50), rng.integers(0, a_max + 1, 50),
        rng.integers(0, rows_max + 1, 50), rng.integers(0, rows_max + 1, 50),
    ]  # fmt: skip
    ops[0] = rows_max, a_max, rows_max, rows_max
    ops[1] = 0
    words = lanes_module._pack_ops(ops)
    program = np.concatenate([words, [5, 7]]).astype(np.int32)
    assert np.array_equal(_decoded(program, len(ops)), ops * LANES)
    for column in range(4):
        bad = ops.copy()
        bad[3, column] = (a_max if column == 1 else rows_max) + 1
        with pytest.raises(ValueError, match="too large"):
            lanes_module._pack_ops(bad)


def test_lane_program_prunes_the_reduction_tree():
    # row 0 uses one lane (no add), row 1 all eight (7 adds), row 2 none (set to +0),
    # row 3 two lanes of one product each (their add fused with one of the products)
    n = 100
    post = np.r_[np.zeros(3, int), np.ones(16, int), [3, 3]]
    pre = np.r_[[4, 12, 20], np.arange(4, 20), [4, 5]]  # row 0: columns 4, 12, 20 all in lane 0
    prog = prepare_lanes(prepare_matvec(n, post, pre))
    n_rows_without_edges = n - 3
    assert prog.meta[7] == 7 + n_rows_without_edges  # ADD instructions
    assert prog.meta[11] == 1  # FUSED instructions
    assert prog.meta[5] == 3 + 16 + 1  # edge FMAs: all but the fused product
    assert prog.n_rows == n + 7 + 1 + 2  # one extra row per extra lane of rows 1, 3; ZERO, TMP


# --------------------------------------------------------------------------
# Only the rows that reach the outputs
# --------------------------------------------------------------------------


def test_rows_reaching_is_the_closure_over_predecessors():
    # 0 -> 1 -> 2 -> 5 (target), 3 -> 3 (a loop beside it), 4 -> 0, 5 -> 6 (after the target)
    post, pre = np.array([1, 2, 5, 3, 0, 6]), np.array([0, 1, 2, 3, 4, 5])
    assert rows_reaching(7, post, pre, [5]).tolist() == [1, 1, 1, 0, 1, 1, 0]
    assert rows_reaching(7, post, pre, [3]).tolist() == [0, 0, 0, 1, 0, 0, 0]
    assert rows_reaching(7, post, pre, [6]).tolist() == [1, 1, 1, 0, 1, 1, 1]
    rng = np.random.default_rng(30)
    for _ in range(50):  # closed under predecessors, and each kept row reaches a target
        n = int(rng.integers(1, 60))
        post, pre, _w = _random_network(rng, n, "sparse")
        targets = rng.choice(n, size=min(n, 3), replace=False)
        keep = rows_reaching(n, post, pre, targets)
        assert keep[targets].all() and keep[pre[keep[post]]].all()
        dist = np.full(n, np.inf)  # hops to a target, by relaxing the edges backwards
        dist[targets] = 0
        for _ in range(n):
            np.minimum.at(dist, pre, dist[post] + 1)
        assert np.array_equal(keep, np.isfinite(dist))


def _restricted_case(rng, n, kind, dense_order):
    post, pre, w = _random_network(rng, n, kind)
    plan = prepare_matvec(n, post, pre, dense_order=dense_order)
    keep = rows_reaching(n, post, pre, rng.choice(n, size=max(1, n // 10), replace=False))
    return plan, restrict_plan(plan, keep), keep, post, pre, w


def test_a_restricted_plan_gives_its_rows_the_full_products_bits():
    rng = np.random.default_rng(31)
    seen = set()
    for n in [1, 2, 3, 7, 8, 9, 17, 33, 64, 97, 130, 255, 256, 300, 420]:
        for kind in ("sparse", "rows", "dense"):
            for dense_order in (None, True):
                if n > 255 and dense_order:
                    continue
                plan, small, keep, post, pre, w = _restricted_case(rng, n, kind, dense_order)
                assert small.n_edges == int(keep[post].sum()) and small.order == plan.order
                assert np.array_equal(np.sort(small.edge_order), np.flatnonzero(keep[post]))
                X = _random_x(rng, n, 6)
                full, part = _product(plan, w, X), _product(small, w, X)
                assert np.array_equal(bits(part[:, keep]), bits(full[:, keep])), (n, kind)
                assert (part[:, ~keep] == 0).all()
                seen.add((plan.order, bool(plan.meta[5]), bool((~keep).any())))
    # both orders, with and without the C tail, with rows left out
    assert {("C", True, True), ("C", False, True), ("sequential", False, True)} <= seen


def test_a_restricted_lane_program_computes_only_its_rows():
    rng = np.random.default_rng(32)
    for n, kind, dense_order in [(40, "sparse", True), (101, "rows", True), (300, "sparse", None)]:
        plan, small, keep, _post, _pre, w = _restricted_case(rng, n, kind, dense_order)
        full, part = prepare_lanes(plan), prepare_lanes(small, keep)
        assert part.meta[18] == keep.sum() and full.meta[18] == n
        X = np.zeros(full.n_rows * LANES, F32)
        X[: n * LANES] = (rng.normal(0, 1, (n, LANES)) * 0.5).astype(F32).ravel()
        out = {}
        for name, prog, p in (("full", full, plan), ("part", part, small)):
            W = np.zeros((p.n_edges + 1) * LANES, F32)
            W[: p.n_edges * LANES] = np.repeat(w[p.edge_order], LANES)
            Y = np.full(prog.n_rows * LANES, np.nan, F32)
            Y[prog.meta[3] * LANES : (prog.meta[3] + 1) * LANES] = 0.0
            F = np.zeros(prog.n_rows, np.uint8)
            _iteration(prog.ops, prog.meta, W, 0, X, 0, Y, 0, F, F.copy(), 0)
            out[name] = Y[: n * LANES].reshape(n, LANES)
        assert np.array_equal(bits(out["part"][keep]), bits(out["full"][keep]))
        assert np.isnan(out["part"][~keep]).all()  # not written
    with pytest.raises(ValueError, match="every edge's post"):
        prepare_lanes(plan, np.zeros(n, bool))
    with pytest.raises(ValueError, match="bool array"):
        restrict_plan(plan, keep[:-1])


# --------------------------------------------------------------------------
# Plan bookkeeping
# --------------------------------------------------------------------------


def test_plan_edge_order_and_validation():
    post = np.array([2, 0, 1, 2, 0])
    pre = np.array([1, 2, 0, 2, 0])
    plan = prepare_matvec(3, post, pre)
    assert plan.order == "C"
    assert np.array_equal(plan.post, post[plan.edge_order])
    assert np.array_equal(plan.pre, pre[plan.edge_order])
    assert sorted(plan.edge_order) == list(range(5))
    with pytest.raises(ValueError, match="duplicate"):
        prepare_matvec(3, [0, 0], [1, 1])
    with pytest.raises(ValueError, match="outside"):
        prepare_matvec(3, [3], [0])
    with pytest.raises(ValueError, match="multi-threaded"):
        prepare_matvec(MAX_DENSE_N + 1, [0], [0], dense_order=True)


# --------------------------------------------------------------------------
# The lockstep rollout (the evaluator's kernel) == the one-episode-at-a-time kernel
# --------------------------------------------------------------------------


@njit  # not cached: a cached rule cannot be loaded back under another module name
def _oja_like(p, h, w0, eta, lam):
    """A non-default rule for the tests: decay, Hebbian term and an Oja-like damping."""
    return np.float32(1.0 - lam) * p + np.float32(eta) * (h - p * p * w0)


def _random_controller(rng, n, n_edges, thinking_steps, task, weight_scale):
    from morphoplast.development.network import Network
    from morphoplast.envs.tasks import task_spec

    spec = task_spec(task)
    keys = rng.choice(n * n, size=n_edges, replace=False)
    return Network(
        neuron_ids=np.arange(1, n + 1), pre=keys % n, post=keys // n,
        weight=rng.normal(0, weight_scale, n_edges), diameter=thinking_steps - 2,
        inputs=rng.choice(n, spec.obs_dim, replace=False), outputs=np.arange(n - spec.n_actions, n),
    )  # fmt: skip


def _both_kernels(net, episodes, etas, decays, protocols, plastic):
    """stats of the lockstep kernel and of the scalar kernel, through the evaluator."""
    from morphoplast.evaluation import evaluator

    args = (np.asarray(etas, float), np.asarray(decays, float),
            np.asarray(protocols, np.int64), np.asarray(plastic, bool))  # fmt: skip
    lockstep = evaluator._run_compiled(net, episodes, *args)
    return lockstep, evaluator._run_scalar(net, episodes, *args)


ROLLOUT_CASES = [
    # task, N, E, T, weight scale, variant, switch step
    ("cartpole", 6, 12, 3, 1.0, None, None),  # N <= 8: the small sgemv_t kernels
    ("cartpole", 23, 60, 4, 0.5, "gravity_2x", 20),  # C tail rows (N % 4 = 3)
    ("cartpole", 50, 200, 5, 0.3, "heavy_pole", 5),
    ("cartpole", 100, 0, 3, 1.0, None, None),  # no edges at all
    ("cartpole", 130, 900, 7, 0.2, None, None),
    ("acrobot", 300, 900, 3, 0.5, "link2_mass_2x", 40),  # sequential sum
    ("acrobot", 30, 120, 4, 1.0, None, None),
]


@pytest.mark.parametrize("case", ROLLOUT_CASES, ids=lambda c: f"{c[0]}-N{c[1]}-E{c[2]}-T{c[3]}")
def test_lockstep_rollout_equals_scalar_rollout_on_random_networks(case):
    """Every statistic identical, for frozen, ALWAYS and OFF->ON points, positive and
    negative eta, with and without decay; random networks end early at different steps."""
    from morphoplast.evaluation.evaluator import Episodes

    task, n, e, t, scale, variant, switch = case
    rng = np.random.default_rng(n * 1000 + e)
    net = _random_controller(rng, n, e, t, task, scale)
    seeds = tuple(range(42, 42 + (23 if task == "cartpole" else 5)))  # 23: two blocks, ragged
    episodes = Episodes(task, seeds=seeds, variant=variant, switch_step=switch)
    etas = [0.0, 0.05, -0.1, 0.3, 0.02, -0.03]
    decays = [0.0, 0.0, 0.01, 0.1, 0.0, 0.05]
    protocols = [0, 0, 0, 1, 1, 1]
    plastic = [False, True, True, True, True, True]
    fast, slow = _both_kernels(net, episodes, etas, decays, protocols, plastic)
    assert np.array_equal(fast, slow)
    lengths = fast[..., 2]
    if task == "cartpole" and e:
        assert len(np.unique(lengths)) > 3  # episodes really end at different steps


@njit(cache=True)
def _traced_one_at_a_time(ops, meta, edges, W, X, Y, FX, FY, H, T, S):
    """T iterations and the Hebbian trace H[k] += y[post] * x[pre] after each (spec
    section 4's order), two buffers; the final states in X (T even) or Y (T odd); and a
    general rule's neuron sums (S: SA, SB, SQ) of each iteration in turn."""
    H[:] = 0.0
    m = meta[0] * LANES
    for _ in range(T):
        lanes_iteration(ops, meta, W, 0, X, 0, Y, 0, FX, FY, 0)
        for k in range(meta[1]):
            o, post, pre = k * LANES, edges[2 * k], edges[2 * k + 1]
            lanes_muladd(H, o, Y, post, X, pre, H, o)
        _neuron_sums(X, 0, Y, 0, m, S[0], S[1], S[2], 0, SUM_A | SUM_B | SUM_Q)
        X, Y = Y, X
        FX, FY = FY, FX


@njit(cache=True)
def _traced_in_groups(ops, meta, edges, W, X, Y, Z, FX, FY, H, T, S):
    H[:] = 0.0
    ctx = (S[0], S[1], S[2], 0, meta[0] * LANES, SUM_A | SUM_B | SUM_Q)
    _think_block_grouped(ops, meta, edges, W, 0, X, Y, Z, 0, FX, FY, 0, H, 0, T,
                         _add_neuron_sums, ctx)  # fmt: skip


def test_the_trace_of_iterations_in_groups_is_the_trace_of_each():
    """``_think_block_grouped`` (five state buffers, the trace products of four, then two
    iterations in one ``lanes_muladd4`` / ``lanes_muladd2``) against an iteration at a
    time: the same trace bits and final states, where ``_think_block`` leaves them, for T
    up to 21 (every rotation of the ring with each remainder: the final states copied back
    or already in place), on BLAS-order and sequential plans, states from +-10 down to
    subnormal; and its hook sees each iteration's states in turn (a general rule's neuron
    sums, ``rollout_rules._add_neuron_sums``, the same bits as iteration by iteration)."""
    rng = np.random.default_rng(31)
    networks = [
        (n, *_random_network(rng, n, kind)) for n in (5, 100) for kind in ("sparse", "rows")
    ]
    keys = rng.choice(300 * 300, size=900, replace=False)  # a sequential plan
    networks.append((300, keys // 300, keys % 300, rng.normal(0, 0.3, 900).astype(F32)))
    for n, post, pre, w in networks:
        plan = prepare_matvec(n, post, pre, dense_order=True)
        prog = prepare_lanes(plan)
        rows, e = prog.n_rows, plan.n_edges
        W = np.zeros((e + 1) * LANES, F32)
        W[: e * LANES] = (w[plan.edge_order][:, None] * rng.uniform(0.5, 1.5, (e, LANES))).ravel()
        start = np.zeros(rows * LANES, F32)
        x = rng.normal(0, 1, (n, LANES)) * 10.0 ** rng.uniform(-42, 1, (n, LANES))
        start[: n * LANES] = x.astype(F32).ravel()
        for T in range(1, 22):
            got = [start.copy(), np.zeros_like(start), np.zeros(3 * start.size, F32)]
            want = [start.copy(), np.zeros_like(start)]
            H_got, H_want = np.zeros(max(e, 1) * LANES, F32), np.ones(max(e, 1) * LANES, F32)
            flags = [np.zeros(rows, np.uint8) for _ in range(4)]
            S_got = tuple(np.zeros(n * LANES, F32) for _ in range(3))
            S_want = tuple(np.zeros(n * LANES, F32) for _ in range(3))
            _traced_in_groups(prog.ops, prog.meta, prog.edges, W, *got, *flags[:2], H_got, T,
                              S_got)  # fmt: skip
            _traced_one_at_a_time(prog.ops, prog.meta, prog.edges, W, *want, *flags[2:], H_want,
                                  T, S_want)  # fmt: skip
            assert np.array_equal(bits(H_got), bits(H_want)), (n, e, T)
            for got_sum, want_sum in zip(S_got, S_want, strict=True):
                assert np.array_equal(bits(got_sum), bits(want_sum)), (n, e, T)
            final = got[T % 2][: n * LANES]
            assert np.array_equal(bits(final), bits(want[T % 2][: n * LANES])), (n, e, T)
            assert e == 0 or np.any(H_got != 0), (n, e, T)  # a trace to compare


def test_lockstep_rollout_equals_scalar_rollout_on_golden_networks():
    """Competent golden networks (long episodes, lanes refilled late), the 75-point grid's
    extremes and an OFF->ON switch."""
    from golden import load_golden
    from morphoplast.development.network import Network
    from morphoplast.evaluation.evaluator import Episodes

    records = [r for r in load_golden("cartpole_networks") if r["stratum"] == "perfect"][:2]
    records += [r for r in load_golden("cartpole_networks") if r["stratum"] == "low_mid"][:1]
    for rec in records:
        net = Network.from_record(rec, 4, 2)
        episodes = Episodes("cartpole", seeds=range(42, 62), variant="heavy_pole", switch_step=150)
        etas, decays = [0.0, -0.05, 0.05, 0.03], [0.0, 0.0, 1e-2, 1e-5]
        fast, slow = _both_kernels(
            net, episodes, etas, decays, [0, 0, 1, 0], [False, True, True, True]
        )
        assert np.array_equal(fast, slow), rec["network_id"]


def test_the_compiled_in_published_rule_is_the_registered_one():
    """rollout.hebbian_decay_fma (what rule=None runs) gives the bits of
    plasticity.rules.hebbian_decay and of its NumPy version, subnormal operands included."""
    from morphoplast.evaluation.rollout import hebbian_decay_fma
    from morphoplast.plasticity.rules import hebbian_decay, hebbian_decay_numpy

    rng = np.random.default_rng(5)
    n = 20_000
    scale = np.float32(2.0) ** rng.integers(-149, 4, n).astype(np.float32)
    p = (rng.standard_normal(n).astype(np.float32) * scale).astype(np.float32)
    h = (rng.standard_normal(n).astype(np.float32) * scale[::-1]).astype(np.float32)
    for eta, lam in ((0.05, 0.0), (-0.2, 0.01), (1e-4, 0.1), (0.0, 0.5)):
        want = hebbian_decay_numpy(p, h, p, eta, lam)
        fma = np.array(
            [hebbian_decay_fma(a, b, a, eta, lam) for a, b in zip(p, h, strict=True)], np.float32
        )
        plain = np.array(
            [hebbian_decay(a, b, a, eta, lam) for a, b in zip(p, h, strict=True)], np.float32
        )
        assert np.array_equal(fma.view(np.uint32), want.view(np.uint32))
        assert np.array_equal(plain.view(np.uint32), want.view(np.uint32))


def test_lockstep_rollout_with_a_registered_rule():
    from morphoplast.evaluation.evaluator import Episodes, Points, evaluate
    from morphoplast.plasticity.rules import register_rule

    register_rule("test_oja_like", _oja_like)
    rng = np.random.default_rng(7)
    net = _random_controller(rng, 40, 160, 4, "cartpole", 0.4)
    episodes = Episodes(
        "cartpole", seeds=range(42, 60), variant="gravity_2x", switch_step=30, rule="test_oja_like"
    )
    etas, decays = [0.0, 0.05, -0.05, 0.02], [0.0, 0.05, 0.0, 0.01]
    fast, slow = _both_kernels(net, episodes, etas, decays, [0, 0, 1, 1], [False] + [True] * 3)
    assert np.isfinite(fast).all()
    assert np.array_equal(fast, slow)
    published, _ = _both_kernels(
        net,
        Episodes("cartpole", seeds=range(42, 60), variant="gravity_2x", switch_step=30),
        etas,
        decays,
        [0, 0, 1, 1],
        [False] + [True] * 3,
    )
    assert not np.array_equal(fast[1:, :, 4:], published[1:, :, 4:])  # the rule did act
    ev = evaluate(net, episodes, Points(etas, decays, [0, 0, 1, 1]))
    assert np.array_equal(ev.rewards, fast[..., 0])


@njit(cache=True)
def _muladd_variants(D0, D1, D2, A, B, C):
    for k in range(A.size // LANES):
        o = k * LANES
        lanes_muladd(D0, o, A, o, B, o, C, o)
        lanes_muladd_small(D1, o, A, o, B, o, C, o)
        lanes_muladd_exact(D2, o, A, o, B, o, C, o)


def test_subnormal_safe_products_equal_the_float32_product():
    """c + round(a * b) three ways (plain, and the two that avoid subnormal assists), on
    operands from subnormal to large, zeros, infinities and NaN: the same bits."""
    rng = np.random.default_rng(31)
    n = LANES * 200_000

    def operands():
        b = rng.integers(0, 1 << 32, n, dtype=np.uint64).astype(np.uint32)
        exponent = rng.integers(0, 140, n).astype(np.uint32)  # mostly tiny magnitudes
        b = (b & np.uint32(0x807FFFFF)) | (exponent << np.uint32(23))
        special = rng.random(n) < 0.01
        b[special] = rng.choice(
            np.array(
                [
                    0,
                    0x80000000,
                    0x7F800000,
                    0xFF800000,
                    0x7FC00000,
                    1,
                    0x80000001,
                    0x00800000,
                    0x007FFFFF,
                ],
                np.uint32,
            ),
            special.sum(),
        )
        return b.view(np.float32)

    A, B, C = operands(), operands(), operands()
    with np.errstate(all="ignore"):
        want = C + A * B
        products = A * B
    got = [np.empty_like(A) for _ in range(3)]
    _muladd_variants(*got, A, B, C)
    assert np.count_nonzero((np.abs(products) < 2.0**-126) & (products != 0)) > n // 10
    for g in got:
        same = (bits(g) == bits(want)) | (np.isnan(g) & np.isnan(want))
        assert same.all()
